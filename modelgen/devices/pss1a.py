"""Speed-input power system stabilizer, IEEE PSS1A form (IEEE Std 421.5-2016 sec. 8.1; thesis A.3, eq. A.18-A.22).

.. math::
    V_s = \\mathrm{clamp}\\Big(K_S\\frac{sT_W}{1+sT_W}\\,\\frac{1+sT_1}{1+sT_2}\\,\\frac{1+sT_3}{1+sT_4}\\,\\Delta\\omega,
          \\;V_{Smin},\\,V_{Smax}\\Big)

realized with the washout state :math:`T_W\\dot x_w = \\Delta\\omega - x_w` and two lead-lag
states; the output limit is a plain (windup) clamp, as in the standard's diagram
(it has no integrator behind it).  Input: speed deviation in pu on the machine base.
"""
from __future__ import annotations

import numpy as np

from modelgen import blocks
from modelgen.device import DeviceModel, Parameter, Variable

__all__ = ["PSS1A"]


class PSS1A(DeviceModel):
    name = "pss1a"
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
    def from_table(cls, table, rows):
        t = {k: np.asarray(table[k], float)[rows] for k in table}
        return {"KS": t["KS"], "TW": t["TW"], "T2": t["T2"], "r1": blocks.lead_lag_ratio(t["T1"], t["T2"]),
                "T4": t["T4"], "r2": blocks.lead_lag_ratio(t["T3"], t["T4"]),
                "VSmax": t["VSmax"], "VSmin": t["VSmin"]}

    @classmethod
    def initialize(cls, n: int) -> dict[str, np.ndarray]:
        """At equilibrium the speed deviation is zero, so every state and the output are zero."""
        z = np.zeros(n)
        return {"xw": z, "x1": z, "x2": z, "Vs": z}
