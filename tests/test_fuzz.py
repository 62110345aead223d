"""Fuzz tests of every user-input reader: a clear error or a correct result, never a traceback,
a hang or a partial result.

Inputs are the shipped files, randomly mutated with hypothesis:

* case folders (``cases/smib``, ``cases/kundur2``, ``cases/ieee50``): a cell of any table set to
  empty / NaN / inf / huge / negative / text / a value of another row, a column deleted or
  renamed, a row duplicated or dropped, a field added, the file truncated, garbage bytes,
  the file emptied or deleted; ``case.toml`` values of other types and magnitudes;
* PST and MATPOWER ``.m`` files (``../shared/data``): a number replaced, lines deleted or
  duplicated, ``%{`` / ``%}`` / ``...`` / brackets inserted, truncation, garbage bytes;
* scenario files (``analysis/dynamics/scenarios/*.toml``), PMU placement files and frames CSVs
  (the readers behind ``factsdse simulate/estimate``).

The rule checked on each example: the loader either returns, and then the power flow
converges (finite voltages) or raises :class:`~cases.errors.NumericalFailure` /
:class:`~cases.errors.BadInputError`; or it raises a :class:`~cases.errors.FactsdseError`
whose message names the file.  Any other exception, or no answer within
:data:`TIME_LIMIT_S`, fails the test.

The default run (about 60 s on two cores) uses fixed example counts (``FAST_*``) and a
derandomized search, so it is reproducible; the ``-m slow`` twins run
:data:`SLOW_EXAMPLES` random examples each.  Counts and outcome classes (hypothesis
``event``) are printed by ``pytest tests/test_fuzz.py --hypothesis-show-statistics``.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA_SKIP, SHARED_DATA
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from analysis.steady.powerflow import solve_power_flow
from cases.catalog import load_case
from cases.convert import IEEE50_AC4A_FALLBACK
from cases.errors import BadInputError, FactsdseError, NumericalFailure
from cases.mfile import parse_matrices
from cases.pst import read_pst
from cases.store import TABLE_FILES

ROOT = Path(__file__).resolve().parents[1]
CASE_NAMES = ("smib", "kundur2", "ieee50")
SCENARIO_DIR = ROOT / "analysis" / "dynamics" / "scenarios"
M_FILES = sorted((SHARED_DATA / "matpower").glob("*.m")) + sorted((SHARED_DATA / "pstess").glob("*.m"))
TIME_LIMIT_S = 20.0
SLOW_EXAMPLES = 1000


def fast(n: int):
    """Default-run settings: ``n`` examples, derandomized (reproducible), 10 s per example."""
    return settings(max_examples=n, deadline=10_000, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def slow(f):
    """The ``-m slow`` twin: :data:`SLOW_EXAMPLES` random examples, no deadline."""
    return pytest.mark.slow(settings(max_examples=SLOW_EXAMPLES, deadline=None,
                                     suppress_health_check=[HealthCheck.too_slow])(f))


class Hang(Exception):
    """A reader did not answer within the time limit (not a FactsdseError: fails the test)."""


@contextlib.contextmanager
def time_limit(seconds: float = TIME_LIMIT_S):
    """Raise :class:`Hang` in the main thread after ``seconds`` (interrupts a blocking open too)."""
    def on_alarm(signum, frame):
        raise Hang(f"no answer within {seconds} s")
    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def expect_clear_error(exc: BaseException, path: Path) -> None:
    """``exc`` must be a FactsdseError whose message names ``path`` (or its folder)."""
    if not isinstance(exc, FactsdseError):
        raise AssertionError(f"{type(exc).__name__} is not a FactsdseError: {exc}") from exc
    assert str(path) in str(exc), f"message does not name {path}: {exc}"


# --------------------------------------------------------------------------- strategies
WEIRD = ["", " ", "nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "1e300", "-1e300", "1e999",
         "-1e999", "1e-320", "5e-324", "0", "-0", "-1", "1", "2", "3", "4", "0.5", "2147483647",
         "2147483648", "9223372036854775808", "1e19", "abc", "1,5", '"1"', '"', "0x10", "1_0",
         "\uff11", "\x00", "1e", ".", "-", "+1", " 7 ", "True", "1.2.3", "%", "...", "[", "]", ";",
         "%{", "%}", "\t"]
VALUE = st.one_of(st.sampled_from(WEIRD), st.floats().map(repr),
                  st.integers(-2 ** 70, 2 ** 70).map(str), st.text(max_size=12))
INDEX = st.integers(0, 10 ** 6)          # taken modulo the number of rows/columns/lines
GARBAGE = st.binary(min_size=1, max_size=40)
#: a long run of one character (digits, spaces, newlines, ...): catches readers whose time
#: grows faster than linearly with a line's length (regex backtracking)
LONG_RUN = st.tuples(st.just("run"), INDEX, st.sampled_from(["1", " ", "\n", "\t", ",", ";", "%", ".",
                                                             "a", "[", "...", "\x1c", "e"]),
                     st.integers(1000, 200_000))

TABLE_OPS = st.one_of(
    LONG_RUN,
    st.tuples(st.just("cell"), INDEX, INDEX, VALUE),
    st.tuples(st.just("copy_cell"), INDEX, INDEX, INDEX),
    st.tuples(st.just("drop_column"), INDEX),
    st.tuples(st.just("rename_column"), INDEX, VALUE),
    st.tuples(st.just("duplicate_row"), INDEX),
    st.tuples(st.just("drop_row"), INDEX),
    st.tuples(st.just("extra_field"), INDEX, VALUE),
    st.tuples(st.just("truncate"), INDEX),
    st.tuples(st.just("garbage"), INDEX, GARBAGE),
    st.tuples(st.just("empty")),
    st.tuples(st.just("delete")),
)

TOML_VALUES = ["inf", "-inf", "nan", "0", "-1", "0.0", "1e308", "-1e-320", "9" * 30, "-" + "9" * 30,
               '"text"', '""', "true", "false", "[]", "[1, 2]", '["a", 3]', "[[1], [2]]", "{}",
               "{a = 1}", "1979-05-27", "07:32:00", "1979-05-27T07:32:00Z", "'literal'",
               '"""multi\nline"""', "[93, 110]", "[1e300]", "[-5]", '"slack"', '"none"',
               '"scale_mva_base"', "[0.1, 0.2]", "[7, 7]"]
TOML_VALUE = st.one_of(st.sampled_from(TOML_VALUES), st.integers(-2 ** 80, 2 ** 80).map(str),
                       st.floats().map(lambda x: repr(x) if np.isfinite(x) else str(x).lower()),
                       st.text(max_size=12).map(json.dumps))
TOML_OPS = st.one_of(
    LONG_RUN,
    st.tuples(st.just("value"), INDEX, TOML_VALUE),
    st.tuples(st.just("delete_line"), INDEX),
    st.tuples(st.just("duplicate_line"), INDEX),
    st.tuples(st.just("add_key"), INDEX, st.sampled_from(["colour", "t", "bus", "name", "type",
                                                          "duration", "delta", "value", "scale",
                                                          "trip_branch", "impedance_pu", "op_mw",
                                                          "clear_after_cycles", "frequency_hz",
                                                          "events", "machines", "p_mw"]),
              TOML_VALUE),
    st.tuples(st.just("truncate"), INDEX),
    st.tuples(st.just("garbage"), INDEX, GARBAGE),
)

M_INSERTS = ["%{", "%}", "  %{  ", "...", "];", "]", "[", "mpc.bus = [", "bus = [", "disp('x')",
             "%", "1 2 3;", "mpc.baseMVA = 0;", "mpc.baseMVA = -100;", "line = [];"]
M_OPS = st.one_of(
    LONG_RUN,
    st.tuples(st.just("token"), INDEX, INDEX, VALUE),
    st.tuples(st.just("token"), INDEX, INDEX, st.sampled_from(WEIRD)),
    st.tuples(st.just("insert_line"), INDEX, st.one_of(st.sampled_from(M_INSERTS), st.text(max_size=12))),
    st.tuples(st.just("delete_line"), INDEX),
    st.tuples(st.just("duplicate_line"), INDEX),
    st.tuples(st.just("truncate"), INDEX),
    st.tuples(st.just("garbage"), INDEX, GARBAGE),
)

LINE_OPS = st.one_of(                  # one-record-per-line files: PMU placement, frames
    LONG_RUN,
    st.tuples(st.just("line"), INDEX, VALUE),
    st.tuples(st.just("cell"), INDEX, INDEX, VALUE),
    st.tuples(st.just("insert_line"), INDEX, VALUE),
    st.tuples(st.just("delete_line"), INDEX),
    st.tuples(st.just("duplicate_line"), INDEX),
    st.tuples(st.just("truncate"), INDEX),
    st.tuples(st.just("garbage"), INDEX, GARBAGE),
    st.tuples(st.just("empty")),
)


# --------------------------------------------------------------------------- mutations
def _bytes_op(data: bytes, op) -> bytes | None:
    """Byte-level operations shared by all formats (``None``: not a byte-level op)."""
    kind = op[0]
    if kind == "truncate":
        return data[:op[1] % (len(data) + 1)]
    if kind == "garbage":
        k = op[1] % (len(data) + 1)
        return data[:k] + op[2] + data[k:]
    if kind == "empty":
        return b""
    if kind == "run":
        k = op[1] % (len(data) + 1)
        return data[:k] + op[2].encode() * op[3] + data[k:]
    return None


def mutate_csv(data: bytes, op) -> bytes | None:
    """``data`` (a CSV file) after ``op``; ``None`` means: delete the file."""
    if op[0] == "delete":
        return None
    out = _bytes_op(data, op)
    if out is not None:
        return out
    lines = data.decode("utf-8", "surrogateescape").split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    rows = [ln.split(",") for ln in lines]
    body = len(rows) - 1
    kind = op[0]
    if kind == "cell" and body > 0:
        r, c = 1 + op[1] % body, op[2] % len(rows[0])
        if c < len(rows[r]):
            rows[r][c] = op[3]
    elif kind == "copy_cell" and body > 0:
        r1, r2, c = 1 + op[1] % body, 1 + op[2] % body, op[3] % len(rows[0])
        if c < len(rows[r1]) and c < len(rows[r2]):
            rows[r1][c] = rows[r2][c]
    elif kind == "drop_column":
        c = op[1] % len(rows[0])
        rows = [r[:c] + r[c + 1:] for r in rows]
    elif kind == "rename_column":
        rows[0][op[1] % len(rows[0])] = op[2]
    elif kind == "duplicate_row" and body > 0:
        r = 1 + op[1] % body
        rows.insert(r, list(rows[r]))
    elif kind == "drop_row" and body > 0:
        del rows[1 + op[1] % body]
    elif kind == "extra_field":
        rows[op[1] % len(rows)].append(op[2])
    return ("\n".join(",".join(r) for r in rows) + "\n").encode("utf-8", "surrogateescape")


def mutate_lines(data: bytes, op, inserts_as_is: bool = True) -> bytes:
    """Line-level mutation of a text file (TOML, ``.m``, PMU placement, frames)."""
    out = _bytes_op(data, op)
    if out is not None:
        return out
    lines = data.decode("utf-8", "surrogateescape").split("\n")
    n = len(lines)
    kind = op[0]
    if kind == "value":          # TOML: replace the value of a `key = value` line
        assigns = [i for i, ln in enumerate(lines) if re.match(r"^\s*[\w\"'.-]+\s*=", ln)]
        if assigns:
            i = assigns[op[1] % len(assigns)]
            lines[i] = lines[i].split("=", 1)[0] + "= " + op[2]
    elif kind == "add_key":
        lines.insert(op[1] % (n + 1), f"{op[2]} = {op[3]}")
    elif kind == "token":        # .m: replace one number of a data line
        data_lines = [i for i, ln in enumerate(lines) if re.match(r"^\s*[-+.\d]", ln)] or list(range(n))
        i = data_lines[op[1] % len(data_lines)]
        toks = re.split(r"(\s+)", lines[i])
        words = [k for k, t in enumerate(toks) if t and not t.isspace()]
        if words:
            toks[words[op[2] % len(words)]] = op[3]
            lines[i] = "".join(toks)
    elif kind == "line":
        lines[op[1] % n] = op[2]
    elif kind == "cell":
        i = op[1] % n
        cells = lines[i].split(",")
        cells[op[2] % len(cells)] = op[3]
        lines[i] = ",".join(cells)
    elif kind == "insert_line":
        lines.insert(op[1] % (n + 1), op[2])
    elif kind == "delete_line":
        del lines[op[1] % n]
    elif kind == "duplicate_line":
        i = op[1] % n
        lines.insert(i, lines[i])
    return "\n".join(lines).encode("utf-8", "surrogateescape")


def _case_files(name: str) -> dict[str, bytes]:
    folder = ROOT / "cases" / name
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


CASE_FILES = {name: _case_files(name) for name in CASE_NAMES}


def check_power_flow(case) -> None:
    """A loaded case: the power flow converges to finite voltages, or fails clearly."""
    from analysis.steady.operating_point import dispatch_sweep
    try:
        if case.sweep:
            op = case.sweep.get("default_op_mw", (case.sweep.get("p_mw") or [None])[0])
            if op is not None:
                case, _ = dispatch_sweep(case, op)
        with np.errstate(all="ignore"):
            res = solve_power_flow(case)
    except (NumericalFailure, BadInputError) as exc:
        event(f"loaded; power flow: {type(exc).__name__}")
        return
    assert np.all(np.isfinite(res.v)), "converged power flow with non-finite voltages"
    event("loaded; power flow converged")


def check_case_folder(name: str, fname: str, op) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / name
        folder.mkdir()
        for f, data in CASE_FILES[name].items():
            new = data
            if f == fname:
                new = mutate_csv(data, op) if f.endswith(".csv") else mutate_lines(data, op)
            if new is not None:
                (folder / f).write_bytes(new)
        try:
            with time_limit():
                case = load_case(folder)
        except Exception as exc:  # noqa: BLE001 -- the point: which exceptions come out
            expect_clear_error(exc, folder)
            event(f"error names the mutated file: {str(folder / fname) in str(exc)}")
            event(type(exc).__name__)
            return
        check_power_flow(case)


# --------------------------------------------------------------------------- case folders
def _table_choice(name):
    csvs = sorted(f for f in CASE_FILES[name] if f.endswith(".csv"))
    return st.sampled_from(csvs)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("name", CASE_NAMES)
@fast(200)
@given(data=st.data())
def test_case_table_mutations(name, data):
    check_case_folder(name, data.draw(_table_choice(name), label="file"), data.draw(TABLE_OPS, label="op"))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("name", CASE_NAMES)
@slow
@given(data=st.data())
def test_case_table_mutations_slow(name, data):
    check_case_folder(name, data.draw(_table_choice(name), label="file"), data.draw(TABLE_OPS, label="op"))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@fast(200)
@given(name=st.sampled_from(CASE_NAMES), op=TOML_OPS)
def test_case_toml_mutations(name, op):
    check_case_folder(name, "case.toml", op)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@slow
@given(name=st.sampled_from(CASE_NAMES), op=TOML_OPS)
def test_case_toml_mutations_slow(name, op):
    check_case_folder(name, "case.toml", op)


# --------------------------------------------------------------------------- .m files
needs_m_files = pytest.mark.skipif(
    not M_FILES, reason=f"{DATA_SKIP}: no .m files in {SHARED_DATA / 'matpower'} or {SHARED_DATA / 'pstess'}")
M_TEXT = {p: p.read_bytes() for p in M_FILES}


def check_m_file(src: Path, ops) -> None:
    data = M_TEXT[src]
    for op in ops:
        data = mutate_lines(data, op)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / src.name
        path.write_bytes(data)
        try:
            with time_limit():
                # as `factsdse --data` does: MATPOWER by content, else PST with the AC4A fallback
                if b"mpc.bus" in data:
                    case = load_case(path)
                else:
                    case = read_pst(path, ac4a_fallback=IEEE50_AC4A_FALLBACK)
        except Exception as exc:  # noqa: BLE001
            expect_clear_error(exc, path)
            event(type(exc).__name__)
            return
        check_power_flow(case)


@needs_m_files
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@fast(300)
@given(src=st.sampled_from(M_FILES or [Path("none")]), ops=st.lists(M_OPS, min_size=1, max_size=3))
def test_m_file_mutations(src, ops):
    check_m_file(src, ops)


@needs_m_files
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@slow
@given(src=st.sampled_from(M_FILES or [Path("none")]), ops=st.lists(M_OPS, min_size=1, max_size=3))
def test_m_file_mutations_slow(src, ops):
    check_m_file(src, ops)


@fast(200)
@given(matrix=st.lists(st.lists(st.integers(-999, 999), min_size=3, max_size=3), min_size=1, max_size=8),
       hidden=st.lists(st.booleans(), min_size=8, max_size=8), nested=st.booleans(),
       indent=st.sampled_from(["", "  ", "\t"]))
def test_block_comments_hide_exactly_their_rows(matrix, hidden, nested, indent):
    """Rows inside ``%{ ... %}`` (also nested, indented) read as if they were deleted."""
    lines = ["m = ["]
    for row, hide in zip(matrix, hidden):
        text = " ".join(map(str, row)) + ";"
        if hide:
            inner = [f"{indent}%{{", text, f"{indent}%}}"] if nested else [text]
            lines += [f"{indent}%{{", *inner, f"{indent}%}}{indent}"]
        else:
            lines.append(text)
    lines.append("];")
    kept = [row for row, hide in zip(matrix, hidden) if not hide]
    got = parse_matrices("\n".join(lines), "m.m").get("m")
    if kept:
        np.testing.assert_array_equal(got, kept)
    else:
        assert got.shape == (0, 0)


# --------------------------------------------------------------------------- scenario files
SCENARIOS = sorted(SCENARIO_DIR.glob("*.toml"))

def check_scenario(src: Path, ops) -> None:
    from analysis.dynamics.events import Scenario, load_scenario
    data = src.read_bytes()
    for op in ops:
        data = mutate_lines(data, op)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / src.name
        path.write_bytes(data)
        try:
            with time_limit():
                sc = load_scenario(path)
        except Exception as exc:  # noqa: BLE001
            expect_clear_error(exc, path)
            event(type(exc).__name__)
            return
        assert isinstance(sc, Scenario) and sc.t_end > 0 and np.isfinite(sc.t_end)
        event("loaded")


@fast(250)
@given(src=st.sampled_from(SCENARIOS), ops=st.lists(TOML_OPS, min_size=1, max_size=3))
def test_scenario_file_mutations(src, ops):
    check_scenario(src, ops)


@slow
@given(src=st.sampled_from(SCENARIOS), ops=st.lists(TOML_OPS, min_size=1, max_size=3))
def test_scenario_file_mutations_slow(src, ops):
    check_scenario(src, ops)


# --------------------------------------------------------------------------- PMU placement, frames
PMU_BASE = b"# thesis placement, ieee50 (one bus per line)\n" + "\n".join(
    f"{b}  # PMU {k}" if k % 5 == 0 else str(b) for k, b in enumerate(
        (1, 7, 13, 22, 25, 28, 29, 33, 36, 43, 44, 47, 51, 58, 59, 60, 61, 69))).encode() + b"\n"
FRAMES_M = 4
FRAMES_BASE = b"# frames\n" + b"".join(
    f"{1 + 0.01 * k},{0.1 * k},nan,{-0.5 + k}\n".encode() for k in range(6))


def _load_mutated(base: bytes, ops, name: str, loader):
    """Write ``base`` mutated by ``ops`` to a temporary ``name`` and load it: the result, or None
    after checking that the loader's exception is a clear error naming the file."""
    data = base
    for op in ops:
        data = mutate_lines(data, op)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        path.write_bytes(data)
        try:
            with time_limit():
                return loader(path)
        except Exception as exc:  # noqa: BLE001
            expect_clear_error(exc, path)
            event(type(exc).__name__)
            return None


def check_pmu_file(case, ops) -> None:
    from analysis.estimation.pmu import PmuSet, read_pmu_file
    pmus = _load_mutated(PMU_BASE, ops, "pmus.txt", lambda path: read_pmu_file(path, case))
    if pmus is not None:
        assert isinstance(pmus, PmuSet) and set(pmus.buses) <= set(case.bus_index())
        event("loaded")


def check_frames_file(ops) -> None:
    from analysis.cli.estimate import load_frames
    frames = _load_mutated(FRAMES_BASE, ops, "frames.csv", lambda path: load_frames(path, FRAMES_M))
    if frames is not None:
        assert frames.ndim == 2 and frames.shape[1] == FRAMES_M and not np.any(np.isinf(frames))
        event("loaded")


@fast(250)
@given(ops=st.lists(LINE_OPS, min_size=1, max_size=3))
def test_pmu_placement_mutations(ieee50_case, ops):
    check_pmu_file(ieee50_case, ops)


@slow
@given(ops=st.lists(LINE_OPS, min_size=1, max_size=3))
def test_pmu_placement_mutations_slow(ieee50_case, ops):
    check_pmu_file(ieee50_case, ops)


@fast(250)
@given(ops=st.lists(LINE_OPS, min_size=1, max_size=3))
def test_frames_mutations(ops):
    check_frames_file(ops)


@slow
@given(ops=st.lists(LINE_OPS, min_size=1, max_size=3))
def test_frames_mutations_slow(ops):
    check_frames_file(ops)


# --------------------------------------------------------------------------- non-regular files
@pytest.mark.parametrize("reader", ["case", "m_file", "pst"])
def test_fifo_is_refused_without_blocking(tmp_path, reader):
    fifo = tmp_path / ("case.toml" if reader == "case" else "pipe.m")
    if reader == "case":
        fifo = tmp_path / "c" / "case.toml"
        fifo.parent.mkdir()
    os.mkfifo(fifo)
    with time_limit(5):
        with pytest.raises(BadInputError, match=r"is a named pipe \(FIFO\), not a regular file"):
            {"case": lambda: load_case(fifo.parent), "m_file": lambda: load_case(fifo),
             "pst": lambda: read_pst(fifo)}[reader]()


@pytest.mark.parametrize("reader", ["scenario", "pmus", "frames"])
def test_fifo_is_refused_by_the_other_readers(tmp_path, reader, ieee50_case):
    from analysis.cli.estimate import load_frames
    from analysis.dynamics.events import load_scenario
    from analysis.estimation.pmu import read_pmu_file
    fifo = tmp_path / ("s.toml" if reader == "scenario" else "f.csv")
    os.mkfifo(fifo)
    with time_limit(3):
        with pytest.raises(FactsdseError, match=re.escape(str(fifo))):
            {"scenario": lambda: load_scenario(fifo), "pmus": lambda: read_pmu_file(fifo, ieee50_case),
             "frames": lambda: load_frames(fifo, 4)}[reader]()


def test_table_files_are_all_fuzzed():
    """Every table a shipped case holds is among the mutation targets."""
    for name in CASE_NAMES:
        assert {f for f in CASE_FILES[name] if f.endswith(".csv")} <= set(TABLE_FILES.values())
        assert "case.toml" in CASE_FILES[name]
