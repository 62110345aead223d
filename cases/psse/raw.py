"""PSS/E RAW power-flow files (revisions 32, 33 and 35) read into record tables.

:func:`read_raw` parses a RAW file into a :class:`RawData`: one tuple of small frozen
records per data category, every field PSS/E gives kept under the name the PSS/E
*Program Operation Manual* (POM, "Power Flow Raw Data File Contents", v32/v33) gives it
(``I, NAME, BASKV, IDE, AREA, ZONE, OWNER, VM, VA ...``; ``R1-2`` is spelled ``R1_2``).
It only parses and checks references; converting the tables into a
:class:`cases.model.Case` is a separate step.

Record layouts (POM v33, section 5.2).  Revision 32 files are read with the same layouts:
the fields marked v33 were appended at the ends of records, so a v32 record simply
lacks them and they take their defaults (the rawd32 writer already writes CNXA):

==================  ======================================================================
case identification ``IC, SBASE, REV, XFRRAT, NXFRAT, BASFRQ`` then two title lines
bus                 ``I, 'NAME', BASKV, IDE, AREA, ZONE, OWNER, VM, VA`` [v33: ``NVHI, NVLO,
                    EVHI, EVLO``]
load                ``I, ID, STATUS, AREA, ZONE, PL, QL, IP, IQ, YP, YQ, OWNER, SCALE``
                    [v33: ``INTRPT``]: constant power (PL, QL, MW/Mvar), constant current
                    (IP, IQ, MW/Mvar at 1 pu) and constant admittance (YP, YQ, MW/Mvar at
                    1 pu; the POM: YQ is negative for an inductive load, positive for a
                    capacitive one) kept apart
fixed shunt         ``I, ID, STATUS, GL, BL``
generator           ``I, ID, PG, QG, QT, QB, VS, IREG, MBASE, ZR, ZX, RT, XT, GTAP, STAT,
                    RMPCT, PT, PB, O1, F1, ..., O4, F4, WMOD, WPF``
branch              ``I, J, CKT, R, X, B, RATEA, RATEB, RATEC, GI, BI, GJ, BJ, ST, MET, LEN,
                    O1, F1, ..., O4, F4``
transformer         4 lines (two-winding, ``K = 0``) or 5 lines (three-winding):
                    ``I, J, K, CKT, CW, CZ, CM, MAG1, MAG2, NMETR, 'NAME', STAT, O1, F1, ...,
                    O4, F4`` [v33: ``VECGRP``] /
                    ``R1-2, X1-2, SBASE1-2`` [3W: ``, R2-3, X2-3, SBASE2-3, R3-1, X3-1,
                    SBASE3-1, VMSTAR, ANSTAR``] /
                    ``WINDV1, NOMV1, ANG1, RATA1, RATB1, RATC1, COD1, CONT1, RMA1, RMI1,
                    VMA1, VMI1, NTP1, TAB1, CR1, CX1`` [v33: ``CNXA1``] /
                    2W: ``WINDV2, NOMV2``; 3W: winding 2 and winding 3 as winding 1
area                ``I, ISW, PDES, PTOL, 'ARNAME'``
zone, owner         ``I, 'ZONAME'``, ``I, 'OWNAME'``
switched shunt      ``I, MODSW, ADJM, STAT, VSWHI, VSWLO, SWREM, RMPCT, 'RMIDNT', BINIT,
                    N1, B1, ..., N8, B8``
==================  ======================================================================

Revision 35 (POM v35; the field lists checked against powsybl's PSS/E reader,
``psse/psse-model/src/main/java/com/powsybl/psse/model/pf/io``): ``@!`` column-header
lines, a system-wide data section before the buses (kept as text in
:attr:`RawData.system_wide`), loads with ``DGENP, DGENQ, DGENM, LOADTYPE``, generators
with ``NREG`` after IREG and ``BASLOD`` after PB, branches with ``'NAME'`` and
``RATE1 ... RATE12`` (instead of RATEA-RATEC), system switching devices after the branches,
transformer windings with ``RATEn_1 ... RATEn_12`` and ``NODEn`` (after CONTn) and a
three-winding ``ZCOD``, switched shunts with ``ID``, ``SWREG, NREG`` (for SWREM) and a
status ``Sk`` per block, multi-line impedance correction tables and a substation section.
Each record class holds the union of the revisions' fields; a field a revision lacks
keeps its default.  Revision 34 is refused (its layouts sit between v33 and v35 and the
sources disagree on them; PSS/E saves a case in v33 or v35 on request).

The other categories (two-terminal DC, VSC DC, impedance correction tables,
multi-terminal DC, multi-section lines, inter-area transfers, FACTS devices, GNE
devices, induction machines; v35: system switching devices, substations) are not parsed
field by field: their records are counted, with their line spans, in
:attr:`RawData.unsupported`, so that a converter can list them by type and count instead
of dropping them silently.

Syntax accepted: fields separated by commas and/or blanks (two commas in a row leave a
field empty: it takes its default), strings in single or double quotes (commas, blanks
and ``/`` inside quotes are kept), everything after an unquoted ``/`` is a comment, a
section ends with a record whose first field is ``0`` (``0 / END OF BUS DATA, BEGIN LOAD
DATA``), ``Q`` ends the data, missing trailing fields take the POM defaults (a load's
AREA/ZONE/OWNER those of its bus, a generator's MBASE the system SBASE, a CW = 2
transformer's WINDV the bus base voltage ...).  Blank lines and ``@!`` comment lines
between records are skipped; a blank continuation line of a multi-line record (a
transformer's line 4, say) is a line whose fields all take their defaults.  Other
revisions than 32, 33 and 35 are detected from REV and refused with a message.

Every error is a :class:`~cases.errors.CaseDataError` naming the file, the line, the
record type and the field, e.g. ``npcc.raw line 153: generator record: field MBASE =
'abc' is not a number``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cases.errors import CaseDataError
from cases.files import read_user_text
from cases.psse.raw_layouts import (
    LAYOUTS,
    REQUIRED,
    TRANSFORMER_LAYOUTS,
    UNION,
    Area,
    Branch,
    Bus,
    FixedShunt,
    Generator,
    Load,
    Owner,
    SwitchedShunt,
    Transformer,
    Zone,
)

__all__ = ["read_raw", "parse_raw", "RawData", "CaseId", "Unsupported", "SUPPORTED_REVISIONS",
           "Bus", "Load", "FixedShunt", "Generator", "Branch", "Transformer", "Area", "Zone", "Owner",
           "SwitchedShunt", "column", "columns", "split_fields"]

#: RAW revisions (the REV field of the first record) this reader parses.
SUPPORTED_REVISIONS = (32, 33, 35)

# ------------------------------------------------------------------------------------- tokenizer
_TOKEN = re.compile(r"'[^']*'|\"[^\"]*\"|[^\s,/'\"]+|[,/]|['\"]")


def split_fields(text: str) -> list[str | None] | None:
    """The fields of one RAW/DYR data line, up to an unquoted ``/``.

    Parameters
    ----------
    text : str
        One line of the file.

    Returns
    -------
    list of str or None, or None
        The fields: separated by commas and/or blanks, an empty field between two commas
        is ``None``, quoted strings keep their quotes (so a caller can tell ``'1'`` from
        ``1``).  ``None`` when a quote is not closed on the line.
    """
    if '"' not in text:   # split at the single quotes: odd pieces are the strings
        out: list[str | None] = []
        after_value = False
        pieces = text.split("'")
        last = len(pieces) - 1
        for idx, piece in enumerate(pieces):
            if idx & 1:
                if idx == last:
                    return None
                out.append("'" + piece + "'")
                after_value = True
                continue
            cut = piece.find("/")
            for k, part in enumerate((piece if cut < 0 else piece[:cut]).split(",")):
                if k:                     # a comma before this part
                    if not after_value:
                        out.append(None)
                    after_value = False
                words = part.split()
                if words:
                    out.extend(words)
                    after_value = True
            if cut >= 0:
                break
        return out
    out = []
    after_value = False
    for m in _TOKEN.finditer(text):
        t = m.group()
        if t == ",":
            if not after_value:
                out.append(None)
            after_value = False
        elif t == "/":
            break
        elif t == "'" or t == '"':
            return None
        else:
            out.append(t)
            after_value = True
    return out


def _unquote(tok: str) -> str:
    if len(tok) >= 2 and tok[0] == tok[-1] and tok[0] in "'\"":
        return tok[1:-1]
    return tok


@dataclass(frozen=True)
class CaseId:
    """The case identification record and the two title lines.

    Attributes
    ----------
    IC : int
        Change code (0 base case, 1 add to the working case).
    SBASE : float
        System MVA base.
    REV : int
        PSS/E revision of the file's layout.
    XFRRAT : int
        Units of transformer ratings (<= 0 MVA, > 0 current in MVA at the bus base).
    NXFRAT : int
        Units of non-transformer branch ratings (as XFRRAT).
    BASFRQ : float
        System base frequency, Hz.
    title1, title2 : str
        The two title lines, verbatim (trailing blanks removed).
    line : int
        Line of the record in the file.
    """
    IC: int
    SBASE: float
    REV: int
    XFRRAT: int
    NXFRAT: int
    BASFRQ: float
    title1: str
    title2: str
    line: int


@dataclass(frozen=True)
class Unsupported:
    """Records of one category this reader does not parse field by field.

    Attributes
    ----------
    section : str
        The category (``"two-terminal DC line"``, ``"FACTS device"``, ...).
    spans : tuple of (int, int)
        The (first, last) line of each record; ``count`` is ``len(spans)``.
    """
    section: str
    spans: tuple[tuple[int, int], ...]

    @property
    def count(self) -> int:
        return len(self.spans)

    def __str__(self) -> str:
        where = ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in self.spans[:5])
        more = f", ... ({self.count - 5} more)" if self.count > 5 else ""
        plural = self.count > 1 or self.spans[0][0] != self.spans[0][1]
        return f"{self.section} x{self.count} (line{'s' if plural else ''} {where}{more})"


@dataclass(frozen=True)
class RawData:
    """The parsed content of one RAW file: one tuple of records per category.

    Attributes
    ----------
    path : str
        The file, as given.
    case : CaseId
        Case identification.
    buses, loads, fixed_shunts, generators, branches, transformers : tuple
        The records (:class:`Bus`, :class:`Load`, :class:`FixedShunt`, :class:`Generator`,
        :class:`Branch`, :class:`Transformer`) in file order.
    areas, zones, owners, switched_shunts : tuple
        :class:`Area`, :class:`Zone`, :class:`Owner`, :class:`SwitchedShunt` records.
    unsupported : tuple of Unsupported
        The categories not parsed field by field, with their record spans (only those present).
    system_wide : tuple of str
        Revision 35: the system-wide data lines, as text.
    """
    path: str
    case: CaseId
    buses: tuple
    loads: tuple
    fixed_shunts: tuple
    generators: tuple
    branches: tuple
    transformers: tuple
    areas: tuple
    zones: tuple
    owners: tuple
    switched_shunts: tuple
    unsupported: tuple[Unsupported, ...]
    system_wide: tuple[str, ...] = ()

    @property
    def two_winding(self) -> tuple:
        """The two-winding transformers (``K == 0``)."""
        return tuple(t for t in self.transformers if t.K == 0)

    @property
    def three_winding(self) -> tuple:
        """The three-winding transformers (``K != 0``)."""
        return tuple(t for t in self.transformers if t.K != 0)

    def bus(self, number: int):
        """The bus record numbered ``number`` (``KeyError`` if absent)."""
        return {b.I: b for b in self.buses}[number]

    def unsupported_summary(self) -> str:
        """One line per unsupported category, ``''`` when there is none."""
        return "; ".join(str(u) for u in self.unsupported)


def column(records, name: str) -> np.ndarray:
    """One field over a record table as a numpy array.

    Parameters
    ----------
    records : sequence of records
        One table of a :class:`RawData` (``raw.buses``, ...).
    name : str
        The field (``"VM"``).

    Returns
    -------
    numpy.ndarray
        E.g. ``column(raw.buses, "VM")``.
    """
    return np.array([getattr(r, name) for r in records])


def columns(records) -> dict[str, np.ndarray]:
    """Every field of a record table as a numpy array, by field name.

    Parameters
    ----------
    records : sequence of records
        One table of a :class:`RawData`, all of one record type.

    Returns
    -------
    dict of str to numpy.ndarray
        ``{}`` for an empty table.
    """
    if not records:
        return {}
    names = records[0].__dataclass_fields__
    return {name: column(records, name) for name in names}


# ------------------------------------------------------------------------------------ sections
# (key, record type in messages), in file order
_SECTIONS_V32 = [
    ("buses", "bus"), ("loads", "load"), ("fixed_shunts", "fixed shunt"), ("generators", "generator"),
    ("branches", "branch"), ("transformers", "transformer"), ("areas", "area"),
    ("two_terminal_dc", "two-terminal DC line"), ("vsc_dc", "VSC DC line"),
    ("impedance_correction", "impedance correction table"), ("multi_terminal_dc", "multi-terminal DC line"),
    ("multi_section", "multi-section line"), ("zones", "zone"), ("inter_area", "inter-area transfer"),
    ("owners", "owner"), ("facts", "FACTS device"), ("switched_shunts", "switched shunt"),
    ("gne", "GNE device")]
_SECTIONS_V33 = _SECTIONS_V32 + [("induction_machines", "induction machine")]
_SECTIONS_V35 = (_SECTIONS_V33[:5] + [("switching_devices", "system switching device")] + _SECTIONS_V33[5:]
                 + [("substations", "substation")])
_SECTIONS = {32: _SECTIONS_V32, 33: _SECTIONS_V33, 35: _SECTIONS_V35}
# lines per record of the unsupported categories with a fixed layout (POM v32, v33, v35)
_FIXED_LINES = {"two_terminal_dc": 3, "vsc_dc": 3, "multi_section": 1, "inter_area": 1, "facts": 1,
                "induction_machines": 1, "switching_devices": 1}


_MISSING: dict = {}


def _complete(rec, cls, ctx, key=None):
    """Fill the fields of ``cls`` a revision's layout lacks with their defaults.

    The fields to fill are found once per (class, revision, layout ``key``) and cached.
    """
    k = (cls, ctx.rev, key)
    missing = _MISSING.get(k)
    if missing is None:
        missing = _MISSING[k] = [f for f in UNION.get(cls, ()) if f[0] not in rec]
    for name, _kind, default in missing:
        rec[name] = 0 if default is REQUIRED else default(rec, ctx) if callable(default) else default
    return rec


class _Ctx:
    __slots__ = ("path", "rev", "sbase", "buses")

    def __init__(self, path, rev, sbase):
        self.path, self.rev, self.sbase, self.buses = path, rev, sbase, {}


def _error(ctx_path, line, msg) -> CaseDataError:
    return CaseDataError(f"{ctx_path} line {line}: {msg}")


def _number(tok, kind):
    """``tok`` as an int ("i") or finite float ("f"); ``None`` if it is not one."""
    s = _unquote(tok).strip()
    if kind == "i":
        try:
            return int(s)
        except ValueError:
            pass
    try:
        v = float(s)
    except ValueError:
        try:
            v = float(s.replace("D", "E").replace("d", "e"))  # Fortran exponent
        except ValueError:
            return None
    if not math.isfinite(v):
        return None
    if kind == "i":
        return int(v) if v == int(v) else None
    return v


_INF = float("inf")


def _fields(toks, spec, rec, ctx, line, rtype):
    """Convert the tokens of one line by ``spec`` into ``rec`` (a dict)."""
    ntok = len(toks)
    if ntok > len(spec):
        raise _error(ctx.path, line, f"{rtype} record: {ntok} fields, a revision-{ctx.rev} "
                                     f"{rtype} record line has at most {len(spec)} "
                                     f"({', '.join(f for f, _, _ in spec)})")
    for k, (name, kind, default) in enumerate(spec):
        tok = toks[k] if k < ntok else None
        if tok is not None and tok[0] in "'\"":
            tok = tok[1:-1] if kind == "s" else (tok[1:-1].strip() or None)
        if tok is None:
            if default is REQUIRED:
                what = "is empty" if k < ntok else f"is missing (the line has {ntok} fields)"
                raise _error(ctx.path, line, f"{rtype} record: field {name} (field {k + 1}) {what}; "
                                             f"it is required")
            rec[name] = default(rec, ctx) if callable(default) else default
            continue
        if kind == "s":
            rec[name] = tok.strip()
            continue
        try:
            v = int(tok) if kind == "i" else float(tok)
            if kind == "f" and not -_INF < v < _INF:
                v = None
        except ValueError:
            v = _number(tok, kind)
        if v is None:
            what = "an integer" if kind == "i" else "a number"
            raise _error(ctx.path, line, f"{rtype} record: field {name} = {tok!r} is not {what}")
        rec[name] = v
    return rec


class _Lines:
    """The data lines after the title, with their numbers; skips blank and ``@!`` lines."""

    def __init__(self, lines, start):
        self.lines, self.i = lines, start

    def next(self, blank_ok=False):
        """(line number, text) of the next data line, or ``None`` at the end of the file.

        ``blank_ok``: take the next line even when it is blank (a continuation line of a
        multi-line record: blank means every field takes its default).
        """
        if blank_ok and self.i < len(self.lines):
            self.i += 1
            return self.i, self.lines[self.i - 1]
        while self.i < len(self.lines):
            text = self.lines[self.i]
            self.i += 1
            s = text.strip()
            if not s or s.startswith("@!"):
                continue
            return self.i, text
        return None


def _tokens(ctx, lineno, text, rtype):
    toks = split_fields(text)
    if toks is None:
        raise _error(ctx.path, lineno, f"{rtype} record: a quoted string is not closed on the line")
    return toks


def _is_end(toks):
    """``"section"`` for a ``0`` terminator, ``"file"`` for ``Q``, else ``None``."""
    if not toks or toks[0] is None:
        return None
    t = toks[0]
    if t in ("Q", "q"):
        return "file"
    if t[0] in "'\"":
        return None
    try:
        return "section" if float(t) == 0 else None
    except ValueError:
        return None


def _continuation(ctx, src, first_line, rtype, k, n):
    got = src.next(blank_ok=True)
    if got is None:
        need = f"{n} lines" if isinstance(n, int) else n
        raise _error(ctx.path, first_line, f"{rtype} record begun here needs {need}; the file ends "
                                           f"after line {k}")
    lineno, text = got
    return lineno, _tokens(ctx, lineno, text, rtype)


def _transformer(ctx, src, lineno, toks):
    rtype = "transformer"
    line1, line2_2w, line2_3w, w1, w2, w3, w2_2w = TRANSFORMER_LAYOUTS[ctx.rev]
    rec = _fields(toks, line1, {}, ctx, lineno, rtype)
    three = rec["K"] != 0
    n = 5 if three else 4
    ln, t = _continuation(ctx, src, lineno, rtype, lineno, n)
    _fields(t, line2_3w if three else line2_2w, rec, ctx, ln, rtype + " (line 2)")
    ln, t = _continuation(ctx, src, lineno, rtype, ln, n)
    _fields(t, w1, rec, ctx, ln, rtype + " (line 3)")
    ln, t = _continuation(ctx, src, lineno, rtype, ln, n)
    if three:
        _fields(t, w2, rec, ctx, ln, rtype + " (line 4)")
        ln, t = _continuation(ctx, src, lineno, rtype, ln, n)
        _fields(t, w3, rec, ctx, ln, rtype + " (line 5)")
    else:
        _fields(t, w2_2w, rec, ctx, ln, rtype + " (line 4)")
    return Transformer(**_complete(rec, Transformer, ctx, three), line=lineno)


def _skip_record(ctx, src, key, rtype, lineno, toks):
    """Consume one record of an unsupported category; its last line number."""
    def need_int(k, what):
        v = _number(toks[k], "i") if k < len(toks) and toks[k] is not None else None
        if v is None or v < 0:
            raise _error(ctx.path, lineno, f"{rtype} record: field {what} (field {k + 1}) is missing or "
                                           f"not a non-negative integer")
        return v

    if key in _FIXED_LINES:
        extra = _FIXED_LINES[key] - 1
    elif key == "impedance_correction":
        if ctx.rev < 35:
            extra = 0
        else:   # v35: I, T1, Re(F1), Im(F1), ... over lines; the last line ends with 0.0, 0.0, 0.0
            last, t = lineno, toks
            while not (len(t) >= 3 and all(_number(x, "f") == 0 for x in t[-3:] if x is not None)
                       and None not in t[-3:]):
                last, t = _continuation(ctx, src, lineno, rtype, last, "its 0.0, 0.0, 0.0 end and more")
            return last
    elif key == "substations":   # v35: a substation line, then its node, switching device and terminal
        last = lineno            # records, each group ended by a 0 record
        for _group in range(3):
            while True:
                last, t = _continuation(ctx, src, lineno, rtype, last, "its node, switching device and terminal "
                                                                       "groups and more")
                if _is_end(t) == "section":
                    break
        return last
    elif key == "multi_terminal_dc":   # I, NCONV, NDCBS, NDCLN, ... then one line per item
        extra = need_int(1, "NCONV") + need_int(2, "NDCBS") + need_int(3, "NDCLN")
    else:   # GNE: 'NAME', 'MODEL', NTERM, BUS1..BUSn, NREAL, NINTG, NCHAR, STATUS, OWNER, NMET, then
        #         the reals, the integers and the strings, on lines of up to 10 values each
        nterm = need_int(2, "NTERM")
        counts = [need_int(3 + nterm + k, w) for k, w in enumerate(("NREAL", "NINTG", "NCHAR"))]
        extra = sum(-(-c // 10) for c in counts)
    last = lineno
    for _ in range(extra):
        last, _t = _continuation(ctx, src, lineno, rtype, last, extra + 1)
    return last


def parse_raw(text: str, path: str | Path = "<text>") -> RawData:
    """Parse the text of a RAW file (see :func:`read_raw`).

    Parameters
    ----------
    text : str
        The file's content.
    path : str or Path
        The name quoted in error messages.

    Returns
    -------
    RawData
    """
    path = str(path)
    lines = text.splitlines()
    i = 0
    while i < len(lines) and (not lines[i].strip() or lines[i].lstrip().startswith("@!")):
        i += 1
    if i >= len(lines):
        raise CaseDataError(f"{path} line {len(lines) or 1}: no data (an empty RAW file)")
    first_line = i + 1
    toks = split_fields(lines[i]) or []
    rev_tok = toks[2] if len(toks) > 2 else None
    rev = _number(rev_tok, "i") if rev_tok is not None else None
    if rev is None:
        raise _error(path, first_line, f"case identification record: field REV (field 3) "
                                       f"{'is missing' if rev_tok is None else f'= {rev_tok!r} is not an integer'}; "
                                       f"the PSS/E revision cannot be told (this reader reads "
                                       f"REV = {', '.join(map(str, SUPPORTED_REVISIONS))})")
    if rev not in SUPPORTED_REVISIONS:
        why = {34: "the revision-34 layouts (between v33 and v35: 12 ratings, NREG, system switching "
                   "devices) are not implemented; PSS/E can save the case as v33 or v35"}.get(
            rev, "newer layouts are not implemented" if rev > 35 else "older layouts are not implemented")
        raise _error(path, first_line, f"PSS/E revision REV = {rev} is not supported: this reader reads "
                                       f"revisions {', '.join(map(str, SUPPORTED_REVISIONS))}; {why}")
    spec = [("IC", "i", 0), ("SBASE", "f", 100.0), ("REV", "i", rev), ("XFRRAT", "i", 0),
            ("NXFRAT", "i", 0), ("BASFRQ", "f", 60.0)]
    ctx = _Ctx(path, rev, 100.0)
    head = _fields(toks, spec, {}, ctx, first_line, "case identification")
    if head["SBASE"] <= 0:
        raise _error(path, first_line, f"case identification record: field SBASE = {head['SBASE']} MVA, "
                                       f"must be > 0")
    ctx.sbase = head["SBASE"]
    titles = [lines[i + k].rstrip() if i + k < len(lines) else "" for k in (1, 2)]
    case = CaseId(**head, title1=titles[0], title2=titles[1], line=first_line)

    tables: dict[str, list] = {key: [] for key, _ in _SECTIONS[rev]}
    unsupported = []
    src = _Lines(lines, i + 3)
    sections = _SECTIONS[rev]
    ended = False        # Q seen
    done = 0             # sections terminated
    optional_from = [k for k, _ in sections].index("gne") + 1   # the sections after GNE may be absent
    system_wide = []
    if rev >= 35:        # system-wide data (solution parameters, rating set names): kept as text
        while True:
            got = src.next()
            if got is None:
                raise _error(path, len(lines), "the file ends inside the system-wide data; is it truncated?")
            end = _is_end(_tokens(ctx, got[0], got[1], "system-wide data"))
            if end is not None:
                ended = end == "file"
                break
            system_wide.append(got[1].strip())
    simples = LAYOUTS[rev]
    for key, rtype in sections:
        if ended:
            break
        simple = simples.get(key)
        spans = []
        while True:
            got = src.next()
            if got is None:
                if done >= optional_from:
                    ended = True
                    break
                raise _error(path, len(lines), f"the file ends inside the {rtype} data (no '0 /' record ends "
                                               f"it and no 'Q' ends the file); is it truncated?")
            lineno, text = got
            toks = _tokens(ctx, lineno, text, rtype)
            end = _is_end(toks)
            if end == "file":
                ended = True
                break
            if end == "section":
                done += 1
                break
            if key == "transformers":
                tables[key].append(_transformer(ctx, src, lineno, toks))
            elif simple is not None:
                fspec, cls = simple
                rec = _fields(toks, fspec, {}, ctx, lineno, rtype)
                obj = cls(**(_complete(rec, cls, ctx) if cls in UNION else rec), line=lineno)
                if key == "buses":
                    prev = ctx.buses.get(obj.I)
                    if prev is not None:
                        raise _error(path, lineno, f"bus record: bus {obj.I} is already defined at line "
                                                   f"{prev.line}; bus numbers must be unique")
                    ctx.buses[obj.I] = obj
                tables[key].append(obj)
            else:
                spans.append((lineno, _skip_record(ctx, src, key, rtype, lineno, toks)))
        if spans:
            unsupported.append(Unsupported(rtype, tuple(spans)))
    data = RawData(path=path, case=case, buses=tuple(tables["buses"]), loads=tuple(tables["loads"]),
                   fixed_shunts=tuple(tables["fixed_shunts"]), generators=tuple(tables["generators"]),
                   branches=tuple(tables["branches"]), transformers=tuple(tables["transformers"]),
                   areas=tuple(tables["areas"]), zones=tuple(tables["zones"]), owners=tuple(tables["owners"]),
                   switched_shunts=tuple(tables["switched_shunts"]), unsupported=tuple(unsupported),
                   system_wide=tuple(system_wide))
    _validate(data, ctx.buses)
    return data


def read_raw(path: str | Path) -> RawData:
    """Read a PSS/E RAW file (revision 32, 33 or 35) into a :class:`RawData`.

    Parameters
    ----------
    path : str or Path
        The RAW file.

    Returns
    -------
    RawData
        The record tables.

    Notes
    -----
    The file is read through :func:`cases.files.read_user_text` (a regular file, at most
    200 MiB, UTF-8 text).  After parsing, the references are checked: bus numbers
    unique, every load, fixed shunt, generator, branch, transformer and switched shunt
    at an existing bus, one record per (bus, ID) for generators, loads, fixed shunts and
    switched shunts (before v35 a switched shunt has no ID: one per bus).

    Raises
    ------
    CaseDataError
        A malformed record (file, line, record type, field), an unsupported revision,
        a truncated file or a broken reference (both records' lines).
    """
    try:
        text = read_user_text(path, "PSS/E RAW file")
    except CaseDataError:
        raise
    except ValueError as exc:   # BadInputError from the file checks: a case-data error here
        raise CaseDataError(str(exc)) from None
    return parse_raw(text, path)


# ---------------------------------------------------------------------------------- validation
def _validate(data: RawData, buses: dict) -> None:
    path = data.path
    bus_lines = f"lines {data.buses[0].line}-{data.buses[-1].line}" if data.buses else "no bus records"

    def need_bus(rec, rtype, field):
        number = abs(getattr(rec, field))
        if number not in buses:
            raise _error(path, rec.line, f"{rtype} record: {field} = {number} is not a bus of the bus data "
                                         f"({bus_lines})")

    for rtype, table, fields_ in (("load", data.loads, ("I",)), ("fixed shunt", data.fixed_shunts, ("I",)),
                                  ("generator", data.generators, ("I",)), ("branch", data.branches, ("I", "J")),
                                  ("switched shunt", data.switched_shunts, ("I",))):
        for rec in table:
            for f in fields_:
                need_bus(rec, rtype, f)
    for rec in data.transformers:
        for f in ("I", "J") + (("K",) if rec.K != 0 else ()):
            need_bus(rec, "transformer", f)
    for rtype, table in (("generator", data.generators), ("load", data.loads),
                         ("fixed shunt", data.fixed_shunts), ("switched shunt", data.switched_shunts)):
        seen: dict = {}
        for rec in table:
            key = (rec.I, rec.ID)
            if key in seen:
                raise _error(path, rec.line, f"{rtype} record: bus {rec.I} ID {rec.ID!r} is already used by the "
                                             f"{rtype} record at line {seen[key]}; the IDs at a bus must differ")
            seen[key] = rec.line

