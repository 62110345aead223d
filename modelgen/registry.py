"""The device registry: model key -> device class, in registration order.

A device file registers its class with the :func:`register` decorator; the package
:mod:`modelgen.devices` imports every device file (one line each), so importing it fills the
registry.  The builder looks models up by the ``model`` column of the case tables and wires
them by role (:mod:`modelgen.build`); nothing else needs to know a model's name.
"""
from __future__ import annotations

import math
import sys

from modelgen.device import DeviceModel, Role

__all__ = ["Registry", "REGISTRY", "register", "FORMAT_MARKER", "TABLE_ORDER"]

#: Case device tables in the order their groups enter a system (and FORMAT.md lists them).
TABLE_ORDER = ("machines", "exciters", "governors", "stabilizers", "svcs")

#: Line of ``cases/FORMAT.md`` after which the device-model section is generated from the registry.
FORMAT_MARKER = "<!-- device models: generated from the registry by python -m modelgen.devices -->"


class Registry:
    """Registered device models (see the module docstring)."""

    def __init__(self) -> None:
        self._models: dict[str, type[DeviceModel]] = {}

    def register(self, cls: type[DeviceModel]) -> type[DeviceModel]:
        """Add ``cls`` (checked with :meth:`DeviceModel.check_contract`); usable as a decorator."""
        cls.check_contract()
        if cls.name in self._models and self._models[cls.name] is not cls:
            raise TypeError(f"device model {cls.name!r} registered twice ({self._models[cls.name].__name__}, "
                            f"{cls.__name__})")
        self._models[cls.name] = cls
        return cls

    def get(self, name: str) -> type[DeviceModel]:
        try:
            return self._models[name]
        except KeyError:
            raise KeyError(f"no device model {name!r}; registered: {sorted(self._models)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._models

    def models(self, role: Role | None = None, table: str | None = None) -> list[type[DeviceModel]]:
        """Registered classes (in registration order), optionally of one role or case table."""
        return [m for m in self._models.values()
                if (role is None or m.role is role) and (table is None or m.table == table)]

    def one(self, role: Role) -> type[DeviceModel]:
        """The single registered model of ``role`` that the builder creates itself (loads, sources)."""
        found = [m for m in self.models(role) if m.table is None]
        if len(found) != 1:
            raise TypeError(f"expected one registered {role.value} model without a case table, found "
                            f"{[m.name for m in found]}")
        return found[0]

    def tables(self) -> list[str]:
        """Case tables some registered model is read from (:data:`TABLE_ORDER` first)."""
        out = [t for t in TABLE_ORDER if self.models(table=t)]
        for m in self._models.values():
            if m.table and m.table not in out:
                out.append(m.table)
        return out


    def dyr_targets(self) -> dict[str, dict]:
        """DYR model name -> ``{"table", "model", "columns": {DYR name -> data column}}`` for the
        PSS/E converter (:mod:`cases.psse.convert`, as ``cases/psse/dyr_targets.json``).

        A model declares its DYR model and names (``dyr_model``, ``dyr``); a model that declares
        none but whose key is a DYR model's name in lower case (``tgov1`` for TGOV1) and whose data
        columns carry the DYR names (:data:`cases.psse.dyr.MODELS`) maps them one to one.
        """
        from cases.psse.dyr import MODELS
        out: dict[str, dict] = {}
        for m in self._models.values():
            if not m.table:
                continue
            if m.dyr_model:
                dyr_name, columns = m.dyr_model, dict(m.dyr)
            elif m.name.upper() in MODELS:
                dyr_name = m.name.upper()
                data = {p.name for p in m.data}
                columns = {n: n for n in MODELS[dyr_name].names if n in data}
            else:
                continue
            out.setdefault(dyr_name, {"table": m.table, "model": m.name, "columns": columns})
        return dict(sorted(out.items()))

    def markdown(self) -> str:
        """The *Device models* section of ``cases/FORMAT.md``: per case table, each model's columns."""
        out = [FORMAT_MARKER, "", "## Device models", "",
               "Each row of a device table names its model in the `model` column and gives that model's "
               "parameter columns below (any order; a column another model of the table uses is left blank). "
               "The model checks its columns when a system is built: a missing required column, a value "
               "outside its range, an improper lead-lag (lag 0 s with a nonzero lead) or a maximum below "
               "its minimum is an error naming the file, line, bus and field; so is an unknown model name "
               "or a non-blank value in a column the row's model does not read.", ""]
        for table in self.tables():
            for m in self.models(table=table):
                doc = (m.__doc__ or "").strip().splitlines() or [""]
                module_doc = (sys.modules[m.__module__].__doc__ or "").strip().splitlines()
                title = module_doc[0] if module_doc else doc[0]
                out += [f"### `{table}.csv`: `model = {m.name}` ({m.role.value})", "", title, "",
                        "| column | unit | meaning | valid range | default |", "|---|---|---|---|---|"]
                for p in m.data:
                    lo = "" if p.lo == -math.inf else f"{p.lo:g} {'<' if p.lo_open else '<='} "
                    hi = "" if p.hi == math.inf else f" <= {p.hi:g}"
                    rng = f"{lo}value{hi}" if lo or hi else "any"
                    if not p.finite:
                        rng += ", inf allowed"
                    default = "required" if p.default is None else f"{p.default:g}"
                    out.append(f"| `{p.name}` | {p.unit} | {p.meaning} | {rng} | {default} |")
                rules = [f"`{a}`/`{b}` a proper lead-lag" for a, b in m.lead_lags] + \
                        [f"`{a}` >= `{b}`" for a, b in m.ordered]
                gives = ", ".join(f"`{k}`" for k in m.gives) or "nothing"
                takes = ", ".join(f"`{k}` ({_take_text(t)})" for k, t in m.takes.items())
                out += ["", f"Rules: {'; '.join(rules) if rules else 'ranges only'}. Gives {gives}; "
                            f"takes {takes}.", ""]
        return "\n".join(out)


def _take_text(take) -> str:
    if take.kind == "terminal":
        return "terminal voltage"
    if take.kind == "port":
        return f"{take.role.value} `{take.port}`, else constant"
    return "set point"


#: The registry of :mod:`modelgen.devices`.
REGISTRY = Registry()
register = REGISTRY.register
