"""The whole study on one case, as ``factsdse demo`` runs it: stages in order, a report folder.

Stages (each reported on the terminal as it runs):

1. power flow at every sweep point;
2. open-loop modes over the sweep (the thesis's Table 2.1 analog), eigenvalue
   plane with 5 % / 10 % damping lines, mode-shape compass of the critical mode;
3. the stages of :data:`analysis.studies.stages.STAGES` (signal ranking, controller design,
   estimator, case studies).

``DIR/summary.json`` holds the numbers behind every table (schema in the README).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from analysis.studies.stages import STAGES
from analysis.studies.thesis import THESIS_TABLE_2_1, thesis_mode

__all__ = ["run_demo", "stage_modes", "Progress"]


class Progress:
    def __init__(self, stream=sys.stderr):
        self.stream = stream
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        print(f"[{time.perf_counter() - self.t0:6.1f} s] {msg}", file=self.stream, flush=True)


def stage_modes(case, out: Path, summary: dict, say) -> dict:
    from analysis.smallsignal.linearize import linearize
    from analysis.smallsignal.modal import modal_analysis
    from analysis.steady.operating_point import operating_point
    from analysis.studies.report import compass_plot, eigenvalue_plot, write_csv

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


def _check_thesis_case(case) -> None:
    """The demo is the thesis's study: its sweep raises G93 and G110 and its critical mode is found by
    their mode shape.  Any other grid gets the commands that run the same study on it."""
    from analysis.studies.thesis import SWEPT_MACHINES
    from cases.errors import BadInputError
    buses = {int(b) for b in case.machines["bus"]}
    need = [m for m in SWEPT_MACHINES if int(m[1:]) not in buses]
    if need:
        raise BadInputError(
            f"factsdse demo runs the thesis's study (ieee50-thesis, ieee50): case {case.name!r} has no machine "
            f"at bus(es) {', '.join(m[1:] for m in need)} of the thesis's sweep ({', '.join(SWEPT_MACHINES)}). "
            f"On another grid run the same steps: 'factsdse modes CASE' (its critical mode), 'factsdse signals "
            f"CASE --mode-hz F', 'factsdse design CASE --mode-hz F --ops ...', 'factsdse simulate' and "
            f"'factsdse estimate' (docs/design.md section 6 shows kundur); or --case activsg2000")


def run_demo(case_name: str, out: Path, say=None, *, zeta: float | None = None,
             zeta_lost: float | None = None) -> dict:
    """The whole study on ``case_name`` into the folder ``out`` (module docstring).  ``zeta`` /
    ``zeta_lost``: the TISO LMI design's pole-region damping with both signals / the remote lost
    (default :data:`analysis.studies.thesis.DESIGN_ZETA` and the design's own rule for the lost
    one); ``summary["design_options"]`` records them."""
    from analysis.studies.thesis import DESIGN_ZETA
    from cases.catalog import load_case
    say = say or Progress()
    out = Path(out)
    case = load_case(case_name)              # a bad case name leaves no report folder behind
    _check_thesis_case(case)                 # so does a grid that is not the thesis's
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"case": case.name, "schema": "factsdse-demo-1",
                     "design_options": {"zeta": DESIGN_ZETA if zeta is None else zeta, "zeta_lost": zeta_lost}}
    say(f"case {case.name}: {case.buses.rows} buses, {case.machines.rows} machines")
    results = stage_modes(case, out, summary, say)
    for name, stage in STAGES:
        say(f"stage: {name}")
        stage(case, out, summary, say, results)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    _write_index(out, summary)
    return summary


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
