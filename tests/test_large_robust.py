"""The robust multi-plant SDC on the sparse pencil (analysis.studies.large_robust) on ieee50, against
independent dense computations: the sparse transfer function against the reduced state-space model
of analysis.smallsignal.linearize, the modal plant's realization against that model, the generalized
closed_loop_pencil against the LeadLagSDC path, the robust closed loop against the dense closed loop of
analysis.control.closed_loop; (slow) the ACTIVSg2000 design over two load levels."""
from __future__ import annotations

import numpy as np
import pytest

from analysis.control.closed_loop import signal_from_name
from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.signals import rank_signals
from analysis.steady.operating_point import operating_point
from analysis.studies.large_robust import modal_plant, scaled_load_case, sparse_transfer
from analysis.studies.large_system import closed_loop_pencil, coordinate_sdcs, output_rows
from cases.catalog import load_case
from cases.errors import BadInputError
from optim.controller import Controller
from optim.plant import frequency_response
from tests.conftest import needs_data

SIGNAL = "th93-th137"


@pytest.fixture(scope="module")
def ieee50(ieee50_sparse):
    op, sm = ieee50_sparse
    s = op.system
    rk = rank_signals(op)
    sig = signal_from_name(op.case, SIGNAL, s)
    h = output_rows(op, [sig])[0]
    b = sm.ju[:, [s.u_index[rk.input_name]]].toarray()[:, 0]
    j = int(np.argmin(np.abs(sm.pencil.eigenvalues - rk.mode.eigenvalue)))
    return op, sm, rk, sig, h, b, j


def test_sparse_transfer_equals_dense_state_space(ieee50):
    """h (jwE - J)^-1 b by sparse LU == C (jwI - A)^-1 B + D of the reduced dense model."""
    op, sm, rk, sig, h, b, _ = ieee50
    lin = linearize(op, [rk.input_name], [sig])
    f = np.array([0.05, 0.3, 0.77, 1.9])
    G = sparse_transfer(sm.jz, sm.mass, b, h, f)
    dense = np.array([(lin.C @ np.linalg.solve(2j * np.pi * x * np.eye(lin.A.shape[0]) - lin.A, lin.B)
                       + lin.D)[0, 0] for x in f])
    np.testing.assert_allclose(G, dense, rtol=1e-8)
    assert np.min(np.abs(dense)) > 1e-4


def test_modal_plant_matches_the_dense_transfer_function(ieee50):
    """The modal plant (all band modes kept, fixed-pole remainder) against the dense model on 0.1-2 Hz,
    at frequencies of neither grid of the fit nor the error report; its realization reproduces the
    reported modal response."""
    op, sm, rk, sig, h, b, j = ieee50
    mp = modal_plant(sm, b, h, j, keep_hz=(0.1, 2.0), fraction=0.0)
    assert mp.eigenvalues.size == sm.pencil.eigenvalues.size
    np.testing.assert_allclose(frequency_response(mp.plant, mp.check_hz)[:, 0, 0], mp.modal, rtol=1e-9)
    lin = linearize(op, [rk.input_name], [sig])
    f = np.linspace(0.13, 1.97, 23)
    dense = np.array([(lin.C @ np.linalg.solve(2j * np.pi * x * np.eye(lin.A.shape[0]) - lin.A, lin.B)
                       + lin.D)[0, 0] for x in f])
    err = np.max(np.abs(frequency_response(mp.plant, f)[:, 0, 0] - dense)) / np.max(np.abs(dense))
    assert err < 0.02
    assert mp.relative_error < 0.02
    # the truncation rule drops modes and the error it reports grows, but stays that of a usable model
    few = modal_plant(sm, b, h, j, keep_hz=(0.2, 0.8), fraction=0.05)
    assert 1 <= few.eigenvalues.size < mp.eigenvalues.size
    assert j in [int(np.argmin(np.abs(sm.pencil.eigenvalues - x))) for x in few.eigenvalues]


def test_general_controller_in_closed_loop_pencil_equals_lead_lag_path(ieee50):
    """A LeadLagSDC and the same lead-lag as a plain Controller give bit-identical pencils."""
    from analysis.control.conventional_sdc import residue_angle_design
    op, sm, rk, sig, h, b, j = ieee50
    r = complex(sm.residues.residues(h[None], b[:, None])[j, 0, 0])
    sdc = residue_angle_design(r, sm.pencil.eigenvalues[j], 0.3, signal=SIGNAL, svc=rk.input_name.partition(".")[0])
    k = sdc.controller()
    K = Controller(k.A, k.B, k.C, k.D, [SIGNAL], [rk.input_name])
    for delay in (0.0, 0.1):
        J1, m1, n1 = closed_loop_pencil(op, sm.jz, sm.ju, [(sdc, h)], delay_s=delay)
        J2, m2, n2 = closed_loop_pencil(op, sm.jz, sm.ju, [(K, h)], delay_s=delay)
        assert J1.shape == J2.shape and (J1 != J2).nnz == 0
        assert np.array_equal(m1, m2) and n1 == n2
    with pytest.raises(BadInputError, match="one measured signal"):
        closed_loop_pencil(op, sm.jz, sm.ju, [(Controller(k.A, np.hstack([k.B, k.B]), k.C, np.hstack([k.D, k.D])),
                                               h)])
    with pytest.raises(BadInputError, match="loop 0: 'SVC9.Vsup' is not an input"):
        closed_loop_pencil(op, sm.jz, sm.ju, [(Controller(k.A, k.B, k.C, k.D, [SIGNAL], ["SVC9.Vsup"]), h)])


def test_scaled_load_case_scales_loads_and_non_slack_generation():
    case = load_case("ieee50")
    new = scaled_load_case(case, 0.9)
    slack = case.buses["kind"] == 1
    np.testing.assert_array_equal(new.buses["p_load"], 0.9 * case.buses["p_load"])
    np.testing.assert_array_equal(new.buses["q_load"], 0.9 * case.buses["q_load"])
    np.testing.assert_array_equal(new.buses["p_gen"][~slack], 0.9 * case.buses["p_gen"][~slack])
    np.testing.assert_array_equal(new.buses["p_gen"][slack], case.buses["p_gen"][slack])
    with pytest.raises(BadInputError, match="factor = -1"):
        scaled_load_case(case, -1)


@pytest.mark.slow
def test_robust_sdc_on_ieee50_verified_by_the_dense_closed_loop(ieee50):
    """design_robust_sdc on ieee50 (one SDC, two load levels): its critical closed-loop eigenvalue on
    the sparse pencil is one of the dense closed loop's (analysis.control.closed_loop_linear), as is
    every other band eigenvalue, and the band's largest real part is the dense one's."""
    from analysis.control.closed_loop import closed_loop_linear
    from analysis.studies.large_robust import design_robust_sdc
    from analysis.studies.large_study import LargeDesign
    op, sm, rk, sig, h, b, j = ieee50
    r = complex(sm.residues.residues(h[None], b[:, None])[j, 0, 0])
    cd = coordinate_sdcs(op, sm, [j], [(rk.input_name.partition(".")[0], 0, sig, r)], zeta_target=0.25,
                         delay_s=0.1, k=20)
    design = LargeDesign(sm, [j], None, cd, None)
    op2 = operating_point(scaled_load_case(op.case, 1.02))
    rd = design_robust_sdc(design, [op, op2], load_factors=[1.0, 1.02], k=20)
    assert rd.controller.input_names == (SIGNAL,) and rd.controller.output_names == (rk.input_name,)
    for o, r_ in zip((op, op2), rd.ops):
        dense = np.linalg.eigvals(closed_loop_linear(o, rd.controller, delay_s=0.1, pade_order=2,
                                                     remote_inputs=[SIGNAL]).A)
        band = dense[(dense.imag > 2 * np.pi * 0.1) & (dense.imag < 2 * np.pi * 2.0)]
        # every band eigenvalue of the sparse robust closed loop is one of the dense closed loop's
        assert r_.robust_band.size > 20
        assert max(np.min(np.abs(dense - x)) / abs(x) for x in r_.robust_band) < 1e-8
        assert np.min(np.abs(dense - r_.robust.eigenvalue)) < 1e-8 * abs(r_.robust.eigenvalue)
        assert np.isclose(band.real.max(), r_.robust_max_real, atol=1e-8) and r_.robust_max_real < 0
        # the controller moved the critical mode (the check is not of the open loop)
        assert np.min(np.abs(r_.robust_band - r_.open_loop.eigenvalue)) > 1e-3


def test_demo_robust_is_refused_for_a_small_case(capsys, tmp_path):
    from analysis.cli.main import main
    rc = main(["demo", "kundur2", "--robust", "--out", str(tmp_path / "r")])
    assert rc == 2
    assert "--robust belongs to the large-system study (--case activsg2000), not to 'kundur2'" \
        in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@needs_data("psse", "ACTIVSg2000.RAW")
@pytest.mark.slow
def test_activsg2000_robust_sdc_over_two_load_levels():
    """ACTIVSg2000 (a few minutes): the report section of the robust SDC of the first coordinated SVC
    over the base case and 0.95 x load.  The LMI reaches its region on the modal plants; on the full
    sparse closed loop the critical mode is at the target within 0.5 points at both load levels, at
    least as damped as with the lead-lag, the modal plant's prediction within 0.5 points of it, and
    no band eigenvalue is in the right half plane."""
    from analysis.studies.large_study import HV_KV, _robust_section, build_activsg2000, design_sdcs
    raw, case, op = build_activsg2000()
    design = design_sdcs(op, [b.I for b in raw.buses if b.BASKV >= HV_KV])
    summary: dict = {}
    lines = _robust_section(case, op, design, 30, summary, None)
    rs = summary["robust_sdc"]
    assert rs["method"] == "lmi" and rs["svc"] == design.coordinated.sdcs[0].svc
    assert any("Robust SDC of" in ln for ln in lines) and len(rs["ops"]) == 2
    for r in rs["ops"]:
        assert r["robust"] >= rs["zeta_min"] - 0.005
        assert r["robust"] >= r["lead_lag"] > r["open"]
        assert abs(r["robust_modal_plant"] - r["robust"]) < 0.005
        assert r["robust_max_real"] < 0 and r["modal_error"] < 0.1 and r["mac"]["robust"] > 0.5
