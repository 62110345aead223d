"""The project's own case format: a folder of ``case.toml`` plus one CSV per table.

Layout of ``cases/<name>/`` (described for users in ``cases/FORMAT.md``)::

    case.toml        name, title, base_mva, frequency_hz, [citation], [sweep], [notes]
    buses.csv        \
    branches.csv      |  one file per non-empty table; header row = column names
    machines.csv      |  exactly as in cases.model.SCHEMAS; one device per row;
    exciters.csv      |  a missing file means an empty table; a missing optional
    stabilizers.csv   |  column takes its schema default
    svcs.csv         /
    README.md        every modelling choice of the case
    CITATION.md      source repository, path, commit and licence of the data

Numbers are written with ``repr`` (the shortest text that reads back to the
same double, so a write/read round trip is bit-exact); integer columns as
integers; ``inf``/``-inf`` are allowed.  Units are those of the schema
(per unit on the system base for network data, on the machine or SVC base for
device data; seconds for time constants).

Reading is strict: an unknown key in ``case.toml``, an unknown CSV column, a
missing required column, a short row or a non-numeric entry raises
:class:`~cases.errors.CaseDataError` naming the file and the key, column or row.
"""
from __future__ import annotations

import csv
import json
import math
import tomllib
from pathlib import Path
from typing import Mapping

import numpy as np

from cases.errors import CaseDataError
from cases.model import SCHEMAS, Case, Table

__all__ = ["write_case", "read_case", "read_case_meta", "schema_markdown", "TABLE_FILES",
           "TOML_KEYS", "CITATION_KEYS", "SWEEP_KEYS"]

#: Case attribute -> CSV file name.
TABLE_FILES: dict[str, str] = {"buses": "buses.csv", "branches": "branches.csv",
                               "machines": "machines.csv", "exciters": "exciters.csv",
                               "stabilizers": "stabilizers.csv", "svcs": "svcs.csv"}
#: Allowed top-level keys of ``case.toml`` (name, base_mva, frequency_hz required).
TOML_KEYS = ("name", "title", "base_mva", "frequency_hz", "citation", "sweep", "notes")
#: Allowed keys of ``[citation]``.
CITATION_KEYS = ("reference", "repository", "path", "commit", "last_change", "licence", "url",
                 "derived_from", "note")
#: Allowed keys of ``[sweep]`` (interpreted by the operating-point sweep, not here).
SWEEP_KEYS = ("machines", "p_mw", "balance", "default_op_mw", "rating_rule", "max_loading")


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


def _cell(value: float, integer: bool) -> str:
    if integer:
        return str(int(value))
    return repr(float(value))


def _write_table(table: Table, path: Path) -> None:
    schema = SCHEMAS[table.kind]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([c.name for c in schema])
        for i in range(table.rows):
            w.writerow([_cell(table[c.name][i], c.integer) for c in schema])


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
            hi = "" if c.hi == math.inf else f" <= {c.hi:g}"
            rng = f"{lo}value{hi}" if lo or hi else "any"
            if c.integer:
                rng += ", integer"
            default = "required" if c.default is None else f"{c.default:g}"
            out.append(f"| `{c.name}` | {c.unit} | {c.meaning} | {rng} | {default} |")
        out.append("")
    return "\n".join(out)


# ------------------------------------------------------------------ reading
def _check_keys(table: Mapping, allowed, path: Path, where: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise CaseDataError(f"{path}: unknown key {unknown[0]!r} in {where}; allowed: {list(allowed)}")


def read_case_meta(folder: str | Path) -> dict:
    """The checked contents of ``<folder>/case.toml`` as a dict."""
    path = Path(folder) / "case.toml"
    try:
        with path.open("rb") as fh:
            meta = tomllib.load(fh)
    except OSError as exc:
        raise CaseDataError(f"{path}: cannot read case metadata: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise CaseDataError(f"{path}: not valid TOML: {exc}") from exc
    _check_keys(meta, TOML_KEYS, path, "case.toml")
    for key in ("name", "base_mva", "frequency_hz"):
        if key not in meta:
            raise CaseDataError(f"{path}: missing required key {key!r}")
    if not isinstance(meta["name"], str):
        raise CaseDataError(f"{path}: name = {meta['name']!r}, must be a string")
    for key in ("base_mva", "frequency_hz"):
        if isinstance(meta[key], bool) or not isinstance(meta[key], (int, float)):
            raise CaseDataError(f"{path}: {key} = {meta[key]!r}, must be a number")
    for key, allowed in (("citation", CITATION_KEYS), ("sweep", SWEEP_KEYS), ("notes", None)):
        sub = meta.get(key, {})
        if not isinstance(sub, dict):
            raise CaseDataError(f"{path}: {key} must be a table ([{key}])")
        if allowed is not None:
            _check_keys(sub, allowed, path, f"[{key}]")
    for key, value in meta.get("citation", {}).items():
        if not isinstance(value, str):
            raise CaseDataError(f"{path}: [citation] {key} = {value!r}, must be a string")
    return meta


def _read_table(kind: str, path: Path) -> Table:
    schema = {c.name: c for c in SCHEMAS[kind]}
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise CaseDataError(f"{path}: empty file, expected a header row of {kind} columns")
    header = [h.strip() for h in rows[0]]
    for h in header:
        if h not in schema:
            raise CaseDataError(f"{path}: unknown column {h!r}; known {kind} columns: {list(schema)}")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise CaseDataError(f"{path}: column {dup[0]!r} appears more than once")
    for c in schema.values():
        if c.default is None and c.name not in header:
            raise CaseDataError(f"{path}: missing required column {c.name!r} ({c.meaning}, {c.unit})")
    body = [(n, r) for n, r in enumerate(rows[1:], start=2) if any(x.strip() for x in r)]
    data = np.empty((len(body), len(header)))
    for k, (lineno, row) in enumerate(body):
        if len(row) != len(header):
            raise CaseDataError(f"{path}: line {lineno} has {len(row)} fields, header has {len(header)}")
        for j, text in enumerate(row):
            try:
                data[k, j] = float(text)
            except ValueError:
                raise CaseDataError(f"{path}: line {lineno}, column {header[j]!r}: "
                                    f"{text!r} is not a number") from None
    return Table(kind, {h: data[:, j] for j, h in enumerate(header)}, str(path))


def read_case(folder: str | Path) -> Case:
    """Read a case folder written by :func:`write_case` (or by hand) into a :class:`Case`.

    Raises
    ------
    CaseDataError
        Unknown key or column, missing required key or column, malformed
        number, or any :class:`Case` validation failure; the message names the file.
    """
    folder = Path(folder)
    meta = read_case_meta(folder)
    tables = {}
    for attr, fname in TABLE_FILES.items():
        path = folder / fname
        if path.exists():
            tables[attr] = _read_table(attr, path)
        else:
            tables[attr] = Table(attr, {c.name: np.zeros(0) for c in SCHEMAS[attr]}, str(path))
    return Case(name=meta["name"], base_mva=float(meta["base_mva"]),
                frequency_hz=float(meta["frequency_hz"]), citation=dict(meta.get("citation", {})),
                sweep=dict(meta.get("sweep", {})), source=str(folder / "case.toml"), **tables)
