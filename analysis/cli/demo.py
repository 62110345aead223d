"""``factsdse demo`` (the whole study with a report folder) and ``factsdse batch`` (case studies through Dask)."""
from __future__ import annotations

import math
from pathlib import Path

from analysis.cli.args import bounded_float, positive_int
from analysis.studies.demo import Progress, run_demo
from analysis.studies.thesis import DESIGN_ZETA
from cases.errors import BadInputError

__all__ = ["register", "cmd_demo", "cmd_batch"]

#: ``factsdse demo --case`` names of the large-system study (:mod:`analysis.studies.large_study`).
LARGE_CASES = ("activsg2000",)
#: The demo's default case: ieee50 configured for the thesis's Table 2.1, whose critical mode goes
#: unstable at 2x1800 MW (issue 11; the as-is ``ieee50`` stays selectable).
DEFAULT_CASE = "ieee50-thesis"


def cmd_demo(args) -> int:
    from analysis.cli.paths import check_output_path
    check_output_path(args.out, "--out", "dir")
    case = args.case_name or args.case
    if args.case_name and args.case != DEFAULT_CASE and args.case != args.case_name:
        raise BadInputError(f"give the case once: positional {args.case!r} and --case {args.case_name!r}")
    if case.lower() in LARGE_CASES:
        return _cmd_large(args)
    if args.robust:
        raise BadInputError(f"--robust belongs to the large-system study (--case {'/'.join(LARGE_CASES)}), "
                            f"not to {case!r}")
    if args.t_end is not None or args.n1_screen:
        raise BadInputError(f"--t-end and --n1-screen belong to the large-system study (--case "
                            f"{'/'.join(LARGE_CASES)}), not to {case!r}")
    summary = run_demo(case, Path(args.out), zeta=args.zeta, zeta_lost=args.zeta_lost)
    print(f"\nreport written to {args.out}/index.md, numbers in {args.out}/summary.json")
    print(f"{'G93 & G110':>12} {'ours':>22} {'thesis':>22}")
    for r in summary["open_loop_modes"]:
        print(f"{'2x' + str(r['op_mw']):>12} {100 * r['damping']:9.2f} % @ {r['freq_hz']:.3f} Hz "
              f"{100 * r['thesis_damping']:9.2f} % @ {r['thesis_freq_hz']:.3f} Hz")
    for line in summary.get("terminal_lines", []):
        print(line)
    return 0


def _cmd_large(args) -> int:
    from analysis.studies.large_study import ZETA_TARGET, run_large_demo
    summary = run_large_demo(Path(args.out), t_end=args.t_end, n1_screen=args.n1_screen,
                             zeta=ZETA_TARGET, robust=args.robust, say=Progress())
    print(f"\nreport written to {args.out}/index.md, numbers in {args.out}/summary.json")
    for line in summary["report_lines"]:
        print(line)
    rss = summary["peak_rss"]
    print(f"\npeak RSS {rss['max_mib']:.0f} MiB (process {rss['self_mib']:.0f} MiB, children "
          f"{rss['children_mib']:.0f} MiB); wall {summary['wall_s']:.0f} s")
    return 0


def cmd_batch(args) -> int:
    from analysis.cli.paths import check_output_path
    from analysis.dynamics.events import load_scenario
    from analysis.studies.batch import run_batch
    check_output_path(args.out, "--out", "file")
    for path in (args.controller, args.conventional):
        if path and not Path(path).is_file():
            raise BadInputError(f"controller file {path!r} does not exist")
    scenarios = [s for s in args.scenarios.split(",") if s]
    for sc in scenarios:
        load_scenario(sc)                     # unknown scenario / case / branch: fails before any run
    kinds = list(args.cases)
    bad = [k for k in kinds if k not in "ABCD"]
    if bad:
        raise BadInputError(f"--cases {args.cases!r}: unknown case(s) {bad}; use letters from ABCD")
    if any(k in "BC" for k in kinds) and not args.controller:
        raise BadInputError("cases B and C need --controller (a TISO SDC file from 'factsdse design')")
    if "D" in kinds and not args.conventional:
        raise BadInputError("case D needs --conventional (a conventional SDC file)")
    noises = _number_list(args.noise, "--noise", float, lambda x: math.isfinite(x) and x >= 0)
    seeds = _number_list(args.seeds, "--seeds", int, lambda x: x >= 0)
    tasks = [{"scenario": sc, "kind": k, "controller": args.controller, "conventional": args.conventional,
              "noise": nz, "noise_type": args.noise_type, "seed": seed}
             for sc in scenarios for k in kinds for nz in noises
             for seed in (seeds if k == "C" else [0])]
    out = run_batch(tasks, args.out, scheduler=args.scheduler, n_workers=args.workers, progress=Progress())
    print(f"{len(tasks)} tasks; results in {out}")
    return 0


def _number_list(text: str, what: str, kind, ok) -> list:
    try:
        values = [kind(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or not all(ok(v) for v in values):
        raise BadInputError(f"{what} {text!r}: give comma-separated {'integers' if kind is int else 'numbers'} "
                            f">= 0, e.g. {what} {'0,1,2' if kind is int else '0.001,0.01'}")
    return values


def register(sub):
    sp = sub.add_parser("demo", help=f"the whole study on {DEFAULT_CASE} (or ieee50, or --case activsg2000) "
                                     "with a report folder")
    sp.add_argument("case", nargs="?", default=DEFAULT_CASE,
                    help=f"built-in case (default {DEFAULT_CASE}: the thesis's critical mode, unstable at 2x1800 MW; "
                         "ieee50: the data as shipped)")
    sp.add_argument("--out", default="report", help="report folder (default ./report)")
    sp.add_argument("--case", dest="case_name", metavar="CASE",
                    help=f"the case (as the positional argument); {', '.join(LARGE_CASES)}: the large-system "
                         "study (coordinated SDCs, fault study A/B/C with the PMU-subset estimator)")
    sp.add_argument("--t-end", type=bounded_float(0.01, 100.0),
                    help="large-system study: simulated time of each fault case (s; default the scenario's 21 s)")
    sp.add_argument("--n1-screen", action="store_true",
                    help="large-system study: also run the N-1 screen of the closed loop over every 500 kV line trip "
                         "through Dask (analysis.studies.n1_screen; about 10 min on 2 cores)")
    sp.add_argument("--robust", action="store_true",
                    help="large-system study: also redesign the first SDC as a robust fixed-order LMI controller "
                         "over the base case and 0.95 x load (analysis.studies.large_robust; a few minutes)")
    sp.add_argument("--zeta", type=bounded_float(0.0, 0.9), default=DESIGN_ZETA,
                    help=f"TISO LMI design: damping sought with both signals (default {DESIGN_ZETA:g}, "
                         "as 'factsdse design --zeta')")
    sp.add_argument("--zeta-lost", type=bounded_float(0.0, 0.9),
                    help="TISO LMI design: damping sought with the remote signal lost (default: the design's "
                         "min(zeta, 0.08), as 'factsdse design --zeta-lost')")
    sp.set_defaults(func=cmd_demo)
    sp = sub.add_parser("batch", help="scenarios x cases x noise seeds through Dask, into one CSV")
    sp.add_argument("--scenarios", default="fault-bus7,fault-bus33", help="comma-separated scenario names/files")
    sp.add_argument("--cases", default="ABCD", help="letters of the cases to run (A-D)")
    sp.add_argument("--controller", help="TISO SDC JSON (cases B, C)")
    sp.add_argument("--conventional", help="conventional SDC JSON (case D)")
    sp.add_argument("--noise", default="0.001", help="comma-separated noise sigmas (pu)")
    sp.add_argument("--noise-type", default="white", choices=("white", "pink"))
    sp.add_argument("--seeds", default="0", help="comma-separated seeds for case C")
    sp.add_argument("--scheduler", help="address of an existing Dask scheduler (default: a local cluster)")
    sp.add_argument("--workers", type=positive_int, default=2, help="local cluster worker processes")
    sp.add_argument("--out", default="batch.csv", help="result table (CSV); rerunning skips finished rows")
    sp.set_defaults(func=cmd_batch)
