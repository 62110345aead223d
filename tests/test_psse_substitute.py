"""cases.psse.substitute: the documented DYR model substitutions (GENSAL=GENROU, GGOV1=TGOV1).

The checks are against things the substitution does not compute: the modes of the case with the
original model (GENSAL, GGOV1 in their own device files), which an exact substitution must
reproduce, and for GGOV1 the TGOV1 data written out by hand in ``docs/studies/andes_only_difference.py``.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA_SKIP

from cases.errors import CaseDataError
from cases.psse.substitute import SUBSTITUTIONS, parse_substitutions

STUDIES = Path(__file__).resolve().parents[1] / "docs" / "studies"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "andes"
needs_data = pytest.mark.skipif(not (DATA / "kundur.raw").is_file(), reason=DATA_SKIP)


def _study(name):
    spec = importlib.util.spec_from_file_location(f"{name}_for_substitute_test", STUDIES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _convert(dyr_path, substitute=None):
    from cases.psse.convert import convert_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    return convert_psse(read_raw(DATA / "kundur.raw"), read_dyr(dyr_path), substitute=substitute)


def _em_modes(case):
    from analysis.smallsignal.linearize import linearize
    from analysis.smallsignal.modal import modal_analysis
    from analysis.steady.operating_point import operating_point
    res = modal_analysis(linearize(operating_point(case)))
    lam = res.eigenvalues
    lam = lam[(lam.imag / (2 * np.pi) >= 0.1) & (lam.imag / (2 * np.pi) <= 2.5)]
    return np.sort_complex(lam)


def test_parse_and_refuse():
    assert parse_substitutions("gensal=GENROU, GGOV1=tgov1") == {"GENSAL": "GENROU", "GGOV1": "TGOV1"}
    assert parse_substitutions(None) == {} and parse_substitutions("") == {}
    with pytest.raises(CaseDataError, match=r"GENROU=GENSAL: no documented substitution; the known ones are "
                                            r"GENSAL=GENROU, GGOV1=TGOV1"):
        parse_substitutions("GENROU=GENSAL")
    with pytest.raises(CaseDataError, match="give OLD=NEW"):
        parse_substitutions("GENSAL")
    assert set(SUBSTITUTIONS) == {("GENSAL", "GENROU"), ("GGOV1", "TGOV1")}


@needs_data
def test_gensal_as_genrou_keeps_the_modes(tmp_path):
    """Unsaturated, GENSAL read as GENROU (X'q = Xq) has the same 0.1-2.5 Hz modes as GENSAL itself."""
    gs = _study("andes_gensal")
    ours, _ = gs.case_dyrs("all_gensal", tmp_path)
    plain, sub = _convert(ours), _convert(ours, {"GENSAL": "GENROU"})
    assert set(plain.case.machines["model"]) == {"gensal"} and set(sub.case.machines["model"]) == {"genrou"}
    notes = [n for n in sub.notes if "read as GENROU" in n]
    assert len(notes) == 4 and "line 1:" in notes[0] and "X'q = Xq" in notes[0]
    a, b = _em_modes(plain.case), _em_modes(sub.case)
    assert a.size == b.size >= 3
    assert np.max(np.abs(a - b) / np.abs(a)) < 1e-8


@needs_data
def test_ggov1_as_tgov1_is_the_documented_reduction(tmp_path):
    """GGOV1 with the reducing data read as TGOV1: the TGOV1 data written by hand in the ANDES study
    (R = 0.1 from 1/R = K_turb K_pgov/(1 + K_pgov R)), and the same swing modes as GGOV1 itself."""
    od = _study("andes_only_difference")
    ours, tgov1 = od.case_dyrs("ggov1_reduced", tmp_path)
    plain, sub, ref = _convert(ours), _convert(ours, {"GGOV1": "TGOV1"}), _convert(tgov1)
    g, r = sub.case.governors, ref.case.governors
    assert set(g["model"]) == set(r["model"]) == {"tgov1"}
    for col in r:
        if col not in ("model", "bus", "id"):
            assert np.allclose(np.asarray(g[col], float), np.asarray(r[col], float), rtol=1e-12), col
    assert not any("approximation" in n for n in sub.notes)
    a, b = _em_modes(plain.case), _em_modes(sub.case)
    assert a.size == b.size >= 3
    assert np.max(np.abs(a - b) / np.abs(a)) < 1e-6


@needs_data
def test_ggov1_substitution_names_an_approximation_and_refuses_a_zero_gain(tmp_path):
    od = _study("andes_only_difference")
    from cases.psse.dyr import MODELS
    data = {**od._GGOV1, "Kigov": 2.0}
    path = od.kundur_dyr(tmp_path / "g.dyr", "GGOV1", MODELS["GGOV1"].names, data)
    conv = _convert(path, {"GGOV1": "TGOV1"})
    assert sum("an approximation: Rselect = -1, Kigov = 2" in n for n in conv.notes) == 4
    path = od.kundur_dyr(tmp_path / "z.dyr", "GGOV1", MODELS["GGOV1"].names, {**od._GGOV1, "Kpgov": 0.0})
    with pytest.raises(CaseDataError, match=r"z\.dyr line \d+: GGOV1 at bus 1 ID '1': Kpgov = 0"):
        _convert(path, {"GGOV1": "TGOV1"})


@needs_data
def test_substitute_on_the_command_line(capsys, tmp_path):
    import json

    from analysis.cli.main import main
    gs = _study("andes_gensal")
    ours, _ = gs.case_dyrs("one_gensal", tmp_path)
    assert main(["modes", "--raw", str(DATA / "kundur.raw"), "--dyr", str(ours), "--substitute", "GENSAL=GENROU",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["residual_g"] < 1e-8
    assert main(["modes", "--raw", str(DATA / "kundur.raw"), "--substitute", "GENSAL=GENROU"]) == 2
    assert "--substitute needs --dyr" in capsys.readouterr().err
    assert main(["modes", "--raw", str(DATA / "kundur.raw"), "--dyr", str(ours), "--substitute", "X=Y"]) == 2
    assert "known ones are GENSAL=GENROU, GGOV1=TGOV1" in capsys.readouterr().err
