"""The ``Case``: immutable, validated test-system data (no numerics beyond checks).

A case is a set of named tables (buses, branches, machines, exciters, stabilizers,
svcs), each a mapping of column name -> read-only numpy array, plus metadata
(base MVA, frequency, citation, operating-point sweep).  Every column is declared
once in :data:`SCHEMAS` with its unit, base and valid range; a table is checked
against its schema when it is built, and a violation raises
:class:`~cases.errors.CaseDataError` naming the source file, table, row (the
device's bus), field, value and rule.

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
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from cases.errors import CaseDataError

__all__ = ["Column", "SCHEMAS", "Table", "Case", "BUS_SLACK", "BUS_PV", "BUS_PQ", "ID_MAX", "non_integer_rows",
           "SWEEP_RULES", "check_topology"]

BUS_SLACK, BUS_PV, BUS_PQ = 1, 2, 3
INF = math.inf
#: Largest bus number (and any other integer id): 2**31 - 1, so ids fit every integer type.
ID_MAX = 2 ** 31 - 1


def non_integer_rows(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Indices of ``values`` that are not finite integers in ``lo..hi`` (every reader's id check)."""
    with np.errstate(invalid="ignore"):
        return np.flatnonzero(~np.isfinite(values) | (values != np.round(values)) | (values < lo)
                              | (values > hi))


@dataclass(frozen=True)
class Column:
    """One declared column: name, unit, base, meaning, valid range, default.

    ``default=None`` means the column is required.  ``lo_open`` makes the lower
    bound strict (``value > lo``).  ``finite=False`` admits ``inf``/``-inf``
    (limits that may be absent); every other column must be finite.  Integer
    columns are finite integers in ``lo..hi`` (ids: 1..:data:`ID_MAX`).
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
        _c("model", "-", "0 classical, 1 two-axis", lo=0, hi=1, integer=True),
        _c("mva_base", "MVA", "machine base", lo=0, lo_open=True),
        _c("xl", "pu mach", "leakage reactance", lo=0, default=0.0),
        _c("ra", "pu mach", "stator resistance", lo=0, default=0.0),
        _c("xd", "pu mach", "d-axis synchronous reactance x_d", lo=0, default=0.0),
        _c("xd1", "pu mach", "d-axis transient reactance x'_d", lo=0, lo_open=True),
        _c("xq", "pu mach", "q-axis synchronous reactance x_q", lo=0, default=0.0),
        _c("xq1", "pu mach", "q-axis transient reactance x'_q", lo=0, default=0.0),
        _c("Td10", "s", "d-axis open-circuit transient time constant T'_d0", lo=0, default=0.0),
        _c("Tq10", "s", "q-axis open-circuit transient time constant T'_q0", lo=0, default=0.0),
        _c("H", "s", "inertia constant (MW s / MVA)", lo=0, lo_open=True),
        _c("D", "pu mach", "damping coefficient K_D (pu torque / pu speed)", lo=0, default=0.0),
    ),
    "exciters": (
        _c("bus", "-", "bus of the machine it excites", lo=1, hi=ID_MAX, integer=True),
        _c("TR", "s", "voltage transducer time constant", lo=0),
        _c("TC", "s", "lead time constant", lo=0),
        _c("TB", "s", "lag time constant", lo=0),
        _c("KA", "pu", "regulator gain", lo=0, lo_open=True),
        _c("TA", "s", "regulator time constant", lo=0),
        _c("VRmax", "pu", "regulator output maximum", finite=False),
        _c("VRmin", "pu", "regulator output minimum", finite=False),
        _c("VImax", "pu", "voltage error maximum", default=INF, finite=False),
        _c("VImin", "pu", "voltage error minimum", default=-INF, finite=False),
        _c("KC", "pu", "rectifier loading factor (0: not modelled)", lo=0, hi=0, default=0.0),
    ),
    "stabilizers": (
        _c("bus", "-", "bus of the machine whose speed it reads", lo=1, hi=ID_MAX, integer=True),
        _c("KS", "pu", "stabilizer gain (pu voltage / pu speed)"),
        _c("TW", "s", "washout time constant", lo=0, lo_open=True),
        _c("T1", "s", "first lead", lo=0),
        _c("T2", "s", "first lag", lo=0),
        _c("T3", "s", "second lead", lo=0),
        _c("T4", "s", "second lag", lo=0),
        _c("VSmax", "pu", "output maximum", finite=False),
        _c("VSmin", "pu", "output minimum", finite=False),
    ),
    "svcs": (
        _c("bus", "-", "bus number", lo=1, hi=ID_MAX, integer=True),
        _c("mva_base", "MVA", "SVC rating base", lo=0, lo_open=True),
        _c("Bmax", "pu svc", "maximum susceptance (capacitive)", finite=False),
        _c("Bmin", "pu svc", "minimum susceptance (inductive)", finite=False),
        _c("K", "pu svc/pu V", "regulator gain", lo=0, lo_open=True),
        _c("T1", "s", "first lead", lo=0),
        _c("T2", "s", "second lead", lo=0),
        _c("T3", "s", "first lag", lo=0),
        _c("T4", "s", "second lag", lo=0),
        _c("T5", "s", "regulator lag", lo=0),
    ),
}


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
        outside its range raises :class:`CaseDataError`.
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
        if unknown:
            raise CaseDataError(f"{source}: table {kind!r} has unknown column(s) {unknown}; "
                                f"known: {list(schema)}")
        raw: dict[str, np.ndarray] = {}
        n = None
        for name, values in columns.items():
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
    one slack bus, every device on an existing bus, at most one device of a kind
    per bus, branches between two different buses with r, x not both zero,
    every bus connected to the slack through in-service branches
    (:func:`check_topology`), every exciter and stabilizer attached to a
    two-axis machine, lead/lag pairs proper (a lag of 0 s only with a lead of
    0 s), limits ordered (max >= min), ``sweep`` as in :data:`SWEEP_RULES`.
    Errors name the file and line (or table row) of the row at fault.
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
    for attr in ("buses", "branches", "machines", "exciters", "stabilizers", "svcs"):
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
    for tname, cols in (("branches", ("from_bus", "to_bus")), ("machines", ("bus",)),
                        ("exciters", ("bus",)), ("stabilizers", ("bus",)), ("svcs", ("bus",))):
        table: Table = getattr(case, tname)
        for cname in cols:
            for i, num in enumerate(table[cname]):
                if int(num) not in first:
                    raise CaseDataError(f"{table.where(i)}, field {cname}: {int(num)} is not a bus "
                                        f"of the case (no bus {int(num)} in {b.source})")
    for tname in ("machines", "exciters", "stabilizers", "svcs"):
        table = getattr(case, tname)
        seen: dict[int, int] = {}
        for i, num in enumerate(table["bus"]):
            if int(num) in seen:
                raise CaseDataError(f"{table.where(i)}: a second {_DEVICE[tname]} at bus {int(num)} "
                                    f"(the first is on {table.ref(seen[int(num)])}); at most one per bus")
            seen[int(num)] = i
    br = case.branches
    for i in range(br.rows):
        if br["from_bus"][i] == br["to_bus"][i]:
            raise CaseDataError(f"{br.where(i)}: from_bus = to_bus = {int(br['from_bus'][i])}; a "
                                f"branch joins two different buses (a shunt goes in g_shunt/b_shunt)")
        if br["r"][i] == 0 and br["x"][i] == 0:
            raise CaseDataError(f"{br.where(i)}: r = x = 0, the branch has no impedance")
    check_topology(case)
    two_axis = {int(bus) for bus, m in zip(case.machines["bus"], case.machines["model"]) if m == 1}
    for tname in ("exciters", "stabilizers"):
        table = getattr(case, tname)
        for i, num in enumerate(table["bus"]):
            if int(num) not in two_axis:
                raise CaseDataError(f"{table.where(i)}: no two-axis machine (model 1) at bus "
                                    f"{int(num)} for this {_DEVICE[tname]}")
    m = case.machines
    for i in range(m.rows):
        if m["model"][i] == 1:
            for name in ("xd", "xq", "xq1", "Td10", "Tq10"):
                if m[name][i] <= 0:
                    raise CaseDataError(f"{m.where(i)}, field {name}: {_fmt(m[name][i])}; a two-axis "
                                        f"machine (model 1) needs {name} > 0")
    for tname, pairs in (("exciters", (("TC", "TB"),)),
                         ("stabilizers", (("T1", "T2"), ("T3", "T4"))),
                         ("svcs", (("T1", "T3"), ("T2", "T4")))):
        table = getattr(case, tname)
        for lead, lag in pairs:
            for i in range(table.rows):
                if table[lag][i] == 0 and table[lead][i] != 0:
                    raise CaseDataError(f"{table.where(i)}: {lead} = {_fmt(table[lead][i])} s with "
                                        f"{lag} = 0 s is an improper lead-lag (pure derivative)")
    for tname, hi, lo in (("exciters", "VRmax", "VRmin"), ("exciters", "VImax", "VImin"),
                          ("stabilizers", "VSmax", "VSmin"), ("svcs", "Bmax", "Bmin")):
        table = getattr(case, tname)
        for i in range(table.rows):
            if table[hi][i] < table[lo][i]:
                raise CaseDataError(f"{table.where(i)}: {hi} = {_fmt(table[hi][i])} < "
                                    f"{lo} = {_fmt(table[lo][i])}")
    _check_sweep(case)


_DEVICE = {"machines": "machine", "exciters": "exciter", "stabilizers": "stabilizer", "svcs": "SVC"}


def check_topology(case: Case) -> None:
    """Every bus is connected to the slack bus through in-service branches.

    Called by :class:`Case` validation, so no power flow ever starts on a network
    that has no branches, only out-of-service branches, isolated buses, or an
    island without the slack bus (each would show up as a singular Jacobian).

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


#: ``[sweep]`` keys and what each must hold (read by ``analysis.operating_point.dispatch_sweep``).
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
