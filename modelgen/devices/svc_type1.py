"""Static VAR compensator, TSAT type-1 structure (thesis A.6, eq. A.32-A.36, Figure 2.1).

.. math::
    B_L = \\frac{K(1+sT_1)(1+sT_2)}{(1+sT_3)(1+sT_4)(1+sT_5)}\\,(V_{ref} + V_{sup} - V_{SVC}),
    \\qquad I = jB_{SVC}\\,V

with two lead-lag states (lags T_3, T_4) and the regulator lag T_5 carrying
**non-windup** susceptance limits [B_min, B_max] (the usual SVC regulator
representation, IEEE SSC WG 1994), so :math:`B_{SVC} = B_L`.  B > 0 is capacitive: the
SVC draws :math:`jBV` from the network, i.e. injects :math:`-jBV` and generates
:math:`Q = B V^2` (the thesis's eq. A.36 writes the current the device draws).  The error is
written so that a voltage drop raises the (capacitive) susceptance; V_sup adds
to the reference.  B in pu of the SVC's MVA base, converted to system base in
the injection (``s_ratio``).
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
)
from modelgen.registry import register

__all__ = ["SVCType1"]


@register
class SVCType1(DeviceModel):
    role = Role.FACTS
    name = "svc_type1"
    table = "svcs"
    prefix = "SVC"
    injects = True
    states = (
        Variable("xs1", "pu", "first lead-lag state"),
        Variable("xs2", "pu", "second lead-lag state"),
        Variable("BL", "pu svc", "susceptance (limited, = B_SVC)"),
    )
    inputs = (
        Variable("Vre", "pu", "bus voltage, D component"),
        Variable("Vim", "pu", "bus voltage, Q component"),
        Variable("Vref", "pu", "voltage reference"),
        Variable("Vsup", "pu", "supplementary damping signal"),
    )
    parameters = (
        Parameter("K", "pu/pu", "svc", "K_SVC", "regulator gain", lo=0),
        Parameter("T3", "s", "-", "T_3", "first lag", lo=0),
        Parameter("r1", "-", "-", "T_1/T_3", "first lead-lag ratio"),
        Parameter("T4", "s", "-", "T_4", "second lag", lo=0),
        Parameter("r2", "-", "-", "T_2/T_4", "second lead-lag ratio"),
        Parameter("T5", "s", "-", "T_5", "regulator lag", lo=0),
        Parameter("Bmax", "pu", "svc", "B_max", "maximum susceptance"),
        Parameter("Bmin", "pu", "svc", "B_min", "minimum susceptance"),
        Parameter("T5_zero", "-", "-", "[T_5=0]", "1 when the regulator is algebraic", lo=0, hi=1),
        Parameter("s_ratio", "-", "-", "S_svc/S_b", "SVC MVA base over system MVA base", lo=0),
    )
    data = (
        Parameter("mva_base", "MVA", "-", "S_svc", "SVC rating base", lo=0, lo_open=True),
        Parameter("Bmax", "pu svc", "svc", "B_max", "maximum susceptance (capacitive)", finite=False),
        Parameter("Bmin", "pu svc", "svc", "B_min", "minimum susceptance (inductive)", finite=False),
        Parameter("K", "pu svc/pu V", "svc", "K_SVC", "regulator gain", lo=0, lo_open=True),
        Parameter("T1", "s", "-", "T_1", "first lead", lo=0),
        Parameter("T2", "s", "-", "T_2", "second lead", lo=0),
        Parameter("T3", "s", "-", "T_3", "first lag", lo=0),
        Parameter("T4", "s", "-", "T_4", "second lag", lo=0),
        Parameter("T5", "s", "-", "T_5", "regulator lag", lo=0),
    )
    lead_lags = (("T1", "T3"), ("T2", "T4"))
    ordered = (("Bmax", "Bmin"),)
    gives = {"B": "BL"}
    takes = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM, "Vref": EXOGENOUS, "Vsup": EXOGENOUS}
    supplementary_input = "Vsup"
    limited_states = ("BL",)

    @classmethod
    def mass(cls, p):
        return {"xs1": p["T3"], "xs2": p["T4"], "BL": p["T5"]}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        v = ca.sqrt(w["Vre"] ** 2 + w["Vim"] ** 2)
        u1 = p["K"] * (w["Vref"] + w["Vsup"] - v)
        y1 = blocks.lead_lag_output(x["xs1"], u1, p["r1"])
        y2 = blocks.lead_lag_output(x["xs2"], y1, p["r2"])
        rhs = {"xs1": blocks.lag_rhs(x["xs1"], u1),                                        # (A.32)
               "xs2": blocks.lag_rhs(x["xs2"], y1),                                        # (A.33)
               "BL": blocks.nonwindup_lag_residual(x["BL"], y2, p["Bmin"], p["Bmax"],      # (A.34-35)
                                                   flags["BL"], p["T5_zero"])}
        b = p["s_ratio"] * x["BL"]
        return rhs, {}, (b * w["Vim"], -b * w["Vre"])                                       # (A.36)

    @classmethod
    def limits(cls, p):
        return {"BL": (p["Bmin"], p["Bmax"])}

    @classmethod
    def parameters_from(cls, data, n, info):
        t = data
        base_mva = info.base_mva
        return {"K": t["K"], "T3": t["T3"], "r1": blocks.lead_lag_ratio(t["T1"], t["T3"]),
                "T4": t["T4"], "r2": blocks.lead_lag_ratio(t["T2"], t["T4"]), "T5": t["T5"],
                "Bmax": t["Bmax"], "Bmin": t["Bmin"], "T5_zero": (t["T5"] == 0).astype(float),
                "s_ratio": t["mva_base"] / base_mva}

    @classmethod
    def initialize(cls, p, ctx):
        """Steady state delivering the reactive power of ``ctx.s`` (system pu; 0 when the power
        flow has no SVC: B = 0) at the terminal voltage; sets V_ref (V_sup at 0)."""
        v, q_svc, labels = ctx.v, ctx.s.imag, ctx.labels
        b0 = q_svc / (np.abs(v) ** 2 * p["s_ratio"])
        bad = (b0 > p["Bmax"] + 1e-12) | (b0 < p["Bmin"] - 1e-12)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise DeviceInitError(f"SVC {labels[i]}: the operating point needs B = {b0[i]:.4f} pu, "
                                  f"outside [{p['Bmin'][i]:g}, {p['Bmax'][i]:g}]")
        e0 = b0 / p["K"]
        return InitResult({"xs1": b0, "xs2": b0, "BL": b0, "Vref": np.abs(v) + e0, "Vsup": np.zeros_like(b0)})
