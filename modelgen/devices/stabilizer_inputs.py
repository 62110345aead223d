"""The input signals of the PSS/E stabilizers (IEEEST, ST2CUT, PSS2A): one selection, shared.

Not a device model (it registers nothing); the stabilizer files use it.  PSS/E's input code
(IEEEST ``MODE``, ST2CUT ``MODE``/``MODE2``, PSS2A ``IC1``/``IC2``; PSS/E Model Library,
IEEEST/ST2CUT/PSS2A, "input signal code"):

====  =============================================  ==========================================
code  signal                                          here
====  =============================================  ==========================================
0     none (ST2CUT's and PSS2A's second input only)  zero
1     rotor speed deviation (pu)                     the machine's ``omega`` port
2     bus frequency deviation (pu)                   :math:`\\dot\theta_m/\\omega_0` of the measured
                                                     terminal voltage (below)
3     electrical power (pu on the machine base)      the machine's ``Pe`` port
4     accelerating power :math:`P_m - P_e` (pu mach)  the governor's ``Tm`` minus ``Pe``
5     bus voltage magnitude (pu)                     :math:`|V|` of the terminal bus
6     derivative of the bus voltage (pu/s)            :math:`d|V_m|/dt` of the measured voltage
====  =============================================  ==========================================

The bus signals of codes 2 and 6 come from one measurement of the terminal voltage phasor,
the lag :math:`T_F\\dot V_m = V - V_m` (complex, states ``vmre``/``vmim``, :data:`T_MEASURE` = 0.02 s
as ANDES's ``BusFreq``; PSS/E's own bus-frequency filter is not documented in the model
library, so these codes may differ from PSS/E in the first cycles): the angle and magnitude rates
of :math:`V_m` in closed form, :math:`\\dot\theta_m = \\mathrm{Im}(\bar V_m \\dot V_m)/|V_m|^2`,
:math:`d|V_m|/dt = \\mathrm{Re}(\bar V_m \\dot V_m)/|V_m|` with :math:`\\dot V_m = (V - V_m)/T_F`, so
no angle is unwrapped; linearized, :math:`\\Delta f = s\\,\\Delta\theta/(\\omega_0(1+sT_F))` and
:math:`d|V|/dt = s\\,\\Delta|V|/(1+sT_F)`.  Without codes 2 or 6 the measurement is algebraic
(:math:`V_m = V`) and adds no state.

A remote bus (``BUSR``, ``REMBUS``) other than 0 or the machine's own bus is refused for the
bus signals (codes 2, 5, 6); PSS/E ignores it for the machine signals (1, 3, 4).  Without a
governor at the bus the mechanical power of code 4 is a constant input, set at initialization
to the electrical power (the machine's T_m is then constant too; the offset of its stator losses
is a constant the stabilizer's washout removes).  The selection is a set of 0/1 weights per
input slot (numeric parameters ``<slot>_ws``, ``_wf``, ``_wp``, ``_wa``, ``_wv``, ``_wd``), so
the signal is one expression
:math:`w_s\\Delta\\omega + w_f\\Delta f + w_p P_e + w_a (P_m - P_e) + w_v |V| + w_d\\,d|V_m|/dt`.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from modelgen.device import TERMINAL_IM, TERMINAL_RE, DeviceInitError, Parameter, Role, Variable, from_port

__all__ = ["CODES", "MODELLED", "INPUTS", "TAKES", "T_MEASURE", "MEASUREMENT_STATES", "MEASUREMENT_PARAMETERS",
           "weight_parameters", "weights", "measurement_parameters", "measurement_mass", "measurement_rhs",
           "signal", "signal_value", "check_codes", "check_rest_output", "initial_inputs", "voltage_cutoff",
           "cutoff_bounds"]

CODES = {0: "no input", 1: "rotor speed deviation", 2: "bus frequency deviation", 3: "electrical power",
         4: "accelerating power", 5: "bus voltage", 6: "derivative of the bus voltage"}
MODELLED = (0, 1, 2, 3, 4, 5, 6)

#: Time constant of the terminal-voltage measurement behind codes 2 and 6 (s; ANDES BusFreq's T_f).
T_MEASURE = 0.02

MEASUREMENT_STATES = (
    Variable("vmre", "pu", "measured terminal voltage, D component (codes 2, 6)"),
    Variable("vmim", "pu", "measured terminal voltage, Q component (codes 2, 6)"),
)
MEASUREMENT_PARAMETERS = (
    Parameter("TF", "s", "-", "T_F", "voltage measurement lag (0 when no input needs it)", lo=0),
    Parameter("w0", "rad/s", "-", "omega_0", "synchronous speed", lo=0),
)
_BUS_SIGNALS = (2, 5, 6)

INPUTS = (
    Variable("omega", "pu", "machine speed deviation"),
    Variable("Pe", "pu mach", "machine electrical power (machine base)"),
    Variable("Pm", "pu mach", "mechanical power (the governor's T_m; constant without one)"),
    Variable("Vre", "pu", "terminal voltage, D component"),
    Variable("Vim", "pu", "terminal voltage, Q component"),
)
TAKES = {"omega": from_port(Role.MACHINE, "omega"), "Pe": from_port(Role.MACHINE, "Pe"),
         "Pm": from_port(Role.GOVERNOR, "Tm"), "Vre": TERMINAL_RE, "Vim": TERMINAL_IM}

_KINDS = (("ws", 1), ("wf", 2), ("wp", 3), ("wa", 4), ("wv", 5), ("wd", 6))


def weight_parameters(slot: str, code_name: str) -> tuple[Parameter, ...]:
    """The numeric parameters of one input slot: its code and its six 0/1 weights."""
    return (Parameter(code_name, "-", "-", code_name, "input signal code (0-6)", lo=0, hi=6),) + tuple(
        Parameter(f"{slot}_{k}", "-", "-", f"[{code_name}={c}]", f"1 when the input is the {CODES[c]}", lo=0, hi=1)
        for k, c in _KINDS)


def weights(slot: str, code: np.ndarray) -> dict[str, np.ndarray]:
    """0/1 weights of ``slot`` for the codes (an unmodelled code gets zeros; refused at init)."""
    code = np.asarray(code, float)
    return {f"{slot}_{k}": (code == c).astype(float) for k, c in _KINDS}


def measurement_parameters(codes, info) -> dict[str, np.ndarray]:
    """``TF`` (:data:`T_MEASURE` where a slot's code is 2 or 6, else 0) and ``w0``."""
    codes = [np.asarray(c, float) for c in codes]
    used = np.zeros(codes[0].shape, bool)
    for c in codes:
        used |= (c == 2) | (c == 6)
    return {"TF": np.where(used, T_MEASURE, 0.0), "w0": np.full(codes[0].shape, 2 * np.pi * info.frequency_hz)}


def measurement_mass(p) -> dict:
    return {"vmre": p["TF"], "vmim": p["TF"]}


def measurement_rhs(x, w) -> dict:
    return {"vmre": w["Vre"] - x["vmre"], "vmim": w["Vim"] - x["vmim"]}


def _rates(x, w, p):
    """(bus frequency deviation, d|V_m|/dt) of the measured voltage (0 when the measurement is algebraic)."""
    mre, mim = x["vmre"], x["vmim"]
    dre, dim = w["Vre"] - mre, w["Vim"] - mim                 # T_F dV_m/dt
    m2 = ca.fmax(mre ** 2 + mim ** 2, 1e-12)
    tf = ca.fmax(p["TF"], 1e-12)
    on = p["TF"] > 0
    freq = ca.if_else(on, (mre * dim - mim * dre) / (m2 * tf * p["w0"]), 0.0)
    dv = ca.if_else(on, (mre * dre + mim * dim) / (ca.sqrt(m2) * tf), 0.0)
    return freq, dv


def signal(w, p, slot: str, x):
    """The selected signal of ``slot`` (CasADi); ``x`` holds the measurement states."""
    vt = ca.sqrt(w["Vre"] ** 2 + w["Vim"] ** 2)
    freq, dv = _rates(x, w, p)
    return (p[f"{slot}_ws"] * w["omega"] + p[f"{slot}_wf"] * freq + p[f"{slot}_wp"] * w["Pe"]
            + p[f"{slot}_wa"] * (w["Pm"] - w["Pe"]) + p[f"{slot}_wv"] * vt + p[f"{slot}_wd"] * dv)


def signal_value(inputs, p, slot: str) -> np.ndarray:
    """The selected signal of ``slot`` at rest (numpy; the frequency deviation and dV/dt are 0)."""
    vt = np.hypot(inputs["Vre"], inputs["Vim"])
    return (p[f"{slot}_ws"] * inputs["omega"] + p[f"{slot}_wp"] * inputs["Pe"]
            + p[f"{slot}_wa"] * (inputs["Pm"] - inputs["Pe"]) + p[f"{slot}_wv"] * vt)


def check_codes(model: str, ctx, code: np.ndarray, code_name: str, remote: np.ndarray, remote_name: str,
                *, allow_none: bool) -> None:
    """:class:`DeviceInitError` for an unmodelled code, a remote bus signal or a missing ``Pe``."""
    code = np.asarray(code, float)
    for i, c in enumerate(code):
        where = f"{model} {ctx.labels[i]}"
        if c != int(c) or int(c) not in CODES or (int(c) == 0 and not allow_none):
            raise DeviceInitError(f"{where}: {code_name} = {c:g} is no input signal code of {model} "
                                  f"({', '.join(f'{k} {v}' for k, v in CODES.items() if k or allow_none)})")
        c = int(c)
        r = int(remote[i])
        if c in _BUS_SIGNALS and r not in (0, int(ctx.bus[i])):
            raise DeviceInitError(f"{where}: {code_name} = {c} ({CODES[c]}) at the remote bus {remote_name} = {r} "
                                  f"is not modelled; only the machine's own bus {int(ctx.bus[i])} (or 0)")
        if c in (3, 4) and not bool(np.asarray(ctx.known["Pe"])[i]):
            raise DeviceInitError(f"{where}: {code_name} = {c} ({CODES[c]}) needs the electrical power Pe of the "
                                  f"machine at bus {int(ctx.bus[i])}, and no machine there gives it")


def check_rest_output(model: str, ctx, hi: np.ndarray, lo: np.ndarray, names: tuple[str, str]) -> None:
    """:class:`DeviceInitError` when the output limits exclude 0, the output at rest (the exciter was
    initialized with V_S = 0)."""
    hi, lo = np.asarray(hi, float), np.asarray(lo, float)
    bad = np.flatnonzero((hi < 0) | (lo > 0))
    if bad.size:
        i = int(bad[0])
        raise DeviceInitError(f"{model} {ctx.labels[i]}: the output limits [{names[1]}, {names[0]}] = "
                              f"[{lo[i]:g}, {hi[i]:g}] exclude 0, its output at rest")


def initial_inputs(ctx) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(the input values to evaluate the signals at, the values ``initialize`` must set).

    The latter: the voltage measurement states at the terminal voltage and, without a governor,
    the constant ``Pm`` at the initial ``Pe``.
    """
    inputs = {k: np.asarray(v, float) for k, v in ctx.inputs.items()}
    unset = ~np.asarray(ctx.known["Pm"], bool)
    out = {"vmre": inputs["Vre"], "vmim": inputs["Vim"]}      # the voltage measurement at rest
    if np.any(unset):
        inputs["Pm"] = np.where(unset, inputs["Pe"], inputs["Pm"])
        out["Pm"] = inputs["Pm"]    # where a governor gives it, its own T_m is written back unchanged
    return inputs, out


def cutoff_bounds(VCU: np.ndarray, VCL: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PSS/E's output cutoff band: ``VCU = 0`` (or VCL = 0) means no upper (lower) bound."""
    VCU = np.asarray(VCU, float)
    VCL = np.asarray(VCL, float)
    return np.where(VCU == 0, 1e9, VCU), np.where(VCL == 0, -1e9, VCL)


def voltage_cutoff(vss, w, VCU, VCL):
    """:math:`V_s = V_{SS}` while :math:`V_{CL} < |V| < V_{CU}`, else 0 (PSS/E IEEEST/ST2CUT output logic)."""
    vt = ca.sqrt(w["Vre"] ** 2 + w["Vim"] ** 2)
    return ca.if_else(ca.logic_and(vt > VCL, vt < VCU), vss, 0.0)
