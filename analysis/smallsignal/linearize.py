"""Linearization of the DAE at an equilibrium.

With the differential rows/variables ``x`` (nonzero mass ``m``) and the
algebraic ones ``y`` (device algebraics, zero-time-constant blocks, network):

.. math::
    A = M^{-1}\\,(f_x - f_y\\,g_y^{-1} g_x),\\qquad
    B = M^{-1}\\,(f_u - f_y\\,g_y^{-1} g_u),\\\\
    C = h_x - h_y\\,g_y^{-1} g_x,\\qquad D = h_u - h_y\\,g_y^{-1} g_u

(thesis eq. 2.4-2.9 in descriptor form), with :math:`g_y` factorized sparsely
(SuperLU) and never inverted densely.  All Jacobians are CasADi's exact ones.
A singular :math:`g_y` is reported as :class:`SingularJacobianError`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from analysis.steady.operating_point import OperatingPoint
from cases.errors import BadInputError, NumericalFailure
from modelgen.outputs import OutputSignal, output_function

__all__ = ["LinearModel", "linearize", "SingularJacobianError", "reduce_algebraic"]


class SingularJacobianError(NumericalFailure):
    """The algebraic Jacobian g_y is singular at the operating point."""


@dataclass
class LinearModel:
    """:math:`\\dot x = Ax + Bu,\\; y = Cx + Du` with named axes.

    ``machine_ports`` maps the states that are machine ports to ``(machine label, port)``
    (``"G93.omega" -> ("G93", "omega")``, from :meth:`modelgen.system.System.machine_ports`);
    modal analysis finds machines and speeds through it.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: list[str]
    input_names: list[str]
    output_names: list[str]
    label: str = ""
    meta: dict = field(default_factory=dict)
    machine_ports: dict = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v)
                           for k, v in self.__dict__.items()})


def reduce_algebraic(jz: sp.csc_matrix, mass: np.ndarray, names: list[str]):
    """Factor :math:`g_y` and return the pieces of the Schur complement."""
    d = np.flatnonzero(mass != 0)
    a = np.flatnonzero(mass == 0)
    jz = sp.csc_matrix(jz)
    j_dd = jz[d][:, d].toarray()
    j_da = jz[d][:, a]
    j_ad = jz[a][:, d]
    j_aa = jz[a][:, a].tocsc()
    try:
        lu = spla.splu(j_aa)
    except RuntimeError as exc:
        # name the algebraic equations without a pivot, as a user would look for them
        dense = j_aa.toarray()
        empty = [names[a[i]] for i in range(len(a)) if not np.any(dense[i])]
        hint = f" (all-zero rows: {empty[:5]})" if empty else ""
        raise SingularJacobianError(f"algebraic Jacobian g_y ({len(a)}x{len(a)}) is singular{hint}: "
                                    f"{exc}") from None
    return d, a, j_dd, j_da, j_ad, lu


def linearize(op: OperatingPoint, inputs: list[str] | tuple[str, ...] = (),
              outputs: list[OutputSignal] | tuple = ()) -> LinearModel:
    """State-space model of ``op`` for the named exogenous inputs and output signals.

    The algebraic variables are eliminated through :math:`g_y^{-1}` (Schur complement):
    :math:`A = M^{-1}(f_x - f_y g_y^{-1} g_x)`, :math:`B = M^{-1}(f_u - f_y g_y^{-1} g_u)`.

    Parameters
    ----------
    op : OperatingPoint
        The equilibrium (:func:`analysis.steady.operating_point.operating_point`).
    inputs : sequence of str
        Exogenous inputs of ``op.system`` (e.g. ``"SVC44.Vsup"``, ``"AVR1.Vref"``): the columns of B, D.
    outputs : sequence of OutputSignal
        Output signals (``modelgen.outputs``: branch currents, powers, angle combinations...):
        the rows of C, D; a signal with ``derivative`` gives :math:`\\dot h = C A x + C B u`.

    Returns
    -------
    LinearModel

    Raises
    ------
    BadInputError
        An input that is not an exogenous input of the system.
    """
    s = op.system
    unknown = [n for n in inputs if n not in s.u_index]
    if unknown:
        raise BadInputError(f"unknown input(s) {unknown}; inputs of this system include "
                            f"{[n for n in s.u_names if n.endswith('Vsup') or n.endswith('Vref')][:8]}")
    jz, ju = s.jacobian(op.z0, op.u0)
    d, a, j_dd, j_da, j_ad, lu = reduce_algebraic(jz, s.mass, s.z_names)
    x_a = lu.solve(j_ad.toarray()) if len(a) else np.zeros((0, len(d)))        # g_y^-1 g_x
    minv = 1.0 / s.mass[d]
    A = minv[:, None] * (j_dd - j_da @ x_a)
    ui = [s.u_index[n] for n in inputs]
    ju = sp.csc_matrix(ju)[:, ui].toarray() if ui else np.zeros((s.n_z, 0))
    u_a = lu.solve(ju[a]) if len(a) and ui else np.zeros((len(a), len(ui)))
    B = minv[:, None] * (ju[d] - j_da @ u_a)
    if outputs:
        _, jf = output_function(s, list(outputs))
        hz = np.asarray(jf(op.z0))
        C = hz[:, d] - hz[:, a] @ x_a
        D = -hz[:, a] @ u_a
        for k, sig in enumerate(outputs):
            if sig.derivative:            # y = d/dt h  ->  C A x + C B u
                C[k], D[k] = C[k] @ A, C[k] @ B
    else:
        C, D = np.zeros((0, len(d))), np.zeros((0, len(ui)))
    names = [s.z_names[i] for i in d]
    ports = s.machine_ports()
    return LinearModel(A, B, C, D, names, list(inputs), [o.name for o in outputs], label=op.label,
                       machine_ports={n: ports[n] for n in names if n in ports})
