"""Multi-plant fixed-order synthesis by a sequence of convex LMI problems.

One controller :math:`K` of given order :math:`n_k` must, for *every* plant
:math:`P_i` of a set (operating points, lost-signal variants), place the
closed-loop poles in an LMI region (damping :math:`\\ge\\zeta_{min}`,
:math:`\\mathrm{Re}\\,s \\le -\\alpha`, optionally :math:`|s|\\le r_{max}`) with
one Lyapunov certificate :math:`P_i` per plant (a second one, :math:`Q_i`,
for the bounded-real lemma), and minimise a common bound
:math:`\\gamma` on the closed-loop H-infinity norms of the ``w -> z`` channels.
With :math:`\\Theta = \\begin{bmatrix} D_k & C_k \\\\ B_k & A_k \\end{bmatrix}` the
closed loop is affine in :math:`\\Theta` and the conditions are bilinear in
:math:`(P_i, \\Theta)`; each step solves their convex inner approximation
(iterative convex overbounding, Sebe [1]_, Warner & Scruggs [2]_; the
psd-convex over-estimate of Dinh et al. [3]_), see :mod:`optim.ico`.

Numerics (why it moves where a naive ICO creeps):

* control inputs and measurements are scaled to unit largest column / row
  norm over the plants (the controller is scaled back at the end);
* each closed loop is first balanced (diagonal similarity), then expressed in
  the real modal coordinates of its current closed loop (:func:`optim.ico.modal_basis`,
  used while the basis has condition number ``<= max_cond``).  There
  :math:`P_i = I` is the least conservative region certificate: the LMI
  margin equals the eigenvalue margin.  The conditions are congruence
  invariant, so the point stays feasible under these changes of coordinates
  and :math:`\\Delta P_i` is measured in the metric of the certificate;
* moderate certificate bounds per step, a small proximal term
  :math:`\\rho(\\|\\Delta\\Theta\\|^2 + \\sum\\|\\Delta Q_i\\|^2)` (Dinh et al.), and
  Young weights :math:`w_i` set from the previous step;
* a solver failure is retried from the last feasible point with a tenfold
  proximal weight (twice) instead of stopping.

Stages:

1. *Region*: from :math:`(P_i = I, \\Theta_0)` in modal coordinates, minimise
   :math:`\\tau` with :math:`\\mathcal M_D(P_i, A_{cl,i}) - m_k\\, I\\otimes P_i \\preceq \\tau I`,
   :math:`I \\preceq P_i \\preceq \\kappa_r I` (a Dinkelbach-type step on the
   generalised eigenvalue), where :math:`m_k = \\max_i \\lambda_{max}(\\mathcal M_D, I\\otimes P_i)`
   is the region measure (:func:`optim.ico.region_measure`).  The measure
   after the step, with the step's own certificates, is checked to be
   :math:`\\le m_k`; it is then recomputed in the new modal coordinates
   (never larger).  The stage ends at :math:`m_k \\le -\\delta`.
2. *Performance*: minimise :math:`\\gamma` subject to the region LMIs with
   the region certificates :math:`P_i` fixed (modal, margin
   :math:`\\delta\\,I\\otimes P_i`, exact LMIs in :math:`\\Delta\\Theta`) and the
   over-bounded bounded-real LMI with its own certificate :math:`Q_i`
   (coordinates with :math:`Q_i = I`, :math:`\\mu I \\preceq Q_i \\preceq \\kappa I` per
   step).  Every iterate is feasible and :math:`\\gamma` is non-increasing.

An optional eigenvalue search (``warm_start=True``; HIFOO-like Nelder-Mead
on the worst region margin, *not* an LMI method) may precede stage 1.  The
returned controller always comes out of the LMI sequence, and is verified
independently: closed-loop eigenvalues of every original plant against the
region and H-infinity norms by Hamiltonian iteration against :math:`\\gamma`.

References
----------
.. [1] N. Sebe, "Sequential convex overbounding approximation method for
   bilinear matrix inequality problems," *IFAC-PapersOnLine* 51(25) (2018)
   102-109 (ROCOND 2018).
.. [2] E. C. Warner and J. T. Scruggs, "Iterative convex overbounding
   algorithms for BMI optimization problems," *IFAC-PapersOnLine* 50(1)
   (2017) 10449-10455.
.. [3] Q. Tran Dinh, S. Gumussoy, W. Michiels and M. Diehl, "Combining
   convex-concave decompositions and linearization approaches for solving
   BMIs, with application to static output feedback," *IEEE TAC* 57(6)
   (2012) 1377-1390.
.. [4] M. Chilali and P. Gahinet, "H-infinity design with pole placement
   constraints: an LMI approach," *IEEE TAC* 41(3) (1996) 358-367.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
import warnings
from typing import Sequence

import cvxpy as cp
import numpy as np

from .controller import Controller, closed_loop
from .ico import Frame, brl_lmi, region_lmis, region_measure
from .lmi import PoleRegion, SynthesisError, closed_loop_performance, partition, region_margin
from .norms import hinf_norm
from .plant import Plant, with_output_filter  # noqa: F401  (re-exported)
from .region_search import region_search

__all__ = ["FixedOrderReport", "fixed_order_synthesis", "projected_region_steps", "with_output_filter"]

_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class FixedOrderReport:
    r"""Iteration record of :func:`fixed_order_synthesis`.

    Attributes
    ----------
    iterations_region, iterations_performance : int
        Accepted convex steps in stage 1 and stage 2 (analysis solves and
        retries excluded).
    solve_times_s : tuple of float
        Wall time of every LMI solve (analysis solves and retries included,
        problem construction excluded), s.
    slack_history : tuple of float
        Stage 1: region measure :math:`\max_i\lambda_{max}(\mathcal M_D, I\otimes P_i)`
        at the start and after every step (``<= -delta``: region reached).
    gamma_history : tuple of float
        Stage 2: LMI bound after the analysis solve and after every step.
    min_damping, max_real : tuple of float
        Per plant, from closed-loop eigenvalues of the returned controller.
    region_margin : tuple of float
        Per plant, :func:`optim.lmi.region_margin` (>= 0: inside).
    hinf : tuple of float
        Per plant verified closed-loop H-infinity norm (``nan`` without a
        performance channel).
    gamma : float
        LMI bound on ``max(hinf)``.
    stop_reason : str
    warm_start_evaluations : int
        Closed-loop evaluations of the optional eigenvalue search (0: unused).
    solver_retries : int
        Steps re-solved with a larger proximal weight after a solver failure.
    build_times_s : tuple of float
        cvxpy problem construction and compilation time per solve, s.
    """

    iterations_region: int
    iterations_performance: int
    solve_times_s: tuple[float, ...]
    slack_history: tuple[float, ...]
    gamma_history: tuple[float, ...]
    min_damping: tuple[float, ...]
    max_real: tuple[float, ...]
    region_margin: tuple[float, ...]
    hinf: tuple[float, ...]
    gamma: float
    stop_reason: str
    warm_start_evaluations: int = 0
    solver_retries: int = 0
    build_times_s: tuple[float, ...] = ()


def _theta(K: Controller) -> np.ndarray:
    return np.block([[K.D, K.C], [K.B, K.A]])


def _controller(theta: np.ndarray, n_u: int, n_y: int) -> Controller:
    return Controller(theta[n_u:, n_y:], theta[n_u:, :n_y], theta[:n_u, n_y:], theta[:n_u, :n_y])


def _io_scales(plants: Sequence[Plant], n_u: int, n_y: int) -> tuple[np.ndarray, np.ndarray]:
    """Common input / measurement scales: unit largest column norm of ``B2``, row norm of ``C2``."""
    parts = [partition(p, n_u, n_y) for p in plants]
    bu = np.max([np.linalg.norm(P.B2, axis=0) for P in parts], axis=0)
    cy = np.max([np.linalg.norm(P.C2, axis=1) for P in parts], axis=0)
    return np.where(bu > 0, 1.0 / np.where(bu > 0, bu, 1.0), 1.0), \
        np.where(cy > 0, 1.0 / np.where(cy > 0, cy, 1.0), 1.0)


def _frame(plant: Plant, n_u: int, n_y: int, nk: int, su: np.ndarray, sy: np.ndarray) -> Frame:
    """Augmented data :math:`\\bar A = \\mathrm{diag}(A, 0)`, :math:`\\bar B = \\mathrm{diag}(B_2, I)`, ...

    with ``u = diag(su) u_s`` and ``y_s = diag(sy) y``.
    """
    P = partition(plant, n_u, n_y)
    if np.any(P.D22 != 0):
        raise ValueError("fixed_order_synthesis: D22 (y/u feed-through) must be zero")
    n = P.A.shape[0]
    z = np.zeros
    B2, C2 = P.B2 * su, sy[:, None] * P.C2
    Ab = np.block([[P.A, z((n, nk))], [z((nk, n)), z((nk, nk))]])
    Bb = np.block([[B2, z((n, nk))], [z((nk, n_u)), np.eye(nk)]])
    Cb = np.block([[C2, z((n_y, nk))], [z((nk, n)), np.eye(nk)]])
    nw, nz = P.B1.shape[1], P.C1.shape[0]
    return Frame(Ab, Bb, Cb, np.vstack([P.B1, z((nk, nw))]), np.hstack([P.C1, z((nz, nk))]),
                 np.hstack([P.D12 * su, z((nz, nk))]), np.vstack([sy[:, None] * P.D21, z((nk, nw))]),
                 P.D11)


def _scale_theta(theta, su, sy, nk, inverse=False):
    lu, ry = np.concatenate([su, np.ones(nk)]), np.concatenate([sy, np.ones(nk)])
    if inverse:  # scaled -> physical
        return lu[:, None] * theta * ry[None, :]
    return theta / lu[:, None] / ry[None, :]


def _balance(frames: list[Frame], theta: np.ndarray) -> None:
    from scipy.linalg import matrix_balance

    for f in frames:
        _, (sca, _) = matrix_balance(f.closed(theta)[0], permute=False, separate=True)
        f.transform(np.diag(sca), np.diag(1.0 / sca))


# the iterates are re-checked exactly (Cholesky of the certificates, eigenvalues),
# so moderate interior-point tolerances suffice
_CLARABEL = dict(tol_gap_abs=1e-7, tol_gap_rel=1e-6, tol_feas=1e-7, max_iter=100,
                 direct_solve_method="faer", max_threads=1)


class _Heartbeat:
    """Logs ``LMI solve k running, N s`` every ``every_s`` seconds while a solve lasts, so that a
    long Clarabel call (15-20 s on ieee50) is not silence on the terminal."""

    def __init__(self, label: str, every_s: float = 4.0):
        self.label, self.every_s = label, every_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        t0 = time.perf_counter()
        while not self._stop.wait(self.every_s):
            _log.info("%s running, %.0f s", self.label, time.perf_counter() - t0)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        return False


def _solve(cons, obj, times: list, btimes: list):
    """Solve with Clarabel; records solver time and construction (cvxpy) time separately."""
    t0 = time.perf_counter()
    prob = cp.Problem(obj, cons)
    solver_s = None
    try:
        # "may be inaccurate": every iterate is re-checked exactly
        with warnings.catch_warnings(), _Heartbeat(f"LMI solve {len(times) + 1}"):
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            prob.solve(solver=cp.CLARABEL, **_CLARABEL)
        status = prob.status
        solver_s = prob.solver_stats.solve_time if prob.solver_stats else None
    except cp.error.SolverError:
        status = "solver_error"
    total = time.perf_counter() - t0
    solver_s = total if solver_s is None else min(float(solver_s), total)
    times.append(solver_s)
    btimes.append(total - solver_s)
    return status


_OK = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _regions(region, n: int) -> list[PoleRegion]:
    """One region per plant: a single :class:`PoleRegion` is shared by all."""
    if isinstance(region, PoleRegion):
        return [region] * n
    regions = list(region)
    if len(regions) != n or not all(isinstance(r, PoleRegion) for r in regions):
        raise ValueError(f"region: give one PoleRegion or {n} of them (one per plant), got {len(regions)}")
    return regions


def _measure(frames: list[Frame], theta: np.ndarray, region) -> float:
    """Region measure in the current coordinates (certificate ``I`` for every plant)."""
    return max(region_measure(r, f.closed(theta)[0], np.eye(f.N))
               for f, r in zip(frames, _regions(region, len(frames))))


def _analysis(frames, theta, region, perf, delta, eps, bounds, times, btimes):
    """Certificates at fixed ``theta``: region (min slack ``t``) or bounded-real (min ``gamma``)."""
    dPs = [cp.Variable((f.N, f.N), symmetric=True) for f in frames]
    s = cp.Variable()
    cons = [s >= -2 * delta] if not perf else []
    for f, dP, reg_i in zip(frames, dPs, _regions(region, len(frames))):
        I = np.eye(f.N)
        if perf:  # certificate Q_i of the bounded-real lemma alone
            cons += brl_lmi(f, theta, dP, None, s, 1.0, eps)
        else:
            cons += region_lmis(f, reg_i, theta, dP, None, 1.0, s, 0.0)
        cons += [dP >> (bounds[0] - 1.0) * I, dP << (bounds[1] - 1.0) * I]
    reg = sum(cp.trace(dP) / f.N for f, dP in zip(frames, dPs)) * 1e-6
    status = _solve(cons, cp.Minimize(s + reg), times, btimes)
    if status not in _OK:
        return status, None, None
    return status, float(s.value), [np.eye(f.N) + dP.value for f, dP in zip(frames, dPs)]


def _dtheta(theta, mask):
    V = cp.Variable(theta.shape)
    return V, [V[i, j] == 0 for i, j in zip(*np.nonzero(mask == 0))]


def _prox(V, theta, dPs=(), frames=()):
    return cp.sum_squares(V) / (1.0 + float(np.sum(theta ** 2))) \
        + sum(cp.sum_squares(dP) / f.N for f, dP in zip(frames, dPs))


def _step_region(rframes, theta, mask, region, m, delta, kappa, rho, ratios, times, btimes):
    """Stage-1 step around ``(P_i = I, theta)`` (modal coordinates where well conditioned).

    Dinkelbach-type: min ``tau`` with :math:`\\mathcal M_D(P_i, A_{cl,i}) - m\\,I\\otimes P_i
    \\preceq \\tau I`, :math:`P_i = I + \\Delta P_i`, :math:`0 \\preceq \\Delta P_i
    \\preceq (\\kappa - 1) I`, bilinear rest over-bounded (:func:`optim.ico.region_lmis`);
    ``m`` is the current region measure, so ``tau < 0`` certifies a decrease.
    """
    V, cons = _dtheta(theta, mask)
    tau = cp.Variable()
    cons.append(tau >= -10.0 * kappa * (abs(m) + delta))
    dPs = []
    for f, w, reg_i in zip(rframes, _weights(rframes, theta, ratios), _regions(region, len(rframes))):
        dP = cp.Variable((f.N, f.N), symmetric=True)
        dPs.append(dP)
        cons += region_lmis(f, reg_i, theta, dP, V, w, tau, -m)
        cons += [dP >> 0, dP << (kappa - 1.0) * np.eye(f.N)]
    status = _solve(cons, cp.Minimize(tau + rho * _prox(V, theta)), times, btimes)
    if status not in _OK or V.value is None:
        return status, None, None, None
    dth = V.value * (mask > 0)
    Ps = [np.eye(f.N) + dP.value for f, dP in zip(rframes, dPs)]
    return status, float(tau.value), dth, Ps


def _step_perf(rframes, hframes, theta, mask, region, opts, ws, rho, times, btimes):
    """Stage-2 step: region LMIs (fixed certificates, margin delta) + over-bounded BRL."""
    V, cons = _dtheta(theta, mask)
    g = cp.Variable()
    dQs = [cp.Variable((f.N, f.N), symmetric=True) for f in hframes]
    for f, reg_i in zip(rframes, _regions(region, len(rframes))):
        cons += region_lmis(f, reg_i, theta, None, V, 1.0, 0.0, opts["delta"])
    for f, dQ, w in zip(hframes, dQs, ws):
        I = np.eye(f.N)
        cons += brl_lmi(f, theta, dQ, V, g, w, opts["eps"])
        cons += [dQ >> (opts["mu"] - 1.0) * I, dQ << (opts["kappa"] - 1.0) * I]
    status = _solve(cons, cp.Minimize(g + rho * _prox(V, theta, dQs, hframes)), times, btimes)
    if status not in _OK or V.value is None:
        return status, None, None, None
    return status, float(g.value), V.value * (mask > 0), \
        [np.eye(f.N) + dQ.value for f, dQ in zip(hframes, dQs)]


def _weights(frames, theta, prev=None):
    """Young weights: ``||V|| / ||U||`` of the previous step, else a norm ratio."""
    out = []
    for k, f in enumerate(frames):
        w0 = np.linalg.norm(f.C, 2) * max(np.linalg.norm(theta, 2), 1.0) / max(
            np.linalg.norm(f.B, 2), 1e-12)
        w = w0
        if prev is not None and prev[k] is not None:
            w = float(np.clip(prev[k], 1e-3 * w0, 1e3 * w0))
        out.append(w)
    return out


def _ratios(frames, dth, Ps):
    out = []
    for f, P in zip(frames, Ps):
        u = np.linalg.norm((P - np.eye(f.N)) @ f.B, 2)
        v = np.linalg.norm(dth @ f.C, 2)
        out.append(v / u if u > 1e-12 and v > 1e-12 else None)
    return out


def _modal(frames, theta, max_cond):
    """Frames in modal coordinates where well conditioned (exact eigenvalue measure), else as is."""
    out = []
    for f in frames:
        g = dataclasses.replace(f)
        out.append(g if g.to_modal(theta, max_cond) else f)
    return out


def _renormalised(frames, Ps):
    """Copies of ``frames`` in the coordinates where ``Ps`` become ``I`` (or None)."""
    new = [dataclasses.replace(f) for f in frames]
    try:
        for f, P in zip(new, Ps):
            f.renormalise(P)
    except ArithmeticError:
        return None
    return new


def _check(plants, K, region):
    margins, zetas, reals = [], [], []
    for p, reg_i in zip(plants, _regions(region, len(plants))):
        _, e = closed_loop(p, K)
        margins.append(region_margin(reg_i, e))
        wn = np.abs(e)
        zetas.append(float(np.min(np.where(wn > 0, -e.real / np.where(wn > 0, wn, 1), 0.0))))
        reals.append(float(e.real.max()))
    return margins, zetas, reals


def projected_region_steps(history, delta: float) -> float:
    """Steps stage 1 still needs to reach region measure ``-delta`` at the mean decrease of its
    last two steps (``history``: the measure before the first step and after each step);
    0 once reached, ``inf`` when the last two steps did not decrease it, 0 with fewer than two
    steps taken (no rate yet).

    Parameters
    ----------
    history : sequence of float
        Region measures, first the start's.
    delta : float
        Region margin (> 0).
    """
    h = [float(x) for x in history]
    if h and h[-1] <= -delta:
        return 0.0
    if len(h) < 3:
        return 0.0
    rate = (h[-3] - h[-1]) / 2.0
    return math.inf if rate <= 0 else (h[-1] + delta) / rate


def fixed_order_synthesis(plants: Sequence[Plant], n_u: int, n_y: int, initial: Controller,
                          region: PoleRegion, *, delta: float = 1e-3, max_iter: int = 30,
                          rel_tol: float = 1e-3, strictly_proper: bool = False,
                          performance: bool = True, eps: float = 1e-7,
                          target_margin: float = 0.005, warm_start: bool = False,
                          max_iter_region: int | None = None, kappa: float = 100.0,
                          mu: float = 0.01, rho: float = 1e-4, max_cond: float = 1e4,
                          kappa_region: float = 10.0,
                          stop_when_slow: bool = False) -> tuple[Controller, FixedOrderReport]:
    """One fixed-order controller for all ``plants``: pole region + min H-inf.

    Parameters
    ----------
    plants : sequence of Plant
        Generalised plants ``[w; u] -> [z; y]`` with ``D22 = 0``; the last
        ``n_u`` inputs and ``n_y`` outputs are control and measurement.  Put a
        fixed series block (washout) in with :func:`with_output_filter`.
    n_u, n_y : int
        Number of control inputs and of measured outputs (the last ones of each plant).
    initial : Controller
        Start point (order ``n_k`` fixed by it), e.g. a lead-lag design.
    region : PoleRegion or sequence of PoleRegion
        Target region (damping cone, strip, disc) for every plant, or one per plant
        (e.g. a lower damping target for the plants that lost the remote signal).
    delta : float
        Region margin: stage 1 stops at region measure ``<= -delta``; stage 2
        keeps the region LMIs ``<= -delta I (x) P_i``.
    max_iter : int
        Max steps of stage 2.
    rel_tol : float
        Stage 2 stops when gamma decreases by less than this fraction.
    strictly_proper : bool
        Fix ``D_k = 0``.
    performance : bool
        Run stage 2 (needs ``w``/``z`` channels in every plant).
    eps : float
        Strictness of the bounded-real LMI (``eps diag(P, I, I)``).
    target_margin : float
        Region margin sought by the optional eigenvalue search.
    warm_start : bool
        Run the derivative-free eigenvalue search (HIFOO-like, not an LMI
        method) before stage 1; off by default.
    max_iter_region : int, optional
        Max steps of stage 1 (default ``max(100, max_iter)``).
    stop_when_slow : bool
        Also stop stage 1 (SynthesisError) as soon as, at the mean decrease of its last two
        steps, it would need more than ``max_iter_region`` steps in all
        (:func:`projected_region_steps`).  For a caller with a fallback: the rate is a forecast,
        and a stage that stalls and then speeds up (a test case here: 56 steps, near-flat from
        step 25 to 40) is stopped too.  Off by default.
    kappa, mu : float
        Per-step bounds ``mu I <= Q_i <= kappa I`` of the bounded-real
        certificates in their current coordinates (stage 2).
    kappa_region : float
        Per-step bound ``I <= P_i <= kappa_region I`` of the region
        certificates (stage 1).
    rho : float
        Proximal weight (relative to the current objective value).
    max_cond : float
        Largest condition number of a modal basis used as certificate
        coordinates; beyond it the step's own certificate is kept.

    Returns
    -------
    (Controller, FixedOrderReport)

    Raises
    ------
    SynthesisError
        If the region is not reached (stage 1 stalls, hits ``max_iter_region``
        or its solver fails after retries), or the final controller fails the
        eigenvalue / H-infinity verification.
    """
    plants = list(plants)
    if not plants:
        raise ValueError("fixed_order_synthesis: plants is empty")
    nk = initial.order
    if initial.D.shape != (n_u, n_y):
        raise ValueError(f"fixed_order_synthesis: initial controller is {initial.D.shape} "
                         f"(outputs x inputs), expected ({n_u}, {n_y})")
    if not (delta > 0 and kappa > 1 and 0 < mu < 1 and rho >= 0):
        raise ValueError(f"fixed_order_synthesis: delta = {delta}, kappa = {kappa}, mu = {mu}, "
                         f"rho = {rho}; need delta > 0, kappa > 1, 0 < mu < 1, rho >= 0")
    max_iter_region = max(100, max_iter) if max_iter_region is None else max_iter_region
    su, sy = _io_scales(plants, n_u, n_y)
    frames = [_frame(p, n_u, n_y, nk, su, sy) for p in plants]
    perf = performance and all(f.B1.shape[1] and f.C1.shape[0] for f in frames)
    mask = np.ones((n_u + nk, n_y + nk))
    if strictly_proper:
        mask[:n_u, :n_y] = 0.0
    th_phys = _theta(initial) * mask
    n_eval = 0
    if warm_start:  # optional, not an LMI method: only moves the start point
        th_phys, n_eval = region_search(plants, th_phys, mask, n_u, n_y, region, target_margin,
                                         _controller, _check)
    theta = _scale_theta(th_phys, su, sy, nk)
    times: list[float] = []
    btimes: list[float] = []

    # ---- stage 1: region (certificate P_i fixed per step: modal where well conditioned) ----
    _balance(frames, theta)
    hframes = [dataclasses.replace(f) for f in frames]  # balanced; for the BRL certificates
    if not all(dataclasses.replace(f).to_modal(theta, max_cond) for f in frames):
        status, _, Ps = _analysis(frames, theta, region, False, delta, eps, (1.0, 1e3),
                                  times, btimes)
        if Ps is None or (new := _renormalised(frames, Ps)) is None:
            raise SynthesisError(f"fixed_order_synthesis: region analysis LMI at the initial "
                                 f"controller failed (status '{status}')")
        frames = new
    rframes = _modal(frames, theta, max_cond)
    m = _measure(rframes, theta, region)
    slack = [m]
    it1, stall, retries, ratios = 0, 0, 0, None
    while m > -delta:
        if it1 >= max_iter_region:
            raise SynthesisError(f"fixed_order_synthesis: pole-region LMI not reached after "
                                 f"{it1} steps (region measure {m:.4g} > -delta = {-delta:g})")
        r = rho * max(abs(m), delta)
        for _ in range(3):
            status, _, dth, Ps = _step_region(rframes, theta, mask, region, m, delta,
                                              kappa_region, r, ratios, times, btimes)
            cand = None if Ps is None else _renormalised(rframes, Ps)
            if cand is not None:
                ratios = _ratios(rframes, dth, Ps)
                break
            ratios = None
            retries += 1
            r *= 10.0
            _log.info("region step: %s; re-solving with proximal weight %.3g", status, r)
        else:
            raise SynthesisError(f"fixed_order_synthesis: pole-region LMI (stage 1, step "
                                 f"{it1 + 1}) failed with status '{status}' after retries, "
                                 f"at region measure {m:.4g}")
        th_new = theta + dth
        m_cert = _measure(cand, th_new, region)  # the step's certificates, new controller
        if m_cert > m + 1e-6 * max(1.0, abs(m)):
            raise SynthesisError(f"fixed_order_synthesis: pole-region LMI (stage 1, step {it1 + 1}) "
                                 f"did not keep its certificate (measure {m_cert:.6g} > {m:.6g}); "
                                 f"solver inaccuracy")
        if m_cert > m:   # within rounding: the step found no decrease at all
            raise SynthesisError(f"fixed_order_synthesis: pole-region LMI stalled at region "
                                 f"measure {m:.4g} after {it1} steps (no decrease in step {it1 + 1})")
        new = _modal(cand, th_new, max_cond)
        m_new = _measure(new, th_new, region)
        it1 += 1
        stall = stall + 1 if m - m_new < 1e-4 * max(abs(m), delta) else 0
        theta, rframes, m = th_new, new, m_new
        slack.append(m)
        _log.info("pole-region LMI step %d of at most %d: region measure %.5g (target <= %.3g)",
                  it1, max_iter_region, m, -delta)
        if stall >= 5:
            raise SynthesisError(f"fixed_order_synthesis: pole-region LMI stalled at region "
                                 f"measure {m:.4g} after {it1} steps")
        need = projected_region_steps(slack, delta) if stop_when_slow else 0.0
        if m > -delta and it1 + need > max_iter_region:
            raise SynthesisError(f"fixed_order_synthesis: pole-region LMI too slow: region measure "
                                 f"{m:.4g} after {it1} steps, about {need:.0f} more at the last two "
                                 f"steps' rate, past max_iter_region = {max_iter_region}")

    # ---- stage 2: performance (BRL certificates Q_i by ICO, region kept) ----------
    gammas: list[float] = []
    it2 = 0
    stop = "region only" if not perf else ""
    if perf:
        hframes = _modal(hframes, theta, max_cond)
        status, g_val, Qs = _analysis(hframes, theta, region, True, delta, eps, (1e-3, 1e3),
                                      times, btimes)
        if Qs is None or (new := _renormalised(hframes, Qs)) is None:
            raise SynthesisError(f"fixed_order_synthesis: H-inf bound LMI analysis failed "
                                 f"(status '{status}')")
        hframes = new
        gammas.append(g_val)
        ratios = None
        opts = dict(delta=delta, eps=eps, kappa=kappa, mu=mu)
        while it2 < max_iter:
            r = rho * g_val
            for _ in range(3):
                ws = _weights(hframes, theta, ratios)
                status, g_new, dth, Qs = _step_perf(rframes, hframes, theta, mask, region, opts,
                                                    ws, r, times, btimes)
                new_h = None if Qs is None else _renormalised(hframes, Qs)
                if new_h is not None:
                    break
                retries += 1
                r *= 10.0
                ratios = None
                _log.info("performance step: %s; re-solving from the last feasible point "
                          "with proximal weight %.3g", status, r)
            if new_h is None:
                stop = f"solver status '{status}' at step {it2 + 1} after retries; " \
                       f"last feasible point kept"
                break
            th_new = theta + dth
            K_new = _controller(_scale_theta(th_new, su, sy, nk, inverse=True), n_u, n_y)
            if (min(_check(plants, K_new, region)[0]) < -1e-6 or g_new > g_val * (1 + 1e-6)
                    or _measure(rframes, th_new, region) > -delta * (1 - 1e-3)):
                stop = f"step {it2 + 1} failed the eigenvalue / certificate / monotonicity " \
                       f"check; last point kept"
                break
            ratios = _ratios(hframes, dth, Qs)
            it2 += 1
            theta, hframes = th_new, new_h
            rframes = _modal(rframes, theta, max_cond)
            gammas.append(g_new)
            _log.info("H-inf LMI step %d of at most %d: gamma %.6g", it2, max_iter, g_new)
            if g_val - g_new < rel_tol * g_val:
                g_val = g_new
                stop = f"gamma decrease below rel_tol after {it2} steps"
                break
            g_val = g_new
        else:
            stop = f"max_iter = {max_iter} reached"

    # ---- independent verification on the original plants -----------------------------
    K = _controller(_scale_theta(theta, su, sy, nk, inverse=True), n_u, n_y)
    K = dataclasses.replace(K, input_names=plants[0].output_names[-n_y:],
                            output_names=plants[0].input_names[-n_u:],
                            notes=f"fixed-order ICO LMI design, {len(plants)} plants"
                                  + (", eigenvalue-search warm start" if warm_start else ""))
    margins, zetas, reals = _check(plants, K, region)
    if min(margins) < -1e-6 or max(reals) >= 0:
        raise SynthesisError(f"fixed_order_synthesis: verification failed, per-plant region "
                             f"margins {np.round(margins, 6).tolist()}")
    hinf = [hinf_norm(closed_loop_performance(p, K, n_u, n_y))[0] if perf else float("nan")
            for p in plants]
    if perf and max(hinf) > gammas[-1] * 1.02:
        raise SynthesisError(f"fixed_order_synthesis: verification failed, H-inf norm "
                             f"{max(hinf):.6g} exceeds the LMI bound {gammas[-1]:.6g}")
    report = FixedOrderReport(it1, it2, tuple(times), tuple(slack), tuple(gammas), tuple(zetas),
                              tuple(reals), tuple(margins), tuple(hinf),
                              gammas[-1] if gammas else float("nan"), stop, n_eval,
                              retries, tuple(btimes))
    return K, report
