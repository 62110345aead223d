"""Argument types of the command line: each numeric option states its range once.

Every function is an ``argparse`` ``type=``: it turns the text into a number or raises
``argparse.ArgumentTypeError``, which argparse reports as
``factsdse simulate: error: argument --dt: 'nan' is not a finite number > 0`` with exit
status 2, before any work starts.  ``nan`` and ``inf`` are refused everywhere (Python's
``float()`` accepts them).

>>> positive_float("0.5")
0.5
>>> fraction("1")
1.0
"""
from __future__ import annotations

import argparse
import math
from typing import Callable

__all__ = ["finite_float", "positive_float", "nonnegative_float", "fraction", "unit_interval", "positive_int",
           "nonnegative_int", "bounded_float", "int_list"]


def _number(text: str, rule: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number ({rule})") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number ({rule})")
    return value


def finite_float(text: str) -> float:
    """Any finite number."""
    return _number(text, "a finite number")


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text, "must be > 0")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text, "must be >= 0")
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text} must be >= 0")
    return value


def fraction(text: str) -> float:
    """A number in (0, 1] (Holt's alpha and beta: 0 would freeze the level or the trend)."""
    value = _number(text, "must lie in (0, 1]")
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(f"{text} must lie in (0, 1]")
    return value


def unit_interval(text: str) -> float:
    """A number in [0, 1]."""
    value = _number(text, "must lie in [0, 1]")
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f"{text} must lie in [0, 1]")
    return value


def bounded_float(lo: float, hi: float, *, lo_open: bool = True, unit: str = "") -> Callable[[str], float]:
    """A type for a finite number in ``(lo, hi]`` (``lo_open=False``: ``[lo, hi]``)."""
    rule = f"must lie in {'(' if lo_open else '['}{lo:g}, {hi:g}]{' ' + unit if unit else ''}"

    def parse(text: str) -> float:
        value = _number(text, rule)
        if not ((lo < value if lo_open else lo <= value) and value <= hi):
            raise argparse.ArgumentTypeError(f"{text} {rule}")
        return value

    parse.__name__ = "number"
    return parse


def _integer(text: str, rule: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer ({rule})") from None


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _integer(text, "must be >= 1")
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} must be >= 1")
    return value


def nonnegative_int(text: str) -> int:
    """An integer >= 0."""
    value = _integer(text, "must be >= 0")
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} must be >= 0")
    return value


def int_list(text: str) -> tuple[int, ...]:
    """Comma-separated integers >= 0 (frame numbers)."""
    try:
        values = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated integers, e.g. 10,11,12") from None
    if any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: frame numbers must be >= 0")
    return values
