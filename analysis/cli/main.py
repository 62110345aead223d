"""Command line: ``factsdse pf|modes|... CASE``.

Each subcommand prints a table for people and, with ``--json``, one JSON object
for scripts.  Errors in the user's input are printed as one line naming the
file/field at fault, with exit status 2; numerical failures with status 3.
"""
from __future__ import annotations

import argparse
import logging
import sys
import time

from analysis.cli import demo, design, estimate, modes, pf, pmu_serve, simulate
from analysis.cli.common import one_blas_thread_unless_set
from cases.errors import BadInputError, NumericalFailure, user_path_error

__all__ = ["main", "build_parser", "run_command", "configure_logging", "COMMANDS"]

#: The command modules, in the order of ``factsdse --help``; each has ``register(subparsers)``.
COMMANDS = (pf, modes, simulate, estimate, pmu_serve, design, demo)

log = logging.getLogger("factsdse")


def build_parser() -> argparse.ArgumentParser:
    """The ``factsdse`` parser: every command module in :data:`COMMANDS` adds its subcommands."""
    p = argparse.ArgumentParser(prog="factsdse", description="wide-area damping control toolkit")
    sub = p.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        module.register(sub)
    return p


PACKAGE_LOGGERS = ("analysis", "optim", "modelgen", "cases", "factsdse")


class _ProgressFormatter(logging.Formatter):
    """``[  12.3 s] message`` for progress (INFO), ``WARNING name: message`` above it."""

    def __init__(self):
        super().__init__()
        self.t0 = time.perf_counter()

    def format(self, record):
        if record.levelno == logging.INFO:
            return f"[{time.perf_counter() - self.t0:6.1f} s] {record.getMessage()}"
        return f"{record.levelname} {record.name}: {record.getMessage()}" + (
            "\n" + self.formatException(record.exc_info) if record.exc_info else "")


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at the time of the record (pytest swaps it)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def configure_logging(verbose: bool = False, quiet: bool = False) -> None:
    """Progress on stderr: the package's INFO records (stage, LMI step k of N, run k of N),
    silenced by ``quiet`` (``--json``); ``verbose`` adds DEBUG.  Other libraries: warnings only."""
    handler = _StderrHandler()
    handler.setFormatter(_ProgressFormatter())
    root = logging.getLogger()
    for h in list(root.handlers):            # ours from an earlier main() call; others are kept
        if isinstance(h, _StderrHandler):
            root.removeHandler(h)
    root.addHandler(handler)
    root.setLevel(logging.WARNING)
    level = logging.DEBUG if verbose else (logging.WARNING if quiet else logging.INFO)
    for name in PACKAGE_LOGGERS:
        logging.getLogger(name).setLevel(level)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(verbose=getattr(args, "verbose", False), quiet=getattr(args, "json", False))
    # one BLAS thread unless OMP/OPENBLAS/MKL_NUM_THREADS is set: reproducible designs, and no
    # oversubscription by the Dask workers (analysis.cli.common.one_blas_thread_unless_set)
    with one_blas_thread_unless_set():
        return run_command(args)


def run_command(args) -> int:
    """Run ``args.func`` and map the error families of :mod:`cases.errors` to exit statuses.

    ``BadInputError`` (and an ``OSError`` on a path the user gave, or a missing third-party
    package) -> 2; ``NumericalFailure`` and ``optim.lmi.SynthesisError`` -> 3; ``MemoryError``
    -> 3 with what ran out.  Anything else (``TypeError``, ``KeyError``, ``AttributeError``...)
    is a programming error and propagates as a traceback.
    """
    try:
        return args.func(args)
    except BadInputError as exc:
        print(f"factsdse: error: {exc}", file=sys.stderr)
        return 2
    except NumericalFailure as exc:
        print(f"factsdse: numerical failure: {exc}", file=sys.stderr)
        return 3
    except RuntimeError as exc:
        # optim is a leaf package (it cannot import cases): its SynthesisError is a RuntimeError.
        # One was raised only if optim.lmi is loaded, so the check costs no import (cvxpy: ~1 s).
        lmi = sys.modules.get("optim.lmi")
        if lmi is None or not isinstance(exc, lmi.SynthesisError):
            raise
        print(f"factsdse: numerical failure: {exc}", file=sys.stderr)
        return 3
    except OSError as exc:                      # permission denied, is a folder, exists, ...
        msg = user_path_error(exc) if exc.filename is not None else (exc.strerror or str(exc))
        print(f"factsdse: error: {msg}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"factsdse: out of memory while running '{_command_name(args)}'; shorten the run "
              f"(--t-end), lower --sample-rate or use a smaller case", file=sys.stderr)
        return 3
    except ModuleNotFoundError as exc:
        top = (exc.name or "").split(".")[0]
        if not top or top in OWN_PACKAGES:
            raise                               # one of ours missing: a broken install or a bug
        print(f"factsdse: error: the Python package {top!r} is not installed (needed by "
              f"'{_command_name(args)}'): pip install {top}", file=sys.stderr)
        return 2


OWN_PACKAGES = ("analysis", "modelgen", "optim", "cases")


def _command_name(args) -> str:
    return " ".join(str(x) for x in (getattr(args, "command", None), getattr(args, "target", None)) if x)


if __name__ == "__main__":        # pragma: no cover
    sys.exit(main())
