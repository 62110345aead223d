"""Multi-plant fixed-order design: one controller damps all plants (checked by eigenvalues)."""

import numpy as np
import pytest

control = pytest.importorskip("control")

from optim.controller import Controller
from optim.fixed_order import fixed_order_synthesis, with_output_filter
from optim.lmi import PoleRegion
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


def test_one_controller_damps_six_plants():
    ops = [(0.30, 0.04), (0.28, 0.01), (0.26, -0.03)]  # one unstable operating point
    plants = [_plant(f, z, lost) for f, z in ops for lost in (False, True)]
    wo = washout(5.0)
    design = [with_output_filter(p, wo, 1) for p in plants]
    K0 = Controller(np.diag([-5.0, -5.0]), np.eye(2), np.zeros((1, 2)), np.zeros((1, 2)))
    region = PoleRegion(zeta_min=0.10, alpha=0.05)
    K, rep = fixed_order_synthesis(design, 1, 2, K0, region, max_iter=5)
    # independent check: controller with its washout, on the ORIGINAL plants,
    # loop closed by python-control
    Kfull = series(K.as_plant(), wo)
    for p in plants:
        G = control.ss(p.A, p.B[:, 1:], p.C[2:], p.D[2:, 1:])
        cl = control.feedback(G, control.ss(Kfull.A, Kfull.B, Kfull.C, Kfull.D), sign=+1)
        e = cl.poles()
        zeta = -e.real / np.abs(e)
        assert zeta.min() >= 0.10 - 1e-9
        assert e.real.max() <= -0.05 + 1e-9
    assert min(rep.min_damping) >= 0.10
    assert len(rep.hinf) == 6 and max(rep.hinf) <= rep.gamma * 1.02
