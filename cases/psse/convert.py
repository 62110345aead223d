"""PSS/E RAW + DYR -> :class:`~cases.model.Case` (the ``from_psse`` of pandapower's converter pattern).

:func:`from_psse` turns the record tables of :func:`cases.psse.raw.read_raw` (and, optionally, the
DYR records of :func:`cases.psse.dyr.read_dyr`) into a case, one helper per element
(``_buses``, ``_loads``, ``_shunts``, ``_generators``, ``_branches``, ``_two_winding``,
``_three_winding``, ``_dynamics``), then validates it (the :class:`~cases.model.Case`
checks; :func:`power_flow_mismatch` is the comparison with the RAW's own solution, run by the
callers that have a power flow).  :func:`convert_psse` returns the case with its report
(dropped elements by type and count, substitutions made, warnings).

Conversions (POM v33 sec. 5.2; all to per unit on the system base SBASE):

* buses: IDE 3 -> slack, 2 -> PV (PQ when no in-service generator is left there), 1 -> PQ, 4
  (isolated) dropped with everything connected to it; ``v_mag``/``v_ang_deg`` the stored VM/VA
  (the solved case: start values, and the PV set point -- a generator regulating a remote bus
  (IREG) holds its own bus at the stored voltage instead; Q limits are not enforced;
  ``pv_setpoint="vs"`` takes the generators' scheduled VS instead, as ANDES does);
* loads (STATUS 1), ``loads="bus"`` (default): the constant-power part PL + jQL into the bus's
  ``p_load``/``q_load``; the constant-admittance part YP, YQ (MW/Mvar at 1 pu, YQ > 0
  capacitive) into the bus shunt; a constant-current part IP, IQ is taken at 1 pu voltage into
  ``p_load``/``q_load`` (reported).  ``loads="zip"``: one row per load in the case's ``loads``
  table (model ``zip``, the three parts kept apart, keyed by bus and load ID);
* fixed shunts (STATUS 1): GL + jBL into the bus shunt; switched shunts (STAT 1) at their
  initial susceptance BINIT (their voltage control is not modelled);
* generators (STAT 1): PG, QG summed per bus into ``p_gen``/``q_gen``; one machine row per
  (bus, ID) with its MBASE, ZSOURCE and the DYR parameters of its machine model, shares
  ``p_weight = PG``, ``q_weight = QG`` (MBASE when the Q of the machines at a bus sum to 0);
* branches (ST 1): R, X, B; the line shunts GI+jBI, GJ+jBJ into the bus shunts; r = x = 0 (a
  bus tie) becomes x = 1e-4 pu (PSS/E's zero-impedance threshold THRSHZ), reported;
* two-winding transformers (STAT 1): winding ratios by CW (1: WINDV in pu of the bus base kV;
  2: in kV; 3: in pu of NOMV), impedance by CZ (1: system base; 2: on SBASE1-2 and the
  winding nominal voltage; 3: R1-2 the load loss in W, X1-2 the impedance magnitude on SBASE1-2),
  magnetizing admittance by CM (1: G + jB system base; 2: MAG1 the no-load loss in W, MAG2 the
  exciting current in pu on SBASE1-2, inductive) as a shunt at the winding-1 bus; the
  :math:`t_1 : 1 - Z - 1 : t_2` model becomes a branch with the off-nominal ratio
  :math:`t = t_1/t_2` and phase shift ANG1 at the from side and :math:`Z\\,t_2^2`;
* three-winding transformers: a star bus (number above every bus, voltage VMSTAR/ANSTAR), one
  branch per winding with :math:`Z_1 = (Z_{12} + Z_{31} - Z_{23})/2` (and so on), the winding's
  ratio and angle at its bus, the magnetizing admittance at the star bus;
* out-of-service elements are dropped and counted; the RAW categories not parsed field by
  field (DC lines, FACTS, GNE, induction machines ...) are listed by type and count.

DYR records map to registered models by parameter **name**: ``targets`` (a :class:`DyrTarget`
per DYR model name: the case table, the model key, DYR name -> data column, where ``gen:MBASE``
style keys read a field of the RAW generator record) is data, declared by each device model
(``modelgen.device.DeviceModel.dyr``) and written to ``cases/psse/dyr_targets.json`` by
``python -m modelgen.devices``, so that this layer imports no model.

Unsupported content (RAW categories, DYR models without a target, generators without a machine
model, controls of a missing generator) is collected in one message listing types and counts:
``on_unsupported="error"`` raises :class:`~cases.errors.CaseDataError` with it, ``"skip"`` goes
on without them and returns the list in the report (never silently).  Skipped in-service
generators become negative constant-power loads (PG + jQG) at their bus.  A stabilizer without
an exciter (ANDES issue #380) is dropped with a warning: its output would have nowhere to go.
"""
from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from cases.errors import CaseDataError
from cases.model import BUS_PQ, BUS_PV, BUS_SLACK, SCHEMAS, Case, Table
from cases.psse.dyr import DyrData, attachments

__all__ = ["from_psse", "convert_psse", "Conversion", "DyrTarget", "load_targets", "TARGETS_FILE",
           "ZERO_IMPEDANCE_X"]

#: The DYR-name map written by ``python -m modelgen.devices`` from the device declarations.
TARGETS_FILE = Path(__file__).resolve().parent / "dyr_targets.json"
#: Reactance given to a branch with r = x = 0 (PSS/E's default zero-impedance threshold THRSHZ).
ZERO_IMPEDANCE_X = 1e-4
_FAMILY_TABLE = {"machine": "machines", "exciter": "exciters", "governor": "governors", "stabilizer": "stabilizers"}


@dataclass(frozen=True)
class DyrTarget:
    """Where the records of one DYR model go: case ``table``, ``model`` key, DYR name -> column."""

    table: str
    model: str
    columns: Mapping[str, str]


def load_targets(path: str | Path = TARGETS_FILE) -> dict[str, DyrTarget]:
    """The DYR model -> :class:`DyrTarget` map stored in ``path`` (JSON)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise CaseDataError(f"{path}: cannot read the DYR-name map ({exc}); run python -m modelgen.devices") \
            from None
    return {k: DyrTarget(v["table"], v["model"], dict(v["columns"])) for k, v in data.items()}


@dataclass
class Conversion:
    """A converted case and what the conversion did: ``dropped`` (out-of-service or isolated
    elements by type), ``unsupported`` (type -> count, skipped), ``notes`` (substitutions and
    warnings, one line each)."""

    case: Case
    dropped: Counter = field(default_factory=Counter)
    unsupported: Counter = field(default_factory=Counter)
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        parts = []
        if self.dropped:
            parts.append("dropped (out of service/isolated): " + ", ".join(f"{k} x{n}" for k, n in
                                                                          sorted(self.dropped.items())))
        if self.unsupported:
            parts.append("skipped (unsupported): " + ", ".join(f"{k} x{n}" for k, n in
                                                               sorted(self.unsupported.items())))
        return "; ".join(parts) or "everything converted"


class _Net:
    """Bus-indexed accumulators while converting."""

    def __init__(self, raw):
        self.raw = raw
        self.sbase = float(raw.case.SBASE)
        self.buses = [b for b in raw.buses if b.IDE != 4]
        self.kv = {b.I: b.BASKV for b in raw.buses}
        self.index = {b.I: k for k, b in enumerate(self.buses)}
        n = len(self.buses)
        self.p_load, self.q_load, self.g, self.b = (np.zeros(n) for _ in range(4))
        self.p_gen, self.q_gen = np.zeros(n), np.zeros(n)
        self.branches: dict[str, list] = {c.name: [] for c in SCHEMAS["branches"]}
        self.extra_buses: list[dict] = []
        self.zip_lines: list[int] = []
        self.report = Conversion(case=None)  # type: ignore[arg-type]

    def live(self, *buses) -> bool:
        return all(int(abs(b)) in self.index for b in buses if b)

    def add_branch(self, i, j, r, x, b, tap=1.0, shift=0.0):
        if r == 0 and x == 0:
            x = ZERO_IMPEDANCE_X
            self.report.notes.append(f"branch {i}-{j}: r = x = 0 (a bus tie) given x = {ZERO_IMPEDANCE_X:g} pu")
        for k, v in zip(("from_bus", "to_bus", "r", "x", "b", "tap", "shift_deg", "status"),
                        (i, j, r, x, b, tap, shift, 1)):
            self.branches[k].append(v)

    def shunt(self, bus, y: complex):
        k = self.index[int(bus)]
        self.g[k] += y.real
        self.b[k] += y.imag


def _loads(net: _Net, zip_rows: dict | None = None) -> None:
    """Loads into the bus table (constant power + shunt), or (``zip_rows``) as ZIP rows of ``loads``."""
    for ld in net.raw.loads:
        if ld.STATUS != 1 or not net.live(ld.I):
            net.report.dropped["load"] += 1
            continue
        if zip_rows is not None:
            s = net.sbase
            _row(zip_rows, {"bus": ld.I, "id": ld.ID.strip(), "model": "zip", "PL": ld.PL / s, "QL": ld.QL / s,
                            "IP": ld.IP / s, "IQ": ld.IQ / s, "YP": ld.YP / s, "YQ": ld.YQ / s})
            net.zip_lines.append(ld.line)
            continue
        k = net.index[ld.I]
        net.p_load[k] += (ld.PL + ld.IP) / net.sbase
        net.q_load[k] += (ld.QL + ld.IQ) / net.sbase
        if ld.IP or ld.IQ:
            net.report.notes.append(f"load {ld.I} '{ld.ID}' (line {ld.line}): constant-current part "
                                    f"{ld.IP:g} MW, {ld.IQ:g} Mvar taken as constant power at 1 pu")
        net.shunt(ld.I, complex(ld.YP, ld.YQ) / net.sbase)


def _shunts(net: _Net) -> None:
    for sh in net.raw.fixed_shunts:
        if sh.STATUS != 1 or not net.live(sh.I):
            net.report.dropped["fixed shunt"] += 1
            continue
        net.shunt(sh.I, complex(sh.GL, sh.BL) / net.sbase)
    for sh in net.raw.switched_shunts:
        if sh.STAT != 1 or not net.live(sh.I):
            net.report.dropped["switched shunt"] += 1
            continue
        net.shunt(sh.I, 1j * sh.BINIT / net.sbase)


def _branches(net: _Net) -> None:
    for br in net.raw.branches:
        i, j = br.I, abs(br.J)
        if br.ST != 1 or not net.live(i, j):
            net.report.dropped["branch"] += 1
            continue
        net.add_branch(i, j, br.R, br.X, br.B)
        net.shunt(i, complex(br.GI, br.BI))
        net.shunt(j, complex(br.GJ, br.BJ))


def _ratio(net: _Net, tr, n: int, bus: int) -> float:
    """Winding ``n``'s off-nominal ratio in pu of its bus base voltage (CW 1, 2, 3)."""
    windv, nomv = getattr(tr, f"WINDV{n}"), getattr(tr, f"NOMV{n}")
    kv = net.kv[bus] or 1.0
    if tr.CW == 1:
        return windv
    if tr.CW == 2:
        return windv / kv
    if tr.CW == 3:
        return windv * (nomv or kv) / kv
    raise CaseDataError(f"{net.raw.path} line {tr.line}: transformer {tr.I}-{tr.J}: CW = {tr.CW}, must be 1, 2 or 3")


def _impedance(net: _Net, tr, r, x, sbase_w, nomv, bus) -> complex:
    """A winding-pair impedance in pu on the system base (CZ 1, 2, 3)."""
    if tr.CZ == 1:
        return complex(r, x)
    if tr.CZ not in (2, 3):
        raise CaseDataError(f"{net.raw.path} line {tr.line}: transformer {tr.I}-{tr.J}: CZ = {tr.CZ}, must be 1, 2 "
                            f"or 3")
    if tr.CZ == 3:                              # R: load loss in W; X: |Z| in pu on SBASE
        r = r / 1e6 / sbase_w
        x = math.sqrt(max(x * x - r * r, 0.0))
    kv = net.kv[bus] or 1.0
    return complex(r, x) * net.sbase / sbase_w * ((nomv or kv) / kv) ** 2


def _magnetizing(net: _Net, tr) -> complex:
    if tr.CM == 1:
        return complex(tr.MAG1, tr.MAG2)
    if tr.CM == 2:                              # no-load loss in W, exciting current in pu on SBASE1-2
        g = tr.MAG1 / 1e6 / net.sbase
        y = tr.MAG2 * tr.SBASE1_2 / net.sbase
        return complex(g, -math.sqrt(max(y * y - g * g, 0.0)))
    raise CaseDataError(f"{net.raw.path} line {tr.line}: transformer {tr.I}-{tr.J}: CM = {tr.CM}, must be 1 or 2")


def _two_winding(net: _Net) -> None:
    for tr in net.raw.two_winding:
        if tr.STAT != 1 or not net.live(tr.I, tr.J):
            net.report.dropped["two-winding transformer"] += 1
            continue
        t1, t2 = _ratio(net, tr, 1, tr.I), _ratio(net, tr, 2, tr.J)
        z = _impedance(net, tr, tr.R1_2, tr.X1_2, tr.SBASE1_2, tr.NOMV1, tr.I) * t2 * t2
        net.add_branch(tr.I, tr.J, z.real, z.imag, 0.0, t1 / t2, tr.ANG1)
        net.shunt(tr.I, _magnetizing(net, tr))


def _three_winding(net: _Net) -> None:
    top = max([b.I for b in net.raw.buses] + [0])
    for k, tr in enumerate(net.raw.three_winding):
        if tr.STAT == 0 or not net.live(tr.I, tr.J, tr.K):
            net.report.dropped["three-winding transformer"] += 1
            continue
        if tr.STAT != 1:
            raise CaseDataError(f"{net.raw.path} line {tr.line}: three-winding transformer {tr.I}-{tr.J}-{tr.K}: "
                                f"STAT = {tr.STAT} (one winding out of service) is not supported")
        star = top + 1 + k
        z12 = _impedance(net, tr, tr.R1_2, tr.X1_2, tr.SBASE1_2, tr.NOMV1, tr.I)
        z23 = _impedance(net, tr, tr.R2_3, tr.X2_3, tr.SBASE2_3, tr.NOMV2, tr.J)
        z31 = _impedance(net, tr, tr.R3_1, tr.X3_1, tr.SBASE3_1, tr.NOMV3, tr.K)
        zs = ((z12 + z31 - z23) / 2, (z12 + z23 - z31) / 2, (z23 + z31 - z12) / 2)
        net.extra_buses.append({"number": star, "v_mag": tr.VMSTAR, "v_ang_deg": tr.ANSTAR, "line": tr.line})
        net.index[star] = len(net.buses) + len(net.extra_buses) - 1
        net.p_load, net.q_load, net.g, net.b, net.p_gen, net.q_gen = (
            np.append(a, 0.0) for a in (net.p_load, net.q_load, net.g, net.b, net.p_gen, net.q_gen))
        for n, (bus, z) in enumerate(zip((tr.I, tr.J, tr.K), zs), start=1):
            net.add_branch(bus, star, z.real, z.imag, 0.0, _ratio(net, tr, n, bus), getattr(tr, f"ANG{n}"))
        net.shunt(star, _magnetizing(net, tr))


def _generators(net: _Net, modelled: set | None, skip: bool) -> list:
    """In-service generators kept as machines; the others dropped, or (skip) made negative loads."""
    kept = []
    for g in net.raw.generators:
        if g.STAT != 1 or not net.live(g.I):
            net.report.dropped["generator"] += 1
            continue
        k = net.index[g.I]
        if modelled is not None and (g.I, g.ID.strip()) not in modelled:
            if not skip:
                continue
            net.p_load[k] -= g.PG / net.sbase
            net.q_load[k] -= g.QG / net.sbase
            continue
        net.p_gen[k] += g.PG / net.sbase
        net.q_gen[k] += g.QG / net.sbase
        kept.append(g)
    return kept


def _bus_table(net: _Net, kept, pv_setpoint: str = "stored") -> Table:
    has_gen = {g.I for g in kept}
    vs = {}
    for g in kept:
        vs.setdefault(g.I, g.VS)
    kinds, notes = [], net.report.notes
    for b in net.buses:
        if b.IDE == 3:
            kinds.append(BUS_SLACK)
        elif b.IDE == 2 and b.I in has_gen:
            kinds.append(BUS_PV)
        else:
            if b.IDE == 2:
                notes.append(f"bus {b.I}: type 2 (PV) without an in-service generator, converted as PQ")
            kinds.append(BUS_PQ)
    extra = net.extra_buses
    cols = {"number": [b.I for b in net.buses] + [e["number"] for e in extra],
            "kind": kinds + [BUS_PQ] * len(extra),
            "v_mag": [vs.get(b.I, b.VM) if pv_setpoint == "vs" and k != BUS_PQ else b.VM
                      for b, k in zip(net.buses, kinds)] + [e["v_mag"] for e in extra],
            "v_ang_deg": [b.VA for b in net.buses] + [e["v_ang_deg"] for e in extra],
            "p_gen": net.p_gen, "q_gen": net.q_gen, "p_load": net.p_load, "q_load": net.q_load,
            "g_shunt": net.g, "b_shunt": net.b,
            "base_kv": [b.BASKV for b in net.buses] + [0.0] * len(extra)}
    return Table("buses", cols, str(net.raw.path), lines=[b.line for b in net.buses] + [e["line"] for e in extra])


def _unsupported_raw(net: _Net, counts: Counter) -> None:
    for u in net.raw.unsupported:
        counts[f"RAW {u.kind}"] += u.count


def _row(rows: dict, cols: dict) -> None:
    """Append one device row (missing cells blank)."""
    n = len(rows["bus"])
    for k in cols:
        rows.setdefault(k, [math.nan] * n)
    for k in rows:
        rows[k].append(cols.get(k, math.nan))


def _record_columns(rec, target: DyrTarget, gen, dyr_path) -> dict:
    named = rec.named()
    cols = {}
    for name, col in target.columns.items():
        if name.startswith("gen:"):
            cols[col] = float(getattr(gen, name[4:]))
        elif name in named:
            cols[col] = float(named[name])
    return cols


def _dynamics(net: _Net, dyr: DyrData, targets: Mapping[str, DyrTarget], kept) -> dict[str, Table]:
    """Device tables from the DYR records of the kept generators."""
    att = attachments(dyr, net.raw)
    gens = {(g.I, g.ID.strip()): g for g in kept}
    rows: dict[str, dict] = {t: {"bus": []} for t in _FAMILY_TABLE.values()}
    lines: dict[str, list] = {t: [] for t in _FAMILY_TABLE.values()}
    for key, mm in att.machines.items():
        if key not in gens:
            continue
        for family in ("machine", "exciter", "governor", "stabilizer"):
            rec = getattr(mm, family)
            if rec is None:
                continue
            if family == "stabilizer" and mm.exciter is None:
                net.report.notes.append(f"{dyr.path} line {rec.line}: {rec.model} at bus {key[0]} ID '{key[1]}' has "
                                        f"no exciter to act on (ANDES #380): dropped")
                continue
            target = targets.get(rec.model)
            if target is None:            # counted by convert_psse
                continue
            table = _FAMILY_TABLE[family]
            cols = {"bus": key[0], "id": key[1], "model": target.model,
                    **_record_columns(rec, target, gens[key], dyr.path)}
            if family == "machine":
                cols["p_weight"] = max(gens[key].PG, 0.0)
            _row(rows[table], cols)
            lines[table].append(rec.line)
    # reactive shares: the stored QG, or MBASE where the machines of a bus sum to no Q
    m = rows["machines"]
    if m["bus"]:
        q = [gens[(b, i)].QG for b, i in zip(m["bus"], m["id"])]
        base = [gens[(b, i)].MBASE for b, i in zip(m["bus"], m["id"])]
        per_bus = Counter()
        for b, qq in zip(m["bus"], q):
            per_bus[b] += qq
        m["q_weight"] = [qq if abs(per_bus[b]) > 1e-6 else mb for b, qq, mb in zip(m["bus"], q, base)]
    out = {}
    for table, cols in rows.items():
        if "model" not in cols:
            cols = {"bus": [], "model": [], **({"mva_base": []} if table == "machines" else {})}
        ident = {k: v for k, v in cols.items() if k in ("bus", "model", "id")}
        params = {k: v for k, v in cols.items() if k not in ident}
        out[table] = Table(table, {**ident, **params}, str(dyr.path), lines=lines[table] or None)
    return out


def _zip_table(rows: dict | None, path, lines) -> Table:
    if not rows or not rows["bus"]:
        return Table("loads", {"bus": [], "model": []}, str(path))
    return Table("loads", rows, str(path), lines=lines)


def convert_psse(raw, dyr: DyrData | None = None, *, on_unsupported: str = "error",
                 targets: Mapping[str, DyrTarget] | None = None, name: str | None = None,
                 pv_setpoint: str = "stored", loads: str = "bus",
                 substitute: Mapping[str, str] | None = None) -> Conversion:
    """The :class:`Conversion` of a RAW (and DYR) into a case (see the module docstring).

    Parameters
    ----------
    raw : cases.psse.raw.RawData
    dyr : cases.psse.dyr.DyrData, optional
        Without it the case has no machines (enough for a power flow).
    on_unsupported : {"error", "skip"}
        What to do with content this converter cannot represent (listed by type and count).
    targets : mapping, optional
        DYR model name -> :class:`DyrTarget`; default :func:`load_targets`.
    name : str, optional
        Case name (default: the RAW file's stem).
    pv_setpoint : {"stored", "vs"}
        The voltage a PV (and the slack) bus holds: the stored VM of the solved case (default:
        the RAW's own solution is reproduced) or the generator's scheduled VS (as ANDES does;
        the two differ where the stored case is Q-limited or was not re-solved).
    loads : {"bus", "zip"}
        ``"bus"`` (default): each load's constant-power part into the bus table (a constant
        impedance in the dynamics, as ANDES converts PQ loads), its admittance part into the bus
        shunt; ``"zip"``: one ``loads`` row per load with its P, I and Z parts kept apart
        (:mod:`modelgen.devices.zip_load`: constant power down to PQBRAK 0.7 pu).
    substitute : mapping, optional
        DYR model -> the model its records are read as (:mod:`cases.psse.substitute`: the
        documented pairs only, e.g. ``{"GENSAL": "GENROU"}``); every substituted record is noted.
    """
    if loads not in ("bus", "zip"):
        raise ValueError(f"loads = {loads!r}, must be 'bus' or 'zip'")
    if pv_setpoint not in ("stored", "vs"):
        raise ValueError(f"pv_setpoint = {pv_setpoint!r}, must be 'stored' or 'vs'")
    if on_unsupported not in ("error", "skip"):
        raise ValueError(f"on_unsupported = {on_unsupported!r}, must be 'error' or 'skip'")
    skip = on_unsupported == "skip"
    sub_notes: list[str] = []
    if dyr is not None and substitute:
        from cases.psse.substitute import substitute as _substitute
        dyr, sub_notes = _substitute(dyr, substitute)
    net = _Net(raw)
    net.report.notes.extend(sub_notes)
    problems: Counter = Counter()
    _unsupported_raw(net, problems)
    dropped_buses = [b.I for b in raw.buses if b.IDE == 4]
    if dropped_buses:
        net.report.dropped["isolated bus"] += len(dropped_buses)
    zip_rows = {"bus": []} if loads == "zip" else None
    _loads(net, zip_rows)
    _shunts(net)
    _branches(net)
    _two_winding(net)
    _three_winding(net)
    modelled = None
    if dyr is not None:
        targets = load_targets() if targets is None else targets
        named = {(r.bus, r.id.strip()) for r in dyr.records
                 if r.model in targets and targets[r.model].table == "machines"}
        modelled = named
        for rec in dyr.records:
            if rec.model not in targets:
                problems[f"DYR model {rec.model} (no such model here)"] += 1
        for issue in attachments(dyr, raw).issues:
            if issue.severity == "error":
                problems[f"DYR: {issue.message}"] += 1
            else:
                net.report.notes.append(f"warning: {issue.message}")
        missing = [g for g in raw.generators if g.STAT == 1 and net.live(g.I) and (g.I, g.ID.strip()) not in named]
        if missing:
            key = "in-service generator without a machine model (skip: a negative constant-power load)"
            problems[key] += len(missing)
    kept = _generators(net, modelled, skip)
    if problems and not skip:
        listing = "; ".join(f"{k} x{n}" for k, n in sorted(problems.items()))
        raise CaseDataError(f"{raw.path}{' + ' + str(dyr.path) if dyr is not None else ''}: cannot convert "
                            f"everything: {listing}. Pass on_unsupported='skip' (--on-unsupported skip) to go on "
                            f"without them")
    buses = _bus_table(net, kept, pv_setpoint)
    branches = Table("branches", net.branches, str(raw.path))
    empty = {t: Table(t, {"bus": [], "model": [], **({"mva_base": []} if t == "machines" else {})}, str(raw.path))
             for t in (*_FAMILY_TABLE.values(), "svcs")}
    devices = dict(empty)
    if dyr is not None:
        devices.update(_dynamics(net, dyr, targets, kept))
    net.report.unsupported = problems
    case = Case(name or Path(str(raw.path)).stem, float(raw.case.SBASE), float(raw.case.BASFRQ or 60.0), buses,
                branches, devices["machines"], devices["exciters"], devices["stabilizers"], devices["svcs"],
                citation={"reference": f"PSS/E RAW {Path(str(raw.path)).name}"
                                       + (f" + DYR {Path(str(dyr.path)).name}" if dyr is not None else ""),
                          "note": net.report.summary()},
                source=str(raw.path), governors=devices["governors"],
                loads=_zip_table(zip_rows, raw.path, net.zip_lines))
    net.report.case = case
    return net.report


def from_psse(raw, dyr: DyrData | None = None, **options) -> Case:
    """The :class:`~cases.model.Case` of a RAW (and DYR): :func:`convert_psse` (same options) without
    the report."""
    return convert_psse(raw, dyr, **options).case
