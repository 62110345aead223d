"""Full-order H-inf LMI synthesis against slycot hinfsyn; pole regions by eigenvalues."""

import numpy as np
import pytest

control = pytest.importorskip("control")

from optim.controller import closed_loop, damping_table
from optim.lmi import PoleRegion, SynthesisError, closed_loop_performance, hinf_synthesis, region_margin
from optim.plant import Plant


@pytest.fixture(scope="module")
def mixsyn_plant():
    # Skogestad & Postlethwaite, Multivariable Feedback Control, Example 2.11 plant
    # G = 200/((10s+1)(0.05s+1)^2), W_P = (s/M + wb)/(s + wb A), W_u = 0.1
    s = control.tf("s")
    G = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    M, wb, A = 1.5, 10.0, 1e-4
    w1 = (s / M + wb) / (s + wb * A)
    w2 = control.tf([0.1], [1])
    P = control.minreal(control.augw(control.ss(G), control.ss(w1), control.ss(w2)), verbose=False)
    return P, Plant(P.A, P.B, P.C, P.D)


@pytest.mark.filterwarnings("ignore::FutureWarning")
def test_gamma_reaches_hinfsyn(mixsyn_plant):
    P, plant = mixsyn_plant
    _, _, gam_ref, _ = control.hinfsyn(P, 1, 1)
    r = hinf_synthesis(plant, 1, 1)
    # independent norm of our closed loop, by slycot ab13dd
    Tzw = closed_loop_performance(plant, r.controller, 1, 1)
    g_slycot = control.linfnorm(control.ss(Tzw.A, Tzw.B, Tzw.C, Tzw.D))[0]
    assert r.gamma == pytest.approx(g_slycot, rel=1e-4)
    assert gam_ref * (1 - 1e-3) <= r.gamma <= 1.01 * gam_ref
    assert np.all(r.eigenvalues.real < 0)


def _two_mass_spring():
    # two-mass-spring (Wie & Bernstein benchmark, k = m = 1) with light damping;
    # w = [force on m2, sensor noise], u = force on m1, z = [x2, 0.1 u], y = x2 + 0.1 v
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-1, 1, -0.12, 0.02], [1, -1, 0.02, -0.12]])
    B = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 1], [1, 0, 0]], float)
    C = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 1, 0, 0]], float)
    D = np.array([[0, 0, 0], [0, 0, 0.1], [0, 0.1, 0]])
    return Plant(A, B, C, D)


def test_pole_region_respected_by_eigenvalues():
    plant = _two_mass_spring()
    region = PoleRegion(zeta_min=0.3, alpha=0.05)
    r0 = hinf_synthesis(plant, 1, 1)
    r = hinf_synthesis(plant, 1, 1, region=region)
    _, eigs = closed_loop(plant, r.controller)  # recomputed here, not taken from r
    assert damping_table(eigs)["damping"].min() >= 0.3 - 1e-6
    assert eigs.real.max() <= -0.05 + 1e-9
    assert r.gamma >= r0.gamma * (1 - 1e-3)  # a constraint cannot lower the optimum
    assert r.gamma <= r.gamma_lmi * 1.02


def test_disc_region_caps_pole_speed():
    plant = _two_mass_spring()
    free = hinf_synthesis(plant, 1, 1, region=PoleRegion(zeta_min=0.3, alpha=0.05))
    # without a disc the full-order design has a pole far outside the electromechanical band
    assert np.abs(free.eigenvalues).max() > 1e3
    r_cap = 5.0  # rad/s
    r = hinf_synthesis(plant, 1, 1, region=PoleRegion(zeta_min=0.3, alpha=0.05, r_max=r_cap))
    _, eigs = closed_loop(plant, r.controller)
    assert np.abs(eigs).max() <= r_cap * (1 + 1e-6)
    assert damping_table(eigs)["damping"].min() >= 0.3 - 1e-6
    assert r.gamma >= free.gamma * (1 - 1e-3)  # a tighter region cannot lower the optimum


def test_region_margin_disc_closed_form():
    eigs = np.array([-1 + 2j, -1 - 2j, -3.0])
    # |s| = sqrt(5), 3 -> margin r - 3; zeta = 1/sqrt(5) -> 0.4472 - 0.2
    assert region_margin(PoleRegion(r_max=4.0), eigs) == pytest.approx(1.0)
    assert region_margin(PoleRegion(zeta_min=0.2, r_max=10.0), eigs) == pytest.approx(
        1 / np.sqrt(5) - 0.2)
    with pytest.raises(ValueError, match="r_max"):
        PoleRegion(r_max=-1.0)


def test_infeasible_strip_names_the_failing_family(mixsyn_plant):
    # the performance weight has a fixed pole at -1e-3 that no controller moves
    _, plant = mixsyn_plant
    with pytest.raises(SynthesisError, match=r"pole-region \(strip\) LMI"):
        hinf_synthesis(plant, 1, 1, region=PoleRegion(alpha=0.5))


def test_gamma_max_enforced(mixsyn_plant):
    _, plant = mixsyn_plant
    with pytest.raises(SynthesisError, match="gamma_max"):
        hinf_synthesis(plant, 1, 1, gamma_max=0.5)


def test_region_validation():
    with pytest.raises(ValueError, match="zeta_min"):
        PoleRegion(zeta_min=1.5)
