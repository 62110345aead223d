"""PMU measurement model, observability and synthetic PMU frames (thesis Ch. 3, App. B).

State and measurements
----------------------
The state is the voltage phasor of *every* bus in bus-table order,

.. math::
    x = [\\theta_1, \\dots, \\theta_N, V_1, \\dots, V_N]^T \\qquad (\\text{rad, pu}),

angles absolute (GPS reference, no reference bus is removed; Section 3.2).  With
``subnetwork=True`` the state holds only the *observed* buses (the PMU buses and the far ends
of their measured branch currents), in bus-table order: a PMU subset of a large case
(ACTIVSg2000) estimates the area around it; every other bus is unobservable by construction
and asking for it (:meth:`MeasurementModel.state_positions`) raises
:class:`UnobservableError` listing the bus numbers.  The observed subnetwork is observable
whenever every measured branch has a nonzero transfer admittance :math:`y_{pq}`:
:math:`V_q = (I_{pq} - y_{pp} V_p) / y_{pq}`.
A PMU at bus :math:`p` measures :math:`\\theta_p` and :math:`V_p` (polar) and, for every
in-service branch incident to :math:`p`, the current *leaving* :math:`p` in rectangular form
(eq. 3.6).  The measurement vector is ordered as in eq. 3.6:
``[theta@p ..., V@p ..., Ir@p-q ..., Ii@p-q ...]``.

Branch model
------------
Currents use the two-port of :func:`modelgen.network.branch_admittances` (pi line with an
ideal transformer of ratio :math:`a = t e^{j\\varphi}` at the from side):

.. math::
    I_f = y_{ff} V_f + y_{ft} V_t, \\qquad I_t = y_{tf} V_f + y_{tt} V_t .

For a line this is eqs. B.1-B.6 with :math:`\\bar y_{k,sh} = j b/2`.  Transformers are
modelled *without* the magnetizing (core-loss) branch of Appendix B.2; a transformer is a
series impedance with off-nominal tap and phase shift.  Bus shunts do not enter branch
currents.  :math:`h` and its exact sparse Jacobian :math:`H = \\partial h/\\partial x`
(eq. 3.20, eqs. B.7-B.14) are CasADi ``SX`` functions ``pmu_h`` and ``pmu_jac_x``.

Observability
-------------
The set is observable at :math:`x` when ``rank(H(x)) = n`` (Section 3.2).  The numerical
rank counts singular values above ``tol = max(m, n) * eps * s_max`` (the LAPACK / numpy
convention).  State :math:`j` is unobservable when the unit vector :math:`e_j` has a
projection of norm > ``1e-6`` onto the numerical null space of :math:`H`; its bus is
reported.

Synthetic frames
----------------
:func:`synthesize_measurements` evaluates :math:`h` on true bus voltages and adds white or
pink (1/f) Gaussian noise from one seeded generator per channel
(``numpy.random.SeedSequence(seed).spawn(m)``), then injects gross errors and drops frames
(NaN rows).  :func:`rectangular_current_sigma` maps polar PMU accuracy to the rectangular
channels (eqs. 3.11-3.12).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.sparse as sp

from cases.errors import BadInputError
from cases.files import read_user_text
from cases.model import Case
from modelgen.network import branch_admittances

__all__ = ["PmuSet", "read_pmu_file", "case_placement", "PLACEMENT_FILE", "MeasurementModel", "UnobservableError",
           "BadDatum",
           "state_from_voltages", "voltages_from_state", "rectangular_current_sigma",
           "channel_sigmas", "white_noise", "pink_noise", "synthesize_measurements", "NULL_SPACE_TOL"]

log = logging.getLogger(__name__)

#: Projection norm onto null(H) above which a state counts as unobservable.
NULL_SPACE_TOL = 1e-6


class UnobservableError(BadInputError):
    """The PMU set leaves some bus states undetermined (rank H < n).

    Attributes
    ----------
    buses : tuple of int
        Bus numbers whose angle or magnitude lies in the null space of H.
    rank, n_states : int
    """

    def __init__(self, message: str, buses: tuple[int, ...], rank: int, n_states: int):
        super().__init__(message)
        self.buses = buses
        self.rank = rank
        self.n_states = n_states


@dataclass(frozen=True)
class PmuSet:
    """Buses carrying a multichannel PMU.

    Parameters
    ----------
    buses : tuple of int
        Bus numbers (not positions).  Duplicates or non-integers raise ``ValueError``;
        buses unknown to a case raise ``ValueError`` when the set is bound to it
        (:meth:`positions`).
    """

    buses: tuple[int, ...]

    def __post_init__(self):
        buses = tuple(self.buses)
        if not buses:
            raise BadInputError("PmuSet: no buses given, need at least one PMU")
        for b in buses:
            if isinstance(b, bool) or not float(b).is_integer():
                raise BadInputError(f"PmuSet: bus {b!r} is not an integer bus number")
        ints = tuple(int(b) for b in buses)
        dup = sorted({b for b in ints if ints.count(b) > 1})
        if dup:
            raise BadInputError(f"PmuSet: bus(es) {dup} listed more than once")
        object.__setattr__(self, "buses", ints)

    def positions(self, case: Case) -> np.ndarray:
        """Bus-table positions of the PMU buses; unknown bus -> ``ValueError`` naming it."""
        index = case.bus_index()
        unknown = [b for b in self.buses if b not in index]
        if unknown:
            raise BadInputError(f"PmuSet: bus(es) {unknown} are not buses of case {case.name!r} "
                                f"({case.source})")
        return np.array([index[b] for b in self.buses], dtype=np.int64)


@dataclass(frozen=True)
class BadDatum:
    """A gross error ``size`` (channel units) added to ``channel`` at frame ``step``."""

    channel: str
    step: int
    size: float


def state_from_voltages(v: np.ndarray) -> np.ndarray:
    """Complex bus voltages (..., N) -> states (..., 2N) ``[theta, V]`` (rad, pu)."""
    v = np.asarray(v, dtype=complex)
    return np.concatenate([np.angle(v), np.abs(v)], axis=-1)


def voltages_from_state(x: np.ndarray) -> np.ndarray:
    """States (..., 2N) ``[theta, V]`` -> complex bus voltages (..., N)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[-1] // 2
    return x[..., n:] * np.exp(1j * x[..., :n])


class MeasurementModel:
    """Nonlinear PMU measurement model :math:`z = h(x) + \\varepsilon` (eq. 3.6).

    Parameters
    ----------
    case : Case
    pmu_set : PmuSet
    subnetwork : bool
        False (default): the state is every bus of ``case``, so buses the PMUs do not reach
        are unobservable (:meth:`check_observable` lists them).  True: the state is the
        observed buses only (:meth:`observed_buses`), which suits a PMU subset of a large case.

    Attributes
    ----------
    channels : tuple of str
        ``"theta@p"``, ``"V@p"``, ``"Ir@p-q"``, ``"Ii@p-q"`` (``"#c"`` appended to
        parallel circuits, c = 1, 2, ... in branch-table order).  Currents are listed PMU by
        PMU (in ``pmu_set`` order): first the branches whose from end is the PMU bus, then
        those whose to end is, each in branch-table order.
    n_states, n_measurements : int
    bus_numbers : ndarray
        Bus numbers in state order (all buses, or the observed ones with ``subnetwork``).
    state_bus_pos : ndarray
        Bus-table positions of the state buses in ``case`` (``arange(N)`` without
        ``subnetwork``): ``v_case[..., model.state_bus_pos]`` are the state buses' voltages.
    pmu_pos, current_pos : ndarray
        PMU buses and (measured end, far end) of each current channel as positions in the
        *state* bus order (equal to bus-table positions without ``subnetwork``).
    h_fun, jac_fun : casadi.Function
        ``pmu_h(x) -> h`` and ``pmu_jac_x(x) -> H`` (sparse).
    """

    def __init__(self, case: Case, pmu_set: PmuSet, *, subnetwork: bool = False):
        self.case = case
        self.pmu_set = pmu_set
        self.subnetwork = bool(subnetwork)
        case_numbers = np.asarray(case.buses["number"], dtype=np.int64)
        pmu_pos = pmu_set.positions(case)
        br = branch_admittances(case)
        rows, self_pos, other_pos, y_self, y_other = [], [], [], [], []
        for p in pmu_pos:
            for side_f, side_t, ys, yo in ((br.f, br.t, br.yff, br.yft), (br.t, br.f, br.ytt, br.ytf)):
                for k in np.flatnonzero(side_f == p):
                    rows.append(int(br.index[k]))
                    self_pos.append(int(p))
                    other_pos.append(int(side_t[k]))
                    y_self.append(ys[k])
                    y_other.append(yo[k])
        observed = np.unique(np.concatenate([pmu_pos, np.asarray(other_pos, np.int64)]))
        self.state_bus_pos = observed if self.subnetwork else np.arange(case_numbers.size, dtype=np.int64)
        self.bus_numbers = case_numbers[self.state_bus_pos]
        self._observed_numbers = tuple(int(b) for b in case_numbers[observed])
        to_state = np.full(case_numbers.size, -1, np.int64)
        to_state[self.state_bus_pos] = np.arange(self.state_bus_pos.size)
        nb = self.bus_numbers.size
        self.pmu_pos = to_state[pmu_pos]
        self.current_branch_rows = np.array(rows, dtype=np.int64)
        self.current_pos = (to_state[np.array(self_pos, np.int64)], to_state[np.array(other_pos, np.int64)])
        self.current_y = (np.array(y_self, complex), np.array(y_other, complex))
        self.channels = self._channel_names()
        self.n_states = 2 * nb
        self.n_measurements = len(self.channels)
        self.n_currents = len(rows)
        self.v_channels = np.zeros(self.n_measurements, bool)
        self.v_channels[len(pmu_pos):2 * len(pmu_pos)] = True
        self.polar_state = True        # x = [theta; V]: the estimator keeps V > 0 and wraps angles
        self.theta_channels = np.zeros(self.n_measurements, bool)     # angles: innovations wrap
        self.theta_channels[:len(pmu_pos)] = True
        self.h_fun, self.jac_fun = self._build_functions()
        jsp = self.jac_fun.sparsity_out(0)
        r, c = jsp.get_triplet()
        self.jac_rows = np.asarray(r, np.int64)
        self.jac_cols = np.asarray(c, np.int64)
        self.jac_colptr = np.asarray(jsp.colind(), np.int64)
        self._h_buf = _Buffer(self.h_fun, self.n_states)
        self._j_buf = _Buffer(self.jac_fun, self.n_states)
        log.debug("MeasurementModel %s: %d PMUs, %d states%s, %d measurements, nnz(H) = %d",
                  case.name, len(pmu_pos), self.n_states, " (observed subnetwork)" if self.subnetwork else "",
                  self.n_measurements, self.jac_rows.size)

    # ------------------------------------------------------------------ subnetwork
    def observed_buses(self) -> tuple[int, ...]:
        """Bus numbers the PMUs observe: PMU buses and far ends of measured branches (sorted
        by bus-table position)."""
        return self._observed_numbers

    def unobserved_buses(self) -> tuple[int, ...]:
        """Bus numbers of ``case`` outside :meth:`observed_buses` (bus-table order)."""
        seen = set(self._observed_numbers)
        return tuple(int(b) for b in self.case.buses["number"] if int(b) not in seen)

    def state_positions(self, buses) -> np.ndarray:
        """Positions in the state bus order (``theta`` index; ``V`` is ``+ n_states // 2``).

        Raises
        ------
        BadInputError
            A number that is not a bus of the case.
        UnobservableError
            Buses the PMU set does not observe (listed by number); in subnetwork mode these
            are not in the state at all.
        """
        buses = [int(b) for b in buses]
        index = self.case.bus_index()
        unknown = [b for b in buses if b not in index]
        if unknown:
            raise BadInputError(f"MeasurementModel {self.case.name!r}: bus(es) {unknown} are not buses "
                                f"of the case")
        seen = set(self._observed_numbers)
        bad = sorted({b for b in buses if b not in seen})
        if bad:
            raise UnobservableError(
                f"MeasurementModel {self.case.name!r}: bus(es) {bad} are not observed by the PMU set "
                f"({len(self.pmu_set.buses)} PMUs observe {len(seen)} of {len(index)} buses); place "
                f"PMUs there or at a neighbour (analysis.estimation.placement)",
                tuple(bad), 0, self.n_states)
        pos = {int(b): i for i, b in enumerate(self.bus_numbers)}
        return np.array([pos[b] for b in buses], dtype=np.int64)

    def state_from_case_voltages(self, v) -> np.ndarray:
        """Complex voltages of *all* case buses (..., N) -> the model's state (..., n_states)."""
        v = np.asarray(v, dtype=complex)
        nb_case = self.case.buses.rows
        if v.shape[-1] != nb_case:
            raise BadInputError(f"MeasurementModel {self.case.name!r}: voltages have {v.shape[-1]} "
                                f"buses, expected the case's {nb_case}")
        return state_from_voltages(v[..., self.state_bus_pos])

    # ------------------------------------------------------------------ construction
    def _channel_names(self) -> tuple[str, ...]:
        num = self.bus_numbers
        p, q = self.current_pos
        pairs = [f"{num[a]}-{num[b]}" for a, b in zip(p, q)]
        counts = {s: pairs.count(s) for s in pairs}
        seen: dict[str, int] = {}
        labels = []
        for s in pairs:
            if counts[s] > 1:
                seen[s] = seen.get(s, 0) + 1
                s = f"{s}#{seen[s]}"
            labels.append(s)
        pmu = [int(num[i]) for i in self.pmu_pos]
        return tuple([f"theta@{b}" for b in pmu] + [f"V@{b}" for b in pmu]
                     + [f"Ir@{s}" for s in labels] + [f"Ii@{s}" for s in labels])

    def _build_functions(self) -> tuple[ca.Function, ca.Function]:
        nb = self.bus_numbers.size
        x = ca.SX.sym("x", 2 * nb)
        theta, vm = x[:nb], x[nb:]
        vr = vm * ca.cos(theta)       # Re V
        vi = vm * ca.sin(theta)       # Im V
        p, q = (list(map(int, a)) for a in self.current_pos)
        ys, yo = self.current_y
        pmu = list(map(int, self.pmu_pos))
        if p:
            gs, bs, go, bo = (ca.DM(a) for a in (ys.real, ys.imag, yo.real, yo.imag))
            # eq. B.5: I_r = Re(y_s V_p + y_o V_q)
            i_r = gs * vr[p] - bs * vi[p] + go * vr[q] - bo * vi[q]
            # eq. B.6: I_i = Im(y_s V_p + y_o V_q)
            i_i = gs * vi[p] + bs * vr[p] + go * vi[q] + bo * vr[q]
            h = ca.vertcat(theta[pmu], vm[pmu], i_r, i_i)
        else:
            h = ca.vertcat(theta[pmu], vm[pmu])
        h_fun = ca.Function("pmu_h", [x], [h], ["x"], ["h"])
        jac_fun = ca.Function("pmu_jac_x", [x], [ca.jacobian(h, x)], ["x"], ["H"])
        return h_fun, jac_fun

    # ------------------------------------------------------------------ evaluation
    def _check_state(self, x) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=float).reshape(-1)
        if x.size != self.n_states:
            raise BadInputError(f"MeasurementModel {self.case.name!r}: state has {x.size} entries, "
                                f"expected n_states = {self.n_states} ([theta, V] of "
                                f"{'the observed' if self.subnetwork else 'all'} buses)")
        return x

    def h(self, x) -> np.ndarray:
        """Measurement function :math:`h(x)` (eq. 3.6), shape (m,)."""
        return self._h_buf(self._check_state(x)).copy()

    def h_buffer(self, x: np.ndarray) -> np.ndarray:
        """:math:`h(x)` into an internal buffer, overwritten by the next call (no checks, no copy).

        For hot loops: ``x`` must be a float array of length ``n_states``.
        """
        return self._h_buf(x)

    def jacobian_nonzeros_buffer(self, x: np.ndarray) -> np.ndarray:
        """Like :meth:`jacobian_nonzeros` into an internal buffer (no checks, no copy)."""
        return self._j_buf(x)

    def jacobian_nonzeros(self, x) -> np.ndarray:
        """Nonzeros of :math:`H(x)` in CasADi column-major order (see ``jac_rows/jac_cols``)."""
        return self._j_buf(self._check_state(x)).copy()

    def H(self, x) -> sp.csc_matrix:
        """Exact sparse Jacobian :math:`H = \\partial h / \\partial x` (eq. 3.20), (m, n)."""
        return sp.csc_matrix((self.jacobian_nonzeros(x), self.jac_rows, self.jac_colptr),
                             shape=(self.n_measurements, self.n_states))

    def H_dense(self, x) -> np.ndarray:
        return self.H(x).toarray()

    def flat_state(self) -> np.ndarray:
        """Flat start: all angles 0 rad, all magnitudes 1 pu."""
        nb = self.bus_numbers.size
        return np.concatenate([np.zeros(nb), np.ones(nb)])

    def channel_index(self, name: str) -> int:
        try:
            return self.channels.index(name)
        except ValueError:
            raise BadInputError(f"MeasurementModel {self.case.name!r}: no channel {name!r}; "
                                f"channels look like {self.channels[:3]} ...") from None

    # ------------------------------------------------------------------ observability
    def observability(self, x=None) -> tuple[int, tuple[int, ...]]:
        """Numerical rank of :math:`H(x)` and the unobservable buses.

        Parameters
        ----------
        x : array, optional
            State at which H is evaluated (default: flat start).

        Returns
        -------
        rank : int
            Singular values of H above ``max(m, n) * eps * s_max``.
        buses : tuple of int
            Bus numbers whose theta or V component has a projection > ``NULL_SPACE_TOL``
            onto the numerical null space of H.
        """
        x = self.flat_state() if x is None else self._check_state(x)
        H = self.H(x)
        # structurally empty columns (buses no PMU reaches) are unit vectors of null(H); the
        # SVD runs on the other columns only (same rank, same null space; cheaper on a subset
        # of a large case)
        cols = np.flatnonzero(np.diff(self.jac_colptr) > 0)
        hd = H[:, cols].toarray()
        n_c = cols.size
        _, s, vt = np.linalg.svd(hd, full_matrices=hd.shape[0] < n_c)   # vt is (n_c, n_c)
        s_full = np.zeros(n_c)
        s_full[:min(s.size, n_c)] = s[:n_c]
        tol = max(self.n_measurements, self.n_states) * np.finfo(float).eps * (s[0] if s.size else 0.0)
        rank = int(np.sum(s_full > tol))
        null = vt[rank:]                      # rows spanning null(H[:, cols])
        weight = np.sqrt(np.sum(null ** 2, axis=0))
        empty = np.setdiff1d(np.arange(self.n_states), cols)
        bad = np.concatenate([cols[weight > NULL_SPACE_TOL], empty])
        nb = self.bus_numbers.size
        buses = tuple(sorted({int(self.bus_numbers[j % nb]) for j in bad}))
        return rank, buses

    def check_observable(self, x=None) -> int:
        """Return ``rank(H) = n`` or raise :class:`UnobservableError` listing the buses."""
        rank, buses = self.observability(x)
        if rank < self.n_states:
            raise UnobservableError(
                f"PMU set {list(self.pmu_set.buses)} on case {self.case.name!r} is not observable: "
                f"rank(H) = {rank} < n_states = {self.n_states}; unobservable bus(es) {list(buses)}",
                buses, rank, self.n_states)
        return rank


class _Buffer:
    """Zero-copy evaluation of a one-input, one-output CasADi Function."""

    def __init__(self, fun: ca.Function, n_in: int):
        self._x = np.zeros(n_in)
        self._out = np.zeros(fun.nnz_out(0))
        self._buf, self._eval = fun.buffer()
        self._buf.set_arg(0, memoryview(self._x))
        self._buf.set_res(0, memoryview(self._out))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        self._x[:] = x
        self._eval()
        return self._out


def rectangular_current_sigma(i_phasor, sigma_mag: float, sigma_angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Standard deviations of rectangular current channels from polar accuracy.

    .. math::
        \\sigma_r = \\sqrt{(\\sigma_I \\cos\\theta_I)^2 + (\\sigma_{\\theta I} I \\sin\\theta_I)^2}
        \\quad (3.11), \\qquad
        \\sigma_i = \\sqrt{(\\sigma_I \\sin\\theta_I)^2 + (\\sigma_{\\theta I} I \\cos\\theta_I)^2}
        \\quad (3.12)

    Parameters
    ----------
    i_phasor : complex array
        Current phasors :math:`I e^{j\\theta_I}` (pu).
    sigma_mag : float
        Magnitude accuracy :math:`\\sigma_I` (pu).
    sigma_angle : float
        Angle accuracy :math:`\\sigma_{\\theta I}` (rad).
    """
    if sigma_mag < 0 or sigma_angle < 0:
        raise BadInputError(f"rectangular_current_sigma: sigma_mag = {sigma_mag}, sigma_angle = "
                            f"{sigma_angle}, both must be >= 0")
    i_phasor = np.asarray(i_phasor, dtype=complex)
    mag, ang = np.abs(i_phasor), np.angle(i_phasor)
    s_r = np.hypot(sigma_mag * np.cos(ang), sigma_angle * mag * np.sin(ang))
    s_i = np.hypot(sigma_mag * np.sin(ang), sigma_angle * mag * np.cos(ang))
    return s_r, s_i


def channel_sigmas(model: "MeasurementModel", x, *, sigma_v: float, sigma_theta: float,
                   sigma_i: float, sigma_theta_i: float) -> np.ndarray:
    """Per-channel standard deviations (m,) from polar PMU accuracy at state ``x``.

    ``theta@`` channels get ``sigma_theta`` (rad), ``V@`` channels ``sigma_v`` (pu); the
    rectangular current channels get eqs. 3.11-3.12 evaluated at the currents :math:`h(x)`
    with magnitude accuracy ``sigma_i`` (pu) and angle accuracy ``sigma_theta_i`` (rad).
    """
    for name, val in (("sigma_v", sigma_v), ("sigma_theta", sigma_theta)):
        if not (np.isfinite(val) and val >= 0):
            raise BadInputError(f"channel_sigmas: {name} = {val}, must be finite and >= 0")
    h = model.h(x)
    k, nc = len(model.pmu_pos), model.n_currents
    s_r, s_i = rectangular_current_sigma(h[2 * k:2 * k + nc] + 1j * h[2 * k + nc:], sigma_i,
                                         sigma_theta_i)
    return np.concatenate([np.full(k, float(sigma_theta)), np.full(k, float(sigma_v)), s_r, s_i])


def white_noise(rng: np.random.Generator, n: int, sigma: float) -> np.ndarray:
    """``n`` samples of zero-mean white Gaussian noise of standard deviation ``sigma``."""
    return sigma * rng.standard_normal(n)


def pink_noise(rng: np.random.Generator, n: int, sigma: float) -> np.ndarray:
    """``n`` samples of zero-mean pink (1/f) Gaussian noise, sample std exactly ``sigma``.

    Spectral shaping of white noise: the real FFT of a white sequence is multiplied by
    :math:`1/\\sqrt{f}` (so the power spectral density falls as :math:`1/f`), the DC
    bin is set to zero, the sequence is transformed back and scaled so that its sample
    standard deviation over the ``n`` samples equals ``sigma``.
    """
    if n < 2:
        raise BadInputError(f"pink_noise: n = {n} samples, need >= 2 to shape a spectrum")
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n)
    scale = np.zeros_like(f)
    scale[1:] = 1.0 / np.sqrt(f[1:])
    y = np.fft.irfft(spec * scale, n)
    y -= y.mean()
    return sigma * y / y.std()


def synthesize_measurements(model: MeasurementModel, v_true, sigma, *, noise: str = "white",
                            seed: int, bad_data: tuple[BadDatum, ...] = (),
                            dropped: tuple[int, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """PMU frames from true bus voltages.

    Parameters
    ----------
    model : MeasurementModel
    v_true : complex array (T, N)
        True bus voltages (pu) in bus-table order, one row per frame: of every case bus,
        or (subnetwork model) of the state buses only.
    sigma : float or array (m,)
        Noise standard deviation per channel (rad for theta, pu otherwise).
    noise : {"white", "pink"}
    seed : int
        Root of ``SeedSequence(seed).spawn(m)``: channel i always draws from child i.
    bad_data : sequence of BadDatum
        Gross errors added after the noise.
    dropped : sequence of int
        Frames replaced by NaN (lost packets).

    Returns
    -------
    z : array (T, m)
        Measured frames.
    z_true : array (T, m)
        Noise-free :math:`h(x_{true})`.
    """
    v_true = np.asarray(v_true, dtype=complex)
    nb = model.bus_numbers.size
    nb_case = model.case.buses.rows
    if v_true.ndim == 2 and v_true.shape[1] == nb_case and nb != nb_case:
        v_true = v_true[:, model.state_bus_pos]
    if v_true.ndim != 2 or v_true.shape[1] != nb:
        raise BadInputError(f"synthesize_measurements: v_true has shape {v_true.shape}, expected "
                            f"(T, {nb}) bus voltages of case {model.case.name!r}"
                            + (f" or (T, {nb_case}) of all its buses" if nb != nb_case else ""))
    if noise not in ("white", "pink"):
        raise BadInputError(f"synthesize_measurements: noise = {noise!r}, must be 'white' or 'pink'")
    m, n_t = model.n_measurements, v_true.shape[0]
    sig = np.broadcast_to(np.asarray(sigma, dtype=float), (m,))
    if np.any(~np.isfinite(sig)) or np.any(sig < 0):
        raise BadInputError("synthesize_measurements: sigma must be finite and >= 0 for every channel")
    x_true = state_from_voltages(v_true)
    z_true = np.array([model.h(xk) for xk in x_true])
    gen = pink_noise if noise == "pink" else white_noise
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(m)]
    z = z_true + np.column_stack([gen(rngs[i], n_t, sig[i]) for i in range(m)])
    for bd in bad_data:
        if not 0 <= bd.step < n_t:
            raise BadInputError(f"synthesize_measurements: bad datum on {bd.channel!r} at step "
                                f"{bd.step}, outside 0..{n_t - 1}")
        z[bd.step, model.channel_index(bd.channel)] += bd.size
    for k in dropped:
        if not 0 <= k < n_t:
            raise BadInputError(f"synthesize_measurements: dropped frame {k} outside 0..{n_t - 1}")
        z[k, :] = np.nan
    return z, z_true


#: File of a case folder holding the case's own PMU placement (format of :func:`read_pmu_file`).
PLACEMENT_FILE = "pmus.txt"


def read_pmu_file(path, case) -> PmuSet:
    """PMU buses from a text file, checked against ``case``.

    Plain text, one bus *number* per line; blank lines and everything after ``#`` are
    ignored.  A line that is not an integer, a duplicate or a bus unknown to the case raises
    :class:`~cases.errors.BadInputError` naming the file, line and value.
    """
    path = Path(path)
    text = read_user_text(path, "PMU file")
    known = set(int(b) for b in case.buses["number"])
    buses, where = [], {}
    for no, raw in enumerate(text.splitlines(), start=1):
        s = raw.split("#", 1)[0].strip()
        if not s:
            continue
        try:
            f = float(s)
            if not f.is_integer():
                raise ValueError
            b = int(f)
        except ValueError:
            raise BadInputError(f"PMU file {path} line {no}: {s!r} is not an integer bus number "
                                f"(one bus per line)") from None
        if b not in known:
            raise BadInputError(f"PMU file {path} line {no}: bus {b} is not a bus of case "
                                f"{case.name!r}")
        if b in where:
            raise BadInputError(f"PMU file {path} line {no}: bus {b} already listed on line {where[b]}")
        where[b] = no
        buses.append(b)
    if not buses:
        raise BadInputError(f"PMU file {path}: no bus numbers found (one bus per line)")
    return PmuSet(tuple(buses))


def case_placement(case: Case) -> PmuSet:
    """The PMU placement shipped with ``case``: ``pmus.txt`` beside its ``case.toml``.

    The ieee50 folder holds the thesis's 34 multichannel PMUs (section 3.4).  Without the file,
    the placement the case carries in memory (``Case.pmus``, an imported grid's overlay); a case
    with neither raises :class:`~cases.errors.BadInputError` asking for a placement file.
    """
    path = Path(case.source).parent / PLACEMENT_FILE
    if not path.is_file() and case.pmus:
        return PmuSet(tuple(case.pmus))
    if not path.is_file():
        raise BadInputError(f"case {case.name!r} ships no PMU placement ({PLACEMENT_FILE} beside "
                            f"{case.source}); give a placement file (--pmus FILE, one bus number per line)")
    return read_pmu_file(path, case)
