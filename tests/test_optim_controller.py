"""Controller JSON round trip, closed loop against python-control, damping table."""

import json

import numpy as np
import pytest

control = pytest.importorskip("control")

from optim.controller import Controller, closed_loop, damping_table
from optim.plant import Plant


def test_json_round_trip_and_tamper_check(tmp_path):
    K = Controller([[-1.0, 2.0], [0.0, -3.0]], [[1.0, 0.0], [0.5, 1.0]], [[1.0, -1.0]],
                   [[0.1, 0.0]], ["y_remote", "y_local"], ["V_sup"], "test")
    path = tmp_path / "k.json"
    K.to_json(path)
    K2 = Controller.from_json(path)
    np.testing.assert_array_equal(K2.A, K.A)
    assert K2.input_names == ("y_remote", "y_local") and K2.notes == "test"
    doc = json.loads(path.read_text())
    doc["A"][0][0] = -2.0
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="frequency response does not match"):
        Controller.from_json(path)


def test_closed_loop_matches_python_control_feedback():
    rng = np.random.default_rng(4)
    G = Plant(-np.eye(4) + 0.5 * rng.standard_normal((4, 4)), rng.standard_normal((4, 1)),
              rng.standard_normal((2, 4)), np.zeros((2, 1)))
    K = Controller(np.diag([-2.0, -5.0]), rng.standard_normal((2, 2)), rng.standard_normal((1, 2)),
                   rng.standard_normal((1, 2)))
    _, eigs = closed_loop(G, K)
    cl = control.feedback(control.ss(G.A, G.B, G.C, G.D), control.ss(K.A, K.B, K.C, K.D), sign=+1)
    np.testing.assert_allclose(np.sort_complex(eigs), np.sort_complex(cl.poles()), rtol=1e-9)


def test_damping_table_closed_form():
    zeta, wn = 0.1, 2.0
    lam = -zeta * wn + 1j * wn * np.sqrt(1 - zeta ** 2)
    t = damping_table([lam, lam.conjugate(), -3.0])
    assert t["damping"].tolist() == pytest.approx([0.1, 1.0])
    assert t["freq_hz"][0] == pytest.approx(wn * np.sqrt(1 - zeta ** 2) / (2 * np.pi))


def test_reduce_keeps_unstable_pole_and_bounds_error():
    rng = np.random.default_rng(0)
    A = np.diag([0.2, -1.0, -2.0, -50.0, -60.0])
    K = Controller(A, rng.standard_normal((5, 1)), rng.standard_normal((1, 5)), [[0.0]])
    Kr, res = K.reduce(3)
    assert Kr.order == 3
    assert np.min(np.abs(np.linalg.eigvals(Kr.A) - 0.2)) < 1e-10
    assert res.hinf_error <= res.error_bound
