"""Closed loop: the SDC fed by a (true or estimated) wide-area signal through a transport delay.

Every PMU period ``ts`` (10 ms):

1. the simulator advances to the frame time and emits a PMU frame
   :math:`z_k = h(x_{true}) + \\varepsilon_k` (white or pink noise, optional bad data);
2. case C: the tracking estimator updates and the wide-area signal is computed
   from the estimate; case B: from the true state;
3. the wide-area signal enters an exact transport-delay buffer (100 ms by
   default, :data:`analysis.control.spec.LOOP`; Pade appears only inside the controller design);
4. the local signal comes from the PMU at the SVC bus (its measured branch current);
5. the SDC -- discretized with the bilinear (Tustin) rule at ``ts`` -- updates and
   its output, limited to [V_sup,min, V_sup,max], is applied to ``SVC.Vsup``
   ``compute_delay_frames`` frames later (1 by default: the computation of frame k is
   ready for frame k+1) and held there until the next frame (zero-order hold).

A controller with several outputs (``<SVC>.Vsup`` each, e.g. the coordinated SDCs of
:func:`analysis.studies.large_system.coordinate_sdcs` stacked by :func:`stack_controllers`)
drives each SVC with its own output, each limited to [V_sup,min, V_sup,max] and delayed alike;
``signals["Vsup"]`` is the first output, ``signals["Vsup@<SVC>"]`` every one.  On a large case
(``LoopConfig.subnetwork``) the estimator's state is only the buses the PMU subset observes
(:class:`analysis.estimation.pmu.MeasurementModel` with ``subnetwork=True``); a wide-area signal
on a bus outside it is refused before the run, naming the bus.

:mod:`analysis.control.sampled` is the exact linear model of this loop (its eigenvalues are the
check that the controller design must pass).

Cases (thesis Chapter 4): ``A`` SVC without SDC; ``B`` SDC with the true signals;
``C`` SDC with the estimated wide-area signal and the PMU local signal; ``D`` the
conventional SDC on the PMU local signal.  A loss of the remote signal at a given
time holds its last value or zeroes its deviation (``remote_lost_mode``).

Signals are evaluated from bus voltages with the same two-port branch model the
controller design linearized (:func:`modelgen.outputs.branch_current`), so the
design and the closed loop see the same signal.
"""
from __future__ import annotations

import logging
import re
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from analysis.control.sampled import discretize_controller
from analysis.control.spec import LOOP
from analysis.estimation.estimator import HOLT_ALPHA, HOLT_BETA
from analysis.steady.devices import svc_input
from analysis.steady.operating_point import OperatingPoint
from cases.errors import BadInputError
from cases.model import Case
from modelgen.network import branch_admittances
from modelgen.outputs import find_branch, parse_angle_combination
from optim.controller import Controller

__all__ = ["LoopConfig", "ClosedLoopRun", "run_closed_loop", "signal_function", "stack_controllers"]

log = logging.getLogger(__name__)


def signal_function(case: Case, name: str):
    """``f(v) -> value`` for a signal name, from complex bus voltages (bus-table order).

    ``I<p>-<q>``: current magnitude at the p end of branch p-q, two-port model (the same as
    :func:`modelgen.outputs.branch_current`, which the design linearizes; not the series-impedance
    current of eq. 3.29, :func:`analysis.estimation.estimator.series_current_magnitude`);
    ``P<p>-<q>``: active power leaving bus p on it;
    ``th93+th110-th137-th140``: an angle combination (rad).
    """
    pos = case.bus_index()
    m = re.fullmatch(r"([IP])(\d+)-(\d+)", name)
    if m:
        p, q = int(m.group(2)), int(m.group(3))
        k, rev = find_branch(case, p, q)
        br = branch_admittances(case)
        ys, ym = (br.ytt[k], br.ytf[k]) if rev else (br.yff[k], br.yft[k])
        ip, iq = pos[p], pos[q]
        if m.group(1) == "P":
            return lambda v: float(np.real(v[ip] * np.conj(ys * v[ip] + ym * v[iq])))
        return lambda v: float(abs(ys * v[ip] + ym * v[iq]))
    coeffs = parse_angle_combination(name)
    if coeffs is not None:
        coef = [(c, pos[b]) for b, c in coeffs.items()]
        return lambda v: float(sum(c * np.angle(v[i]) for c, i in coef))
    raise BadInputError(f"signal {name!r}: not a signal name (I<p>-<q> or th<a>+th<b>-th<c>...)")


def _signal_buses(name: str) -> list[int]:
    """The buses whose voltages a signal name (:func:`signal_function`) reads."""
    m = re.fullmatch(r"([IP])(\d+)-(\d+)", name)
    if m:
        return [int(m.group(2)), int(m.group(3))]
    coeffs = parse_angle_combination(name)
    if coeffs is None:
        raise BadInputError(f"signal {name!r}: not a signal name (I<p>-<q> or th<a>+th<b>-th<c>...)")
    return [int(b) for b in coeffs]


def stack_controllers(controllers) -> Controller:
    """One controller of several single-output ones, block-diagonal; inputs of the same name shared.

    Parameters
    ----------
    controllers : sequence of optim.controller.Controller
        Each with one output (``<SVC>.Vsup``), e.g. ``LeadLagSDC.controller()``; the outputs must
        differ.

    Returns
    -------
    Controller
        States in the given order; inputs the distinct input names in order of appearance;
        outputs the controllers' outputs in order:
        :math:`A = \\mathrm{diag}(A_j)`, :math:`B_{j,i} = B_j` where input i is controller j's.
    """
    ks = list(controllers)
    if not ks:
        raise BadInputError("stack_controllers: no controller")
    outs = [o for k in ks for o in k.output_names]
    if len(set(outs)) != len(outs):
        raise BadInputError(f"stack_controllers: outputs {outs} repeat a name")
    names: list[str] = []
    for k in ks:
        names += [n for n in k.input_names if n not in names]
    n = sum(k.order for k in ks)
    A = np.zeros((n, n))
    B = np.zeros((n, len(names)))
    C = np.zeros((len(outs), n))
    D = np.zeros((len(outs), len(names)))
    r = o = 0
    for k in ks:
        cols = [names.index(x) for x in k.input_names]
        A[r:r + k.order, r:r + k.order] = k.A
        B[r:r + k.order, cols] = k.B
        C[o:o + len(k.output_names), r:r + k.order] = k.C
        D[o:o + len(k.output_names), cols] = k.D
        r += k.order
        o += len(k.output_names)
    return Controller(A, B, C, D, names, outs, notes="stacked: " + "; ".join(k.notes for k in ks))


@dataclass
class LoopConfig:
    """One closed-loop case (see the module docstring); the loop's defaults are
    :data:`analysis.control.spec.LOOP`'s."""

    kind: str                                   # "A", "B", "C", "D"
    controller: object | None = None            # optim.controller.Controller
    remote_inputs: tuple[str, ...] = ()         # controller inputs that are wide-area (delayed)
    vsup_limits: tuple[float, float] = LOOP.vsup_limits
    delay_s: float = LOOP.delay_s
    svc: str | None = None                      # None: the device of the controller's output, else the case's SVC
    noise_sigma: float = 0.001
    noise: str = "white"
    seed: int = 0
    remote_lost_at: float | None = None
    remote_lost_mode: str = "hold"              # or "zero"
    alpha: float = HOLT_ALPHA                   # estimator (case C): Holt's parameters
    beta: float = HOLT_BETA
    p0: float = 0.001 ** 2
    q: float | None = None                     # None: noise_sigma**2, Q = R as in factsdse estimate
    lambda_max: float = np.inf
    fast_estimator: bool = False
    pmus: tuple[int, ...] | None = None     # None: the case's own placement (pmus.txt)
    compute_delay_frames: int = LOOP.compute_frames   # frames between a measurement and its V_sup
    subnetwork: bool = False                # case C: estimate only the buses the PMUs observe

    def __post_init__(self):
        if self.kind not in ("A", "B", "C", "D"):
            raise BadInputError(f"closed-loop case {self.kind!r}: must be A, B, C or D")
        if self.kind != "A" and self.controller is None:
            raise BadInputError(f"closed-loop case {self.kind}: needs a controller")
        if self.remote_lost_mode not in ("hold", "zero"):
            raise BadInputError(f"remote_lost_mode = {self.remote_lost_mode!r}: must be 'hold' or 'zero'")
        if self.delay_s < 0:
            raise BadInputError(f"delay_s = {self.delay_s} s, must be >= 0")
        if self.compute_delay_frames not in (0, 1, 2, 3):
            raise BadInputError(f"compute_delay_frames = {self.compute_delay_frames}: must be 0..3")


@dataclass
class ClosedLoopRun:
    config: LoopConfig
    trajectory: object
    t: np.ndarray
    signals: dict[str, np.ndarray]              # true and used controller inputs, vsup
    mape_k: np.ndarray | None = None
    mae_k: np.ndarray | None = None
    step_ms: np.ndarray | None = None
    flags: int = 0
    wall_s: float = 0.0
    meta: dict = field(default_factory=dict)


def run_closed_loop(op: OperatingPoint, events, cfg: LoopConfig, *, t_end: float, ts: float = LOOP.ts,
                    dt: float = 0.005, compiled: bool = True, progress=None) -> ClosedLoopRun:
    """Co-simulate ``cfg`` on ``op`` with ``events`` for ``t_end`` seconds (module docstring)."""
    from analysis.dynamics.simulate import Simulator
    from analysis.estimation.metrics import mae_k, mape_k
    from analysis.estimation.pmu import (
        MeasurementModel,
        PmuSet,
        case_placement,
        synthesize_measurements,
    )

    t_wall = time.perf_counter()
    case = op.case
    n_frames = int(round(t_end / ts))
    if abs(n_frames * ts - t_end) > 1e-9 or n_frames < 1:
        raise BadInputError(f"t_end = {t_end} s must be a positive multiple of the PMU period {ts} s")
    if abs(round(ts / dt) * dt - ts) > 1e-12:
        raise BadInputError(f"the step dt = {dt} s must divide the PMU period {ts} s")
    vsup_names = []
    if cfg.kind != "A":
        outs = list(cfg.controller.output_names)
        if len(outs) > 1 and cfg.svc is not None:
            raise BadInputError(f"LoopConfig.svc = {cfg.svc!r}: a controller with {len(outs)} outputs names "
                                "its SVCs in its output names")
        for name in outs:
            out_dev, dot, _ = name.partition(".")
            vsup_names.append(svc_input(op, cfg.svc or (out_dev if dot else None)))
        if len(set(vsup_names)) != len(vsup_names):
            raise BadInputError(f"controller outputs {outs}: two outputs drive the same input")
    sim = Simulator(op, dt=dt, compiled=compiled, sample_rate=1.0 / ts)
    for ev in events:
        sim.add_event(ev)
    K = cfg.controller if cfg.kind != "A" else None
    inputs = list(K.input_names) if K is not None else []
    remote = set(cfg.remote_inputs) if K is not None else set()
    unknown = remote - set(inputs)
    if unknown:
        raise BadInputError(f"remote input(s) {sorted(unknown)} are not controller inputs {inputs}")
    fns = {name: signal_function(case, name) for name in inputs}
    v0 = op.power_flow.v
    w0 = np.array([fns[n](v0) for n in inputs])
    nb = case.buses.rows
    n_dev = op.system.n_device

    def voltages(z):
        return z[n_dev:n_dev + 2 * nb:2] + 1j * z[n_dev + 1:n_dev + 2 * nb:2]

    model = est = noise = None
    if cfg.kind in ("C", "D"):
        model = MeasurementModel(case, PmuSet(cfg.pmus) if cfg.pmus else case_placement(case),
                                 subnetwork=cfg.subnetwork)
        if cfg.kind == "C" and cfg.subnetwork:
            for name in sorted(remote):
                model.state_positions(_signal_buses(name))      # UnobservableError names the buses
        flat = np.repeat(v0[None, model.state_bus_pos], n_frames, axis=0)
        z_noisy, z_clean = synthesize_measurements(model, flat, cfg.noise_sigma, noise=cfg.noise, seed=cfg.seed)
        noise = z_noisy - z_clean
    if cfg.kind == "C":
        from analysis.estimation.estimator import TrackingEstimator
        r = max(cfg.noise_sigma, 1e-6) ** 2
        # Q = R unless given: the thesis's ratio (both 0.001^2 at sigma = 0.001).  A Q fixed at 0.001^2
        # under sigma = 0.05 made the filter trust its Holt prediction 2500 times more than the PMUs:
        # the estimate lagged the swing and the SDC lost the mode (docs/validation.md section 6).
        est = TrackingEstimator(model, model.state_from_case_voltages(v0), alpha=cfg.alpha, beta=cfg.beta, P0=cfg.p0,
                                Q=cfg.q if cfg.q is not None else r, R=r, lambda_max=cfg.lambda_max,
                                fast=cfg.fast_estimator)
    local_channels = {}
    if model is not None:
        for name in inputs:
            if name in remote:
                continue
            m = re.fullmatch(r"([IP])(\d+)-(\d+)", name)
            if not m:
                raise BadInputError(f"local controller input {name!r}: must be a branch current I<p>-<q> or "
                                    "an active power P<p>-<q> measured by the PMU at its first bus")
            cands = [c for c in model.channels if re.fullmatch(rf"Ir@{m.group(2)}-{m.group(3)}(#1)?", c)]
            if not cands:
                raise BadInputError(f"local signal {name}: no PMU measures the current {m.group(2)}-{m.group(3)} "
                                    f"at bus {m.group(2)}")
            ir = model.channel_index(cands[0])
            ii = model.channel_index(cands[0].replace("Ir@", "Ii@"))
            vm = model.channel_index(f"V@{m.group(2)}")
            va = model.channel_index(f"theta@{m.group(2)}")
            local_channels[name] = (m.group(1), ir, ii, vm, va)
    if K is not None:
        Ad, Bd, Cd, Dd = discretize_controller(K, ts)
        xc = np.zeros(Ad.shape[0])
        n_out = len(vsup_names)
        pending = deque([np.zeros(n_out)] * cfg.compute_delay_frames)    # outputs computed, not yet applied
    n_delay = int(round(cfg.delay_s / ts))
    buffers = {n: deque([w0[i]] * (n_delay + 1), maxlen=n_delay + 1) for i, n in enumerate(inputs) if n in remote}
    lo, hi = cfg.vsup_limits
    rec = {f"{n}.true": np.zeros(n_frames + 1) for n in inputs}
    rec.update({f"{n}.used": np.zeros(n_frames + 1) for n in inputs})
    rec["Vsup"] = np.zeros(n_frames + 1)
    for name in vsup_names:
        rec[f"Vsup@{name.partition('.')[0]}"] = np.zeros(n_frames + 1)
    for i, n in enumerate(inputs):
        rec[f"{n}.true"][0] = rec[f"{n}.used"][0] = w0[i]
    mape_list, mae_list, step_ms, fault_on = [], [], [], []
    flags = 0
    held = {}
    for k in range(1, n_frames + 1):
        t = k * ts
        sim.advance_to(t)
        v = voltages(sim.z)
        w_true = np.array([fns[n](v) for n in inputs])
        if cfg.kind == "A":
            continue
        if model is not None:
            x_true = model.state_from_case_voltages(v[None, :])
            z = model.h(x_true[0]) + noise[k - 1]
        if est is not None:
            t_est = time.perf_counter()
            res = est.step(z)
            step_ms.append(1e3 * (time.perf_counter() - t_est))
            flags += int(np.count_nonzero(res.replaced))
            ns = model.n_states // 2
            v_hat = np.full(nb, np.nan, complex)        # an unobserved bus is NaN, never the true value
            v_hat[model.state_bus_pos] = res.x_hat[ns:] * np.exp(1j * res.x_hat[:ns])
            mape_list.append(mape_k(x_true[:, ns:], res.x_hat[None, ns:])[0])
            fault_on.append(bool(np.any(sim.shunt != 0)))          # a fault shunt is applied
            mae_list.append(mae_k(x_true[:, :ns], res.x_hat[None, :ns])[0])
        w = np.empty(len(inputs))
        for i, name in enumerate(inputs):
            if name in remote:
                value = fns[name](v_hat) if cfg.kind == "C" else w_true[i]
                buf = buffers[name]
                buf.append(value)
                delayed = buf[0]
                if cfg.remote_lost_at is not None and t >= cfg.remote_lost_at:
                    held.setdefault(name, delayed)
                    delayed = held[name] if cfg.remote_lost_mode == "hold" else w0[i]
                w[i] = delayed
            elif cfg.kind in ("C", "D"):
                what, ir, ii, vm, va = local_channels[name]
                if what == "P":       # P = Re(V conj(I)) from the same PMU's phasors
                    w[i] = float(z[vm] * (np.cos(z[va]) * z[ir] + np.sin(z[va]) * z[ii]))
                else:
                    w[i] = float(np.hypot(z[ir], z[ii]))
            else:
                w[i] = w_true[i]
        du = w - w0
        y = Cd @ xc + Dd @ du
        xc = Ad @ xc + Bd @ du
        vsup = np.clip(y[:n_out], lo, hi)
        if cfg.compute_delay_frames:
            pending.append(vsup)
            vsup = pending.popleft()
        for j, name in enumerate(vsup_names):
            sim.set_input(name, float(vsup[j]), continuous=True)
            rec[f"Vsup@{name.partition('.')[0]}"][k] = vsup[j]
        for i, n in enumerate(inputs):
            rec[f"{n}.true"][k] = w_true[i]
            rec[f"{n}.used"][k] = w[i]
        rec["Vsup"][k] = vsup[0]
        if progress is not None:
            progress(t)
    traj = sim.trajectory(meta={"case": cfg.kind})
    out = ClosedLoopRun(cfg, traj, np.arange(n_frames + 1) * ts, rec,
                        np.array(mape_list) if mape_list else None, np.array(mae_list) if mae_list else None,
                        np.array(step_ms) if step_ms else None, flags, time.perf_counter() - t_wall)
    out.meta.update(sim.stats)
    out.meta["fault_on_frames"] = np.array(fault_on, bool)
    return out
