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


# one-line meanings of the POM fields (n: winding 1-3, k: 1-12 or 1-8); units as the POM gives them
_MEANING = {
    "I": "bus number (from bus for a branch or transformer; the area/zone/owner number in their tables)",
    "J": "to bus number", "K": "third bus of a three-winding transformer (0: two-winding)",
    "NAME": "name", "BASKV": "base voltage, kV", "IDE": "bus type code (1 load, 2 generator, 3 swing, 4 isolated)",
    "AREA": "area number", "ZONE": "zone number", "OWNER": "owner number", "VM": "voltage magnitude, pu",
    "VA": "voltage angle, degrees", "NVHI": "normal voltage upper limit, pu", "NVLO": "normal voltage lower limit, pu",
    "EVHI": "emergency voltage upper limit, pu", "EVLO": "emergency voltage lower limit, pu",
    "ID": "identifier (two characters)", "STATUS": "status (1 in service, 0 out)", "STAT": "status (1 in service)",
    "PL": "constant-power active load, MW", "QL": "constant-power reactive load, Mvar",
    "IP": "constant-current active load, MW at 1 pu voltage", "IQ": "constant-current reactive load, Mvar at 1 pu",
    "YP": "constant-admittance active load, MW at 1 pu", "YQ": "constant-admittance reactive load, Mvar at 1 pu "
          "(negative for an inductive load, positive for a capacitive one)",
    "SCALE": "load scaling flag", "INTRPT": "interruptible load flag",
    "DGENP": "distributed generation, MW", "DGENQ": "distributed generation, Mvar", "DGENM": "distributed generation "
    "mode", "LOADTYPE": "load type", "GL": "shunt conductance, MW at 1 pu", "BL": "shunt susceptance, Mvar at 1 pu",
    "PG": "active power output, MW", "QG": "reactive power output, Mvar", "QT": "maximum reactive power, Mvar",
    "QB": "minimum reactive power, Mvar", "VS": "regulated voltage set point, pu",
    "IREG": "regulated bus (0: own terminal)", "NREG": "regulated node of a substation (0: bus)",
    "MBASE": "machine MVA base", "ZR": "machine source resistance (ZSOURCE), pu on MBASE",
    "ZX": "machine source reactance (ZSOURCE), pu on MBASE", "RT": "step-up transformer resistance, pu on MBASE",
    "XT": "step-up transformer reactance, pu on MBASE", "GTAP": "step-up transformer ratio, pu",
    "RMPCT": "percent of the regulating Mvar contributed", "PT": "maximum active power, MW",
    "PB": "minimum active power, MW", "BASLOD": "base-load flag", "O": "owner number", "F": "ownership fraction",
    "WMOD": "wind machine control mode", "WPF": "wind machine power factor", "CKT": "circuit identifier",
    "R": "resistance, pu on SBASE", "X": "reactance, pu on SBASE", "B": "total line charging susceptance, pu",
    "RATEA": "rating A, MVA", "RATEB": "rating B, MVA", "RATEC": "rating C, MVA", "RATE": "rating, MVA",
    "GI": "line shunt conductance at bus I, pu", "BI": "line shunt susceptance at bus I, pu",
    "GJ": "line shunt conductance at bus J, pu", "BJ": "line shunt susceptance at bus J, pu",
    "ST": "status (1 in service)", "MET": "metered end (1: bus I)", "LEN": "length, user units",
    "CW": "winding voltage code (1 pu of bus base, 2 kV, 3 pu of NOMV)",
    "CZ": "impedance code (1 pu on SBASE, 2 pu on the winding base, 3 load loss W and |Z| pu)",
    "CM": "magnetizing admittance code (1 pu on SBASE, 2 no-load loss W and exciting current pu)",
    "MAG1": "magnetizing conductance (CM = 1) or no-load loss (CM = 2)",
    "MAG2": "magnetizing susceptance (CM = 1) or exciting current (CM = 2)", "NMETR": "non-metered end",
    "VECGRP": "vector group", "ZCOD": "impedance adjustment code of a three-winding transformer",
    "R1_2": "resistance between windings 1 and 2 (units by CZ)", "X1_2": "reactance between windings 1 and 2",
    "SBASE1_2": "MVA base of R1-2, X1-2", "R2_3": "resistance between windings 2 and 3",
    "X2_3": "reactance between windings 2 and 3", "SBASE2_3": "MVA base of R2-3, X2-3",
    "R3_1": "resistance between windings 3 and 1", "X3_1": "reactance between windings 3 and 1",
    "SBASE3_1": "MVA base of R3-1, X3-1", "VMSTAR": "star-point voltage magnitude, pu",
    "ANSTAR": "star-point voltage angle, degrees", "WINDV": "winding ratio (units by CW)",
    "NOMV": "nominal winding voltage, kV (0: bus base)", "ANG": "winding phase shift, degrees",
    "RATA": "winding rating A, MVA", "RATB": "winding rating B, MVA", "RATC": "winding rating C, MVA",
    "COD": "control mode (0 none, 1 voltage, 2 reactive power, 3 active power, 4 DC, 5 asymmetric)",
    "CONT": "controlled bus", "NODE": "controlled node of a substation", "RMA": "upper ratio/angle limit",
    "RMI": "lower ratio/angle limit", "VMA": "upper controlled-quantity limit", "VMI": "lower controlled-quantity "
    "limit", "NTP": "number of tap positions", "TAB": "impedance correction table (0: none)",
    "CR": "load drop compensation resistance, pu", "CX": "load drop compensation reactance, pu",
    "CNXA": "winding connection angle, degrees", "ISW": "area slack bus", "PDES": "desired net interchange, MW",
    "PTOL": "interchange tolerance, MW", "ARNAME": "area name", "ZONAME": "zone name", "OWNAME": "owner name",
    "MODSW": "control mode (0 fixed, 1 discrete, 2 continuous, ...)", "ADJM": "adjustment method",
    "VSWHI": "upper controlled-quantity limit", "VSWLO": "lower controlled-quantity limit",
    "SWREM": "regulated bus (0: own)", "SWREG": "regulated bus (0: own)", "RMIDNT": "regulating VSC or FACTS name",
    "BINIT": "initial switched shunt admittance, Mvar at 1 pu", "N": "number of steps of block",
    "S": "status of block", "line": "line of the record in the file (its first line)",
}
_TYPES = {"i": "int", "f": "float", "s": "str"}


def _meaning(field: str, record: str = "") -> str:
    if record == "SwitchedShunt" and field[:1] == "B" and field[1:].isdigit():
        return f"admittance of each step of block {field[1:]}, Mvar at 1 pu"
    if field in _MEANING:
        return _MEANING[field]
    base = field.rstrip("0123456789")            # O1, RATE12, N3, WINDV2 ...
    if "_" in base and base.split("_")[0].startswith("RATE"):
        return "winding rating, MVA"
    if base in _MEANING:
        return _MEANING[base] + (f" ({field[len(base):]})" if base in ("O", "F", "N", "B", "S", "RATE") else
                                 f" of winding {field[len(base):]}" if field[len(base):] in "123" else "")
    return "see the POM"


def _record_class(name: str, spec, doc: str):
    cls = make_dataclass(name, [(f, {"i": int, "f": float, "s": str}[k]) for f, k, _ in spec]
                         + [("line", int)], frozen=True, slots=True)
    attrs = "\n".join(f"{f} : {_TYPES[k]}\n    {_meaning(f, name)}" for f, k, _ in spec)
    cls.__doc__ = (doc + " Field names as in the POM.\n\nAttributes\n----------\n" + attrs
                   + "\nline : int\n    " + _MEANING["line"] + "\n")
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
