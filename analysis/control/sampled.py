"""The damping-control loop as it runs: sampled at the PMU period, delays as shift registers.

:mod:`analysis.control.cosim` runs the controller once per PMU frame (period :math:`T_s`, 10 ms):
the frame at :math:`t_k = k T_s` is measured, the controller -- discretized with the
bilinear (Tustin) rule -- computes its output, and that output is held on the SVC's
:math:`V_{sup}` input (zero-order hold) from :math:`t_{k+c}` on, ``c`` frames of computation
delay later; the wide-area input reaches the controller ``d`` frames late (100 ms: d = 10).
The linear model of exactly that loop is a discrete-time system:

.. math::
    x_{k+1} = \\Phi x_k + \\Gamma u_k, \\quad \\Phi = e^{A T_s},\\;
    \\Gamma = \\int_0^{T_s} e^{A \\tau} d\\tau\\, B, \\qquad y_k = C x_k

(the grid, ZOH-exact), a shift register :math:`r_{k+1} = [y_{r,k}; r_{1..d-1,k}]` per remote
input, the controller :math:`\\xi_{k+1} = A_d \\xi_k + B_d w_k`, :math:`v_k = C_d \\xi_k + D_d w_k`
with :math:`w = [r_{d}; y_l]`, and ``c`` hold registers between :math:`v_k` and :math:`u_k`.
Its eigenvalues :math:`z` map to :math:`s = \\ln z / T_s`; the loop is stable iff every
:math:`|z| < 1` (the grid's rigid-body eigenvalue :math:`z = 1` excepted).  Nothing here is
approximated (no Pade), so this is the check the implementation must pass; the continuous
model with Pade delays is what the synthesis can use.

Noise gain: with white noise of unit variance added to one controller input at every frame,
the stationary variance of :math:`v_k` is :math:`C_v X C_v^T + D_v D_v^T` with
:math:`X = A X A^T + B_n B_n^T` (discrete Lyapunov); its square root is the RMS of
:math:`V_{sup}` per unit of measurement noise :math:`\\sigma`.
"""
from __future__ import annotations

import logging

import numpy as np
import scipy.linalg as sl
import scipy.signal as ss

from cases.errors import BadInputError
from optim.controller import Controller
from optim.plant import Plant

__all__ = ["discretize_controller", "zoh", "SampledLoop", "sampled_loop", "verify_sampled"]

log = logging.getLogger(__name__)


def discretize_controller(K: Controller, ts: float):
    """``(Ad, Bd, Cd, Dd)``: the bilinear (Tustin) discretization at ``ts`` that the
    co-simulation runs (:mod:`analysis.control.cosim`)."""
    if K.A.shape[0] == 0:
        return K.A, K.B, K.C, K.D
    Ad, Bd, Cd, Dd, _ = ss.cont2discrete((K.A, K.B, K.C, K.D), ts, method="bilinear")
    return Ad, Bd, Cd, Dd


def zoh(P: Plant, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Gamma)`` of the zero-order-hold discretization (exact, by one matrix exponential)."""
    n, m = P.A.shape[0], P.B.shape[1]
    M = sl.expm(np.block([[P.A, P.B], [np.zeros((m, n + m))]]) * ts)
    return M[:n, :n], M[:n, n:]


class SampledLoop:
    """The discrete closed loop of the module docstring (``A``; rows of ``Cv``/``Dv`` give
    ``V_sup``; ``Bn`` columns inject noise on each controller input)."""

    def __init__(self, A, Cv, Dv, Bn, ts, input_names):
        self.A, self.Cv, self.Dv, self.Bn, self.ts = A, Cv, Dv, Bn, ts
        self.input_names = list(input_names)

    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def s_equivalent(self) -> np.ndarray:
        """:math:`\\ln z / T_s` of every eigenvalue (z = 0 from the delay registers dropped)."""
        z = self.eigenvalues()
        z = z[np.abs(z) > 1e-12]
        return np.log(z.astype(complex)) / self.ts

    def noise_gain(self) -> dict[str, float]:
        """RMS of V_sup per unit white noise on each controller input (module docstring)."""
        # the grid's rigid-body eigenvalue z = 1 (absolute angle) is not seen by V_sup: order a
        # Schur form with |z| ~ 1 first; the stable block below it does not depend on it
        T, Z, k = sl.schur(self.A.astype(complex), output="complex",
                           sort=lambda z: abs(z) >= 1.0 - 1e-7)
        out = {}
        T22, Z2 = T[k:, k:], Z[:, k:]
        marginal_seen = float(np.abs(self.Cv @ Z[:, :k]).max()) if k else 0.0
        for j, name in enumerate(self.input_names):
            if k and (np.abs(np.diag(T)[:k]).max() > 1.0 + 1e-7 or marginal_seen > 1e-6):
                out[name] = float("inf")          # unstable, or V_sup sees the marginal mode
                continue
            b = Z2.conj().T @ self.Bn[:, [j]]
            X = sl.solve_discrete_lyapunov(T22, b @ b.conj().T)
            c = self.Cv @ Z2
            out[name] = float(np.sqrt(max(np.real(c @ X @ c.conj().T)[0, 0] + self.Dv[0, j] ** 2, 0.0)))
        return out


def sampled_loop(P: Plant, K: Controller, remote: list[str], *, ts: float, delay_s: float,
                 compute_frames: int = 1, remote_lost: bool = False) -> SampledLoop:
    """The discrete closed loop of grid ``P`` (``u -> y``, no delay model) and ``K``.

    ``P`` outputs are the controller inputs by name; ``remote`` names the delayed ones
    (``delay_s`` a multiple of ``ts``); ``remote_lost`` zeroes their deviation.
    """
    if not (ts > 0 and np.isfinite(ts)):
        raise BadInputError(f"sampled loop: ts = {ts} s, must be > 0")
    d = int(round(delay_s / ts))
    if abs(d * ts - delay_s) > 1e-9 * max(1.0, delay_s):
        raise BadInputError(f"sampled loop: delay {delay_s} s is not a multiple of the frame {ts} s")
    if compute_frames < 0:
        raise BadInputError(f"sampled loop: compute_frames = {compute_frames}, must be >= 0")
    if P.D.size and np.abs(P.D).max() > 0:
        raise BadInputError("sampled loop: the grid plant has a direct feed-through; not supported")
    order = [list(P.output_names).index(n) for n in K.input_names]
    C = P.C[order]
    Phi, Gam = zoh(P, ts)
    Ad, Bd, Cd, Dd = discretize_controller(K, ts)
    n, nk, ny = Phi.shape[0], Ad.shape[0], len(order)
    rem = [i for i, nme in enumerate(K.input_names) if nme in remote]
    nr = d * len(rem)
    c = int(compute_frames)
    N = n + nr + nk + c
    ir, ik, ic = n, n + nr, n + nr + nk
    # controller input w_k as a row map of the whole state
    W = np.zeros((ny, N))
    for i in range(ny):
        if i in rem:
            if remote_lost:
                continue
            if d:
                W[i, ir + rem.index(i) * d + d - 1] = 1.0
            else:
                W[i, :n] = C[i]
        else:
            W[i, :n] = C[i]
    V = np.zeros((1, N))                       # controller output v_k
    V[0, ik:ik + nk] = Cd[0]
    V += Dd[[0]] @ W
    U = V.copy() if c == 0 else np.zeros((1, N))
    if c:
        U[0, ic + c - 1] = 1.0                   # the output computed c frames ago
    A = np.zeros((N, N))
    A[:n, :n] = Phi
    A[:n] += Gam @ U
    for q, i in enumerate(rem):
        base = ir + q * d
        if d:
            A[base, :n] = C[i]
            for j in range(1, d):
                A[base + j, base + j - 1] = 1.0
    A[ik:ik + nk, ik:ik + nk] = Ad
    A[ik:ik + nk] += Bd @ W
    if c:
        A[ic] = V[0]
        for j in range(1, c):
            A[ic + j, ic + j - 1] = 1.0
    # noise on input i enters w_k directly: xi_{k+1} += Bd e_i, v_k += Dd e_i
    Bn = np.zeros((N, ny))
    Bn[ik:ik + nk] = Bd
    Dn = Dd[[0]].copy()
    if c:   # v_k feeds the first hold register
        Bn[ic] = Dn[0]
        Cv = np.zeros((1, N))
        Cv[0, ic + c - 1] = 1.0
        Dv = np.zeros((1, ny))
    else:
        Bn[:n] += Gam @ Dn
        Cv, Dv = V, Dn
    return SampledLoop(A, Cv, Dv, Bn, ts, K.input_names)


def verify_sampled(op, K: Controller, remote: list[str], *, ts: float, delay_s: float,
                   compute_frames: int, remote_lost: bool, critical: complex,
                   band_hz=(0.1, 2.5)) -> dict:
    """One row of the sampled-loop check at ``op``: max ``|z|``, the mode nearest the
    continuous-time closed-loop critical eigenvalue ``critical``, the least damped mode in
    ``band_hz``, and the noise gains."""
    from analysis.control.closed_loop import measured_plant
    P, _ = measured_plant(op, list(K.input_names), [], delay_s=0.0, input_name=K.output_names[0])
    loop = sampled_loop(P, K, remote, ts=ts, delay_s=delay_s, compute_frames=compute_frames,
                        remote_lost=remote_lost)
    z = loop.eigenvalues()
    s = loop.s_equivalent()
    moving = np.abs(s) > 1e-7                      # the rigid-body eigenvalue z = 1 stays
    rho = float(np.abs(z).max())
    rho_moving = float(np.exp(s[moving].real.max() * ts)) if moving.any() else 0.0
    crit = s[np.argmin(np.abs(s - critical))]
    osc = s[moving & (np.abs(s.imag) >= 2 * np.pi * band_hz[0]) & (np.abs(s.imag) <= 2 * np.pi * band_hz[1])]
    zeta = -osc.real / np.abs(osc) if osc.size else np.array([np.nan])
    k = int(np.nanargmin(zeta)) if osc.size else 0
    gains = loop.noise_gain()
    return {"max_abs_z": rho_moving, "max_abs_z_all": rho, "stable": rho_moving < 1.0,
            "critical_damping": float(-crit.real / abs(crit)), "critical_freq_hz": float(abs(crit.imag) / (2 * np.pi)),
            "critical_shift": float(abs(crit - critical)),
            "min_band_damping": float(zeta[k]),
            "min_band_freq_hz": float(abs(osc[k].imag) / (2 * np.pi)) if osc.size else float("nan"),
            "noise_gain": gains, "n_states": int(loop.A.shape[0])}
