"""Convex steps of the multi-plant fixed-order design (iterative convex overbounding).

Building blocks of :func:`optim.fixed_order.fixed_order_synthesis`; this
module knows one plant at a time in *certificate coordinates* and writes the
convex (LMI) restriction of the bilinear region / bounded-real conditions
around the current point.

Closed loop of plant :math:`i` with :math:`\\Theta = \\begin{bmatrix} D_k & C_k \\\\
B_k & A_k \\end{bmatrix}`:

.. math::

    A_{cl} = \\bar A + \\bar B \\Theta \\bar C,\\;
    B_{cl} = \\bar B_1 + \\bar B \\Theta \\bar D_{21},\\;
    C_{cl} = \\bar C_1 + \\bar D_{12} \\Theta \\bar C,\\;
    D_{cl} = D_{11} + \\bar D_{12} \\Theta \\bar D_{21}.

A closed-loop state similarity :math:`x = S x'` keeps this affine form with
:math:`(S^{-1}\\bar A S, S^{-1}\\bar B, \\bar C S, S^{-1}\\bar B_1, \\bar C_1 S)`
and the same :math:`\\Theta`, while a certificate becomes :math:`S^T P S`.
Before every step the coordinates are chosen so that the current
certificate is :math:`P_0 = I` (:meth:`Frame.renormalise`, :math:`S = L^{-T}`
with :math:`P_0 = L L^T`).  All conditions used are congruence invariant
(strictness margins are written :math:`\\preceq -\\delta\\, I\\otimes P`), so the
current point stays feasible after the change of coordinates, and the step
sizes of :math:`\\Delta P` are measured in the metric of the certificate.

With :math:`P = I + \\Delta P`, :math:`\\Theta = \\Theta_0 + \\Delta\\Theta`:

.. math::

    P A_{cl} = A_0 + \\Delta P A_0 + \\bar B \\Delta\\Theta \\bar C
               + U V,\\qquad U = \\Delta P \\bar B,\\; V = \\Delta\\Theta \\bar C,

(:math:`A_0 = A_{cl}(\\Theta_0)`).  In each LMI the bilinear rest appears as
:math:`\\mathrm{He}(\\mathcal E_L U V \\mathcal E_R)` and is over-bounded by

.. math::

    \\mathrm{He}(\\mathcal U \\mathcal V) \\preceq w\\, \\mathcal U\\mathcal U^T
    + w^{-1} \\mathcal V^T \\mathcal V,

which a Schur complement turns into an LMI (Sebe [1]_, Warner & Scruggs [2]_;
the same psd-convex over-estimate is the convex-concave step of Dinh et
al. [3]_).  The restricted set is inside the true one and contains
:math:`\\Delta = 0`, hence every iterate is feasible and the objective is
monotone.  The LMI regions are those of Chilali & Gahinet [4]_ written for
:math:`P A` (transposed form; same eigenvalues, region symmetric about the
real axis):

* strip :math:`\\mathrm{Re}\\,s\\le-\\alpha`: :math:`\\mathrm{He}(PA) + 2\\alpha P`;
* cone :math:`\\zeta\\ge\\cos\\theta`: :math:`\\mathrm{He}(M_c\\otimes PA)`,
  :math:`M_c = \\begin{bmatrix}\\sin\\theta & \\cos\\theta\\\\ -\\cos\\theta & \\sin\\theta\\end{bmatrix}`;
* disc :math:`|s|\\le r`: :math:`\\begin{bmatrix} -rP & PA \\\\ A^TP & -rP\\end{bmatrix}`;

and the bounded-real lemma ([4]_ eq. 2.4; :func:`optim.fixed_order.fixed_order_synthesis`
gives it its own certificate :math:`Q`, less conservative than sharing the
region's):
:math:`\\begin{bmatrix}\\mathrm{He}(PA) & PB & C^T\\\\ B^TP & -\\gamma I & D^T\\\\
C & D & -\\gamma I\\end{bmatrix} \\prec 0`.

References
----------
.. [1] N. Sebe, "Sequential convex overbounding approximation method for
   bilinear matrix inequality problems," *IFAC-PapersOnLine* 51(25) (2018) 102-109.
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
import math

import cvxpy as cp
import numpy as np

from .lmi import PoleRegion

__all__ = ["Frame", "modal_basis", "region_blocks", "region_lmis", "brl_lmi", "region_measure"]


@dataclasses.dataclass
class Frame:
    """One plant's augmented data in the current closed-loop coordinates.

    ``A, B, C, B1, C1`` are :math:`\\bar A, \\bar B, \\bar C, \\bar B_1, \\bar C_1`
    after the accumulated similarity; ``D12, D21, D11`` are unaffected.

    Attributes
    ----------
    A, B, C, B1, C1 : ndarray
        The augmented matrices of the module docstring in the current coordinates.
    D12, D21, D11 : ndarray
        Feedthroughs (not changed by a similarity).
    blocks : list of list of int, optional
        Column indices of each modal block when the frame is in modal coordinates.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    B1: np.ndarray
    C1: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D11: np.ndarray
    blocks: list | None = None  # modal blocks (column indices) when in modal coordinates

    @property
    def N(self) -> int:
        return self.A.shape[0]

    def closed(self, theta: np.ndarray):
        """``(A_cl, B_cl, C_cl, D_cl)`` at ``theta`` in the current coordinates."""
        return (self.A + self.B @ theta @ self.C, self.B1 + self.B @ theta @ self.D21,
                self.C1 + self.D12 @ theta @ self.C, self.D11 + self.D12 @ theta @ self.D21)

    def transform(self, S: np.ndarray, S_inv: np.ndarray) -> None:
        """Apply the similarity :math:`x = S x'` in place."""
        self.A = S_inv @ self.A @ S
        self.B = S_inv @ self.B
        self.B1 = S_inv @ self.B1
        self.C = self.C @ S
        self.C1 = self.C1 @ S
        self.blocks = None

    def to_modal(self, theta: np.ndarray, max_cond: float) -> bool:
        """Move to the real modal coordinates of ``A_cl(theta)`` if ``cond(T) <= max_cond``."""
        T, c, blocks = modal_basis(self.closed(theta)[0])
        if not c <= max_cond:
            return False
        self.transform(T, np.linalg.inv(T))
        self.blocks = blocks
        return True

    def renormalise(self, P: np.ndarray) -> None:
        """Change coordinates so that the certificate ``P`` becomes ``I``.

        Raises
        ------
        ArithmeticError
            If ``P`` is not numerically positive definite.
        """
        try:
            L = np.linalg.cholesky(0.5 * (P + P.T))
        except np.linalg.LinAlgError as exc:
            raise ArithmeticError("certificate P is not positive definite") from exc
        # S = L^{-T}, S^{-1} = L^T: S^T P S = L^{-1} L L^T L^{-T} = I
        S = np.linalg.solve(L.T, np.eye(self.N))
        self.transform(S, L.T)


def modal_basis(A: np.ndarray, cluster_tol: float = 1e-2) -> tuple[np.ndarray, float, list]:
    """Real modal basis ``T`` (``T^{-1} A T`` block diagonal, normal), ``cond(T)``, blocks.

    ``blocks`` lists the column indices of each real pole / complex pair / cluster.

    Parameters
    ----------
    A : ndarray
        Square matrix (the closed-loop state matrix).
    cluster_tol : float
        Relative distance below which eigenvalues form one cluster (below).

    A complex pair :math:`\\lambda = \\sigma \\pm j\\omega` with eigenvector
    :math:`v = a + jb` gives the columns ``[a, b]`` and the block
    :math:`\begin{bmatrix}\\sigma & \\omega \\ -\\omega & \\sigma\\end{bmatrix}`; the phase
    of :math:`v` is chosen so that :math:`a \\perp b`.  In these coordinates
    the certificate :math:`P = I` gives region LMIs whose margin is exactly
    the eigenvalue margin (normal matrix), i.e. :math:`P = T^{-T}T^{-1}` is
    the least conservative certificate of the current closed loop.

    Eigenvalues closer than ``cluster_tol * max(1, |lambda|)`` to each other
    (repeated lead-lag poles, the Jordan block of an uncontrollable series of
    equal stages) have nearly parallel eigenvectors; such a cluster gets an
    orthonormal basis of its invariant subspace (null space of
    :math:`\\prod (A - \\lambda_i I)` over the cluster) in real Schur form,
    diagonally scaled so that its off-diagonal coupling is small against the
    eigenvalues (:func:`_cluster_columns`).  The block is then nearly normal:
    :math:`P = I` is a certificate close to the least conservative one.
    """
    lam, V = np.linalg.eig(A)
    n = A.shape[0]
    clusters = _clusters(lam, cluster_tol)
    cols: list[np.ndarray] = []
    blocks = []
    for members in clusters:
        a = lam[members[0]]
        pair = len(members) == 2 and abs(a.imag) > 1e-12 * max(1.0, abs(a)) and \
            abs(a - lam[members[1]].conjugate()) <= 1e-9 * max(1.0, abs(a))
        if len(members) > 1 and not pair:
            block = _cluster_columns(A, lam[members])
            if block is None:
                return np.eye(n), np.inf, []
            blocks.append(list(range(len(cols), len(cols) + block.shape[1])))
            cols += list(block.T)
            continue
        k = max(members, key=lambda i: lam[i].imag)
        v = V[:, k]
        if len(members) == 1:
            v = v.real if np.linalg.norm(v.real) >= np.linalg.norm(v.imag) else v.imag
            blocks.append([len(cols)])
            cols.append(v / np.linalg.norm(v))
            continue
        v = v * np.exp(-0.5j * np.angle(v @ v))  # Re v orthogonal to Im v
        v = v / np.linalg.norm(v)
        blocks.append([len(cols), len(cols) + 1])
        cols += [v.real, v.imag]
    if len(cols) != n:
        return np.eye(n), np.inf, []
    T = np.column_stack(cols)
    return T, float(np.linalg.cond(T)), blocks


def _clusters(lam: np.ndarray, tol: float) -> list[list[int]]:
    """Groups of eigenvalue indices: a real pole, a conjugate pair, or a cluster of close ones
    (closed under conjugation; single linkage at ``tol * max(1, |lambda|)``)."""
    n = len(lam)
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(n):
        for j in range(i + 1, n):
            scale = max(1.0, abs(lam[i]))
            close = abs(lam[i] - lam[j]) <= tol * scale
            conj = abs(lam[i] - lam[j].conjugate()) <= 1e-9 * scale and abs(lam[i].imag) > 1e-12 * scale
            if close or conj:
                parent[root(i)] = root(j)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return sorted(groups.values(), key=lambda g: -max(lam[i].imag for i in g))


def _cluster_columns(A: np.ndarray, lam: np.ndarray) -> np.ndarray | None:
    """Basis of the invariant subspace of a cluster of eigenvalues ``lam`` (closed under
    conjugation): Schur vectors of the block, scaled by ``diag(s^0, s^1, ...)`` per Schur
    block so that the strictly upper coupling is at most 1 % of the smallest ``|lambda|``."""
    from scipy.linalg import schur

    n, k = A.shape[0], len(lam)
    M = np.zeros_like(A)
    for c in np.poly(lam).real:  # Horner: M = prod (A - lambda_i I), real by conjugate symmetry
        M = M @ A + c * np.eye(n)
    _, sv, Vt = np.linalg.svd(M)
    X = Vt[-k:].T
    if k < n and sv[n - k - 1] < 1e3 * sv[n - k] + 1e-300:
        return None  # the cluster is not separated from the rest of the spectrum
    Ac = X.T @ A @ X
    R, Z = schur(Ac, output="real")
    starts = [i for i in range(k) if i == 0 or not (abs(R[i, i - 1]) > 0)]
    level = np.zeros(k)
    for b, i in enumerate(starts):
        level[i:] = b
    upper = np.abs(np.triu(R, 1))
    for i in starts:  # the 2x2 blocks' own coupling stays
        if i + 1 < k and R[i + 1, i] != 0:
            upper[i, i + 1] = 0.0
    coupling = upper.max() if upper.size else 0.0
    size = max(np.abs(lam).min(), 1e-9)
    s = 1.0 if coupling <= 0.01 * size else 0.01 * size / coupling
    return X @ Z @ np.diag(s ** level)


def _sym(M):
    return 0.5 * (M + M.T)


def _overbound(F, U, V, w: float):
    r"""``[[F, sqrt(w) U, V^T / sqrt(w)], [., -I, 0], [., 0, -I]] <= 0`` implies ``F + He(UV) <= 0``.

    Schur complement of :math:`F + w UU^T + w^{-1}V^TV \preceq 0`, written with
    identity blocks (scaled by :math:`\sqrt w`) to keep the solver data balanced.
    """
    nu_, nv = U.shape[1], V.shape[0]
    r = math.sqrt(w)
    return cp.bmat([[F, r * U, V.T / r],
                    [r * U.T, -np.eye(nu_), np.zeros((nu_, nv))],
                    [V / r, np.zeros((nv, nu_)), -np.eye(nv)]])


def _cone(zeta_min: float) -> np.ndarray:
    th = math.acos(zeta_min)
    return np.array([[math.sin(th), math.cos(th)], [-math.cos(th), math.sin(th)]])


def _has_strip(region: PoleRegion) -> bool:
    # the strip with alpha = 0 (stability) is always imposed unless the cone implies it
    return region.alpha is not None or region.zeta_min is None


def region_blocks(region: PoleRegion, PA, P, N: int):
    """Region matrices :math:`\\mathcal M_D(P, A)` (list) for ``PA = P A``, ``P``.

    Works on numpy arrays and cvxpy expressions alike.

    Parameters
    ----------
    region : PoleRegion
    PA, P : ndarray or cvxpy expression
        :math:`P A` and the certificate :math:`P` (N x N).
    N : int
        State dimension.
    """
    kron = np.kron if isinstance(PA, np.ndarray) else cp.kron
    out = []
    if _has_strip(region):
        a = region.alpha or 0.0
        out.append(PA + PA.T + 2 * a * P)
    if region.zeta_min is not None:
        KL = kron(_cone(region.zeta_min), PA)
        out.append(KL + KL.T)
    if region.r_max is not None:
        r = region.r_max
        if isinstance(PA, np.ndarray):
            out.append(np.block([[-r * P, PA], [PA.T, -r * P]]))
        else:
            out.append(cp.bmat([[-r * P, PA], [PA.T, -r * P]]))
    return out


def region_measure(region: PoleRegion, A_cl: np.ndarray, P: np.ndarray) -> float:
    """Largest generalised eigenvalue :math:`\\lambda_{max}(\\mathcal M_D, I\\otimes P)`.

    Congruence invariant; ``<= -delta`` means the region LMIs hold with
    margin :math:`\\delta\\, I\\otimes P`.

    Parameters
    ----------
    region : PoleRegion
    A_cl : ndarray
        Closed-loop state matrix.
    P : ndarray
        Certificate (symmetric positive definite).
    """
    L = np.linalg.cholesky(0.5 * (P + P.T))
    Li = np.linalg.inv(L)
    worst = -np.inf
    for M in region_blocks(region, P @ A_cl, P, P.shape[0]):
        k = M.shape[0] // P.shape[0]
        T = np.kron(np.eye(k), Li)
        worst = max(worst, float(np.linalg.eigvalsh(_sym(T @ M @ T.T)).max()))
    return worst


def region_lmis(f: Frame, region: PoleRegion, theta0: np.ndarray, dP, dth, w: float,
                rhs, margin: float):
    """Over-bounded region LMIs around ``(P = I, theta0)`` in the frame ``f``.

    ``dth = None`` fixes :math:`\\Theta = \\Theta_0` (exact analysis LMI in ``dP``);
    ``dP = None`` fixes the certificate :math:`P = I` (exact LMI in ``dth``).
    Imposes :math:`\\mathcal M_D(I+\\Delta P, A_{cl}) + \\delta\\,I\\otimes(I+\\Delta P)
    \\preceq r I` with ``rhs = r`` (a cvxpy scalar or number) and ``margin = delta``.

    Parameters
    ----------
    f : Frame
    region : PoleRegion
    theta0 : ndarray
        Current controller :math:`\\Theta_0`.
    dP, dth : cvxpy expression or None
        Steps :math:`\\Delta P`, :math:`\\Delta\\Theta` (``None``: fixed, above).
    w : float
        Weight of the over-bound of the bilinear term (> 0).
    rhs : cvxpy expression or float
        :math:`r`.
    margin : float
        :math:`\\delta`.

    Returns
    -------
    list of cvxpy constraints
    """
    N = f.N
    A0, _, _, _ = f.closed(theta0)
    I = np.eye(N)
    P = I if dP is None else I + dP
    if dth is None:  # analysis at fixed theta0: exact LMI in P
        X = A0 + dP @ A0
    elif dP is None:  # fixed certificate: exact LMI in theta
        X = A0 + f.B @ dth @ f.C
    else:
        X = A0 + dP @ A0 + f.B @ dth @ f.C  # linear part of P A_cl
        U, V = dP @ f.B, dth @ f.C
    cons = []
    blocks = region_blocks(region, X, P, N)
    kinds = []
    if _has_strip(region):
        kinds.append("strip")
    if region.zeta_min is not None:
        kinds.append("cone")
    if region.r_max is not None:
        kinds.append("disc")
    for kind, M in zip(kinds, blocks):
        k = M.shape[0] // N
        F = M + margin * cp.kron(np.eye(k), P) - rhs * np.eye(k * N) if k > 1 else \
            M + margin * P - rhs * np.eye(N)
        if dth is None or dP is None:
            cons.append(_sym(F) << 0)
            continue
        if kind == "strip":
            Uk, Vk = U, V
        elif kind == "cone":
            Uk, Vk = cp.kron(_cone(region.zeta_min), U), cp.kron(np.eye(2), V)
        else:  # disc: bilinear term in the (1, 2) block only
            m = U.shape[1]
            Uk = cp.vstack([U, np.zeros((N, m))])
            Vk = cp.hstack([np.zeros((m, N)), V])
        cons.append(_sym(_overbound(F, Uk, Vk, w)) << 0)
    return cons


def brl_lmi(f: Frame, theta0: np.ndarray, dP, dth, gamma, w: float, eps: float):
    """Over-bounded bounded-real LMI around ``(P = I, theta0)``, strict by ``eps diag(P, I, I)``.

    Parameters
    ----------
    f : Frame
        The plant in certificate coordinates (current certificate ``I``).
    theta0 : ndarray
        Current controller :math:`\\Theta_0`.
    dP, dth : cvxpy expression
        Steps :math:`\\Delta P` (symmetric) and :math:`\\Delta\\Theta`.
    gamma : cvxpy expression or float
        The H-infinity bound :math:`\\gamma`.
    w : float
        Weight of the over-bound :math:`w\\,\\mathcal U\\mathcal U^T + w^{-1}\\mathcal V^T\\mathcal V` (> 0).
    eps : float
        Strictness margin.

    Returns
    -------
    list of cvxpy constraints
    """
    N = f.N
    A0, B0, C0, D0 = f.closed(theta0)
    nw, nz, m = B0.shape[1], C0.shape[0], f.B.shape[1]
    P = np.eye(N) + dP
    if dth is None:  # analysis at fixed theta0
        X, PB, Ccl, Dcl = A0 + dP @ A0, B0 + dP @ B0, C0, D0
    else:
        X = A0 + dP @ A0 + f.B @ dth @ f.C
        PB = B0 + dP @ B0 + f.B @ dth @ f.D21
        Ccl = C0 + f.D12 @ dth @ f.C
        Dcl = D0 + f.D12 @ dth @ f.D21
    H = cp.bmat([[X + X.T + eps * P, PB, Ccl.T],
                 [PB.T, (eps - gamma) * np.eye(nw), Dcl.T],
                 [Ccl, Dcl, (eps - gamma) * np.eye(nz)]])
    if dth is None:
        return [_sym(H) << 0]
    U = cp.vstack([dP @ f.B, np.zeros((nw + nz, m))])
    V = cp.hstack([dth @ f.C, dth @ f.D21, np.zeros((m, nz))])
    return [_sym(_overbound(H, U, V, w)) << 0]
