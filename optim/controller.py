"""Controller data class, JSON round trip, order reduction and re-verification.

A :class:`Controller` is the LTI system :math:`\\dot x_k = A x_k + B y`,
:math:`u = C x_k + D y` closed on a plant with the *positive* feedback
convention ``u = K(s) y`` used throughout :mod:`optim`.

:func:`closed_loop` connects it to a plant whose last ``n_u`` inputs are the
controller outputs and last ``n_y`` outputs the controller inputs:

.. math::

    A_{cl} = \\begin{bmatrix} A + B_2 E D_k C_2 & B_2 E C_k \\\\
              B_k F C_2 & A_k + B_k D_{22} E C_k \\end{bmatrix},\\quad
    E = (I - D_k D_{22})^{-1},\\; F = I + D_{22} E D_k .
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from .plant import Plant, frequency_response

__all__ = ["Controller", "closed_loop", "damping_table"]

_FORMAT = "factsdse.controller/1"


@dataclasses.dataclass(frozen=True)
class Controller:
    """State-space controller with named signals.

    Attributes
    ----------
    A, B, C, D : ndarray
        Realisation (``n_k`` states, inputs = measurements, outputs = controls).
    input_names, output_names : tuple of str
    notes : str
        Free text: method, gamma, operating points, ...
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    input_names: tuple[str, ...] | None = None
    output_names: tuple[str, ...] | None = None
    notes: str = ""

    def __post_init__(self):
        p = Plant(self.A, self.B, self.C, self.D, self.input_names, self.output_names)
        for k in ("A", "B", "C", "D", "input_names", "output_names"):
            object.__setattr__(self, k, getattr(p, k))

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def as_plant(self) -> Plant:
        return Plant(self.A, self.B, self.C, self.D, self.input_names, self.output_names,
                     [f"k{i}" for i in range(self.order)])

    @classmethod
    def from_plant(cls, plant: Plant, notes: str = "") -> "Controller":
        return cls(plant.A, plant.B, plant.C, plant.D, plant.input_names, plant.output_names, notes)

    def to_json(self, path, freqs_hz=None) -> None:
        """Write matrices, names, notes and a sample of the frequency response.

        The sample (``freqs_hz``, default 40 log-spaced points in 0.01-10 Hz)
        stores magnitude and phase (degrees) of every channel so a reader can
        check the realisation it rebuilt.
        """
        f = np.geomspace(0.01, 10.0, 40) if freqs_hz is None else np.asarray(freqs_hz, float)
        G = frequency_response(self.as_plant(), f)
        doc = {
            "format": _FORMAT,
            "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(), "D": self.D.tolist(),
            "input_names": list(self.input_names), "output_names": list(self.output_names),
            "notes": self.notes,
            "frequency_response": {"freqs_hz": f.tolist(), "magnitude": np.abs(G).tolist(),
                                   "phase_deg": np.degrees(np.angle(G)).tolist()},
        }
        with open(os.fspath(path), "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=1)

    @classmethod
    def from_json(cls, path) -> "Controller":
        """Read a file written by :meth:`to_json`; checks the stored response."""
        path = os.fspath(path)
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        if doc.get("format") != _FORMAT:
            raise ValueError(f"{path}: field 'format' = {doc.get('format')!r}, expected {_FORMAT!r}")
        missing = [k for k in ("A", "B", "C", "D") if k not in doc]
        if missing:
            raise ValueError(f"{path}: missing fields {missing}")
        n = len(doc["A"])
        A = np.array(doc["A"], float).reshape(n, n)
        B = np.array(doc["B"], float).reshape(n, -1) if n else np.zeros((0, len(doc["D"][0])))
        C = np.array(doc["C"], float).reshape(len(doc["D"]), n)
        try:
            K = cls(A, B, C, doc["D"], doc.get("input_names"), doc.get("output_names"),
                    doc.get("notes", ""))
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
        fr = doc.get("frequency_response")
        if fr:
            G = frequency_response(K.as_plant(), fr["freqs_hz"])
            mag = np.asarray(fr["magnitude"])
            if not np.allclose(np.abs(G), mag, rtol=1e-6, atol=1e-9 * max(1.0, mag.max())):
                raise ValueError(f"{path}: stored frequency response does not match the matrices")
        return K

    def reduce(self, order: int, **kwargs):
        """Balanced truncation with the stable/unstable split.

        Returns ``(Controller, ReductionResult)``; keyword arguments go to
        :func:`optim.reduction.balanced_reduction`.
        """
        from .reduction import balanced_reduction

        res = balanced_reduction(self.as_plant(), order, **kwargs)
        K = Controller.from_plant(res.plant, notes=(self.notes + f"; reduced to order {order}, "
                                                    f"H-inf error {res.hinf_error:.3g}").lstrip("; "))
        return K, res


def closed_loop(plant: Plant, controller: Controller) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop state matrix and eigenvalues for ``u = K y`` (positive feedback).

    The controller drives the last ``controller.n_outputs`` plant inputs and
    reads the last ``controller.n_inputs`` plant outputs.

    Parameters
    ----------
    plant : Plant
        Open-loop plant :math:`(A, B, C, D)`; its last inputs and outputs are the loop's.
    controller : Controller
        :math:`K = (A_k, B_k, C_k, D_k)`, closed with positive feedback ``u = K y``.

    Returns
    -------
    (A_cl, eigenvalues) : tuple of ndarray

    Raises
    ------
    ValueError
        On dimension mismatch.
    ArithmeticError
        If the loop is algebraically ill-posed (``I - D_k D_22`` singular).
    """
    nu, ny = controller.D.shape
    if nu > plant.n_inputs or ny > plant.n_outputs:
        raise ValueError(f"closed_loop: controller is {nu}x{ny} (out x in) but the plant has "
                         f"{plant.n_inputs} inputs and {plant.n_outputs} outputs")
    B2 = plant.B[:, -nu:]
    C2 = plant.C[-ny:, :]
    D22 = plant.D[-ny:, -nu:]
    Ak, Bk, Ck, Dk = controller.A, controller.B, controller.C, controller.D
    Mw = np.eye(nu) - Dk @ D22
    if np.linalg.cond(Mw) > 1e12:
        raise ArithmeticError("closed_loop: I - Dk D22 is singular (ill-posed loop)")
    E = np.linalg.inv(Mw)
    F = np.eye(ny) + D22 @ E @ Dk
    n, nk = plant.n_states, controller.order
    Acl = np.block([[plant.A + B2 @ E @ Dk @ C2, B2 @ E @ Ck],
                    [Bk @ F @ C2, Ak + Bk @ D22 @ E @ Ck]]).reshape(n + nk, n + nk)
    return Acl, np.linalg.eigvals(Acl)


def damping_table(eigs) -> dict[str, np.ndarray]:
    """Modes sorted by damping: one row per real pole or conjugate pair.

    Parameters
    ----------
    eigs : array_like of complex
        Eigenvalues (1/s); of a conjugate pair only the one with Im >= 0 is kept.

    Returns a dict of equal-length arrays ``real`` (1/s), ``imag`` (rad/s),
    ``freq_hz`` (:math:`|\\mathrm{Im}\\lambda|/2\\pi`) and ``damping``
    (:math:`\\zeta = -\\mathrm{Re}\\lambda/|\\lambda|`, 0 for a pole at 0).
    """
    e = np.asarray(eigs, dtype=complex).ravel()
    e = e[e.imag >= -1e-12 * np.maximum(1.0, np.abs(e))]  # one of each pair
    wn = np.abs(e)
    zeta = np.where(wn > 0, -e.real / np.where(wn > 0, wn, 1.0), 0.0)
    order = np.argsort(zeta, kind="stable")
    return {"real": e.real[order], "imag": np.abs(e.imag[order]),
            "freq_hz": np.abs(e.imag[order]) / (2 * np.pi), "damping": zeta[order]}
