"""Benchmark: ACTIVSg2000 (full DYR) after a bolted fault with a tie-line trip, 20 s at 1/120 s.

The case: ``../shared/data/psse/ACTIVSg2000.RAW`` + ``ACTIVSg2000_dynamics.dyr`` through
:func:`cases.psse.convert.convert_psse` with ``on_unsupported="skip"`` and the system built with
``on_limit_violation="widen"`` (as ``factsdse simulate --raw ... --dyr ... --on-unsupported skip
--on-limit-violation widen``).  The disturbance: the shipped scenario
``analysis/dynamics/scenarios/activsg2000-fault-bus6161.toml`` (bolted fault at 500 kV bus 6161 at
1 s, cleared after six cycles by tripping the 500 kV tie 6161-7018; 20 s after the fault).

Timed: a built :class:`~analysis.dynamics.simulate.Simulator` to the end of ``advance_to`` (the
generated C built or loaded by a first, uncounted run), medians of ``--repeat`` runs, each
instrumented: C residual, C Jacobian, LU factorizations, linear solves, and the rest (Python per
step and per iteration).  Printed: steps, Newton iterations, factorizations, residual and
Jacobian evaluations, limiter changes; the time to build the
:class:`~analysis.dynamics.trajectory.Trajectory`; the peak resident memory of the whole process
(``resource.getrusage``).  ``--andes``: ours and ANDES 2.0 (one run) on the RAW with the DYR
reduced to the records ANDES initializes (:func:`andes_once`), to ``--andes-t-end`` (3 s: ANDES
takes minutes per simulated second here).

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_tds_large.py [--repeat 3] [--andes] [--json]
"""
from __future__ import annotations

import argparse
import json
import logging
import resource
import statistics
import tempfile
import time
from pathlib import Path

import simtiming

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "psse"
RAW, DYR = DATA / "ACTIVSg2000.RAW", DATA / "ACTIVSg2000_dynamics.dyr"
SCENARIO = ROOT / "analysis" / "dynamics" / "scenarios" / "activsg2000-fault-bus6161.toml"
DT = 1 / 120


def build(dyr: Path = DYR):
    """(operating point, seconds of import + conversion, seconds of power flow + initialization)."""
    from analysis.steady.operating_point import operating_point
    from cases.psse.convert import DyrTarget, convert_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    from modelgen.devices import REGISTRY
    targets = {k: DyrTarget(v["table"], v["model"], v["columns"]) for k, v in REGISTRY.dyr_targets().items()}
    t0 = time.perf_counter()
    conv = convert_psse(read_raw(RAW), read_dyr(dyr), on_unsupported="skip", targets=targets)
    t1 = time.perf_counter()
    op = operating_point(conv.case, system_kwargs={"on_limit_violation": "widen"})
    return op, t1 - t0, time.perf_counter() - t1


def ours_once(op, scenario, *, instrument: bool = True, trajectory: bool = False, t_end: float | None = None):
    """(wall s of advance_to, counters (with ``cpu_s``, the process CPU time of advance_to),
    {part: [s, calls]}, seconds to build the trajectory or None)."""
    from analysis.dynamics.simulate import Simulator
    sim = Simulator(op, dt=DT, compiled=True, sample_rate=100.0)
    if not sim.compiled:
        raise SystemExit("no C compiler: the compiled simulator is what this benchmark measures")
    for ev in scenario.events:
        sim.add_event(ev)
    parts = simtiming.instrument(sim) if instrument else {}
    t0, c0 = time.perf_counter(), time.process_time()
    sim.advance_to(scenario.t_end if t_end is None else t_end)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    traj_s = None
    if trajectory:
        t0 = time.perf_counter()
        sim.trajectory()
        traj_s = time.perf_counter() - t0
    return wall, {**sim.stats, "linear_solver": sim.linear_solver, "cpu_s": cpu}, parts, traj_s


#: DYR models of ACTIVSg2000 that ANDES 2.0 initializes (found by trial, see :func:`andes_once`).
ANDES_MODELS = ("GENROU", "GENSAL", "GGOV1", "IEEEG1", "EXPIC1", "IEEET1", "ESAC6A", "SCRX", "ESDC2A", "IEEEST")


def reduced_dyr(dst: Path) -> Path:
    """``dst``: the ACTIVSg2000 DYR records of :data:`ANDES_MODELS` (stabilizers only where their
    exciter is kept; ``docs/studies/andes_common.filter_dyr``)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("andes_common", ROOT / "docs" / "studies" / "andes_common.py")
    ac = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ac)
    return ac.filter_dyr(DYR, dst, ANDES_MODELS)


def andes_once(scenario, dyr: Path, t_end: float) -> dict:
    """ANDES 2.0 on the RAW + ``dyr`` with the scenario's fault and trip, to ``t_end`` (numba on
    when installed; its step control shortens the 1/120 s step around the fault, down to 1e-4 s).

    On the full DYR ANDES 2.0 stops in its TDS initialization: an ``IndexError`` in the limit
    adjustment of ESDC1A's anti-windup limiter (12 exciters); without ESDC1A its initialization
    fails (ESST4B ``vout`` and EXAC1/EXAC2/ESAC1A equations left with residuals, HYGOV gates
    clamped at GMAX); :data:`ANDES_MODELS` (without ESDC1A, ESST4B, EXAC1, EXAC2, ESAC1A, HYGOV)
    initializes.  Its angle-separation stop (``TDS.criteria``) trips at the first step on this
    case and is turned off.  Returns what it loaded and the TDS wall time; an exception is
    reported, not raised.
    """
    import importlib.util

    import andes
    andes.config_logger(stream_level=40, file=False, log_path=tempfile.gettempdir())  # no mkdtemp per call
    logging.getLogger("andes").propagate = False      # its DEBUG records would reach our root handler
    numba = importlib.util.find_spec("numba") is not None
    out: dict = {"numba": numba, "dyr": str(dyr)}
    fault = scenario.events[0]
    try:
        t0 = time.perf_counter()
        ss = andes.load(str(RAW), addfile=str(dyr), setup=False, no_output=True, default_config=True,
                        config_option=["Runtime.numba=1"] if numba else [])
        f, t = fault.trip_branch[:2]
        line = [i for i, a, b in zip(ss.Line.idx.v, ss.Line.bus1.v, ss.Line.bus2.v) if {a, b} == {f, t}][0]
        ss.add("Fault", {"bus": fault.bus, "tf": fault.t, "tc": fault.t + fault.duration, "xf": 1e-6, "rf": 0.0})
        ss.add("Toggle", {"model": "Line", "dev": line, "t": fault.t + fault.duration})
        ss.setup()
        out["models"] = {name: m.n for name, m in ss.models.items() if m.n and m.group in
                         ("SynGen", "Exciter", "TurbineGov", "PSS")}
        ok = ss.PFlow.run()
        out["setup_s"] = time.perf_counter() - t0
        if not ok:
            out["error"] = "ANDES power flow did not converge"
            return out
        ss.TDS.config.tf, ss.TDS.config.tstep, ss.TDS.config.no_tqdm = t_end, DT, 1
        ss.TDS.config.criteria = 0
        t1 = time.perf_counter()
        ss.TDS.run()
        out["tds_s"] = time.perf_counter() - t1
        out["t_reached"] = float(ss.dae.t)
        out["exit_code"] = int(ss.exit_code)
    except Exception as exc:               # noqa: BLE001 - reported, the benchmark goes on
        out["error"] = f"{type(exc).__name__}: {exc}"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="counted runs of ours (default 3)")
    ap.add_argument("--andes", action="store_true",
                    help="also run ours and ANDES 2.0 (once) on the DYR ANDES initializes, to --andes-t-end")
    ap.add_argument("--andes-t-end", type=float, default=3.0,
                    help="simulated end time of the ANDES comparison (s; default 3: ANDES needs minutes per s)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    from analysis.dynamics.events import load_scenario
    scenario = load_scenario(SCENARIO)
    op, import_s, op_s = build()
    t0 = time.perf_counter()
    ours_once(op, scenario, instrument=False)         # builds or loads the generated C
    first_s = time.perf_counter() - t0
    runs = [ours_once(op, scenario, trajectory=(i == 0)) for i in range(args.repeat)]
    walls = [r[0] for r in runs]
    k = walls.index(statistics.median(walls)) if args.repeat % 2 else 0
    wall, counters, parts, _ = runs[k]
    out = {"case": "ACTIVSg2000 + full DYR (unsupported skipped, violated limits widened)",
           "scenario": scenario.name, "simulated_s": scenario.t_end, "dt": DT, "n_z": op.system.n_z,
           "ours": {**simtiming.stats(walls), "counters": counters, "import_s": import_s, "operating_point_s": op_s,
                    "first_run_with_setup_s": first_s, "trajectory_s": runs[0][3],
                    "real_time_factor": scenario.t_end / statistics.median(walls),
                    "cpu_s": simtiming.stats([r[1]["cpu_s"] for r in runs])},
           "parts_of_median_run": {k: {"s": v[0], "calls": v[1]} for k, v in parts.items()},
           "median_run_s": wall}
    if args.andes:                                   # both on the DYR ANDES initializes
        import tempfile
        dyr = reduced_dyr(Path(tempfile.mkdtemp()) / "ACTIVSg2000_andes_models.dyr")
        op_r = build(dyr)[0]
        ours_once(op_r, scenario, instrument=False, t_end=args.andes_t_end)
        red = [ours_once(op_r, scenario, instrument=False, t_end=args.andes_t_end)[0] for _ in range(args.repeat)]
        out["ours_reduced_dyr"] = {**simtiming.stats(red), "t_end": args.andes_t_end}
        out["andes"] = andes_once(scenario, dyr, args.andes_t_end)
        if "tds_s" in out["andes"] and out["andes"].get("exit_code") == 0:
            out["ratio_andes_over_ours"] = out["andes"]["tds_s"] / out["ours_reduced_dyr"]["median"]
    out["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    o, c = out["ours"], out["ours"]["counters"]
    print(f"ACTIVSg2000 full DYR, {scenario.name}: {scenario.t_end:g} s at dt = 1/120 s (n_z = {out['n_z']}), "
          f"linear solver {c['linear_solver']}")
    print(f"  ours (compiled C): median {o['median']:.2f} s of {o['runs']} (min {o['min']:.2f}, max {o['max']:.2f}), "
          f"{o['real_time_factor']:.2f}x real time; process CPU time median {o['cpu_s']['median']:.2f} s "
          f"(min {o['cpu_s']['min']:.2f}; wall above CPU = waiting for a core on a shared machine)")
    print(f"  setup: import {o['import_s']:.2f} s, power flow + initialization {o['operating_point_s']:.2f} s, "
          f"first run with Simulator and C {o['first_run_with_setup_s']:.2f} s; trajectory "
          f"{o['trajectory_s']:.2f} s")
    print(f"  {c['steps']} steps, {c['newton_iterations']} Newton iterations, {c['factorizations']} "
          f"factorizations, {c['residual_evaluations']} residual and {c['jacobian_evaluations']} Jacobian "
          f"evaluations, {c['events']} events, {c['limiter_changes']} limiter changes")
    print(f"  where the time goes (the median run, {wall:.2f} s):")
    timed = 0.0
    for key, v in out["parts_of_median_run"].items():
        timed += v["s"]
        print(f"    {key:18s} {v['s']:.3f} s in {v['calls']} calls ({1e6 * v['s'] / max(v['calls'], 1):.0f} us each)")
    print(f"    {'the rest (Python)':18s} {max(wall - timed, 0.0):.3f} s (per step and iteration)")
    if args.andes:
        a = out["andes"]
        r = out["ours_reduced_dyr"]
        print(f"  on the DYR ANDES initializes ({', '.join(ANDES_MODELS)}), to t = {r['t_end']:g} s: ours median "
              f"{r['median']:.2f} s of "
              f"{r['runs']} (min {r['min']:.2f}, max {r['max']:.2f})")
        if "tds_s" in a and a.get("exit_code") == 0:
            print(f"  ANDES 2.0 (numba {'on' if a['numba'] else 'off'}, one run): TDS {a['tds_s']:.1f} s, setup "
                  f"{a['setup_s']:.1f} s; ANDES / ours = {out['ratio_andes_over_ours']:.1f}x; models {a['models']}")
        else:
            print(f"  ANDES 2.0: {a}")
    print(f"  peak resident memory of the process: {out['peak_rss_gb']:.2f} GiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
