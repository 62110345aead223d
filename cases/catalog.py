"""Find and load cases: built-in names, case folders, PST or MATPOWER ``.m`` files.

>>> from cases.catalog import load_case, list_cases
>>> list_cases()                      # doctest: +SKIP
['ieee50', 'kundur2', 'smib']
>>> case = load_case("ieee50")        # doctest: +SKIP

Built-in cases are the folders beside this module that hold a ``case.toml``.
"""
from __future__ import annotations

import re
from pathlib import Path

from cases.errors import CaseDataError
from cases.model import Case
from cases.store import read_case

__all__ = ["load_case", "list_cases", "builtin_folder"]

_HERE = Path(__file__).resolve().parent
_PST_ASSIGN = re.compile(r"^\s*(bus|line)\s*=\s*\[", re.MULTILINE)
_MPC_ASSIGN = re.compile(r"^\s*mpc\.bus\s*=\s*\[", re.MULTILINE)


def list_cases() -> list[str]:
    """Names of the built-in cases, sorted."""
    return sorted(p.parent.name for p in _HERE.glob("*/case.toml"))


def builtin_folder(name: str) -> Path:
    """Folder of the built-in case ``name``; ``ValueError`` listing the known ones if unknown."""
    folder = _HERE / name
    if not (folder / "case.toml").is_file():
        raise ValueError(f"unknown case {name!r}; built-in cases: {list_cases()} "
                         f"(or give a case folder or a PST/MATPOWER .m file)")
    return folder


def _load_m_file(path: Path) -> Case:
    try:
        text = path.read_text()
    except OSError as exc:
        raise CaseDataError(f"{path}: cannot read: {exc}") from exc
    if _MPC_ASSIGN.search(text):
        from cases.matpower import read_matpower  # lazy: optional reader, separate module
        return read_matpower(path)
    if _PST_ASSIGN.search(text):
        from cases.pst import read_pst
        return read_pst(path)
    raise CaseDataError(f"{path}: neither a PST data file (assigns 'bus' and 'line') nor a "
                        f"MATPOWER case (assigns 'mpc.bus')")


def load_case(name_or_path: str | Path) -> Case:
    """Load a case by built-in name, case folder, or ``.m`` file.

    Parameters
    ----------
    name_or_path : str or Path
        A built-in name (see :func:`list_cases`), a folder holding ``case.toml``,
        or a ``.m`` file: read as MATPOWER if it assigns ``mpc.bus``, as PST if
        it assigns ``bus``/``line``.  A PST file with exciters of type other
        than 0 needs :func:`cases.pst.read_pst` with ``ac4a_fallback``.

    Raises
    ------
    ValueError
        Unknown name (the message lists the built-in cases).
    CaseDataError
        Bad data in the file or folder.
    """
    if isinstance(name_or_path, str) and name_or_path in list_cases():
        return read_case(builtin_folder(name_or_path))
    path = Path(name_or_path)
    if path.suffix == ".m" and path.is_file():
        return _load_m_file(path)
    if path.is_dir():
        if not (path / "case.toml").is_file():
            raise CaseDataError(f"{path}: not a case folder (no case.toml)")
        return read_case(path)
    raise ValueError(f"{name_or_path!s}: no such file or folder, and not a built-in case; "
                     f"built-in cases: {list_cases()}")
