"""The shipped cases: they load, have the expected sizes, and agree with their sources.

Expected numbers come from the source files themselves (counted here with plain text
slicing, not with the project's parser), from MATPOWER's independent ``case145.m``,
and from Kundur (1994), Example 12.3.
"""
import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA_SKIP
from conftest import SHARED_DATA as DATA

from cases.catalog import list_cases, load_case
from cases.convert import BUILDERS
from cases.mfile import parse_matrices
from cases.store import TABLE_FILES

needs_data = pytest.mark.skipif(not (DATA / "pstess").is_dir(), reason=f"{DATA_SKIP}: {DATA}")


def _data_lines(path: Path, start: str) -> list[str]:
    """Lines of the matrix that begins with ``start`` up to ``];`` holding data (not comments)."""
    text = path.read_text()
    body = text[text.index(start) + len(start):]
    body = body[:body.index("]")]
    return [ln for ln in body.splitlines() if re.match(r"^\s*[-+]?\.?\d", ln)]


def test_catalog_lists_the_four_cases():
    assert list_cases() == ["ieee50", "ieee50-thesis", "kundur2", "smib"]
    with pytest.raises(ValueError, match=r"unknown case 'nope'.*'ieee50', 'ieee50-thesis', 'kundur2', 'smib'|"
                                         r"nope.*'ieee50', 'ieee50-thesis', 'kundur2', 'smib'"):
        load_case("nope")


@needs_data
def test_ieee50_counts():
    c = load_case("ieee50")
    n_line = len(_data_lines(DATA / "pstess" / "data50m.m", "line=["))
    assert n_line == 453
    assert (c.buses.rows, c.branches.rows, c.machines.rows) == (145, n_line, 50)
    two = sorted(int(b) for b in c.machines["bus"][c.machines["model"] == "two_axis"])
    assert two == [93, 102, 104, 105, 106, 110, 111]
    assert sorted(c.exciters["bus"]) == two
    assert sorted(c.stabilizers["bus"]) == [93, 102, 104, 110, 111]
    assert c.svcs.rows == 1 and c.svcs["bus"][0] == 44 and c.svcs["mva_base"][0] == 400
    assert c.slack_bus == 145 and c.base_mva == 100 and c.frequency_hz == 60


@needs_data
def test_ieee50_values_from_the_file():
    c = load_case("ieee50")
    m = {int(b): i for i, b in enumerate(c.machines["bus"])}
    # data50m.m mac_con row 1 (bus 93): H 6.47, x'_d 0.427, T'_d0 8.5, base 889 MVA
    i = m[93]
    assert (c.machines["H"][i], c.machines["xd1"][i], c.machines["Td10"][i], c.machines["mva_base"][i]) == \
        (6.47, 0.427, 8.5, 889.0)
    # classical machine 7 at bus 60: x'_d 0.4769, H 1.41, d_o 1.41
    i = m[60]
    assert (c.machines["model"][i], c.machines["xd1"][i], c.machines["H"][i], c.machines["D"][i]) == \
        ("classical", 0.4769, 1.41, 1.41)
    s = {int(b): i for i, b in enumerate(c.stabilizers["bus"])}
    assert math.isclose(c.stabilizers["KS"][s[93]], 20.7 / 1.5)     # pss_con row 1: K*Tw = 20.7, Tw = 1.5
    assert math.isclose(c.stabilizers["KS"][s[102]], 16.02 / 1.41)
    e = {int(b): i for i, b in enumerate(c.exciters["bus"])}
    assert (c.exciters["KA"][e[105]], c.exciters["TR"][e[105]], c.exciters["VRmax"][e[105]]) == (200.0, 0.02, 5.64)
    assert (c.exciters["KA"][e[102]], c.exciters["VRmin"][e[102]]) == (212.0, -6.86)
    assert dict(c.sweep)["machines"] == [93, 110] and dict(c.sweep)["default_op_mw"] == 1700


@needs_data
def test_ieee50_network_matches_matpower_case145():
    """FORMATS.md: same buses/branch order; PST keeps |r|, |x|; P at 4 buses divided by 100."""
    c = load_case("ieee50")
    mp = parse_matrices((DATA / "matpower" / "case145.m").read_text(), "case145.m")
    br, bus = mp["mpc.branch"], mp["mpc.bus"]
    np.testing.assert_array_equal(br[:, 0], c.branches["from_bus"])
    np.testing.assert_array_equal(br[:, 1], c.branches["to_bus"])
    np.testing.assert_allclose(np.abs(br[:, 2]), c.branches["r"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.abs(br[:, 3]), c.branches["x"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(br[:, 4], c.branches["b"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(bus[:, 0], c.buses["number"])
    np.testing.assert_allclose(bus[:, 7], c.buses["v_mag"], atol=1e-12)
    edited = np.isin(bus[:, 0], [134, 136, 137, 141])
    np.testing.assert_allclose(bus[~edited, 2] / 100, c.buses["p_load"][~edited], atol=1e-9)
    np.testing.assert_allclose(bus[edited, 2] / 10000, c.buses["p_load"][edited], rtol=1e-3)


@needs_data
def test_kundur2_counts_and_values():
    c = load_case("kundur2")
    src = DATA / "pstess" / "d2asbegp.m"
    assert c.branches.rows == len(_data_lines(src, "line = [")) == 14
    assert c.buses.rows == len(_data_lines(src, "bus = [")) == 13
    assert c.machines.rows == 4 and np.all(c.machines["model"] == "two_axis")
    assert c.exciters.rows == 4 and c.stabilizers.rows == 4 and c.svcs.rows == 0
    np.testing.assert_array_equal(c.stabilizers["KS"], 100 / 10)      # pss_con col3 / col4
    np.testing.assert_array_equal(c.exciters["KA"], 200.0)
    assert list(c.buses["base_kv"][:3]) == [22.0, 22.0, 230.0]


def test_smib_reproduces_kundur_example_12_3():
    """Kundur (1994) Ex. 12.3 prints E_t = 1.0 at 28.34 deg and E' = 1.1626 at 41.77 deg."""
    c = load_case("smib")
    assert c.base_mva == 2220 and c.slack_bus == 3 and c.machines.rows == 1
    x = c.branches["x"]
    x_net = x[0] + 1 / (1 / x[1] + 1 / x[2])
    v1, vb = c.buses["v_mag"][0], c.buses["v_mag"][2]
    delta_t = math.asin(c.buses["p_gen"][0] * x_net / (v1 * vb))
    assert math.degrees(delta_t) == pytest.approx(28.34, abs=0.005)
    et = v1 * complex(math.cos(delta_t), math.sin(delta_t))
    e1 = et + 1j * c.machines["xd1"][0] * (et - vb) / (1j * x_net)
    assert abs(e1) == pytest.approx(1.1626, abs=5e-5)
    assert math.degrees(np.angle(e1)) == pytest.approx(41.77, abs=0.005)


@needs_data
@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_shipped_folders_are_up_to_date(name):
    """The committed CSVs equal a fresh conversion of the sources."""
    fresh, _, _ = BUILDERS[name](DATA)
    shipped = load_case(name)
    for attr in TABLE_FILES:
        for col in getattr(fresh, attr):
            np.testing.assert_array_equal(getattr(fresh, attr)[col], getattr(shipped, attr)[col],
                                          err_msg=f"{name}.{attr}.{col}")
    assert dict(fresh.sweep) == dict(shipped.sweep) and dict(fresh.citation) == dict(shipped.citation)


def test_load_case_from_folder_and_m_file(tmp_path):
    folder = Path(__file__).resolve().parents[1] / "cases" / "smib"
    assert load_case(folder).name == "smib"
    m = tmp_path / "two.m"
    m.write_text("bus = [1 1 0 0 0 0 0 0 0 1; 2 1 0 0 0 0.5 0 0 0 3];\nline = [1 2 0 0.1 0 0 0];\n"
                 "mac_con = [1 1 100 0 0 0 0.3 0 0 0 0 0 0 0 0 5 0];\n")
    assert load_case(m).buses.rows == 2
    bad = tmp_path / "x.m"
    bad.write_text("a = [1 2];\n")
    with pytest.raises(ValueError, match=r"x\.m: neither a PST data file"):
        load_case(bad)


@needs_data
def test_load_case_dispatches_matpower_files():
    c = load_case(DATA / "matpower" / "case145.m")
    assert c.buses.rows == 145 and c.branches.rows == 453
