"""The thesis's case studies (Chapter 4) as runnable tasks, and their metrics.

A *task* is a plain dict (so it can travel to a Dask worker and into a CSV row):
``{"scenario": "fault-bus7", "kind": "C", "noise": 0.001, "noise_type": "white",
"seed": 0, "remote_signal": ..., "controller": path, "conventional": path,
"remote_lost_at": None, "t_end": 20.0}``, optionally ``"case": "ieee50-thesis"``: the case
simulated, overriding the scenario file's ``case`` (the scenario files name ``ieee50``; a study on
another case, e.g. ``factsdse demo ieee50-thesis``, passes its own so the faults are applied to
the case it designed for).  :func:`run_task` turns it into one closed-loop run and a row of metrics:

* ``damping``, ``freq_hz``: the post-fault inter-area oscillation identified by
  the matrix pencil from the G93-G145 rotor-angle difference (``task["monitor"]``
  names another machine; the reference is the slack-bus machine, G145 on ieee50,
  :func:`analysis.steady.devices.reference_machine`), from 1 s after the
  last event to the end (the identified mode nearest the critical mode's
  frequency, within +-35 %);
* ``peak_deg``: the largest deviation of that angle from its pre-fault value;
* ``settling_s``: time after the last event until the deviation stays within
  10 % of its peak;
* ``effort``: RMS of V_sup (pu);
* ``mape_percent``, ``mae_rad``: estimator accuracy (case C), eq. 3.26 and 3.28, and the
  same outside the fault-on frames (``*_fault_off``), where eq. 3.25 divides by ~0 V.
"""
from __future__ import annotations

import json
import logging
import math

import numpy as np

from analysis.smallsignal.identification import oscillation_metrics

__all__ = ["run_task", "critical_frequency", "load_loop_config"]

log = logging.getLogger(__name__)

MONITORED = "G93"        # the thesis's monitored machine; the angle is relative to the slack-bus G145


VSUP_WINDOWS = ("pre", "first_swing", "after", "last5")
VSUP_KEYS = tuple(f"vsup_{m}_{w}" for w in VSUP_WINDOWS for m in ("rms", "peak", "at_limit"))


def vsup_windows(t, vsup, limits, t_events, t_end) -> dict:
    """V_sup RMS, peak and fraction of frames at a limit before the first event (``pre``), over
    the 3 s from it (``first_swing``), from 10 s after the last event (``after``) and over the
    last 5 s (``last5``): the figures that show whether the SDC acts only in the transient."""
    from analysis.control.loop_check import vsup_stats
    t0 = min(t_events) if t_events else 0.0
    t1 = max(t_events) if t_events else 0.0
    out = {}
    for key, win in (("pre", (0.0, t0)), ("first_swing", (t0, t0 + 3.0)), ("after", (t1 + 10.0, t_end + 1e-9)),
                     ("last5", (t_end - 5.0, t_end + 1e-9))):
        st = vsup_stats(t, vsup, limits, win)
        out.update({f"vsup_rms_{key}": st["rms"], f"vsup_peak_{key}": st["peak"],
                    f"vsup_at_limit_{key}": st["at_limit"]})
    return out


def critical_frequency(op) -> tuple[float, float]:
    """(frequency Hz, damping) of the thesis's critical inter-area mode at ``op`` (open loop)."""
    from analysis.smallsignal.linearize import linearize
    from analysis.smallsignal.modal import modal_analysis
    from analysis.studies.thesis import thesis_mode
    m = thesis_mode(modal_analysis(linearize(op)))
    return m.freq_hz, m.damping


def load_loop_config(task: dict):
    from analysis.control.closed_loop import load_controller
    from analysis.control.cosim import LoopConfig
    from analysis.control.spec import LoopSpec
    kind = task["kind"]
    K = None
    meta: dict = {}
    if kind in ("B", "C"):
        K, meta = load_controller(task["controller"])
    elif kind == "D":
        K, meta = load_controller(task["conventional"])
    loop = LoopSpec.from_meta(meta)
    return LoopConfig(kind, K, remote_inputs=tuple(meta.get("remote_inputs", ())),
                      vsup_limits=tuple(task.get("vsup_limits") or loop.vsup_limits),
                      delay_s=float(task.get("delay_s", loop.delay_s)),
                      noise_sigma=float(task.get("noise", 0.001)), noise=task.get("noise_type", "white"),
                      seed=int(task.get("seed", 0)), remote_lost_at=task.get("remote_lost_at"),
                      remote_lost_mode=task.get("remote_lost_mode", "hold"),
                      lambda_max=float(task.get("lambda_max", math.inf)),
                      fast_estimator=bool(task.get("fast_estimator", False)))


def run_task(task: dict, *, keep_run: bool = False):
    """One closed-loop run; returns a row dict (and the run when ``keep_run``).

    Parameters
    ----------
    task : dict
        The task (module docstring): ``scenario``, ``kind`` (A-D), controller paths, noise,
        seed, optional ``case`` (overrides the scenario's case), ``op_mw``, ``t_end``, ``monitor``,
        ``f_target``, ``remote_lost_at``.
    keep_run : bool
        Also return the :class:`~analysis.control.cosim.ClosedLoopRun`.

    Returns
    -------
    dict or (dict, ClosedLoopRun)
        The row (metrics in the module docstring; ``task`` is the task as JSON).
    """
    from analysis.control.cosim import run_closed_loop
    from analysis.dynamics.events import load_scenario
    from analysis.steady.operating_point import operating_point
    from cases.catalog import load_case
    sc = load_scenario(task["scenario"])
    case = load_case(task.get("case") or sc.case)
    op_mw = task.get("op_mw", sc.op_mw)
    cfg = load_loop_config(task)
    op = operating_point(case, op_mw)
    f_target = float(task.get("f_target") or critical_frequency(op)[0])
    t_end = float(task.get("t_end", sc.t_end))
    run = run_closed_loop(op, sc.events, cfg, t_end=t_end)
    tr = run.trajectory
    delta, _ = tr.channel(f"{task.get('monitor', MONITORED)}.delta_rel")
    t_events = [a.t for e in sc.events for a in e.actions()]
    t_last = max(t_events) if t_events else 0.0
    row = {k: task.get(k) for k in ("scenario", "kind", "noise", "noise_type", "seed", "remote_lost_at", "signal")}
    row.update({"op_mw": op_mw, "case": case.name, "f_target_hz": f_target})
    row.update(oscillation_metrics(tr.t, delta, t_last, f_target))
    row["effort"] = float(np.sqrt(np.mean(run.signals["Vsup"] ** 2)))
    row.update(vsup_windows(run.t, run.signals["Vsup"], cfg.vsup_limits, t_events, t_end))
    row["mape_percent"] = float(np.mean(run.mape_k)) if run.mape_k is not None else math.nan
    if run.mape_k is not None:
        # eq. 3.25 divides by the true |V|: at a bolted fault's bus it is ~0 for the fault-on frames
        on = run.meta.get("fault_on_frames")
        keep = ~on if on is not None and on.size == run.mape_k.size else np.ones(run.mape_k.size, bool)
        row["mape_percent_fault_off"] = float(np.mean(run.mape_k[keep]))
        row["mae_rad_fault_off"] = float(np.mean(run.mae_k[keep]))
    row["mae_rad"] = float(np.mean(run.mae_k)) if run.mae_k is not None else math.nan
    row["step_ms_median"] = float(np.median(run.step_ms)) if run.step_ms is not None else math.nan
    row["wall_s"] = run.wall_s
    row["task"] = json.dumps(task, sort_keys=True, default=str)
    return (row, run) if keep_run else row
