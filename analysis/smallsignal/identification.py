"""Modal identification from a sampled signal: the matrix pencil method.

A ringdown sampled at :math:`t_k = t_0 + kT_s`,

.. math::
    y_k = \\sum_{i=1}^{M} R_i\\,z_i^k + e_k,\\qquad z_i = e^{\\lambda_i T_s},

is fitted by the matrix pencil method (Hua & Sarkar, IEEE Trans. ASSP 38(5),
1990; Sarkar & Pereira, IEEE AP Magazine 37(1), 1995): with the Hankel matrix
:math:`Y` of ``N - L`` rows and ``L + 1`` columns (pencil parameter
``L ~ N/3``), its truncated SVD :math:`Y \\approx U_M \\Sigma_M V_M^H` keeps the
``M`` dominant singular values (noise filtering), and the poles are the
eigenvalues of :math:`V_1^{+} V_2` where :math:`V_1, V_2` are :math:`V_M` without
its last / first row.  Then :math:`\\lambda_i = \\ln z_i / T_s`, frequency
:math:`f = \\mathrm{Im}\\,\\lambda/2\\pi`, damping ratio
:math:`\\zeta = -\\mathrm{Re}\\,\\lambda/|\\lambda|`, and the residues come from a
linear least-squares fit of the Vandermonde system.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cases.errors import BadInputError, NumericalFailure

__all__ = ["IdentifiedMode", "matrix_pencil", "dominant_mode", "oscillation_metrics"]


@dataclass(frozen=True)
class IdentifiedMode:
    """One identified pole: eigenvalue (1/s), frequency (Hz), damping ratio, complex amplitude."""

    eigenvalue: complex
    freq_hz: float
    damping: float
    amplitude: complex
    energy: float              # sum_k |R z^k|^2 over the window (relative size of the mode)


def matrix_pencil(y: np.ndarray, ts: float, order: int, *, pencil: int | None = None) -> list[IdentifiedMode]:
    """Poles and residues of ``order`` damped exponentials fitted to ``y`` (sampled every ``ts`` s).

    Returns the modes sorted by decreasing energy; complex pairs of a real
    signal appear as two modes (use :func:`dominant_mode` for the oscillatory one).
    """
    y = np.asarray(y, dtype=complex).ravel()
    n = len(y)
    if not (ts > 0):
        raise BadInputError(f"sampling interval ts = {ts!r} s, must be > 0")
    if not np.all(np.isfinite(y)):
        raise BadInputError("signal contains non-finite samples")
    L = pencil if pencil is not None else n // 3
    if not (order >= 1 and order <= L <= n - order):
        raise BadInputError(f"matrix pencil: need 1 <= order ({order}) <= L ({L}) <= N - order "
                            f"(N = {n} samples)")
    Y = np.lib.stride_tricks.sliding_window_view(y, L + 1)          # (N - L) x (L + 1) Hankel
    _, s, vh = np.linalg.svd(Y, full_matrices=False)
    if s[0] == 0:
        raise BadInputError("matrix pencil: the signal is identically zero")
    V = vh[:order].conj().T                                          # (L + 1) x order
    z = np.linalg.eigvals(np.linalg.pinv(V[:-1]) @ V[1:])
    lam = np.log(z) / ts
    Z = z[None, :] ** np.arange(n)[:, None]
    R, *_ = np.linalg.lstsq(Z, y, rcond=None)
    energy = np.sum(np.abs(Z * R[None, :]) ** 2, axis=0)
    modes = []
    for li, ri, ei in zip(lam, R, energy):
        mag = abs(li)
        zeta = float(-li.real / mag) if mag > 0 else 1.0
        modes.append(IdentifiedMode(complex(li), float(abs(li.imag) / (2 * np.pi)), zeta, complex(ri), float(ei)))
    modes.sort(key=lambda m: -m.energy)
    return modes


def dominant_mode(y: np.ndarray, ts: float, order: int = 8, *, band_hz: tuple[float, float] = (0.05, 3.0),
                  detrend: bool = True, pencil: int | None = None) -> IdentifiedMode:
    """The most energetic oscillatory mode of ``y`` with frequency in ``band_hz``.

    ``detrend`` removes the mean first (the step response's offset is then one
    more real pole for the fit to absorb, so ``order`` should leave room for it).
    """
    y = np.asarray(y, float).ravel()
    if detrend:
        y = y - y.mean()
    modes = [m for m in matrix_pencil(y, ts, order, pencil=pencil)
             if m.eigenvalue.imag > 0 and band_hz[0] <= m.freq_hz <= band_hz[1]]
    if not modes:
        raise NumericalFailure(f"no oscillatory mode between {band_hz[0]:g} and {band_hz[1]:g} Hz found "
                               f"(order {order})")
    return modes[0]


def oscillation_metrics(t: np.ndarray, y: np.ndarray, t_last_event: float, f_target: float,
                        order: int = 16) -> dict:
    """Ringdown metrics of a post-disturbance trace ``y(t)`` (e.g. a machine angle in rad).

    ``peak_deg``: largest deviation after ``t_last_event`` from the pre-event mean, in degrees;
    ``settling_s``: time after the last event until the deviation stays below 10 % of the peak;
    ``damping``, ``freq_hz``: of the most energetic matrix-pencil mode within 35 % of
    ``f_target`` in the window from 1 s after the last event (NaN when none is found; a mode
    whose energy is below 1e-6 of the window's is rounding, not a mode, and does not count).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    pre = y[t < t_last_event - 0.2]
    y0 = float(pre.mean()) if pre.size else float(y[0])
    dev = y - y0
    after = t >= t_last_event
    peak = float(np.max(np.abs(dev[after]))) if after.any() else 0.0
    band = np.abs(dev) > 0.1 * peak
    idx = np.flatnonzero(band & after)
    settling = float(t[idx[-1]] - t_last_event) if idx.size else 0.0
    win = t >= t_last_event + 1.0
    out = {"peak_deg": math.degrees(peak), "settling_s": settling, "damping": math.nan, "freq_hz": math.nan}
    ts = float(t[1] - t[0])
    step = max(1, int(round(0.05 / ts)))          # 20 samples/s are plenty for a 0.1-2 Hz mode
    if win.sum() > 3 * order * step:
        ts = ts * step
        seg = y[win][::step] - y[win][::step].mean()
        floor = 1e-6 * float(np.sum(seg ** 2))
        modes = [m for m in matrix_pencil(seg, ts, order) if m.eigenvalue.imag > 0 and m.energy >= floor
                 and abs(m.freq_hz - f_target) <= 0.35 * f_target]
        if modes:
            best = max(modes, key=lambda m: m.energy)       # the most energetic one near the target
            out["damping"], out["freq_hz"] = float(best.damping), float(best.freq_hz)
    return out
