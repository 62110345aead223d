"""Network (D-Q, rectangular) <-> machine (d-q) reference frames (thesis eq. A.25-A.27).

The machine q axis leads the network D axis by the rotor angle delta:

.. math::
    v_d + j v_q = (V_D + j V_Q)\\,e^{-j(\\delta - \\pi/2)}, \\qquad
    V_D + j V_Q = (v_d + j v_q)\\,e^{j(\\delta - \\pi/2)}
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["network_to_machine", "machine_to_network", "rotation_to_machine"]


def network_to_machine(re, im, delta):
    """(V_D, V_Q) -> (v_d, v_q); works on CasADi symbols and numpy arrays."""
    s, c = (ca.sin(delta), ca.cos(delta)) if isinstance(delta, (ca.SX, ca.MX)) else (np.sin(delta), np.cos(delta))
    return re * s - im * c, re * c + im * s


def machine_to_network(d, q, delta):
    """(v_d, v_q) -> (V_D, V_Q)."""
    s, c = (ca.sin(delta), ca.cos(delta)) if isinstance(delta, (ca.SX, ca.MX)) else (np.sin(delta), np.cos(delta))
    return d * s + q * c, -d * c + q * s


def rotation_to_machine(delta: np.ndarray) -> np.ndarray:
    """Complex factor :math:`e^{-j(\\delta - \\pi/2)}` (numpy)."""
    return np.exp(-1j * (np.asarray(delta) - np.pi / 2))
