"""Time the Newton-Raphson power flow on the IEEE 145-bus case.

Run: ``python benchmarks/bench_powerflow.py [path/to/case145.m]``.  Prints the
time of a full solve (Y build + Newton) from the stored and from a flat start,
and the time per Newton iteration.
"""
from __future__ import annotations

import sys
import timeit

from analysis.steady.powerflow import solve_power_flow
from cases.matpower import read_matpower


def main(path: str = "/work/shared/data/matpower/case145.m", repeat: int = 20) -> None:
    case = read_matpower(path)
    for flat in (False, True):
        res = solve_power_flow(case, flat_start=flat)
        t = min(timeit.repeat(lambda flat=flat: solve_power_flow(case, flat_start=flat), number=1, repeat=repeat))
        print(f"{case.name} {'flat' if flat else 'stored'} start: {res.iterations} iterations, "
              f"{t * 1e3:.2f} ms total, {t * 1e3 / max(res.iterations, 1):.2f} ms/iteration, "
              f"max mismatch {res.max_mismatch:.1e} pu")


if __name__ == "__main__":
    main(*sys.argv[1:2])
