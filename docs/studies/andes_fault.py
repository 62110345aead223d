"""A bolted fault with a line trip on kundur (GENROU machines only), ours against ANDES 2.0.

Usage::

    python docs/studies/andes_fault.py            # needs `pip install andes`; rewrites andes_fault.csv
    python docs/studies/andes_fault.py --compare  # ours against the stored CSV (no ANDES needed)

Kundur's two-area RAW (ANDES's ``kundur.raw``) with the GENROU records of ``kundur_full.dyr``
(constant field voltage and mechanical input), PV set points the generators' VS (as ANDES); a
fault at bus 8 through 1e-4j pu from 1.0 s to 1.1 s, line 7-8 (circuit 1) tripped at clearing;
10 s at 1/120 s.  ANDES's rotor angles relative to G1 and bus voltage magnitudes, every 0.05 s,
are stored in ``docs/studies/andes_fault.csv``.

Our machines follow PSS/E's swing equation (mechanical power over speed); ANDES's take a
constant torque.  ``ours(andes_form=True)`` swaps in ANDES's swing equation for the comparison
of the implementations (found: 1e-4 rad, 1.5e-4 pu); the PSS/E form differs from ANDES by up to
0.03 rad on a 0.6 rad swing (docs/validation.md).
"""
from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import andes_modes as am  # noqa: E402

CSV = Path(__file__).resolve().parent / "andes_fault.csv"
RAW, DYR = "andes/kundur.raw", "andes/kundur_full.dyr"
FAULT_BUS, T_FAULT, T_CLEAR, TRIP = 8, 1.0, 1.1, (7, 8)
T_END, DT, EVERY = 10.0, 1 / 120, 0.05


def _dyr() -> Path:
    return am.machine_dyr(am.DATA / DYR, Path(tempfile.mkdtemp()) / "kundur_genrou.dyr")


def andes_run() -> dict:
    import andes
    andes.config_logger(stream_level=40)
    ss = andes.load(str(am.DATA / RAW), addfile=str(_dyr()), setup=False, no_output=True, default_config=True)
    line = [i for i, a, b in zip(ss.Line.idx.v, ss.Line.bus1.v, ss.Line.bus2.v) if (a, b) == TRIP][0]
    ss.add("Fault", {"bus": FAULT_BUS, "tf": T_FAULT, "tc": T_CLEAR, "xf": 1e-4, "rf": 0.0})
    ss.add("Toggle", {"model": "Line", "dev": line, "t": T_CLEAR})
    ss.setup()
    ss.PFlow.run()
    ss.TDS.config.tf, ss.TDS.config.tstep, ss.TDS.config.no_tqdm = T_END, DT, 1
    ss.TDS.run()
    t = np.asarray(ss.dae.ts.t)
    d = np.asarray(ss.dae.ts.x)[:, ss.GENROU.delta.a]
    v = np.asarray(ss.dae.ts.y)[:, ss.Bus.v.a]
    grid = np.round(np.arange(0.0, T_END + 1e-9, EVERY), 6)
    out = {"t": grid}
    gens = list(ss.GENROU.bus.v)
    for k, b in enumerate(gens[1:], start=1):
        out[f"G{b}-G{gens[0]}"] = np.interp(grid, t, d[:, k] - d[:, 0])
    for k, b in enumerate(ss.Bus.idx.v):
        out[f"V{b}"] = np.interp(grid, t, v[:, k])
    return out


def ours(andes_form: bool) -> dict:
    """Our run on the same grid of times (``andes_form``: ANDES's constant-torque swing equation)."""
    import modelgen.devices.genrou as genrou
    import modelgen.system as system
    from analysis.dynamics.events import Fault
    from analysis.dynamics.simulate import simulate
    from analysis.steady.operating_point import operating_point
    from cases.psse.convert import DyrTarget, from_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    from modelgen.devices import REGISTRY
    saved = genrou.swing_rhs
    if andes_form:
        genrou.swing_rhs = lambda Pm, Te, D, w: Pm - D * w - Te
    system._FUNCTION_CACHE.pop(genrou.GENROU, None)
    try:
        targets = {k: DyrTarget(v["table"], v["model"], v["columns"]) for k, v in REGISTRY.dyr_targets().items()}
        op = operating_point(from_psse(read_raw(am.DATA / RAW), read_dyr(_dyr()), targets=targets, pv_setpoint="vs"))
        tr = simulate(op, [Fault(FAULT_BUS, T_FAULT, T_CLEAR - T_FAULT, impedance=1e-4j, trip_branch=TRIP)],
                      t_end=T_END, dt=DT, sample_rate=1 / DT, compiled=False)
    finally:
        genrou.swing_rhs = saved
        system._FUNCTION_CACHE.pop(genrou.GENROU, None)
    grid = np.round(np.arange(0.0, T_END + 1e-9, EVERY), 6)
    out = {"t": grid}
    ref = tr.channel("G1.delta")[0]
    for b in (2, 3, 4):
        out[f"G{b}-G1"] = np.interp(grid, tr.t, tr.channel(f"G{b}.delta")[0] - ref)
    for b in op.case.buses["number"]:
        out[f"V{int(b)}"] = np.interp(grid, tr.t, tr.channel(f"V{int(b)}.mag")[0])
    return out


def read_stored() -> dict:
    with CSV.open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def differences(ref: dict, mine: dict) -> tuple[float, float]:
    """(max |angle difference| rad, max |V difference| pu away from the switching instants)."""
    away = (np.abs(ref["t"] - T_FAULT) > 0.02) & (np.abs(ref["t"] - T_CLEAR) > 0.02)
    da = max(np.max(np.abs(ref[k] - mine[k])) for k in ref if k.startswith("G"))
    dv = max(np.max(np.abs(ref[k] - mine[k])[away]) for k in ref if k.startswith("V"))
    return float(da), float(dv)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", action="store_true", help="ours against the stored CSV (no ANDES run)")
    args = ap.parse_args(argv)
    ref = read_stored() if args.compare else andes_run()
    if not args.compare:
        with CSV.open("w", newline="") as fh:
            fh.write("# ANDES 2.0 TDS of kundur (GENROU only): fault at bus 8 1.0-1.1 s, line 7-8 tripped; "
                     "written by docs/studies/andes_fault.py\n")
            w = csv.writer(fh)
            w.writerow(list(ref))
            for i in range(len(ref["t"])):
                w.writerow([f"{ref[k][i]:.7g}" for k in ref])
    for form in (True, False):
        da, dv = differences(ref, ours(form))
        print(f"ours ({'ANDES' if form else 'PSS/E'} swing equation): max |d angle| {da:.2e} rad, "  # noqa: T201
              f"max |dV| {dv:.2e} pu")
    return 0


if __name__ == "__main__":
    sys.exit(main())
