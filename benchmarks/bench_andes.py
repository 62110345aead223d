"""Benchmark: npcc (full DYR) after a bolted fault with a line trip, 20 s at 1/120 s, ours against ANDES 2.0.

Both tools run the same files in the same process: ANDES's ``npcc.raw`` + ``npcc_full.dyr``
(GENROU x27, GENCLS x21, IEEEX1 x24, TGOV1 x29) from ``../shared/data/andes``, PV set points the
generators' VS, a fault at bus 37 through 1e-4j pu from 1.0 s to 1.1 s, line 37-38 opened at
clearing, 20 s at dt = 1/120 s.  Ours: the compiled simulator (generated C, cached), timed from a
built :class:`~analysis.dynamics.simulate.Simulator` to the end of ``advance_to``; ANDES: its
``TDS.run()`` (which includes its TDS initialization) with numba on when it is installed
(``Runtime.numba=1``; the first run, which loads or compiles the numba cache, is a warm-up and is
not counted).  Printed: the median (and min, max) of ``--repeat`` runs of each, their ratio, the
setup times (ours: case, power flow, initialization and the Simulator; ANDES: load, setup, power
flow), and where our time goes: residual and Jacobian evaluations (generated C), LU
factorizations, linear solves (the compiled triangular-solve kernel), and the rest (Python per
step and per Newton iteration).

    python benchmarks/bench_andes.py [--repeat 5] [--andes-repeat 3] [--andes-without-numba] [--json]
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import tempfile
import time
from pathlib import Path

import simtiming

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "andes"
RAW, DYR = DATA / "npcc.raw", DATA / "npcc_full.dyr"
FAULT_BUS, TRIP, T_FAULT, T_CLEAR, T_END, DT = 37, (37, 38), 1.0, 1.1, 20.0, 1 / 120


def ours_once(op, *, instrument: bool = False) -> tuple[float, dict, dict]:
    """(wall s of advance_to, the simulator's counters, {part: [s, calls]} when instrumented)."""
    from analysis.dynamics.events import Fault
    from analysis.dynamics.simulate import Simulator
    sim = Simulator(op, dt=DT, compiled=True, sample_rate=100.0)
    if not sim.compiled:
        raise SystemExit("no C compiler: the compiled simulator is what this benchmark measures")
    sim.add_event(Fault(FAULT_BUS, T_FAULT, T_CLEAR - T_FAULT, impedance=1e-4j, trip_branch=TRIP))
    parts = simtiming.instrument(sim) if instrument else {}
    t0 = time.perf_counter()
    sim.advance_to(T_END)
    wall = time.perf_counter() - t0
    return wall, dict(sim.stats), parts


def andes_once(dyr: Path, numba: bool) -> tuple[float, float]:
    """(wall s of TDS.run, wall s of load + setup + power flow) of one ANDES run."""
    import andes
    andes.config_logger(stream_level=40, file=False, log_path=tempfile.gettempdir())  # no mkdtemp per call
    t0 = time.perf_counter()
    ss = andes.load(str(RAW), addfile=str(dyr), setup=False, no_output=True, default_config=True,
                    config_option=["Runtime.numba=1"] if numba else [])
    line = [i for i, f, t in zip(ss.Line.idx.v, ss.Line.bus1.v, ss.Line.bus2.v) if {f, t} == set(TRIP)][0]
    ss.add("Fault", {"bus": FAULT_BUS, "tf": T_FAULT, "tc": T_CLEAR, "xf": 1e-4, "rf": 0.0})
    ss.add("Toggle", {"model": "Line", "dev": line, "t": T_CLEAR})
    ss.setup()
    ss.PFlow.run()
    ss.TDS.config.tf, ss.TDS.config.tstep, ss.TDS.config.no_tqdm = T_END, DT, 1
    t1 = time.perf_counter()
    ss.TDS.run()
    t2 = time.perf_counter()
    if ss.exit_code != 0 or abs(float(ss.dae.t) - T_END) > 1e-6:
        raise SystemExit(f"ANDES's TDS stopped at t = {float(ss.dae.t):g} s (exit code {ss.exit_code})")
    return t2 - t1, t1 - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of ours (default 5)")
    ap.add_argument("--andes-repeat", type=int, default=3, help="counted runs of ANDES (default 3)")
    ap.add_argument("--andes-without-numba", action="store_true",
                    help="also time ANDES with numba off (--andes-repeat runs)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from analysis.steady.operating_point import operating_point
    spec = importlib.util.spec_from_file_location("andes_common", ROOT / "docs" / "studies" / "andes_common.py")
    ac = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ac)
    dyr = ac.filter_dyr(DYR, Path(tempfile.mkdtemp()) / "npcc_full.dyr", ("GENROU", "GENCLS", "IEEEX1", "TGOV1"))
    numba = importlib.util.find_spec("numba") is not None

    t0 = time.perf_counter()
    op = operating_point(ac.our_case(RAW, dyr))
    op_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ours_once(op)                                    # builds or loads the generated C
    first_s = time.perf_counter() - t0
    walls, stats = [], {}
    for _ in range(args.repeat):
        w, stats, _ = ours_once(op)
        walls.append(w)
    instr_s, _, parts = ours_once(op, instrument=True)

    andes_once(dyr, numba)                           # warm-up: numba cache, imports
    runs = [andes_once(dyr, numba) for _ in range(args.andes_repeat)]
    a_walls, a_setup = [r[0] for r in runs], [r[1] for r in runs]
    plain = [andes_once(dyr, False)[0] for _ in range(args.andes_repeat)] if args.andes_without_numba and numba else []

    out = {"case": "npcc + npcc_full.dyr", "simulated_s": T_END, "dt": DT, "n_z": op.system.n_z,
           "ours": {**simtiming.stats(walls), "counters": stats, "operating_point_s": op_s,
                    "first_run_with_setup_s": first_s},
           "andes": {**simtiming.stats(a_walls), "numba": numba, "setup_s": statistics.median(a_setup)},
           "parts": {k: {"s": v[0], "calls": v[1]} for k, v in parts.items()}, "instrumented_run_s": instr_s}
    out["ratio_andes_over_ours"] = out["andes"]["median"] / out["ours"]["median"]
    if plain:
        out["andes_without_numba"] = simtiming.stats(plain)
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    o, a = out["ours"], out["andes"]
    print(f"npcc full DYR, fault at bus {FAULT_BUS} {T_FAULT}-{T_CLEAR} s, line {TRIP[0]}-{TRIP[1]} tripped, "
          f"{T_END:g} s at dt = 1/120 s (n_z = {out['n_z']})")
    print(f"  ours (compiled C): median {o['median']:.3f} s of {o['runs']} (min {o['min']:.3f}, max {o['max']:.3f}); "
          f"setup: operating point {o['operating_point_s']:.2f} s, first run with Simulator and C "
          f"{o['first_run_with_setup_s']:.2f} s")
    print(f"  ANDES 2.0 (numba {'on' if numba else 'NOT INSTALLED: off'}): median {a['median']:.3f} s of "
          f"{a['runs']} (min {a['min']:.3f}, max {a['max']:.3f}); load + setup + power flow {a['setup_s']:.2f} s")
    if plain:
        p = out["andes_without_numba"]
        print(f"  ANDES 2.0 with numba off: median {p['median']:.3f} s of {p['runs']} (min {p['min']:.3f}, "
              f"max {p['max']:.3f})")
    print(f"  ANDES / ours = {out['ratio_andes_over_ours']:.1f}x (medians, ANDES with numba "
          f"{'on' if numba else 'off'})")
    c = o["counters"]
    print(f"  ours: {c['steps']} steps, {c['newton_iterations']} Newton iterations, {c['factorizations']} "
          f"factorizations, {c['residual_evaluations']} residual and {c['jacobian_evaluations']} Jacobian "
          f"evaluations, {c['events']} events")
    total = out["instrumented_run_s"]
    print(f"  where our time goes (one instrumented run, {total:.3f} s):")
    timed = 0.0
    for k, v in out["parts"].items():
        timed += v["s"]
        print(f"    {k:18s} {v['s']:.3f} s in {v['calls']} calls ({1e6 * v['s'] / max(v['calls'], 1):.1f} us each)")
    print(f"    {'the rest (Python)':18s} {max(total - timed, 0.0):.3f} s (Python per step and iteration)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
