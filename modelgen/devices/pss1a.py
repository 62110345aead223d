"""Speed-input power system stabilizer, IEEE PSS1A form (IEEE Std 421.5-2016 sec. 8.1; thesis A.3, eq. A.18-A.22).

.. math::
    V_s = \\mathrm{clamp}\\Big(K_S\\frac{sT_W}{1+sT_W}\\,\\frac{1+sT_1}{1+sT_2}\\,
          \\frac{1+sT_3}{1+sT_4}\\,\\Delta\\omega,\\;V_{Smin},\\,V_{Smax}\\Big)

realized with the washout state :math:`T_W\\dot x_w = \\Delta\\omega - x_w` and two lead-lag
states; the output limit is a plain (windup) clamp, as in the standard's diagram
(it has no integrator behind it).  Input: speed deviation in pu on the machine base.
"""
from __future__ import annotations

import numpy as np

from modelgen import blocks
from modelgen.device import DeviceModel, InitResult, Parameter, Role, Variable, from_port
from modelgen.registry import register

__all__ = ["PSS1A"]


@register
class PSS1A(DeviceModel):
    role = Role.STABILIZER
    name = "pss1a"
    table = "stabilizers"
    prefix = "PSS"
    states = (
        Variable("xw", "pu", "washout state"),
        Variable("x1", "pu", "first lead-lag state"),
        Variable("x2", "pu", "second lead-lag state"),
    )
    algebraics = (Variable("Vs", "pu", "stabilizer output (limited)"),)
    inputs = (Variable("omega", "pu", "machine speed deviation"),)
    parameters = (
        Parameter("KS", "pu", "-", "K_S", "gain"),
        Parameter("TW", "s", "-", "T_W", "washout time constant", lo=1e-9),
        Parameter("T2", "s", "-", "T_2", "first lag", lo=0),
        Parameter("r1", "-", "-", "T_1/T_2", "first lead-lag ratio"),
        Parameter("T4", "s", "-", "T_4", "second lag", lo=0),
        Parameter("r2", "-", "-", "T_3/T_4", "second lead-lag ratio"),
        Parameter("VSmax", "pu", "-", "V_Smax", "output maximum"),
        Parameter("VSmin", "pu", "-", "V_Smin", "output minimum"),
    )
    data = (
        Parameter("KS", "pu", "-", "K_S", "stabilizer gain (pu voltage / pu speed)"),
        Parameter("TW", "s", "-", "T_W", "washout time constant", lo=0, lo_open=True),
        Parameter("T1", "s", "-", "T_1", "first lead", lo=0),
        Parameter("T2", "s", "-", "T_2", "first lag", lo=0),
        Parameter("T3", "s", "-", "T_3", "second lead", lo=0),
        Parameter("T4", "s", "-", "T_4", "second lag", lo=0),
        Parameter("VSmax", "pu", "-", "V_Smax", "output maximum", finite=False),
        Parameter("VSmin", "pu", "-", "V_Smin", "output minimum", finite=False),
    )
    lead_lags = (("T1", "T2"), ("T3", "T4"))
    ordered = (("VSmax", "VSmin"),)
    gives = {"Vs": "Vs"}
    takes = {"omega": from_port(Role.MACHINE, "omega")}

    @classmethod
    def mass(cls, p):
        return {"xw": p["TW"], "x1": p["T2"], "x2": p["T4"]}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        yw = blocks.washout_output(x["xw"], w["omega"], p["KS"])                           # (A.18)
        y1 = blocks.lead_lag_output(x["x1"], yw, p["r1"])                                  # (A.19)
        y2 = blocks.lead_lag_output(x["x2"], y1, p["r2"])                                  # (A.20-21)
        rhs = {"xw": blocks.lag_rhs(x["xw"], w["omega"]),
               "x1": blocks.lag_rhs(x["x1"], yw),
               "x2": blocks.lag_rhs(x["x2"], y1)}
        return rhs, {"Vs": blocks.clamp(y2, p["VSmin"], p["VSmax"]) - y["Vs"]}, None        # (A.22)

    @classmethod
    def parameters_from(cls, data, n, info):
        t = data
        return {"KS": t["KS"], "TW": t["TW"], "T2": t["T2"], "r1": blocks.lead_lag_ratio(t["T1"], t["T2"]),
                "T4": t["T4"], "r2": blocks.lead_lag_ratio(t["T3"], t["T4"]),
                "VSmax": t["VSmax"], "VSmin": t["VSmin"]}

    @classmethod
    def initialize(cls, p, ctx):
        """At rest: the washout state follows the (zero) speed deviation, its output and every
        lead-lag state and V_s are zero."""
        z = np.zeros(ctx.n)
        return InitResult({"xw": np.asarray(ctx.inputs["omega"], float), "x1": z, "x2": z, "Vs": z})
