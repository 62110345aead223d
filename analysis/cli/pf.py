"""``factsdse pf``: Newton-Raphson power flow of a case (at one sweep point with ``--op``)."""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from analysis.cli.common import add_case_args, check_op, load_case_arg

__all__ = ["register", "cmd_pf"]


def cmd_pf(args) -> int:
    from analysis.steady.operating_point import dispatch_sweep
    from analysis.steady.powerflow import solve_power_flow
    case = load_case_arg(args)
    if check_op(args, case) is not None:
        case, _ = dispatch_sweep(case, args.op)
    t = time.perf_counter()
    pf = solve_power_flow(case)
    wall = time.perf_counter() - t
    b = case.buses
    if args.json:
        print(json.dumps({"case": case.name, "iterations": pf.iterations, "max_mismatch": pf.max_mismatch,
                          "wall_s": wall,
                          "buses": [{"bus": int(n), "v": float(abs(v)), "angle_deg": float(np.degrees(np.angle(v))),
                                     "p_gen": float(s.real), "q_gen": float(s.imag)}
                                    for n, v, s in zip(b["number"], pf.v, pf.s_gen)]}))
        return 0
    print(f"{case.name}: Newton-Raphson converged in {pf.iterations} iterations, "
          f"max mismatch {pf.max_mismatch:.2e} pu ({wall * 1e3:.1f} ms)")
    print(f"{'bus':>5} {'|V| pu':>8} {'angle deg':>10} {'P gen pu':>9} {'Q gen pu':>9}")
    for n, v, s, k in zip(b["number"], pf.v, pf.s_gen, b["kind"]):
        if args.all_buses or k != 3:
            print(f"{int(n):5d} {abs(v):8.4f} {np.degrees(np.angle(v)):10.3f} {s.real:9.3f} {s.imag:9.3f}")
    return 0



def register(sub) -> None:
    sp = sub.add_parser("pf", help="power flow")
    add_case_args(sp)
    sp.add_argument("--all-buses", action="store_true", help="list PQ buses too")
    sp.add_argument("--all-classical", action="store_true", help=argparse.SUPPRESS)
    sp.set_defaults(func=cmd_pf)
