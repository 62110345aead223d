"""Linearization and modal analysis against independent references.

* SMIB: the classical-model eigenvalue equals the closed form
  :math:`\\pm j\\sqrt{\\omega_0 K_S / 2H}` (Kundur 1994, sec. 12.3, eq. 12.11-12.14),
  with K_S computed here by hand from the case data (phasor algebra, no power flow).
* Every case: the CasADi state matrix equals central finite differences of the
  nonlinear DAE (algebraic variables re-solved by Newton at each perturbed state).
* C/D rows of a branch-current output and the SVC input column B against finite
  differences of the nonlinear output/state equations.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from analysis.cli.main import main as cli_main
from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.modal import eigs_near, modal_analysis
from analysis.steady.operating_point import operating_point
from cases.catalog import load_case
from modelgen.outputs import angle_combination, branch_current, output_function, voltage_magnitude


def _solve_algebraic(system, z, u, iters=30):
    """Newton on g(x, y) = 0 for the algebraic variables with the states fixed."""
    a = system.algebraic
    z = z.copy()
    for _ in range(iters):
        r = system.residual(z, u)[a]
        if np.max(np.abs(r)) < 1e-13:
            break
        jz, _ = system.jacobian(z, u)
        z[a] -= spla.spsolve(jz[a][:, a].tocsc(), r)
    return z


def fd_state_matrix(op, h=1e-5):
    """Central differences; h = 1e-5 balances truncation (O(h^2)) and the round-off
    of the algebraic re-solve amplified by fast rows (SVC: K/T5 = 2000)."""
    s = op.system
    d = s.differential
    A = np.zeros((len(d), len(d)))
    for k, i in enumerate(d):
        cols = []
        for sign in (+1, -1):
            z = op.z0.copy()
            z[i] += sign * h
            z = _solve_algebraic(s, z, op.u0)
            cols.append(s.residual(z, op.u0)[d] / s.mass[d])
        A[:, k] = (cols[0] - cols[1]) / (2 * h)
    return A


def test_smib_classical_eigenvalue_equals_closed_form():
    case = load_case("smib")
    op = operating_point(case)
    lin = linearize(op)
    lam = np.linalg.eigvals(lin.A)
    # closed form from the case data (Kundur Example 12.3 network), no power flow used:
    m = case.machines
    x_t = case.branches["x"]
    x_line = 1.0 / (1.0 / x_t[1] + 1.0 / x_t[2])          # the two parallel circuits
    x_ext = x_t[0] + x_line
    buses = case.buses
    vt, p = buses["v_mag"][0], buses["p_gen"][0]
    eb = buses["v_mag"][2]
    delta_t = math.asin(p * x_ext / (vt * eb))               # P = Vt EB sin(dt) / X
    et = vt * np.exp(1j * delta_t)
    i = (et - eb) / (1j * x_ext)
    e1 = et + 1j * m["xd1"][0] * i
    x_total = m["xd1"][0] + x_ext
    ks = abs(e1) * eb / x_total * math.cos(np.angle(e1))      # synchronizing torque coefficient
    omega_n = math.sqrt(2 * math.pi * case.frequency_hz * ks / (2 * m["H"][0]))
    osc = lam[np.abs(lam.imag) > 1e-6]
    assert np.allclose(sorted(osc.imag), [-omega_n, omega_n], rtol=1e-9)
    assert np.allclose(osc.real, 0, atol=1e-9)                # K_D = 0: undamped
    assert math.degrees(delta_t) == pytest.approx(28.34, abs=0.01)   # Kundur's E_t angle


@pytest.mark.parametrize("name,op_mw,classical", [("smib", None, False), ("kundur2", None, False),
                                                  ("kundur2", None, True), ("ieee50", 1700, False),
                                                  ("ieee50", None, True)])
def test_state_matrix_equals_finite_differences(name, op_mw, classical):
    op = operating_point(load_case(name), op_mw, all_classical=classical)
    A = linearize(op).A
    A_fd = fd_state_matrix(op)
    scale = np.maximum(np.abs(A), 1.0)
    err = np.max(np.abs(A - A_fd) / scale)
    assert err < 1e-5, f"{name}: max relative difference {err:.2e}"


@pytest.mark.parametrize("op_mw", [1400, 1500, 1600, 1700, 1800, 1900])
def test_initialization_is_an_equilibrium_over_the_sweep(op_mw):
    op = operating_point(load_case("ieee50"), op_mw)
    assert op.f_norm < 1e-8 and op.g_norm < 1e-8


@pytest.mark.parametrize("name,classical", [("smib", False), ("kundur2", False), ("kundur2", True),
                                            ("ieee50", False), ("ieee50", True)])
def test_initialization_is_an_equilibrium_for_every_case(name, classical):
    op = operating_point(load_case(name), all_classical=classical)
    assert op.f_norm < 1e-8 and op.g_norm < 1e-8


def test_output_rows_and_input_column_equal_finite_differences(ieee50_op1700):
    op = ieee50_op1700
    s = op.system
    signals = [branch_current(op.case, 63, 66), angle_combination({93: 1, 110: 1, 137: -1, 140: -1}),
               voltage_magnitude(44)]
    lin = linearize(op, inputs=["SVC44.Vsup"], outputs=signals)
    f, _ = output_function(s, signals)
    d = s.differential
    h = 1e-6
    for k in (0, 5, len(d) - 1):
        ys = []
        for sign in (+1, -1):
            z = op.z0.copy()
            z[d[k]] += sign * h
            ys.append(np.asarray(f(_solve_algebraic(s, z, op.u0))).ravel())
        c_fd = (ys[0] - ys[1]) / (2 * h)
        assert np.allclose(lin.C[:, k], c_fd, rtol=1e-5, atol=1e-8)
    cols, outs = [], []
    for sign in (+1, -1):
        u = op.u0.copy()
        u[s.u_index["SVC44.Vsup"]] += sign * h
        z = _solve_algebraic(s, op.z0, u)
        cols.append(s.residual(z, u)[d] / s.mass[d])
        outs.append(np.asarray(f(z)).ravel())
    assert np.allclose(lin.B[:, 0], (cols[0] - cols[1]) / (2 * h), rtol=1e-5, atol=1e-7)
    assert np.allclose(lin.D[:, 0], (outs[0] - outs[1]) / (2 * h), rtol=1e-5, atol=1e-8)
    # the branch current output equals |I| computed independently from the power flow
    v = op.power_flow.v
    pos = op.case.bus_index()
    br = op.case.branches
    k = [i for i in range(br.rows) if (br["from_bus"][i], br["to_bus"][i]) in ((63, 66), (66, 63))][0]
    ys = 1 / (br["r"][k] + 1j * br["x"][k])
    assert br["tap"][k] == 1.0 and br["shift_deg"][k] == 0.0
    i_63 = (v[pos[63]] - v[pos[66]]) * ys + v[pos[63]] * 0.5j * br["b"][k]
    assert np.asarray(f(op.z0)).ravel()[0] == pytest.approx(abs(i_63), rel=1e-10)


def test_eigenvectors_are_normalized_and_participation_sums_to_one(ieee50_op1700):
    res = modal_analysis(linearize(ieee50_op1700))
    psi_phi = np.einsum("ij,ji->i", res.left, res.right)
    assert np.allclose(psi_phi, 1.0, atol=1e-9)
    assert np.allclose(np.linalg.norm(res.right, axis=0), 1.0)
    P = res.participation_matrix()
    assert np.allclose(P.sum(axis=0), 1.0, atol=1e-8)
    # left and right eigenvectors really are eigenvectors of A
    A = linearize(ieee50_op1700).A
    i = res.critical("inter-area").index
    assert np.allclose(A @ res.right[:, i], res.eigenvalues[i] * res.right[:, i], atol=1e-9)
    assert np.allclose(res.left[i] @ A, res.eigenvalues[i] * res.left[i], atol=1e-8)


def test_thesis_inter_area_mode_has_the_thesis_shape(ieee50_op1700):
    """Area 1 (G93, G110, G105, G106) against Area 2 (G137, G139, G140) near 0.28 Hz (thesis Fig. 2.3)."""
    res = modal_analysis(linearize(ieee50_op1700))
    cands = [m for m in res.modes if m.kind == "inter-area" and 0.25 <= m.freq_hz <= 0.30]
    assert len(cands) == 1
    mode = cands[0]
    g1, g2 = (set(g) for g in mode.groups)
    area1, area2 = {"G93", "G110"}, {"G137", "G140"}
    assert (area1 <= g1 and area2 <= g2) or (area1 <= g2 and area2 <= g1)


def test_inter_area_frequency_falls_with_the_transfer():
    freqs = []
    for op_mw in (1400, 1900):
        res = modal_analysis(linearize(operating_point(load_case("ieee50"), op_mw)))
        mode = [m for m in res.modes if m.kind == "inter-area" and 0.24 <= m.freq_hz <= 0.31][0]
        freqs.append(mode.freq_hz)
    assert freqs[1] < freqs[0]


def test_sparse_shift_invert_finds_the_dense_eigenvalues(ieee50_op1700):
    op = ieee50_op1700
    lam_dense = np.linalg.eigvals(linearize(op).A)
    sigma = 2j * math.pi * 0.28
    jz, _ = op.system.jacobian(op.z0, op.u0)
    lam, _ = eigs_near(jz, op.system.mass, sigma, k=4)
    for val in lam:
        assert np.min(np.abs(lam_dense - val)) < 1e-8 * max(1, abs(val))
    nearest = lam_dense[np.argsort(np.abs(lam_dense - sigma))[:4]]
    assert np.allclose(sorted(nearest, key=abs), sorted(lam, key=abs), atol=1e-8)


def test_poles_agree_with_python_control(ieee50_op1700):
    control = pytest.importorskip("control")
    lin = linearize(ieee50_op1700, inputs=["SVC44.Vsup"], outputs=[voltage_magnitude(44)])
    ss = control.StateSpace(lin.A, lin.B, lin.C, lin.D)
    assert np.allclose(np.sort_complex(control.poles(ss)), np.sort_complex(np.linalg.eigvals(lin.A)))


def test_modes_json_lists_every_oscillatory_mode(capsys):
    assert cli_main(["modes", "ieee50", "--op", "1700", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["modes"], "no modes"
    for m in out["modes"]:
        assert {"real", "imag", "freq_hz", "damping", "kind", "participation"} <= set(m)
        assert m["imag"] > 0 and 0 <= m["freq_hz"]
        assert m["damping"] == pytest.approx(-m["real"] / math.hypot(m["real"], m["imag"]))
    assert any(m["kind"] == "inter-area" for m in out["modes"])


def test_bad_input_gives_clear_errors(capsys, tmp_path):
    op = operating_point(load_case("kundur2"))
    with pytest.raises(ValueError, match="unknown input"):
        linearize(op, inputs=["SVC44.Vsup"])
    with pytest.raises(ValueError, match="unknown variable"):
        linearize(op, outputs=[voltage_magnitude(999)])
    assert cli_main(["modes", "kundur2", "--op", "1700"]) == 2
    assert "applies only to cases with an operating-point sweep" in capsys.readouterr().err
    assert cli_main(["modes", "--data", str(tmp_path / "missing.m")]) == 2


def test_svc_with_positive_susceptance_generates_reactive_power():
    """B > 0 is capacitive: the SVC injects Q = B V^2 (regression: it once absorbed)."""
    from modelgen.devices.svc_type1 import SVCType1
    from modelgen.system import device_functions
    f_res, _, _ = device_functions(SVCType1)
    p = {"K": 100, "T3": 0, "r1": 1, "T4": 0, "r2": 1, "T5": 0.05, "Bmax": 1, "Bmin": -1, "T5_zero": 0,
         "s_ratio": 4.0}
    pvec = [p[q.name] for q in SVCType1.parameters]
    v = 1.05 * np.exp(0.3j)
    _, inj = f_res([0, 0, 0.5], [], [v.real, v.imag, 1.0, 0.0], pvec, [0])
    i = complex(*np.asarray(inj).ravel())
    assert (v * np.conj(i)).imag == pytest.approx(4.0 * 0.5 * abs(v) ** 2)
    assert (v * np.conj(i)).real == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("name,op_mw", [("ieee50", 1400), ("ieee50", 1900), ("kundur2", None)])
def test_open_loop_has_no_unstable_real_eigenvalue(name, op_mw):
    lam = np.linalg.eigvals(linearize(operating_point(load_case(name), op_mw)).A)
    assert lam.real.max() < 1e-6


def test_band_analysis_equals_dense_analysis(ieee50_op1700):
    from analysis.smallsignal.modal import band_modal_analysis
    op = ieee50_op1700
    dense = modal_analysis(linearize(op))
    jz, _ = op.system.jacobian(op.z0, op.u0)
    band = band_modal_analysis(jz, op.system.mass, op.system.z_names, (0.2, 1.0),
                               machine_ports=op.system.machine_ports())
    in_band = [m for m in dense.modes if 0.2 <= m.freq_hz <= 1.0]
    assert len(band.modes) == len(in_band)
    for m in band.modes:
        d = min(in_band, key=lambda x: abs(x.eigenvalue - m.eigenvalue))
        assert abs(d.eigenvalue - m.eigenvalue) < 1e-8
        assert d.kind == m.kind
        for k, v in d.participation.items():
            assert m.participation.get(k, 0.0) == pytest.approx(v, abs=1e-9)
