"""The ``Case``: immutable, validated test-system data (no numerics beyond checks).

A case is a set of named tables (buses, branches, machines, exciters, governors,
stabilizers, svcs), each a mapping of column name -> read-only numpy array, plus
metadata (base MVA, frequency, citation, operating-point sweep).  The network tables'
columns are declared once in :data:`SCHEMAS` with their unit, base and valid range; a
table is checked against its schema when it is built, and a violation raises
:class:`~cases.errors.CaseDataError` naming the source file, table, row (the device's
bus), field, value and rule.

The device tables (:data:`DEVICE_TABLES`) are generic: a ``bus``, a ``model`` (the name of
a registered device model, text) and any number of numeric *parameter columns*, where a
blank cell (nan) means "not given" and ``inf``/``-inf`` are admitted.  Which columns a
model reads, their units, ranges and lead-lag rules are declared by the model itself
(``modelgen.devices``) and checked when a system is built, with errors that name the
file, line, bus and field through :meth:`Table.where`.  This layer checks only the
structure: devices on existing buses, one device per table per (bus, ``id``), exciters,
governors and stabilizers at a machine with the same (bus, ``id``).

The ``id`` column (text, default ``1``) tells several machines at one bus apart (the PSS/E
machine ID); an exciter, governor or stabilizer serves the machine with its bus and id.  A
case with one machine per bus (every shipped case) needs no ``id`` column.

Per-unit conventions
--------------------
* Network quantities (bus powers, shunts, branch r/x/b): per unit on the system
  base ``base_mva`` (100 MVA in all shipped cases).
* Machine impedances, inertia H and damping D: per unit on the machine's own
  ``mva_base`` (H in MW s/MVA).
* SVC susceptance limits: per unit on the SVC's own ``mva_base``.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from cases.errors import CaseDataError

__all__ = ["Column", "SCHEMAS", "DEVICE_TABLES", "Table", "Case", "BUS_SLACK", "BUS_PV", "BUS_PQ", "ID_MAX",
           "non_integer_rows", "SWEEP_RULES", "check_topology", "PARAMETER_COLUMN", "device_keys"]

BUS_SLACK, BUS_PV, BUS_PQ = 1, 2, 3
INF = math.inf
#: Largest bus number (and any other integer id): 2**31 - 1, so ids fit every integer type.
ID_MAX = 2 ** 31 - 1


def non_integer_rows(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Indices of ``values`` that are not finite integers in ``lo..hi`` (every reader's id check).

    Parameters
    ----------
    values : ndarray of float
    lo, hi : float
        Inclusive bounds.
    """
    with np.errstate(invalid="ignore"):
        return np.flatnonzero(~np.isfinite(values) | (values != np.round(values)) | (values < lo)
                              | (values > hi))


@dataclass(frozen=True)
class Column:
    """One declared column: name, unit, base, meaning, valid range, default.

    ``default=None`` means the column is required.  ``lo_open`` makes the lower
    bound strict (``value > lo``).  ``finite=False`` admits ``inf``/``-inf``
    (limits that may be absent); every other column must be finite.  Integer
    columns are finite integers in ``lo..hi`` (ids: 1..:data:`ID_MAX`).  A ``text``
    column holds one non-empty name per row (a device table's ``model``).

    Attributes
    ----------
    name, unit, meaning : str
        Column name, unit (``pu sys``, ``s``, ``-``...) and one-line meaning (``cases/FORMAT.md``).
    lo, hi : float
        Valid range.
    lo_open : bool
        Strict lower bound.
    default : float or None
        Value of a missing column (a str for a text column); ``None``: required.
    integer, finite, text : bool
        Integer column; finite values required; a text (model name) column.
    """

    name: str
    unit: str
    meaning: str
    lo: float = -INF
    hi: float = INF
    lo_open: bool = False
    default: float | None = None
    integer: bool = False
    finite: bool = True
    text: bool = False


def _c(*args, **kw) -> Column:
    return Column(*args, **kw)


SCHEMAS: dict[str, tuple[Column, ...]] = {
    "buses": (
        _c("number", "-", "bus number", lo=1, hi=ID_MAX, integer=True),
        _c("kind", "-", "1 slack, 2 PV, 3 PQ", lo=1, hi=3, integer=True),
        _c("v_mag", "pu", "stored voltage magnitude (start value; PV set point)", lo=0, lo_open=True),
        _c("v_ang_deg", "deg", "stored voltage angle (start value)"),
        _c("p_gen", "pu sys", "active generation"),
        _c("q_gen", "pu sys", "reactive generation (start value)"),
        _c("p_load", "pu sys", "active load"),
        _c("q_load", "pu sys", "reactive load"),
        _c("g_shunt", "pu sys", "shunt conductance at V = 1 pu"),
        _c("b_shunt", "pu sys", "shunt susceptance at V = 1 pu (capacitive > 0)"),
        _c("base_kv", "kV", "nominal voltage (0 if unknown)", lo=0, default=0.0),
    ),
    "branches": (
        _c("from_bus", "-", "from bus number", lo=1, hi=ID_MAX, integer=True),
        _c("to_bus", "-", "to bus number", lo=1, hi=ID_MAX, integer=True),
        _c("r", "pu sys", "series resistance"),
        _c("x", "pu sys", "series reactance"),
        _c("b", "pu sys", "total line charging susceptance"),
        _c("tap", "-", "off-nominal turns ratio at the from side (1 = none)", lo=0, lo_open=True, default=1.0),
        _c("shift_deg", "deg", "phase shift at the from side", default=0.0),
        _c("status", "-", "1 in service, 0 out", lo=0, hi=1, integer=True, default=1),
    ),
    "machines": (
        _c("bus", "-", "terminal bus number", lo=1, hi=ID_MAX, integer=True),
        _c("model", "-", "machine model (classical, two_axis, ...)", text=True),
        _c("id", "-", "machine identifier at its bus (PSS/E machine ID)", text=True, default="1"),
        _c("p_weight", "-", "weight of its share of the bus's active generation among the machines "
           "there (share = weight / sum of weights)", lo=0, default=1.0),
        _c("q_weight", "-", "weight of its share of the bus's reactive generation (may be negative)",
           default=1.0),
        _c("mva_base", "MVA", "machine base (its rating; per-unit machine data are on it)", lo=0, lo_open=True),
    ),
    "exciters": (
        _c("bus", "-", "bus of the machine it excites", lo=1, hi=ID_MAX, integer=True),
        _c("model", "-", "exciter model (ac4a, sexs, ...)", text=True),
        _c("id", "-", "identifier of the machine at its bus it serves", text=True, default="1"),
    ),
    "governors": (
        _c("bus", "-", "bus of the machine it drives", lo=1, hi=ID_MAX, integer=True),
        _c("model", "-", "turbine-governor model (tgov1, ...)", text=True),
        _c("id", "-", "identifier of the machine at its bus it serves", text=True, default="1"),
    ),
    "stabilizers": (
        _c("bus", "-", "bus of the machine whose speed it reads", lo=1, hi=ID_MAX, integer=True),
        _c("model", "-", "stabilizer model (pss1a, ...)", text=True),
        _c("id", "-", "identifier of the machine at its bus it serves", text=True, default="1"),
    ),
    "svcs": (
        _c("bus", "-", "bus number", lo=1, hi=ID_MAX, integer=True),
        _c("model", "-", "SVC model (svc_type1, ...)", text=True),
    ),
    "loads": (
        _c("bus", "-", "bus number", lo=1, hi=ID_MAX, integer=True),
        _c("model", "-", "load model (zip, ...)", text=True),
        _c("id", "-", "load identifier at its bus (PSS/E load ID)", text=True, default="1"),
    ),
}


#: Device tables (generic: bus, model, parameter columns) -> what one row is, for messages.
DEVICE_TABLES: dict[str, str] = {"machines": "machine", "exciters": "exciter", "governors": "governor",
                                 "stabilizers": "stabilizer", "svcs": "SVC", "loads": "load"}
#: Name of a parameter column of a device table.
PARAMETER_COLUMN = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
#: A device model name in a ``model`` column.
_MODEL_NAME = re.compile(r"[A-Za-z0-9_]{1,64}")


def _fmt(value: float) -> str:
    """A number as the user would write it: ``3``, ``0.25``, ``1e+300``, ``inf``, ``nan``."""
    v = float(value)
    if math.isfinite(v) and v == round(v) and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


def _bus_list(numbers, limit: int = 10) -> str:
    """``4, 7, 9`` or ``1, 2, ... 10 and 35 more``: at most ``limit`` bus numbers."""
    nums = [str(int(b)) for b in numbers]
    if len(nums) <= limit:
        return ", ".join(nums)
    return ", ".join(nums[:limit]) + f" and {len(nums) - limit} more"


def _valid_id(values, i: int) -> int | None:
    try:
        x = float(values[i])
    except (TypeError, ValueError, IndexError):
        return None
    return int(x) if math.isfinite(x) and x == round(x) and 1 <= x <= ID_MAX else None


def _row_where(kind: str, source: str, lines, cols: Mapping, i: int) -> str:
    """Where row ``i`` is: ``<file> line 14 (bus 7)`` when the source lines are known,
    else ``<source>: machines row 3 (bus 7)``; the bus or branch is shown when valid."""
    ident = ""
    if "from_bus" in cols:
        f, t = _valid_id(cols["from_bus"], i), _valid_id(cols.get("to_bus", ()), i)
        ident = f"branch {f}-{t}" if f and t else ""
    else:
        for key in ("bus", "number"):
            if key in cols and _valid_id(cols[key], i):
                ident = f"bus {_valid_id(cols[key], i)}"
                if "id" in cols and str(cols["id"][i]) != "1":      # several machines at a bus
                    ident += f", id {cols['id'][i]}"
                break
    tail = f" ({ident})" if ident else ""
    if lines is not None:
        return f"{source} line {lines[i]}{tail}"
    return f"{source}: {kind} row {i + 1}{tail}"


class Table(Mapping[str, np.ndarray]):
    """Read-only column table validated against ``SCHEMAS[kind]``.

    Parameters
    ----------
    kind : str
        Key of :data:`SCHEMAS`.
    columns : mapping
        Column name -> 1-D sequence.  Missing optional columns take their default;
        a missing required column, an unknown column, a length mismatch or a value
        outside its range raises :class:`CaseDataError`.  In a device table
        (:data:`DEVICE_TABLES`) every column not in the schema is a numeric parameter
        column (nan = blank, inf allowed), listed in ``parameter_columns``.
    source : str
        File the data came from, quoted in errors.
    lines : sequence of int, optional
        Line of ``source`` holding each row (1-based; a CSV's header is line 1).
        When given, errors name ``<source> line <n>``; else ``<kind> row <i>``.
    """

    def __init__(self, kind: str, columns: Mapping[str, object], source: str = "<memory>",
                 lines=None):
        if kind not in SCHEMAS:
            raise CaseDataError(f"{source}: unknown table {kind!r}; known: {sorted(SCHEMAS)}")
        schema = {c.name: c for c in SCHEMAS[kind]}
        unknown = sorted(set(columns) - set(schema))
        if kind in DEVICE_TABLES:
            bad = [c for c in unknown if not (isinstance(c, str) and PARAMETER_COLUMN.fullmatch(c))]
            if bad:
                raise CaseDataError(f"{source}: table {kind!r}: column name {str(bad[0])[:40]!r} is not a "
                                    f"parameter name (a letter or _, then letters, digits, _)")
            params = tuple(c for c in columns if c not in schema)
        elif unknown:
            raise CaseDataError(f"{source}: table {kind!r} has unknown column(s) {unknown}; "
                                f"known: {list(schema)}")
        else:
            params = ()
        raw: dict[str, np.ndarray] = {}
        n = None
        for name, values in columns.items():
            if name in schema and schema[name].text:
                arr = np.array([str(v).strip() for v in np.asarray(values, dtype=object).reshape(-1)],
                               dtype=object)
            else:
                try:
                    arr = np.array(values, dtype=float).reshape(-1)
                except (TypeError, ValueError):
                    raise CaseDataError(f"{source}: table {kind!r} column {name!r}: the values are not "
                                        f"all numbers") from None
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise CaseDataError(f"{source}: table {kind!r} column {name!r} has {arr.size} rows, "
                                    f"other columns have {n}")
            raw[name] = arr
        n = n or 0
        if lines is not None:
            lines = tuple(int(x) for x in lines)
            if len(lines) != n:
                raise CaseDataError(f"{source}: table {kind!r}: {len(lines)} line numbers for {n} rows")
        data: dict[str, np.ndarray] = {}
        for col in SCHEMAS[kind]:
            if col.name in raw:
                arr = raw[col.name]
            elif col.default is not None and col.text:
                arr = np.array([str(col.default)] * n, dtype=object)
            elif col.default is not None:
                arr = np.full(n, col.default, dtype=float)
            else:
                raise CaseDataError(f"{source}: table {kind!r} is missing required column {col.name!r} "
                                    f"({col.meaning}, {col.unit})")
            _check_column(col, arr, lambda i: _row_where(kind, source, lines, raw, i))
            if col.integer:
                arr = arr.astype(np.int64)
            arr.setflags(write=False)
            data[col.name] = arr
        for name in params:
            arr = raw[name]
            arr.setflags(write=False)
            data[name] = arr
        self.parameter_columns = params
        self.kind = kind
        self.source = source
        self.lines = lines
        self._data = data
        self._n = n

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self._data[key]
        except KeyError:
            raise KeyError(f"table {self.kind!r} has no column {key!r}; columns: {list(self._data)}") from None

    def rows_of_model(self, model: str) -> np.ndarray:
        """Indices of the rows whose ``model`` is ``model`` (device tables)."""
        return np.flatnonzero(self._data["model"] == model)

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    @property
    def rows(self) -> int:
        return self._n

    def replace(self, **columns) -> "Table":
        """A new table with some columns replaced (validated again); line numbers are kept."""
        merged = dict(self._data)
        merged.update(columns)
        return Table(self.kind, merged, self.source, self.lines)

    def select(self, mask) -> "Table":
        """A new table holding only the rows where ``mask`` is true."""
        mask = np.asarray(mask, dtype=bool)
        lines = None if self.lines is None else [x for x, keep in zip(self.lines, mask) if keep]
        return Table(self.kind, {k: v[mask] for k, v in self._data.items()}, self.source, lines)

    def where(self, i: int) -> str:
        """Where row ``i`` (0-based) is, for messages: ``buses.csv line 14 (bus 7)``."""
        return _row_where(self.kind, self.source, self.lines, self._data, i)

    def ref(self, i: int) -> str:
        """Short reference to row ``i`` within its source: ``line 14`` or ``row 13``."""
        return f"line {self.lines[i]}" if self.lines is not None else f"row {i + 1}"


def _check_column(col: Column, arr: np.ndarray, where) -> None:
    """Range, integer and finiteness rules of ``col``; ``where(i)`` locates row ``i``."""
    def fail(i, rule):
        raise CaseDataError(f"{where(i)}, field {col.name}: {rule} ({col.meaning})")

    if col.text:
        for i, name in enumerate(arr):
            if not _MODEL_NAME.fullmatch(name):
                fail(i, "is empty" if not name else f"{name[:40]!r} is not a model name (letters, digits, _)")
        return
    bad = np.flatnonzero(np.isnan(arr))
    if bad.size:
        fail(bad[0], "nan is not a number")
    if col.integer:
        bad = non_integer_rows(arr, col.lo, col.hi)
        if bad.size:
            fail(bad[0], f"{_fmt(arr[bad[0]])} is not an integer in {_fmt(col.lo)}..{_fmt(col.hi)}")
        return
    if col.finite:
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            fail(bad[0], f"{_fmt(arr[bad[0]])} is not a finite number")
    low = arr <= col.lo if col.lo_open else arr < col.lo
    bad = np.flatnonzero(low | (arr > col.hi))
    if bad.size:
        i = bad[0]
        rule = (f"must be > {col.lo:g}" if col.lo_open else f"must be >= {col.lo:g}") \
            if low[i] else f"must be <= {col.hi:g}"
        unit = "" if col.unit == "-" else f" {col.unit}"
        fail(i, f"{_fmt(arr[i])}{unit}, {rule}")


@dataclass(frozen=True)
class Case:
    """A test system: tables plus metadata.  Immutable; validated on construction.

    Cross-table rules checked here: at least one bus, bus numbers unique, exactly
    one slack bus, every device on an existing bus, at most one device of a table
    per bus, branches between two different buses with r, x not both zero,
    every bus connected to the slack through in-service branches
    (:func:`check_topology`), every exciter, governor and stabilizer at a bus that
    has a machine, ``sweep`` as in :data:`SWEEP_RULES`.  A device's own parameters
    (and whether its machine model takes what it gives) are checked by its model when
    a system is built.  Errors name the file and line (or table row) of the row at fault.
    ``governors`` and ``loads`` are optional (empty tables by default).

    Attributes
    ----------
    name : str
        Case name (``case.toml``).
    base_mva, frequency_hz : float
        System base (MVA) and nominal frequency (Hz).
    buses, branches : Table
        The network (``cases/FORMAT.md``: ``buses.csv``, ``branches.csv``).
    machines, exciters, stabilizers, svcs, governors : Table
        The device tables, each row a ``model`` and its parameters.
    loads : Table
        Load devices with their own model (a ZIP load per PSS/E load of an imported grid),
        beside the bus table's ``p_load``/``q_load`` (constant impedance in the dynamics).
    citation : mapping of str to str
        Where the data come from (``[citation]``).
    sweep : mapping
        The stress sweep (``[sweep]``: machines raised together, ``p_mw`` points).
    source : str
        File or folder the case was read from, quoted in errors.
    pmus : tuple of int
        A PMU placement carried with the case in memory (an imported grid's overlay ``[pmus]``);
        a case folder's ``pmus.txt`` is read instead when it exists
        (:func:`analysis.estimation.pmu.case_placement`).
    """

    name: str
    base_mva: float
    frequency_hz: float
    buses: Table
    branches: Table
    machines: Table
    exciters: Table
    stabilizers: Table
    svcs: Table
    citation: Mapping[str, str] = field(default_factory=dict)
    sweep: Mapping[str, object] = field(default_factory=dict)
    source: str = "<memory>"
    governors: Table = field(default_factory=lambda: Table("governors", {"bus": [], "model": []}))
    loads: Table = field(default_factory=lambda: Table("loads", {"bus": [], "model": []}))
    pmus: tuple = ()

    def __post_init__(self):
        _validate_case(self)

    def replace(self, **changes) -> "Case":
        return dataclasses.replace(self, **changes)

    def bus_index(self) -> dict[int, int]:
        """Bus number -> position in the bus table."""
        return {int(b): i for i, b in enumerate(self.buses["number"])}

    @property
    def slack_bus(self) -> int:
        return int(self.buses["number"][self.buses["kind"] == BUS_SLACK][0])


def _validate_case(case: Case) -> None:
    src = case.source
    for key in ("base_mva", "frequency_hz"):
        value = getattr(case, key)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                or not (math.isfinite(value) and value > 0):
            raise CaseDataError(f"{src}: {key} = {value!r}, must be a finite number > 0")
    for attr in ("buses", "branches") + tuple(DEVICE_TABLES):
        table = getattr(case, attr)
        if not isinstance(table, Table) or table.kind != attr:
            raise CaseDataError(f"{src}: {attr} must be a Table of kind {attr!r}, got "
                                f"{type(table).__name__}")
    b = case.buses
    numbers = b["number"]
    if b.rows == 0:
        raise CaseDataError(f"{b.source}: no buses; a case needs at least the slack bus")
    first: dict[int, int] = {}
    for i, num in enumerate(numbers):
        if int(num) in first:
            raise CaseDataError(f"{b.where(i)}: bus number {int(num)} appears more than once "
                                f"(first on {b.ref(first[int(num)])})")
        first[int(num)] = i
    slack = np.flatnonzero(b["kind"] == BUS_SLACK)
    if slack.size != 1:
        found = ("none" if slack.size == 0 else ", ".join(
            f"bus {int(numbers[i])} ({b.ref(i)})" for i in slack[:10]))
        raise CaseDataError(f"{b.source}: {slack.size} slack buses (kind 1): {found}; "
                            f"need exactly one")
    for tname, cols in (("branches", ("from_bus", "to_bus")),) + tuple((t, ("bus",)) for t in DEVICE_TABLES):
        table: Table = getattr(case, tname)
        for cname in cols:
            for i, num in enumerate(table[cname]):
                if int(num) not in first:
                    raise CaseDataError(f"{table.where(i)}, field {cname}: {int(num)} is not a bus "
                                        f"of the case (no bus {int(num)} in {b.source})")
    for tname in DEVICE_TABLES:
        table = getattr(case, tname)
        seen: dict[tuple[int, str], int] = {}
        ids = table["id"] if "id" in table else ["1"] * table.rows
        for i, (num, ident) in enumerate(zip(table["bus"], ids)):
            key = (int(num), str(ident))
            if key in seen:
                which = "" if key[1] == "1" else f" with id {key[1]}"
                raise CaseDataError(f"{table.where(i)}: a second {DEVICE_TABLES[tname]} at bus {int(num)}{which} "
                                    f"(the first is on {table.ref(seen[key])}); at most one per bus and id")
            seen[key] = i
    br = case.branches
    for i in range(br.rows):
        if br["from_bus"][i] == br["to_bus"][i]:
            raise CaseDataError(f"{br.where(i)}: from_bus = to_bus = {int(br['from_bus'][i])}; a "
                                f"branch joins two different buses (a shunt goes in g_shunt/b_shunt)")
        if br["r"][i] == 0 and br["x"][i] == 0:
            raise CaseDataError(f"{br.where(i)}: r = x = 0, the branch has no impedance")
    check_topology(case)
    machine_keys = set(device_keys(case.machines))
    for tname in ("exciters", "governors", "stabilizers"):
        table = getattr(case, tname)
        for i, key in enumerate(device_keys(table)):
            if key not in machine_keys:
                which = "" if key[1] == "1" else f" with id {key[1]}"
                raise CaseDataError(f"{table.where(i)}: no machine at bus {key[0]}{which} for this "
                                    f"{DEVICE_TABLES[tname]} (machines are in {case.machines.source})")
    _check_sweep(case)


def device_keys(table: Table) -> list[tuple[int, str]]:
    """``(bus, id)`` of every row of a device table (id ``"1"`` where the table has none).

    Parameters
    ----------
    table : Table
        A device table (machines, exciters, governors, stabilizers, svcs).
    """
    ids = table["id"] if "id" in table else ["1"] * table.rows
    return [(int(b), str(i)) for b, i in zip(table["bus"], ids)]


def check_topology(case: Case) -> None:
    """Every bus is connected to the slack bus through in-service branches.

    Called by :class:`Case` validation, so no power flow ever starts on a network
    that has no branches, only out-of-service branches, isolated buses, or an
    island without the slack bus (each would show up as a singular Jacobian).

    Parameters
    ----------
    case : Case

    Raises
    ------
    CaseDataError
        Naming the branch table's file and the buses concerned (at most ten,
        then ``and N more``).
    """
    b, br = case.buses, case.branches
    nb = b.rows
    if nb <= 1:
        return
    numbers = b["number"]
    src = br.source
    if br.rows == 0:
        raise CaseDataError(f"{src}: no branches; the {nb} buses ({_bus_list(numbers)}) are not "
                            f"connected to each other")
    on = br["status"] == 1
    if not np.any(on):
        which = "the only branch is" if br.rows == 1 else f"all {br.rows} branches are"
        raise CaseDataError(f"{src}: {which} out of service (status 0); the {nb} buses are not "
                            f"connected to each other")
    pos = case.bus_index()
    parent = list(range(nb))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    degree = np.zeros(nb, dtype=int)
    for f, t in zip(br["from_bus"][on], br["to_bus"][on]):
        i, j = pos[int(f)], pos[int(t)]
        degree[i] += 1
        degree[j] += 1
        parent[root(i)] = root(j)
    slack = int(np.flatnonzero(b["kind"] == BUS_SLACK)[0])
    isolated = np.flatnonzero(degree == 0)
    if isolated.size:
        which = "bus" if isolated.size == 1 else f"{isolated.size} buses"
        raise CaseDataError(f"{src}: {which} {_bus_list(numbers[isolated])} isolated: no in-service "
                            f"branch at {'it' if isolated.size == 1 else 'them'} (every bus must "
                            f"connect to the slack bus {int(numbers[slack])})")
    slack_root = root(slack)
    islands: dict[int, list[int]] = {}
    for k in range(nb):
        r = root(k)
        if r != slack_root:
            islands.setdefault(r, []).append(k)
    if islands:
        parts = sorted(islands.values(), key=lambda ks: ks[0])
        first = parts[0]
        more = "" if len(parts) == 1 else f"; {len(parts) - 1} more island(s) without a slack bus"
        raise CaseDataError(f"{src}: island without a slack bus: buses {_bus_list(numbers[first])} "
                            f"are not connected to the slack bus {int(numbers[slack])} through "
                            f"in-service branches{more}")


#: ``[sweep]`` keys and what each must hold (read by ``analysis.steady.operating_point.dispatch_sweep``).
SWEEP_RULES = {
    "machines": "a list of bus numbers of machines (required)",
    "p_mw": "a list of finite numbers (MW per swept machine)",
    "balance": "'slack' (the slack bus takes the balance)",
    "default_op_mw": "a finite number (MW)",
    "rating_rule": "'scale_mva_base' or 'none'",
    "max_loading": "a finite number > 0",
}


def _is_number(x) -> bool:
    return (isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)
            and -1e308 < x < 1e308)


def _check_sweep(case: Case) -> None:
    sweep = case.sweep
    if not sweep:
        return
    src = case.source

    def bad(key):
        raise CaseDataError(f"{src}: [sweep] {key} = {sweep[key]!r}, must be {SWEEP_RULES[key]}")

    unknown = sorted(set(sweep) - set(SWEEP_RULES))
    if unknown:
        raise CaseDataError(f"{src}: [sweep] unknown key {unknown[0]!r}; allowed: {list(SWEEP_RULES)}")
    if "machines" not in sweep:
        raise CaseDataError(f"{src}: [sweep] needs 'machines' ({SWEEP_RULES['machines']})")
    machines = sweep["machines"]
    if not isinstance(machines, (list, tuple)) or not machines or not all(
            _is_number(b) and float(b) == round(float(b)) and 1 <= b <= ID_MAX for b in machines):
        bad("machines")
    have = {int(b) for b in case.machines["bus"]}
    missing = [int(b) for b in machines if int(b) not in have]
    if missing:
        raise CaseDataError(f"{src}: [sweep] machines: no machine at bus(es) {_bus_list(missing)} "
                            f"(machines are in {case.machines.source})")
    if "p_mw" in sweep and not (isinstance(sweep["p_mw"], (list, tuple))
                                and all(_is_number(p) for p in sweep["p_mw"])):
        bad("p_mw")
    if "default_op_mw" in sweep and not _is_number(sweep["default_op_mw"]):
        bad("default_op_mw")
    if "max_loading" in sweep and not (_is_number(sweep["max_loading"]) and sweep["max_loading"] > 0):
        bad("max_loading")
    if "balance" in sweep and sweep["balance"] != "slack":
        bad("balance")
    if "rating_rule" in sweep and sweep["rating_rule"] not in ("scale_mva_base", "none"):
        bad("rating_rule")
