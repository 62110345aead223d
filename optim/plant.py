"""Linear time-invariant plants as named state-space matrices.

A :class:`Plant` is the realisation

.. math::

    \\dot x = A x + B u, \\qquad y = C x + D u

with ``n`` states, ``m`` inputs and ``p`` outputs (time in seconds, signals in
per unit or whatever the caller chose; this module attaches no units).  It is
the currency of the whole :mod:`optim` package, which knows nothing of power
systems.

Helpers build the blocks of a damping-control loop: a Pade approximant of a
transport delay (:func:`pade`), a washout (:func:`washout`), series
connection (:func:`series`), block-diagonal stacking (:func:`append`),
channel selection and zeroing (:func:`select`, :func:`zero_channels`), the
mixed-sensitivity generalised plant :func:`input_disturbance_plant` and
the frequency response :func:`frequency_response`.

References
----------
.. [1] G. A. Baker and P. Graves-Morris, *Pade Approximants*, 2nd ed.,
   Cambridge University Press, 1996 (diagonal Pade approximant of
   :math:`e^{-sT}`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

__all__ = [
    "Plant",
    "pade",
    "washout",
    "lowpass",
    "static_gain",
    "series",
    "append",
    "select",
    "zero_channels",
    "frequency_response",
    "input_disturbance_plant",
    "with_output_filter",
]


def _as_matrix(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    arr = np.array(value, dtype=float, copy=True)
    if arr.ndim == 0 and shape == (1, 1):
        arr = arr.reshape(1, 1)
    if arr.ndim != 2 or arr.shape != shape:
        raise ValueError(
            f"Plant: matrix {name} has shape {np.shape(value)}, expected {shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Plant: matrix {name} contains NaN or Inf entries")
    arr.setflags(write=False)
    return arr


def _names(kind: str, names, count: int, prefix: str) -> tuple[str, ...]:
    if names is None:
        return tuple(f"{prefix}{k}" for k in range(count))
    names = tuple(str(n) for n in names)
    if len(names) != count:
        raise ValueError(
            f"Plant: {kind} has {len(names)} names, expected {count} (one per {kind[:-6]})"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"Plant: {kind} are not unique: {names}")
    return names


@dataclasses.dataclass(frozen=True)
class Plant:
    """Continuous-time state-space plant ``(A, B, C, D)`` with named signals.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix, 1/s.
    B : array_like, shape (n, m)
        Input matrix.
    C : array_like, shape (p, n)
        Output matrix.
    D : array_like, shape (p, m)
        Feed-through matrix.
    input_names, output_names, state_names : sequence of str, optional
        Signal names; default ``u0.., y0.., x0..``.

    Raises
    ------
    ValueError
        If a matrix has the wrong shape, is not finite, or a name list has the
        wrong length or repeats a name.  The message names the matrix and the
        expected shape.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    input_names: tuple[str, ...] | None = None
    output_names: tuple[str, ...] | None = None
    state_names: tuple[str, ...] | None = None

    def __post_init__(self):
        a = np.asarray(self.A, dtype=float)
        if a.ndim != 2 or a.shape[0] != a.shape[1]:
            if not (a.size == 0):
                raise ValueError(f"Plant: matrix A has shape {a.shape}, expected (n, n)")
        n = a.shape[0] if a.ndim == 2 else 0
        b = np.asarray(self.B, dtype=float)
        c = np.asarray(self.C, dtype=float)
        if b.ndim != 2:
            raise ValueError(f"Plant: matrix B has shape {b.shape}, expected ({n}, m)")
        if c.ndim != 2:
            raise ValueError(f"Plant: matrix C has shape {c.shape}, expected (p, {n})")
        m, p = b.shape[1], c.shape[0]
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("A", _as_matrix("A", a.reshape(n, n), (n, n)))
        set_("B", _as_matrix("B", b, (n, m)))
        set_("C", _as_matrix("C", c, (p, n)))
        set_("D", _as_matrix("D", self.D, (p, m)))
        set_("input_names", _names("input_names", self.input_names, m, "u"))
        set_("output_names", _names("output_names", self.output_names, p, "y"))
        set_("state_names", _names("state_names", self.state_names, n, "x"))

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (1/s)."""
        return np.linalg.eigvals(self.A) if self.n_states else np.zeros(0, complex)

    def is_stable(self, margin: float = 0.0) -> bool:
        """True if every pole has real part ``< -margin``."""
        return bool(np.all(self.poles().real < -margin))

    def dc_gain(self) -> np.ndarray:
        """Static gain :math:`D - C A^{-1} B` (raises if ``A`` is singular)."""
        if self.n_states == 0:
            return self.D.copy()
        try:
            return self.D - self.C @ np.linalg.solve(self.A, self.B)
        except np.linalg.LinAlgError as exc:
            raise ArithmeticError("Plant.dc_gain: A is singular (pole at s = 0)") from exc


def static_gain(K, input_names=None, output_names=None) -> Plant:
    """A memoryless plant ``y = K u``.

    Parameters
    ----------
    K : array_like
        Gain matrix (outputs x inputs); a scalar is 1 x 1.
    input_names, output_names : sequence of str, optional
        Channel names (default ``u0, u1, ...`` / ``y0, y1, ...``).
    """
    K = np.atleast_2d(np.asarray(K, dtype=float))
    p, m = K.shape
    return Plant(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), K,
                 input_names, output_names)


def pade(delay_s: float, order: int = 2) -> Plant:
    """Diagonal Pade approximant of the delay :math:`e^{-sT}` as a SISO plant.

    .. math::

        e^{-sT} \\approx \\frac{\\sum_{k=0}^{N} c_k (-sT)^k}{\\sum_{k=0}^{N} c_k (sT)^k},
        \\qquad c_k = \\frac{(2N-k)!\\, N!}{(2N)!\\, k!\\, (N-k)!}

    (ref. [1]); ``order = 2`` is the second-order approximation used for the
    100 ms communication delay of the wide-area signal (thesis section 2.6).

    Parameters
    ----------
    delay_s : float
        Delay ``T`` in seconds, ``>= 0``; ``0`` gives a unit static gain.
    order : int
        ``N``, between 1 and 10.

    Returns
    -------
    Plant
        Controllable canonical realisation, input ``"in"``, output ``"out"``.
    """
    if not (isinstance(delay_s, (int, float)) and math.isfinite(delay_s) and delay_s >= 0):
        raise ValueError(f"pade: delay_s = {delay_s!r}, must be a finite number >= 0 s")
    if not isinstance(order, (int, np.integer)) or not 1 <= order <= 10:
        raise ValueError(f"pade: order = {order!r}, must be an integer in 1..10")
    if delay_s == 0:
        return static_gain(1.0, ["in"], ["out"])
    N = int(order)
    c = [math.factorial(2 * N - k) * math.factorial(N)
         / (math.factorial(2 * N) * math.factorial(k) * math.factorial(N - k))
         for k in range(N + 1)]
    # den(s) = sum c_k T^k s^k, num(s) = sum c_k (-T)^k s^k, normalised to monic den
    den = np.array([c[k] * delay_s ** k for k in range(N + 1)])  # ascending powers
    num = np.array([c[k] * (-delay_s) ** k for k in range(N + 1)])
    den_m, num_m = den / den[N], num / den[N]
    d = num_m[N]  # biproper: direct term
    r = num_m[:N] - d * den_m[:N]  # remainder numerator, ascending powers
    A = np.zeros((N, N))
    A[:-1, 1:] = np.eye(N - 1)
    A[-1, :] = -den_m[:N]
    B = np.zeros((N, 1))
    B[-1, 0] = 1.0
    C = r.reshape(1, N)
    return Plant(A, B, C, [[d]], ["in"], ["out"], [f"pade{k}" for k in range(N)])


def washout(Tw_s: float, gain: float = 1.0) -> Plant:
    """Washout filter :math:`K s T_w / (1 + s T_w)` (``Tw_s`` in seconds, > 0).

    Parameters
    ----------
    Tw_s : float
        :math:`T_w` (s, > 0).
    gain : float
        :math:`K`.
    """
    if not (isinstance(Tw_s, (int, float)) and math.isfinite(Tw_s) and Tw_s > 0):
        raise ValueError(f"washout: Tw_s = {Tw_s!r}, must be a finite number > 0 s")
    # K s Tw/(1+s Tw) = K - K/(1 + s Tw):  x' = (u - x)/Tw, y = K (u - x)
    return Plant([[-1.0 / Tw_s]], [[1.0 / Tw_s]], [[-gain]], [[gain]],
                 ["in"], ["out"], ["washout"])


def lowpass(fc_hz: float, order: int = 1) -> Plant:
    """Low-pass filter :math:`1/(1 + s/\\omega_c)^N`, :math:`\\omega_c = 2\\pi f_c` (unit DC gain).

    A fixed roll-off block: in series with a proper controller it makes the product
    strictly proper, its gain falling by ``20 N`` dB/decade above ``fc_hz``.

    Parameters
    ----------
    fc_hz : float
        Corner frequency :math:`f_c` (Hz, > 0).
    order : int
        :math:`N`, the number of first-order sections (>= 1).
    """
    if not (isinstance(fc_hz, (int, float)) and math.isfinite(fc_hz) and fc_hz > 0):
        raise ValueError(f"lowpass: fc_hz = {fc_hz!r}, must be a finite number > 0 Hz")
    if not isinstance(order, (int, np.integer)) or not 1 <= order <= 4:
        raise ValueError(f"lowpass: order = {order!r}, must be an integer in 1..4")
    wc = 2.0 * math.pi * fc_hz
    out = Plant([[-wc]], [[wc]], [[1.0]], [[0.0]], ["in"], ["out"], ["lowpass0"])
    for k in range(1, int(order)):
        out = series(out, Plant([[-wc]], [[wc]], [[1.0]], [[0.0]], ["in"], ["out"], [f"lowpass{k}"]))
    return out


def series(first: Plant, second: Plant) -> Plant:
    """Series connection ``second(first(u))``; the states of ``first`` come first.

    Parameters
    ----------
    first, second : Plant
        ``first``'s outputs drive ``second``'s inputs (as many of each).

    .. math::

        A = \\begin{bmatrix} A_1 & 0 \\\\ B_2 C_1 & A_2 \\end{bmatrix},\\;
        B = \\begin{bmatrix} B_1 \\\\ B_2 D_1 \\end{bmatrix},\\;
        C = [D_2 C_1 \\;\\; C_2],\\; D = D_2 D_1
    """
    if first.n_outputs != second.n_inputs:
        raise ValueError(
            f"series: first has {first.n_outputs} outputs but second has "
            f"{second.n_inputs} inputs"
        )
    n1, n2 = first.n_states, second.n_states
    A = np.block([[first.A, np.zeros((n1, n2))], [second.B @ first.C, second.A]])
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    D = second.D @ first.D
    states = _unique(first.state_names + second.state_names)
    return Plant(A, B, C, D, first.input_names, second.output_names, states)


def _unique(names: Sequence[str]) -> tuple[str, ...]:
    seen: dict[str, int] = {}
    out = []
    for n in names:
        k = seen.get(n, 0)
        out.append(n if k == 0 else f"{n}#{k}")
        seen[n] = k + 1
    return tuple(out)


def append(*plants: Plant) -> Plant:
    """Block-diagonal stacking (inputs, outputs and states concatenated)."""
    if not plants:
        raise ValueError("append: needs at least one plant")
    from scipy.linalg import block_diag

    A = block_diag(*[p.A for p in plants])
    B = block_diag(*[p.B for p in plants])
    C = block_diag(*[p.C for p in plants])
    D = block_diag(*[p.D for p in plants])
    n = sum(p.n_states for p in plants)
    m = sum(p.n_inputs for p in plants)
    q = sum(p.n_outputs for p in plants)
    return Plant(A.reshape(n, n), B.reshape(n, m), C.reshape(q, n), D.reshape(q, m),
                 _unique([s for p in plants for s in p.input_names]),
                 _unique([s for p in plants for s in p.output_names]),
                 _unique([s for p in plants for s in p.state_names]))


def _indices(kind: str, wanted, names: tuple[str, ...]) -> list[int]:
    out = []
    for w in wanted:
        if isinstance(w, (int, np.integer)):
            if not -len(names) <= w < len(names):
                raise ValueError(f"{kind} index {w} out of range 0..{len(names) - 1}")
            out.append(int(w) % len(names))
        elif w in names:
            out.append(names.index(w))
        else:
            raise ValueError(f"{kind} {w!r} not found; known: {names}")
    return out


def select(plant: Plant, inputs=None, outputs=None) -> Plant:
    """Sub-plant with the given inputs/outputs (names or indices, in that order).

    Parameters
    ----------
    plant : Plant
    inputs, outputs : sequence of str or int, optional
        The inputs (columns of B, D) and outputs (rows of C, D) kept; ``None`` keeps all.
    """
    iu = range(plant.n_inputs) if inputs is None else _indices("input", inputs, plant.input_names)
    iy = range(plant.n_outputs) if outputs is None else _indices("output", outputs, plant.output_names)
    iu, iy = list(iu), list(iy)
    return Plant(plant.A, plant.B[:, iu], plant.C[iy, :], plant.D[np.ix_(iy, iu)],
                 [plant.input_names[k] for k in iu], [plant.output_names[k] for k in iy],
                 plant.state_names)


def zero_channels(plant: Plant, inputs=(), outputs=()) -> Plant:
    """Copy of ``plant`` with the given input columns / output rows set to zero.

    Models a lost signal, e.g. the wide-area measurement when communication
    fails: the controller then reads zero on that input.

    Parameters
    ----------
    plant : Plant
    inputs, outputs : sequence of str or int
        Inputs (columns of B, D) and outputs (rows of C, D) zeroed, by name or index.
    """
    B, C, D = plant.B.copy(), plant.C.copy(), plant.D.copy()
    iu = _indices("input", inputs, plant.input_names)
    iy = _indices("output", outputs, plant.output_names)
    B[:, iu] = 0.0
    D[:, iu] = 0.0
    C[iy, :] = 0.0
    D[iy, :] = 0.0
    return Plant(plant.A, B, C, D, plant.input_names, plant.output_names, plant.state_names)


def frequency_response(plant: Plant, freqs_hz) -> np.ndarray:
    """Frequency response :math:`G(j\\omega) = C (j\\omega I - A)^{-1} B + D`.

    Parameters
    ----------
    plant : Plant
    freqs_hz : array_like, shape (k,)
        Frequencies in Hz (:math:`\\omega = 2\\pi f`).

    Returns
    -------
    ndarray, complex, shape (k, p, m)

    Raises
    ------
    ArithmeticError
        If a frequency coincides with a pole on the imaginary axis.
    """
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    if f.ndim != 1 or not np.all(np.isfinite(f)):
        raise ValueError("frequency_response: freqs_hz must be a finite 1-D array")
    n = plant.n_states
    out = np.empty((f.size, plant.n_outputs, plant.n_inputs), dtype=complex)
    if n == 0:
        out[:] = plant.D
        return out
    # Hessenberg form keeps each solve cheap and well conditioned
    from scipy.linalg import hessenberg, solve

    H, Q = hessenberg(plant.A, calc_q=True)
    Bq, Cq = Q.T @ plant.B, plant.C @ Q
    eye = np.eye(n)
    for k, fk in enumerate(f):
        s = 2j * np.pi * fk
        try:
            X = solve(s * eye - H, Bq)
        except np.linalg.LinAlgError as exc:
            raise ArithmeticError(
                f"frequency_response: pole on the imaginary axis at {fk} Hz") from exc
        out[k] = Cq @ X + plant.D
    return out


def input_disturbance_plant(plant: Plant, y_weights, u_weight: float) -> Plant:
    """Generalised plant ``[w; u] -> [z_y; z_u; y]`` of an input-disturbance mixed-sensitivity problem.

    The disturbance ``w`` adds to the control input ``u`` (same channels), the performance
    outputs are the weighted measurements and the weighted control:

    .. math::

        \\dot x = A x + B (w + u),\\quad z_y = W_y (C x + D(w + u)),\\quad
        z_u = \\rho\\, u,\\quad y = C x + D (w + u),

    so that with ``u = K y`` the ``w -> z`` map is :math:`[W_y G S_i;\\; \\rho K G S_i]`
    (:math:`S_i = (I - K G)^{-1}`): its H-infinity norm bounds the resonance peaks of the
    lightly damped modes seen in ``y`` and, through :math:`\\rho`, the control effort.
    ``y_weights``: one weight per measurement (``W_y = diag``); a zero weight drops nothing
    (the row stays, zero).

    Parameters
    ----------
    plant : Plant
        :math:`G = (A, B, C, D)`, all inputs control inputs, all outputs measurements.
    y_weights : array_like of float
        :math:`W_y`, one weight per output of ``plant``.
    u_weight : float
        :math:`\\rho`, the weight of the control effort.
    """
    Wy = np.diag(np.asarray(y_weights, dtype=float).reshape(-1))
    if Wy.shape[0] != plant.n_outputs:
        raise ValueError(f"input_disturbance_plant: {Wy.shape[0]} weights for {plant.n_outputs} outputs")
    if not u_weight > 0:
        raise ValueError(f"input_disturbance_plant: u_weight = {u_weight}, must be > 0")
    m = plant.n_inputs
    B = np.hstack([plant.B, plant.B])
    C = np.vstack([Wy @ plant.C, np.zeros((m, plant.n_states)), plant.C])
    D = np.block([[Wy @ plant.D, Wy @ plant.D],
                  [np.zeros((m, m)), u_weight * np.eye(m)],
                  [plant.D, plant.D]])
    ins = tuple(f"w:{n}" for n in plant.input_names) + plant.input_names
    outs = tuple(f"z:{n}" for n in plant.output_names) + tuple(f"z:{n}" for n in plant.input_names) \
        + plant.output_names
    return Plant(plant.A, B, C, D, ins, outs, plant.state_names)


def with_output_filter(plant: Plant, filt: Plant, n_u: int) -> Plant:
    """Put a fixed block (e.g. a washout) in front of the control inputs.

    The last ``n_u`` plant inputs ``u`` are driven by ``filt`` (``v -> u``):

    .. math::

        A_a = \\begin{bmatrix} A & B_2 C_f \\\\ 0 & A_f \\end{bmatrix},\\;
        B_a = \\begin{bmatrix} B_1 & B_2 D_f \\\\ 0 & B_f \\end{bmatrix},\\;
        C_a = [C \\;\\; D_u C_f],\\; D_a = [D_w \\;\\; D_u D_f].

    Designing ``K`` on the result and using ``series(K, filt)`` on ``plant``
    gives the same closed loop.

    Parameters
    ----------
    plant : Plant
        Generalised plant ``[w; u] -> [z; y]``.
    filt : Plant
        The fixed block ``v -> u`` (as many outputs as ``n_u``).
    n_u : int
        Number of control inputs (the last inputs of ``plant``).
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
