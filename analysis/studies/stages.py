"""Stages of ``factsdse demo`` after the open-loop modes (see :mod:`analysis.cli.demo`).

Each stage takes ``(case, out, summary, say, results)``, writes its pictures and
CSVs into ``out`` and its numbers into ``summary`` (the schema is in the README):

* ``signals``  -- residue/observability ranking (thesis Table 2.2);
* ``design``   -- conventional SDC (Table 4.1) and the robust TISO SDC with its
  closed-loop modes per operating point, remote signal present and lost
  (Tables 2.3/2.4); designs are cached on disk by a hash of their inputs;
* ``estimator`` -- the tracking estimator on the thesis scenario (Table 3.1,
  Figs. 3.2-3.5, 3.13);
* ``cases``    -- case studies A-D over the thesis's scenarios through the Dask
  batch runner (Figs. 4.1-4.21), with the figures of the two main scenarios.
"""
from __future__ import annotations

import hashlib
import json
import math
import shutil
from pathlib import Path

import numpy as np

from analysis.control.spec import DESIGN, LOOP
from analysis.studies.thesis import (
    ANGLE_SIGNAL,
    CASE_STUDY_SCENARIOS,
    DESIGN_OPS,
    DESIGN_ZETA,
    HOLD_OPS,
    MAIN_SCENARIOS,
    THESIS_TABLE_2_3,
    THESIS_TABLE_2_4_NEW_SIGNAL,
    THESIS_TABLE_4_1_CONVENTIONAL,
)

__all__ = ["STAGES"]

# ------------------------------------------------------------------------ signals
def stage_signals(case, out: Path, summary: dict, say, results) -> None:
    from analysis.smallsignal.signals import rank_signals
    from analysis.steady.operating_point import operating_point
    from analysis.studies.report import write_csv
    from modelgen.outputs import angle_combination
    op = operating_point(case, 1700)
    thesis_angle = angle_combination({93: 1, 110: 1, 137: -1, 140: -1})       # eq. 2.26
    rk = rank_signals(op, extra=[(thesis_angle, "angle", (93, 110, 137, 140))])
    svc_bus = int(case.svcs["bus"][0])
    best_remote = rk.best(local=False, kind="current")
    best_local = rk.best(local=True, kind="current", measured_at=svc_bus)
    rows = []
    for rank, c in enumerate(rk.candidates, 1):
        rows.append([rank, c.name, c.kind, c.local, c.residue.real, c.residue.imag, abs(c.residue),
                     abs(c.observability)])
    write_csv(out / "table_2_2_signals.csv", ["rank", "signal", "kind", "local", "residue_re", "residue_im",
                                              "residue_abs", "observability_abs"], rows)

    # Table 2.2 ranks the thesis's kinds of candidate (currents, angles, frequencies); the active
    # power flows, ranked too since they became the local signal's kind, are left out of its ranks
    thesis_set = [c for c in rk.candidates if c.kind != "power"]

    def entry(name):
        for rank, c in enumerate(thesis_set, 1):
            if c.name == name:
                return {"rank": rank, "residue": [c.residue.real, c.residue.imag],
                        "observability_abs": abs(c.observability), "local": c.local}
        return None
    thesis = ["I63-66", "I61-63", "I1-6", "I44-45", "I44-42", "th93+th110-th137-th140"]
    summary["signals"] = {"op_mw": 1700, "mode": {"freq_hz": rk.mode.freq_hz, "damping": rk.mode.damping},
                          "best_remote": best_remote.name, "best_local_at_svc_bus": best_local.name,
                          "mode_shape_signal": rk.best(local=False, kind="mode-shape").name,
                          "thesis_signals": {n: entry(n) for n in thesis},
                          "top_remote": [c.name for c in thesis_set if not c.local][:8],
                          "best_local_power_at_svc_bus": rk.best(local=True, kind="power",
                                                                  measured_at=svc_bus).name}
    say(f"signals: best remote {best_remote.name}, best local at the SVC bus {best_local.name}; "
        f"thesis I63-66 ranks {summary['signals']['thesis_signals']['I63-66']['rank']}")


# ------------------------------------------------------------------------- design
def _design_key(case, remote, local, zeta) -> str:
    h = hashlib.sha256()
    for t in (case.buses, case.branches, case.machines, case.exciters, case.stabilizers, case.svcs):
        for k in t:
            h.update(np.asarray(t[k]).tobytes())
    root = Path(__file__).resolve().parents[2]
    for pkg in ("analysis", "optim", "modelgen", "cases"):     # every source the design depends on
        for p in sorted((root / pkg).rglob("*.py")):
            h.update(p.relative_to(root).as_posix().encode())
            h.update(p.read_bytes())
    h.update(f"{remote}|{local}|{zeta}|{DESIGN_OPS}|{HOLD_OPS}".encode())
    return h.hexdigest()[:16]


def _cached_design(case, remote, local, zeta, out_json: Path, say, method: str = "lmi",
                   zeta_lost: float | None = None) -> dict:
    """The TISO SDC, from the disk cache when the same inputs were designed before.

    ``method="lmi"`` (the demo's default): the multi-plant fixed-order LMI design
    (:func:`analysis.control.design.design_tiso`, damping ``zeta`` with both signals, ``zeta_lost``
    or its default ``min(zeta, ZETA_LOST_MAX)`` with the remote signal lost); should it fail, the failure is
    reported and the residue-angle TISO (:func:`analysis.control.design.residue_tiso`, verified on
    the full model) is used instead, named as such in the files.  ``"residue"``: the residue-angle TISO directly.
    """
    from analysis.control.design import design_tiso, residue_tiso
    from modelgen.codegen import cache_dir
    from optim.lmi import SynthesisError
    key = _design_key(case, remote, local, f"{zeta}|{method}|v2" + ("" if zeta_lost is None else f"|{zeta_lost}"))
    cached = cache_dir() / "designs" / f"tiso_{key}.json"
    if cached.exists():
        shutil.copy(cached, out_json)
        say(f"design: reusing the cached design {cached.name}")
        return json.loads(cached.read_text())["factsdse"]
    res = None
    if method == "lmi":
        try:
            res = design_tiso(case, DESIGN_OPS, zeta, remote=remote, local=local, out=out_json, zeta_lost=zeta_lost,
                              hold_ops_mw=HOLD_OPS)
        except (SynthesisError, ArithmeticError) as exc:
            say(f"design: LMI synthesis FAILED ({exc}); using the residue-angle TISO")
            reason = str(exc)
    if res is None:
        res = residue_tiso(case, DESIGN_OPS, remote=remote, local=local, out=out_json,
                           reason=reason if method == "lmi" else "residue-angle TISO requested")
    cached.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(out_json, cached)
    meta = json.loads(out_json.read_text())["factsdse"]
    meta["timing"] = res.timing
    say(f"design: {res.signals[0]} + {res.signals[1]}, {res.timing['total_s']:.0f} s")
    return meta


def _followed_mode(op, controller, remote_lost, res, open_mode):
    """The closed-loop mode the open-loop critical mode becomes (root-locus continuation): a
    damping controller may move it out of the thesis's band or mix its shape.
    ``controller``: ``load_controller``'s ``(K, meta)``."""
    from analysis.control.closed_loop import input_delay_of
    from analysis.control.design import closed_loop_critical
    from analysis.control.spec import LoopSpec
    K, meta = controller
    loop = LoopSpec.from_meta(meta)
    return closed_loop_critical(op, K, meta.get("remote_inputs", []), remote_lost, res, open_mode,
                                loop.delay_s, loop.pade_order,
                                input_delay_s=input_delay_of(meta))


def conventional_design(op, signal: str):
    """The demo's conventional SDC (Table 4.1, case D): the residue-angle lead-lag on ``signal``
    at ``op`` for 18 % (:func:`analysis.control.conventional_sdc.tune_conventional_sdc`), with two
    guards for the loop that runs (docs/validation.md section 2).  ``harm``: a target out of
    reach must not end at the gain where another mode reaches zero damping (ieee50-thesis: a
    1.17 Hz local mode, unstable at 2x1700 MW).  ``rolloff_hz``: the TISO's fixed 3 Hz low-pass;
    without it the lead's high-frequency gain makes the sampled loop chatter in bursts after a
    large fault.  ``compensation="lead"``: a lag design (which ``"auto"`` falls back to when the
    lead misses the target) has its largest gain below the mode; on a current magnitude, which
    rectifies, it latched V_sup at its limit after every fault on ieee50 (100 % of the frames
    from 10 s after the fault).  Returns ``(sdc, report)``.

    Parameters
    ----------
    op : OperatingPoint
        The design point (the demo: 2x1800 MW).
    signal : str
        The local signal.
    """
    from analysis.control.conventional_sdc import tune_conventional_sdc
    from analysis.control.design import REFINE_HARM
    return tune_conventional_sdc(op, zeta_target=0.18, signal=signal, accept_best=True, harm=REFINE_HARM,
                                 rolloff_hz=DESIGN.rolloff_hz, compensation="lead")


def stage_design(case, out: Path, summary: dict, say, results) -> None:
    from analysis.control.closed_loop import closed_loop_linear, load_controller, save_controller
    from analysis.smallsignal.linearize import linearize
    from analysis.smallsignal.modal import modal_analysis
    from analysis.steady.operating_point import operating_point
    from analysis.studies.report import eigenvalue_plot, write_csv
    from analysis.studies.thesis import thesis_mode
    sig = summary.get("signals", {})
    remote = sig.get("best_remote", "I63-66")
    local = sig.get("best_local_at_svc_bus", "I44-45")
    from analysis.control.design import REFINE_HARM
    op18 = operating_point(case, 1800)
    sdc, rep = conventional_design(op18, local)
    conv_path = out / "conventional_sdc.json"
    save_controller(sdc.controller(), conv_path, remote_inputs=[], extra={"design": "residue-angle lead-lag"})
    # cases A and D need no TISO: they run even when its design fails below
    summary["controllers"] = {"conventional": str(conv_path)}
    summary["conventional_sdc"] = {"signal": local, "K": sdc.K, "Tw": sdc.Tw, "T1": sdc.T1, "T2": sdc.T2,
                                   "stages": sdc.stages, "op_mw": 1800, "target": rep["target"],
                                   "target_reached": rep["target_reached"],
                                   "harm": REFINE_HARM, "min_em_damping": rep["min_em_damping"],
                                   "rolloff_hz": sdc.rolloff_hz,
                                   "open_loop": {"damping": rep["open_loop_damping"]},
                                   "closed_loop": {"damping": rep["closed_loop_damping"],
                                                   "freq_hz": rep["closed_loop_freq_hz"]},
                                   "thesis_table_4_1": {"damping": THESIS_TABLE_4_1_CONVENTIONAL[0],
                                                        "freq_hz": THESIS_TABLE_4_1_CONVENTIONAL[1]}}
    say(f"conventional SDC on {local}: {100 * rep['closed_loop_damping']:.2f} % at 2x1800 MW "
        f"(thesis 9.64 %)" + ("" if rep["target_reached"] else
                              f"; the {100 * rep['target']:.0f} % target is not reached: best stable design kept"))
    ctrl_path = out / "tiso_sdc.json"
    try:
        # the TISO's local signal: the active power flow at the SVC bus (docs/design.md section 4);
        # the conventional SDC above keeps the thesis's current signal for Table 4.1
        tiso_local = sig.get("best_local_power_at_svc_bus", local)
        opts = summary.get("design_options") or {}
        zeta, zeta_lost = opts.get("zeta", DESIGN_ZETA), opts.get("zeta_lost")
        meta = _cached_design(case, remote, tiso_local, zeta, ctrl_path, say, zeta_lost=zeta_lost)
    except (ArithmeticError, RuntimeError, ValueError) as exc:
        say(f"design FAILED: {exc}")
        summary["tiso_design"] = {"error": str(exc)}
        return
    rows, eig = [], {}
    tiso = load_controller(ctrl_path)
    for mw in DESIGN_OPS + HOLD_OPS:        # HOLD_OPS: beyond the design points, stability checked
        op = operating_point(case, mw)
        open_mode = thesis_mode(modal_analysis(linearize(op)))
        entry = {"op_mw": mw, "open_loop": {"damping": open_mode.damping, "freq_hz": open_mode.freq_hz},
                 "design_point": mw in DESIGN_OPS}
        for lost in (False, True):
            res = modal_analysis(closed_loop_linear(op, ctrl_path, remote_lost=lost))
            m = _followed_mode(op, tiso, lost, res, open_mode)
            em = res.electromechanical()
            key = "remote_lost" if lost else "both_signals"
            entry[key] = {"damping": m.damping, "freq_hz": m.freq_hz,
                          "min_electromechanical_damping": min(x.damping for x in em),
                          "min_inter_area_damping": min((x.damping for x in em if x.kind == "inter-area"),
                                                        default=math.nan),
                          "max_real": float(res.eigenvalues.real.max())}
            if mw == 1800:
                eig[f"closed loop{' (remote lost)' if lost else ''}"] = res.eigenvalues
        th = THESIS_TABLE_2_3.get(mw, (math.nan,) * 3)         # the thesis has no 2x1900 row
        entry["thesis"] = {"no_sdc": th[0], "remote_lost": th[1], "both_signals": th[2]}
        rows.append(entry)
        say(f"closed loop 2x{mw} MW: both {100 * entry['both_signals']['damping']:.2f} %, remote lost "
            f"{100 * entry['remote_lost']['damping']:.2f} % (thesis {100 * th[2]:.2f} / {100 * th[1]:.2f} %)"
            + ("" if mw in DESIGN_OPS else "; not a design point: "
               + ("stable" if max(entry[k]["max_real"] for k in ("both_signals", "remote_lost")) <= 1e-6
                  else "UNSTABLE")))
    eig["open loop"] = results[1800][1].eigenvalues if 1800 in results else None
    eig = {k: v for k, v in eig.items() if v is not None}
    eigenvalue_plot(out / "eigenvalues_closed_loop.png", eig, f"{case.name} 2x1800 MW: open and closed loop")
    write_csv(out / "table_2_3_closed_loop.csv",
              ["op_mw", "open_loop_damping", "remote_lost_damping", "both_damping", "thesis_no_sdc",
               "thesis_remote_lost", "thesis_both"],
              [[r["op_mw"], r["open_loop"]["damping"], r["remote_lost"]["damping"], r["both_signals"]["damping"],
                *THESIS_TABLE_2_3.get(r["op_mw"], ("",) * 3)] for r in rows])
    summary["tiso_design"] = {"controller": ctrl_path.name, "remote": remote, "local": tiso_local,
                              "method": meta.get("design", "LMI fixed-order"),
                              "zeta_min": meta.get("zeta_min"),
                              "zeta_min_remote_lost": meta.get("zeta_min_remote_lost"),
                              "closed_loop": rows, "design_meta": {k: v for k, v in meta.items()
                                                                                  if k != "verification"}}
    summary["controllers"]["tiso"] = str(ctrl_path)
    # the thesis's alternative wide-area signal (sec. 2.7, Table 2.4): same design, angle signal
    angle_path = out / "tiso_sdc_angle_signal.json"
    try:
        _cached_design(case, ANGLE_SIGNAL, tiso_local, zeta, angle_path, say, zeta_lost=zeta_lost)
        rows_a = []
        angle = load_controller(angle_path)
        for mw in DESIGN_OPS:
            op = operating_point(case, mw)
            open_mode = thesis_mode(modal_analysis(linearize(op)))
            both, lost = (_followed_mode(op, angle, x, modal_analysis(
                closed_loop_linear(op, angle_path, remote_lost=x)), open_mode) for x in (False, True))
            rows_a.append({"op_mw": mw, "both_signals": {"damping": both.damping, "freq_hz": both.freq_hz},
                           "remote_lost": {"damping": lost.damping, "freq_hz": lost.freq_hz},
                           "thesis_new_signal": THESIS_TABLE_2_4_NEW_SIGNAL[mw]})
        summary["tiso_angle_signal"] = {"controller": angle_path.name, "remote": ANGLE_SIGNAL, "local": local,
                                        "closed_loop": rows_a}
        summary["controllers"]["tiso_angle"] = str(angle_path)
        say("angle-signal TISO: " + ", ".join(f"2x{r['op_mw']} {100 * r['both_signals']['damping']:.2f} %"
                                             for r in rows_a) + " (thesis Table 2.4: 21.38, 24.52, 16.18 %)")
    except (ArithmeticError, RuntimeError, ValueError) as exc:
        say(f"angle-signal design FAILED: {exc}")
    lines = summary.setdefault("terminal_lines", [])
    lines += ["", f"closed loop, critical mode (TISO: {remote} + {tiso_local}; {summary['tiso_design']['method']})",
              f"{'op':>8} {'both signals':>14} {'remote lost':>12} {'thesis both':>12} {'thesis lost':>12}"]
    lines += [f"{'2x' + str(r['op_mw']):>8} {100 * r['both_signals']['damping']:13.2f}% "
              f"{100 * r['remote_lost']['damping']:11.2f}% {100 * r['thesis']['both_signals']:11.2f}% "
              f"{100 * r['thesis']['remote_lost']:11.2f}%" for r in rows]


# ---------------------------------------------------------------------- estimator
def stage_estimator(case, out: Path, summary: dict, say, results) -> None:
    from analysis.dynamics.events import load_scenario
    from analysis.dynamics.simulate import simulate
    from analysis.estimation.estimator import TrackingEstimator
    from analysis.estimation.metrics import mae, mae_k, mape, mape_k
    from analysis.estimation.pmu import MeasurementModel, case_placement, state_from_voltages, synthesize_measurements
    from analysis.steady.operating_point import operating_point
    from analysis.studies.report import time_plot, write_csv
    sc = load_scenario("fault-bus7")
    op = operating_point(case, sc.op_mw)
    traj = simulate(op, sc, sample_rate=100)
    v = traj.v
    model = MeasurementModel(case, case_placement(case))
    z, _ = synthesize_measurements(model, v, 0.001, seed=0)
    x_true = state_from_voltages(v)
    nb = case.buses.rows
    table = []
    best = None
    t_all = traj.t[1:]
    fault_on = np.zeros(len(t_all), bool)
    for e in sc.events:
        acts = sorted(a.t for a in e.actions())
        if len(acts) >= 2:
            fault_on |= (t_all >= acts[0]) & (t_all < acts[-1] + 0.011)
    keep = ~fault_on
    for k, (alpha, beta) in enumerate(((0.8, 0.1), (0.9, 0.9), (0.5, 0.5), (0.1, 0.1), (0.1, 0.9))):
        # the thesis's best pair with the exact EKF; the other rows of the grid in fast mode
        est = TrackingEstimator(model, x_true[0], alpha=alpha, beta=beta, P0=1e-6, Q=1e-6, R=1e-6, fast=k > 0)
        xh = est.run(z[1:]).x_hat
        vt = np.abs(v[1:])
        row = (alpha, beta, mape(vt, xh[:, nb:]), mae(np.angle(v[1:]), xh[:, :nb]),
               mape(vt[keep], xh[keep, nb:]), mae(np.angle(v[1:])[keep], xh[keep, :nb]), "exact" if k == 0 else "fast")
        table.append(row)
        if best is None:
            best = xh
    thesis_31 = {(0.8, 0.1): (0.0601, 0.0012), (0.9, 0.9): (0.0723, 0.0019), (0.5, 0.5): (0.0994, 0.0059),
                 (0.1, 0.1): (0.7245, 0.0460), (0.1, 0.9): (6.39, 0.1934)}
    write_csv(out / "table_3_1_estimator.csv", ["alpha", "beta", "mape_percent", "mae_rad",
                                                "mape_percent_fault_off", "mae_rad_fault_off", "mode",
                                                "thesis_mape_percent", "thesis_mae_rad"],
              [[*r, *thesis_31[(r[0], r[1])]] for r in table])
    t = traj.t[1:]
    mk, ak = mape_k(np.abs(v[1:]), best[:, nb:]), mae_k(np.angle(v[1:]), best[:, :nb])
    time_plot(out / "mape_k.png", t, {"MAPE(k)": mk}, "MAPE(k) (%)", "estimator: voltage magnitude error (eq. 3.25)")
    time_plot(out / "mae_k.png", t, {"MAE(k)": ak}, "MAE(k) (rad)", "estimator: voltage angle error (eq. 3.27)")
    i6 = case.bus_index()[6]
    time_plot(out / "bus6_angle.png", t, {"true": np.degrees(np.angle(v[1:, i6])),
                                          "estimated": np.degrees(best[:, i6])}, "angle (deg)",
              "bus 6 voltage angle, true and estimated")
    time_plot(out / "bus6_magnitude.png", t, {"true": np.abs(v[1:, i6]), "estimated": best[:, nb + i6]},
              "|V| (pu)", "bus 6 voltage magnitude, true and estimated")
    write_csv(out / "estimator_time_series.csv", ["t", "mape_k", "mae_k", "theta6_true", "theta6_est",
                                                  "v6_true", "v6_est"],
              zip(t, mk, ak, np.angle(v[1:, i6]), best[:, i6], np.abs(v[1:, i6]), best[:, nb + i6]))
    summary["estimator"] = {"scenario": "fault-bus7", "sigma": 0.001, "P0": 1e-6, "Q": 1e-6,
                            "n_states": model.n_states, "n_measurements": model.n_measurements,
                            "fault_on_frames": int(fault_on.sum()),
                            "table_3_1": [{"alpha": a, "beta": b, "mape_percent": m1, "mae_rad": m2,
                                           "mape_percent_fault_off": m3, "mae_rad_fault_off": m4, "mode": mode,
                                           "thesis_mape_percent": thesis_31[(a, b)][0],
                                           "thesis_mae_rad": thesis_31[(a, b)][1]}
                                          for a, b, m1, m2, m3, m4, mode in table]}
    a, b, m1, m2, m3, m4, _ = table[0]
    say(f"estimator (alpha 0.8, beta 0.1): MAPE {m1:.4f} % ({m3:.4f} % outside the {int(fault_on.sum())} "
        f"fault-on frames, where the faulted bus is at ~0 V), MAE {m2:.4f} rad; thesis 0.0601 %, 0.0012 rad")


# -------------------------------------------------------------------------- cases

def case_tasks(controllers: dict, case: str | None = None) -> list[dict]:
    """The case-study tasks; ``case``: the case simulated (overrides the scenario files' ``ieee50``).
    Without a ``tiso`` controller (its design failed) only cases A (no SDC) and D (conventional)."""
    tiso, conv = controllers.get("tiso"), controllers["conventional"]
    base = {"controller": tiso, "conventional": conv, "noise": 0.001, "noise_type": "white", "seed": 0}
    if case is not None:
        base["case"] = case
    tasks = []
    for sc in CASE_STUDY_SCENARIOS:
        for kind in ("ABCD" if tiso else "AD"):
            tasks.append({**base, "scenario": sc, "kind": kind})
    if not tiso:
        return tasks
    for sigma, kind in ((0.01, "white"), (0.05, "white"), (0.01, "pink")):
        tasks.append({**base, "scenario": "fault-bus33", "kind": "C", "noise": sigma, "noise_type": kind})
    tasks.append({**base, "scenario": "fault-bus33", "kind": "C", "remote_lost_at": 6.0})
    tasks.append({**base, "scenario": "fault-bus33", "kind": "B", "remote_lost_at": 6.0})
    if "tiso_angle" in controllers:            # thesis sec. 4.5: the angle signal, sigma = 0.01
        for kind in "BC":
            tasks.append({**base, "controller": controllers["tiso_angle"], "scenario": "fault-bus33",
                          "kind": kind, "noise": 0.01, "signal": ANGLE_SIGNAL})
    return tasks


def stage_cases(case, out: Path, summary: dict, say, results) -> None:
    from analysis.studies.batch import run_batch
    from analysis.studies.case_studies import VSUP_KEYS, run_task
    from analysis.studies.report import stacked_plot, time_plot, write_csv
    ctrls = summary.get("controllers")
    if not ctrls:
        say("case studies skipped: no controller")
        return
    kinds = "ABCD" if ctrls.get("tiso") else "AD"
    if kinds == "AD":
        say("case studies: no TISO SDC (its design failed), so only cases A (no SDC) and D (conventional)")
    csv_path = out / "case_studies.csv"
    tasks = case_tasks(ctrls, case.name)
    run_batch(tasks, csv_path, progress=say)
    import csv
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    summary["case_studies"] = [{k: _num(r[k]) for k in ("scenario", "kind", "op_mw", "noise", "noise_type",
                                                        "remote_lost_at", "damping", "freq_hz", "peak_deg",
                                                        "settling_s", "effort", "mape_percent", "mae_rad",
                                                        "mape_percent_fault_off", "mae_rad_fault_off",
                                                        "signal", "error", *VSUP_KEYS)} for r in rows]
    _vsup_table(summary, out)
    lines = summary.setdefault("terminal_lines", [])
    lines += ["", "case studies: identified post-fault inter-area damping (G93-G145 angle)",
              f"{'scenario':>14} {'noise':>10} {'A':>7} {'B':>7} {'C':>7} {'D':>7}"]
    table: dict = {}
    for r in summary["case_studies"]:
        if r.get("remote_lost_at") is None:
            key = (r["scenario"] + (" (angle)" if r.get("signal") else ""), _noise_label(r))
            table.setdefault(key, {})[r["kind"]] = r["damping"]
    for (sc, nz), d in table.items():
        lines.append(f"{sc:>14} {nz:>10} " + " ".join(_damping_cell(d, k) for k in "ABCD"))
    # figures of the two main scenarios (local runs: the batch keeps rows, not trajectories)
    from analysis.dynamics.simulate import SimulationDivergence
    for sc in MAIN_SCENARIOS:
        runs, failed = {}, {}
        for kind in kinds:
            try:
                row, run = run_task({"scenario": sc, "kind": kind, "case": case.name,
                                     "controller": ctrls.get("tiso"), "conventional": ctrls["conventional"],
                                     "noise": 0.001, "seed": 0}, keep_run=True)
            except SimulationDivergence as exc:       # e.g. loss of synchronism: reported, not drawn
                failed[kind] = str(exc)
                continue
            runs[kind] = run
        for kind, why in failed.items():
            say(f"figures for {sc}: case {kind} not drawn, the simulation failed: {why}")
        summary.setdefault("figures_failed", {})[sc] = failed
        if not runs:
            continue
        tr = next(iter(runs.values())).trajectory
        labels = {"A": "A: no SDC", "B": "B: true signal", "C": "C: estimated signal", "D": "D: conventional"}
        note = f" (failed: {', '.join(failed)})" if failed else ""
        ch = {}
        for name, unit, conv in (("G93.delta_rel", "deg", np.degrees), ("G139.P", "MW", lambda x: x),
                                 ("V44.mag", "pu", lambda x: x)):
            curves = {labels[k]: conv(r.trajectory.channel(name)[0]) for k, r in runs.items()}
            ch[name] = curves
            time_plot(out / f"{sc}_{name.replace('.', '_')}.png", tr.t, curves,
                      f"{name} ({unit})", f"{sc}: {name}, cases A-D{note}")
        with_sdc = [k for k in kinds if k != "A" and k in runs]
        if with_sdc:
            lim = runs[with_sdc[0]].config.vsup_limits
            stacked_plot(out / f"{sc}_vsup.png", runs[with_sdc[0]].t,
                         {labels[k]: runs[k].signals["Vsup"] for k in with_sdc},
                         "V_sup (pu)", f"{sc}: SDC output per case (dashed: limits){note}", limits=lim)
        remote = [n for n in runs["C"].config.remote_inputs][:1] if "C" in runs else []
        if remote:
            n = remote[0]
            time_plot(out / f"{sc}_remote_signal.png", runs["C"].t,
                      {"true": runs["C"].signals[f"{n}.true"], "estimated (before delay)":
                       _undelay(runs["C"].signals[f"{n}.used"], runs["C"].config.delay_s, LOOP.ts)},
                      f"|{n}| (pu)", f"{sc}: wide-area signal, true and estimated")
        write_csv(out / f"{sc}_curves.csv", ["t"] + [f"{name}|{lab}" for name, c in ch.items() for lab in c],
                  zip(tr.t, *[v for c in ch.values() for v in c.values()]))
        say(f"figures for {sc} written")


def _vsup_table(summary: dict, out: Path) -> None:
    """The report's V_sup table: RMS, peak and fraction of frames at a limit per case and window."""
    from analysis.studies.report import write_csv
    rows = sorted((r for r in summary["case_studies"] if r.get("remote_lost_at") is None and r["kind"] != "A"
                   and not r.get("signal") and not r.get("error")),
                  key=lambda r: (r["scenario"], r.get("noise") or 0.0, r.get("noise_type") or "", r["kind"]))
    head = ["scenario", "case", "noise"] + [f"{w} {m}" for w in ("pre-fault", "first swing", "last 5 s")
                                           for m in ("RMS pu", "peak pu", "at limit %")]
    body = []
    for r in rows:
        cells = []
        for w in ("pre", "first_swing", "last5"):
            rms, pk, al = (r.get(f"vsup_{m}_{w}") for m in ("rms", "peak", "at_limit"))
            cells += [f"{rms:.4f}" if isinstance(rms, float) else "-", f"{pk:.3f}" if isinstance(pk, float) else "-",
                      f"{100 * al:.1f}" if isinstance(al, float) else "-"]
        body.append([r["scenario"], r["kind"], _noise_label(r)] + cells)
    write_csv(out / "vsup_table.csv", head, body)
    md = ["## SDC output V_sup per case (is it quiet where the system is at rest?)", "",
          "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    md += ["| " + " | ".join(map(str, b)) + " |" for b in body]
    md += ["", "![V_sup, bus 7 fault](fault-bus7_vsup.png)", "", "![V_sup, bus 33 fault](fault-bus33_vsup.png)", ""]
    summary.setdefault("report_sections", []).append(md)
    lines = summary.setdefault("terminal_lines", [])
    lines += ["", "V_sup per case: RMS pu (at limit %) pre-fault | first swing | last 5 s"]
    lines += [f"{b[0]:>14} {b[1]} {b[2]:>11}  {b[3]} ({b[5]}) | {b[6]} ({b[8]}) | {b[9]} ({b[11]})" for b in body]


def _noise_label(row: dict) -> str:
    """``0.001 white``, or ``-`` for a row whose run failed before its noise was recorded."""
    noise = row.get("noise")
    return f"{noise:g} {row.get('noise_type')}" if isinstance(noise, (int, float)) else "-"


def _damping_cell(row: dict, kind: str) -> str:
    """``row[kind]`` as a percentage, or ``-`` when missing or NaN."""
    z = row.get(kind)
    return f"{100 * z:6.2f}%" if isinstance(z, float) and z == z else f"{'-':>7}"


def _undelay(y: np.ndarray, delay_s: float, ts: float) -> np.ndarray:
    k = int(round(delay_s / ts))
    return np.concatenate([y[k:], np.full(k, np.nan)]) if k else y


def _num(x):
    if x in (None, ""):
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        return x


STAGES = [("signal ranking (Table 2.2)", stage_signals),
          ("controller design (Tables 2.3, 2.4, 4.1)", stage_design),
          ("tracking estimator (Table 3.1, Figs 3.2-3.5)", stage_estimator),
          ("case studies A-D (Figs 4.1-4.21)", stage_cases)]
