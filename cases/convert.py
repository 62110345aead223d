"""Regenerate the shipped case folders (``cases/smib``, ``cases/kundur2``, ``cases/ieee50``,
``cases/ieee50-thesis``: see :mod:`cases.ieee50_thesis`).

Usage::

    python -m cases.convert [--data-dir DIR] [--out DIR] [NAME ...]
    python -m cases.convert --raw FILE [--dyr FILE] [--overlay FILE] [--on-unsupported skip] --out DIR

``--data-dir`` defaults to ``$FACTSDSE_DATA`` or, if unset, ``../shared/data``
relative to the repository root; ``--out`` defaults to the ``cases`` package
folder.  Each case is read from its source file (``ieee50``: PSTess
``data50m.m``; ``kundur2``: PSTess ``d2asbegp.m``), the modelling choices listed
in its README are applied, and the result is written with
:func:`cases.store.write_case`.

``smib`` has no source file: its data are those of Kundur (1994), Example 12.3,
held in :data:`SMIB_KUNDUR_12_3` below -- the one place in the code where
textbook data are typed in.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Callable

from cases.ieee50_thesis import build_ieee50_thesis
from cases.model import Case, Table
from cases.pst import empty_table, read_pst
from cases.store import CITATION_KEYS, SWEEP_KEYS, TABLE_FILES, schema_markdown, write_case

__all__ = ["main", "format_md", "build_ieee50", "build_kundur2", "build_smib", "default_data_dir",
           "IEEE50_AC4A_FALLBACK", "IEEE50_SVC", "IEEE50_SWEEP", "SMIB_KUNDUR_12_3", "BUILDERS"]


_PSTESS = {"repository": "sandialabs/snl-pstess (PSTess v1.1, fork of PST v3.0 by J. H. Chow and G. Rogers)",
           "commit": "a207f93464974b25b5b53d80e8350639dd04b592",
           "last_change": "cdb88004a99bf2dab68194eec031778784a1c49b",
           "licence": "MIT (NTESS, LICENSE); the PST v3.0 part under the PST license agreement "
                      "(pstess/archive_pstV3p0/PST license.txt, MIT-style, (c) Joe Chow / Cherry Tree "
                      "Scientific Software 1991-2020)"}

#: AC4A values for the two PST type-1 (IEEE DC1) exciters of data50m.m (machines 3, 4 at
#: buses 105, 106): the sample ESAC4A data of IEEE Std 421.5 / PSS/E (TR kept from the file).
IEEE50_AC4A_FALLBACK = {"TC": 1.0, "TB": 10.0, "KA": 200.0, "TA": 0.015, "VRmax": 5.64,
                        "VRmin": -4.53, "VImax": 1.0, "VImin": -1.0, "KC": 0.0}

#: The SVC added to ieee50 at bus 44 (400 MVA, +/-1 pu; K and T5 from PST v3.0 data2a.m).
IEEE50_SVC = {"bus": 44, "model": "svc_type1", "mva_base": 400.0, "Bmax": 1.0, "Bmin": -1.0, "K": 100.0, "T5": 0.05,
              "T1": 0.0, "T2": 0.0, "T3": 0.0, "T4": 0.0}

#: Operating-point sweep recorded in ieee50/case.toml (implemented by the analysis code).
IEEE50_SWEEP = {"machines": [93, 110], "p_mw": [1400, 1500, 1600, 1700, 1800, 1900],
                "balance": "slack", "default_op_mw": 1700, "rating_rule": "scale_mva_base",
                "max_loading": 1.0}

#: Kundur, Power System Stability and Control (1994), Example 12.3, classical model part.
#: Everything on 2220 MVA (the case's base), 60 Hz.
SMIB_KUNDUR_12_3 = {
    "base_mva": 2220.0, "frequency_hz": 60.0,
    "machine": {"bus": 1, "mva_base": 2220.0, "xd1": 0.3, "H": 3.5, "D": 0.0},
    "p_gen": 0.9, "v_gen": 1.0,            # terminal bus 1 (PV)
    "x_transformer": 0.15,                 # bus 1 - bus 2
    "x_circuits": (0.5, 0.93),             # bus 2 - bus 3, two parallel circuits
    "v_infinite": 0.90081,                 # bus 3 (slack), angle 0
}


def default_data_dir() -> Path:
    """``$FACTSDSE_DATA`` or ``<repo root>/../shared/data``."""
    env = os.environ.get("FACTSDSE_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent.parent / "shared" / "data"


# ------------------------------------------------------------------ ieee50
def build_ieee50(data_dir: Path) -> tuple[Case, str, str]:
    """The IEEE 145-bus, 50-machine case from PSTess ``data50m.m`` plus an SVC at bus 44.

    Parameters
    ----------
    data_dir : Path
        Source-data folder (holding the PSTess files; see :func:`default_data_dir`).
    """
    src = data_dir / "pstess" / "data50m.m"
    cit = dict(_PSTESS, path="data/data50m.m",
               derived_from="SVC K = 100 and T5 = 0.05 s: PST v3.0 sample SVC in "
                            "data/archive_data/archive_PSTv3p0_data/data2a.m (same repository and "
                            "commit); AC4A fallback for machines 105, 106: IEEE Std 421.5 / PSS/E "
                            "ESAC4A sample data")
    case = read_pst(src, ac4a_fallback=IEEE50_AC4A_FALLBACK, name="ieee50", citation=cit,
                    sweep=IEEE50_SWEEP)
    svc = Table("svcs", {k: [v] for k, v in IEEE50_SVC.items()}, f"{__name__}.IEEE50_SVC")
    case = case.replace(svcs=svc, source=str(src))
    two = case.machines["bus"][case.machines.rows_of_model("two_axis")]
    readme = _IEEE50_README.format(
        nbus=case.buses.rows, nbr=case.branches.rows, nmac=case.machines.rows,
        ntwo=len(two), two=", ".join(str(b) for b in two),
        pss=", ".join(str(b) for b in case.stabilizers["bus"]))
    return case, readme, "IEEE 145-bus, 50-machine system (PSTess data50m.m) with an SVC at bus 44"


_IEEE50_README = """# ieee50: IEEE 145-bus, 50-machine system with an SVC at bus 44

Converted by `python -m cases.convert` from PSTess `data/data50m.m` (see CITATION.md).
{nbus} buses, {nbr} branches, {nmac} machines; per unit on 100 MVA, 60 Hz.

## Network
- Buses, loads, shunts and branches exactly as in `data50m.m` (`bus`, `line`); a tap of 0 in the
  file means 1 (no transformer). All branches in service. `base_kv` is unknown (0): the file has
  only 10 bus columns.
- Loads are modelled as constant impedance at their stored voltage.
- `data50m.m` is the PST edit of the IEEE data; `FORMATS.md` (project data notes) records how it
  differs from MATPOWER's `case145.m`: PST uses absolute values of r (and x) where the IEEE data
  are negative, and at buses 134, 136, 137, 141 P gen/load are one hundredth of the original
  ("modified to stabilize unrealistic instabilities", file header). The stored voltages therefore
  come from the original data and are **not a power-flow solution of this file's own data** (with
  this case's admittance matrix they leave an active-power mismatch of about 48 pu at bus 141 and
  16 pu at bus 134): use them as start values and solve the power flow before any dynamic study.

## Machines
- {ntwo} two-axis machines at buses {two} (the machines with full data in the file:
  x_d > 0 and T'_d0 > 0). Subtransient data, `d_1` and saturation are ignored (the PSTess file
  has saturation zeroed anyway). H and D (= `d_o`, 0 here) on the machine base.
- The other machines are classical (x'_d, H, D from the file, r_a = 0), many of them large
  equivalents of the external system.

## Exciters (IEEE AC4A)
- Machines with PST type-0 (simple) exciters (93, 104, 110, 111, 102): mapped 1:1 onto AC4A
  (TR, KA, TA, TB, TC, VRmax, VRmin from the file; VImax/VImin = +/-inf, KC = 0).
- Machines 105 and 106 carry PST type-1 (IEEE DC1) data, which has no AC4A equivalent. They get
  the IEEE Std 421.5 / PSS/E ESAC4A sample values TC = 1.0 s, TB = 10.0 s, KA = 200, TA = 0.015 s,
  VRmax = 5.64, VRmin = -4.53, VImax = 1.0, VImin = -1.0, KC = 0, with TR = 0.02 s from the file.

## Stabilizers (PSS1A)
- From `pss_con` for the machines at buses {pss}. PST stores K*T_w in column 3, so
  KS = col3 / col4 (see `cases/pst.py` for PST's washout realisation).
- Machines 105 and 106 have no PSS data in the file and get no PSS.

## SVC (added; not in data50m.m)
- One SVC at bus 44 (a PQ bus with no load): 400 MVA base, Bmax = +1.0, Bmin = -1.0 pu on
  400 MVA (+/-400 MVAr at 1 pu voltage).
- Regulator gain K = 100 pu/pu and lag T5 = 0.05 s: the sample values of the SVC in PST v3.0's
  `archive_PSTv3p0_data/data2a.m`. Lead-lags bypassed: T1 = T2 = T3 = T4 = 0 s.

## Operating-point sweep (`[sweep]` in case.toml)
- The machines at buses 93 and 110 are dispatched together at P = 1400 ... 1900 MW
  (default operating point 1700 MW); the slack balances (`balance = "slack"`).
- `rating_rule = "scale_mva_base"`, `max_loading = 1.0`: when a swept machine's P exceeds
  max_loading x its MVA base (889 MVA for both), its MVA base is raised to P / max_loading and
  its per-unit data on the machine base (impedances, H, D) are kept, i.e. the unit is treated as a
  proportionally larger machine. The sweep itself is implemented by the analysis code; this file
  only records it.
"""


# ------------------------------------------------------------------ kundur2
def build_kundur2(data_dir: Path) -> tuple[Case, str, str]:
    """Kundur's two-area system with PSS, from PSTess ``d2asbegp.m``.

    Parameters
    ----------
    data_dir : Path
        Source-data folder (holding the PSTess files; see :func:`default_data_dir`).
    """
    src = data_dir / "pstess" / "d2asbegp.m"
    cit = dict(_PSTESS, path="data/d2asbegp.m")
    case = read_pst(src, name="kundur2", citation=cit)
    readme = _KUNDUR2_README.format(nbus=case.buses.rows, nbr=case.branches.rows,
                                    ks=", ".join(f"{k:g}" for k in case.stabilizers["KS"]))
    return case, readme, "Kundur two-area, four-machine system with PSS (PSTess d2asbegp.m)"


_KUNDUR2_README = """# kundur2: Kundur's two-area, four-machine system with PSS

Converted by `python -m cases.convert` from PSTess `data/d2asbegp.m` (see CITATION.md).
{nbus} buses, {nbr} branches, 4 machines; per unit on 100 MVA, 60 Hz.

## Choices
- Network (`bus`, `line`) as in the file, including `base_kv` from bus column 13. All branches in
  service.
- The four 900 MVA machines are two-axis models. The file gives subtransient data
  (x''_d, x''_q, T''_d0, T''_q0) and saturation; both are ignored.
- Static exciters (PST type 0) mapped 1:1 onto IEEE AC4A (KA = 200, TA = 0.05 s, TR = 0.01 s,
  lead-lag bypassed, VR limits +/-5; VImax/VImin = +/-inf, KC = 0).
- PSS from `pss_con` as PSS1A, KS = col3 / col4 = {ks} (PST stores K*T_w in column 3).
- Loads are constant impedance. The file's 50 % constant-current active load (`load_con`) and its
  active/reactive load modulation (`lmod_con`, `rlmod_con`) are not used.
- Turbine-governors (`tg_con`) are not modelled (constant mechanical power).
- No SVC.
"""


# ------------------------------------------------------------------ smib
def build_smib(data_dir: Path | None = None) -> tuple[Case, str, str]:
    """Kundur (1994) Example 12.3 as a three-bus case.

    Parameters
    ----------
    data_dir : Path, optional
        Not used (the textbook data are typed in here); accepted so every builder has one signature.
    """
    d = SMIB_KUNDUR_12_3
    src = f"{__name__}.SMIB_KUNDUR_12_3"
    buses = Table("buses", {
        "number": [1, 2, 3], "kind": [2, 3, 1], "v_mag": [d["v_gen"], 1.0, d["v_infinite"]],
        "v_ang_deg": [0.0, 0.0, 0.0], "p_gen": [d["p_gen"], 0.0, 0.0], "q_gen": [0.0, 0.0, 0.0],
        "p_load": [0.0] * 3, "q_load": [0.0] * 3, "g_shunt": [0.0] * 3, "b_shunt": [0.0] * 3}, src)
    x1, x2 = d["x_circuits"]
    branches = Table("branches", {"from_bus": [1, 2, 2], "to_bus": [2, 3, 3], "r": [0.0] * 3,
                                  "x": [d["x_transformer"], x1, x2], "b": [0.0] * 3}, src)
    m = d["machine"]
    machines = Table("machines", {"bus": [m["bus"]], "model": ["classical"], "mva_base": [m["mva_base"]],
                                  "xd1": [m["xd1"]], "H": [m["H"]], "D": [m["D"]]}, src)
    cit = {"reference": "P. Kundur, Power System Stability and Control, McGraw-Hill, 1994, "
                        "Example 12.3 (classical model part)",
           "licence": "textbook data (facts, not copyrightable expression); typed into "
                      "cases/convert.py SMIB_KUNDUR_12_3"}
    case = Case(name="smib", base_mva=d["base_mva"], frequency_hz=d["frequency_hz"], buses=buses,
                branches=branches, machines=machines, exciters=empty_table("exciters", src),
                stabilizers=empty_table("stabilizers", src), svcs=empty_table("svcs", src),
                citation=cit, source=src)
    x_par = x1 * x2 / (x1 + x2)
    readme = _SMIB_README.format(xpar=x_par, xtot=d["x_transformer"] + x_par)
    return case, readme, "Single machine, infinite bus: Kundur (1994) Example 12.3, classical model"


_SMIB_README = """# smib: single machine, infinite bus (Kundur 1994, Example 12.3)

Data of P. Kundur, *Power System Stability and Control* (1994), Example 12.3, classical-model
part. There is no source file: the numbers are in `cases/convert.py` (`SMIB_KUNDUR_12_3`), the
only place in the code where textbook data are typed in.

All per-unit values are on **2220 MVA** (the case's `base_mva`), so the textbook numbers are the
case numbers; 60 Hz.

- Bus 1 (PV): the machine terminal, P = 0.9 pu, V = 1.0 pu.
- Machine at bus 1: classical model, 2220 MVA, x'_d = 0.3 pu, H = 3.5 s, K_D = 0, r_a = 0.
- Branch 1-2: transformer X_T = 0.15 pu (r = 0, nominal ratio).
- Branches 2-3: two parallel circuits X = 0.5 and X = 0.93 pu (r = 0, no charging);
  together {xpar:.6f} pu, so the total terminal-to-infinite-bus reactance is {xtot:.6f} pu.
- Bus 3 (slack): the infinite bus, V = 0.90081 pu, angle 0. A slack bus without a machine is an
  ideal voltage source (an infinite bus) in the dynamic model.
- Bus 2 (PQ) has no load. No exciter, stabilizer or SVC.
"""

_FORMAT_INTRO = """# The factsdse case format

A case is a folder `cases/<name>/` (the built-in ones ship with the package; any folder with the
same layout can be loaded with `cases.catalog.load_case(path)`):

| file | content |
|---|---|
| `case.toml` | `name`, `title`, `base_mva`, `frequency_hz`; tables `[citation]`, `[sweep]` (optional), \
`[notes]` (optional) |
| {tables} | one CSV per non-empty table |
| `pmus.txt` (optional) | the case's PMU placement: one bus number per line, `#` starts a comment |
| `README.md` | every modelling choice made for the case |
| `CITATION.md` | where the data come from (repository, path, commit, licence) |

## Rules
- CSV (UTF-8 text): first row = column names exactly as below (any order; optional columns may be
  left out and take their default); one device per row. `buses.csv` and `branches.csv` are
  required; a missing other file means an empty table.
- Numbers are plain decimal text; writers use Python `repr`, the shortest text that reads back to
  the same double, so a write/read round trip is exact. Every value must be finite, except in the
  limit columns marked "inf allowed", where `inf` and `-inf` mean "no limit". Integer columns hold
  integers; bus numbers are 1 ... 2147483647.
- Device tables (`machines`, `exciters`, `governors`, `stabilizers`, `svcs`) hold one device per
  row: its `bus`, its `model` (the name of a registered device model, see *Device models* below;
  one table may mix models) and the parameter columns of the models used, blank where a row's
  model does not read the column. The case reader checks the structure (the bus exists, at most
  one device of a table per bus, an exciter, governor or stabilizer sits at a machine's bus);
  each model checks its own columns (units, ranges, lead-lag properness, limit order) when a
  system is built, with errors naming the file, line, bus and field. An unknown model name is an
  error naming the file, line and the known models.
- The network must be connected: every bus reaches the slack bus through in-service branches.
- Units: network data per unit on the system base `base_mva`; machine data per unit on the
  machine's `mva_base`; SVC susceptances per unit on the SVC's `mva_base`; time constants in s.
- Unknown keys in `case.toml`, unknown CSV columns, missing required columns, short rows and
  non-numbers are errors (`CaseDataError`) naming the file and the key, column or line; values
  are then checked against the ranges below and the cross-table rules of `cases/model.py`, whose
  errors name the CSV file and line of the row at fault.
- `[citation]` keys: {citation}.
- `[sweep]` keys (read by the operating-point sweep): {sweep}; `machines` (required) lists buses
  that hold a machine, `p_mw` and `default_op_mw` are MW, `balance` is `"slack"`, `rating_rule`
  is `"scale_mva_base"` or `"none"`, `max_loading` > 0.
- `[notes]`: free text, string values.

## Columns

This section is generated from `cases.model.SCHEMAS` by `python -m cases.convert`.

"""


#: ``cases/FORMAT.md`` keeps everything from this line on when :func:`main` rewrites it: the
#: device-model section, generated from the device registry by ``python -m modelgen.devices``
#: (this layer does not import modelgen).
DEVICE_SECTION_MARKER = "<!-- device models: generated from the registry by python -m modelgen.devices -->"


def format_md() -> str:
    """Text of ``cases/FORMAT.md`` up to the device-model section: the format description plus
    the column tables from SCHEMAS."""
    return (_FORMAT_INTRO.format(tables=", ".join(f"`{f}`" for f in TABLE_FILES.values()),
                                 citation=", ".join(f"`{k}`" for k in CITATION_KEYS),
                                 sweep=", ".join(f"`{k}`" for k in SWEEP_KEYS))
            + schema_markdown())


#: PMU placements shipped with a case (``pmus.txt``): case name -> (source, bus numbers).
PLACEMENTS: dict[str, tuple[str, tuple[int, ...]]] = {
    "ieee50": ("the 34 multichannel PMUs of the thesis, section 3.4 (bus voltage phasor and the "
               "currents of every branch at the bus)",
               (1, 7, 13, 22, 25, 28, 29, 33, 36, 43, 44, 47, 51, 58, 59, 60, 61, 69, 76, 81, 84, 85, 88,
                96, 102, 105, 106, 111, 113, 114, 121, 126, 140, 142)),
}


def write_placement(folder: Path, source: str, buses) -> Path:
    """``folder/pmus.txt``: one bus number per line, the placement's source as a comment."""
    path = folder / "pmus.txt"
    path.write_text(f"# PMU placement: {source}.\n# One bus number per line; read by "
                    f"analysis.estimation.pmu.case_placement.\n" + "".join(f"{b}\n" for b in buses))
    return path


#: Case name -> builder ``(data_dir) -> (case, readme, title)``.
BUILDERS: dict[str, Callable[[Path], tuple[Case, str, str]]] = {
    "ieee50": build_ieee50, "ieee50-thesis": build_ieee50_thesis, "kundur2": build_kundur2, "smib": build_smib}
PLACEMENTS["ieee50-thesis"] = PLACEMENTS["ieee50"]      # same network, same PMUs


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: regenerate the case folders.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default ``sys.argv[1:]``): ``[--data-dir DIR]
        [--out DIR] [NAME ...]``.
    """
    parser = argparse.ArgumentParser(prog="python -m cases.convert", description=__doc__.split("\n")[0])
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="source data folder (default: $FACTSDSE_DATA or ../shared/data)")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent,
                        help="folder receiving <name>/ case folders (default: the cases package)")
    parser.add_argument("names", nargs="*",
                        help=f"cases to build (default: all of {sorted(BUILDERS)})")
    parser.add_argument("--raw", type=Path, help="convert this PSS/E RAW file instead (with --out DIR)")
    parser.add_argument("--dyr", type=Path, help="its PSS/E DYR file (dynamic models)")
    parser.add_argument("--overlay", type=Path,
                        help="TOML overlay: SVCs, PMU placement, sweep (cases/psse/overlay.py)")
    parser.add_argument("--on-unsupported", choices=("error", "skip"), default="error",
                        help="content the converter cannot represent: stop (default) or go on without it")
    args = parser.parse_args(argv)
    if args.raw:
        from cases.psse.overlay import write_psse_case
        if args.out == Path(__file__).resolve().parent:
            parser.error("--raw needs --out DIR (the case folder to write, not the cases package)")
        folder = write_psse_case(args.raw, args.dyr, args.out, overlay_path=args.overlay,
                                 on_unsupported=args.on_unsupported)
        print(f"{args.raw} -> {folder}")
        return 0
    unknown = sorted(set(args.names) - set(BUILDERS))
    if unknown:
        parser.error(f"unknown case(s) {unknown}; known: {sorted(BUILDERS)}")
    data_dir = args.data_dir or default_data_dir()
    fmt = args.out / "FORMAT.md"
    old = fmt.read_text() if fmt.exists() else ""
    tail = old[old.index(DEVICE_SECTION_MARKER):] if DEVICE_SECTION_MARKER in old else ""
    fmt.write_text(format_md() + ("\n" + tail if tail else ""))
    for name in args.names or sorted(BUILDERS):
        case, readme, title = BUILDERS[name](data_dir)
        folder = write_case(case, args.out / name, readme, title=title)
        if name in PLACEMENTS:
            write_placement(folder, *PLACEMENTS[name])
        print(f"{name}: {case.buses.rows} buses, {case.branches.rows} branches, "
              f"{case.machines.rows} machines, {case.exciters.rows} exciters, {case.governors.rows} governors, "
              f"{case.stabilizers.rows} stabilizers, {case.svcs.rows} SVCs -> {folder}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
