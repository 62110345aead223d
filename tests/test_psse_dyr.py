"""cases.psse.dyr: the PSS/E DYR parser, the model registry and attachments().

Model counts are checked against the per-model lists of ``../shared/data/SOURCES.md``;
bad input against the messages (file, line, model, bus, ID).
"""
from __future__ import annotations

import importlib.util
import re

import pytest
from conftest import SHARED_DATA, needs_data
from hypothesis import given, settings
from hypothesis import strategies as st

from cases.errors import CaseDataError
from cases.psse.dyr import FAMILIES, MODELS, attachments, parse_dyr, read_dyr
from cases.psse.raw import parse_raw, read_raw

# SOURCES.md, the "DYR:" column of each file
SOURCES_COUNTS = {
    "psse/ACTIVSg2000_dynamics.dyr": dict(
        GENROU=410, GENSAL=25, ESST4B=278, EXPIC1=61, EXAC2=38, IEEET1=23, ESDC1A=12, ESAC6A=7, EXAC1=6, SCRX=5,
        ESAC1A=4, ESDC2A=1, GGOV1=367, IEEEG1=43, HYGOV=25, IEEEST=434),
    "psse/IEEE_39_bus.dyr": dict(GENROU=10, IEEEST=10),
    "psse/Hawaii40_20231026.dyr": dict(GENROU=36, GGOV1=24, IEEEST=16, ESST4B=16, IEEEG1=12, IEEET1=8, EXST1=6,
                                       ESST1A=6, REGCA1=9, REECA1=9, REPCA1=9),
    "andes/ieee14.dyr": dict(GENROU=5, ESST3A=4, EXST1=1, TGOV1=3, IEEEG1=2, ST2CUT=2, IEEEST=1),
    "andes/npcc_full.dyr": dict(GENROU=27, GENCLS=21, IEEEX1=24, TGOV1=29),
    "andes/wecc_full.dyr": dict(GENROU=29, IEEEG1=29, ST2CUT=25, EXST1=17, ESDC2A=8, IEEEST=4, ESST3A=4),
    "andes/kundur_full.dyr": dict(GENROU=4, EXDC2=4, TGOV1=4),      # "GENROU + EXDC2 + TGOV1 on the 4 machines"
    "andes/kundur_gencls.dyr": dict(GENCLS=4),                      # "classical GENCLS machines, plus a line toggle"
}
RAW_OF = {"psse/ACTIVSg2000_dynamics.dyr": "psse/ACTIVSg2000.RAW", "psse/IEEE_39_bus.dyr": "psse/IEEE_39_bus.RAW",
          "psse/Hawaii40_20231026.dyr": "psse/Hawaii40_20231026.RAW", "andes/ieee14.dyr": "andes/ieee14.raw",
          "andes/npcc_full.dyr": "andes/npcc.raw", "andes/wecc_full.dyr": "andes/wecc.raw",
          "andes/kundur_full.dyr": "andes/kundur.raw", "andes/kundur_gencls.dyr": "andes/kundur.raw"}


def _with_data(names):
    return [pytest.param(n, marks=needs_data(*n.split("/"))) for n in names]


@pytest.mark.parametrize("name", _with_data(SOURCES_COUNTS))
def test_model_counts_match_sources_md(name):
    dyr = read_dyr(SHARED_DATA / name)
    assert dict(dyr.model_counts()) == SOURCES_COUNTS[name]
    for rec in dyr.records:                              # every registered model has its count
        if rec.spec is not None:
            assert len(rec.params) == rec.spec.count
    unknown = {m for m in SOURCES_COUNTS[name] if m not in MODELS}
    assert set(dyr.unknown_models()) == unknown          # Hawaii's REGCA1/REECA1/REPCA1, by name and count


@pytest.mark.parametrize("name", _with_data(SOURCES_COUNTS))
def test_attachments_on_the_shared_cases(name):
    dyr, raw = read_dyr(SHARED_DATA / name), read_raw(SHARED_DATA / RAW_OF[name])
    att = attachments(dyr, raw)
    assert att.errors == ()
    machines = [m for m in att.machines.values() if m.machine is not None]
    assert len(machines) == sum(n for m, n in SOURCES_COUNTS[name].items()
                                if m in MODELS and MODELS[m].family == "machine")
    assert all(m.raw_line is not None for m in att.machines.values())
    if name == "psse/IEEE_39_bus.dyr":                  # IEEEST without exciter: warnings, not errors
        assert len(att.warnings) == 10
        assert "stabilizer IEEEST at bus 30 ID '1' has no exciter" in att.warnings[0].message
    elif name == "psse/ACTIVSg2000_dynamics.dyr":       # 544 generators, 435 machine models
        (w,) = att.warnings
        assert len(att.unmodelled) == 109 == 544 - 435
        assert re.search(r"ACTIVSg2000\.RAW: 109 generators \(98 in service, 9364\.4 MW\) have no model in", w.message)
    else:
        assert att.warnings == () and att.unmodelled == ()


@needs_data("andes", "kundur_full.dyr")
def test_multi_line_records_and_non_psse_records():
    dyr = read_dyr(SHARED_DATA / "andes" / "kundur_full.dyr")
    g = dyr.records[0]       # lines 1-3: 1 'GENROU' 1 8.0000 0.30000E-01 0.40000 0.50000E-01 / ... / 0.55 ... /
    assert (g.bus, g.model, g.id, g.line, g.last_line) == (1, "GENROU", "1", 1, 3)
    assert g.named() == dict(Td10=8.0, Td20=0.03, Tq10=0.4, Tq20=0.05, H=6.5, D=0.0, Xd=1.8, Xq=1.7, Xd1=0.3,
                             Xq1=0.55, Xd2=0.25, Xl=0.06, S10=0.0, S12=0.0)
    e = dyr.records[1]       # lines 4-7: 1 'EXDC2 ' 1 ... (model name with a blank inside the quotes)
    assert (e.model, e.line, e.last_line, e.named()["VRMIN"], e.named()["SE2"]) == ("EXDC2", 4, 7, -4.16, 1.0)
    (toggle,) = dyr.non_psse  # line 37:   Line 'Toggle' Line_8     2.0  /
    assert (toggle.fields, toggle.line, toggle.model) == (("Line", "Toggle", "Line_8", "2.0"), 37, "Toggle")
    assert "non-PSS/E records: Toggle x1" in dyr.summary()


@needs_data("psse", "ACTIVSg2000_dynamics.dyr")
def test_activsg2000_spot_values():
    dyr = read_dyr(SHARED_DATA / "psse" / "ACTIVSg2000_dynamics.dyr")
    r = dyr.records
    # lines 1-2: 1048 'GENROU' 1 6.528700 0.050000 1.262800 0.081400 5.000000 0.000000 2.121400 / 1.983200 ...
    assert (r[0].line, r[0].last_line, r[0].named()["H"], r[0].named()["S12"]) == (1, 2, 5.0, 0.6653)
    # line 3: 1048 'ESST4B' 1 0 3.9436 3.9436 1 -1 0 1 0 1 -1 0 6.8885 0 8.7286 0.08 0 0 /
    assert r[1].named()["KPR"] == 3.9436 and r[1].named()["KP"] == 6.8885 and r[1].named()["THETAP"] == 0.0
    ggov = r[2].named()      # line 4: 1048 'GGOV1' 1 1 1 0.04 1 0.05 -0.05 10 2 ... 99 -99 /
    assert (ggov["Rselect"], ggov["Flag"], ggov["R"], ggov["Tpelec"], ggov["Rup"], ggov["Rdown"]) == \
        (1, 1, 0.04, 1, 99, -99)
    pss = r[3].named()       # line 5: 1048 'IEEEST' 1 1 0 1.013 0.013 0 0 1.013 0.113 0 0.02 0 0 1.65 1.65 3 ...
    assert (pss["MODE"], pss["BUSR"], pss["A1"], pss["KS"], pss["LSMAX"], pss["VCL"]) == (1, 0, 1.013, 3, 0.1, 0)


def test_registry_is_complete_and_consistent():
    issue13 = ("GENCLS GENROU GENSAL SEXS IEEET1 IEEEX1 EXST1 ESST1A ESST3A ESST4B EXDC2 ESDC1A ESDC2A EXAC1 "
               "ESAC1A SCRX EXAC2 EXPIC1 ESAC6A TGOV1 IEEEG1 HYGOV GGOV1 IEEEST ST2CUT PSS2A").split()
    assert sorted(MODELS) == sorted(issue13)
    for spec in MODELS.values():
        assert spec.family in FAMILIES and spec.source
        assert len(set(spec.names)) == spec.count, spec.name
    # counts documented by PSS/E (ICONs + CONs) as the sources give them
    counts = dict(GENCLS=2, GENROU=14, GENSAL=12, SEXS=6, IEEET1=14, IEEEX1=16, EXST1=12, ESST1A=20, ESST3A=21,
                  ESST4B=17, EXDC2=16, ESDC1A=16, ESDC2A=16, EXAC1=17, ESAC1A=19, SCRX=8, EXAC2=23, EXPIC1=24,
                  ESAC6A=23, TGOV1=7, IEEEG1=22, HYGOV=12, GGOV1=35, IEEEST=19, ST2CUT=20, PSS2A=23)
    assert {m: s.count for m, s in MODELS.items()} == counts


# ----------------------------------------------------------------------------- inline snippets
DYR = """\
// a comment line
  1 'GENROU' 1  6.5 0.05 1.26 0.08 5.0 0.0 2.12
  1.98 0.17 0.45 0.10 0.077 0.14 0.67  /  text after the slash is a comment
  1 'SEXS' 1, 0.1, 10.0, 100.0, 0.1, 0.0, 4.0 /
  1 PSS2A '1' 1 0 3 0 5 1 10 10 0 10 0 10 1.47 1 0.5 0.1 2.4 0.16 0.02 0.16 0.02 0.1 -0.1 /
  2 'GENCLS' 'G2' 3.0 0.0 /
  2 'USRMDL' 'G2' 'MYMODEL' 1 2 0 3 /
  Line 'Toggle' Line_1 1.0 /
  3 'IEEEST' 1 1 0 0 0 0 0 0 0 1 0.05 3 0.5 10 10 1 0.2 -0.2 0 0 /
"""


def _write(tmp_path, text, name="case.dyr"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_snippet_syntax(tmp_path):
    dyr = read_dyr(_write(tmp_path, DYR))
    g, ex, pss, cls, usr, st_ = dyr.records
    assert (g.line, g.last_line, len(g.params)) == (2, 3, 14)
    assert ex.named() == dict(TATB=0.1, TB=10.0, K=100.0, TE=0.1, EMIN=0.0, EMAX=4.0)   # commas
    assert (pss.model, pss.id, pss.named()["N"], pss.named()["VSTMIN"]) == ("PSS2A", "1", 1, -0.1)   # unquoted
    assert (cls.id, cls.params) == ("G2", (3.0, 0.0))
    assert (usr.model, usr.text, usr.params) == ("USRMDL", ("MYMODEL",), (1, 2, 0, 3))   # unknown: kept
    assert dyr.unknown_models() == {"USRMDL": 1}
    assert [r.line for r in dyr.non_psse] == [8]
    assert st_.named()["T5"] == 10


RAW = """\
 0, 100.0, 33, 0, 0, 60.0 / test
T
T
 1,'A', 20.0, 3
 2,'B', 20.0, 2
 3,'C', 20.0, 2
 4,'D', 20.0, 1
0 / END OF BUS DATA
0 / END OF LOAD DATA
0 / END OF FIXED SHUNT DATA
 1,'1 ', 100.0
 2,'G2', 50.0
 4,'9', 0.0
0 / END OF GENERATOR DATA
Q
"""


def test_attachments_report_missing_generators_and_orphan_controls(tmp_path):
    raw = parse_raw(RAW, "case.raw")
    dyr = parse_dyr(DYR, "case.dyr")
    att = attachments(dyr, raw)
    m1 = att.machines[(1, "1")]
    assert (m1.machine.model, m1.exciter.model, m1.governor, m1.stabilizer.model, m1.raw_line) == \
        ("GENROU", "SEXS", None, "PSS2A", 11)
    assert att.machines[(2, "G2")].other[0].model == "USRMDL"
    errors = [i.message for i in att.errors]
    # bus 3 has no generator in the RAW; its IEEEST also has no machine model
    assert any(re.search(r"case\.dyr line 9: IEEEST \(line 9\) refer to generator ID '1' at bus 3, which the RAW "
                         r"does not have: bus 3 is at case\.raw line 6, it has no generator", e) for e in errors)
    assert any("IEEEST (line 9) at bus 3 ID '1' have no machine model" in e for e in errors)
    assert [i.lines for i in att.warnings] == [(9,), (13,)]   # no exciter; and RAW gen (4, '9') has no model
    assert [(g.I, g.ID) for g in att.unmodelled] == [(4, "9")]
    # a second exciter at a machine
    att2 = attachments(parse_dyr(DYR + "  1 'EXST1' 1 0 1 -1 0 0 100 0.1 5 -5 0 0 1 /\n", "case.dyr"), raw)
    assert any("EXST1 at bus 1 ID '1' is a second exciter of this generator (the first: SEXS at line 4)"
               in i.message for i in att2.errors)
    # a stabilizer whose remote input bus (BUSR = 99) is not in the RAW
    att4 = attachments(parse_dyr(DYR.replace("3 'IEEEST' 1 1 0 ", "3 'IEEEST' 1 1 99 "), "case.dyr"), raw)
    assert any("IEEEST at bus 3 ID '1': BUSR = 99 is not a bus of case.raw" in i.message for i in att4.errors)
    # a record at a bus whose generators have other IDs: both records' lines
    att3 = attachments(parse_dyr("  4 'GENCLS' 1 3.0 0.0 /\n", "x.dyr"), raw)
    (err,) = att3.errors
    assert "its generators: ID '9' (case.raw line 13)" in err.message and err.lines == (1, 7, 13)


@pytest.mark.parametrize("text, match", [
    ("  1 'GENCLS' 1 3.0 /\n", r"case\.dyr line 1: GENCLS record at bus 1 ID '1' \(lines 1-1\): 1 parameters, "
                               r"GENCLS has 2 \(H D\)"),
    ("  1 'SEXS' 1 0.1 10.0\n 100.0 abc 0.0 4.0 /\n",
     r"case\.dyr line 2: SEXS record at bus 1 ID '1': parameter 4 \(TE\) = 'abc' is not a number"),
    ("  1 'GENCLS' 1 3.0 0.0 /\n  2 'GENROU' 1 6.5 0.05\n 1.26 0.08\n",
     r"case\.dyr line 2: the GENROU record at bus 2 ID '1' begun here has no closing '/' before the end of the file "
     r"\(line 3\)"),
    ("  1 'GENCLS' /\n", r"line 1: DYR record .* has 2 fields; a record needs BUS 'MODEL' ID"),
    ("  1 'GENCLS 1 3.0 0.0 /\n", r"line 1: a quoted string is not closed"),
    ("  1 'TGOV1' 1 0.05 0.5 1 0 2 7 0 0 /\n", r"TGOV1 record at bus 1 ID '1' \(lines 1-1\): 8 parameters, TGOV1 "
                                              r"has 7 \(R T1 VMAX VMIN T2 T3 Dt\)"),
    ("  1 'GENCLS' 1 nan 0.0 /\n", r"parameter 1 \(H\) = 'nan' is not a number"),
])
def test_bad_input_names_file_line_model_bus_id(tmp_path, text, match):
    with pytest.raises(CaseDataError, match=match):
        read_dyr(_write(tmp_path, text))


def test_file_rules_apply(tmp_path):
    p = tmp_path / "bad.dyr"
    p.write_bytes(b"1 'GENCLS' 1 3.0 0.0 /\n2 '\xff' 1 /\n")
    with pytest.raises(CaseDataError, match=r"bad\.dyr line 2: byte 0xff"):
        read_dyr(p)
    with pytest.raises(CaseDataError, match="is a folder"):
        read_dyr(tmp_path)


@settings(derandomize=True, max_examples=150, deadline=None)
@given(st.integers(0, len(DYR)), st.sampled_from(["", "x", "/", "'", "1e999", " 7 ", "\n"]))
def test_fuzz_only_case_data_errors(pos, insert):
    try:
        parse_dyr(DYR[:pos] + insert + DYR[pos:], "fuzz.dyr")
        parse_dyr(DYR[:pos], "fuzz.dyr")
    except CaseDataError as exc:
        assert re.match(r"fuzz\.dyr line \d+: ", str(exc)), str(exc)


# ANDES 2.0 reads ESST1A (Hawaii40: KA = 100, TA = -100, VAMAX = 453.97) and ESAC1A (ACTIVSg2000:
# KA = 15.2, VAMAX = 326) in another order than the PSS/E CON lists of MODELS (PowerSystems.jl's map
# agrees with MODELS, and only MODELS' reading gives positive time constants and KA >> VAMAX).
ANDES_DISAGREES = {"ESST1A", "ESAC1A"}
_ANDES_MACHINE = dict(Xd="xd", Xq="xq", Xd1="xd1", Xq1="xq1", Xd2="xd2", Xl="xl")


@needs_data("psse", "Hawaii40_20231026.dyr")
def test_esst1a_reading_is_physical():
    rec = next(r for r in read_dyr(SHARED_DATA / "psse" / "Hawaii40_20231026.dyr").records if r.model == "ESST1A")
    # line 135: 37 'ESST1A' 1 1 1 0 100 -100 8.36 10.87 8.07 7.45 453.97 0.37 100 -100 100 -100 0.05 0.05 1.04 5 2.8 /
    p = rec.named()
    assert rec.line == 135
    assert (p["TC"], p["TB"], p["KA"], p["TA"], p["VAMAX"], p["KLR"], p["ILR"]) == (8.36, 10.87, 453.97, 0.37, 100,
                                                                                   5, 2.8)


if importlib.util.find_spec("andes") is not None:   # a test-only reference, not in the [test] extra yet
    @pytest.mark.slow
    @pytest.mark.parametrize("raw_name, dyr_name", [
        pytest.param(RAW_OF[d], d, marks=needs_data(*d.split("/"))) for d in
        ("andes/ieee14.dyr", "andes/kundur_full.dyr", "andes/npcc_full.dyr", "andes/wecc_full.dyr",
         "psse/Hawaii40_20231026.dyr")])
    def test_parameters_match_live_andes_by_name(raw_name, dyr_name):
        """ANDES's DYR reader on the same files: every parameter ANDES keeps under our name agrees."""
        import andes
        import numpy as np
        ss = andes.load(str(SHARED_DATA / raw_name), addfile=str(SHARED_DATA / dyr_name), setup=False,
                        no_output=True, default_config=True)
        dyr = read_dyr(SHARED_DATA / dyr_name)
        compared = 0
        for model, n in dyr.model_counts().items():
            if model not in MODELS or model in ANDES_DISAGREES or model not in ss.models:
                continue
            theirs, recs = ss.models[model], [r for r in dyr.records if r.model == model]
            assert theirs.n == n, model
            for k, name in enumerate(MODELS[model].names):
                attr = "M" if name == "H" else _ANDES_MACHINE.get(name, name)
                if not hasattr(theirs, attr):
                    continue
                ours = np.array([(2.0 if name == "H" else 1.0) * r.params[k] for r in recs])   # ANDES M = 2H
                np.testing.assert_allclose(np.asarray(getattr(theirs, attr).v, float), ours, rtol=1e-12,
                                           err_msg=f"{model}.{name}")
                compared += 1
        assert compared > 20

