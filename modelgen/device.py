"""Declaring a device: its variables, parameters, equations and initialization.

A device model is a class with class-level tables (states, algebraic variables,
external inputs, parameters) and three functions:

``mass(p)``
    the coefficient ``T`` of each state's derivative, so that every differential
    equation reads ``T * dx/dt = rhs``; a coefficient that evaluates to 0 for an
    instance turns that variable into an algebraic one (``0 = rhs``) for it, so a
    zero time constant never divides.
``equations(x, y, w, p, flags)``
    the right-hand sides of the states, the residuals of the algebraic variables
    and the current injected into the terminal bus (system per unit, network D-Q
    frame), all CasADi expressions of the dictionaries of symbols.
``initialize(...)``
    numeric (numpy) values of the variables and set points from a power-flow
    solution, vectorized over the instances.

Variables named in ``inputs`` are read from other devices or the network; the
system assembler binds each to a global variable or an exogenous input.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Mapping

import casadi as ca
import numpy as np

from cases.errors import BadInputError

__all__ = ["Parameter", "Variable", "DeviceModel", "DeviceInitError"]


class DeviceInitError(BadInputError):
    """A device cannot be initialized at the given operating point (e.g. outside its limits)."""


@dataclass(frozen=True)
class Parameter:
    """A device parameter: name, unit, base, printed symbol, meaning, valid range."""

    name: str
    unit: str
    base: str
    symbol: str
    meaning: str
    lo: float = -math.inf
    hi: float = math.inf


@dataclass(frozen=True)
class Variable:
    """A state, algebraic variable or input: name, unit, meaning."""

    name: str
    unit: str
    meaning: str


class DeviceModel:
    """Base class of the device declarations (see the module docstring)."""

    name: ClassVar[str] = ""
    prefix: ClassVar[str] = ""           # instance name prefix, e.g. "G" -> "G93"
    states: ClassVar[tuple[Variable, ...]] = ()
    algebraics: ClassVar[tuple[Variable, ...]] = ()
    inputs: ClassVar[tuple[Variable, ...]] = ()
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    limited_states: ClassVar[tuple[str, ...]] = ()   # non-windup limited states (one flag each)
    injects: ClassVar[bool] = False                   # injects current into its terminal bus

    @classmethod
    def mass(cls, p: Mapping[str, ca.SX]) -> dict[str, ca.SX]:
        raise NotImplementedError

    @classmethod
    def equations(cls, x, y, w, p, flags):
        """Return ``(rhs: dict, residual: dict, injection: (Ire, Iim) | None)``."""
        raise NotImplementedError

    @classmethod
    def limits(cls, p: Mapping[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """(lower, upper) numeric limits of each non-windup limited state."""
        return {}

    # ------------------------------------------------------------------ helpers
    @classmethod
    def names(cls, kind: str) -> tuple[str, ...]:
        return tuple(v.name for v in getattr(cls, kind))

    @classmethod
    def check_parameters(cls, values: Mapping[str, np.ndarray], labels) -> None:
        """Range checks of numeric parameter arrays; errors name the device instance."""
        for par in cls.parameters:
            if par.name not in values:
                raise BadInputError(f"{cls.name}: parameter {par.name!r} ({par.meaning}) not given")
            arr = np.asarray(values[par.name], float)
            bad = np.flatnonzero(np.isnan(arr) | (arr < par.lo) | (arr > par.hi))
            if bad.size:
                i = bad[0]
                raise BadInputError(f"{cls.name} {labels[i]}: {par.name} = {arr[i]:g} {par.unit}, "
                                    f"must lie in [{par.lo:g}, {par.hi:g}] ({par.meaning})")
        extra = set(values) - {p.name for p in cls.parameters}
        if extra:
            raise BadInputError(f"{cls.name}: unknown parameter(s) {sorted(extra)}")

    @classmethod
    def symbols(cls):
        """CasADi column symbols and name->scalar dictionaries for one instance."""
        def make(kind, names):
            vec = ca.SX.sym(kind, len(names))
            return vec, {n: vec[i] for i, n in enumerate(names)}
        xs, x = make("x", cls.names("states"))
        ys, y = make("y", cls.names("algebraics"))
        ws, w = make("w", cls.names("inputs"))
        ps, p = make("p", tuple(q.name for q in cls.parameters))
        fs, f = make("lim", cls.limited_states)
        return (xs, ys, ws, ps, fs), (x, y, w, p, f)
