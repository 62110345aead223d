"""The PSS/E machines GENROU, GENSAL and GENCLS against closed forms of their block diagrams.

Each model at the equilibrium its ``initialize`` gives from a power-flow injection (700 MW,
185 Mvar from a 900 MVA machine; the equilibrium residual < 1e-10 is checked for every model by
``tests/test_devices.py``), linearized exactly, against:

* the d axis with the rotor held and the terminal voltage fixed (r_a = 0, so the stator flux
  :math:`\\psi_d = v_q` is constant: the short-circuit operational condition), saturation off:
  :math:`\\psi''_d/E_{fd}` from the three d-axis equations of the PSS/E diagram (field, damper,
  :math:`\\psi''_d = X'' i_d`) solved as a linear system, and its exact DC value
  :math:`X''/X_d` (the steady short-circuit current :math:`E_{fd}/X_d`);
* the electromechanical loop with the fluxes held at a fixed terminal voltage:
  :math:`\\Delta\\omega/\\Delta P_m = s/(2Hs^2 + (D + P_{m0})s + \\omega_0 K_s)`, where
  :math:`P_{m0}` comes from PSS/E's :math:`(P_m - D\\Delta\\omega)/(1+\\Delta\\omega)` and
  :math:`K_s = \\partial T_e/\\partial\\delta = (\\psi''_d v_q + \\psi''_q v_d)/X''`;
* the saturation function through S(1.0), S(1.2); the field current equal to E_fd at rest;
* DYR-range errors (T'_d0 <= T''_d0, X_d < X'_d) that name the field.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from devicekit import FREQS, INFO, Setup, evaluate, instance, transfer

from cases.errors import CaseDataError
from cases.model import Table
from modelgen.devices import REGISTRY
from modelgen.devices.genrou import saturation_value

V_T = 1.02 * np.exp(0.1j)
S_GEN = 7.0 + 1.85j            # system pu on 100 MVA: 700 MW, 185 Mvar from a 900 MVA machine
W0 = 2 * math.pi * 60.0

GENROU = {"mva_base": 900.0, "ra": 0.0, "Td10": 7.0, "Td20": 0.03, "Tq10": 0.75, "Tq20": 0.05, "H": 6.5,
          "D": 1.0, "xd": 1.8, "xq": 1.7, "xd1": 0.3, "xq1": 0.55, "xd2": 0.25, "xl": 0.2, "S10": 0.08,
          "S12": 0.3}
GENSAL = {"mva_base": 900.0, "ra": 0.0, "Td10": 5.0, "Td20": 0.05, "Tq20": 0.1, "H": 4.0, "D": 0.5,
          "xd": 1.2, "xq": 0.7, "xd1": 0.3, "xd2": 0.22, "xl": 0.15, "S10": 0.1, "S12": 0.35}
GENCLS = {"mva_base": 900.0, "ra": 0.0, "xd1": 0.3, "H": 6.5, "D": 2.0}

#: model -> its operating point (collected by tests/test_devices.py::test_every_model_is_covered).
SETUPS = {
    "genrou": Setup(GENROU, v=V_T, s=S_GEN),
    "gensal": Setup(GENSAL, v=V_T, s=S_GEN),
    "gencls": Setup(GENCLS, v=V_T, s=S_GEN),
}

NO_SAT = {"S10": 0.0, "S12": 0.0}


def _d_axis(d, s):
    """psi''_d / E_fd from the PSS/E d-axis equations with psi''_d = X'' i_d (unknowns E'_q, psi_kd, i_d)."""
    a, c = d["xd1"] - d["xl"], d["xd1"] - d["xd2"]
    k3, k4, g2 = (d["xd2"] - d["xl"]) / a, c / a, c / a ** 2
    xe = d["xd"] - d["xd1"]
    # T'd0 s E = Efd - E - xe (i + g2 (E - K - a i));  T''d0 s K = E - K - a i;  k3 E + k4 K = X'' i
    M = np.array([[d["Td10"] * s + 1 + xe * g2, -xe * g2, xe * (1 - g2 * a)],
                  [-1, d["Td20"] * s + 1, a],
                  [k3, k4, -d["xd2"]]], dtype=complex)
    E, K, i = np.linalg.solve(M, np.array([1, 0, 0], dtype=complex))
    return k3 * E + k4 * K


def _psi2d(name, x, d):
    names = REGISTRY.get(name).names("states")
    E, K = x[names.index("Eq1")], x[names.index("psikd")]
    a = d["xd1"] - d["xl"]
    return (d["xd2"] - d["xl"]) / a * E + (d["xd1"] - d["xd2"]) / a * K


@pytest.mark.parametrize("name", ["genrou", "gensal"])
@pytest.mark.parametrize("w", FREQS + (0.0,))
def test_d_axis_short_circuit_operational(name, w):
    d = {**SETUPS[name].data, **NO_SAT}
    model, p, pvec, x0, y0, w0 = instance(name, Setup(d, v=V_T, s=S_GEN))
    names = model.names("states")
    a = d["xd1"] - d["xl"]
    k3, k4 = (d["xd2"] - d["xl"]) / a, (d["xd1"] - d["xd2"]) / a
    s = 1j * w
    hold = ("omega", "delta")
    gE = transfer(model, pvec, x0, y0, w0, {"Efd": 1.0}, "Eq1", s, hold=hold)
    gK = transfer(model, pvec, x0, y0, w0, {"Efd": 1.0}, "psikd", s, hold=hold)
    got = k3 * gE + k4 * gK
    assert got == pytest.approx(_d_axis(d, s), rel=1e-10)
    if w == 0.0:
        assert got == pytest.approx(d["xd2"] / d["xd"], rel=1e-12)
        assert transfer(model, pvec, x0, y0, w0, {"Efd": 1.0}, "XadIfd", s, hold=hold) == pytest.approx(1.0)
    assert "Eq1" in names


def _ks(name, x0, d, setup):
    """dTe/d(delta) at fixed terminal voltage and fixed subtransient fluxes (r_a = 0)."""
    names = REGISTRY.get(name).names("states")
    delta = x0[names.index("delta")]
    V, th = abs(setup.v), np.angle(setup.v)
    vd, vq = V * math.sin(delta - th), V * math.cos(delta - th)
    if name == "gencls":
        return None, vd, vq
    psi_d = _psi2d(name, x0, d)
    if name == "genrou":
        a = d["xq1"] - d["xl"]
        psi_q = ((d["xd2"] - d["xl"]) / a * x0[names.index("Ed1")]
                 + (d["xq1"] - d["xd2"]) / a * x0[names.index("psikq")])
    else:
        psi_q = x0[names.index("psiq2")]
    return (psi_d * vq + psi_q * vd) / d["xd2"], vd, vq


@pytest.mark.parametrize("name", ["genrou", "gensal", "gencls"])
@pytest.mark.parametrize("w", FREQS)
def test_electromechanical_with_fluxes_held(name, w):
    setup = SETUPS[name]
    d = setup.data
    model, p, pvec, x0, y0, w0 = instance(name, setup)
    ks, vd, vq = _ks(name, x0, d, setup)
    if ks is None:
        ks = float(p["E"][0]) * vq / d["xd1"]
    pm0 = w0[list(model.names("inputs")).index("Tm")]
    hold = tuple(n for n in model.names("states") if n not in ("omega", "delta"))
    s = 1j * w
    got = transfer(model, pvec, x0, y0, w0, {"Tm": 1.0}, "omega", s, hold=hold)
    assert got == pytest.approx(s / (2 * d["H"] * s ** 2 + (d["D"] + pm0) * s + W0 * ks), rel=1e-10)


@pytest.mark.parametrize("name", ["genrou", "gensal", "gencls"])
def test_at_rest_power_field_current_and_injection(name):
    setup = SETUPS[name]
    model, p, pvec, x0, y0, w0 = instance(name, setup)
    F, _, _, I, *_ = evaluate(model, pvec, x0, y0, w0)
    assert np.max(np.abs(F)) < 1e-10
    # the injected current (system pu) is the power-flow current
    assert complex(*I) == pytest.approx(np.conj(setup.s / setup.v), rel=1e-12)
    algs = dict(zip(model.names("algebraics"), y0))
    assert algs["Pe"] == pytest.approx(setup.s.real / 9.0, rel=1e-12)       # machine base, r_a = 0
    if "XadIfd" in algs:
        assert algs["XadIfd"] == pytest.approx(w0[list(model.names("inputs")).index("Efd")], rel=1e-14)


@pytest.mark.parametrize("name", ["genrou", "gensal"])
def test_saturation_through_its_two_points(name):
    model, p, *_ = instance(name, SETUPS[name])
    A, B = p["satA"], p["satB"]
    assert saturation_value(1.0, A, B) == pytest.approx(SETUPS[name].data["S10"], rel=1e-12)
    assert saturation_value(1.2, A, B) == pytest.approx(SETUPS[name].data["S12"], rel=1e-12)
    nosat = REGISTRY.get(name).parameters_from({k: np.array([v]) for k, v in {**SETUPS[name].data,
                                                                               **NO_SAT}.items()}, 1, INFO)
    assert float(nosat["satB"][0]) == 0.0


def test_saturation_shifts_the_field_current():
    """With saturation on, the field current at rest exceeds the unsaturated one by S(|psi''|) psi''_d."""
    on = instance("genrou", SETUPS["genrou"])
    off = instance("genrou", Setup({**GENROU, **NO_SAT}, v=V_T, s=S_GEN))
    assert on[4][1] > off[4][1] + 1e-3


def _table(model, **over):
    d = {**{"genrou": GENROU, "gensal": GENSAL}[model], **over}
    return Table("machines", {"bus": [7], "model": [model], **{k: [v] for k, v in d.items() if k != "mva_base"},
                              "mva_base": [d["mva_base"]]}, source="machines.csv", lines=[3])


@pytest.mark.parametrize("model, over, match", [
    ("genrou", {"Td20": 8.0}, r"machines\.csv line 3 \(bus 7\): Td10 = 7 < Td20 = 8 \(model genrou\)"),
    ("genrou", {"xd": 0.2}, r"machines\.csv line 3 \(bus 7\): xd = 0\.2 < xd1 = 0\.3 \(model genrou\)"),
    ("gensal", {"xd2": 0.1}, r"xd2 = 0\.1 < xl = 0\.15 \(model gensal\)"),
    ("genrou", {"Tq10": -1.0}, r"field Tq10: -1 s, must be > 0"),
])
def test_out_of_range_parameters_name_the_field(model, over, match):
    with pytest.raises(CaseDataError, match=match):
        REGISTRY.get(model).read_data(_table(model, **over), np.array([0]))


def test_saturation_with_no_saturation_at_1_0():
    """S10 = 0 < S12: no saturation up to 1.0 pu, S12 at 1.2 pu (A = 1.0)."""
    model, p, *_ = instance("genrou", Setup({**GENROU, "S10": 0.0, "S12": 0.2}, v=V_T, s=S_GEN))
    assert saturation_value(1.0, p["satA"], p["satB"]) == 0.0
    assert saturation_value(1.2, p["satA"], p["satB"]) == pytest.approx(0.2, rel=1e-12)


def test_a_second_machine_s_errors_name_its_id():
    t = Table("machines", {"bus": [7, 7], "id": ["1", "G2"], "model": ["genrou"] * 2,
                           **{k: [v, v] for k, v in GENROU.items()}}, source="m.dyr", lines=[3, 9])
    t = t.replace(Td20=[0.03, 9.0])
    with pytest.raises(CaseDataError, match=r"m\.dyr line 9 \(bus 7, id G2\): Td10 = 7 < Td20 = 9"):
        REGISTRY.get("genrou").read_data(t, np.array([0, 1]))
