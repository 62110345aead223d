"""``factsdse estimate`` and ``factsdse codegen estimator``.

``factsdse estimate CASE --scenario NAME|FILE [--pmus FILE] [--noise SIGMA] [--pink] [--seed S]
[--mode exact|fast] [--alpha A --beta B] [--lambda-max L] [--q Q] [--p0 P0]
[--bad-datum CH@T=SIZE] [--drop-frames K,K] [--frames FILE] [--engine python|c] [--tune] [--json]``

simulates the scenario, synthesizes PMU frames (thesis placement by default on ieee50, else
``--pmus FILE``: one bus number per line), runs the tracking estimator and prints MAPE/MAE
(eqs. 3.26, 3.28), the bad-data flags and the per-step time.  ``--frames FILE`` replaces the
synthesized frames by a CSV (one frame per line, the channel order of
:class:`analysis.estimation.pmu.MeasurementModel`, ``nan`` for a missing channel); the truth is still the
simulation.  ``--tune`` runs the Table 3.1 pairs and a coarse grid.

``factsdse estimate CASE --listen HOST:PORT [--protocol tcp|udp] [--wait S] [--speed X]
[--engine python|c] [--out-csv FILE] [--out-npz FILE] [--signal A-B] [--signal-to HOST:PORT]
[--max-snapshots N] [--max-seconds S] [--idle-timeout S]`` receives IEEE C37.118.2 frames
(``factsdse pmu-serve``, or any PMU/PDC sending the layout of
:class:`analysis.estimation.stream.StreamLayout`), aligns them by time tag and runs the
estimator on each snapshot from the power-flow state of the operating point
(:func:`analysis.estimation.stream_estimator.listen_and_estimate`); it writes estimates as they
come and prints the receiver's counts at the end.

``factsdse codegen estimator CASE [--pmus FILE] --out DIR [--alpha ...]`` writes the C
estimator (:mod:`analysis.estimation.codegen`) and, with ``--compile``, builds its driver.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from analysis.cli.args import fraction, int_list, nonnegative_int, positive_float, positive_int, unit_interval
from analysis.cli.common import add_case_args
from cases.errors import BadInputError
from cases.files import read_user_text
from cases.limits import DEFAULT_MAX_BLIND_FRAMES

__all__ = ["register", "cmd_estimate", "cmd_estimate_listen", "cmd_codegen_estimator", "load_frames"]

log = logging.getLogger(__name__)


def load_frames(path, m: int) -> np.ndarray:
    """Frames CSV -> (T, m); errors name the file, line and width."""
    path = Path(path)
    try:
        lines = read_user_text(path, "frames file").splitlines()
    except UnicodeDecodeError as exc:
        raise BadInputError(f"frames file {path}: not a text file ({exc.reason} at byte {exc.start})") from None
    rows = []
    for no, line in enumerate(lines, start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = line.split(",")
        if len(fields) != m:
            raise BadInputError(f"frames file {path} line {no}: frame has {len(fields)} fields, expected "
                                f"{m} channels (MeasurementModel.n_measurements)")
        try:
            row = [float(f) if f.strip() else np.nan for f in fields]
        except ValueError:
            raise BadInputError(f"frames file {path} line {no}: a field is not a number (use nan for a "
                                f"missing channel)") from None
        if np.any(np.isinf(row)):
            raise BadInputError(f"frames file {path} line {no}: infinite value; use nan for a missing channel")
        rows.append(row)
    if not rows:
        raise BadInputError(f"frames file {path}: no frames")
    return np.array(rows)


def _check_compiler(what: str) -> None:
    from analysis.estimation.codegen import find_compiler
    if find_compiler() is None:
        raise BadInputError(f"{what} needs a C compiler: set $CC or install cc/gcc/clang")


def _setup(args):
    from analysis.cli.common import check_op, load_case_arg
    from analysis.dynamics.events import load_scenario
    from analysis.estimation.pmu import MeasurementModel, case_placement, read_pmu_file, state_from_voltages
    from analysis.studies.estimation_study import true_trajectory
    if args.engine == "c":
        _check_compiler("--engine c")
    case = load_case_arg(args)
    pmus = read_pmu_file(args.pmus, case) if args.pmus else case_placement(case)
    model = MeasurementModel(case, pmus)
    scenario = load_scenario(args.scenario)
    if scenario.case != case.name:
        log.warning("scenario %s was written for case %s; running it on %s", scenario.name, scenario.case, case.name)
    op_mw = check_op(args, case)
    if op_mw is None and case.sweep:
        op_mw = scenario.op_mw
    t, v, _ = true_trajectory(case, scenario, op_mw=op_mw, t_end=args.t_end,
                              allow_late_events=args.allow_late_events)
    if len(t) < 2:
        raise BadInputError(f"--t-end {args.t_end:g} s gives {len(t)} PMU frame; the estimator needs at least 2")
    model.check_observable(state_from_voltages(v[0]))
    return case, model, scenario, t, v


def _estimator_kwargs(args, model, t):
    from analysis.studies.estimation_study import parse_bad_datum
    kw = dict(sigma=args.noise, noise="pink" if args.pink else "white", seed=args.seed, mode=args.mode,
              Q=args.q if args.q is not None else args.noise ** 2,
              P0=args.p0 if args.p0 is not None else args.noise ** 2,
              lambda_max=args.lambda_max if args.lambda_max is not None else np.inf,
              engine=args.engine, max_blind_frames=args.max_blind_frames)
    if args.mode == "fast":
        # the gain frozen before a fault must not outlive it: check the drift of H every step
        kw["jacobian_check_every"] = args.jacobian_check_every
    kw["bad_data"] = tuple(parse_bad_datum(s, model, t) for s in (args.bad_datum or []))
    if args.drop_frames:
        late = [k for k in args.drop_frames if k >= len(t)]
        if late:
            raise BadInputError(f"--drop-frames: frame(s) {late} outside the record 0..{len(t) - 1}")
        kw["dropped"] = args.drop_frames
    if args.frames:
        kw["frames"] = load_frames(args.frames, model.n_measurements)
        if len(kw["frames"]) != len(t):
            raise BadInputError(f"frames file {args.frames}: {len(kw['frames'])} frames, the simulation has "
                                f"{len(t)} (t = {t[0]:g}..{t[-1]:g} s at {1 / (t[1] - t[0]):g} frames/s)")
    return kw


def cmd_estimate_listen(args) -> int:
    """``estimate --listen``: the estimator on a C37.118 stream (module docstring)."""
    from analysis.cli.common import check_op, load_case_arg
    from analysis.cli.paths import check_output_path
    from analysis.estimation.pmu import MeasurementModel, case_placement, read_pmu_file, state_from_voltages
    from analysis.estimation.stream import StreamLayout, parse_address
    from analysis.estimation.stream_estimator import angle_difference_signal, listen_and_estimate
    from analysis.steady.operating_point import operating_point
    host, port = parse_address(args.listen, "--listen")
    signal_to = parse_address(args.signal_to, "--signal-to") if args.signal_to else None
    for path, flag in ((args.out_csv, "--out-csv"), (args.out_npz, "--out-npz")):
        if path:
            check_output_path(path, flag, "file")
    if args.engine == "c":
        _check_compiler("--engine c")
    case = load_case_arg(args)
    model = MeasurementModel(case, read_pmu_file(args.pmus, case) if args.pmus else case_placement(case))
    op_mw = check_op(args, case)
    if op_mw is None and case.sweep and args.scenario:
        from analysis.dynamics.events import load_scenario
        op_mw = load_scenario(args.scenario).op_mw
    x0 = state_from_voltages(operating_point(case, op_mw).power_flow.v)
    model.check_observable(x0)
    signals = []
    for spec in args.signal or []:
        try:
            a, b = (int(x) for x in spec.split("-"))
        except ValueError:
            raise BadInputError(f"--signal {spec!r}: expected BUS_A-BUS_B (angle difference), e.g. 7-142") from None
        signals.append(angle_difference_signal(model, a, b))
    layout = StreamLayout(model, rate=args.rate)
    speed = float("inf") if args.speed == 0 else args.speed
    kw = dict(alpha=args.alpha, beta=args.beta, Q=args.q if args.q is not None else args.noise ** 2,
              P0=args.p0 if args.p0 is not None else args.noise ** 2, R=args.noise ** 2,
              lambda_max=args.lambda_max if args.lambda_max is not None else np.inf, fast=args.mode == "fast",
              max_blind_frames=args.max_blind_frames)

    def listening(address):
        if not args.json:
            print(f"{case.name}: listening on {args.protocol} {address[0]}:{address[1]} for {layout.n_pmus} PMUs "
                  f"({model.n_measurements} channels, {args.rate} frames/s, wait {args.wait:g} s, {args.engine} "
                  f"engine)", flush=True)
    res = listen_and_estimate(layout, model, x0, host=host, port=port, protocol=args.protocol, wait=args.wait,
                              speed=speed, engine=args.engine, signals=signals, csv_path=args.out_csv,
                              npz_path=args.out_npz, signal_to=signal_to, max_snapshots=args.max_snapshots,
                              max_seconds=args.max_seconds, idle_timeout=args.idle_timeout, on_listening=listening,
                              **kw)
    res.pop("arrays")
    res.update(case=case.name, listen=f"{host}:{port}", protocol=args.protocol)
    if args.json:
        print(json.dumps(res, default=str))
        return 0
    print(f"  {res['snapshots']} snapshots: {res['snapshots_complete']} complete, {res['snapshots_partial']} "
          f"with PMUs missing, {res['snapshots_predicted']} without data (Holt prediction)")
    print(f"  frames: {res['frames']['data']} data, {res['frames']['config']} configuration; "
          f"{res['config_changes']} configuration change(s)")
    if res["errors"]:
        print("  rejected: " + ", ".join(f"{k} {n} (IDCODE {', '.join(map(str, res['error_idcodes'].get(k, [])[:5]))})"
                                         for k, n in res["errors"].items()))
    if res["step_ms_median"] is not None:
        print(f"  estimator: {res['steps']} steps ({res['predicted_steps']} prediction only), step median "
              f"{res['step_ms_median']:.3f} ms, p99 {res['step_ms_p99']:.3f} ms; {res['queue_dropped']} snapshots "
              f"dropped by a full queue")
    for path in (args.out_csv, args.out_npz):
        if path:
            print(f"  wrote {path}")
    return 0


def cmd_estimate(args) -> int:
    if args.listen:
        return cmd_estimate_listen(args)
    if not args.scenario:
        raise BadInputError("estimate: give --scenario NAME|FILE (simulated frames) or --listen HOST:PORT (a stream)")
    from analysis.studies.estimation_study import TUNE_GRID, run_estimation, tune
    from analysis.studies.thesis import THESIS_TABLE_3_1
    case, model, scenario, t, v = _setup(args)
    kw = _estimator_kwargs(args, model, t)
    head = {"case": case.name, "scenario": scenario.name, "pmus": list(model.pmu_set.buses),
            "n_states": model.n_states, "n_measurements": model.n_measurements, "frames": len(t),
            "noise": kw["noise"], "sigma": args.noise, "seed": args.seed, "mode": args.mode, "engine": args.engine}
    if args.tune:
        pairs = list(dict.fromkeys([(a, b) for a, b, _, _ in THESIS_TABLE_3_1] + list(TUNE_GRID)))
        rows = tune(model, t, v, pairs, **kw)
        if args.json:
            print(json.dumps({**head, "table": rows}))
            return 0
        print(f"{case.name}: {scenario.name}, {len(model.pmu_set.buses)} PMUs, n = {model.n_states}, "
              f"m = {model.n_measurements}, {len(t)} frames, {kw['noise']} noise sigma = {args.noise:g}")
        print(f"{'alpha':>6s} {'beta':>5s} {'MAPE (%)':>10s} {'MAE (rad)':>10s}   thesis MAPE / MAE")
        for r in rows:
            th = (f"{r['thesis_mape_percent']:.4g} / {r['thesis_mae_rad']:.4g}"
                  if r["thesis_mape_percent"] is not None else "")
            print(f"{r['alpha']:6.2f} {r['beta']:5.2f} {r['mape_percent']:10.4f} {r['mae_rad']:10.5f}   {th}")
        return 0
    run = run_estimation(model, t, v, alpha=args.alpha, beta=args.beta, **kw)
    flagged_channels = sorted({model.channels[j] for j in np.flatnonzero(run.flagged.any(axis=0))})
    out = {**head, "alpha": args.alpha, "beta": args.beta, "mape_percent": run.mape, "mae_rad": run.mae,
           "step_ms_median": 1e3 * float(np.median(run.step_s)), "step_ms_max": 1e3 * float(np.max(run.step_s)),
           "flagged": int(run.flagged.sum()), "replaced": int(run.replaced.sum()),
           "flagged_channels": flagged_channels,
           "disturbance_t": [round(float(x), 4) for x in run.t[run.disturbance]],
           "no_data_t": [round(float(x), 4) for x in run.t[run.no_data]],
           "no_data_frames": int(run.no_data.sum()), "predicted_frames": int(run.predicted.sum()),
           "max_blind_frames": args.max_blind_frames,
           "bad_data": [{"channel": b.channel, "t": float(run.t[b.step]), "size": b.size,
                         "lambda": float(run.lam[b.step, model.channel_index(b.channel)]),
                         "flagged": bool(run.flagged[b.step, model.channel_index(b.channel)])}
                        for b in kw["bad_data"]]}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{case.name}: {scenario.name}, {len(model.pmu_set.buses)} PMUs, n_states = {model.n_states}, "
          f"n_measurements = {model.n_measurements}, {len(t)} frames")
    print(f"  {kw['noise']} noise sigma = {args.noise:g} pu (seed {args.seed}); {args.mode} mode, "
          f"{args.engine} engine; alpha = {args.alpha:g}, beta = {args.beta:g}")
    print(f"  MAPE = {run.mape:.4f} %   MAE = {run.mae:.5f} rad")
    print(f"  per-step time: median {out['step_ms_median']:.3f} ms, max {out['step_ms_max']:.3f} ms")
    print(f"  bad data: {out['flagged']} flagged channel-steps ({out['replaced']} replaced) on "
          f"{len(flagged_channels)} channel(s)")
    for b in out["bad_data"]:
        print(f"    {b['channel']} at t = {b['t']:g} s (+{b['size']:g}): lambda = {b['lambda']:.2f}, "
              f"{'flagged' if b['flagged'] else 'NOT flagged'}")
    if out["disturbance_t"]:
        d = out["disturbance_t"]
        print(f"  large disturbance declared in {len(d)} step(s), t = {d[0]:g} .. {d[-1]:g} s")
    if out["predicted_frames"]:             # one line, however many frames
        nd = out["no_data_t"]
        when = "" if not nd else f" (t = {nd[0]:g} s)" if len(nd) == 1 else f" (t = {nd[0]:g} .. {nd[-1]:g} s)"
        print(f"  {out['predicted_frames']} of {len(t)} frames prediction only: {len(nd)} without any valid "
              f"channel{when}, {out['predicted_frames'] - len(nd)} with an unobservable channel set for more "
              f"than {args.max_blind_frames} frames in a row")
    return 0


def cmd_codegen_estimator(args) -> int:
    from analysis.cli.common import load_case_arg
    from analysis.cli.paths import check_output_path
    from analysis.estimation.codegen import EstimatorConfig, compile_estimator, generate_estimator_c
    from analysis.estimation.pmu import MeasurementModel, case_placement, read_pmu_file, state_from_voltages
    from analysis.steady.powerflow import solve_power_flow
    check_output_path(args.out, "--out", "dir")
    if args.compile:
        _check_compiler("--compile")
    if not args.name.isidentifier():
        raise BadInputError(f"--name {args.name!r}: must be a C identifier (letters, digits, _)")
    case = load_case_arg(args)
    pmus = read_pmu_file(args.pmus, case) if args.pmus else case_placement(case)
    model = MeasurementModel(case, pmus)
    x0 = state_from_voltages(solve_power_flow(case).v)
    model.check_observable(x0)
    cfg = EstimatorConfig.build(model, x0, Q=args.q if args.q is not None else args.noise ** 2,
                                R=args.noise ** 2, P0=args.p0 if args.p0 is not None else args.noise ** 2,
                                lambda_max=args.lambda_max if args.lambda_max is not None else np.inf,
                                alpha=args.alpha, beta=args.beta, block_size=args.block_size)
    paths = generate_estimator_c(model, cfg, args.out, name=args.name)
    exe = compile_estimator(paths) if args.compile else None
    info = {"case": case.name, "n_states": model.n_states, "n_measurements": model.n_measurements,
            **{k: str(p) for k, p in paths.items()}, "driver_exe": str(exe) if exe else None}
    if args.json:
        print(json.dumps(info))
    else:
        print(f"{case.name}: C estimator for {len(pmus.buses)} PMUs (n = {model.n_states}, "
              f"m = {model.n_measurements}) written to {args.out}")
        for k, p in paths.items():
            print(f"  {k}: {p}")
        if exe:
            print(f"  driver: {exe}  (usage: {exe.name} FRAMES.csv OUT.csv [--mode exact|fast])")
    return 0


def _common(sp) -> None:
    sp.add_argument("--pmus", help="PMU file: one bus number per line (default: thesis placement on ieee50)")
    sp.add_argument("--noise", type=positive_float, default=1e-3,
                    help="noise standard deviation sigma in pu, > 0 (also R = sigma^2)")
    sp.add_argument("--alpha", type=fraction, default=0.8, help="Holt alpha in (0, 1] (eq. 3.4)")
    sp.add_argument("--beta", type=unit_interval, default=0.1,
                    help="Holt beta in [0, 1] (eq. 3.5; 0: no trend)")
    sp.add_argument("--lambda-max", type=positive_float,
                    help="bad-data threshold on every channel, > 0 (eq. 3.24; default off)")
    sp.add_argument("--q", type=positive_float, help="process variance, Q = q I, > 0 (default sigma^2)")
    sp.add_argument("--p0", type=positive_float, help="initial variance, P0 = p0 I, > 0 (default sigma^2)")


def register(subparsers) -> None:
    sp = subparsers.add_parser("estimate", help="tracking state estimation on simulated PMU frames")
    add_case_args(sp)
    _common(sp)
    sp.add_argument("--scenario", help="built-in scenario (e.g. fault-bus7) or a .toml file (required "
                    "without --listen; with it, only its operating point is used)")
    sp.add_argument("--t-end", type=positive_float, help="simulated time in s (default: the scenario's)")
    sp.add_argument("--allow-late-events", action="store_true",
                    help="run even when scenario events fall after --t-end (they are not simulated)")
    sp.add_argument("--pink", action="store_true", help="pink (1/f) instead of white noise")
    sp.add_argument("--seed", type=nonnegative_int, default=1, help="noise seed, >= 0")
    sp.add_argument("--mode", choices=("exact", "fast"), default="exact")
    sp.add_argument("--jacobian-check-every", type=positive_int, default=1,
                    help="fast mode: check the drift of H every this many steps (default 1)")
    sp.add_argument("--max-blind-frames", type=nonnegative_int, default=DEFAULT_MAX_BLIND_FRAMES,
                    help="consecutive frames with too few channels for observability still used; later ones "
                         f"are prediction only (default {DEFAULT_MAX_BLIND_FRAMES})")
    sp.add_argument("--engine", choices=("python", "c"), default="python",
                    help="Python estimator or the generated C (needs a C compiler)")
    sp.add_argument("--bad-datum", action="append", metavar="CH@T=SIZE",
                    help="gross error, e.g. Ir@69-63@20=0.01 (repeatable)")
    sp.add_argument("--drop-frames", type=int_list, help="comma-separated frame numbers replaced by NaN")
    sp.add_argument("--frames", help="CSV of measured frames instead of synthesized ones")
    sp.add_argument("--tune", action="store_true", help="Table 3.1: thesis (alpha, beta) pairs and a coarse grid")
    st = sp.add_argument_group("stream input (--listen)")
    st.add_argument("--listen", metavar="HOST:PORT", help="receive IEEE C37.118.2 frames on HOST:PORT instead of "
                    "simulating (factsdse pmu-serve)")
    st.add_argument("--protocol", choices=("tcp", "udp"), default="tcp")
    st.add_argument("--rate", type=positive_int, default=100, help="frames per second of the stream (default 100)")
    st.add_argument("--wait", type=positive_float, default=0.05,
                    help="wait window in s for the PMUs of a snapshot (default 0.05)")
    st.add_argument("--speed", type=float, default=1.0,
                    help="the sender's speed (times real time; 0: as fast as possible), default 1")
    st.add_argument("--out-csv", help="CSV of estimates, one row per snapshot, written as they come")
    st.add_argument("--out-npz", help="NPZ of the estimates at the end")
    st.add_argument("--signal", action="append", metavar="A-B", help="wide-area signal theta_A - theta_B (repeatable)")
    st.add_argument("--signal-to", metavar="HOST:PORT", help="publish the signals as a C37.118 stream (UDP)")
    st.add_argument("--max-snapshots", type=positive_int, default=10 ** 9, help="stop after this many snapshots")
    st.add_argument("--max-seconds", type=positive_float, default=3600.0, help="stop after this many seconds")
    st.add_argument("--idle-timeout", type=positive_float, default=5.0,
                    help="stop after this many seconds without a byte (default 5)")
    sp.set_defaults(func=cmd_estimate)

    cg = subparsers.add_parser("codegen", help="generate C code")
    cgs = cg.add_subparsers(dest="target", required=True)
    est = cgs.add_parser("estimator", help="self-contained C99 tracking estimator + CSV driver")
    add_case_args(est)
    _common(est)
    est.add_argument("--out", required=True, help="output directory (never the source tree)")
    est.add_argument("--name", default="factsdse_est", help="C prefix and file stem")
    est.add_argument("--block-size", type=nonnegative_int, default=64, help="channels per sequential block (0: full S)")
    est.add_argument("--compile", action="store_true", help="also build the driver with the system compiler")
    est.set_defaults(func=cmd_codegen_estimator)
