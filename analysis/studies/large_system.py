"""Residues, SVC and signal selection and coordinated lead-lag SDCs on a large system, never forming A.

The linearized DAE at an operating point is the pencil (:mod:`analysis.smallsignal.sparse_modal`)

.. math::
    \\begin{bmatrix} M & 0 \\\\ 0 & 0 \\end{bmatrix}\\begin{bmatrix}\\dot x \\\\ \\dot y\\end{bmatrix}
    = \\begin{bmatrix} f_x & f_y \\\\ g_x & g_y \\end{bmatrix}\\begin{bmatrix} x \\\\ y\\end{bmatrix}
    + \\begin{bmatrix} b_x \\\\ b_y \\end{bmatrix} u,\\qquad z = h_x x + h_y y

whose reduced model is :math:`A = M^{-1}(f_x - f_y g_y^{-1} g_x)`,
:math:`B = M^{-1}(b_x - f_y g_y^{-1} b_y)`, :math:`C = h_x - h_y g_y^{-1} g_x`
(:mod:`analysis.smallsignal.linearize`).  With the pencil's right eigenvector :math:`\\phi_x` and its
algebraic part :math:`\\phi_y = -g_y^{-1} g_x \\phi_x`, and the left eigenvector of A
:math:`\\psi = p_x^H M` (:class:`~analysis.smallsignal.sparse_modal.PencilModes`), the residue of
mode i from input b to output h (thesis eq. 2.25) is

.. math::
    R_i = (h_x\\phi_x + h_y\\phi_y)\\;\\psi M^{-1}(b_x - f_y g_y^{-1} b_y) = C\\phi_i\\,\\psi_i B,

one sparse solve with :math:`g_y` per mode and per input (:class:`PencilResidues`).  Inputs that
act on algebraic equations (:math:`b_y \\ne 0`) and outputs that read algebraic variables
(bus angles: :math:`h_x = 0`) are covered by the two algebraic terms.

Selection (thesis sec. 4.4, Tables 4.2-4.4, on the Mexican system): the candidate SVCs are ranked
by :math:`|R_{ik}|` of each critical mode i from their :math:`V_{sup}` input to one fixed
wide-area signal per mode (the angle difference between the two candidate PMU buses of largest
opposite angle swing in that mode).  With the signal fixed, :math:`|R_{ik}| = |c\\phi_i|\\,
|\\psi_i b_k|` orders the SVCs by their controllability :math:`|\\psi_i b_k|`; the score of an SVC
is the sum over the critical modes of :math:`|R_{ik}|/\\max_k |R_{ik}|`
(:func:`rank_svcs`).  The wide-area signals, bus-angle differences
:math:`\\theta_a - \\theta_b` between candidate PMU buses, are ranked by :math:`|R_i|` for each
chosen SVC (:func:`rank_angle_pairs`; the residue of a difference is the difference of the
single-bus residues, so all pairs cost one output row per bus).

Coordinated SDCs: one washout + lead-lag per chosen SVC by the residue-angle method
(:func:`analysis.control.conventional_sdc.residue_angle_design`), each aimed at the critical mode
of its largest normalized residue; all loops closed together on the sparse pencil
(:func:`closed_loop_pencil`: the controllers' states join the DAE as differential states, with an
optional Pade delay on each measured signal), the modes recomputed sparsely, and the gains of the
SDCs aimed at a mode scaled by the ratio of the wanted to the obtained shift of its real part
until every critical mode an SDC is aimed at is within tolerance of its target
(:func:`coordinate_sdcs`).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from analysis.control.conventional_sdc import LeadLagSDC, residue_angle_design
from analysis.control.spec import CONVENTIONAL_TW
from analysis.smallsignal.modal import ModalResult, Mode, describe_modes
from analysis.smallsignal.sparse_modal import PencilModes, pencil_modes, split_jacobian
from analysis.steady.operating_point import OperatingPoint
from cases.errors import BadInputError, NumericalFailure
from modelgen.outputs import OutputSignal, angle_combination, output_function
from optim.plant import pade

__all__ = ["PencilResidues", "SparseModes", "sparse_modes", "rank_svcs", "SVCRanking", "bus_angle_residues",
           "rank_angle_pairs", "AnglePair", "closed_loop_pencil", "coordinate_sdcs", "CoordinatedDesign",
           "output_rows"]

log = logging.getLogger(__name__)


class PencilResidues:
    """Residues :math:`C\\phi_i\\,\\psi_i B` from the pencil blocks (module docstring).

    Parameters
    ----------
    jz : sparse matrix, shape (n_z, n_z)
        Full DAE Jacobian (:meth:`modelgen.system.System.jacobian`).
    mass : ndarray, shape (n_z,)
        Mass vector (``System.mass``).
    pm : PencilModes
        The pencil's eigenpairs (:func:`analysis.smallsignal.sparse_modal.pencil_modes` on the same
        ``jz``, ``mass``).
    """

    def __init__(self, jz, mass, pm: PencilModes):
        fx, fy, gx, gy, m, d, a = split_jacobian(jz, mass)
        if pm.right.shape[0] != d.size:
            raise BadInputError(f"PencilResidues: the modes have {pm.right.shape[0]} states, the Jacobian "
                                f"{d.size} differential unknowns")
        self.fy, self.m, self.d, self.a, self.pm = fy, m, d, a, pm
        self.n_z = int(np.asarray(mass).size)
        self._gy = spla.splu(sp.csc_matrix(gy, dtype=complex)) if a.size else None
        # algebraic parts of the right eigenvectors: phi_y = -gy^-1 gx phi_x
        self.right_y = (-self._gy.solve(np.asarray(gx @ pm.right, dtype=complex)) if a.size
                        else np.zeros((0, pm.right.shape[1])))

    def reduced_inputs(self, b_full) -> np.ndarray:
        """:math:`B = M^{-1}(b_x - f_y g_y^{-1} b_y)` for full-DAE input columns ``b_full`` (n_z, n_in)."""
        b = np.asarray(b_full.toarray() if sp.issparse(b_full) else b_full, dtype=float)
        b = b.reshape(self.n_z, -1)
        by = self._gy.solve(b[self.a].astype(complex)).real if self.a.size else np.zeros((0, b.shape[1]))
        return (b[self.d] - self.fy @ by) / self.m[:, None]

    def observability(self, h_full) -> np.ndarray:
        """:math:`h_x\\phi_x + h_y\\phi_y` for output rows ``h_full`` (n_out, n_z): shape (n_out, m)."""
        h = np.asarray(h_full.toarray() if sp.issparse(h_full) else h_full, dtype=float).reshape(-1, self.n_z)
        return h[:, self.d] @ self.pm.right + h[:, self.a] @ self.right_y

    def controllability(self, b_full) -> np.ndarray:
        """:math:`\\psi_i B` for full-DAE input columns: shape (m, n_in)."""
        return self.pm.left @ self.reduced_inputs(b_full)

    def residues(self, h_full, b_full) -> np.ndarray:
        """Residues of every mode: shape (m, n_out, n_in)."""
        obs = self.observability(h_full)
        ctr = self.controllability(b_full)
        return obs.T[:, :, None] * ctr[:, None, :]


@dataclass
class SparseModes:
    """The band modes of an operating point (or closed loop) with what the residues need."""

    result: ModalResult
    pencil: PencilModes
    residues: PencilResidues
    jz: sp.csc_matrix
    ju: sp.csc_matrix | None
    mass: np.ndarray
    seconds: float

    def mode(self, position: int) -> Mode:
        """The described mode of pencil eigenvalue ``position`` (``result.modes`` is sorted by damping)."""
        for m in self.result.modes:
            if m.index == position:
                return m
        raise BadInputError(f"no described mode at pencil position {position}")


def sparse_modes(jz, mass, names, machine_ports, *, ju=None, band_hz=(0.1, 2.0), k: int = 30,
                 label: str = "system", **options) -> SparseModes:
    """Modes of the pencil in ``band_hz`` described as :func:`analysis.smallsignal.modal.describe_modes`.

    Parameters
    ----------
    jz : sparse matrix
        Full DAE Jacobian.
    mass : ndarray
        Mass vector.
    names : list of str
        Unknown names (``System.z_names`` and any appended states).
    machine_ports : dict
        :meth:`modelgen.system.System.machine_ports`.
    ju : sparse matrix, optional
        Input Jacobian, kept for the residues.
    band_hz : (float, float)
        Band (Hz).
    k : int
        Eigenvalues per shift.
    label : str
        Name for messages.
    **options
        Further keyword arguments of :func:`~analysis.smallsignal.sparse_modal.pencil_modes`
        (``tol``, ``seed``, ``shifts_hz``, ``max_shifts``).

    Returns
    -------
    SparseModes
    """
    t = time.perf_counter()
    fx, fy, gx, gy, m, d, _ = split_jacobian(jz, mass)
    pm = pencil_modes(fx, fy, gx, gy, mass=m, band_hz=band_hz, k=k, label=label, **options)
    res = describe_modes(pm.eigenvalues, pm.right, pm.left, [names[i] for i in d], machine_ports)
    return SparseModes(res, pm, PencilResidues(jz, mass, pm), sp.csc_matrix(jz), ju, np.asarray(mass, float),
                       time.perf_counter() - t)


def _input_columns(op: OperatingPoint, ju, inputs):
    missing = [n for n in inputs if n not in op.system.u_index]
    if missing:
        raise BadInputError(f"{op.label or 'system'}: unknown input(s) {missing}")
    return sp.csc_matrix(ju)[:, [op.system.u_index[n] for n in inputs]]


def output_rows(op: OperatingPoint, signals: list[OutputSignal]) -> np.ndarray:
    """Jacobian rows :math:`\\partial h/\\partial z` of algebraic output signals at ``op``.

    Parameters
    ----------
    op : OperatingPoint
    signals : list of OutputSignal
        Signals of :mod:`modelgen.outputs`; derivative signals (bus frequencies) are refused.

    Returns
    -------
    ndarray, shape (n_out, n_z)
    """
    deriv = [s.name for s in signals if s.derivative]
    if deriv:
        raise BadInputError(f"output(s) {deriv} are derivative signals; the pencil residues take h(z) only")
    _, jf = output_function(op.system, list(signals))
    return np.asarray(jf(op.z0))


@dataclass
class SVCRanking:
    """Candidate SVCs ranked by the residues of the critical modes (module docstring)."""

    inputs: list[str]
    buses: list[int]
    modes: list[Mode]
    signals: list[str]              # the fixed wide-area signal of each mode
    residues: np.ndarray            # (n_modes, n_svc), complex
    score: np.ndarray               # (n_svc,)
    order: list[int]                # indices into inputs, best first

    def table(self) -> list[str]:
        """Markdown lines: rank, SVC, bus, |R| per mode (normalized), score."""
        head = "| rank | SVC input | bus | " + " | ".join(
            f"|R| {m.freq_hz:.3f} Hz to {s} (rel.)" for m, s in zip(self.modes, self.signals)) + " | score |"
        lines = [head, "|" + "---|" * (4 + len(self.modes))]
        top = np.abs(self.residues).max(axis=1)
        for r, k in enumerate(self.order, start=1):
            cells = " | ".join(f"{abs(self.residues[i, k]):.3e} ({abs(self.residues[i, k]) / top[i]:.2f})"
                               for i in range(len(self.modes)))
            lines.append(f"| {r} | {self.inputs[k]} | {self.buses[k]} | {cells} | {self.score[k]:.3f} |")
        return lines


def bus_angle_residues(op: OperatingPoint, sm: SparseModes, mode_positions, buses, inputs) -> np.ndarray:
    """Residues from each input to each single bus angle :math:`\\theta_b`: shape (n_modes, n_bus, n_in).

    The residue of :math:`\\theta_a - \\theta_b` is the difference of two rows.

    Parameters
    ----------
    op : OperatingPoint
    sm : SparseModes
        The modes (with ``ju``).
    mode_positions : sequence of int
        Pencil positions (``Mode.index``) of the modes.
    buses : sequence of int
        Bus numbers.
    inputs : sequence of str
        Exogenous inputs (``<SVC>.Vsup``).

    Returns
    -------
    ndarray of complex, shape (n_modes, n_bus, n_in)
    """
    h = output_rows(op, [angle_combination({int(b): 1.0}) for b in buses])
    b = _input_columns(op, sm.ju, inputs)
    obs = sm.residues.observability(h)[:, list(mode_positions)]          # (n_bus, n_modes)
    ctr = sm.residues.controllability(b)[list(mode_positions)]           # (n_modes, n_in)
    return obs.T[:, :, None] * ctr[:, None, :]


def _widest_pair(obs_row, buses):
    """The two buses of largest opposite angle swing: max |o_a - o_b| over the candidates."""
    o = np.asarray(obs_row)
    # the pair maximizing |o_a - o_b| has its ends at extremes of the projection on the dominant direction
    ang = np.angle(o[np.argmax(np.abs(o))])
    proj = (o * np.exp(-1j * ang)).real
    return int(buses[int(np.argmax(proj))]), int(buses[int(np.argmin(proj))])


def rank_svcs(op: OperatingPoint, sm: SparseModes, mode_positions, svc_inputs, pmu_buses) -> SVCRanking:
    """Rank SVC inputs by :math:`|R_{ik}|` to one fixed angle-difference signal per critical mode.

    Parameters
    ----------
    op : OperatingPoint
    sm : SparseModes
        The open-loop modes (with ``ju``).
    mode_positions : sequence of int
        Positions of the critical modes in ``sm.pencil.eigenvalues`` (``Mode.index``).
    svc_inputs : sequence of str
        The candidates' ``<SVC>.Vsup`` inputs.
    pmu_buses : sequence of int
        Candidate PMU buses; the fixed signal of mode i is :math:`\\theta_a - \\theta_b` for the two
        of them with largest opposite angle swing in mode i.

    Returns
    -------
    SVCRanking
    """
    from analysis.steady.devices import device_bus
    pos = list(mode_positions)
    if not pos or not svc_inputs:
        raise BadInputError("rank_svcs: need at least one critical mode and one SVC input")
    pmu = np.asarray(pmu_buses, dtype=int)
    h = output_rows(op, [angle_combination({int(b): 1.0}) for b in pmu])
    obs = sm.residues.observability(h)[:, pos]                            # (n_bus, n_modes)
    ctr = sm.residues.controllability(_input_columns(op, sm.ju, svc_inputs))[pos]   # (n_modes, n_svc)
    signals, R = [], np.zeros((len(pos), len(svc_inputs)), complex)
    for i in range(len(pos)):
        a, b = _widest_pair(obs[:, i], pmu)
        ia, ib = int(np.flatnonzero(pmu == a)[0]), int(np.flatnonzero(pmu == b)[0])
        signals.append(f"th{a}-th{b}")
        R[i] = (obs[ia, i] - obs[ib, i]) * ctr[i]
    rel = np.abs(R) / np.abs(R).max(axis=1, keepdims=True)
    score = rel.sum(axis=0)
    order = [int(k) for k in np.argsort(-score, kind="stable")]
    buses = [device_bus(op, n.partition(".")[0]) for n in svc_inputs]
    modes = [sm.mode(p) for p in pos]
    return SVCRanking(list(svc_inputs), buses, modes, signals, R, score, order)


@dataclass
class AnglePair:
    """One wide-area signal :math:`\\theta_a - \\theta_b` with its residue for one mode and SVC."""

    a: int
    b: int
    residue: complex

    @property
    def name(self) -> str:
        return f"th{self.a}-th{self.b}"


def rank_angle_pairs(angle_residues_row, buses, top: int = 10) -> list[AnglePair]:
    """The ``top`` angle differences by :math:`|R_a - R_b|` (one mode, one input).

    Parameters
    ----------
    angle_residues_row : array_like of complex, shape (n_bus,)
        Residues to single bus angles (:func:`bus_angle_residues`, one mode and input).
    buses : sequence of int
        The buses of those residues.
    top : int
        How many pairs to return.

    Returns
    -------
    list of AnglePair
        Largest |residue| first; each unordered pair once, as ``th{a}-th{b}`` with ``a`` before
        ``b`` in ``buses``.
    """
    r = np.asarray(angle_residues_row, dtype=complex)
    diff = r[:, None] - r[None, :]
    iu = np.triu_indices(r.size, 1)
    mag = np.abs(diff[iu])
    best = np.argsort(-mag, kind="stable")[:top]
    out = []
    for j in best:
        i1, i2 = int(iu[0][j]), int(iu[1][j])
        out.append(AnglePair(int(buses[i1]), int(buses[i2]), complex(diff[i1, i2])))
    return out


def _loop_controller(ctrl, k: int):
    """``(K, driven input, signal label)`` of one loop's controller: a LeadLagSDC or a SISO
    state-space controller (:class:`optim.controller.Controller` or :class:`optim.plant.Plant`)
    whose one output is named ``<SVC>.Vsup`` and whose one input is the measured signal."""
    if isinstance(ctrl, LeadLagSDC):
        return ctrl.controller(), f"{ctrl.svc}.Vsup", ctrl.signal
    if not all(hasattr(ctrl, a) for a in ("A", "B", "C", "D", "input_names", "output_names")):
        raise BadInputError(f"closed_loop_pencil: loop {k}: {type(ctrl).__name__} is neither a LeadLagSDC nor a "
                            "state-space controller (Controller or Plant)")
    D = np.asarray(ctrl.D)
    if D.shape != (1, 1):
        raise BadInputError(f"closed_loop_pencil: loop {k}: controller has {D.shape[0]} output(s) and "
                            f"{D.shape[1]} input(s); one measured signal -> one V_sup expected")
    return ctrl, str(ctrl.output_names[0]), str(ctrl.input_names[0])


def _controller_blocks(K, delay_s: float, pade_order: int):
    """(A, B, C, D) of the controller ``K`` with a Pade delay on its input (measured signal -> V_sup)."""
    A, B, C, D = (np.asarray(v, float) for v in (K.A, K.B, K.C, K.D))
    if delay_s > 0:
        p = pade(delay_s, pade_order)
        Ad, Bd, Cd, Dd = (np.asarray(v, float) for v in (p.A, p.B, p.C, p.D))
        # series: delay first, then the controller
        nd, nc = Ad.shape[0], A.shape[0]
        A = np.block([[Ad, np.zeros((nd, nc))], [B @ Cd, A]])
        B, C, D = np.vstack([Bd, B @ Dd]), np.hstack([D @ Cd, C]), D @ Dd
    return A, B, C, D


def closed_loop_pencil(op: OperatingPoint, jz, ju, loops, *, delay_s: float = 0.0, pade_order: int = 2):
    """The DAE with SDCs in the loop: ``(J, mass, names)`` of the augmented pencil.

    Each loop ``(sdc, h_row)``: ``sdc`` a :class:`~analysis.control.conventional_sdc.LeadLagSDC`
    (its ``svc`` names the driven device; :math:`u = H(s)\\,y`, the sign of
    :mod:`analysis.control.conventional_sdc`) or any SISO state-space controller
    (:class:`optim.controller.Controller`, :class:`optim.plant.Plant`: its output named
    ``<SVC>.Vsup``, its input the signal, the same sign), and ``h_row`` the output row (n_z,) of
    its signal.
    The controller states :math:`\\xi` (with the Pade delay's) are appended as differential
    unknowns of mass 1:

    .. math::
        \\begin{bmatrix} J + b D h & b C \\\\ B h & A \\end{bmatrix},\\qquad
        E = \\mathrm{diag}(M, I).

    Parameters
    ----------
    op : OperatingPoint
    jz, ju : sparse matrices
        The system's Jacobians at ``op``.
    loops : sequence of (LeadLagSDC or Controller or Plant, ndarray)
    delay_s : float
        Transport delay of each measured signal (s); 0 for none.
    pade_order : int
        Order of the Pade approximant of the delay.

    Returns
    -------
    (sparse csc matrix, ndarray, list of str)
    """
    s = op.system
    n = s.n_z
    extra_names, masses = [], []
    top_right, bottom_left, diag_blocks = [], [], []
    J = sp.csr_matrix(jz, dtype=float).copy()
    for k, (sdc, h) in enumerate(loops):
        K, name, signal = _loop_controller(sdc, k)
        if name not in s.u_index:
            raise BadInputError(f"closed_loop_pencil: loop {k}: {name!r} is not an input of the system")
        A, B, C, D = _controller_blocks(K, delay_s, pade_order)
        b = sp.csc_matrix(ju)[:, [s.u_index[name]]]
        hr = sp.csr_matrix(np.asarray(h, float).reshape(1, n))
        J = J + float(D[0, 0]) * (b @ hr)
        top_right.append(b @ sp.csr_matrix(C))
        bottom_left.append(sp.csr_matrix(B) @ hr)
        diag_blocks.append(sp.csr_matrix(A))
        extra_names += [f"SDC{k}.{signal}.x{j}" for j in range(A.shape[0])]
        masses.append(np.ones(A.shape[0]))
    if not loops:
        return sp.csc_matrix(J), np.asarray(s.mass, float), list(s.z_names)
    Jc = sp.bmat([[J, sp.hstack(top_right)], [sp.vstack(bottom_left), sp.block_diag(diag_blocks)]], format="csc")
    return Jc, np.concatenate([np.asarray(s.mass, float), *masses]), list(s.z_names) + extra_names


@dataclass
class CoordinatedDesign:
    """The SDCs tuned together and what the joint closed loop gave."""

    sdcs: list[LeadLagSDC]
    targets: list[int]                        # index (into the critical modes) each SDC aims at
    open_modes: list[Mode]
    closed_modes: list[Mode]
    closed: SparseModes
    history: list[dict] = field(default_factory=list)
    worst_other_drop: float = 0.0             # largest damping drop (points) of another band mode
    worst_other: tuple | None = None          # (open-loop Mode, closed-loop Mode, their MAC)
    worst_other_near: float = 0.0             # the same with the nearest closed-loop eigenvalue as the match
    worst_other_near_modes: tuple | None = None   # (open-loop Mode, closed-loop Mode)


def _match(closed: SparseModes, open_loop: SparseModes, position: int) -> Mode:
    return closed.mode(_match_mac(closed, open_loop, position)[0])


def _match_mac(closed: SparseModes, open_loop: SparseModes, position: int) -> tuple[int, float]:
    r"""The closed-loop mode of the same shape as open-loop mode ``position``.

    Largest modal assurance criterion :math:`|\phi_{ol}^H \phi_{cl,x}|^2 / (\|\phi_{ol}\|^2
    \|\phi_{cl,x}\|^2)` over the grid's states (the closed loop's first ``n_x`` states are the open
    loop's, :func:`closed_loop_pencil` appends the controllers' after them).
    """
    ref = open_loop.pencil.right[:, position]
    n = ref.size
    cl = closed.pencil.right[:n]
    if cl.shape[1] == 0:
        raise NumericalFailure("closed loop: no mode in the band")
    mac = np.abs(ref.conj() @ cl) ** 2 / (np.vdot(ref, ref).real * np.sum(np.abs(cl) ** 2, axis=0))
    best = int(np.argmax(mac))
    return best, float(mac[best])


def coordinate_sdcs(op: OperatingPoint, open_loop: SparseModes, critical_positions, designs, *,
                    zeta_target: float, delay_s: float = 0.1, pade_order: int = 2, max_iter: int = 4,
                    tol: float = 0.005, k: int = 30, Tw: float = CONVENTIONAL_TW) -> CoordinatedDesign:
    """Residue-angle SDCs for several SVCs, their gains iterated on the joint sparse closed loop.

    Parameters
    ----------
    op : OperatingPoint
    open_loop : SparseModes
        The open-loop modes (with ``ju``).
    critical_positions : sequence of int
        Pencil positions (``Mode.index``) of the critical modes.
    designs : sequence of (str, int, OutputSignal, complex)
        Per SDC: the SVC label, the index into ``critical`` of the mode it aims at, its signal and
        the residue of that mode from the SVC's V_sup to the signal.
    zeta_target : float
        Damping ratio wanted for every critical mode.
    delay_s, pade_order : float, int
        Delay of each measured signal in the closed loop (the design ignores it; the gain
        iteration sees it).
    max_iter : int
        Joint closed-loop evaluations.
    tol : float
        Accepted |damping - target| of each critical mode an SDC is aimed at (the iteration stops
        when all are within it).
    k : int
        Eigenvalues per shift of the sparse analysis.
    Tw : float
        Washout time constant (s).

    Returns
    -------
    CoordinatedDesign

    The gain step: with :math:`\\sigma^*` the real part giving ``zeta_target`` at the mode's
    closed-loop frequency, the gains of the SDCs aimed at mode i are multiplied by
    :math:`(\\sigma^*_i - \\sigma^{ol}_i)/(\\sigma^{cl}_i - \\sigma^{ol}_i)` (clipped to [0.25, 4]):
    the first-order shift :math:`R H(\\lambda)` is linear in the gain, the joint loop's coupling is
    what the ratio corrects.  A closed loop with an eigenvalue in the right half plane raises
    :class:`NumericalFailure`.
    """
    s = op.system
    critical = [open_loop.mode(p) for p in critical_positions]
    sdcs, rows, targets = [], [], []
    n_per_mode = [sum(1 for d in designs if d[1] == i) for i in range(len(critical))]
    for svc, i, sig, residue in designs:
        sdc = residue_angle_design(residue, critical[i].eigenvalue, zeta_target, Tw, sig.name, svc=svc)
        sdc.K /= max(1, n_per_mode[i])        # the SDCs aimed at one mode share its shift
        sdcs.append(sdc)
        rows.append(output_rows(op, [sig])[0])
        targets.append(i)
    history = []
    for it in range(max_iter):
        J, mass, names = closed_loop_pencil(op, open_loop.jz, open_loop.ju, list(zip(sdcs, rows)),
                                            delay_s=delay_s, pade_order=pade_order)
        cl = sparse_modes(J, mass, names, s.machine_ports(), k=k, label=f"closed loop {it}")
        unstable = cl.pencil.eigenvalues[cl.pencil.eigenvalues.real > 1e-6]
        if unstable.size:
            raise NumericalFailure(f"joint closed loop (iteration {it}) unstable in the band: {unstable[:3]}")
        matched = [_match(cl, open_loop, p) for p in critical_positions]
        history.append({"gains": [d.K for d in sdcs], "damping": [m.damping for m in matched],
                        "eigenvalues": [m.eigenvalue for m in matched], "seconds": cl.seconds})
        log.info("coordinated SDCs, iteration %d: gains %s, damping %s", it, [f"{d.K:.4g}" for d in sdcs],
                 [f"{m.damping:.4f}" for m in matched])
        aimed = [m for i, m in enumerate(matched) if n_per_mode[i]]      # modes an SDC is aimed at
        if all(abs(m.damping - zeta_target) <= tol for m in aimed) or it == max_iter - 1:
            break
        for i, (m_ol, m_cl) in enumerate(zip(critical, matched)):
            w = m_cl.eigenvalue.imag
            sigma_t = -zeta_target * w / math.sqrt(1 - zeta_target ** 2)
            got = m_cl.eigenvalue.real - m_ol.eigenvalue.real
            want = sigma_t - m_ol.eigenvalue.real
            ratio = float(np.clip(want / got, 0.25, 4.0)) if got < 0 else 2.0
            for d, t in zip(sdcs, targets):
                if t == i:
                    d.K *= ratio
    worst, pair, worst_near, pair_near = 0.0, None, 0.0, None
    for m in open_loop.result.modes:
        if m.index in critical_positions:
            continue
        q, mac = _match_mac(cl, open_loop, m.index)
        near = cl.mode(q)
        drop = 100 * (m.damping - near.damping)
        if drop > worst:
            worst, pair = drop, (m, near, mac)
        close = min(cl.result.modes, key=lambda c: abs(c.eigenvalue - m.eigenvalue))
        drop = 100 * (m.damping - close.damping)
        if drop > worst_near:
            worst_near, pair_near = drop, (m, close)
    return CoordinatedDesign(sdcs, targets, list(critical), matched, cl, history, worst, pair, worst_near,
                             pair_near)
