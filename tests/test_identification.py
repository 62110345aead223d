"""Matrix pencil identification on synthetic signals with known poles (closed form)."""
import numpy as np
import pytest

from analysis.smallsignal.identification import dominant_mode, matrix_pencil


def _signal(t, modes, noise, seed=0):
    y = np.zeros_like(t)
    for f, zeta, amp, phase in modes:
        w = 2 * np.pi * f
        sigma = -zeta * w / np.sqrt(1 - zeta ** 2)          # lambda = sigma + j w, zeta = -sigma/|lambda|
        y += amp * np.exp(sigma * t) * np.cos(w * t + phase)
    return y + noise * np.random.default_rng(seed).standard_normal(len(t))


def test_two_damped_sinusoids_with_noise():
    t = np.arange(0, 20, 0.05)
    truth = [(0.28, 0.15, 1.0, 0.3), (0.64, 0.064, 0.4, -1.0)]
    y = _signal(t, truth, noise=0.005)
    modes = [m for m in matrix_pencil(y, 0.05, 12) if m.eigenvalue.imag > 0]
    for f, zeta, _, _ in truth:
        best = min(modes, key=lambda m: abs(m.freq_hz - f))
        assert best.freq_hz == pytest.approx(f, rel=0.01)
        assert best.damping == pytest.approx(zeta, rel=0.01)


def test_dominant_mode_noise_free_exact():
    t = np.arange(0, 10, 0.01)
    y = 2.0 + _signal(t, [(1.1, 0.05, 1.0, 0.0)], noise=0.0)
    m = dominant_mode(y, 0.01, order=3)
    assert m.freq_hz == pytest.approx(1.1, rel=1e-8)
    assert m.damping == pytest.approx(0.05, rel=1e-6)


def test_bad_input():
    with pytest.raises(ValueError, match="ts = 0"):
        matrix_pencil(np.ones(30), 0.0, 2)
    with pytest.raises(ValueError, match="order"):
        matrix_pencil(np.ones(9), 0.1, 5)
    with pytest.raises(ArithmeticError, match="no oscillatory mode"):
        dominant_mode(np.exp(-np.arange(100) * 0.1), 0.1, order=2, detrend=False)
