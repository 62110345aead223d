"""Plant reduction to a size that LMI synthesis can take.

Two methods, both built on the additive decomposition

.. math::

    G(s) = G_1(s) + G_2(s),

where :math:`G_1` holds the modes kept *exactly* (unstable, and optionally
lightly damped or in-band modes) and :math:`G_2` the rest.  The split is an
ordered real Schur form :math:`U^T A U = [A_{11}\\; A_{12};\\, 0\\; A_{22}]`
followed by the block diagonalisation :math:`T = [I\\; X;\\, 0\\; I]` with the
Sylvester equation

.. math::

    A_{11} X - X A_{22} + A_{12} = 0

(unique because :math:`A_{11}` and :math:`A_{22}` share no eigenvalue), see
Golub & Van Loan [1]_ section 7.6.3.

* :func:`balanced_reduction`: the stable part :math:`G_2` is reduced by
  square-root balanced truncation (Moore [2]_; Laub et al. [3]_); the error
  obeys :math:`\\|G-G_r\\|_\\infty \\le 2\\sum_{k>r}\\sigma_k` where
  :math:`\\sigma_k` are the Hankel singular values of :math:`G_2` (Glover [4]_,
  Theorem 9.7 / Enns).
* :func:`modal_reduction`: keeps the modes whose frequency lies in a band
  (e.g. the 0.1-2 Hz electromechanical band) plus the unstable ones, and
  optionally adds the static gain of the discarded part to ``D``
  (:math:`D_r = D - C_2 A_{22}^{-1} B_2`, exact DC gain).

Each returns a :class:`ReductionResult` whose ``hinf_error`` is computed
independently of any a-priori bound, with :func:`optim.norms.hinf_norm`
(Hamiltonian iteration of Bruinsma & Steinbuch) on the error system
:math:`G_2 - G_{2,r}` (the exactly kept part cancels), and whose
``band_error`` is the peak of :math:`\\bar\\sigma(G - G_r)` on a log grid over
``band_hz``.

References
----------
.. [1] G. H. Golub and C. F. Van Loan, *Matrix Computations*, 4th ed., 2013.
.. [2] B. C. Moore, "Principal component analysis in linear systems,"
   IEEE TAC 26(1), 1981.
.. [3] A. J. Laub, M. T. Heath, C. C. Paige, R. C. Ward, "Computation of
   system balancing transformations," IEEE TAC 32(2), 1987.
.. [4] K. Glover, "All optimal Hankel-norm approximations of linear
   multivariable systems and their L-infinity error bounds," Int. J.
   Control 39(6), 1984.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Callable

import numpy as np
from scipy import linalg

from .norms import hinf_norm, sigma_max
from .plant import Plant

__all__ = [
    "ReductionResult",
    "additive_split",
    "hankel_singular_values",
    "balanced_reduction",
    "modal_reduction",
]

_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class ReductionResult:
    """Reduced plant and its error figures.

    Attributes
    ----------
    plant : Plant
        Reduced plant (kept modes first, then the reduced remainder).
    n_kept_exact : int
        Number of states kept exactly (unstable / selected modes).
    hsv : ndarray
        Hankel singular values of the reduced stable part (balanced method;
        empty for modal reduction).
    error_bound : float
        :math:`2\\sum` of the discarded Hankel singular values (``nan`` for modal).
    hinf_error : float
        :math:`\\|G - G_r\\|_\\infty` by Hamiltonian iteration.
    hinf_error_freq_hz : float
        Frequency of that peak.
    band_error : float
        Max of :math:`\\bar\\sigma(G - G_r)` on a log grid over ``band_hz``.
    band_hz : tuple of float
    method : str
    """

    plant: Plant
    n_kept_exact: int
    hsv: np.ndarray
    error_bound: float
    hinf_error: float
    hinf_error_freq_hz: float
    band_error: float
    band_hz: tuple[float, float]
    method: str


def additive_split(plant: Plant, keep: Callable[[complex], bool]) -> tuple[Plant, Plant]:
    """Split ``G = G1 + G2`` with ``G1`` holding the eigenvalues where ``keep`` is true.

    Parameters
    ----------
    plant : Plant
    keep : callable
        ``keep(lam) -> bool`` on a complex eigenvalue; must be symmetric under
        conjugation (the realisation stays real).

    Returns
    -------
    (G1, G2) : tuple of Plant
        ``G1`` has no feed-through; ``G2`` carries ``D``.

    Raises
    ------
    ArithmeticError
        If the two spectra are too close for a well-conditioned split.
    """
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    n = plant.n_states
    if n == 0:
        return Plant(np.zeros((0, 0)), B, C, np.zeros_like(D)), plant
    T, U, n1 = linalg.schur(A, output="real", sort=lambda re, im: bool(keep(complex(re, im))))
    A11, A12, A22 = T[:n1, :n1], T[:n1, n1:], T[n1:, n1:]
    Bu, Cu = U.T @ B, C @ U
    if 0 < n1 < n:
        # A11 X - X A22 = -A12   (solve_sylvester solves a X + X b = q)
        X = linalg.solve_sylvester(A11, -A22, -A12)
        if not np.all(np.isfinite(X)) or np.linalg.norm(X) > 1e10:
            raise ArithmeticError("additive_split: Sylvester solution ill-conditioned "
                                  "(kept and discarded eigenvalues too close)")
        B1 = Bu[:n1] - X @ Bu[n1:]
        C2 = Cu[:, n1:] + Cu[:, :n1] @ X
    else:
        B1, C2 = Bu[:n1], Cu[:, n1:]
    z = np.zeros((plant.n_outputs, plant.n_inputs))
    G1 = Plant(A11, B1, Cu[:, :n1], z, plant.input_names, plant.output_names,
               [f"kept{k}" for k in range(n1)])
    G2 = Plant(A22, Bu[n1:], C2, D, plant.input_names, plant.output_names,
               [f"rest{k}" for k in range(n - n1)])
    return G1, G2


def _sum(G1: Plant, G2: Plant, prefix: str = "xr") -> Plant:
    A = linalg.block_diag(G1.A, G2.A)
    n = G1.n_states + G2.n_states
    return Plant(A.reshape(n, n), np.vstack([G1.B, G2.B]), np.hstack([G1.C, G2.C]),
                 G1.D + G2.D, G1.input_names, G1.output_names,
                 [f"{prefix}{k}" for k in range(n)])


def _psd_factor(M: np.ndarray) -> np.ndarray:
    """Return ``L`` with ``L L^T = M`` for a symmetric PSD ``M`` (clipped eigen-factor)."""
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    w = np.clip(w, 0.0, None)
    return V * np.sqrt(w)


def _gramians_factors(G: Plant) -> tuple[np.ndarray, np.ndarray]:
    # A P + P A^T + B B^T = 0 ;  A^T Q + Q A + C^T C = 0
    P = linalg.solve_continuous_lyapunov(G.A, -G.B @ G.B.T)
    Q = linalg.solve_continuous_lyapunov(G.A.T, -G.C.T @ G.C)
    return _psd_factor(P), _psd_factor(Q)


def hankel_singular_values(plant: Plant) -> np.ndarray:
    """Hankel singular values :math:`\\sigma_k = \\sqrt{\\lambda_k(PQ)}` of a stable plant.

    Parameters
    ----------
    plant : Plant
        Asymptotically stable; :math:`P`, :math:`Q` are its controllability and
        observability Gramians.
    """
    if not plant.is_stable():
        raise ValueError("hankel_singular_values: plant is not stable")
    Lp, Lq = _gramians_factors(plant)
    return np.linalg.svd(Lq.T @ Lp, compute_uv=False)


def _balanced_truncate(G: Plant, r: int, match_dc: bool) -> tuple[Plant, np.ndarray]:
    Lp, Lq = _gramians_factors(G)
    W, s, Vt = np.linalg.svd(Lq.T @ Lp)
    if r > 0 and s[r - 1] <= 1e-14 * max(s[0], 1e-300):
        raise ArithmeticError(f"balanced truncation: Hankel singular value {r} is numerically "
                              "zero; choose a smaller order")
    n = G.n_states
    rr = n if match_dc else r  # residualisation needs the full balanced realisation
    k = int(np.sum(s > 1e-14 * s[0])) if match_dc else r
    rr = min(rr, k)
    Si = 1.0 / np.sqrt(s[:rr])
    T = Lp @ Vt[:rr].T * Si          # right projection
    Ti = (Si[:, None] * W[:, :rr].T) @ Lq.T  # left projection, Ti T = I
    Ab, Bb, Cb = Ti @ G.A @ T, Ti @ G.B, G.C @ T
    D = G.D
    if match_dc and r < rr:
        # singular perturbation of the balanced realisation: exact DC gain
        A11, A12, A21, A22 = Ab[:r, :r], Ab[:r, r:], Ab[r:, :r], Ab[r:, r:]
        B1, B2, C1, C2 = Bb[:r], Bb[r:], Cb[:, :r], Cb[:, r:]
        X = np.linalg.solve(A22, np.hstack([A21, B2]))
        Ab = A11 - A12 @ X[:, :r]
        Bb = B1 - A12 @ X[:, r:]
        Cb = C1 - C2 @ X[:, :r]
        D = D - C2 @ X[:, r:]
    else:
        Ab, Bb, Cb = Ab[:r, :r], Bb[:r], Cb[:, :r]
    return Plant(Ab, Bb, Cb, D, G.input_names, G.output_names), s


def _error_figures(G2: Plant, G2r: Plant, band_hz) -> tuple[float, float, float]:
    E = Plant(linalg.block_diag(G2.A, G2r.A).reshape(G2.n_states + G2r.n_states, -1)
              if G2.n_states + G2r.n_states else np.zeros((0, 0)),
              np.vstack([G2.B, G2r.B]), np.hstack([G2.C, -G2r.C]), G2.D - G2r.D)
    err, f_err = hinf_norm(E)
    lo, hi = band_hz
    band = float(sigma_max(E, np.geomspace(lo, hi, 400)).max())
    return err, f_err, band


def _keep_rule(unstable_margin: float, zeta_keep: float | None,
               band_hz: tuple[float, float] | None) -> Callable[[complex], bool]:
    def keep(lam: complex) -> bool:
        if lam.real >= -unstable_margin:
            return True
        wn = abs(lam)
        if zeta_keep is not None and wn > 0 and -lam.real / wn < zeta_keep and lam.imag != 0:
            return True
        if band_hz is not None:
            f = abs(lam.imag) / (2 * np.pi)
            return band_hz[0] <= f <= band_hz[1]
        return False

    return keep


def balanced_reduction(plant: Plant, order: int, *, keep_damping_below: float | None = None,
                       unstable_margin: float = 0.0, match_dc: bool = False,
                       band_hz: tuple[float, float] = (0.1, 2.0)) -> ReductionResult:
    """Balanced truncation of the stable part, unstable modes kept exactly.

    Parameters
    ----------
    plant : Plant
    order : int
        Total order of the reduced plant (kept modes included).
    keep_damping_below : float, optional
        Also keep exactly every oscillatory mode with damping ratio below this
        value (e.g. ``0.05`` for lightly damped inter-area modes).
    unstable_margin : float
        Modes with real part ``>= -unstable_margin`` (1/s) are kept exactly.
    match_dc : bool
        Singular-perturbation (residualisation) of the balanced realisation
        instead of plain truncation: exact static gain, same error bound.
    band_hz : tuple
        Band for the reported ``band_error``.

    Raises
    ------
    ValueError
        If ``order`` is smaller than the number of exactly kept modes or larger
        than the plant order.
    """
    if not isinstance(order, (int, np.integer)) or not 0 <= order <= plant.n_states:
        raise ValueError(f"balanced_reduction: order = {order!r}, must be an integer in "
                         f"0..{plant.n_states}")
    G1, G2 = additive_split(plant, _keep_rule(unstable_margin, keep_damping_below, None))
    r = order - G1.n_states
    if r < 0:
        raise ValueError(f"balanced_reduction: order = {order} is below the {G1.n_states} "
                         "modes that must be kept exactly (unstable / lightly damped)")
    G2r, hsv = _balanced_truncate(G2, r, match_dc)
    reduced = _sum(G1, G2r)
    err, f_err, band = _error_figures(G2, G2r, band_hz)
    bound = 2.0 * float(np.sum(hsv[r:]))
    _log.info("balanced_reduction: %d -> %d states, H-inf error %.3g (bound %.3g)",
              plant.n_states, order, err, bound)
    return ReductionResult(reduced, G1.n_states, hsv, bound, err, f_err, band,
                           tuple(band_hz), "balanced-truncation" + ("+dc" if match_dc else ""))


def modal_reduction(plant: Plant, band_hz: tuple[float, float] = (0.1, 2.0), *,
                    dc_correction: bool = True, unstable_margin: float = 0.0) -> ReductionResult:
    """Keep the modes with frequency in ``band_hz`` (Hz) and all unstable modes.

    Parameters
    ----------
    plant : Plant
    band_hz : tuple of float
        ``(low, high)``; a mode :math:`\\lambda` is kept if
        :math:`|\\mathrm{Im}\\,\\lambda|/2\\pi` lies in the band.
    dc_correction : bool
        Add the static gain of the discarded modes to ``D``:
        :math:`D_r = D - C_2 A_{22}^{-1} B_2` (exact DC gain).
    unstable_margin : float
        Modes with real part ``>= -unstable_margin`` are kept whatever their
        frequency.

    Raises
    ------
    ArithmeticError
        If the discarded part has a pole at zero and ``dc_correction`` is set.
    """
    lo, hi = band_hz
    if not (0 <= lo < hi):
        raise ValueError(f"modal_reduction: band_hz = {band_hz}, need 0 <= low < high (Hz)")
    G1, G2 = additive_split(plant, _keep_rule(unstable_margin, None, (lo, hi)))
    D = G2.D
    if dc_correction and G2.n_states:
        try:
            D = G2.D - G2.C @ np.linalg.solve(G2.A, G2.B)
        except np.linalg.LinAlgError as exc:
            raise ArithmeticError("modal_reduction: discarded part has a pole at s = 0; "
                                  "use dc_correction=False") from exc
    G2r = Plant(np.zeros((0, 0)), np.zeros((0, plant.n_inputs)),
                np.zeros((plant.n_outputs, 0)), D, plant.input_names, plant.output_names)
    reduced = _sum(G1, G2r)
    err, f_err, band = _error_figures(G2, G2r, (max(lo, 1e-3), hi))
    return ReductionResult(reduced, G1.n_states, np.zeros(0), float("nan"), err, f_err, band,
                           (lo, hi), "modal" + ("+dc" if dc_correction else ""))
