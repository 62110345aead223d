"""Tokenizer for MATLAB scripts that assign numeric matrices (PST and MATPOWER case files).

Only the small subset of MATLAB that case files use is understood:

* ``name = [ ... ];`` and ``mpc.field = [ ... ];`` assign a numeric matrix;
  ``]'`` transposes it.  The key in the result is the name as written
  (``"bus"``, ``"mpc.bus"``).
* Inside a matrix, ``;`` and a line end separate rows; commas and white space
  separate entries; ``...`` continues a row on the next line (the rest of that
  line is a comment); ``%`` starts a comment; empty rows are skipped (as in MATLAB).
* Numbers: ``12``, ``-3.5``, ``.962``, ``10.``, ``2.0626000``, ``1e-4``,
  ``0.3E+02``, ``Inf``/``-Inf``/``NaN``.
* Every other statement (``disp(...)``, ``function``, cell arrays ``{...}``,
  assignments of expressions) is ignored, as are ``%`` comments.  ``disp(...)``
  lines inside a matrix are skipped.
* Block comments: a line holding only ``%{`` (white space around it allowed)
  opens one, a line holding only ``%}`` closes it; blocks nest, and they are
  ignored everywhere, inside a matrix too (MATLAB's rule).  ``%{`` with other
  text on its line is an ordinary ``%`` comment.
* ``...`` continues any statement on the next line, the rest of the line being
  a comment: ``mpc.bus = ...`` followed by ``[1 2 3];`` is one assignment.

A matrix whose rows have different lengths, or an entry that is not a number,
raises :class:`~cases.errors.CaseDataError` naming the file, the matrix, the
1-based row and the lengths (or the offending text).
"""
from __future__ import annotations

import logging
import re
from typing import Collection

import numpy as np

from cases.errors import CaseDataError

__all__ = ["parse_matrices", "parse_scalars"]

_log = logging.getLogger(__name__)

_NAME = r"[A-Za-z]\w*(?:\.[A-Za-z]\w*)*"
# Every pattern here is linear in the line length: no two adjacent quantifiers can match the
# same characters (``\d+\.?\d*`` or ``\s*(.*?)\s*`` would backtrack quadratically or worse on
# a long line of digits or spaces).
_ASSIGN_SCALAR = re.compile(rf"^\s*({_NAME})\s*=(.*)$")
_NUMBER = re.compile(r"^[+-]?(?:(?:\d+(?:\.\d*)?|\.\d+)(?:[eEdD][+-]?\d+)?|inf|nan)$", re.IGNORECASE)
_SEPARATORS = re.compile(r"[\s,]+")


def _strip_comment(line: str) -> str:
    """Drop a ``%`` comment (matrix bodies hold no strings, so every ``%`` starts one)."""
    cut = line.find("%")
    return line if cut < 0 else line[:cut]


def _to_float(token: str, source: str, name: str, row: int, lineno: int) -> float:
    if not _NUMBER.match(token):
        shown = token if len(token) <= 40 else token[:40] + "..."
        raise CaseDataError(f"{source}: matrix {name!r} row {row} (line {lineno}): "
                            f"{shown!r} is not a number")
    return float(token.replace("d", "e").replace("D", "e"))


def _matrix_rows(lines: list[str], start: int, first: str, name: str, source: str,
                 convert: bool = True):
    """Read a matrix body starting with ``first`` (text after ``[``) on line ``start``.

    With ``convert=False`` the body is only scanned for its end (entries stay text).

    Returns ``(rows, row_lines, transpose, next_line_index)``.
    """
    rows: list[list[float]] = []
    row_lines: list[int] = []
    current: list[str] = []
    current_line = start + 1
    i = start
    text = first
    while True:
        body = _strip_comment(text)
        if body.strip().startswith("disp("):
            body = ""
        continued = "..." in body
        if continued:
            body = body[:body.index("...")]
        close = body.find("]")
        closed = close >= 0
        tail = body[close + 1:] if closed else ""
        if closed:
            body = body[:close]
        pieces = body.split(";")
        for k, piece in enumerate(pieces):
            tokens = [t for t in _SEPARATORS.split(piece) if t]
            if tokens and not current:
                current_line = i + 1
            current.extend(tokens)
            ends_row = k < len(pieces) - 1 or closed or not continued
            if ends_row and current:
                rows.append([_to_float(t, source, name, len(rows) + 1, current_line)
                             for t in current] if convert else current)
                row_lines.append(current_line)
                current = []
        if closed:
            transpose = tail.lstrip().startswith("'")
            return rows, row_lines, transpose, i + 1
        i += 1
        if i >= len(lines):
            raise CaseDataError(f"{source}: matrix {name!r} opened on line {start + 1} "
                                f"is never closed with ']'")
        text = lines[i]


def _to_array(rows, row_lines, name: str, source: str) -> np.ndarray:
    if not rows:
        return np.zeros((0, 0))
    n0 = len(rows[0])
    for r, (row, lineno) in enumerate(zip(rows, row_lines), start=1):
        if len(row) != n0:
            raise CaseDataError(f"{source}: matrix {name!r} row {r} (line {lineno}) has "
                                f"{len(row)} values, row 1 has {n0}")
    return np.array(rows, dtype=float)


_BLOCK_OPEN = re.compile(r"^\s*%\{\s*$")
_BLOCK_CLOSE = re.compile(r"^\s*%\}\s*$")
_ASSIGN_HEAD = re.compile(rf"^\s*({_NAME})\s*=\s*$")


def _without_block_comments(text: str) -> list[str]:
    """The lines of ``text`` with every line of a ``%{ ... %}`` block (nested) made empty.

    Line numbers are kept, so errors still quote the line of the file.  Lines end at
    ``\n``, ``\r\n`` or ``\r`` only (``str.splitlines`` would also split at form feeds
    and other control characters, and errors would quote lines an editor does not show).
    """
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    depth = 0
    for i, line in enumerate(lines):
        if _BLOCK_OPEN.match(line):
            depth += 1
        elif depth and _BLOCK_CLOSE.match(line):
            depth -= 1
        elif not depth:
            continue
        lines[i] = ""
    return lines


def _statement(lines: list[str], i: int):
    """The statement starting on line ``i``, joined over ``...`` continuations.

    Returns ``(head, k, rest)``: ``head`` is the comment-free text up to the first
    ``[`` (or the whole statement), ``k`` the index of the last line read, and
    ``rest`` the raw text after that ``[`` on line ``k`` (``None`` if there is none).
    """
    head: list[str] = []
    k = i
    while True:
        seg = _strip_comment(lines[k])
        bracket = seg.find("[")
        cont = seg.find("...")
        if bracket >= 0 and (cont < 0 or bracket < cont):
            return " ".join(head + [seg[:bracket]]), k, lines[k][bracket + 1:]
        if cont < 0 or k + 1 >= len(lines):
            return " ".join(head + [seg if cont < 0 else seg[:cont]]), k, None
        head.append(seg[:cont])
        k += 1


def parse_matrices(text: str, source: str = "<string>",
                   only: Collection[str] | None = None) -> dict[str, np.ndarray]:
    """All numeric matrices a MATLAB case script assigns.

    Parameters
    ----------
    text : str
        The script.
    source : str
        File name quoted in error messages.
    only : collection of str, optional
        Convert only these matrices; the others are skipped unchecked (so a
        matrix holding an expression such as ``0.5*20`` that the caller does
        not need does not stop the read).

    Returns
    -------
    dict of str to numpy.ndarray
        Name as written (``"bus"``, ``"mpc.gen"``) -> 2-D float array
        (``[]`` gives shape ``(0, 0)``).  A name assigned twice keeps the last
        value, as MATLAB would.

    Raises
    ------
    CaseDataError
        Rows of unequal length, a non-numeric entry or an unclosed ``[``.
    """
    lines = _without_block_comments(text)
    out: dict[str, np.ndarray] = {}
    i = 0
    while i < len(lines):
        head, k, rest = _statement(lines, i)
        m = _ASSIGN_HEAD.match(head) if rest is not None else None
        if not m:
            i = k + 1
            continue
        name = m.group(1)
        wanted = only is None or name in only
        rows, row_lines, transpose, i = _matrix_rows(lines, k, rest, name, source, wanted)
        if not wanted:
            continue
        arr = _to_array(rows, row_lines, name, source)
        if name in out:
            _log.debug("%s: matrix %r assigned again; keeping the last value", source, name)
        out[name] = arr.T.copy() if transpose else arr
    return out


def parse_scalars(text: str, source: str = "<string>") -> dict[str, float]:
    """Numeric scalar assignments such as ``mpc.baseMVA = 100;`` or ``fpos=60;``.

    Comments (``%``, ``%{ ... %}``) and assignments whose right-hand side is not a
    single number (strings, matrices, expressions) are ignored; ``...`` continues
    a statement on the next line.

    Parameters
    ----------
    text : str
        The ``.m`` file's text.
    source : str
        File name quoted in errors.

    Returns
    -------
    dict of str to float
        Name as written -> value; the last assignment wins.
    """
    lines = _without_block_comments(text)
    out: dict[str, float] = {}
    i = 0
    while i < len(lines):
        line, k, rest = _statement(lines, i)
        i = k + 1
        if rest is not None:
            continue
        m = _ASSIGN_SCALAR.match(line)
        if not m:
            continue
        value = m.group(2).strip()
        if value.endswith(";"):
            value = value[:-1].rstrip()
        if _NUMBER.match(value):
            out[m.group(1)] = float(value.replace("d", "e").replace("D", "e"))
    return out
