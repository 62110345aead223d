"""Robust TISO design pieces (analysis.control.design) and, marked slow, the whole ieee50 design."""
import json
import math

import numpy as np
import pytest

from analysis.control.design import _remainder_fit, track_eigenvalue
from optim.controller import Controller, closed_loop
from optim.lmi import closed_loop_performance
from optim.plant import Plant, frequency_response, input_disturbance_plant


def _lightly_damped_plant():
    # two modes (0.3 Hz, 6 %; 0.45 Hz, 9 %) seen in two outputs, one input
    def pair(f, z):
        w = 2 * math.pi * f
        return np.array([[-z * w, w * math.sqrt(1 - z * z)], [-w * math.sqrt(1 - z * z), -z * w]])
    A = np.zeros((4, 4))
    A[:2, :2], A[2:, 2:] = pair(0.3, 0.06), pair(0.45, 0.09)
    B = np.array([[0.0], [1.0], [0.0], [0.8]])
    C = np.array([[1.0, 0.2, 0.4, 0.0], [0.0, 0.5, 1.0, 0.3]])
    return Plant(A, B, C, np.zeros((2, 1)))


def test_input_disturbance_plant_gives_weighted_GS_and_KGS():
    """The closed loop w -> z of the generalised plant against the formula written out:
    [W_y G S_i; rho K G S_i] with S_i = (1 - K G)^-1 (u = K y, positive feedback)."""
    G = _lightly_damped_plant()
    K = Controller(np.array([[-2.0]]), np.array([[1.0, -0.5]]), np.array([[0.7]]), np.array([[0.2, 0.1]]))
    wy, rho = np.array([0.5, 2.0]), 0.3
    T = closed_loop_performance(input_disturbance_plant(G, wy, rho), K, 1, 2)
    for f in (0.1, 0.3, 0.45, 2.0):
        g = frequency_response(G, [f])[0]                # 2 x 1
        k = frequency_response(K.as_plant(), [f])[0]     # 1 x 2
        Si = 1.0 / (1.0 - (k @ g)[0, 0])
        expected = np.vstack([np.diag(wy) @ g * Si, rho * k @ g * Si])
        np.testing.assert_allclose(frequency_response(T, [f])[0], expected, rtol=1e-10, atol=1e-12)


def test_remainder_fit_recovers_a_sum_of_its_own_poles():
    """A remainder that *is* sum_k R_k/(s + a_k) on the fixed poles is fitted exactly."""
    R = np.array([[0.3, -0.2], [1.1, 0.05]])             # rows: outputs, cols: poles (1, 30)
    A = np.diag([-1.0, -30.0])
    G2 = Plant(A, np.ones((2, 1)), R, np.zeros((2, 1)))
    fit = _remainder_fit(G2, poles=(1.0, 30.0))
    f = np.geomspace(0.01, 20, 50)
    np.testing.assert_allclose(frequency_response(fit, f), frequency_response(G2, f), atol=1e-10)


def test_root_locus_tracking_follows_the_branch_not_the_nearest_pole():
    """Against a brute-force continuation with 20 000 gain steps (independent of the adaptive
    step rule), for a gain that moves the 0.3 Hz pole past the 0.45 Hz one."""
    G = _lightly_damped_plant()
    K = Controller(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[-3.0, 4.0]]))
    lam0 = np.linalg.eigvals(G.A)
    start = lam0[np.argmax(lam0.imag * (lam0.imag < 2.5))]   # the 0.3 Hz pole, Im > 0
    got = track_eigenvalue(G, K, start)
    lam = start
    for a in np.linspace(0, 1, 20001)[1:]:
        Ka = Controller(K.A, K.B, a * K.C, a * K.D)
        e = closed_loop(G, Ka)[1]
        lam = e[np.argmin(np.abs(e - lam))]
    assert abs(got - lam) < 1e-9


@pytest.mark.slow
def test_ieee50_lmi_design_meets_the_issue_targets(tmp_path):
    """The whole design (plants, reduction, LMI synthesis, order reduction) on ieee50; the file
    it writes, loaded again, gives the verification's closed loop on the full model."""
    from analysis.control.closed_loop import closed_loop_linear
    from analysis.control.design import design_tiso
    from analysis.smallsignal.modal import modal_analysis
    from analysis.steady.operating_point import operating_point
    from cases.catalog import load_case

    case = load_case("ieee50")
    out = tmp_path / "ctrl.json"
    r = design_tiso(case, (1600, 1700, 1800), out=out)
    assert r.synthesis["method"] == "lmi" and r.synthesis["iterations_performance"] >= 1
    assert r.synthesis["gamma_history"][-1] < r.synthesis["gamma_history"][0]
    assert min(r.synthesis["reduced_min_damping"][0::2]) >= 0.12 - 1e-6     # design plants, both
    assert min(r.synthesis["reduced_min_damping"][1::2]) >= 0.08 - 1e-6     # remote lost
    assert max(r.synthesis["reduced_max_real"]) <= -0.05 + 1e-6             # half-plane shift
    assert r.controller.order <= 5                                          # core <= 4 + washout
    for v in r.verification:
        assert v["max_real"] < 0
        # the issue's floor on the critical mode: 10 % with both signals, 5 % remote lost
        assert v["critical_damping"] >= (0.05 if v["remote_lost"] else 0.10)
        # the mode followed along the root locus keeps a recognisable swing pattern (under 20 %+
        # damping it mixes with the 0.36 Hz mode, so not 1)
        assert v["critical_mac"] > 0.6
    doc = json.loads(out.read_text())
    assert doc["factsdse"]["remote_inputs"] == [r.signals[0]]
    op = operating_point(case, 1800)
    lam = modal_analysis(closed_loop_linear(op, out, remote_lost=True)).eigenvalues
    row = next(v for v in r.verification if v["op_mw"] == 1800 and v["remote_lost"])
    assert lam.real.max() == pytest.approx(row["max_real"], abs=1e-9)
