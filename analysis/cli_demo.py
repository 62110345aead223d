"""``factsdse demo``: the whole study on the default case, with a report folder.

Stages (each reported on the terminal as it runs):

1. power flow at every sweep point;
2. open-loop modes over the sweep (the thesis's Table 2.1 analog), eigenvalue
   plane with 5 % / 10 % damping lines, mode-shape compass of the critical mode;
3. further stages (signal ranking, controller design, estimator, case studies)
   run when their modules are installed (see ``STAGES``).

``DIR/summary.json`` holds the numbers behind every table (schema in the README).
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from analysis.cli_args import positive_int
from cases.errors import BadInputError

__all__ = ["register", "run_demo", "thesis_mode"]

THESIS_TABLE_2_1 = {1400: (0.0811, 0.285), 1500: (0.0648, 0.279), 1600: (0.0414, 0.272),
                    1700: (0.0116, 0.266), 1800: (-0.0300, 0.260), 1900: (-0.0791, 0.253)}


def thesis_mode(res, band=(0.2, 0.35), area1=("G93", "G110")):
    """The thesis's critical mode: the inter-area mode in ``band`` that swings ``area1``."""
    cands = [m for m in res.modes if m.kind == "inter-area" and band[0] <= m.freq_hz <= band[1]
             and set(area1) & set(m.groups[0] + m.groups[1])]
    if not cands:
        raise ArithmeticError(f"no inter-area mode with {area1} in {band[0]}-{band[1]} Hz")
    return min(cands, key=lambda m: m.damping)


class Progress:
    def __init__(self, stream=sys.stderr):
        self.stream = stream
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        print(f"[{time.perf_counter() - self.t0:6.1f} s] {msg}", file=self.stream, flush=True)


def stage_modes(case, out: Path, summary: dict, say) -> dict:
    from analysis.linearize import linearize
    from analysis.modal import modal_analysis
    from analysis.operating_point import operating_point
    from analysis.report import compass_plot, eigenvalue_plot, write_csv

    ops = [int(p) for p in case.sweep.get("p_mw", [])] or [None]
    rows, eig_sets, results = [], {}, {}
    for p in ops:
        op = operating_point(case, p)
        res = modal_analysis(linearize(op))
        m = thesis_mode(res)
        least = res.critical("inter-area")
        results[p] = (op, res)
        eig_sets[f"2x{p} MW"] = res.eigenvalues
        ref = THESIS_TABLE_2_1.get(p, (float("nan"), float("nan")))
        rows.append({"op_mw": p, "damping": m.damping, "freq_hz": m.freq_hz, "real": m.eigenvalue.real,
                     "imag": m.eigenvalue.imag, "groups": [m.groups[0][:6], m.groups[1][:6]],
                     "least_damped_inter_area": {"damping": least.damping, "freq_hz": least.freq_hz},
                     "thesis_damping": ref[0], "thesis_freq_hz": ref[1],
                     "residual_f": op.f_norm, "residual_g": op.g_norm})
        say(f"modes at 2x{p} MW: critical inter-area {100 * m.damping:.2f} % @ {m.freq_hz:.3f} Hz "
            f"(thesis {100 * ref[0]:.2f} % @ {ref[1]:.3f} Hz)")
    summary["open_loop_modes"] = rows
    write_csv(out / "table_2_1_open_loop.csv",
              ["op_mw", "damping_percent", "freq_hz", "thesis_damping_percent", "thesis_freq_hz"],
              [[r["op_mw"], 100 * r["damping"], r["freq_hz"], 100 * r["thesis_damping"], r["thesis_freq_hz"]]
               for r in rows])
    eigenvalue_plot(out / "eigenvalues_open_loop.png", eig_sets, f"{case.name}: open-loop eigenvalues")
    write_csv(out / "eigenvalues_open_loop.csv", ["op", "real", "imag"],
              [[k, v.real, v.imag] for k, lam in eig_sets.items() for v in lam])
    first = ops[0]
    m = thesis_mode(results[first][1])
    compass_plot(out / "mode_shape.png", m.shape,
                 f"mode shape (speeds), {100 * m.damping:.1f} % @ {m.freq_hz:.3f} Hz, 2x{first} MW")
    write_csv(out / "mode_shape.csv", ["machine", "magnitude", "angle_deg"],
              [[k, abs(v), np.degrees(np.angle(v))] for k, v in m.shape.items()])
    return results


def run_demo(case_name: str, out: Path, say=None) -> dict:
    from cases.catalog import load_case
    say = say or Progress()
    out = Path(out)
    case = load_case(case_name)              # a bad case name leaves no report folder behind
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"case": case.name, "schema": "factsdse-demo-1"}
    say(f"case {case.name}: {case.buses.rows} buses, {case.machines.rows} machines")
    results = stage_modes(case, out, summary, say)
    for name, stage in _later_stages():
        say(f"stage: {name}")
        stage(case, out, summary, say, results)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    _write_index(out, summary)
    return summary


def _later_stages():
    stages = []
    for modname, fname in (("analysis.demo_stages", "STAGES"),):
        try:
            mod = __import__(modname, fromlist=[fname])
        except ImportError:
            continue
        stages.extend(getattr(mod, fname))
    return stages


def _write_index(out: Path, summary: dict) -> None:
    lines = [f"# factsdse report: {summary['case']}", "",
             "## Open-loop critical inter-area mode (thesis Table 2.1 analog)", "",
             "| G93 & G110 | ours | thesis (SSAT) |", "|---|---|---|"]
    for r in summary["open_loop_modes"]:
        lines.append(f"| 2x{r['op_mw']} MW | {100 * r['damping']:.2f} % @ {r['freq_hz']:.3f} Hz | "
                     f"{100 * r['thesis_damping']:.2f} % @ {r['thesis_freq_hz']:.3f} Hz |")
    lines += ["", "![eigenvalues](eigenvalues_open_loop.png)", "", "![mode shape](mode_shape.png)", ""]
    for sec in summary.get("report_sections", []):
        lines += sec
    (out / "index.md").write_text("\n".join(lines) + "\n")


def cmd_demo(args) -> int:
    from analysis.paths import check_output_path
    check_output_path(args.out, "--out", "dir")
    summary = run_demo(args.case, Path(args.out))
    print(f"\nreport written to {args.out}/index.md, numbers in {args.out}/summary.json")
    print(f"{'G93 & G110':>12} {'ours':>22} {'thesis':>22}")
    for r in summary["open_loop_modes"]:
        print(f"{'2x' + str(r['op_mw']):>12} {100 * r['damping']:9.2f} % @ {r['freq_hz']:.3f} Hz "
              f"{100 * r['thesis_damping']:9.2f} % @ {r['thesis_freq_hz']:.3f} Hz")
    for line in summary.get("terminal_lines", []):
        print(line)
    return 0


def cmd_batch(args) -> int:
    from analysis.batch import run_batch
    from analysis.events import load_scenario
    from analysis.paths import check_output_path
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


def register(sub, case_args):
    sp = sub.add_parser("demo", help="the whole study on ieee50 with a report folder")
    sp.add_argument("case", nargs="?", default="ieee50")
    sp.add_argument("--out", default="report", help="report folder (default ./report)")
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
