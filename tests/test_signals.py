"""Signal ranking: residues from eigenvectors against an independent contour integral of G(s)."""
import numpy as np
import pytest

from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.modal import modal_analysis
from analysis.smallsignal.signals import find_critical_mode, rank_signals
from modelgen.outputs import branch_current


@pytest.fixture(scope="module")
def rk(ieee50_op1700):
    return rank_signals(ieee50_op1700)


def test_residue_equals_contour_integral_of_transfer_function(ieee50_op1700, rk):
    """R = (1/2 pi j) \\oint G(s) ds on a small circle around lambda (trapezoidal rule, exact
    to rounding for a rational G with one pole inside), against c phi psi b."""
    lin = linearize(ieee50_op1700, ["SVC44.Vsup"], [branch_current(ieee50_op1700.case, 44, 45)])
    res = modal_analysis(lin)
    mode = find_critical_mode(res)
    lam = mode.eigenvalue
    others = np.delete(res.eigenvalues, mode.index)
    r = 0.3 * np.min(np.abs(others - lam))
    N = 64
    s = lam + r * np.exp(2j * np.pi * np.arange(N) / N)
    n = lin.A.shape[0]
    G = np.array([(lin.C @ np.linalg.solve(sk * np.eye(n) - lin.A, lin.B))[0, 0] for sk in s])
    R_contour = np.mean(G * (s - lam))
    R_modal = (lin.C @ res.right[:, mode.index]) * (res.left[mode.index] @ lin.B[:, 0])
    assert abs(R_contour - R_modal[0]) <= 1e-6 * abs(R_modal[0])
    assert abs(rk.get("I44-45").residue - R_contour) <= 1e-6 * abs(R_contour)


def test_critical_mode_is_the_thesis_inter_area_mode(rk):
    m = rk.mode
    assert 0.2 <= m.freq_hz <= 0.35
    groups = [set(g) for g in m.groups]
    assert any({"G137", "G140"} <= g for g in groups)
    assert any({"G93", "G110"} <= g for g in groups)


def test_ranking_sorted_local_flags_and_mode_shape(rk):
    mags = [abs(c.residue) for c in rk.candidates]
    assert mags == sorted(mags, reverse=True)
    assert rk.get("I44-45").local and not rk.get("I63-66").local
    assert any(c.kind == "mode-shape" for c in rk.candidates)


def test_unknown_input_and_bad_mode_rejected(ieee50_op1700):
    with pytest.raises(ValueError, match="not an exogenous input"):
        rank_signals(ieee50_op1700, input_name="SVC99.Vsup")
    with pytest.raises(ValueError, match="mode-hz"):
        rank_signals(ieee50_op1700, mode_hz=-1.0)
