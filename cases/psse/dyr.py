"""PSS/E DYR dynamic-data files read into records, and a registry of model parameter lists.

A DYR record is ``BUS 'MODEL' ID p1 p2 ... /``: any number of lines, fields separated
by blanks and/or commas, the record ended by an unquoted ``/`` (the rest of that line is a
comment), model names and IDs quoted or not.  Lines starting with ``//`` are comments.
:func:`read_dyr` keeps every record as a :class:`DyrRecord` (bus, model, ID, the numbers
that follow, the line span) whatever the model: the parser accepts every model name.
For the models of :data:`MODELS` (the library issue 13 asks for) the parameter count is
checked and the parameters can be read by name (:meth:`DyrRecord.named`).

ANDES's DYR files also carry records that are not PSS/E, e.g. ``Line 'Toggle' Line_1 1.0 /``
(a scenario event): a record whose first field is not a bus number is kept in
:attr:`DyrData.non_psse` with its lines, never a parse failure.

:func:`attachments` checks a DYR against a RAW: per generator (bus, ID) the machine,
exciter, governor and stabilizer models, records that name a generator the RAW lacks,
controls without a machine, two models of one kind at one machine, and (a warning only)
a stabilizer without an exciter (ANDES issue #380: an IEEEST with no exciter).

Parameter lists (:data:`MODELS`): the order of the ICONs then CONs of the DYR record as
the PSS/E Model Library documents them.  Machine parameters take this project's names
(``Td10`` for T'do, ``Xd1`` for X'd, ``Xd2`` for X''d, ``S10``/``S12`` for S(1.0)/S(1.2));
control parameters the PSS/E names (``TA/TB`` spelled ``TATB``, ``SE(E1)`` ``SE1``).
Sources, each list cross-checked against the counts in the DYR files of
``../shared/data`` (ACTIVSg2000, Hawaii40, IEEE 39, ANDES kundur/ieee14/npcc/wecc):

- [ANDES] CURENT/andes ``andes/io/psse-dyr.yaml`` (the ``inputs`` list of each model);
- [PSY] NREL-Sienna/PowerSystems.jl ``src/parsers/psse_dynamic_mapping.yaml`` (the
  position of each PSS/E parameter; names as in the PSS/E Model Library block diagrams);
- [PSSPY] a ``psspy.add_plant_model`` call (counts of ICONs and CONs) and an InterPSS
  DYR test record for PSS2A (``IC1, REMBUS1, IC2, REMBUS2, M, N`` then 17 CONs);
- [DIC] a public "psse_models_dic" CON table (J, J+1, ... with descriptions) for GENSAL,
  HYGOV, TGOV1, SEXS.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from cases.errors import CaseDataError
from cases.files import read_user_text
from cases.psse.raw import split_fields

__all__ = ["read_dyr", "parse_dyr", "DyrData", "DyrRecord", "NonPsseRecord", "ModelSpec", "MODELS",
           "attachments", "Attachments", "MachineModels", "Issue", "FAMILIES"]

#: The kinds of generator-attached model :func:`attachments` sorts records into.
FAMILIES = ("machine", "exciter", "governor", "stabilizer")


@dataclass(frozen=True)
class ModelSpec:
    """A DYR model's record layout: ``icons`` then ``cons`` (names in DYR order).

    Attributes
    ----------
    name : str
        PSS/E model name.
    family : str
        One of :data:`FAMILIES`.
    icons, cons : tuple of str
        Names of the integer and real parameters, in record order.
    source : str
        Where the list comes from (keys of the module docstring's source list).
    """
    name: str
    family: str
    icons: tuple[str, ...]
    cons: tuple[str, ...]
    source: str

    @property
    def names(self) -> tuple[str, ...]:
        return self.icons + self.cons

    @property
    def count(self) -> int:
        return len(self.icons) + len(self.cons)


def _spec(name, family, icons, cons, source):
    return ModelSpec(name, family, tuple(icons.split()), tuple(cons.split()), source)


_DC = "TR KA TA TB TC VRMAX VRMIN KE TE KF TF1 SWITCH E1 SE1 E2 SE2"
#: Registry: model name -> :class:`ModelSpec` (see the module docstring for the sources).
MODELS: dict[str, ModelSpec] = {s.name: s for s in (
    _spec("GENCLS", "machine", "", "H D", "ANDES"),
    _spec("GENROU", "machine", "", "Td10 Td20 Tq10 Tq20 H D Xd Xq Xd1 Xq1 Xd2 Xl S10 S12", "ANDES, PSY"),
    _spec("GENSAL", "machine", "", "Td10 Td20 Tq20 H D Xd Xq Xd1 Xd2 Xl S10 S12", "DIC, PSY"),
    _spec("SEXS", "exciter", "", "TATB TB K TE EMIN EMAX", "ANDES, DIC"),
    _spec("IEEET1", "exciter", "", "TR KA TA VRMAX VRMIN KE TE KF TF SWITCH E1 SE1 E2 SE2", "PSY"),
    _spec("IEEEX1", "exciter", "", _DC, "ANDES"),
    _spec("EXST1", "exciter", "", "TR VIMAX VIMIN TC TB KA TA VRMAX VRMIN KC KF TF", "ANDES, PSY"),
    _spec("ESST1A", "exciter", "UEL VOS",
          "TR VIMAX VIMIN TC TB TC1 TB1 KA TA VAMAX VAMIN VRMAX VRMIN KC KF TF KLR ILR", "PSY, PSSPY"),
    _spec("ESST3A", "exciter", "",
          "TR VIMAX VIMIN KM TC TB KA TA VRMAX VRMIN KG KP KI VBMAX KC XL VGMAX THETAP TM VMMAX VMMIN",
          "ANDES"),
    _spec("ESST4B", "exciter", "",
          "TR KPR KIR VRMAX VRMIN TA KPM KIM VMMAX VMMIN KG KP KI VBMAX KC XL THETAP", "PSY"),
    _spec("EXDC2", "exciter", "", _DC, "ANDES"),
    _spec("ESDC1A", "exciter", "", _DC, "PSY"),
    _spec("ESDC2A", "exciter", "", _DC, "ANDES, PSY"),
    _spec("EXAC1", "exciter", "", "TR TB TC KA TA VRMAX VRMIN TE KF TF KC KD KE E1 SE1 E2 SE2", "PSY"),
    _spec("ESAC1A", "exciter", "",
          "TR TB TC KA TA VAMAX VAMIN TE KF TF KC KD KE E1 SE1 E2 SE2 VRMAX VRMIN", "PSY"),
    _spec("SCRX", "exciter", "", "TATB TB K TE EMIN EMAX CSWITCH RCRFD", "PSY"),
    _spec("EXAC2", "exciter", "",
          "TR TB TC KA TA VAMAX VAMIN KB VRMAX VRMIN TE KL KH KF TF KC KD KE VLR E1 SE1 E2 SE2", "PSY"),
    _spec("EXPIC1", "exciter", "",
          "TR KA TA1 VR1 VR2 TA2 TA3 TA4 VRMAX VRMIN KF TF1 TF2 EFDMAX EFDMIN KE TE E1 SE1 E2 SE2 KP KI KC",
          "PSY"),
    _spec("ESAC6A", "exciter", "",
          "TR KA TA TK TB TC VAMAX VAMIN VRMAX VRMIN TE VFELIM KH VHMAX TH TJ KC KD KE E1 SE1 E2 SE2", "PSY"),
    _spec("TGOV1", "governor", "", "R T1 VMAX VMIN T2 T3 Dt", "ANDES, DIC"),
    _spec("IEEEG1", "governor", "JBUS M",
          "K T1 T2 T3 UO UC PMAX PMIN T4 K1 K2 T5 K3 K4 T6 K5 K6 T7 K7 K8", "ANDES, PSY"),
    _spec("HYGOV", "governor", "", "R r Tr Tf Tg VELM GMAX GMIN TW At Dturb qNL", "DIC, PSY"),
    _spec("GGOV1", "governor", "Rselect Flag",
          "R Tpelec maxerr minerr Kpgov Kigov Kdgov Tdgov Vmax Vmin Tact Kturb Wfnl Tb Tc Teng Tfload "
          "Kpload Kiload Ldref Dm Ropen Rclose Kimw Aset Ka Ta Trate db Tsa Tsb Rup Rdown", "PSY, PSSPY"),
    _spec("IEEEST", "stabilizer", "MODE BUSR",
          "A1 A2 A3 A4 A5 A6 T1 T2 T3 T4 T5 T6 KS LSMAX LSMIN VCU VCL", "ANDES, PSY"),
    _spec("ST2CUT", "stabilizer", "MODE BUSR MODE2 BUSR2",
          "K1 K2 T1 T2 T3 T4 T5 T6 T7 T8 T9 T10 LSMAX LSMIN VCU VCL", "ANDES"),
    _spec("PSS2A", "stabilizer", "IC1 REMBUS1 IC2 REMBUS2 M N",
          "TW1 TW2 T6 TW3 TW4 T7 KS2 KS3 T8 T9 KS1 T1 T2 T3 T4 VSTMAX VSTMIN", "PSSPY"),
)}


@dataclass(frozen=True)
class DyrRecord:
    """One PSS/E DYR record.

    Attributes
    ----------
    bus : int
        The bus number (first field).
    model : str
        The model name, upper case, quotes and blanks removed.
    id : str
        The machine (or device) ID, quotes and blanks removed.
    params : tuple of float
        The numbers after the ID in file order (ICONs then CONs).
    line, last_line : int
        The record's first and last line.
    text : tuple of str
        The fields that are not numbers (only an unregistered model may have them, e.g. a
        USRMDL's model name).
    """
    bus: int
    model: str
    id: str
    params: tuple[float, ...]
    line: int
    last_line: int
    text: tuple[str, ...] = ()

    @property
    def spec(self) -> ModelSpec | None:
        return MODELS.get(self.model)

    def named(self) -> dict[str, float]:
        """The parameters by name (a registered model only; ``KeyError`` otherwise)."""
        return dict(zip(MODELS[self.model].names, self.params))


@dataclass(frozen=True)
class NonPsseRecord:
    """A record that is not PSS/E (its first field is not a bus number).

    E.g. ANDES's ``Line 'Toggle' Line_1 1.0 /`` (a scenario event).

    Attributes
    ----------
    fields : tuple of str
        Its fields, quotes removed.
    line, last_line : int
        The record's first and last line.
    """
    fields: tuple[str, ...]
    line: int
    last_line: int

    @property
    def model(self) -> str:
        return self.fields[1] if len(self.fields) > 1 else self.fields[0]


@dataclass(frozen=True)
class DyrData:
    """The parsed content of one DYR file.

    Attributes
    ----------
    path : str
        The file, as given.
    records : tuple of DyrRecord
        The PSS/E records in file order, whatever the model.
    non_psse : tuple of NonPsseRecord
        The records that are not PSS/E.
    """
    path: str
    records: tuple[DyrRecord, ...]
    non_psse: tuple[NonPsseRecord, ...]

    def model_counts(self) -> Counter:
        """Records per model name."""
        return Counter(r.model for r in self.records)

    def unknown_models(self) -> Counter:
        """Records per model name, for the models not in :data:`MODELS`."""
        return Counter(r.model for r in self.records if r.model not in MODELS)

    def summary(self) -> str:
        """``GENROU x410, GENSAL x25, ...; not in the registry: REGCA1 x9; non-PSS/E: Toggle x1``."""
        parts = [", ".join(f"{m} x{n}" for m, n in self.model_counts().most_common())]
        unknown = self.unknown_models()
        if unknown:
            parts.append("not in the registry: " + ", ".join(f"{m} x{n}" for m, n in unknown.most_common()))
        if self.non_psse:
            c = Counter(r.model for r in self.non_psse)
            parts.append("non-PSS/E records: " + ", ".join(f"{m} x{n}" for m, n in c.most_common()))
        return "; ".join(parts)


def _unquote(tok: str) -> str:
    if len(tok) >= 2 and tok[0] == tok[-1] and tok[0] in "'\"":
        return tok[1:-1]
    return tok


def _as_int(tok: str):
    try:
        return int(tok)
    except ValueError:
        return None


def _as_float(tok: str):
    try:
        v = float(tok)
    except ValueError:
        try:
            v = float(tok.replace("D", "E").replace("d", "e"))
        except ValueError:
            return None
    return v if v == v and abs(v) != float("inf") else None


def _record(path, toks, lines, end_line) -> DyrRecord | NonPsseRecord:
    start = lines[0]
    bus = _as_int(toks[0])
    if bus is None:
        return NonPsseRecord(tuple(_unquote(t) for t in toks), start, end_line)
    if len(toks) < 3:
        raise CaseDataError(f"{path} line {start}: DYR record '{' '.join(toks)} /' has {len(toks)} fields; a "
                            f"record needs BUS 'MODEL' ID and the model's parameters")
    model = _unquote(toks[1]).strip().upper()
    ident = _unquote(toks[2]).strip()
    spec = MODELS.get(model)
    params, text = [], []
    for k, tok in enumerate(toks[3:]):
        v = _as_float(tok)
        if v is None:
            if spec is not None:
                name = spec.names[k] if k < spec.count else f"#{k + 1}"
                raise CaseDataError(f"{path} line {lines[k + 3]}: {model} record at bus {bus} ID '{ident}': "
                                    f"parameter {k + 1} ({name}) = {_unquote(tok)!r} is not a number")
            text.append(_unquote(tok))
        else:
            params.append(v)
    if spec is not None and len(params) != spec.count:
        raise CaseDataError(f"{path} line {start}: {model} record at bus {bus} ID '{ident}' (lines {start}-"
                            f"{end_line}): {len(params)} parameters, {model} has {spec.count} "
                            f"({' '.join(spec.names)})")
    return DyrRecord(bus, model, ident, tuple(params), start, end_line, tuple(text))


def parse_dyr(text: str, path: str | Path = "<text>") -> DyrData:
    """Parse the text of a DYR file (see :func:`read_dyr`).

    Parameters
    ----------
    text : str
        The file's content.
    path : str or Path
        The name quoted in error messages.

    Returns
    -------
    DyrData
    """
    path = str(path)
    records, non_psse = [], []
    toks: list[str] = []
    tok_lines: list[int] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        s = line.lstrip()
        if not s or s.startswith("//"):
            continue
        fields = split_fields(line)
        if fields is None:
            raise CaseDataError(f"{path} line {lineno}: a quoted string is not closed on the line")
        fields = [f for f in fields if f is not None]   # DYR: an empty field between commas is no value
        toks.extend(fields)
        tok_lines.extend([lineno] * len(fields))
        if _ends_record(line):
            if toks:
                rec = _record(path, toks, tok_lines, lineno)
                (non_psse if isinstance(rec, NonPsseRecord) else records).append(rec)
            toks, tok_lines = [], []
    if toks:
        if _as_int(toks[0]) is not None and len(toks) >= 3:
            what = f"{_unquote(toks[1]).strip().upper()} record at bus {toks[0]} ID '{_unquote(toks[2]).strip()}'"
        else:
            what = f"record {' '.join(_unquote(t) for t in toks[:3])} ..."
        raise CaseDataError(f"{path} line {tok_lines[0]}: the {what} begun here has no closing '/' before the end "
                            f"of the file (line {tok_lines[-1]}); is the file truncated?")
    return DyrData(path, tuple(records), tuple(non_psse))


def _ends_record(line: str) -> bool:
    """Whether ``line`` has an unquoted ``/``."""
    if "/" not in line:
        return False
    quote = None
    for ch in line:
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "/":
            return True
    return False


def read_dyr(path: str | Path) -> DyrData:
    """Read a PSS/E DYR file into a :class:`DyrData`.

    Parameters
    ----------
    path : str or Path
        The DYR file.

    Returns
    -------
    DyrData

    Notes
    -----
    The file is read through :func:`cases.files.read_user_text` (a regular file, at most
    200 MiB, UTF-8).  Every model name is accepted; the registered models
    (:data:`MODELS`) must have their documented parameter count.

    Raises
    ------
    CaseDataError
        A field that is not a number in a registered model, a wrong parameter count, a
        record without BUS 'MODEL' ID, a record not closed by ``/`` at the end of the file;
        the message names the file, line, model, bus and ID.
    """
    try:
        text = read_user_text(path, "PSS/E DYR file")
    except CaseDataError:
        raise
    except ValueError as exc:
        raise CaseDataError(str(exc)) from None
    return parse_dyr(text, path)


# -------------------------------------------------------------------------------- attachments
@dataclass(frozen=True)
class MachineModels:
    """The DYR models at one generator (bus, ID): one record per family, or ``None``.

    Attributes
    ----------
    bus : int
    id : str
        The generator.
    machine, exciter, governor, stabilizer : DyrRecord or None
        Its model of each family.
    other : tuple of DyrRecord
        Its records of models not in :data:`MODELS`.
    raw_line : int or None
        The RAW generator record's line; ``None`` when the RAW has no such generator.
    """
    bus: int
    id: str
    machine: DyrRecord | None
    exciter: DyrRecord | None
    governor: DyrRecord | None
    stabilizer: DyrRecord | None
    other: tuple[DyrRecord, ...]
    raw_line: int | None


@dataclass(frozen=True)
class Issue:
    """A finding of :func:`attachments`.

    Attributes
    ----------
    severity : str
        ``"error"`` or ``"warning"``.
    message : str
        What is wrong, naming the files and lines.
    lines : tuple of int
        The lines of the records concerned (DYR and RAW, in the order the message names them).
    """
    severity: str
    message: str
    lines: tuple[int, ...]


@dataclass(frozen=True)
class Attachments:
    """Per generator (bus, ID) its models, and the issues found.

    Attributes
    ----------
    machines : dict
        ``(bus, id)`` -> :class:`MachineModels`, for every (bus, ID) a DYR record names.
    issues : tuple of Issue
        Errors and warnings (see :func:`attachments`).
    unmodelled : tuple
        The RAW generator records that no DYR record names.
    """
    machines: dict
    issues: tuple[Issue, ...]
    unmodelled: tuple = ()


    @property
    def errors(self) -> tuple[Issue, ...]:
        return tuple(i for i in self.issues if i.severity == "error")

    @property
    def warnings(self) -> tuple[Issue, ...]:
        return tuple(i for i in self.issues if i.severity == "warning")


_BUS_ICONS = frozenset({"BUSR", "BUSR2", "REMBUS1", "REMBUS2", "JBUS"})


def attachments(dyr: DyrData, raw) -> Attachments:
    """Which machine, exciter, governor and stabilizer models attach to each generator.

    Parameters
    ----------
    dyr : DyrData
    raw : cases.psse.raw.RawData
        The power flow the DYR belongs to.

    Returns
    -------
    Attachments
        ``machines[(bus, id)]`` a :class:`MachineModels` for every (bus, ID) a DYR record
        names; ``issues``: errors for a record that names a generator the RAW lacks (DYR
        line and, when the bus exists, the RAW lines of the bus and its generators), for a
        control without a machine model, for two models of one family at one generator,
        for a remote bus (a stabilizer's BUSR/REMBUS, IEEEG1's JBUS) the RAW lacks;
        a warning for a stabilizer without an exciter (the stabilizer then has no input
        to act on; PSS/E accepts it, ANDES issue #380 fails on it), and one warning
        listing the RAW generators no DYR record names (also in ``unmodelled``).
    """
    gens = {(g.I, g.ID.strip()): g for g in raw.generators}
    buses = {b.I: b for b in raw.buses}
    groups: dict = {}
    for rec in dyr.records:
        groups.setdefault((rec.bus, rec.id), []).append(rec)
    issues: list[Issue] = []
    machines = {}
    for (bus, ident), recs in groups.items():
        slots: dict = dict.fromkeys(FAMILIES)
        other = []
        for rec in recs:
            spec = rec.spec
            if spec is None:
                other.append(rec)
                continue
            prev = slots[spec.family]
            if prev is not None:
                issues.append(Issue("error", f"{dyr.path} line {rec.line}: {rec.model} at bus {bus} ID '{ident}' "
                                             f"is a second {spec.family} of this generator (the first: "
                                             f"{prev.model} at line {prev.line})", (prev.line, rec.line)))
                continue
            slots[spec.family] = rec
        gen = gens.get((bus, ident))
        machines[(bus, ident)] = MachineModels(bus, ident, slots["machine"], slots["exciter"], slots["governor"],
                                               slots["stabilizer"], tuple(other),
                                               gen.line if gen is not None else None)
        first = recs[0]
        names = ", ".join(f"{r.model} (line {r.line})" for r in recs)
        if gen is None:
            if bus in buses:
                here = [g for g in raw.generators if g.I == bus]
                has = ("its generators: " + ", ".join(f"ID '{g.ID}' ({raw.path} line {g.line})" for g in here)
                       if here else "it has no generator")
                where = f"bus {bus} is at {raw.path} line {buses[bus].line}, {has}"
                lines = (first.line, buses[bus].line) + tuple(g.line for g in here)
            else:
                where = f"bus {bus} is not in {raw.path}"
                lines = (first.line,)
            issues.append(Issue("error", f"{dyr.path} line {first.line}: {names} refer to generator ID '{ident}' "
                                         f"at bus {bus}, which the RAW does not have: {where}", lines))
        controls = [slots[f] for f in FAMILIES[1:] if slots[f] is not None]
        if slots["machine"] is None and controls:
            raw_where = f" (RAW generator at {raw.path} line {gen.line})" if gen is not None else ""
            issues.append(Issue("error", f"{dyr.path} line {controls[0].line}: "
                                         f"{', '.join(f'{r.model} (line {r.line})' for r in controls)} at bus "
                                         f"{bus} ID '{ident}' have no machine model{raw_where}",
                                tuple(r.line for r in controls) + ((gen.line,) if gen is not None else ())))
        for rec in recs:   # remote buses a model names (a stabilizer's input bus, IEEEG1's second machine)
            if rec.spec is None:
                continue
            for name, value in zip(rec.spec.names, rec.params):
                if name in _BUS_ICONS and value != 0 and int(value) not in buses:
                    issues.append(Issue("error", f"{dyr.path} line {rec.line}: {rec.model} at bus {bus} ID "
                                                 f"'{ident}': {name} = {int(value)} is not a bus of {raw.path}",
                                        (rec.line,)))
        if slots["stabilizer"] is not None and slots["exciter"] is None:
            st = slots["stabilizer"]
            issues.append(Issue("warning", f"{dyr.path} line {st.line}: stabilizer {st.model} at bus {bus} ID "
                                           f"'{ident}' has no exciter to act on", (st.line,)))
    unmodelled = tuple(g for g in raw.generators if (g.I, g.ID.strip()) not in groups)
    if unmodelled:
        on = [g for g in unmodelled if g.STAT]
        shown = ", ".join(f"bus {g.I} ID '{g.ID}' (line {g.line})" for g in unmodelled[:5])
        more = f", ... ({len(unmodelled) - 5} more)" if len(unmodelled) > 5 else ""
        issues.append(Issue("warning", f"{raw.path}: {len(unmodelled)} generators ({len(on)} in service, "
                                       f"{sum(g.PG for g in on):.1f} MW) have no model in {dyr.path}: "
                                       f"{shown}{more}", tuple(g.line for g in unmodelled)))
    return Attachments(machines, tuple(issues), unmodelled)
