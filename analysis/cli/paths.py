"""Output paths checked before the work starts.

A command that writes files checks every output path first
(:func:`check_output_path`), so a run that would end in "cannot write" fails in a
second, before any simulation, and leaves nothing behind.  The rules:

- ``kind="file"``: the path does not end in a separator and is not an existing
  folder; its folder exists, is a folder and can be written (probed by creating
  and removing a temporary file, so a read-only file system is caught even for
  root); an existing file must be writable.  ``default_suffix`` is appended to a
  name without it (as ``numpy.savez`` does), so the check and the summary name the
  file actually written; ``allowed_suffixes`` rejects other extensions.
- ``kind="dir"``: the path is an existing, writable folder, or it does not exist
  and its nearest existing parent is a writable folder (the command creates it).

:class:`StagedOutputs` then writes the outputs all or nothing (temporary files renamed
into place at the end), so a run that fails half-way leaves no partial result either.

Errors are :class:`~cases.errors.BadInputError` naming the argument (``what``),
the path and the reason, e.g. ``--plot /tmp/afile/x.png: /tmp/afile is a file, not
a folder``.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from cases.errors import BadInputError

__all__ = ["check_output_path", "StagedOutputs"]


def _probe_writable(folder: Path, what: str, path) -> None:
    """Create and remove a temporary file in ``folder`` (an existing folder)."""
    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".factsdse-probe-"):
            pass
    except OSError as exc:
        reason = (exc.strerror or str(exc)).lower()
        raise BadInputError(f"{what} {path}: cannot write in folder {folder} ({reason})") from None


def _nearest_existing(path: Path) -> Path:
    for parent in (path, *path.parents):
        if parent.exists() or parent.is_symlink():
            return parent
    return Path(".")


def _check_ancestors(path: Path, what: str, shown) -> Path:
    """The nearest existing ancestor of ``path``, which must be a folder."""
    base = _nearest_existing(path)
    if not base.is_dir():
        raise BadInputError(f"{what} {shown}: {base} is a file, not a folder")
    return base


def check_output_path(path, what: str, kind: str = "file", *, default_suffix: str | None = None,
                      allowed_suffixes: tuple[str, ...] | None = None, exist_ok: bool = True) -> Path:
    """Check that ``path`` can be written, before any work; return the path that will be written.

    Parameters
    ----------
    path : str or Path
        The path as the user gave it.
    what : str
        How the user named it (``"--plot"``, ``"output folder"``): the head of every message.
    kind : {"file", "dir"}
        A file the command writes, or a folder it writes into (created if missing).
    default_suffix : str, optional
        ``kind="file"``: appended to a name that does not end in it (``".npz"``).
    allowed_suffixes : tuple of str, optional
        ``kind="file"``: the extensions the writer understands (``(".png", ".pdf")``).
    exist_ok : bool
        ``False``: an existing file or folder at ``path`` is an error.

    Raises
    ------
    BadInputError
        The path cannot be written; the message names ``what``, the path and why.
    """
    if kind not in ("file", "dir"):
        raise ValueError(f"check_output_path: kind = {kind!r}, must be 'file' or 'dir'")
    shown = str(path)
    if not shown:
        raise BadInputError(f"{what}: empty path")
    p = Path(shown).expanduser()
    if kind == "dir":
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                raise BadInputError(f"{what} {shown}: exists and is a file, not a folder")
            if not exist_ok:
                raise BadInputError(f"{what} {shown}: folder exists already")
            _probe_writable(p, what, shown)
            return p
        _probe_writable(_check_ancestors(p, what, shown), what, shown)
        return p
    if shown.endswith((os.sep, "/")) or (os.altsep and shown.endswith(os.altsep)):
        raise BadInputError(f"{what} {shown}: names a folder; give a file name, e.g. "
                            f"{Path(shown) / ('out' + (default_suffix or ''))}")
    if p.is_dir():
        raise BadInputError(f"{what} {shown}: is a folder; give a file name, e.g. "
                            f"{p / ('out' + (default_suffix or ''))}")
    if default_suffix and p.suffix != default_suffix:
        p = p.with_name(p.name + default_suffix)
    if allowed_suffixes is not None and p.suffix.lower() not in allowed_suffixes:
        raise BadInputError(f"{what} {shown}: unknown file type {p.suffix or '(no extension)'!r}; "
                            f"use one of {', '.join(allowed_suffixes)}")
    if p.is_dir():
        raise BadInputError(f"{what} {shown}: is a folder; give a file name, e.g. "
                            f"{p / ('out' + (default_suffix or p.suffix))}")
    folder = p.parent
    if not folder.exists():
        base = _check_ancestors(folder, what, shown)
        raise BadInputError(f"{what} {shown}: folder {folder} does not exist"
                            + ("" if base == Path(".") else f" (nearest existing: {base})"))
    if not folder.is_dir():
        raise BadInputError(f"{what} {shown}: {folder} is a file, not a folder")
    if p.exists():
        if not exist_ok:
            raise BadInputError(f"{what} {shown}: file exists already")
        if not os.access(p, os.W_OK):
            raise BadInputError(f"{what} {shown}: file exists and is not writable")
    _probe_writable(folder, what, shown)
    return p


class StagedOutputs:
    """Write several outputs all or nothing: each is written to a hidden temporary file beside
    its final path and renamed into place only when the whole block succeeds.

    >>> with StagedOutputs() as out:                      # doctest: +SKIP
    ...     traj.save(out.path(npz_path))
    ...     traj.plot(out.path(png_path), channels)
    """

    def __init__(self):
        self._pending: list[tuple[Path, Path]] = []

    def path(self, final) -> Path:
        """The temporary path to write instead of ``final`` (same folder, same extension)."""
        final = Path(final)
        tmp = final.with_name(f".{final.stem}.partial-{os.getpid()}-{len(self._pending)}{final.suffix}")
        self._pending.append((tmp, final))
        return tmp

    def commit(self) -> None:
        try:
            for tmp, final in self._pending:
                os.replace(tmp, final)
        finally:
            self.discard()

    def discard(self) -> None:
        for tmp, _ in self._pending:
            tmp.unlink(missing_ok=True)
        self._pending = []

    def __enter__(self) -> "StagedOutputs":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
