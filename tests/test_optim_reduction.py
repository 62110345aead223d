"""Reduction and H-inf norm against python-control/slycot and the Hankel bound."""

import numpy as np
import pytest

control = pytest.importorskip("control")

from optim.norms import hinf_norm
from optim.plant import Plant, frequency_response
from optim.reduction import balanced_reduction, hankel_singular_values, modal_reduction


def _rss(n, p, m, seed):
    np.random.seed(seed)
    s = control.rss(n, p, m, strictly_proper=False)
    return s, Plant(s.A, s.B, s.C, s.D)


@pytest.mark.parametrize("seed", [0, 3])
def test_hinf_norm_matches_slycot_ab13dd(seed):
    s, p = _rss(60, 2, 3, seed)
    ref = control.linfnorm(s)[0]
    assert hinf_norm(p)[0] == pytest.approx(ref, rel=1e-5)


def test_balanced_truncation_bound_and_balred():
    s, p = _rss(60, 2, 3, 0)
    r = balanced_reduction(p, 20)
    hsv_ref = control.hsvd(s).real
    np.testing.assert_allclose(r.hsv, hsv_ref, rtol=1e-6, atol=1e-6 * hsv_ref[0])
    # Glover/Enns: sigma_{r+1} <= ||G - Gr|| <= 2 sum_{k>r} sigma_k
    assert r.hsv[20] * (1 - 1e-6) <= r.hinf_error <= r.error_bound
    ref = control.linfnorm(s - control.balred(s, 20))[0]
    assert r.hinf_error == pytest.approx(ref, rel=1e-4)
    rdc = balanced_reduction(p, 20, match_dc=True)
    assert rdc.hinf_error <= rdc.error_bound
    np.testing.assert_allclose(rdc.plant.dc_gain(), p.dc_gain(), rtol=1e-7, atol=1e-9)


def test_unstable_and_lightly_damped_modes_kept_exactly():
    s, p = _rss(40, 1, 2, 5)
    # add an unstable oscillatory pair (0.3 Hz, +0.05 1/s) and a lightly damped pair
    w, w2 = 2 * np.pi * 0.3, 2 * np.pi * 0.8
    A = np.zeros((44, 44))
    A[:40, :40] = p.A
    A[40:42, 40:42] = [[0.05, w], [-w, 0.05]]
    A[42:44, 42:44] = [[-0.05, w2], [-w2, -0.05]]
    rng = np.random.default_rng(2)
    B = np.vstack([p.B, rng.standard_normal((4, 2))])
    C = np.hstack([p.C, rng.standard_normal((1, 4))])
    q = Plant(A, B, C, p.D)
    r = balanced_reduction(q, 12, keep_damping_below=0.02)
    assert r.n_kept_exact == 4
    poles = r.plant.poles()
    for lam in (0.05 + 1j * w, -0.05 + 1j * w2):
        assert np.min(np.abs(poles - lam)) < 1e-9
    # error of the total system, measured independently on a grid
    f = np.geomspace(0.01, 10, 300)
    err = np.abs(frequency_response(q, f) - frequency_response(r.plant, f)).max()
    assert err <= r.error_bound
    with pytest.raises(ValueError, match="kept exactly"):
        balanced_reduction(q, 3, keep_damping_below=0.02)


def test_modal_reduction_keeps_band_modes_with_dc_correction():
    # two modes in band (0.3, 1.1 Hz) and fast real modes outside
    w1, w2 = 2 * np.pi * 0.3, 2 * np.pi * 1.1
    A = np.zeros((6, 6))
    A[0:2, 0:2] = [[-0.1, w1], [-w1, -0.1]]
    A[2:4, 2:4] = [[-0.3, w2], [-w2, -0.3]]
    A[4, 4], A[5, 5] = -50.0, -80.0
    B = np.array([[1.0], [0.5], [0.3], [1.0], [20.0], [40.0]])
    C = np.array([[1.0, 0.0, 1.0, 0.0, 1.0, 1.0]])
    p = Plant(A, B, C, [[0.0]])
    r = modal_reduction(p, (0.1, 2.0), dc_correction=True)
    assert r.plant.n_states == 4
    # discarded part 20/(s+50) + 40/(s+80): static correction 0.9, closed form
    assert r.plant.D[0, 0] == pytest.approx(20 / 50 + 40 / 80)
    np.testing.assert_allclose(r.plant.dc_gain(), p.dc_gain(), rtol=1e-12)
    # remaining error |20/(jw+50) + 40/(jw+80) - 0.9| at 2 Hz bounds the band error
    s = 2j * np.pi * 2.0
    assert r.band_error == pytest.approx(abs(20 / (s + 50) + 40 / (s + 80) - 0.9), rel=1e-6)


def test_hsv_requires_stable():
    with pytest.raises(ValueError, match="not stable"):
        hankel_singular_values(Plant([[1.0]], [[1.0]], [[1.0]], [[0.0]]))
