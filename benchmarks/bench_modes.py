"""Benchmark: build + power flow + initialization + linearization + all eigenvalues of ieee50.

Targets (issue "Foundation"): one operating point < 2 s with compiled functions cached on
disk, the six-point sweep < 5 s.  Prints each figure and its ratio to the uncompiled
(CasADi SX virtual machine) baseline measured in the same process.

    python benchmarks/bench_modes.py
"""
from __future__ import annotations

import time

from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.modal import modal_analysis
from analysis.steady.operating_point import operating_point
from cases.catalog import load_case


def one_point(case, op_mw, compiled):
    t = time.perf_counter()
    op = operating_point(case, op_mw, compiled=compiled)
    res = modal_analysis(linearize(op))
    return time.perf_counter() - t, res


def main():
    case = load_case("ieee50")
    ops = [int(p) for p in case.sweep["p_mw"]]
    # warm-up: compiles (or loads from the cache) and builds the CasADi functions once
    t = time.perf_counter()
    one_point(case, 1700, compiled=True)
    print(f"first compiled run (compile or load from cache, build functions): {time.perf_counter() - t:.2f} s")
    base, _ = one_point(case, 1700, compiled=False)
    comp, res = one_point(case, 1700, compiled=True)
    print(f"one point, uncompiled baseline:           {base:.3f} s")
    print(f"one point, compiled (cached library):     {comp:.3f} s  "
          f"(target < 2 s; ratio to baseline {comp / base:.2f})")
    t = time.perf_counter()
    for p in ops:
        one_point(case, p, compiled=False)
    sweep_base = time.perf_counter() - t
    t = time.perf_counter()
    for p in ops:
        one_point(case, p, compiled=True)
    sweep = time.perf_counter() - t
    print(f"six-point sweep, uncompiled baseline:     {sweep_base:.3f} s")
    print(f"six-point sweep, compiled:                {sweep:.3f} s  (target < 5 s; ratio {sweep / sweep_base:.2f})")
    print(f"states: {len(res.state_names)}, oscillatory modes: {len(res.modes)}")


if __name__ == "__main__":
    main()
