"""cases.psse.raw: the PSS/E RAW parser.

Counts are checked against an independent count (plain text processing of the section
markers below, not the parser), spot values against numbers read by hand from the files
(line numbers cited), and bad input against the messages (file, line, record, field).
"""
from __future__ import annotations

import importlib.util
import os
import re
from pathlib import Path

import pytest
from conftest import SHARED_DATA, needs_data
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cases.errors import CaseDataError
from cases.files import MAX_FILE_BYTES
from cases.psse.raw import column, columns, parse_raw, read_raw, split_fields

RAW_FILES = ["psse/ACTIVSg2000.RAW", "psse/IEEE_39_bus.RAW", "psse/Hawaii40_20231026.RAW",
             "andes/kundur.raw", "andes/ieee14.raw", "andes/npcc.raw", "andes/wecc.raw"]


# ------------------------------------------------------------------ independent section counts
def _sections(path: Path) -> list[list[str]]:
    """The data lines of each section: split at ``0 /`` / ``0`` lines, stop at ``Q``."""
    sections, cur = [], []
    for line in path.read_text().splitlines()[3:]:
        s = line.strip()
        if s == "Q" or re.match(r"0\s*(/|$)", s):
            sections.append(cur)
            cur = []
            if s == "Q":
                break
        elif s:
            cur.append(line)
    return sections


def _transformer_counts(lines: list[str]) -> tuple[int, int]:
    """(2W, 3W): a record is 4 lines when its third field K is 0, else 5."""
    n2 = n3 = 0
    k = 0
    while k < len(lines):
        three = int(lines[k].split(",")[2]) != 0
        n3 += three
        n2 += not three
        k += 5 if three else 4
    return n2, n3


def _with_data(*rows):
    return [pytest.param(*row, marks=needs_data(*row[0].split("/"))) for row in rows]


@pytest.mark.parametrize("name", _with_data(*[(n,) for n in RAW_FILES]))
def test_counts_match_an_independent_count(name):
    path = SHARED_DATA / name
    raw = read_raw(path)
    sec = _sections(path)
    assert len(raw.buses) == len(sec[0])
    assert len(raw.loads) == len(sec[1])
    assert len(raw.fixed_shunts) == len(sec[2])
    assert len(raw.generators) == len(sec[3])
    assert len(raw.branches) == len(sec[4])
    assert (len(raw.two_winding), len(raw.three_winding)) == _transformer_counts(sec[5])
    assert len(raw.areas) == len(sec[6])
    assert len(raw.switched_shunts) == len(sec[16])
    assert raw.unsupported == ()          # none of these files has DC, FACTS, GNE ... records


# sizes the files' own titles and SOURCES.md state
@pytest.mark.parametrize("name, rev, buses, gens", _with_data(
    ("psse/ACTIVSg2000.RAW", 33, 2000, 544), ("psse/IEEE_39_bus.RAW", 33, 39, 10),
    ("andes/npcc.raw", 32, 140, 48), ("andes/wecc.raw", 32, 179, 29), ("andes/ieee14.raw", 32, 14, 5)))
def test_sizes_stated_by_the_sources(name, rev, buses, gens):
    raw = read_raw(SHARED_DATA / name)
    assert (raw.case.REV, len(raw.buses), len(raw.generators)) == (rev, buses, gens)


# ANDES 2.0.0, ``andes.load(raw, setup=False)`` on each file (run here on 2026-12-16): its Bus, PQ,
# PV + Slack, Shunt (fixed and switched shunts), Line (branches and transformers) and Area counts.
ANDES_COUNTS = {
    "psse/ACTIVSg2000.RAW": (2000, 1350, 544, 157, 3206, 8), "psse/IEEE_39_bus.RAW": (39, 31, 10, 2, 46, 1),
    "psse/Hawaii40_20231026.RAW": (37, 27, 45, 1, 89, 1), "andes/kundur.raw": (10, 2, 4, 0, 15, 2),
    "andes/ieee14.raw": (14, 11, 5, 2, 20, 2), "andes/npcc.raw": (140, 92, 48, 0, 233, 6),
    "andes/wecc.raw": (179, 104, 29, 40, 263, 0)}


def _andes_view(raw):
    return (len(raw.buses), len(raw.loads), len(raw.generators), len(raw.fixed_shunts) + len(raw.switched_shunts),
            len(raw.branches) + len(raw.two_winding) + 3 * len(raw.three_winding), len(raw.areas))


@pytest.mark.parametrize("name", _with_data(*[(n,) for n in ANDES_COUNTS]))
def test_counts_match_andes(name):
    assert _andes_view(read_raw(SHARED_DATA / name)) == ANDES_COUNTS[name]


if importlib.util.find_spec("andes") is not None:   # a test-only reference, not in the [test] extra yet
    @pytest.mark.slow
    @pytest.mark.parametrize("name", _with_data(("andes/ieee14.raw",), ("andes/npcc.raw",), ("andes/wecc.raw",),
                                                ("psse/IEEE_39_bus.RAW",), ("psse/Hawaii40_20231026.RAW",)))
    def test_counts_and_values_match_live_andes(name):
        """ANDES's own PSS/E reader (an independent implementation) on the same file: counts, and
        bus voltages, loads, generators, branch and transformer impedances and taps field by field."""
        import andes
        import numpy as np
        ss = andes.load(str(SHARED_DATA / name), setup=False, no_output=True, default_config=True)
        raw = read_raw(SHARED_DATA / name)
        live = (ss.Bus.n, ss.PQ.n, ss.PV.n + ss.Slack.n, ss.Shunt.n, ss.Line.n, ss.Area.n)
        assert live == ANDES_COUNTS[name] == _andes_view(raw)
        sb = raw.case.SBASE
        a = {k: np.asarray(v) for k, v in dict(
            bus=ss.Bus.idx.v, v0=ss.Bus.v0.v, a0=ss.Bus.a0.v, pq_bus=ss.PQ.bus.v, p0=ss.PQ.p0.v, q0=ss.PQ.q0.v,
            bus1=ss.Line.bus1.v, bus2=ss.Line.bus2.v, r=ss.Line.r.v, x=ss.Line.x.v, b=ss.Line.b.v).items()}
        np.testing.assert_array_equal(a["bus"], column(raw.buses, "I"))
        np.testing.assert_allclose(a["v0"], column(raw.buses, "VM"), rtol=1e-12)
        np.testing.assert_allclose(a["a0"], np.deg2rad(column(raw.buses, "VA")), rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(a["pq_bus"], column(raw.loads, "I"))
        np.testing.assert_allclose(a["p0"], column(raw.loads, "PL") / sb, rtol=1e-12)
        np.testing.assert_allclose(a["q0"], column(raw.loads, "QL") / sb, rtol=1e-12)
        nb = len(raw.branches)
        np.testing.assert_array_equal(a["bus1"][:nb], column(raw.branches, "I"))
        np.testing.assert_array_equal(a["bus2"][:nb], column(raw.branches, "J"))
        for ours, theirs in (("R", "r"), ("X", "x"), ("B", "b")):
            np.testing.assert_allclose(a[theirs][:nb], column(raw.branches, ours), rtol=1e-12)
        t = raw.transformers     # ANDES's Line entries after the branches; these files have CW = CZ = 1
        assert {(x.CW, x.CZ) for x in t} == {(1, 1)}
        line = {k: np.asarray(getattr(ss.Line, k).v)[nb:] for k in ("r", "x", "tap", "phi")}
        np.testing.assert_allclose(line["r"], column(t, "R1_2"), rtol=1e-12)
        np.testing.assert_allclose(line["x"], column(t, "X1_2"), rtol=1e-12)
        np.testing.assert_allclose(line["tap"], column(t, "WINDV1") / column(t, "WINDV2"), rtol=1e-12)
        np.testing.assert_allclose(line["phi"], np.deg2rad(column(t, "ANG1")), rtol=1e-12, atol=1e-15)
        pv, sl = ss.PV, ss.Slack
        gens = sorted(zip([*pv.bus.v, *sl.bus.v], [*pv.p0.v, *sl.p0.v], [*pv.Sn.v, *sl.Sn.v]))
        assert gens == pytest.approx(sorted((g.I, g.PG / sb, g.MBASE) for g in raw.generators), rel=1e-12)


@needs_data("psse", "ACTIVSg2000.RAW")
def test_activsg2000_spot_values():
    raw = read_raw(SHARED_DATA / "psse" / "ACTIVSg2000.RAW")
    c = raw.case    # line 1: " 0,    100.00, 33, 0, 0, 60.00  / February 14, 2018 ..."
    assert (c.IC, c.SBASE, c.REV, c.XFRRAT, c.NXFRAT, c.BASFRQ) == (0, 100.0, 33, 0, 0, 60.0)
    assert c.title1.startswith("This is a synthetic power system model")
    b = raw.buses[0]  # line 4: 1001,'ODESSA 2 0  ', 115.0000,1, 1, 9, 1,0.97943562, -22.734843, 1.1, 0.9, 1.1, 0.9
    assert (b.I, b.NAME, b.BASKV, b.IDE, b.AREA, b.ZONE, b.VM, b.VA, b.EVLO, b.line) == \
        (1001, "ODESSA 2 0", 115.0, 1, 1, 9, 0.97943562, -22.734843, 0.9, 4)
    g = raw.generators[0]  # line 3361: 1004,'1 ', 158.250, -30.380, 44.940, -30.380,1.01, 0, 253.200, ...
    assert (g.I, g.ID, g.PG, g.QG, g.QT, g.QB, g.VS, g.MBASE, g.ZX, g.PT, g.PB, g.line) == \
        (1004, "1", 158.25, -30.38, 44.94, -30.38, 1.01, 253.2, 1.0, 211.0, 63.3, 3361)
    t = raw.transformers[0]  # lines 6252-6255: 1004, 1003, 0,'1 ' / 4.5E-3,1.1582E-1, 100 / 1.0,230.0,...
    assert (t.I, t.J, t.K, t.CKT, t.R1_2, t.X1_2, t.SBASE1_2, t.WINDV1, t.NOMV1, t.RATA1, t.RMA1, t.NTP1,
            t.WINDV2, t.NOMV2, t.line) == \
        (1004, 1003, 0, "1", 4.5e-3, 0.11582, 100.0, 1.0, 230.0, 250.0, 1.5, 159, 1.0, 115.0, 6252)
    # line 9890: 8107,2,0,1,1.03000,1.03000, 0,100.0,'        ', 23.67, 1, 30.00
    s = next(s for s in raw.switched_shunts if s.I == 8107)
    assert (s.MODSW, s.STAT, s.BINIT, s.N1, s.B1, s.N2, s.line) == (2, 1, 23.67, 1, 30.0, 0, 9890)
    assert [a.ARNAME for a in raw.areas][:2] == ["Far West", "North"]


@needs_data("andes", "npcc.raw")
def test_npcc_spot_values_v32():
    raw = read_raw(SHARED_DATA / "andes" / "npcc.raw")
    b = raw.buses[0]   # line 4: 1,'MILLSTONE PT', 345.0000,1, 1, 1, 1,1.01517, 4.8434  (v32: no NVHI...)
    assert (b.NAME, b.VM, b.VA, b.NVHI) == ("MILLSTONE PT", 1.01517, 4.8434, 1.1)   # NVHI: the default
    g = raw.generators[0]   # line 239: 21,'1 ', 650.000, 215.117, ..., 750.000, 0, 0.2175, ...
    assert (g.I, g.MBASE, g.ZX, g.WMOD, g.WPF, g.line) == (21, 750.0, 0.2175, 0, 1.0, 239)
    t = raw.transformers[0]  # lines 495-498: 1, 21, 0,'1 ',...,'TWO-WINDINGS' / 0.0, 2.0E-2, 100.00
    assert (t.I, t.J, t.NAME, t.R1_2, t.X1_2, t.WINDV1, t.line) == (1, 21, "TWO-WINDINGS", 0.0, 0.02, 1.0, 495)


@needs_data("psse", "IEEE_39_bus.RAW")
def test_ieee39_spot_values():
    raw = read_raw(SHARED_DATA / "psse" / "IEEE_39_bus.RAW")
    sh = raw.fixed_shunts   # lines 76-77: 4,' 1', 1, 0.000, 100.000 / 5,' 1', 1, 0.000, 200.000
    assert [(s.I, s.ID, s.BL, s.line) for s in sh] == [(4, "1", 100.0, 76), (5, "1", 200.0, 77)]
    t = raw.transformers[0]  # lines 125-128: 2, 30 ... / 0.0, 0.0181, 100 / 1.025, 1.000, ... 8, 0, 0, 0
    assert (t.I, t.J, t.X1_2, t.WINDV1, t.NOMV1, t.NTP1, t.CNXA1, t.WINDV2) == (2, 30, 0.0181, 1.025, 1.0, 8,
                                                                                 0.0, 1.0)
    assert column(raw.generators, "MBASE")[0] == 200.0   # line 79: 30,'1 ', 250.000, ..., 200.000


# -------------------------------------------------------------------------- inline snippets
V33 = """\
 0,   100.00, 33, 0, 1, 50.00     / a v33 test case
TITLE ONE
TITLE TWO
    1,'BUS, ONE/A  ', 230.0,3, 1, 2, 1,1.02, 0.0
    2 'BUS 2' 230.0 1 1 2 1 0.99 -3.5 1.1 0.9 1.1 0.9
    3,'BUS 3',  13.8,2
    4,'BUS 4', 115.0,1,   2,   1,   1,1.01,  -2.0
0 / END OF BUS DATA, BEGIN LOAD DATA
    2,'1 ',1,   1,   2,  100.0,  30.0,  20.0,  5.0,  10.0,  -2.0,   1,1, 0
    4,'L2',1
0 / END OF LOAD DATA, BEGIN FIXED SHUNT DATA
    2,'1 ',1, 0.0, 25.0
0 / END OF FIXED SHUNT DATA, BEGIN GENERATOR DATA
    1,'1 ', 50.0, 10.0, 99.0, -99.0, 1.02, 0, 200.0, 0.0, 0.25
    3,'1 ', 80.0
    3,'2 ', 40.0,,,,,, 120.0
0 / END OF GENERATOR DATA, BEGIN BRANCH DATA
    1,     2,'1 ', 0.01, 0.1, 0.02, 100.0,,, 0.0, 0.01, 0.0, 0.01, 1, 1, 12.5
0 / END OF BRANCH DATA, BEGIN TRANSFORMER DATA
    2,     3,     0,'T1',2,1,1, 0.0, -0.001,2,'XF 2-3      ',1
0.002, 0.08, 100.0
235.0, 230.0, 5.0, 120.0, 130.0, 140.0, 1, 3, 1.1, 0.9, 1.05, 0.95, 33, 0, 0.0, 0.0
13.8, 13.8
    2,     3,     4,'1 ',1,2,1, 0.001, -0.002,1,'THREE WDG',1
0.01, 0.10, 100.0, 0.02, 0.20, 50.0, 0.03, 0.30, 50.0, 1.01, -1.5
1.02, 0.0, 0.0, 100.0, 0.0, 0.0, 0, 0, 1.1, 0.9, 1.1, 0.9, 33, 0, 0.0, 0.0
1.0, 0.0, 30.0, 50.0
0.98
0 / END OF TRANSFORMER DATA, BEGIN AREA DATA
    1,     1,    10.0,  5.0,'AREA ONE'
    2
0 / END OF AREA DATA, BEGIN TWO-TERMINAL DC DATA
'DC1', 1, 5.0, 500.0, 500.0
 2, 4, 30.0, 5.0, 15.0, 10.0, 0.0, 0.0, 230.0, 1.0, 1.1, 0.9, 0.00625, 0, 0, 0, '1', 0.0
 4, 4, 20.0, 15.0, 15.0, 10.0, 0.0, 0.0, 115.0, 1.0, 1.1, 0.9, 0.00625, 0, 0, 0, '1', 0.0
0 / END OF TWO-TERMINAL DC DATA, BEGIN VOLTAGE SOURCE CONVERTER DATA
0 / END OF VSC DATA, BEGIN IMPEDANCE CORRECTION DATA
0 / END OF IMPEDANCE CORRECTION DATA, BEGIN MULTI-TERMINAL DC DATA
'MTDC1', 2, 2, 1, 1, 500.0, 0, 0.0
 2, 4, 30.0, 5.0, 15.0, 0.0, 0.0, 230.0, 1.0, 1.1, 0.9, 0.00625, 500.0, 1.0, 100.0, 0.0
 4, 4, 20.0, 15.0, 15.0, 0.0, 0.0, 115.0, 1.0, 1.1, 0.9, 0.00625, -500.0, 1.0, 100.0, 0.0
 1, 2, 1, 1, 'DCB1', 0, 0.0, 1
 2, 4, 1, 1, 'DCB2', 0, 0.0, 1
 1, 2, '1', 1, 5.0, 0.0
0 / END OF MULTI-TERMINAL DC DATA, BEGIN MULTI-SECTION LINE DATA
0 / END OF MULTI-SECTION LINE DATA, BEGIN ZONE DATA
    2,'ZONE 2'
0 / END OF ZONE DATA, BEGIN INTER-AREA TRANSFER DATA
0 / END OF INTER-AREA TRANSFER DATA, BEGIN OWNER DATA
    1,'OWNER 1'
0 / END OF OWNER DATA, BEGIN FACTS DEVICE DATA
'FACTS 1', 4, 0, 1
0 / END OF FACTS DEVICE DATA, BEGIN SWITCHED SHUNT DATA
    4,1,0,1,1.05,0.95,0,100.0,'',  15.0, 2, 10.0, 1, -5.0
0 / END OF SWITCHED SHUNT DATA, BEGIN GNE DEVICE DATA
'GNE1', 'MYMODEL', 2, 1, 2, 12, 1, 0, 1, 1, 0
1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0
0.0, 12.0
3
0 / END OF GNE DEVICE DATA, BEGIN INDUCTION MACHINE DATA
0 / END OF INDUCTION MACHINE DATA
Q
"""


def _write(tmp_path, text, name="case.raw"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_v33_snippet_fields_defaults_and_syntax(tmp_path):
    raw = read_raw(_write(tmp_path, V33))
    assert (raw.case.BASFRQ, raw.case.NXFRAT, raw.case.title1, raw.case.title2) == (50.0, 1, "TITLE ONE", "TITLE TWO")
    b1, b2, b3, b4 = raw.buses
    assert b1.NAME == "BUS, ONE/A"                                   # comma and slash inside quotes
    assert (b2.NAME, b2.VA, b2.NVHI, b2.line) == ("BUS 2", -3.5, 1.1, 5)   # blank-separated
    assert (b3.IDE, b3.AREA, b3.ZONE, b3.VM, b3.NVLO) == (2, 1, 1, 1.0, 0.9)   # defaults
    ld, l2 = raw.loads
    assert (ld.PL, ld.QL, ld.IP, ld.IQ, ld.YP, ld.YQ, ld.SCALE) == (100.0, 30.0, 20.0, 5.0, 10.0, -2.0, 1)
    assert (l2.ID, l2.AREA, l2.ZONE, l2.OWNER, l2.PL) == ("L2", 2, 1, 1, 0.0)   # AREA/ZONE/OWNER of bus 4
    g1, g2, g3 = raw.generators
    assert (g1.MBASE, g1.ZX, g2.MBASE, g2.QT, g2.QB, g2.ZX) == (200.0, 0.25, 100.0, 9999.0, -9999.0, 1.0)
    assert (g3.ID, g3.PG, g3.QG, g3.VS, g3.MBASE) == ("2", 40.0, 0.0, 1.0, 120.0)   # empty fields -> defaults
    (br,) = raw.branches
    assert (br.B, br.RATEA, br.RATEB, br.BI, br.BJ, br.LEN, br.O1) == (0.02, 100.0, 0.0, 0.01, 0.01, 12.5, 1)
    t2, t3 = raw.transformers
    assert (t2.CW, t2.MAG2, t2.NAME, t2.WINDV1, t2.ANG1, t2.COD1, t2.CONT1, t2.VMA1, t2.WINDV2) == \
        (2, -0.001, "XF 2-3", 235.0, 5.0, 1, 3, 1.05, 13.8)
    assert raw.two_winding == (t2,) and raw.three_winding == (t3,)
    assert (t3.K, t3.CZ, t3.NMETR, t3.R2_3, t3.X3_1, t3.SBASE2_3, t3.VMSTAR, t3.ANSTAR) == \
        (4, 2, 1, 0.02, 0.30, 50.0, 1.01, -1.5)
    assert (t3.WINDV1, t3.ANG2, t3.RATA2, t3.WINDV3, t3.NOMV3, t3.line) == (1.02, 30.0, 50.0, 0.98, 0.0, 24)
    assert [(a.I, a.ISW, a.PDES, a.ARNAME) for a in raw.areas] == [(1, 1, 10.0, "AREA ONE"), (2, 0, 0.0, "")]
    assert raw.zones[0].ZONAME == "ZONE 2" and raw.owners[0].OWNAME == "OWNER 1"
    (ss,) = raw.switched_shunts
    assert (ss.BINIT, ss.N1, ss.B1, ss.N2, ss.B2, ss.N3) == (15.0, 2, 10.0, 1, -5.0, 0)
    # counted, with their line spans, never silently dropped
    assert [(u.section, u.count, u.spans) for u in raw.unsupported] == [
        ("two-terminal DC line", 1, ((33, 35),)), ("multi-terminal DC line", 1, ((39, 44),)),
        ("FACTS device", 1, ((52, 52),)), ("GNE device", 1, ((56, 59),))]
    assert raw.unsupported_summary().startswith("two-terminal DC line x1 (lines 33-35); multi-terminal DC line x1")


V32 = """\
0,   100.00,  32, 0, 1, 60.00     / PSS(R)E 32 RAW
T1
T2
     1,'A           ',  20.0000,3,   1,   1,   1,1.00000,  32.6732
     2,'B           ', 230.0000,1,   1,   1,   1,0.98337,  27.6488
 0 /End of Bus data, Begin Load data
     2,'1 ',1,   1,   1,  1159.000,   -73.500,     0.000,     0.000,     0.000,     0.000,   1,1
 0 /End of Load data, Begin Fixed shunt data
 0 /End of Fixed shunt data, Begin Generator data
     1,'1 ', 745.861, 143.612, 600.000, 0.000,1.00000, 0, 900.000, 0.0, 0.25, 0.0, 0.0,1.0,1, 100.0, 900.0, 0.0, 1,1.0
 0 /End of Generator data, Begin Branch data
 0 /End of Branch data, Begin Transformer data
     1,     2,     0,'1 ',1,1,1, 0.00000E+0, 0.00000E+0,2,'            ',1,   1,1.0000
 1.00000E-3, 1.20000E-2,   100.00
1.00000, 0.000, 0.000, 0.00, 0.00, 0.00, 0, 0, 1.10000, 0.90000, 1.10000, 0.90000, 33, 0, 0.00000, 0.00000, 0.000
1.00000,   0.000
 0 /End of Transformer data, Begin Area interchange data
Q
"""


def test_blank_continuation_line_takes_the_defaults(tmp_path):
    # line 23 (WINDV2, NOMV2 of a CW = 2 transformer) left blank: WINDV2 = base kV of bus J (13.8 kV)
    t2 = read_raw(_write(tmp_path, _replace_line(V33, 23, ""))).transformers[0]
    assert (t2.WINDV2, t2.NOMV2) == (13.8, 0.0)


def test_v32_snippet_and_q_ends_early(tmp_path):
    raw = read_raw(_write(tmp_path, V32))
    assert raw.case.REV == 32 and len(raw.buses) == 2 and raw.loads[0].INTRPT == 0
    assert (raw.generators[0].MBASE, raw.transformers[0].X1_2, raw.transformers[0].line) == (900.0, 0.012, 13)
    assert raw.areas == () and raw.switched_shunts == ()


def test_columns_are_numpy_arrays(tmp_path):
    cols = columns(read_raw(_write(tmp_path, V33)).buses)
    assert list(cols["I"]) == [1, 2, 3, 4] and cols["VM"].dtype == float and cols["VA"][1] == -3.5
    assert columns(()) == {}


def test_split_fields():
    assert split_fields("1,,2 3 , '4, /x' / comment, 5") == ["1", None, "2", "3", "'4, /x'"]
    assert split_fields("1 'open") is None


# ------------------------------------------------------------------------------- bad input
def _replace_line(text, lineno, new):
    lines = text.splitlines()
    lines[lineno - 1] = new
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("lineno, new, match", [
    (14, "    1,'1 ', 50.0, 10.0, 99.0, -99.0, 1.02, 0, abc, 0.0, 0.25",
     r"case\.raw line 14: generator record: field MBASE = 'abc' is not a number"),
    (18, "    1,     2,'1 ', 0.01", r"line 18: branch record: field X \(field 5\) is missing"),
    (4, "    1,'BUS 1', 230.0, 3.5", r"line 4: bus record: field IDE = '3.5' is not an integer"),
    (4, "    x1,'BUS 1'", r"line 4: bus record: field I = 'x1' is not an integer"),
    (9, "    2,'1 ',1,   1,   2,  nan", r"line 9: load record: field PL = 'nan' is not a number"),
    (22, "235.0, 230.0, 5.0, 120.0, 130.0, 140.0, 1, 3, 1.1, 0.9, 1.05, 0.95, 33, 0, 0.0, 0.0, 0, 7, 8",
     r"line 22: transformer \(line 3\) record: 19 fields, .* at most 17"),
    (5, "    2 'BUS 2", r"line 5: bus record: a quoted string is not closed"),
])
def test_bad_records_name_file_line_record_field(tmp_path, lineno, new, match):
    path = _write(tmp_path, _replace_line(V33, lineno, new))
    with pytest.raises(CaseDataError, match=match):
        read_raw(path)


@pytest.mark.parametrize("rev, match", [
    ("34", r"line 1: PSS/E revision REV = 34 is not supported: this reader reads revisions 32, 33, 35; the "
           r"revision-34 layouts .* PSS/E can save the case as v33 or v35"),
    ("36", r"REV = 36 is not supported.*newer"), ("31", r"REV = 31 is not supported.*older"),
    ("", r"line 1: case identification record: field REV \(field 3\) is missing"),
    ("x", r"field REV \(field 3\) = 'x' is not an integer")])
def test_unsupported_or_unknown_revision(tmp_path, rev, match):
    first = f" 0,   100.00, {rev}, 0, 1, 50.00" if rev else " 0,   100.00"
    with pytest.raises(CaseDataError, match=match):
        read_raw(_write(tmp_path, _replace_line(V33, 1, first)))


def test_header_comments_are_skipped_before_the_version_is_read(tmp_path):
    text = "@!IC,SBASE,REV,XFRRAT,NXFRAT,BASFRQ\n0, 100.0, 34, 0, 0, 60.0\n" + V33.split("\n", 1)[1]
    with pytest.raises(CaseDataError, match=r"line 2: PSS/E revision REV = 34 is not supported"):
        read_raw(_write(tmp_path, text))


# A revision-35 case written by hand from the POM v35 record layouts (the field lists as
# powsybl's PSS/E reader, psse-model/.../pf/io/*Data.java, reads them): '@!' column headers,
# system-wide data, 12 ratings, NREG/BASLOD, NODE, ZCOD, switched-shunt ID and block status,
# a multi-line impedance correction table, a system switching device and a substation block.
V35 = """\
@!IC,SBASE,REV,XFRRAT,NXFRAT,BASFRQ
 0, 100.00, 35, 0, 1, 60.00 / a v35 test case
TITLE 35

GENERAL, THRSHZ=0.0001, PQBRAK=0.7, BLOWUP=5.0
0 / END OF SYSTEM-WIDE DATA, BEGIN BUS DATA
@!   I,'NAME',        BASKV, IDE,AREA,ZONE,OWNER, VM,        VA,    NVHI,   NVLO,   EVHI,   EVLO
    1,'B1', 230.0, 3, 1, 1, 1, 1.02, 0.0, 1.1, 0.9, 1.1, 0.9
    2,'B2', 230.0, 1, 1, 1, 1, 1.01, -2.0
    3,'B3',  13.8, 2
0 / END OF BUS DATA, BEGIN LOAD DATA
    2,'1', 1, 1, 1, 50.0, 10.0, 5.0, 1.0, 2.0, -1.0, 1, 1, 0, 3.0, 0.5, 1, 'COM'
0 / END OF LOAD DATA, BEGIN FIXED SHUNT DATA
0 / END OF FIXED SHUNT DATA, BEGIN GENERATOR DATA
    3,'1', 40.0, 5.0, 30.0, -30.0, 1.01, 2, 7, 60.0, 0.0, 0.2, 0.0, 0.0, 1.0, 1, 100.0, 50.0, 0.0, 1, 1, 1.0
0 / END OF GENERATOR DATA, BEGIN BRANCH DATA
    1, 2,'1', 0.01, 0.1, 0.02, 'LINE 1-2', 100.0, 110.0, 120.0, 0, 0, 0, 0, 0, 0, 0, 0, 130.0, 0.0, 0.01
0 / END OF BRANCH DATA, BEGIN SYSTEM SWITCHING DEVICE DATA
    1, 2,'S1', 0.0001, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 2, 'BREAKER'
0 / END OF SYSTEM SWITCHING DEVICE DATA, BEGIN TRANSFORMER DATA
    2, 3, 0,'1', 1, 1, 1, 0.0, 0.0, 2, 'T23', 1, 1, 1.0
0.002, 0.08, 100.0
1.03, 0.0, 0.0, 90.0, 95.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 99.0, 1, 3, 7, 1.1, 0.9, 1.05, 0.95, 17, 0, 0.0, 0.0, 0.0
1.0, 0.0
    1, 2, 3,'3W', 1, 1, 1, 0.0, 0.0, 2, 'T3W', 1, 1, 1.0, 0, 1.0, 0, 1.0, 0, 1.0, 'YNyn0d1', 1
0.01, 0.1, 100.0, 0.02, 0.2, 100.0, 0.03, 0.3, 100.0, 1.0, 0.0
1.01, 0.0, 0.0, 80.0
1.0, 0.0, 0.0, 70.0
0.99
0 / END OF TRANSFORMER DATA, BEGIN AREA DATA
    1, 1, 0.0, 10.0, 'A1'
0 / END OF AREA DATA, BEGIN TWO-TERMINAL DC DATA
0 / END OF TWO-TERMINAL DC DATA, BEGIN VOLTAGE SOURCE CONVERTER DATA
0 / END OF VOLTAGE SOURCE CONVERTER DATA, BEGIN IMPEDANCE CORRECTION DATA
    1, -30.0, 1.1, 0.1, -24.0, 1.09, 0.0, 0.0, 1.0, 0.0, 6.0, 1.0, 0.0, 12.0, 1.0, 0.0, 18.0, 1.0, 0.0
       24.0, 1.09, 0.0, 30.0, 1.1, 0.0, 0.0, 0.0, 0.0
0 / END OF IMPEDANCE CORRECTION DATA, BEGIN MULTI-TERMINAL DC DATA
0 / END OF MULTI-TERMINAL DC DATA, BEGIN MULTI-SECTION LINE DATA
0 / END OF MULTI-SECTION LINE DATA, BEGIN ZONE DATA
0 / END OF ZONE DATA, BEGIN INTER-AREA TRANSFER DATA
0 / END OF INTER-AREA TRANSFER DATA, BEGIN OWNER DATA
0 / END OF OWNER DATA, BEGIN FACTS CONTROL DEVICE DATA
0 / END OF FACTS CONTROL DEVICE DATA, BEGIN SWITCHED SHUNT DATA
    2,'SH', 1, 0, 1, 1.05, 0.95, 0, 0, 100.0, '', 20.0, 1, 2, 10.0, 0, 1, 5.0
0 / END OF SWITCHED SHUNT DATA, BEGIN GNE DEVICE DATA
0 / END OF GNE DEVICE DATA, BEGIN INDUCTION MACHINE DATA
0 / END OF INDUCTION MACHINE DATA, BEGIN SUBSTATION DATA
    1,'STATION 1', 0.0, 0.0, 0.1
    1,'N1', 1, 1, 1.0, 0.0
    2,'N2', 1, 1, 1.0, 0.0
0 / END OF SUBSTATION NODE DATA, BEGIN SUBSTATION SWITCHING DEVICE DATA
    1, 2,'1','SW', 2, 1, 1, 0.0, 0.0, 0.0, 0.0
0 / END OF SUBSTATION SWITCHING DEVICE DATA, BEGIN SUBSTATION EQUIPMENT TERMINAL DATA
    1, 1,'B', 2,'1'
0 / END OF SUBSTATION EQUIPMENT TERMINAL DATA
0 / END OF SUBSTATION DATA
Q
"""


def test_v35_snippet(tmp_path):
    raw = read_raw(_write(tmp_path, V35))
    assert (raw.case.REV, raw.case.line, raw.case.title1) == (35, 2, "TITLE 35")
    assert raw.system_wide == ("GENERAL, THRSHZ=0.0001, PQBRAK=0.7, BLOWUP=5.0",)
    assert [b.line for b in raw.buses] == [8, 9, 10]                      # the '@!' line is skipped
    (ld,) = raw.loads
    assert (ld.PL, ld.IP, ld.YQ, ld.INTRPT, ld.DGENP, ld.DGENQ, ld.DGENM, ld.LOADTYPE) == \
        (50.0, 5.0, -1.0, 0, 3.0, 0.5, 1, "COM")
    (g,) = raw.generators
    assert (g.IREG, g.NREG, g.MBASE, g.ZX, g.PT, g.PB, g.BASLOD, g.O1) == (2, 7, 60.0, 0.2, 50.0, 0.0, 1, 1)
    (br,) = raw.branches
    assert (br.NAME, br.RATE1, br.RATE3, br.RATE12, br.GI, br.BI, br.RATEA) == \
        ("LINE 1-2", 100.0, 120.0, 130.0, 0.0, 0.01, 0.0)               # v35 fills RATE1-RATE12
    t2, t3 = raw.transformers
    assert (t2.WINDV1, t2.RATE1_1, t2.RATE1_2, t2.RATE1_12, t2.COD1, t2.CONT1, t2.NODE1, t2.RMA1, t2.NTP1) == \
        (1.03, 90.0, 95.0, 99.0, 1, 3, 7, 1.1, 17)
    assert (t3.K, t3.VECGRP, t3.ZCOD, t3.X2_3, t3.RATE1_1, t3.RATE2_1, t3.WINDV3) == (3, "YNyn0d1", 1, 0.2, 80.0,
                                                                                    70.0, 0.99)
    (ss,) = raw.switched_shunts
    assert (ss.ID, ss.SWREG, ss.NREG, ss.BINIT, ss.S1, ss.N1, ss.B1, ss.S2, ss.N2, ss.B2, ss.S3) == \
        ("SH", 0, 0, 20.0, 1, 2, 10.0, 0, 1, 5.0, 1)
    assert [(u.section, u.spans) for u in raw.unsupported] == [
        ("system switching device", ((19, 19),)), ("impedance correction table", ((35, 36),)),
        ("substation", ((48, 55),))]


def test_truncated_files(tmp_path):
    lines = V33.splitlines()
    with pytest.raises(CaseDataError, match=r"line 10: the file ends inside the load data .*truncated"):
        read_raw(_write(tmp_path, "\n".join(lines[:10]) + "\n"))
    with pytest.raises(CaseDataError, match=r"line 20: transformer record begun here needs 4 lines; the file ends "
                                            r"after line 21"):
        read_raw(_write(tmp_path, "\n".join(lines[:21]) + "\n"))
    with pytest.raises(CaseDataError, match=r"line 2: no data"):
        read_raw(_write(tmp_path, "\n\n"))


@pytest.mark.parametrize("lineno, new, match", [
    (5, "    1 'DUP' 230.0", r"line 5: bus record: bus 1 is already defined at line 4"),
    (14, "    9,'1 ', 50.0", r"line 14: generator record: I = 9 is not a bus of the bus data \(lines 4-7\)"),
    (16, "    3,'1 ', 40.0", r"line 16: generator record: bus 3 ID '1' is already used by the generator "
                             r"record at line 15"),
    (10, "    2,'1 ',1", r"line 10: load record: bus 2 ID '1' is already used by the load record at line 9"),
    (18, "    1,     7,'1 ', 0.01, 0.1", r"line 18: branch record: J = 7 is not a bus"),
    (24, "    2,     3,     8,'1 ',1,2,1, 0.001, -0.002,1,'THREE WDG',1", r"line 24: transformer record: K = 8 is not"),
    (54, "    6,1,0,1,1.05,0.95,0,100.0,'',  15.0", r"line 54: switched shunt record: I = 6 is not a bus"),
])
def test_broken_references_name_both_records(tmp_path, lineno, new, match):
    with pytest.raises(CaseDataError, match=match):
        read_raw(_write(tmp_path, _replace_line(V33, lineno, new)))


def test_two_switched_shunts_at_a_bus_before_v35(tmp_path):
    lines = V33.splitlines()
    lines.insert(54, lines[53])          # line 54 (switched shunt at bus 4) repeated as line 55
    with pytest.raises(CaseDataError, match=r"line 55: switched shunt record: bus 4 ID '1' is already used by the "
                                            r"switched shunt record at line 54"):
        read_raw(_write(tmp_path, "\n".join(lines) + "\n"))


def test_file_rules_apply(tmp_path):
    bad = tmp_path / "latin1.raw"
    bad.write_bytes(V33.replace("TITLE ONE", "TITL\xc9 ONE").encode("latin-1"))
    with pytest.raises(CaseDataError, match=r"latin1\.raw line 2: byte 0xc9 .* not UTF-8"):
        read_raw(bad)
    with pytest.raises(CaseDataError, match="is a folder"):
        read_raw(tmp_path)
    with pytest.raises(CaseDataError, match="no such file"):
        read_raw(tmp_path / "missing.raw")
    big = tmp_path / "big.raw"                       # sparse: refused from its size, never read
    with open(big, "wb") as fh:
        fh.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(CaseDataError, match=r"big\.raw: \d+ bytes, larger than the \d+ bytes accepted for a PSS/E RAW"):
        read_raw(big)
    if hasattr(os, "mkfifo"):
        fifo = tmp_path / "pipe.raw"
        os.mkfifo(fifo)
        with pytest.raises(CaseDataError, match="named pipe"):
            read_raw(fifo)


# ---------------------------------------------------------------------------- property tests
_LINES = V33.splitlines()
_LINE_NO = re.compile(r"line \d+")


def _only_case_data_errors(text: str) -> None:
    try:
        parse_raw(text, "fuzz.raw")
    except CaseDataError as exc:
        msg = str(exc)
        assert msg.startswith("fuzz.raw line "), msg
        assert _LINE_NO.search(msg), msg


@settings(derandomize=True, max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, len(_LINES)), st.integers(0, 30), st.sampled_from(["drop", "garbage", "empty", "quote"]),
       st.sampled_from(["abc", "1e999", "-", "''", "1.5", "0", "Q", "/", ",,,"]))
def test_fuzz_mutated_field_gives_only_case_data_errors(lineno, k, how, garbage):
    fields = _LINES[lineno - 1].split(",")
    k = min(k, len(fields) - 1)
    if how == "drop":
        del fields[k:]
    elif how == "garbage":
        fields[k] = garbage
    elif how == "empty":
        fields[k] = ""
    else:
        fields[k] = "'" + fields[k]
    _only_case_data_errors(_replace_line(V33, lineno, ",".join(fields)))


@settings(derandomize=True, max_examples=60, deadline=None)
@given(st.integers(0, len(V33)))
def test_fuzz_truncation_gives_only_case_data_errors(cut):
    _only_case_data_errors(V33[:cut])


@settings(derandomize=True, max_examples=60, deadline=None)
@given(st.integers(1, len(_LINES)), st.sampled_from(["delete", "duplicate"]))
def test_fuzz_deleted_or_repeated_line_gives_only_case_data_errors(lineno, how):
    lines = list(_LINES)
    if how == "delete":
        del lines[lineno - 1]
    else:
        lines.insert(lineno, lines[lineno - 1])
    _only_case_data_errors("\n".join(lines) + "\n")


_LINES_35 = V35.splitlines()


@settings(derandomize=True, max_examples=80, deadline=None)
@given(st.integers(1, len(_LINES_35)), st.integers(0, 30), st.sampled_from(["drop", "garbage", "delete", "dup"]))
def test_fuzz_v35_gives_only_case_data_errors(lineno, k, how):
    lines = list(_LINES_35)
    fields = lines[lineno - 1].split(",")
    k = min(k, len(fields) - 1)
    if how == "drop":
        lines[lineno - 1] = ",".join(fields[:k])
    elif how == "garbage":
        fields[k] = "x"
        lines[lineno - 1] = ",".join(fields)
    elif how == "delete":
        del lines[lineno - 1]
    else:
        lines.insert(lineno, lines[lineno - 1])
    _only_case_data_errors("\n".join(lines) + "\n")

