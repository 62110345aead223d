"""Benchmark of the robust TISO design: wall time per stage, per LMI solve and iterations.

Run: ``python benchmarks/bench_design.py [zeta]`` (ieee50, 2x1600/1700/1800 MW).
"""
import sys
import time

from analysis.design import design_tiso
from cases.catalog import load_case

if __name__ == "__main__":
    zeta = float(sys.argv[1]) if len(sys.argv) > 1 else 0.12
    t = time.perf_counter()
    r = design_tiso(load_case("ieee50"), (1600, 1700, 1800), zeta)
    times = r.synthesis["solve_times_s"]
    print(f"signals {r.signals}, stages {r.timing}")
    print(f"LMI solves: {len(times)}, per solve {[round(x, 3) for x in times]}, iterations region "
          f"{r.synthesis['iterations_region']}, stop: {r.synthesis['stop_reason']}")
    print(f"total {time.perf_counter() - t:.1f} s")
