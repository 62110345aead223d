"""ACTIVSg2000 against ANDES 2.0: the electromechanical modes and a bolted fault with a line trip.

Usage::

    nice -n 10 python docs/studies/andes_activsg2000.py [--t-end 5]   # needs ANDES; rewrites the CSVs
    python docs/studies/andes_activsg2000.py --compare                # ours against the stored CSVs

The case (both tools read the same two files, written by :func:`prepare`):

- the DYR ``../shared/data/psse/ACTIVSg2000_dynamics.dyr`` reduced to its machine records, no
  exciters, governors or stabilizers.  Its 410 GENROU records are kept as they are.  Its 25 GENSAL
  records become GENROU records with X'_q = X_q (and T'_q0 = :data:`TQ10` s; E'_d then has no input
  and stays at 0), in *both* tools.  ANDES 2.0 has no GENSAL, and ``andes_gensal.py`` shows that
  saturated GENSAL and GENROU with X'_q = X_q differ by design; these records are saturated.  So
  this case does not test our GENSAL.
- the RAW ``ACTIVSg2000.RAW`` with every in-service generator that has no machine record turned
  into a load of minus its PG, QG (the solved values, so the power flow is unchanged), and the PV
  buses left without an in-service generator made PQ (:func:`unmodelled_as_loads`).  Our converter
  does the same with ``on_unsupported="skip"``; ANDES would keep them as PV sources.
- only in-service machines, one per bus: at the 12 buses with several, all but the one of largest
  PG become loads too (:func:`shared_buses`: ANDES 2.0 has no rule for sharing a bus's Q; its
  power flow gave E_fd from -6.8 to 24 pu there and the modes differed by up to 0.9 %), and the
  machine left is ID '1' (:func:`machine_ids_to_one`).  137 generators become loads in all.
- PV set points: the generators' VS, in both tools (``andes_common.our_case``).

Found (``python docs/studies/andes_activsg2000.py``; ANDES 2.0, numba on):

- modes: ANDES's EIG takes 5 s on the 1770 states.  All 272 modes in 0.1-2.5 Hz pair one to one,
  max 4.0e-5 relative in frequency, 4.3e-3 points of damping (ours in ANDES's swing form).  In
  PSS/E's form: up to 1.1 % and 2.0 points, 221 of 272 within 0.5 % / 0.5 points.
- without exciters the operating point is unstable: 15 real eigenvalues > 0 (up to 6.8 1/s) in
  ours, on the most under-excited machines.  ANDES initializes 12 of them at the mirrored root
  (:func:`mirrored_machines`).
- TDS to 10 s (ANDES: 1324 s on the loaded machine; 5 s took 122 s alone): G3105 loses synchronism
  in both tools (7555 rad in ANDES by 10 s, ours 239 rad, 3.2 %, apart; at 5 s 11 of 1273 rad).
  The 15 other stored machines agree within 2.1e-3 rad (6.1e-4 at 5 s), the 16 buses within
  1.26e-3 pu.

Modes: ANDES's ``EIG`` (dense, timed), and ours from :func:`andes_modes.ours` (our dense A, our
machines' swing equation turned to ANDES's constant-torque form).  Every mode in 0.1-2.5 Hz is
stored in ``andes_activsg2000_modes.csv``.  The modes are paired one to one by frequency and
damping (:func:`match`).

TDS: a fault through 1e-4j pu at the 500 kV bus 6161 from 1.0 s to 1.1 s, the 500 kV branch
6161-7018 tripped at clearing (the shipped scenario ``activsg2000-fault-bus6161``), to ``--t-end``
s at 1/120 s, reference machine :data:`REFERENCE`.  ANDES's rotor angles and bus voltages, for 16
machines and 16 buses spread over the case, go to ``andes_tds_activsg2000.csv``
(``andes_tds.on_grid``).  ANDES's own angle-separation stop is off (it trips at the first step on
this case, ``benchmarks/bench_tds_large.py``).
"""
from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import andes_common as ac  # noqa: E402
import andes_modes as am  # noqa: E402
import andes_tds as tds  # noqa: E402

HERE = Path(__file__).resolve().parent
MODES_CSV = HERE / "andes_activsg2000_modes.csv"
RAW = ac.DATA / "psse" / "ACTIVSg2000.RAW"
DYR = ac.DATA / "psse" / "ACTIVSg2000_dynamics.dyr"
#: T'_q0 (s) given to the GENROU records made from GENSAL ones (any positive value: E'_d is decoupled)
TQ10 = 1.0
#: the reference machine's bus (the largest single machine at a bus, checked in :func:`prepare`)
REFERENCE = 7098
FAULT_BUS, TRIP = 6161, (6161, 7018)
T_END = 10.0
NAME = "activsg2000"
#: farthest pairing of two modes, |Δf|/f + |Δζ|/100 (:func:`match`)
MATCH_CUTOFF = 0.02


def _record(bus: int, ident: str, model: str, values) -> str:
    return f"{bus} '{model}' {ident} " + " ".join(repr(float(v)) for v in values) + " /"


def machine_dyr(dst: Path, exclude: set = frozenset()) -> tuple[Path, set]:
    """``dst``: the GENROU records of :data:`DYR` and its GENSAL records as GENROU with X'_q = X_q,
    of the generators in service (ANDES would keep the others' angles in its traces), but not
    those of the machines (bus, id) in ``exclude``; returns it and the set of (bus, id) written.

    GENSAL's CONs: T'd0 T''d0 T''q0 H D Xd Xq X'd X''d Xl S(1.0) S(1.2); GENROU's: T'd0 T''d0 T'q0
    T''q0 H D Xd Xq X'd X'q X''d Xl S(1.0) S(1.2).
    """
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    in_service = {(int(g.I), str(g.ID).strip()) for g in read_raw(RAW).generators if g.STAT == 1}
    out, machines = [], set()
    lines = DYR.read_text().splitlines()
    for r in read_dyr(DYR).records:
        if (int(r.bus), str(r.id).strip()) in exclude or (int(r.bus), str(r.id).strip()) not in in_service:
            continue
        if r.model == "GENROU":
            out.append("\n".join(lines[r.line - 1:r.last_line]))
        elif r.model == "GENSAL":
            p = [float(v) for v in r.params]
            if len(p) != 12:
                raise ValueError(f"{DYR}:{r.line}: GENSAL at bus {r.bus} has {len(p)} CONs, expected 12")
            out.append(_record(r.bus, r.id, "GENROU", p[:2] + [TQ10] + p[2:7] + [p[7], p[6]] + p[8:]))
        else:
            continue
        machines.add((int(r.bus), str(r.id).strip()))
    dst.write_text("\n".join(out) + "\n")
    return dst, machines


def unmodelled_as_loads(dst: Path, machines: set) -> tuple[Path, int]:
    """``dst``: :data:`RAW` with each in-service generator not in ``machines`` replaced by a load of
    minus its PG, QG, and the PV buses left without an in-service generator made PQ; returns it and
    the number of generators replaced.  The slack's generator must have a machine."""
    return ac.generators_as_loads(RAW, dst, lambda bus, gid, stat: stat == 1 and (bus, gid) not in machines, "G")


def shared_buses(machines: set) -> set:
    """The machines (bus, id) of ``machines`` in service at a bus with several, but the one of
    largest PG there: ANDES 2.0 has no rule for sharing a bus's Q (ours: the stored QG), and its
    power flow leaves those machines with Q that are far from the stored ones (E_fd from -6.8 to
    24 pu at buses 7400 and 7406), so all but one become loads in both tools."""
    from cases.psse.raw import read_raw
    at: dict = {}
    for g in read_raw(RAW).generators:
        key = (int(g.I), str(g.ID).strip())
        if g.STAT == 1 and key in machines:
            at.setdefault(key[0], []).append((g.PG, key))
    return {key for lst in at.values() if len(lst) > 1 for _, key in sorted(lst)[:-1]}


def machine_ids_to_one(raw: Path, dyr: Path, machines: set) -> dict:
    """Give each in-service machine of ``machines`` (one per bus left) the ID '1' in ``raw`` and
    ``dyr`` (rewritten in place; an out-of-service generator holding
    '1' there becomes 'Z1'), so that every machine is ``G<bus>`` in both tools
    (``andes_tds.ours``).  An ID names a machine, so neither tool's results change.  Returns the
    renaming {(bus, old id): new id}."""
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    gens = {(int(g.I), str(g.ID).strip()): g for g in read_raw(RAW).generators}
    rename: dict = {}
    for b in sorted({b for b, _ in machines}):
        kept = [k for k, g in gens.items() if k[0] == b and g.STAT == 1 and k in machines]
        if len(kept) > 1:
            raise ValueError(f"{RAW}: bus {b} keeps {len(kept)} machines, expected at most one")
        if kept and kept[0][1] != "1":
            rename[kept[0]] = "1"
            if (b, "1") in gens and gens[(b, "1")].STAT != 1:
                rename[(b, "1")] = "Z1"
    text = raw.read_text().splitlines()
    section = None
    for i, ln in enumerate(text):
        if "BEGIN GENERATOR DATA" in ln or "END OF GENERATOR DATA" in ln:
            section = "gen" if "BEGIN GENERATOR DATA" in ln else None
        elif section == "gen":
            f = ln.split(",")
            key = (int(f[0]), f[1].strip().strip("'").strip())
            if key in rename:
                f[1] = f"'{rename[key]}'"
                text[i] = ",".join(f)
    raw.write_text("\n".join(text) + "\n")
    lines = dyr.read_text().splitlines()
    for r in read_dyr(dyr).records:
        key = (int(r.bus), str(r.id).strip())
        if key in rename:
            head = lines[r.line - 1].split()
            if int(head[0]) != key[0] or head[2].strip("'") != key[1]:
                raise ValueError(f"{dyr}:{r.line}: expected '<bus> <model> <id>' of machine {key}")
            head[2] = rename[key]
            lines[r.line - 1] = " ".join(head)
    dyr.write_text("\n".join(lines) + "\n")
    return rename


def prepare(directory: Path) -> tuple[Path, Path, int]:
    """(RAW, DYR, generators made loads) of the compared case, written under ``directory``."""
    _, machines = machine_dyr(directory / "ACTIVSg2000_machines.dyr")
    shared = shared_buses(machines)
    dyr, machines = machine_dyr(directory / "ACTIVSg2000_machines.dyr", shared)
    raw, n = unmodelled_as_loads(directory / "ACTIVSg2000_machines.raw", machines)
    machine_ids_to_one(raw, dyr, machines)
    tds.CASES[NAME] = dict(raw=str(raw), dyr=str(dyr), models=("GENROU",), fault_bus=FAULT_BUS, trip=TRIP,
                           reference=REFERENCE, andes_criteria=0)
    return raw, dyr, n


def andes_modes(raw: Path, dyr: Path) -> tuple[list, dict]:
    """ANDES's modes in the band and {n_states, eig_s (the EIG routine's wall time)}."""
    ss = ac.andes_load(raw, dyr)
    ss.setup()
    ss.PFlow.run()
    t0 = time.perf_counter()
    ss.EIG.run()
    eig_s = time.perf_counter() - t0
    return am._band(np.asarray(ss.EIG.mu)), {"n_states": int(ss.dae.n), "eig_s": eig_s}


def mirrored_machines(ss) -> list[int]:
    """Buses of the ANDES GENROU machines (alone at their bus) initialized with E_fd < 0.

    ANDES 2.0's initialization of these lands on the mirrored root (δ + π, every flux and E_fd of
    the other sign), which the unsaturated and the saturated (S(|ψ''|)) GENROU equations allow and
    which behaves the same at the terminals; their stored angles are given the π back."""
    g = ss.GENROU
    buses = [int(b) for b in g.bus.v]
    return sorted(b for k, b in enumerate(buses) if g.vf.v[k] < 0 and buses.count(b) == 1)


def match(ref: list, mine: list, *, cutoff: float = MATCH_CUTOFF) -> list[tuple[int, int]]:
    """One-to-one pairs (index in ``ref``, index in ``mine``) minimizing the summed distance
    |Δf|/f + |Δζ|/100 (``scipy.optimize.linear_sum_assignment``); a mode whose best partner is
    farther than ``cutoff`` stays unpaired (each mode may pair with a dummy at that cost)."""
    from scipy.optimize import linear_sum_assignment
    fa, za = np.array([m[0] for m in ref]), np.array([m[1] for m in ref])
    fo, zo = np.array([m[0] for m in mine]), np.array([m[1] for m in mine])
    cost = np.abs(fa[:, None] - fo[None, :]) / fa[:, None] + np.abs(za[:, None] - zo[None, :]) / 100
    n, m = cost.shape
    padded = np.full((n + m, m + n), cutoff)
    padded[:n, :m] = cost
    padded[n:, m:] = 0.0
    r, c = linear_sum_assignment(padded)
    return [(i, j) for i, j in zip(r.tolist(), c.tolist()) if i < n and j < m and cost[i, j] < cutoff]


def mode_differences(ref: list, mine: list) -> dict:
    """Over the pairs of :func:`match`: max relative Δf, max Δζ (points), how many are within the
    issue's 0.5 % / 0.5 points; and the unpaired modes of each side."""
    pairs = match(ref, mine)
    df = [abs(mine[j][0] - ref[i][0]) / ref[i][0] for i, j in pairs]
    dz = [abs(mine[j][1] - ref[i][1]) for i, j in pairs]
    worst = max(range(len(pairs)), key=lambda k: dz[k])
    return {"n_ref": len(ref), "n_ours": len(mine), "matched": len(pairs), "max_df": max(df), "max_dz": max(dz),
            "worst": (ref[pairs[worst][0]], mine[pairs[worst][1]]),
            "within": sum(1 for a, b in zip(df, dz) if a <= 5e-3 and b <= 0.5),
            "unpaired_ref": [ref[i] for i in sorted(set(range(len(ref))) - {i for i, _ in pairs})],
            "unpaired_ours": [mine[j] for j in sorted(set(range(len(mine))) - {j for _, j in pairs})]}


def read_modes(path: Path = MODES_CSV) -> list[tuple[float, float]]:
    with path.open() as fh:
        return [(float(r["freq_hz"]), float(r["damping_pct"]))
                for r in csv.DictReader(line for line in fh if not line.startswith("#"))]


def tds_traces(dyr: Path, *, andes_form: bool = True) -> tuple[dict, dict]:
    """(the stored ANDES traces, ours on the same columns and times, run to the stored end time);
    :func:`prepare` must have registered the case."""
    ref = ac.read_traces(tds.csv_path(NAME))
    tds.T_END = float(ref["t"][-1])        # andes_tds's grid and our run follow its end time
    return ref, tds.ours_on(NAME, ref, dyr, andes_form=andes_form)


def tds_differences(dyr: Path, *, andes_form: bool = True) -> dict:
    """``andes_tds.differences`` of ours from the stored ANDES traces, over all stored columns and
    (``in_step``) over the machines whose ANDES angle swings less than π (those that keep
    synchronism)."""
    ref, mine = tds_traces(dyr, andes_form=andes_form)
    out = tds.differences(ref, mine)
    keep = {k: v for k, v in ref.items() if not k.startswith("G") or np.ptp(v) < np.pi}
    out["in_step"] = tds.differences(keep, mine)
    out["slipping"] = sorted(set(ref) - set(keep))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", action="store_true", help="ours against the stored CSVs (no ANDES run)")
    ap.add_argument("--t-end", type=float, default=T_END, help=f"TDS end time, s (default {T_END:g})")
    ap.add_argument("--skip-modes", action="store_true")
    ap.add_argument("--skip-tds", action="store_true")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    raw, dyr, n = prepare(tmp)
    print(f"{n} generators without a machine record made loads")  # noqa: T201
    if not args.skip_modes:
        if args.compare:
            ref = read_modes()
        else:
            ref, info = andes_modes(raw, dyr)
            print(f"ANDES EIG: {info['n_states']} states, {info['eig_s']:.1f} s")  # noqa: T201
            with MODES_CSV.open("w", newline="") as fh:
                fh.write(f"# ANDES 2.0 eigenvalues (ss.EIG, {info['n_states']} states) of ACTIVSg2000, machine "
                         f"records only (GENSAL as GENROU X'q = Xq), unmodelled generators as loads; written by "
                         f"docs/studies/andes_activsg2000.py\n")
                w = csv.DictWriter(fh, ["freq_hz", "damping_pct"])
                w.writeheader()
                w.writerows({"freq_hz": f"{f:.6f}", "damping_pct": f"{z:.4f}"} for f, z in ref)
        t0 = time.perf_counter()
        mine, andes_form = am.ours(raw, dyr)
        print(f"ours: {time.perf_counter() - t0:.1f} s")  # noqa: T201
        for label, m in (("ANDES form", andes_form), ("PSS/E form", mine)):
            d = mode_differences(ref, m)
            print(f"modes ({label}): ANDES {d['n_ref']}, ours {d['n_ours']}, matched {d['matched']}, within "  # noqa: T201
                  f"0.5 %/0.5 points {d['within']}; max df {d['max_df'] * 100:.2e} %, max dzeta {d['max_dz']:.2e}")
    if not args.skip_tds:
        tds.T_END = args.t_end                 # andes_tds's grid follows its end time
        csv_path = tds.csv_path(NAME)
        if not args.compare:
            t0 = time.perf_counter()
            ss = tds.andes_run(NAME, dyr, t_end=args.t_end, numba=True)
            print(f"ANDES TDS to {float(ss.dae.t):.3f} s: {time.perf_counter() - t0:.1f} s")  # noqa: T201
            t, delta, volts = tds.andes_traces(ss)
            mirrored = mirrored_machines(ss)
            print(f"ANDES: {len(mirrored)} machines initialized at the mirrored root: {mirrored}")  # noqa: T201
            for b in mirrored:
                delta[b] = delta[b] + np.pi
            ref = tds.on_grid(NAME, t, delta, volts, subset=True)
            ac.write_traces(csv_path, f"ANDES 2.0 TDS of ACTIVSg2000, machine records only (GENSAL as GENROU "
                            f"X'q = Xq), unmodelled generators as loads: fault at bus {FAULT_BUS} {tds.T_FAULT}-"
                            f"{tds.T_CLEAR} s, branch {TRIP[0]}-{TRIP[1]} tripped; written by "
                            f"docs/studies/andes_activsg2000.py", ref)
        res = {("andes_form" if form else "psse_form"): tds_differences(dyr, andes_form=form) for form in (True, False)}
        tds.report(NAME, res)
        tds.report(NAME + " in step", {k: v["in_step"] for k, v in res.items()})
        print(f"machines out of step in ANDES's traces: {res['andes_form']['slipping']}")  # noqa: T201
    return 0


if __name__ == "__main__":
    sys.exit(main())
