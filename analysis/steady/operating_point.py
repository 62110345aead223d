"""Operating points: dispatch, power flow and initialization of every device.

:func:`initialize` turns a power-flow solution into the equilibrium ``(z0, u0)``
of a :class:`~modelgen.system.System`: machines from their terminal voltage and
generation, exciters and governors from the field voltage and torque the machines
need, stabilizers at rest, SVCs at the susceptance the power flow implies, loads as
the impedances that draw the power-flow load at the power-flow voltage -- each through
its model's one ``initialize(p, ctx)`` (:mod:`modelgen.initialize`).  The residual norms
``||f||_inf`` and ``||g||_inf`` at the result are reported, never hidden.

:func:`operating_point` runs the whole chain for one dispatch of a case, e.g.
the thesis's stress sweep (G93 and G110 raised together, the slack taking the
balance) described by the case's ``[sweep]`` table.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from analysis.steady.powerflow import PowerFlowResult, solve_power_flow
from cases.errors import BadInputError, CaseDataError, NumericalFailure
from cases.model import Case
from modelgen.build import build_system
from modelgen.initialize import initialize_devices
from modelgen.system import System

__all__ = ["OperatingPoint", "initialize", "dispatch_sweep", "op_mw_range", "check_op_mw", "operating_point",
           "InitializationError"]

log = logging.getLogger(__name__)


class InitializationError(NumericalFailure):
    """The initialized state is not an equilibrium (residual above tolerance)."""


@dataclass
class OperatingPoint:
    """Equilibrium of a system: ``z0``, ``u0`` and the residual norms found there."""

    case: Case
    system: System
    power_flow: PowerFlowResult
    z0: np.ndarray
    u0: np.ndarray
    f_norm: float
    g_norm: float
    label: str = ""
    notes: list[str] = field(default_factory=list)

    def value(self, name: str) -> float:
        s = self.system
        return float(self.z0[s.z_index[name]] if name in s.z_index else self.u0[s.u_index[name]])


def initialize(system: System, case: Case, pf: PowerFlowResult, tol: float = 1e-8,
               check: bool = True) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Equilibrium ``(z0, u0, ||f||_inf, ||g||_inf)`` from a power-flow solution.

    Every device is initialized through the one device contract, in role order
    (:func:`modelgen.initialize.initialize_devices`: machines from their terminal voltage
    and generation, then sources and loads, exciters and governors from what the machines
    need, stabilizers, FACTS devices, controllers).  Raises :class:`InitializationError`
    when a residual norm exceeds ``tol`` (with the worst equation named) and ``check`` is true.
    """
    b = case.buses
    z, u = initialize_devices(system, pf.v, pf.s_gen, b["p_load"] + 1j * b["q_load"], pf.s_bus)
    R = system.residual(z, u)
    diff = system.mass != 0
    f_norm = float(np.max(np.abs(R[diff]), initial=0.0))
    g_norm = float(np.max(np.abs(R[~diff]), initial=0.0))
    if check and max(f_norm, g_norm) > tol:
        worst = int(np.argmax(np.abs(R)))
        raise InitializationError(f"{case.name}: initialization is not an equilibrium: ||f|| = {f_norm:.3g}, "
                                  f"||g|| = {g_norm:.3g}; worst equation {system.z_names[worst]} "
                                  f"(residual {R[worst]:.3g})")
    return z, u, f_norm, g_norm


def op_mw_range(case: Case) -> tuple[float, float]:
    """Feasible operating points ``(lo, hi)`` in MW per swept machine, ``lo < op_mw <= hi``.

    ``lo = 0``.  Without a rating rule a swept machine may not exceed ``max_loading`` times
    its MVA base, so ``hi`` is the smallest such rating of the swept machines.  With
    ``rating_rule = "scale_mva_base"`` the ratings follow ``op_mw``, and the bound is the
    system's: the swept machines together cannot supply more than the case's whole load
    (the slack would have to absorb the excess), ``hi = sum(P_load) / n_swept``.
    """
    sweep = dict(case.sweep)
    if not sweep:
        raise BadInputError(f"case {case.name!r} defines no operating-point sweep ([sweep] in case.toml); "
                            f"--op applies only to cases that do")
    machines = [int(b) for b in sweep["machines"]]
    if sweep.get("rating_rule") == "scale_mva_base":
        return 0.0, float(np.sum(case.buses["p_load"])) * case.base_mva / len(machines)
    max_loading = float(sweep.get("max_loading", 1.0))
    mpos = {int(b): i for i, b in enumerate(case.machines["bus"])}
    missing = [b for b in machines if b not in mpos]
    if missing:
        raise CaseDataError(f"{case.source}: [sweep] machines {missing} have no row in the machine table")
    return 0.0, min(max_loading * float(case.machines["mva_base"][mpos[b]]) for b in machines)


def check_op_mw(case: Case, op_mw, name: str = "op_mw") -> float:
    """``op_mw`` as a float, or :class:`BadInputError` naming ``name`` when it is not a finite
    number in the feasible range :func:`op_mw_range` of ``case``."""
    lo, hi = op_mw_range(case)
    try:
        value = float(op_mw)
    except (TypeError, ValueError):
        raise BadInputError(f"{name} = {op_mw!r}: not a number (MW per swept machine)") from None
    if not (math.isfinite(value) and lo < value <= hi):
        raise BadInputError(f"{name} = {op_mw!r} MW per swept machine of case {case.name}: must be a finite "
                            f"number in ({lo:g}, {hi:.6g}] MW")
    p_mw = [float(p) for p in dict(case.sweep).get("p_mw", [])]
    if p_mw and not min(p_mw) <= value <= max(p_mw):
        log.warning("%s = %g MW lies outside the studied sweep %g..%g MW of case %s", name, value,
                    min(p_mw), max(p_mw), case.name)
    return value


def dispatch_sweep(case: Case, op_mw: float) -> tuple[Case, list[str]]:
    """The case at one point of its ``[sweep]``: each swept machine at ``op_mw`` MW.

    The slack bus takes the balance in the power flow.  With
    ``rating_rule = "scale_mva_base"`` a swept machine whose power would exceed
    ``max_loading`` times its MVA base gets its MVA base raised to
    ``P / max_loading`` (per-unit data on the machine base kept).
    Returns the new case and notes on what was changed.
    """
    op_mw = check_op_mw(case, op_mw)
    sweep = dict(case.sweep)
    machines = [int(b) for b in sweep["machines"]]
    notes = []
    buses = case.buses
    pos = case.bus_index()
    p_gen = buses["p_gen"].copy()
    for b in machines:
        if b not in pos:
            raise CaseDataError(f"{case.source}: [sweep] machine bus {b} does not exist in case {case.name}")
        p_gen[pos[b]] = op_mw / case.base_mva
    new_buses = buses.replace(p_gen=p_gen)
    machines_tab = case.machines
    if sweep.get("rating_rule") == "scale_mva_base":
        max_loading = float(sweep.get("max_loading", 1.0))
        mva = machines_tab["mva_base"].copy()
        mpos = {int(b): i for i, b in enumerate(machines_tab["bus"])}
        for b in machines:
            i = mpos[b]
            if op_mw > max_loading * mva[i]:
                new = op_mw / max_loading
                notes.append(f"G{b}: MVA base {mva[i]:g} -> {new:g} (P = {op_mw:g} MW > "
                             f"{max_loading:g} x rating)")
                mva[i] = new
        machines_tab = machines_tab.replace(mva_base=mva)
    return case.replace(buses=new_buses, machines=machines_tab, name=f"{case.name}@{op_mw:g}"), notes


def operating_point(case: Case, op_mw: float | None = None, *, all_classical: bool = False,
                    include_svc: bool = True, tol: float = 1e-8, system_kwargs=None,
                    compiled: bool = False) -> OperatingPoint:
    """Dispatch (optional), power flow, system build and initialization.

    ``compiled=True`` evaluates the device equations through generated C, compiled
    once per equation hash and cached on disk (:mod:`modelgen.codegen`); without a
    C compiler it logs a warning and stays on the uncompiled path.

    Parameters
    ----------
    case : Case
    op_mw : float, optional
        MW per swept machine (:func:`dispatch_sweep`); ``None``: the case as stored.
    all_classical : bool
        Build every machine as the classical model (E' behind x'_d).
    include_svc : bool
        Build the FACTS devices (SVCs); ``False`` drops them.
    tol : float
        Largest accepted residual norm of the initialized equations (``InitializationError`` above).
    system_kwargs : dict, optional
        Further keyword arguments of :func:`modelgen.build.build_system`.
    compiled : bool
        Evaluate the device equations through generated, compiled C (above).
    """
    notes: list[str] = []
    if op_mw is not None:
        case, notes = dispatch_sweep(case, op_mw)
    pf = solve_power_flow(case)
    system = build_system(case, all_classical=all_classical, include_svc=include_svc, **(system_kwargs or {}))
    if compiled:
        from modelgen.codegen import install_compiled
        install_compiled(system)
    z0, u0, fn, gn = initialize(system, case, pf, tol=tol)
    return OperatingPoint(case, system, pf, z0, u0, fn, gn,
                          label=case.name, notes=notes)
