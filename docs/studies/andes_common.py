"""Shared pieces of the studies that compare imported PSS/E cases with ANDES 2.0.

Registers nothing and runs nothing: the data folder, the DYR filter (which records both tools
read), our case from RAW + DYR with ANDES's PV set points, the switch to ANDES's swing
equation, and one CSV writer/reader of stored ANDES traces (a ``#`` comment line naming where
the numbers come from, then a header and rows).  Used by ``andes_tds.py`` and
``benchmarks/bench_andes.py``.
"""
from __future__ import annotations

import contextlib
import csv
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"

__all__ = ["ROOT", "DATA", "filter_dyr", "our_case", "andes_swing_form", "write_traces", "read_traces",
           "andes_load"]


def filter_dyr(src: Path, dst: Path, models) -> Path:
    """``dst``: the records of ``src`` whose model is in ``models`` (others, and ANDES's
    ``Toggle`` records, left out); a stabilizer is kept only at a generator whose exciter is
    kept (PSS/E and ANDES give its output nowhere to go otherwise)."""
    from cases.psse.dyr import read_dyr
    keep_models = {m.upper() for m in models}
    dyr = read_dyr(src)
    lines = src.read_text().splitlines()
    stabilizers = {"IEEEST", "ST2CUT", "PSS2A", "STAB1"}
    exciter_at = {(r.bus, r.id) for r in dyr.records if r.model in keep_models
                  and r.model not in stabilizers and r.model not in {"GENROU", "GENCLS", "GENSAL"}
                  and r.model not in {"TGOV1", "IEEEG1", "HYGOV", "GGOV1"}}
    keep = []
    for r in dyr.records:
        if r.model not in keep_models:
            continue
        if r.model in stabilizers and (r.bus, r.id) not in exciter_at:
            continue
        keep.append("\n".join(lines[r.line - 1:r.last_line]))
    dst.write_text("\n".join(keep) + "\n")
    return dst


def generators_as_loads(src: Path, dst: Path, replace, prefix: str) -> tuple[Path, int]:
    """``dst``: the RAW ``src`` with each generator for which ``replace(bus, id, status)`` is true
    replaced by a load (ID ``prefix`` + its ID) of minus its PG, QG (the solved values: the power flow
    is unchanged), and the PV buses left without an in-service generator made PQ; returns it and the
    number of generators replaced.  A slack bus left without one is refused (``ValueError``)."""
    section, loads, kept, out = None, [], set(), []
    for ln in src.read_text().splitlines():
        if "BEGIN GENERATOR DATA" in ln or "END OF GENERATOR DATA" in ln:
            section = "gen" if "BEGIN GENERATOR DATA" in ln else None
        elif section == "gen":
            f = [v.strip() for v in ln.split(",")]
            bus, gid, stat = int(f[0]), f[1].strip("'").strip(), int(f[14])
            if replace(bus, gid, stat):
                loads.append(f"{bus},'{prefix}{gid}',1,1,1,{-float(f[2])},{-float(f[3])},0,0,0,0,1,1,0")
                continue
            if stat == 1:
                kept.add(bus)
        out.append(ln)
    res, section = [], "bus"
    for ln in out:
        if "END OF BUS DATA" in ln:
            section = None
        elif section == "bus" and "," in ln and not ln.lstrip().startswith("0 "):
            f = ln.split(",")
            if len(f) > 3 and int(f[0]) not in kept and f[3].strip() in ("2", "3"):
                if f[3].strip() == "3":
                    raise ValueError(f"{src}: the slack bus {f[0].strip()} is left without an in-service generator")
                f[3] = "1"
                ln = ",".join(f)
        if "END OF LOAD DATA" in ln:
            res.extend(loads)
        res.append(ln)
    dst.write_text("\n".join(res) + "\n")
    return dst, len(loads)


def our_case(raw: Path, dyr: Path):
    """Our :class:`~cases.model.Case` of RAW + DYR, PV buses at the generators' VS (ANDES's choice)."""
    from cases.psse.convert import DyrTarget, from_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    from modelgen.devices import REGISTRY
    targets = {k: DyrTarget(v["table"], v["model"], v["columns"]) for k, v in REGISTRY.dyr_targets().items()}
    return from_psse(read_raw(raw), read_dyr(dyr), targets=targets, pv_setpoint="vs")


@contextlib.contextmanager
def andes_swing_form(active: bool = True):
    """Within the block our machines take ANDES's constant-torque swing equation
    :math:`2H\\dot{\\Delta\\omega} = T_m - T_e - D\\Delta\\omega` instead of PSS/E's
    :math:`(P_m - D\\Delta\\omega)/(1+\\Delta\\omega) - T_e` (systems built inside the block;
    generated C follows by its equation hash)."""
    import modelgen.devices.gencls as gencls
    import modelgen.devices.genrou as genrou
    import modelgen.devices.gensal as gensal
    import modelgen.system as system
    mods = (genrou, gencls, gensal)
    saved = [m.swing_rhs for m in mods]
    classes = (genrou.GENROU, gencls.GENCLS, gensal.GENSAL)
    if active:
        for m in mods:
            m.swing_rhs = lambda Pm, Te, D, w: Pm - D * w - Te
    for c in classes:
        system._FUNCTION_CACHE.pop(c, None)
    try:
        yield
    finally:
        for m, f in zip(mods, saved):
            m.swing_rhs = f
        for c in classes:
            system._FUNCTION_CACHE.pop(c, None)


def andes_load(raw: Path, dyr: Path, *, numba: bool = False):
    """An ANDES system of RAW + DYR, not yet set up (default configuration, no output files)."""
    import tempfile

    import andes
    # no log file: ANDES's default log_path is a new tempfile.mkdtemp() per call, left behind
    andes.config_logger(stream_level=40, file=False, log_path=tempfile.gettempdir())
    opts = ["Runtime.numba=1"] if numba else []
    return andes.load(str(raw), addfile=str(dyr), setup=False, no_output=True, default_config=True,
                      config_option=opts)


def write_traces(path: Path, comment: str, columns: dict) -> None:
    """Write ``columns`` (name -> 1-D array, all of one length) to ``path`` with ``comment``."""
    with path.open("w", newline="") as fh:
        fh.write(f"# {comment}\n")
        w = csv.writer(fh)
        w.writerow(list(columns))
        n = len(next(iter(columns.values())))
        for i in range(n):
            w.writerow([f"{columns[k][i]:.7g}" for k in columns])


def read_traces(path: Path) -> dict:
    """The columns of a file written by :func:`write_traces` (name -> array)."""
    with path.open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
