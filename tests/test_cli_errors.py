"""One error path: exit statuses and messages of ``factsdse`` for bad input, failed numerics and bugs.

``analysis.cli.main.main`` runs in-process; each test pins the exit status and the message (regex):
2 for bad input (``BadInputError``, an ``OSError`` on a user path, an argparse range), 3 for a
numerical failure or exhausted memory; a programming error (``KeyError``, ``TypeError``)
propagates as a traceback.  Bounds and output paths are checked before any work: tests that
must fail early replace the simulator by a function that fails the test when called.
"""
from __future__ import annotations

import json
import logging
import re
import time

import numpy as np
import pytest

import analysis.cli.pf as pf_command
import analysis.dynamics.simulate as simulate_mod
from analysis.cli.main import main
from cases.errors import BadInputError, NumericalFailure

KUNDUR_PMUS = (10, 20, 3, 13, 120, 110)


def _run(capsys, *argv):
    """(exit status, stdout, stderr); an argparse rejection counts as its SystemExit status."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def _scenario(tmp_path, body: str, name="sc.toml"):
    p = tmp_path / name
    p.write_text('case = "kundur2"\nt_end = 2.0\n' + body)
    return p


@pytest.fixture()
def no_simulation(monkeypatch):
    """Any simulation started is a test failure: the error must come before the work."""
    def forbidden(*a, **k):
        raise AssertionError("the simulation started although the input was bad")
    monkeypatch.setattr(simulate_mod, "simulate", forbidden)


@pytest.fixture()
def package_log():
    """Records of the ``analysis`` loggers, whatever the command line does to the root handlers."""
    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record)

    handler = Keep(logging.WARNING)
    logger = logging.getLogger("analysis")
    logger.addHandler(handler)
    yield records
    logger.removeHandler(handler)


@pytest.fixture()
def pmu_file(tmp_path):
    f = tmp_path / "pmus.txt"
    f.write_text("\n".join(map(str, KUNDUR_PMUS)) + "\n")
    return f


# ------------------------------------------------------------------ scenario files
@pytest.mark.parametrize("body, pattern", [
    ('[[events]]\ntype = "fault"\nbus = 3\nt = 0.5\nclear_after_s = 0.1\nimpedance_pu = 5\n',
     r"sc\.toml: events\[0\]: impedance_pu = 5, must be a pair \[r, x\] of finite numbers"),
    ("events = 5\n", r"sc\.toml: events = 5, must be an array of event tables"),
    ('[[events]]\ntype = "fault"\nbus = "3"\nt = 0.5\nclear_after_s = 0.1\n',
     r"sc\.toml: events\[0\]: bus = '3', must be an integer"),
    ('[[events]]\ntype = "load_step"\nbus = 4\nt = 0.5\nscale = "big"\n',
     r"sc\.toml: events\[0\]: scale = 'big', must be a finite number"),
    ('[[events]]\ntype = "fault"\nbus = 3\nt = 0.5\nclear_after_s = 0.1\ntrip_branch = [3, "x"]\n',
     r"sc\.toml: events\[0\]: trip_branch = \[3, 'x'\], must be a list \[from, to\]"),
    ('[[events]]\ntype = "input_step"\nname = 7\nt = 0.5\nvalue = 1.0\n',
     r"sc\.toml: events\[0\]: name = 7, must be a string"),
    ('op_mw = "high"\n', r"sc\.toml: op_mw = 'high', must be a finite number > 0"),
    ("events = [5]\n", r"sc\.toml: events\[0\]: must be a table of keys"),
])
def test_mistyped_scenario_is_bad_input_naming_file_event_and_field(capsys, tmp_path, no_simulation,
                                                                    body, pattern):
    rc, _, err = _run(capsys, "simulate", "kundur2", "--scenario", _scenario(tmp_path, body))
    assert rc == 2
    assert re.search(r"^factsdse: error: .*" + pattern, err, re.M), err


def test_scenario_t_end_1e9_is_refused_before_any_work(capsys, tmp_path, no_simulation):
    p = tmp_path / "long.toml"
    p.write_text('case = "kundur2"\nt_end = 1e9\n')
    t0 = time.perf_counter()
    rc, _, err = _run(capsys, "simulate", "kundur2", "--scenario", p)
    assert rc == 2 and time.perf_counter() - t0 < 10
    assert re.search(r"factsdse: error: t_end = 1e\+09 s at dt = 0\.00833333 s is 1\.2e\+11 steps; at most 1e\+07", err)


def test_scenario_that_is_a_folder_names_it(capsys, tmp_path):
    d = tmp_path / "dir.toml"
    d.mkdir()
    rc, _, err = _run(capsys, "simulate", "kundur2", "--scenario", d)
    assert rc == 2 and re.search(rf"factsdse: error: {re.escape(str(d))}: is a folder, expected a scenario file", err)


# ------------------------------------------------------------------ bounds on arguments
def test_sample_rate_inf_is_refused_at_once(capsys, no_simulation):
    t0 = time.perf_counter()
    rc, _, err = _run(capsys, "simulate", "kundur2", "--scenario", "kundur2-fault", "--sample-rate", "inf")
    assert rc == 2 and time.perf_counter() - t0 < 10
    assert re.search(r"argument --sample-rate: 'inf' is not a finite number \(must lie in \(0, 10000\]", err)


@pytest.mark.parametrize("argv, pattern", [
    (["--sample-rate", "200"], r"--sample-rate 200 frames/s is faster than the steps \(--dt 0\.00833333 s"),
    (["--sample-rate", "20000"], r"argument --sample-rate: 20000 must lie in \(0, 10000\] frames/s"),
    (["--dt", "0"], r"argument --dt: 0 must be > 0"),
    (["--dt", "nan"], r"argument --dt: 'nan' is not a finite number"),
    (["--dt", "1e-9"], r"t_end = 10 s at dt = 1e-09 s is 1e\+10 steps; at most 1e\+07"),
    (["--t-end", "-1"], r"argument --t-end: -1 must be > 0"),
    (["--op", "nan"], r"argument --op: 'nan' is not a finite number"),
])
def test_simulate_bounds(capsys, no_simulation, argv, pattern):
    rc, _, err = _run(capsys, "simulate", "kundur2", "--scenario", "kundur2-fault", *argv)
    assert rc == 2 and re.search(pattern, err), err


def test_op_outside_the_feasible_range_names_op(capsys):
    rc, _, err = _run(capsys, "pf", "ieee50", "--op", "nan")
    assert rc == 2 and re.search(r"argument --op: 'nan' is not a finite number", err)
    rc, _, err = _run(capsys, "pf", "ieee50", "--op", "1e6")
    assert rc == 2 and re.search(r"factsdse: error: --op = 1000000\.0 MW per swept machine of case ieee50: "
                                 r"must be a finite number in \(0, 81628\.1\] MW", err)
    rc, _, err = _run(capsys, "pf", "kundur2", "--op", "100")
    assert rc == 2 and "--op applies only to cases with an operating-point sweep; kundur2 has none" in err


@pytest.mark.parametrize("argv, pattern", [
    (["--noise", "-1"], r"argument --noise: -1 must be > 0"),
    (["--noise", "inf"], r"argument --noise: 'inf' is not a finite number"),
    (["--seed", "-3"], r"argument --seed: -3 must be >= 0"),
    (["--alpha", "0"], r"argument --alpha: 0 must lie in \(0, 1\]"),
    (["--beta", "1.5"], r"argument --beta: 1\.5 must lie in \[0, 1\]"),
    (["--lambda-max", "0"], r"argument --lambda-max: 0 must be > 0"),
    (["--q", "0"], r"argument --q: 0 must be > 0"),
    (["--p0", "nan"], r"argument --p0: 'nan' is not a finite number"),
    (["--max-blind-frames", "-1"], r"argument --max-blind-frames: -1 must be >= 0"),
    (["--drop-frames", "1,x"], r"argument --drop-frames: '1,x': expected comma-separated integers"),
])
def test_estimate_bounds(capsys, no_simulation, pmu_file, argv, pattern):
    rc, _, err = _run(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", pmu_file, *argv)
    assert rc == 2 and re.search(pattern, err), err


def test_modes_limit_and_band(capsys):
    rc, _, err = _run(capsys, "modes", "kundur2", "--limit", "0")
    assert rc == 2 and re.search(r"argument --limit: 0 must be >= 1", err)
    rc, _, err = _run(capsys, "modes", "kundur2", "--band", "2,1")
    assert rc == 2 and re.search(r"argument --band: '2,1': need finite 0 <= F1 < F2 Hz", err)


# ------------------------------------------------------------------ events after t_end
def test_events_after_t_end_are_an_error(capsys, no_simulation):
    rc, _, err = _run(capsys, "simulate", "kundur2", "--scenario", "kundur2-fault", "--t-end", "0.5")
    assert rc == 2
    assert re.search(r"kundur2-fault\.toml: 2 event action\(s\) after t_end = 0\.5 s would not happen: fault at "
                     r"bus 3 applied at t = 1 s; fault at bus 3 cleared at t = 1\.1 s .*--allow-late-events", err)


def test_allowed_late_events_are_listed_not_described(capsys, package_log):
    rc, out, _ = _run(capsys, "simulate", "kundur2", "--scenario", "kundur2-fault", "--t-end", "0.5",
                        "--allow-late-events")
    assert rc == 0
    assert "bolted three-phase fault" not in out                 # the scenario description tells of it
    assert "fault at bus 3 applied" not in out.split("not simulated")[0]
    assert re.search(r"not simulated \(t = 1 s > t_end\): fault at bus 3 applied", out)
    assert re.search(r"not simulated \(t = 1\.1 s > t_end\): fault at bus 3 cleared", out)
    assert len([r for r in package_log if "not simulated" in r.getMessage()]) == 1     # one warning
    rc, out, _ = _run(capsys, "simulate", "kundur2", "--scenario", "kundur2-fault", "--t-end", "0.5",
                      "--allow-late-events", "--json")
    res = json.loads(out)
    assert res["events"] == 0 and [s for _, s in res["late_events"]] == ["fault at bus 3 applied",
                                                                         "fault at bus 3 cleared"]


def test_library_checks_protect_python_callers(kundur2_op):
    from analysis.dynamics.events import Fault
    from analysis.dynamics.simulate import simulate
    with pytest.raises(BadInputError, match=r"sample_rate = inf frames/s, must be a finite number > 0 and <= 10000"):
        simulate(kundur2_op, [], t_end=1.0, sample_rate=float("inf"))
    with pytest.raises(BadInputError, match=r"t_end = 1e\+09 s at dt"):
        simulate(kundur2_op, [], t_end=1e9)
    with pytest.raises(BadInputError, match=r"^1 event action\(s\) after t_end = 0\.5 s would not happen: "
                                            r"fault at bus 3 cleared at t = 0\.55 s"):
        simulate(kundur2_op, [Fault(3, 0.45, 0.1)], t_end=0.5)
    tr = simulate(kundur2_op, [Fault(3, 0.45, 0.1)], t_end=0.5, allow_late_events=True)
    assert tr.meta["late_events"] == [[pytest.approx(0.55), "fault at bus 3 cleared"]]
    with pytest.raises(BadInputError, match=r"^events\[1\]: fault at bus 999 applied: bus 999 does not exist"):
        simulate(kundur2_op, [Fault(3, 0.1, 0.1), Fault(999, 0.2, 0.1)], t_end=0.5)


# ------------------------------------------------------------------ output paths
def test_plot_under_a_regular_file_fails_before_simulating_and_writes_nothing(capsys, tmp_path, no_simulation):
    blocker = tmp_path / "afile"
    blocker.write_text("a regular file: nothing can be written below it, not even by root")
    rc, _, err = _run(capsys, "simulate", "kundur2", "--scenario", "kundur2-fault",
                      "--save", tmp_path / "run.npz", "--plot", blocker / "x.png")
    assert rc == 2
    assert re.search(rf"factsdse: error: --plot {re.escape(str(blocker / 'x.png'))}: {re.escape(str(blocker))} "
                     rf"is a file, not a folder", err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.parametrize("argv, pattern", [
    (["--plot", "{tmp}/missing/x.png"], r"--plot \S+/missing/x\.png: folder \S+/missing does not exist"),
    (["--plot", "{tmp}/x.foo"], r"--plot \S+/x\.foo: unknown file type '\.foo'; use one of .*\.png"),
    (["--save", "{tmp}/o/"], r"--save \S+/o/: names a folder; give a file name, e.g. \S+/o/out\.npz"),
    (["--save", "{tmp}"], r"--save \S+: is a folder; give a file name"),
    (["--plot", "{tmp}/x.png", "--channels", "G1.delta_rel,bogus"], r"--channels: unknown channel 'bogus'"),
])
def test_simulate_output_paths_checked_first(capsys, tmp_path, no_simulation, argv, pattern):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, _, err = _run(capsys, "simulate", "kundur2", "--scenario", "kundur2-fault", *argv)
    assert rc == 2 and re.search(r"factsdse: error: " + pattern, err), err
    assert list(tmp_path.iterdir()) == []


def test_save_and_plot_written_together(capsys, tmp_path):
    rc, out, _ = _run(capsys, "simulate", "kundur2", "--scenario", "kundur2-fault", "--t-end", "1.5",
                      "--save", tmp_path / "run", "--plot", tmp_path / "fig")
    assert rc == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png", "run.npz"]        # no partial files
    assert f"trajectory: {tmp_path / 'run.npz'}" in out and f"plot: {tmp_path / 'fig.png'}" in out


def test_codegen_out_an_existing_file(capsys, tmp_path):
    f = tmp_path / "est"
    f.write_text("not a folder")
    rc, _, err = _run(capsys, "codegen", "estimator", "ieee50", "--out", f)
    assert rc == 2 and re.search(rf"factsdse: error: --out {re.escape(str(f))}: exists and is a file, not a folder",
                                 err)
    rc, _, err = _run(capsys, "codegen", "estimator", "ieee50", "--out", f / "sub")
    assert rc == 2 and re.search(rf"--out {re.escape(str(f / 'sub'))}: {re.escape(str(f))} is a file", err)


def test_batch_and_design_and_demo_out_checked_first(capsys, tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    rc, _, err = _run(capsys, "batch", "--out", blocker / "b.csv")
    assert rc == 2 and re.search(r"--out \S+/afile/b\.csv: \S+/afile is a file, not a folder", err)
    rc, _, err = _run(capsys, "design", "kundur2", "--out", blocker / "c.json")
    assert rc == 2 and re.search(r"--out \S+/afile/c\.json: \S+/afile is a file, not a folder", err)
    rc, _, err = _run(capsys, "demo", "--out", blocker)
    assert rc == 2 and re.search(r"--out \S+/afile: exists and is a file, not a folder", err)


def test_check_output_path_rules(tmp_path):
    from analysis.cli.paths import StagedOutputs, check_output_path
    assert check_output_path(tmp_path / "a", "--save", default_suffix=".npz") == tmp_path / "a.npz"
    assert check_output_path(tmp_path / "new" / "deeper", "--out", "dir") == tmp_path / "new" / "deeper"
    (tmp_path / "f.json").write_text("{}")
    check_output_path(tmp_path / "f.json", "--out")                  # overwriting a file is fine
    with pytest.raises(BadInputError, match=r"--out \S+f\.json: file exists already"):
        check_output_path(tmp_path / "f.json", "--out", exist_ok=False)
    with pytest.raises(BadInputError, match=r"--out \S+f\.json/x: \S+f\.json is a file, not a folder"):
        check_output_path(tmp_path / "f.json" / "x", "--out", "dir")
    with pytest.raises(BadInputError, match=r"--out: empty path"):
        check_output_path("", "--out")
    with pytest.raises(StopIteration):
        with StagedOutputs() as out:
            out.path(tmp_path / "g.txt").write_text("half")
            raise StopIteration
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.json"]


def test_batch_table_with_a_foreign_header_is_refused(tmp_path):
    from analysis.studies.batch import completed_keys
    t = tmp_path / "other.csv"
    t.write_text("a,b\n1,2\n")
    with pytest.raises(BadInputError, match=r"batch table \S+other\.csv: header \['a', 'b'\]\.\.\. is not the one"):
        completed_keys(t)
    t.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(BadInputError, match=r"batch table \S+other\.csv: not a"):
        completed_keys(t)
    t.write_text("")
    assert completed_keys(t) == set()


# ------------------------------------------------------------------ estimator guard
def test_all_nan_frames_are_an_error_not_a_mape(capsys, tmp_path, pmu_file):
    frames = tmp_path / "nan.csv"
    np.savetxt(frames, np.full((21, 48), np.nan), delimiter=",")
    rc, out, err = _run(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", pmu_file,
                        "--t-end", "0.2", "--allow-late-events", "--frames", frames)
    assert rc == 2 and "MAPE" not in out
    assert re.search(r"factsdse: error: no valid PMU frame in 21 frames", err)


def test_all_dropped_frames_are_an_error(capsys, pmu_file):
    rc, _, err = _run(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", pmu_file,
                      "--t-end", "0.1", "--allow-late-events", "--drop-frames", ",".join(map(str, range(11))))
    assert rc == 2 and re.search(r"factsdse: error: no valid PMU frame in 11 frames", err)


def test_blind_frames_predicted_counted_once(capsys, package_log, tmp_path, pmu_file):
    from analysis.dynamics.events import load_scenario
    from analysis.estimation.pmu import MeasurementModel, PmuSet, state_from_voltages
    from analysis.studies.estimation_study import true_trajectory
    from cases.catalog import load_case
    case = load_case("kundur2")
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    _, v, _ = true_trajectory(case, load_scenario("kundur2-fault"), t_end=0.5, allow_late_events=True)
    z = np.array([model.h(x) for x in state_from_voltages(v)])
    z[5:16, :30] = np.nan            # 18 channels left: fewer than the 26 states for 11 frames
    z[30] = np.nan                   # one empty frame
    frames = tmp_path / "f.csv"
    np.savetxt(frames, z, delimiter=",")
    package_log.clear()
    rc, out, _ = _run(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", pmu_file,
                      "--t-end", "0.5", "--allow-late-events", "--frames", frames, "--max-blind-frames", "3",
                      "--json")
    assert rc == 0
    res = json.loads(out)
    assert (res["predicted_frames"], res["no_data_frames"], res["max_blind_frames"]) == (9, 1, 3)
    assert len([r for r in package_log if "prediction only" in r.getMessage()]) == 1   # not one per frame
    rc, out, _ = _run(capsys, "estimate", "kundur2", "--scenario", "kundur2-fault", "--pmus", pmu_file,
                      "--t-end", "0.5", "--allow-late-events", "--frames", frames, "--max-blind-frames", "3")
    lines = [ln for ln in out.splitlines() if "prediction only" in ln]
    assert lines == ["  9 of 51 frames prediction only: 1 without any valid channel (t = 0.3 s), 8 with an "
                     "unobservable channel set for more than 3 frames in a row"]


def test_estimator_marks_blind_frames_and_refuses_none_observable():
    from analysis.estimation.estimator import TrackingEstimator
    from analysis.estimation.pmu import MeasurementModel, PmuSet, state_from_voltages
    from analysis.steady.powerflow import solve_power_flow
    from cases.catalog import load_case
    case = load_case("kundur2")
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    x0 = state_from_voltages(solve_power_flow(case).v)
    z = np.tile(model.h(x0), (12, 1))
    z[2:10, :30] = np.nan
    est = TrackingEstimator(model, x0, alpha=0.8, beta=0.1, P0=1e-6, Q=1e-6, R=1e-6, max_blind_frames=2)
    res = est.run(z)
    np.testing.assert_array_equal(np.flatnonzero(res.predicted), np.arange(4, 10))
    np.testing.assert_array_equal(res.x_hat[4:10], res.x_tilde[4:10])   # no update from the blind set
    assert not res.no_data.any()
    with pytest.raises(BadInputError, match=r"no valid PMU frame in 12 frames"):
        TrackingEstimator(model, x0, alpha=0.8, beta=0.1, P0=1e-6, Q=1e-6, R=1e-6).run(np.full_like(z, np.nan))


# ------------------------------------------------------------------ error families in main()
def _raise(exc):
    def command(args):
        raise exc
    return command


def test_programming_error_propagates(monkeypatch):
    monkeypatch.setattr(pf_command, "cmd_pf", _raise(KeyError(1)))
    with pytest.raises(KeyError):
        main(["pf", "kundur2"])
    monkeypatch.setattr(pf_command, "cmd_pf", _raise(TypeError("unsupported operand")))
    with pytest.raises(TypeError):
        main(["pf", "kundur2"])
    monkeypatch.setattr(pf_command, "cmd_pf", _raise(ValueError("plain ValueError: an internal contract")))
    with pytest.raises(ValueError):
        main(["pf", "kundur2"])


@pytest.mark.parametrize("exc, rc, pattern", [
    (BadInputError("bad thing"), 2, r"^factsdse: error: bad thing$"),
    (NumericalFailure("diverged"), 3, r"^factsdse: numerical failure: diverged$"),
    (PermissionError(13, "Permission denied", "/x/out.json"), 2, r"^factsdse: error: /x/out\.json: permission denied$"),
    (IsADirectoryError(21, "Is a directory", "/x/d"), 2, r"^factsdse: error: /x/d: is a directory$"),
    (FileExistsError(17, "File exists", "/x/e"), 2, r"^factsdse: error: /x/e: file exists$"),
    (NotADirectoryError(20, "Not a directory", "/x/f/g"), 2, r"^factsdse: error: /x/f/g: not a directory$"),
    (MemoryError(), 3, r"^factsdse: out of memory while running 'pf'"),
    (ModuleNotFoundError("No module named 'dask'", name="dask"), 2,
     r"^factsdse: error: the Python package 'dask' is not installed .*pip install dask"),
])
def test_error_families_map_to_exit_status(monkeypatch, capsys, exc, rc, pattern):
    monkeypatch.setattr(pf_command, "cmd_pf", _raise(exc))
    got, _, err = _run(capsys, "pf", "kundur2")
    assert got == rc and re.search(pattern, err, re.M), err


def test_synthesis_error_and_divergences_are_numerical_failures(monkeypatch, capsys):
    from analysis.dynamics.simulate import SimulationDivergence
    from analysis.steady.powerflow import PowerFlowDivergence
    from optim.lmi import SynthesisError
    for exc in (SynthesisError("pole-region LMI stalled"), SimulationDivergence("Newton diverged at t = 1 s"),
                PowerFlowDivergence("did not converge")):
        monkeypatch.setattr(pf_command, "cmd_pf", _raise(exc))
        rc, _, err = _run(capsys, "pf", "kundur2")
        assert rc == 3 and err.startswith(f"factsdse: numerical failure: {exc}")
    monkeypatch.setattr(pf_command, "cmd_pf", _raise(RuntimeError("a bug")))
    with pytest.raises(RuntimeError, match="a bug"):
        main(["pf", "kundur2"])


def test_missing_own_module_propagates(monkeypatch):
    monkeypatch.setattr(pf_command, "cmd_pf", _raise(ModuleNotFoundError("No module named 'analysis.nope'",
                                                                    name="analysis.nope")))
    with pytest.raises(ModuleNotFoundError):
        main(["pf", "kundur2"])


def test_error_classes_keep_their_builtin_bases():
    from analysis.dynamics.simulate import SimulationDivergence
    from analysis.estimation.pmu import UnobservableError
    from analysis.smallsignal.linearize import SingularJacobianError
    from analysis.steady.operating_point import InitializationError
    from analysis.steady.powerflow import PowerFlowDivergence
    from modelgen.device import DeviceInitError
    for cls in (SimulationDivergence, SingularJacobianError, PowerFlowDivergence, InitializationError):
        assert issubclass(cls, NumericalFailure) and issubclass(cls, ArithmeticError)
    for cls in (UnobservableError, DeviceInitError):
        assert issubclass(cls, BadInputError) and issubclass(cls, ValueError)
