"""Tests of analysis.estimation.estimator (and analysis.estimation.metrics).

References: a textbook linear Kalman filter written here (explicit inverse, (I-KH)P);
filterpy's ``ExtendedKalmanFilter`` (Joseph form) fed the Holt F and the offset g as a
control input; Holt's recursion written here from eqs. 3.3-3.5; hand-computed metric
values; the raw branch table for eq. 3.29.
"""
from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.estimation.estimator import (
    TrackingEstimator,
    ekf_step,
    holt_init,
    series_current_magnitude,
)
from analysis.estimation.metrics import mae, mae_k, mape, mape_k
from analysis.estimation.pmu import (
    BadDatum,
    MeasurementModel,
    PmuSet,
    UnobservableError,
    state_from_voltages,
    synthesize_measurements,
)

KUNDUR_PMUS = (10, 20, 3, 13, 120, 110)
IEEE50_PMUS = (1, 7, 13, 22, 25, 28, 29, 33, 36, 43, 44, 47, 51, 58, 59, 60, 61, 69, 76, 81, 84,
               85, 88, 96, 102, 105, 106, 111, 113, 114, 121, 126, 140, 142)
ALPHA, BETA = 0.8, 0.1


@pytest.fixture(scope="module")
def kundur(kundur2_case, kundur2_pf):
    """``(case, power-flow voltages, measurement model of six PMUs)`` of kundur2."""
    return kundur2_case, kundur2_pf.v, MeasurementModel(kundur2_case, PmuSet(KUNDUR_PMUS))


def swinging(v, n_steps, dt=0.01, amp=0.02):
    """A smooth trajectory around the power-flow voltages (inter-area-like swing)."""
    t = np.arange(n_steps)[:, None] * dt
    n = v.size
    phase = np.linspace(0, np.pi, n)[None, :]
    return v[None, :] * (1 + amp * np.sin(2 * np.pi * 0.6 * t + phase)) \
        * np.exp(1j * 5 * amp * np.sin(2 * np.pi * 0.6 * t - phase))


class LinearModel:
    """h(x) = A x: the interface ekf_step needs."""

    def __init__(self, A, v_channels):
        self.A = A
        self.n_measurements, self.n_states = A.shape
        self.v_channels = v_channels

    def h(self, x):
        return self.A @ x

    def H_dense(self, x):
        return self.A.copy()


def test_linear_model_equals_textbook_kalman_filter():
    rng = np.random.default_rng(0)
    n, m = 4, 6
    A = rng.standard_normal((m, n))
    model = LinearModel(A, np.zeros(m, bool))
    Q, R = 1e-3 * np.eye(n), 1e-2 * np.ones(m)
    x, P, mem = rng.standard_normal(n), np.eye(n), holt_init(np.zeros(n))
    xk, Pk, xt_prev, a_prev, b_prev = x.copy(), P.copy(), np.zeros(n), np.zeros(n), np.zeros(n)
    c = ALPHA * (1 + BETA)
    for _ in range(30):
        z = A @ rng.standard_normal(n) + 0.1 * rng.standard_normal(m)
        x, P, mem, _ = ekf_step(x, P, z, mem, model=model, alpha=ALPHA, beta=BETA, Q=Q, R=R)
        # textbook KF with x~ = F x + g
        g = (1 + BETA) * (1 - ALPHA) * xt_prev - BETA * a_prev + (1 - BETA) * b_prev
        a = ALPHA * xk + (1 - ALPHA) * xt_prev
        b_prev = BETA * (a - a_prev) + (1 - BETA) * b_prev
        a_prev = a
        xt = c * xk + g
        xt_prev = xt
        Pm = c * c * Pk + Q
        K = Pm @ A.T @ np.linalg.inv(A @ Pm @ A.T + np.diag(R))
        xk = xt + K @ (z - A @ xt)
        Pk = (np.eye(n) - K @ A) @ Pm
        np.testing.assert_allclose(x, xk, rtol=0, atol=1e-10)
        np.testing.assert_allclose(P, Pk, rtol=0, atol=1e-10)


@pytest.mark.parametrize("block_size", [None, 7])
def test_matches_filterpy_ekf_over_100_steps(kundur, block_size):
    case, v, model = kundur
    n, m = model.n_states, model.n_measurements
    z, _ = synthesize_measurements(model, swinging(v, 100), 1e-3, seed=4)
    x0 = state_from_voltages(v) + 0.01
    P0, Q, R = 1e-4, 1e-6, np.full(m, 1e-6)
    ours = TrackingEstimator(model, x0, alpha=ALPHA, beta=BETA, P0=P0, Q=Q, R=R,
                             block_size=block_size)
    fp = ExtendedKalmanFilter(dim_x=n, dim_z=m)
    fp.x, fp.P = x0[:, None].copy(), P0 * np.eye(n)
    fp.F, fp.B, fp.Q, fp.R = ALPHA * (1 + BETA) * np.eye(n), np.eye(n), Q * np.eye(n), np.diag(R)
    xt_prev, a_prev, b_prev = x0.copy(), x0.copy(), np.zeros(n)
    worst_x = worst_p = 0.0
    for k in range(100):
        x_hat = fp.x.ravel()
        g = (1 + BETA) * (1 - ALPHA) * xt_prev - BETA * a_prev + (1 - BETA) * b_prev   # (3.3)
        a = ALPHA * x_hat + (1 - ALPHA) * xt_prev                                      # (3.4)
        b_prev = BETA * (a - a_prev) + (1 - BETA) * b_prev                             # (3.5)
        a_prev = a
        fp.predict(u=g[:, None])
        xt_prev = fp.x.ravel().copy()
        fp.update(z[k][:, None], HJacobian=lambda s: model.H_dense(s.ravel()),
                  Hx=lambda s: model.h(s.ravel())[:, None])
        ours.step(z[k])
        worst_x = max(worst_x, np.abs(ours.x - fp.x.ravel()).max())
        worst_p = max(worst_p, np.abs(ours.P - fp.P).max() / np.abs(fp.P).max())
    assert worst_x < 1e-10
    assert worst_p < 1e-10


def test_class_agrees_with_pure_function_with_bad_data_and_drops(kundur):
    case, v, model = kundur
    m = model.n_measurements
    z, _ = synthesize_measurements(model, swinging(v, 60), 1e-3, seed=9,
                                   bad_data=(BadDatum("Ir@13-14", 30, 0.05), BadDatum("V@3", 45, 0.1),
                                             BadDatum("V@13", 45, 0.1)), dropped=(12,))
    z[40, [3, 17, 25]] = np.nan
    lmax = np.full(m, 4.0)
    x0 = state_from_voltages(v)
    kw = dict(alpha=ALPHA, beta=BETA, Q=1e-6 * np.eye(model.n_states), R=np.full(m, 1e-6),
              lambda_max=lmax, disturbance_variance=1e-3)
    est = TrackingEstimator(model, x0, P0=1e-6, block_size=9, **kw)
    x, P, mem = x0.copy(), 1e-6 * np.eye(model.n_states), holt_init(x0)
    for k in range(60):
        r1 = est.step(z[k])
        x, P, mem, r2 = ekf_step(x, P, z[k], mem, model=model, **kw)
        np.testing.assert_allclose(est.x, x, rtol=0, atol=1e-11)
        np.testing.assert_allclose(est.P, P, rtol=0, atol=1e-11 * np.abs(P).max())
        for name in ("flagged", "replaced", "dropped"):
            np.testing.assert_array_equal(getattr(r1, name), getattr(r2, name))
        np.testing.assert_allclose(r1.lam, r2.lam, rtol=1e-8, atol=1e-10)
        assert (r1.disturbance, r1.no_data) == (r2.disturbance, r2.no_data)
    # one more step, on the frame of 60 steps before (a jump the bad-data test must see): its
    # update written out as the textbook EKF with an explicit inverse (eqs. 3.16-3.24), from the
    # Holt prediction the step reports (the prediction itself: test_matches_filterpy_ekf_over_100_steps)
    n = model.n_states
    P_prev = est.P.copy()
    r = est.step(z[0])
    c = ALPHA * (1 + BETA)
    Pm = c * c * P_prev + 1e-6 * np.eye(n)                                  # (3.16)
    H = model.H_dense(r.x_tilde)
    nu = z[0] - model.h(r.x_tilde)                                          # (3.21)
    th = model.theta_channels
    nu[th] = np.angle(np.exp(1j * nu[th]))                                  # PMU angles are modulo 2 pi
    S = H @ Pm @ H.T + 1e-6 * np.eye(m)
    lam = nu / np.sqrt(np.diag(S))                                          # (3.22), (3.23)
    flagged = np.abs(lam) > 4.0                                             # (3.24)
    disturbance = np.count_nonzero(flagged & model.v_channels) >= 2
    if disturbance:                                                         # trust the measurements
        Pm = Pm + 1e-3 * np.eye(n)
        S = H @ Pm @ H.T + 1e-6 * np.eye(m)
    else:                                                                   # replaced by h_i(x~)
        nu[flagged] = 0.0
    K = Pm @ H.T @ np.linalg.inv(S)       # cond(S) ~ 1e8 here: good to ~ cond * eps ~ 2e-8 relative
    assert flagged.any()
    np.testing.assert_array_equal(r.flagged, flagged)
    assert r.disturbance == disturbance
    np.testing.assert_allclose(r.lam, lam, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(r.x_hat, r.x_tilde + K @ nu, rtol=0, atol=1e-8)
    np.testing.assert_allclose(est.P, (np.eye(n) - K @ H) @ Pm, rtol=0, atol=1e-8 * np.abs(Pm).max())


@settings(max_examples=8, deadline=None, derandomize=True)
@given(alpha=st.floats(0.05, 1.0), beta=st.floats(0.0, 1.0), log_q=st.floats(-9, -3),
       log_r=st.floats(-9, -3), log_p0=st.floats(-8, -1), block=st.sampled_from([None, 1, 5]),
       seed=st.integers(0, 2 ** 16))
def test_covariance_stays_symmetric_positive_definite(kundur, alpha, beta, log_q, log_r, log_p0,
                                                      block, seed):
    case, v, model = kundur
    z, _ = synthesize_measurements(model, swinging(v, 300), 10 ** (0.5 * log_r), seed=seed)
    est = TrackingEstimator(model, state_from_voltages(v), alpha=alpha, beta=beta,
                            P0=10 ** log_p0, Q=10 ** log_q, R=10 ** log_r, block_size=block)
    for k in range(300):
        est.step(z[k])
        assert np.array_equal(est.P, est.P.T)
        np.linalg.cholesky(est.P)                    # raises LinAlgError unless P > 0


@pytest.fixture(scope="module")
def ieee50_thesis_pmus(ieee50_case, ieee50_pf):
    """``(case, power-flow voltages, measurement model of the thesis's 34 PMUs)`` of ieee50."""
    return ieee50_case, ieee50_pf.v, MeasurementModel(ieee50_case, PmuSet(IEEE50_PMUS))


def test_ieee50_counts(ieee50_case):
    model = MeasurementModel(ieee50_case, PmuSet(IEEE50_PMUS))
    assert model.n_states == 290                     # 145 buses (thesis: 290 states)
    assert model.n_measurements == 2 * 34 + 2 * model.n_currents


@pytest.mark.slow
def test_ieee50_thesis_placement_is_observable(ieee50_thesis_pmus):
    case, v, model = ieee50_thesis_pmus
    assert model.check_observable(state_from_voltages(v)) == 290


def _bad_datum_runs(model, v, channel, n_steps, step):
    m, i = model.n_measurements, model.channel_index(channel)
    vt = np.tile(v, (n_steps, 1))
    clean, _ = synthesize_measurements(model, vt, 1e-3, seed=1)
    bad, _ = synthesize_measurements(model, vt, 1e-3, seed=1, bad_data=(BadDatum(channel, step, 0.01),))
    lmax = np.full(m, np.inf)
    lmax[i] = 2.0                                    # Section 3.4: lambda_max = 2 on this channel
    runs = {}
    for label, frames, lm in (("clean", clean, lmax), ("bdd", bad, lmax), ("off", bad, np.inf)):
        # Q = 1e-8: with the thesis's Q = 1e-6 I, H_i Q H_i^T alone gives rho = 0.0094 on
        # Ir@69-63 of our ieee50 data and the +0.01 datum has lambda = 1.1 < 2
        est = TrackingEstimator(model, state_from_voltages(v), alpha=ALPHA, beta=BETA, P0=1e-6,
                                Q=1e-8, R=1e-6, lambda_max=lm)
        runs[label] = est.run(frames)
    bdd = runs["bdd"]
    assert bdd.flagged[step, i] and bdd.replaced[step, i] and not bdd.disturbance[step]
    assert bdd.lam[step, i] > 2.0
    assert np.count_nonzero(bdd.flagged[step]) == 1
    err_replaced = np.abs(bdd.x_hat[step] - runs["clean"].x_hat[step]).max()
    err_kept = np.abs(runs["off"].x_hat[step] - runs["clean"].x_hat[step]).max()
    assert err_replaced < 0.2 * err_kept


def test_bad_datum_on_current_channel_is_flagged_and_replaced(kundur):
    case, v, model = kundur
    _bad_datum_runs(model, v, "Ir@3-101#1", 40, 25)        # a line, x = 0.11 pu


@pytest.mark.slow
def test_bad_datum_on_ieee50_channel_69_63(ieee50_thesis_pmus):
    case, v, model = ieee50_thesis_pmus
    _bad_datum_runs(model, v, "Ir@69-63", 40, 25)


def test_large_disturbance_trusts_measurements(kundur):
    case, v, model = kundur
    vt = np.tile(v, (40, 1))
    vt[20:] *= 0.93 * np.exp(-0.05j)                 # a sudden voltage dip and angle jump
    z, _ = synthesize_measurements(model, vt, 1e-3, seed=3,
                                   bad_data=(BadDatum("V@13", 10, 0.05),))
    kw = dict(alpha=ALPHA, beta=BETA, P0=1e-6, Q=1e-6, R=1e-6, lambda_max=6.0)
    out = TrackingEstimator(model, state_from_voltages(v), disturbance_count=2, **kw).run(z)
    i = model.channel_index("V@13")
    assert out.flagged[10, i] and out.replaced[10, i] and not out.disturbance[10]
    assert out.disturbance[20]
    assert np.count_nonzero(out.flagged[20] & model.v_channels) >= 2
    assert not out.replaced[20].any()
    v_new = np.abs(vt[20])
    err = lambda o: np.abs(o.x_hat[20, 13:] - v_new).max()                        # noqa: E731
    # without the disturbance rule every flagged channel is replaced by its prediction
    no_rule = TrackingEstimator(model, state_from_voltages(v), disturbance_count=10 ** 6, **kw).run(z)
    assert no_rule.replaced[20].sum() == no_rule.flagged[20].sum() > 2
    assert err(out) < 0.7 * err(no_rule)
    # with the prediction de-weighted the estimate jumps to the new voltages at once
    trust = TrackingEstimator(model, state_from_voltages(v), disturbance_count=2,
                              disturbance_variance=1e-2, **kw).run(z)
    assert err(trust) < 0.005


def test_nan_frame_wrong_width_and_unobservable(kundur):
    case, v, model = kundur
    x0 = state_from_voltages(v)
    est = TrackingEstimator(model, x0, alpha=ALPHA, beta=BETA, P0=1e-4, Q=1e-6, R=1e-6)
    P_before = est.P.copy()
    res = est.step(np.full(model.n_measurements, np.nan))
    assert res.no_data and res.dropped.all() and np.array_equal(res.x_hat, res.x_tilde)
    c = ALPHA * (1 + BETA)
    np.testing.assert_allclose(est.P, c * c * P_before + 1e-6 * np.eye(26), rtol=0, atol=1e-18)
    with pytest.raises(ValueError, match=f"width 5, expected {model.n_measurements} channels"):
        est.step(np.zeros(5))
    z = np.zeros(model.n_measurements)
    z[3] = np.inf
    with pytest.raises(ValueError, match=r"channel\(s\) \[3\] are infinite"):
        est.step(z)
    with pytest.raises(UnobservableError, match="unobservable bus"):
        TrackingEstimator(MeasurementModel(case, PmuSet((10,))), x0, alpha=ALPHA, beta=BETA,
                          P0=1e-4, Q=1e-6, R=1e-6)
    with pytest.raises(ValueError, match="alpha = 1.5"):
        TrackingEstimator(model, x0, alpha=1.5, beta=BETA, P0=1e-4, Q=1e-6, R=1e-6)


def test_fast_mode_refreshes_and_tracks(kundur):
    case, v, model = kundur
    traj = swinging(v, 200, amp=0.005)
    z, _ = synthesize_measurements(model, traj, 1e-3, seed=5)
    z[150, 4] = np.nan
    kw = dict(alpha=ALPHA, beta=BETA, P0=1e-6, Q=1e-6, R=1e-6, lambda_max=8.0)
    exact = TrackingEstimator(model, state_from_voltages(v), **kw).run(z)
    fast = TrackingEstimator(model, state_from_voltages(v), fast=True, refresh_every=25,
                             jacobian_tol=None, **kw).run(z)
    refreshed = np.flatnonzero(fast.refreshed)
    assert refreshed.tolist() == [0, 25, 50, 75, 100, 125, 150, 151, 176]
    x_true = state_from_voltages(traj)
    e_exact = mae(x_true[:, :13], exact.x_hat[:, :13]), mape(x_true[:, 13:], exact.x_hat[:, 13:])
    e_fast = mae(x_true[:, :13], fast.x_hat[:, :13]), mape(x_true[:, 13:], fast.x_hat[:, 13:])
    assert e_fast[0] < 1.5 * e_exact[0] and e_fast[1] < 1.5 * e_exact[1]
    # refresh when H drifts: a tight tolerance forces refreshes between the periodic ones
    drift = TrackingEstimator(model, state_from_voltages(v), fast=True, refresh_every=10 ** 6,
                              jacobian_tol=1e-4, jacobian_check_every=1, **kw).run(z)
    assert drift.refreshed.sum() > 10


def test_fast_mode_refreshes_on_disturbance(kundur):
    case, v, model = kundur
    vt = np.tile(v, (30, 1))
    vt[15:] *= 0.93
    z, _ = synthesize_measurements(model, vt, 1e-3, seed=2)
    out = TrackingEstimator(model, state_from_voltages(v), alpha=ALPHA, beta=BETA, P0=1e-6, Q=1e-6,
                            R=1e-6, lambda_max=6.0, fast=True, refresh_every=1000).run(z)
    assert out.refreshed[15] and out.disturbance[15]
    assert not out.refreshed[1:15].any()


def test_control_signals(kundur):
    case, v, model = kundur
    x = state_from_voltages(v)
    pos = case.bus_index()
    # branch 1-10 has no charging and no tap: eq. 3.29 equals the PMU current channel
    i_129 = series_current_magnitude(model, x, 1, 10)
    assert i_129 == pytest.approx(abs((v[pos[1]] - v[pos[10]]) / 0.0167j), rel=1e-13)
    full = MeasurementModel(case, PmuSet((10,)))
    h = full.h(x)
    ch = full.channel_index("Ir@10-1")
    assert i_129 == pytest.approx(abs(complex(h[ch], h[ch + full.n_currents])), rel=1e-12)
    xs = np.stack([x, x])
    assert series_current_magnitude(model, xs, 10, 1).shape == (2,)
    with pytest.raises(ValueError, match="has 2 in-service branches between buses 3 and 101"):
        series_current_magnitude(model, x, 3, 101)


def test_metrics_closed_form():
    v = np.array([[1.0, 0.5], [2.0, 1.0]])
    v_hat = np.array([[1.1, 0.5], [2.0, 0.9]])
    np.testing.assert_allclose(mape_k(v, v_hat), [5.0, 5.0])          # (10% + 0)/2, (0 + 10%)/2
    assert mape(v, v_hat) == pytest.approx(5.0)
    th = np.array([[0.0, 0.2], [0.1, -0.1]])
    th_hat = np.array([[0.1, 0.2], [0.1, 0.3]])
    np.testing.assert_allclose(mae_k(th, th_hat), [0.05, 0.2])
    assert mae(th, th_hat) == pytest.approx(0.125)
    with pytest.raises(ValueError, match="shape"):
        mape(v, v_hat[:1])
    with pytest.raises(ValueError, match="0 pu"):
        mape_k(np.zeros((1, 2)), np.zeros((1, 2)))


def test_estimate_leaves_the_mirrored_phasor(kundur2_op):
    """A state on the mirror branch (V < 0, theta - pi) returns to the physical one.

    The branch currents are identical at the mirror, so without the V > 0 rule the
    EKF stays there (seen after the bolted fault at bus 7 of ieee50).
    """
    from analysis.estimation.estimator import TrackingEstimator, holt_init, physical_branch
    from analysis.estimation.pmu import MeasurementModel, PmuSet, state_from_voltages
    op = kundur2_op
    case = op.case
    nb = case.buses.rows
    buses = [int(b) for b in case.buses["number"]]
    model = MeasurementModel(case, PmuSet(tuple(buses)))
    x0 = state_from_voltages(op.power_flow.v[None])[0]
    i = 2
    xm = x0.copy()
    xm[nb + i] *= -1
    xm[i] -= np.pi
    assert np.allclose(model.h(xm)[~model.v_channels & ~model.theta_channels],
                       model.h(x0)[~model.v_channels & ~model.theta_channels])
    x_flip, _ = physical_branch(xm, holt_init(xm), nb)
    assert np.allclose(np.exp(1j * x_flip[i]) * x_flip[nb + i], np.exp(1j * x0[i]) * x0[nb + i])
    est = TrackingEstimator(model, xm, alpha=0.8, beta=0.1, P0=1e-6, Q=1e-6, R=1e-6)
    z = model.h(x0)
    for _ in range(80):
        r = est.step(z)
    assert abs(r.x_hat[nb + i] - x0[nb + i]) < 1e-3
    assert abs(np.angle(np.exp(1j * (r.x_hat[i] - x0[i])))) < 1e-3


def test_angle_innovations_wrap():
    from analysis.estimation.estimator import wrap_angle_innovations
    nu = np.array([2 * np.pi - 0.1, -2 * np.pi + 0.2, 0.5])
    out = wrap_angle_innovations(nu.copy(), np.array([True, True, False]))
    assert np.allclose(out, [-0.1, 0.2, 0.5])


def test_mae_compares_angles_modulo_two_pi():
    from analysis.estimation.metrics import mae_k
    true = np.array([[np.pi - 0.01, 0.5]])
    est = np.array([[-np.pi + 0.01, 0.4]])          # the same phasor angle as pi + 0.01
    assert mae_k(true, est)[0] == pytest.approx((0.02 + 0.1) / 2)
