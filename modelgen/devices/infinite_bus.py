"""Infinite bus: an ideal voltage source holding its bus at :math:`E = E_{re} + jE_{im}`.

Its algebraic variables are the current it injects; its equations pin the bus
voltage.  A slack bus without a machine is modelled this way.
"""
from __future__ import annotations

import numpy as np

from modelgen.device import TERMINAL_IM, TERMINAL_RE, DeviceModel, InitResult, Parameter, Role, Variable
from modelgen.registry import register

__all__ = ["InfiniteBus"]


@register
class InfiniteBus(DeviceModel):
    role = Role.SOURCE
    name = "infinite_bus"
    prefix = "INF"
    injects = True
    algebraics = (Variable("Ire", "pu", "injected current, D component"),
                  Variable("Iim", "pu", "injected current, Q component"))
    inputs = (Variable("Vre", "pu", "bus voltage, D component"),
              Variable("Vim", "pu", "bus voltage, Q component"))
    parameters = (Parameter("Ere", "pu", "system", "E_D", "source voltage, D component"),
                  Parameter("Eim", "pu", "system", "E_Q", "source voltage, Q component"))
    takes = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM}

    @classmethod
    def mass(cls, p):
        return {}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        return {}, {"Ire": w["Vre"] - p["Ere"], "Iim": w["Vim"] - p["Eim"]}, (y["Ire"], y["Iim"])

    @classmethod
    def parameters_from(cls, data, n, info):
        return {"Ere": np.ones(n), "Eim": np.zeros(n)}

    @classmethod
    def initialize(cls, p, ctx):
        """The source voltage is the power-flow voltage; its current carries the bus injection."""
        v = ctx.v
        i = np.conj(ctx.s / v)
        return InitResult({"Ire": i.real, "Iim": i.imag}, {"Ere": v.real, "Eim": v.imag})
