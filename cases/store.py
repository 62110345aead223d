"""The project's own case format: a folder of ``case.toml`` plus one CSV per table.

Layout of ``cases/<name>/`` (described for users in ``cases/FORMAT.md``)::

    case.toml        name, title, base_mva, frequency_hz, [citation], [sweep], [notes]
    buses.csv        \
    branches.csv      |  one file per table; header row = column names exactly as
    machines.csv      |  in cases.model.SCHEMAS (device tables: bus, model and the
    exciters.csv      |  parameter columns of their models; a blank cell = not given);
    governors.csv     |  one device per row; buses.csv and branches.csv are required,
    stabilizers.csv   |  a missing other file means an empty table; a missing optional
    svcs.csv         /   column takes its schema default
    README.md        every modelling choice of the case
    CITATION.md      source repository, path, commit and licence of the data

Numbers are written with ``repr`` (the shortest text that reads back to the
same double, so a write/read round trip is bit-exact); integer columns as
integers; ``inf``/``-inf`` only in the limit columns (``Column.finite=False``).
Units are those of the schema (per unit on the system base for network data,
on the machine or SVC base for device data; seconds for time constants).

Reading is strict: an unknown key in ``case.toml``, an unknown CSV column, a
missing required column, a short row or a non-numeric entry raises
:class:`~cases.errors.CaseDataError` naming the file and the key, column or line;
the tables keep the CSV line of every row, so the :class:`~cases.model.Case`
validation that follows (ranges, cross-table rules, connectivity) names the CSV
file and line too.  Files are read by :func:`cases.files.read_user_text`: regular
files only, at most 200 MiB, UTF-8.
"""
from __future__ import annotations

import csv
import io
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Mapping

import numpy as np

from cases.errors import CaseDataError
from cases.files import read_user_text
from cases.model import DEVICE_TABLES, PARAMETER_COLUMN, SCHEMAS, SWEEP_RULES, Case, Table

__all__ = ["write_case", "read_case", "read_case_meta", "schema_markdown", "TABLE_FILES",
           "REQUIRED_TABLES", "TOML_KEYS", "CITATION_KEYS", "SWEEP_KEYS"]

#: Case attribute -> CSV file name.
TABLE_FILES: dict[str, str] = {"buses": "buses.csv", "branches": "branches.csv",
                               "machines": "machines.csv", "exciters": "exciters.csv",
                               "governors": "governors.csv", "stabilizers": "stabilizers.csv",
                               "svcs": "svcs.csv", "loads": "loads.csv"}
#: Tables whose CSV file a case folder must hold (the others may be left out when empty).
REQUIRED_TABLES = ("buses", "branches")
#: A CSV number: plain decimal text, or inf / nan (any case, optional sign), with spaces or tabs
#: around it (not \s: it admits characters float() refuses).  Linear-time: no two adjacent
#: quantifiers match the same characters.
_CSV_NUMBER = re.compile(r"^[ \t]*[+-]?(?:(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?|inf|infinity|nan)[ \t]*$",
                         re.IGNORECASE)
#: Allowed top-level keys of ``case.toml`` (name, base_mva, frequency_hz required).
TOML_KEYS = ("name", "title", "base_mva", "frequency_hz", "citation", "sweep", "notes")
#: Allowed keys of ``[citation]``.
CITATION_KEYS = ("reference", "repository", "path", "commit", "last_change", "licence", "url",
                 "derived_from", "note")
#: Allowed keys of ``[sweep]`` (checked by :class:`Case`, interpreted by the operating-point sweep).
SWEEP_KEYS = tuple(SWEEP_RULES)


# ------------------------------------------------------------------ writing
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a valid TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} value {v!r} to TOML")


def _toml_text(meta: Mapping[str, object]) -> str:
    lines = []
    for key, value in meta.items():
        if not isinstance(value, Mapping):
            lines.append(f"{key} = {_toml_value(value)}")
    for key, value in meta.items():
        if isinstance(value, Mapping) and value:
            lines.append(f"\n[{key}]")
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in value.items())
    return "\n".join(lines) + "\n"


def _cell(value, integer: bool = False, text: bool = False) -> str:
    if text:
        return str(value)
    if integer:
        return str(int(value))
    if math.isnan(float(value)):
        return ""                      # a blank parameter cell: not given
    return repr(float(value))


def _write_table(table: Table, path: Path) -> None:
    # an optional device-table column left at its default everywhere (a machine ``id`` of 1, its
    # share weights of 1) is not written, so a case with one machine per bus reads as before
    schema = [c for c in SCHEMAS[table.kind]
              if not (table.kind in DEVICE_TABLES and c.default is not None
                      and all(str(v) == c.default if c.text else v == c.default for v in table[c.name]))]
    params = tuple(getattr(table, "parameter_columns", ()))
    with path.open("w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([c.name for c in schema] + list(params))
        for i in range(table.rows):
            w.writerow([_cell(table[c.name][i], c.integer, c.text) for c in schema]
                       + [_cell(table[c][i]) for c in params])


def _citation_md(case: Case, title: str) -> str:
    c = dict(case.citation)
    lines = [f"# Citation: {case.name}", ""]
    if title:
        lines += [title, ""]
    labels = {"reference": "Reference", "repository": "Source repository", "path": "Path in repository",
              "commit": "Snapshot commit", "last_change": "Last change of the file",
              "licence": "Licence", "url": "URL", "derived_from": "Derived from", "note": "Note"}
    for key in CITATION_KEYS:
        if key in c:
            lines.append(f"- **{labels[key]}**: {c[key]}")
    lines += ["", "The numeric data in this folder were converted from the source above by "
              "`python -m cases.convert`; the source's authors and licence apply to the data. "
              "See README.md for every modelling choice made in the conversion.", ""]
    return "\n".join(lines)


def write_case(case: Case, folder: str | Path, readme_text: str, *, title: str = "",
               notes: Mapping[str, str] | None = None) -> Path:
    """Write ``case`` as a case folder (``case.toml``, CSVs, README.md, CITATION.md).

    Parameters
    ----------
    case : Case
        The case to store.
    folder : str or Path
        Target folder; created if needed.  CSVs of tables that are empty in
        ``case`` are removed so the folder never holds stale data.
    readme_text : str
        Markdown for ``README.md`` (the case's modelling choices).
    title : str, optional
        One-line description stored in ``case.toml``.
    notes : mapping of str to str, optional
        Free-form ``[notes]`` stored in ``case.toml``.

    Returns
    -------
    Path
        The folder.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    unknown = sorted(set(case.citation) - set(CITATION_KEYS))
    if unknown:
        raise CaseDataError(f"{case.source}: citation key(s) {unknown} unknown; allowed {list(CITATION_KEYS)}")
    unknown = sorted(set(case.sweep) - set(SWEEP_KEYS))
    if unknown:
        raise CaseDataError(f"{case.source}: sweep key(s) {unknown} unknown; allowed {list(SWEEP_KEYS)}")
    meta = {"name": case.name, "title": title, "base_mva": float(case.base_mva),
            "frequency_hz": float(case.frequency_hz), "citation": dict(case.citation),
            "sweep": dict(case.sweep), "notes": dict(notes or {})}
    (folder / "case.toml").write_text(_toml_text(meta))
    for attr, fname in TABLE_FILES.items():
        table: Table = getattr(case, attr)
        path = folder / fname
        if table.rows:
            _write_table(table, path)
        elif path.exists():
            path.unlink()
    (folder / "README.md").write_text(readme_text if readme_text.endswith("\n") else readme_text + "\n")
    (folder / "CITATION.md").write_text(_citation_md(case, title))
    return folder


def schema_markdown() -> str:
    """Markdown tables of every CSV's columns (name, unit, meaning, range, default) from SCHEMAS."""
    out = []
    for attr, fname in TABLE_FILES.items():
        out += [f"### `{fname}`", "", "| column | unit | meaning | valid range | default |",
                "|---|---|---|---|---|"]
        for c in SCHEMAS[attr]:
            lo = "" if c.lo == -math.inf else f"{c.lo:g} {'<' if c.lo_open else '<='} "
            hi = "" if c.hi == math.inf else (f" <= {int(c.hi)}" if c.integer else f" <= {c.hi:g}")
            rng = f"{lo}value{hi}" if lo or hi else "any"
            if c.integer:
                rng += ", integer"
            if not c.finite:
                rng += ", inf allowed"
            if c.text:
                rng = "a registered model (below)" if c.name == "model" else "a name (letters, digits, _)"
            default = "required" if c.default is None else (f"`{c.default}`" if c.text else f"{c.default:g}")
            out.append(f"| `{c.name}` | {c.unit} | {c.meaning} | {rng} | {default} |")
        if attr in DEVICE_TABLES:
            out.append("| *parameter columns* | | those of the row's model (see *Device models* below); "
                       "blank where the model does not use them | | |")
        out.append("")
    return "\n".join(out)


# ------------------------------------------------------------------ reading
def _check_keys(table: Mapping, allowed, path: Path, where: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise CaseDataError(f"{path}: unknown key {unknown[0]!r} in {where}; allowed: {list(allowed)}")


def read_case_meta(folder: str | Path) -> dict:
    """The checked contents of ``<folder>/case.toml`` as a dict.

    Parameters
    ----------
    folder : str or Path
        The case folder.
    """
    path = Path(folder) / "case.toml"
    text = read_user_text(path, "case metadata file (case.toml)")
    try:
        meta = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseDataError(f"{path}: not valid TOML: {exc}") from None
    except ValueError as exc:      # an integer of more than 4300 digits (int_max_str_digits)
        raise CaseDataError(f"{path}: not usable TOML: {exc}") from None
    except RecursionError:         # arrays or inline tables nested thousands deep
        raise CaseDataError(f"{path}: not usable TOML: arrays or tables nested too deeply") from None
    _check_keys(meta, TOML_KEYS, path, "case.toml")
    for key in ("name", "base_mva", "frequency_hz"):
        if key not in meta:
            raise CaseDataError(f"{path}: missing required key {key!r}")
    if not isinstance(meta["name"], str):
        raise CaseDataError(f"{path}: name = {meta['name']!r}, must be a string")
    for key in ("base_mva", "frequency_hz"):
        value = meta[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CaseDataError(f"{path}: {key} = {value!r}, must be a number")
        if not (-1e308 < value < 1e308 and value > 0):  # also refuses ints too big for a float
            raise CaseDataError(f"{path}: {key} = {value!r}, must be a finite number > 0")
    for key, allowed in (("citation", CITATION_KEYS), ("sweep", SWEEP_KEYS), ("notes", None)):
        sub = meta.get(key, {})
        if not isinstance(sub, dict):
            raise CaseDataError(f"{path}: {key} must be a table ([{key}])")
        if allowed is not None:
            _check_keys(sub, allowed, path, f"[{key}]")
    for key in ("title",):
        if key in meta and not isinstance(meta[key], str):
            raise CaseDataError(f"{path}: {key} = {meta[key]!r}, must be a string")
    for key in ("citation", "notes"):
        for sub_key, value in meta.get(key, {}).items():
            if not isinstance(value, str):
                raise CaseDataError(f"{path}: [{key}] {sub_key} = {value!r}, must be a string")
    return meta


def _csv_rows(path: Path) -> list[tuple[int, list[str]]]:
    """``(line, fields)`` of every CSV record of ``path`` (line = where the record starts)."""
    text = read_user_text(path, "case table")
    reader = csv.reader(io.StringIO(text, newline=""))
    out = []
    start = 1
    try:
        for row in reader:
            out.append((start, row))
            start = reader.line_num + 1
    except csv.Error as exc:
        raise CaseDataError(f"{path} line {max(start, reader.line_num)}: not valid CSV: {exc}") from None
    return out


def _read_table(kind: str, path: Path) -> Table:
    schema = {c.name: c for c in SCHEMAS[kind]}
    rows = _csv_rows(path)
    if not rows:
        raise CaseDataError(f"{path}: empty file, expected a header row of {kind} columns")
    header = [h.strip() for h in rows[0][1]]
    device = kind in DEVICE_TABLES
    for h in header:
        if h not in schema and device and not PARAMETER_COLUMN.fullmatch(h):
            shown = h if len(h) <= 40 else h[:40] + "..."
            raise CaseDataError(f"{path} line {rows[0][0]}: column {shown!r} is not a parameter name "
                                f"(a letter or _, then letters, digits, _)")
        if h not in schema and not device:
            shown = h if len(h) <= 40 else h[:40] + "..."
            raise CaseDataError(f"{path} line {rows[0][0]}: unknown column {shown!r}; known {kind} "
                                f"columns: {list(schema)}")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise CaseDataError(f"{path}: column {dup[0]!r} appears more than once")
    for c in schema.values():
        if c.default is None and c.name not in header:
            raise CaseDataError(f"{path}: missing required column {c.name!r} ({c.meaning}, {c.unit})")
    body = [(n, r) for n, r in rows[1:] if any(x.strip() for x in r)]
    data = np.empty((len(body), len(header)))
    texts = {j: [] for j, h in enumerate(header) if h in schema and schema[h].text}
    blank_ok = [device and h not in schema for h in header]     # parameter columns: blank = not given
    for k, (lineno, row) in enumerate(body):
        if len(row) != len(header):
            raise CaseDataError(f"{path}: line {lineno} has {len(row)} fields, header has {len(header)}")
        for j, text in enumerate(row):
            if j in texts:
                texts[j].append(text.strip())
                continue
            if blank_ok[j] and not text.strip():
                data[k, j] = math.nan
                continue
            if not _CSV_NUMBER.match(text):
                shown = text if len(text) <= 40 else text[:40] + "..."
                what = "is empty" if not text.strip() else f"{shown!r} is not a number"
                raise CaseDataError(f"{path}: line {lineno}, column {header[j]!r}: {what}")
            data[k, j] = float(text)
    return Table(kind, {h: (texts[j] if j in texts else data[:, j]) for j, h in enumerate(header)}, str(path),
                 lines=[n for n, _ in body])


def read_case(folder: str | Path) -> Case:
    """Read a case folder written by :func:`write_case` (or by hand) into a :class:`Case`.

    Parameters
    ----------
    folder : str or Path
        The case folder (``case.toml`` and the CSV tables, ``cases/FORMAT.md``).

    Raises
    ------
    CaseDataError
        A missing ``buses.csv`` or ``branches.csv``, an unknown key or column,
        a missing required key or column, a malformed number, or any
        :class:`Case` validation failure; the message names the file (and line).
    BadInputError
        A file that cannot be read, is not a regular file, is too large or is
        not UTF-8 text.
    """
    folder = Path(folder)
    meta = read_case_meta(folder)
    tables = {}
    for attr, fname in TABLE_FILES.items():
        path = folder / fname
        if path.exists():
            tables[attr] = _read_table(attr, path)
        elif attr in REQUIRED_TABLES:
            raise CaseDataError(f"{path}: missing; a case folder needs "
                                f"{' and '.join(TABLE_FILES[t] for t in REQUIRED_TABLES)} "
                                f"(the other tables may be left out when empty)")
        else:
            tables[attr] = Table(attr, {c.name: np.zeros(0) for c in SCHEMAS[attr]}, str(path))
    return Case(name=meta["name"], base_mva=float(meta["base_mva"]),
                frequency_hz=float(meta["frequency_hz"]), citation=dict(meta.get("citation", {})),
                sweep=dict(meta.get("sweep", {})), source=str(folder / "case.toml"), **tables)
