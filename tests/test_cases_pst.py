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
