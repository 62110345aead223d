"""Per-step time of the generated C estimator on ieee50 (thesis PMU placement), beside Python.

Same frames for every variant: the fault-bus7 simulation (2x1700 MW), white noise sigma =
0.001, P0 = Q = 0.001^2 I, alpha = 0.8, beta = 0.1 (Section 3.4), frames 0 .. T-1.

* C exact (block 64), C exact (one Cholesky of the full S), C fast (frozen gain; the median
  is over the steps that did not refresh), timed inside the driver per step
  (clock_gettime around ``<name>_step``, so file I/O is excluded);
* Python :class:`analysis.estimation.estimator.TrackingEstimator` exact and fast, timed per ``step``.

Targets: exact within the 10 ms PMU frame, fast <= 0.1 ms.  The machine is shared: the load
average is printed.  Run: ``python benchmarks/bench_estimator_c.py [--t-end 6] [--steps 600]``.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from analysis.dynamics.events import load_scenario
from analysis.estimation.codegen import EstimatorConfig, compile_estimator, generate_estimator_c, run_c_estimator
from analysis.estimation.estimator import TrackingEstimator
from analysis.estimation.pmu import MeasurementModel, case_placement, state_from_voltages, synthesize_measurements
from analysis.studies.estimation_study import true_trajectory
from cases.catalog import load_case


def python_times(model, x0, frames, **kw):
    est = TrackingEstimator(model, x0, **kw)
    times, refreshed, xs = [], [], []
    for z in frames:
        t = time.perf_counter()
        r = est.step(z)
        times.append(time.perf_counter() - t)
        refreshed.append(r.refreshed)
        xs.append(r.x_hat)
    return np.array(times), np.array(refreshed), np.array(xs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=6.0, help="simulated seconds (frames at 100/s)")
    ap.add_argument("--python-steps", type=int, default=300, help="frames timed for Python exact")
    args = ap.parse_args()
    case = load_case("ieee50")
    t, v, _ = true_trajectory(case, load_scenario("fault-bus7"), t_end=args.t_end)
    model = MeasurementModel(case, case_placement(case))
    frames, _ = synthesize_measurements(model, v, 1e-3, seed=1)
    x0 = state_from_voltages(v[0])
    kw = dict(alpha=0.8, beta=0.1, P0=1e-6, Q=1e-6, R=1e-6)
    print(f"ieee50, {len(model.pmu_set.buses)} PMUs: n = {model.n_states}, m = {model.n_measurements}, "
          f"nnz(H) = {model.jac_rows.size}; {len(frames)} frames (fault at bus 7, 5.0-5.1 s)")
    print(f"load average {os.getloadavg()}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="factsdse-bench-") as work:
        work = Path(work)
        for label, block in (("C exact (block 64)", 64), ("C exact (full S)", None)):
            d = work / str(block)
            cfg = EstimatorConfig.build(model, x0, block_size=block, jacobian_check_every=1, **kw)
            t0 = time.perf_counter()
            exe = compile_estimator(generate_estimator_c(model, cfg, d))
            build = time.perf_counter() - t0
            ex = run_c_estimator(exe, frames, d, mode="exact")
            rows.append((label, ex.step_us / 1e3, f"(generate + compile {build:.1f} s)"))
            if block == 64:
                fa = run_c_estimator(exe, frames, d, mode="fast")
                fast = fa.step_us[~fa.refreshed] / 1e3
                rows.append(("C fast (frozen K)", fast, f"({fa.refreshed.sum()} refreshes in {len(frames)} steps, "
                             f"H checked every step; mean incl. refreshes {fa.step_us.mean() / 1e3:.3f} ms)"))
                x_c = ex.x_hat
    k = min(args.python_steps, len(frames))
    tp, _, xp = python_times(model, x0, frames[:k], **kw)
    rows.append(("Python exact", tp, f"({k} steps; max |x_C - x_Py| = {np.abs(x_c[:k] - xp).max():.1e})"))
    tf, rf, _ = python_times(model, x0, frames, fast=True, jacobian_check_every=1, **kw)
    rows.append(("Python fast", tf[~rf], f"({rf.sum()} refreshes)"))
    print(f"\n{'variant':22s} {'median ms':>10s} {'p90 ms':>9s}")
    for name, ms, note in rows:
        ms = np.asarray(ms) * (1e3 if name.startswith("Python") else 1.0)
        print(f"{name:22s} {np.median(ms):10.4f} {np.percentile(ms, 90):9.4f}  {note}")
    by = {name: np.asarray(ms) for name, ms, _ in rows}
    c_ex, c_fast = np.median(by["C exact (block 64)"]), np.median(by["C fast (frozen K)"])
    print(f"\ntargets: C exact {c_ex:.3f} ms {'<=' if c_ex <= 10 else '>'} 10 ms frame; "
          f"C fast {c_fast:.4f} ms {'<=' if c_fast <= 0.1 else '>'} 0.1 ms;  Python exact / C exact = "
          f"{np.median(tp) * 1e3 / c_ex:.1f}x")


if __name__ == "__main__":
    main()
