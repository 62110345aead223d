"""``factsdse simulate CASE --scenario NAME|FILE [--op MW] [--plot out.png] [--json]``.

Runs a named scenario (``analysis/scenarios/*.toml``) or a scenario file on a
case.  ``CASE`` and ``--op`` override the scenario's own case and operating
point.  Prints a summary (or one JSON object with ``--json``: ``wall_s``,
``simulated_s``, ``steps``, ``newton_iterations``, ``factorizations``,
``compiled`` and more); a progress bar of simulated time goes to stderr when
it is a terminal.
"""
from __future__ import annotations

import json
import sys
import time

__all__ = ["register", "cmd_simulate", "ProgressBar"]


class ProgressBar:
    """Simulated-time progress on stderr (only when stderr is a terminal)."""

    def __init__(self, stream=None, width: int = 40):
        self.stream = stream or sys.stderr
        self.width = width
        self._last = 0.0

    def __call__(self, t: float, t_end: float) -> None:
        now = time.monotonic()
        if now - self._last < 0.1 and t < t_end:
            return
        self._last = now
        k = int(self.width * min(1.0, t / t_end))
        self.stream.write(f"\r[{'#' * k}{'.' * (self.width - k)}] {t:6.2f}/{t_end:g} s")
        if t >= t_end:
            self.stream.write("\n")
        self.stream.flush()


def cmd_simulate(args) -> int:
    from analysis.cli import _load
    from analysis.events import load_scenario
    from analysis.operating_point import operating_point
    from analysis.simulate import simulate
    scenario = load_scenario(args.scenario)
    if args.case_given:
        case = _load(args)
    else:
        from cases.catalog import load_case
        case = load_case(scenario.case)
    op_mw = args.op if args.op is not None else (scenario.op_mw if case.sweep else None)
    if args.op is not None and not case.sweep:
        raise ValueError(f"--op applies only to cases with an operating-point sweep; {case.name} has none")
    op = operating_point(case, op_mw)
    progress = ProgressBar() if (sys.stderr.isatty() and not args.json) else None
    traj = simulate(op, scenario, dt=args.dt, t_end=args.t_end, compiled=not args.no_compile,
                    sample_rate=args.sample_rate, progress=progress)
    if args.save:
        traj.save(args.save)
    if args.plot:
        channels = args.channels.split(",") if args.channels else _default_channels(traj)
        traj.plot(args.plot, channels, title=f"{case.name}: {scenario.name}")
    m = traj.meta
    keys = ("wall_s", "simulated_s", "steps", "newton_iterations", "factorizations", "compiled", "setup_s",
            "compile_s", "residual_evaluations", "jacobian_evaluations", "events", "limiter_changes", "dt")
    if args.json:
        out = {"case": case.name, "scenario": scenario.name, "op_mw": op_mw, **{k: m[k] for k in keys},
               "frames": len(traj.t), "log": [[t, s] for t, s in traj.log]}
        print(json.dumps(out))
        return 0
    print(f"{case.name}: {scenario.name} ({scenario.description or 'no description'})")
    print(f"  {m['simulated_s']:g} s simulated in {m['wall_s']:.3f} s wall "
          f"({m['simulated_s'] / m['wall_s']:.0f}x real time, {'compiled C' if m['compiled'] else 'CasADi VM'}); "
          f"{m['steps']} steps, {m['newton_iterations']} Newton iterations, {m['factorizations']} factorizations")
    for t, s in traj.log:
        print(f"  t = {t:8.4f} s  {s}")
    if args.plot:
        print(f"  plot: {args.plot}")
    if args.save:
        print(f"  trajectory: {args.save}")
    return 0


def _default_channels(traj) -> list[str]:
    if "G93" in traj.machines and "G139" in traj.machines:
        return ["G93.delta_rel", "G139.P"]
    return [f"{m}.delta_rel" for m in traj.machines if m != traj.reference][:4]


def register(subparsers, case_args) -> None:
    sp = subparsers.add_parser("simulate", help="nonlinear time-domain simulation of a scenario")
    case_args(sp)
    sp.add_argument("--scenario", required=True, help="built-in scenario name (e.g. fault-bus7) or a .toml/.json file")
    sp.add_argument("--plot", help="write a PNG of the monitored channels")
    sp.add_argument("--channels", help="comma-separated channels to plot (e.g. G93.delta_rel,G139.P,V7.mag)")
    sp.add_argument("--save", help="write the trajectory to an NPZ file")
    sp.add_argument("--dt", type=float, default=1 / 120, help="step length in s (default 1/120)")
    sp.add_argument("--t-end", type=float, help="simulated time in s (default: the scenario's)")
    sp.add_argument("--sample-rate", type=float, default=100.0, help="output frames per second (default 100)")
    sp.add_argument("--no-compile", action="store_true", help="use the CasADi virtual machine, not generated C")
    sp.set_defaults(func=cmd_simulate, case_given=None)
    # the case positional has a default (ieee50): tell whether the user typed one
    for action in sp._actions:
        if action.dest == "case":
            action.default = None
    sp.set_defaults(func=_with_case_flag)


def _with_case_flag(args) -> int:
    args.case_given = args.case is not None or bool(getattr(args, "data", None))
    if args.case is None:
        args.case = "ieee50"
    return cmd_simulate(args)
