"""System norms: H-infinity norm by Hamiltonian iteration, band-limited peak gain.

The H-infinity norm of a stable plant :math:`G(s) = C(sI-A)^{-1}B + D` is

.. math::

    \\|G\\|_\\infty = \\sup_{\\omega} \\bar\\sigma\\big(G(j\\omega)\\big).

:func:`hinf_norm` computes it with the two-step quadratically convergent
algorithm of Bruinsma & Steinbuch [1]_ (Boyd-Balakrishnan-Bruinsma-Steinbuch):
:math:`\\gamma` is larger than the norm iff the Hamiltonian

.. math::

    H(\\gamma) = \\begin{bmatrix}
        A - B R^{-1} D^T C & -\\gamma B R^{-1} B^T \\\\
        \\gamma C^T S^{-1} C & -A^T + C^T D R^{-1} B^T
    \\end{bmatrix},\\quad R = D^TD - \\gamma^2 I,\\; S = DD^T - \\gamma^2 I

has no eigenvalue on the imaginary axis [1]_ (eq. 2); the imaginary
eigenvalues bracket the frequency intervals where :math:`\\bar\\sigma > \\gamma`
and the midpoints give the next lower bound.

References
----------
.. [1] N. A. Bruinsma and M. Steinbuch, "A fast algorithm to compute the
   H-infinity norm of a transfer function matrix," *Systems & Control
   Letters* 14 (1990) 287-293.
"""

from __future__ import annotations

import logging

import numpy as np

from .plant import Plant, frequency_response

__all__ = ["hinf_norm", "peak_gain", "sigma_max"]

_log = logging.getLogger(__name__)


def sigma_max(plant: Plant, freqs_hz) -> np.ndarray:
    """Largest singular value of :math:`G(j 2\\pi f)` at each frequency ``f`` (Hz).

    Parameters
    ----------
    plant : Plant
    freqs_hz : array_like of float
        Frequencies (Hz).
    """
    G = frequency_response(plant, freqs_hz)
    if G.shape[1] == 0 or G.shape[2] == 0:
        return np.zeros(G.shape[0])
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def peak_gain(plant: Plant, band_hz: tuple[float, float], n_points: int = 400) -> tuple[float, float]:
    """Peak of :math:`\\bar\\sigma(G(j\\omega))` over a band, on a log grid.

    Parameters
    ----------
    plant : Plant
    band_hz : (float, float)
        Lower and upper frequency of the band (Hz, > 0).
    n_points : int
        Points of the logarithmic grid.

    Returns ``(peak, f_peak_hz)``; a grid value (a lower bound of the true peak
    in the band, accurate to the grid spacing).
    """
    lo, hi = band_hz
    if not (0 < lo < hi):
        raise ValueError(f"peak_gain: band_hz = {band_hz}, need 0 < low < high (Hz)")
    f = np.geomspace(lo, hi, n_points)
    s = sigma_max(plant, f)
    k = int(np.argmax(s))
    return float(s[k]), float(f[k])


def _hamiltonian_crossings(plant: Plant, gamma: float, tol: float) -> np.ndarray:
    """Frequencies (rad/s, >= 0) where the Hamiltonian has imaginary eigenvalues."""
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    m, p = B.shape[1], C.shape[0]
    R = D.T @ D - gamma ** 2 * np.eye(m)
    S = D @ D.T - gamma ** 2 * np.eye(p)
    Ri = np.linalg.inv(R)
    Si = np.linalg.inv(S)
    H = np.block([
        [A - B @ Ri @ D.T @ C, -gamma * B @ Ri @ B.T],
        [gamma * C.T @ Si @ C, -A.T + C.T @ D @ Ri @ B.T],
    ])
    ev = np.linalg.eigvals(H)
    scale = max(1.0, np.abs(ev).max(initial=0.0))
    imag = ev[np.abs(ev.real) < tol * scale]
    w = np.sort(np.abs(imag.imag))
    # merge duplicates (conjugate pairs appear as +-w)
    if w.size:
        keep = np.concatenate([[True], np.diff(w) > tol * scale])
        w = w[keep]
    return w


def hinf_norm(plant: Plant, rel_tol: float = 1e-6, max_iter: int = 60) -> tuple[float, float]:
    """H-infinity norm of a stable plant by Hamiltonian iteration [1]_.

    Parameters
    ----------
    plant : Plant
        Must be asymptotically stable (all poles in Re < 0).
    rel_tol : float
        Relative accuracy of the returned norm.
    max_iter : int
        Largest number of level steps (Hamiltonian imaginary-axis crossings at
        gamma = (1 + 2 rel_tol) * lower bound) before ``ArithmeticError``.

    Returns
    -------
    (norm, f_peak_hz) : tuple of float
        The norm and the frequency (Hz) where it is attained (``inf`` if the
        peak is at infinite frequency, i.e. ``sigma_max(D)``).

    Raises
    ------
    ValueError
        If the plant is unstable (the norm is infinite / not the L2 gain).
    ArithmeticError
        If the iteration does not converge.
    """
    if not plant.is_stable():
        a = plant.poles().real.max()
        raise ValueError(f"hinf_norm: plant is not stable (spectral abscissa {a:.3g} 1/s)")
    if plant.n_inputs == 0 or plant.n_outputs == 0:
        return 0.0, 0.0
    d_norm = float(np.linalg.norm(plant.D, 2)) if plant.D.size else 0.0
    if plant.n_states == 0:
        return d_norm, float("inf")
    # initial lower bound: D, DC and the resonant frequencies of the poles
    poles = plant.poles()
    cand = np.unique(np.concatenate([[0.0], np.abs(poles.imag)]))
    # a pole with large damping: its magnitude is the relevant frequency
    cand = np.unique(np.concatenate([cand, np.abs(poles)]))
    s = sigma_max(plant, cand / (2 * np.pi))
    k = int(np.argmax(s))
    lb, w_peak = float(s[k]), float(cand[k])
    if d_norm > lb:
        lb, w_peak = d_norm, float("inf")
    if lb == 0.0:
        return 0.0, 0.0
    for _ in range(max_iter):
        gamma = (1.0 + 2.0 * rel_tol) * lb
        w = _hamiltonian_crossings(plant, gamma, tol=1e-8)
        if w.size < 2:
            if w.size == 1:  # tangency: treat as converged at that frequency
                sw = float(sigma_max(plant, w / (2 * np.pi))[0])
                if sw > lb:
                    lb, w_peak = sw, float(w[0])
            return lb, w_peak / (2 * np.pi)
        mids = 0.5 * (w[:-1] + w[1:])
        sm = sigma_max(plant, mids / (2 * np.pi))
        k = int(np.argmax(sm))
        if sm[k] <= lb * (1.0 + rel_tol):
            return lb, w_peak / (2 * np.pi)
        lb, w_peak = float(sm[k]), float(mids[k])
    raise ArithmeticError(f"hinf_norm: no convergence in {max_iter} iterations (last bound {lb:.6g})")
