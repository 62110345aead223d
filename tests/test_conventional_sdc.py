"""Conventional lead-lag SDC (thesis sec. 4.6): residue-angle formulas and the full closed loop."""
import cmath
import math

import numpy as np
import pytest

from analysis.control.closed_loop import closed_loop_linear, measured_plant
from analysis.control.conventional_sdc import LeadLagSDC, residue_angle_design, tune_conventional_sdc
from analysis.control.design import track_eigenvalue
from analysis.smallsignal.modal import modal_analysis
from analysis.steady.operating_point import operating_point
from cases.catalog import load_case
from optim.plant import frequency_response


@pytest.mark.parametrize("rolloff_hz", [None, 3.0])
def test_state_space_realisation_matches_the_transfer_function(rolloff_hz):
    sdc = LeadLagSDC("y", -0.7, 10.0, 0.9, 0.2, 2, "SVC44", rolloff_hz=rolloff_hz)
    K = sdc.controller()
    assert K.order == 3 + (rolloff_hz is not None)
    for f in (0.05, 0.3, 1.0, 4.0):
        s = 2j * math.pi * f
        # closed form, written out here: K sTw/(1+sTw) ((1+sT1)/(1+sT2))^2 / (1 + s/wc)
        h = -0.7 * (10 * s / (1 + 10 * s)) * ((1 + 0.9 * s) / (1 + 0.2 * s)) ** 2
        if rolloff_hz:
            h /= 1 + s / (2 * math.pi * rolloff_hz)
        got = frequency_response(K.as_plant(), [f])[0, 0, 0]
        assert abs(got - h) < 1e-12 * max(1, abs(h))
        assert abs(sdc.response(s) - h) < 1e-12 * max(1, abs(h))
    if rolloff_hz:      # strictly proper, falling 20 dB/decade far above the corner
        assert K.D[0, 0] == 0.0
        g = [abs(frequency_response(K.as_plant(), [f])[0, 0, 0]) for f in (300.0, 3000.0)]
        assert g[0] / g[1] == pytest.approx(10.0, rel=1e-3)


@pytest.mark.parametrize("rolloff_hz", [None, 0.6])
@pytest.mark.parametrize("residue_deg", [-150.0, -60.0, 10.0, 120.0])
def test_residue_angle_points_the_first_order_shift_straight_left(residue_deg, rolloff_hz):
    """Closed form: with u = H y the eigenvalue moves by R H(lambda); the compensation must make
    that shift real and negative, with the magnitude that reaches the target damping (the
    roll-off's lag at the mode, 26.6 deg at 0.3 Hz for a 0.6 Hz corner, compensated too)."""
    lam = complex(-0.2, 2 * math.pi * 0.3)
    R = 0.05 * cmath.exp(1j * math.radians(residue_deg))
    zeta = 0.15
    sdc = residue_angle_design(R, lam, zeta, rolloff_hz=rolloff_hz)
    shift = R * sdc.response(1j * lam.imag)
    assert abs(shift.imag) < 1e-9 * abs(shift)
    sigma_target = -zeta * lam.imag / math.sqrt(1 - zeta ** 2)
    assert shift.real == pytest.approx(sigma_target - lam.real, rel=1e-9)
    assert 1 <= sdc.stages <= 3 and sdc.T1 > sdc.T2 > 0        # a lead in at most 60 deg stages


@pytest.fixture(scope="module")
def tuned():
    op = operating_point(load_case("ieee50"), 1800)
    return op, tune_conventional_sdc(op, 0.18, signal="I44-40")


def test_tuned_gain_reaches_the_target_on_the_full_model(tuned):
    """The damping the tuner reports is re-derived here by two independent routes: the closed
    loop's modal analysis, and root-locus continuation of the open-loop critical eigenvalue."""
    op, (sdc, rep) = tuned
    assert rep["closed_loop_damping"] == pytest.approx(0.18, abs=2e-3)
    res = modal_analysis(closed_loop_linear(op, sdc.controller(), delay_s=0.0))
    assert res.eigenvalues.real.max() < 0
    P, _ = measured_plant(op, ["I44-40"], [], delay_s=0.0)
    lam = track_eigenvalue(P, sdc.controller(), rep["open_loop"])
    zeta = -lam.real / abs(lam)
    assert zeta == pytest.approx(rep["closed_loop_damping"], abs=1e-6)
    assert abs(lam - rep["closed_loop"]) < 1e-6


def test_controller_file_carries_the_output_limits(tuned, tmp_path):
    from analysis.control.closed_loop import load_controller, save_controller
    _, (sdc, _) = tuned
    path = tmp_path / "sdc.json"
    save_controller(sdc.controller(), path, remote_inputs=[])
    K, meta = load_controller(path)
    assert meta["vsup_limits"] == [-0.1, 0.1] and meta["remote_inputs"] == []
    np.testing.assert_allclose(K.D, sdc.controller().D)


def test_bad_target_is_rejected():
    with pytest.raises(ValueError, match="zeta_target"):
        residue_angle_design(0.1 + 0.1j, complex(-0.1, 2.0), 1.2)


@pytest.mark.slow
def test_unreachable_target_raises_or_keeps_the_best_stable_design():
    """On ieee50-thesis at 2x1800 MW (critical mode -2.4 %) a lead-lag on the best local current
    does not reach 40 %: by default a NumericalFailure names the best damping; with accept_best
    the best stable design comes back, its closed loop re-checked here by eigenvalues."""
    from cases.errors import NumericalFailure
    op = operating_point(load_case("ieee50-thesis"), 1800)
    with pytest.raises(NumericalFailure, match=r"best stable damping 0\.\d+, target 0\.4"):
        tune_conventional_sdc(op, zeta_target=0.4)
    sdc, rep = tune_conventional_sdc(op, zeta_target=0.4, accept_best=True)
    assert rep["target_reached"] is False and "target 0.4" in rep["target_missed"]
    res = modal_analysis(closed_loop_linear(op, sdc.controller(), delay_s=0.0))
    assert res.eigenvalues.real.max() <= 1e-6
    assert rep["open_loop_damping"] < 0 < rep["closed_loop_damping"] < 0.4


def _em(res):
    return np.array([m.eigenvalue for m in res.electromechanical()]), \
        np.array([m.damping for m in res.electromechanical()])


@pytest.mark.slow
def test_a_missed_target_does_not_end_at_another_modes_stability_edge():
    """ieee50-thesis at 2x1800 MW: the 18 % target on I44-40 is out of reach.  Stability alone
    lets the tuner stop where a 1.17 Hz local mode has zero damping, which is unstable at
    2x1700 MW (the bus-7 fault's point; case D chattered at its limits there).  With ``harm``
    every other electromechanical mode keeps its open-loop damping less 0.5 points, checked here
    against the open loop's own modal analysis, and 2x1700 MW stays stable."""
    from analysis.smallsignal.linearize import linearize
    case = load_case("ieee50-thesis")
    op18, op17 = operating_point(case, 1800), operating_point(case, 1700)
    old, _ = tune_conventional_sdc(op18, 0.18, signal="I44-40", accept_best=True)
    lam17 = modal_analysis(closed_loop_linear(op17, old.controller(), delay_s=0.0)).eigenvalues
    assert lam17.real.max() > 1e-3                       # the edge design: unstable one step down
    sdc, rep = tune_conventional_sdc(op18, 0.18, signal="I44-40", accept_best=True, harm=0.005)
    assert not rep["target_reached"] and sdc.K < old.K
    lam_o, z_o = _em(modal_analysis(linearize(op18)))
    closed = modal_analysis(closed_loop_linear(op18, sdc.controller(), delay_s=0.0))
    crit = min(closed.modes, key=lambda m: abs(m.eigenvalue - rep["closed_loop"]))
    for lam, z in zip(*_em(closed)):
        if abs(lam - crit.eigenvalue) > 1e-9:
            assert z >= z_o[np.argmin(np.abs(lam_o - lam))] - 0.005 - 1e-9
    assert rep["closed_loop_damping"] > rep["open_loop_damping"] + 0.05
    lam17 = modal_analysis(closed_loop_linear(op17, sdc.controller(), delay_s=0.0)).eigenvalues
    assert lam17.real.max() < 1e-6


@pytest.mark.parametrize("harm", [-0.01, 1.5, float("nan")])
def test_bad_harm_is_refused_by_name(ieee50_op1800, harm):
    from cases.errors import BadInputError
    with pytest.raises(BadInputError, match="harm"):
        tune_conventional_sdc(ieee50_op1800, 0.18, signal="I44-40", harm=harm)


def test_bad_rolloff_is_refused_by_name():
    from cases.errors import BadInputError
    with pytest.raises(BadInputError, match="rolloff_hz"):
        residue_angle_design(0.05j, complex(-0.2, 2.0), 0.15, rolloff_hz=0.0)
