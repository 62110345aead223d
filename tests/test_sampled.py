"""The sampled-loop model (analysis.control.sampled) against closed forms and a brute-force recursion."""
from __future__ import annotations

import numpy as np
import pytest

from analysis.control.sampled import sampled_loop, zoh
from optim.controller import Controller
from optim.plant import Plant


def _scalar(a=-2.0, b=3.0):
    return Plant([[a]], [[b]], [[1.0]], [[0.0]], ["u"], ["y"])


def test_zoh_of_a_scalar_plant_is_the_closed_form():
    a, b, ts = -2.0, 3.0, 0.01
    phi, gam = zoh(_scalar(a, b), ts)
    assert phi[0, 0] == pytest.approx(np.exp(a * ts), rel=1e-14)
    assert gam[0, 0] == pytest.approx((np.exp(a * ts) - 1) / a * b, rel=1e-12)


@pytest.mark.parametrize("d,c", [(0, 0), (0, 1), (3, 0), (3, 2)])
def test_static_gain_loop_roots_are_those_of_the_characteristic_polynomial(d, c):
    """u_k = k y_{k-d-c}: z^(d+c) (z - phi) - gamma k = 0 (the remote path is the only input)."""
    a, b, ts, k = -2.0, 3.0, 0.01, -40.0
    phi, gam = np.exp(a * ts), (np.exp(a * ts) - 1) / a * b
    K = Controller(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[k]], ["y"], ["u"])
    loop = sampled_loop(_scalar(a, b), K, ["y"], ts=ts, delay_s=d * ts, compute_frames=c)
    poly = np.zeros(d + c + 2)
    poly[0], poly[1] = 1.0, -phi
    poly[-1] -= gam * k
    want = np.sort_complex(np.roots(poly))
    got = loop.eigenvalues()
    got = np.sort_complex(got[np.abs(got) > 1e-12]) if d + c else np.sort_complex(got)
    want = want[np.abs(want) > 1e-12] if d + c else want
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(want), atol=1e-10)


def test_loop_matches_a_frame_by_frame_recursion_with_a_dynamic_controller():
    """Two outputs (one remote, delayed), a first-order controller (Tustin), one hold frame:
    the loop matrix's response equals the step-by-step recursion that analysis.control.cosim runs."""
    import scipy.signal as ss
    rng = np.random.default_rng(3)
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    P = Plant(A, [[0.0], [1.0]], [[1.0, 0.0], [0.0, 1.0]], np.zeros((2, 1)), ["u"], ["yr", "yl"])
    K = Controller([[-5.0]], [[1.0, -2.0]], [[3.0]], [[0.2, -0.5]], ["yr", "yl"], ["u"])
    ts, d, c = 0.02, 4, 1
    loop = sampled_loop(P, K, ["yr"], ts=ts, delay_s=d * ts, compute_frames=c)
    phi, gam = zoh(P, ts)
    Ad, Bd, Cd, Dd, _ = ss.cont2discrete((K.A, K.B, K.C, K.D), ts, method="bilinear")
    x = rng.standard_normal(2)
    xi = np.zeros(1)
    buf = [0.0] * (d + 1)
    pending = [0.0] * c
    state = np.zeros(loop.A.shape[0])
    state[:2] = x
    for _ in range(60):
        y = P.C @ x
        buf.append(y[0])
        buf.pop(0)
        w = np.array([buf[0], y[1]])
        v = (Cd @ xi + Dd @ w)[0]
        xi = Ad @ xi + Bd @ w
        pending.append(v)
        u = pending.pop(0)
        x = phi @ x + gam[:, 0] * u
        state = loop.A @ state
        np.testing.assert_allclose(state[:2], x, atol=1e-10)


def test_noise_gain_of_a_static_gain_on_a_scalar_plant_is_the_closed_form():
    """v_k = k (y_k + n_k), y_{k+1} = phi y_k + gamma v_k: with r = phi + gamma k,
    var y = gamma^2 k^2 / (1 - r^2) and var v = k^2 (var y + 1)."""
    a, b, ts, k = -2.0, 3.0, 0.01, -5.0
    phi, gam = np.exp(a * ts), (np.exp(a * ts) - 1) / a * b
    K = Controller(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[k]], ["y"], ["u"])
    loop = sampled_loop(_scalar(a, b), K, [], ts=ts, delay_s=0.0, compute_frames=0)
    r = phi + gam * k
    var_y = gam ** 2 * k ** 2 / (1 - r * r)
    assert loop.noise_gain()["y"] == pytest.approx(np.sqrt(k * k * (var_y + 1)), rel=1e-10)
