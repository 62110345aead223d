"""Tests of the case folder format (cases.store): exact round trip and strict reading."""
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA_SKIP
from conftest import SHARED_DATA as DATA

from cases.errors import CaseDataError
from cases.pst import read_pst
from cases.store import TABLE_FILES, read_case, write_case

FALLBACK = {"TC": 1.0, "TB": 10.0, "KA": 200.0, "TA": 0.015, "VRmax": 5.64, "VRmin": -4.53,
            "VImax": 1.0, "VImin": -1.0, "KC": 0.0}
needs_data = pytest.mark.skipif(not (DATA / "pstess").is_dir(), reason=f"{DATA_SKIP}: {DATA}")


def _assert_same(a, b):
    assert a.name == b.name and a.base_mva == b.base_mva and a.frequency_hz == b.frequency_hz
    assert dict(a.citation) == dict(b.citation) and dict(a.sweep) == dict(b.sweep)
    for attr in TABLE_FILES:
        ta, tb = getattr(a, attr), getattr(b, attr)
        assert ta.rows == tb.rows, attr
        for col in ta:
            np.testing.assert_array_equal(ta[col], tb[col], err_msg=f"{attr}.{col}")
            assert ta[col].dtype == tb[col].dtype


@needs_data
@pytest.mark.parametrize("fname", ["data50m.m", "d2asbegp.m", "d2adcensvc.m"])
def test_round_trip_pst_is_bit_exact(tmp_path, fname):
    sweep = {"machines": [93, 110], "p_mw": [1400.5, 1500], "balance": "slack", "max_loading": 1.0}
    if fname != "data50m.m":  # the swept machines must exist (buses 93, 110 are ieee50's)
        sweep = {}
    case = read_pst(DATA / "pstess" / fname, ac4a_fallback=FALLBACK,
                    citation={"repository": "r", "path": "p"}, sweep=sweep)
    write_case(case, tmp_path / "c", "# readme")
    back = read_case(tmp_path / "c")
    _assert_same(case, back)
    assert (tmp_path / "c" / "README.md").read_text() == "# readme\n"
    assert "- **Path in repository**: p" in (tmp_path / "c" / "CITATION.md").read_text()


def test_awkward_floats_survive(tmp_path):
    src = Path(__file__).resolve().parents[1] / "cases" / "smib"
    case = read_case(src)
    x = np.array([0.1 + 0.2, 1 / 3, 5e-324])
    case = case.replace(branches=case.branches.replace(x=x))
    write_case(case, tmp_path / "c", "r")
    np.testing.assert_array_equal(read_case(tmp_path / "c").branches["x"], x)


@pytest.fixture
def folder(tmp_path):
    dst = tmp_path / "kundur2"
    shutil.copytree(Path(__file__).resolve().parents[1] / "cases" / "kundur2", dst)
    return dst


def test_unknown_csv_column(folder):
    p = folder / "buses.csv"
    p.write_text(p.read_text().replace("base_kv", "base_kw", 1))
    with pytest.raises(CaseDataError, match=r"buses\.csv line 1: unknown column 'base_kw'"):
        read_case(folder)


def test_misspelt_device_column_is_named_at_build(folder):
    """Device tables are generic; the model finds its missing column and the stray one."""
    from modelgen.build import build_system
    p = folder / "machines.csv"
    p.write_text(p.read_text().replace("Tq10", "Tq20", 1))
    case = read_case(folder)
    with pytest.raises(CaseDataError, match=r"machines\.csv line 2 \(bus 1\), field Tq10: not given; model "
                                            r"two_axis needs it"):
        build_system(case)
    p.write_text(p.read_text().replace("Tq20", "Tq10", 1).replace(",D\n", ",Dx\n", 1))
    with pytest.raises(CaseDataError, match=r"machines\.csv line 2 \(bus 1\), field Dx: 0 is not a parameter of "
                                            r"model two_axis"):
        build_system(read_case(folder))


def test_missing_required_column(folder):
    from modelgen.build import build_system
    p = folder / "stabilizers.csv"
    lines = [ln.split(",") for ln in p.read_text().splitlines()]
    j = lines[0].index("KS")
    p.write_text("\n".join(",".join(r[:j] + r[j + 1:]) for r in lines) + "\n")
    case = read_case(folder)
    with pytest.raises(CaseDataError, match=r"stabilizers\.csv line 2 \(bus 1\), field KS: not given; model "
                                            r"pss1a needs it"):
        build_system(case)
    p = folder / "machines.csv"
    lines = [ln.split(",") for ln in p.read_text().splitlines()]
    j = lines[0].index("model")
    p.write_text("\n".join(",".join(r[:j] + r[j + 1:]) for r in lines) + "\n")
    with pytest.raises(CaseDataError, match=r"machines\.csv: missing required column 'model'"):
        read_case(folder)


def test_unknown_toml_keys(folder):
    p = folder / "case.toml"
    text = p.read_text()
    p.write_text("colour = \"red\"\n" + text)
    with pytest.raises(CaseDataError, match=r"case\.toml: unknown key 'colour' in case\.toml"):
        read_case(folder)
    p.write_text(text.replace("[citation]", "[citation]\nauthor = \"x\""))
    with pytest.raises(CaseDataError, match=r"case\.toml: unknown key 'author' in \[citation\]"):
        read_case(folder)


def test_bad_rows(folder):
    p = folder / "buses.csv"
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:2] + [lines[2].rsplit(",", 1)[0]] + lines[3:]) + "\n")
    with pytest.raises(CaseDataError, match=r"buses\.csv: line 3 has 10 fields, header has 11"):
        read_case(folder)
    p.write_text("\n".join(lines[:2] + [lines[2].replace("1.01", "1.O1", 1)] + lines[3:]) + "\n")
    with pytest.raises(CaseDataError, match=r"buses\.csv: line 3, column 'v_mag': '1\.O1' is not a number"):
        read_case(folder)


def test_optional_column_takes_default_and_missing_file_is_empty(folder):
    p = folder / "branches.csv"
    lines = [ln.split(",") for ln in p.read_text().splitlines()]
    j = lines[0].index("status")
    p.write_text("\n".join(",".join(r[:j] + r[j + 1:]) for r in lines) + "\n")
    (folder / "stabilizers.csv").unlink()
    c = read_case(folder)
    assert np.all(c.branches["status"] == 1) and c.stabilizers.rows == 0


def test_validation_error_names_file(folder):
    from modelgen.build import build_system
    p = folder / "machines.csv"
    p.write_text(p.read_text().replace(",6.5,", ",-6.5,", 1))
    case = read_case(folder)
    with pytest.raises(CaseDataError, match=r"machines\.csv line 2 \(bus 1\), field H: -6\.5 s, must be > 0"):
        build_system(case)


def test_format_md_matches_schemas():
    """FORMAT.md = the case layer's part (SCHEMAS) + the device-model section (the registry)."""
    from cases.convert import format_md
    from modelgen.devices import REGISTRY
    shipped = Path(__file__).resolve().parents[1] / "cases" / "FORMAT.md"
    assert shipped.read_text() == format_md() + "\n" + REGISTRY.markdown() + "\n", \
        "regenerate with python -m cases.convert and python -m modelgen.devices"
