"""Critical clearing time of a bolted fault on ieee50-thesis without any SDC (issue 11, docs/validation.md sec. 2).

    python docs/studies/thesis_fault_cct.py [--case ieee50-thesis] [--bus 33] [--ops 1700,1800]
                                            [--lo 0.02] [--hi 0.12] [--tol 0.005] [--t-end 9]

The thesis clears its bus-33 fault at 2x1800 MW after six cycles (0.1 s, sec. 4.3) and shows the
system first-swing stable.  Our case loses synchronism there in every case A-D (docs/validation.md
section 2).  This study bisects the clearing time at which case A (no SDC: PSSs and the SVC's own
voltage regulator only) stops being first-swing stable, per operating point.  A clearing time is
"stable" when the simulation to ``--t-end`` succeeds and G93's angle to the reference machine
stays below 180 degrees; a run whose Newton iteration fails is counted unstable and its message is
printed; bad input (an unknown case, bus or operating point) ends the run with status 2.  Each
simulation takes 5-15 s.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from analysis.dynamics.events import scenario_from_dict  # noqa: E402
from analysis.dynamics.simulate import simulate  # noqa: E402
from analysis.steady.operating_point import operating_point  # noqa: E402
from cases.catalog import load_case  # noqa: E402
from cases.errors import BadInputError, NumericalFailure  # noqa: E402

MONITOR = "G93.delta_rel"
LIMIT_DEG = 180.0


def first_swing(op, case_name: str, op_mw: int, bus: int, clear_s: float, t_end: float):
    """``(stable, max |angle| in degrees or nan, failure message or "")`` of one clearing time."""
    sc = scenario_from_dict({"name": f"fault-bus{bus}-{clear_s:g}", "case": case_name, "op_mw": op_mw,
                             "t_end": t_end, "events": [{"type": "fault", "bus": bus, "t": 1.0,
                                                         "clear_after_s": clear_s}]})
    try:
        tr = simulate(op, sc.events, t_end=t_end)
    except (NumericalFailure, ArithmeticError, RuntimeError) as exc:      # a divergence, not bad input
        return False, math.nan, str(exc).splitlines()[0][:140]
    d, _ = tr.channel(MONITOR)
    peak = float(np.degrees(np.max(np.abs(d))))
    return peak < LIMIT_DEG, peak, ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="ieee50-thesis")
    ap.add_argument("--bus", type=int, default=33)
    ap.add_argument("--ops", default="1700,1800", help="G93/G110 MW each, comma-separated")
    ap.add_argument("--lo", type=float, default=0.02, help="clearing time (s) expected stable")
    ap.add_argument("--hi", type=float, default=0.12, help="clearing time (s) expected unstable")
    ap.add_argument("--tol", type=float, default=0.005, help="bisection stops at this width (s)")
    ap.add_argument("--t-end", type=float, default=9.0, help="simulated time (s); the fault is at 1 s")
    a = ap.parse_args(argv)
    if not 0 < a.lo < a.hi or a.tol <= 0 or a.t_end <= 2.0:
        ap.error("need 0 < --lo < --hi, --tol > 0 and --t-end > 2 s")
    try:
        ops = [int(v) for v in a.ops.split(",")]
    except ValueError:
        ap.error(f"--ops {a.ops!r}: give integers, e.g. 1700,1800")
    try:
        return _bisect(a, ops)
    except BadInputError as exc:                 # a case, bus or operating point that is not there
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _bisect(a, ops) -> int:
    case = load_case(a.case)
    print(f"{a.case}: bolted fault at bus {a.bus}, case A (no SDC); stable = the run succeeds and "
          f"|{MONITOR}| < {LIMIT_DEG:g} deg over {a.t_end:g} s")
    for op_mw in ops:
        op = operating_point(case, op_mw)
        ends = {}
        for t in (a.lo, a.hi):
            ends[t] = first_swing(op, a.case, op_mw, a.bus, t, a.t_end)
            print(f"  2x{op_mw} MW, clearing {t:.4f} s: " + _row(ends[t]), flush=True)
        if not ends[a.lo][0] or ends[a.hi][0]:
            print(f"  2x{op_mw} MW: the critical clearing time is not inside [{a.lo:g}, {a.hi:g}] s")
            continue
        lo, hi = a.lo, a.hi
        while hi - lo > a.tol:
            mid = 0.5 * (lo + hi)
            r = first_swing(op, a.case, op_mw, a.bus, mid, a.t_end)
            print(f"  2x{op_mw} MW, clearing {mid:.4f} s: " + _row(r), flush=True)
            lo, hi = (mid, hi) if r[0] else (lo, mid)
        print(f"  2x{op_mw} MW: critical clearing time in [{lo:.4f}, {hi:.4f}] s (the thesis's fault: 0.1 s)")
    return 0


def _row(r) -> str:
    stable, peak, msg = r
    return ("stable" if stable else "UNSTABLE") + (f", max angle {peak:.0f} deg" if math.isfinite(peak) else "") \
        + (f" ({msg})" if msg else "")


if __name__ == "__main__":
    sys.exit(main())
