"""Plant container, Pade delay, series and frequency response against python-control."""

import numpy as np
import pytest

control = pytest.importorskip("control")

from optim.plant import Plant, frequency_response, pade, select, series, washout, zero_channels


def test_shape_error_names_matrix():
    with pytest.raises(ValueError, match=r"matrix B has shape \(3, 1\), expected \(2, 1\)"):
        Plant(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match=r"matrix D has shape"):
        Plant(np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="input_names"):
        Plant(np.eye(2), np.ones((2, 1)), np.ones((1, 2)), [[0.0]], input_names=["a", "b"])


def test_pade_matches_python_control_and_delay_phase():
    p = pade(0.1, 2)
    num, den = control.pade(0.1, 2)
    f = np.array([0.05, 0.3, 1.0, 3.0])
    G = frequency_response(p, f)[:, 0, 0]
    Gc = np.array([np.polyval(num, 2j * np.pi * x) / np.polyval(den, 2j * np.pi * x) for x in f])
    np.testing.assert_allclose(G, Gc, rtol=1e-12)
    np.testing.assert_allclose(np.abs(G), 1.0, rtol=1e-12)  # all-pass
    # phase error of a 2nd-order Pade at w T = 0.188 rad is O((wT)^5)
    np.testing.assert_allclose(np.angle(G[1]), -2 * np.pi * 0.3 * 0.1, atol=1e-5)
    with pytest.raises(ValueError, match="delay_s"):
        pade(-1.0)


def test_series_and_response_match_python_control():
    rng = np.random.default_rng(1)
    A = -np.eye(3) + 0.3 * rng.standard_normal((3, 3))
    p1 = Plant(A, rng.standard_normal((3, 2)), rng.standard_normal((2, 3)), rng.standard_normal((2, 2)))
    p2 = washout(5.0)
    p2 = Plant(np.diag([-1.0, -2.0]), rng.standard_normal((2, 2)), rng.standard_normal((1, 2)),
               rng.standard_normal((1, 2)))
    s = series(p1, p2)
    c = control.series(control.ss(p1.A, p1.B, p1.C, p1.D), control.ss(p2.A, p2.B, p2.C, p2.D))
    f = np.geomspace(0.01, 10, 7)
    ref = np.moveaxis(c.frequency_response(2 * np.pi * f).response, -1, 0).reshape(7, 1, 2)
    np.testing.assert_allclose(frequency_response(s, f), ref, rtol=1e-10)


def test_washout_closed_form_and_zeroing():
    w = washout(10.0)
    f = 0.2
    s = 2j * np.pi * f
    np.testing.assert_allclose(frequency_response(w, [f])[0, 0, 0], s * 10 / (1 + s * 10))
    p = Plant(-np.eye(2), np.ones((2, 2)), np.eye(2), np.zeros((2, 2)), output_names=["r", "l"])
    z = zero_channels(p, outputs=["r"])
    assert np.all(z.C[0] == 0) and np.all(z.C[1] == p.C[1])
    assert select(p, outputs=["l"]).C.shape == (1, 2)
