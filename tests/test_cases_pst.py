"""Tests of the MATLAB matrix tokenizer (cases.mfile) and the PST reader (cases.pst)."""
import numpy as np
import pytest

from cases.errors import CaseDataError
from cases.mfile import parse_matrices, parse_scalars


# ---------------------------------------------------------------- cases.mfile
def test_continuations_comments_and_number_forms():
    text = """
disp('50% constant current load')
% bus = [9 9 9];
a = [ ...
 1  .962  1e-4 ... a comment after the continuation
    2.0626000 10. ; % comment inside
 -3,4,5,6,7   % newline ends the row
];
b=[1 2 3]';
c = [];
"""
    d = parse_matrices(text, "x.m")
    assert set(d) == {"a", "b", "c"}
    np.testing.assert_array_equal(d["a"], [[1, 0.962, 1e-4, 2.0626, 10.0], [-3, 4, 5, 6, 7]])
    assert d["b"].shape == (3, 1)
    np.testing.assert_array_equal(d["b"][:, 0], [1, 2, 3])
    assert d["c"].shape == (0, 0)


def test_dotted_names_and_semicolon_rows_on_one_line():
    d = parse_matrices("mpc.bus = [1 2; 3 4];\nmpc.gen = [\n\t5\t6\n];", "m.m")
    np.testing.assert_array_equal(d["mpc.bus"], [[1, 2], [3, 4]])
    np.testing.assert_array_equal(d["mpc.gen"], [[5, 6]])


def test_disp_inside_matrix_and_block_comment_ignored():
    text = "%{\nz = [1 2];\n%}\nm = [1 2\ndisp('x')\n3 4];"
    d = parse_matrices(text, "m.m")
    assert set(d) == {"m"}
    np.testing.assert_array_equal(d["m"], [[1, 2], [3, 4]])


def test_unequal_rows_name_file_matrix_row_and_lengths():
    with pytest.raises(CaseDataError, match=r"bad\.m: matrix 'line' row 2 \(line 3\) has 3 values, row 1 has 4"):
        parse_matrices("line = [\n1 2 3 4;\n1 2 3;\n];", "bad.m")


def test_non_number_entry_and_unclosed_matrix():
    with pytest.raises(CaseDataError, match=r"e\.m: matrix 'tg' row 1 .*'0\.5\*2' is not a number"):
        parse_matrices("tg = [1 0.5*2];", "e.m")
    assert parse_matrices("tg = [1 0.5*2];\nq=[1];", "e.m", only={"q"}) == {"q": np.ones((1, 1))}
    with pytest.raises(CaseDataError, match=r"u\.m: matrix 'a' opened on line 1 is never closed"):
        parse_matrices("a = [1 2\n3 4", "u.m")


def test_scalars():
    s = parse_scalars("function mpc = x\nmpc.version = '2';\nmpc.baseMVA = 100;\n% f = 3;\nfpos=60; % c\n")
    assert s == {"mpc.baseMVA": 100.0, "fpos": 60.0}


# ---------------------------------------------------------------- cases.pst
from cases.pst import read_pst  # noqa: E402

_MINI = {
    "bus": "bus = [1 1.0 0 0 0 0 0 0 0 1;\n 2 1.0 0 0 0 0.5 0.1 0 0 3;\n 3 1.0 0 0.5 0 0 0 0 0 2];",
    "line": "line = [1 2 0 0.1 0 0 0;\n 2 3 0.01 0.1 0.02 0.95 0];",
    "mac_con": ("mac_con = [1 1 100 0.2 0 1.8 0.3 0.25 8 0.03 1.7 0.55 0.24 0.4 0.05 6.5 0;\n"
                "2 3 100 0 0 0 0.25 0 0 0 0 0 0 0 0 4.0 1.5];"),
    "exc_con": "exc_con = [0 1 0.01 200 0.05 0 0 5 -5];",
    "pss_con": "pss_con = [1 1 100 10 0.05 0.01 0.05 0.01 0.2 -0.05];",
}


def _write(tmp_path, **replace):
    parts = dict(_MINI)
    for key, text in replace.items():
        if text is None:
            parts.pop(key)
        else:
            parts[key] = text
    path = tmp_path / "mini.m"
    path.write_text("% small PST file\n" + "\n".join(parts.values()) + "\n")
    return path


def test_mini_file_mapping(tmp_path):
    c = read_pst(_write(tmp_path))
    assert c.buses.rows == 3 and c.branches.rows == 2
    np.testing.assert_array_equal(c.branches["tap"], [1.0, 0.95])  # tap 0 means 1
    assert list(c.machines["model"]) == ["two_axis", "classical"]
    # classical machine: only xd1, H, D kept (its two-axis columns blank)
    assert c.machines["xd1"][1] == 0.25 and c.machines["H"][1] == 4.0 and c.machines["D"][1] == 1.5
    assert np.isnan(c.machines["xd"][1]) and np.isnan(c.machines["ra"][1])
    # two-axis: xq col 11, xq1 col 12, Tq10 col 14
    assert (c.machines["xq"][0], c.machines["xq1"][0], c.machines["Tq10"][0]) == (1.7, 0.55, 0.4)
    # type-0 exciter: TR 3, KA 4, TA 5, TB 6, TC 7, VRmax 8, VRmin 9
    e = c.exciters
    assert (e["TR"][0], e["KA"][0], e["TA"][0], e["VRmax"][0], e["VRmin"][0]) == (0.01, 200, 0.05, 5, -5)
    assert e["VImax"][0] == np.inf and e["VImin"][0] == -np.inf and e["KC"][0] == 0
    # PST col 3 is K*Tw: 100 / 10
    assert c.stabilizers["KS"][0] == 10.0 and c.stabilizers["TW"][0] == 10.0
    assert c.svcs.rows == 0


def test_missing_line_matrix(tmp_path):
    with pytest.raises(CaseDataError, match=r"mini\.m: required matrix 'line' is missing"):
        read_pst(_write(tmp_path, line=None))


def test_mac_con_row_too_short(tmp_path):
    short = "mac_con = [1 1 100 0.2 0 1.8 0.3 0.25 8 0.03 1.7 0.55 0.24 0.4 0.05 6.5 0;\n2 3 100 0 0 0 0.25];"
    with pytest.raises(CaseDataError, match=r"mini\.m: matrix 'mac_con' row 2 \(line \d+\) has 7 values, row 1 has 17"):
        read_pst(_write(tmp_path, mac_con=short))
    with pytest.raises(CaseDataError, match=r"mini\.m: matrix 'mac_con' row 1 has 16 columns, needs at least 17"):
        read_pst(_write(tmp_path, mac_con="mac_con = [1 1 100 0.2 0 1.8 0.3 0.25 8 0.03 1.7 0.55 0.24 0.4 0.05 6.5];",
                        exc_con=None, pss_con=None))


def test_negative_time_constant_in_exc_con(tmp_path):
    with pytest.raises(CaseDataError, match=r"mini\.m: matrix 'exc_con' row 1: T_A \(col 5\) = -0.05 s, .* >= 0"):
        read_pst(_write(tmp_path, exc_con="exc_con = [0 1 0.01 200 -0.05 0 0 5 -5];"))


def test_pss_for_unknown_machine_number(tmp_path):
    with pytest.raises(CaseDataError, match=r"mini\.m: matrix 'pss_con' row 1: machine number 7 \(col 2\) "
                                            r"is not in matrix 'mac_con'"):
        read_pst(_write(tmp_path, pss_con="pss_con = [1 7 100 10 0.05 0.01 0.05 0.01 0.2 -0.05];"))


def test_pss_type_2_and_classical_target_rejected(tmp_path):
    with pytest.raises(CaseDataError, match=r"mini\.m: matrix 'pss_con' row 1: PSS type 2"):
        read_pst(_write(tmp_path, pss_con="pss_con = [2 1 100 10 0.05 0.01 0.05 0.01 0.2 -0.05];"))
    with pytest.raises(CaseDataError, match=r"mini\.m: matrix 'exc_con' row 1: machine 2 at bus 3 is classical"):
        read_pst(_write(tmp_path, exc_con="exc_con = [0 2 0.01 200 0.05 0 0 5 -5];"))


def test_device_at_missing_bus(tmp_path):
    with pytest.raises(CaseDataError, match=r"mini\.m: matrix 'svc_con' row 1: bus 9 \(col 2\) is not in matrix 'bus'"):
        read_pst(_write(tmp_path, svc="svc_con = [1 9 100 1 -1 100 0.05];"))
    with pytest.raises(CaseDataError, match=r"mini\.m: matrix 'line' row 2: bus 4 \(col 2\)"):
        read_pst(_write(tmp_path, line="line = [1 2 0 0.1 0 0 0;\n 2 4 0.01 0.1 0.02 0.95 0];"))


def test_non_type0_exciter_needs_fallback(tmp_path):
    dc1 = "exc_con = [1 1 0.02 25 0 0.046 0.9 8.7 0 .962 .38 5.549 0.0441 7.3997 0.2142 0 1.0];"
    with pytest.raises(CaseDataError,
                       match=r"mini\.m: matrix 'exc_con' row 1: machine 1 \(bus 1\) has PST exciter type 1"):
        read_pst(_write(tmp_path, exc_con=dc1))
    fb = {"TC": 1.0, "TB": 10.0, "KA": 200.0, "TA": 0.015, "VRmax": 5.64, "VRmin": -4.53}
    c = read_pst(_write(tmp_path, exc_con=dc1), ac4a_fallback=fb)
    assert c.exciters["TR"][0] == 0.02 and c.exciters["KA"][0] == 200.0 and c.exciters["TB"][0] == 10.0
    with pytest.raises(ValueError, match=r"ac4a_fallback: unknown key\(s\) \['TR'\]"):
        read_pst(_write(tmp_path, exc_con=dc1), ac4a_fallback=dict(fb, TR=0.1))


def test_svc_lead_lag_columns(tmp_path):
    c = read_pst(_write(tmp_path, svc="svc_con = [1 2 200 1 -1 10 0.05 0.65 0.2];"))
    s = c.svcs
    assert (s["bus"][0], s["mva_base"][0], s["K"][0], s["T5"][0]) == (2, 200, 10, 0.05)
    assert (s["T1"][0], s["T3"][0], s["T2"][0], s["T4"][0]) == (0.65, 0.2, 0.0, 0.0)
