"""Conventional supplementary damping controller: washout + lead-lag on a local signal (sec. 4.6).

.. math::
    H(s) = K\\,\\frac{sT_w}{1+sT_w}\\left(\\frac{1+sT_1}{1+sT_2}\\right)^{m},\\qquad
    V_{sup} = H(s)\\,y,\\quad V_{sup,min} \\le V_{sup} \\le V_{sup,max}

tuned by the residue-angle method.  For the loop :math:`u = H(s)y` (positive feedback) the
critical eigenvalue moves, to first order, by

.. math::
    \\Delta\\lambda = R_i\\,H(\\lambda_i)

(:math:`R_i` from eq. 2.25).  The compensation angle :math:`\\varphi = 180^\\circ - \\arg R_i -
\\arg W(j\\omega_i)` (W the washout, times the optional fixed roll-off
:math:`1/(1 + s/\\omega_c)` that makes the controller strictly proper) makes
:math:`\\Delta\\lambda` point straight left; the sign of K
is chosen so that :math:`\\varphi \\in [0, 180^\\circ)` is a phase *lead*, split into
:math:`m = \\lceil\\varphi/60^\\circ\\rceil` equal stages with

.. math::
    \\alpha = \\frac{1-\\sin(\\varphi/m)}{1+\\sin(\\varphi/m)},\\quad
    T_1 = \\frac{1}{\\omega_i\\sqrt\\alpha},\\quad T_2 = \\alpha T_1

(Kundur, *Power System Stability and Control*, sec. 17.3; Rogers, *Power System Oscillations*,
ch. 8).  The gain starts from :math:`|K| = |\\Delta\\sigma| / |R_i H_1(j\\omega_i)|` for the shift of
the real part that gives the target damping at the same frequency, then is corrected by secant
steps on the damping of the mode in the *full* closed loop (eigenvalues, never the estimate).
"""
from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass

import numpy as np

from analysis.control.closed_loop import closed_loop_linear
from analysis.control.spec import CONVENTIONAL_TW, LOOP
from analysis.smallsignal.modal import modal_analysis
from analysis.smallsignal.signals import rank_signals
from analysis.steady.devices import svc_input
from analysis.steady.operating_point import OperatingPoint
from cases.errors import BadInputError, NumericalFailure
from optim.controller import Controller
from optim.plant import lowpass, series

__all__ = ["LeadLagSDC", "residue_angle_design", "tune_conventional_sdc"]

log = logging.getLogger(__name__)


@dataclass
class LeadLagSDC:
    """Parameters of :math:`H(s)` (times in s, gain in pu V_sup per pu of the signal); ``svc`` is
    the label of the SVC it drives (its output is ``<svc>.Vsup``; :meth:`controller` needs it),
    ``limits`` the V_sup limits (default :data:`analysis.control.spec.LOOP`'s); ``rolloff_hz``
    an optional fixed first-order low-pass :math:`1/(1 + s/\\omega_c)` after the lead-lags (None:
    none, the thesis's structure; the loop that runs wants one, docs/validation.md section 2)."""

    signal: str
    K: float
    Tw: float
    T1: float
    T2: float
    stages: int
    svc: str | None = None
    limits: tuple[float, float] = LOOP.vsup_limits
    rolloff_hz: float | None = None

    def response(self, s: complex) -> complex:
        """:math:`H(s)` at the complex frequency ``s`` (1/s)."""
        h = self.K * (s * self.Tw / (1 + s * self.Tw)) * ((1 + s * self.T1) / (1 + s * self.T2)) ** self.stages
        return h if self.rolloff_hz is None else h / (1 + s / (2 * math.pi * self.rolloff_hz))

    def controller(self) -> Controller:
        """State space (washout then ``stages`` lead-lags), ``optim`` sign convention u = H y."""
        if not self.svc:
            raise BadInputError(f"lead-lag SDC on {self.signal}: no svc named (the device whose V_sup it drives)")
        n = 1 + self.stages
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        # washout x0: Tw x0' = y - x0, out0 = y - x0 ; lead-lag k: T2 xk' = in_k - xk,
        # out_k = r in_k + (1 - r) xk with r = T1/T2.  in_k is an affine map of the states and y.
        r = self.T1 / self.T2
        A[0, 0], B[0, 0] = -1 / self.Tw, 1 / self.Tw
        c_in, d_in = np.zeros(n), 1.0                 # signal entering stage k: c_in x + d_in y
        c_in[0], d_in = -1.0, 1.0                     # washout output y - x0
        for k in range(1, n):
            A[k] += c_in / self.T2
            A[k, k] -= 1 / self.T2
            B[k, 0] = d_in / self.T2
            c_out = r * c_in
            c_out[k] += 1 - r
            c_in, d_in = c_out, r * d_in
        K = Controller(A, B, self.K * c_in.reshape(1, n), [[self.K * d_in]], [self.signal],
                       [f"{self.svc}.Vsup"], notes=f"conventional lead-lag SDC: {self}")
        if self.rolloff_hz is None:
            return K
        c = Controller.from_plant(series(K.as_plant(), lowpass(self.rolloff_hz)))
        return Controller(c.A, c.B, c.C, c.D, K.input_names, K.output_names, K.notes)


def residue_angle_design(residue: complex, lam: complex, zeta_target: float, Tw: float = CONVENTIONAL_TW,
                         signal: str = "y", max_stage_deg: float = 60.0, compensation: str = "lead",
                         svc: str | None = None, rolloff_hz: float | None = None) -> LeadLagSDC:
    """Lead-lag stages and first gain from the residue (module docstring); ``rolloff_hz``: the
    fixed low-pass of :class:`LeadLagSDC`, whose phase lag the stages compensate too.

    ``compensation="lead"`` picks the sign of K that needs a phase lead in [0, 180) deg;
    ``"lag"`` the other sign, a phase lag in (-180, 0] deg (same stage formulas with
    :math:`\varphi < 0`, giving :math:`T_2 > T_1` and a small high-frequency gain).
    """
    if compensation not in ("lead", "lag"):
        raise BadInputError(f"compensation = {compensation!r}, must be 'lead' or 'lag'")
    if not 0 < zeta_target < 1:
        raise BadInputError(f"zeta_target = {zeta_target}, must lie in (0, 1)")
    w = lam.imag
    if w <= 0:
        raise BadInputError(f"eigenvalue {lam} is not oscillatory (need Im > 0)")
    wash = 1j * w * Tw / (1 + 1j * w * Tw)
    if rolloff_hz is not None:
        if not (math.isfinite(rolloff_hz) and rolloff_hz > 0):
            raise BadInputError(f"rolloff_hz = {rolloff_hz}, must be a finite number > 0 Hz (or None)")
        wash = wash / (1 + 1j * w / (2 * math.pi * rolloff_hz))
    phi = math.pi - np.angle(residue) - np.angle(wash)
    phi = (phi + math.pi) % (2 * math.pi) - math.pi        # (-180, 180]
    sign = 1.0
    if phi < 0:                                            # K < 0 adds 180 deg: lead instead of lag
        phi, sign = phi + math.pi, -1.0
    if compensation == "lag":
        phi, sign = phi - math.pi, -sign
    m = max(1, math.ceil(abs(math.degrees(phi)) / max_stage_deg - 1e-9))
    s_ = math.sin(phi / m)
    alpha = (1 - s_) / (1 + s_)
    T1 = 1 / (w * math.sqrt(alpha))
    T2 = alpha * T1
    sdc = LeadLagSDC(signal, 1.0, Tw, T1, T2, m, svc, rolloff_hz=rolloff_hz)
    sigma_t = -zeta_target * w / math.sqrt(1 - zeta_target ** 2)
    shift = sigma_t - lam.real
    gain = abs(shift) / abs(residue * sdc.response(1j * w)) if shift < 0 else 0.0
    sdc.K = sign * gain
    return sdc


def _mode_near(res, lam0: complex):
    return min(res.modes, key=lambda m: abs(m.eigenvalue - lam0))


def tune_conventional_sdc(op: OperatingPoint, zeta_target: float = 0.2, signal: str | None = None,
                          Tw: float = CONVENTIONAL_TW, max_iter: int = 8, tol: float = 2e-3,
                          compensation: str = "auto", svc: str | None = None,
                          accept_best: bool = False, mode_hz: float | None = None,
                          harm: float | None = None, rolloff_hz: float | None = None) -> tuple[LeadLagSDC, dict]:
    """Residue-angle design on ``signal`` (default: the best local candidate), gain corrected on
    the full closed loop until the critical mode's damping is within ``tol`` of the target.
    ``svc``: label of the SVC driven (default: the case's only one).

    Returns ``(sdc, report)``; ``report`` holds the open- and closed-loop critical eigenvalue, the
    least damping over all closed-loop modes and the iteration history.  Raises ArithmeticError
    when the closed loop is unstable at the final gain.

    ``compensation="auto"`` tries a lead design, then a lag design, and keeps the first one that
    reaches the target with a stable closed loop (a large lead raises the high-frequency gain and
    can destabilize the fast SVC voltage loop).

    ``accept_best=True``: when no design reaches the target, return the stable design of the
    highest critical-mode damping found instead of raising, with ``report["target_reached"]``
    false (a study that must go on, e.g. ``factsdse demo``, reports the shortfall).

    ``mode_hz``: the critical mode is the oscillatory mode nearest this frequency instead of the
    least-damped inter-area mode of the thesis's band (an imported grid's critical mode may lie
    elsewhere; :func:`analysis.smallsignal.signals.find_critical_mode`).

    ``harm``: a gain is accepted only when, besides a stable closed loop, every other
    electromechanical mode keeps its open-loop damping (nearest open-loop eigenvalue) less at most
    ``harm`` (points of 1; e.g. 0.005): without it a design that misses its target ends at the
    gain where some other mode reaches zero damping, which the next operating point turns
    unstable.  None: stability alone (the default).

    ``rolloff_hz``: a fixed first-order low-pass after the lead-lags (:class:`LeadLagSDC`),
    compensated in the stages and present in every closed loop of the tuning.
    """
    if harm is not None and not (math.isfinite(harm) and 0 <= harm < 1):
        raise BadInputError(f"harm = {harm!r}, must be a damping loss in [0, 1) (points of 1, e.g. 0.005) or None")
    input_name = svc_input(op, svc)
    rk = rank_signals(op, mode_hz, input_name=input_name)
    if signal is not None and signal not in {c.name for c in rk.candidates}:
        # a signal outside the default candidates (e.g. the thesis's th93+th110-th137-th140)
        from analysis.control.closed_loop import signal_from_name
        sig = signal_from_name(op.case, signal, op.system)
        buses = tuple(int(b) for b in re.findall(r"\d+", signal))
        rk = rank_signals(op, mode_hz, input_name=input_name,
                          extra=[(sig, "angle" if "th" in signal else "current", buses)])
    cand = rk.best(local=True, kind="current") if signal is None else rk.get(signal)
    kinds = ("lead", "lag") if compensation == "auto" else (compensation,)
    errors, fallbacks = [], []
    for kind in kinds:
        try:
            return _tune(op, rk, cand, zeta_target, Tw, max_iter, tol, kind, harm, rolloff_hz)
        except _TargetMissed as exc:
            errors.append(f"{kind}: {exc}")
            fallbacks.append(exc.best)
        except ArithmeticError as exc:
            errors.append(f"{kind}: {exc}")
    if accept_best and fallbacks:
        sdc, report = max(fallbacks, key=lambda b: b[1]["closed_loop_damping"])
        report["target_missed"] = "; ".join(errors)
        log.warning("conventional SDC: target %.3f not reached, best stable design kept (%.4f): %s",
                    zeta_target, report["closed_loop_damping"], report["target_missed"])
        return sdc, report
    raise NumericalFailure("conventional SDC: no design reached the target; " + "; ".join(errors))


class _TargetMissed(NumericalFailure):
    """A stable design was found but its damping misses the target; ``best`` = (sdc, report)."""

    def __init__(self, message: str, best):
        super().__init__(message)
        self.best = best


def _worst_harm(res, open_em, mode) -> float:
    """Largest damping loss of a closed-loop electromechanical mode other than ``mode`` against
    the nearest open-loop electromechanical eigenvalue (``open_em``: (eigenvalues, dampings))."""
    lam_o, z_o = open_em
    worst = 0.0
    for m in res.electromechanical():
        if m is mode or abs(m.eigenvalue - mode.eigenvalue) < 1e-9:
            continue
        j = int(np.argmin(np.abs(lam_o - m.eigenvalue)))
        worst = max(worst, z_o[j] - m.damping)
    return worst


def _tune(op, rk, cand, zeta_target, Tw, max_iter, tol, kind, harm=None, rolloff_hz=None):
    lam0 = rk.mode.eigenvalue
    sdc = residue_angle_design(cand.residue, lam0, zeta_target, Tw, cand.name, compensation=kind,
                               svc=rk.input_name.partition(".")[0], rolloff_hz=rolloff_hz)
    hist = []
    K_est = sdc.K
    open_em = None
    if harm is not None:        # the reference: the same loop at zero gain (the open loop)
        sdc.K = 0.0
        em0 = modal_analysis(closed_loop_linear(op, sdc.controller(), delay_s=0.0)).electromechanical()
        open_em = (np.array([m.eigenvalue for m in em0]), np.array([m.damping for m in em0]))
        sdc.K = K_est

    def evaluate(K, lam_prev):
        sdc.K = K
        res = modal_analysis(closed_loop_linear(op, sdc.controller(), delay_s=0.0))
        mode = _mode_near(res, lam_prev)
        stable = res.eigenvalues.real.max() <= 1e-6
        if stable and open_em is not None:
            stable = _worst_harm(res, open_em, mode) <= harm
        hist.append((K, mode.damping, mode.freq_hz, stable))
        return mode, res, stable

    # continuation in the gain (mode tracked from the previous eigenvalue), then bisection
    lam_prev, lo, hi, best = lam0, 0.0, None, None
    for frac in (0.125, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0):
        mode, res, stable = evaluate(frac * K_est, lam_prev)
        if not stable:
            hi = frac * K_est
            break
        lam_prev, best = mode.eigenvalue, (frac * K_est, mode, res)
        if mode.damping >= zeta_target:
            hi = frac * K_est
            break
        lo = frac * K_est
    if hi is None:
        raise NumericalFailure(f"{kind} design: damping only {best[1].damping:.4f} at 8x the "
                               f"estimated gain, target {zeta_target}")
    for _ in range(max_iter):
        mid = 0.5 * (lo + hi)
        mode, res, stable = evaluate(mid, lam_prev)
        if stable and abs(mode.damping - zeta_target) < tol:
            best = (mid, mode, res)
            break
        if stable and mode.damping < zeta_target:
            lo, lam_prev, best = mid, mode.eigenvalue, (mid, mode, res)
        else:
            hi = mid
    if best is None:
        raise NumericalFailure(f"{kind} design: closed loop unstable at every gain tried")
    K1, m1, res = best
    sdc.K = K1
    report = {"signal": cand.name, "compensation": kind, "residue": cand.residue, "open_loop": lam0,
              "open_loop_damping": rk.mode.damping, "closed_loop": m1.eigenvalue,
              "closed_loop_damping": m1.damping, "closed_loop_freq_hz": m1.freq_hz,
              "min_em_damping": min(m.damping for m in res.electromechanical()),
              "history": hist, "target": zeta_target,
              "target_reached": bool(abs(m1.damping - zeta_target) <= 5 * tol)}
    if not report["target_reached"]:
        raise _TargetMissed(f"{kind} design: best stable damping {m1.damping:.4f}, target {zeta_target}",
                            (sdc, report))
    return sdc, report
