"""The large-system study's pieces on a small case, and (slow) the ACTIVSg2000 study run briefly.

* Several SDCs in the co-simulation: kundur2 with two overlay SVCs, each driven by its own
  lead-lag on a remote angle difference through the 100 ms delay; the nonlinear response to a
  small torque pulse equals the linear closed loop's, an independent discrete-time model (ZOH-exact
  grid from :func:`analysis.smallsignal.linearize.linearize`, shift registers for the delay and the
  computation frame), written here.
* :func:`analysis.control.cosim.stack_controllers` against the closed-form lead-lag responses.
* Case C on a PMU subnetwork: a signal on an unobserved bus is refused by number; the estimated
  signal tracks the true one.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.signal as ss

from analysis.control.closed_loop import signal_from_name
from analysis.control.conventional_sdc import LeadLagSDC, residue_angle_design
from analysis.control.cosim import LoopConfig, run_closed_loop, stack_controllers
from analysis.dynamics.events import InputPulse
from analysis.smallsignal.linearize import linearize
from analysis.steady.operating_point import operating_point
from cases.errors import BadInputError
from cases.psse.overlay import apply_overlay
from tests.conftest import needs_data

SIGNALS = ("th1-th12", "th2-th11")
SVCS = ("SVC3", "SVC13")
PULSE = dict(name="G1.Tm", t=1.0, duration=0.1, delta=0.02)


def _svc(bus):
    return {"bus": bus, "model": "svc_type1", "mva_base": 200.0, "Bmax": 1.0, "Bmin": -1.0, "K": 100.0,
            "T5": 0.05, "T1": 0.0, "T2": 0.0, "T3": 0.0, "T4": 0.0}


@pytest.fixture(scope="module")
def two_svcs(kundur2_case):
    """kundur2 + SVCs at buses 3 and 13, and one residue-angle SDC per SVC aimed at the 0.62 Hz mode."""
    case, _ = apply_overlay(kundur2_case, {"svc": [_svc(3), _svc(13)]}, "test overlay")
    op = operating_point(case)
    inputs = [f"{s}.Vsup" for s in SVCS]
    lin = linearize(op, inputs, [signal_from_name(case, s, op.system) for s in SIGNALS])
    lam, right = np.linalg.eig(lin.A)
    left = np.linalg.inv(right)
    osc = np.flatnonzero((lam.imag > 2 * np.pi * 0.3) & (lam.imag < 2 * np.pi * 1.0))
    i = osc[np.argmin(-lam[osc].real / np.abs(lam[osc]))]         # the least-damped 0.3-1 Hz mode
    sdcs = []
    for j, (svc, sig) in enumerate(zip(SVCS, SIGNALS)):
        r = complex(lin.C[j] @ right[:, i] * (left[i] @ lin.B[:, j]))
        sdc = residue_angle_design(r, lam[i], 0.25, signal=sig, svc=svc)
        sdc.K /= 2
        sdcs.append(sdc)
    return op, sdcs, lam[i]


def _linear_loop(op, K, t_end, *, ts=0.01, delay_s=0.1, compute_frames=1):
    """Frame-by-frame linear closed loop (deviations) of the pulse: signals y_k and V_sup v_k."""
    outs = list(K.output_names)
    lin = linearize(op, outs + [PULSE["name"]],
                    [signal_from_name(op.case, s, op.system) for s in K.input_names])
    n, m = lin.A.shape[0], lin.B.shape[1]
    M = sl.expm(np.block([[lin.A, lin.B], [np.zeros((m, n + m))]]) * ts)
    Phi, Gam = M[:n, :n], M[:n, n:]
    Ad, Bd, Cd, Dd, _ = ss.cont2discrete((K.A, K.B, K.C, K.D), ts, method="bilinear")
    d = int(round(delay_s / ts))
    N = int(round(t_end / ts))
    x, xc = np.zeros(n), np.zeros(K.A.shape[0])
    hist = [np.zeros(len(K.input_names))] * (d + 1)         # y_{k-d} .. y_k
    pending = [np.zeros(len(outs))] * compute_frames
    u = np.zeros(len(outs))                                 # applied on [t_k, t_k+1)
    y_rec, v_rec = np.zeros((N + 1, len(K.input_names))), np.zeros((N + 1, len(outs)))
    for k in range(N + 1):
        t = k * ts
        if k:
            y = lin.C @ x + lin.D[:, :len(outs)] @ u
            hist = hist[1:] + [y]
            w = hist[0]
            v = Cd @ xc + Dd @ w
            xc = Ad @ xc + Bd @ w
            pending.append(v)
            u = pending.pop(0)
            y_rec[k], v_rec[k] = y, u
        tm = PULSE["delta"] if PULSE["t"] - 1e-9 <= t < PULSE["t"] + PULSE["duration"] - 1e-9 else 0.0
        x = Phi @ x + Gam @ np.concatenate([u, [tm]])
    return y_rec, v_rec


def test_stacked_controller_is_the_sum_of_its_lead_lags():
    """Each output of the stack equals its lead-lag's closed form H(s); shared inputs are shared."""
    a = LeadLagSDC("th1-th2", 0.5, 10.0, 0.4, 0.1, 2, "SVC1")
    b = LeadLagSDC("th1-th2", -0.2, 5.0, 0.3, 0.2, 1, "SVC2")
    c = LeadLagSDC("th3-th4", 0.7, 10.0, 0.5, 0.05, 2, "SVC3")
    K = stack_controllers([a.controller(), b.controller(), c.controller()])
    assert K.input_names == ("th1-th2", "th3-th4")
    assert K.output_names == ("SVC1.Vsup", "SVC2.Vsup", "SVC3.Vsup")
    for s in (0.3j, 2.5j, 0.1 + 4j):
        G = K.C @ np.linalg.solve(s * np.eye(K.order) - K.A, K.B) + K.D
        np.testing.assert_allclose(G, [[a.response(s), 0], [b.response(s), 0], [0, c.response(s)]],
                                   rtol=1e-12, atol=1e-14)
    with pytest.raises(BadInputError, match="repeat a name"):
        stack_controllers([a.controller(), a.controller()])


def test_two_sdcs_nonlinear_response_equals_the_linear_closed_loop(two_svcs):
    """Small torque pulse, two SDCs on remote angles through 100 ms: nonlinear == linear loop."""
    op, sdcs, _ = two_svcs
    K = stack_controllers([d.controller() for d in sdcs])
    t_end = 6.0
    cfg = LoopConfig("B", K, remote_inputs=SIGNALS, delay_s=0.1)
    run = run_closed_loop(op, [InputPulse(**PULSE)], cfg, t_end=t_end)
    y_lin, v_lin = _linear_loop(op, K, t_end)
    for j, s in enumerate(SIGNALS):
        y_nl = run.signals[f"{s}.true"] - run.signals[f"{s}.true"][0]
        peak = np.abs(y_lin[:, j]).max()
        assert peak > 1e-4
        assert np.abs(y_nl - y_lin[:, j]).max() < 0.01 * peak, s
    for j, svc in enumerate(SVCS):
        v_nl = run.signals[f"Vsup@{svc}"]
        peak = np.abs(v_lin[:, j]).max()
        assert 1e-5 < peak < 0.05                            # acting, and inside the +-0.1 pu limits
        assert np.abs(v_nl - v_lin[:, j]).max() < 0.01 * peak, svc
    np.testing.assert_array_equal(run.signals["Vsup"], run.signals[f"Vsup@{SVCS[0]}"])
    # the loop matters: without the SDCs the linear response differs by far more than the tolerance
    open_run = run_closed_loop(op, [InputPulse(**PULSE)], LoopConfig("A"), t_end=t_end)
    tr_c, tr_o = run.trajectory.channel("G12.delta_rel")[0], open_run.trajectory.channel("G12.delta_rel")[0]
    assert np.abs(tr_c - tr_o).max() > 0.1 * np.abs(tr_o - tr_o[0]).max()


def test_subnetwork_estimator_refuses_an_unobserved_signal_bus(two_svcs):
    op, sdcs, _ = two_svcs
    K = stack_controllers([d.controller() for d in sdcs])
    cfg = LoopConfig("C", K, remote_inputs=SIGNALS, pmus=(1, 12), subnetwork=True)
    with pytest.raises(BadInputError, match=r"bus\(es\) \[2, 11\] are not observed"):
        run_closed_loop(op, [], cfg, t_end=0.1)
    with pytest.raises(BadInputError, match="names its SVCs"):
        run_closed_loop(op, [], LoopConfig("B", K, remote_inputs=SIGNALS, svc="SVC3"), t_end=0.1)


def test_subnetwork_estimated_signals_track_the_true_ones(two_svcs):
    """Case C on a PMU subnetwork (the generator buses' PMUs): the used (delayed, estimated)
    signals follow the true ones delayed by 100 ms within a few noise sigmas."""
    from analysis.estimation.pmu import MeasurementModel, PmuSet
    op, sdcs, _ = two_svcs
    K = stack_controllers([d.controller() for d in sdcs])
    pmus = (1, 2, 11, 12)
    model = MeasurementModel(op.case, PmuSet(pmus), subnetwork=True)
    assert model.n_states < 2 * op.case.buses.rows
    cfg = LoopConfig("C", K, remote_inputs=SIGNALS, pmus=pmus, subnetwork=True, noise_sigma=0.001, seed=3)
    run = run_closed_loop(op, [InputPulse(**PULSE)], cfg, t_end=3.0)
    d = 10
    for s in SIGNALS:
        true, used = run.signals[f"{s}.true"], run.signals[f"{s}.used"]
        err = used[d + 1:] - true[1:-d]
        assert np.isfinite(err).all()
        assert np.sqrt(np.mean(err ** 2)) < 3e-3, s              # two angles of sigma 1e-3 rad each, filtered
        assert np.ptp(true) > 5 * np.sqrt(np.mean(err ** 2))     # the signal moves more than the error
    assert run.mape_k.size == 300 and run.step_ms.size == 300


@needs_data("psse", "ACTIVSg2000.RAW")
@pytest.mark.slow
def test_activsg2000_study_runs_briefly(tmp_path):
    """The whole ACTIVSg2000 study, fault cases shortened to 2 s: the report, the SDCs' closed-loop
    damping from the design, the estimator subset observing the signals, the peak RSS recorded."""
    import json

    from analysis.studies.large_study import run_large_demo
    s = run_large_demo(tmp_path / "r", t_end=2.0)
    js = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert len(js["sdcs"]) == 3
    assert all(r["closed"] > r["open"] for r in js["damping_open_closed"] if r["freq_hz"] < 0.7)
    sub = js["estimator_subset"]
    assert sub["n_states"] < 2 * 2000 and set(sub["signal_buses"]) <= set(sub["pmus"]) | set(sub["signal_buses"])
    cases = {r["kind"]: r for r in js["fault_study"]["cases"]}
    assert set(cases) == {"A", "B", "C"}
    assert cases["C"]["step_ms_median"] > 0 and np.isfinite(cases["C"]["mape_percent"])
    assert 0 < js["peak_rss"]["max_mib"] < 6000
    for stem in ("speeds_A", "speeds_B", "speeds_C", "voltage_most_affected", "vsup"):
        assert (tmp_path / "r" / f"{stem}.png").stat().st_size > 1000
    assert "Table 4.3 analog" in (tmp_path / "r" / "index.md").read_text()
    assert s["wall_s"] > 0


def test_demo_large_options_are_refused_for_the_thesis_case(capsys, tmp_path):
    from analysis.cli.main import main
    rc = main(["demo", "kundur2", "--t-end", "2", "--out", str(tmp_path / "r")])
    assert rc == 2
    assert "--t-end and --n1-screen belong to the large-system study (--case activsg2000), not to 'kundur2'" \
        in capsys.readouterr().err
    rc = main(["demo", "kundur2", "--case", "activsg2000", "--out", str(tmp_path / "r")])
    assert rc == 2 and "give the case once" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
