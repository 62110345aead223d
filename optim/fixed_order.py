"""Multi-plant fixed-order synthesis by iterative convex overbounding (ICO).

One controller :math:`K` of given order :math:`n_k` must, for *every* plant
:math:`P_i` of a set (operating points, lost-signal variants), place the
closed-loop poles in an LMI region (damping :math:`\\ge\\zeta_{min}`,
:math:`\\mathrm{Re}\\,s \\le -\\alpha`) and keep an H-infinity channel small.

With :math:`\\Theta = \\begin{bmatrix} D_k & C_k \\\\ B_k & A_k \\end{bmatrix}` the
closed loop is affine in :math:`\\Theta`:

.. math::

    A_{cl} = \\bar A + \\bar B \\Theta \\bar C,\\quad
    B_{cl} = \\bar B_1 + \\bar B\\Theta\\bar D_{21},\\quad
    C_{cl} = \\bar C_1 + \\bar D_{12}\\Theta\\bar C,\\quad
    D_{cl} = D_{11} + \\bar D_{12}\\Theta\\bar D_{21},

with :math:`\\bar A = \\mathrm{diag}(A, 0)`, :math:`\\bar B = \\mathrm{diag}(B_2, I)`,
:math:`\\bar C = \\mathrm{diag}(C_2, I)`.  The region and H-infinity
conditions (Chilali & Gahinet 1996; bounded-real lemma) with one Lyapunov
matrix :math:`P_i` per plant for the region and one :math:`Q_i` per plant for
the norm are bilinear in :math:`(P_i, \\Theta)`.  Around the current point
:math:`(P_0, \\Theta_0)`, write :math:`P = P_0 + \\Delta P`,
:math:`\\Theta = \\Theta_0 + \\Delta\\Theta`; the only non-convex term is
:math:`\\mathrm{He}(\\Delta P \\bar B\\, \\Delta\\Theta \\bar C)`, which is
over-bounded by Young's inequality

.. math::

    \\mathrm{He}(U V) \\preceq w\\, U U^T + w^{-1} V^T V
    \\quad(U = \\Delta P\\bar B,\\; V = \\Delta\\Theta\\bar C,\\; w > 0)

and turned into an LMI by a Schur complement.  The over-bounded problem is
convex, its feasible set lies inside the true one, and it contains
:math:`(\\Delta P, \\Delta\\Theta) = 0`, so the iterates stay feasible and the
objective decreases monotonically.  This is the iterative convex
overbounding of Sebe [1]_ in the form of Warner & Scruggs [2]_.

Two stages:

1. *Region* (needed when the start controller misses the region):
   (a) a derivative-free search on the closed-loop eigenvalues maximising the
   worst region margin over the plants (HIFOO-like, pragmatic; ICO alone
   was found to creep when the Lyapunov matrices must change a lot);
   (b) an LMI certificate, then, if still needed, ICO iterations minimising a
   slack :math:`t` with :math:`\\mathcal M_D(P_i, A_{cl,i}) \\preceq t I`,
   :math:`P_i \\succeq I`, until :math:`t \\le -\\delta`.
2. *Performance*: minimise :math:`\\gamma` (common to all plants) with the
   region kept at :math:`\\preceq -\\delta/2\\, I`.

Every iterate is re-checked by closed-loop eigenvalues and, at the end, by
an independent H-infinity norm per plant.

References
----------
.. [1] N. Sebe, "Sequential convex overbounding approximation method for
   bilinear matrix inequality problems," *IFAC-PapersOnLine* 51(25) (2018)
   102-109 (ROCOND 2018).
.. [2] E. C. Warner and J. T. Scruggs, "Iterative convex overbounding
   algorithms for BMI optimization problems," *IFAC-PapersOnLine* 50(1)
   (2017) 10449-10455.
.. [3] M. Chilali and P. Gahinet, "H-infinity design with pole placement
   constraints: an LMI approach," *IEEE TAC* 41(3) (1996) 358-367.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from typing import Sequence

import cvxpy as cp
import numpy as np

from .controller import Controller, closed_loop
from .lmi import PoleRegion, SynthesisError, closed_loop_performance, partition, region_margin
from .norms import hinf_norm
from .plant import Plant

__all__ = ["FixedOrderReport", "fixed_order_synthesis", "with_output_filter"]

_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class FixedOrderReport:
    """Iteration record of :func:`fixed_order_synthesis`.

    Attributes
    ----------
    iterations_region, iterations_performance : int
        Convex solves in stage 1 and stage 2 (analysis solves excluded).
    solve_times_s : tuple of float
        Wall time of every LMI solve (analysis solves included), s.
    slack_history, gamma_history : tuple of float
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


def with_output_filter(plant: Plant, filt: Plant, n_u: int) -> Plant:
    """Put a fixed block (e.g. a washout) in front of the control inputs.

    The last ``n_u`` plant inputs ``u`` are driven by ``filt`` (``v -> u``):

    .. math::

        A_a = \\begin{bmatrix} A & B_2 C_f \\\\ 0 & A_f \\end{bmatrix},\\;
        B_a = \\begin{bmatrix} B_1 & B_2 D_f \\\\ 0 & B_f \\end{bmatrix},\\;
        C_a = [C \\;\\; D_u C_f],\\; D_a = [D_w \\;\\; D_u D_f].

    Designing ``K`` on the result and using ``series(K, filt)`` on ``plant``
    gives the same closed loop.
    """
    if filt.n_outputs != n_u or not 0 < n_u <= plant.n_inputs:
        raise ValueError(f"with_output_filter: filter has {filt.n_outputs} outputs, need "
                         f"n_u = {n_u} (<= {plant.n_inputs} plant inputs)")
    nw, n, nf = plant.n_inputs - n_u, plant.n_states, filt.n_states
    B1, B2 = plant.B[:, :nw], plant.B[:, nw:]
    Dw, Du = plant.D[:, :nw], plant.D[:, nw:]
    A = np.block([[plant.A, B2 @ filt.C], [np.zeros((nf, n)), filt.A]])
    B = np.block([[B1, B2 @ filt.D], [np.zeros((nf, nw)), filt.B]])
    C = np.hstack([plant.C, Du @ filt.C])
    D = np.hstack([Dw, Du @ filt.D])
    names = plant.input_names[:nw] + tuple(f"{k}.filt_in{i}" for i, k in
                                           enumerate(plant.input_names[nw:][:filt.n_inputs]))
    names = names if len(names) == nw + filt.n_inputs else None
    return Plant(A.reshape(n + nf, n + nf), B, C, D, names, plant.output_names,
                 plant.state_names + tuple(f"filt{i}" for i in range(nf)))


@dataclasses.dataclass
class _Data:
    Ab: np.ndarray
    Bb: np.ndarray
    Cb: np.ndarray
    B1: np.ndarray
    D21: np.ndarray
    C1: np.ndarray
    D12: np.ndarray
    D11: np.ndarray


def _data(plant: Plant, n_u: int, n_y: int, nk: int) -> _Data:
    P = partition(plant, n_u, n_y)
    if np.any(P.D22 != 0):
        raise ValueError("fixed_order_synthesis: D22 (y/u feed-through) must be zero")
    n = P.A.shape[0]
    z = np.zeros
    Ab = np.block([[P.A, z((n, nk))], [z((nk, n)), z((nk, nk))]])
    Bb = np.block([[P.B2, z((n, nk))], [z((nk, n_u)), np.eye(nk)]])
    Cb = np.block([[P.C2, z((n_y, nk))], [z((nk, n)), np.eye(nk)]])
    nw, nz = P.B1.shape[1], P.C1.shape[0]
    return _Data(Ab, Bb, Cb, np.vstack([P.B1, z((nk, nw))]), np.vstack([P.D21, z((nk, nw))]),
                 np.hstack([P.C1, z((nz, nk))]), np.hstack([P.D12, z((nz, nk))]), P.D11)


def _theta(K: Controller) -> np.ndarray:
    return np.block([[K.D, K.C], [K.B, K.A]])


def _controller(theta: np.ndarray, n_u: int, n_y: int) -> Controller:
    return Controller(theta[n_u:, n_y:], theta[n_u:, :n_y], theta[:n_u, n_y:], theta[:n_u, :n_y])


def _sym(M):
    return 0.5 * (M + M.T)


def _overbound(F, U, V, w: float):
    """LMI [[F, U, V^T], [U^T, -I/w, 0], [V, 0, -w I]] (<= 0 bounds F + He(UV))."""
    nu_, nv = U.shape[1], V.shape[0]
    return cp.bmat([[F, U, V.T],
                    [U.T, -np.eye(nu_) / w, np.zeros((nu_, nv))],
                    [V, np.zeros((nv, nu_)), -w * np.eye(nv)]])


_W_SCALE = [1.0]


def _weight(P0: np.ndarray, d: _Data, theta0: np.ndarray) -> float:
    return _W_SCALE[0] * (np.linalg.norm(d.Cb, 2) * max(np.linalg.norm(theta0, 2), 1.0)
            / (max(np.linalg.norm(P0, 2), 1.0) * np.linalg.norm(d.Bb, 2)))


def _region_lmis(d: _Data, region: PoleRegion, P0, dP, th0, th, dth, S, linear_only: bool):
    """Region constraints for one plant; ``S`` is the right-hand side (scalar expr)."""
    P = P0 + dP
    N = d.Ab.shape[0]
    L = P @ d.Ab + P0 @ d.Bb @ th @ d.Cb + dP @ d.Bb @ th0 @ d.Cb
    U, V = dP @ d.Bb, dth @ d.Cb
    w = _weight(P0, d, th0)
    cons = []
    alpha = region.alpha if region.alpha is not None else (0.0 if region.zeta_min is None else None)
    if alpha is not None:
        F = L + L.T + 2 * alpha * P - S * np.eye(N)
        if linear_only:
            cons.append(_sym(F) << 0)
        else:
            cons.append(_sym(_overbound(F, U, V, w)) << 0)
    if region.zeta_min is not None:
        th_ = math.acos(region.zeta_min)
        Mc = np.array([[math.sin(th_), math.cos(th_)], [-math.cos(th_), math.sin(th_)]])
        KL = cp.kron(Mc, L)
        F = KL + KL.T - S * np.eye(2 * N)
        if linear_only:
            cons.append(_sym(F) << 0)
        else:
            cons.append(_sym(_overbound(F, cp.kron(Mc, U), cp.kron(np.eye(2), V), w)) << 0)
    cons.append(_sym(P) >> np.eye(N))
    return cons


def _perf_lmi(d: _Data, Q0, dQ, th0, th, dth, g, eps: float, linear_only: bool):
    Q = Q0 + dQ
    N, nw, nz = d.Ab.shape[0], d.B1.shape[1], d.C1.shape[0]
    LQ = Q @ d.Ab + Q0 @ d.Bb @ th @ d.Cb + dQ @ d.Bb @ th0 @ d.Cb
    QB = Q @ d.B1 + Q0 @ d.Bb @ th @ d.D21 + dQ @ d.Bb @ th0 @ d.D21
    Ccl = d.C1 + d.D12 @ th @ d.Cb
    Dcl = d.D11 + d.D12 @ th @ d.D21
    H = cp.bmat([[LQ + LQ.T + eps * np.eye(N), QB, Ccl.T],
                 [QB.T, -g * np.eye(nw) + eps * np.eye(nw), Dcl.T],
                 [Ccl, Dcl, -g * np.eye(nz) + eps * np.eye(nz)]])
    cons = [_sym(Q) >> eps * np.eye(N)]
    if linear_only:
        cons.append(_sym(H) << 0)
    else:
        m = d.Bb.shape[1]
        U = cp.vstack([dQ @ d.Bb, np.zeros((nw + nz, m))])
        V = cp.hstack([dth @ d.Cb, dth @ d.D21, np.zeros((m, nz))])
        cons.append(_sym(_overbound(H, U, V, _weight(Q0, d, th0))) << 0)
    return cons


def _solve(cons, obj, times: list) -> str:
    prob = cp.Problem(obj, cons)
    t0 = time.perf_counter()
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        times.append(time.perf_counter() - t0)
        return "solver_error"
    times.append(time.perf_counter() - t0)
    return prob.status


_OK = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _check(plants, K, region):
    margins, zetas, reals = [], [], []
    for p in plants:
        _, e = closed_loop(p, K)
        margins.append(region_margin(region, e))
        wn = np.abs(e)
        zetas.append(float(np.min(np.where(wn > 0, -e.real / np.where(wn > 0, wn, 1), 0.0))))
        reals.append(float(e.real.max()))
    return margins, zetas, reals


def _region_search(plants, th0, mask, n_u, n_y, region, target):
    """Maximise the worst region margin over the plants from the eigenvalues.

    A pragmatic start in the spirit of HIFOO (Burke, Henrion, Lewis & Overton,
    ROCOND 2006): the non-smooth function
    :math:`f(\\Theta) = -\\min_i \\text{margin}_i(\\Theta)` is minimised by
    Nelder-Mead until every plant is inside the region by ``target``.
    """
    from scipy.optimize import minimize

    free = mask > 0

    def unpack(v):
        th = np.zeros_like(th0)
        th[free] = v
        return th

    def f(v):
        try:
            m, _, _ = _check(plants, _controller(unpack(v), n_u, n_y), region)
        except (ArithmeticError, np.linalg.LinAlgError):
            return 1e6
        return -min(min(m), 10 * target)

    v0 = th0[free]
    if -f(v0) >= target:
        return th0, 0
    res = minimize(f, v0, method="Nelder-Mead",
                   options=dict(maxfev=4000, xatol=1e-6, fatol=1e-9, adaptive=True))
    v = res.x
    if -f(v) < target:  # a second restart from the best point
        res = minimize(f, v, method="Nelder-Mead", options=dict(maxfev=4000, adaptive=True))
        v = res.x
    _log.info("region search: worst margin %.4g after %d evaluations", -f(v), res.nfev)
    return unpack(v), int(res.nfev)


def fixed_order_synthesis(plants: Sequence[Plant], n_u: int, n_y: int, initial: Controller,
                          region: PoleRegion, *, delta: float = 1e-3, max_iter: int = 30,
                          rel_tol: float = 1e-3, strictly_proper: bool = False,
                          performance: bool = True, eps: float = 1e-7,
                          target_margin: float = 0.005) -> tuple[Controller, FixedOrderReport]:
    """One fixed-order controller for all ``plants``: pole region + min H-inf.

    Parameters
    ----------
    plants : sequence of Plant
        Generalised plants ``[w; u] -> [z; y]`` with ``D22 = 0``; the last
        ``n_u`` inputs and ``n_y`` outputs are control and measurement.  Put a
        fixed series block (washout) in with :func:`with_output_filter`.
    initial : Controller
        Start point (order ``n_k`` fixed by it), e.g. a lead-lag design.
    region : PoleRegion
        Target region (damping cone and/or strip) for every plant.
    delta : float
        Strictness of the region LMIs.
    max_iter : int
        Max convex solves per stage.
    rel_tol : float
        Stage 2 stops when gamma decreases by less than this fraction.
    strictly_proper : bool
        Fix ``D_k = 0``.
    performance : bool
        Run stage 2 (needs ``w``/``z`` channels in every plant).
    target_margin : float
        Region margin (damping units / 1/s) sought by the eigenvalue search of
        stage 1a when the initial controller misses the region.

    Returns
    -------
    (Controller, FixedOrderReport)

    Raises
    ------
    SynthesisError
        If the region cannot be reached (stage 1 stalls or its solver fails),
        or the final controller fails the eigenvalue check.
    """
    plants = list(plants)
    if not plants:
        raise ValueError("fixed_order_synthesis: plants is empty")
    nk = initial.order
    if initial.D.shape != (n_u, n_y):
        raise ValueError(f"fixed_order_synthesis: initial controller is {initial.D.shape} "
                         f"(outputs x inputs), expected ({n_u}, {n_y})")
    data = [_data(p, n_u, n_y, nk) for p in plants]
    perf = performance and all(d.B1.shape[1] and d.C1.shape[0] for d in data)
    mask = np.ones((n_u + nk, n_y + nk))
    if strictly_proper:
        mask[:n_u, :n_y] = 0.0
    th0 = _theta(initial) * np.where(mask > 0, 1.0, 0.0)
    times: list[float] = []
    Ns = [d.Ab.shape[0] for d in data]

    # ---- stage 1a: eigenvalue-based region search (only if the start misses it) ----
    th0, n_eval = _region_search(plants, th0, mask, n_u, n_y, region, target_margin)
    # ---- stage 1b: region certificate and ICO slack iterations ---------------------
    Ps = [cp.Variable((N, N), symmetric=True) for N in Ns]
    t = cp.Variable()
    cons = [t >= -delta]
    zero_th = np.zeros_like(th0)
    for d, P in zip(data, Ps):
        cons += _region_lmis(d, region, np.zeros_like(d.Ab), P, th0, th0, zero_th, t, True)
    # small trace term: once t hits -delta, keep the certificates well scaled
    reg_tr = sum(cp.trace(P) / N for P, N in zip(Ps, Ns)) * 1e-6
    status = _solve(cons, cp.Minimize(t + reg_tr), times)
    if status not in _OK:
        raise SynthesisError(f"fixed_order_synthesis: region analysis LMI at the initial "
                             f"controller failed (status '{status}')")
    P0s = [P.value for P in Ps]
    t_val = float(t.value)
    slack = [t_val]
    it1 = 0
    while t_val > -0.999 * delta:
        if it1 >= max_iter:
            raise SynthesisError(f"fixed_order_synthesis: pole-region LMI not reached after "
                                 f"{it1} iterations (slack t = {t_val:.3g} > 0)")
        dth = cp.multiply(mask, cp.Variable(th0.shape))
        dPs = [cp.Variable((N, N), symmetric=True) for N in Ns]
        t = cp.Variable()
        cons = [t >= -delta]
        for d, P0, dP in zip(data, P0s, dPs):
            cons += _region_lmis(d, region, P0, dP, th0, th0 + dth, dth, t, False)
        status = _solve(cons, cp.Minimize(t), times)
        it1 += 1
        if status not in _OK:
            raise SynthesisError(f"fixed_order_synthesis: pole-region LMI (stage 1, iteration "
                                 f"{it1}) solver status '{status}' at slack t = {t_val:.3g}")
        th0 = th0 + dth.value
        P0s = [P0 + dP.value for P0, dP in zip(P0s, dPs)]
        improvement = t_val - float(t.value)
        t_val = float(t.value)
        slack.append(t_val)
        _log.info("stage 1 iteration %d: slack %.4g", it1, t_val)
        if improvement < 1e-6 * max(1.0, abs(t_val)) and t_val > -0.999 * delta:
            raise SynthesisError(f"fixed_order_synthesis: pole-region LMI stalled at slack "
                                 f"t = {t_val:.3g} after {it1} iterations")

    # ---- stage 2: performance -----------------------------------------------------
    gammas: list[float] = []
    it2 = 0
    stop = "region only" if not perf else ""
    if perf:
        Qs = [cp.Variable((N, N), symmetric=True) for N in Ns]
        g = cp.Variable(nonneg=True)
        cons = []
        for d, Q in zip(data, Qs):
            cons += _perf_lmi(d, np.zeros_like(d.Ab), Q, th0, th0, zero_th, g, eps, True)
        status = _solve(cons, cp.Minimize(g), times)
        if status not in _OK:
            raise SynthesisError(f"fixed_order_synthesis: H-inf bound LMI analysis failed "
                                 f"(status '{status}')")
        Q0s, g_val = [Q.value for Q in Qs], float(g.value)
        gammas.append(g_val)
        while it2 < max_iter:
            dth = cp.multiply(mask, cp.Variable(th0.shape))
            dPs = [cp.Variable((N, N), symmetric=True) for N in Ns]
            dQs = [cp.Variable((N, N), symmetric=True) for N in Ns]
            g = cp.Variable(nonneg=True)
            cons = []
            for d, P0, dP, Q0, dQ in zip(data, P0s, dPs, Q0s, dQs):
                cons += _region_lmis(d, region, P0, dP, th0, th0 + dth, dth, -0.5 * delta, False)
                cons += _perf_lmi(d, Q0, dQ, th0, th0 + dth, dth, g, eps, False)
            status = _solve(cons, cp.Minimize(g), times)
            it2 += 1
            if status not in _OK:
                stop = f"solver status '{status}' at iteration {it2}; last feasible point kept"
                break
            th_new = th0 + dth.value
            margins, _, _ = _check(plants, _controller(th_new, n_u, n_y), region)
            if min(margins) < -1e-6:
                stop = f"iteration {it2} left the region by eigenvalue check; last point kept"
                break
            th0 = th_new
            P0s = [P0 + dP.value for P0, dP in zip(P0s, dPs)]
            Q0s = [Q0 + dQ.value for Q0, dQ in zip(Q0s, dQs)]
            new = float(g.value)
            gammas.append(new)
            _log.info("stage 2 iteration %d: gamma %.6g", it2, new)
            if g_val - new < rel_tol * g_val:
                g_val = new
                stop = f"gamma decrease below rel_tol after {it2} iterations"
                break
            g_val = new
        else:
            stop = f"max_iter = {max_iter} reached"

    K = _controller(th0, n_u, n_y)
    K = dataclasses.replace(K, input_names=plants[0].output_names[-n_y:],
                            output_names=plants[0].input_names[-n_u:],
                            notes=f"fixed-order ICO design, {len(plants)} plants")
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
                              gammas[-1] if gammas else float("nan"), stop)
    return K, report
