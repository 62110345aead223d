"""Benchmark: ieee50 at 2x1700 MW, bolted fault at bus 7 (t = 5 s, 0.1 s), 20 s at dt = 1/120 s.

Reports the best of ``--repeat`` runs (the machine is shared) for the compiled
and the uncompiled path, their ratio, real-time factor, Newton iterations and
factorizations, the C compile time at -O1 and -O2 (fresh, in a temporary
cache), and with ``--profile`` the top functions of one compiled run.

    python benchmarks/bench_simulate.py [--repeat 5] [--profile] [--json]
"""
from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import tempfile
import time
from pathlib import Path

from analysis.dynamics.events import load_scenario
from analysis.dynamics.simulate import Simulator
from analysis.steady.operating_point import operating_point
from cases.catalog import load_case
from modelgen.codegen import assemble, compile_devices


def run(op, scenario, compiled: bool):
    sim = Simulator(op, compiled=compiled)
    for ev in scenario.events:
        sim.add_event(ev)
    t0 = time.perf_counter()
    sim.advance_to(scenario.t_end)
    return time.perf_counter() - t0, sim


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    sc = load_scenario("fault-bus7")
    op = operating_point(load_case(sc.case), sc.op_mw)
    out = {"case": "ieee50@1700", "scenario": sc.name, "simulated_s": sc.t_end, "dt": 1 / 120,
           "n_z": op.system.n_z}
    for compiled in (True, False):
        best, sim = min((run(op, sc, compiled) for _ in range(args.repeat)), key=lambda r: r[0])
        key = "compiled" if compiled else "uncompiled"
        out[key] = {"wall_s": best, "real_time_factor": sc.t_end / best, "compiled": sim.compiled,
                    **{k: sim.stats[k] for k in ("steps", "newton_iterations", "factorizations",
                                                 "residual_evaluations", "jacobian_evaluations")}}
    out["uncompiled_over_compiled"] = out["uncompiled"]["wall_s"] / out["compiled"]["wall_s"]
    sf = assemble(op.system)
    with tempfile.TemporaryDirectory() as tmp:
        for opt in ("-O1", "-O2"):
            res = compile_devices(op.system, sf, opt=opt, directory=Path(tmp), force=True)
            out[f"compile_s{opt}"] = None if res is None else res.compile_s
    if args.profile:
        sim = Simulator(op, compiled=True)
        for ev in sc.events:
            sim.add_event(ev)
        prof = cProfile.Profile()
        prof.enable()
        sim.advance_to(sc.t_end)
        prof.disable()
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(8)
        out["profile"] = buf.getvalue()
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    c, u = out["compiled"], out["uncompiled"]
    print(f"ieee50 fault-bus7, {sc.t_end:g} s at dt = 1/120 s ({c['steps']} steps, n_z = {out['n_z']})")
    for name, r in (("compiled C ", c), ("CasADi VM  ", u)):
        print(f"  {name}: {r['wall_s']:.3f} s wall = {r['real_time_factor']:.0f}x real time; "
              f"{r['newton_iterations']} Newton iterations, {r['factorizations']} factorizations")
    print(f"  uncompiled / compiled = {out['uncompiled_over_compiled']:.2f}")
    print(f"  C compile time: -O1 {out['compile_s-O1']:.2f} s, -O2 {out['compile_s-O2']:.2f} s")
    if args.profile:
        print(out["profile"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
