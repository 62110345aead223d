"""IEEE stabilizing model with a single input, IEEEST (PSS/E Model Library, "IEEEST").

Block diagram (PSS/E Model Library, IEEEST; the IEEE 1981 "PSS" of Trans. PAS-100, the
structure of PSS1A in IEEE Std 421.5-2016 sec. 8.1 with a fourth-order filter in front): the
input signal :math:`u` chosen by the input code ``MODE``
(:mod:`modelgen.devices.stabilizer_inputs`: 1 speed, 3 electrical power, 4 accelerating power,
5 bus voltage; 2 bus frequency and 6 voltage derivative not modelled) passes

.. math::
    V_{SS} = \\mathrm{clamp}\\Big(\\frac{1 + A_5 s + A_6 s^2}{(1 + A_1 s + A_2 s^2)(1 + A_3 s + A_4 s^2)}
             \\frac{1+sT_1}{1+sT_2}\\frac{1+sT_3}{1+sT_4}\\,\\frac{K_S\\,sT_5}{1+sT_6}\\,u,\\;
             L_{SMIN},\\,L_{SMAX}\\Big)

and the output is cut off outside a terminal-voltage band: :math:`V_S = V_{SS}` while
:math:`V_{CL} < |V_t| < V_{CU}`, else 0 (``VCU = 0`` / ``VCL = 0``: that bound unused).  The
output limit is a plain (windup) clamp as drawn (no integrator behind it).

Realization (``T * dx/dt = rhs``, a zero coefficient makes a block algebraic): the filter is two
second-order sections.  :math:`1/(1+A_1 s+A_2 s^2)` has the states :math:`y_1` and
:math:`z_1 = \\dot y_1` (:math:`\\dot y_1 = z_1`, :math:`A_2\\dot z_1 = u - y_1 - A_1 z_1`); with
:math:`A_2 = 0` it is the lag :math:`A_1\\dot y_1 = u - y_1` (:math:`z_1 = 0`), with
:math:`A_1 = A_2 = 0` the identity.  The second section likewise (:math:`y_2, z_2`; :math:`A_3, A_4`)
with the numerator as an output :math:`y_2 + A_5 z_2 + A_6 \\dot z_2`; a numerator of higher order
than its denominator (``A6 != 0`` with ``A4 = 0``, ``A5 != 0`` with ``A3 = A4 = 0``) is refused.
The washout :math:`K_S sT_5/(1+sT_6)`: :math:`T_6\\dot x_w = v - x_w`, output
:math:`K_S (T_5/T_6)(v - x_w)`.

All signals per unit on the machine base; the output V_S adds to the exciter's reference.
Initialized at rest: every state at the input's value (unit DC gain up to the washout), V_S = 0.
"""
from __future__ import annotations

import numpy as np

from cases.errors import BadInputError
from modelgen import blocks
from modelgen.device import DeviceModel, InitResult, Parameter, Role, Variable
from modelgen.devices import stabilizer_inputs as sig
from modelgen.registry import register

__all__ = ["IEEEST"]


def _section_rhs(y, z, u, a1, second):
    """(rhs of y, rhs of z) of :math:`1/(1 + a_1 s + a_2 s^2)` (``second`` = [a_2 > 0])."""
    return second * z + (1 - second) * (u - y), second * (u - y - a1 * z) - (1 - second) * z


@register
class IEEEST(DeviceModel):
    role = Role.STABILIZER
    name = "ieeest"
    table = "stabilizers"
    prefix = "PSS"
    states = (
        Variable("y1", "pu", "filter section 1 output"),
        Variable("z1", "pu/s", "filter section 1 output rate"),
        Variable("y2", "pu", "filter section 2 state"),
        Variable("z2", "pu/s", "filter section 2 state rate"),
        Variable("x1", "pu", "first lead-lag state"),
        Variable("x2", "pu", "second lead-lag state"),
        Variable("xw", "pu", "washout state"),
    )
    algebraics = (Variable("Vs", "pu", "stabilizer output (limited, cut off outside the voltage band)"),)
    inputs = sig.INPUTS
    parameters = sig.weight_parameters("in", "MODE") + (
        Parameter("BUSR", "-", "-", "BUSR", "remote bus of a bus signal (0: own bus)", lo=0),
        Parameter("A1", "s", "-", "A_1", "filter section 1, s coefficient", lo=0),
        Parameter("A2", "s2", "-", "A_2", "filter section 1, s^2 coefficient", lo=0),
        Parameter("A3", "s", "-", "A_3", "filter section 2, s coefficient", lo=0),
        Parameter("A4", "s2", "-", "A_4", "filter section 2, s^2 coefficient", lo=0),
        Parameter("A5", "s", "-", "A_5", "filter numerator, s coefficient"),
        Parameter("s2", "-", "-", "[A_2>0]", "1 when section 1 is of second order", lo=0, hi=1),
        Parameter("s4", "-", "-", "[A_4>0]", "1 when section 2 is of second order", lo=0, hi=1),
        Parameter("c6", "-", "-", "A_6/A_4", "numerator s^2 coefficient over A_4 (0 when A_4 = 0)"),
        Parameter("r5", "-", "-", "A_5/A_3", "first-order section 2 lead ratio (used when A_4 = 0)"),
        Parameter("T2", "s", "-", "T_2", "first lag", lo=0),
        Parameter("r1", "-", "-", "T_1/T_2", "first lead-lag ratio"),
        Parameter("T4", "s", "-", "T_4", "second lag", lo=0),
        Parameter("r2", "-", "-", "T_3/T_4", "second lead-lag ratio"),
        Parameter("T6", "s", "-", "T_6", "washout lag", lo=0),
        Parameter("kw", "pu", "-", "K_S T_5/T_6", "washout high-frequency gain"),
        Parameter("LSMAX", "pu", "-", "L_SMAX", "output maximum"),
        Parameter("LSMIN", "pu", "-", "L_SMIN", "output minimum"),
        Parameter("VCU", "pu", "-", "V_CU", "cutoff: upper terminal voltage (1e9: none)"),
        Parameter("VCL", "pu", "-", "V_CL", "cutoff: lower terminal voltage (-1e9: none)"),
    )
    data = (
        Parameter("MODE", "-", "-", "ICS", "input signal code: 1 speed, 3 electrical power, 4 accelerating "
                  "power, 5 bus voltage (2 bus frequency, 6 dV/dt: not modelled)", lo=1, hi=6),
        Parameter("BUSR", "-", "-", "IB", "remote bus of a bus-voltage input (0: own bus)", lo=0, default=0.0),
        Parameter("A1", "s", "-", "A_1", "filter: denominator 1, s coefficient", lo=0, default=0.0),
        Parameter("A2", "s2", "-", "A_2", "filter: denominator 1, s^2 coefficient", lo=0, default=0.0),
        Parameter("A3", "s", "-", "A_3", "filter: denominator 2, s coefficient", lo=0, default=0.0),
        Parameter("A4", "s2", "-", "A_4", "filter: denominator 2, s^2 coefficient", lo=0, default=0.0),
        Parameter("A5", "s", "-", "A_5", "filter: numerator, s coefficient", lo=0, default=0.0),
        Parameter("A6", "s2", "-", "A_6", "filter: numerator, s^2 coefficient", lo=0, default=0.0),
        Parameter("T1", "s", "-", "T_1", "first lead", lo=0),
        Parameter("T2", "s", "-", "T_2", "first lag", lo=0),
        Parameter("T3", "s", "-", "T_3", "second lead", lo=0),
        Parameter("T4", "s", "-", "T_4", "second lag", lo=0),
        Parameter("T5", "s", "-", "T_5", "washout numerator time constant", lo=0),
        Parameter("T6", "s", "-", "T_6", "washout denominator time constant", lo=0),
        Parameter("KS", "pu", "-", "K_S", "stabilizer gain"),
        Parameter("LSMAX", "pu", "-", "L_SMAX", "output maximum", finite=False),
        Parameter("LSMIN", "pu", "-", "L_SMIN", "output minimum", finite=False),
        Parameter("VCU", "pu", "-", "V_CU", "cutoff: upper terminal voltage (0: none)", lo=0, default=0.0),
        Parameter("VCL", "pu", "-", "V_CL", "cutoff: lower terminal voltage (0: none)", lo=0, default=0.0),
    )
    lead_lags = (("T1", "T2"), ("T3", "T4"), ("T5", "T6"), ("A6", "A4"))
    ordered = (("LSMAX", "LSMIN"),)
    gives = {"Vs": "Vs"}
    takes = sig.TAKES

    @classmethod
    def mass(cls, p):
        return {"y1": p["s2"] + (1 - p["s2"]) * p["A1"], "z1": p["A2"],
                "y2": p["s4"] + (1 - p["s4"]) * p["A3"], "z2": p["A4"],
                "x1": p["T2"], "x2": p["T4"], "xw": p["T6"]}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        u = sig.signal(w, p, "in")
        ry1, rz1 = _section_rhs(x["y1"], x["z1"], u, p["A1"], p["s2"])
        v1 = x["y1"]
        ry2, rz2 = _section_rhs(x["y2"], x["z2"], v1, p["A3"], p["s4"])
        v2 = (x["y2"] + p["s4"] * (p["A5"] * x["z2"] + p["c6"] * (v1 - x["y2"] - p["A3"] * x["z2"]))
              + (1 - p["s4"]) * p["r5"] * (v1 - x["y2"]))
        v3 = blocks.lead_lag_output(x["x1"], v2, p["r1"])
        v4 = blocks.lead_lag_output(x["x2"], v3, p["r2"])
        vss = blocks.clamp(blocks.washout_output(x["xw"], v4, p["kw"]), p["LSMIN"], p["LSMAX"])
        rhs = {"y1": ry1, "z1": rz1, "y2": ry2, "z2": rz2,
               "x1": blocks.lag_rhs(x["x1"], v2), "x2": blocks.lag_rhs(x["x2"], v3),
               "xw": blocks.lag_rhs(x["xw"], v4)}
        return rhs, {"Vs": sig.voltage_cutoff(vss, w, p["VCU"], p["VCL"]) - y["Vs"]}, None

    @classmethod
    def parameters_from(cls, data, n, info):
        d = data
        bad = np.flatnonzero((d["A5"] != 0) & (d["A3"] == 0) & (d["A4"] == 0))
        if bad.size:
            raise BadInputError(f"IEEEST: A5 = {d['A5'][bad[0]]:g} s with A3 = A4 = 0 is an improper filter "
                                f"(numerator of higher order than its denominator)")
        s4 = (d["A4"] > 0).astype(float)
        VCU, VCL = sig.cutoff_bounds(d["VCU"], d["VCL"])
        out = {"MODE": d["MODE"], **sig.weights("in", d["MODE"]), "BUSR": d["BUSR"],
               "A1": d["A1"], "A2": d["A2"], "A3": d["A3"], "A4": d["A4"], "A5": d["A5"],
               "s2": (d["A2"] > 0).astype(float), "s4": s4,
               "c6": np.where(s4 > 0, d["A6"] / np.where(s4 > 0, d["A4"], 1.0), 0.0),
               "r5": np.where(d["A3"] > 0, d["A5"] / np.where(d["A3"] > 0, d["A3"], 1.0), 0.0),
               "T2": d["T2"], "r1": blocks.lead_lag_ratio(d["T1"], d["T2"]),
               "T4": d["T4"], "r2": blocks.lead_lag_ratio(d["T3"], d["T4"]),
               "T6": d["T6"], "kw": d["KS"] * blocks.lead_lag_ratio(d["T5"], d["T6"]) * (d["T5"] > 0),
               "LSMAX": d["LSMAX"], "LSMIN": d["LSMIN"], "VCU": VCU, "VCL": VCL}
        return out

    @classmethod
    def initialize(cls, p, ctx):
        """At rest: every state before the washout at the input signal's value, their rates 0, V_S = 0."""
        sig.check_codes("IEEEST", ctx, p["MODE"], "MODE", p["BUSR"], "BUSR", allow_none=False)
        inputs, set_ = sig.initial_inputs(ctx)
        u = sig.signal_value(inputs, p, "in")
        z = np.zeros(ctx.n)
        return InitResult({"y1": u, "z1": z, "y2": u, "z2": z, "x1": u, "x2": u, "xw": u, "Vs": z, **set_})
