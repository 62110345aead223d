"""GENCLS: classical machine, constant voltage behind the source impedance (PSS/E Model Library, "GENCLS").

PSS/E Model Library (chapter "Generator Models", GENCLS): a constant internal voltage
:math:`E'` behind :math:`r_a + jX'_d`, where PSS/E takes both from the generator's ZSOURCE in the
RAW file (the DYR record carries only H and D); machine base; two states:

.. math::
    v_d &= -r_a i_d + X'_d i_q,\\qquad v_q = -r_a i_q - X'_d i_d + E' \\\\
    T_e &= E' i_q,\\qquad 2H\\,\\dot{\\Delta\\omega} = \\frac{P_m - D\\,\\Delta\\omega}{1 + \\Delta\\omega} - T_e,
        \\qquad \\dot\\delta = \\omega_0\\Delta\\omega

The swing equation is PSS/E's (mechanical power divided by speed, as
:mod:`modelgen.devices.genrou`); that and :math:`r_a` are what set it apart from the
``classical`` model of the thesis.  Ports ``omega``, ``delta`` and ``Pe`` (terminal electrical
power, machine base, an algebraic variable); takes ``Tm`` (mechanical power) from a governor,
else a constant.  :math:`E'` is a parameter set by the initialization.
"""
from __future__ import annotations

import math

import numpy as np

from modelgen.device import TERMINAL_IM, TERMINAL_RE, DeviceModel, InitResult, Parameter, Role, Variable, from_port
from modelgen.devices.genrou import _COMMON_DATA, swing_rhs, terminal_current
from modelgen.devices.two_axis import stator_currents
from modelgen.frames import machine_to_network, network_to_machine
from modelgen.registry import register

__all__ = ["GENCLS"]


@register
class GENCLS(DeviceModel):
    """PSS/E GENCLS classical machine (see the module docstring)."""

    role = Role.MACHINE
    name = "gencls"
    table = "machines"
    prefix = "G"
    injects = True
    dyr_model = "GENCLS"
    dyr = {"gen:MBASE": "mva_base", "gen:ZR": "ra", "gen:ZX": "xd1", "H": "H", "D": "D"}
    states = (
        Variable("omega", "pu", "rotor speed deviation from synchronous"),
        Variable("delta", "rad", "rotor angle of the internal voltage"),
    )
    algebraics = (Variable("Pe", "pu mach", "electrical power at the terminals (machine base)"),)
    inputs = (
        Variable("Vre", "pu", "terminal voltage, D component"),
        Variable("Vim", "pu", "terminal voltage, Q component"),
        Variable("Tm", "pu", "mechanical power P_m (machine base)"),
    )
    parameters = (
        Parameter("ra", "pu", "machine", "r_a", "source resistance", lo=0),
        Parameter("xd1", "pu", "machine", "X'_d", "source reactance", lo=1e-9),
        Parameter("H", "s", "machine", "H", "inertia constant", lo=1e-9),
        Parameter("D", "pu", "machine", "D", "speed damping", lo=0),
        Parameter("E", "pu", "machine", "E'", "internal voltage magnitude (from initialization)", lo=0),
        Parameter("s_ratio", "-", "-", "S_m/S_b", "machine MVA base over system MVA base", lo=0),
        Parameter("omega0", "rad/s", "-", "omega_0", "synchronous speed", lo=0),
    )
    data = _COMMON_DATA + (
        Parameter("xd1", "pu mach", "machine", "X'_d", "source reactance (PSS/E ZSOURCE X)", lo=0, lo_open=True),
        Parameter("H", "s", "machine", "H", "inertia constant (MW s / MVA)", lo=0, lo_open=True),
        Parameter("D", "pu mach", "machine", "D", "speed damping (pu power / pu speed)", lo=0, default=0.0),
    )
    gives = {"omega": "omega", "delta": "delta", "Pe": "Pe"}
    takes = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM, "Tm": from_port(Role.GOVERNOR, "Tm")}

    @classmethod
    def mass(cls, p):
        return {"omega": 2 * p["H"], "delta": 1}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        vd, vq = network_to_machine(w["Vre"], w["Vim"], x["delta"])
        id_, iq = stator_currents(vd, vq, 0.0, p["E"], p["ra"], p["xd1"], p["xd1"])
        rhs = {"omega": swing_rhs(w["Tm"], p["E"] * iq, p["D"], x["omega"]), "delta": p["omega0"] * x["omega"]}
        i_re, i_im = machine_to_network(id_, iq, x["delta"])
        return rhs, {"Pe": vd * id_ + vq * iq - y["Pe"]}, (p["s_ratio"] * i_re, p["s_ratio"] * i_im)

    @classmethod
    def parameters_from(cls, data, n, info):
        return {"ra": data["ra"], "xd1": data["xd1"], "H": data["H"], "D": data["D"], "E": np.zeros(n),
                "s_ratio": data["mva_base"] / info.base_mva, "omega0": np.full(n, 2 * math.pi * info.frequency_hz)}

    @classmethod
    def initialize(cls, p, ctx):
        """:math:`E'\\angle\\delta = V + (r_a + jX'_d) I`; :math:`P_m = T_e = \\mathrm{Re}(E' I^*)`."""
        i_m = terminal_current(p, ctx)
        e = ctx.v + (p["ra"] + 1j * p["xd1"]) * i_m
        return InitResult({"omega": np.zeros(len(e)), "delta": np.angle(e), "Pe": (ctx.v * np.conj(i_m)).real,
                           "Tm": (e * np.conj(i_m)).real}, {"E": np.abs(e)})
