"""The fixed blocks and the option checks of ``docs/studies/thesis_vsup_filters.py`` (docs/design.md sec. 6).

The study's numbers come from long refinements and co-simulations (minutes); here only what they
rest on: the Butterworth block against its closed form, the notch's unit gain away from its
frequency, and a bad ``--band2`` refused by name before anything runs.
"""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from optim.plant import frequency_response

_STUDY = Path(__file__).resolve().parents[1] / "docs" / "studies" / "thesis_vsup_filters.py"


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("_thesis_vsup_filters", _STUDY)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("order", [2, 4])
def test_butterworth_block_has_the_butterworth_magnitude(study, order):
    fc = 0.45
    f = np.array([0.01, 0.26, 0.45, 1.0, 2.0])
    h = np.abs(frequency_response(study.butterworth(fc, order), f))[:, 0, 0]
    # |H(j w)|^2 = 1 / (1 + (w/wc)^(2N)), Butterworth's closed form
    np.testing.assert_allclose(h, 1 / np.sqrt(1 + (f / fc) ** (2 * order)), rtol=1e-9)
    assert study.butterworth(fc, order).A.shape == (order, order)


def test_notch_is_unit_gain_away_from_its_frequency_and_deep_at_it(study):
    h = np.abs(frequency_response(study.notch(0.96), [0.01, 0.96, 30.0]))[:, 0, 0]
    assert h[0] == pytest.approx(1.0, abs=1e-3) and h[2] == pytest.approx(1.0, abs=2e-2)
    assert h[1] == pytest.approx(0.05 / 0.5, rel=1e-6)      # zeta_zero / zeta_pole at the centre


@pytest.mark.parametrize("bad", ["0.85,1.05", "1.05,0.85,0.1", "0.85,1.05,1.5", "a,b,c"])
def test_a_bad_second_band_is_refused_before_anything_runs(study, bad, capsys):
    with pytest.raises(SystemExit) as exc:
        study.main(["--band2", bad])
    assert exc.value.code == 2
    assert "--band2" in capsys.readouterr().err


def test_window_spectrum_finds_a_sinusoid(study):
    t = np.arange(0, 20, 0.01)
    x = 0.03 * math.sqrt(2) * np.sin(2 * math.pi * 0.41 * t) * (t >= 15)
    peaks, rms = study._window_spectrum(t, x, 15.0)
    assert abs(peaks[0] - 0.41) <= 0.2 + 1e-9          # 5 s window: 0.2 Hz bins
    assert rms == pytest.approx(0.03, rel=0.05)
