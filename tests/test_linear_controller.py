"""Linear controller device: residuals equal A x + B (w - w0) and the clamped output."""
import numpy as np
import pytest

from modelgen.devices.linear_controller import linear_controller_model
from modelgen.system import device_functions


def test_residual_matches_state_space_and_clamp():
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 2))
    C, D = rng.normal(size=(1, 3)), rng.normal(size=(1, 2))
    w0 = np.array([0.5, -0.2])
    M = linear_controller_model("SDC", A, B, C, D, ["I63_66.I", "I44_45.I"], -0.1, 0.1, w0)
    f_res, _, _ = device_functions(M)
    x, w = rng.normal(size=3) * 0.01, w0 + rng.normal(size=2) * 0.01
    y = 0.05
    F, I = f_res(x, [y], w, np.zeros(0), np.zeros(0))
    F = np.asarray(F).ravel()
    np.testing.assert_allclose(F[:3], A @ x + B @ (w - w0), rtol=1e-12, atol=1e-15)
    out = (C @ x + D @ (w - w0)).item()
    assert F[3] == pytest.approx(np.clip(out, -0.1, 0.1) - y, abs=1e-14)
    F2, _ = f_res(x * 0 + 10.0, [0.0], w, np.zeros(0), np.zeros(0))   # saturated output
    assert abs(np.asarray(F2).ravel()[3]) == pytest.approx(0.1)


def test_bad_shape_named():
    with pytest.raises(ValueError, match="matrix B has shape"):
        linear_controller_model("K", np.eye(2), np.ones((3, 1)), np.ones((1, 2)), [[0.0]], ["a"])
