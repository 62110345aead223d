"""The nonlinear check of a damping controller: the co-simulated loop as it runs.

Two runs of :func:`analysis.control.cosim.run_closed_loop` per operating point (both signals, or the
remote signal lost from t = 0), with the sampled controller, its delays and its V_sup limits:

* **case B, small disturbance**: the mechanical torque of the machine that participates most
  in the open-loop critical mode (or its governor's reference, :func:`mechanical_input`) is
  raised by ``pulse_pu`` for 0.1 s at t = 1 s; the damping of
  the critical mode is identified (matrix pencil, :func:`analysis.smallsignal.identification.oscillation_metrics`)
  from the angle difference of the two machines at the ends of its mode shape, to compare with
  the linear claims; V_sup must not reach its limits and must settle;
* **case C, noise only**: PMU noise ``sigma`` on every channel, the tracking estimator (fast
  mode) computing the wide-area signal, no disturbance: V_sup's RMS and the fraction of frames
  at a limit are what a utility sees in steady state.

A row reports both; :func:`analysis.control.design.design_tiso` refuses a controller whose row fails.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from analysis.control.spec import LOOP
from analysis.dynamics.events import InputPulse

__all__ = ["vsup_stats", "nonlinear_check", "mechanical_input"]

log = logging.getLogger(__name__)


def vsup_stats(t: np.ndarray, vsup: np.ndarray, limits: tuple[float, float], window: tuple[float, float]) -> dict:
    """RMS, peak and fraction of frames at a limit of ``vsup`` over ``window`` (s)."""
    m = (t >= window[0]) & (t < window[1])
    v = np.asarray(vsup)[m]
    if not v.size:
        return {"rms": math.nan, "peak": math.nan, "at_limit": math.nan}
    lo, hi = limits
    tol = 1e-3 * max(abs(lo), abs(hi))
    at = np.mean((v >= hi - tol) | (v <= lo + tol))
    return {"rms": float(np.sqrt(np.mean(v ** 2))), "peak": float(np.max(np.abs(v))), "at_limit": float(at)}


def mechanical_input(system, machine: str) -> str:
    """The exogenous input that changes ``machine``'s mechanical power: its own ``Tm`` when no
    governor drives it (a classical machine), else the reference of the governor bound to its
    ``Tm`` port (e.g. ``"GOV1.Pref"``: the pulse then reaches the shaft through the governor).

    Parameters
    ----------
    system : modelgen.system.System
        The built system.
    machine : str
        Machine label.

    Returns
    -------
    str
        The input's global name.

    Raises
    ------
    ValueError
        When neither exists (the pulse of the nonlinear check has no input).
    """
    from modelgen.device import Role
    for _, g in system.groups_of(Role.MACHINE):
        if machine in g.labels:
            target = g.bindings[g.labels.index(machine)].get("Tm")
            break
    else:
        raise ValueError(f"{machine}: not a machine of {system.name}")
    if target in system.u_index:
        return target
    for _, g in system.groups_of(Role.GOVERNOR):
        for lab, bind in zip(g.labels, g.bindings):
            if not any(f"{lab}.{var}" == target for var in g.model.gives.values()):
                continue
            free = {name: t for name, t in bind.items() if t in system.u_index}
            if "Pref" in free:
                return free["Pref"]
            if len(free) == 1:
                return next(iter(free.values()))
    raise ValueError(f"{machine}: no exogenous input reaches its mechanical power ({target!r})")


def nonlinear_check(op, K, remote: list[str], open_crit, *, delay_s: float, ts: float,
                    compute_frames: int, remote_lost: bool, vsup_limits=LOOP.vsup_limits, sigma: float = 0.001,
                    pulse_pu: float = 0.05, t_pulse_run: float = 15.0, t_noise_run: float = 8.0,
                    pmus=None) -> dict:
    """One row of the nonlinear check (module docstring) at ``op``."""
    from analysis.control.cosim import LoopConfig, run_closed_loop
    from analysis.smallsignal.identification import oscillation_metrics
    machine = open_crit.groups[0][0]
    ref = open_crit.groups[1][0]
    common = dict(controller=K, remote_inputs=tuple(remote), vsup_limits=tuple(vsup_limits), delay_s=delay_s,
                  svc=K.output_names[0].split(".")[0], compute_delay_frames=compute_frames,
                  remote_lost_at=0.0 if remote_lost else None, remote_lost_mode="zero", noise_sigma=sigma)
    if pmus is not None:
        common["pmus"] = tuple(pmus)
    pulse_input = mechanical_input(op.system, machine)
    ev = [InputPulse(name=pulse_input, t=1.0, duration=0.1, delta=pulse_pu)]
    run_b = run_closed_loop(op, ev, LoopConfig("B", **common), t_end=t_pulse_run, ts=ts)
    tr = run_b.trajectory
    d1, _ = tr.channel(f"{machine}.delta")
    d2, _ = tr.channel(f"{ref}.delta")
    met = oscillation_metrics(tr.t, d1 - d2, 1.1, open_crit.freq_hz)
    b_all = vsup_stats(run_b.t, run_b.signals["Vsup"], vsup_limits, (0.0, t_pulse_run))
    b_last = vsup_stats(run_b.t, run_b.signals["Vsup"], vsup_limits, (t_pulse_run - 5.0, t_pulse_run))
    run_c = run_closed_loop(op, [], LoopConfig("C", fast_estimator=True, **common), t_end=t_noise_run, ts=ts)
    c_all = vsup_stats(run_c.t, run_c.signals["Vsup"], vsup_limits, (1.0, t_noise_run))
    return {"op_mw": getattr(op, "op_mw", None), "remote_lost": remote_lost,
            "pulse": f"{pulse_input} +{pulse_pu} pu for 0.1 s", "monitored": f"{machine}-{ref}",
            "identified_damping": met["damping"], "identified_freq_hz": met["freq_hz"],
            "b_vsup_peak": b_all["peak"], "b_at_limit": b_all["at_limit"], "b_vsup_rms_last5": b_last["rms"],
            "c_vsup_rms": c_all["rms"], "c_at_limit": c_all["at_limit"], "c_vsup_peak": c_all["peak"],
            "sigma": sigma, "wall_s": run_b.wall_s + run_c.wall_s}
