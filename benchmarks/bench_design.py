"""Benchmark of the robust TISO design: wall time per stage, per LMI solve and iterations.

Run: ``python benchmarks/bench_design.py [zeta] [zeta_lost] [--case ieee50-thesis] [--runs N]``
(default ieee50, 2x1600/1700/1800 MW; ieee50-thesis also holds 2x1900 MW, as the demo does; the
median over ``--runs`` designs is printed, each run's figure beside it).
Target (issue): the whole design -- plants, reduction, synthesis, verification -- under 2 min
on the 2-core machine.  Baseline in the same process: the residue-angle TISO (the LMI
design's start point, verified on the full model the same way), so the ratio shows what the
LMI sequence costs on top of building and verifying plants.
"""
import argparse
import statistics
import time

from analysis.control.design import design_tiso, residue_tiso
from analysis.control.spec import DESIGN
from analysis.studies.thesis import DESIGN_OPS, HOLD_OPS
from cases.catalog import load_case

TARGET_S = 120.0

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("zeta", nargs="?", type=float, default=DESIGN.zeta)
    ap.add_argument("zeta_lost", nargs="?", type=float, default=None)      # None: min(zeta, 0.08)
    ap.add_argument("--case", default="ieee50")
    ap.add_argument("--runs", type=int, default=1)
    a = ap.parse_args()
    case = load_case(a.case)
    hold = HOLD_OPS if a.case == "ieee50-thesis" else ()
    t = time.perf_counter()
    try:
        residue_tiso(case, DESIGN_OPS)
        base_note = ""
    except ArithmeticError as exc:     # ieee50-thesis: the lead-lags alone are unstable there
        base_note = f", timed up to its failed verification: {exc}"
    t_base = time.perf_counter() - t
    totals = []
    for k in range(a.runs):
        t = time.perf_counter()
        r = design_tiso(case, DESIGN_OPS, a.zeta, zeta_lost=a.zeta_lost, hold_ops_mw=hold)
        totals.append(time.perf_counter() - t)
        s = r.synthesis
        print(f"run {k + 1}: {totals[-1]:.1f} s; method {s['method']}; stages (s): "
              + ", ".join(f"{key} {v:.1f}" for key, v in r.timing.items()))
    print(f"{a.case}: signals {r.signals}")
    print(f"LMI solves: {s['n_solves']} ({s['iterations_region']} region steps, "
          f"{s['iterations_performance']} H-inf steps, {s['solver_retries']} retries), "
          f"stop: {s['stop_reason']}" + (f"; LMI error: {s['lmi_error']}" if s["lmi_error"] else ""))
    if s["refinement"]:
        print(f"refinement: {s['refinement']['iterations']} iterations, {s['refinement']['seconds']:.1f} s")
    print("solver time per solve (s): " + " ".join(f"{x:.2f}" for x in s["solve_times_s"]))
    print("cvxpy build per solve (s): " + " ".join(f"{x:.2f}" for x in s["build_times_s"]))
    if s["gamma_history"]:
        print(f"gamma {s['gamma_history'][0]:.4g} -> {s['gamma']:.4g}")
    print(f"controller order {s['order_reduction']['synthesised_order']} -> {s['order_reduction']['order']}")
    total = statistics.median(totals)
    print(f"total: median {total:.1f} s over {len(totals)} run(s) ("
          + " / ".join(f"{x:.1f}" for x in totals) + f") = {total / TARGET_S:.2f} x the 120 s target; "
          f"{total / t_base:.1f} x the residue-angle TISO baseline ({t_base:.1f} s{base_note})")
