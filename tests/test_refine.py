"""optim.refine: the eigenvalue-sensitivity refinement of a fixed-order controller on full plants."""
import numpy as np
import pytest

from optim.controller import Controller, closed_loop
from optim.plant import Plant, series
from optim.refine import ModeTargets, pad_controller, penalty, refine_controller


def _oscillator(f_hz, zeta, gain=1.0):
    w = 2 * np.pi * f_hz
    return Plant(np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]]), np.array([[0.0], [gain]]),
                 np.array([[0.0, 1.0]]), np.zeros((1, 1)))


def _plant(seed=0):
    """A strictly proper 1-input 2-output plant: two lightly damped modes seen by both outputs
    behind a first-order actuator lag."""
    rng = np.random.default_rng(seed)
    modes = [_oscillator(0.3, 0.02), _oscillator(1.1, 0.03)]
    A = np.block([[modes[0].A, np.zeros((2, 2))], [np.zeros((2, 2)), modes[1].A]])
    B = np.vstack([modes[0].B, modes[1].B])
    C = rng.standard_normal((2, 4))
    lag = Plant(np.array([[-20.0]]), np.array([[20.0]]), np.array([[1.0]]), np.zeros((1, 1)))
    return series(lag, Plant(A, B, C, np.zeros((2, 1))))


def _damping(lam):
    lam = lam[np.abs(lam) > 1e-9]
    return -lam.real / np.abs(lam)


def test_gradient_matches_finite_differences():
    P = _plant()
    rng = np.random.default_rng(3)
    K = Controller(np.diag([-2.0, -5.0]), 0.3 * rng.standard_normal((2, 2)), 0.3 * rng.standard_normal((1, 2)),
                   0.1 * rng.standard_normal((1, 2)))
    targets = [ModeTargets(0.3, (0.1, 2.0))]
    f0, G, _ = penalty([P], K, targets)
    assert f0 > 0
    T = np.block([[K.D, K.C], [K.B, K.A]])
    h = 1e-7
    for i, j in [(0, 0), (0, 1), (0, 2), (1, 0), (2, 3), (1, 2)]:
        Tp = T.copy()
        Tp[i, j] += h
        Kp = Controller(Tp[1:, 2:], Tp[1:, :2], Tp[:1, 2:], Tp[:1, :2])
        fd = (penalty([P], Kp, targets)[0] - f0) / h
        assert fd == pytest.approx(G[i, j], rel=1e-4, abs=1e-8)


def test_refinement_meets_targets_checked_independently():
    P = _plant()
    P_lost = Plant(P.A, P.B, P.C * np.array([[0.0], [1.0]]), P.D)     # first measurement lost
    K0 = pad_controller(Controller(np.array([[-5.0]]), np.array([[0.0, 0.0]]), np.array([[0.0]]),
                                   np.zeros((1, 2))), 2)
    targets = [ModeTargets(0.15, (0.1, 2.0)), ModeTargets(0.08, (0.1, 2.0))]
    r = refine_controller([P, P_lost], K0, targets, max_iter=300)
    assert r.penalty < r.penalty_start
    assert r.met, r.worst
    for Pk, t in zip([P, P_lost], targets):
        lam = closed_loop(Pk, r.controller)[1]          # the optim closed loop, not the embedding
        assert lam.real.max() < 0
        osc = lam[(lam.imag / (2 * np.pi) >= 0.1) & (lam.imag / (2 * np.pi) <= 2.0)]
        assert _damping(osc).min() >= t.zeta - 1e-9


def test_an_unreachable_mode_costs_nothing_and_stays():
    """A mode the loop cannot see (zero output row) below the target: outside the band it may
    not lose more than ``harm``; it stays where it is and the targets count as met."""
    P = _plant()
    blind = _oscillator(2.0, 0.01)
    n = P.n_states
    A = np.block([[P.A, np.zeros((n, 2))], [np.zeros((2, n)), blind.A]])
    Pb = Plant(A, np.vstack([P.B, blind.B]), np.hstack([P.C, np.zeros((2, 2))]), P.D)   # one input drives both
    K0 = pad_controller(Controller(np.array([[-5.0]]), np.zeros((1, 2)), np.zeros((1, 1)), np.zeros((1, 2))), 2)
    r = refine_controller([Pb], K0, [ModeTargets(0.15, (0.1, 1.5))], max_iter=300)
    assert r.met
    lam = closed_loop(Pb, r.controller)[1]
    near = lam[np.argmin(np.abs(lam - np.linalg.eigvals(blind.A)[0]))]
    assert near == pytest.approx(np.linalg.eigvals(blind.A)[0], abs=1e-9) or \
        near == pytest.approx(np.linalg.eigvals(blind.A)[1], abs=1e-9)


def test_bad_input():
    P = _plant()
    K = pad_controller(Controller(np.array([[-5.0]]), np.zeros((1, 2)), np.zeros((1, 1)), np.zeros((1, 2))), 2)
    with pytest.raises(ValueError, match="strictly proper"):
        refine_controller([Plant(P.A, P.B, P.C, np.ones((2, 1)))], K, [ModeTargets(0.1, (0.1, 2.0))])
    with pytest.raises(ValueError, match="targets"):
        refine_controller([P], K, [])
    with pytest.raises(ValueError, match="zeta"):
        ModeTargets(1.5, (0.1, 2.0))
    with pytest.raises(ValueError, match="band"):
        ModeTargets(0.1, (2.0, 0.1))
    with pytest.raises(ValueError, match="order"):
        pad_controller(K, 1)


def test_effort_term_gradient_and_closed_form():
    """The frequency-weighted effort term: a static gain through no filter is its closed form
    rho * mean_f sum_j (d_j s_j)^2, and the gradient of a dynamic controller through the roll-off
    and washout matches finite differences."""
    from optim.plant import lowpass, washout
    from optim.refine import EffortWeight, effort
    K = Controller(np.array([[-3.0]]), np.zeros((1, 2)), np.zeros((1, 1)), np.array([[0.5, -2.0]]))
    w = EffortWeight((0.7, 1.0, 3.0), (2.0, 0.5), 0.1)
    assert effort(K, w, grad=False)[0] == pytest.approx(0.1 * ((0.5 * 2.0) ** 2 + (2.0 * 0.5) ** 2))
    rng = np.random.default_rng(0)
    K = Controller(np.diag([-2.0, -5.0]) + 0.3 * rng.standard_normal((2, 2)), rng.standard_normal((2, 2)),
                   rng.standard_normal((1, 2)), rng.standard_normal((1, 2)))
    w = EffortWeight(tuple(np.geomspace(0.7, 5, 12)), (1.0, 2.0), 0.5, series(lowpass(3.0), washout(3.0)))
    f0, G = effort(K, w)
    T = np.block([[K.D, K.C], [K.B, K.A]])
    h = 1e-7
    for i in range(T.shape[0]):
        for j in range(T.shape[1]):
            Tp = T.copy()
            Tp[i, j] += h
            fd = (effort(Controller(Tp[1:, 2:], Tp[1:, :2], Tp[:1, 2:], Tp[:1, :2]), w, grad=False)[0] - f0) / h
            assert fd == pytest.approx(G[i, j], rel=1e-4, abs=1e-7)
