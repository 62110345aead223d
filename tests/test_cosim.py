"""Closed-loop co-simulation: SDC fed by true or estimated signals through a transport delay.

* Linear vs nonlinear: the damping identified (matrix pencil) from a small-disturbance
  nonlinear run with the true signal equals the closed-loop eigenvalue of the linear
  model (Pade delay) within 1 percentage point.
* Case C (estimated wide-area signal) tracks case B (true signal) within 2 points.
"""
from __future__ import annotations

import numpy as np
import pytest

from analysis.control.closed_loop import closed_loop_linear
from analysis.control.conventional_sdc import tune_conventional_sdc
from analysis.control.cosim import LoopConfig, run_closed_loop, signal_function
from analysis.dynamics.events import Fault, InputPulse
from analysis.smallsignal.identification import oscillation_metrics
from analysis.smallsignal.modal import modal_analysis
from analysis.steady.operating_point import operating_point
from optim.controller import Controller


def _remote_sdc(op, signal="I139-145"):
    """A lead-lag SDC on a remote signal (the residue-angle design of the conventional SDC)."""
    sdc, _ = tune_conventional_sdc(op, zeta_target=0.165, signal=signal)
    return sdc.controller()


def _identified(run, t_last, f_target):
    delta, _ = run.trajectory.channel("G93.delta_rel")
    return oscillation_metrics(run.trajectory.t, delta, t_last, f_target)


def test_signal_functions_match_the_linearized_outputs(ieee50_case):
    from modelgen.outputs import angle_combination, branch_current, output_function
    op = operating_point(ieee50_case, 1700)
    f, _ = output_function(op.system, [branch_current(ieee50_case, 63, 66),
                                       angle_combination({93: 1, 110: 1, 137: -1, 140: -1})])
    ref = np.asarray(f(op.z0)).ravel()
    v = op.power_flow.v
    assert signal_function(ieee50_case, "I63-66")(v) == pytest.approx(ref[0], rel=1e-12)
    assert signal_function(ieee50_case, "th93+th110-th137-th140")(v) == pytest.approx(ref[1], rel=1e-12)


def test_bad_input_is_rejected_before_simulating(ieee50_case):
    op = operating_point(ieee50_case, 1700)
    K = Controller(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.1]], ["I44-45"], ["SVC44.Vsup"])
    with pytest.raises(ValueError, match="must be A, B, C or D"):
        LoopConfig("E", K)
    with pytest.raises(ValueError, match="needs a controller"):
        LoopConfig("B", None)
    with pytest.raises(ValueError, match="not controller inputs"):
        run_closed_loop(op, [], LoopConfig("B", K, remote_inputs=("I63-66",)), t_end=0.1)
    with pytest.raises(ValueError, match="multiple of the PMU period"):
        run_closed_loop(op, [], LoopConfig("B", K), t_end=0.105)
    with pytest.raises(ValueError, match="not a signal name"):
        signal_function(ieee50_case, "Q63-66")
    with pytest.raises(ValueError, match="no in-service branch"):
        signal_function(ieee50_case, "I1-145")


@pytest.mark.slow
@pytest.mark.parametrize("signal,remote", [("I44-45", False), ("I139-145", True)])
def test_nonlinear_small_disturbance_matches_the_closed_loop_eigenvalue(ieee50_case, signal, remote):
    op = operating_point(ieee50_case, 1700)
    K = _remote_sdc(op, signal)
    lin = closed_loop_linear(op, K, remote_inputs=[signal] if remote else [], delay_s=0.1)
    res = modal_analysis(lin)
    from analysis.studies.thesis import thesis_mode
    mode = thesis_mode(res)
    cfg = LoopConfig("B", K, remote_inputs=(signal,) if remote else (), delay_s=0.1)
    pulse = InputPulse("G93.Tm", t=1.0, duration=0.1, delta=0.02)
    run = run_closed_loop(operating_point(ieee50_case, 1700), [pulse], cfg, t_end=25.0)
    got = _identified(run, 1.1, mode.freq_hz)
    assert abs(got["damping"] - mode.damping) < 0.01, (got, mode.damping)
    assert abs(got["freq_hz"] - mode.freq_hz) < 0.01 * mode.freq_hz


@pytest.mark.slow
@pytest.mark.parametrize("op_mw,bus", [(1700, 7), (1800, 33)])
@pytest.mark.parametrize("sigma", [0.001, 0.01])
def test_estimated_signal_tracks_the_true_signal(ieee50_case, op_mw, bus, sigma):
    op = operating_point(ieee50_case, op_mw)
    from analysis.studies.case_studies import critical_frequency
    K = _remote_sdc(op, "I139-145")
    events = [Fault(bus, 5.0, 0.1)]
    f_target = critical_frequency(op)[0]
    out = {}
    for kind in ("B", "C"):
        cfg = LoopConfig(kind, K, remote_inputs=("I139-145",), noise_sigma=sigma, seed=1)
        run = run_closed_loop(operating_point(ieee50_case, op_mw), events, cfg, t_end=20.0)
        out[kind] = _identified(run, 5.1, f_target)
    assert abs(out["B"]["damping"] - out["C"]["damping"]) < 0.02, out


def test_active_power_signal_from_the_pmu_equals_the_network_value(ieee50_case):
    """P44-45 computed from the PMU phasors at bus 44 (noise-free frames) equals
    Re(V_44 conj(I_44-45)) of the network, and the co-simulation's signal function."""
    from analysis.estimation.pmu import MeasurementModel, case_placement, state_from_voltages
    op = operating_point(ieee50_case, 1700)
    mm = MeasurementModel(ieee50_case, case_placement(ieee50_case))
    v = op.power_flow.v
    z = mm.h(state_from_voltages(v[None, :])[0])
    ir = mm.channel_index(next(c for c in mm.channels if c.startswith("Ir@44-45")))
    ii = mm.channel_index(next(c for c in mm.channels if c.startswith("Ii@44-45")))
    vm, va = mm.channel_index("V@44"), mm.channel_index("theta@44")
    p_pmu = z[vm] * (np.cos(z[va]) * z[ir] + np.sin(z[va]) * z[ii])
    pos = ieee50_case.bus_index()
    i = np.array([z[ir] + 1j * z[ii]])[0]
    assert p_pmu == pytest.approx(float(np.real(v[pos[44]] * np.conj(i))), abs=1e-12)
    assert p_pmu == pytest.approx(signal_function(ieee50_case, "P44-45")(v), abs=1e-12)
