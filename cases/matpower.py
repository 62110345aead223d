"""Reader for MATPOWER version-2 case files (``mpc.baseMVA``, ``mpc.bus``, ``mpc.gen``, ``mpc.branch``).

Only the power-flow data is read; the result is a :class:`cases.model.Case` with
empty machine, exciter, stabilizer and SVC tables (MATPOWER holds no dynamic data).

Column meanings follow the MATPOWER case format (``caseformat``, MATPOWER manual,
Appendix B); 1-based column numbers:

==========  ============================================================================
matrix      columns used
==========  ============================================================================
mpc.bus     1 BUS_I, 2 BUS_TYPE, 3 PD (MW), 4 QD (MVAr), 5 GS (MW at 1 pu V),
            6 BS (MVAr at 1 pu V), 8 VM (pu), 9 VA (deg), 10 BASE_KV (kV)
mpc.gen     1 GEN_BUS, 2 PG (MW), 3 QG (MVAr), 6 VG (pu), 8 GEN_STATUS
mpc.branch  1 F_BUS, 2 T_BUS, 3 BR_R, 4 BR_X, 5 BR_B (pu), 9 TAP (0 means 1),
            10 SHIFT (deg), 11 BR_STATUS
==========  ============================================================================

Conversions (system base :math:`S_B` = ``mpc.baseMVA``):

* bus type 3 -> slack (kind 1), 2 -> PV (kind 2), 1 -> PQ (kind 3); type 4
  (isolated) is not supported and raises :class:`CaseDataError`;
* :math:`P_L = PD/S_B`, :math:`Q_L = QD/S_B`, :math:`g_{sh} = GS/S_B`,
  :math:`b_{sh} = BS/S_B` (pu);
* generators with ``GEN_STATUS > 0`` are summed per bus into ``p_gen``, ``q_gen``
  (pu); at slack and PV buses the generator's ``VG`` replaces the bus ``VM`` as
  the voltage set point (as MATPOWER does); several in-service generators at one
  bus must agree on ``VG``;
* a PV bus without an in-service generator becomes PQ (as MATPOWER's ``bustypes``
  does); a slack bus without one is an error;
* branch ``TAP = 0`` means a line (ratio 1).

MATPOWER stores no system frequency; ``frequency_hz`` is a keyword (default 60 Hz,
right for both shipped MATPOWER cases).
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from cases.errors import CaseDataError
from cases.files import read_user_text
from cases.mfile import parse_matrices, parse_scalars
from cases.model import BUS_PQ, BUS_PV, BUS_SLACK, ID_MAX, SCHEMAS, Case, Table, non_integer_rows

__all__ = ["read_matpower", "empty_table"]

log = logging.getLogger(__name__)

# minimum number of columns we need (the highest 1-based column read)
_MIN_COLS = {"mpc.bus": (10, "BASE_KV"), "mpc.gen": (8, "GEN_STATUS"), "mpc.branch": (11, "BR_STATUS")}
_BUS_TYPE = {3: BUS_SLACK, 2: BUS_PV, 1: BUS_PQ}


def empty_table(kind: str, source: str = "<memory>") -> Table:
    """A :class:`Table` of ``kind`` with every column present and no rows.

    Parameters
    ----------
    kind : str
        A table name of :data:`cases.model.SCHEMAS` (``"svcs"``, ...).
    source : str
        Where the (absent) rows come from, quoted in errors.
    """
    return Table(kind, {c.name: [] for c in SCHEMAS[kind]}, source)


def _matrix(mats: dict, name: str, source: str) -> np.ndarray:
    if name not in mats:
        raise CaseDataError(f"{source}: matrix {name!r} is missing (MATPOWER v2 case files "
                            f"assign mpc.bus, mpc.gen and mpc.branch)")
    arr = mats[name]
    need, field = _MIN_COLS[name]
    if arr.shape[0] == 0:
        raise CaseDataError(f"{source}: matrix {name!r} is empty")
    if arr.shape[1] < need:
        raise CaseDataError(f"{source}: matrix {name!r} row 1 has {arr.shape[1]} columns, "
                            f"need at least {need} ({field} is column {need})")
    return arr


def _int_column(arr: np.ndarray, col: int, name: str, field: str, source: str,
                lo: int = 1, hi: int = ID_MAX) -> np.ndarray:
    """1-based column ``col`` of ``arr`` checked to hold integers in ``lo..hi``."""
    values = arr[:, col - 1]
    bad = non_integer_rows(values, lo, hi)
    if bad.size:
        i = bad[0]
        raise CaseDataError(f"{source}: {name} row {i + 1}, field {field}: {float(values[i])!r} is "
                            f"not an integer in {lo}..{hi}")
    return values.astype(np.int64)


def _bus_table(bus: np.ndarray, base_mva: float, source: str):
    numbers = _int_column(bus, 1, "mpc.bus", "BUS_I", source)
    types = _int_column(bus, 2, "mpc.bus", "BUS_TYPE", source, lo=-ID_MAX)
    kind = np.empty(len(types), dtype=np.int64)
    for i, t in enumerate(types):
        if t == 4:
            raise CaseDataError(f"{source}: mpc.bus row {i + 1} (bus {numbers[i]}): BUS_TYPE = 4 "
                                f"(isolated) is not supported; remove the bus and its branches")
        if t not in _BUS_TYPE:
            raise CaseDataError(f"{source}: mpc.bus row {i + 1} (bus {numbers[i]}): BUS_TYPE = {t}, "
                                f"must be 1 (PQ), 2 (PV) or 3 (reference)")
        kind[i] = _BUS_TYPE[t]
    cols = {
        "number": numbers,
        "kind": kind,
        "v_mag": bus[:, 7],
        "v_ang_deg": bus[:, 8],
        "p_load": bus[:, 2] / base_mva,
        "q_load": bus[:, 3] / base_mva,
        "g_shunt": bus[:, 4] / base_mva,
        "b_shunt": bus[:, 5] / base_mva,
        "base_kv": bus[:, 9],
    }
    return cols


def _apply_generators(cols: dict, gen: np.ndarray, base_mva: float, source: str) -> None:
    """Sum in-service generators into ``p_gen``/``q_gen``; set VG; demote PV buses without one."""
    numbers = cols["number"]
    pos = {int(b): i for i, b in enumerate(numbers)}
    nb = len(numbers)
    p_gen = np.zeros(nb)
    q_gen = np.zeros(nb)
    v_mag = np.array(cols["v_mag"], dtype=float)
    kind = cols["kind"]
    vg_row: dict[int, int] = {}
    gen_bus = _int_column(gen, 1, "mpc.gen", "GEN_BUS", source)
    for g in range(gen.shape[0]):
        bus = int(gen_bus[g])
        if bus not in pos:
            raise CaseDataError(f"{source}: mpc.gen row {g + 1}: GEN_BUS = {bus} is not a bus "
                                f"of mpc.bus")
        if not np.isfinite(gen[g, 7]):
            raise CaseDataError(f"{source}: mpc.gen row {g + 1} (bus {bus}), field GEN_STATUS: "
                                f"{float(gen[g, 7])!r} is not a finite number (> 0 in service)")
        if not gen[g, 7] > 0:  # GEN_STATUS
            continue
        for col, field in ((1, "PG"), (2, "QG"), (5, "VG")):
            if not np.isfinite(gen[g, col]):
                raise CaseDataError(f"{source}: mpc.gen row {g + 1} (bus {bus}), field {field}: "
                                    f"{float(gen[g, col])!r} is not a finite number")
        i = pos[bus]
        p_gen[i] += gen[g, 1] / base_mva
        q_gen[i] += gen[g, 2] / base_mva
        if kind[i] in (BUS_SLACK, BUS_PV):
            vg = gen[g, 5]
            if i in vg_row and vg != v_mag[i]:
                raise CaseDataError(f"{source}: mpc.gen row {g + 1} (bus {bus}): VG = {vg:g} pu "
                                    f"differs from VG = {v_mag[i]:g} pu of mpc.gen row "
                                    f"{vg_row[i] + 1} at the same bus")
            vg_row.setdefault(i, g)
            v_mag[i] = vg
    for i in range(nb):
        if i in vg_row:
            continue
        if kind[i] == BUS_SLACK:
            raise CaseDataError(f"{source}: mpc.bus row {i + 1} (bus {numbers[i]}): reference bus "
                                f"(BUS_TYPE 3) has no in-service generator in mpc.gen")
        if kind[i] == BUS_PV:
            log.info("%s: bus %d is PV but has no in-service generator; treated as PQ",
                     source, numbers[i])
            kind[i] = BUS_PQ
    cols.update(p_gen=p_gen, q_gen=q_gen, v_mag=v_mag, kind=kind)


def _branch_table(br: np.ndarray, known: set[int], source: str) -> dict:
    f = _int_column(br, 1, "mpc.branch", "F_BUS", source)
    t = _int_column(br, 2, "mpc.branch", "T_BUS", source)
    for i in range(br.shape[0]):
        for field, b in (("F_BUS", f[i]), ("T_BUS", t[i])):
            if int(b) not in known:
                raise CaseDataError(f"{source}: mpc.branch row {i + 1} ({f[i]}-{t[i]}): {field} = {b} "
                                    f"is not a bus of mpc.bus")
    status = _int_column(br, 11, "mpc.branch", "BR_STATUS", source, lo=-ID_MAX)
    bad = np.flatnonzero((status != 0) & (status != 1))
    if bad.size:
        i = bad[0]
        raise CaseDataError(f"{source}: mpc.branch row {i + 1} ({f[i]}-{t[i]}): BR_STATUS = "
                            f"{status[i]}, must be 0 or 1")
    tap = br[:, 8].copy()
    tap[tap == 0] = 1.0
    return {"from_bus": f, "to_bus": t, "r": br[:, 2], "x": br[:, 3], "b": br[:, 4],
            "tap": tap, "shift_deg": br[:, 9], "status": status}


def _first_comment(text: str) -> str:
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("%"):
            return s.lstrip("%").strip()
    return ""


def read_matpower(path, *, frequency_hz: float = 60.0) -> Case:
    """Read a MATPOWER v2 case file into a :class:`Case`.

    Parameters
    ----------
    path : str or Path
        The ``.m`` file.
    frequency_hz : float
        System frequency (MATPOWER files do not store it).

    Returns
    -------
    Case
        Named after the file stem; per unit on ``mpc.baseMVA``.

    Raises
    ------
    CaseDataError
        Missing matrix or ``mpc.baseMVA``, too few columns, unsupported bus type,
        a generator or branch at an unknown bus, or any value rejected by the
        :class:`Case` schema; the message names file, matrix, 1-based row and field.
    """
    path = Path(path)
    source = str(path)
    text = read_user_text(path, "MATPOWER case file")
    scalars = parse_scalars(text, source)
    if "mpc.baseMVA" not in scalars:
        raise CaseDataError(f"{source}: scalar 'mpc.baseMVA' is missing (system MVA base)")
    base_mva = scalars["mpc.baseMVA"]
    if not (base_mva > 0 and np.isfinite(base_mva)):
        raise CaseDataError(f"{source}: mpc.baseMVA = {base_mva:g}, must be a finite number > 0")
    mats = parse_matrices(text, source, only=("mpc.bus", "mpc.gen", "mpc.branch"))
    bus = _matrix(mats, "mpc.bus", source)
    gen = _matrix(mats, "mpc.gen", source)
    branch = _matrix(mats, "mpc.branch", source)

    cols = _bus_table(bus, base_mva, source)
    uniq, counts = np.unique(cols["number"], return_counts=True)
    if np.any(counts > 1):
        dup = int(uniq[counts > 1][0])
        rows = [i + 1 for i, b in enumerate(cols["number"]) if b == dup]
        raise CaseDataError(f"{source}: mpc.bus rows {rows}: BUS_I = {dup} appears more than once")
    _apply_generators(cols, gen, base_mva, source)
    buses = Table("buses", cols, source)
    branches = Table("branches", _branch_table(branch, set(int(b) for b in cols["number"]), source),
                     source)
    citation = {"file": path.name, "description": _first_comment(text)}
    return Case(name=path.stem, base_mva=float(base_mva), frequency_hz=float(frequency_hz),
                buses=buses, branches=branches,
                machines=empty_table("machines", source), exciters=empty_table("exciters", source),
                stabilizers=empty_table("stabilizers", source), svcs=empty_table("svcs", source),
                citation=citation, source=source)
