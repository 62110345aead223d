"""Record layouts of PSS/E RAW files (revisions 32, 33, 35): field names, kinds, defaults.

Each layout is a list of ``(name, kind, default)``: ``kind`` is ``"i"`` (integer), ``"f"``
(real) or ``"s"`` (string); ``default`` is a value, :data:`REQUIRED` (no documented
default: the field must be given), or a callable ``(fields_so_far, ctx) -> value`` for the
POM's data-dependent defaults (a load's AREA that of its bus, a generator's MBASE the
system SBASE, a CW = 2 winding's WINDV the bus base voltage).  The record classes
(:class:`Bus`, :class:`Load`, ...) are frozen dataclasses built from the layouts; each
holds the union of the revisions' fields.  See :mod:`cases.psse.raw` for the sources.
"""
from __future__ import annotations

from dataclasses import make_dataclass

__all__ = ["REQUIRED", "LAYOUTS", "TRANSFORMER_LAYOUTS", "UNION", "Bus", "Load", "FixedShunt", "Generator",
           "Branch", "Transformer", "Area", "Zone", "Owner", "SwitchedShunt"]

#: Marks a required field (no documented default).
REQUIRED = _REQ = object()


# (name, kind, default): kind "i" integer, "f" real, "s" string; default a value, _REQ, or a
# callable (fields_so_far: dict, ctx: _Ctx) -> value for the POM's data-dependent defaults.
def _bus_attr(attr, key="I", fallback=1):
    def default(rec, ctx):
        bus = ctx.buses.get(abs(rec.get(key) or 0))
        return getattr(bus, attr) if bus is not None else fallback
    return default


def _sbase(rec, ctx):
    return ctx.sbase


def _windv(n, bus_key):
    # POM: WINDVn defaults to 1.0 pu (CW = 1 or 3) or to the bus base voltage in kV (CW = 2)
    def default(rec, ctx):
        if rec.get("CW") == 2:
            bus = ctx.buses.get(abs(rec.get(bus_key) or 0))
            return bus.BASKV if bus is not None else 1.0
        return 1.0
    return default


_OWNERSHIP = [("O1", "i", _bus_attr("OWNER")), ("F1", "f", 1.0),
              ("O2", "i", 0), ("F2", "f", 1.0), ("O3", "i", 0), ("F3", "f", 1.0),
              ("O4", "i", 0), ("F4", "f", 1.0)]

_BUS = [("I", "i", _REQ), ("NAME", "s", ""), ("BASKV", "f", 0.0), ("IDE", "i", 1),
        ("AREA", "i", 1), ("ZONE", "i", 1), ("OWNER", "i", 1), ("VM", "f", 1.0), ("VA", "f", 0.0),
        ("NVHI", "f", 1.1), ("NVLO", "f", 0.9), ("EVHI", "f", 1.1), ("EVLO", "f", 0.9)]
_LOAD = [("I", "i", _REQ), ("ID", "s", "1"), ("STATUS", "i", 1), ("AREA", "i", _bus_attr("AREA")),
         ("ZONE", "i", _bus_attr("ZONE")), ("PL", "f", 0.0), ("QL", "f", 0.0), ("IP", "f", 0.0),
         ("IQ", "f", 0.0), ("YP", "f", 0.0), ("YQ", "f", 0.0), ("OWNER", "i", _bus_attr("OWNER")),
         ("SCALE", "i", 1), ("INTRPT", "i", 0)]
_FIXED_SHUNT = [("I", "i", _REQ), ("ID", "s", "1"), ("STATUS", "i", 1), ("GL", "f", 0.0), ("BL", "f", 0.0)]
_GENERATOR = ([("I", "i", _REQ), ("ID", "s", "1"), ("PG", "f", 0.0), ("QG", "f", 0.0), ("QT", "f", 9999.0),
               ("QB", "f", -9999.0), ("VS", "f", 1.0), ("IREG", "i", 0), ("MBASE", "f", _sbase),
               ("ZR", "f", 0.0), ("ZX", "f", 1.0), ("RT", "f", 0.0), ("XT", "f", 0.0), ("GTAP", "f", 1.0),
               ("STAT", "i", 1), ("RMPCT", "f", 100.0), ("PT", "f", 9999.0), ("PB", "f", -9999.0)]
              + _OWNERSHIP + [("WMOD", "i", 0), ("WPF", "f", 1.0)])
_BRANCH = ([("I", "i", _REQ), ("J", "i", _REQ), ("CKT", "s", "1"), ("R", "f", 0.0), ("X", "f", _REQ),
            ("B", "f", 0.0), ("RATEA", "f", 0.0), ("RATEB", "f", 0.0), ("RATEC", "f", 0.0),
            ("GI", "f", 0.0), ("BI", "f", 0.0), ("GJ", "f", 0.0), ("BJ", "f", 0.0), ("ST", "i", 1),
            ("MET", "i", 1), ("LEN", "f", 0.0)] + _OWNERSHIP)
_XF_LINE1 = ([("I", "i", _REQ), ("J", "i", _REQ), ("K", "i", 0), ("CKT", "s", "1"), ("CW", "i", 1),
              ("CZ", "i", 1), ("CM", "i", 1), ("MAG1", "f", 0.0), ("MAG2", "f", 0.0), ("NMETR", "i", 2),
              ("NAME", "s", ""), ("STAT", "i", 1)] + _OWNERSHIP + [("VECGRP", "s", "")])
_XF_LINE2_2W = [("R1_2", "f", 0.0), ("X1_2", "f", _REQ), ("SBASE1_2", "f", _sbase)]
_XF_LINE2_3W = _XF_LINE2_2W + [("R2_3", "f", 0.0), ("X2_3", "f", _REQ), ("SBASE2_3", "f", _sbase),
                               ("R3_1", "f", 0.0), ("X3_1", "f", _REQ), ("SBASE3_1", "f", _sbase),
                               ("VMSTAR", "f", 1.0), ("ANSTAR", "f", 0.0)]


def _winding(n: int, bus_key: str):
    return [(f"WINDV{n}", "f", _windv(n, bus_key)), (f"NOMV{n}", "f", 0.0), (f"ANG{n}", "f", 0.0),
            (f"RATA{n}", "f", 0.0), (f"RATB{n}", "f", 0.0), (f"RATC{n}", "f", 0.0), (f"COD{n}", "i", 0),
            (f"CONT{n}", "i", 0), (f"RMA{n}", "f", 1.1), (f"RMI{n}", "f", 0.9), (f"VMA{n}", "f", 1.1),
            (f"VMI{n}", "f", 0.9), (f"NTP{n}", "i", 33), (f"TAB{n}", "i", 0), (f"CR{n}", "f", 0.0),
            (f"CX{n}", "f", 0.0), (f"CNXA{n}", "f", 0.0)]


_XF_W1, _XF_W2, _XF_W3 = _winding(1, "I"), _winding(2, "J"), _winding(3, "K")
_XF_W2_2W = _XF_W2[:2]
_AREA = [("I", "i", _REQ), ("ISW", "i", 0), ("PDES", "f", 0.0), ("PTOL", "f", 10.0), ("ARNAME", "s", "")]
_ZONE = [("I", "i", _REQ), ("ZONAME", "s", "")]
_OWNER = [("I", "i", _REQ), ("OWNAME", "s", "")]
_SWITCHED_SHUNT = ([("I", "i", _REQ), ("MODSW", "i", 1), ("ADJM", "i", 0), ("STAT", "i", 1),
                    ("VSWHI", "f", 1.0), ("VSWLO", "f", 1.0), ("SWREM", "i", 0), ("RMPCT", "f", 100.0),
                    ("RMIDNT", "s", ""), ("BINIT", "f", 0.0)]
                   + [f for k in range(1, 9) for f in ((f"N{k}", "i", 0), (f"B{k}", "f", 0.0))])

# revision 35 (POM v35; field lists as powsybl's PSS/E reader reads them): NREG, BASLOD,
# 12 ratings per branch and winding, NODE, ZCOD, switched-shunt ID and block status S
_LOAD_35 = _LOAD + [("DGENP", "f", 0.0), ("DGENQ", "f", 0.0), ("DGENM", "i", 0), ("LOADTYPE", "s", "")]
_GENERATOR_35 = _GENERATOR[:8] + [("NREG", "i", 0)] + _GENERATOR[8:18] + [("BASLOD", "i", 0)] + _GENERATOR[18:]
_RATES = [(f"RATE{k}", "f", 0.0) for k in range(1, 13)]
_BRANCH_35 = _BRANCH[:6] + [("NAME", "s", "")] + _RATES + _BRANCH[9:]
_XF_LINE1_35 = _XF_LINE1 + [("ZCOD", "i", 0)]


def _winding_35(n: int, bus_key: str):
    w = _winding(n, bus_key)
    return w[:3] + [(f"RATE{n}_{k}", "f", 0.0) for k in range(1, 13)] + w[6:8] + [(f"NODE{n}", "i", 0)] + w[8:]


_XF_W1_35, _XF_W2_35, _XF_W3_35 = _winding_35(1, "I"), _winding_35(2, "J"), _winding_35(3, "K")
_SWITCHED_SHUNT_35 = (_SWITCHED_SHUNT[:1] + [("ID", "s", "1")] + _SWITCHED_SHUNT[1:6]
                      + [("SWREG", "i", 0), ("NREG", "i", 0)] + _SWITCHED_SHUNT[7:10]
                      + [f for k in range(1, 9) for f in ((f"S{k}", "i", 1), (f"N{k}", "i", 0), (f"B{k}", "f", 0.0))])


def _union(*specs):
    """The fields of several revisions' layouts of one record, each once (first spec's order first)."""
    seen, out = set(), []
    for spec in specs:
        for f in spec:
            if f[0] not in seen:
                seen.add(f[0])
                out.append(f)
    return out


def _record_class(name: str, spec, doc: str):
    cls = make_dataclass(name, [(f, {"i": int, "f": float, "s": str}[k]) for f, k, _ in spec]
                         + [("line", int)], frozen=True, slots=True)
    cls.__doc__ = doc + "\n\nFields (POM names): " + ", ".join(f for f, _, _ in spec) + \
        "; ``line``: the line of the record in the file (first line for multi-line records)."
    cls.__module__ = __name__
    return cls


_V35 = ("  Fields a revision does not have keep their defaults: v32/v33 records fill RATEA-RATEC, "
        "v35 records RATE1-RATE12 (and SWREG for SWREM).")
_XF_ALL = _union(_XF_LINE1_35 + _XF_LINE2_3W + _XF_W1 + _XF_W2 + _XF_W3, _XF_W1_35 + _XF_W2_35 + _XF_W3_35)
Bus = _record_class("Bus", _BUS, "One bus data record.")
Load = _record_class("Load", _LOAD_35, "One load data record (P, I and Z parts kept apart)." + _V35)
FixedShunt = _record_class("FixedShunt", _FIXED_SHUNT, "One fixed shunt data record.")
Generator = _record_class("Generator", _GENERATOR_35, "One generator data record." + _V35)
Branch = _record_class("Branch", _union(_BRANCH, _BRANCH_35), "One non-transformer branch data record." + _V35)
Transformer = _record_class("Transformer", _XF_ALL,
                            "One two- or three-winding transformer data record (K = 0: two-winding; "
                            "the winding 2 fields beyond WINDV2, NOMV2 and all winding 3 and "
                            "three-winding line 2 fields then keep their defaults)." + _V35)
Area = _record_class("Area", _AREA, "One area interchange data record.")
Zone = _record_class("Zone", _ZONE, "One zone data record.")
Owner = _record_class("Owner", _OWNER, "One owner data record.")
SwitchedShunt = _record_class("SwitchedShunt", _union(_SWITCHED_SHUNT, _SWITCHED_SHUNT_35),
                              "One switched shunt data record (BINIT and the blocks N1, B1 ... N8, B8)." + _V35)


_LAYOUTS_V33 = {"buses": (_BUS, Bus), "loads": (_LOAD, Load), "fixed_shunts": (_FIXED_SHUNT, FixedShunt),
               "generators": (_GENERATOR, Generator), "branches": (_BRANCH, Branch), "areas": (_AREA, Area),
               "zones": (_ZONE, Zone), "owners": (_OWNER, Owner),
               "switched_shunts": (_SWITCHED_SHUNT, SwitchedShunt)}
#: Per revision, per section key: (layout, record class).
LAYOUTS = {32: _LAYOUTS_V33, 33: _LAYOUTS_V33,
           35: {**_LAYOUTS_V33, "loads": (_LOAD_35, Load), "generators": (_GENERATOR_35, Generator),
                "branches": (_BRANCH_35, Branch), "switched_shunts": (_SWITCHED_SHUNT_35, SwitchedShunt)}}
#: Transformer lines by revision: line 1, line 2 (2W, 3W), windings 1-3, winding 2 of a 2W
TRANSFORMER_LAYOUTS = {32: (_XF_LINE1, _XF_LINE2_2W, _XF_LINE2_3W, _XF_W1, _XF_W2, _XF_W3, _XF_W2_2W),
              33: (_XF_LINE1, _XF_LINE2_2W, _XF_LINE2_3W, _XF_W1, _XF_W2, _XF_W3, _XF_W2_2W),
              35: (_XF_LINE1_35, _XF_LINE2_2W, _XF_LINE2_3W, _XF_W1_35, _XF_W2_35, _XF_W3_35, _XF_W2_35[:2])}
#: Record class -> every field any revision has (a field a layout lacks takes its default).
UNION = {Load: _LOAD_35, Generator: _GENERATOR_35, Branch: _union(_BRANCH, _BRANCH_35),
          SwitchedShunt: _union(_SWITCHED_SHUNT, _SWITCHED_SHUNT_35), Transformer: _XF_ALL}
