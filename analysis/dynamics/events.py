"""Disturbances of a time-domain simulation and scenario files.

An *event* is a dataclass that expands into timed *actions* the simulator
applies between two steps (each action is a discontinuity after which the
algebraic variables are re-solved):

* :class:`Fault` -- three-phase fault at a bus: shunt admittance
  :math:`y_f = 1/Z_f` added at ``t`` and removed at ``t + duration``
  (``Z_f = 0``, a bolted fault, uses :data:`BOLTED_ADMITTANCE`), optionally
  tripping a branch at clearing;
* :class:`BranchTrip`, :class:`BranchReclose` -- a branch out of / back in service;
* :class:`LoadStep` -- the load admittance ``G + jB`` at a bus scaled by ``scale``;
* :class:`GeneratorTrip` -- the machine at a bus disconnected (its injection removed);
* :class:`InputStep` -- an exogenous input (``"SVC44.Vref"``, ``"AVR93.Vref"``,
  ``"G93.Tm"``...) set to ``value`` or changed by ``delta``;
* :class:`InputPulse` -- ``delta`` added for ``duration`` seconds.

A *scenario* (:class:`Scenario`) names a case, an operating point, the simulated
time and a list of events; it is read from a TOML or JSON file
(:func:`load_scenario`) or one of the built-in files in ``analysis/dynamics/scenarios/``
by name.  File format (TOML)::

    name = "fault-bus7"
    case = "ieee50"
    op_mw = 1700
    t_end = 20.0
    [[events]]
    type = "fault"          # fault | branch_trip | branch_reclose | load_step |
    bus = 7                 # generator_trip | input_step | input_pulse
    t = 5.0
    clear_after_s = 0.1     # or clear_after_cycles = 6

Unknown keys, missing keys, values of the wrong type and bad values raise
:class:`~cases.errors.BadInputError` (a ``ValueError``) naming the file, the event
(``events[i]``, from 0) and the key.  Events after the simulated time are refused by
:func:`analysis.dynamics.simulate.simulate` (``t_end`` may be overridden there).
"""
from __future__ import annotations

import cmath
import json
import math
import tomllib
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path

from cases.errors import BadInputError
from cases.files import read_user_text

__all__ = ["Fault", "BranchTrip", "BranchReclose", "LoadStep", "GeneratorTrip", "InputStep", "InputPulse",
           "Action", "Scenario", "load_scenario", "scenario_from_dict", "builtin_scenarios",
           "BOLTED_ADMITTANCE", "SCENARIO_DIR"]

SCENARIO_DIR = Path(__file__).with_name("scenarios")
BOLTED_ADMITTANCE = 1e6          # pu (system base): a bolted fault is a 1e-6 pu shunt resistance


@dataclass(frozen=True)
class Action:
    """One discontinuity: ``kind`` in shunt/branch/load/generator/input with its data."""

    t: float
    kind: str
    data: dict
    label: str


def _check_time(name: str, t: float) -> None:
    if not (_is_num(t) and t >= 0):
        raise BadInputError(f"{name}: time t = {t!r} s, must be a finite number >= 0")


@dataclass(frozen=True)
class Fault:
    """Three-phase fault at ``bus`` from ``t`` for ``duration`` s through ``impedance`` (pu).

    ``trip_branch = (from, to)`` or ``(from, to, circuit)`` is taken out of service at clearing.
    """

    bus: int
    t: float
    duration: float
    impedance: complex = 0j
    trip_branch: tuple | None = None

    def __post_init__(self):
        _check_time(f"fault at bus {self.bus}", self.t)
        if self.trip_branch is not None and len(self.trip_branch) not in (2, 3):
            raise BadInputError(f"fault at bus {self.bus}: trip_branch = {self.trip_branch!r}, must be "
                                f"(from, to) or (from, to, circuit)")
        if not (_is_num(self.duration) and self.duration > 0):
            raise BadInputError(f"fault at bus {self.bus}: clearing time {self.duration!r} s, must be > 0")
        if not isinstance(self.impedance, (int, float, complex)) or not cmath.isfinite(self.impedance):
            raise BadInputError(f"fault at bus {self.bus}: impedance = {self.impedance!r} pu, must be a finite "
                                f"complex number")

    @property
    def admittance(self) -> complex:
        z = complex(self.impedance)
        return complex(BOLTED_ADMITTANCE) if z == 0 else 1.0 / z

    def actions(self) -> list[Action]:
        y = self.admittance
        lab = f"fault at bus {self.bus}"
        out = [Action(self.t, "shunt", {"bus": self.bus, "y": y}, f"{lab} applied"),
               Action(self.t + self.duration, "shunt", {"bus": self.bus, "y": -y}, f"{lab} cleared")]
        if self.trip_branch is not None:
            f, t, *rest = self.trip_branch
            circuit = int(rest[0]) if rest else 1
            out.append(Action(self.t + self.duration, "branch", {"from": f, "to": t, "on": False,
                                                                 "circuit": circuit},
                              f"branch {f}-{t}{'' if circuit == 1 else f' (circuit {circuit})'} tripped at clearing"))
        return out


@dataclass(frozen=True)
class BranchTrip:
    """Branch ``from_bus``-``to_bus`` (``circuit``-th parallel one, from 1) out of service at ``t``."""

    from_bus: int
    to_bus: int
    t: float
    circuit: int = 1
    on = False

    def __post_init__(self):
        _check_time(f"branch {self.from_bus}-{self.to_bus}", self.t)
        if not (_is_int(self.circuit) and self.circuit >= 1):
            raise BadInputError(f"branch {self.from_bus}-{self.to_bus}: circuit = {self.circuit}, must be >= 1")

    def actions(self) -> list[Action]:
        what = "reclosed" if self.on else "tripped"
        return [Action(self.t, "branch", {"from": self.from_bus, "to": self.to_bus, "on": self.on,
                                          "circuit": self.circuit}, f"branch {self.from_bus}-{self.to_bus} {what}")]


@dataclass(frozen=True)
class BranchReclose(BranchTrip):
    """Branch back in service at ``t``."""

    on = True


@dataclass(frozen=True)
class LoadStep:
    """Load admittance at ``bus`` multiplied by ``scale`` at ``t`` (1.01 = +1 %)."""

    bus: int
    t: float
    scale: float

    def __post_init__(self):
        _check_time(f"load step at bus {self.bus}", self.t)
        if not (_is_num(self.scale) and self.scale >= 0):
            raise BadInputError(f"load step at bus {self.bus}: scale = {self.scale!r}, must be >= 0")

    def actions(self) -> list[Action]:
        return [Action(self.t, "load", {"bus": self.bus, "scale": self.scale},
                       f"load at bus {self.bus} x {self.scale:g}")]


@dataclass(frozen=True)
class GeneratorTrip:
    """Machine at ``bus`` disconnected at ``t`` (injection removed; its states become meaningless)."""

    bus: int
    t: float

    def __post_init__(self):
        _check_time(f"generator trip at bus {self.bus}", self.t)

    def actions(self) -> list[Action]:
        return [Action(self.t, "generator", {"bus": self.bus}, f"generator G{self.bus} tripped")]


@dataclass(frozen=True)
class InputStep:
    """Exogenous input ``name`` set to ``value`` or changed by ``delta`` at ``t`` (exactly one given)."""

    name: str
    t: float
    value: float | None = None
    delta: float | None = None

    def __post_init__(self):
        _check_time(f"input step {self.name}", self.t)
        if (self.value is None) == (self.delta is None):
            raise BadInputError(f"input step {self.name}: give exactly one of value and delta")
        for key in ("value", "delta"):
            v = getattr(self, key)
            if v is not None and not _is_num(v):
                raise BadInputError(f"input step {self.name}: {key} = {v!r}, must be a finite number")

    def actions(self) -> list[Action]:
        data = {"name": self.name, "value": self.value, "delta": self.delta}
        what = f"= {self.value:g}" if self.value is not None else f"{self.delta:+g}"
        return [Action(self.t, "input", data, f"{self.name} {what}")]


@dataclass(frozen=True)
class InputPulse:
    """``delta`` added to input ``name`` during ``[t, t + duration)``."""

    name: str
    t: float
    duration: float
    delta: float

    def __post_init__(self):
        _check_time(f"input pulse {self.name}", self.t)
        if not (_is_num(self.duration) and self.duration > 0):
            raise BadInputError(f"input pulse {self.name}: duration {self.duration!r} s, must be > 0")
        if not _is_num(self.delta):
            raise BadInputError(f"input pulse {self.name}: delta = {self.delta!r}, must be a finite number")

    def actions(self) -> list[Action]:
        return (InputStep(self.name, self.t, delta=self.delta).actions()
                + InputStep(self.name, self.t + self.duration, delta=-self.delta).actions())


EVENT_TYPES = {"fault": Fault, "branch_trip": BranchTrip, "branch_reclose": BranchReclose,
               "load_step": LoadStep, "generator_trip": GeneratorTrip, "input_step": InputStep,
               "input_pulse": InputPulse}


@dataclass
class Scenario:
    """A case, an operating point (``op_mw`` or None), the simulated time and the events."""

    name: str
    case: str
    op_mw: float | None
    t_end: float
    events: list = field(default_factory=list)
    description: str = ""
    source: str = "<python>"


_INT, _NUM, _STR, _PAIR, _BRANCH = "int", "num", "str", "pair", "branch"
_RULES = {_INT: "an integer", _NUM: "a finite number", _STR: "a string",
          _PAIR: "a pair [r, x] of finite numbers (pu)",
          _BRANCH: "a list [from, to] or [from, to, circuit] of integers"}

#: Keys of each event table in a scenario file and their types (``type`` aside).
EVENT_KEYS = {
    "fault": {"bus": _INT, "t": _NUM, "clear_after_s": _NUM, "clear_after_cycles": _NUM, "impedance_pu": _PAIR,
              "trip_branch": _BRANCH},
    "branch_trip": {"from_bus": _INT, "to_bus": _INT, "t": _NUM, "circuit": _INT},
    "branch_reclose": {"from_bus": _INT, "to_bus": _INT, "t": _NUM, "circuit": _INT},
    "load_step": {"bus": _INT, "t": _NUM, "scale": _NUM},
    "generator_trip": {"bus": _INT, "t": _NUM},
    "input_step": {"name": _STR, "t": _NUM, "value": _NUM, "delta": _NUM},
    "input_pulse": {"name": _STR, "t": _NUM, "duration": _NUM, "delta": _NUM},
}


def _is_int(v) -> bool:
    return not isinstance(v, bool) and (isinstance(v, int) or (isinstance(v, float) and v.is_integer()))


def _is_num(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _typed(kind: str, value) -> bool:
    if kind == _INT:
        return _is_int(value)
    if kind == _NUM:
        return _is_num(value)
    if kind == _STR:
        return isinstance(value, str)
    if kind == _PAIR:
        return isinstance(value, (list, tuple)) and len(value) == 2 and all(_is_num(v) for v in value)
    return isinstance(value, (list, tuple)) and len(value) in (2, 3) and all(_is_int(v) for v in value)


def _check_keys(d: dict, kind: str, where: str) -> None:
    """Unknown, missing and mistyped keys of one event table -> BadInputError naming the key."""
    schema = EVENT_KEYS[kind]
    unknown = sorted(set(d) - set(schema))
    if unknown:
        raise BadInputError(f"{where}: unknown key(s) {unknown} for a {kind} event; allowed: {sorted(schema)}")
    cls = EVENT_TYPES[kind]
    required = [f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING]
    for key in required:
        if key == "duration" and kind == "fault":
            if "clear_after_s" not in d and "clear_after_cycles" not in d:
                raise BadInputError(f"{where}: missing key 'clear_after_s' (or 'clear_after_cycles') for a "
                                    f"fault event")
        elif key not in d:
            raise BadInputError(f"{where}: missing key {key!r} for a {kind} event")
    for key, value in d.items():
        if value is None and key in ("trip_branch", "value", "delta") and key not in required:
            continue                                    # JSON null: the same as leaving the key out
        if not _typed(schema[key], value):
            raise BadInputError(f"{where}: {key} = {value!r}, must be {_RULES[schema[key]]}")


def _event_from_dict(d: dict, where: str, frequency_hz: float = 60.0):
    d = dict(d)
    kind = d.pop("type", None)
    if not isinstance(kind, str) or kind not in EVENT_TYPES:
        raise BadInputError(f"{where}: type = {kind!r}, must be one of {sorted(EVENT_TYPES)}")
    _check_keys(d, kind, where)
    if kind == "fault":
        if "clear_after_cycles" in d and "clear_after_s" in d:
            raise BadInputError(f"{where}: give clear_after_s or clear_after_cycles, not both")
        if "clear_after_cycles" in d:
            d["duration"] = float(d.pop("clear_after_cycles")) / frequency_hz
        else:
            d["duration"] = float(d.pop("clear_after_s"))
        if "impedance_pu" in d:
            r, x = d.pop("impedance_pu")
            d["impedance"] = complex(r, x)
        if d.get("trip_branch") is not None:
            d["trip_branch"] = tuple(int(b) for b in d["trip_branch"])
    for key in ("bus", "from_bus", "to_bus", "circuit"):
        if key in d:
            d[key] = int(d[key])
    return EVENT_TYPES[kind](**d)


def _scenario_value(data: dict, key: str, source: str, rule: str, ok) -> None:
    if key in data and not ok(data[key]):
        raise BadInputError(f"{source}: {key} = {data[key]!r}, must be {rule}")


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Build a :class:`Scenario` from parsed TOML/JSON.

    Errors (:class:`~cases.errors.BadInputError`) name ``source``, the event number
    (``events[i]``, from 0) and the key: unknown, missing and mistyped keys, values out of
    range (times < 0, clearing time <= 0, ...).
    """
    if not isinstance(data, dict):
        raise BadInputError(f"{source}: a scenario must be a table of keys, not {type(data).__name__}")
    allowed = {"name", "case", "op_mw", "t_end", "events", "description", "frequency_hz"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise BadInputError(f"{source}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    for key in ("case", "t_end"):
        if key not in data:
            raise BadInputError(f"{source}: missing key {key!r}")
    for key in ("name", "case", "description"):
        _scenario_value(data, key, source, "a string", lambda v: isinstance(v, str))
    _scenario_value(data, "t_end", source, "a finite number > 0 (s)", lambda v: _is_num(v) and v > 0)
    _scenario_value(data, "op_mw", source, "a finite number > 0 (MW per swept machine)",
                    lambda v: _is_num(v) and v > 0)
    _scenario_value(data, "frequency_hz", source, "a finite number > 0 (Hz)", lambda v: _is_num(v) and v > 0)
    _scenario_value(data, "events", source, "an array of event tables ([[events]] in TOML)",
                    lambda v: isinstance(v, list))
    freq = float(data.get("frequency_hz", 60.0))
    events = []
    for i, ev in enumerate(data.get("events", [])):
        where = f"{source}: events[{i}]"
        if not isinstance(ev, dict):
            raise BadInputError(f"{where}: must be a table of keys, not {ev!r}")
        try:
            events.append(_event_from_dict(ev, where, freq))
        except BadInputError as exc:
            msg = str(exc)
            raise BadInputError(msg if msg.startswith(where) else f"{where}: {msg}") from None
    op = data.get("op_mw")
    return Scenario(name=str(data.get("name", Path(source).stem)), case=data["case"],
                    op_mw=None if op is None else float(op), t_end=float(data["t_end"]), events=events,
                    description=data.get("description", ""), source=source)


def builtin_scenarios() -> list[str]:
    """Names of the scenario files shipped in ``analysis/dynamics/scenarios/``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (``"fault-bus7"``) or a ``.toml``/``.json`` file."""
    path = Path(name_or_path)
    if not path.suffix:
        cand = SCENARIO_DIR / f"{name_or_path}.toml"
        if not cand.is_file():
            raise BadInputError(f"unknown scenario {str(name_or_path)!r}; built-in: {builtin_scenarios()} "
                                f"(or give a .toml/.json file)")
        path = cand
    if path.suffix not in (".toml", ".json"):
        raise BadInputError(f"scenario file {path}: unknown type {path.suffix!r}; give a .toml or .json file")
    if not path.exists():
        raise BadInputError(f"scenario file {path} does not exist")
    text = read_user_text(path, "scenario file")      # regular files only, size capped
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (ValueError, RecursionError) as exc:       # TOML/JSON syntax, 4300-digit integers, deep nesting
        why = "nested too deeply" if isinstance(exc, RecursionError) else exc
        raise BadInputError(f"{path}: cannot parse: {why}") from None
    return scenario_from_dict(data, str(path))
