"""Benchmark of the robust TISO design: wall time per stage, per LMI solve and iterations.

Run: ``python benchmarks/bench_design.py [zeta] [zeta_lost]`` (ieee50, 2x1600/1700/1800 MW).
Target (issue): the whole design -- plants, reduction, synthesis, verification -- under 2 min
on the 2-core machine.  Baseline in the same process: the residue-angle TISO (the LMI
design's start point, verified on the full model the same way), so the ratio shows what the
LMI sequence costs on top of building and verifying plants.
"""
import sys
import time

from analysis.control.design import design_tiso, residue_tiso
from analysis.control.spec import DESIGN
from analysis.studies.thesis import DESIGN_OPS
from cases.catalog import load_case

TARGET_S = 120.0

if __name__ == "__main__":
    zeta = float(sys.argv[1]) if len(sys.argv) > 1 else DESIGN.zeta
    zeta_lost = float(sys.argv[2]) if len(sys.argv) > 2 else None      # None: min(zeta, 0.08)
    case = load_case("ieee50")
    t = time.perf_counter()
    base = residue_tiso(case, DESIGN_OPS)
    t_base = time.perf_counter() - t
    t = time.perf_counter()
    r = design_tiso(case, DESIGN_OPS, zeta, zeta_lost=zeta_lost)
    total = time.perf_counter() - t
    s = r.synthesis
    print(f"signals {r.signals}; stages (s): " + ", ".join(f"{k} {v:.1f}" for k, v in r.timing.items()))
    print(f"LMI solves: {s['n_solves']} ({s['iterations_region']} region steps, "
          f"{s['iterations_performance']} H-inf steps, {s['solver_retries']} retries), "
          f"stop: {s['stop_reason']}")
    print("solver time per solve (s): " + " ".join(f"{x:.2f}" for x in s["solve_times_s"]))
    print("cvxpy build per solve (s): " + " ".join(f"{x:.2f}" for x in s["build_times_s"]))
    print(f"gamma {s['gamma_history'][0]:.4g} -> {s['gamma']:.4g}; controller order "
          f"{s['order_reduction']['synthesised_order']} -> {s['order_reduction']['order']}")
    print(f"total {total:.1f} s = {total / TARGET_S:.2f} x the 120 s target; "
          f"{total / t_base:.1f} x the residue-angle TISO baseline ({t_base:.1f} s)")
