"""Infinite bus: an ideal voltage source holding its bus at :math:`E = E_{re} + jE_{im}`.

Its algebraic variables are the current it injects; its equations pin the bus
voltage.  A slack bus without a machine is modelled this way.
"""
from __future__ import annotations

import numpy as np

from modelgen.device import DeviceModel, Parameter, Variable

__all__ = ["InfiniteBus"]


class InfiniteBus(DeviceModel):
    name = "infinite_bus"
    prefix = "INF"
    injects = True
    algebraics = (Variable("Ire", "pu", "injected current, D component"),
                  Variable("Iim", "pu", "injected current, Q component"))
    inputs = (Variable("Vre", "pu", "bus voltage, D component"),
              Variable("Vim", "pu", "bus voltage, Q component"))
    parameters = (Parameter("Ere", "pu", "system", "E_D", "source voltage, D component"),
                  Parameter("Eim", "pu", "system", "E_Q", "source voltage, Q component"))

    @classmethod
    def mass(cls, p):
        return {}

    @classmethod
    def equations(cls, x, y, w, p, flags):
        return {}, {"Ire": w["Vre"] - p["Ere"], "Iim": w["Vim"] - p["Eim"]}, (y["Ire"], y["Iim"])

    @classmethod
    def initialize(cls, v: np.ndarray, s_inj: np.ndarray) -> dict[str, np.ndarray]:
        i = np.conj(s_inj / v)
        return {"Ere": v.real, "Eim": v.imag, "Ire": i.real, "Iim": i.imag}
