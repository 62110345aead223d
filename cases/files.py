"""Reading the files a user names: regular files only, bounded size, strict UTF-8.

Every reader of user data in the package (case CSVs and ``case.toml``, PST and
MATPOWER ``.m`` files) reads through :func:`read_user_text`, so that

* a path that is not a regular file (a FIFO, ``/dev/zero``, a socket, a folder)
  is refused *before* it is opened: opening a FIFO blocks, reading a device
  never ends;
* a file larger than :data:`MAX_FILE_BYTES` is refused (case files are
  kilobytes to a few megabytes; the bound keeps a wrong path from filling memory);
* text that is not UTF-8 is reported with the line of the first bad byte,
  instead of a ``UnicodeDecodeError`` traceback.

Every failure is a :class:`~cases.errors.BadInputError` whose message starts
with the path.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

from cases.errors import BadInputError, user_path_error

__all__ = ["read_user_text", "check_regular_file", "file_kind", "MAX_FILE_BYTES"]

#: Largest file (bytes) any reader accepts: 200 MiB.
MAX_FILE_BYTES = 200 * 2 ** 20

_KINDS = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def file_kind(mode: int) -> str:
    """``"a file"``, ``"a folder"``, ``"a named pipe (FIFO)"``, ... for an ``st_mode``.

    Parameters
    ----------
    mode : int
        ``os.stat_result.st_mode``.
    """
    if stat.S_ISREG(mode):
        return "a file"
    if stat.S_ISDIR(mode):
        return "a folder"
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def check_regular_file(path: str | Path, what: str = "file", *,
                       max_bytes: int = MAX_FILE_BYTES) -> os.stat_result:
    """``os.stat`` of ``path``, checked to be a regular file of at most ``max_bytes``.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is for the user (``"scenario file"``), used in the messages.
    max_bytes : int
        Largest accepted size (default :data:`MAX_FILE_BYTES`).

    Raises
    ------
    BadInputError
        Missing or unreadable path, a folder, a FIFO/device/socket, or too large;
        the message starts with the path and says which.
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise user_path_error(exc, what) from None
    if stat.S_ISDIR(st.st_mode):
        raise BadInputError(f"{path}: is a folder, expected a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise BadInputError(f"{path}: is {file_kind(st.st_mode)}, not a regular file; a {what} must "
                            f"be a file on disk (refused without reading it)")
    if st.st_size > max_bytes:
        raise BadInputError(f"{path}: {st.st_size} bytes, larger than the {max_bytes} bytes "
                            f"accepted for a {what}")
    return st


def read_user_text(path: str | Path, what: str = "file", *,
                   max_bytes: int = MAX_FILE_BYTES) -> str:
    """The text of the regular file ``path`` (UTF-8, an optional byte-order mark dropped).

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What the file is (``"case table"``, ``"MATPOWER case file"``), quoted in errors.
    max_bytes : int
        Size limit (bytes); larger files are refused.

    Raises
    ------
    BadInputError
        See :func:`check_regular_file`; also invalid UTF-8, naming the line and byte.
    """
    path = Path(path)
    check_regular_file(path, what, max_bytes=max_bytes)
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise user_path_error(exc, what) from None
    if len(data) > max_bytes:  # grew after the stat
        raise BadInputError(f"{path}: larger than the {max_bytes} bytes accepted for a {what}")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise BadInputError(f"{path} line {line}: byte 0x{data[exc.start]:02x} (column {col}) is "
                            f"not UTF-8 text; a {what} must be UTF-8 (or ASCII) text") from None
