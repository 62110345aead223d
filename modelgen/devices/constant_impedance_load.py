"""Constant-impedance load (thesis A.7, eq. A.39-A.40).

:math:`y_L = G + jB = (P_{L0} - jQ_{L0})/V_0^2` (system pu), drawing
:math:`I = -y_L V` from the network (injection convention).
"""
from __future__ import annotations

import numpy as np

from modelgen.device import TERMINAL_IM, TERMINAL_RE, DeviceModel, InitResult, Parameter, Role, Variable
from modelgen.registry import register

__all__ = ["ConstantImpedanceLoad"]


@register
class ConstantImpedanceLoad(DeviceModel):
    role = Role.LOAD
    name = "zload"
    prefix = "L"
    injects = True
    inputs = (Variable("Vre", "pu", "bus voltage, D component"),
              Variable("Vim", "pu", "bus voltage, Q component"))
    parameters = (Parameter("G", "pu", "system", "G_L", "load conductance"),
                  Parameter("B", "pu", "system", "B_L", "load susceptance (inductive < 0)"))
    takes = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM}

    @classmethod
    def mass(cls, p):
        return {}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        return {}, {}, (-(p["G"] * w["Vre"] - p["B"] * w["Vim"]), -(p["G"] * w["Vim"] + p["B"] * w["Vre"]))

    @classmethod
    def parameters_from(cls, data, n, info):
        return {"G": np.zeros(n), "B": np.zeros(n)}

    @classmethod
    def initialize(cls, p, ctx):
        """The admittance that draws the power-flow demand ``-ctx.s`` at the power-flow voltage."""
        y = -np.conj(ctx.s) / np.abs(ctx.v) ** 2
        return InitResult({}, {"G": y.real, "B": y.imag})
