"""Tracking state estimation on simulated PMU frames: pipeline, tuning and the thesis study.

Pipeline (:func:`run_estimation`): a simulated trajectory (:mod:`analysis.dynamics.simulate`) gives the
true bus voltages at the PMU rate; :func:`analysis.estimation.pmu.synthesize_measurements` turns them into
frames (white or pink noise of standard deviation ``sigma`` on every channel, eq. 3.6, optional
gross errors and lost frames); the tracking estimator (Python :class:`TrackingEstimator` or the
generated C of :mod:`analysis.estimation.codegen`) runs from the true state of the first frame
(:math:`\\hat x_0 = E[x_0]`, eq. 3.13) over all frames; accuracy is MAPE (eqs. 3.25-3.26,
percent) and MAE (eqs. 3.27-3.28, rad).  Angle errors are taken modulo :math:`2\\pi`
(:math:`|\\theta - \\hat\\theta|` wrapped to :math:`[0, \\pi]`), since a PMU angle and the
simulator's angles are only defined modulo :math:`2\\pi`.

Thesis study (:func:`thesis_study`, ``python -m analysis.studies.estimation_study OUT_DIR``):
Section 3.4 scenario (``case``, default ieee50, at 2x1700 MW, three-phase fault at bus 7 at 5 s cleared after
0.1 s, sigma = 0.001, :math:`P_0 = Q = 0.001^2 I`, alpha = 0.8, beta = 0.1), Table 3.1 pairs,
the plots of Figs 3.2-3.5 and 3.13, the bad-datum Monte Carlo of Figs 3.8-3.10 and a long-run
covariance check.  Monte Carlo runs use a window of the record around the bad datum (the
estimator starts from the true state ``burn_in_s`` before it; :func:`window_check` compares a
window run with a full-length run on the same noise).
"""
from __future__ import annotations

import logging
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis.estimation.estimator import (
    DEFAULT_MAX_BLIND_FRAMES,
    BlindGuard,
    TrackingEstimator,
    check_some_frame_observable,
)
from analysis.estimation.metrics import mae_k, mape_k
from analysis.estimation.pmu import (
    BadDatum,
    MeasurementModel,
    PmuSet,
    case_placement,
    state_from_voltages,
    synthesize_measurements,
)
from analysis.studies.thesis import THESIS_TABLE_3_1
from cases.errors import BadInputError, NumericalFailure

__all__ = ["TUNE_GRID", "true_trajectory",
           "EstimationRun", "run_estimation", "accuracy", "tune", "parse_bad_datum",
           "rho_of_channel", "bad_datum_monte_carlo", "window_check", "covariance_check"]

log = logging.getLogger(__name__)

#: Coarse grid added to the thesis pairs by ``--tune``.
TUNE_GRID = tuple((a, b) for a in (0.3, 0.6, 0.8, 1.0) for b in (0.0, 0.1, 0.5))


def true_trajectory(case, scenario, *, op_mw=None, t_end=None, allow_late_events: bool = False):
    """Simulate ``scenario`` on ``case``: returns (t (T,), v (T, N) complex pu, Trajectory).

    A ``t_end`` before some of the scenario's events is an error unless ``allow_late_events``
    (:func:`analysis.dynamics.simulate.simulate`).
    """
    from analysis.dynamics.simulate import simulate
    from analysis.steady.operating_point import operating_point
    if op_mw is None and case.sweep:
        op_mw = scenario.op_mw
    traj = simulate(operating_point(case, op_mw), scenario, t_end=t_end, allow_late_events=allow_late_events)
    return np.asarray(traj.t), np.asarray(traj.v), traj


@dataclass
class EstimationRun:
    """One estimator run: arrays over T frames (states (T, n), channels (T, m))."""

    t: np.ndarray
    x_true: np.ndarray
    x_hat: np.ndarray
    lam: np.ndarray
    flagged: np.ndarray
    replaced: np.ndarray
    disturbance: np.ndarray
    no_data: np.ndarray
    step_s: np.ndarray
    channels: tuple
    engine: str
    mape_k: np.ndarray = field(default=None)
    mae_k: np.ndarray = field(default=None)
    predicted: np.ndarray = field(default=None)   # (T,) no measurement update (no data, or blind)

    @property
    def mape(self) -> float:
        """Eq. 3.26 (percent)."""
        return float(np.mean(self.mape_k))

    @property
    def mae(self) -> float:
        """Eq. 3.28 (rad)."""
        return float(np.mean(self.mae_k))


def accuracy(x_true: np.ndarray, x_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MAPE(k) (eq. 3.25, %) and MAE(k) (eq. 3.27, rad, angle errors wrapped to [0, pi])."""
    nb = x_true.shape[1] // 2
    th, th_hat = x_true[:, :nb], x_hat[:, :nb]
    aligned = th + np.angle(np.exp(1j * (th_hat - th)))
    return mape_k(x_true[:, nb:], x_hat[:, nb:]), mae_k(th, aligned)


def parse_bad_datum(spec: str, model: MeasurementModel, t: np.ndarray) -> BadDatum:
    """``CHANNEL@TIME=SIZE`` (e.g. ``Ir@69-63@20=0.01``) -> BadDatum at the frame nearest TIME."""
    try:
        head, size = spec.rsplit("=", 1)
        channel, when = head.rsplit("@", 1)
        size, when = float(size), float(when)
    except ValueError:
        raise BadInputError(f"--bad-datum {spec!r}: expected CHANNEL@TIME=SIZE, e.g. Ir@69-63@20=0.01") from None
    if not (np.isfinite(size) and np.isfinite(when)):
        raise BadInputError(f"--bad-datum {spec!r}: TIME and SIZE must be finite numbers")
    model.channel_index(channel)
    k = int(np.argmin(np.abs(t - when)))
    if abs(t[k] - when) > 0.5 * (t[1] - t[0]):
        raise BadInputError(f"--bad-datum {spec!r}: t = {when} s outside the record {t[0]:g}..{t[-1]:g} s")
    return BadDatum(channel, k, size)


_C_BUILDS: dict = {}        # (model id, configuration) -> compiled driver, for this process


def _c_engine(model, x0, frames, mode, kw, work):
    """Generated C estimator (compiled once per model and configuration; alpha and beta are
    passed at run time)."""
    from analysis.estimation.codegen import EstimatorConfig, compile_estimator, generate_estimator_c, run_c_estimator
    cfg_kw = {k: kw[k] for k in ("disturbance_count", "disturbance_variance", "block_size", "refresh_every",
                                 "jacobian_tol", "jacobian_check_every") if k in kw}
    cfg = EstimatorConfig.build(model, x0, Q=kw["Q"], R=kw["R"], P0=kw["P0"],
                                lambda_max=kw.get("lambda_max", np.inf), **cfg_kw)
    key = (id(model), repr(cfg))
    if key not in _C_BUILDS or not Path(_C_BUILDS[key]).exists():
        build = tempfile.mkdtemp(prefix="factsdse-est-build-")
        _C_BUILDS[key] = compile_estimator(generate_estimator_c(model, cfg, build))
    return run_c_estimator(_C_BUILDS[key], frames, work, mode=mode, alpha=kw["alpha"], beta=kw["beta"])


def run_estimation(model: MeasurementModel, t, v_true, *, sigma: float = 1e-3, noise: str = "white",
                   seed: int = 1, mode: str = "exact", alpha: float = 0.8, beta: float = 0.1,
                   Q=1e-6, P0=1e-6, lambda_max=np.inf, bad_data=(), dropped=(), frames=None,
                   engine: str = "python", max_blind_frames: int = DEFAULT_MAX_BLIND_FRAMES,
                   **est_kw) -> EstimationRun:
    """Frames from ``v_true`` (or the given ``frames``), estimator, accuracy (module docstring).

    ``R = sigma^2`` on every channel (Section 3.4).  ``engine`` is ``"python"`` or ``"c"``
    (generated, compiled in a temporary directory).  Frames whose channels leave the state
    unobservable for more than ``max_blind_frames`` in a row are prediction only
    (:class:`~analysis.estimation.estimator.BlindGuard`; for the C engine they are handed over as NaN
    frames), ``predicted`` marks every frame without a measurement update, and one warning
    line counts them.  Raises :class:`~cases.errors.BadInputError` when no frame is
    observable, :class:`~cases.errors.NumericalFailure` when the estimate is not finite.
    """
    if mode not in ("exact", "fast"):
        raise BadInputError(f"mode = {mode!r}, must be 'exact' or 'fast'")
    if engine not in ("python", "c"):
        raise BadInputError(f"engine = {engine!r}, must be 'python' or 'c'")
    if not (np.isfinite(sigma) and sigma > 0):
        raise BadInputError(f"noise sigma = {sigma!r} pu, must be > 0 (it is also R = sigma^2)")
    v_true = np.asarray(v_true)
    x_true = state_from_voltages(v_true)
    if frames is None:
        frames, _ = synthesize_measurements(model, v_true, sigma, noise=noise, seed=seed,
                                            bad_data=tuple(bad_data), dropped=tuple(dropped))
    x0 = x_true[0]
    frames = np.asarray(frames, dtype=float)
    if frames.shape != (len(x_true), model.n_measurements):
        raise BadInputError(f"frames have shape {frames.shape}, expected ({len(x_true)}, {model.n_measurements}): "
                            f"one frame per true state, the channels of the measurement model")
    guard = BlindGuard(model, x0, max_blind_frames)
    skip, observable = guard.skipped(frames)
    check_some_frame_observable(observable)
    no_data = ~np.isfinite(frames).any(axis=1)
    kw = dict(alpha=alpha, beta=beta, Q=Q, P0=P0, R=sigma ** 2, lambda_max=lambda_max, **est_kw)
    if engine == "python":
        est = TrackingEstimator(model, x0, fast=mode == "fast", max_blind_frames=max_blind_frames, **kw)
        out, times = [], []
        for z in frames:
            t0 = time.perf_counter()
            out.append(est.step(z))
            times.append(time.perf_counter() - t0)
        get = lambda f: np.array([getattr(r, f) for r in out])                     # noqa: E731
        run = EstimationRun(np.asarray(t), x_true, get("x_hat"), get("lam"), get("flagged"),
                            get("replaced"), get("disturbance"), get("no_data"), np.array(times),
                            model.channels, "python", predicted=get("predicted"))
    else:
        model.check_observable(x0)
        guarded = frames.copy()
        guarded[skip] = np.nan                      # the C estimator predicts through NaN frames
        with tempfile.TemporaryDirectory(prefix="factsdse-est-") as work:
            c = _c_engine(model, x0, guarded, mode, kw, work)
        run = EstimationRun(np.asarray(t), x_true, c.x_hat, c.lam, c.flags >= 1, c.flags == 2,
                            c.disturbance, no_data, 1e-6 * c.step_us, model.channels, "c",
                            predicted=skip | no_data)
    bad = np.flatnonzero(~np.all(np.isfinite(run.x_hat), axis=1))
    if bad.size:
        raise NumericalFailure(f"tracking estimator ({engine} engine): the estimate is not finite from frame "
                               f"{bad[0]} (t = {float(np.asarray(t)[bad[0]]):g} s) on")
    n_pred = int(np.count_nonzero(run.predicted))
    if n_pred:
        log.warning("%d of %d frames are prediction only (%d without any valid channel, %d blind for more than "
                    "%d frames in a row)", n_pred, len(frames), int(no_data.sum()),
                    int(np.count_nonzero(run.predicted & ~no_data)), max_blind_frames)
    run.mape_k, run.mae_k = accuracy(x_true, run.x_hat)
    return run


def tune(model, t, v_true, pairs, **kw) -> list[dict]:
    """MAPE/MAE for each (alpha, beta) on the same frames (Table 3.1 layout)."""
    frames = kw.pop("frames", None)
    if frames is None:
        frames, _ = synthesize_measurements(model, v_true, kw.get("sigma", 1e-3), noise=kw.pop("noise", "white"),
                                            seed=kw.pop("seed", 1))
    kw.pop("noise", None)
    kw.pop("seed", None)
    thesis = {(a, b): (mp, ma) for a, b, mp, ma in THESIS_TABLE_3_1}
    rows = []
    for a, b in pairs:
        r = run_estimation(model, t, v_true, alpha=a, beta=b, frames=frames, **kw)
        th = thesis.get((a, b))
        rows.append({"alpha": a, "beta": b, "mape_percent": r.mape, "mae_rad": r.mae,
                     "thesis_mape_percent": th[0] if th else None, "thesis_mae_rad": th[1] if th else None})
    return rows


def rho_of_channel(model: MeasurementModel, x, channel: str, q: float, p_post=None,
                   alpha=0.8, beta=0.1, sigma=1e-3) -> dict:
    """Terms of :math:`\\rho_i^2 = H_i P^- H_i^T + \\sigma_i^2` (eq. 3.23) for one channel.

    ``p_post``: posterior covariance before the step (default: 0, the lower bound), so
    :math:`P^- = c^2 P + q I`, :math:`c = \\alpha(1+\\beta)`.  Returns the Q term
    :math:`q\\|H_i\\|^2`, rho and the largest q for which a datum of 0.01 pu gives lambda > 2
    when the noise is zero and P is neglected.
    """
    i = model.channel_index(channel)
    h_row = model.H_dense(x)[i]
    hh = float(h_row @ h_row)
    c2 = (alpha * (1 + beta)) ** 2
    p_term = 0.0 if p_post is None else float(c2 * h_row @ p_post @ h_row)
    rho2 = q * hh + p_term + sigma ** 2
    q_max = max(0.0, ((0.01 / 2.0) ** 2 - sigma ** 2 - p_term) / hh)
    return {"channel": channel, "norm_H_i_sq": hh, "q_term": q * hh, "p_term": p_term,
            "rho": float(np.sqrt(rho2)), "lambda_of_0.01": 0.01 / float(np.sqrt(rho2)), "q_max_for_lambda_2": q_max}


def _mc_chunk(args):
    """One Monte Carlo chunk (run in a worker): returns per-seed lambda at the bad datum and
    flag counts over the window."""
    exe, case_name, pmus, v_win, k_bad, channel, size, seeds, sigma = args
    from analysis.estimation.codegen import run_c_estimator
    from cases.catalog import load_case
    model = MeasurementModel(load_case(case_name), PmuSet(tuple(pmus)))
    i = model.channel_index(channel)
    x0 = state_from_voltages(v_win[0])
    lam_bad, detected, replaced, fa = [], [], [], np.zeros(model.n_measurements)
    n_clean_steps = 0
    with tempfile.TemporaryDirectory(prefix="factsdse-mc-") as work:
        for s in seeds:
            z, _ = synthesize_measurements(model, v_win, sigma, seed=int(s),
                                           bad_data=(BadDatum(channel, k_bad, size),))
            c = run_c_estimator(exe, z, work, mode="exact", x0=x0)
            lam_bad.append(c.lam[k_bad, i])
            detected.append(c.flags[k_bad, i] >= 1)
            replaced.append(c.flags[k_bad, i] == 2)
            clean = np.ones(len(z), bool)
            clean[k_bad] = False
            fa += (c.flags[clean] >= 1).sum(axis=0)
            n_clean_steps += int(clean.sum())
    return np.array(lam_bad), np.array(detected), np.array(replaced), fa, n_clean_steps


def bad_datum_monte_carlo(model, t, v_true, *, q: float, channel="Ir@69-63", t_bad=20.0, size=0.01,
                          lambda_bad=2.0, lambda_other=3.0, n_runs=500, burn_in_s=0.5, after_s=0.5,
                          sigma=1e-3, seed0=1000, workers=2, use_dask=True) -> dict:
    """Detection and false-alarm rates of a gross error (thesis Figs 3.8-3.9) over seeded runs.

    Each run: white noise (seed ``seed0 + r``) on the window ``t_bad - burn_in_s .. t_bad +
    after_s``, ``size`` added to ``channel`` at ``t_bad``; threshold ``lambda_bad`` on that
    channel and ``lambda_other`` on the others; C estimator in exact mode from the true state
    at the window start, ``P0 = Q = q I``.  Runs are spread over a Dask LocalCluster with
    ``workers`` single-thread workers when dask.distributed imports (else a plain loop).
    """
    from analysis.estimation.codegen import EstimatorConfig, compile_estimator, generate_estimator_c
    k0 = int(np.argmin(np.abs(t - (t_bad - burn_in_s))))
    k1 = int(np.argmin(np.abs(t - (t_bad + after_s)))) + 1
    v_win = np.asarray(v_true[k0:k1])
    k_bad = int(np.argmin(np.abs(t - t_bad))) - k0
    lmax = np.full(model.n_measurements, float(lambda_other))
    lmax[model.channel_index(channel)] = lambda_bad
    work = Path(tempfile.mkdtemp(prefix="factsdse-mc-build-"))
    cfg = EstimatorConfig.build(model, state_from_voltages(v_win[0]), Q=q, P0=q, R=sigma ** 2, lambda_max=lmax)
    exe = compile_estimator(generate_estimator_c(model, cfg, work))
    seeds = np.arange(seed0, seed0 + n_runs)
    chunks = [(str(exe), model.case.name, model.pmu_set.buses, v_win, k_bad, channel, size, c, sigma)
              for c in np.array_split(seeds, max(1, min(n_runs, 10)))]
    t0 = time.perf_counter()
    results, how = None, "loop"
    if use_dask:
        try:
            from dask.distributed import Client, LocalCluster
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as client:
                results = client.gather(client.map(_mc_chunk, chunks, pure=False))
            how = f"dask LocalCluster ({workers} workers)"
        except (RuntimeError, OSError) as exc:        # cluster could not start (e.g. no __main__ guard)
            log.warning("Dask LocalCluster failed (%s): plain loop", exc)
            results = None
    if results is None:
        results = [_mc_chunk(c) for c in chunks]
    wall = time.perf_counter() - t0
    lam = np.concatenate([r[0] for r in results])
    det = np.concatenate([r[1] for r in results])
    rep = np.concatenate([r[2] for r in results])
    fa = sum(r[3] for r in results)
    steps = sum(r[4] for r in results)
    fa_rate = fa / steps
    i = model.channel_index(channel)
    v = model.v_channels
    return {"q": q, "channel": channel, "size": size, "t_bad": float(t[k0 + k_bad]), "lambda_bad": lambda_bad,
            "lambda_other": lambda_other, "n_runs": n_runs, "window_s": (float(t[k0]), float(t[k1 - 1])),
            "detected": int(det.sum()), "replaced": int(rep.sum()), "detection_rate": float(det.mean()),
            "lambda_mean": float(lam.mean()), "lambda_min": float(lam.min()), "lambda_max": float(lam.max()),
            "false_alarm_rate_channel": float(fa_rate[i]),
            "false_alarm_rate_other_mean": float(np.delete(fa_rate, i).mean()),
            "false_alarm_rate_other_max": float(np.delete(fa_rate, i).max()),
            "false_alarm_worst_channel": model.channels[int(np.argmax(np.where(np.arange(fa_rate.size) == i,
                                                                                -1, fa_rate)))],
            "false_alarm_rate_v_mean": float(fa_rate[v].mean()), "per_channel_false_alarm": fa_rate,
            "lambda_runs": lam,
            "clean_steps_per_channel": steps, "wall_s": wall, "how": how}


def window_check(model, t, v_true, *, q, channel="Ir@69-63", t_bad=20.0, size=0.01, burn_in_s=0.5,
                 seed=1000, sigma=1e-3) -> dict:
    """lambda at the bad datum from a full-length run and from the Monte Carlo window, same noise."""
    k = int(np.argmin(np.abs(t - t_bad)))
    k0 = int(np.argmin(np.abs(t - (t_bad - burn_in_s))))
    z, _ = synthesize_measurements(model, v_true[:k + 1], sigma, seed=seed, bad_data=(BadDatum(channel, k, size),))
    i = model.channel_index(channel)
    kw = dict(alpha=0.8, beta=0.1, Q=q, P0=q, R=sigma ** 2)
    full = TrackingEstimator(model, state_from_voltages(v_true[0]), **kw).run(z)
    win = TrackingEstimator(model, state_from_voltages(v_true[k0]), **kw).run(z[k0:])
    return {"lambda_full": float(full.lam[k, i]), "lambda_window": float(win.lam[-1, i])}


def covariance_check(model, t, v_true, *, q=1e-6, sigma=1e-3, seed=5, every=25) -> dict:
    """Symmetry and the smallest eigenvalue of P along a long run (exact Python estimator)."""
    frames, _ = synthesize_measurements(model, v_true, sigma, seed=seed)
    est = TrackingEstimator(model, state_from_voltages(v_true[0]), alpha=0.8, beta=0.1, P0=q, Q=q, R=sigma ** 2)
    lo, hi, asym = np.inf, 0.0, 0.0
    for k, z in enumerate(frames):
        est.step(z)
        if k % every == 0 or k == len(frames) - 1:
            w = np.linalg.eigvalsh(est.P)
            lo, hi = min(lo, w[0]), max(hi, w[-1])
            asym = max(asym, float(np.abs(est.P - est.P.T).max()))
    return {"steps": len(frames), "min_eig": float(lo), "max_eig": float(hi), "max_asymmetry": asym,
            "checked_every": every}


# ---------------------------------------------------------------------------------- thesis study
def _plot(path, t, series, *, ylabel, title, xlim=None, logy=False):
    from matplotlib.figure import Figure  # no pyplot: the caller's backend stays as it is
    fig = Figure(figsize=(7.5, 3.6), dpi=110)
    ax = fig.subplots()
    for y, label, style in series:
        ax.plot(t, y, style, label=label, lw=1.1, ms=3)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    if logy:
        ax.set_yscale("log")
    if xlim:
        ax.set_xlim(*xlim)
        seen = (t >= xlim[0]) & (t <= xlim[1])
        lo = min(float(np.nanmin(y[seen])) for y, _, _ in series)
        hi = max(float(np.nanmax(y[seen])) for y, _, _ in series)
        pad = 0.08 * (hi - lo) if hi > lo else 1e-3
        ax.set_ylim(lo - pad, hi + pad)
    ax.grid(alpha=0.3)
    if len(series) > 1:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def plot_lambda_runs(path, lam_runs: dict, n_runs: int, threshold: float = 2.0) -> None:
    """lambda of the bad datum in every Monte Carlo run, one series per Q (cf. thesis Fig. 3.9)."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend stays as it is
    fig = Figure(figsize=(7.5, 3.6), dpi=110)
    ax = fig.subplots()
    for (q, lam), mk in zip(lam_runs.items(), ("o", "s", "^")):
        hit = np.mean(np.abs(lam) > threshold)
        ax.plot(np.arange(1, lam.size + 1), lam, mk, ms=2.5,
                label=f"Q = {q:g} I: detected in {100 * hit:.1f} % of runs")
    ax.axhline(threshold, color="k", ls="--", lw=1, label=f"lambda_max = {threshold:g}")
    ax.set_xlabel("Monte Carlo run")
    ax.set_ylabel("normalised innovation lambda (eq. 3.22)")
    ax.set_title(f"bad datum +0.01 pu on Ir@69-63 at t = 20 s: lambda in {n_runs} seeded runs", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def thesis_study(out_dir, *, case="ieee50", n_runs=500, t_end=21.0, workers=2, tune_pairs=None) -> dict:
    """Section 3.4 on ``case`` (a case name or a loaded case; module docstring); writes PNGs,
    returns the numbers (``res["case"]``: the case's name)."""
    from analysis.dynamics.events import load_scenario
    from analysis.estimation.estimator import series_current_magnitude
    from cases.catalog import load_case
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    case = load_case(case) if isinstance(case, str) else case
    t, v, _ = true_trajectory(case, load_scenario("fault-bus7"), t_end=t_end)
    model = MeasurementModel(case, case_placement(case))
    res = {"case": case.name, "n_states": model.n_states, "n_measurements": model.n_measurements, "frames": len(t)}
    kw = dict(sigma=1e-3, seed=1, alpha=0.8, beta=0.1, Q=1e-6, P0=1e-6)
    py = run_estimation(model, t, v, **kw)
    c = run_estimation(model, t, v, engine="c", **kw)
    nb = model.n_states // 2
    fault = (t >= 5.0) & (t < 5.1 + 1e-9)
    i7 = case.bus_index()[7]
    mk = py.mape_k.copy()
    no7 = np.delete(np.arange(nb), i7)
    mk[fault] = mape_k(py.x_true[fault][:, nb + no7], py.x_hat[fault][:, nb + no7])
    res["main"] = {"mape_percent": py.mape, "mae_rad": py.mae, "mape_c": c.mape, "mae_c": c.mae,
                   "max_abs_c_minus_python": float(np.abs(c.x_hat - py.x_hat).max()),
                   "mape_without_bus7_during_fault": float(mk.mean()),
                   "mape_k_peak": float(py.mape_k.max()), "mae_k_peak": float(py.mae_k.max()),
                   "step_ms_python_median": 1e3 * float(np.median(py.step_s)),
                   "step_ms_c_median": 1e3 * float(np.median(c.step_s)),
                   "pre_fault": {"mape_percent": float(py.mape_k[t < 5].mean()),
                                 "mae_rad": float(py.mae_k[t < 5].mean())},
                   "post_6s": {"mape_percent": float(py.mape_k[t > 6].mean()),
                               "mae_rad": float(py.mae_k[t > 6].mean())},
                   "fault_bus7_v_hat_during_fault": [float(py.x_hat[fault, nb + i7].min()),
                                                     float(py.x_hat[fault, nb + i7].max())]}
    # variants: fast mode (H checked every step), bad-data logic on every channel
    fast = run_estimation(model, t, v, engine="c", mode="fast", jacobian_check_every=1, **kw)
    res["fast_check_every_1"] = {"mape_percent": fast.mape, "mae_rad": fast.mae,
                                 "step_ms_c_median": 1e3 * float(np.median(fast.step_s))}
    res["bdd_all_channels"] = {}
    for lm, dv in ((3.0, 0.0), (3.0, 1e-2)):
        r = run_estimation(model, t, v, engine="c", lambda_max=lm, disturbance_variance=dv, **kw)
        res["bdd_all_channels"][f"lambda_max={lm:g}, disturbance_variance={dv:g}"] = {
            "mape_percent": r.mape, "mae_rad": r.mae, "flagged": int(r.flagged.sum()),
            "replaced": int(r.replaced.sum()), "disturbance_steps": int(r.disturbance.sum()),
            "first_disturbance_t": float(t[r.disturbance][0]) if r.disturbance.any() else None,
            "theta7_lambda_at_5.01": float(r.lam[int(np.argmin(np.abs(t - 5.01))), model.channel_index("theta@7")])}
    _plot(out / "est_mape_k.png", t, [(py.mape_k, "MAPE(k)", "-")], ylabel="MAPE(k) (%)", logy=True,
          title=f"{case.name}, fault at bus 7 (5 s): MAPE(k) of the bus-voltage magnitudes (eq. 3.25)")
    _plot(out / "est_mae_k.png", t, [(py.mae_k, "MAE(k)", "-")], ylabel="MAE(k) (rad)", logy=True,
          title=f"{case.name}, fault at bus 7 (5 s): MAE(k) of the bus-voltage angles (eq. 3.27)")
    i6 = case.bus_index()[6]
    for what, col, unit, name in (("angle", i6, "rad", "est_bus6_angle.png"), ("magnitude", nb + i6, "pu",
                                                                           "est_bus6_magnitude.png")):
        _plot(out / name, t, [(py.x_true[:, col], "true (simulation)", "-"),
                              (py.x_hat[:, col], "estimated", "--")],
              ylabel=f"bus 6 voltage {what} ({unit})", title=f"bus 6 voltage {what}: true vs estimated")
        _plot(out / name.replace(".png", "_zoom.png"), t, [(py.x_true[:, col], "true (simulation)", ".-"),
                                                           (py.x_hat[:, col], "estimated", "x--")],
              ylabel=f"bus 6 voltage {what} ({unit})", xlim=(4.9, 5.4),
              title=f"bus 6 voltage {what} around the fault (frames every 10 ms)")
    i_true = series_current_magnitude(model, py.x_true, 63, 66)
    i_hat = series_current_magnitude(model, py.x_hat, 63, 66)
    res["i63_66_max_abs_error_pu"] = float(np.abs(i_hat - i_true).max())
    res["i63_66_mean_abs_error_pu"] = float(np.abs(i_hat - i_true).mean())
    _plot(out / "est_i63_66.png", t, [(i_true, "true |I_63-66| (eq. 3.29 on the true state)", "-"),
                                      (i_hat, "estimated (eq. 3.29 on the estimate)", "--")],
          ylabel="|I_63-66| (pu)", title="control signal |I_63-66|: true vs estimated")
    # Table 3.1
    pairs = tune_pairs or list(dict.fromkeys([(a, b) for a, b, _, _ in THESIS_TABLE_3_1] + list(TUNE_GRID)))
    res["table_3_1"] = tune(model, t, v, pairs, engine="c", **{k: kw[k] for k in ("sigma", "seed", "Q", "P0")})
    # bad datum: lambda terms, Monte Carlo at the thesis's Q and at a Q that detects, window check
    k20 = int(np.argmin(np.abs(t - 20.0)))
    res["rho"] = {}
    for q in (1e-6, 1e-8):
        est = TrackingEstimator(model, py.x_true[0], alpha=0.8, beta=0.1, P0=q, Q=q, R=1e-6)
        frames, _ = synthesize_measurements(model, v[:k20], 1e-3, seed=1)
        est.run(frames)
        res["rho"][q] = rho_of_channel(model, py.x_true[k20], "Ir@69-63", q, p_post=est.P)
    z_bad, _ = synthesize_measurements(model, v, 1e-3, seed=1, bad_data=(BadDatum("Ir@69-63", k20, 0.01),))
    ch = model.channel_index("Ir@69-63")
    _plot(out / "est_bad_datum_ir69_63.png", t, [(z_bad[:, ch], "measured Ir@69-63 (+0.01 pu at 20 s)", "-")],
          ylabel="Ir 69-63 (pu)", title="PMU channel Ir@69-63 with the bad datum", xlim=(19.5, 20.5))
    res["mc"], lam_runs = {}, {}
    for q in (1e-6, 1e-8):
        res["window"] = res.get("window", {})
        res["window"][q] = window_check(model, t, v, q=q)
        mc = bad_datum_monte_carlo(model, t, v, q=q, n_runs=n_runs, workers=workers)
        res["mc"][q] = {k: val for k, val in mc.items() if k not in ("per_channel_false_alarm", "lambda_runs")}
        lam_runs[q] = mc["lambda_runs"]
    plot_lambda_runs(out / "est_bad_datum_lambda_mc.png", lam_runs, n_runs)
    res["covariance"] = covariance_check(model, t, v)
    return res


def main(argv=None) -> int:
    import argparse
    import json
    ap = argparse.ArgumentParser(description="thesis Section 3.4 study on a case (writes PNGs and JSON)")
    ap.add_argument("out", help="directory for the PNGs (docs/img)")
    ap.add_argument("--case", default="ieee50", help="the case studied (default ieee50)")
    ap.add_argument("--runs", type=int, default=500)
    ap.add_argument("--json", help="write the numbers to this file")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    res = thesis_study(args.out, case=args.case, n_runs=args.runs)
    text = json.dumps(res, indent=1, default=float)
    if args.json:
        Path(args.json).write_text(text)
    print(text)  # noqa: T201 -- the study's command-line entry point, not library code
    return 0


if __name__ == "__main__":                                  # pragma: no cover
    raise SystemExit(main())
