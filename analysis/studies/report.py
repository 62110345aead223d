"""Report pictures and tables (PNG + CSV of every figure's data).

The figures are :class:`matplotlib.figure.Figure` objects saved straight to files, without
pyplot: importing this module or drawing a report leaves the caller's matplotlib backend
(a notebook's, say) as it was.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

__all__ = ["eigenvalue_plot", "compass_plot", "write_csv", "time_plot"]


def write_csv(path: Path, header: list[str], rows) -> Path:
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow(r)
    return path


def _damping_line(ax, zeta, sigma_min, label, fmax_hz):
    # lambda = sigma + j w with zeta = -sigma/|lambda|  ->  w = -sigma sqrt(1 - zeta^2)/zeta
    s = np.linspace(sigma_min, 0, 200)
    f = -s * np.sqrt(1 - zeta ** 2) / zeta / (2 * np.pi)
    color = "C3" if zeta < 0.075 else "C2"
    ax.plot(s, f, "--", lw=1.0, color=color, label=label)
    # label where the line leaves the top of the plot
    s_top = -fmax_hz * 2 * np.pi * zeta / np.sqrt(1 - zeta ** 2)
    ax.annotate(label, (s_top, fmax_hz * 0.97), fontsize=9, color=color, ha="right", va="top")


def eigenvalue_plot(path: Path, sets: dict[str, np.ndarray], title: str, fmax_hz: float = 2.0) -> Path:
    """Eigenvalues (sigma in 1/s, frequency in Hz) with the 5 % and 10 % damping lines."""
    fig = Figure(figsize=(7, 5))
    ax = fig.subplots()
    markers = ["x", "o", "^", "s", "d"]
    sigma_min = -2.0
    for k, (label, lam) in enumerate(sets.items()):
        lam = np.asarray(lam)
        sel = (lam.imag > 0) & (lam.imag / (2 * np.pi) <= fmax_hz) & (lam.real > -4)
        ax.plot(lam.real[sel], lam.imag[sel] / (2 * np.pi), markers[k % len(markers)], ms=5,
                mfc="none", label=label)
        if sel.any():
            sigma_min = min(sigma_min, lam.real[sel].min() * 1.1)
    for zeta, lab in ((0.05, "5 %"), (0.10, "10 %")):
        _damping_line(ax, zeta, sigma_min, f"zeta = {lab}", fmax_hz)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlim(sigma_min, 0.3)
    ax.set_ylim(0, fmax_hz)
    ax.set_xlabel("real part sigma (1/s)")
    ax.set_ylabel("frequency (Hz)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return Path(path)


def compass_plot(path: Path, shape: dict[str, complex], title: str, top: int = 12) -> Path:
    """Mode shape on machine speeds: one arrow per machine (largest ``top`` labelled)."""
    fig = Figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="polar")
    items = sorted(shape.items(), key=lambda kv: -abs(kv[1]))
    labelled = {True: 0, False: 0}
    for lab, v in items:
        if abs(v) < 0.02:
            continue
        side = bool(v.real >= 0)
        ax.annotate("", xy=(np.angle(v), abs(v)), xytext=(0, 0),
                    arrowprops=dict(arrowstyle="->", color="C0" if side else "C3", lw=1.2))
        if labelled[side] < top // 2:
            # stagger the labels of one group in angle so they do not overlap
            k = labelled[side]
            offset = np.radians(12) * (k - (top // 4))
            ax.text(np.angle(v) + offset, min(abs(v), 1.0) + 0.12, lab, fontsize=8,
                    color="C0" if side else "C3", ha="center", va="center")
            labelled[side] += 1
    ax.set_rmax(1.25)
    ax.set_rticks([0.25, 0.5, 0.75, 1.0])
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return Path(path)


def time_plot(path: Path, t: np.ndarray, curves: dict[str, np.ndarray], ylabel: str, title: str) -> Path:
    fig = Figure(figsize=(8, 4))
    ax = fig.subplots()
    for label, y in curves.items():
        ax.plot(t, y, lw=1.0, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return Path(path)


def stacked_plot(path: Path, t: np.ndarray, curves: dict[str, np.ndarray], ylabel: str, title: str,
                 limits: tuple[float, float] | None = None) -> Path:
    """One curve per axis (shared time and value axes), so that no curve hides another; the
    ``limits`` as dashed lines."""
    n = len(curves)
    fig = Figure(figsize=(8, 1.9 * n + 0.8))
    axes = fig.subplots(n, 1, sharex=True, sharey=True, squeeze=False)
    for ax, (label, y) in zip(axes[:, 0], curves.items()):
        ax.plot(t, y, lw=0.8, color="C0")
        if limits is not None:
            for v in limits:
                ax.axhline(v, color="k", ls="--", lw=0.7)
        ax.set_ylabel(ylabel)
        ax.set_title(label, fontsize=9, loc="left")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return Path(path)
