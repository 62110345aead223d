"""IEEE AC4A excitation system (IEEE Std 421.5-2016, sec. 6.4; thesis A.2, eq. A.13-A.16).

Block diagram: transducer :math:`1/(1+sT_R)` on the terminal voltage, error
limited to [V_Imin, V_Imax], lead-lag :math:`(1+sT_C)/(1+sT_B)`, regulator
:math:`K_A/(1+sT_A)` with **non-windup** limits [V_Rmin, V_Rmax] (as 421.5 draws
them), :math:`E_{fd} = V_R` (the :math:`K_C I_{fd}` term is not modelled: K_C = 0).

.. math::
    T_R \\dot V_m &= V_t - V_m \\\\
    T_B \\dot x_{ll} &= v_e - x_{ll},\\quad v_e = \\mathrm{clamp}(V_{ref} + V_s - V_m)\\\\
    T_A \\dot V_R &= K_A\\,(x_{ll} + \\tfrac{T_C}{T_B}(v_e - x_{ll})) - V_R \\quad\\text{(non-windup)}

A zero T_R, T_B or T_A (as in PST's simple-exciter data) makes that block
algebraic.  All quantities per unit of the machine's voltage/field base.
"""
from __future__ import annotations

import math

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

__all__ = ["AC4A"]


@register
class AC4A(DeviceModel):
    role = Role.EXCITER
    name = "ac4a"
    table = "exciters"
    prefix = "AVR"
    states = (
        Variable("Vm", "pu", "measured terminal voltage"),
        Variable("xll", "pu", "lead-lag state"),
        Variable("VR", "pu", "regulator output = field voltage E_fd"),
    )
    inputs = (
        Variable("Vre", "pu", "terminal voltage, D component"),
        Variable("Vim", "pu", "terminal voltage, Q component"),
        Variable("Vs", "pu", "stabilizer signal"),
        Variable("Vref", "pu", "voltage reference"),
    )
    parameters = (
        Parameter("TR", "s", "-", "T_R", "transducer time constant", lo=0),
        Parameter("TB", "s", "-", "T_B", "lag time constant", lo=0),
        Parameter("rTC", "-", "-", "T_C/T_B", "lead-lag ratio (1 when bypassed)"),
        Parameter("KA", "pu", "-", "K_A", "regulator gain", lo=0),
        Parameter("TA", "s", "-", "T_A", "regulator time constant", lo=0),
        Parameter("VRmax", "pu", "-", "V_Rmax", "regulator maximum"),
        Parameter("VRmin", "pu", "-", "V_Rmin", "regulator minimum"),
        Parameter("VImax", "pu", "-", "V_Imax", "error maximum"),
        Parameter("VImin", "pu", "-", "V_Imin", "error minimum"),
        Parameter("TA_zero", "-", "-", "[T_A=0]", "1 when the regulator is algebraic", lo=0, hi=1),
    )
    data = (
        Parameter("TR", "s", "-", "T_R", "voltage transducer time constant", lo=0),
        Parameter("TC", "s", "-", "T_C", "lead time constant", lo=0),
        Parameter("TB", "s", "-", "T_B", "lag time constant", lo=0),
        Parameter("KA", "pu", "-", "K_A", "regulator gain", lo=0, lo_open=True),
        Parameter("TA", "s", "-", "T_A", "regulator time constant", lo=0),
        Parameter("VRmax", "pu", "-", "V_Rmax", "regulator output maximum", finite=False),
        Parameter("VRmin", "pu", "-", "V_Rmin", "regulator output minimum", finite=False),
        Parameter("VImax", "pu", "-", "V_Imax", "voltage error maximum", default=math.inf, finite=False),
        Parameter("VImin", "pu", "-", "V_Imin", "voltage error minimum", default=-math.inf, finite=False),
        Parameter("KC", "pu", "-", "K_C", "rectifier loading factor (0: not modelled)", lo=0, hi=0,
                  default=0.0),
    )
    lead_lags = (("TC", "TB"),)
    ordered = (("VRmax", "VRmin"), ("VImax", "VImin"))
    gives = {"Efd": "VR"}
    takes = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM, "Vs": from_port(Role.STABILIZER, "Vs"), "Vref": EXOGENOUS}
    limited_states = ("VR",)

    @classmethod
    def mass(cls, p):
        return {"Vm": p["TR"], "xll": p["TB"], "VR": p["TA"]}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        vt = ca.sqrt(w["Vre"] ** 2 + w["Vim"] ** 2)
        ve = blocks.clamp(w["Vref"] + w["Vs"] - x["Vm"], p["VImin"], p["VImax"])
        yll = blocks.lead_lag_output(x["xll"], ve, p["rTC"])
        rhs = {
            "Vm": blocks.lag_rhs(x["Vm"], vt),                                             # (A.13)
            "xll": blocks.lag_rhs(x["xll"], ve),                                            # (A.14)
            "VR": blocks.nonwindup_lag_residual(x["VR"], p["KA"] * yll, p["VRmin"],        # (A.15-16)
                                                 p["VRmax"], flags["VR"], p["TA_zero"]),
        }
        return rhs, {}, None

    @classmethod
    def limits(cls, p):
        return {"VR": (p["VRmin"], p["VRmax"])}

    @classmethod
    def parameters_from(cls, data, n, info):
        t = data
        return {"TR": t["TR"], "TB": t["TB"], "rTC": blocks.lead_lag_ratio(t["TC"], t["TB"]),
                "KA": t["KA"], "TA": t["TA"], "VRmax": t["VRmax"], "VRmin": t["VRmin"],
                "VImax": t["VImax"], "VImin": t["VImin"], "TA_zero": (t["TA"] == 0).astype(float)}

    @classmethod
    def initialize(cls, p, ctx):
        """Steady state for the field voltage its machine needs at the terminal voltage; sets V_ref."""
        efd = ctx.need("Efd", cls.name)
        vt = np.abs(ctx.v)
        labels = ctx.labels
        out_of_range = (efd > p["VRmax"] + 1e-12) | (efd < p["VRmin"] - 1e-12)
        if np.any(out_of_range):
            i = int(np.flatnonzero(out_of_range)[0])
            raise DeviceInitError(f"AC4A {labels[i]}: the operating point needs E_fd = {efd[i]:.4f} pu, "
                                  f"outside [V_Rmin, V_Rmax] = [{p['VRmin'][i]:g}, {p['VRmax'][i]:g}]")
        ve = efd / p["KA"]
        bad = (ve > p["VImax"]) | (ve < p["VImin"])
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise DeviceInitError(f"AC4A {labels[i]}: the voltage error {ve[i]:.4f} pu needed for "
                                  f"E_fd = {efd[i]:.4f} pu lies outside [V_Imin, V_Imax]")
        return InitResult({"Vm": vt, "xll": ve, "VR": efd, "Vref": vt + ve - ctx.inputs["Vs"]})
