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

STUDY = Path(__file__).resolve().parents[1] / "docs" / "studies" / "andes_modes.py"
_spec = importlib.util.spec_from_file_location("andes_modes_study", STUDY)
study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(study)
pytestmark = pytest.mark.skipif(not (study.DATA / "andes" / "kundur.raw").is_file(), reason="needs ../shared/data")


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
