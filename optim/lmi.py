"""Full-order H-infinity output-feedback synthesis by LMIs, with LMI pole regions.

Generalised plant (inputs ``[w; u]``, outputs ``[z; y]``; the last ``n_u``
inputs are controls, the last ``n_y`` outputs are measurements):

.. math::

    \\dot x = A x + B_1 w + B_2 u,\\quad z = C_1 x + D_{11} w + D_{12} u,\\quad
    y = C_2 x + D_{21} w \\;(D_{22} = 0),

controller :math:`u = K(s) y` (positive feedback convention, order ``n``).
With the change of variables of Scherer, Gahinet & Chilali [2]_ (eq. 3.9 and
3.13; Gahinet & Apkarian [1]_), the closed-loop Lyapunov matrix and
:math:`A_{cl}\\mathcal X` map to

.. math::

    \\mathcal X = \\begin{bmatrix} X & I \\\\ I & Y \\end{bmatrix},\\qquad
    \\mathcal A = \\begin{bmatrix} A X + B_2 \\hat C & A + B_2 \\hat D C_2 \\\\
                                  \\hat A & Y A + \\hat B C_2 \\end{bmatrix},

and :math:`\\|T_{zw}\\|_\\infty < \\gamma` with internal stability iff
:math:`\\mathcal X \\succ 0` ("positivity X,Y") and the "H-inf bound LMI"

.. math::

    \\begin{bmatrix}
    \\mathcal A + \\mathcal A^T & \\mathcal B & \\mathcal C^T \\\\
    \\mathcal B^T & -\\gamma I & \\mathcal D^T \\\\
    \\mathcal C & \\mathcal D & -\\gamma I \\end{bmatrix} \\prec 0,\\quad
    \\mathcal B = \\begin{bmatrix} B_1 + B_2\\hat D D_{21} \\\\ Y B_1 + \\hat B D_{21}\\end{bmatrix},\\;
    \\mathcal C = [C_1 X + D_{12}\\hat C \\;\\; C_1 + D_{12}\\hat D C_2],\\;
    \\mathcal D = D_{11} + D_{12}\\hat D D_{21}.

Pole regions (Chilali & Gahinet [3]_, with the same :math:`\\mathcal X`, so the
result is a guaranteed bound, not the optimum under the region):

* strip :math:`\\mathrm{Re}\\,s \\le -\\alpha`:
  :math:`\\mathcal A + \\mathcal A^T + 2\\alpha\\mathcal X \\prec 0`;
* damping cone :math:`\\zeta \\ge \\zeta_{min} = \\cos\\theta`:
  :math:`\\begin{bmatrix} \\sin\\theta(\\mathcal A+\\mathcal A^T) & \\cos\\theta(\\mathcal A-\\mathcal A^T)\\\\
  \\cos\\theta(\\mathcal A^T-\\mathcal A) & \\sin\\theta(\\mathcal A+\\mathcal A^T)\\end{bmatrix}\\prec 0`;
* disc :math:`|s| \\le r` (caps the pole speed):
  :math:`\\begin{bmatrix} -r\\mathcal X & \\mathcal A \\\\ \\mathcal A^T & -r\\mathcal X\\end{bmatrix}\\prec 0`.

The controller is recovered with :math:`M = I`, :math:`N = I - YX`
([2]_ eq. 3.10).  Every result is re-checked independently: closed-loop
eigenvalues against the region, and the closed-loop H-infinity norm by
Hamiltonian iteration (:func:`optim.norms.hinf_norm`) against gamma.  Solver
status is never trusted.

References
----------
.. [1] P. Gahinet and P. Apkarian, "A linear matrix inequality approach to
   H-infinity control," *Int. J. Robust Nonlinear Control* 4 (1994) 421-448.
.. [2] C. Scherer, P. Gahinet and M. Chilali, "Multiobjective output-feedback
   control via LMI optimization," *IEEE TAC* 42(7) (1997) 896-911.
.. [3] M. Chilali and P. Gahinet, "H-infinity design with pole placement
   constraints: an LMI approach," *IEEE TAC* 41(3) (1996) 358-367.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time

import cvxpy as cp
import numpy as np

from .controller import Controller, closed_loop, damping_table
from .norms import hinf_norm
from .plant import Plant

__all__ = ["SynthesisError", "PoleRegion", "HinfResult", "partition", "hinf_synthesis",
           "closed_loop_performance", "region_margin"]

_log = logging.getLogger(__name__)


class SynthesisError(RuntimeError):
    """An LMI problem is infeasible, the solver failed, or the result failed verification."""


@dataclasses.dataclass(frozen=True)
class PoleRegion:
    """LMI region: damping ratio >= ``zeta_min``, real part <= ``-alpha`` (1/s)
    and modulus :math:`|s| \\le` ``r_max`` (rad/s, a disc about the origin that
    caps the natural frequency, i.e. the speed of the closed-loop poles).

    Attributes
    ----------
    zeta_min : float or None
        Smallest damping ratio (the cone); ``None``: no cone.
    alpha : float or None
        Half-plane shift (1/s): real part <= ``-alpha``; ``None``: no strip.
    r_max : float or None
        Disc radius (rad/s); ``None``: no disc.
    """

    zeta_min: float | None = None
    alpha: float | None = None
    r_max: float | None = None

    def __post_init__(self):
        if self.zeta_min is not None and not 0.0 <= self.zeta_min < 1.0:
            raise ValueError(f"PoleRegion: zeta_min = {self.zeta_min}, must be in [0, 1)")
        if self.alpha is not None and not math.isfinite(self.alpha):
            raise ValueError(f"PoleRegion: alpha = {self.alpha}, must be finite")
        if self.r_max is not None and not (math.isfinite(self.r_max) and self.r_max > 0):
            raise ValueError(f"PoleRegion: r_max = {self.r_max}, must be finite and > 0 rad/s")
        if (self.r_max is not None and self.alpha is not None and self.alpha >= self.r_max):
            raise ValueError(f"PoleRegion: alpha = {self.alpha} >= r_max = {self.r_max}, "
                             f"the region is empty")

    def contains(self, eigs: np.ndarray, tol: float = 1e-7) -> bool:
        return region_margin(self, eigs) >= -tol


def region_margin(region: PoleRegion, eigs: np.ndarray) -> float:
    """Smallest margin of the eigenvalues to the region (>= 0 means inside).

    Margin of one eigenvalue is ``min(zeta - zeta_min, -Re - alpha)`` over the
    constraints present (dimensionless for the cone, 1/s for the strip,
    ``r_max - |s|`` in rad/s for the disc).

    Parameters
    ----------
    region : PoleRegion
    eigs : ndarray of complex
        Closed-loop eigenvalues (1/s).
    """
    eigs = np.asarray(eigs)
    m = np.inf
    if eigs.size == 0:
        return m
    if region.zeta_min is not None:
        wn = np.abs(eigs)
        zeta = np.where(wn > 0, -eigs.real / np.where(wn > 0, wn, 1.0), 1.0)
        m = min(m, float(np.min(zeta - region.zeta_min)))
    if region.alpha is not None:
        m = min(m, float(np.min(-eigs.real - region.alpha)))
    if region.r_max is not None:
        m = min(m, float(np.min(region.r_max - np.abs(eigs))))
    if region.zeta_min is None and region.alpha is None:
        m = min(m, float(np.min(-eigs.real)))
    return m


@dataclasses.dataclass(frozen=True)
class HinfResult:
    """Outcome of :func:`hinf_synthesis`.

    ``gamma_lmi`` is the LMI bound, ``gamma`` the closed-loop H-infinity norm
    recomputed independently; ``eigenvalues`` are the closed-loop poles.

    Attributes
    ----------
    controller : Controller
    gamma, gamma_lmi : float
        Recomputed closed-loop H-infinity norm and the LMI bound.
    eigenvalues : ndarray of complex
        Closed-loop poles (1/s).
    solve_times_s : list of float
        Wall time of each LMI solve (s).
    """

    controller: Controller
    gamma: float
    gamma_lmi: float
    eigenvalues: np.ndarray
    solve_times_s: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class _Parts:
    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray


def partition(plant: Plant, n_u: int, n_y: int) -> _Parts:
    """Split a generalised plant; the last ``n_u`` inputs / ``n_y`` outputs are u / y.

    Parameters
    ----------
    plant : Plant
    n_u, n_y : int
        Number of control inputs and of measurements.
    """
    m, p = plant.n_inputs, plant.n_outputs
    if not (0 < n_u <= m and 0 < n_y <= p):
        raise ValueError(f"partition: n_u = {n_u}, n_y = {n_y} with a plant of {m} inputs and "
                         f"{p} outputs; need 0 < n_u <= inputs and 0 < n_y <= outputs")
    nw, nz = m - n_u, p - n_y
    B, C, D = plant.B, plant.C, plant.D
    return _Parts(plant.A, B[:, :nw], B[:, nw:], C[:nz], C[nz:], D[:nz, :nw], D[:nz, nw:],
                  D[nz:, :nw], D[nz:, nw:])


def closed_loop_performance(plant: Plant, controller: Controller, n_u: int, n_y: int) -> Plant:
    """Closed-loop ``w -> z`` plant for ``u = K y`` (requires ``D22 = 0``).

    Parameters
    ----------
    plant : Plant
        Generalised plant ``[w; u] -> [z; y]``.
    controller : Controller
    n_u, n_y : int
        Number of control inputs and measurements (the last inputs / outputs of ``plant``).
    """
    P = partition(plant, n_u, n_y)
    if np.any(P.D22 != 0):
        raise ValueError("closed_loop_performance: D22 (y/u feed-through) must be zero")
    Ak, Bk, Ck, Dk = controller.A, controller.B, controller.C, controller.D
    n, nk = P.A.shape[0], Ak.shape[0]
    Acl = np.block([[P.A + P.B2 @ Dk @ P.C2, P.B2 @ Ck], [Bk @ P.C2, Ak]])
    Bcl = np.vstack([P.B1 + P.B2 @ Dk @ P.D21, Bk @ P.D21])
    Ccl = np.hstack([P.C1 + P.D12 @ Dk @ P.C2, P.D12 @ Ck])
    Dcl = P.D11 + P.D12 @ Dk @ P.D21
    return Plant(Acl.reshape(n + nk, n + nk), Bcl, Ccl, Dcl)


def _sym(M):
    return 0.5 * (M + M.T)


def _solve(constraints, objective, label: str) -> tuple[str, float]:
    prob = cp.Problem(objective, constraints)
    t0 = time.perf_counter()
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        _log.info("%s: solver error %s", label, exc)
        return "solver_error", time.perf_counter() - t0
    return prob.status, time.perf_counter() - t0


def _build(P: _Parts, region: PoleRegion, families: set[str], gamma_fixed: float | None,
           eps: float, bound: float | None):
    n, nu, ny = P.A.shape[0], P.B2.shape[1], P.C2.shape[0]
    nw, nz = P.B1.shape[1], P.C1.shape[0]
    X = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, n), symmetric=True)
    Ah = cp.Variable((n, n))
    Bh = cp.Variable((n, ny))
    Ch = cp.Variable((nu, n))
    Dh = cp.Variable((nu, ny))
    g = cp.Variable(nonneg=True) if gamma_fixed is None else gamma_fixed
    I_n = np.eye(n)
    Xc = cp.bmat([[X, I_n], [I_n, Y]])
    Ac = cp.bmat([[P.A @ X + P.B2 @ Ch, P.A + P.B2 @ Dh @ P.C2], [Ah, Y @ P.A + Bh @ P.C2]])
    cons = []
    if "positivity X,Y" in families:
        cons.append(_sym(Xc) >> eps * np.eye(2 * n))
    if "H-inf bound LMI" in families and nw and nz:
        Bc = cp.vstack([P.B1 + P.B2 @ Dh @ P.D21, Y @ P.B1 + Bh @ P.D21])
        Cc = cp.hstack([P.C1 @ X + P.D12 @ Ch, P.C1 + P.D12 @ Dh @ P.C2])
        Dc = P.D11 + P.D12 @ Dh @ P.D21
        H = cp.bmat([[Ac + Ac.T, Bc, Cc.T],
                     [Bc.T, -g * np.eye(nw), Dc.T],
                     [Cc, Dc, -g * np.eye(nz)]])
        cons.append(_sym(H) << -eps * np.eye(2 * n + nw + nz))
    if "pole-region (strip) LMI" in families and region.alpha is not None:
        cons.append(_sym(Ac + Ac.T + 2 * region.alpha * Xc) << -eps * np.eye(2 * n))
    if "pole-region (damping cone) LMI" in families and region.zeta_min is not None:
        th = math.acos(region.zeta_min)
        s, c = math.sin(th), math.cos(th)
        cone = cp.bmat([[s * (Ac + Ac.T), c * (Ac - Ac.T)], [c * (Ac.T - Ac), s * (Ac + Ac.T)]])
        cons.append(_sym(cone) << -eps * np.eye(4 * n))
    if "pole-region (disc) LMI" in families and region.r_max is not None:
        disc = cp.bmat([[-region.r_max * Xc, Ac], [Ac.T, -region.r_max * Xc]])
        cons.append(_sym(disc) << -eps * np.eye(4 * n))
    if bound is not None:
        # keep the change of variables well conditioned (see module notes)
        cons += [X << bound * np.eye(n), Y << bound * np.eye(n),
                 cp.norm(Ah, "fro") <= bound * 10, cp.norm(Bh, "fro") <= bound * 10,
                 cp.norm(Ch, "fro") <= bound * 10, cp.norm(Dh, "fro") <= bound * 10]
    v = dict(X=X, Y=Y, Ah=Ah, Bh=Bh, Ch=Ch, Dh=Dh, g=g)
    return cons, v


def _families(P: _Parts, region: PoleRegion) -> list[str]:
    fam = ["positivity X,Y"]
    if P.B1.shape[1] and P.C1.shape[0]:
        fam.append("H-inf bound LMI")
    if region.zeta_min is not None:
        fam.append("pole-region (damping cone) LMI")
    if region.alpha is not None:
        fam.append("pole-region (strip) LMI")
    if region.r_max is not None:
        fam.append("pole-region (disc) LMI")
    return fam


def _diagnose(P: _Parts, region: PoleRegion, gamma_fixed, eps) -> str:
    """Re-solve with constraint families removed; name the smallest failing set."""
    fam = _families(P, region)
    import itertools

    for size in range(1, len(fam) + 1):
        for subset in itertools.combinations(fam, size):
            cons, v = _build(P, region, set(subset), gamma_fixed, eps, None)
            obj = cp.Minimize(v["g"]) if isinstance(v["g"], cp.Variable) else cp.Minimize(0)
            status, _ = _solve(cons, obj, "diagnose")
            if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                return (f"{' + '.join(subset)} infeasible or failed (solver status "
                        f"'{status}'; every smaller subset of "
                        f"{{{', '.join(fam)}}} was solvable)")
    return "each constraint family is solvable alone and together when re-solved; " \
           "failure was numerical"


def _recover(P: _Parts, v) -> Controller:
    X, Y = v["X"].value, v["Y"].value
    Ah, Bh, Ch, Dh = v["Ah"].value, v["Bh"].value, v["Ch"].value, v["Dh"].value
    n = X.shape[0]
    M = np.eye(n)
    N = np.eye(n) - Y @ X  # M N^T = I - X Y  ->  N^T = I - X Y
    Dk = Dh
    Ck = (Ch - Dk @ P.C2 @ X) @ np.linalg.inv(M.T)
    Bk = np.linalg.solve(N, Bh - Y @ P.B2 @ Dk)
    Ak = np.linalg.solve(N, Ah - N @ Bk @ P.C2 @ X - Y @ P.B2 @ Ck @ M.T
                         - Y @ (P.A + P.B2 @ Dk @ P.C2) @ X) @ np.linalg.inv(M.T)
    return Controller(Ak, Bk, Ck, Dk)


def hinf_synthesis(plant: Plant, n_u: int, n_y: int, *, region: PoleRegion | None = None,
                   gamma_max: float | None = None, backoff: float = 0.01,
                   eps: float = 1e-7, rel_tol: float = 0.02) -> HinfResult:
    """Full-order H-infinity output feedback with optional pole region.

    Two solves: (1) minimise :math:`\\gamma` subject to all LMIs; (2) fix
    :math:`\\gamma = (1 + \\text{backoff})\\gamma_{opt}` and bound
    :math:`X, Y` and the controller variables (minimising :math:`\\mathrm{tr}(X+Y)`)
    so that :math:`N = I - YX` is well conditioned for the recovery.

    Parameters
    ----------
    plant : Plant
        Generalised plant, inputs ``[w; u]``, outputs ``[z; y]``, ``D22 = 0``.
    n_u, n_y : int
        Number of controls (last inputs) and measurements (last outputs).
    region : PoleRegion, optional
        Closed-loop pole region (damping cone and/or strip).
    gamma_max : float, optional
        Fail with :class:`SynthesisError` if the bound exceeds this value.
    backoff : float
        Relative increase of gamma in the second, conditioning solve.
    eps : float
        Strictness margin of each LMI.
    rel_tol : float
        Accepted relative excess of the verified norm over the LMI gamma.

    Raises
    ------
    SynthesisError
        Infeasible / failed solve (the message names the constraint family
        that fails, found by re-solving with families removed), or a
        controller failing the eigenvalue / norm verification.
    """
    region = region or PoleRegion()
    P = partition(plant, n_u, n_y)
    if np.any(P.D22 != 0):
        raise ValueError("hinf_synthesis: D22 (y/u feed-through) must be zero; "
                         "absorb it by a loop transformation first")
    fam = set(_families(P, region))
    has_perf = "H-inf bound LMI" in fam
    times = []
    cons, v = _build(P, region, fam, None if has_perf else 1.0, eps, None)
    obj = cp.Minimize(v["g"]) if has_perf else cp.Minimize(cp.trace(v["X"] + v["Y"]))
    status, t = _solve(cons, obj, "hinf step 1")
    times.append(t)
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise SynthesisError(f"hinf_synthesis: {_diagnose(P, region, None, eps)}")
    g_opt = float(v["g"].value) if has_perf else float("nan")
    if gamma_max is not None and has_perf and g_opt > gamma_max:
        raise SynthesisError(f"hinf_synthesis: H-inf bound LMI gives gamma = {g_opt:.6g} > "
                             f"gamma_max = {gamma_max:.6g}")
    g_fix = (1.0 + backoff) * g_opt if has_perf else 1.0
    scale = max(1.0, float(np.abs(v["X"].value).max()), float(np.abs(v["Y"].value).max()))
    cons2, v2 = _build(P, region, fam, g_fix, eps, None)
    status2, t2 = _solve(cons2, cp.Minimize(cp.trace(v2["X"] + v2["Y"])
                                            + 1e-3 * (cp.sum_squares(v2["Ah"]) + cp.sum_squares(v2["Bh"])
                                                      + cp.sum_squares(v2["Ch"]) + cp.sum_squares(v2["Dh"])) / scale),
                         "hinf step 2")
    times.append(t2)
    if status2 in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        v = v2
    else:
        _log.info("hinf_synthesis: conditioning solve failed (%s); using step-1 point", status2)
    try:
        K = _recover(P, v)
    except np.linalg.LinAlgError as exc:
        raise SynthesisError("hinf_synthesis: controller recovery failed: I - YX singular") from exc
    K = dataclasses.replace(K, input_names=plant.output_names[-n_y:],
                            output_names=plant.input_names[-n_u:],
                            notes=f"full-order H-inf LMI (SGC 1997), gamma_lmi={g_fix:.6g}")
    # --- independent verification -------------------------------------------------
    Acl, eigs = closed_loop(plant, K)
    if not np.all(eigs.real < 0):
        raise SynthesisError(f"hinf_synthesis: verification failed, closed loop unstable "
                             f"(max Re = {eigs.real.max():.3g} 1/s)")
    if (region.zeta_min is not None or region.alpha is not None or region.r_max is not None) \
            and not region.contains(eigs, 1e-6):
        raise SynthesisError(f"hinf_synthesis: verification failed, closed-loop poles outside "
                             f"the region (margin {region_margin(region, eigs):.3g})")
    gamma = float("nan")
    if has_perf:
        gamma, _ = hinf_norm(closed_loop_performance(plant, K, n_u, n_y))
        if gamma > g_fix * (1.0 + rel_tol):
            raise SynthesisError(f"hinf_synthesis: verification failed, closed-loop H-inf norm "
                                 f"{gamma:.6g} exceeds the LMI bound {g_fix:.6g}")
    _log.info("hinf_synthesis: gamma_lmi %.6g, verified %.6g, min damping %.3g",
              g_fix, gamma, damping_table(eigs)["damping"].min(initial=1.0))
    return HinfResult(K, gamma, g_fix, eigs, tuple(times))
