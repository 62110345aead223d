"""GENSAL: salient-pole machine with quadratic saturation on the d axis (PSS/E Model Library, "GENSAL").

PSS/E Model Library (rev. 33/35, chapter "Generator Models", GENSAL block diagram); equations
as OpenIPSL's ``Electrical.Machines.PSSE.GENSAL`` and PowerSimulationsDynamics.jl's
``SalientPoleQuadratic`` write them out.  Machine base; five states
:math:`\\Delta\\omega, \\delta, E'_q, \\psi_{kd}, \\psi''_q`:

.. math::
    \\psi''_d &= k_{3d} E'_q + k_{4d}\\psi_{kd}\\\\
    v_d &= -r_a i_d + X'' i_q + \\psi''_q,\\qquad v_q = -r_a i_q - X'' i_d + \\psi''_d
        \\qquad (X'' = X''_d = X''_q)\\\\
    X_{ad}I_{fd} &= E'_q + S(E'_q)\\,E'_q + (X_d - X'_d)\\big[i_d + \\gamma_{d2}(E'_q - \\psi_{kd}
        - (X'_d - X_l) i_d)\\big]\\\\
    T'_{d0}\\dot E'_q &= E_{fd} - X_{ad}I_{fd},\\qquad
    T''_{d0}\\dot\\psi_{kd} = E'_q - \\psi_{kd} - (X'_d - X_l) i_d,\\qquad
    T''_{q0}\\dot\\psi''_q = -\\psi''_q + (X_q - X'') i_q\\\\
    T_e &= \\psi''_d i_q + \\psi''_q i_d,\\qquad
    2H\\,\\dot{\\Delta\\omega} = \\frac{P_m - D\\,\\Delta\\omega}{1 + \\Delta\\omega} - T_e,\\qquad
    \\dot\\delta = \\omega_0\\Delta\\omega

(:math:`k_{3d}, k_{4d}, \\gamma_{d2}` as in :mod:`modelgen.devices.genrou`).  Saturation (PSS/E
GENSAL): the quadratic :math:`S(E'_q)` through S(1.0), S(1.2) of the transient voltage
:math:`E'_q`, d axis only.  The speed effects, the ports (``omega``, ``delta``, ``Pe``, ``Ire``, ``Iim``,
``XadIfd``) and the inputs (``Efd``, ``Tm`` = mechanical power) are GENROU's.  ANDES has no
GENSAL: unsaturated it equals GENROU with :math:`X'_q = X_q` (:math:`E'_d` stays 0), which is how
it is checked against ANDES (``docs/studies/andes_gensal.py``, docs/validation.md section 7).
"""
from __future__ import annotations

import math

import numpy as np

from modelgen import blocks
from modelgen.device import DeviceModel, InitResult, Parameter, Role, Variable
from modelgen.devices.genrou import (
    _COMMON_DATA,
    GENROU,
    _c,
    _t,
    saturation_coefficients,
    saturation_value,
    swing_rhs,
    terminal_current,
)
from modelgen.devices.two_axis import stator_currents
from modelgen.frames import machine_to_network, network_to_machine, rotation_to_machine
from modelgen.registry import register

__all__ = ["GENSAL"]


@register
class GENSAL(DeviceModel):
    """PSS/E GENSAL salient-pole machine (see the module docstring)."""

    role = Role.MACHINE
    name = "gensal"
    table = "machines"
    prefix = "G"
    injects = True
    dyr_model = "GENSAL"
    dyr = {"gen:MBASE": "mva_base", "gen:ZR": "ra",   # RAW generator fields, then the DYR CONs
           "Td10": "Td10", "Td20": "Td20", "Tq20": "Tq20", "H": "H", "D": "D", "Xd": "xd", "Xq": "xq",
           "Xd1": "xd1", "Xd2": "xd2", "Xl": "xl", "S10": "S10", "S12": "S12"}
    states = (
        Variable("omega", "pu", "rotor speed deviation from synchronous"),
        Variable("delta", "rad", "rotor angle (q axis vs network D axis)"),
        Variable("Eq1", "pu", "q-axis transient voltage E'_q"),
        Variable("psikd", "pu", "d-axis damper flux psi_kd"),
        Variable("psiq2", "pu", "q-axis subtransient flux psi''_q (voltage sign)"),
    )
    algebraics = GENROU.algebraics
    inputs = GENROU.inputs
    parameters = tuple(q for q in GENROU.parameters if q.name not in ("xq1", "Tq10"))
    data = _COMMON_DATA + (
        _c("xd", "X_d", "d-axis synchronous reactance", lo=0, lo_open=True),
        _c("xq", "X_q", "q-axis synchronous reactance", lo=0, lo_open=True),
        _c("xd1", "X'_d", "d-axis transient reactance", lo=0, lo_open=True),
        _c("xd2", "X''_d", "subtransient reactance (= X''_q)", lo=0, lo_open=True),
        _c("xl", "X_l", "stator leakage reactance", lo=0),
        _t("Td10", "T'_d0", "d-axis open-circuit transient time constant", lo=0, lo_open=True),
        _t("Td20", "T''_d0", "d-axis open-circuit subtransient time constant", lo=0, lo_open=True),
        _t("Tq20", "T''_q0", "q-axis open-circuit subtransient time constant", lo=0, lo_open=True),
        Parameter("H", "s", "machine", "H", "inertia constant (MW s / MVA)", lo=0, lo_open=True),
        Parameter("D", "pu mach", "machine", "D", "speed damping (pu power / pu speed)", lo=0, default=0.0),
        Parameter("S10", "-", "-", "S(1.0)", "saturation at E'_q = 1.0 pu", lo=0, default=0.0),
        Parameter("S12", "-", "-", "S(1.2)", "saturation at E'_q = 1.2 pu", lo=0, default=0.0),
    )
    ordered = (("xd", "xd1"), ("xq", "xd2"), ("xd1", "xd2"), ("xd2", "xl"), ("Td10", "Td20"))
    gives = GENROU.gives
    takes = GENROU.takes

    @classmethod
    def mass(cls, p):
        return {"omega": 2 * p["H"], "delta": 1, "Eq1": p["Td10"], "psikd": p["Td20"], "psiq2": p["Tq20"]}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        dd = p["xd1"] - p["xl"]
        k3d, k4d, g2d = (p["xd2"] - p["xl"]) / dd, (p["xd1"] - p["xd2"]) / dd, (p["xd1"] - p["xd2"]) / dd ** 2
        psi_d = k3d * x["Eq1"] + k4d * x["psikd"]
        psi_q = x["psiq2"]
        vd, vq = network_to_machine(w["Vre"], w["Vim"], x["delta"])
        id_, iq = stator_currents(vd, vq, psi_q, psi_d, p["ra"], p["xd2"], p["xd2"])
        sat = blocks.quadratic_saturation(x["Eq1"], p["satA"], p["satB"])
        xad_ifd = (x["Eq1"] * (1 + sat)
                   + (p["xd"] - p["xd1"]) * (id_ + g2d * (x["Eq1"] - x["psikd"] - dd * id_)))
        Te = psi_d * iq + psi_q * id_
        rhs = {
            "omega": swing_rhs(w["Tm"], Te, p["D"], x["omega"]),
            "delta": p["omega0"] * x["omega"],
            "Eq1": w["Efd"] - y["XadIfd"],
            "psikd": x["Eq1"] - x["psikd"] - dd * id_,
            "psiq2": -x["psiq2"] + (p["xq"] - p["xd2"]) * iq,
        }
        i_re, i_im = machine_to_network(id_, iq, x["delta"])
        res = {"Pe": vd * id_ + vq * iq - y["Pe"], "XadIfd": xad_ifd - y["XadIfd"],
               "Ire": i_re - y["Ire"], "Iim": i_im - y["Iim"]}
        return rhs, res, (p["s_ratio"] * i_re, p["s_ratio"] * i_im)

    @classmethod
    def parameters_from(cls, data, n, info):
        A, B = saturation_coefficients(data["S10"], data["S12"], cls.dyr_model)
        keys = ("ra", "xd", "xq", "xd1", "xd2", "xl", "Td10", "Td20", "Tq20", "H", "D")
        return {**{k: data[k] for k in keys}, "satA": A, "satB": B,
                "s_ratio": data["mva_base"] / info.base_mva, "omega0": np.full(n, 2 * math.pi * info.frequency_hz)}

    @classmethod
    def initialize(cls, p, ctx):
        """The q axis along :math:`V + (r_a + jX_q) I` (no q-axis saturation), then the d axis."""
        i_m = terminal_current(p, ctx)
        delta = np.angle(ctx.v + (p["ra"] + 1j * p["xq"]) * i_m)
        rot = rotation_to_machine(delta)
        vdq, idq = ctx.v * rot, i_m * rot
        vd, vq, id_, iq = vdq.real, vdq.imag, idq.real, idq.imag
        psi_d = vq + p["ra"] * iq + p["xd2"] * id_
        psi_q = vd + p["ra"] * id_ - p["xd2"] * iq
        Eq1 = psi_d + (p["xd1"] - p["xd2"]) * id_
        xad_ifd = Eq1 * (1 + saturation_value(Eq1, p["satA"], p["satB"])) + (p["xd"] - p["xd1"]) * id_
        return InitResult({"omega": np.zeros_like(delta), "delta": delta, "Eq1": Eq1,
                           "psikd": Eq1 - (p["xd1"] - p["xl"]) * id_, "psiq2": psi_q,
                           "Pe": vd * id_ + vq * iq, "XadIfd": xad_ifd, "Efd": xad_ifd,
                           "Ire": i_m.real, "Iim": i_m.imag,
                           "Tm": psi_d * iq + psi_q * id_})
