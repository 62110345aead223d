"""What the library picks from a case instead of a study's constants: the critical mode (one
selector, one error type), the SVC a controller drives, the reference machine, the loop defaults."""
from __future__ import annotations

import re

import pytest

from analysis.control.spec import DESIGN, LOOP, RESIDUE_DESIGN, ZETA_LOST_MAX, LoopSpec
from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.modal import ModeNotFound, modal_analysis, select_mode
from analysis.smallsignal.signals import CRITICAL_BAND_HZ, find_critical_mode
from analysis.steady.devices import device_bus, reference_machine, svc_input, the_svc
from analysis.studies.thesis import SWEPT_MACHINES, thesis_mode
from cases.errors import BadInputError


@pytest.fixture(scope="module")
def res(ieee50_op1700):
    return modal_analysis(linearize(ieee50_op1700))


def _by_hand(res, band, machines=()):
    """The criteria written out over every mode, independently of select_mode."""
    c = [m for m in res.modes if m.kind == "inter-area" and band[0] <= m.freq_hz <= band[1]
         and (not machines or set(machines) & set(m.groups[0] + m.groups[1]))]
    return min(c, key=lambda m: m.damping)


def test_the_three_selectors_are_select_mode_with_their_criteria(res):
    assert res.critical("inter-area") is min((m for m in res.modes if m.kind == "inter-area"),
                                             key=lambda m: m.damping)
    assert find_critical_mode(res) is _by_hand(res, CRITICAL_BAND_HZ)
    assert thesis_mode(res) is _by_hand(res, (0.2, 0.35), SWEPT_MACHINES)
    assert thesis_mode(res) is select_mode(res, band_hz=(0.2, 0.35), machines=SWEPT_MACHINES)
    near = find_critical_mode(res, mode_hz=1.0)
    assert near is min(res.modes, key=lambda m: abs(m.freq_hz - 1.0))


def test_no_match_is_one_error_type_listing_the_nearest_inter_area_modes(res):
    ia = sorted((m for m in res.modes if m.kind == "inter-area"), key=lambda m: (max(2.0 - m.freq_hz, 0), m.damping))
    for call in (lambda: find_critical_mode(res, band_hz=(2.0, 2.5)),
                 lambda: thesis_mode(res, band=(2.0, 2.5)),
                 lambda: thesis_mode(res, area1=("G999",)),
                 lambda: res.critical("no-such-kind")):
        with pytest.raises(ModeNotFound, match="nearest inter-area modes: ") as err:
            call()
        assert isinstance(err.value, BadInputError)
        assert len(re.findall(r"\d+\.\d\d % @ \d\.\d{3} Hz \(G\d+", str(err.value))) == 3
    with pytest.raises(ModeNotFound) as err:
        find_critical_mode(res, band_hz=(2.0, 2.5))
    first = ia[0]
    assert f"{100 * first.damping:.2f} % @ {first.freq_hz:.3f} Hz" in str(err.value).split("nearest")[1]
    assert "give --mode-hz" in str(err.value)


def test_the_svc_comes_from_the_case(ieee50_op1700, kundur2_op):
    assert the_svc(ieee50_op1700) == "SVC44" and svc_input(ieee50_op1700) == "SVC44.Vsup"
    assert device_bus(ieee50_op1700, "SVC44") == 44
    with pytest.raises(BadInputError, match=r"kundur2: .* 0 FACTS devices \(none\); name the one meant"):
        the_svc(kundur2_op)
    with pytest.raises(BadInputError, match="no exogenous input 'SVC7.Vsup'"):
        svc_input(ieee50_op1700, "SVC7")


def test_reference_machine_is_the_slack_bus_machine(ieee50_case, kundur2_case):
    assert ieee50_case.slack_bus == 145
    assert reference_machine(ieee50_case, ["G93", "G145", "G1"], [93, 145, 1]) == "G145"
    assert reference_machine(kundur2_case, ["G2", "G1"], [2, 1]) == "G1"
    assert reference_machine(ieee50_case, ["G93", "G1"], [93, 1]) == "G93"      # none at the slack: the first
    assert reference_machine(ieee50_case, [], []) == ""


def test_loop_and_design_defaults_once():
    assert (LOOP.delay_s, LOOP.pade_order, LOOP.ts, LOOP.compute_frames, LOOP.vsup_limits) == \
        (0.1, 2, 0.01, 1, (-0.1, 0.1))
    assert DESIGN.loop == LoopSpec(pade_order=4) and RESIDUE_DESIGN.loop == LOOP
    assert DESIGN.zeta_lost_target() == min(DESIGN.zeta, ZETA_LOST_MAX) == 0.08
    assert DESIGN.zeta_lost_target(0.05) == 0.05
    file_loop = LoopSpec.from_meta({"delay_s": 0.2, "vsup_limits": [-0.05, 0.05]})
    assert file_loop == LoopSpec(delay_s=0.2, vsup_limits=(-0.05, 0.05))
    assert LoopSpec.from_meta({}) == LOOP


def test_cli_svc_option_names_the_controlled_device(capsys):
    from analysis.cli.main import main
    assert main(["signals", "ieee50", "--svc", "SVC7"]) == 2
    assert "no exogenous input 'SVC7.Vsup' (FACTS devices: SVC44)" in capsys.readouterr().err
    assert main(["signals", "kundur2"]) == 2
    assert "0 FACTS devices (none); name the one meant (--svc" in capsys.readouterr().err
