"""Sparse-pencil residues and the residue-angle SDC against the dense reduced model on ieee50;
the ACTIVSg2000 SVC overlay refusing bad SVCs by name."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analysis.control.closed_loop import signal_from_name
from analysis.control.conventional_sdc import residue_angle_design, tune_conventional_sdc
from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.modal import modal_analysis, residues
from analysis.smallsignal.signals import rank_signals
from analysis.steady.devices import svc_input
from analysis.steady.operating_point import operating_point
from analysis.studies.large_system import output_rows, rank_angle_pairs, sparse_modes
from cases.catalog import load_case
from cases.errors import CaseDataError
from cases.psse.overlay import apply_overlay, read_overlay
from modelgen.outputs import angle_combination, branch_current

ROOT = Path(__file__).resolve().parents[1]
OVERLAY = ROOT / "cases" / "psse" / "activsg2000_svcs.toml"


@pytest.fixture(scope="module")
def ieee50(ieee50_sparse):
    return ieee50_sparse


def test_sparse_residues_equal_dense(ieee50):
    """(c_x phi_x + c_y phi_y)(psi B) from the pencil == modal.residues on the reduced A, B, C."""
    op, sm = ieee50
    s = op.system
    inp = svc_input(op)
    # outputs reading algebraic variables only (angles, a branch current) and the SVC's V_sup input
    sigs = [angle_combination({93: 1.0, 137: -1.0}), angle_combination({44: 1.0}), branch_current(op.case, 44, 45)]
    lin = linearize(op, [inp], sigs)
    dense = modal_analysis(lin)
    R = sm.residues.residues(output_rows(op, sigs), sm.ju[:, [s.u_index[inp]]])
    assert sm.pencil.eigenvalues.size > 20
    for j, lam in enumerate(sm.pencil.eigenvalues):
        i = int(np.argmin(np.abs(dense.eigenvalues - lam)))
        assert abs(dense.eigenvalues[i] - lam) < 1e-8 * abs(lam)
        Rd, _, _ = residues(dense, i, lin.C, lin.B)
        np.testing.assert_allclose(R[j], Rd, rtol=1e-8, atol=0)


def test_residue_angle_sdc_equals_conventional(ieee50):
    """The lead-lag from the sparse residue is the one conventional_sdc starts from (dense residue)."""
    op, sm = ieee50
    s = op.system
    rk = rank_signals(op)
    cand = rk.best(local=True, kind="current")
    j = int(np.argmin(np.abs(sm.pencil.eigenvalues - rk.mode.eigenvalue)))
    lam = sm.pencil.eigenvalues[j]
    np.testing.assert_allclose(lam, rk.mode.eigenvalue, rtol=1e-9)
    h = output_rows(op, [signal_from_name(op.case, cand.name, s)])
    r_sparse = complex(sm.residues.residues(h, sm.ju[:, [s.u_index[rk.input_name]]])[j, 0, 0])
    np.testing.assert_allclose(r_sparse, cand.residue, rtol=1e-8)
    svc = rk.input_name.partition(".")[0]
    ours = residue_angle_design(r_sparse, lam, 0.2, signal=cand.name, svc=svc)
    theirs = residue_angle_design(cand.residue, rk.mode.eigenvalue, 0.2, signal=cand.name, svc=svc)
    assert ours.stages == theirs.stages
    np.testing.assert_allclose([ours.K, ours.T1, ours.T2, ours.Tw], [theirs.K, theirs.T1, theirs.T2, theirs.Tw],
                               rtol=1e-7)


@pytest.mark.slow
def test_residue_angle_sdc_equals_tuned_conventional(ieee50):
    """The lead-lag of the sparse residue is the one tune_conventional_sdc keeps after correcting
    its gain on the full dense closed loop (T1, T2, stages, sign of K)."""
    op, sm = ieee50
    s = op.system
    rk = rank_signals(op)
    cand = rk.best(local=True, kind="current")
    j = int(np.argmin(np.abs(sm.pencil.eigenvalues - rk.mode.eigenvalue)))
    h = output_rows(op, [signal_from_name(op.case, cand.name, s)])
    r_sparse = complex(sm.residues.residues(h, sm.ju[:, [s.u_index[rk.input_name]]])[j, 0, 0])
    ours = residue_angle_design(r_sparse, sm.pencil.eigenvalues[j], 0.2, signal=cand.name,
                                svc=rk.input_name.partition(".")[0])
    tuned, report = tune_conventional_sdc(op, zeta_target=0.2, compensation="lead", accept_best=True)
    assert report["compensation"] == "lead" and tuned.signal == cand.name
    assert tuned.stages == ours.stages and np.sign(tuned.K) == np.sign(ours.K)
    np.testing.assert_allclose([tuned.T1, tuned.T2, tuned.Tw], [ours.T1, ours.T2, ours.Tw], rtol=1e-7)


def test_angle_pair_residue_is_difference(ieee50):
    """Residue of th_a - th_b (one output row) == difference of the single-angle residues."""
    op, sm = ieee50
    s = op.system
    buses = [93, 110, 137, 140, 44]
    b = sm.ju[:, [s.u_index[svc_input(op)]]]
    single = sm.residues.residues(output_rows(op, [angle_combination({x: 1.0}) for x in buses]), b)[:, :, 0]
    j = sm.result.modes[0].index          # the least-damped mode
    pairs = rank_angle_pairs(single[j], buses, top=10)
    assert len(pairs) == 10 and abs(pairs[0].residue) >= abs(pairs[-1].residue)
    for p in pairs:
        direct = sm.residues.residues(output_rows(op, [angle_combination({p.a: 1.0, p.b: -1.0})]), b)[j, 0, 0]
        np.testing.assert_allclose(p.residue, direct, rtol=1e-10)


def _svc(**kw):
    base = {"bus": 44, "model": "svc_type1", "mva_base": 300.0, "Bmax": 1.0, "Bmin": -1.0, "K": 100.0, "T5": 0.05}
    return {**base, **kw}


def test_overlay_refuses_missing_bus_by_name(tmp_path):
    case = load_case("ieee50")
    with pytest.raises(CaseDataError, match=r"bad\.toml: svcs row 2 \(bus 99999\), field bus: 99999 is not a bus"):
        apply_overlay(case, {"svc": [_svc(bus=99999)]}, "bad.toml")


@pytest.mark.parametrize("rating", [0.0, -300.0])
def test_overlay_refuses_nonpositive_rating_by_name(rating):
    case = load_case("ieee50")
    # refused when the overlay is applied, before any case is built
    with pytest.raises(CaseDataError, match=r"bad\.toml: SVC 1 \(bus 1\): mva_base = .*must be > 0 MVA"):
        apply_overlay(case, {"svc": [_svc(bus=1, mva_base=rating)]}, "bad.toml")


def test_shipped_overlay_reads():
    """The shipped overlay: >= 10 SVCs, distinct buses, ieee50's regulator, positive ratings."""
    ov = read_overlay(OVERLAY)
    svcs = ov["svc"]
    assert len(svcs) >= 10 and len({s["bus"] for s in svcs}) == len(svcs)
    assert all(s["model"] == "svc_type1" and s["K"] == 100.0 and s["T5"] == 0.05 and s["mva_base"] > 0
               for s in svcs)


@pytest.mark.parametrize("delay_s", [0.0, 0.1])
def test_closed_loop_pencil_equals_dense_closed_loop(ieee50, delay_s):
    """Band eigenvalues of the augmented pencil == those of control.closed_loop's dense closed loop."""
    from analysis.control.closed_loop import closed_loop_linear
    from analysis.studies.large_system import closed_loop_pencil
    op, sm = ieee50
    s = op.system
    rk = rank_signals(op)
    name = "th93-th137"
    h = output_rows(op, [signal_from_name(op.case, name, s)])
    j = int(np.argmin(np.abs(sm.pencil.eigenvalues - rk.mode.eigenvalue)))
    r = complex(sm.residues.residues(h, sm.ju[:, [s.u_index[rk.input_name]]])[j, 0, 0])
    sdc = residue_angle_design(r, sm.pencil.eigenvalues[j], 0.3, signal=name, svc=rk.input_name.partition(".")[0])
    J, mass, names = closed_loop_pencil(op, sm.jz, sm.ju, [(sdc, h[0])], delay_s=delay_s, pade_order=2)
    assert J.shape[0] == s.n_z + 1 + sdc.stages + (2 if delay_s else 0)
    cl = sparse_modes(J, mass, names, s.machine_ports(), k=20, tol=1e-13)
    dense = np.linalg.eigvals(closed_loop_linear(op, sdc.controller(), delay_s=delay_s, pade_order=2,
                                                 remote_inputs=[name] if delay_s else []).A)
    lam = cl.pencil.eigenvalues
    assert lam.size > 20
    assert max(np.min(np.abs(dense - x)) / abs(x) for x in lam) < 1e-8
    # the controller moved the critical mode (the test is not of the open loop)
    assert np.min(np.abs(lam - sm.pencil.eigenvalues[j])) > 1e-3


@pytest.mark.slow
def test_activsg2000_residue_is_transfer_function_limit():
    """ACTIVSg2000 + the shipped overlay: the pencil residue of the critical modes from two SVCs'
    V_sup to an angle difference equals lim (s - lambda) G(s), G(s) = h (sE - J)^-1 b by sparse
    solves next to lambda (Richardson-extrapolated, no eigenvector involved)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    from conftest import SHARED_DATA

    from cases.psse.convert import convert_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    raw_path = SHARED_DATA / "psse" / "ACTIVSg2000.RAW"
    if not raw_path.exists():
        pytest.skip(f"shared source data not present: {raw_path}")
    case = convert_psse(read_raw(raw_path), read_dyr(SHARED_DATA / "psse" / "ACTIVSg2000_dynamics.dyr"),
                        on_unsupported="skip").case
    case, _ = apply_overlay(case, read_overlay(OVERLAY), str(OVERLAY))
    op = operating_point(case, system_kwargs={"on_limit_violation": "widen"})
    s = op.system
    jz, ju = s.jacobian(op.z0, op.u0)
    sm = sparse_modes(jz, s.mass, s.z_names, s.machine_ports(), ju=ju, k=30, band_hz=(0.5, 1.0))
    inter = sorted((m.damping, m.index) for m in sm.result.modes if m.kind == "inter-area")
    pos = [p for _, p in inter[:2]]
    assert len(pos) == 2
    h = output_rows(op, [angle_combination({7159: 1.0, 8126: -1.0})])
    inputs = ["SVC5049.Vsup", "SVC4192.Vsup"]
    b = ju[:, [s.u_index[n] for n in inputs]].toarray()
    R = sm.residues.residues(h, b)
    E = sp.diags(s.mass)
    for p in pos:
        lam = sm.pencil.eigenvalues[p]

        def g(eps, lam=lam):
            z = spla.splu(sp.csc_matrix(((lam + eps) * E - jz), dtype=complex)).solve(b.astype(complex))
            return eps * (h @ z)[0]
        eps = 1e-5 * abs(lam)
        limit = 2 * g(eps / 2) - g(eps)
        assert np.all(np.abs(R[p, 0]) > 1e-3)
        np.testing.assert_allclose(R[p, 0], limit, rtol=1e-6)


def test_coordinate_sdcs_reaches_target_on_ieee50(ieee50):
    """One SDC through coordinate_sdcs (delay 100 ms): the target damping is reached within tol, and
    the critical closed-loop eigenvalue is one of control.closed_loop's dense closed loop."""
    from analysis.control.closed_loop import closed_loop_linear
    from analysis.studies.large_system import coordinate_sdcs
    op, sm = ieee50
    s = op.system
    rk = rank_signals(op)
    j = int(np.argmin(np.abs(sm.pencil.eigenvalues - rk.mode.eigenvalue)))
    name = "th93-th137"
    sig = signal_from_name(op.case, name, s)
    h = output_rows(op, [sig])
    r = complex(sm.residues.residues(h, sm.ju[:, [s.u_index[rk.input_name]]])[j, 0, 0])
    cd = coordinate_sdcs(op, sm, [j], [("SVC44", 0, sig, r)], zeta_target=0.25, delay_s=0.1, k=20, tol=0.005)
    assert abs(cd.closed_modes[0].damping - 0.25) <= 0.005
    assert cd.open_modes[0].damping < 0.2
    lam = cd.closed_modes[0].eigenvalue
    dense = np.linalg.eigvals(closed_loop_linear(op, cd.sdcs[0].controller(), delay_s=0.1, pade_order=2,
                                                 remote_inputs=[name]).A)
    assert np.min(np.abs(dense - lam)) < 1e-8 * abs(lam)
