"""Imported PSS/E cases against ANDES 2.0's stored results (ANDES is not needed here): electromechanical
modes (docs/studies/andes_modes.csv, by docs/studies/andes_modes.py) and faults with a line trip in the
time domain (docs/studies/andes_tds_<case>.csv, by docs/studies/andes_tds.py).

The DYR files are reduced to their machine records (GENROU, GENCLS).  Our machines follow PSS/E's
swing equation (mechanical power over speed); ANDES's take a constant torque, so the comparison
removes the resulting damping term :math:`P_{m0}/(2H)` from our state matrix (the study's
``ours_in_andes_form``), and checks the PSS/E form separately: same frequencies, more damping.
Tolerance: the issue's 0.5 % in frequency and 0.5 points of damping; found: 1e-4 and 1e-3.
"""
from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import pytest
from conftest import DATA_SKIP

STUDY = Path(__file__).resolve().parents[1] / "docs" / "studies" / "andes_modes.py"
_spec = importlib.util.spec_from_file_location("andes_modes_study", STUDY)
study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(study)
pytestmark = pytest.mark.skipif(not (study.DATA / "andes" / "kundur.raw").is_file(), reason=DATA_SKIP)


def _stored():
    out: dict = {}
    with study.CSV.open() as fh:
        for r in csv.DictReader(line for line in fh if not line.startswith("#")):
            out.setdefault(r["case"], []).append((float(r["freq_hz"]), float(r["damping_pct"])))
    return out


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n.startswith("npcc") else n
                                  for n in study.CASES])
def test_modes_match_andes(name, tmp_path):
    raw, dyr = study.CASES[name]
    ref = _stored()[name]
    mine, andes_form = study.ours(study.DATA / raw, study.machine_dyr(study.DATA / dyr, tmp_path / "m.dyr"))
    assert len(andes_form) == len(ref)
    for (fa, za), (fo, zo), (fp, zp) in zip(ref, andes_form, mine):
        assert fo == pytest.approx(fa, rel=1e-4) and zo == pytest.approx(za, abs=1e-3)
        # PSS/E's speed effect: the same frequency within 0.2 %, never less damping
        assert fp == pytest.approx(fa, rel=2e-3) and zp >= za - 1e-6


_tspec = importlib.util.spec_from_file_location("andes_tds_study", STUDY.parent / "andes_tds.py")
tds = importlib.util.module_from_spec(_tspec)
_tspec.loader.exec_module(tds)

#: case -> (max angle rad, max V pu) of ours in ANDES's swing form against the stored ANDES traces:
#: about twice what was found (docs/validation.md section 7), all within the issue's 0.01 rad / 0.005 pu
AGREE = {
    "kundur_genrou": (2e-4, 2e-4),         # found 5.8e-5, 7.4e-5
    "kundur_ieeex1_wide": (2e-4, 2e-4),    # found 7.3e-5, 7.4e-5
    "npcc_no_exciters": (3e-4, 2e-4),      # found 6.9e-5, 3.2e-5
    "ieee14": (3e-4, 5e-4),                # found 9.5e-5, 1.9e-4
    "npcc_full": (5e-3, 2e-3),             # found 1.9e-3, 7.8e-4 (its IEEEX1s; without them 7e-5)
    "wecc": (2e-4, 2e-4),                  # found 7.0e-5, 3.9e-5 (IEEEG1 left out)
    "wecc_ieeeg1_wide": (5e-4, 2e-4),      # found 1.8e-4, 3.9e-5
}
SLOW = {"npcc_full", "npcc_no_exciters", "wecc", "wecc_ieeeg1_wide"}


def _run(name, tmp_path, andes_form):
    ref = tds.ac.read_traces(tds.csv_path(name))
    return tds.differences(ref, tds.ours_on(name, ref, tds.case_dyr(name, tmp_path), andes_form=andes_form))


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in AGREE])
def test_fault_with_line_trip_matches_andes(name, tmp_path):
    """A bolted fault with a line trip, 10 s at 1/120 s: rotor angles (relative to the case's
    reference machine) and bus voltages of ours, in ANDES's swing-equation form, against ANDES's
    stored traces; the PSS/E form differs more (the speed effect), within 0.05 rad / 0.015 pu."""
    angle, volt = AGREE[name]
    r = _run(name, tmp_path, andes_form=True)
    assert r["angle"] < angle and r["voltage"] < volt, r
    p = _run(name, tmp_path, andes_form=False)
    assert r["angle"] < p["angle"] < 0.05 and p["voltage"] < 0.015, p


def test_andes_departures_are_the_ones_explained(tmp_path):
    """kundur with its full DYR (EXDC2) departs from ANDES (its EXDC2 multiplies the output by the
    speed); the same records read as IEEEX1 (ANDES's EXDC2 without it) are within the issue's
    tolerances but not exact (the regulator limits: ANDES holds the state of V_R at V_t V_Rmax,
    ours clamps its output); with limits out of reach they agree exactly (above)."""
    full = _run("kundur_full", tmp_path, andes_form=True)
    ieeex1 = _run("kundur_ieeex1", tmp_path, andes_form=True)
    assert full["angle"] > 0.03 and full["voltage"] > 0.005, full
    assert 1e-3 < ieeex1["angle"] < 0.01 and ieeex1["voltage"] < 0.005, ieeex1


def _pf_study():
    path = Path(__file__).resolve().parents[1] / "docs" / "studies" / "andes_powerflow.py"
    spec = importlib.util.spec_from_file_location("andes_powerflow_study", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ANDES 2.0's power flow of the RAW files (docs/studies/andes_powerflow.csv); the issue's 1e-6 pu
# holds on four; wecc and ACTIVSg2000 differ by up to 1.8e-6 / 1.1e-6 pu (docs/validation.md):
# ANDES's departures from PSS/E's definitions, shown by the test after this one
PF_TOL = {"kundur": 1e-6, "ieee14": 1e-6, "ieee39": 1e-6, "npcc": 1e-6, "wecc": 2e-6, "ACTIVSg2000": 2e-6}
PF_CASES = ["kundur", "ieee14", "ieee39", "npcc", "wecc", pytest.param("ACTIVSg2000", marks=pytest.mark.slow)]


@pytest.mark.parametrize("name", PF_CASES)
def test_power_flow_matches_andes(name):
    pf = _pf_study()
    ref = pf.read_csv()[name]
    dv, da, n = pf.compare(ref, pf.ours(pf.CASES[name]))
    assert n == len(ref)
    assert dv < PF_TOL[name] and da < 10 * PF_TOL[name], (dv, da)


@pytest.mark.parametrize("name", PF_CASES)
def test_power_flow_with_andes_reading_matches_to_the_csv_rounding(name):
    """With ANDES's two departures from PSS/E's data definitions (r, x + 1e-8 on every Line; a
    transformer's MAG2 as line charging, half at each end) applied to our case, ours equals ANDES's
    solution to the CSV's 10 significant digits (found 5e-10 on every case), so those two are the
    whole difference; wecc's 1.8e-6 pu (and the angle differences everywhere) are the 1e-8 guard."""
    pf = _pf_study()
    ref = pf.read_csv()[name]
    dv, da, n = pf.compare(ref, pf.ours(pf.CASES[name], andes=True))
    assert n == len(ref)
    assert dv < 1e-9 and da < 1e-9, (dv, da)
    if name == "wecc":                          # the guard matters there: above the 1e-6 without it
        assert pf.compare(ref, pf.ours(pf.CASES[name]))[0] > 1e-6


def test_andes_reading_moves_the_magnetizing_admittance_into_the_branch():
    """The emulation itself, on kundur with its first transformer given MAG1 = 0.002, MAG2 = -0.01 pu:
    ours puts G + jB at the winding-1 bus; ANDES's reading has no such bus shunt, B as charging, G gone."""
    pf = _pf_study()
    from cases.psse.convert import from_psse
    from cases.psse.raw import read_raw
    raw = pf.DATA / "andes" / "kundur.raw"
    records = read_raw(raw)
    case = from_psse(records, pv_setpoint="vs", on_unsupported="skip")
    # kundur's transformers carry no magnetizing admittance: only the impedance guard changes
    same = pf.andes_reading(case, records)
    assert (same.branches["r"] - case.branches["r"]).tolist() == pytest.approx([1e-8] * case.branches.rows)
    assert (same.buses["b_shunt"] == case.buses["b_shunt"]).all() and (same.branches["b"] == case.branches["b"]).all()
    tr = records.two_winding[0]
    records2 = _with_magnetizing(records, 0.002, -0.01)
    case2 = from_psse(records2, pv_setpoint="vs", on_unsupported="skip")
    k = case2.bus_index()[tr.I]
    assert case2.buses["g_shunt"][k] == pytest.approx(case.buses["g_shunt"][k] + 0.002)
    assert case2.buses["b_shunt"][k] == pytest.approx(case.buses["b_shunt"][k] - 0.01)
    read = pf.andes_reading(case2, records2)
    assert read.buses["g_shunt"][k] == pytest.approx(case.buses["g_shunt"][k])
    assert read.buses["b_shunt"][k] == pytest.approx(case.buses["b_shunt"][k])
    row = [i for i in range(case2.branches.rows) if (case2.branches["from_bus"][i], case2.branches["to_bus"][i])
           == (tr.I, tr.J) and case2.branches["b"][i] == 0][0]
    assert read.branches["b"][row] == pytest.approx(-0.01)


def _with_magnetizing(records, mag1, mag2):
    """``records`` with its first two-winding transformer given MAG1, MAG2 (CM = 1)."""
    import dataclasses
    k = next(i for i, t in enumerate(records.transformers) if t.K == 0)
    trs = list(records.transformers)
    trs[k] = dataclasses.replace(trs[k], MAG1=mag1, MAG2=mag2, CM=1)
    return dataclasses.replace(records, transformers=tuple(trs))


def _gensal_study():
    path = Path(__file__).resolve().parents[1] / "docs" / "studies" / "andes_gensal.py"
    spec = importlib.util.spec_from_file_location("andes_gensal_study", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# GENSAL (ours) against ANDES's GENROU with X'q = Xq (docs/studies/andes_gensal.csv): without
# saturation the same model (found 9e-7 relative in frequency, 2.4e-6 points of damping); the
# control row genrou_xq1_saturated (GENROU X'q = Xq in both) the same
@pytest.mark.parametrize("name", ["all_gensal", "one_gensal", "genrou_xq1_saturated"])
def test_gensal_modes_match_andes_genrou_with_xq1_equal_xq(name, tmp_path):
    g = _gensal_study()
    ref = g.read_csv()[name]
    df, dz = g.mode_differences(ref, g.our_modes(name, tmp_path))
    assert df < 1e-5 and dz < 1e-3, (df, dz)


def test_gensal_saturation_departs_from_genrou_as_expected(tmp_path):
    """Saturated, GENSAL (d axis only, S(E'q)) and GENROU with X'q = Xq (both axes, S(|psi''|))
    differ: found 1.8 % in frequency and 0.32 points; ours stays near the unsaturated GENSAL's modes
    (its q axis, which carries most of the synchronizing torque, does not saturate)."""
    g = _gensal_study()
    stored = g.read_csv()
    mine = g.our_modes("all_gensal_saturated", tmp_path)
    df, dz = g.mode_differences(stored["all_gensal_saturated"], mine)
    assert df > 0.01 and dz > 0.1, (df, dz)
    df0, _ = g.mode_differences(stored["all_gensal"], mine)
    assert df0 < 0.005, df0


@pytest.mark.parametrize("name, angle, volt", [("all_gensal", 2e-4, 3e-4), ("genrou_xq1_saturated", 2e-4, 3e-4)])
def test_gensal_fault_with_line_trip_matches_andes(name, angle, volt, tmp_path):
    """kundur, fault at bus 8, line 7-8 tripped, 10 s: found 5.0e-5 rad, 1.1e-4 pu (all GENSAL) and
    5.2e-5 rad, 1.1e-4 pu (the GENROU X'q = Xq control, saturated)."""
    r = _gensal_study().tds_differences(name, tmp_path)
    assert r["angle"] < angle and r["voltage"] < volt, r


def test_gensal_saturated_fault_departs(tmp_path):
    """The saturated row in the time domain: found 2.0e-2 rad, 1.6e-2 pu (the control: 5e-5 rad)."""
    r = _gensal_study().tds_differences("all_gensal_saturated", tmp_path)
    assert r["angle"] > 5e-3 and r["voltage"] > 5e-3, r


def test_gensal_stored_modes_are_andes_live(tmp_path):
    """Where ANDES is installed: its modes of the all-GENSAL case equal the stored CSV's rows."""
    pytest.importorskip("andes")
    g = _gensal_study()
    live = g.andes_modes("all_gensal", tmp_path)
    stored = g.read_csv()["all_gensal"]
    assert len(live) == len(stored)
    for (fl, zl), (fs, zs) in zip(live, stored):
        assert fl == pytest.approx(fs, abs=1e-6) and zl == pytest.approx(zs, abs=1e-4)


def test_ieee39_fault_with_line_trip_matches_andes(tmp_path):
    """PSS/E's IEEE 39 (GENROU alone: its IEEEST records have no exciter), fault at bus 4 with
    line 4-14 tripped, 10 s: ours in ANDES's swing form within 3e-4 rad / 2e-4 pu of ANDES's stored
    traces (found 1.4e-4, 4.8e-5).  In PSS/E's form the difference grows to about 0.2 rad: with
    no exciter, governor or damping constant the swings ring for the whole 10 s, and the speed
    effect's extra damping P_m0/(2H) (up to 0.9 points on these modes) builds up the phase; it
    must still be the larger one and stay below 0.3 rad / 0.05 pu (found 0.20, 0.031)."""
    r = _run("ieee39", tmp_path, andes_form=True)
    assert r["angle"] < 3e-4 and r["voltage"] < 2e-4, r
    p = _run("ieee39", tmp_path, andes_form=False)
    assert 0.05 < p["angle"] < 0.3 and r["voltage"] < p["voltage"] < 0.05, p


def _only_difference_study():
    path = Path(__file__).resolve().parents[1] / "docs" / "studies" / "andes_only_difference.py"
    spec = importlib.util.spec_from_file_location("andes_only_difference_study", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", ["expic1_reduced", "esac6a_reduced", "esac6a_limited", "ggov1_reduced"])
def test_expic1_esac6a_ggov1_reduced_modes_match_andes(name, tmp_path):
    """kundur with EXPIC1 (its PI as k_P + k_I/s, filter and rate feedback off, no source) or ESAC6A
    (T_K = 0, T_C = T_B, V_H = 0) on all four machines against ANDES's AC8B with the equivalent
    data, or GGOV1 (droop on f_sr, proportional governor, Flag = 0) against ANDES's TGOV1 with
    1/R = K_turb K_pgov/(1 + K_pgov R) (docs/studies/andes_only_difference.py derives the reductions):
    every mode in 0.1-2.5 Hz within the stored CSV's rounding (6 decimals of a 0.1 Hz mode: 1e-3 %);
    found 1.9e-3 %, 4e-4 points (EXPIC1), 4e-4 %, 4e-5 points (ESAC6A), 4e-5 %, 2e-6 (GGOV1)."""
    study = _only_difference_study()
    ref = study.stored_modes()[name]
    n, df, dz = study.mode_differences(ref, study.our_modes(name, tmp_path))
    assert n == len(ref) >= 3 and df < 5e-3 and dz < 2e-3, (n, df, dz)


@pytest.mark.parametrize("name, angle, volt", [("expic1_reduced", 2e-4, 2e-4), ("esac6a_reduced", 2e-4, 2e-4),
                                               ("ggov1_reduced", 2e-4, 2e-4)])
def test_expic1_esac6a_ggov1_reduced_fault_matches_andes(name, angle, volt, tmp_path):
    """The fault at bus 8 with line 7-8 tripped (10 s): found 6.5e-5 rad / 7.3e-5 pu (EXPIC1),
    7.6e-5 rad / 7.4e-5 pu (ESAC6A) and 5.8e-5 rad / 7.4e-5 pu (GGOV1) against ANDES's stored
    AC8B / TGOV1 traces."""
    r = _only_difference_study().tds_differences(name, tmp_path)
    assert r["angle"] < angle and r["voltage"] < volt, r


def test_expic1_esac6a_departures_are_the_ones_explained(tmp_path):
    """Where the data do not reduce the tools must differ, each for its stated reason:
    ESAC6A's regulator limit reached during the fault (ours clamps V_A, AC8B's lag is anti-windup):
    modes unchanged, the fault within the issue's tolerances but not exact (found 4.2e-3 rad);
    EXPIC1's filter and rate feedback on (found 3.8e-2 rad); ESAC6A's lead-lags T_K = 2, T_C/T_B = 6
    raise the transient gain from 20 to about 120 and take the inter-area mode's damping from 3.7 %
    to 0.07 % (found 0.66 rad); GGOV1's integral action and speed-times-fuel flow on (found
    1.6e-2 rad, the inter-area mode's damping 3.46 % -> 3.10 %)."""
    study = _only_difference_study()
    limited = study.tds_differences("esac6a_limited", tmp_path)
    assert 1e-3 < limited["angle"] < 0.01 and limited["voltage"] < 0.005, limited
    assert study.tds_differences("expic1_features", tmp_path)["angle"] > 0.01
    assert study.tds_differences("esac6a_features", tmp_path)["angle"] > 0.1
    fa, za = study.inter_area(study.stored_modes()["esac6a_features"])
    fo, zo = study.inter_area(study.our_modes("esac6a_features", tmp_path))
    assert za > 3.0 and zo < 1.0 and fo > fa, (fa, za, fo, zo)
    assert study.tds_differences("ggov1_features", tmp_path)["angle"] > 5e-3
    (_, za), (_, zo) = (study.inter_area(m) for m in (study.stored_modes()["ggov1_features"],
                                                       study.our_modes("ggov1_features", tmp_path)))
    assert za - zo > 0.2, (za, zo)


@pytest.mark.slow
def test_expic1_stored_ac8b_modes_are_andes_live(tmp_path):
    """The stored AC8B modes are what ANDES gives now (skipped where ANDES is not installed)."""
    pytest.importorskip("andes")
    study = _only_difference_study()
    live = study._modes.andes_modes(study.RAW, study.case_dyrs("expic1_reduced", tmp_path)[1])
    ref = study.stored_modes()["expic1_reduced"]
    assert len(live) == len(ref)
    for (fl, zl), (fr, zr) in zip(live, ref):
        assert fl == pytest.approx(fr, abs=2e-6) and zl == pytest.approx(zr, abs=2e-4)


def test_hawaii40_renewables_become_negative_loads(tmp_path):
    """The RAW edit behind the hawaii40 TDS row: each of the 9 REGCA1 generators is a load of minus
    its PG, QG, and the 4 buses left without a machine (26, 27, 28, 33) are PQ."""
    from cases.psse.raw import read_raw
    c = tds.CASES["hawaii40"]
    edited, original_raw = read_raw(tds.case_raw("hawaii40", tmp_path)), read_raw(tds.ac.DATA / c["raw"])
    plants = [ld for ld in edited.loads if ld.ID.startswith("R")]
    assert len(plants) == len(edited.loads) - len(original_raw.loads) == 9
    assert sum(ld.PL for ld in plants) == pytest.approx(-282.362, abs=1e-9)   # the 9 plants' PG in the RAW
    assert len(edited.generators) == len(original_raw.generators) - 9
    text = tds.case_raw("hawaii40", tmp_path).read_text()
    original = (tds.ac.DATA / c["raw"]).read_text()
    for bus in (26, 27, 28, 33):
        line = next(ln for ln in text.splitlines() if ln.split(",")[0].strip() == str(bus) and "69.0000" in ln)
        assert line.split(",")[3].strip() == "1", line
        assert next(ln for ln in original.splitlines()
                    if ln.split(",")[0].strip() == str(bus) and "69.0000" in ln).split(",")[3].strip() == "2"


@pytest.mark.slow
def test_hawaii40_without_renewables_matches_andes(tmp_path):
    """Hawaii 40 with its renewable plants as negative loads in both tools (GENROU, EXST1, IEEEST),
    fault at bus 21 with line 2-21 tripped, 10 s, the 30 in-service machines keyed by bus and id:
    found 2.1e-4 rad / 6.3e-5 pu in ANDES's swing form, 3.6e-3 rad in PSS/E's."""
    r = _run("hawaii40", tmp_path, andes_form=True)
    assert r["angle"] < 5e-4 and r["voltage"] < 2e-4, r
    p = _run("hawaii40", tmp_path, andes_form=False)
    assert r["angle"] < p["angle"] < 0.01 and p["voltage"] < 1e-3, p


def _activsg_study():
    path = Path(__file__).resolve().parents[1] / "docs" / "studies" / "andes_activsg2000.py"
    spec = importlib.util.spec_from_file_location("andes_activsg2000_study", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_ACTIVSG = pytest.mark.skipif(not (study.DATA / "psse" / "ACTIVSg2000.RAW").is_file(), reason=DATA_SKIP)


@_ACTIVSG
def test_activsg2000_case_edits(tmp_path):
    """The RAW and DYR both tools read: GENSAL records become GENROU with X'q = Xq (CONs in
    place); one machine per bus, ID '1'; the generators made loads are the 98 without a machine
    record plus all but the largest machine at each bus with several, each a load of minus its
    stored PG, QG (so the total injection is unchanged)."""
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    a = _activsg_study()
    raw, dyr, n = a.prepare(tmp_path)
    original, edited = read_raw(a.RAW), read_raw(raw)
    src = {(r.bus, str(r.id).strip()): r for r in read_dyr(a.DYR).records if r.model in ("GENROU", "GENSAL")}
    out = {(r.bus, str(r.id).strip()): r for r in read_dyr(dyr).records}
    assert {r.model for r in out.values()} == {"GENROU"} and {i for _, i in out} == {"1"}
    gensal = [k for k, r in src.items() if r.model == "GENSAL" and k in out]
    assert len(gensal) > 10
    for k in gensal:
        s, g = [float(v) for v in src[k].params], [float(v) for v in out[k].params]
        assert g[:2] == s[:2] and g[2] == a.TQ10 and g[3:9] == s[2:8] and g[9] == s[6] and g[10:] == s[8:]
    on = [g for g in original.generators if g.STAT == 1]
    kept = [g for g in edited.generators if g.STAT == 1]
    assert sorted((int(g.I), g.ID.strip()) for g in kept) == sorted(out)
    in_service = {(int(g.I), str(g.ID).strip()) for g in on}
    assert n == len(on) - len(kept) == 98 + len(a.shared_buses(set(src) & in_service))
    new = edited.loads[len(original.loads):]
    assert len(new) == n
    assert sum(g.PG for g in kept) - sum(ld.PL for ld in new) == pytest.approx(sum(g.PG for g in on), abs=1e-6)
    assert sum(g.QG for g in kept) - sum(ld.QL for ld in new) == pytest.approx(sum(g.QG for g in on), abs=1e-6)


@_ACTIVSG
@pytest.mark.slow
def test_activsg2000_modes_match_andes(tmp_path):
    """ACTIVSg2000, machine records only (docs/studies/andes_activsg2000.py): every ANDES mode in
    0.1-2.5 Hz paired one to one with ours in ANDES's swing form; found max 4.0e-5 relative
    in frequency and 4.3e-3 points of damping (the issue: 5e-3 and 0.5)."""
    a = _activsg_study()
    raw, dyr, _ = a.prepare(tmp_path)
    ref = a.read_modes()
    mine, andes_form = a.am.ours(raw, dyr)
    d = a.mode_differences(ref, andes_form)
    assert len(ref) == len(andes_form) == d["matched"] == d["within"] > 250, d
    assert d["max_df"] < 2e-4 and d["max_dz"] < 2e-2, d
    # PSS/E's swing equation: the speed effect's extra damping, beyond the 0.5 points somewhere
    p = a.mode_differences(ref, mine)
    assert p["max_dz"] > 0.5 and p["within"] < d["within"], p


@_ACTIVSG
@pytest.mark.slow
def test_activsg2000_stored_modes_are_andes_live(tmp_path):
    """Where ANDES is installed: its EIG of the prepared case gives the stored CSV's modes."""
    pytest.importorskip("andes")
    a = _activsg_study()
    raw, dyr, _ = a.prepare(tmp_path)
    live, _ = a.andes_modes(raw, dyr)
    stored = a.read_modes()
    assert len(live) == len(stored)
    for (fl, zl), (fs, zs) in zip(live, stored):
        assert fl == pytest.approx(fs, abs=2e-6) and zl == pytest.approx(zs, abs=2e-4)


@_ACTIVSG
@pytest.mark.slow
def test_activsg2000_fault_with_line_trip_matches_andes(tmp_path):
    """ACTIVSg2000, machine records only: fault at bus 6161 from 1.0 to 1.1 s, branch 6161-7018
    tripped, 10 s (ANDES 2.0 took 1324 s), angles relative to machine 7098 (the slack) and bus
    voltages of 16 machines and 16 buses against ANDES's stored traces (the issue: 0.01 rad,
    0.005 pu).  Without exciters the case's equilibrium is unstable (real eigenvalues up to 6.8 1/s,
    in both tools), and G3105 runs away in both (7555 rad in ANDES by 10 s, ours 239 rad, 3.2 %,
    apart); the 15 others: found 2.1e-3 rad; voltages 1.26e-3 pu."""
    a = _activsg_study()
    _, dyr, _ = a.prepare(tmp_path)
    r = a.tds_differences(dyr, andes_form=True)
    assert r["slipping"] == ["G3105-G7098"], r
    assert r["in_step"]["angle"] < 5e-3 and r["voltage"] < 3e-3, r
    ref, mine = a.tds_traces(dyr)
    k = "G3105-G7098"
    assert abs(mine[k][-1] - ref[k][-1]) < 0.05 * abs(ref[k][-1]) and ref[k][-1] > 5000, (mine[k][-1], ref[k][-1])
