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
from cases.files import file_kind, read_user_text
from cases.model import Case
from cases.store import read_case

__all__ = ["load_case", "list_cases", "builtin_folder"]

_HERE = Path(__file__).resolve().parent
# [ \t]*, not \s*: with MULTILINE, \s* would rescan every following blank line from each line
# start (quadratic time on a file of many empty lines)
_PST_ASSIGN = re.compile(r"^[ \t]*(bus|line)[ \t]*=", re.MULTILINE)
_MPC_ASSIGN = re.compile(r"^[ \t]*mpc\.bus[ \t]*=", re.MULTILINE)


def list_cases() -> list[str]:
    """Names of the built-in cases, sorted."""
    return sorted(p.parent.name for p in _HERE.glob("*/case.toml"))


def builtin_folder(name: str) -> Path:
    """Folder of the built-in case ``name``; :class:`CaseDataError` listing the known ones if unknown.

    Parameters
    ----------
    name : str
        A built-in case name (see :func:`list_cases`).
    """
    folder = _HERE / name
    if not (folder / "case.toml").is_file():
        raise CaseDataError(f"unknown case {name!r}; built-in cases: {list_cases()} "
                            f"(or give a case folder or a PST/MATPOWER .m file)")
    return folder


def _load_m_file(path: Path) -> Case:
    text = read_user_text(path, "PST/MATPOWER .m file")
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
    CaseDataError
        Unknown name (the message lists the built-in cases), a path that is
        neither a case folder nor a ``.m`` file (the message says what it is),
        or bad data in the file or folder.
    BadInputError
        A file that cannot be read, is not a regular file, is too large or is
        not UTF-8 text.
    """
    if isinstance(name_or_path, str) and name_or_path in list_cases():
        return read_case(builtin_folder(name_or_path))
    path = Path(name_or_path)
    if path.is_dir():
        if not (path / "case.toml").exists():
            raise CaseDataError(f"{path}: not a case folder (no case.toml in it); a case folder "
                                f"holds case.toml, buses.csv and branches.csv (cases/FORMAT.md)")
        return read_case(path)
    if path.suffix == ".m":
        return _load_m_file(path)  # says what is wrong if missing, a FIFO, a device ...
    if path.exists():
        if path.name == "case.toml":
            raise CaseDataError(f"{path}: give the case folder that holds case.toml "
                                f"({path.parent}), not the file itself")
        raise CaseDataError(f"{path}: is {file_kind(path.stat().st_mode)}, not a case folder or a "
                            f"built-in case; a case is a "
                            f"built-in name {list_cases()}, a folder holding case.toml, or a "
                            f"PST/MATPOWER .m file (also accepted by --data)")
    raise CaseDataError(f"{name_or_path!s}: no such file or folder, and not a built-in case; "
                        f"built-in cases: {list_cases()}")
