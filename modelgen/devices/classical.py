"""Classical machine: constant voltage :math:`E'` behind :math:`x'_d` (thesis A.5, eq. A.28-A.31).

States: :math:`\\Delta\\omega` (pu), :math:`\\delta` (rad).  The internal voltage lies on
the q axis, :math:`E'\\angle\\delta = V + j x'_d I` (A.30); :math:`r_a` is neglected.

.. math::
    2H\\,\\dot{\\Delta\\omega} = T_m - T_e - K_D\\Delta\\omega,\\qquad
    \\dot\\delta = \\omega_0\\Delta\\omega,\\qquad T_e = E' i_q

with :math:`i_d = (E' - v_q)/x'_d`, :math:`i_q = v_d/x'_d` (machine base).  Port ``Pe`` (an
algebraic variable, for a stabilizer to take): the terminal electrical power
:math:`P_e = v_d i_d + v_q i_q`, machine base (equal to :math:`T_e` as r_a = 0).
"""
from __future__ import annotations

import math

import numpy as np

from modelgen.device import TERMINAL_IM, TERMINAL_RE, DeviceModel, InitResult, Parameter, Role, Variable, from_port
from modelgen.frames import machine_to_network, network_to_machine
from modelgen.registry import register

__all__ = ["ClassicalMachine"]


@register
class ClassicalMachine(DeviceModel):
    role = Role.MACHINE
    name = "classical"
    table = "machines"
    prefix = "G"
    injects = True
    states = (
        Variable("omega", "pu", "rotor speed deviation from synchronous"),
        Variable("delta", "rad", "rotor angle of the internal voltage"),
    )
    algebraics = (Variable("Pe", "pu mach", "electrical power at the terminals (machine base)"),)
    inputs = (
        Variable("Vre", "pu", "terminal voltage, D component"),
        Variable("Vim", "pu", "terminal voltage, Q component"),
        Variable("Tm", "pu", "mechanical torque"),
    )
    parameters = (
        Parameter("xd1", "pu", "machine", "x'_d", "transient reactance", lo=1e-9),
        Parameter("H", "s", "machine", "H", "inertia constant", lo=1e-9),
        Parameter("D", "pu", "machine", "K_D", "damping coefficient", lo=0),
        Parameter("E", "pu", "machine", "E'", "internal voltage magnitude (from initialization)", lo=0),
        Parameter("s_ratio", "-", "-", "S_m/S_b", "machine MVA base over system MVA base", lo=0),
        Parameter("omega0", "rad/s", "-", "omega_0", "synchronous speed", lo=0),
    )
    data = (
        Parameter("mva_base", "MVA", "-", "S_m", "machine base", lo=0, lo_open=True),
        Parameter("xd1", "pu mach", "machine", "x'_d", "transient reactance", lo=0, lo_open=True),
        Parameter("H", "s", "machine", "H", "inertia constant (MW s / MVA)", lo=0, lo_open=True),
        Parameter("D", "pu mach", "machine", "K_D", "damping coefficient (pu torque / pu speed)", lo=0,
                  default=0.0),
    )
    gives = {"omega": "omega", "delta": "delta", "Pe": "Pe"}
    takes = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM, "Tm": from_port(Role.GOVERNOR, "Tm")}

    @classmethod
    def mass(cls, p):
        return {"omega": 2 * p["H"], "delta": 1}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        vd, vq = network_to_machine(w["Vre"], w["Vim"], x["delta"])
        id_ = (p["E"] - vq) / p["xd1"]
        iq = vd / p["xd1"]
        Te = p["E"] * iq                                                                  # (A.31)
        rhs = {"omega": w["Tm"] - Te - p["D"] * x["omega"], "delta": p["omega0"] * x["omega"]}
        i_re, i_im = machine_to_network(id_, iq, x["delta"])
        return rhs, {"Pe": vd * id_ + vq * iq - y["Pe"]}, (p["s_ratio"] * i_re, p["s_ratio"] * i_im)

    @classmethod
    def parameters_from(cls, data, n, info):
        return {"xd1": data["xd1"], "H": data["H"], "D": data["D"], "E": np.zeros(n),
                "s_ratio": data["mva_base"] / info.base_mva,
                "omega0": np.full(n, 2 * math.pi * info.frequency_hz)}

    @classmethod
    def initialize(cls, p, ctx):
        """Internal voltage (A.30), angle and mechanical torque from the power flow."""
        v = ctx.v
        i_m = np.conj(ctx.s / v) / p["s_ratio"]
        e = v + 1j * p["xd1"] * i_m
        pe = (e * np.conj(i_m)).real
        return InitResult({"omega": np.zeros(len(v)), "delta": np.angle(e), "Pe": pe, "Tm": pe},
                          {"E": np.abs(e)})
