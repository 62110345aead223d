"""Tests of the MATPOWER v2 reader (``cases.matpower``)."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_DATA, needs_data

from cases.errors import BadInputError, CaseDataError
from cases.matpower import read_matpower
from cases.model import BUS_PQ, BUS_PV, BUS_SLACK

DATA = SHARED_DATA / "matpower"

BUS = """mpc.bus = [
\t1\t3\t0\t0\t0\t0\t1\t1.0\t0\t230\t1\t1.1\t0.9;
\t2\t2\t50\t10\t0\t0\t1\t0.98\t-2\t230\t1\t1.1\t0.9;
\t3\t1\t150\t-20\t5\t40\t1\t0.97\t-5\t115\t1\t1.1\t0.9;
\t4\t2\t0\t0\t0\t0\t1\t1.01\t-3\t115\t1\t1.1\t0.9;
];
"""
GEN = """mpc.gen = [
\t1\t0\t0\t300\t-300\t1.04\t100\t1\t250\t10;
\t2\t80\t20\t300\t-300\t1.025\t100\t1\t300\t10;
\t2\t40\t5\t300\t-300\t1.025\t100\t1\t300\t10;
\t4\t90\t0\t300\t-300\t1.03\t100\t0\t300\t10;
];
"""
BRANCH = """mpc.branch = [
\t1\t2\t0.01\t0.1\t0.02\t250\t250\t250\t0\t0\t1\t-360\t360;
\t2\t3\t0.0\t0.05\t0\t250\t250\t250\t0.98\t3\t1\t-360\t360;
\t3\t4\t0.02\t0.2\t0.01\t250\t250\t250\t0\t0\t1\t-360\t360;
\t1\t4\t0.02\t0.2\t0.01\t250\t250\t250\t0\t0\t0\t-360\t360;
];
"""


def _write(tmp_path, bus=BUS, gen=GEN, branch=BRANCH, base="mpc.baseMVA = 50;\n", name="tiny.m"):
    text = ("function mpc = tiny\n%TINY  four-bus test case\nmpc.version = '2';\n"
            + base + bus + gen + branch)
    path = tmp_path / name
    path.write_text(text)
    return path


def test_tiny_case_mapping(tmp_path):
    case = read_matpower(_write(tmp_path))
    b, br = case.buses, case.branches
    assert case.name == "tiny" and case.base_mva == 50
    assert list(b["number"]) == [1, 2, 3, 4]
    # type 3 -> slack, 2 -> PV, 1 -> PQ; bus 4 is PV but its only generator is out -> PQ
    assert list(b["kind"]) == [BUS_SLACK, BUS_PV, BUS_PQ, BUS_PQ]
    # MW / MVAr -> pu on baseMVA = 50
    np.testing.assert_allclose(b["p_load"], [0, 1.0, 3.0, 0])
    np.testing.assert_allclose(b["q_load"], [0, 0.2, -0.4, 0])
    np.testing.assert_allclose(b["g_shunt"], [0, 0, 0.1, 0])
    np.testing.assert_allclose(b["b_shunt"], [0, 0, 0.8, 0])
    # two in-service generators at bus 2 are summed; the out-of-service one at bus 4 is not
    np.testing.assert_allclose(b["p_gen"], [0, 2.4, 0, 0])
    np.testing.assert_allclose(b["q_gen"], [0, 0.5, 0, 0])
    # VG overrides VM at slack and PV buses only
    np.testing.assert_allclose(b["v_mag"], [1.04, 1.025, 0.97, 1.01])
    np.testing.assert_allclose(b["v_ang_deg"], [0, -2, -5, -3])
    np.testing.assert_allclose(b["base_kv"], [230, 230, 115, 115])
    # ratio 0 -> 1; shift and status read
    np.testing.assert_allclose(br["tap"], [1, 0.98, 1, 1])
    np.testing.assert_allclose(br["shift_deg"], [0, 3, 0, 0])
    assert list(br["status"]) == [1, 1, 1, 0]
    np.testing.assert_allclose(br["b"], [0.02, 0, 0.01, 0.01])
    for name in ("machines", "exciters", "stabilizers", "svcs"):
        assert getattr(case, name).rows == 0


@needs_data("matpower", "case145.m")
def test_case145_counts_and_totals():
    case = read_matpower(f"{DATA}/case145.m")
    b = case.buses
    assert b.rows == 145 and case.branches.rows == 453
    assert case.slack_bus == 145
    # file: 50 generators, one at the slack bus 145 -> 49 PV buses
    assert int(np.sum(b["kind"] == BUS_PV)) == 49
    # spot values read off the file (bus 142: Pd 17737 MW, Bs 2210 MVAr; gen 142: VG 1.155)
    i = case.bus_index()[142]
    assert b["p_load"][i] == pytest.approx(177.37)
    assert b["b_shunt"][i] == pytest.approx(22.10)
    assert b["v_mag"][i] == pytest.approx(1.155)
    assert b["p_gen"][i] == pytest.approx(244.49)


def test_missing_branch_matrix(tmp_path):
    path = _write(tmp_path, branch="")
    with pytest.raises(CaseDataError, match=r"tiny\.m: matrix 'mpc\.branch' is missing"):
        read_matpower(path)


def test_missing_base_mva(tmp_path):
    with pytest.raises(CaseDataError, match=r"tiny\.m: scalar 'mpc\.baseMVA' is missing"):
        read_matpower(_write(tmp_path, base=""))


def test_matrix_with_too_few_columns(tmp_path):
    short = "mpc.branch = [\n\t1\t2\t0.01\t0.1\t0.02\t250\t250\t250\t0\t0;\n];\n"
    with pytest.raises(CaseDataError,
                       match=r"tiny\.m: matrix 'mpc\.branch' row 1 has 10 columns, need at least 11 "
                             r"\(BR_STATUS is column 11\)"):
        read_matpower(_write(tmp_path, branch=short))


def test_one_short_row(tmp_path):
    ragged = BRANCH.replace("\t0\t0\t1\t-360\t360;\n\t1\t4", "\t0\t0\t1;\n\t1\t4")
    with pytest.raises(CaseDataError, match=r"tiny\.m: matrix 'mpc\.branch' row 3 .* has 11 values, "
                                            r"row 1 has 13"):
        read_matpower(_write(tmp_path, branch=ragged))


def test_gen_at_unknown_bus(tmp_path):
    gen = GEN.replace("\t4\t90", "\t7\t90")
    with pytest.raises(CaseDataError, match=r"tiny\.m: mpc\.gen row 4: GEN_BUS = 7 is not a bus of mpc\.bus"):
        read_matpower(_write(tmp_path, gen=gen))


def test_branch_at_unknown_bus(tmp_path):
    branch = BRANCH.replace("\t3\t4\t0.02", "\t3\t9\t0.02")
    with pytest.raises(CaseDataError,
                       match=r"tiny\.m: mpc\.branch row 3 \(3-9\): T_BUS = 9 is not a bus of mpc\.bus"):
        read_matpower(_write(tmp_path, branch=branch))


def test_isolated_bus_type_unsupported(tmp_path):
    bus = BUS.replace("\t3\t1\t150", "\t3\t4\t150")
    with pytest.raises(CaseDataError, match=r"mpc\.bus row 3 \(bus 3\): BUS_TYPE = 4 \(isolated\) "
                                            r"is not supported"):
        read_matpower(_write(tmp_path, bus=bus))


def test_slack_without_generator(tmp_path):
    gen = GEN.replace("\t1\t0\t0\t300\t-300\t1.04\t100\t1", "\t1\t0\t0\t300\t-300\t1.04\t100\t0")
    with pytest.raises(CaseDataError, match=r"mpc\.bus row 1 \(bus 1\): reference bus .* "
                                            r"no in-service generator"):
        read_matpower(_write(tmp_path, gen=gen))


def test_conflicting_voltage_set_points(tmp_path):
    gen = GEN.replace("\t2\t40\t5\t300\t-300\t1.025", "\t2\t40\t5\t300\t-300\t1.03")
    with pytest.raises(CaseDataError, match=r"mpc\.gen row 3 \(bus 2\): VG = 1\.03 pu differs from "
                                            r"VG = 1\.025 pu of mpc\.gen row 2"):
        read_matpower(_write(tmp_path, gen=gen))


def test_bad_branch_status(tmp_path):
    branch = BRANCH.replace("\t0\t0\t0\t-360", "\t0\t0\t2\t-360")
    with pytest.raises(CaseDataError, match=r"mpc\.branch row 4 \(1-4\): BR_STATUS = 2, must be 0 or 1"):
        read_matpower(_write(tmp_path, branch=branch))


def test_unreadable_file(tmp_path):
    with pytest.raises(BadInputError, match=r"MATPOWER case file .*nope\.m: no such file or directory"):
        read_matpower(tmp_path / "nope.m")
