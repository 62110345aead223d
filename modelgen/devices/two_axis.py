"""Two-axis synchronous machine (thesis Appendix A.1, eq. A.1-A.8; Sauer & Pai 1998, sec. 7.1.1).

States (machine base): speed deviation :math:`\\Delta\\omega` (pu), rotor angle
:math:`\\delta` (rad), transient voltages :math:`E'_q, E'_d` (pu).

.. math::
    2H\\,\\dot{\\Delta\\omega} &= T_m - T_e - K_D\\,\\Delta\\omega            && (A.1)\\\\
    \\dot\\delta &= \\omega_0\\,\\Delta\\omega                                  && (A.2)\\\\
    T'_{d0}\\dot E'_q &= -E'_q - (x_d - x'_d) i_d + E_{fd}                     && (A.3)\\\\
    T'_{q0}\\dot E'_d &= -E'_d + (x_q - x'_q) i_q                              && (A.4)\\\\
    T_e &= E'_d i_d + E'_q i_q - (x'_d - x'_q) i_d i_q                          && (A.5)\\\\
    v_d &= -r_a i_d + x'_q i_q + E'_d,\\quad v_q = -r_a i_q - x'_d i_d + E'_q    && (A.6, A.7)

Ports: ``omega``, ``delta`` (states), ``Pe`` and ``XadIfd`` (algebraic variables, so that an
exciter or stabilizer can take them):

.. math::
    P_e &= v_d i_d + v_q i_q \\qquad\\text{(terminal electrical power, machine base)}\\\\
    X_{ad}I_{fd} &= E'_q + (x_d - x'_d)\\,i_d \\qquad\\text{(field current, in the exciter's
    per unit: 1 pu is the field current of 1 pu air-gap voltage on the air-gap line)}

(without saturation the steady-state field current equals E_fd).

Assumptions: no saturation, no subtransient circuits, stator transients and speed
voltage variations neglected (T_e taken equal to air-gap power).  Impedances,
H and K_D on the machine base; the injected current is converted to the system
base with ``s_ratio = S_machine / S_system``.
"""
from __future__ import annotations

import math

import numpy as np

from modelgen.device import TERMINAL_IM, TERMINAL_RE, DeviceModel, InitResult, Parameter, Role, Variable, from_port
from modelgen.frames import machine_to_network, network_to_machine, rotation_to_machine
from modelgen.registry import register

__all__ = ["TwoAxisMachine", "stator_currents"]


def stator_currents(vd, vq, Ed1, Eq1, ra, xd1, xq1):
    """Solve eq. A.6-A.7 for (i_d, i_q)."""
    det = ra * ra + xd1 * xq1
    id_ = (ra * (Ed1 - vd) + xq1 * (Eq1 - vq)) / det
    iq = (ra * (Eq1 - vq) - xd1 * (Ed1 - vd)) / det
    return id_, iq


@register
class TwoAxisMachine(DeviceModel):
    role = Role.MACHINE
    name = "two_axis"
    table = "machines"
    prefix = "G"
    injects = True
    states = (
        Variable("omega", "pu", "rotor speed deviation from synchronous"),
        Variable("delta", "rad", "rotor angle (q axis vs network D axis)"),
        Variable("Eq1", "pu", "q-axis transient voltage E'_q"),
        Variable("Ed1", "pu", "d-axis transient voltage E'_d"),
    )
    algebraics = (
        Variable("Pe", "pu mach", "electrical power at the terminals (machine base)"),
        Variable("XadIfd", "pu", "field current X_ad I_fd (exciter per unit)"),
    )
    inputs = (
        Variable("Vre", "pu", "terminal voltage, D component"),
        Variable("Vim", "pu", "terminal voltage, Q component"),
        Variable("Efd", "pu", "field voltage (exciter output or constant)"),
        Variable("Tm", "pu", "mechanical torque"),
    )
    parameters = (
        Parameter("ra", "pu", "machine", "r_a", "stator resistance", lo=0),
        Parameter("xd", "pu", "machine", "x_d", "d-axis synchronous reactance", lo=0),
        Parameter("xd1", "pu", "machine", "x'_d", "d-axis transient reactance", lo=1e-6),
        Parameter("xq", "pu", "machine", "x_q", "q-axis synchronous reactance", lo=0),
        Parameter("xq1", "pu", "machine", "x'_q", "q-axis transient reactance", lo=1e-6),
        Parameter("Td10", "s", "-", "T'_d0", "d-axis open-circuit transient time constant", lo=1e-6),
        Parameter("Tq10", "s", "-", "T'_q0", "q-axis open-circuit transient time constant", lo=1e-6),
        Parameter("H", "s", "machine", "H", "inertia constant", lo=1e-6),
        Parameter("D", "pu", "machine", "K_D", "damping coefficient", lo=0),
        Parameter("s_ratio", "-", "-", "S_m/S_b", "machine MVA base over system MVA base", lo=0),
        Parameter("omega0", "rad/s", "-", "omega_0", "synchronous speed", lo=0),
    )
    data = (
        Parameter("mva_base", "MVA", "-", "S_m", "machine base", lo=0, lo_open=True),
        Parameter("ra", "pu mach", "machine", "r_a", "stator resistance", lo=0, default=0.0),
        Parameter("xd", "pu mach", "machine", "x_d", "d-axis synchronous reactance", lo=0, lo_open=True),
        Parameter("xd1", "pu mach", "machine", "x'_d", "d-axis transient reactance", lo=0, lo_open=True),
        Parameter("xq", "pu mach", "machine", "x_q", "q-axis synchronous reactance", lo=0, lo_open=True),
        Parameter("xq1", "pu mach", "machine", "x'_q", "q-axis transient reactance", lo=0, lo_open=True),
        Parameter("Td10", "s", "-", "T'_d0", "d-axis open-circuit transient time constant", lo=0,
                  lo_open=True),
        Parameter("Tq10", "s", "-", "T'_q0", "q-axis open-circuit transient time constant", lo=0,
                  lo_open=True),
        Parameter("H", "s", "machine", "H", "inertia constant (MW s / MVA)", lo=0, lo_open=True),
        Parameter("D", "pu mach", "machine", "K_D", "damping coefficient (pu torque / pu speed)", lo=0,
                  default=0.0),
    )
    gives = {"omega": "omega", "delta": "delta", "Pe": "Pe", "XadIfd": "XadIfd"}
    takes = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM, "Efd": from_port(Role.EXCITER, "Efd"),
             "Tm": from_port(Role.GOVERNOR, "Tm")}

    @classmethod
    def mass(cls, p):
        return {"omega": 2 * p["H"], "delta": 1, "Eq1": p["Td10"], "Ed1": p["Tq10"]}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        vd, vq = network_to_machine(w["Vre"], w["Vim"], x["delta"])
        id_, iq = stator_currents(vd, vq, x["Ed1"], x["Eq1"], p["ra"], p["xd1"], p["xq1"])
        Te = x["Ed1"] * id_ + x["Eq1"] * iq - (p["xd1"] - p["xq1"]) * id_ * iq        # (A.5)
        rhs = {
            "omega": w["Tm"] - Te - p["D"] * x["omega"],                                 # (A.1)
            "delta": p["omega0"] * x["omega"],                                           # (A.2)
            "Eq1": -x["Eq1"] - (p["xd"] - p["xd1"]) * id_ + w["Efd"],                    # (A.3)
            "Ed1": -x["Ed1"] + (p["xq"] - p["xq1"]) * iq,                                # (A.4)
        }
        res = {"Pe": vd * id_ + vq * iq - y["Pe"],
               "XadIfd": x["Eq1"] + (p["xd"] - p["xd1"]) * id_ - y["XadIfd"]}
        i_re, i_im = machine_to_network(id_, iq, x["delta"])
        return rhs, res, (p["s_ratio"] * i_re, p["s_ratio"] * i_im)

    @classmethod
    def parameters_from(cls, data, n, info):
        return {**{k: data[k] for k in ("ra", "xd", "xd1", "xq", "xq1", "Td10", "Tq10", "H", "D")},
                "s_ratio": data["mva_base"] / info.base_mva,
                "omega0": np.full(n, 2 * math.pi * info.frequency_hz)}

    @classmethod
    def initialize(cls, p, ctx):
        """States, E_fd and T_m from the terminal voltage and generation (system pu) of ``ctx``.

        The rotor angle is the angle of :math:`E_Q = V + (r_a + j x_q) I` (machine pu).
        """
        v = ctx.v
        i_m = np.conj(ctx.s / v) / p["s_ratio"]
        delta = np.angle(v + (p["ra"] + 1j * p["xq"]) * i_m)
        rot = rotation_to_machine(delta)
        vdq, idq = v * rot, i_m * rot
        vd, vq, id_, iq = vdq.real, vdq.imag, idq.real, idq.imag
        Ed1 = vd + p["ra"] * id_ - p["xq1"] * iq
        Eq1 = vq + p["ra"] * iq + p["xd1"] * id_
        Efd = Eq1 + (p["xd"] - p["xd1"]) * id_
        Te = Ed1 * id_ + Eq1 * iq - (p["xd1"] - p["xq1"]) * id_ * iq
        return InitResult({"omega": np.zeros_like(delta), "delta": delta, "Eq1": Eq1, "Ed1": Ed1,
                           "Pe": vd * id_ + vq * iq, "XadIfd": Efd, "Efd": Efd, "Tm": Te})
