"""Fixed-order controller refined on full-order plants by eigenvalue sensitivities.

The LMI synthesis (:mod:`optim.fixed_order`) certifies a controller on *reduced* plants; a mode
the reduction misses can still be destabilized on the full model (docs/design.md, section 5).
:func:`refine_controller` takes a controller of fixed order and moves all its parameters
:math:`\\Theta = \\begin{bmatrix} D_k & C_k \\\\ B_k & A_k \\end{bmatrix}` so that every
closed-loop eigenvalue of every *full* plant satisfies its target, the approach of HIFOO
(Burke, Henrion, Lewis & Overton, IFAC 2006) and of MATLAB's ``systune`` for pole constraints,
written here as a smooth penalty for L-BFGS.

With a strictly proper plant :math:`(A, B, C, 0)` the closed loop ``u = K y`` (positive feedback,
:func:`optim.controller.closed_loop`) is the static-output-feedback embedding

.. math::
    A_{cl}(\\Theta) = \\begin{bmatrix} A & 0 \\\\ 0 & 0 \\end{bmatrix}
    + \\begin{bmatrix} B & 0 \\\\ 0 & I \\end{bmatrix} \\Theta
      \\begin{bmatrix} C & 0 \\\\ 0 & I \\end{bmatrix},

so a simple eigenvalue :math:`\\lambda` with right and left eigenvectors :math:`v, w` has the
gradient :math:`\\partial\\lambda/\\partial\\Theta = (\\mathcal B^H w)^{*}(\\mathcal C v)^T /
(w^H v)` (one outer product per eigenvalue, Wilkinson's first-order perturbation).  With
:math:`\\lambda = \\sigma + j\\omega`, :math:`\\zeta = -\\sigma/|\\lambda|`,
:math:`\\partial\\zeta/\\partial\\sigma = -\\omega^2/|\\lambda|^3`,
:math:`\\partial\\zeta/\\partial\\omega = \\sigma\\omega/|\\lambda|^3`.

Penalty, summed over the plants (:class:`ModeTargets` per plant):

(each aimed ``margin`` beyond its target, see :func:`refine_controller`)

* every eigenvalue (but the rigid ones, :math:`|\\lambda| <` ``zero_tol``) with
  :math:`\\sigma > -\\alpha`: :math:`w_s(\\sigma + \\alpha)^2`;
* every oscillatory eigenvalue in ``band_hz``: :math:`(\\zeta_t - \\zeta)_+^2`;
* every other one in ``em_hz``: :math:`(\\min(\\zeta_t, \\zeta_{ol} - h) - \\zeta)_+^2` with
  :math:`\\zeta_{ol}` the damping of the nearest open-loop eigenvalue: a mode the controller
  cannot reach stays where it is and costs nothing, one it can reach may lose at most ``harm``.

A tiny ridge :math:`r\\|\\Theta\\|^2` keeps the realization bounded (the parameterization is
redundant up to a similarity transform).  The gradient is checked against finite differences in
``tests/test_refine.py``.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.linalg as sl
import scipy.optimize as so

from .controller import Controller
from .plant import Plant
from .threads import one_blas_thread

__all__ = ["ModeTargets", "EffortWeight", "RefineResult", "refine_controller", "penalty", "effort",
           "pad_controller"]

TWO_PI = 2.0 * np.pi


@dataclasses.dataclass(frozen=True)
class ModeTargets:
    """Closed-loop eigenvalue targets of one plant.

    Attributes
    ----------
    zeta : float
        Damping ratio wanted for every mode in ``band_hz``.
    band_hz : tuple of float
        The band of the modes that must reach ``zeta`` (the critical band).
    harm : float
        Damping a mode in ``em_hz`` but outside ``band_hz`` may lose against the nearest
        open-loop eigenvalue (its target is never above ``zeta``).
    em_hz : tuple of float
        The electromechanical band checked for harm.
    alpha : float
        Every eigenvalue must have :math:`\\mathrm{Re}\\,\\lambda \\le -\\alpha` (1/s).
    """

    zeta: float
    band_hz: tuple[float, float]
    harm: float = 0.005
    em_hz: tuple[float, float] = (0.08, 3.5)
    alpha: float = 1e-3

    def __post_init__(self):
        if not 0 < self.zeta < 1:
            raise ValueError(f"ModeTargets: zeta = {self.zeta} must be in (0, 1)")
        for name in ("band_hz", "em_hz"):
            lo, hi = getattr(self, name)
            if not 0 <= lo < hi:
                raise ValueError(f"ModeTargets: {name} = {getattr(self, name)} is not a band")
        if self.harm < 0 or self.alpha < 0:
            raise ValueError("ModeTargets: harm and alpha must be >= 0")


@dataclasses.dataclass
class RefineResult:
    """Outcome of :func:`refine_controller`.

    Attributes
    ----------
    controller : Controller
        The refined controller (same order, names and notes as the start).
    penalty_start, penalty : float
        Penalty of the start and of the result (0: every target met).
    worst : list of float
        Per plant, the smallest :math:`\\zeta - \\zeta_{target}` over its targeted modes and
        :math:`-(\\sigma + \\alpha)` over its eigenvalues (>= 0: the plant meets its targets).
    iterations, evaluations : int
    seconds : float
    message : str
        The optimizer's stop reason.
    """

    controller: Controller
    penalty_start: float
    penalty: float
    worst: list
    iterations: int
    evaluations: int
    seconds: float
    message: str

    @property
    def met(self) -> bool:
        """True when every plant meets its targets."""
        return min(self.worst) >= 0.0


@dataclasses.dataclass(frozen=True)
class EffortWeight:
    r"""A frequency-weighted control-effort term of the penalty.

    :math:`\rho\,\mathrm{mean}_f \sum_j |W(j\omega_f)\,K_j(j\omega_f)\,s_j|^2`: the controller's
    gain from input ``j`` (times ``scale[j]``, e.g. the size of that measurement's swings) through
    the fixed output filter ``W`` (the roll-off and washout in front of the actuator, ``filt``),
    over the frequencies ``freqs_hz`` where the controller should be quiet (above the band it
    damps: the fast swings it would otherwise pass to the actuator).

    Attributes
    ----------
    freqs_hz : tuple of float
    scale : tuple of float
        One per controller input.
    rho : float
        Weight.
    filt : Plant or None
        Single-input single-output filter in series after the controller (None: 1).
    """

    freqs_hz: tuple
    scale: tuple
    rho: float
    filt: Plant | None = None

    def __post_init__(self):
        if self.rho < 0 or not len(self.freqs_hz) or min(self.freqs_hz) <= 0:
            raise ValueError("EffortWeight: rho >= 0 and positive frequencies needed")


def effort(K: Controller, w: EffortWeight, grad: bool = True):
    """The :class:`EffortWeight` term of ``K`` and its gradient.

    Parameters
    ----------
    K : Controller
        A single-output controller.
    w : EffortWeight
        The term (its ``scale`` has one entry per controller input).
    grad : bool
        Compute the gradient too.

    Returns
    -------
    tuple
        ``(value, gradient with respect to Theta)`` (the gradient is zero when ``grad`` is False).
    """
    from .plant import frequency_response
    nu, ny = K.D.shape
    if nu != 1 or len(w.scale) != ny:
        raise ValueError(f"effort: a single-output controller with {len(w.scale)} inputs expected")
    s = 2j * np.pi * np.asarray(w.freqs_hz, dtype=float)
    Wf = (frequency_response(w.filt, w.freqs_hz)[:, 0, 0] if w.filt is not None else np.ones(len(s)))
    sc = np.asarray(w.scale, dtype=float)
    n = K.order
    total, G = 0.0, np.zeros((nu + n, ny + n))
    for sk, wk in zip(s, Wf):
        R = np.linalg.solve(sk * np.eye(n) - K.A, np.eye(n)) if n else np.zeros((0, 0))
        RB = R @ K.B                                    # (n, ny)
        CR = K.C @ R                                    # (1, n)
        Kj = (K.D + K.C @ RB)[0]                        # (ny,)
        g = (abs(wk) ** 2) * sc ** 2                    # |W s_j|^2
        total += float(np.sum(g * np.abs(Kj) ** 2))
        if grad:
            c = 2 * g * np.conj(Kj)                     # d|K_j|^2 = Re(c_j dK_j)
            G[0, :ny] += c.real                         # dK_j/dD_j = 1
            G[0, ny:] += (RB @ c).real                  # dK_j/dC = (R B)_j
            G[1:, :ny] += (CR.T * c[None, :]).real      # dK_j/dB_{:,j} = (C R)^T
            G[1:, ny:] += (CR.T @ (RB @ c)[None, :]).real   # dK_j/dA = (C R)^T (R B_j)^T
    m = len(s)
    return w.rho * total / m, w.rho * G / m


def pad_controller(K: Controller, order: int, seed: int = 0, coupling: float = 1e-3) -> Controller:
    """``K`` with states added up to ``order``.

    The new states are stable real poles (-2 ... -8 1/s) weakly coupled to the inputs and the
    output, so that their gradients in :func:`refine_controller` are not zero.

    Parameters
    ----------
    K : Controller
        The controller to pad.
    order : int
        The order wanted (at least ``K.order``).
    seed : int
        Seed of the random coupling.
    coupling : float
        Size of the coupling entries.

    Returns
    -------
    Controller
        ``K`` itself when it already has ``order`` states.
    """
    n0 = K.order
    if order < n0:
        raise ValueError(f"pad_controller: order {order} < the controller's {n0}")
    if order == n0:
        return K
    rng = np.random.default_rng(seed)
    ny, nu = K.D.shape[1], K.D.shape[0]
    A = np.diag(-np.linspace(2.0, 8.0, order))
    B = coupling * rng.standard_normal((order, ny))
    C = coupling * rng.standard_normal((nu, order))
    A[:n0, :n0], B[:n0], C[:, :n0] = K.A, K.B, K.C
    return Controller(A, B, C, K.D.copy(), K.input_names, K.output_names, K.notes)


def _embedding(P: Plant, nk: int):
    n, m, p = P.n_states, P.n_inputs, P.n_outputs
    A = np.zeros((n + nk, n + nk))
    A[:n, :n] = P.A
    B = np.zeros((n + nk, m + nk))
    B[:n, :m], B[n:, m:] = P.B, np.eye(nk)
    C = np.zeros((p + nk, n + nk))
    C[:p, :n], C[p:, n:] = P.C, np.eye(nk)
    return A, B, C


def _theta(K: Controller) -> np.ndarray:
    return np.block([[K.D, K.C], [K.B, K.A]])


def _from_theta(T: np.ndarray, K: Controller) -> Controller:
    nu = K.D.shape[0]
    ny = K.D.shape[1]
    return Controller(T[nu:, ny:], T[nu:, :ny], T[:nu, ny:], T[:nu, :ny], K.input_names, K.output_names,
                      K.notes)


class _Problem:
    def __init__(self, plants, targets, nk, zero_tol, stab_weight, margin=0.0):
        for P in plants:
            if np.any(P.D != 0):
                raise ValueError("refine_controller: the plants must be strictly proper (D = 0); put the "
                                 "controller's fixed low-pass into the plant")
        self.emb = [_embedding(P, nk) for P in plants]
        self.targets = targets
        self.zero_tol = zero_tol
        self.stab_weight = stab_weight
        self.margin = margin
        self.open = []
        for P in plants:
            lam = np.linalg.eigvals(P.A)
            self.open.append(lam[lam.imag > 1e-9])

    def _target(self, lam, t: ModeTargets, lam_open) -> float | None:
        f = lam.imag / TWO_PI
        if t.band_hz[0] <= f <= t.band_hz[1]:
            return t.zeta
        if t.em_hz[0] <= f <= t.em_hz[1]:
            if lam_open.size == 0:
                return None
            j = int(np.argmin(np.abs(lam_open - lam)))
            return min(t.zeta, -lam_open[j].real / abs(lam_open[j]) - t.harm)
        return None

    def __call__(self, T: np.ndarray, grad: bool = True):
        total, G, worst = 0.0, np.zeros_like(T), []
        for (A, B, C), t, lam_open in zip(self.emb, self.targets, self.open):
            Acl = A + B @ T @ C
            if grad:
                lam, W, V = sl.eig(Acl, left=True, right=True)
            else:
                lam = np.linalg.eigvals(Acl)
            if not np.all(np.isfinite(lam)):
                raise ArithmeticError("refine_controller: non-finite closed-loop eigenvalues")
            w_p = np.inf
            for i in np.nonzero(lam.imag >= 0)[0]:
                z = lam[i]
                s, om, r = z.real, z.imag, abs(z)
                if r < self.zero_tol:
                    continue
                ds = dw = 0.0
                w_p = min(w_p, -(s + t.alpha))
                if s > -t.alpha - self.margin:
                    v = s + t.alpha + self.margin
                    total += self.stab_weight * v * v
                    ds += 2 * self.stab_weight * v
                if om > 1e-9:
                    zt = self._target(z, t, lam_open)
                    if zt is not None:
                        zeta = -s / r
                        w_p = min(w_p, zeta - zt)
                        if zeta < zt + self.margin:
                            v = zt + self.margin - zeta
                            total += v * v
                            ds += 2 * v * om * om / r ** 3
                            dw += -2 * v * s * om / r ** 3
                if grad and (ds or dw):
                    wv = W[:, i].conj() @ V[:, i]
                    if abs(wv) < 1e-14:
                        continue               # defective: no first-order gradient
                    dl = np.outer(W[:, i].conj() @ B, C @ V[:, i]) / wv
                    G += ds * dl.real + dw * dl.imag
            worst.append(float(w_p))
        return total, G, worst


def penalty(plants, K: Controller, targets, *, zero_tol: float = 1e-6, stab_weight: float = 100.0):
    """The penalty of the module docstring, aimed at the targets themselves (no margin).

    Parameters
    ----------
    plants : list of Plant
        Strictly proper plants, as for :func:`refine_controller`.
    K : Controller
        The controller rated.
    targets : list of ModeTargets
        One per plant.
    zero_tol : float
        Eigenvalues smaller than this in modulus are not constrained.
    stab_weight : float
        Weight of the stability part.

    Returns
    -------
    tuple
        ``(penalty, gradient with respect to Theta, worst margin per plant)``.
    """
    prob = _Problem(plants, targets, K.order, zero_tol, stab_weight)
    return prob(_theta(K))


@one_blas_thread
def refine_controller(plants: list[Plant], K0: Controller, targets: list[ModeTargets], *,
                      max_iter: int = 400, ridge: float = 1e-6, zero_tol: float = 1e-6,
                      stab_weight: float = 100.0, max_seconds: float = 120.0,
                      margin: float = 0.002, restarts: int = 3,
                      effort_weight: EffortWeight | None = None) -> RefineResult:
    """Move every parameter of ``K0`` to meet ``targets`` on ``plants`` (module docstring).

    Parameters
    ----------
    plants : list of Plant
        Strictly proper plants whose last input is driven by the controller and whose last
        ``K0.D.shape[1]`` outputs it reads (every fixed block of the implementation inside).
    K0 : Controller
        The start; its order is kept (:func:`pad_controller` raises it).
    targets : list of ModeTargets
        One per plant.
    max_iter : int
        L-BFGS iterations.
    ridge : float
        Weight of :math:`\\|\\Theta\\|^2`.
    zero_tol : float
        Eigenvalues smaller than this in modulus (a rigid-body angle mode the loop cannot see)
        are not constrained.
    stab_weight : float
        Weight of the stability part of the penalty.
    max_seconds : float
        Wall-clock bound: the optimizer stops at the first iteration beyond it.
    margin : float
        The penalty aims this far beyond every target (damping, and 1/s for ``alpha``): a
        quadratic penalty's gradient vanishes at its boundary, so aiming at the target itself
        stops just short of it.  ``worst`` and ``met`` are against the targets themselves.
    effort_weight : EffortWeight, optional
        Adds the frequency-weighted control effort (:func:`effort`) to the penalty.
    restarts : int
        Restarts of L-BFGS from the best point after a failed line search (the penalty is not
        smooth where a mode crosses its target), while each gains at least 1 %.

    Returns
    -------
    RefineResult
        Never raises on a target missed: ``met`` and ``worst`` say so, the caller decides.

    Raises
    ------
    ValueError
        On plants with a feedthrough or a target list of the wrong length.
    ArithmeticError
        When an eigenvalue computation fails (non-finite closed loop).
    """
    if len(targets) != len(plants):
        raise ValueError(f"refine_controller: {len(targets)} targets for {len(plants)} plants")
    prob = _Problem(plants, targets, K0.order, zero_tol, stab_weight, margin)
    check = _Problem(plants, targets, K0.order, zero_tol, stab_weight)
    T0 = _theta(K0)
    shape = T0.shape
    best = {"x": T0.ravel().copy(), "f": np.inf}

    def fun(x):
        T = x.reshape(shape)
        f, G, _ = prob(T)
        if effort_weight is not None:
            fe, Ge = effort(_from_theta(T, K0), effort_weight)
            f, G = f + fe, G + Ge
        f += ridge * float(x @ x)
        if f < best["f"]:
            best["x"], best["f"] = x.copy(), f
        return f, (G + 2 * ridge * T).ravel()

    p0 = check(T0, grad=False)[0]
    t0 = time.perf_counter()
    n_iter = [0]

    class _Stop(Exception):
        pass

    def callback(x):
        n_iter[0] += 1
        if time.perf_counter() - t0 > max_seconds:
            raise _Stop

    x, nfev, message = T0.ravel(), 0, ""
    try:
        for _ in range(1 + restarts):
            f_before = best["f"]
            res = so.minimize(fun, x, jac=True, method="L-BFGS-B", callback=callback,
                              options={"maxiter": max(max_iter - n_iter[0], 1)})
            message, nfev = str(res.message), nfev + int(res.nfev)
            x = best["x"]
            # the penalty is not smooth where modes cross a target: a line search that fails there
            # ("ABNORMAL") is restarted from the best point with a fresh curvature estimate
            if "ABNORMAL" not in message or best["f"] > 0.99 * f_before or n_iter[0] >= max_iter:
                break
    except _Stop:
        message = f"stopped at the time bound ({max_seconds:g} s)"
    x = best["x"]
    K = _from_theta(x.reshape(shape), K0)
    f, _, worst = check(x.reshape(shape), grad=False)
    return RefineResult(K, float(p0), float(f), worst, n_iter[0], nfev, time.perf_counter() - t0, message)
