"""Tests of analysis.cli.estimate and analysis.studies.estimation_study.

References: MAPE/MAE written out here from eqs. 3.25-3.28 on a TrackingEstimator run (the
estimator itself is tested against filterpy in tests/test_estimator.py); eq. 3.23 evaluated
here from H and the estimator's covariance; the graph rule of observability (a bus is seen
when it has a PMU or is adjacent to one).
"""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from analysis.cli.main import main
from analysis.dynamics.events import load_scenario
from analysis.estimation.codegen import find_compiler
from analysis.estimation.estimator import TrackingEstimator
from analysis.estimation.pmu import BadDatum, MeasurementModel, PmuSet, state_from_voltages, synthesize_measurements
from analysis.studies.estimation_study import accuracy, rho_of_channel, run_estimation, true_trajectory
from analysis.studies.thesis import THESIS_TABLE_3_1
from cases.catalog import load_case

KUNDUR_PMUS = (10, 20, 3, 13, 120, 110)


@pytest.fixture()
def pmu_file(tmp_path):
    f = tmp_path / "pmus.txt"
    f.write_text("\n".join(map(str, KUNDUR_PMUS)) + "\n")
    return f


def _cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_estimate_json_matches_metrics_written_out(capsys, pmu_file):
    rc, out, _ = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "1.5", "--seed", "3", "--json")
    assert rc == 0
    res = json.loads(out)
    for key in ("mape_percent", "mae_rad", "n_states", "n_measurements", "step_ms_median"):
        assert key in res
    assert (res["n_states"], res["n_measurements"], res["frames"]) == (26, 48, 151)
    # the same run by hand: eqs. 3.25-3.28 with numpy
    case = load_case("kundur2")
    t, v, _ = true_trajectory(case, load_scenario("kundur2-fault"), t_end=1.5)
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    z, _ = synthesize_measurements(model, v, 1e-3, seed=3)
    x = state_from_voltages(v)
    est = TrackingEstimator(model, x[0], alpha=0.8, beta=0.1, P0=1e-6, Q=1e-6, R=1e-6).run(z)
    vm, vh = x[:, 13:], est.x_hat[:, 13:]
    mape = np.mean(np.mean(np.abs((vm - vh) / vm), axis=1) * 100)
    dth = np.abs(np.angle(np.exp(1j * (x[:, :13] - est.x_hat[:, :13]))))
    assert res["mape_percent"] == pytest.approx(mape, rel=1e-12)
    assert res["mae_rad"] == pytest.approx(dth.mean(), rel=1e-12)


def _hand_run(case, t_end, seed, *, alpha=0.8, beta=0.1, bad_data=(), dropped=(), lambda_max=np.inf):
    """The CLI's estimate written out: true trajectory, frames (R = sigma^2 = Q = P0 = 1e-6), EKF."""
    t, v, _ = true_trajectory(case, load_scenario("kundur2-fault"), t_end=t_end, allow_late_events=t_end < 1.1)
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    z, _ = synthesize_measurements(model, v, 1e-3, seed=seed, bad_data=bad_data, dropped=dropped)
    x = state_from_voltages(v)
    est = TrackingEstimator(model, x[0], alpha=alpha, beta=beta, P0=1e-6, Q=1e-6, R=1e-6,
                            lambda_max=lambda_max).run(z)
    return t, model, x, est


def _mape_mae(x, x_hat, nb=13):
    """Eqs. 3.25-3.28 with numpy: mean over frames of the mean over buses."""
    mape = np.mean(np.mean(np.abs((x[:, nb:] - x_hat[:, nb:]) / x[:, nb:]), axis=1) * 100)
    mae = np.mean(np.abs(np.angle(np.exp(1j * (x[:, :nb] - x_hat[:, :nb])))))
    return mape, mae


def test_estimate_text_reports_the_numbers_of_a_hand_run(capsys, pmu_file, kundur2_case):
    """The printed lambda of the bad datum, the flag, MAPE/MAE, the disturbance steps and the
    NaN frame equal those of the estimator run by hand on the same frames."""
    rc, out, _ = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "1.5", "--seed", "3", "--lambda-max", "4", "--bad-datum", "V@13@0.5=0.05",
                      "--drop-frames", "20")
    assert rc == 0
    t, model, x, est = _hand_run(kundur2_case, 1.5, 3, bad_data=(BadDatum("V@13", 50, 0.05),), dropped=(20,),
                                 lambda_max=4.0)
    assert t[50] == pytest.approx(0.5) and t[20] == pytest.approx(0.2)
    lam = est.lam[50, model.channel_index("V@13")]
    assert lam > 4.0                                            # eq. 3.22: flagged
    m = re.search(r"V@13 at t = 0\.5 s \(\+0\.05\): lambda = (\S+), flagged", out)
    assert m and m.group(1) == f"{lam:.2f}"
    m = re.search(r"MAPE = (\S+) %   MAE = (\S+) rad", out)
    mape, mae = _mape_mae(x, est.x_hat)
    assert m and (m.group(1), m.group(2)) == (f"{mape:.4f}", f"{mae:.5f}")
    dist = t[est.disturbance]
    assert dist.size and dist[0] >= 1.0                         # the fault at 1 s, nothing before it
    assert f"large disturbance declared in {dist.size} step(s), t = {dist[0]:g} .. {dist[-1]:g} s" in out
    no_data = t[est.no_data]
    assert no_data.tolist() == pytest.approx([0.2])
    assert "1 of 151 frames prediction only: 1 without any valid channel (t = 0.2 s)" in out


def test_tune_rows_equal_hand_runs_for_the_thesis_pairs(capsys, pmu_file, kundur2_case):
    """The table covers the (alpha, beta) pairs of thesis Table 3.1 (published inputs), each
    pair once, and its MAPE/MAE for a pair equal the estimator run by hand with that pair."""
    rc, out, _ = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "0.5", "--seed", "3", "--allow-late-events", "--tune", "--json")
    assert rc == 0
    rows = json.loads(out)["table"]
    pairs = [(r["alpha"], r["beta"]) for r in rows]
    assert len(pairs) == len(set(pairs))
    assert {(a, b) for a, b, _, _ in THESIS_TABLE_3_1} <= set(pairs)
    for a, b in ((0.8, 0.1), (0.1, 0.9), (0.3, 0.5)):
        _, _, x, est = _hand_run(kundur2_case, 0.5, 3, alpha=a, beta=b)
        row = rows[pairs.index((a, b))]
        mape, mae = _mape_mae(x, est.x_hat)
        assert (row["mape_percent"], row["mae_rad"]) == pytest.approx((mape, mae), rel=1e-12), (a, b)


def test_bad_input_messages(capsys, tmp_path, pmu_file):
    bad = tmp_path / "bad.txt"
    bad.write_text("10\n20\n777\n")
    rc, _, err = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(bad))
    assert rc == 2 and "line 3: bus 777 is not a bus of case 'kundur2'" in err
    # unobservable: one PMU sees only its own bus and the neighbours
    one = tmp_path / "one.txt"
    one.write_text("10\n")
    rc, _, err = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(one),
                      "--t-end", "0.2", "--allow-late-events")
    assert rc == 2 and "is not observable" in err and "unobservable bus(es)" in err
    case = load_case("kundur2")
    seen = {10} | {int(b) for f, t, st in zip(case.branches["from_bus"], case.branches["to_bus"],
                                              case.branches["status"]) if st == 1 and 10 in (f, t)
                   for b in (f, t)}
    expected = sorted(set(int(b) for b in case.buses["number"]) - seen)
    assert f"unobservable bus(es) {expected}" in err
    rc, _, err = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--t-end", "0.2",
                      "--allow-late-events")
    assert rc == 2 and re.search(r"case 'kundur2' ships no PMU placement .*--pmus FILE", err)
    # frames file: wrong width, and a NaN-only frame (prediction only, reported)
    frames = tmp_path / "frames.csv"
    z = np.full((21, 48), 1.0)
    np.savetxt(frames, z[:, :47], delimiter=",")
    rc, _, err = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "0.2", "--allow-late-events", "--frames", str(frames))
    assert rc == 2 and "line 1: frame has 47 fields, expected 48 channels" in err
    case = load_case("kundur2")
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    t, v, _ = true_trajectory(case, load_scenario("kundur2-fault"), t_end=0.2, allow_late_events=True)
    z = np.array([model.h(x) for x in state_from_voltages(v)])
    z[5] = np.nan
    np.savetxt(frames, z, delimiter=",")
    rc, out, _ = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "0.2", "--allow-late-events", "--frames", str(frames))
    assert rc == 0 and "1 of 21 frames prediction only: 1 without any valid channel (t = 0.05 s)" in out
    rc, _, err = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "0.1", "--allow-late-events", "--frames", str(frames))
    assert rc == 2 and "21 frames, the simulation has 11" in err
    rc, _, err = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "0.2", "--allow-late-events", "--bad-datum", "V@13")
    assert rc == 2 and "expected CHANNEL@TIME=SIZE" in err
    rc, _, err = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "0.2", "--allow-late-events", "--bad-datum", "V@99@0.1=0.1")
    assert rc == 2 and "no channel 'V@99'" in err


def test_rho_terms_equal_the_estimators_normalised_innovation():
    case = load_case("kundur2")
    t, v, _ = true_trajectory(case, load_scenario("kundur2-fault"), t_end=0.5, allow_late_events=True)
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    x = state_from_voltages(v)
    z, _ = synthesize_measurements(model, v, 1e-3, seed=2)
    est = TrackingEstimator(model, x[0], alpha=0.8, beta=0.1, P0=1e-6, Q=1e-6, R=1e-6)
    est.run(z[:-1])
    P_before = est.P.copy()
    r = est.step(z[-1])
    ch = "Ir@3-101#1"
    i = model.channel_index(ch)
    terms = rho_of_channel(model, r.x_tilde, ch, 1e-6, p_post=P_before)
    nu = z[-1, i] - model.h(r.x_tilde)[i]
    assert r.lam[i] == pytest.approx(nu / terms["rho"], rel=1e-9)
    assert terms["q_term"] == pytest.approx(1e-6 * np.sum(model.H_dense(r.x_tilde)[i] ** 2))


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler: the C engine cannot be built")
def test_c_engine_equals_python_engine_through_the_pipeline():
    case = load_case("kundur2")
    t, v, _ = true_trajectory(case, load_scenario("kundur2-fault"), t_end=1.5)
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    kw = dict(sigma=1e-3, seed=4, lambda_max=4.0)
    a = run_estimation(model, t, v, **kw)
    b = run_estimation(model, t, v, engine="c", **kw)
    assert np.abs(a.x_hat - b.x_hat).max() < 1e-9
    assert (a.mape, a.mae) == pytest.approx((b.mape, b.mae), rel=1e-9)
    np.testing.assert_array_equal(a.flagged, b.flagged)
    assert (a.mape, a.mae) == pytest.approx(_mape_mae(a.x_true, a.x_hat), rel=1e-12)


def test_accuracy_equals_eqs_3_25_and_3_27_by_hand():
    """Two frames, two buses (angles first): numbers worked out on paper, one angle error across
    +-pi (3.1 vs -3.1 rad is 2 pi - 6.2 = 0.0832 rad apart, not 6.2)."""
    x_true = np.array([[3.1, 0.0, 1.0, 0.5], [0.1, -0.2, 2.0, 1.0]])
    x_hat = np.array([[-3.1, 0.1, 1.1, 0.5], [0.1, 0.0, 2.0, 0.9]])
    mk, ek = accuracy(x_true, x_hat)
    np.testing.assert_allclose(mk, [5.0, 5.0], rtol=1e-12)                # (10 % + 0)/2, (0 + 10 %)/2
    np.testing.assert_allclose(ek, [(2 * np.pi - 6.2 + 0.1) / 2, 0.1], rtol=1e-12)


@pytest.mark.slow
@pytest.mark.skipif(find_compiler() is None, reason="no C compiler: the Monte Carlo uses the C estimator")
def test_bad_datum_monte_carlo_through_dask():
    from analysis.estimation.pmu import case_placement
    from analysis.studies.estimation_study import bad_datum_monte_carlo
    case = load_case("ieee50")
    t, v, _ = true_trajectory(case, load_scenario("fault-bus7"), t_end=21.0)
    model = MeasurementModel(case, case_placement(case))
    hi = bad_datum_monte_carlo(model, t, v, q=1e-8, n_runs=40, workers=2)
    lo = bad_datum_monte_carlo(model, t, v, q=1e-6, n_runs=40, workers=2, use_dask=False)
    assert hi["detection_rate"] == 1.0 and hi["replaced"] == 40       # thesis: detected in every run
    assert lo["detection_rate"] < 0.5                                 # thesis Q: lambda ~ 1.1 < 2
    assert hi["false_alarm_rate_channel"] < 0.1


class _Stop(Exception):
    pass


def test_thesis_study_studies_the_case_it_is_given(monkeypatch, tmp_path):
    """The Section 3.4 study runs on the caller's case (ieee50 by default), not a fixed one."""
    import analysis.studies.estimation_study as es
    seen = []

    def fake(case, scenario, **kw):
        seen.append(case.name)
        raise _Stop

    monkeypatch.setattr(es, "true_trajectory", fake)
    for arg, name in ((None, "ieee50"), ("ieee50-thesis", "ieee50-thesis"), (load_case("kundur2"), "kundur2")):
        with pytest.raises(_Stop):
            es.thesis_study(tmp_path, **({} if arg is None else {"case": arg}))
        assert seen[-1] == name
