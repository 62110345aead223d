r"""Reader for PST / PSTess data files (MATLAB scripts assigning ``bus``, ``line``, ``mac_con`` ...).

:func:`read_pst` turns a PST data file into a validated :class:`~cases.model.Case`.
Columns are 1-based below, as in the files' own comments and ``FORMATS.md``.
Network data are per unit on the system base (``base_mva``, PST's ``basmva`` = 100 MVA);
machine data on the machine's own MVA base.

Mapping rules
-------------
``bus`` (required, >= 10 columns)
    number 1, v_mag 2, v_ang_deg 3, p_gen 4, q_gen 5, p_load 6, q_load 7,
    g_shunt 8, b_shunt 9, kind 10 (1 swing, 2 PV, 3 PQ); base_kv from column 13
    when the matrix has it, else 0 (unknown).
``line`` (required, >= 7 columns)
    from_bus 1, to_bus 2, r 3, x 4, b 5, tap 6 (0 means 1, PST's convention),
    shift_deg 7; tap limits (8-10) are not used.  All branches in service.
``mac_con`` (required, >= 17 columns)
    Column 1 is the machine number that ``exc_con``/``pss_con`` refer to,
    column 2 its bus, column 3 its MVA base.  A machine with :math:`x_d` (col 6)
    > 0 and :math:`T'_{d0}` (col 9) > 0 is a two-axis machine (``model =
    "two_axis"``): ra 5, xd 6, xd1 7, Td10 9, xq 11, xq1 12, Tq10 14, H 16, D 17
    (``d_o``).  Otherwise it is classical (``model = "classical"``): xd1 7, H 16,
    D 17 (its other columns blank).  The leakage reactance (col 4), subtransient
    data (cols 8, 10, 13, 15), ``d_1`` (18) and saturation (20, 21) are ignored: the
    project's machine models are classical and two-axis (transient) models without
    saturation.
``exc_con`` (optional, >= 9 columns)
    Mapped onto the IEEE 421.5 AC4A model (``model = "ac4a"``: TR, TC, TB, KA, TA, VRmax, VRmin,
    VImax, VImin, KC).  PST type 0 (simple exciter: transducer lag TR, lead-lag
    (1 + s TC)/(1 + s TB), regulator KA/(1 + s TA) with output limits) is the
    AC4A voltage-regulator path without the rectifier-loading term, so it maps
    1:1: TR 3, KA 4, TA 5, TB 6, TC 7, VRmax 8, VRmin 9, VImax = +inf,
    VImin = -inf, KC = 0.  Other PST types (1 = IEEE DC1, 2 = DC2, 3 = ST3) do
    not carry AC4A data: with ``ac4a_fallback=None`` such a row raises
    :class:`CaseDataError` naming the machine and type; with a mapping of AC4A
    values those are used, except TR which is kept from column 3.  The exciter
    sits at the bus of machine number col 2.
``pss_con`` (optional, >= 10 columns)
    Type 1 (speed input) only; type 2 (power input) raises.  PST stores
    :math:`K T_w` in column 3, not :math:`K` (the comment in ``d2asbegp.m`` reads
    "pssgain*washout time constant").  PSTess's ``pss.m`` realises the washout
    as :math:`x' = (u - x)/T_w`, output :math:`c_3 (u - x)/T_w`, i.e.

    .. math:: \frac{c_3\,s}{1 + s T_w} = \frac{c_3}{T_w}\,\frac{s T_w}{1 + s T_w},

    so in the standard PSS1A form :math:`K_S\,sT_W/(1+sT_W)` the gain is
    :math:`K_S = c_3 / c_4`.  (PST 3.0's archived ``pss.m`` carries a 2011 change
    that drops the division by :math:`T_w`, reading column 3 as :math:`K` itself;
    the data files' comments and PSTess follow the :math:`K T_w` convention used
    here.)  TW 4, T1 5, T2 6, T3 7, T4 8, VSmax 9, VSmin 10; the stabilizer
    (``model = "pss1a"``) sits at the bus of machine number col 2.
``svc_con`` (optional, >= 7 columns)
    ``model = "svc_type1"``: bus 2, mva_base 3, Bmax 4, Bmin 5 (pu on the SVC base), K 6,
    T5 7 (regulator lag); PSTess lead-lag columns 8-9, when present, map to T1 (lead) and
    T3 (lag); T2 = T4 = 0.

Checks beyond :class:`~cases.model.Case` validation, each naming the file, the
PST matrix and its 1-based row: a missing required matrix, too few columns,
negative time constants, a device at a bus not in ``bus``, an ``exc_con`` or
``pss_con`` row whose machine number is not in ``mac_con`` or is a classical
machine, and duplicate machine numbers.  Other matrices (``sw_con``, ``tg_con``,
``load_con``, ...) are not read: loads are constant impedance; PST's ``tg_con``
turbine-governor (servo, HP, reheat lags) is not the TGOV1 structure, so no governor
is mapped (a ``governors.csv`` may add TGOV1 units to a converted case).
"""
from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Mapping

import numpy as np

from cases.errors import CaseDataError
from cases.files import read_user_text
from cases.mfile import parse_matrices
from cases.model import ID_MAX, SCHEMAS, Case, Table, non_integer_rows

__all__ = ["read_pst", "case_from_pst_matrices", "PST_MATRICES", "empty_table"]

_log = logging.getLogger(__name__)

#: Matrices read from a PST file, with the minimum number of columns each needs.
PST_MATRICES: dict[str, int] = {"bus": 10, "line": 7, "mac_con": 17,
                                "exc_con": 9, "pss_con": 10, "svc_con": 7}
_REQUIRED = ("bus", "line", "mac_con")

# 1-based columns that are time constants (s) and must be >= 0, with their names
_TIME_CONSTANTS = {
    "mac_con": {9: "T'_do", 10: "T''_do", 14: "T'_qo", 15: "T''_qo"},
    "exc_con": {3: "T_R", 5: "T_A", 6: "T_B", 7: "T_C"},
    "pss_con": {4: "T_w", 5: "T_1", 6: "T_2", 7: "T_3", 8: "T_4"},
    "svc_con": {7: "T (regulator)", 8: "T_lead", 9: "T_lag"},
}
_AC4A_KEYS = ("TC", "TB", "KA", "TA", "VRmax", "VRmin", "VImax", "VImin", "KC")
_AC4A_REQUIRED = ("TC", "TB", "KA", "TA", "VRmax", "VRmin")


def empty_table(kind: str, source: str = "<memory>") -> Table:
    """A table of ``kind`` with no rows (every schema column present, length 0).

    Parameters
    ----------
    kind : str
        A table name of :data:`cases.model.SCHEMAS`.
    source : str
        Where the (absent) rows come from, quoted in errors.
    """
    return Table(kind, {c.name: np.zeros(0) for c in SCHEMAS[kind]}, source)


def _col(mat: np.ndarray, j: int) -> np.ndarray:
    """Column ``j`` (1-based) of a PST matrix."""
    return mat[:, j - 1]


def _check_shape(mats: dict, name: str, src: str) -> np.ndarray | None:
    mat = mats.get(name)
    if mat is None or mat.shape[0] == 0:
        if name in _REQUIRED:
            raise CaseDataError(f"{src}: required matrix {name!r} is missing or empty")
        return None
    need = PST_MATRICES[name]
    if mat.shape[1] < need:
        raise CaseDataError(f"{src}: matrix {name!r} row 1 has {mat.shape[1]} columns, "
                            f"needs at least {need}")
    for j, label in _TIME_CONSTANTS.get(name, {}).items():
        if j <= mat.shape[1]:
            bad = np.flatnonzero(_col(mat, j) < 0)
            if bad.size:
                r = bad[0]
                raise CaseDataError(f"{src}: matrix {name!r} row {r + 1}: {label} (col {j}) = "
                                    f"{_col(mat, j)[r]:g} s, a time constant must be >= 0")
    _check_integers(mat, name, src)
    return mat


#: 1-based columns holding integers (bus and machine numbers 1..ID_MAX; type codes >= 0).
_INTEGER_COLUMNS = {
    "bus": {1: ("bus number", 1)},
    "line": {1: ("from bus", 1), 2: ("to bus", 1)},
    "mac_con": {1: ("machine number", 1), 2: ("bus number", 1)},
    "exc_con": {1: ("exciter type", 0), 2: ("machine number", 1)},
    "pss_con": {1: ("PSS type", 0), 2: ("machine number", 1)},
    "svc_con": {2: ("bus number", 1)},
}


def _check_integers(mat: np.ndarray, name: str, src: str) -> None:
    for j, (label, lo) in _INTEGER_COLUMNS.get(name, {}).items():
        values = _col(mat, j)
        bad = non_integer_rows(values, lo, ID_MAX)
        if bad.size:
            r = bad[0]
            raise CaseDataError(f"{src}: matrix {name!r} row {r + 1}, col {j} ({label}): "
                                f"{float(values[r])!r} is not an integer in {lo}..{ID_MAX}")


def _table(kind: str, columns: dict, src: str, matrix: str) -> Table:
    return Table(kind, columns, f"{src} (matrix {matrix!r})")


def _buses(bus: np.ndarray, src: str) -> Table:
    ncol = bus.shape[1]
    cols = {"number": _col(bus, 1), "v_mag": _col(bus, 2), "v_ang_deg": _col(bus, 3),
            "p_gen": _col(bus, 4), "q_gen": _col(bus, 5), "p_load": _col(bus, 6),
            "q_load": _col(bus, 7), "g_shunt": _col(bus, 8), "b_shunt": _col(bus, 9),
            "kind": _col(bus, 10)}
    if ncol >= 13:
        cols["base_kv"] = _col(bus, 13)
    return _table("buses", cols, src, "bus")


def _check_bus_refs(mat: np.ndarray, name: str, cols: tuple[int, ...], known: set, src: str) -> None:
    for j in cols:
        for r, b in enumerate(_col(mat, j)):
            if int(b) not in known:
                raise CaseDataError(f"{src}: matrix {name!r} row {r + 1}: bus {b:g} (col {j}) "
                                    f"is not in matrix 'bus'")


def _branches(line: np.ndarray, src: str) -> Table:
    tap = _col(line, 6).copy()
    tap[tap == 0] = 1.0  # PST: a tap ratio of 0 means no transformer (ratio 1)
    return _table("branches", {"from_bus": _col(line, 1), "to_bus": _col(line, 2),
                               "r": _col(line, 3), "x": _col(line, 4), "b": _col(line, 5),
                               "tap": tap, "shift_deg": _col(line, 7)}, src, "line")


def _is_two_axis(mac: np.ndarray) -> np.ndarray:
    """Two-axis machines: x_d (col 6) > 0 and T'_d0 (col 9) > 0."""
    return (_col(mac, 6) > 0) & (_col(mac, 9) > 0)


def _machines(mac: np.ndarray, src: str) -> Table:
    two = _is_two_axis(mac)
    blank = np.full(mac.shape[0], np.nan)

    def pick(j):
        return np.where(two, _col(mac, j), blank)

    return _table("machines", {
        "bus": _col(mac, 2), "model": np.where(two, "two_axis", "classical"), "mva_base": _col(mac, 3),
        "ra": pick(5), "xd": pick(6), "xd1": _col(mac, 7),
        "xq": pick(11), "xq1": pick(12), "Td10": pick(9), "Tq10": pick(14),
        "H": _col(mac, 16), "D": _col(mac, 17)}, src, "mac_con")


def _machine_lookup(mac: np.ndarray, src: str) -> dict[int, tuple[int, bool]]:
    """Machine number (col 1) -> (bus, is two-axis)."""
    out: dict[int, tuple[int, bool]] = {}
    for r, (num, bus, two) in enumerate(zip(_col(mac, 1), _col(mac, 2), _is_two_axis(mac))):
        if int(num) in out:
            raise CaseDataError(f"{src}: matrix 'mac_con' row {r + 1}: machine number {num:g} "
                                f"(col 1) appears more than once")
        out[int(num)] = (int(bus), bool(two))
    return out


def _device_buses(mat: np.ndarray, name: str, machines: dict, src: str, what: str) -> list[int]:
    """Bus of the machine each row of ``exc_con``/``pss_con`` refers to (col 2)."""
    buses = []
    for r, num in enumerate(_col(mat, 2)):
        if int(num) not in machines:
            raise CaseDataError(f"{src}: matrix {name!r} row {r + 1}: machine number {num:g} "
                                f"(col 2) is not in matrix 'mac_con' (col 1)")
        bus, two = machines[int(num)]
        if not two:
            raise CaseDataError(f"{src}: matrix {name!r} row {r + 1}: machine {num:g} at bus {bus} "
                                f"is classical (x_d or T'_do zero in mac_con); a {what} needs a "
                                f"two-axis machine")
        buses.append(bus)
    return buses


def _check_fallback(fallback: Mapping[str, float]) -> dict[str, float]:
    unknown = sorted(set(fallback) - set(_AC4A_KEYS))
    if unknown:
        raise ValueError(f"ac4a_fallback: unknown key(s) {unknown} (TR always comes from the file); "
                         f"allowed: {list(_AC4A_KEYS)}")
    missing = [k for k in _AC4A_REQUIRED if k not in fallback]
    if missing:
        raise ValueError(f"ac4a_fallback: missing key(s) {missing}")
    return {k: float(v) for k, v in fallback.items()}


def _exciters(exc: np.ndarray, machines: dict, src: str,
              fallback: Mapping[str, float] | None) -> Table:
    buses = _device_buses(exc, "exc_con", machines, src, "exciter")
    fb = _check_fallback(fallback) if fallback is not None else None
    rows = []
    for r, (kind, num) in enumerate(zip(_col(exc, 1), _col(exc, 2))):
        tr = exc[r, 2]
        if kind == 0:
            rows.append({"TR": tr, "KA": exc[r, 3], "TA": exc[r, 4], "TB": exc[r, 5],
                         "TC": exc[r, 6], "VRmax": exc[r, 7], "VRmin": exc[r, 8],
                         "VImax": math.inf, "VImin": -math.inf, "KC": 0.0})
        elif fb is None:
            raise CaseDataError(f"{src}: matrix 'exc_con' row {r + 1}: machine {num:g} "
                                f"(bus {buses[r]}) has PST exciter type {kind:g}, which carries "
                                f"no IEEE AC4A data; pass ac4a_fallback to map it")
        else:
            _log.info("%s: exc_con row %d (machine %g, type %g): AC4A fallback values, TR from file",
                      src, r + 1, num, kind)
            row = {"VImax": math.inf, "VImin": -math.inf, "KC": 0.0}
            row.update(fb)
            row["TR"] = tr
            rows.append(row)
    cols = {k: np.array([row[k] for row in rows]) for k in ("TR",) + _AC4A_KEYS}
    cols["bus"] = np.array(buses, dtype=float)
    cols["model"] = ["ac4a"] * len(rows)
    return _table("exciters", cols, src, "exc_con")


def _stabilizers(pss: np.ndarray, machines: dict, src: str) -> Table:
    for r, kind in enumerate(_col(pss, 1)):
        if kind != 1:
            raise CaseDataError(f"{src}: matrix 'pss_con' row {r + 1}: PSS type {kind:g} (col 1); "
                                f"only type 1 (speed input) is supported")
    bad = np.flatnonzero(_col(pss, 4) <= 0)
    if bad.size:
        r = bad[0]
        raise CaseDataError(f"{src}: matrix 'pss_con' row {r + 1}: T_w (col 4) = "
                            f"{_col(pss, 4)[r]:g} s, must be > 0 (K_S = col 3 / col 4)")
    buses = _device_buses(pss, "pss_con", machines, src, "stabilizer")
    return _table("stabilizers", {
        "bus": np.array(buses, dtype=float), "model": ["pss1a"] * len(buses),
        "KS": _col(pss, 3) / _col(pss, 4),  # PST stores K*T_w; see module docstring
        "TW": _col(pss, 4), "T1": _col(pss, 5), "T2": _col(pss, 6), "T3": _col(pss, 7),
        "T4": _col(pss, 8), "VSmax": _col(pss, 9), "VSmin": _col(pss, 10)}, src, "pss_con")


def _svcs(svc: np.ndarray, src: str) -> Table:
    n = svc.shape[0]
    has_ll = svc.shape[1] >= 9
    zero = np.zeros(n)
    return _table("svcs", {
        "bus": _col(svc, 2), "model": ["svc_type1"] * n, "mva_base": _col(svc, 3), "Bmax": _col(svc, 4),
        "Bmin": _col(svc, 5),
        "K": _col(svc, 6), "T5": _col(svc, 7),
        "T1": _col(svc, 8) if has_ll else zero, "T3": _col(svc, 9) if has_ll else zero,
        "T2": zero, "T4": zero}, src, "svc_con")


def case_from_pst_matrices(mats: Mapping[str, np.ndarray], source: str, *, name: str,
                           ac4a_fallback: Mapping[str, float] | None = None,
                           base_mva: float = 100.0, frequency_hz: float = 60.0,
                           citation: Mapping[str, str] | None = None,
                           sweep: Mapping[str, object] | None = None) -> Case:
    """Build a :class:`Case` from already parsed PST matrices (see the module docstring).

    Parameters
    ----------
    mats : mapping
        Matrix name -> 2-D array, as from :func:`cases.mfile.parse_matrices`.
    source : str
        File name quoted in errors.
    name : str
        Case name.
    ac4a_fallback : mapping, optional
        AC4A values (keys TC, TB, KA, TA, VRmax, VRmin and optionally VImax,
        VImin, KC) for exciters of PST type other than 0.
    base_mva, frequency_hz : float
        System base (MVA) and nominal frequency (Hz); PST's defaults are 100 and 60.
    citation : mapping, optional
        The case's ``[citation]`` (source, licence, ...).
    sweep : mapping, optional
        The case's ``[sweep]`` (machines raised together; rules in ``cases/FORMAT.md``).
    """
    src = source
    mats = dict(mats)
    bus = _check_shape(mats, "bus", src)
    line = _check_shape(mats, "line", src)
    mac = _check_shape(mats, "mac_con", src)
    exc = _check_shape(mats, "exc_con", src)
    pss = _check_shape(mats, "pss_con", src)
    svc = _check_shape(mats, "svc_con", src)
    known = {int(b) for b in _col(bus, 1)}
    _check_bus_refs(line, "line", (1, 2), known, src)
    _check_bus_refs(mac, "mac_con", (2,), known, src)
    if svc is not None:
        _check_bus_refs(svc, "svc_con", (2,), known, src)
    machines = _machine_lookup(mac, src)
    return Case(
        name=name, base_mva=float(base_mva), frequency_hz=float(frequency_hz),
        buses=_buses(bus, src), branches=_branches(line, src), machines=_machines(mac, src),
        exciters=_exciters(exc, machines, src, ac4a_fallback) if exc is not None
        else empty_table("exciters", src),
        stabilizers=_stabilizers(pss, machines, src) if pss is not None
        else empty_table("stabilizers", src),
        svcs=_svcs(svc, src) if svc is not None else empty_table("svcs", src),
        citation=dict(citation or {}), sweep=dict(sweep or {}), source=src)


def read_pst(path: str | Path, *, ac4a_fallback: Mapping[str, float] | None = None,
             name: str | None = None, base_mva: float = 100.0, frequency_hz: float = 60.0,
             citation: Mapping[str, str] | None = None,
             sweep: Mapping[str, object] | None = None) -> Case:
    """Read a PST / PSTess data file into a validated :class:`Case`.

    Parameters
    ----------
    path : str or Path
        The ``.m`` data file.
    ac4a_fallback : mapping, optional
        AC4A values for exciters whose PST type is not 0 (TR is kept from the
        file).  ``None``: such an exciter raises :class:`CaseDataError`.
    name : str, optional
        Case name; default the file stem.
    base_mva, frequency_hz : float
        System base and frequency (PST: 100 MVA, 60 Hz).
    citation, sweep : mapping, optional
        Metadata stored on the case.

    Raises
    ------
    CaseDataError
        Malformed or inconsistent data; the message names the file, the PST
        matrix, the 1-based row and the rule.
    """
    path = Path(path)
    text = read_user_text(path, "PST data file")
    mats = parse_matrices(text, str(path), only=set(PST_MATRICES))
    return case_from_pst_matrices(mats, str(path), name=name or path.stem,
                                  ac4a_fallback=ac4a_fallback, base_mva=base_mva,
                                  frequency_hz=frequency_hz, citation=citation, sweep=sweep)
