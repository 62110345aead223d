"""Issue-16 acceptance in the nonlinear loop that runs (10 ms frames, exact delays, limits, noise).

On ieee50 (the scenarios' operating points) with the bus 7, 33, 67 and 142 faults, cases B and C at
sigma = 0.001: before the fault and from 10 s after it, V_sup is at a limit in < 1 % of the frames
and its RMS is <= 0.005 pu (B) and <= 0.01 pu (C); with the limits removed the peak rotor-angle
swing stays within 2x the limited one and V_sup is quiet again from 10 s after the fault; the
remote signal lost during the first swing keeps the loop quiet.  The controller of the previous
landing (``tests/data/tiso_sdc_limit_cycling.json``, current-magnitude local signal, no roll-off)
limit-cycles at its +/-0.1 pu limits and must fail; the controller ``design_tiso`` produces now
must pass.
"""
from __future__ import annotations

from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
LIMITS = {"B": 0.005, "C": 0.01}
FAULTS = ("fault-bus7", "fault-bus33", "fault-bus67", "fault-bus142")


def _row(controller, scenario, kind, **extra):
    from analysis.studies.case_studies import run_task
    return run_task({"scenario": scenario, "kind": kind, "controller": controller, "noise": 0.001,
                     "seed": 0, "fast_estimator": True, **extra})


def _acceptance(controller: str, scenario: str = "fault-bus7") -> list[str]:
    bad = []
    for kind in "BC":
        row = _row(controller, scenario, kind)
        for win in ("pre", "after"):
            if row[f"vsup_at_limit_{win}"] >= 0.01 or row[f"vsup_rms_{win}"] > LIMITS[kind]:
                bad.append(f"{scenario} case {kind} {win}: at limit {100 * row[f'vsup_at_limit_{win}']:.1f} %, "
                           f"RMS {row[f'vsup_rms_{win}']:.4f} pu")
    return bad


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    from analysis.control.design import design_tiso
    from cases.catalog import load_case
    out = tmp_path_factory.mktemp("design") / "ctrl.json"
    design_tiso(load_case("ieee50"), (1600, 1700, 1800), out=out)
    return str(out)


@pytest.mark.slow
def test_previous_controller_limit_cycles_in_the_loop_that_runs():
    bad = _acceptance(str(DATA / "tiso_sdc_limit_cycling.json"))
    assert any("after" in b for b in bad), "the limit-cycling controller passed the acceptance check"


@pytest.mark.slow
@pytest.mark.parametrize("scenario", FAULTS)
def test_designed_controller_is_quiet_in_the_loop_that_runs(designed, scenario):
    assert _acceptance(designed, scenario) == []


@pytest.mark.slow
def test_designed_controller_without_limits_and_with_the_remote_lost(designed):
    limited = _row(designed, "fault-bus33", "B")
    free = _row(designed, "fault-bus33", "B", vsup_limits=[-10.0, 10.0])
    assert free["peak_deg"] <= 2 * limited["peak_deg"]
    assert free["vsup_rms_after"] <= LIMITS["B"] and free["vsup_at_limit_after"] == 0
    lost = _row(designed, "fault-bus33", "C", remote_lost_at=6.0)
    assert lost["vsup_rms_after"] <= LIMITS["C"] and lost["vsup_at_limit_after"] < 0.01


def _reversals_per_s(run, t_from: float) -> float:
    """Frame-to-frame direction reversals of V_sup per second after ``t_from`` (a 1 Hz swing
    gives about 2; a frame-rate chatter up to 50)."""
    import numpy as np
    t, v = run.t, np.asarray(run.signals["Vsup"])
    m = t > t_from
    d = np.diff(v[m])
    d = d[np.abs(d) > 1e-6]
    return float(np.count_nonzero(np.sign(d[1:]) != np.sign(d[:-1])) / (t[m][-1] - t[m][0]))


@pytest.mark.slow
def test_conventional_sdc_does_not_chatter_on_the_thesis_case(tmp_path):
    """Case D on ieee50-thesis, bus-7 fault at 2x1700 MW.  The lead-lag tuned for stability alone
    (no harm bound, no roll-off) leaves a 1.17 Hz mode unstable there and chatters at the frame
    rate; the demo's design (:func:`analysis.studies.stages.conventional_design`) does not."""
    from analysis.control.closed_loop import save_controller
    from analysis.control.conventional_sdc import tune_conventional_sdc
    from analysis.steady.operating_point import operating_point
    from analysis.studies.case_studies import run_task
    from analysis.studies.stages import conventional_design
    from cases.catalog import load_case
    op = operating_point(load_case("ieee50-thesis"), 1800)
    rates, rows = {}, {}
    for name, (sdc, _) in (("old", tune_conventional_sdc(op, 0.18, signal="I44-40", accept_best=True)),
                           ("new", conventional_design(op, "I44-40"))):
        path = tmp_path / f"{name}.json"
        save_controller(sdc.controller(), path, remote_inputs=[])
        rows[name], run = run_task({"scenario": "fault-bus7", "kind": "D", "conventional": str(path),
                                    "case": "ieee50-thesis", "noise": 0.001, "seed": 0}, keep_run=True)
        rates[name] = _reversals_per_s(run, 6.0)
    assert rates["old"] > 20 and rows["old"]["vsup_at_limit_after"] > 0.2
    assert rates["new"] < 6 and rows["new"]["vsup_at_limit_after"] < 0.05


@pytest.mark.slow
def test_demo_conventional_sdc_is_quiet_on_ieee50(tmp_path):
    """Case D with the demo's conventional SDC on ieee50 meets the case-B bound from 10 s after
    the bus-7 and bus-142 faults (a lag design, which the tuner's "auto" picks there once the
    roll-off is in, latched V_sup at +0.1 pu for good), and with its limits removed after the
    bus-33 fault the swing stays within 2x the limited one and V_sup is quiet again."""
    from analysis.control.closed_loop import save_controller
    from analysis.steady.operating_point import operating_point
    from analysis.studies.case_studies import run_task
    from analysis.studies.stages import conventional_design
    from cases.catalog import load_case
    sdc, rep = conventional_design(operating_point(load_case("ieee50"), 1800), "I44-40")
    assert sdc.T1 > sdc.T2 and rep["closed_loop_damping"] > rep["open_loop_damping"] + 0.005
    path = tmp_path / "conv.json"
    save_controller(sdc.controller(), path, remote_inputs=[])
    for scenario in ("fault-bus7", "fault-bus142"):
        row = run_task({"scenario": scenario, "kind": "D", "conventional": str(path), "noise": 0.001, "seed": 0})
        assert row["vsup_rms_after"] <= LIMITS["B"] and row["vsup_at_limit_after"] < 0.01, scenario
        assert row["vsup_rms_pre"] <= LIMITS["B"] and row["vsup_at_limit_pre"] < 0.01, scenario
    # limits removed (bus 33, as for the TISO above): no hidden instability behind the limiter
    task = {"scenario": "fault-bus33", "kind": "D", "conventional": str(path), "noise": 0.001, "seed": 0}
    limited, free = run_task(task), run_task({**task, "vsup_limits": [-10.0, 10.0]})
    assert free["peak_deg"] <= 2 * limited["peak_deg"]
    assert free["vsup_rms_after"] <= LIMITS["B"] and free["vsup_at_limit_after"] == 0
