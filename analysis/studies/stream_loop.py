"""The closed loop of case C with the PMUs, the estimator and the SDC talking over the network.

:func:`run_stream_closed_loop` is :func:`analysis.control.cosim.run_closed_loop` for case C
(SDC with the estimated wide-area signal and the PMU local signal) with two hops on 127.0.0.1
in between (thesis Fig. 3.1: PMUs -> PDC -> TSE -> SDC):

1. every PMU period the simulator advances one frame and the PMU frames
   :math:`z_k = h(x_{true}) + \\varepsilon_k` (the same noise draw as the co-simulation) leave as
   IEEE C37.118.2 data frames, one stream per PMU (:class:`~analysis.estimation.stream.Publisher`);
2. the receiver aligns them and the tracking estimator steps in its worker thread
   (:func:`~analysis.estimation.stream_estimator.listen_and_estimate`), which publishes the
   remote signals computed from each estimate as a C37.118 stream (float analogs, UDP);
3. the SDC side decodes that stream, waits (at most ``timeout`` s) for the signal of frame
   ``k``, and from there the loop is the co-simulation's: the exact transport-delay buffer
   (``cfg.delay_s``), the local signal from the PMU at the SVC bus, the Tustin-discretized
   SDC, the V_sup limits and the computation delay.

The loop is lock-step (the simulator waits for the network), so it runs as fast as the
estimator allows.  A signal frame that does not arrive within ``timeout`` leaves the last
value held (counted in ``meta["signal_timeouts"]``).  With a clean loopback the only
difference from the co-simulation is the float32 rounding of the phasors on the wire.
"""
from __future__ import annotations

import logging
import re
import socket
import threading
import time
from collections import deque

import numpy as np

from analysis.control.cosim import ClosedLoopRun, LoopConfig, signal_function
from analysis.control.sampled import discretize_controller
from analysis.estimation.c37118 import ConfigFrame, FrameError, Framer, decode_frame
from analysis.estimation.pmu import (
    MeasurementModel,
    PmuSet,
    case_placement,
    state_from_voltages,
    synthesize_measurements,
    voltages_from_state,
)
from analysis.estimation.stream import Publisher, StreamLayout
from analysis.estimation.stream_estimator import listen_and_estimate
from analysis.steady.devices import svc_input
from cases.errors import BadInputError, NumericalFailure

__all__ = ["run_stream_closed_loop"]

log = logging.getLogger(__name__)

T0 = 1_700_000_000.0


class _SignalInbox:
    """The SDC's end: a UDP socket decoding the estimator's signal stream, by frame number."""

    def __init__(self, rate: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.address = self.sock.getsockname()
        self.rate = rate
        self.cfg: ConfigFrame | None = None
        self.values: dict[int, np.ndarray] = {}
        self.errors = 0

    def wait_for(self, key: int, timeout: float) -> np.ndarray | None:
        give_up = time.monotonic() + timeout
        while key not in self.values:
            left = give_up - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, socket.timeout):
                return None
            for raw in Framer().feed(data):
                try:
                    frame = decode_frame(raw, self.cfg)
                except FrameError:
                    self.errors += 1
                    continue
                if isinstance(frame, ConfigFrame):
                    self.cfg = frame
                elif self.cfg is not None and hasattr(frame, "pmus"):
                    tb = self.cfg.time_base
                    ticks = frame.time.soc * tb + frame.time.fracsec
                    k = (2 * ticks * self.rate + tb) // (2 * tb)
                    self.values[k] = frame.pmus[0].analogs
        return self.values.pop(key)

    def close(self) -> None:
        self.sock.close()


def run_stream_closed_loop(op, events, cfg: LoopConfig, *, t_end: float, ts: float = 0.01, dt: float = 0.005,
                           protocol: str = "tcp", timeout: float = 5.0, compiled: bool = True) -> ClosedLoopRun:
    """Case C over the loopback network (module docstring); returns what ``run_closed_loop`` does,
    with ``meta`` holding the receiver summary and ``signal_timeouts``."""
    from analysis.dynamics.simulate import Simulator
    if cfg.kind != "C":
        raise BadInputError(f"run_stream_closed_loop: case {cfg.kind!r}; only case C (estimated signal) uses "
                            f"the network")
    rate = int(round(1.0 / ts))
    if abs(rate * ts - 1.0) > 1e-9:
        raise BadInputError(f"PMU period ts = {ts} s must be 1/N s (an integer frame rate)")
    n_frames = int(round(t_end / ts))
    case = op.case
    out_dev, dot, _ = cfg.controller.output_names[0].partition(".")
    vsup_name = svc_input(op, cfg.svc or (out_dev if dot else None))      # as the co-simulation
    sim = Simulator(op, dt=dt, compiled=compiled, sample_rate=1.0 / ts)
    for ev in events:
        sim.add_event(ev)
    K = cfg.controller
    inputs = list(K.input_names)
    remote = [n for n in inputs if n in set(cfg.remote_inputs)]
    if not remote:
        raise BadInputError("run_stream_closed_loop: the controller has no remote (wide-area) input")
    fns = {name: signal_function(case, name) for name in inputs}
    v0 = op.power_flow.v
    w0 = np.array([fns[n](v0) for n in inputs])
    nb = case.buses.rows
    n_dev = op.system.n_device
    model = MeasurementModel(case, PmuSet(cfg.pmus) if cfg.pmus else case_placement(case))
    flat = np.repeat(v0[None, :], n_frames, axis=0)
    z_noisy, z_clean = synthesize_measurements(model, flat, cfg.noise_sigma, noise=cfg.noise, seed=cfg.seed)
    noise = z_noisy - z_clean
    local = {}
    for name in inputs:
        if name in remote:
            continue
        m = re.fullmatch(r"([IP])(\d+)-(\d+)", name)
        if not m:
            raise BadInputError(f"local controller input {name!r}: must be I<p>-<q> or P<p>-<q>")
        cands = [c for c in model.channels if re.fullmatch(rf"Ir@{m.group(2)}-{m.group(3)}(#1)?", c)]
        if not cands:
            raise BadInputError(f"local signal {name}: no PMU measures the current {m.group(2)}-{m.group(3)}")
        local[name] = (m.group(1), model.channel_index(cands[0]), model.channel_index(cands[0].replace("Ir@", "Ii@")),
                       model.channel_index(f"V@{m.group(2)}"), model.channel_index(f"theta@{m.group(2)}"))

    layout = StreamLayout(model, rate=rate)
    inbox = _SignalInbox(rate)
    signals = [(n, (lambda f: lambda x: f(voltages_from_state(x)))(fns[n])) for n in remote]
    x0 = state_from_voltages(v0)
    ready, address, result = threading.Event(), [], {}

    r_var = max(cfg.noise_sigma, 1e-6) ** 2
    q_var = cfg.q if cfg.q is not None else r_var           # Q = R unless given, as in the co-simulation

    def estimator_side():
        try:
            result.update(listen_and_estimate(
                layout, model, x0, protocol=protocol, wait=timeout, speed=1.0, engine="python", signals=signals,
                signal_to=inbox.address, max_snapshots=n_frames, max_seconds=3600.0, idle_timeout=2 * timeout,
                keep_states=False, alpha=cfg.alpha, beta=cfg.beta, P0=cfg.p0, Q=q_var, R=r_var,
                lambda_max=cfg.lambda_max, fast=cfg.fast_estimator,
                on_listening=lambda a: (address.append(a), ready.set())))
        except Exception as exc:          # reported by the loop below
            result["error"] = exc
            ready.set()

    worker = threading.Thread(target=estimator_side, name="stream-loop-estimator", daemon=True)
    worker.start()
    t_wall = time.perf_counter()
    if not ready.wait(60.0) or "error" in result:
        inbox.close()
        raise NumericalFailure(f"run_stream_closed_loop: the estimator side did not start ({result.get('error')})")
    pub = Publisher(layout, z_clean[:1], port=address[0][1], protocol=protocol, t0=T0, connect_timeout=timeout)
    pub.open()
    Ad, Bd, Cd, Dd = discretize_controller(K, ts)
    xc = np.zeros(Ad.shape[0])
    pending = deque([0.0] * cfg.compute_delay_frames)
    n_delay = int(round(cfg.delay_s / ts))
    buffers = {n: deque([w0[inputs.index(n)]] * (n_delay + 1), maxlen=n_delay + 1) for n in remote}
    last = {n: w0[inputs.index(n)] for n in remote}
    lo, hi = cfg.vsup_limits
    rec = {f"{n}.{kind}": np.zeros(n_frames + 1) for n in inputs for kind in ("true", "used")}
    rec["Vsup"] = np.zeros(n_frames + 1)
    for i, n in enumerate(inputs):
        rec[f"{n}.true"][0] = rec[f"{n}.used"][0] = w0[i]
    timeouts = 0
    key0 = round(T0 * rate)
    try:
        for k in range(1, n_frames + 1):
            sim.advance_to(k * ts)
            z_sim = sim.z
            v = z_sim[n_dev:n_dev + 2 * nb:2] + 1j * z_sim[n_dev + 1:n_dev + 2 * nb:2]
            z = model.h(state_from_voltages(v[None, :])[0]) + noise[k - 1]
            pub.send_snapshot(k - 1, z)                           # frame k-1 of the stream
            got = inbox.wait_for(key0 + k - 1, timeout)
            if got is None:
                timeouts += 1
            w = np.empty(len(inputs))
            for i, name in enumerate(inputs):
                if name in buffers:
                    if got is not None:
                        last[name] = float(got[remote.index(name)])
                    buffers[name].append(last[name])
                    w[i] = buffers[name][0]
                else:
                    what, ir, ii, vm, va = local[name]
                    w[i] = (float(z[vm] * (np.cos(z[va]) * z[ir] + np.sin(z[va]) * z[ii])) if what == "P"
                            else float(np.hypot(z[ir], z[ii])))
            du = w - w0
            y = Cd @ xc + Dd @ du
            xc = Ad @ xc + Bd @ du
            vsup = float(np.clip(y[0], lo, hi))
            if cfg.compute_delay_frames:
                pending.append(vsup)
                vsup = pending.popleft()
            sim.set_input(vsup_name, vsup, continuous=True)
            w_true = np.array([fns[n](v) for n in inputs])
            for i, n in enumerate(inputs):
                rec[f"{n}.true"][k] = w_true[i]
                rec[f"{n}.used"][k] = w[i]
            rec["Vsup"][k] = vsup
    finally:
        pub.close()
        worker.join(4 * timeout + 10.0)
        inbox.close()
    traj = sim.trajectory(meta={"case": "C (loopback C37.118)"})
    out = ClosedLoopRun(cfg, traj, np.arange(n_frames + 1) * ts, rec, wall_s=time.perf_counter() - t_wall)
    out.meta.update(sim.stats)
    result.pop("arrays", None)
    out.meta.update(receiver=result, signal_timeouts=timeouts, signal_errors=inbox.errors,
                    frames_sent=pub.sent["data"])
    return out
