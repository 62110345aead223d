"""The ACTIVSg2000 study (issue 14, items 5-6): coordinated SDCs, the fault study, the report.

Stages, as ``factsdse demo --case activsg2000`` runs them (:func:`run_large_demo`):

1. **Case.** ACTIVSg2000's RAW + DYR (``$FACTSDSE_DATA/psse`` or ``../shared/data/psse``,
   unsupported DYR models skipped, limits widened) with the candidate SVCs of
   ``cases/psse/activsg2000_svcs.toml``.
2. **Modes and SDCs** (:func:`design_sdcs`; thesis section 4.4, Tables 4.2-4.4): the 0.1-2 Hz
   modes of the sparse pencil; the critical modes (the two least-damped inter-area modes of
   0.1-1 Hz and the least-damped other mode of 0.1-1 Hz); the SVCs ranked by residue
   (:func:`analysis.studies.large_system.rank_svcs`), the best ``n_sdc`` given a residue-angle
   lead-lag on the best bus-angle difference of >= 230 kV buses, tuned together on the sparse
   closed loop with a 100 ms Pade delay (:func:`analysis.studies.large_system.coordinate_sdcs`).
3. **PMU subset** (:func:`estimator_pmus`): the ILP placement
   (:func:`analysis.estimation.placement.ilp_placement`) observing every bus within ``hops``
   branches of the signals' buses; the estimator's state is that observed subnetwork.
4. **Fault study** (:func:`run_fault_study`): the scenario ``activsg2000-fault-bus6161`` (bolted
   fault at 500 kV bus 6161 at 1 s, cleared after 6 cycles by tripping the tie 6161-7018; the case
   has no 345 kV level) co-simulated (:func:`analysis.control.cosim.run_closed_loop`, PMU frames
   every 10 ms) as (A) open loop (SVC voltage regulators only), (B) the SDCs on the true angles
   through the 100 ms delay, (C) the SDCs on the angles the tracking estimator gives from PMU
   frames with white noise :math:`\\sigma` = 0.001, through the same delay.  Per case: the
   dominant post-fault oscillation (matrix pencil, :func:`analysis.smallsignal.identification.
   dominant_mode`, 0.1-2 Hz) of the most affected machine's rotor angle, the ringdown metrics
   (:func:`analysis.smallsignal.identification.oscillation_metrics`) near each critical mode of the
   SDCs' signals, V_sup of every SVC.
5. **Report**: ``index.md`` (tables), ``summary.json``, PNG figures (speed deviations of all
   machines per case, the Figure 4.26-4.28 analogs; the most affected machine's terminal voltage,
   4.29; V_sup), peak RSS of the process and its children.

The N-1 screen (``n1_screen=True``, :func:`run_n1`) trips every 500 kV line of the RAW in turn
with the coordinated SDCs in the loop (:func:`analysis.studies.n1_screen.run_screen`, Dask), and
otherwise.
"""
from __future__ import annotations

import json
import logging
import math
import resource
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.control.cosim import ClosedLoopRun, LoopConfig, run_closed_loop, stack_controllers
from analysis.smallsignal.identification import dominant_mode, oscillation_metrics
from analysis.steady.operating_point import OperatingPoint
from cases.errors import BadInputError, NumericalFailure

__all__ = ["OVERLAY", "SCENARIO", "HV_KV", "ZETA_TARGET", "build_activsg2000", "critical_positions",
           "LargeDesign", "design_sdcs", "estimator_pmus", "CaseResult", "run_fault_study", "most_affected",
           "case_metrics", "fault_figures", "peak_rss_mib", "run_large_demo"]

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[2]
#: The candidate SVCs (cases/psse/activsg2000_svcs.toml: how they were chosen).
OVERLAY = ROOT / "cases" / "psse" / "activsg2000_svcs.toml"
#: The fault scenario (issue 14: "a bolted 6-cycle fault at a 345 kV bus with a tie-line trip").
SCENARIO = "activsg2000-fault-bus6161"
#: Candidate PMU (signal) buses: this voltage and above (kV); the RAW has no 345 kV level.
HV_KV = 230.0
#: Damping ratio the coordinated SDCs aim at on each critical mode.
ZETA_TARGET = 0.12


def build_activsg2000(data_dir: Path | None = None, overlay: Path | None = OVERLAY):
    """``(raw, case, op)``: ACTIVSg2000 with the overlay's SVCs at its operating point.

    Parameters
    ----------
    data_dir : Path, optional
        Folder holding ``psse/ACTIVSg2000.RAW`` and ``psse/ACTIVSg2000_dynamics.dyr``; default
        :func:`cases.convert.default_data_dir`.
    overlay : Path or None
        The SVC overlay; None for the bare case.

    Returns
    -------
    (RawData, Case, OperatingPoint)
    """
    from analysis.steady.operating_point import operating_point
    from cases.convert import default_data_dir
    from cases.psse.convert import convert_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.overlay import apply_overlay, read_overlay
    from cases.psse.raw import read_raw
    folder = Path(data_dir or default_data_dir()) / "psse"
    raw_path, dyr_path = folder / "ACTIVSg2000.RAW", folder / "ACTIVSg2000_dynamics.dyr"
    for p in (raw_path, dyr_path):
        if not p.is_file():
            raise BadInputError(f"ACTIVSg2000 study: {p} does not exist (set FACTSDSE_DATA to the folder "
                                "holding psse/ACTIVSg2000.RAW and psse/ACTIVSg2000_dynamics.dyr)")
    raw = read_raw(raw_path)
    case = convert_psse(raw, read_dyr(dyr_path), on_unsupported="skip").case
    if overlay is not None:
        case, _ = apply_overlay(case, read_overlay(overlay), str(overlay))
    op = operating_point(case, system_kwargs={"on_limit_violation": "widen"})
    return raw, case, op


def critical_positions(sm, n: int = 2, with_local: bool = True) -> list[int]:
    """Pencil positions (``Mode.index``) of the ``n`` least-damped inter-area modes of 0.1-1 Hz and
    (``with_local``) the least-damped other electromechanical mode of 0.1-1 Hz.

    Parameters
    ----------
    sm : analysis.studies.large_system.SparseModes
    n : int
        Inter-area modes.
    with_local : bool
        Also the least-damped non-inter-area mode.

    Returns
    -------
    list of int
    """
    em = [(m.damping, m.index) for m in sm.result.modes if m.kind == "inter-area" and 0.1 <= m.freq_hz <= 1.0]
    pos = [p for _, p in sorted(em)[:n]]
    if with_local:
        other = [(m.damping, m.index) for m in sm.result.electromechanical()
                 if m.kind != "inter-area" and 0.1 <= m.freq_hz <= 1.0]
        pos += [min(other)[1]] if other else []
    if not pos:
        raise NumericalFailure("no electromechanical mode of 0.1-1 Hz in the band")
    return pos


@dataclass
class LargeDesign:
    """The modes, the SVC ranking and the coordinated SDCs of :func:`design_sdcs`."""

    open_loop: object                   # SparseModes
    positions: list[int]
    ranking: object                     # SVCRanking
    coordinated: object                 # CoordinatedDesign
    controller: object                  # the SDCs stacked (optim.controller.Controller)
    seconds: dict = field(default_factory=dict)

    @property
    def signals(self) -> list[str]:
        """The distinct wide-area signals, in the SDCs' order."""
        return list(dict.fromkeys(d.signal for d in self.coordinated.sdcs))

    def monitored_signals(self) -> list[str]:
        """Per critical mode the signal its ringdown is identified from: the signal of the SDC aimed
        at it, else the ranking's fixed angle difference of that mode (its widest opposite swing)."""
        cd = self.coordinated
        return [next((d.signal for d, i in zip(cd.sdcs, cd.targets) if i == j), self.ranking.signals[j])
                for j in range(len(self.positions))]

    def signal_buses(self) -> list[int]:
        """The buses of the wide-area signals."""
        from modelgen.outputs import parse_angle_combination
        out: list[int] = []
        for s in self.signals:
            out += [int(b) for b in parse_angle_combination(s) if int(b) not in out]
        return out


def design_sdcs(op: OperatingPoint, pmu_buses, *, n_sdc: int = 3, zeta: float = ZETA_TARGET, k: int = 30,
                delay_s: float = 0.1, with_local: bool = True, say=None) -> LargeDesign:
    """Rank the SVCs, design ``n_sdc`` coordinated residue-angle SDCs (module docstring, stage 2).

    Parameters
    ----------
    op : OperatingPoint
        With the candidate SVCs.
    pmu_buses : sequence of int
        Candidate signal buses (angle differences between them).
    n_sdc : int
        SVCs that get an SDC (the best by residue score).
    zeta : float
        Target damping of each critical mode.
    k : int
        Eigenvalues per shift of the sparse analysis.
    delay_s : float
        Pade delay of each signal in the closed loop of the gain iteration.
    with_local : bool
        Aim also at the least-damped non-inter-area mode (:func:`critical_positions`).
    say : callable, optional
        Progress messages.

    Returns
    -------
    LargeDesign
    """
    from analysis.control.closed_loop import signal_from_name
    from analysis.steady.devices import facts_devices
    from analysis.studies.large_system import (
        bus_angle_residues,
        coordinate_sdcs,
        rank_angle_pairs,
        rank_svcs,
        sparse_modes,
    )
    say = say or (lambda msg: None)
    s = op.system
    secs = {}
    t = time.perf_counter()
    jz, ju = s.jacobian(op.z0, op.u0)
    sm = sparse_modes(jz, s.mass, s.z_names, s.machine_ports(), ju=ju, k=k, label=f"{op.case.name} + SVCs")
    secs["modes"] = time.perf_counter() - t
    pos = critical_positions(sm, with_local=with_local)
    say(f"open loop: {sm.pencil.eigenvalues.size} modes in 0.1-2 Hz ({secs['modes']:.1f} s); critical: "
        + "; ".join(f"{100 * sm.mode(p).damping:.2f} % @ {sm.mode(p).freq_hz:.3f} Hz" for p in pos))
    inputs = [f"{lab}.Vsup" for lab, _ in facts_devices(op)]
    if len(inputs) < n_sdc:
        raise BadInputError(f"{op.case.name}: {len(inputs)} SVC(s), the study needs {n_sdc}")
    pmu = sorted(int(b) for b in pmu_buses)
    rk = rank_svcs(op, sm, pos, inputs, pmu)
    chosen = rk.order[:n_sdc]
    R_ang = bus_angle_residues(op, sm, pos, pmu, [inputs[c] for c in chosen])
    designs = []
    for j, c in enumerate(chosen):
        rel = np.abs(rk.residues[:, c]) / np.abs(rk.residues).max(axis=1)
        i = int(np.argmax(rel))
        best = rank_angle_pairs(R_ang[i, :, j], pmu, top=1)[0]
        designs.append((inputs[c].partition(".")[0], i, signal_from_name(op.case, best.name, s), best.residue))
    t = time.perf_counter()
    cd = coordinate_sdcs(op, sm, pos, designs, zeta_target=zeta, delay_s=delay_s, k=k)
    secs["coordination"] = time.perf_counter() - t
    say("SDCs: " + "; ".join(f"{d.svc} on {d.signal} K = {d.K:.4g}" for d in cd.sdcs) + "; closed loop "
        + ", ".join(f"{100 * mo.damping:.2f} -> {100 * mc.damping:.2f} %" for mo, mc in
                    zip(cd.open_modes, cd.closed_modes)) + f" ({secs['coordination']:.1f} s)")
    K = stack_controllers([d.controller() for d in cd.sdcs])
    return LargeDesign(sm, pos, rk, cd, K, secs)


def estimator_pmus(case, signal_buses, hops: int = 2):
    """The ILP PMU placement observing every bus within ``hops`` branches of ``signal_buses``.

    Parameters
    ----------
    case : Case
    signal_buses : sequence of int
        Buses the wide-area signals read.
    hops : int
        Radius of the observed neighbourhood (0: the signal buses only).

    Returns
    -------
    PmuSet
    """
    from analysis.estimation.placement import bus_graph, ilp_placement, khop_neighbourhood
    adj = bus_graph(case)
    return ilp_placement(adj, khop_neighbourhood(adj, signal_buses, hops))


@dataclass
class CaseResult:
    """What the report keeps of one closed-loop run (the trajectory itself is dropped)."""

    kind: str
    t: np.ndarray                      # frame times (s)
    speeds: np.ndarray                 # (n_t, n_machine) speed deviations (pu)
    machines: list[str]
    delta_rel: np.ndarray              # (n_t, n_machine) rotor angles to the reference (rad)
    v_mag: np.ndarray                  # (n_t, n_machine) terminal voltage magnitude (pu)
    signals: dict                      # the cosim's recorded signals (true/used/V_sup)
    wall_s: float
    mape_k: np.ndarray | None = None
    mae_k: np.ndarray | None = None
    step_ms: np.ndarray | None = None
    meta: dict = field(default_factory=dict)


def _keep(run: ClosedLoopRun, op: OperatingPoint, signals) -> CaseResult:
    from analysis.control.cosim import signal_function
    from analysis.steady.devices import device_bus
    tr = run.trajectory
    if tr.v.shape[1] != op.case.buses.rows:
        raise NumericalFailure(f"trajectory: {tr.v.shape[1]} bus voltages, the case has {op.case.buses.rows}")
    recorded = dict(run.signals)
    for name in signals:            # every case, also A (the loop records only its controller's inputs)
        f = signal_function(op.case, name)
        trace = np.array([f(v) for v in tr.v])
        recorded[f"{name}.traj"] = np.interp(run.t, tr.t, trace) if tr.t.size != run.t.size else trace
    speeds_map = op.system.machine_speeds()
    machines = [m for m in tr.machines if m in speeds_map]
    w = np.column_stack([tr.channel(speeds_map[m])[0] for m in machines])
    delta = np.column_stack([tr.channel(f"{m}.delta_rel")[0] for m in machines])
    vm = np.column_stack([tr.channel(f"V{device_bus(op, m)}.mag")[0] for m in machines])
    # the trajectory is sampled at the frame rate from t = 0: align with the frame times
    if tr.t.size != run.t.size or np.max(np.abs(tr.t - run.t)) > 1e-9:
        w, delta, vm = (np.column_stack([np.interp(run.t, tr.t, a[:, j]) for j in range(a.shape[1])])
                        for a in (w, delta, vm))
    return CaseResult(run.config.kind, run.t, w, machines, delta, vm, recorded, run.wall_s, run.mape_k,
                      run.mae_k, run.step_ms, {k: v for k, v in run.meta.items() if np.isscalar(v)})


def run_fault_study(op: OperatingPoint, design: LargeDesign, pmus, *, scenario: str = SCENARIO,
                    t_end: float | None = None, kinds: str = "ABC", noise_sigma: float = 0.001, seed: int = 0,
                    delay_s: float = 0.1, dt: float = 0.005, fast_estimator: bool = False,
                    say=None) -> dict[str, CaseResult]:
    """Cases A/B/C of the fault study (module docstring, stage 4).

    Parameters
    ----------
    op : OperatingPoint
    design : LargeDesign
    pmus : PmuSet
        The estimator's PMU subset (case C); its observed subnetwork must hold the signals' buses.
    scenario : str
        Scenario name or file.
    t_end : float, optional
        Simulated time (s); default the scenario's.
    kinds : str
        Letters of the cases to run.
    noise_sigma : float
        PMU noise standard deviation (pu, rad), case C.
    seed : int
        Noise seed.
    delay_s : float
        Transport delay of the wide-area signals (s).
    dt : float
        Simulator step (s); must divide the 10 ms frame.
    fast_estimator : bool
        The generated-C estimator instead of the NumPy one.
    say : callable, optional

    Returns
    -------
    dict
        Case letter -> :class:`CaseResult`.
    """
    from analysis.dynamics.events import load_scenario
    say = say or (lambda msg: None)
    sc = load_scenario(scenario)
    t_end = float(t_end if t_end is not None else sc.t_end)
    bad = [k for k in kinds if k not in "ABC"]
    if bad or not kinds:
        raise BadInputError(f"fault study: kinds {kinds!r}: use letters of ABC")
    out = {}
    remote = tuple(design.controller.input_names)
    for kind in kinds:
        cfg = LoopConfig(kind, design.controller if kind != "A" else None, remote_inputs=remote if kind != "A" else (),
                         delay_s=delay_s, noise_sigma=noise_sigma, seed=seed,
                         pmus=tuple(pmus.buses) if kind == "C" else None, subnetwork=kind == "C",
                         fast_estimator=fast_estimator)
        run = run_closed_loop(op, sc.events, cfg, t_end=t_end, dt=dt)
        out[kind] = _keep(run, op, design.monitored_signals())
        del run
        msg = f"case {kind}: {t_end:g} s in {out[kind].wall_s:.1f} s"
        if out[kind].step_ms is not None:
            msg += f"; estimator step median {np.median(out[kind].step_ms):.2f} ms"
        say(msg)
    return out


def _t_last(scenario: str) -> float:
    from analysis.dynamics.events import load_scenario
    sc = load_scenario(scenario)
    return max(a.t for e in sc.events for a in e.actions())


def most_affected(res: CaseResult, t_last: float) -> int:
    """Index of the machine of largest post-event speed deviation (peak |omega|).

    Parameters
    ----------
    res : CaseResult
    t_last : float
        Time of the last event (s).

    Returns
    -------
    int
        Index into ``res.machines``.
    """
    after = res.t >= t_last
    return int(np.argmax(np.abs(res.speeds[after]).max(axis=0)))


def case_metrics(res: CaseResult, design: LargeDesign, t_last: float, machine: int, limits,
                 delay_s: float = 0.1) -> dict:
    """Damping of the dominant oscillation and of each critical mode, V_sup figures, estimator accuracy.

    Parameters
    ----------
    res : CaseResult
    design : LargeDesign
    t_last : float
        Time of the last event (s).
    machine : int
        Index of the monitored (most affected) machine.
    limits : (float, float)
        V_sup limits.
    delay_s : float
        The wide-area delay (s): the estimate used at frame k is that of frame k - delay.

    Returns
    -------
    dict
    """
    t = res.t
    win = t >= t_last + 1.0
    y = res.delta_rel[win, machine]
    row: dict = {"kind": res.kind, "wall_s": res.wall_s, "machine": res.machines[machine]}
    ts = float(t[1] - t[0])
    step = max(1, int(round(0.05 / ts)))          # 20 samples/s, as oscillation_metrics
    row.update(dominant_freq_hz=math.nan, dominant_damping=math.nan)
    if y[::step].size > 3 * 16:                   # a window too short to identify leaves NaN
        try:
            dm = dominant_mode(y[::step], ts * step, order=16, band_hz=(0.1, 2.0))
            row.update(dominant_freq_hz=dm.freq_hz, dominant_damping=dm.damping)
        except NumericalFailure:
            pass
    crit = [design.open_loop.mode(p) for p in design.positions]
    modes = []
    for j, m in enumerate(crit):
        sig = design.monitored_signals()[j]
        om = oscillation_metrics(t, res.signals[f"{sig}.traj"], t_last, m.freq_hz)
        modes.append({"mode_hz": m.freq_hz, "signal": sig, **om})
    row["modes"] = modes
    row["peak_speed_pu"] = float(np.abs(res.speeds[t >= t_last]).max())
    row["vsup"] = {}
    for key, v in res.signals.items():
        if key.startswith("Vsup@"):
            at = np.mean(np.isclose(np.abs(v), max(abs(limits[0]), abs(limits[1])), rtol=1e-9))
            row["vsup"][key[5:]] = {"rms": float(np.sqrt(np.mean(v ** 2))), "peak": float(np.abs(v).max()),
                                    "at_limit": float(at)}
    if res.mape_k is not None:
        row["mape_percent"] = float(np.mean(res.mape_k))
        row["mae_rad"] = float(np.mean(res.mae_k))
        row["step_ms_median"] = float(np.median(res.step_ms))
        row["step_ms_p99"] = float(np.percentile(res.step_ms, 99))
        d = int(round(delay_s / float(t[1] - t[0])))
        # used[k] is the estimate of frame k - d: compare it with the true value of that frame
        row["signal_rms_error_rad"] = {
            s: float(np.sqrt(np.mean((res.signals[f"{s}.used"][d + 1:] - res.signals[f"{s}.true"][1:-d]) ** 2)))
            for s in design.signals}
    return row


def fault_figures(results: dict[str, CaseResult], machine: int, t_last: float) -> dict[str, Figure]:
    """The Figure 4.26-4.29 analogs and V_sup, as matplotlib Figures (no pyplot).

    Parameters
    ----------
    results : dict
        Case letter -> :class:`CaseResult`.
    machine : int
        Index of the most affected machine.
    t_last : float
        Time of the last event (s), marked.

    Returns
    -------
    dict
        File stem -> Figure: ``speeds_<kind>``, ``voltage_most_affected``, ``signals`` (the monitored
        angle differences), ``vsup``.
    """
    titles = {"A": "open loop (SVC regulators only)", "B": "SDCs on true angles, 100 ms delay",
              "C": "SDCs on estimated angles (sigma 0.001), 100 ms delay"}
    figs = {}
    lim = max(float(np.abs(r.speeds).max()) for r in results.values())
    late = {k: r.t >= t_last + 3.0 for k, r in results.items()}
    lim_late = max(float(np.abs(r.speeds[late[k]]).max()) for k, r in results.items() if late[k].any()) \
        if any(m.any() for m in late.values()) else lim
    for kind, r in results.items():
        fig = Figure(figsize=(8, 6))
        ax, az = fig.subplots(2, 1)
        ax.plot(r.t, r.speeds, lw=0.4, alpha=0.6)
        ax.set_ylim(-1.05 * lim, 1.05 * lim)
        ax.axvline(t_last, color="k", ls=":", lw=0.7)
        ax.set_ylabel("speed deviation (pu)")
        ax.set_title(f"case {kind}: {titles.get(kind, kind)}; all {r.speeds.shape[1]} machines", fontsize=10)
        az.plot(r.t[late[kind]], r.speeds[late[kind]], lw=0.4, alpha=0.6)
        az.set_ylim(-1.05 * lim_late, 1.05 * lim_late)
        az.set_ylabel("speed deviation (pu)")
        az.set_title(f"from {t_last + 3.0:g} s (same scale in every case)", fontsize=9, loc="left")
        az.set_xlabel("time (s)")
        for a_ in (ax, az):
            a_.grid(alpha=0.3)
        fig.tight_layout()
        figs[f"speeds_{kind}"] = fig
    fig = Figure(figsize=(8, 6))
    ax, az = fig.subplots(2, 1)
    name = next(iter(results.values())).machines[machine]
    for kind, r in results.items():
        ax.plot(r.t, r.v_mag[:, machine], lw=1.0, label=f"case {kind}")
        keep = r.t >= t_last + 0.5
        az.plot(r.t[keep], r.v_mag[keep, machine], lw=1.0, label=f"case {kind}")
    ax.set_ylabel("terminal voltage (pu)")
    ax.set_title(f"terminal voltage of {name} (largest speed deviation)", fontsize=10)
    az.set_title(f"from {t_last + 0.5:g} s", fontsize=9, loc="left")
    az.set_ylabel("terminal voltage (pu)")
    az.set_xlabel("time (s)")
    for a_ in (ax, az):
        a_.grid(alpha=0.3)
        a_.legend(fontsize=8)
    fig.tight_layout()
    figs["voltage_most_affected"] = fig
    first = next(iter(results.values()))
    traj = [k[:-5] for k in first.signals if k.endswith(".traj")]
    if traj:
        fig = Figure(figsize=(8, 1.9 * len(traj) + 0.8))
        axes = fig.subplots(len(traj), 1, sharex=True, squeeze=False)
        for ax, sig in zip(axes[:, 0], traj):
            for kind, r in results.items():
                y = r.signals[f"{sig}.traj"]
                ax.plot(r.t, np.degrees(y - y[0]), lw=0.8, label=f"case {kind}")
            ax.set_ylabel("deg")
            ax.set_title(f"{sig} (true), deviation", fontsize=9, loc="left")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        axes[-1, 0].set_xlabel("time (s)")
        fig.tight_layout()
        figs["signals"] = fig
    closed = {k: r for k, r in results.items() if any(s.startswith("Vsup@") for s in r.signals)}
    if closed:
        svcs = [s for s in next(iter(closed.values())).signals if s.startswith("Vsup@")]
        fig = Figure(figsize=(8, 1.9 * len(svcs) + 0.8))
        axes = fig.subplots(len(svcs), 1, sharex=True, squeeze=False)
        for ax, s in zip(axes[:, 0], svcs):
            for kind, r in closed.items():
                ax.plot(r.t, r.signals[s], lw=0.8, label=f"case {kind}")
            ax.set_ylabel("V_sup (pu)")
            ax.set_title(s[5:], fontsize=9, loc="left")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        axes[-1, 0].set_xlabel("time (s)")
        fig.tight_layout()
        figs["vsup"] = fig
    return figs


def peak_rss_mib() -> dict:
    """Peak resident set size (MiB) of this process and of its finished children (compilers)."""
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return {"self_mib": me, "children_mib": kids, "max_mib": max(me, kids)}


def _tables(op, raw, design: LargeDesign, pmus, model_info, rows, t_end) -> list[str]:
    sm, cd = design.open_loop, design.coordinated
    crit = [sm.mode(p) for p in design.positions]
    L = ["## Inter-area modes 0.1-2 Hz with the SVCs' voltage regulators (Table 4.2 analog)", "",
         "| eigenvalue | damping @ frequency | pattern (machine groups) | largest participation |", "|---|---|---|---|"]
    for m in sorted((m for m in sm.result.modes if m.kind == "inter-area"), key=lambda m: m.damping):
        part = ", ".join(f"{k} {v:.2f}" for k, v in sorted(m.participation.items(), key=lambda kv: -kv[1])[:2])
        L.append(f"| {m.eigenvalue.real:.4f} ± j{abs(m.eigenvalue.imag):.4f} | {100 * m.damping:.2f} % @ "
                 f"{m.freq_hz:.3f} Hz | {len(m.groups[0])} vs {len(m.groups[1])} machines | {part} |")
    L += ["", "Critical modes: " + "; ".join(f"{100 * m.damping:.2f} % @ {m.freq_hz:.3f} Hz ({m.kind})"
                                            for m in crit), "",
          "## SVC ranking by residue", "", *design.ranking.table(), "",
          "## Coordinated residue-angle SDCs (Table 4.3 analog)", "",
          "washout Tw, `stages` equal lead-lags (1+sT1)/(1+sT2), gains iterated on the joint sparse closed loop "
          "with a 100 ms 2nd-order Pade delay on each signal", "",
          "| SVC | signal | mode (Hz) | K | Tw (s) | T1 (s) | T2 (s) | stages |", "|---|---|---|---|---|---|---|---|"]
    for d, i in zip(cd.sdcs, cd.targets):
        L.append(f"| {d.svc} | {d.signal} | {crit[i].freq_hz:.3f} | {d.K:.4g} | {d.Tw:g} | {d.T1:.4f} | "
                 f"{d.T2:.4f} | {d.stages} |")
    L += ["", "## Open vs closed loop damping, linear (Table 4.4 analog)", "",
          "| critical mode | open loop | closed loop |", "|---|---|---|"]
    for mo, mc in zip(cd.open_modes, cd.closed_modes):
        L.append(f"| {mo.freq_hz:.3f} Hz | {100 * mo.damping:.2f} % | {100 * mc.damping:.2f} % @ {mc.freq_hz:.3f} Hz |")
    if cd.worst_other is not None:
        mo, mc, mac = cd.worst_other
        L.append(f"\nLargest damping drop of another 0.1-2 Hz mode: {cd.worst_other_drop:.2f} points "
                 f"({100 * mo.damping:.2f} -> {100 * mc.damping:.2f} % @ {mc.freq_hz:.3f} Hz, MAC {mac:.2f}).")
    L += ["", f"## Fault study ({SCENARIO}, {t_end:g} s)", "",
          "Bolted three-phase fault at 500 kV bus 6161 at 1 s, cleared after 6 cycles by tripping the tie "
          "6161-7018 (ACTIVSg2000 has no 345 kV level). PMU frames every 10 ms; the SDCs' wide-area "
          "angles through a 100 ms delay; case C from the tracking estimator on the PMU subset "
          f"({len(pmus.buses)} PMUs, n = {model_info['n_states']} states, m = {model_info['n_measurements']} "
          f"measurements, observing every bus within {model_info['hops']} branches of the signals' buses), "
          "white noise sigma = 0.001.", "",
          "| case | dominant oscillation of " + rows[0]["machine"] + " | "
          + " | ".join(f"{m['mode_hz']:.3f} Hz mode ({m['signal']})" for m in rows[0]["modes"])
          + " | peak speed dev. (pu) | V_sup RMS / peak (pu) | wall (s) |",
          "|---|---|" + "---|" * len(rows[0]["modes"]) + "---|---|---|"]
    for r in rows:
        vs = "; ".join(f"{k} {v['rms']:.4f} / {v['peak']:.4f}" for k, v in r["vsup"].items()) or "-"
        L.append(f"| {r['kind']} | {100 * r['dominant_damping']:.2f} % @ {r['dominant_freq_hz']:.3f} Hz | "
                 + " | ".join(f"{100 * m['damping']:.2f} % @ {m['freq_hz']:.3f} Hz" for m in r["modes"])
                 + f" | {r['peak_speed_pu']:.2e} | {vs} | {r['wall_s']:.1f} |")
    c = next((r for r in rows if r["kind"] == "C"), None)
    if c is not None:
        L += ["", f"Estimator (case C): MAPE {c['mape_percent']:.3f} %, MAE {c['mae_rad']:.2e} rad, step median "
              f"{c['step_ms_median']:.2f} ms (p99 {c['step_ms_p99']:.2f} ms); RMS error of the estimated signals "
              + ", ".join(f"{k} {v:.2e} rad" for k, v in c["signal_rms_error_rad"].items()) + "."]
    return L


def run_n1(raw, case, design, out, *, data_dir: Path | None = None, min_kv: float = 500.0, n_workers: int = 2,
           scheduler: str | None = None, say=None) -> dict:
    """The N-1 screen of the coordinated closed loop (:mod:`analysis.studies.n1_screen`): every
    in-service line of ``raw`` with both ends at ``min_kv`` or above tripped in turn, the rows in
    ``out/n1_screen.jsonl`` (a rerun skips the done ones); returns the summary's ``n1_screen``."""
    from collections import Counter

    from analysis.studies.n1_screen import CaseSource, ModeTarget, ScreenSpec, psse_line_outages, run_screen
    from cases.convert import default_data_dir
    say = say or (lambda msg: None)
    folder = Path(data_dir or default_data_dir()) / "psse"
    cd = design.coordinated
    source = CaseSource(raw=str(folder / "ACTIVSg2000.RAW"), dyr=str(folder / "ACTIVSg2000_dynamics.dyr"),
                        overlay=str(OVERLAY), on_unsupported="skip")
    targets = tuple(ModeTarget(f"{mo.freq_hz:.3f} Hz {mo.kind}", complex(mo.eigenvalue), complex(mc.eigenvalue))
                    for mo, mc in zip(cd.open_modes, cd.closed_modes))
    spec = ScreenSpec(source, tuple(cd.sdcs), targets, delay_s=0.1, pade_order=2,
                      system_kwargs=(("on_limit_violation", "widen"),))
    outages = psse_line_outages(raw, case, min_kv=min_kv)
    say(f"N-1 screen: {len(outages)} line trips (both ends >= {min_kv:g} kV) through Dask -> n1_screen.jsonl")
    res = run_screen(spec, outages, Path(out) / "n1_screen.jsonl", scheduler=scheduler, n_workers=n_workers,
                     progress=say)
    trips = [r for r in res.rows if r["outage"] != "base"]
    count = Counter(r["status"] for r in trips)
    done = sorted((r for r in trips if r.get("cl_critical_min_damping") is not None),
                  key=lambda r: r["cl_critical_min_damping"])
    return {"rows": "n1_screen.jsonl", "trips": len(trips), "status": dict(count), "computed": res.computed,
            "skipped": res.skipped, "seconds": res.seconds,
            "worst": [{"outage": r["outage"], "cl_critical_min_damping": r["cl_critical_min_damping"]}
                      for r in done[:10]]}


def _robust_section(case, op, design: LargeDesign, k: int, summary: dict, say) -> list[str]:
    """The robust SDC over the base case and the scaled load level: report lines, ``summary["robust_sdc"]``."""
    from analysis.steady.operating_point import operating_point
    from analysis.studies.large_robust import LOAD_FACTOR, design_robust_sdc, robust_table, scaled_load_case
    op2 = operating_point(scaled_load_case(case, LOAD_FACTOR), system_kwargs={"on_limit_violation": "widen"})
    rd = design_robust_sdc(design, [op, op2], load_factors=[1.0, LOAD_FACTOR], k=k, say=say)
    summary["robust_sdc"] = {
        "svc": rd.svc, "signal": rd.signal, "method": rd.method, "zeta_min": rd.zeta, "order": rd.core.order,
        "seconds": rd.seconds, "controller": {"A": rd.controller.A, "B": rd.controller.B, "C": rd.controller.C,
                                              "D": rd.controller.D},
        "ops": [{"label": r.label, "load_factor": r.load_factor, "open": r.open_loop.damping,
                 "open_freq_hz": r.open_loop.freq_hz, "lead_lag": r.lead_lag.damping, "robust": r.robust.damping,
                 "robust_freq_hz": r.robust.freq_hz, "robust_modal_plant": r.reduced_damping,
                 "robust_max_real": r.robust_max_real, "kept_modes": int(r.modal.eigenvalues.size),
                 "modal_error": r.modal.relative_error,
                 "modal_error_at_critical": r.modal.error_at(r.modal.critical.imag / (2 * math.pi)),
                 "mac": r.mac} for r in rd.ops]}
    return ["", f"## Robust SDC over two load levels (base and x{LOAD_FACTOR:g})", "", *robust_table(rd)]


def run_large_demo(out, *, t_end: float | None = None, kinds: str = "ABC", hops: int = 2, k: int = 30,
                   zeta: float = ZETA_TARGET, n1_screen: bool = False, data_dir: Path | None = None,
                   fast_estimator: bool = False, robust: bool = False, say=None) -> dict:
    """The whole ACTIVSg2000 study into the folder ``out`` (module docstring).

    Parameters
    ----------
    out : path
        Report folder (created).
    t_end : float, optional
        Simulated time of each fault-study case (s); default the scenario's (21 s: 20 s after the fault).
    kinds : str
        Cases of the fault study.
    hops : int
        Radius of the estimator's observed neighbourhood around the signals' buses.
    k : int
        Eigenvalues per shift of the sparse analysis.
    zeta : float
        Target damping of the coordinated SDCs.
    n1_screen : bool
        Also run the N-1 screen (:func:`run_n1`).
    data_dir : Path, optional
        See :func:`build_activsg2000`.
    fast_estimator : bool
        The generated-C estimator (compiled once per subset) instead of the NumPy one.
    robust : bool
        Also redesign the first SDC as a robust fixed-order LMI controller over the base case and
        the load level :data:`analysis.studies.large_robust.LOAD_FACTOR`
        (:func:`analysis.studies.large_robust.design_robust_sdc`; a report section, ``robust_sdc``
        in the summary; the fault study keeps the lead-lags).
    say : callable, optional
        Progress messages.

    Returns
    -------
    dict
        The summary (also ``out/summary.json``).
    """
    from analysis.control.spec import LOOP
    from analysis.estimation.pmu import MeasurementModel
    from analysis.studies.report import write_csv
    say = say or (lambda msg: None)
    t0 = time.perf_counter()
    out = Path(out)
    raw, case, op = build_activsg2000(data_dir)
    out.mkdir(parents=True, exist_ok=True)
    say(f"case {case.name}: {case.buses.rows} buses, {case.machines.rows} machines, {case.svcs.rows} SVCs; "
        f"{op.system.n_z} unknowns ({time.perf_counter() - t0:.1f} s)")
    pmu_buses = [b.I for b in raw.buses if b.BASKV >= HV_KV]
    design = design_sdcs(op, pmu_buses, zeta=zeta, k=k, say=say)
    pmus = estimator_pmus(case, design.signal_buses(), hops)
    model = MeasurementModel(case, pmus, subnetwork=True)
    model_info = {"pmus": list(pmus.buses), "n_states": model.n_states, "n_measurements": model.n_measurements,
                  "hops": hops, "signal_buses": design.signal_buses()}
    say(f"PMU subset: {len(pmus.buses)} PMUs (ILP) observing {len(model.observed_buses())} buses, "
        f"n = {model.n_states}, m = {model.n_measurements}")
    del model
    summary: dict = {"case": case.name, "schema": "factsdse-demo-large-1", "scenario": SCENARIO}
    sm, cd = design.open_loop, design.coordinated
    summary["modes"] = [m.as_dict() | {"participation": dict(sorted(m.participation.items(),
                                                                    key=lambda kv: -kv[1])[:5]),
                                       "shape": {}} for m in sm.result.modes if m.kind == "inter-area"]
    summary["critical_modes"] = [sm.mode(p).as_dict() | {"shape": {}, "participation": {}} for p in design.positions]
    summary["sdcs"] = [{"svc": d.svc, "signal": d.signal, "mode_hz": cd.open_modes[i].freq_hz, "K": d.K, "Tw": d.Tw,
                        "T1": d.T1, "T2": d.T2, "stages": d.stages} for d, i in zip(cd.sdcs, cd.targets)]
    summary["damping_open_closed"] = [{"freq_hz": mo.freq_hz, "open": mo.damping, "closed": mc.damping,
                                       "closed_freq_hz": mc.freq_hz} for mo, mc in zip(cd.open_modes, cd.closed_modes)]
    summary["worst_other_drop_points"] = cd.worst_other_drop
    summary["estimator_subset"] = model_info
    summary["design_seconds"] = design.seconds
    robust_lines = _robust_section(case, op, design, k, summary, say) if robust else []
    results = run_fault_study(op, design, pmus, t_end=t_end, kinds=kinds, fast_estimator=fast_estimator, say=say)
    t_last = _t_last(SCENARIO)
    first = results[kinds[0]]
    machine = most_affected(results["A"] if "A" in results else first, t_last)
    rows = [case_metrics(r, design, t_last, machine, LOOP.vsup_limits) for r in results.values()]
    summary["fault_study"] = {"t_end": float(first.t[-1]), "monitored_machine": first.machines[machine],
                              "cases": rows}
    for stem, fig in fault_figures(results, machine, t_last).items():
        fig.savefig(out / f"{stem}.png", dpi=110)
    for kind, r in results.items():
        write_csv(out / f"fault_case_{kind}.csv", ["t", f"{r.machines[machine]}.omega", f"{r.machines[machine]}.V",
                                                   *[k for k in r.signals]],
                  np.column_stack([r.t, r.speeds[:, machine], r.v_mag[:, machine], *r.signals.values()]).tolist())
    if n1_screen:
        summary["n1_screen"] = run_n1(raw, case, design, out, data_dir=data_dir, say=say)
    lines = [f"# factsdse report: {case.name} ({case.buses.rows} buses, {case.svcs.rows} candidate SVCs)", ""]
    lines += _tables(op, raw, design, pmus, model_info, rows, float(first.t[-1]))
    lines += robust_lines
    stems = ("speeds_A", "speeds_B", "speeds_C", "voltage_most_affected", "signals", "vsup")
    lines += ["", *(f"![{s}]({s}.png)" for s in stems if (out / f"{s}.png").exists())]
    summary["wall_s"] = time.perf_counter() - t0
    summary["peak_rss"] = peak_rss_mib()
    lines += ["", f"Wall time {summary['wall_s']:.0f} s; peak RSS {summary['peak_rss']['max_mib']:.0f} MiB "
              f"(limit 6 GB)."]
    (out / "index.md").write_text("\n".join(lines) + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=_json_default))
    summary["report_lines"] = lines
    return summary


def _json_default(v):
    if isinstance(v, complex):
        return [v.real, v.imag]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)
