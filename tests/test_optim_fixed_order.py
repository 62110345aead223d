"""Multi-plant fixed-order design: one controller damps all plants (checked by eigenvalues)."""

import math

import numpy as np
import pytest

control = pytest.importorskip("control")

from optim.controller import Controller
from optim.fixed_order import fixed_order_synthesis, with_output_filter
from optim.ico import modal_basis
from optim.lmi import PoleRegion, closed_loop_performance
from optim.plant import Plant, pade, series, washout


def _plant(f1, z1, lost):
    """Lightly damped 4th-order plant: an inter-area-like mode (f1 Hz, z1) and a
    1.2 Hz mode; remote measurement through a 0.1 s 2nd-order Pade delay."""
    A = np.zeros((4, 4))
    for k, (f, z) in enumerate([(f1, z1), (1.2, 0.05)]):
        w = 2 * np.pi * f
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[0, 1], [-w * w, -2 * z * w]]
    b = np.array([[0], [1.0], [0], [0.6]])
    Cr, Cl = np.array([[1.0, 0, 0.2, 0]]), np.array([[0.3, 0, 1.0, 0]])
    pd = pade(0.1, 2)
    Aa = np.block([[A, np.zeros((4, 2))], [pd.B @ Cr, pd.A]])
    B2 = np.vstack([b, np.zeros((2, 1))])
    y_r = np.hstack([pd.D @ Cr, pd.C]) * (0.0 if lost else 1.0)
    C = np.vstack([np.hstack([Cr, np.zeros((1, 2))]), np.zeros((1, 6)), y_r,
                   np.hstack([Cl, np.zeros((1, 2))])])
    D = np.array([[0, 0], [0, 0.1], [0, 0], [0, 0]])
    return Plant(Aa, np.hstack([B2, B2]), C, D, ["w", "u"], ["z_mode", "z_u", "y_r", "y_l"])


_OPS = [(0.30, 0.04), (0.28, 0.01), (0.26, -0.03)]  # one unstable operating point
_REGION = PoleRegion(zeta_min=0.10, alpha=0.05)


def _design_set():
    plants = [_plant(f, z, lost) for f, z in _OPS for lost in (False, True)]
    wo = washout(5.0)
    K0 = Controller(np.diag([-5.0, -5.0]), np.eye(2), np.zeros((1, 2)), np.zeros((1, 2)))
    return plants, wo, [with_output_filter(p, wo, 1) for p in plants], K0


def _check_with_python_control(plants, K, wo, region):
    """Controller with its washout on the ORIGINAL plants, loop closed by python-control."""
    Kfull = series(K.as_plant(), wo)
    for p in plants:
        G = control.ss(p.A, p.B[:, 1:], p.C[2:], p.D[2:, 1:])
        cl = control.feedback(G, control.ss(Kfull.A, Kfull.B, Kfull.C, Kfull.D), sign=+1)
        e = cl.poles()
        zeta = -e.real / np.abs(e)
        assert zeta.min() >= 0.10 - 1e-9
        assert e.real.max() <= -0.05 + 1e-9


def test_one_controller_damps_six_plants():
    plants, wo, design, K0 = _design_set()
    # the start misses the region (unstable plant); labelled eigenvalue-search warm start,
    # then the LMI stages certify and lower gamma
    K, rep = fixed_order_synthesis(design, 1, 2, K0, _REGION, max_iter=5, warm_start=True)
    _check_with_python_control(plants, K, wo, _REGION)
    assert min(rep.min_damping) >= 0.10
    assert rep.warm_start_evaluations > 0
    assert len(rep.hinf) == 6 and max(rep.hinf) <= rep.gamma * 1.02


@pytest.mark.slow
def test_lmi_stages_alone_reach_region_and_lower_gamma():
    plants, wo, design, K0 = _design_set()
    K, rep = fixed_order_synthesis(design, 1, 2, K0, _REGION, max_iter=6, warm_start=False)
    assert rep.warm_start_evaluations == 0
    assert rep.slack_history[0] > 0.5  # the initial controller is far outside the region
    assert rep.iterations_region >= 1 and rep.slack_history[-1] <= -1e-3
    # region measure (an eigenvalue-based upper bound) decreases at every accepted step
    assert np.all(np.diff(rep.slack_history) < 0)
    _check_with_python_control(plants, K, wo, _REGION)
    g = np.array(rep.gamma_history)
    assert rep.iterations_performance >= 3 and np.all(np.diff(g) <= 1e-9 * g[:-1])
    assert g[-1] < 0.8 * g[0]
    # the bound holds for the norms recomputed here by slycot (ab13dd), not the report
    for p in design:
        T = closed_loop_performance(p, K, 1, 2)
        n = control.linfnorm(control.ss(T.A, T.B, T.C, T.D))[0]
        assert n <= rep.gamma * (1 + 1e-6)


def test_modal_basis_gives_normal_blocks():
    # companion form of (s + 1)(s^2 + 0.4 s + 4.04): poles -1, -0.2 +- 2j
    A = np.array([[0, 1, 0], [0, 0, 1], [-4.04, -4.44, -1.4]])
    T, cond, blocks = modal_basis(A)
    J = np.linalg.solve(T, A @ T)
    assert sorted(len(b) for b in blocks) == [1, 2]
    b2 = next(b for b in blocks if len(b) == 2)
    b1 = next(b for b in blocks if len(b) == 1)
    np.testing.assert_allclose(J[np.ix_(b2, b2)], [[-0.2, 2.0], [-2.0, -0.2]], atol=1e-9)
    np.testing.assert_allclose(J[b1[0], b1[0]], -1.0, atol=1e-9)
    off = J.copy()
    off[np.ix_(b2, b2)] = 0
    off[b1[0], b1[0]] = 0
    assert np.abs(off).max() < 1e-9 and np.isfinite(cond)


def test_one_region_per_plant_is_accepted_and_checked():
    from optim.fixed_order import _regions
    from optim.lmi import PoleRegion
    a, b = PoleRegion(zeta_min=0.1), PoleRegion(zeta_min=0.05)
    assert _regions(a, 3) == [a, a, a]
    assert _regions([a, b, a], 3) == [a, b, a]
    with pytest.raises(ValueError, match="one per plant"):
        _regions([a, b], 3)


def test_modal_basis_of_a_jordan_block_is_finite_and_nearly_normal():
    """Two equal lead-lag poles in series (uncontrollable when the remote signal is lost) make
    a defective eigenvalue: the basis must still be usable and P = I a certificate whose
    cone margin is close to the eigenvalue margin."""
    from optim.ico import region_measure
    A = np.zeros((4, 4))
    A[:2, :2] = [[-0.3, 2.0], [-2.0, -0.3]]
    A[2:, 2:] = [[-3.2, 0.0], [8.65, -3.2]]          # Jordan block at -3.2
    A[0, 3] = 0.5                                     # coupling to the oscillatory part
    T, cond, blocks = modal_basis(A)
    assert np.isfinite(cond) and cond < 1e4
    assert sorted(len(b) for b in blocks) == [2, 2]
    At = np.linalg.solve(T, A @ T)
    region = PoleRegion(zeta_min=0.1)
    lam = np.linalg.eigvals(A)
    # the cone LMI of a scalar pole sigma + j omega has eigenvalues 2 (sigma sin th +- |omega| cos th)
    th = np.arccos(0.1)
    exact = max(2 * (z.real * np.sin(th) + abs(z.imag) * np.cos(th)) for z in lam)
    m = region_measure(region, At, np.eye(4))
    assert m >= exact - 1e-9                           # a certificate never beats the eigenvalues
    assert m <= exact + 0.05 * abs(exact)              # and the cluster scaling keeps it tight


def test_unreachable_region_names_the_failed_family():
    """A 1.2 Hz mode at 5 % that no input reaches (b = 0 there) cannot be put at 10 %:
    the synthesis must say the pole-region stage failed and return no controller."""
    from optim.lmi import SynthesisError
    p = _plant(0.30, 0.04, False)
    B = p.B.copy()
    B[3, :] = 0.0                                 # the 1.2 Hz mode is now uncontrollable
    p = Plant(p.A, B, p.C, p.D, p.input_names, p.output_names)
    K0 = Controller(np.diag([-5.0, -5.0]), np.eye(2), np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(SynthesisError, match="pole-region LMI"):
        fixed_order_synthesis([p], 1, 2, K0, PoleRegion(zeta_min=0.10), performance=False,
                              max_iter_region=15)


def test_projected_region_steps_closed_form():
    from optim.fixed_order import projected_region_steps
    # measures 0.5, 0.3, 0.1: mean decrease 0.2 per step, 0.1 + 1e-3 left -> 0.505 steps
    assert projected_region_steps([0.5, 0.3, 0.1], 1e-3) == pytest.approx(0.101 / 0.2)
    # ieee50-thesis's stage 1 (design log): 0.233, 0.217, 0.197 -> 0.018 per step, 11 more
    assert projected_region_steps([0.23336, 0.21679, 0.19745], 1e-3) == pytest.approx(0.19845 / 0.017955)
    assert projected_region_steps([0.2, 0.2, 0.2], 1e-3) == math.inf        # no decrease
    assert projected_region_steps([0.2, 0.1], 1e-3) == 0.0                  # no rate yet
    assert projected_region_steps([0.2, 0.1, -0.01], 1e-3) == 0.0           # reached


@pytest.mark.slow
def test_stop_when_slow_stops_a_slow_region_stage_early():
    """The design set's region stage needs 56 steps (test above); at its first steps' rate it
    would need hundreds, so with ``stop_when_slow`` it stops after two, naming the forecast."""
    from optim.lmi import SynthesisError
    plants, wo, design, K0 = _design_set()
    with pytest.raises(SynthesisError, match=r"too slow: .* after 2 steps"):
        fixed_order_synthesis(design, 1, 2, K0, _REGION, max_iter=6, max_iter_region=100, stop_when_slow=True)
