"""Power flow of the imported PSS/E cases, ours against ANDES 2.0 (the stored reference).

Usage::

    python docs/studies/andes_powerflow.py            # needs `pip install andes`; rewrites andes_powerflow.csv
    python docs/studies/andes_powerflow.py --compare  # ours against the stored CSV (no ANDES needed)

Each RAW file alone (no DYR), both tools holding the generators' scheduled VS at PV buses (ANDES's
reading of a RAW; ``pv_setpoint="vs"`` here), no Q limits in either (ANDES's ``pv2pq`` is off by
default; ours is off unless asked), switched shunts at their initial susceptance.  ANDES's
Newton-Raphson is run to a mismatch of 1e-12 pu.  Its bus voltage magnitudes and angles (relative
to the slack bus) are written to ``docs/studies/andes_powerflow.csv`` (case, bus, v, a; 10
significant digits); ``tests/test_andes_reference.py`` compares ours with that file.  The issue's
target is 1e-6 pu.

Ours is compared twice: as read by our converter (PSS/E's definitions), and "with ANDES's reading"
(:func:`andes_reading`), the two places where ANDES 2.0 departs from PSS/E's data definitions:

* every ``Line`` (lines and transformers) has the series admittance ``u/((r + 1e-8) + j(x + 1e-8))``
  (``andes/models/line/line.py``, ``yhk``: a guard against r = x = 0), where PSS/E uses
  :math:`1/(R + jX)`.  On wecc's 3e-4 pu lines this moves the angles by up to 9e-6 rad;
* a two-winding transformer's magnetizing admittance (CM = 1: MAG1 + jMAG2, pu on the system base)
  is the shunt at the winding-1 bus (POM v33 sec. 5.2, as in ``cases/psse/convert.py``, and as
  PowerModels.jl's PSS/E parser reads it: ``g_fr``/``b_fr``, nothing at the winding-2 end); ANDES's
  ``_parse_transf_v33`` makes MAG2 the line charging ``b`` (half at each end) and drops MAG1.
  ACTIVSg2000 has one such transformer (7161-7292, MAG2 = 1.63e-3 pu).

ANDES's three-winding reading (its ``Line`` takes the from-side shunt at both ends, so the
magnetizing admittance would appear at bus I and at the star bus) does not arise: none of these
cases has a three-winding transformer with a magnetizing admittance (:func:`andes_reading` refuses one).
"""
from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from andes_common import DATA, ROOT  # noqa: E402

CSV = ROOT / "docs" / "studies" / "andes_powerflow.csv"
CASES = {
    "kundur": DATA / "andes" / "kundur.raw",
    "ieee14": DATA / "andes" / "ieee14.raw",
    "ieee39": DATA / "psse" / "IEEE_39_bus.RAW",
    "npcc": DATA / "andes" / "npcc.raw",
    "wecc": DATA / "andes" / "wecc.raw",
    "ACTIVSg2000": DATA / "psse" / "ACTIVSg2000.RAW",
}


def andes_power_flow(raw: Path) -> dict[int, tuple[float, float]]:
    """ANDES's solution of ``raw``: bus number -> (|V| pu, angle rad relative to the slack)."""
    import andes
    andes.config_logger(stream_level=40, file=False, log_path=tempfile.gettempdir())  # no mkdtemp per call
    with tempfile.TemporaryDirectory():
        ss = andes.load(str(raw), setup=False, no_output=True, default_config=True)
        ss.setup()
        ss.PFlow.config.tol = 1e-12
        ss.PFlow.run()
    if not ss.PFlow.converged:
        raise RuntimeError(f"ANDES power flow of {raw} did not converge")
    slack = ss.Bus.idx.v.index(ss.Slack.bus.v[0])
    a = np.asarray(ss.Bus.a.v) - ss.Bus.a.v[slack]
    return {int(b): (float(v), float(x)) for b, v, x in zip(ss.Bus.idx.v, ss.Bus.v.v, a)}


#: ANDES's guard added to every Line's r and x (pu) before inverting the series impedance
ANDES_Z_GUARD = 1e-8


def andes_reading(case, records):
    """``case`` (from :func:`cases.psse.convert.from_psse` of ``records``) as ANDES 2.0 reads the RAW.

    Every branch's r and x plus :data:`ANDES_Z_GUARD`; each in-service two-winding transformer's
    magnetizing admittance taken off its winding-1 bus shunt, MAG2 made the branch's charging
    susceptance (half at each end) and MAG1 dropped.  Raises ``NotImplementedError`` for what
    ANDES reads otherwise and is not emulated here (CM = 2, a three-winding magnetizing admittance).
    """
    br, buses = case.branches, case.buses
    b = np.array(br["b"], dtype=float)
    g_sh, b_sh = np.array(buses["g_shunt"], dtype=float), np.array(buses["b_shunt"], dtype=float)
    pos = case.bus_index()
    used: set[int] = set()
    for tr in records.two_winding:
        if tr.STAT != 1 or (tr.MAG1 == 0 and tr.MAG2 == 0):
            continue
        if tr.CM != 1:
            raise NotImplementedError(f"transformer {tr.I}-{tr.J} (line {tr.line}): CM = {tr.CM}")
        rows = [int(k) for k in np.flatnonzero((br["from_bus"] == tr.I) & (br["to_bus"] == tr.J) & (b == 0))
                if int(k) not in used]
        if not rows:
            raise RuntimeError(f"transformer {tr.I}-{tr.J} (line {tr.line}): no branch row found")
        used.add(rows[0])
        g_sh[pos[tr.I]] -= tr.MAG1
        b_sh[pos[tr.I]] -= tr.MAG2
        b[rows[0]] = tr.MAG2
    for tr in records.three_winding:
        if tr.STAT != 0 and (tr.MAG1 != 0 or tr.MAG2 != 0):
            raise NotImplementedError(f"three-winding transformer {tr.I}-{tr.J}-{tr.K} (line {tr.line}): "
                                      f"magnetizing admittance")
    return case.replace(branches=br.replace(r=br["r"] + ANDES_Z_GUARD, x=br["x"] + ANDES_Z_GUARD, b=b),
                        buses=buses.replace(g_shunt=g_sh, b_shunt=b_sh))


def ours(raw: Path, *, andes: bool = False) -> dict[int, tuple[float, float]]:
    """Our solution of ``raw`` (PV buses at VS): bus number -> (|V|, angle rad relative to the slack).

    ``andes=True``: the case in :func:`andes_reading`.
    """
    from analysis.steady.powerflow import solve_power_flow
    from cases.psse.convert import from_psse
    from cases.psse.raw import read_raw
    records = read_raw(raw)
    case = from_psse(records, pv_setpoint="vs", on_unsupported="skip")
    if andes:
        case = andes_reading(case, records)
    pf = solve_power_flow(case, tol=1e-12)
    slack = int(np.flatnonzero(np.asarray(case.buses["kind"]) == 1)[0])        # kind 1: the slack (FORMAT.md)
    ang = np.angle(pf.v) - np.angle(pf.v[slack])
    ang = (ang + np.pi) % (2 * np.pi) - np.pi
    return {int(b): (float(abs(v)), float(x)) for b, v, x in zip(case.buses["number"], pf.v, ang)}


def compare(ref: dict, mine: dict) -> tuple[float, float, int]:
    """(max |ΔV| pu, max |Δθ| rad, buses compared) over the buses both have."""
    common = sorted(set(ref) & set(mine))
    dv = max(abs(ref[b][0] - mine[b][0]) for b in common)
    da = max(abs((ref[b][1] - mine[b][1] + np.pi) % (2 * np.pi) - np.pi) for b in common)
    return dv, da, len(common)


def read_csv(path: Path = CSV) -> dict[str, dict[int, tuple[float, float]]]:
    """The stored ANDES solutions: case -> bus -> (v, a)."""
    out: dict = {}
    with path.open() as fh:
        for r in csv.DictReader(line for line in fh if not line.startswith("#")):
            out.setdefault(r["case"], {})[int(r["bus"])] = (float(r["v"]), float(r["a"]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", action="store_true", help="ours against the stored CSV (no ANDES)")
    ap.add_argument("cases", nargs="*", default=list(CASES))
    args = ap.parse_args(argv)
    if not args.compare:
        rows = []
        for name in args.cases:
            for b, (v, a) in sorted(andes_power_flow(CASES[name]).items()):
                rows.append((name, b, v, a))
        with CSV.open("w", newline="") as fh:
            fh.write("# ANDES 2.0 power flow (PFlow, tol 1e-12, PV at VS, no Q limits) of the RAW files; "
                     "written by docs/studies/andes_powerflow.py\n")
            w = csv.writer(fh)
            w.writerow(["case", "bus", "v", "a"])
            for name, b, v, a in rows:
                w.writerow([name, b, f"{v:.10g}", f"{a:.10g}"])
    stored = read_csv()
    print(f"{'case':12s} {'buses':>6s} {'max |dV| pu':>12s} {'max |dtheta| rad':>17s}   "
          f"{'with ANDES reading: |dV|':>25s} {'|dtheta|':>9s}")
    for name in args.cases:
        dv, da, n = compare(stored[name], ours(CASES[name]))
        dva, daa, _ = compare(stored[name], ours(CASES[name], andes=True))
        print(f"{name:12s} {n:6d} {dv:12.2e} {da:17.2e}   {dva:25.2e} {daa:9.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
