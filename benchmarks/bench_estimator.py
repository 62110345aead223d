"""Per-step time of the tracking estimator on ieee50 with the thesis's PMU placement.

Compares, on the same frames in the same run:

* ``exact``: :class:`analysis.estimation.estimator.TrackingEstimator` (block-sequential, default block 64);
* ``batch``: the same with ``block_size=None`` (one Cholesky of the full m x m S);
* ``filterpy``: ``filterpy.kalman.ExtendedKalmanFilter`` with F = alpha(1+beta) I, B = I and the
  Holt offset g (eq. 3.3) as control input, H and h from the same CasADi functions;
* ``fast``: the frozen-gain mode.

Floors: the flop count of each dense covariance update divided by the dgemm rate measured
here (a 1000 x 1000 product, the best case for the BLAS).  The machine is shared, so the
load average is printed with the figures.

Run: ``python benchmarks/bench_estimator.py [--steps 300]``.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from analysis.estimation.estimator import TrackingEstimator
from analysis.estimation.pmu import MeasurementModel, case_placement, state_from_voltages, synthesize_measurements
from analysis.steady.powerflow import solve_power_flow
from cases.catalog import load_case

ALPHA, BETA, SIGMA = 0.8, 0.1, 1e-3


def dgemm_rate(size: int = 1000, repeats: int = 7) -> float:
    """Best observed dgemm rate (flop/s) for a size x size product."""
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((size, size)), rng.standard_normal((size, size))
    a @ b
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t)
    return 2.0 * size ** 3 / best


def flops_block(n: int, m: int, block: int) -> float:
    """potrf + trsm + gemm downdate of the block-sequential update."""
    sizes = [min(block, m - r) for r in range(0, m, block)]
    return sum(mb ** 3 / 3 + mb * mb * n + 2.0 * n * n * mb for mb in sizes)


def flops_filterpy(n: int, m: int) -> float:
    """filterpy's dense update: P H^T, H P H^T, inv(S), K, I - KH, Joseph form."""
    return (2 * n * n * m + 2 * n * m * m + 2 * m ** 3 + 2 * n * m * m + 2 * n * n * m
            + 4 * n ** 3 + 2 * n * m * m + 2 * n * n * m)


def trajectory(v: np.ndarray, steps: int, dt: float = 0.01) -> np.ndarray:
    t = np.arange(steps)[:, None] * dt
    phase = np.linspace(0, np.pi, v.size)[None, :]
    return v[None, :] * (1 + 0.01 * np.sin(2 * np.pi * 0.6 * t + phase)) \
        * np.exp(1j * 0.05 * np.sin(2 * np.pi * 0.6 * t - phase))


def time_estimator(est: TrackingEstimator, frames: np.ndarray):
    times, refreshed, xs = [], [], []
    for z in frames:
        t = time.perf_counter()
        r = est.step(z)
        times.append(time.perf_counter() - t)
        refreshed.append(r.refreshed)
        xs.append(est.x.copy())
    return np.array(times), np.array(refreshed), np.array(xs)


def time_filterpy(model: MeasurementModel, x0, frames, P0, Q, R):
    n, m = model.n_states, model.n_measurements
    fp = ExtendedKalmanFilter(dim_x=n, dim_z=m)
    fp.x, fp.P = x0[:, None].copy(), P0 * np.eye(n)
    fp.F, fp.B, fp.Q, fp.R = ALPHA * (1 + BETA) * np.eye(n), np.eye(n), Q * np.eye(n), R * np.eye(m)
    xt_prev, a_prev, b_prev = x0.copy(), x0.copy(), np.zeros(n)
    jac = lambda s: model.H_dense(s.ravel())                                        # noqa: E731
    hx = lambda s: model.h(s.ravel())[:, None]                                      # noqa: E731
    times, xs = [], []
    for z in frames:
        t = time.perf_counter()
        x_hat = fp.x.ravel()
        g = (1 + BETA) * (1 - ALPHA) * xt_prev - BETA * a_prev + (1 - BETA) * b_prev   # (3.3)
        a = ALPHA * x_hat + (1 - ALPHA) * xt_prev                                      # (3.4)
        b_prev = BETA * (a - a_prev) + (1 - BETA) * b_prev                             # (3.5)
        a_prev = a
        fp.predict(u=g[:, None])
        xt_prev = fp.x.ravel().copy()
        fp.update(z[:, None], HJacobian=jac, Hx=hx)
        times.append(time.perf_counter() - t)
        xs.append(fp.x.ravel().copy())
    return np.array(times), np.array(xs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--filterpy-steps", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    case = load_case("ieee50")
    v = solve_power_flow(case).v
    model = MeasurementModel(case, case_placement(case))
    n, m = model.n_states, model.n_measurements
    frames, _ = synthesize_measurements(model, trajectory(v, args.steps), SIGMA, seed=args.seed)
    x0 = state_from_voltages(v)
    P0 = Q = R = SIGMA ** 2                       # Section 3.4: P0 = Q = 0.001^2 I, sigma = 0.001
    print(f"ieee50, thesis placement: {len(model.pmu_set.buses)} PMUs, n_states = {n}, "
          f"n_measurements = {m} ({2 * len(model.pmu_set.buses)} voltage + {2 * model.n_currents} current)"
          f", nnz(H) = {model.jac_rows.size}")
    print(f"load average {os.getloadavg()}, OPENBLAS_NUM_THREADS = "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    rate = dgemm_rate()
    print(f"dgemm rate (1000^3, best of 7): {rate / 1e9:.1f} GFLOP/s")

    kw = dict(alpha=ALPHA, beta=BETA, P0=P0, Q=Q, R=R)
    rows = []
    t_ex, _, x_ex = time_estimator(TrackingEstimator(model, x0, **kw), frames)
    rows.append(("exact (block 64)", t_ex, flops_block(n, m, 64)))
    t_b, _, x_b = time_estimator(TrackingEstimator(model, x0, block_size=None, **kw), frames)
    rows.append(("exact (batch S)", t_b, flops_block(n, m, m)))
    k_fp = min(args.filterpy_steps, args.steps)
    t_fp, x_fp = time_filterpy(model, x0, frames[:k_fp], P0, Q, R)
    rows.append(("filterpy EKF", t_fp, flops_filterpy(n, m)))
    t_f, refr, x_f = time_estimator(TrackingEstimator(model, x0, fast=True, refresh_every=100, **kw),
                                    frames)
    print(f"\n{'variant':18s} {'median ms':>10s} {'flops':>9s} {'floor ms':>9s} {'x floor':>8s}")
    for name, t, fl in rows:
        floor = fl / rate
        print(f"{name:18s} {np.median(t) * 1e3:10.3f} {fl / 1e6:8.1f}M {floor * 1e3:9.3f} "
              f"{np.median(t) / floor:8.2f}")
    fast_steps = t_f[~refr]
    fl_fast = 2.0 * n * m
    print(f"{'fast (frozen K)':18s} {np.median(fast_steps) * 1e3:10.4f} {fl_fast / 1e6:8.2f}M "
          f"{fl_fast / rate * 1e3:9.4f} {np.median(fast_steps) / (fl_fast / rate):8.1f}"
          f"   ({refr.sum()} refreshes in {args.steps} steps; mean incl. refreshes "
          f"{t_f.mean() * 1e3:.3f} ms)")
    print(f"\nfilterpy / exact(block) median: {np.median(t_fp) / np.median(t_ex):.1f}x;  "
          f"filterpy / exact(batch): {np.median(t_fp) / np.median(t_b):.1f}x;  "
          f"exact / fast: {np.median(t_ex) / np.median(fast_steps):.0f}x")
    print(f"agreement over {k_fp} steps: max|x_block - x_filterpy| = "
          f"{np.abs(x_ex[:k_fp] - x_fp).max():.2e}, max|x_batch - x_filterpy| = "
          f"{np.abs(x_b[:k_fp] - x_fp).max():.2e}")
    x_true = state_from_voltages(trajectory(v, args.steps))
    for name, xs in (("exact", x_ex), ("fast", x_f)):
        e = np.abs(xs - x_true)
        print(f"{name:5s}: MAE(theta) = {e[:, :n // 2].mean():.2e} rad, "
              f"MAPE(V) = {100 * (e[:, n // 2:] / x_true[:, n // 2:]).mean():.4f} %")


if __name__ == "__main__":
    main()
