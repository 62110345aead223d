"""The demo's report tables with a failed case-study row (a diverged simulation has no noise, no V_sup)."""
from analysis.studies.stages import _noise_label, _vsup_table

FAILED = {"scenario": "fault-bus33", "kind": "A", "noise": None, "noise_type": None, "remote_lost_at": None,
          "error": "SimulationDivergence: t = 12.5000 s"}
DONE = {"scenario": "fault-bus7", "kind": "D", "noise": 0.001, "noise_type": "white", "remote_lost_at": None,
        "vsup_rms_pre": 0.0011, "vsup_peak_pre": 0.004, "vsup_at_limit_pre": 0.0,
        "vsup_rms_first_swing": 0.0802, "vsup_peak_first_swing": 0.1, "vsup_at_limit_first_swing": 0.44,
        "vsup_rms_last5": 0.003, "vsup_peak_last5": 0.009, "vsup_at_limit_last5": 0.0}


def test_a_failed_row_is_left_out_of_the_vsup_table_and_labelled_in_the_damping_table(tmp_path):
    summary = {"case_studies": [dict(FAILED, kind="D"), DONE]}
    _vsup_table(summary, tmp_path)
    lines = summary["terminal_lines"]
    assert lines[-1] == "    fault-bus7 D 0.001 white  0.0011 (0.0) | 0.0802 (44.0) | 0.0030 (0.0)"
    assert not any("fault-bus33" in line for line in lines)
    assert (tmp_path / "vsup_table.csv").read_text().count("\n") == 2          # header + one row
    assert _noise_label(FAILED) == "-" and _noise_label(DONE) == "0.001 white"
