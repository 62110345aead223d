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
from analysis.estimation.pmu import MeasurementModel, PmuSet, state_from_voltages, synthesize_measurements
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


def test_estimate_text_reports_bad_datum_drop_and_disturbance(capsys, pmu_file):
    rc, out, _ = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "1.5", "--lambda-max", "4", "--bad-datum", "V@13@0.5=0.05",
                      "--drop-frames", "20")
    assert rc == 0
    assert "V@13 at t = 0.5 s (+0.05): lambda =" in out and "flagged" in out
    assert "1 of 151 frames prediction only: 1 without any valid channel (t = 0.2 s)" in out
    assert "large disturbance declared" in out                  # the fault at 1 s
    assert "MAPE =" in out and "per-step time: median" in out


def test_tune_lists_thesis_pairs_and_grid(capsys, pmu_file):
    rc, out, _ = _cli(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", str(pmu_file),
                      "--t-end", "0.5", "--allow-late-events", "--tune", "--json")
    rows = json.loads(out)["table"]
    pairs = [(r["alpha"], r["beta"]) for r in rows]
    for a, b, mp, ma in THESIS_TABLE_3_1:
        row = rows[pairs.index((a, b))]
        assert (row["thesis_mape_percent"], row["thesis_mae_rad"]) == (mp, ma)
    assert len(pairs) == len(set(pairs)) > 10
    assert all(r["mape_percent"] > 0 for r in rows)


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
    P_before, x_before, mem = est.P.copy(), est.x.copy(), est.memory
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
    mk, ek = accuracy(a.x_true, a.x_hat)
    assert np.all(mk >= 0) and np.all(ek <= np.pi)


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
