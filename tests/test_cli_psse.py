"""``--raw/--dyr/--overlay`` on the commands and ``python -m cases.convert --raw``: PSS/E files
through the whole pipeline (power flow, modes, signals), and the case folder the converter writes."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA_SKIP

from analysis.cli.main import main
from cases.convert import main as convert_main
from cases.store import read_case

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "andes"
pytestmark = pytest.mark.skipif(not (DATA / "kundur.raw").is_file(), reason=DATA_SKIP)
OVERLAY = """
[[svc]]
bus = 7
model = "svc_type1"
mva_base = 200.0
Bmax = 1.0
Bmin = -1.0
K = 100.0
T5 = 0.05
T1 = 0.0
T2 = 0.0
T3 = 0.0
T4 = 0.0

[pmus]
buses = [1, 7, 9]
source = "a test placement"
"""


def _cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_pf_and_modes_on_raw_dyr(capsys):
    rc, out, _ = _cli(capsys, "pf", "--raw", DATA / "ieee14.raw", "--json")
    assert rc == 0
    rc, out, _ = _cli(capsys, "modes", "--raw", DATA / "kundur.raw", "--dyr", DATA / "kundur_gencls.dyr", "--json")
    assert rc == 0
    res = json.loads(out)
    assert res["residual_g"] < 1e-10 and len(res["modes"]) == 3


def test_full_ieee14_dyr_with_compound_source_exciters(capsys):
    """ieee14's full DYR (ESST3A with K_I = 0.435 on GENROU, EXST1, ST2CUT, IEEEST, TGOV1, IEEEG1):
    converted and initialized to an equilibrium, its electromechanical modes stable."""
    rc, out, _ = _cli(capsys, "modes", "--raw", DATA / "ieee14.raw", "--dyr", DATA / "ieee14.dyr", "--json")
    assert rc == 0
    res = json.loads(out)
    assert max(res["residual_f"], res["residual_g"]) < 1e-8 and res["n_states"] == 69
    assert all(m["damping"] > 0.1 for m in res["modes"])


def test_limit_violated_at_the_power_flow_point_from_the_command_line(capsys, tmp_path):
    """A TGOV1 whose V_max lies below its machine's valve position: the default run stops naming the
    device; --on-limit-violation widen widens it, lists it and goes on."""
    dyr = tmp_path / "ieee14_low_vmax.dyr"
    text = (DATA / "ieee14.dyr").read_text()
    old = "      1 'TGOV1'  1    0.50000E-01  0.50000E-01   1.0500      0.30000"
    assert old in text
    dyr.write_text(text.replace(old, "      1 'TGOV1'  1    0.50000E-01  0.50000E-01   0.40000      0.30000"))
    rc, _, err = _cli(capsys, "modes", "--raw", DATA / "ieee14.raw", "--dyr", dyr)
    assert rc != 0 and "TGOV1 GOV1: the operating point needs a valve position" in err
    rc, out, err = _cli(capsys, "modes", "--raw", DATA / "ieee14.raw", "--dyr", dyr, "--on-limit-violation", "widen",
                        "--json")
    assert rc == 0 and "1 limit(s) violated" in err and "TGOV1 GOV1 (bus 1, id 1): VMAX 0.4 -> " in err
    assert max(json.loads(out)["residual_f"], json.loads(out)["residual_g"]) < 1e-8
    # the same policy for a simulation: refused by default, widened with the option
    sc = tmp_path / "fault.toml"
    sc.write_text('name = "f"\ncase = "ieee14"\nt_end = 0.5\n\n[[events]]\ntype = "fault"\nbus = 4\nt = 0.1\n'
                  'clear_after_s = 0.05\n')
    args = ("simulate", "--raw", DATA / "ieee14.raw", "--dyr", dyr, "--scenario", sc, "--save", tmp_path / "t.npz")
    rc, _, err = _cli(capsys, *args)
    assert rc != 0 and "TGOV1 GOV1: the operating point needs a valve position" in err
    rc, _, err = _cli(capsys, *args, "--on-limit-violation", "widen")
    assert rc == 0 and "TGOV1 GOV1 (bus 1, id 1): VMAX 0.4 -> " in err and (tmp_path / "t.npz").exists()


def test_signals_with_an_overlay_svc(capsys, tmp_path):
    ov = tmp_path / "ov.toml"
    ov.write_text(OVERLAY)
    rc, out, _ = _cli(capsys, "signals", "--raw", DATA / "kundur.raw", "--dyr", DATA / "kundur_gencls.dyr",
                      "--overlay", ov, "--mode-hz", "0.49")
    assert rc == 0 and "mode-shape" in out


def test_zip_loads_from_the_command_line(capsys):
    rc, out, _ = _cli(capsys, "modes", "--raw", DATA / "kundur.raw", "--dyr", DATA / "kundur_gencls.dyr",
                      "--loads", "zip", "--json")
    assert rc == 0 and json.loads(out)["residual_g"] < 1e-10


def test_dyr_without_raw_is_refused(capsys):
    rc, _, err = _cli(capsys, "modes", "--dyr", DATA / "kundur_gencls.dyr")
    assert rc != 0 and "--dyr needs --raw" in err


def test_convert_writes_a_case_folder(tmp_path):
    ov = tmp_path / "ov.toml"
    ov.write_text(OVERLAY)
    out = tmp_path / "kundur_cls"
    assert convert_main(["--raw", str(DATA / "kundur.raw"), "--dyr", str(DATA / "kundur_gencls.dyr"),
                         "--overlay", str(ov), "--out", str(out)]) == 0
    case = read_case(out)
    assert case.machines.rows == 4 and set(case.machines["model"]) == {"gencls"}
    assert case.svcs.rows == 1 and int(case.svcs["bus"][0]) == 7
    assert [int(x) for x in (out / "pmus.txt").read_text().split() if x.isdigit()] == [1, 7, 9]
    assert np.all(case.buses["v_mag"] > 0.9)


def test_overlay_errors_name_the_file(tmp_path):
    from cases.errors import CaseDataError
    from cases.psse.overlay import apply_overlay, read_overlay
    bad = tmp_path / "bad.toml"
    bad.write_text("[svcs]\nbus = 1\n")
    with pytest.raises(CaseDataError, match=r"bad\.toml: unknown section\(s\) \['svcs'\]"):
        read_overlay(bad)
    from cases.psse.convert import from_psse
    from cases.psse.raw import read_raw
    case = from_psse(read_raw(DATA / "kundur.raw"))
    with pytest.raises(CaseDataError, match=r"ov: \[pmus\] buses \[99\] are not buses"):
        apply_overlay(case, {"pmus": {"buses": [99]}}, "ov")
    for rating in (0.0, -5.0, "200"):
        with pytest.raises(CaseDataError, match=r"ov: SVC 1 \(bus 7\): mva_base = .*must be > 0 MVA"):
            apply_overlay(case, {"svc": [{"bus": 7, "model": "svc_type1", "mva_base": rating}]}, "ov")
    # the overlay's PMU placement travels with the in-memory case (no pmus.txt is written)
    from analysis.estimation.pmu import case_placement
    with_pmus, buses = apply_overlay(case, {"pmus": {"buses": [1, 7, 9]}}, "ov")
    assert buses == [1, 7, 9] and case_placement(with_pmus).buses == (1, 7, 9)


def test_conventional_sdc_on_an_imported_grid_at_its_own_critical_mode(capsys, tmp_path):
    """kundur (RAW + full DYR) with an overlay SVC: its critical inter-area mode is at 0.68 Hz, outside
    the thesis's 0.2-0.35 Hz band, so the design stops asking for --mode-hz; with mode_hz the
    residue-angle SDC is designed on that mode and the closed loop (eigenvalues of the full linear
    model with the controller) has the damping the design reports."""
    import argparse

    import numpy as np

    from analysis.cli.common import load_case_arg
    from analysis.control.closed_loop import closed_loop_linear
    from analysis.control.conventional_sdc import tune_conventional_sdc
    from analysis.smallsignal.modal import ModeNotFound
    from analysis.steady.operating_point import operating_point
    ov = tmp_path / "ov.toml"
    ov.write_text(OVERLAY)
    case = load_case_arg(argparse.Namespace(case=None, data=None, raw=str(DATA / "kundur.raw"),
                                            dyr=str(DATA / "kundur_full.dyr"), on_unsupported="error",
                                            loads="bus", overlay=str(ov), json=False, verbose=0, op=None))
    op = operating_point(case, None)
    with pytest.raises(ModeNotFound, match="give --mode-hz"):
        tune_conventional_sdc(op, 0.10)
    sdc, rep = tune_conventional_sdc(op, 0.10, mode_hz=0.68, accept_best=True)
    assert abs(rep["open_loop"].imag / (2 * np.pi) - 0.683) < 0.002
    lam = np.linalg.eigvals(closed_loop_linear(op, sdc.controller()).A)
    zeta = -lam.real / np.abs(lam)
    near = lam[np.argmin(np.abs(lam - rep["closed_loop"]))]
    assert abs(near - rep["closed_loop"]) < 1e-6 and zeta[np.argmin(np.abs(lam - near))] > 0.09
    assert lam.real.max() < 1e-6
    ov.write_text(OVERLAY + '\n[sweep]\nmachines = [1]\np_mw = [600, 700, 800]\nbalance = "slack"\n'
                  'default_op_mw = 700\n')
    rc, _, err = _cli(capsys, "design", "--raw", DATA / "kundur.raw", "--dyr", DATA / "kundur_full.dyr",
                      "--overlay", ov, "--ops", "700", "--method", "residue", "--out", tmp_path / "c.json")
    assert rc == 2 and "give --mode-hz" in err and not (tmp_path / "c.json").exists()


@pytest.mark.slow
def test_robust_tiso_design_on_an_imported_grid(capsys, tmp_path):
    """kundur (RAW + full DYR, governors and exciters) with an overlay SVC and PMUs: the TISO design
    at its own 0.68 Hz mode ends with a written controller verified three ways (before the full-model
    refinement the LMI's solver error or its unstable result ended the design here); the figures
    printed are checked against an independent eigenvalue computation of the closed loop, and the
    nonlinear check pulses the governor's reference (the machines' Tm is a governor output)."""
    import argparse

    from analysis.cli.common import load_case_arg
    from analysis.control.closed_loop import closed_loop_linear
    from analysis.steady.operating_point import operating_point
    ov = tmp_path / "ov.toml"
    ov.write_text(OVERLAY.replace("buses = [1, 7, 9]", "buses = [1, 2, 3, 4, 7, 9]")
                  + '\n[sweep]\nmachines = [2]\np_mw = [600, 700, 800]\nbalance = "slack"\ndefault_op_mw = 700\n')
    out = tmp_path / "k.json"
    rc, text, err = _cli(capsys, "design", "--raw", DATA / "kundur.raw", "--dyr", DATA / "kundur_full.dyr",
                         "--overlay", ov, "--ops", "700", "--mode-hz", "0.68", "--zeta", "0.12", "--out", out,
                         "--json")
    assert rc == 0, err
    doc = json.loads(text)
    nl = doc["synthesis"]["nonlinear_verification"]
    assert nl and all(r["pulse"].startswith("GOV") and r["b_at_limit"] == 0 for r in nl)
    case = load_case_arg(argparse.Namespace(case=None, data=None, raw=str(DATA / "kundur.raw"),
                                            dyr=str(DATA / "kundur_full.dyr"), on_unsupported="error",
                                            loads="bus", overlay=str(ov), json=False, verbose=0, op=None))
    op = operating_point(case, 700)
    for row in doc["verification"]:
        lam = np.linalg.eigvals(closed_loop_linear(op, out, remote_lost=row["remote_lost"]).A)
        assert lam.real.max() < 1e-6
        zeta = -lam.real / np.abs(lam)
        f = np.abs(lam.imag) / (2 * np.pi)
        near = np.argmin(np.abs(f - row["critical_freq_hz"]) + np.abs(zeta - row["critical_damping"]))
        assert abs(zeta[near] - row["critical_damping"]) < 1e-6
        assert row["critical_damping"] >= (0.08 if row["remote_lost"] else 0.12) - 0.01
