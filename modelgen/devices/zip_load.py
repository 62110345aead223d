"""ZIP load: constant power, constant current and constant admittance parts kept apart (PSS/E load record).

The parts are those of the PSS/E RAW load record (POM v33 sec. 5.2.3: PL + jQL constant power,
IP + jIQ constant current at 1 pu voltage, YP + jYQ constant admittance at 1 pu, YQ > 0
capacitive), here per unit on the system base.  The complex power drawn at voltage magnitude V:

.. math::
    S(V) = (P_L + jQ_L)\\,k_P(V) + (I_P + jI_Q)\\,V + (Y_P - jY_Q)\\,V^2, \\qquad
    k_P(V) = \\begin{cases} 1 & V \\ge V_{brk} \\\\ (V / V_{brk})^2 & V < V_{brk} \\end{cases}

and the current injected into the bus :math:`I = -\\overline{S(V)/\\underline V}`.  Low-voltage
conversion: below :math:`V_{brk}` (``PQBRAK``, default 0.7 pu, PSS/E's default PQBRAK) the
constant-power part becomes a constant admittance that draws :math:`P_L + jQ_L` at
:math:`V_{brk}`, so the load vanishes with the voltage instead of its current growing without
bound.  PSS/E joins the two with an elliptical current characteristic below PQBRAK, ANDES
converts at its ``vcmin``; the quadratic chosen here is continuous at :math:`V_{brk}` and is
what ANDES's conversion is.  The power flow (:mod:`analysis.steady.powerflow`) reads the same
characteristic through :meth:`ZIPLoad.power_flow_demand` (it assumes :math:`V \\ge V_{brk}`).

Instances come from the ``loads`` table (one row per PSS/E load: bus, id, parts); the bus
table's ``p_load``/``q_load`` keep their constant-impedance path (``zload``) unchanged.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from modelgen.device import TERMINAL_IM, TERMINAL_RE, DeviceModel, InitResult, Parameter, Role, Variable
from modelgen.registry import register

__all__ = ["ZIPLoad"]


def _p(name, meaning, **kw):
    return Parameter(name, "pu sys", "system", name, meaning, **kw)


@register
class ZIPLoad(DeviceModel):
    """PSS/E ZIP load (see the module docstring)."""

    role = Role.LOAD
    name = "zip"
    table = "loads"
    prefix = "ZL"
    injects = True
    inputs = (Variable("Vre", "pu", "bus voltage, D component"),
              Variable("Vim", "pu", "bus voltage, Q component"))
    data = (
        _p("PL", "constant-power active load", default=0.0),
        _p("QL", "constant-power reactive load (inductive > 0)", default=0.0),
        _p("IP", "constant-current active load at 1 pu", default=0.0),
        _p("IQ", "constant-current reactive load at 1 pu (inductive > 0)", default=0.0),
        _p("YP", "constant-admittance active load at 1 pu", default=0.0),
        _p("YQ", "constant-admittance reactive load at 1 pu (capacitive > 0)", default=0.0),
        Parameter("PQBRAK", "pu", "-", "V_brk", "voltage below which the constant-power part turns "
                  "into a constant admittance", lo=0, lo_open=True, hi=1.0, default=0.7),
    )
    parameters = tuple(Parameter(p.name, p.unit, p.base, p.symbol, p.meaning, lo=p.lo) for p in data)
    takes = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM}

    @classmethod
    def mass(cls, p):
        return {}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        v2 = w["Vre"] ** 2 + w["Vim"] ** 2
        v = ca.sqrt(v2)
        k = ca.if_else(v >= p["PQBRAK"], 1.0, v2 / p["PQBRAK"] ** 2)
        P = p["PL"] * k + p["IP"] * v + p["YP"] * v2
        Q = p["QL"] * k + p["IQ"] * v - p["YQ"] * v2
        # I = -conj(S / V) = -(P - jQ) V / |V|^2
        return {}, {}, (-(P * w["Vre"] + Q * w["Vim"]) / v2, -(P * w["Vim"] - Q * w["Vre"]) / v2)

    @classmethod
    def initialize(cls, p, ctx):
        """Nothing to set: the parts are data, and the power flow drew the same demand."""
        return InitResult({})

    @staticmethod
    def power_flow_demand(data, vm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(S(V), dS/dV)`` per row at voltage magnitudes ``vm`` (the power flow's view; V >= V_brk)."""
        s = (data["PL"] + 1j * data["QL"]) + (data["IP"] + 1j * data["IQ"]) * vm \
            + (data["YP"] - 1j * data["YQ"]) * vm ** 2
        ds = (data["IP"] + 1j * data["IQ"]) + 2 * (data["YP"] - 1j * data["YQ"]) * vm
        return s, ds
