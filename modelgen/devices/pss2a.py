"""Dual-input (integral of accelerating power) stabilizer PSS2A (IEEE Std 421.5-2016 sec. 8.2; PSS/E "PSS2A").

Block diagram (421.5-2016 Figure 8-2, PSS2A/PSS2B without PSS2B's third lead-lag and with
PSS/E's input codes ``IC1``/``IC2``, :mod:`modelgen.devices.stabilizer_inputs`: 1 speed,
2 bus frequency, 3 electrical power, 4 accelerating power, 5 bus voltage, 6 its derivative):

.. math::
    a &= \\frac{sT_{W1}}{1+sT_{W1}}\\frac{sT_{W2}}{1+sT_{W2}}\\frac{1}{1+sT_6}\\,V_{SI1},\\qquad
    b = \\frac{sT_{W3}}{1+sT_{W3}}\\frac{sT_{W4}}{1+sT_{W4}}\\frac{K_{S2}}{1+sT_7}\\,V_{SI2}\\\\
    V_{ST} &= \\mathrm{clamp}\\Big(K_{S1}\\frac{1+sT_1}{1+sT_2}\\frac{1+sT_3}{1+sT_4}
             \\Big[\\Big(\\frac{1+sT_8}{(1+sT_9)^M}\\Big)^N (a + K_{S3} b) - b\\Big],\\;
             V_{STMIN},\\,V_{STMAX}\\Big)

(with speed and electrical power as inputs and :math:`K_{S2} = T_7/2H`, :math:`b` is the integral
of the electrical power and the bracket the integral of the accelerating power, the ramp-tracking
filter :math:`[(1+sT_8)/(1+sT_9)^M]^N` removing the mechanical power's ramps).  The output limit is
a plain (windup) clamp as drawn.  ``TW2 = 0`` / ``TW4 = 0`` bypass the second washout of a path
(PSS/E), ``T6 = 0`` / ``T7 = 0`` make the lag a gain, ``M = 0`` or ``N = 0`` bypasses the
ramp-tracking filter; :math:`M N \\le 8` (its chain of eight lead-lag slots: per stage one
:math:`(1+sT_8)/(1+sT_9)` and :math:`M-1` lags :math:`1/(1+sT_9)`, unused slots pass through).
Per unit on the machine base; initialized at rest (every state after a washout 0, V_ST = 0).
"""
from __future__ import annotations

import numpy as np

from cases.errors import BadInputError
from modelgen import blocks
from modelgen.device import DeviceModel, InitResult, Parameter, Role, Variable
from modelgen.devices import stabilizer_inputs as sig
from modelgen.registry import register

__all__ = ["PSS2A", "RTF_SLOTS"]

#: Lead-lag slots of the ramp-tracking filter (the largest M*N it represents).
RTF_SLOTS = 8


@register
class PSS2A(DeviceModel):
    role = Role.STABILIZER
    name = "pss2a"
    table = "stabilizers"
    prefix = "PSS"
    states = (
        Variable("xw1", "pu", "input 1, first washout state"),
        Variable("xw2", "pu", "input 1, second washout state"),
        Variable("x6", "pu", "input 1 lag (T6) state"),
        Variable("xw3", "pu", "input 2, first washout state"),
        Variable("xw4", "pu", "input 2, second washout state"),
        Variable("x7", "pu", "input 2 lag (K_S2, T7) state"),
    ) + tuple(Variable(f"xr{k}", "pu", f"ramp-tracking filter slot {k}") for k in range(1, RTF_SLOTS + 1)) + (
        Variable("x1", "pu", "first lead-lag state"),
        Variable("x2", "pu", "second lead-lag state"),
    ) + sig.MEASUREMENT_STATES
    algebraics = (Variable("Vs", "pu", "stabilizer output V_ST (limited)"),)
    inputs = sig.INPUTS
    parameters = (sig.weight_parameters("in1", "IC1") + sig.weight_parameters("in2", "IC2")
                  + sig.MEASUREMENT_PARAMETERS) + (
        Parameter("REMBUS1", "-", "-", "REMBUS_1", "remote bus of input 1 (0: own bus)", lo=0),
        Parameter("REMBUS2", "-", "-", "REMBUS_2", "remote bus of input 2 (0: own bus)", lo=0),
        Parameter("TW1", "s", "-", "T_W1", "input 1 washout 1", lo=1e-9),
        Parameter("TW2", "s", "-", "T_W2", "input 1 washout 2 (0: bypassed)", lo=0),
        Parameter("b2", "-", "-", "[T_W2=0]", "1 when washout 2 is bypassed", lo=0, hi=1),
        Parameter("T6", "s", "-", "T_6", "input 1 lag", lo=0),
        Parameter("TW3", "s", "-", "T_W3", "input 2 washout 1", lo=1e-9),
        Parameter("TW4", "s", "-", "T_W4", "input 2 washout 2 (0: bypassed)", lo=0),
        Parameter("b4", "-", "-", "[T_W4=0]", "1 when washout 4 is bypassed", lo=0, hi=1),
        Parameter("T7", "s", "-", "T_7", "input 2 lag", lo=0),
        Parameter("KS2", "pu", "-", "K_S2", "input 2 lag gain"),
        Parameter("KS3", "pu", "-", "K_S3", "input 2 gain into the ramp-tracking filter"),
    ) + tuple(p for k in range(1, RTF_SLOTS + 1) for p in (
        Parameter(f"tr{k}", "s", "-", f"T_r{k}", f"ramp-tracking slot {k} lag (T9 or 0)", lo=0),
        Parameter(f"rr{k}", "-", "-", f"r_{k}", f"ramp-tracking slot {k} lead ratio (T8/T9, 0 or 1)"))) + (
        Parameter("KS1", "pu", "-", "K_S1", "stabilizer gain"),
        Parameter("T2", "s", "-", "T_2", "first lag", lo=0),
        Parameter("r1", "-", "-", "T_1/T_2", "first lead-lag ratio"),
        Parameter("T4", "s", "-", "T_4", "second lag", lo=0),
        Parameter("r2", "-", "-", "T_3/T_4", "second lead-lag ratio"),
        Parameter("VSTMAX", "pu", "-", "V_STmax", "output maximum"),
        Parameter("VSTMIN", "pu", "-", "V_STmin", "output minimum"),
    )
    data = (
        Parameter("IC1", "-", "-", "IC_1", "input 1 signal code: 1 speed, 2 bus frequency, 3 electrical power, "
                  "4 accelerating power, 5 bus voltage, 6 its derivative", lo=1, hi=6),
        Parameter("REMBUS1", "-", "-", "REMBUS_1", "remote bus of a bus-voltage input 1 (0: own bus)", lo=0,
                  default=0.0),
        Parameter("IC2", "-", "-", "IC_2", "input 2 signal code (0: none; as IC1)", lo=0, hi=6),
        Parameter("REMBUS2", "-", "-", "REMBUS_2", "remote bus of a bus-voltage input 2 (0: own bus)", lo=0,
                  default=0.0),
        Parameter("M", "-", "-", "M", "ramp-tracking filter: lag order per stage (M N <= 8)", lo=0, hi=8),
        Parameter("N", "-", "-", "N", "ramp-tracking filter: number of stages (M N <= 8)", lo=0, hi=8),
        Parameter("TW1", "s", "-", "T_W1", "input 1 washout 1", lo=0, lo_open=True),
        Parameter("TW2", "s", "-", "T_W2", "input 1 washout 2 (0: bypassed)", lo=0),
        Parameter("T6", "s", "-", "T_6", "input 1 lag", lo=0),
        Parameter("TW3", "s", "-", "T_W3", "input 2 washout 1", lo=0, lo_open=True),
        Parameter("TW4", "s", "-", "T_W4", "input 2 washout 2 (0: bypassed)", lo=0),
        Parameter("T7", "s", "-", "T_7", "input 2 lag", lo=0),
        Parameter("KS2", "pu", "-", "K_S2", "input 2 lag gain (T7/2H for electrical power)"),
        Parameter("KS3", "pu", "-", "K_S3", "input 2 gain into the ramp-tracking filter"),
        Parameter("T8", "s", "-", "T_8", "ramp-tracking filter lead", lo=0),
        Parameter("T9", "s", "-", "T_9", "ramp-tracking filter lag", lo=0),
        Parameter("KS1", "pu", "-", "K_S1", "stabilizer gain"),
        Parameter("T1", "s", "-", "T_1", "first lead", lo=0),
        Parameter("T2", "s", "-", "T_2", "first lag", lo=0),
        Parameter("T3", "s", "-", "T_3", "second lead", lo=0),
        Parameter("T4", "s", "-", "T_4", "second lag", lo=0),
        Parameter("VSTMAX", "pu", "-", "V_STmax", "output maximum", finite=False),
        Parameter("VSTMIN", "pu", "-", "V_STmin", "output minimum", finite=False),
    )
    lead_lags = (("T8", "T9"), ("T1", "T2"), ("T3", "T4"))
    ordered = (("VSTMAX", "VSTMIN"),)
    gives = {"Vs": "Vs"}
    takes = sig.TAKES

    @classmethod
    def mass(cls, p):
        return {"xw1": p["TW1"], "xw2": p["TW2"], "x6": p["T6"], "xw3": p["TW3"], "xw4": p["TW4"], "x7": p["T7"],
                **{f"xr{k}": p[f"tr{k}"] for k in range(1, RTF_SLOTS + 1)}, "x1": p["T2"], "x2": p["T4"],
                **sig.measurement_mass(p)}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        u1, u2 = sig.signal(w, p, "in1", x), sig.signal(w, p, "in2", x)
        w1 = blocks.washout_output(x["xw1"], u1)
        w2 = (1 - p["b2"]) * blocks.washout_output(x["xw2"], w1) + p["b2"] * w1
        w3 = blocks.washout_output(x["xw3"], u2)
        w4 = (1 - p["b4"]) * blocks.washout_output(x["xw4"], w3) + p["b4"] * w3
        a, b = x["x6"], x["x7"]
        rhs = {"xw1": blocks.lag_rhs(x["xw1"], u1), "xw2": blocks.lag_rhs(x["xw2"], w1),
               "x6": blocks.lag_rhs(x["x6"], w2), "xw3": blocks.lag_rhs(x["xw3"], u2),
               "xw4": blocks.lag_rhs(x["xw4"], w3), "x7": blocks.lag_rhs(x["x7"], w4, p["KS2"]),
               **sig.measurement_rhs(x, w)}
        v = a + p["KS3"] * b
        for k in range(1, RTF_SLOTS + 1):                       # [(1+sT8)/(1+sT9)^M]^N
            rhs[f"xr{k}"] = blocks.lag_rhs(x[f"xr{k}"], v)
            v = blocks.lead_lag_output(x[f"xr{k}"], v, p[f"rr{k}"])
        e = p["KS1"] * (v - b)
        v1 = blocks.lead_lag_output(x["x1"], e, p["r1"])
        v2 = blocks.lead_lag_output(x["x2"], v1, p["r2"])
        rhs["x1"], rhs["x2"] = blocks.lag_rhs(x["x1"], e), blocks.lag_rhs(x["x2"], v1)
        return rhs, {"Vs": blocks.clamp(v2, p["VSTMIN"], p["VSTMAX"]) - y["Vs"]}, None

    @classmethod
    def parameters_from(cls, data, n, info):
        d = data
        M, N = d["M"], d["N"]
        bad = np.flatnonzero((M != np.round(M)) | (N != np.round(N)) | (M * N > RTF_SLOTS))
        if bad.size:
            k = bad[0]
            raise BadInputError(f"PSS2A: M = {M[k]:g}, N = {N[k]:g}: the ramp-tracking filter needs integers "
                                f"with M N <= {RTF_SLOTS}")
        slots = {}
        lead = blocks.lead_lag_ratio(d["T8"], d["T9"])
        for k in range(RTF_SLOTS):
            used = (M > 0) & (N > 0) & (k < M * N)
            first = used & (k % np.maximum(M, 1) == 0)
            slots[f"tr{k + 1}"] = np.where(used, d["T9"], 0.0)
            slots[f"rr{k + 1}"] = np.where(first, lead, np.where(used, 0.0, 1.0))
        return {"IC1": d["IC1"], **sig.weights("in1", d["IC1"]), "IC2": d["IC2"], **sig.weights("in2", d["IC2"]),
                **sig.measurement_parameters([d["IC1"], d["IC2"]], info),
                "REMBUS1": d["REMBUS1"], "REMBUS2": d["REMBUS2"],
                "TW1": d["TW1"], "TW2": d["TW2"], "b2": (d["TW2"] == 0).astype(float), "T6": d["T6"],
                "TW3": d["TW3"], "TW4": d["TW4"], "b4": (d["TW4"] == 0).astype(float), "T7": d["T7"],
                "KS2": d["KS2"], "KS3": d["KS3"], **slots, "KS1": d["KS1"],
                "T2": d["T2"], "r1": blocks.lead_lag_ratio(d["T1"], d["T2"]),
                "T4": d["T4"], "r2": blocks.lead_lag_ratio(d["T3"], d["T4"]),
                "VSTMAX": d["VSTMAX"], "VSTMIN": d["VSTMIN"]}

    @classmethod
    def initialize(cls, p, ctx):
        """At rest: the first washout of each path at its input's value, every other state 0."""
        sig.check_codes("PSS2A", ctx, p["IC1"], "IC1", p["REMBUS1"], "REMBUS1", allow_none=False)
        sig.check_codes("PSS2A", ctx, p["IC2"], "IC2", p["REMBUS2"], "REMBUS2", allow_none=True)
        sig.check_rest_output("PSS2A", ctx, p["VSTMAX"], p["VSTMIN"], ("VSTMAX", "VSTMIN"))
        inputs, set_ = sig.initial_inputs(ctx)
        z = np.zeros(ctx.n)
        values = {v: z for v in cls.names("states") + cls.names("algebraics")}
        values["xw1"] = sig.signal_value(inputs, p, "in1")
        values["xw3"] = sig.signal_value(inputs, p, "in2")
        return InitResult({**values, **set_})
