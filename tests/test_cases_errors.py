"""Bad input to the case readers: every problem is a clear error naming the file and the line,
row or buses at fault, raised before any power flow (never a traceback or a silent change)."""
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from cases.catalog import load_case
from cases.errors import BadInputError, CaseDataError, FactsdseError
from cases.files import read_user_text
from cases.matpower import read_matpower
from cases.mfile import parse_matrices, parse_scalars
from cases.pst import read_pst
from cases.store import read_case

CASES = Path(__file__).resolve().parents[1] / "cases"


@pytest.fixture
def kundur(tmp_path):
    dst = tmp_path / "kundur2"
    shutil.copytree(CASES / "kundur2", dst)
    return dst


def _edit(path: Path, line: int, new: str) -> None:
    """Replace 1-based ``line`` of ``path``."""
    lines = path.read_text().splitlines()
    lines[line - 1] = new
    path.write_text("\n".join(lines) + "\n")


def _set_cell(path: Path, line: int, column: str, value: str) -> None:
    lines = path.read_text().splitlines()
    j = lines[0].split(",").index(column)
    cells = lines[line - 1].split(",")
    cells[j] = value
    _edit(path, line, ",".join(cells))


# ------------------------------------------------------------------ MATLAB block comments
MPC = """function mpc = tiny
mpc.baseMVA = 100;
mpc.bus = [
\t1\t3\t0\t0\t0\t0\t1\t1.0\t0\t230\t1\t1.1\t0.9;
\t2\t1\t50\t10\t0\t0\t1\t1.0\t0\t230\t1\t1.1\t0.9;
{block}];
mpc.gen = [
\t1\t0\t0\t300\t-300\t1.0\t100\t1\t250\t10;
];
mpc.branch = [
\t1\t2\t0.01\t0.1\t0\t0\t0\t0\t0\t0\t1\t-360\t360;
];
"""


def test_block_comment_inside_a_matpower_matrix_is_ignored(tmp_path):
    plain = tmp_path / "plain.m"
    plain.write_text(MPC.format(block=""))
    commented = tmp_path / "commented.m"
    commented.write_text(MPC.format(block="  %{\n\t3\t1\t50\t10\t0\t0\t1\t1.0\t0\t230\t1\t1.1\t0.9;\n"
                                          "%{\n\t4\t1\t0\t0\t0\t0\t1\t1\t0\t230\t1\t1.1\t0.9;\n%}\n"
                                          "\t5\t1\t0\t0\t0\t0\t1\t1\t0\t230\t1\t1.1\t0.9;\n  %}  \n"))
    a, b = read_matpower(plain), read_matpower(commented)
    np.testing.assert_array_equal(b.buses["number"], [1, 2])
    for col in a.buses:
        np.testing.assert_array_equal(a.buses[col], b.buses[col])


def test_block_comment_rules():
    # %{ with other text on its line is an ordinary comment, not a block
    text = "a = [1 2\n%{ not a block\n3 4];\n%{\nb = [9];\n%}\n"
    d = parse_matrices(text, "m.m")
    assert set(d) == {"a"}
    np.testing.assert_array_equal(d["a"], [[1, 2], [3, 4]])
    # an unclosed block runs to the end of the file, as in MATLAB
    assert parse_matrices("a = [1];\n%{\nb = [2];\n", "m.m").keys() == {"a"}


def test_continuation_outside_a_matrix():
    text = "mpc.baseMVA = ...  system base\n  100;\nmpc.bus = ...\n [1 2 ...\n 3];\n"
    assert parse_scalars(text) == {"mpc.baseMVA": 100.0}
    np.testing.assert_array_equal(parse_matrices(text)["mpc.bus"], [[1, 2, 3]])


# ------------------------------------------------------------------ CSV text and size
def test_field_larger_than_the_csv_limit(kundur):
    with (kundur / "buses.csv").open("a") as fh:
        fh.write("1," + "9" * 5_000_000 + "\n")
    with pytest.raises(CaseDataError, match=r"buses\.csv line 15: not valid CSV: field larger than "
                                            r"field limit"):
        read_case(kundur)


def test_invalid_utf8(kundur):
    with (kundur / "machines.csv").open("ab") as fh:
        fh.write(b"1,\xff\xfe\n")
    with pytest.raises(BadInputError, match=r"machines\.csv line 6: byte 0xff \(column 3\) is not "
                                            r"UTF-8 text"):
        read_case(kundur)
    (kundur / "case.toml").write_bytes(b"name = \"\xe9\"\n")
    with pytest.raises(BadInputError, match=r"case\.toml line 1: byte 0xe9"):
        read_case(kundur)


def test_byte_order_mark_is_accepted(kundur):
    p = kundur / "buses.csv"
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    assert read_case(kundur).buses.rows == 13


def test_text_and_empty_cells(kundur):
    _set_cell(kundur / "branches.csv", 3, "x", "")
    with pytest.raises(CaseDataError, match=r"branches\.csv: line 3, column 'x': is empty"):
        read_case(kundur)
    _set_cell(kundur / "branches.csv", 3, "x", "1_0")
    with pytest.raises(CaseDataError, match=r"branches\.csv: line 3, column 'x': '1_0' is not a number"):
        read_case(kundur)


def test_non_regular_files_are_refused_without_reading(tmp_path, kundur):
    fifo = tmp_path / "pipe.m"
    os.mkfifo(fifo)
    with pytest.raises(BadInputError, match=r"pipe\.m: is a named pipe \(FIFO\), not a regular file"):
        load_case(fifo)
    (kundur / "buses.csv").unlink()
    os.mkfifo(kundur / "buses.csv")
    with pytest.raises(BadInputError, match=r"buses\.csv: is a named pipe \(FIFO\), not a regular file; "
                                            r"a case table must be a file on disk"):
        read_case(kundur)
    with pytest.raises(BadInputError, match=r"/dev/zero: is a character device, not a regular file"):
        read_matpower("/dev/zero")
    with pytest.raises(BadInputError, match=r"/dev/null: is a character device"):
        read_pst("/dev/null")


def test_size_limit(tmp_path):
    p = tmp_path / "big.m"
    p.write_text("x" * 100)
    with pytest.raises(BadInputError, match=r"big\.m: 100 bytes, larger than the 10 bytes accepted "
                                            r"for a file"):
        read_user_text(p, max_bytes=10)
    from cases.files import MAX_FILE_BYTES
    assert MAX_FILE_BYTES == 200 * 2 ** 20


# ------------------------------------------------------------------ integer ids and finite values
def test_huge_bus_number(kundur):
    _set_cell(kundur / "buses.csv", 2, "number", "1e300")
    with pytest.raises(CaseDataError, match=r"buses\.csv line 2, field number: 1e\+300 is not an "
                                            r"integer in 1\.\.2147483647 \(bus number\)"):
        read_case(kundur)
    _set_cell(kundur / "buses.csv", 2, "number", "1")
    for text in ("2147483648", "inf", "-3", "2.5"):
        _set_cell(kundur / "machines.csv", 3, "bus", text)
        with pytest.raises(CaseDataError, match=r"machines\.csv line 3, field bus: \S+ is not an integer "
                                                r"in 1\.\.2147483647"):
            read_case(kundur)


def test_huge_and_nan_ids_in_m_files(tmp_path):
    m = tmp_path / "tiny.m"
    m.write_text(MPC.format(block="").replace("\t2\t1\t50", "\t1e300\t1\t50"))
    with pytest.raises(CaseDataError, match=r"tiny\.m: mpc\.bus row 2, field BUS_I: 1e\+300 is not an "
                                            r"integer in 1\.\.2147483647"):
        read_matpower(m)
    p = tmp_path / "two.m"
    p.write_text("bus = [1 1 0 0 0 0 0 0 0 1; NaN 1 0 0 0 0.5 0 0 0 3];\nline = [1 2 0 0.1 0 0 0];\n"
                 "mac_con = [1 1 100 0 0 0 0.3 0 0 0 0 0 0 0 0 5 0];\n")
    with pytest.raises(CaseDataError, match=r"two\.m: matrix 'bus' row 2, col 1 \(bus number\): nan is "
                                            r"not an integer in 1\.\.2147483647"):
        read_pst(p)


def test_infinite_values_only_in_limit_columns(kundur):
    _set_cell(kundur / "buses.csv", 4, "p_load", "inf")
    with pytest.raises(CaseDataError, match=r"buses\.csv line 4 \(bus 3\), field p_load: inf is not a "
                                            r"finite number \(active load\)"):
        read_case(kundur)
    _set_cell(kundur / "buses.csv", 4, "p_load", "1e999")  # overflows to inf
    with pytest.raises(CaseDataError, match=r"field p_load: inf is not a finite number"):
        read_case(kundur)
    _set_cell(kundur / "buses.csv", 4, "p_load", "0")
    _set_cell(kundur / "exciters.csv", 2, "VRmax", "inf")  # a limit may be absent
    assert read_case(kundur).exciters["VRmax"][0] == np.inf


def test_case_toml_numbers(kundur):
    p = kundur / "case.toml"
    text = p.read_text()
    for value in ("inf", "nan", "1" + "0" * 400, "-5"):
        p.write_text(text.replace("base_mva = 100.0", f"base_mva = {value}"))
        with pytest.raises(CaseDataError, match=r"case\.toml: base_mva = .*, must be a finite number > 0"):
            read_case(kundur)


def test_sweep_is_checked(tmp_path):
    dst = tmp_path / "ieee50"
    shutil.copytree(CASES / "ieee50", dst)
    p = dst / "case.toml"
    text = p.read_text()
    p.write_text(text.replace("machines = [93, 110]", "machines = [93, 2]"))
    with pytest.raises(CaseDataError, match=r"case\.toml: \[sweep\] machines: no machine at bus\(es\) 2"):
        read_case(dst)
    p.write_text(text.replace("machines = [93, 110]", 'machines = "93"'))
    with pytest.raises(CaseDataError, match=r"case\.toml: \[sweep\] machines = '93', must be a list of "
                                            r"bus numbers"):
        read_case(dst)
    p.write_text(text.replace("max_loading = 1.0", "max_loading = -1"))
    with pytest.raises(CaseDataError, match=r"\[sweep\] max_loading = -1, must be a finite number > 0"):
        read_case(dst)


# ------------------------------------------------------------------ cross-table rules name the CSV line
def test_device_at_unknown_bus_names_the_csv_line(kundur):
    _set_cell(kundur / "machines.csv", 3, "bus", "77")
    with pytest.raises(CaseDataError, match=r"machines\.csv line 3 \(bus 77\), field bus: 77 is not a bus "
                                            r"of the case \(no bus 77 in .*buses\.csv\)"):
        read_case(kundur)


def test_duplicates_name_both_lines(kundur):
    _set_cell(kundur / "buses.csv", 5, "number", "1")
    with pytest.raises(CaseDataError, match=r"buses\.csv line 5 \(bus 1\): bus number 1 appears more "
                                            r"than once \(first on line 2\)"):
        read_case(kundur)
    shutil.rmtree(kundur)
    shutil.copytree(CASES / "kundur2", kundur)
    _set_cell(kundur / "machines.csv", 3, "bus", "1")
    with pytest.raises(CaseDataError, match=r"machines\.csv line 3 \(bus 1\): a second machine at bus 1 "
                                            r"\(the first is on line 2\)"):
        read_case(kundur)


def test_slack_count_names_the_buses(kundur):
    _set_cell(kundur / "buses.csv", 2, "kind", "1")
    _set_cell(kundur / "buses.csv", 3, "kind", "1")
    with pytest.raises(CaseDataError, match=r"buses\.csv: 2 slack buses \(kind 1\): bus 1 \(line 2\), "
                                            r"bus 2 \(line 3\); need exactly one"):
        read_case(kundur)


def test_two_axis_rules_name_the_line(kundur):
    """The machine model checks its own columns when the system is built (the case layer is generic)."""
    from modelgen.build import build_system
    _set_cell(kundur / "machines.csv", 2, "Tq10", "0")
    case = read_case(kundur)
    with pytest.raises(CaseDataError, match=r"machines\.csv line 2 \(bus 1\), field Tq10: 0 s, must be > 0 "
                                            r"\(model two_axis: q-axis open-circuit transient time constant\)"):
        build_system(case)


# ------------------------------------------------------------------ structure, before the power flow
def test_missing_required_table_file(kundur):
    (kundur / "branches.csv").unlink()
    with pytest.raises(CaseDataError, match=r"branches\.csv: missing; a case folder needs buses\.csv and "
                                            r"branches\.csv"):
        load_case(kundur)


def test_no_branches(kundur):
    p = kundur / "branches.csv"
    p.write_text(p.read_text().splitlines()[0] + "\n")
    with pytest.raises(CaseDataError, match=r"branches\.csv: no branches; the 13 buses \(1, 2, 3, 4, "
                                            r"10, 11, 12, 13, 14, 20 and 3 more\) are not connected"):
        load_case(kundur)


def test_all_branches_out_of_service(kundur):
    p = kundur / "branches.csv"
    lines = p.read_text().splitlines()
    p.write_text("\n".join([lines[0]] + [ln.rsplit(",", 1)[0] + ",0" for ln in lines[1:]]) + "\n")
    with pytest.raises(CaseDataError, match=r"branches\.csv: all 14 branches are out of service "
                                            r"\(status 0\); the 13 buses are not connected"):
        load_case(kundur)


def test_isolated_bus(kundur):
    with (kundur / "buses.csv").open("a") as fh:
        fh.write("99,3,1.0,0.0,0.0,0.0,0.5,0.0,0.0,0.0,230.0\n")
    with pytest.raises(CaseDataError, match=r"branches\.csv: bus 99 isolated: no in-service branch at it "
                                            r"\(every bus must connect to the slack bus"):
        load_case(kundur)


def test_island_without_slack(kundur):
    with (kundur / "buses.csv").open("a") as fh:
        fh.write("98,3,1.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,230.0\n99,3,1.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,230.0\n")
    with (kundur / "branches.csv").open("a") as fh:
        fh.write("98,99,0.0,0.1,0.0,1.0,0.0,1\n")
    with pytest.raises(CaseDataError, match=r"branches\.csv: island without a slack bus: buses 98, 99 "
                                            r"are not connected to the slack bus \d+ through in-service "
                                            r"branches$"):
        load_case(kundur)


def test_branch_to_itself(kundur):
    _set_cell(kundur / "branches.csv", 2, "to_bus", "1")
    with pytest.raises(CaseDataError, match=r"branches\.csv line 2 \(branch 1-1\): from_bus = to_bus = 1"):
        load_case(kundur)


def test_isolated_bus_in_a_matpower_file(tmp_path):
    m = tmp_path / "tiny.m"
    m.write_text(MPC.format(block="").replace("\t1\t1\t-360", "\t0\t1\t-360")
                 .replace("\t0\t0\t1\t-360\t360", "\t0\t0\t0\t-360\t360"))
    with pytest.raises(CaseDataError, match=r"tiny\.m: the only branch is out of service"):
        load_case(m)


# ------------------------------------------------------------------ what a path given as a case is
def test_a_file_is_not_a_case_folder(tmp_path):
    readme = Path(__file__).resolve().parents[1] / "README.md"
    with pytest.raises(CaseDataError, match=r"README\.md: is a file, not a case folder or a built-in "
                                            r"case; .*a PST/MATPOWER \.m file \(also accepted by --data\)"):
        load_case(readme)
    with pytest.raises(CaseDataError, match=r"case\.toml: give the case folder that holds case\.toml"):
        load_case(CASES / "smib" / "case.toml")
    with pytest.raises(CaseDataError, match=r"/dev/zero: is a character device, not a case folder"):
        load_case("/dev/zero")
    with pytest.raises(CaseDataError, match=r"not a case folder \(no case\.toml in it\)"):
        load_case(tmp_path)
    with pytest.raises(BadInputError, match=r"\.m file .*nope\.m: no such file or directory"):
        load_case(tmp_path / "nope.m")
    with pytest.raises(CaseDataError, match=r"nope: no such file or folder, and not a built-in case"):
        load_case(tmp_path / "nope")


def test_every_error_is_a_factsdse_error():
    assert issubclass(CaseDataError, BadInputError) and issubclass(BadInputError, FactsdseError)
    assert issubclass(CaseDataError, ValueError)


def test_pathological_toml(kundur):
    p = kundur / "case.toml"
    text = p.read_text()
    p.write_text(text.replace("base_mva = 100.0", "base_mva = " + "1" * 5000))
    with pytest.raises(CaseDataError, match=r"case\.toml: not usable TOML: Exceeds the limit"):
        read_case(kundur)
    p.write_text(text.replace("base_mva = 100.0", "base_mva = " + "[" * 20000))
    with pytest.raises(CaseDataError, match=r"case\.toml: not usable TOML: arrays or tables nested too"):
        read_case(kundur)


def test_long_lines_are_read_in_linear_time(tmp_path, kundur):
    """Regexes that backtrack (``\\d+\\.?\\d*``, ``\\s*(.*?)\\s*``) would take hours here."""
    import time
    t0 = time.perf_counter()
    m = tmp_path / "long.m"
    m.write_text("mpc.baseMVA = 100;\nx = " + " " * 100_000 + "b;x\nmpc.bus = [" + "1" * 100_000 + "x];\n")
    with pytest.raises(CaseDataError,
                       match=r"long\.m: matrix 'mpc\.bus' row 1 \(line 3\): '1{40}\.\.\.' is not"):
        load_case(m)
    _set_cell(kundur / "buses.csv", 2, "v_mag", "1" * 100_000 + "x")
    with pytest.raises(CaseDataError, match=r"buses\.csv: line 2, column 'v_mag': '1{40}\.\.\.' is not"):
        read_case(kundur)
    (tmp_path / "blank.m").write_text("\n" * 200_000 + "a = [1];\n")
    with pytest.raises(CaseDataError, match=r"blank\.m: neither a PST data file"):
        load_case(tmp_path / "blank.m")
    assert time.perf_counter() - t0 < 10


def test_control_characters_in_a_number(kundur):
    _set_cell(kundur / "buses.csv", 2, "v_mag", "\x1c1.0")   # \s in a regex, but float() refuses it
    with pytest.raises(CaseDataError,
                       match=r"buses\.csv: line 2, column 'v_mag': '\\x1c1\.0' is not a number"):
        read_case(kundur)
