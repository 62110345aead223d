"""Constant-impedance load (thesis A.7, eq. A.39-A.40).

:math:`y_L = G + jB = (P_{L0} - jQ_{L0})/V_0^2` (system pu), drawing
:math:`I = -y_L V` from the network (injection convention).
"""
from __future__ import annotations

import numpy as np

from modelgen.device import DeviceModel, Parameter, Variable

__all__ = ["ConstantImpedanceLoad"]


class ConstantImpedanceLoad(DeviceModel):
    name = "zload"
    prefix = "L"
    injects = True
    inputs = (Variable("Vre", "pu", "bus voltage, D component"),
              Variable("Vim", "pu", "bus voltage, Q component"))
    parameters = (Parameter("G", "pu", "system", "G_L", "load conductance"),
                  Parameter("B", "pu", "system", "B_L", "load susceptance (inductive < 0)"))

    @classmethod
    def mass(cls, p):
        return {}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        return {}, {}, (-(p["G"] * w["Vre"] - p["B"] * w["Vim"]), -(p["G"] * w["Vim"] + p["B"] * w["Vre"]))

    @classmethod
    def initialize(cls, v: np.ndarray, p_load: np.ndarray, q_load: np.ndarray) -> dict[str, np.ndarray]:
        y = (p_load - 1j * q_load) / np.abs(v) ** 2
        return {"G": y.real, "B": y.imag}
