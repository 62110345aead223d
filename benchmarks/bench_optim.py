"""Time a 6-plant fixed-order design: reduced plants of order ~16, controller order 4.

Run: python benchmarks/bench_optim.py [--lmi-only]   (prints iterations and time per LMI solve)

By default the LMI sequence starts from the labelled eigenvalue-search warm start
(``warm_start=True``); ``--lmi-only`` runs the region stage from the initial controller by
LMIs alone (slower: each region step is a 6-plant SDP).
"""

import sys
import time

import numpy as np

from optim.controller import Controller
from optim.fixed_order import fixed_order_synthesis, with_output_filter
from optim.lmi import PoleRegion, SynthesisError
from optim.plant import Plant, washout


def _plant(rng, f1, z1, lost, n_extra=10):
    n = 4 + n_extra
    A = np.zeros((n, n))
    for k, (f, z) in enumerate([(f1, z1), (1.2, 0.05)]):
        w = 2 * np.pi * f
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[0, 1], [-w * w, -2 * z * w]]
    A[4:, 4:] = np.diag(-rng.uniform(2.0, 20.0, n_extra))  # well damped rest
    b = np.vstack([[[0], [1.0], [0], [0.6]], 0.2 * rng.standard_normal((n_extra, 1))])
    Cy = np.hstack([[[1.0, 0, 0.2, 0], [0.3, 0, 1.0, 0]], 0.1 * rng.standard_normal((2, n_extra))])
    if lost:
        Cy[0] = 0.0
    C = np.vstack([Cy[:1] if not lost else np.hstack([[[1.0, 0, 0.2, 0]], np.zeros((1, n_extra))]),
                   np.zeros((1, n)), Cy])
    D = np.array([[0, 0], [0, 0.1], [0, 0], [0, 0]])
    return Plant(A, np.hstack([b, b]), C, D)


def main():
    rng = np.random.default_rng(0)
    ops = [(0.30, 0.04), (0.28, 0.01), (0.26, -0.03)]
    plants = [with_output_filter(_plant(rng, f, z, lost), washout(5.0), 1)
              for f, z in ops for lost in (False, True)]
    nk = 4
    K0 = Controller(-np.diag([2.0, 4.0, 6.0, 8.0]), np.ones((nk, 2)), np.zeros((1, nk)),
                    np.zeros((1, 2)))
    warm = "--lmi-only" not in sys.argv[1:]
    t0 = time.perf_counter()
    try:
        K, rep = fixed_order_synthesis(plants, 1, 2, K0, PoleRegion(zeta_min=0.10, alpha=0.05),
                                       max_iter=10, rel_tol=1e-2, warm_start=warm)
    except SynthesisError as exc:
        print(f"design FAILED after {time.perf_counter() - t0:.1f} s: {exc}")
        return 1
    total = time.perf_counter() - t0
    print(f"plants: {len(plants)} of order {plants[0].n_states}; controller order {nk}")
    print(f"total {total:.1f} s; warm start: {'eigenvalue search, ' if warm else 'none'}"
          f"{rep.warm_start_evaluations} evaluations; stage-1 LMI steps {rep.iterations_region}; "
          f"stage-2 LMI steps {rep.iterations_performance}; retries {rep.solver_retries}; "
          f"stop: {rep.stop_reason}")
    print(f"{len(rep.solve_times_s)} LMI solves, Clarabel time per solve (s):",
          ", ".join(f"{t:.2f}" for t in rep.solve_times_s))
    print(f"cvxpy build time per solve (mean) {np.mean(rep.build_times_s):.2f} s")
    print("region measure history:", ", ".join(f"{m:.4f}" for m in rep.slack_history))
    print("gamma history:", ", ".join(f"{g:.4f}" for g in rep.gamma_history))
    print("min damping per plant:", ", ".join(f"{z:.3f}" for z in rep.min_damping))
    print("H-inf per plant:", ", ".join(f"{h:.3f}" for h in rep.hinf), f"gamma {rep.gamma:.3f}")


if __name__ == "__main__":
    raise SystemExit(main())
