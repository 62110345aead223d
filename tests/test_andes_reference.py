"""Electromechanical modes of imported PSS/E cases against ANDES 2.0 (stored in docs/studies/andes_modes.csv,
regenerated with ANDES by docs/studies/andes_modes.py; ANDES is not needed here).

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


_fspec = importlib.util.spec_from_file_location("andes_fault_study", STUDY.parent / "andes_fault.py")
fault_study = importlib.util.module_from_spec(_fspec)
_fspec.loader.exec_module(fault_study)


def test_fault_with_line_trip_matches_andes():
    """kundur, GENROU only: bolted fault at bus 8, line 7-8 tripped at 1.1 s, 10 s at 1/120 s.  The
    issue's tolerances: rotor angles (relative to G1) within 0.01 rad, bus voltages within 0.005 pu
    (found 6e-5 rad, 7e-5 pu in ANDES's swing-equation form; 0.03 rad, 2.8e-3 pu in PSS/E's)."""
    ref = fault_study.read_stored()
    da, dv = fault_study.differences(ref, fault_study.ours(andes_form=True))
    assert da < 1e-3 and dv < 1e-3
    da, dv = fault_study.differences(ref, fault_study.ours(andes_form=False))
    assert da < 0.05 and dv < 0.005
