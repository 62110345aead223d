"""Bus-branch network model: branch two-port admittances and the bus admittance matrix.

Branch model (pi line with an ideal transformer of complex ratio
:math:`a = t e^{j\\varphi}` at the from side), per unit on the system base:

.. math::
    \\begin{bmatrix} I_f \\\\ I_t \\end{bmatrix} =
    \\begin{bmatrix} (y_s + j b/2)/|a|^2 & -y_s/a^* \\\\ -y_s/a & y_s + j b/2 \\end{bmatrix}
    \\begin{bmatrix} V_f \\\\ V_t \\end{bmatrix},\\qquad y_s = 1/(r + jx)

This is the convention of MATPOWER and PST (tap and shift on the from side).
Shunts at buses are admittances ``g_shunt + j b_shunt`` at 1 pu voltage.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from cases.model import Case

__all__ = ["BranchAdmittances", "branch_admittances", "build_ybus", "load_admittances"]


@dataclass(frozen=True)
class BranchAdmittances:
    """Two-port admittances of the in-service branches (system pu).

    ``f``/``t`` are bus *positions* (0-based rows of the bus table); ``index`` the
    branch's row in the case's branch table.
    """

    index: np.ndarray
    f: np.ndarray
    t: np.ndarray
    yff: np.ndarray
    yft: np.ndarray
    ytf: np.ndarray
    ytt: np.ndarray
    y_series: np.ndarray


def branch_admittances(case: Case, include_out_of_service: bool = False) -> BranchAdmittances:
    br = case.branches
    pos = case.bus_index()
    on = np.ones(br.rows, bool) if include_out_of_service else br["status"] == 1
    idx = np.flatnonzero(on)
    ys = 1.0 / (br["r"][idx] + 1j * br["x"][idx])
    bc = br["b"][idx]
    a = br["tap"][idx] * np.exp(1j * np.deg2rad(br["shift_deg"][idx]))
    f = np.array([pos[int(b)] for b in br["from_bus"][idx]], dtype=np.int64)
    t = np.array([pos[int(b)] for b in br["to_bus"][idx]], dtype=np.int64)
    ytt = ys + 0.5j * bc
    return BranchAdmittances(index=idx, f=f, t=t, yff=ytt / (a * np.conj(a)), yft=-ys / np.conj(a),
                             ytf=-ys / a, ytt=ytt, y_series=ys)


def load_admittances(case: Case, v_mag: np.ndarray) -> np.ndarray:
    """Constant-impedance load admittances :math:`y_L = (P_L - jQ_L)/V_0^2` (eq. A.39-A.40)."""
    b = case.buses
    return (b["p_load"] - 1j * b["q_load"]) / np.asarray(v_mag) ** 2


def build_ybus(case: Case, extra_shunt: np.ndarray | None = None,
               branches: BranchAdmittances | None = None) -> sp.csc_matrix:
    """Sparse complex bus admittance matrix (bus order of the case's bus table).

    ``extra_shunt`` adds per-bus admittances (e.g. constant-impedance loads).
    """
    nb = case.buses.rows
    br = branches if branches is not None else branch_admittances(case)
    rows = np.concatenate([br.f, br.f, br.t, br.t])
    cols = np.concatenate([br.f, br.t, br.f, br.t])
    vals = np.concatenate([br.yff, br.yft, br.ytf, br.ytt])
    y = sp.coo_matrix((vals, (rows, cols)), shape=(nb, nb)).tocsc()
    shunt = case.buses["g_shunt"] + 1j * case.buses["b_shunt"]
    if extra_shunt is not None:
        shunt = shunt + extra_shunt
    return (y + sp.diags(shunt)).tocsc()
