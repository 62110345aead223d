"""Bolted faults with a line trip on the imported PSS/E cases, ours against ANDES 2.0 in the time domain.

Usage::

    python docs/studies/andes_tds.py [CASE ...]            # needs ANDES; rewrites andes_tds_<case>.csv
    python docs/studies/andes_tds.py --compare [CASE ...]  # ours against the stored CSVs (no ANDES)

Each case (:data:`CASES`) is a RAW of ``../shared/data/andes`` with the DYR records of the
models both tools implement the same way (``models``; the others are left out, and a
stabilizer whose exciter is left out goes with it), PV set points the generators' VS (as
ANDES), a fault through 1e-4j pu at ``fault_bus`` from 1.0 s to 1.1 s, the branch ``trip``
(circuit 1) opened at clearing, 10 s at 1/120 s.  ANDES's rotor angles relative to the
``reference`` machine and bus voltage magnitudes, every 0.05 s, for the machines (at buses
with one machine) and buses listed in the file's header, are stored in
``docs/studies/andes_tds_<case>.csv``.

Our machines follow PSS/E's swing equation (mechanical power over speed); ANDES's take a
constant torque.  The implementations are compared with ANDES's form swapped into ours
(:func:`andes_common.andes_swing_form`); the PSS/E form is reported beside it.  Voltages are
compared away from the switching instants (0.02 s either side); angles everywhere.

Stored: every machine at a bus with one machine and every bus, or, on npcc and wecc, 16 of each
spread evenly over the sorted bus numbers (the header names them).  Found (max over all machines
and buses, ANDES run; the stored subsets give the same or less; rad, pu):

==================  ===============================================  ==================  ==================
case                DYR records kept                                 ANDES's swing eq.   PSS/E's swing eq.
==================  ===============================================  ==================  ==================
kundur_genrou       GENROU x4                                        5.8e-5, 7.4e-5      3.1e-2, 2.8e-3
kundur_full         GENROU, EXDC2, TGOV1 x4                          6.3e-2, 1.2e-2      7.0e-2, 1.2e-2
kundur_ieeex1       the same, EXDC2 read as IEEEX1                   9.2e-3, 1.6e-3      3.2e-2, 3.8e-3
kundur_ieeex1_wide  the same, V_Rmax, V_Rmin x10                     7.3e-5, 7.4e-5      3.4e-2, 4.1e-3
npcc_full           GENROU x27, GENCLS x21, IEEEX1 x24, TGOV1 x29    3.1e-3, 8.9e-4      3.2e-2, 2.4e-3
npcc_no_exciters    GENROU x27, GENCLS x21, TGOV1 x29                1.0e-4, 5.7e-5      1.3e-2, 1.4e-3
ieee14              GENROU x5, EXST1, ST2CUT, TGOV1 x3, IEEEG1 x2    9.5e-5, 1.9e-4      4.2e-3, 4.5e-4
wecc                GENROU x29, EXST1 x17, ST2CUT x16, IEEEST        7.0e-5, 9.1e-5      3.2e-2, 3.5e-3
wecc_ieeeg1_wide    the same + IEEEG1 x29, valve rates U_o, U_c x99  2.5e-4, 9.1e-5      1.6e-2, 1.7e-3
ieee39              GENROU x10 (PSS/E's IEEE 39; fault bus 4, 4-14)  1.4e-4, 4.8e-5      2.0e-1, 3.2e-2
hawaii40            GENROU x30, EXST1 x6, IEEEST (renewables: loads) 2.1e-4, 6.3e-5      3.6e-3, 6.3e-5
==================  ===============================================  ==================  ==================

Left out: ieee14's ESST3A x4 and wecc's ESST3A x4, ESDC2A x8 (ANDES departs from PSS/E there:
docs/validation.md section 7), the stabilizers behind them, and wecc's IEEEG1 as given (ANDES
converts its gain and P_max/P_min to the system base but not the valve rates, so on wecc's
1600-5300 MVA machines its valve moves S_n/S_b times slower: 0.28 rad with GENROU + IEEEG1).
Departures explained by the variants: ANDES's EXDC2 multiplies its output by the speed (its
IEEEX1 is its EXDC2 without it); IEEEX1's regulator limit is a state limit (anti-windup) at
V_t V_Rmax in ANDES and an output clamp in ours (exact with the limits out of reach); npcc's
3e-3 rad is its IEEEX1s' (7e-5 without them; 2.1e-3 rad with their limits x10, the rest not
isolated: their saturation through (2, 0.0016), (3, 1.45) is steep where the wide limits let
E_fd go).  The PSS/E form's 0.01-0.03 rad is the speed effect alone.  On ieee39 (no exciter,
governor or damping constant: its IEEEST records have no exciter and are dropped) the swings ring
for the whole 10 s and the speed effect's damping, up to 0.9 points on its modes, builds up to 0.2 rad.
hawaii40 (fault at bus 21, line 2-21 tripped, reference machine 2 '1') is Hawaii 40 with its 9
renewable plants replaced, in both tools, by negative loads at their solved P, Q (the RAW edited by
:func:`renewables_as_loads`): a check of the synchronous part and the network only, the plants'
own dynamics (REGCA1/REECA1/REPCA1) being modelled by neither here.  Its machines are keyed by
bus and id (every machine bus has several).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import andes_common as ac  # noqa: E402

HERE = Path(__file__).resolve().parent
T_FAULT, T_CLEAR, T_END, DT, EVERY = 1.0, 1.1, 10.0, 1 / 120, 0.05
MAX_STORED = 16            # machines and buses stored per case (evenly spread over the case)

#: case -> RAW, DYR, DYR models kept, fault bus, tripped branch, reference machine's bus; ``edits``:
#: text replaced in the DYR before reading it (the diagnostic variants, named as such)
CASES = {
    "kundur_genrou": dict(raw="andes/kundur.raw", dyr="andes/kundur_full.dyr", models=("GENROU",),
                          fault_bus=8, trip=(7, 8), reference=1),
    "kundur_full": dict(raw="andes/kundur.raw", dyr="andes/kundur_full.dyr", models=("GENROU", "EXDC2", "TGOV1"),
                        fault_bus=8, trip=(7, 8), reference=1),
    # ANDES's EXDC2 without its speed multiplier is its IEEEX1 (same DYR fields)
    "kundur_ieeex1": dict(raw="andes/kundur.raw", dyr="andes/kundur_full.dyr", models=("GENROU", "IEEEX1", "TGOV1"),
                          edits={"'EXDC2 '": "'IEEEX1'"}, fault_bus=8, trip=(7, 8), reference=1),
    # the same with V_Rmax, V_Rmin x10: no regulator limit is reached in either tool
    "kundur_ieeex1_wide": dict(raw="andes/kundur.raw", dyr="andes/kundur_full.dyr",
                               models=("GENROU", "IEEEX1", "TGOV1"),
                               edits={"'EXDC2 '": "'IEEEX1'", "5.2000      -4.1600": "52.000      -41.600"},
                               fault_bus=8, trip=(7, 8), reference=1),
    "npcc_full": dict(raw="andes/npcc.raw", dyr="andes/npcc_full.dyr",
                      models=("GENROU", "GENCLS", "IEEEX1", "TGOV1"), fault_bus=37, trip=(37, 38), reference=78),
    # the same without its exciters (constant field voltage): IEEEX1's share of the difference
    "npcc_no_exciters": dict(raw="andes/npcc.raw", dyr="andes/npcc_full.dyr", models=("GENROU", "GENCLS", "TGOV1"),
                             fault_bus=37, trip=(37, 38), reference=78),
    "ieee14": dict(raw="andes/ieee14.raw", dyr="andes/ieee14.dyr",
                   models=("GENROU", "EXST1", "TGOV1", "IEEEG1", "ST2CUT", "IEEEST"), fault_bus=4, trip=(4, 5),
                   reference=1),
    # IEEEG1 left out: ANDES converts its gain and P_max/P_min to the system base but not the valve
    # rates U_o/U_c, so on wecc's 1600-5300 MVA machines its valve moves S_n/S_b times slower
    "wecc": dict(raw="andes/wecc.raw", dyr="andes/wecc_full.dyr",
                 models=("GENROU", "EXST1", "ST2CUT", "IEEEST"), fault_bus=36, trip=(36, 37), reference=3),
    # with IEEEG1, its valve rates x99 (no rate limit reached in either tool)
    "wecc_ieeeg1_wide": dict(raw="andes/wecc.raw", dyr="andes/wecc_full.dyr",
                             models=("GENROU", "EXST1", "IEEEG1", "ST2CUT", "IEEEST"),
                             edits={"1.0000      -1.0000      0.95000": "99.000      -99.000      0.95000"},
                             fault_bus=36, trip=(36, 37), reference=3),
    # PSS/E's IEEE 39 example: its IEEEST records have no exciter (filter_dyr drops them), so GENROU alone
    "ieee39": dict(raw="psse/IEEE_39_bus.RAW", dyr="psse/IEEE_39_bus.dyr", models=("GENROU",),
                   fault_bus=4, trip=(4, 14), reference=39),
    # Hawaii 40 with its 9 REGCA1/REECA1/REPCA1 plants (not modelled here) replaced in the RAW, for both
    # tools, by negative constant loads at their solved P, Q (raw_edit); every bus has several machines,
    # keyed "<bus>_<id>"; left out: IEEET1 (ours refuses the operating point: AVR2 needs V_R = 265 pu
    # above V_Rmax = 100), ESST1A (ANDES's initialization fails on kundur), ESST4B (ANDES holds V_E
    # constant in its Jacobian; not tried here), the governors (GGOV1: no ANDES model; IEEEG1: ANDES's
    # valve rates on the machine base, see wecc) and the stabilizers behind them; so ANDES's own stability
    # criterion is off (andes_criteria): the system frequency drifts away from the 6 out-of-service
    # machines' fixed angles, which that criterion also counts, and it stops the run at 2.5 s
    "hawaii40": dict(raw="psse/Hawaii40_20231026.RAW", dyr="psse/Hawaii40_20231026.dyr",
                     models=("GENROU", "EXST1", "IEEEST"), raw_edit="renewables_as_loads", andes_criteria=0, by_id=True,
                     fault_bus=21, trip=(2, 21), reference="2_1"),
}


def csv_path(name: str) -> Path:
    return HERE / f"andes_tds_{name}.csv"


def renewables_as_loads(src: Path, dyr: Path, dst: Path) -> Path:
    """``dst``: the RAW ``src`` with each generator that has a REGCA1 record in ``dyr`` replaced by a
    load of minus its PG, QG (the solved values: the power flow is unchanged) and the PV buses left
    without an in-service generator made PQ."""
    from cases.psse.dyr import read_dyr
    plants = {(r.bus, str(r.id).strip()) for r in read_dyr(dyr).records if r.model == "REGCA1"}
    dst, n = ac.generators_as_loads(src, dst, lambda bus, gid, stat: (bus, gid) in plants, "R")
    if n != len(plants):
        raise ValueError(f"{src}: {n} of the {len(plants)} REGCA1 generators of {dyr} found")
    return dst


def case_raw(name: str, directory: Path | None = None) -> Path:
    """The case's RAW (after its ``raw_edit``, written to ``directory``)."""
    c = CASES[name]
    if not c.get("raw_edit"):
        return ac.DATA / c["raw"]
    edit = {"renewables_as_loads": renewables_as_loads}[c["raw_edit"]]
    directory = Path(directory or tempfile.mkdtemp())
    return edit(ac.DATA / c["raw"], ac.DATA / c["dyr"], directory / f"{name}.raw")


def case_dyr(name: str, directory: Path) -> Path:
    """The case's DYR reduced to its kept models (after its ``edits``)."""
    c = CASES[name]
    src = ac.DATA / c["dyr"]
    if c.get("edits"):
        text = src.read_text()
        for old, new in c["edits"].items():
            if old not in text:
                raise ValueError(f"case {name}: {old!r} is not in {src}")
            text = text.replace(old, new)
        src = directory / f"{name}_edited.dyr"
        src.write_text(text)
    return ac.filter_dyr(src, directory / f"{name}.dyr", c["models"])


def grid() -> np.ndarray:
    return np.round(np.arange(0.0, T_END + 1e-9, EVERY), 6)


def andes_run(name: str, dyr: Path, *, t_end: float = T_END, numba: bool = False):
    """ANDES's system after the run: (ss, times, {machine bus: delta}, {bus: V})."""
    c = CASES[name]
    ss = ac.andes_load(case_raw(name, dyr.parent), dyr, numba=numba)
    a, b = c["trip"]
    line = [i for i, f, t in zip(ss.Line.idx.v, ss.Line.bus1.v, ss.Line.bus2.v) if {f, t} == {a, b}][0]
    ss.add("Fault", {"bus": c["fault_bus"], "tf": T_FAULT, "tc": T_CLEAR, "xf": 1e-4, "rf": 0.0})
    ss.add("Toggle", {"model": "Line", "dev": line, "t": T_CLEAR})
    ss.setup()
    ss.PFlow.run()
    ss.TDS.config.tf, ss.TDS.config.tstep, ss.TDS.config.no_tqdm = t_end, DT, 1
    if "andes_criteria" in c:
        ss.TDS.config.criteria = c["andes_criteria"]
    ss.TDS.run()
    return ss


def andes_traces(ss, *, by_id: bool = False) -> tuple[np.ndarray, dict, dict]:
    t = np.asarray(ss.dae.ts.t)
    x, y = np.asarray(ss.dae.ts.x), np.asarray(ss.dae.ts.y)
    machines: dict = {}
    ids: dict = {}
    for model in ("GENROU", "GENCLS"):
        mdl = getattr(ss, model)
        for k, bus in enumerate(mdl.bus.v):
            machines.setdefault(int(bus), []).append(x[:, mdl.delta.a[k]])
            if by_id and mdl.u.v[k]:
                ids.setdefault(int(bus), []).append((_machine_id(ss, mdl.gen.v[k]), x[:, mdl.delta.a[k]]))
    delta = {b: d[0] for b, d in machines.items() if len(d) == 1}
    # ``by_id`` (hawaii40): also the machines at buses with several, as "<bus>_<id>", in service only
    delta.update({f"{b}_{i}": d for b, lst in ids.items() if len(machines[b]) > 1 for i, d in lst})
    volts = {int(b): y[:, ss.Bus.v.a[k]] for k, b in enumerate(ss.Bus.idx.v)}
    return t, delta, volts


def _machine_id(ss, gen) -> str:
    for model in ("PV", "Slack"):
        mdl = getattr(ss, model)
        if gen in mdl.idx.v:
            return str(mdl.subidx.v[mdl.idx.v.index(gen)]).strip()
    raise KeyError(f"ANDES: static generator {gen} not found")


def _key(text: str):
    return int(text) if text.isdigit() else text


def _spread(items: list, n: int) -> list:
    if len(items) <= n:
        return items
    return [items[int(round(i))] for i in np.linspace(0, len(items) - 1, n)]


def on_grid(name: str, t, delta: dict, volts: dict, *, subset: bool) -> dict:
    """Angles relative to the reference machine and voltages on the 0.05 s grid."""
    ref = CASES[name]["reference"]
    g = grid()
    machines = sorted((b for b in delta if b != ref), key=lambda b: (isinstance(b, str), str(b) if isinstance(b, str)
                                                                      else b))
    buses = sorted(volts)
    if subset:
        machines, buses = _spread(machines, MAX_STORED), _spread(buses, MAX_STORED)
    out = {"t": g}
    for b in machines:
        out[f"G{b}-G{ref}"] = np.interp(g, t, delta[b] - delta[ref])
    for b in buses:
        out[f"V{b}"] = np.interp(g, t, volts[b])
    return out


def ours(name: str, dyr: Path, *, andes_form: bool, compiled: bool = True):
    """Our trajectory of the case's scenario (``andes_form``: ANDES's swing equation)."""
    from analysis.dynamics.events import Fault
    from analysis.dynamics.simulate import simulate
    from analysis.steady.operating_point import operating_point
    from modelgen.device import Role
    c = CASES[name]
    with ac.andes_swing_form(andes_form):
        op = operating_point(ac.our_case(case_raw(name, dyr.parent), dyr))
        tr = simulate(op, [Fault(c["fault_bus"], T_FAULT, T_CLEAR - T_FAULT, impedance=1e-4j, trip_branch=c["trip"])],
                      t_end=T_END, dt=DT, sample_rate=1 / DT, compiled=compiled)
    count: dict = {}
    for _, grp in op.system.groups_of(Role.MACHINE):
        for b in grp.bus:
            count[int(b)] = count.get(int(b), 0) + 1
    delta = {b: tr.channel(f"G{b}.delta")[0] for b, n in count.items() if n == 1}
    for m in tr.machines if c.get("by_id") else ():     # several machines at a bus: G<bus> (id 1), G<bus>_<id>
        bus, _, mid = m[1:].partition("_")
        if count.get(int(bus), 0) > 1:
            delta[f"{bus}_{mid or '1'}"] = tr.channel(f"{m}.delta")[0]
    volts = {int(b): tr.channel(f"V{int(b)}.mag")[0] for b in op.case.buses["number"]}
    return tr, delta, volts


def differences(ref: dict, mine: dict) -> dict:
    """Max |angle difference| (rad, with the column) and |V difference| (pu, off the switching
    instants) over the columns of ``ref``."""
    t = ref["t"]
    away = (np.abs(t - T_FAULT) > 0.02) & (np.abs(t - T_CLEAR) > 0.02)
    da = {k: float(np.max(np.abs(ref[k] - mine[k]))) for k in ref if k.startswith("G")}
    dv = {k: float(np.max(np.abs(ref[k] - mine[k])[away])) for k in ref if k.startswith("V")}
    ka, kv = max(da, key=da.get), max(dv, key=dv.get)
    swing = max(float(np.ptp(ref[k])) for k in ref if k.startswith("G"))
    return {"angle": da[ka], "angle_at": ka, "voltage": dv[kv], "voltage_at": kv, "swing": swing}


def ours_on(name: str, ref: dict, dyr: Path, *, andes_form: bool) -> dict:
    """Our run on the columns (and times) of ``ref``."""
    rr = CASES[name]["reference"]
    tr, delta, volts = ours(name, dyr, andes_form=andes_form)
    mine = {"t": ref["t"]}
    for k in ref:
        if k.startswith("G"):
            mine[k] = np.interp(ref["t"], tr.t, delta[_key(k[1:].split("-")[0])] - delta[rr])
        elif k.startswith("V"):
            mine[k] = np.interp(ref["t"], tr.t, volts[int(k[1:])])
    return mine


def compare(name: str, ref: dict, dyr: Path) -> dict:
    """:func:`differences` of ours from ``ref``, in ANDES's and in PSS/E's swing-equation form."""
    return {("andes_form" if form else "psse_form"): differences(ref, ours_on(name, ref, dyr, andes_form=form))
            for form in (True, False)}


def report(name: str, res: dict) -> None:
    for form, label in (("andes_form", "ANDES"), ("psse_form", "PSS/E")):
        r = res[form]
        print(f"{name:14s} ours ({label} swing eq.): max |d angle| {r['angle']:.2e} rad ({r['angle_at']}, "  # noqa: T201
              f"swing {r['swing']:.2f} rad), max |dV| {r['voltage']:.2e} pu ({r['voltage_at']})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", help=f"cases (default all: {', '.join(CASES)})")
    ap.add_argument("--compare", action="store_true", help="ours against the stored CSVs (no ANDES run)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    for name in args.cases or list(CASES):
        if name not in CASES:
            ap.error(f"unknown case {name!r}; cases: {', '.join(CASES)}")
        dyr = case_dyr(name, tmp)
        if args.compare:
            ref = ac.read_traces(csv_path(name))
        else:
            t, delta, volts = andes_traces(andes_run(name, dyr), by_id=CASES[name].get("by_id", False))
            full = on_grid(name, t, delta, volts, subset=False)
            report(name + " (all)", compare(name, full, dyr))
            ref = on_grid(name, t, delta, volts, subset=True)
            c = CASES[name]
            ac.write_traces(csv_path(name), f"ANDES 2.0 TDS of {c['raw']} + {c['dyr']} ({', '.join(c['models'])}): "
                            f"fault at bus {c['fault_bus']} {T_FAULT}-{T_CLEAR} s, branch {c['trip'][0]}-"
                            f"{c['trip'][1]} tripped; written by docs/studies/andes_tds.py", ref)
        report(name, compare(name, ref, dyr))
    return 0


if __name__ == "__main__":
    sys.exit(main())
