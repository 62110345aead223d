"""The Dask batch runner: rows written as they finish, reruns skip finished tasks, failures recorded."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from analysis.cli.main import main as cli_main
from analysis.smallsignal.identification import oscillation_metrics
from analysis.studies.batch import run_batch, task_key
from analysis.studies.case_studies import run_task

pytest.importorskip("dask.distributed")

SCENARIO = """
name = "short-kundur2"
case = "kundur2"
t_end = 2.0

[[events]]
type = "fault"
bus = 3
t = 0.5
clear_after_s = 0.05
"""


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_batch_keeps_finished_rows_and_skips_them_on_rerun(tmp_path):
    sc = tmp_path / "short.toml"
    sc.write_text(SCENARIO)
    out = tmp_path / "batch.csv"
    first = [{"scenario": str(sc), "kind": "A", "seed": 0, "f_target": 0.6, "monitor": "G11"}]
    run_batch(first, out, n_workers=1)
    rows = _rows(out)
    assert len(rows) == 1 and rows[0]["kind"] == "A" and not rows[0]["error"]
    # the row's numbers are those of the same task run here, and its peak is the one read off
    # the trajectory by hand (deviation of G11's angle from its pre-fault mean, after clearing)
    row, run = run_task(first[0], keep_run=True)
    for key in ("peak_deg", "settling_s", "damping", "freq_hz", "effort"):
        assert float(rows[0][key]) == pytest.approx(row[key], rel=1e-9, nan_ok=True), key
    tr = run.trajectory
    delta = tr.channel("G11.delta_rel")[0]
    t_clear = 0.55
    dev = delta - delta[tr.t < t_clear - 0.2].mean()
    peak = np.degrees(np.abs(dev[tr.t >= t_clear]).max())
    assert float(rows[0]["peak_deg"]) == pytest.approx(peak, rel=1e-12)
    assert peak > 1e-3                                           # the fault did swing G11
    # an "interrupted" batch: the finished task is not run again, the new ones are
    more = first + [{"scenario": str(sc), "kind": "A", "seed": 1, "f_target": 0.6, "monitor": "G11"},
                    {"scenario": str(tmp_path / "missing.toml"), "kind": "A", "seed": 0}]
    run_batch(more, out, n_workers=2)
    rows = _rows(out)
    assert len(rows) == 3
    assert rows[0]["task"] == task_key(first[0])                 # the first row is untouched
    errors = [r for r in rows if r["error"]]
    assert len(errors) == 1 and "missing.toml" in errors[0]["error"]


def test_batch_cli_rejects_bad_input_before_running(tmp_path, capsys):
    assert cli_main(["batch", "--scenarios", "fault-bus999", "--out", str(tmp_path / "x.csv")]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    assert cli_main(["batch", "--cases", "BC", "--out", str(tmp_path / "x.csv")]) == 2
    assert "need --controller" in capsys.readouterr().err
    assert cli_main(["batch", "--cases", "B", "--controller", str(tmp_path / "no.json"),
                     "--out", str(tmp_path / "x.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


def _ringdown(f=0.55, zeta=0.07, a=0.02, y0=0.3, t1=2.0):
    omega_d = 2 * np.pi * f                               # damped frequency f, damping ratio zeta
    sigma = zeta * omega_d / np.sqrt(1 - zeta ** 2)
    t = np.arange(0.0, 40.0, 0.001)
    tau = np.clip(t - t1, 0.0, None)
    return t, y0 + np.where(t >= t1, a * np.exp(-sigma * tau) * np.sin(omega_d * tau), 0.0), sigma, omega_d


def test_ringdown_metrics_of_a_damped_sinusoid_equal_the_closed_form():
    """y = y0 for t < t1, y0 + A e^{-sigma tau} sin(omega tau) after (tau = t - t1): the batch
    row's metrics against closed forms.  Peak: d/dtau = 0 at tau* = atan(omega/sigma)/omega;
    damping zeta = sigma/sqrt(sigma^2 + omega^2), frequency omega/(2 pi) (the matrix pencil on
    an exact exponential is exact to rounding); settling: the last time |y - y0| > 0.1 peak lies
    within half a period before the envelope A e^{-sigma tau} falls to 0.1 peak."""
    f, zeta, a, t1 = 0.55, 0.07, 0.02, 2.0
    t, y, sigma, omega_d = _ringdown(f, zeta, a, 0.3, t1)
    out = oscillation_metrics(t, y, t1, f_target=0.6)
    tau_star = math.atan(omega_d / sigma) / omega_d
    peak = a * math.exp(-sigma * tau_star) * math.sin(omega_d * tau_star)
    assert out["peak_deg"] == pytest.approx(math.degrees(peak), rel=1e-5)   # 1 ms grid: 1 - cos(omega 0.5 ms) < 2e-6
    assert out["freq_hz"] == pytest.approx(f, rel=1e-6)
    assert out["damping"] == pytest.approx(zeta, rel=1e-6)
    tau_env = math.log(a / (0.1 * peak)) / sigma
    assert tau_env - 0.5 / f - 0.001 <= out["settling_s"] <= tau_env + 0.001


def test_ringdown_without_a_mode_near_the_target_gives_nan():
    """Rounding-level matrix-pencil modes (energy 1e-31 against 3e-3 for a pure 0.55 Hz ringdown)
    near a 2 Hz target are not reported: the energy floor leaves NaN."""
    t, y, _, _ = _ringdown()
    far = oscillation_metrics(t, y, 2.0, f_target=2.0)
    assert math.isnan(far["damping"]) and math.isnan(far["freq_hz"])


class _Captured(Exception):
    pass


def test_task_case_overrides_the_scenario_case(monkeypatch):
    """fault-bus33 names ieee50; a task with ``case`` simulates that case (the demo on
    ieee50-thesis), at the scenario's operating point; the demo's tasks all carry its case."""
    import analysis.control.cosim as cosim
    from analysis.dynamics.events import load_scenario
    from analysis.studies.stages import case_tasks
    seen = {}

    def fake_run(op, events, cfg, *, t_end, **kw):
        seen.update(case=op.case.name, events=events, t_end=t_end)
        raise _Captured

    monkeypatch.setattr(cosim, "run_closed_loop", fake_run)
    sc = load_scenario("fault-bus33")
    assert sc.case == "ieee50"
    for case in ("ieee50-thesis", None):
        seen.clear()
        task = {"scenario": "fault-bus33", "kind": "A", "f_target": 0.26, **({"case": case} if case else {})}
        with pytest.raises(_Captured):
            run_task(task)
        assert seen["case"] == f"{case or 'ieee50'}@{sc.op_mw:g}" and seen["t_end"] == sc.t_end
    tasks = case_tasks({"tiso": "k.json", "conventional": "c.json"}, "ieee50-thesis")
    assert tasks and all(t["case"] == "ieee50-thesis" for t in tasks)
    assert all("case" not in t for t in case_tasks({"tiso": "k.json", "conventional": "c.json"}))
    # a failed TISO design leaves cases A (no SDC) and D (conventional) to run
    only = case_tasks({"conventional": "c.json"}, "ieee50-thesis")
    assert only and {t["kind"] for t in only} == {"A", "D"}
