"""Simplified excitation system SEXS (PSS/E model library "SEXS"; IEEE Std 421.5 lead-lag/gain blocks).

Block diagram (PSS/E Model Library, SEXS): the error :math:`V_{ref} + V_s - E_c` through the
lead-lag :math:`(1+sT_A)/(1+sT_B)` (data: the ratio :math:`T_A/T_B` and :math:`T_B`, as PSS/E
gives them), then the exciter :math:`K/(1+sT_E)` whose output is the field voltage, held in
:math:`[E_{min}, E_{max}]` by a **non-windup** limit (IEEE 421.5-2016 Annex E.4):

.. math::
    T_B\\,\\dot x_{ll} &= v_e - x_{ll},\\qquad v_e = V_{ref} + V_s - V_t \\\\
    T_E\\,\\dot E_{fd} &= K\\,(x_{ll} + \\tfrac{T_A}{T_B}(v_e - x_{ll})) - E_{fd}
        \\quad\\text{(non-windup in } [E_{min}, E_{max}])

so :math:`E_{fd}/(-V_t) = \\frac{1+sT_A}{1+sT_B}\\frac{K}{1+sT_E}` inside the limits.
Assumptions: :math:`E_c = V_t` (no load compensation, no transducer lag: SEXS has none); the
PSS/E switch for a bus-fed source (:math:`E_{max}` scaled by :math:`V_t`) is not modelled.
``T_E = 0`` makes the exciter block an algebraic clamp.  All quantities per unit of the
machine's voltage and field base.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from modelgen import blocks
from modelgen.device import (
    EXOGENOUS,
    TERMINAL_IM,
    TERMINAL_RE,
    DeviceInitError,
    DeviceModel,
    InitResult,
    Parameter,
    Role,
    Variable,
    from_port,
)
from modelgen.registry import register

__all__ = ["SEXS"]


@register
class SEXS(DeviceModel):
    role = Role.EXCITER
    name = "sexs"
    table = "exciters"
    prefix = "AVR"
    states = (
        Variable("xll", "pu", "lead-lag state"),
        Variable("Efd", "pu", "field voltage (limited exciter output)"),
    )
    inputs = (
        Variable("Vre", "pu", "terminal voltage, D component"),
        Variable("Vim", "pu", "terminal voltage, Q component"),
        Variable("Vs", "pu", "stabilizer signal"),
        Variable("Vref", "pu", "voltage reference"),
    )
    parameters = (
        Parameter("TB", "s", "-", "T_B", "lead-lag denominator time constant", lo=0),
        Parameter("rA", "-", "-", "T_A/T_B", "lead-lag ratio"),
        Parameter("K", "pu", "-", "K", "exciter gain", lo=0),
        Parameter("TE", "s", "-", "T_E", "exciter time constant", lo=0),
        Parameter("EMAX", "pu", "-", "E_max", "field voltage maximum"),
        Parameter("EMIN", "pu", "-", "E_min", "field voltage minimum"),
        Parameter("TE_zero", "-", "-", "[T_E=0]", "1 when the exciter block is algebraic", lo=0, hi=1),
    )
    data = (
        Parameter("TA_TB", "-", "-", "T_A/T_B", "lead-lag ratio (T_A = TA_TB * TB)", lo=0),
        Parameter("TB", "s", "-", "T_B", "lead-lag denominator time constant", lo=0, lo_open=True),
        Parameter("K", "pu", "-", "K", "exciter gain", lo=0, lo_open=True),
        Parameter("TE", "s", "-", "T_E", "exciter time constant", lo=0),
        Parameter("EMAX", "pu", "-", "E_max", "field voltage maximum", finite=False),
        Parameter("EMIN", "pu", "-", "E_min", "field voltage minimum", finite=False),
    )
    ordered = (("EMAX", "EMIN"),)
    gives = {"Efd": "Efd"}
    takes = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM, "Vs": from_port(Role.STABILIZER, "Vs"), "Vref": EXOGENOUS}
    limited_states = ("Efd",)

    @classmethod
    def mass(cls, p):
        return {"xll": p["TB"], "Efd": p["TE"]}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        vt = ca.sqrt(w["Vre"] ** 2 + w["Vim"] ** 2)
        ve = w["Vref"] + w["Vs"] - vt
        yll = blocks.lead_lag_output(x["xll"], ve, p["rA"])
        rhs = {
            "xll": blocks.lag_rhs(x["xll"], ve),
            "Efd": blocks.nonwindup_lag_residual(x["Efd"], p["K"] * yll, p["EMIN"], p["EMAX"],
                                                 flags["Efd"], p["TE_zero"]),
        }
        return rhs, {}, None

    @classmethod
    def limits(cls, p):
        return {"Efd": (p["EMIN"], p["EMAX"])}

    @classmethod
    def parameters_from(cls, data, n, info):
        return {"TB": data["TB"], "rA": data["TA_TB"], "K": data["K"], "TE": data["TE"],
                "EMAX": data["EMAX"], "EMIN": data["EMIN"], "TE_zero": (data["TE"] == 0).astype(float)}

    @classmethod
    def initialize(cls, p, ctx):
        """Steady state for the field voltage its machine needs: the lead-lag passes its input,
        so :math:`v_e = E_{fd}/K` and :math:`V_{ref} = V_t + E_{fd}/K - V_s`."""
        efd = ctx.need("Efd", cls.name)
        bad = (efd > p["EMAX"] + 1e-12) | (efd < p["EMIN"] - 1e-12)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise DeviceInitError(f"SEXS {ctx.labels[i]}: the operating point needs E_fd = {efd[i]:.4f} pu, "
                                  f"outside [E_min, E_max] = [{p['EMIN'][i]:g}, {p['EMAX'][i]:g}]")
        ve = efd / p["K"]
        return InitResult({"xll": ve, "Efd": efd, "Vref": np.abs(ctx.v) + ve - ctx.inputs["Vs"]})
