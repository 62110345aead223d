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

__all__ = ["Column", "SCHEMAS", "Table", "Case", "BUS_SLACK", "BUS_PV", "BUS_PQ"]

BUS_SLACK, BUS_PV, BUS_PQ = 1, 2, 3
INF = math.inf


@dataclass(frozen=True)
class Column:
    """One declared column: name, unit, base, meaning, valid range, default.

    ``default=None`` means the column is required.  ``lo_open`` makes the lower
    bound strict (``value > lo``).
    """

    name: str
    unit: str
    meaning: str
    lo: float = -INF
    hi: float = INF
    lo_open: bool = False
    default: float | None = None
    integer: bool = False


def _c(*args, **kw) -> Column:
    return Column(*args, **kw)


SCHEMAS: dict[str, tuple[Column, ...]] = {
    "buses": (
        _c("number", "-", "bus number", lo=1, integer=True),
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
        _c("from_bus", "-", "from bus number", lo=1, integer=True),
        _c("to_bus", "-", "to bus number", lo=1, integer=True),
        _c("r", "pu sys", "series resistance"),
        _c("x", "pu sys", "series reactance"),
        _c("b", "pu sys", "total line charging susceptance"),
        _c("tap", "-", "off-nominal turns ratio at the from side (1 = none)", lo=0, lo_open=True, default=1.0),
        _c("shift_deg", "deg", "phase shift at the from side", default=0.0),
        _c("status", "-", "1 in service, 0 out", lo=0, hi=1, integer=True, default=1),
    ),
    "machines": (
        _c("bus", "-", "terminal bus number", lo=1, integer=True),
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
        _c("bus", "-", "bus of the machine it excites", lo=1, integer=True),
        _c("TR", "s", "voltage transducer time constant", lo=0),
        _c("TC", "s", "lead time constant", lo=0),
        _c("TB", "s", "lag time constant", lo=0),
        _c("KA", "pu", "regulator gain", lo=0, lo_open=True),
        _c("TA", "s", "regulator time constant", lo=0),
        _c("VRmax", "pu", "regulator output maximum"),
        _c("VRmin", "pu", "regulator output minimum"),
        _c("VImax", "pu", "voltage error maximum", default=INF),
        _c("VImin", "pu", "voltage error minimum", default=-INF),
        _c("KC", "pu", "rectifier loading factor (0: not modelled)", lo=0, hi=0, default=0.0),
    ),
    "stabilizers": (
        _c("bus", "-", "bus of the machine whose speed it reads", lo=1, integer=True),
        _c("KS", "pu", "stabilizer gain (pu voltage / pu speed)"),
        _c("TW", "s", "washout time constant", lo=0, lo_open=True),
        _c("T1", "s", "first lead", lo=0),
        _c("T2", "s", "first lag", lo=0),
        _c("T3", "s", "second lead", lo=0),
        _c("T4", "s", "second lag", lo=0),
        _c("VSmax", "pu", "output maximum"),
        _c("VSmin", "pu", "output minimum"),
    ),
    "svcs": (
        _c("bus", "-", "bus number", lo=1, integer=True),
        _c("mva_base", "MVA", "SVC rating base", lo=0, lo_open=True),
        _c("Bmax", "pu svc", "maximum susceptance (capacitive)"),
        _c("Bmin", "pu svc", "minimum susceptance (inductive)"),
        _c("K", "pu svc/pu V", "regulator gain", lo=0, lo_open=True),
        _c("T1", "s", "first lead", lo=0),
        _c("T2", "s", "second lead", lo=0),
        _c("T3", "s", "first lag", lo=0),
        _c("T4", "s", "second lag", lo=0),
        _c("T5", "s", "regulator lag", lo=0),
    ),
}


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
    """

    def __init__(self, kind: str, columns: Mapping[str, object], source: str = "<memory>"):
        if kind not in SCHEMAS:
            raise CaseDataError(f"{source}: unknown table {kind!r}; known: {sorted(SCHEMAS)}")
        schema = {c.name: c for c in SCHEMAS[kind]}
        unknown = sorted(set(columns) - set(schema))
        if unknown:
            raise CaseDataError(f"{source}: table {kind!r} has unknown column(s) {unknown}; "
                                f"known: {list(schema)}")
        n = None
        for name, values in columns.items():
            length = len(np.atleast_1d(values))
            if n is None:
                n = length
            elif length != n:
                raise CaseDataError(f"{source}: table {kind!r} column {name!r} has {length} rows, "
                                    f"other columns have {n}")
        n = n or 0
        data: dict[str, np.ndarray] = {}
        for col in SCHEMAS[kind]:
            if col.name in columns:
                arr = np.array(columns[col.name], dtype=float).reshape(-1)
            elif col.default is not None:
                arr = np.full(n, col.default, dtype=float)
            else:
                raise CaseDataError(f"{source}: table {kind!r} is missing required column {col.name!r} "
                                    f"({col.meaning}, {col.unit})")
            _check_column(kind, col, arr, source, columns)
            if col.integer:
                arr = arr.astype(np.int64)
            arr.setflags(write=False)
            data[col.name] = arr
        self.kind = kind
        self.source = source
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
        """A new table with some columns replaced (validated again)."""
        merged = dict(self._data)
        merged.update(columns)
        return Table(self.kind, merged, self.source)

    def select(self, mask) -> "Table":
        """A new table holding only the rows where ``mask`` is true."""
        mask = np.asarray(mask, dtype=bool)
        return Table(self.kind, {k: v[mask] for k, v in self._data.items()}, self.source)

    def row_label(self, i: int) -> str:
        if "bus" in self._data:
            return f"{self.kind} row {i + 1} (bus {int(self._data['bus'][i])})"
        if "number" in self._data:
            return f"{self.kind} row {i + 1} (bus {int(self._data['number'][i])})"
        if "from_bus" in self._data:
            return (f"{self.kind} row {i + 1} ({int(self._data['from_bus'][i])}-"
                    f"{int(self._data['to_bus'][i])})")
        return f"{self.kind} row {i + 1}"


def _check_column(kind, col: Column, arr: np.ndarray, source: str, columns) -> None:
    def label(i):
        for key in ("bus", "number", "from_bus"):
            if key in columns:
                try:
                    return f"{kind} row {i + 1} (bus {int(np.atleast_1d(columns[key])[i])})"
                except (TypeError, ValueError):
                    pass
        return f"{kind} row {i + 1}"

    bad_nan = np.flatnonzero(np.isnan(arr))
    if bad_nan.size:
        i = bad_nan[0]
        raise CaseDataError(f"{source}: {label(i)}: {col.name} is not a number ({col.meaning})")
    if col.integer:
        bad = np.flatnonzero(np.isfinite(arr) & (arr != np.round(arr)))
        if bad.size:
            i = bad[0]
            raise CaseDataError(f"{source}: {label(i)}: {col.name} = {arr[i]!r}, must be an integer")
    low = arr <= col.lo if col.lo_open else arr < col.lo
    bad = np.flatnonzero(low | (arr > col.hi))
    if bad.size:
        i = bad[0]
        rule = (f"must be > {col.lo:g}" if col.lo_open else f"must be >= {col.lo:g}") \
            if low[i] else f"must be <= {col.hi:g}"
        raise CaseDataError(f"{source}: {label(i)}: {col.name} = {arr[i]:g} {col.unit}, {rule} "
                            f"({col.meaning})")


@dataclass(frozen=True)
class Case:
    """A test system: tables plus metadata.  Immutable; validated on construction.

    Cross-table rules checked here: bus numbers unique, exactly one slack bus,
    every device on an existing bus, at most one machine per bus, every exciter
    and stabilizer attached to a two-axis machine, lead/lag pairs proper
    (a lag of 0 s only with a lead of 0 s), limits ordered (max >= min).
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
    if case.base_mva <= 0:
        raise CaseDataError(f"{src}: base_mva = {case.base_mva}, must be > 0")
    if case.frequency_hz <= 0:
        raise CaseDataError(f"{src}: frequency_hz = {case.frequency_hz}, must be > 0")
    numbers = case.buses["number"]
    uniq, counts = np.unique(numbers, return_counts=True)
    if np.any(counts > 1):
        raise CaseDataError(f"{src}: buses: bus number {int(uniq[counts > 1][0])} appears more than once")
    nslack = int(np.sum(case.buses["kind"] == BUS_SLACK))
    if nslack != 1:
        raise CaseDataError(f"{src}: buses: {nslack} slack buses (kind 1), need exactly one")
    known = set(int(b) for b in numbers)
    for tname, cols in (("branches", ("from_bus", "to_bus")), ("machines", ("bus",)),
                        ("exciters", ("bus",)), ("stabilizers", ("bus",)), ("svcs", ("bus",))):
        table: Table = getattr(case, tname)
        for cname in cols:
            for i, b in enumerate(table[cname]):
                if int(b) not in known:
                    raise CaseDataError(f"{src}: {table.row_label(i)}: {cname} = {int(b)} "
                                        f"is not a bus of the case")
    for tname in ("machines", "exciters", "stabilizers", "svcs"):
        table = getattr(case, tname)
        u, c = np.unique(table["bus"], return_counts=True)
        if np.any(c > 1):
            raise CaseDataError(f"{src}: {tname}: more than one device at bus {int(u[c > 1][0])}")
    br = case.branches
    for i in range(br.rows):
        if br["r"][i] == 0 and br["x"][i] == 0:
            raise CaseDataError(f"{src}: {br.row_label(i)}: r = x = 0, the branch has no impedance")
    two_axis = {int(b) for b, m in zip(case.machines["bus"], case.machines["model"]) if m == 1}
    for tname in ("exciters", "stabilizers"):
        table = getattr(case, tname)
        for i, b in enumerate(table["bus"]):
            if int(b) not in two_axis:
                raise CaseDataError(f"{src}: {table.row_label(i)}: no two-axis machine at bus {int(b)} "
                                    f"for this {tname[:-1]}")
    m = case.machines
    for i in range(m.rows):
        if m["model"][i] == 1:
            for name in ("xd", "xq", "xq1", "Td10", "Tq10"):
                if m[name][i] <= 0:
                    raise CaseDataError(f"{src}: {m.row_label(i)}: two-axis machine needs {name} > 0, "
                                        f"got {m[name][i]:g}")
    for tname, pairs in (("exciters", (("TC", "TB"),)),
                         ("stabilizers", (("T1", "T2"), ("T3", "T4"))),
                         ("svcs", (("T1", "T3"), ("T2", "T4")))):
        table = getattr(case, tname)
        for lead, lag in pairs:
            for i in range(table.rows):
                if table[lag][i] == 0 and table[lead][i] != 0:
                    raise CaseDataError(f"{src}: {table.row_label(i)}: {lead} = {table[lead][i]:g} s "
                                        f"with {lag} = 0 s is an improper lead-lag (pure derivative)")
    for tname, hi, lo in (("exciters", "VRmax", "VRmin"), ("exciters", "VImax", "VImin"),
                          ("stabilizers", "VSmax", "VSmin"), ("svcs", "Bmax", "Bmin")):
        table = getattr(case, tname)
        for i in range(table.rows):
            if table[hi][i] < table[lo][i]:
                raise CaseDataError(f"{src}: {table.row_label(i)}: {hi} = {table[hi][i]:g} < "
                                    f"{lo} = {table[lo][i]:g}")
