"""Dual-input stabilizer ST2CUT (PSS/E Model Library, "ST2CUT").

Block diagram (PSS/E Model Library, ST2CUT): two input signals chosen by their codes ``MODE``
and ``MODE2`` (:mod:`modelgen.devices.stabilizer_inputs`: 0 none, 1 speed, 2 bus frequency, 3 electrical power,
4 accelerating power, 5 bus voltage, 6 its derivative),
each through its transducer lag, summed, then a washout and three lead-lags:

.. math::
    V_{SS} = \\mathrm{clamp}\\Big(\\frac{sT_3}{1+sT_4}\\frac{1+sT_5}{1+sT_6}\\frac{1+sT_7}{1+sT_8}
             \\frac{1+sT_9}{1+sT_{10}}\\Big(\\frac{K_1}{1+sT_1}u_1 + \\frac{K_2}{1+sT_2}u_2\\Big),\\;
             L_{SMIN},\\,L_{SMAX}\\Big)

with the output cut off outside a terminal-voltage band as IEEEST's: :math:`V_S = V_{SS}` while
:math:`V_{CL} < |V_t| < V_{CU}`, else 0 (``VCU = 0`` / ``VCL = 0``: that bound unused; ANDES
measures the band relative to the initial voltage, PSS/E and this model in absolute pu).  The
output limit is a plain (windup) clamp as drawn.  The washout
:math:`sT_3/(1+sT_4)` (``T4 > 0``): :math:`T_4\\dot x_w = v - x_w`, output :math:`(T_3/T_4)(v - x_w)`.
Per unit on the machine base; initialized at rest (V_S = 0).
"""
from __future__ import annotations

import numpy as np

from modelgen import blocks
from modelgen.device import DeviceModel, InitResult, Parameter, Role, Variable
from modelgen.devices import stabilizer_inputs as sig
from modelgen.registry import register

__all__ = ["ST2CUT"]


@register
class ST2CUT(DeviceModel):
    role = Role.STABILIZER
    name = "st2cut"
    table = "stabilizers"
    prefix = "PSS"
    states = (
        Variable("xl1", "pu", "transducer 1 lag"),
        Variable("xl2", "pu", "transducer 2 lag"),
        Variable("xw", "pu", "washout state"),
        Variable("x1", "pu", "first lead-lag state"),
        Variable("x2", "pu", "second lead-lag state"),
        Variable("x3", "pu", "third lead-lag state"),
    ) + sig.MEASUREMENT_STATES
    algebraics = (Variable("Vs", "pu", "stabilizer output (limited, cut off outside the voltage band)"),)
    inputs = sig.INPUTS
    parameters = (sig.weight_parameters("in1", "MODE") + sig.weight_parameters("in2", "MODE2")
                  + sig.MEASUREMENT_PARAMETERS) + (
        Parameter("BUSR", "-", "-", "BUSR", "remote bus of input 1 (0: own bus)", lo=0),
        Parameter("BUSR2", "-", "-", "BUSR2", "remote bus of input 2 (0: own bus)", lo=0),
        Parameter("K1", "pu", "-", "K_1", "transducer 1 gain"),
        Parameter("K2", "pu", "-", "K_2", "transducer 2 gain"),
        Parameter("T1", "s", "-", "T_1", "transducer 1 time constant", lo=0),
        Parameter("T2", "s", "-", "T_2", "transducer 2 time constant", lo=0),
        Parameter("T4", "s", "-", "T_4", "washout lag", lo=1e-9),
        Parameter("kw", "-", "-", "T_3/T_4", "washout high-frequency gain"),
        Parameter("T6", "s", "-", "T_6", "first lag", lo=0),
        Parameter("r1", "-", "-", "T_5/T_6", "first lead-lag ratio"),
        Parameter("T8", "s", "-", "T_8", "second lag", lo=0),
        Parameter("r2", "-", "-", "T_7/T_8", "second lead-lag ratio"),
        Parameter("T10", "s", "-", "T_10", "third lag", lo=0),
        Parameter("r3", "-", "-", "T_9/T_10", "third lead-lag ratio"),
        Parameter("LSMAX", "pu", "-", "L_SMAX", "output maximum"),
        Parameter("LSMIN", "pu", "-", "L_SMIN", "output minimum"),
        Parameter("VCU", "pu", "-", "V_CU", "cutoff: upper terminal voltage (1e9: none)"),
        Parameter("VCL", "pu", "-", "V_CL", "cutoff: lower terminal voltage (-1e9: none)"),
    )
    data = (
        Parameter("MODE", "-", "-", "M_1", "input 1 signal code: 1 speed, 2 bus frequency, 3 electrical power, "
                  "4 accelerating power, 5 bus voltage, 6 its derivative", lo=1, hi=6),
        Parameter("BUSR", "-", "-", "IB_1", "remote bus of a bus-voltage input 1 (0: own bus)", lo=0, default=0.0),
        Parameter("MODE2", "-", "-", "M_2", "input 2 signal code (0: none; as MODE)", lo=0, hi=6, default=0.0),
        Parameter("BUSR2", "-", "-", "IB_2", "remote bus of a bus-voltage input 2 (0: own bus)", lo=0,
                  default=0.0),
        Parameter("K1", "pu", "-", "K_1", "transducer 1 gain"),
        Parameter("K2", "pu", "-", "K_2", "transducer 2 gain", default=0.0),
        Parameter("T1", "s", "-", "T_1", "transducer 1 time constant", lo=0),
        Parameter("T2", "s", "-", "T_2", "transducer 2 time constant", lo=0, default=0.0),
        Parameter("T3", "s", "-", "T_3", "washout numerator time constant", lo=0),
        Parameter("T4", "s", "-", "T_4", "washout denominator time constant", lo=0, lo_open=True),
        Parameter("T5", "s", "-", "T_5", "first lead", lo=0),
        Parameter("T6", "s", "-", "T_6", "first lag", lo=0),
        Parameter("T7", "s", "-", "T_7", "second lead", lo=0),
        Parameter("T8", "s", "-", "T_8", "second lag", lo=0),
        Parameter("T9", "s", "-", "T_9", "third lead", lo=0),
        Parameter("T10", "s", "-", "T_10", "third lag", lo=0),
        Parameter("LSMAX", "pu", "-", "L_SMAX", "output maximum", finite=False),
        Parameter("LSMIN", "pu", "-", "L_SMIN", "output minimum", finite=False),
        Parameter("VCU", "pu", "-", "V_CU", "cutoff: upper terminal voltage (0: none)", lo=0, default=0.0),
        Parameter("VCL", "pu", "-", "V_CL", "cutoff: lower terminal voltage (0: none)", lo=0, default=0.0),
    )
    lead_lags = (("T5", "T6"), ("T7", "T8"), ("T9", "T10"))
    ordered = (("LSMAX", "LSMIN"),)
    gives = {"Vs": "Vs"}
    takes = sig.TAKES

    @classmethod
    def mass(cls, p):
        return {"xl1": p["T1"], "xl2": p["T2"], "xw": p["T4"], "x1": p["T6"], "x2": p["T8"], "x3": p["T10"],
                **sig.measurement_mass(p)}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        u1, u2 = sig.signal(w, p, "in1", x), sig.signal(w, p, "in2", x)
        v = x["xl1"] + x["xl2"]
        vw = blocks.washout_output(x["xw"], v, p["kw"])
        v1 = blocks.lead_lag_output(x["x1"], vw, p["r1"])
        v2 = blocks.lead_lag_output(x["x2"], v1, p["r2"])
        v3 = blocks.lead_lag_output(x["x3"], v2, p["r3"])
        rhs = {"xl1": blocks.lag_rhs(x["xl1"], u1, p["K1"]), "xl2": blocks.lag_rhs(x["xl2"], u2, p["K2"]),
               "xw": blocks.lag_rhs(x["xw"], v), "x1": blocks.lag_rhs(x["x1"], vw),
               "x2": blocks.lag_rhs(x["x2"], v1), "x3": blocks.lag_rhs(x["x3"], v2), **sig.measurement_rhs(x, w)}
        vss = blocks.clamp(v3, p["LSMIN"], p["LSMAX"])
        return rhs, {"Vs": sig.voltage_cutoff(vss, w, p["VCU"], p["VCL"]) - y["Vs"]}, None

    @classmethod
    def parameters_from(cls, data, n, info):
        d = data
        VCU, VCL = sig.cutoff_bounds(d["VCU"], d["VCL"])
        return {"MODE": d["MODE"], **sig.weights("in1", d["MODE"]), "MODE2": d["MODE2"],
                **sig.weights("in2", d["MODE2"]), **sig.measurement_parameters([d["MODE"], d["MODE2"]], info),
                "BUSR": d["BUSR"], "BUSR2": d["BUSR2"],
                "K1": d["K1"], "K2": d["K2"], "T1": d["T1"], "T2": d["T2"], "T4": d["T4"], "kw": d["T3"] / d["T4"],
                "T6": d["T6"], "r1": blocks.lead_lag_ratio(d["T5"], d["T6"]),
                "T8": d["T8"], "r2": blocks.lead_lag_ratio(d["T7"], d["T8"]),
                "T10": d["T10"], "r3": blocks.lead_lag_ratio(d["T9"], d["T10"]),
                "LSMAX": d["LSMAX"], "LSMIN": d["LSMIN"], "VCU": VCU, "VCL": VCL}

    @classmethod
    def initialize(cls, p, ctx):
        """At rest: the transducer lags at :math:`K_i u_i`, the washout state at their sum, V_S = 0."""
        sig.check_codes("ST2CUT", ctx, p["MODE"], "MODE", p["BUSR"], "BUSR", allow_none=False)
        sig.check_codes("ST2CUT", ctx, p["MODE2"], "MODE2", p["BUSR2"], "BUSR2", allow_none=True)
        sig.check_rest_output("ST2CUT", ctx, p["LSMAX"], p["LSMIN"], ("LSMAX", "LSMIN"))
        inputs, set_ = sig.initial_inputs(ctx)
        xl1 = p["K1"] * sig.signal_value(inputs, p, "in1")
        xl2 = p["K2"] * sig.signal_value(inputs, p, "in2")
        z = np.zeros(ctx.n)
        return InitResult({"xl1": xl1, "xl2": xl2, "xw": xl1 + xl2, "x1": z, "x2": z, "x3": z, "Vs": z, **set_})
