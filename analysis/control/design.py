"""Robust two-input single-output (TISO) damping controller for the SVC (thesis sec. 2.6, ch. 4).

Pipeline (:func:`design_tiso`; every default in :data:`analysis.control.spec.DESIGN`):

1. **Plants** (:func:`design_plants`). At each operating point the full linearization
   ``V_sup -> [y_r, y_l]`` (:func:`analysis.control.closed_loop.measured_plant`) with the remote
   (wide-area) measurement :math:`y_r` behind the transport delay as a Pade approximant of order
   ``pade_order`` and, on V_sup, the sampled implementation's zero-order hold plus computation
   delay as a 2nd-order Pade of :math:`T_s(c + 1/2)`; plus the same plant with :math:`y_r = 0`
   (communication lost).
2. **Reduction** (:func:`_residue_modal_reduction`). The rigid-body angle mode
   (:math:`\\lambda = 0`, invisible in currents and in angle differences) is split off and dropped
   after checking its gain is negligible.  Of the rest, the modes in 0.2-0.5 Hz whose residue
   (any channel) is at least ``residue_fraction`` of the largest there are kept exactly; the
   remainder is replaced by a strictly proper fit with fixed real poles at 1 and 30 1/s
   (:func:`_remainder_fit`: one least-squares solve for its residues over 0.02-10 Hz), so the
   pole region binds only the modes the controller can move.  The H-inf error and the peak
   error over 0.1-2 Hz are reported.
3. **Synthesis.** ``optim.fixed_order.fixed_order_synthesis``: one controller of fixed order for
   all plants, every closed-loop pole of every reduced plant in the region
   :math:`\\zeta \\ge \\zeta_{min}`, :math:`\\mathrm{Re}\\,s \\le -\\alpha` (``zeta``, or ``zeta_lost``
   for the plants that lost the remote signal; one Lyapunov certificate per plant), then H-inf
   steps on the input-disturbance channel (:func:`performance_weights`).  The start is the
   residue-angle lead-lags on the local and the remote signal (:func:`initial_tiso`; when their
   damping targets ``sdc_zeta``/``remote_zeta`` are out of reach, the best stable lead-lag, with
   ``target_reached`` false in the report's ``initial``), balanced-truncated to ``controller_order``;
   the roll-off low-pass and the washout :math:`sT_w/(1+sT_w)` are fixed blocks in front of the
   SVC input (``with_output_filter``).  The result is then
   balanced-truncated to the lowest order that keeps every design plant's poles in its region
   (:func:`reduce_controller`).
4. **Verification, never trusting the solver.** (b) eigenvalues of the closed loop of the *full,
   unreduced* model (:func:`verify_controller`) at every operating point, with and without the
   remote signal; (a) the exact sampled loop (:func:`verify_sampled_rows`), whose critical-mode
   damping must agree with (b) within 2 points; (c) with ``nonlinear``, the co-simulated loop
   (:func:`verify_nonlinear_rows`).  Any failure raises ``SynthesisError``.

The written controller is ``series(K, roll-off, washout)`` with the ``factsdse`` block naming the
remote input, the delay, the Pade order, the frame and computation delay and the V_sup limits.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from analysis.control.closed_loop import closed_loop_model, hold_and_compute_delay, measured_plant, save_controller
from analysis.control.conventional_sdc import LeadLagSDC, tune_conventional_sdc
from analysis.control.spec import DESIGN, LOOP, RESIDUE_DESIGN
from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.modal import modal_analysis
from analysis.smallsignal.signals import find_critical_mode, mode_mac, rank_signals
from analysis.steady.devices import device_bus, svc_input
from analysis.steady.operating_point import operating_point
from optim.controller import Controller
from optim.fixed_order import fixed_order_synthesis, with_output_filter
from optim.lmi import PoleRegion, SynthesisError
from optim.plant import (
    Plant,
    frequency_response,
    input_disturbance_plant,
    lowpass,
    pade,
    select,
    series,
    washout,
    zero_channels,
)
from optim.reduction import additive_split, balanced_reduction
from optim.refine import EffortWeight, ModeTargets, pad_controller, refine_controller
from optim.threads import one_blas_thread

__all__ = ["DesignResult", "design_plants", "initial_tiso", "design_tiso", "verify_controller"]

log = logging.getLogger(__name__)


@dataclass
class DesignResult:
    controller: Controller                    # series(K, washout), inputs [remote, local]
    core: Controller                          # K without the washout
    signals: tuple[str, str]
    verification: list[dict]                  # per (op, remote_lost)
    reduction: list[dict]
    synthesis: dict
    timing: dict
    notes: list[str] = field(default_factory=list)


def _drop_rigid_mode(P: Plant, label: str) -> Plant:
    G0, G = additive_split(P, lambda lam: abs(lam) < 1e-6)
    if G0.n_states:
        gain = np.linalg.norm(G0.C) * np.linalg.norm(G0.B)
        scale = max(np.linalg.norm(G.C) * np.linalg.norm(G.B), 1e-12)
        if gain > 1e-6 * scale:
            raise ArithmeticError(f"{label}: the lambda = 0 mode is visible in the measurements "
                                  f"(|C0||B0| = {gain:.3g}); cannot drop it")
    return G


REMAINDER_POLES = (1.0, 30.0)    # 1/s, real poles of the remainder fit (two: the LMI size grows fast)


def _remainder_fit(G2: Plant, poles=REMAINDER_POLES, fit_hz=(0.02, 10.0), n_freq: int = 300) -> Plant:
    """Strictly proper rational fit :math:`\\sum_k R_k / (s + a_k)` of the discarded part ``G2``
    with fixed real poles ``a_k`` (one linear least-squares solve for the residues ``R_k``, the
    first step of vector fitting, Gustavsen & Semlyen, IEEE Trans. Power Delivery 14(3), 1999).

    Real poles stay well damped under feedback, so the pole region imposed on the design
    plant binds only the kept modes; unlike a static gain the fit follows the fast SVC path
    up to ``fit_hz[1]``, where a high-gain controller would otherwise exploit a model error.
    """
    f = np.geomspace(*fit_hz, n_freq)
    H = frequency_response(G2, f)                     # (n_freq, p, m)
    s = 2j * np.pi * f
    basis = 1.0 / (s[:, None] + np.asarray(poles)[None, :])            # (n_freq, k)
    M = np.vstack([basis.real, basis.imag])
    p, m = H.shape[1], H.shape[2]
    R = np.zeros((len(poles), p, m))
    for i in range(p):
        for j in range(m):
            rhs = np.concatenate([H[:, i, j].real, H[:, i, j].imag])
            R[:, i, j] = np.linalg.lstsq(M, rhs, rcond=None)[0]
    k = len(poles)
    A = np.kron(np.diag(-np.asarray(poles, dtype=float)), np.eye(m))
    B = np.kron(np.ones((k, 1)), np.eye(m))
    C = np.hstack([R[q] for q in range(k)])
    return Plant(A, B, C, np.zeros((p, m)), G2.input_names, G2.output_names)


#: The band whose modes the design plants keep exactly (the thesis's critical band, ieee50).
KEEP_HZ = (0.2, 0.5)


def keep_band(mode_hz: float | None) -> tuple[float, float]:
    """The exactly kept band of the design plants: :data:`KEEP_HZ`, or a factor 1.6 either side of
    ``mode_hz`` when the critical mode is given by frequency (an imported grid's critical mode)."""
    return KEEP_HZ if mode_hz is None else (mode_hz / 1.6, mode_hz * 1.6)


def _residue_modal_reduction(G: Plant, fraction: float, band_hz=(0.1, 2.0), keep_hz=KEEP_HZ):
    """Keep exactly the modes in ``keep_hz`` (the critical band, where the SVC acts) whose
    residue (any channel) is at least ``fraction`` of the largest there; the rest is replaced
    by the fixed-real-pole fit :func:`_remainder_fit`.  Errors reported over ``band_hz``."""
    from optim.norms import hinf_norm, peak_gain
    from optim.reduction import ReductionResult, _sum
    lam, V = np.linalg.eig(G.A)
    W = np.linalg.inv(V)
    r = np.array([np.linalg.norm(np.outer(G.C @ V[:, i], W[i] @ G.B)) for i in range(len(lam))])
    f = np.abs(lam.imag) / (2 * np.pi)
    inband = (f >= keep_hz[0]) & (f <= keep_hz[1])
    if not inband.any():
        raise ArithmeticError(f"design plant reduction: no mode of the plant in {keep_hz[0]:.3g}-{keep_hz[1]:.3g} Hz "
                              f"(the critical band; give --mode-hz near the critical mode)")
    keep = inband & (r >= fraction * r[inband].max())
    kept = lam[keep]
    G1, G2 = additive_split(G, lambda z: bool(np.min(np.abs(kept - z)) < 1e-8 * max(1, abs(z))))
    G2r = _remainder_fit(G2)
    Gr = _sum(G1, G2r)
    Gr = Plant(Gr.A, Gr.B, Gr.C, Gr.D, G.input_names, G.output_names)
    E = _sum(G2, Plant(G2r.A, G2r.B, -G2r.C, -G2r.D))
    err, ferr = hinf_norm(E)
    band = peak_gain(E, band_hz)[0]
    return ReductionResult(Gr, G1.n_states, np.zeros(0), float("nan"), err, ferr, band, band_hz,
                           f"critical-band modes (residue >= {fraction} of max) + fixed-pole remainder fit")


def design_plants(case, ops_mw, signals, remote, *, delay_s=LOOP.delay_s, pade_order=LOOP.pade_order,
                  residue_fraction=DESIGN.residue_fraction, input_delay_s=0.0, input_name: str | None = None,
                  keep_hz=None):
    """``(plants, full_info)``: reduced plants (both signals, then remote lost, per op);
    ``input_name``: the SVC's ``<svc>.Vsup`` (default: the case's only SVC); ``keep_hz``: the
    band whose modes the reduction keeps exactly (default :data:`KEEP_HZ`; :func:`keep_band`).

    Reduction (:func:`_residue_modal_reduction`): the in-band modes whose residue is at least
    ``residue_fraction`` of the largest (the modes the SVC can act on) are kept exactly; the
    rest is replaced by a rational fit with fixed real poles (:func:`_remainder_fit`), so the
    pole region binds only the modes the controller can move; the full model checks the rest.
    """
    plants, info = [], []
    for mw in ops_mw:
        log.info("design plants: linearizing and reducing at 2x%g MW", mw)
        op = operating_point(case, mw)
        P, _ = measured_plant(op, list(signals), [remote], delay_s=delay_s, pade_order=pade_order,
                              input_delay_s=input_delay_s, input_name=input_name)
        G = _drop_rigid_mode(P, op.label)
        red = _residue_modal_reduction(G, residue_fraction, keep_hz=keep_hz or KEEP_HZ)
        info.append({"op_mw": mw, "full_order": P.n_states, "reduced_order": red.plant.n_states,
                     "hinf_error": red.hinf_error, "hinf_error_freq_hz": red.hinf_error_freq_hz,
                     "band_error_0.1_2Hz": red.band_error,
                     "hinf_full": float(np.max(np.abs(_peak(G))))})
        plants.append((mw, False, red.plant))
        plants.append((mw, True, zero_channels(red.plant, outputs=[remote])))
    return plants, info


def performance_weights(plants: list[Plant], band_hz=(0.1, 2.0)) -> np.ndarray:
    """Output weights of the mixed-sensitivity channel: the reciprocal of each measurement's
    largest open-loop peak gain over ``band_hz`` among ``plants``, so every weighted output
    starts at a peak of at most 1 and the H-inf bound reads as a relative peak."""
    from optim.norms import peak_gain
    peaks = np.max([[peak_gain(select(p, outputs=[name]), band_hz)[0] for name in p.output_names]
                    for p in plants], axis=0)
    if np.any(peaks <= 0):
        raise ArithmeticError(f"performance weights: measurement with zero gain (peaks {peaks})")
    return 1.0 / peaks


def _peak(G: Plant):
    from optim.norms import peak_gain
    return peak_gain(G, (0.1, 2.0))[0]


def _lead_lags(sdc: LeadLagSDC) -> Controller:
    """The lead-lag stages of an SDC without its washout (the design adds one washout)."""
    k = LeadLagSDC(sdc.signal, sdc.K, 1e30, sdc.T1, sdc.T2, sdc.stages, sdc.svc).controller()
    return Controller(k.A[1:, 1:], k.B[1:], k.C[:, 1:], k.D, k.input_names, k.output_names)


def initial_tiso(sdc: LeadLagSDC, remote: str, remote_sdc: LeadLagSDC | None = None) -> Controller:
    r"""TISO start: the local SDC's lead-lags in parallel with a remote one (or zero remote gain).

    :math:`K_0(s) = [K_r(s)\;\; K_l(s)]` acting on ``[remote, local]``; both without washout.
    """
    kl = _lead_lags(sdc)
    if remote_sdc is None:
        B2 = np.hstack([np.zeros_like(kl.B), kl.B])
        D2 = np.hstack([np.zeros_like(kl.D), kl.D])
        return Controller(kl.A, B2, kl.C, D2, [remote, sdc.signal], [f"{sdc.svc}.Vsup"], notes="TISO start")
    kr = _lead_lags(remote_sdc)
    nr, nl = kr.A.shape[0], kl.A.shape[0]
    A = np.block([[kr.A, np.zeros((nr, nl))], [np.zeros((nl, nr)), kl.A]])
    B = np.block([[kr.B, np.zeros((nr, 1))], [np.zeros((nl, 1)), kl.B]])
    C = np.hstack([kr.C, kl.C])
    D = np.hstack([kr.D, kl.D])
    return Controller(A, B, C, D, [remote, sdc.signal], [f"{sdc.svc}.Vsup"],
                      notes="TISO start: residue-angle lead-lags on the remote and the local signal")


def track_eigenvalue(P: Plant, K: Controller, lam0: complex, max_halvings: int = 12) -> complex:
    """Root-locus continuation of the open-loop eigenvalue ``lam0`` of ``P`` as the loop gain
    goes from 0 to 1 (``u = alpha K y``): the closed-loop eigenvalue that *is* that mode.

    Steps are halved while the nearest eigenvalue is not clearly nearer than the second
    nearest (ratio < 0.5), so branches that pass close to each other are not swapped.
    Raises ``ArithmeticError`` when the locus cannot be followed unambiguously.
    """
    from optim.controller import closed_loop

    def eigs(alpha):
        Ka = Controller(K.A, K.B, alpha * K.C, alpha * K.D, K.input_names, K.output_names)
        return closed_loop(P, Ka)[1]

    e0 = eigs(0.0)
    lam = e0[np.argmin(np.abs(e0 - lam0))]
    alpha, step = 0.0, 0.05
    while alpha < 1.0:
        for _ in range(max_halvings):
            a1 = min(1.0, alpha + step)
            e = eigs(a1)
            d = np.sort(np.abs(e - lam))
            if d[0] <= 0.5 * d[1] or d[1] < 1e-9:
                break
            step *= 0.5
        else:
            raise ArithmeticError(f"root locus of the mode at {lam0:.4g} ambiguous at gain {alpha:.4g}")
        lam = e[np.argmin(np.abs(e - lam))]
        alpha = a1
        step = min(2 * step, 0.05)
    return complex(lam)


def closed_loop_critical(op, K: Controller, remote: list[str], remote_lost: bool, res, open_crit,
                         delay_s=LOOP.delay_s, pade_order=LOOP.pade_order, plant: Plant | None = None,
                         input_delay_s: float = 0.0):
    """The closed-loop mode (of the modal result ``res``) that the open-loop critical mode
    ``open_crit`` becomes under ``K``, followed along the root locus (``plant``: the measured
    plant of ``op`` when the caller has it already)."""
    P = plant if plant is not None else measured_plant(
        op, list(K.input_names), list(remote), delay_s=delay_s, pade_order=pade_order,
        remote_lost=remote_lost, input_name=K.output_names[0], input_delay_s=input_delay_s)[0]
    lam = track_eigenvalue(P, K, open_crit.eigenvalue)
    return min(res.modes, key=lambda m: abs(m.eigenvalue - lam))


def verify_controller(case, ops_mw, K: Controller, remote: str, delay_s=LOOP.delay_s, pade_order=LOOP.pade_order,
                      input_delay_s: float = 0.0, mode_hz: float | None = None):
    """Full-model closed-loop figures at every op, with and without the remote signal.

    The critical mode is the open-loop one followed along the root locus
    (:func:`track_eigenvalue`); ``critical_mac`` is the shape agreement (machine speeds)
    of the mode it arrives at with the open-loop critical mode (``mode_hz``: the mode nearest
    that frequency, :func:`analysis.smallsignal.signals.find_critical_mode`).
    """
    rows = []
    for mw in ops_mw:
        op = operating_point(case, mw)
        open_crit = find_critical_mode(modal_analysis(linearize(op)), mode_hz)
        for lost in (False, True):
            log.info("verification on the full model: 2x%g MW, %s", mw,
                     "remote signal lost" if lost else "both signals")
            P, _ = measured_plant(op, list(K.input_names), [remote], delay_s=delay_s, pade_order=pade_order,
                                  remote_lost=lost, input_name=K.output_names[0], input_delay_s=input_delay_s)
            svc = K.output_names[0].split(".")[0]
            res = modal_analysis(closed_loop_model(P, K, svc, f"{op.label} closed loop", {},
                                                   machine_ports=op.system.machine_ports()))
            crit = closed_loop_critical(op, K, [remote], lost, res, open_crit, plant=P)
            em = res.electromechanical()
            ia = [m for m in em if m.kind == "inter-area"]
            rows.append({"op_mw": mw, "remote_lost": lost, "max_real": float(res.eigenvalues.real.max()),
                         "critical_damping": crit.damping, "critical_freq_hz": crit.freq_hz,
                         "critical_mac": float(mode_mac(open_crit, crit)),
                         "open_loop_damping": open_crit.damping, "open_loop_freq_hz": open_crit.freq_hz,
                         "min_inter_area_damping": min(m.damping for m in ia) if ia else float("nan"),
                         "min_inter_area_freq_hz": min(ia, key=lambda m: m.damping).freq_hz if ia else float("nan"),
                         "min_em_damping": min(m.damping for m in em),
                         "min_em_freq_hz": min(em, key=lambda m: m.damping).freq_hz})
    return rows


def _signals_and_local_sdc(case, ops_mw, remote, local, sdc_zeta, Tw, svc=None, mode_hz=None):
    """Middle operating point, remote / local signals (best currents unless given; the local one
    measured by the SVC-bus PMU) and the conventional SDC on the local signal at the heaviest point."""
    op_mid = operating_point(case, ops_mw[len(ops_mw) // 2])
    rk = rank_signals(op_mid, mode_hz, input_name=svc_input(op_mid, svc))
    remote = remote or rk.best(local=False, kind="current").name
    svc_bus = device_bus(op_mid, rk.input_name.partition(".")[0])
    # the local signal is an active power flow at the SVC bus: the current magnitudes there
    # rectify the SVC's own reactive action (docs/design.md, section 4)
    local = local or rk.best(local=True, kind="power", measured_at=svc_bus).name
    # only the start of the TISO: when ``sdc_zeta`` is out of reach (e.g. ieee50-thesis, whose
    # critical mode is unstable at the heaviest point) the best stable lead-lag is the start, and
    # ``sdc_rep["target_reached"]`` false says so in the design's report
    sdc, sdc_rep = tune_conventional_sdc(operating_point(case, max(ops_mw)), sdc_zeta, signal=local, Tw=Tw,
                                         svc=rk.input_name.partition(".")[0], accept_best=True, mode_hz=mode_hz)
    return op_mid, remote, local, sdc, sdc_rep


def _start_report(rep: dict) -> dict:
    """What the design report keeps of a lead-lag start's tuning (target reached or the best kept)."""
    return {"target": rep.get("target"), "target_reached": bool(rep.get("target_reached", True)),
            "closed_loop_damping": rep.get("closed_loop_damping"), "target_missed": rep.get("target_missed")}


def _unstable(ver: list[dict]) -> list[dict]:
    return [v for v in ver if v["max_real"] > 1e-6]


@one_blas_thread
def design_tiso(case, ops_mw, zeta=DESIGN.zeta, *, remote=None, local=None,
                Tw=DESIGN.Tw, delay_s=DESIGN.loop.delay_s, pade_order=DESIGN.loop.pade_order,
                sdc_zeta=DESIGN.sdc_zeta, out=None, max_iter=DESIGN.max_iter,
                residue_fraction=DESIGN.residue_fraction, zeta_lost: float | None = DESIGN.zeta_lost,
                max_iter_region=DESIGN.max_iter_region, warm_start: bool = False,
                remote_zeta: float | None = DESIGN.remote_zeta,
                performance: bool = True, u_weight: float = 0.3, controller_order: int = 4,
                alpha: float = DESIGN.alpha, ts: float = DESIGN.loop.ts,
                compute_frames: int = DESIGN.loop.compute_frames, rolloff_hz: float | None = DESIGN.rolloff_hz,
                nonlinear: bool = True, vsup_limits=DESIGN.loop.vsup_limits, svc: str | None = None,
                mode_hz: float | None = None, refine: bool = True, hold_ops_mw=(),
                hold_zeta: float = 0.03) -> DesignResult:
    """The whole pipeline of the module docstring at the operating points ``ops_mw`` (MW per swept
    machine); raises ``SynthesisError`` (with the failed constraint family in the message) or
    ``ArithmeticError``, never returns an unverified controller.  Defaults and their reasons:
    :class:`analysis.control.spec.DesignSpec`.  ``svc``: label of the SVC driven (default: the
    case's only one, :func:`analysis.steady.devices.the_svc`).  ``mode_hz``: the critical mode is
    the oscillatory mode nearest this frequency (default: the least-damped inter-area mode of
    :data:`analysis.smallsignal.signals.CRITICAL_BAND_HZ`, the thesis's band).

    Pole region of every design plant: damping cone ``zeta`` (``zeta_lost`` for the plants that
    lost the remote signal; None: ``min(zeta, ZETA_LOST_MAX)``) and the half-plane shift
    Re s <= -``alpha`` (1/s).

    The plants describe the loop that runs (docs/design.md section 4): ZOH and ``compute_frames``
    frames of computation delay at the frame ``ts`` on V_sup, the remote delay as a Pade of order
    ``pade_order``, a fixed ``rolloff_hz`` low-pass in series with the washout; the result is
    checked on the sampled loop and, with ``nonlinear``, in the co-simulation.

    ``refine``: when the LMI result misses its targets on the *full* model (:func:`_misses`), or
    the LMI fails, refine it (or the lead-lag start) on the full-order plants
    (:func:`refine_on_full_model`); False keeps the LMI result alone (and its failures).
    ``hold_ops_mw``: further operating points the refinement must keep stable, every mode of
    the band at ``hold_zeta`` at least, both signals and remote lost (not design points: the
    verification and the damping claims are at ``ops_mw``)."""
    t0 = time.perf_counter()
    log.info("design: signal ranking and the conventional SDC on the local signal")
    op_mid, remote, local, sdc, sdc_rep = _signals_and_local_sdc(case, ops_mw, remote, local, sdc_zeta, Tw, svc,
                                                                 mode_hz)
    t1 = time.perf_counter()
    # the sampled implementation: zero-order hold (half a frame) + the computation delay
    input_delay_s = hold_and_compute_delay(ts, compute_frames)
    plants, red_info = design_plants(case, ops_mw, (remote, local), remote, delay_s=delay_s,
                                     pade_order=pade_order, residue_fraction=residue_fraction,
                                     input_delay_s=input_delay_s, input_name=f"{sdc.svc}.Vsup",
                                     keep_hz=keep_band(mode_hz))
    t2 = time.perf_counter()
    # fixed blocks in front of V_sup: the washout and the roll-off (strictly proper controller)
    wash = washout(Tw) if rolloff_hz is None else series(lowpass(rolloff_hz), washout(Tw))
    y_weights = performance_weights([p for _, lost, p in plants if not lost])
    design = [with_output_filter(input_disturbance_plant(p, y_weights, u_weight), wash, 1)
              for _, _, p in plants]
    remote_sdc = None
    if remote_zeta is not None:
        # the wide-area path: a residue-angle lead-lag on the remote signal at the middle point
        remote_sdc, r_rep = tune_conventional_sdc(op_mid, remote_zeta, signal=remote, Tw=Tw, svc=sdc.svc,
                                                  accept_best=True, mode_hz=mode_hz)
    for what, rep_ in (("local", sdc_rep), ("remote", r_rep if remote_sdc is not None else None)):
        if rep_ is not None and not rep_.get("target_reached", True):
            log.warning("design: the %s lead-lag start misses its target (best stable kept, damping %.4f): %s",
                        what, rep_["closed_loop_damping"], rep_.get("target_missed"))
    K0 = initial_tiso(sdc, remote, remote_sdc)
    if controller_order < K0.order:      # the LMI size grows with the order: start from the
        red0 = balanced_reduction(K0.as_plant(), controller_order)   # truncated lead-lags
        K0 = Controller(red0.plant.A, red0.plant.B, red0.plant.C, red0.plant.D, K0.input_names,
                        K0.output_names, K0.notes + f", balanced truncation to order {controller_order}")
    # one region per plant: zeta for the plants with both signals, zeta_lost for those that lost
    # the remote signal (only the local signal acts there, so a lower target is reachable)
    zeta_lost = DESIGN.zeta_lost_target(zeta) if zeta_lost is None else zeta_lost
    regions = [PoleRegion(zeta_min=zeta_lost if lost else zeta, alpha=alpha) for _, lost, _ in plants]
    log.info("design: fixed-order LMI synthesis on %d plants (order %d)", len(design), K0.order)
    lmi_error = None
    try:
        K, rep = fixed_order_synthesis(design, 1, 2, K0, regions, performance=performance,
                                       max_iter=max_iter, max_iter_region=max_iter_region,
                                       warm_start=warm_start, stop_when_slow=refine)
    except (SynthesisError, ArithmeticError) as exc:
        if not refine:
            raise
        # the full-model refinement below starts from the lead-lags instead
        log.warning("design: the LMI synthesis failed (%s); refining the lead-lag start on the full model", exc)
        K, rep, lmi_error = pad_controller(K0, controller_order), None, str(exc)
    t3 = time.perf_counter()
    names = dict(inputs=[remote, local], outputs=[f"{sdc.svc}.Vsup"])
    what = (f"TISO SDC: fixed-order ICO LMI design on {len(plants)} reduced plants" if lmi_error is None else
            "TISO SDC: residue-angle lead-lag start (the LMI synthesis failed)")
    notes = (what + f", zeta_min {zeta} ({zeta_lost} remote lost), washout Tw = {Tw} s"
             + (f", roll-off {rolloff_hz} Hz" if rolloff_hz else ""))
    full = _with_washout(K, wash, names, notes)
    ver_full = verify_controller(case, ops_mw, full, remote, delay_s, pade_order, input_delay_s, mode_hz)
    refined = None
    if refine and (lmi_error is not None or _misses(ver_full, zeta, zeta_lost)):
        refined = refine_on_full_model(case, ops_mw, K, wash, remote, local, zeta, zeta_lost,
                                       delay_s=delay_s, pade_order=pade_order, input_delay_s=input_delay_s,
                                       input_name=f"{sdc.svc}.Vsup", band_hz=(min(REFINE_BAND_LOW_HZ,
                                                                                   keep_band(mode_hz)[0]),
                                                                               keep_band(mode_hz)[1]),
                                       order=controller_order, hold_ops_mw=hold_ops_mw, hold_zeta=hold_zeta)
        K = refined["controller"]
        notes += (f"; refined on the {2 * len(ops_mw)} full-order plants (eigenvalue sensitivities, "
                  f"{refined['iterations']} iterations)")
        full = _with_washout(K, wash, names, notes)
        ver_full = verify_controller(case, ops_mw, full, remote, delay_s, pade_order, input_delay_s, mode_hz)
    t3b = time.perf_counter()
    _raise_if_unstable(ver_full, f"order-{K.order} controller")
    K_r, order_info = reduce_controller(K, design, regions)
    if K_r.order < K.order:
        total = _with_washout(K_r, wash, names, full.notes + f"; order {K.order} -> {K_r.order} by balanced "
                                                             f"truncation")
        ver = verify_controller(case, ops_mw, total, remote, delay_s, pade_order, input_delay_s, mode_hz)
        if _unstable(ver):    # keep the full order rather than an unverified one
            total, ver, K_r = full, ver_full, K
            order_info["note"] = "reduced controller unstable on the full model; full order kept"
    else:
        total, ver = full, ver_full
    t4 = time.perf_counter()
    # the loop that runs: sampled (a) and nonlinear (c), beside the continuous check (b) above
    impl = dict(ts=ts, delay_s=delay_s, compute_frames=compute_frames, vsup_limits=vsup_limits)
    sampled = verify_sampled_rows(case, ops_mw, total, remote, ver, **{k: impl[k] for k in
                                                                        ("ts", "delay_s", "compute_frames")})
    _raise_if_disagrees(ver, sampled, f"sampled-loop ({1e3 * ts:g} ms, exact delays)", tol=0.02)
    nl = verify_nonlinear_rows(case, ops_mw, total, remote, **impl, mode_hz=mode_hz) if nonlinear else []
    if nl:
        _raise_if_nonlinear_fails(nl, zeta, zeta_lost)
    t5 = time.perf_counter()
    method = "lmi" if refined is None else ("lmi+refine" if lmi_error is None else "lead-lag+refine")
    refine_rep = None if refined is None else {k: v for k, v in refined.items() if k != "controller"}
    if rep is None:                       # no LMI result: the report's LMI fields stay empty
        rep = _NoLMI()
    synth = {"method": method, "lmi_error": lmi_error, "refinement": refine_rep,
             "iterations_region": rep.iterations_region,
             "iterations_performance": rep.iterations_performance,
             "n_solves": len(rep.solve_times_s), "solve_times_s": list(rep.solve_times_s),
             "build_times_s": list(rep.build_times_s), "region_history": list(rep.slack_history),
             "gamma_history": list(rep.gamma_history), "gamma": rep.gamma, "hinf": list(rep.hinf),
             "reduced_min_damping": list(rep.min_damping), "reduced_max_real": list(rep.max_real),
             "alpha": alpha, "stop_reason": rep.stop_reason,
             "solver_retries": rep.solver_retries, "zeta_min": zeta, "zeta_min_remote_lost": zeta_lost,
             "u_weight": u_weight, "y_weights": list(map(float, y_weights)),
             "initial": {"local": {"K": sdc.K, "T1": sdc.T1, "T2": sdc.T2, "stages": sdc.stages,
                                   **_start_report(sdc_rep)},
                         "remote": None if remote_sdc is None else
                         {"K": remote_sdc.K, "T1": remote_sdc.T1, "T2": remote_sdc.T2,
                          "stages": remote_sdc.stages, **_start_report(r_rep)}},
             "conventional": sdc_rep, "order_reduction": order_info, "verification_full_order": ver_full}
    synth.update({"sampled_verification": sampled, "nonlinear_verification": nl,
                  "implementation": {**impl, "input_delay_s": input_delay_s, "rolloff_hz": rolloff_hz,
                                     "pade_order": pade_order,
                                     "pade_phase_error_band_hz": rolloff_hz or DESIGN.rolloff_hz,
                                     "pade_phase_error_deg": pade_phase_error(delay_s, pade_order,
                                                                              rolloff_hz or DESIGN.rolloff_hz)}})
    timing = {"signals_and_sdc_s": t1 - t0, "plants_s": t2 - t1, "synthesis_s": t3 - t2,
              "full_model_check_and_refinement_s": t3b - t3, "reduction_and_verification_s": t4 - t3b,
              "sampled_and_nonlinear_verification_s": t5 - t4,
              "total_s": t5 - t0}
    if out is not None:
        save_controller(total, out, remote_inputs=[remote], delay_s=delay_s, pade_order=pade_order,
                        vsup_limits=vsup_limits, svc=sdc.svc,
                        extra={"ops_mw": list(ops_mw), "design": DESIGN_METHODS[method],
                               "refinement": refine_rep,
                               "zeta_min": zeta, "zeta_min_remote_lost": zeta_lost,
                               "gamma": rep.gamma, "lmi_solves": len(rep.solve_times_s),
                               "order_reduction": order_info, "verification": ver,
                               "sampled_verification": sampled, "nonlinear_verification": nl,
                               "sample_s": ts, "compute_delay_frames": compute_frames,
                               "rolloff_hz": rolloff_hz})
    return DesignResult(total, K_r, (remote, local), ver, red_info, synth, timing)


#: The controller file's ``design`` text per method.
DESIGN_METHODS = {"lmi": "fixed-order LMI (ICO)",
                  "lmi+refine": "fixed-order LMI (ICO), refined on the full model",
                  "lead-lag+refine": "lead-lag start refined on the full model (LMI failed)"}


class _NoLMI:
    """The LMI report's fields when the LMI synthesis failed (the refinement started elsewhere)."""
    iterations_region = iterations_performance = 0
    solve_times_s = build_times_s = slack_history = gamma_history = hinf = min_damping = max_real = ()
    gamma = float("nan")
    stop_reason = "LMI synthesis failed"
    solver_retries = 0


#: Lower edge of the band whose modes the full-model refinement holds at ``zeta`` (a critical
#: mode pushed below the reduction's band is still the critical mode).
REFINE_BAND_LOW_HZ = 0.08
#: Damping (points of 1) a mode outside that band may lose against the open loop in the refinement.
REFINE_HARM = 0.005
#: Band (Hz) of the refinement's optional control-effort term: above the modes the SDC damps.
EFFORT_HZ = (0.7, 5.0)
#: The full model's critical-mode damping may fall this far below the target before refining.
REFINE_TOL = 0.01


def _misses(ver: list[dict], zeta: float, zeta_lost: float, tol: float = REFINE_TOL) -> bool:
    """True when the full-model check ``ver`` (:func:`verify_controller`) finds an unstable loop
    or a critical mode more than ``tol`` below its target."""
    return bool(_unstable(ver)) or any(v["critical_damping"] < (zeta_lost if v["remote_lost"] else zeta) - tol
                                       for v in ver)


def full_design_plants(case, ops_mw, signals, remote: str, wash: Plant, *, delay_s, pade_order, input_delay_s,
                       input_name):
    """``[(op_mw, remote_lost, plant)]``: the full measured plants (:func:`measured_plant`, no
    reduction) with the fixed blocks ``wash`` (roll-off and washout) in front of the SVC input,
    both signals and remote lost at every op."""
    out = []
    for mw in ops_mw:
        op = operating_point(case, mw)
        P, _ = measured_plant(op, list(signals), [remote], delay_s=delay_s, pade_order=pade_order,
                              input_delay_s=input_delay_s, input_name=input_name)
        Pw = series(Plant(wash.A, wash.B, wash.C, wash.D, ["u"], [input_name]), P)
        out.append((mw, False, Pw))
        out.append((mw, True, zero_channels(Pw, outputs=[remote])))
    return out


def refine_on_full_model(case, ops_mw, K: Controller, wash: Plant, remote: str, local: str, zeta: float,
                         zeta_lost: float, *, delay_s, pade_order, input_delay_s, input_name, band_hz,
                         order: int, harm: float = REFINE_HARM, hold_ops_mw=(), hold_zeta: float = 0.03,
                         effort_scale=None, effort_rho: float = 0.0) -> dict:
    """:func:`optim.refine.refine_controller` of ``K`` (padded to ``order``) on the full plants of
    :func:`full_design_plants`: every mode in ``band_hz`` at ``zeta`` (``zeta_lost`` remote lost),
    every other electromechanical mode losing at most ``harm`` against the open loop, every
    eigenvalue in the left half plane; at ``hold_ops_mw`` every band mode at ``hold_zeta``.
    ``effort_rho`` > 0 adds :class:`optim.refine.EffortWeight` over :data:`EFFORT_HZ` with
    ``effort_scale`` per input (off by default: docs/design.md section 6).
    Returns the report with the ``controller``."""
    hold = [mw for mw in hold_ops_mw if mw not in ops_mw]
    plants = full_design_plants(case, list(ops_mw) + hold, (remote, local), remote, wash, delay_s=delay_s,
                                pade_order=pade_order, input_delay_s=input_delay_s, input_name=input_name)
    targets = [ModeTargets(min(hold_zeta, zeta_lost) if mw in hold else zeta_lost if lost else zeta,
                           tuple(band_hz), harm=harm) for mw, lost, _ in plants]
    log.info("design: refining the order-%d controller on %d full-order plants (%d states each)", order,
             len(plants), plants[0][2].n_states)
    ew = None
    if effort_rho > 0:      # off by default: not monotone in rho (docs/design.md section 6)
        if effort_scale is None:
            raise ValueError("refine_on_full_model: effort_rho > 0 needs effort_scale (one per input)")
        ew = EffortWeight(tuple(np.geomspace(*EFFORT_HZ, 24)), tuple(effort_scale), effort_rho, wash)
    r = refine_controller([p for _, _, p in plants], pad_controller(K, order), targets, effort_weight=ew)
    log.info("design: refinement %s after %d iterations, %.1f s: penalty %.3g -> %.3g, worst margin %+.4f",
             r.message, r.iterations, r.seconds, r.penalty_start, r.penalty, min(r.worst))
    return {"controller": r.controller, "iterations": r.iterations, "seconds": r.seconds, "message": r.message,
            "penalty_start": r.penalty_start, "penalty": r.penalty, "targets_met": r.met,
            "worst_margin": [{"op_mw": mw, "remote_lost": lost, "hold": mw in hold, "margin": w}
                             for (mw, lost, _), w in zip(plants, r.worst)],
            "hold_ops_mw": hold, "hold_zeta": hold_zeta,
            "band_hz": list(band_hz), "harm": harm,
            "effort": None if ew is None else {"band_hz": list(EFFORT_HZ), "rho": effort_rho,
                                               "scale": list(map(float, effort_scale))}}


def pade_phase_error(delay_s: float, order: int, f_max_hz: float, n: int = 200) -> float:
    """Largest phase error (degrees) of the Pade approximant of ``exp(-s delay_s)`` over 0..f_max_hz."""
    d = pade(delay_s, order)
    f = np.linspace(1e-3, f_max_hz, n)
    h = frequency_response(d, f)[:, 0, 0]
    err = np.angle(h * np.exp(1j * 2 * np.pi * f * delay_s), deg=True)
    return float(np.max(np.abs(err)))


def _lam(row: dict) -> complex:
    z, f = row["critical_damping"], row["critical_freq_hz"]
    wn = 2 * np.pi * f / np.sqrt(max(1 - z * z, 1e-12))
    return complex(-z * wn, 2 * np.pi * f)


def verify_sampled_rows(case, ops_mw, K: Controller, remote: str, ver: list[dict], *, ts: float,
                        delay_s: float, compute_frames: int) -> list[dict]:
    """(a) of the module docstring: the discrete-time closed loop at every op, both signals and
    remote lost; the critical mode is the one nearest the continuous check's (``ver``)."""
    from analysis.control.sampled import verify_sampled
    rows = []
    for mw in ops_mw:
        op = operating_point(case, mw)
        for lost in (False, True):
            v = next(r for r in ver if r["op_mw"] == mw and r["remote_lost"] == lost)
            log.info("sampled-loop check (%g ms frames, exact delays): 2x%g MW, %s", 1e3 * ts, mw,
                     "remote signal lost" if lost else "both signals")
            r = verify_sampled(op, K, [remote], ts=ts, delay_s=delay_s, compute_frames=compute_frames,
                               remote_lost=lost, critical=_lam(v))
            rows.append({"op_mw": mw, "remote_lost": lost, **r})
    return rows


def verify_nonlinear_rows(case, ops_mw, K: Controller, remote: str, *, ts: float, delay_s: float,
                          compute_frames: int, vsup_limits, mode_hz: float | None = None) -> list[dict]:
    """(c): :func:`analysis.control.loop_check.nonlinear_check` at every op, both signals and remote lost
    (``mode_hz`` as in :func:`design_tiso`)."""
    from analysis.control.loop_check import nonlinear_check
    rows = []
    for mw in ops_mw:
        op = operating_point(case, mw)
        op.op_mw = mw
        open_crit = find_critical_mode(modal_analysis(linearize(op)), mode_hz)
        for lost in (False, True):
            log.info("nonlinear co-simulation check (limits %s pu, noise): 2x%g MW, %s", vsup_limits[1], mw,
                     "remote signal lost" if lost else "both signals")
            rows.append(nonlinear_check(op, K, [remote], open_crit, delay_s=delay_s, ts=ts,
                                        compute_frames=compute_frames, remote_lost=lost,
                                        vsup_limits=vsup_limits))
    return rows


def _raise_if_disagrees(ver: list[dict], sampled: list[dict], what: str, tol: float) -> None:
    for v, s in zip(ver, sampled):
        if not s["stable"]:
            raise SynthesisError(f"{what} check failed: unstable at {s['op_mw']} MW (remote lost: "
                                 f"{s['remote_lost']}), max |z| = {s['max_abs_z']:.6f}")
        if abs(s["critical_damping"] - v["critical_damping"]) > tol:
            raise SynthesisError(f"{what} check disagrees with the continuous-time one at {s['op_mw']} MW "
                                 f"(remote lost: {s['remote_lost']}): critical-mode damping "
                                 f"{100 * s['critical_damping']:.2f} % vs {100 * v['critical_damping']:.2f} %")


NONLINEAR_TOL = 0.02      # identification tolerance (matrix pencil on a 15 s record)
QUIET_RMS_C = 0.01        # V_sup RMS in case C at sigma = 0.001, no disturbance (pu)


def _raise_if_nonlinear_fails(nl: list[dict], zeta: float, zeta_lost: float) -> None:
    """(c) refutes the design when V_sup reaches a limit after a small pulse, is noisy at rest,
    or the dominant post-pulse oscillation is damped less than the region the design claims
    (``zeta``, ``zeta_lost`` with the remote signal lost).  The identified mode is not compared
    with (a)'s critical mode one to one: above 15 % the critical mode no longer dominates the
    monitored angle, and the pencil picks the neighbouring 0.3 Hz mode (both are reported)."""
    for r in nl:
        where = f"at {r['op_mw']} MW (remote lost: {r['remote_lost']})"
        if r["b_at_limit"] > 0 or r["c_at_limit"] > 0.01 or r["c_vsup_rms"] > QUIET_RMS_C:
            raise SynthesisError(f"nonlinear co-simulation check failed {where}: V_sup at a limit in "
                                 f"{100 * r['b_at_limit']:.1f} % of frames after a small pulse, "
                                 f"{100 * r['c_at_limit']:.1f} % with noise only; noise RMS "
                                 f"{r['c_vsup_rms']:.4f} pu (limit {QUIET_RMS_C})")
        claim = zeta_lost if r["remote_lost"] else zeta
        if not np.isfinite(r["identified_damping"]) or r["identified_damping"] < claim - NONLINEAR_TOL:
            raise SynthesisError(f"nonlinear co-simulation check disagrees {where}: identified damping "
                                 f"{100 * r['identified_damping']:.2f} % < the claimed {100 * claim:.0f} %")


def _with_washout(K: Controller, wash: Plant, names: dict, notes: str) -> Controller:
    c = Controller.from_plant(series(K.as_plant(), wash))
    return Controller(c.A, c.B, c.C, c.D, names["inputs"], names["outputs"], notes)


def _raise_if_unstable(ver: list[dict], what: str) -> None:
    bad = _unstable(ver)
    if bad:
        raise SynthesisError(f"verification on the full model failed for the {what}: unstable at "
                             f"{bad[0]['op_mw']} MW (remote lost: {bad[0]['remote_lost']}), "
                             f"max Re = {bad[0]['max_real']:.3g} 1/s")


def reduce_controller(K: Controller, design: list[Plant], regions: list[PoleRegion]):
    """Lowest-order balanced truncation of ``K`` that keeps every design plant's closed-loop
    poles in its region (eigenvalue check); ``(K_r, info)`` with the H-inf error per order tried.

    The caller re-verifies the result on the full model.  ``K`` itself (order unchanged)
    when no lower order passes or ``K`` has unstable poles (balanced truncation needs a
    stable controller).
    """
    from optim.controller import closed_loop
    from optim.lmi import region_margin
    from optim.norms import hinf_norm
    info = {"order": K.order, "synthesised_order": K.order, "tried": []}
    if K.order <= 1 or np.linalg.eigvals(K.A).real.max() >= 0:
        return K, info
    k_norm = max(hinf_norm(K.as_plant())[0], 1e-12)
    for r in range(1, K.order):
        red = balanced_reduction(K.as_plant(), r)
        Kr = Controller.from_plant(red.plant)
        margins = [region_margin(reg, closed_loop(p, Kr)[1]) for p, reg in zip(design, regions)]
        info["tried"].append({"order": r, "hinf_error": red.hinf_error,
                              "relative_error": red.hinf_error / k_norm,
                              "worst_region_margin": float(min(margins))})
        if min(margins) >= 0:
            info["order"] = r
            return Controller(Kr.A, Kr.B, Kr.C, Kr.D, K.input_names, K.output_names, K.notes), info
    return K, info


@one_blas_thread
def residue_tiso(case, ops_mw, *, remote=None, local=None, Tw=RESIDUE_DESIGN.Tw,
                 delay_s=RESIDUE_DESIGN.loop.delay_s, pade_order=RESIDUE_DESIGN.loop.pade_order,
                 sdc_zeta=RESIDUE_DESIGN.sdc_zeta, remote_zeta=RESIDUE_DESIGN.remote_zeta, out=None,
                 reason: str = "", svc: str | None = None, mode_hz: float | None = None) -> DesignResult:
    """The TISO start of :func:`design_tiso` on its own: residue-angle lead-lags on the remote
    and on the local signal plus one washout, verified on the full model at every operating
    point with and without the remote signal (never the LMI-certified robust design).

    Used when the LMI synthesis fails (``reason`` says why); an unstable verification raises.
    ``mode_hz`` as in :func:`design_tiso`.
    """
    t0 = time.perf_counter()
    op_mid, remote, local, sdc, sdc_rep = _signals_and_local_sdc(case, ops_mw, remote, local, sdc_zeta, Tw, svc,
                                                                 mode_hz)
    remote_sdc, r_rep = tune_conventional_sdc(op_mid, remote_zeta, signal=remote, Tw=Tw, svc=sdc.svc,
                                              accept_best=True, mode_hz=mode_hz)
    K0 = initial_tiso(sdc, remote, remote_sdc)
    notes = ("residue-angle TISO (lead-lags on the remote and the local signal, one washout), "
             "verified on the full model; NOT the LMI-certified robust design"
             + (f" (LMI synthesis failed: {reason})" if reason else ""))
    total = _with_washout(K0, washout(Tw), dict(inputs=[remote, local], outputs=[f"{sdc.svc}.Vsup"]), notes)
    ver = verify_controller(case, ops_mw, total, remote, delay_s, pade_order, mode_hz=mode_hz)
    bad = _unstable(ver)
    if bad:
        raise ArithmeticError(f"residue TISO: unstable on the full model at {bad[0]['op_mw']} MW "
                              f"(remote lost: {bad[0]['remote_lost']}), max Re = {bad[0]['max_real']:.3g}")
    timing = {"total_s": time.perf_counter() - t0}
    if out is not None:
        save_controller(total, out, remote_inputs=[remote], delay_s=delay_s, pade_order=pade_order,
                        svc=sdc.svc, extra={"ops_mw": list(ops_mw), "design": "residue-angle TISO",
                                            "lmi_synthesis_failed": reason, "verification": ver})
    synth = {"method": "residue-angle", "remote": {"K": remote_sdc.K, "T1": remote_sdc.T1, "T2": remote_sdc.T2,
                                                  "stages": remote_sdc.stages, "report": r_rep},
             "local": {"K": sdc.K, "T1": sdc.T1, "T2": sdc.T2, "stages": sdc.stages, **_start_report(sdc_rep)}}
    return DesignResult(total, K0, (remote, local), ver, [], synth, timing, [notes])
