"""Command line: ``factsdse pf|modes|... CASE``.

Each subcommand prints a table for people and, with ``--json``, one JSON object
for scripts.  Errors in the user's input are printed as one line naming the
file/field at fault, with exit status 2; numerical failures with status 3.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time

import numpy as np

from analysis.cli_args import positive_float, positive_int
from cases.errors import BadInputError, NumericalFailure, user_path_error
from cases.files import read_user_text

__all__ = ["main"]

log = logging.getLogger("factsdse")


def _load(args):
    from pathlib import Path

    from cases.catalog import load_case
    data = getattr(args, "data", None)
    if not data:
        return load_case(args.case)
    path = Path(data)
    if path.suffix == ".m" and path.is_file() and "mpc.bus" not in read_user_text(path, "--data file"):
        # a PST file: exciters of other types than the simple one carry no AC4A data;
        # use the documented IEEE 421.5 / ESAC4A sample values for them, and say so
        from cases.convert import IEEE50_AC4A_FALLBACK
        from cases.pst import read_pst
        log.warning("%s: PST exciters without AC4A data get the IEEE 421.5 ESAC4A sample values", path)
        return read_pst(path, ac4a_fallback=IEEE50_AC4A_FALLBACK)
    return load_case(path)


def check_op(args, case):
    """``--op`` checked against the case (sweep present, feasible range) before any work."""
    from analysis.operating_point import check_op_mw
    op_mw = getattr(args, "op", None)
    if op_mw is None:
        return None
    if not case.sweep:
        raise BadInputError(f"--op applies only to cases with an operating-point sweep; {case.name} has none")
    return check_op_mw(case, op_mw, "--op")


def _op(args, case, **kw):
    from analysis.operating_point import operating_point
    op_mw = check_op(args, case)
    return operating_point(case, op_mw, all_classical=getattr(args, "all_classical", False), **kw)


def frequency_band(text: str) -> tuple[float, float]:
    """``F1,F2`` in Hz with 0 <= F1 < F2 (argparse type of ``--band``)."""
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected F1,F2 in Hz, e.g. 0.1,2") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise argparse.ArgumentTypeError(f"{text!r}: need finite 0 <= F1 < F2 Hz")
    return lo, hi


# --------------------------------------------------------------------------- pf
def cmd_pf(args) -> int:
    from analysis.powerflow import solve_power_flow
    from analysis.operating_point import dispatch_sweep
    case = _load(args)
    if check_op(args, case) is not None:
        case, _ = dispatch_sweep(case, args.op)
    t = time.perf_counter()
    pf = solve_power_flow(case)
    wall = time.perf_counter() - t
    b = case.buses
    if args.json:
        print(json.dumps({"case": case.name, "iterations": pf.iterations, "max_mismatch": pf.max_mismatch,
                          "wall_s": wall,
                          "buses": [{"bus": int(n), "v": float(abs(v)), "angle_deg": float(np.degrees(np.angle(v))),
                                     "p_gen": float(s.real), "q_gen": float(s.imag)}
                                    for n, v, s in zip(b["number"], pf.v, pf.s_gen)]}))
        return 0
    print(f"{case.name}: Newton-Raphson converged in {pf.iterations} iterations, "
          f"max mismatch {pf.max_mismatch:.2e} pu ({wall * 1e3:.1f} ms)")
    print(f"{'bus':>5} {'|V| pu':>8} {'angle deg':>10} {'P gen pu':>9} {'Q gen pu':>9}")
    for n, v, s, k in zip(b["number"], pf.v, pf.s_gen, b["kind"]):
        if args.all_buses or k != 3:
            print(f"{int(n):5d} {abs(v):8.4f} {np.degrees(np.angle(v)):10.3f} {s.real:9.3f} {s.imag:9.3f}")
    return 0


# ------------------------------------------------------------------------ modes
def mode_table(res, limit: int = 12, electromechanical_only: bool = True) -> list[str]:
    modes = res.electromechanical() if electromechanical_only else res.modes
    lines = [f"{'zeta @ f':>18}  {'eigenvalue':>22}  {'kind':10}  top participating machines (share)"]
    for m in modes[:limit]:
        top = ", ".join(f"{k}({v:.2f})" for k, v in list(m.participation.items())[:4])
        lam = m.eigenvalue
        lines.append(f"{m.damping * 100:7.2f}% @ {m.freq_hz:5.3f} Hz  {lam.real:9.4f} {lam.imag:+9.4f}j  "
                     f"{m.kind:10}  {top}")
    return lines


def modes_json(case, op, res, extra=None) -> dict:
    out = {"case": case.name, "op_mw": getattr(op, "op_mw", None), "n_states": len(res.state_names),
           "unstable_real_eigenvalues": [float(l.real) for l in res.eigenvalues
                                         if abs(l.imag) <= 1e-9 and l.real > 1e-6],
           "residual_f": op.f_norm, "residual_g": op.g_norm,
           "modes": [m.as_dict() for m in res.modes]}
    if extra:
        out.update(extra)
    return out


def cmd_modes(args) -> int:
    from analysis.linearize import linearize
    from analysis.modal import modal_analysis
    case = _load(args)
    t = time.perf_counter()
    op = _op(args, case)
    op.op_mw = args.op
    controller = getattr(args, "controller", None)
    if controller:
        from analysis.closed_loop import closed_loop_linear
        lin = closed_loop_linear(op, controller, remote_lost=args.remote_lost)
    elif args.band:
        from analysis.modal import band_modal_analysis
        lo, hi = args.band
        jz, _ = op.system.jacobian(op.z0, op.u0)
        res = band_modal_analysis(jz, op.system.mass, op.system.z_names, (lo, hi), label=case.name)
        lin = None
    else:
        lin = linearize(op)
    if lin is not None:
        res = modal_analysis(lin)
    wall = time.perf_counter() - t
    if args.json:
        print(json.dumps(modes_json(case, op, res, {"wall_s": wall})))
        return 0
    head = f"{case.name}" + (f" at 2x{args.op:g} MW" if args.op is not None else "")
    head += " (all machines classical)" if args.all_classical else ""
    print(f"{head}: {len(res.state_names)} states, ||f|| = {op.f_norm:.1e}, ||g|| = {op.g_norm:.1e}")
    unstable_real = sorted(l.real for l in res.eigenvalues if abs(l.imag) <= 1e-9 and l.real > 1e-6)
    if unstable_real:
        print(f"  UNSTABLE: {len(unstable_real)} real eigenvalue(s) in the right half-plane, "
              f"largest {unstable_real[-1]:.4g} 1/s")
    for note in op.notes:
        print(f"  note: {note}")
    try:
        crit = res.critical("inter-area")
        print(f"least-damped inter-area mode: {crit.damping * 100:.2f}% @ {crit.freq_hz:.3f} Hz, "
              f"{', '.join(crit.groups[0][:5])} vs {', '.join(crit.groups[1][:5])}")
    except ValueError:
        print("no inter-area mode found")
    if controller:
        from analysis.closed_loop import load_controller
        from analysis.closed_loop import input_delay_of
        from analysis.design import closed_loop_critical
        from analysis.signals import find_critical_mode, mode_mac
        K, meta = load_controller(controller)
        try:
            open_crit = find_critical_mode(modal_analysis(linearize(op)))
            m = closed_loop_critical(op, K, meta.get("remote_inputs", []), args.remote_lost, res, open_crit,
                                     meta.get("delay_s", 0.1), meta.get("pade_order", 2),
                                input_delay_s=input_delay_of(meta))
            print(f"critical mode (open loop {open_crit.damping * 100:.2f}% @ {open_crit.freq_hz:.3f} Hz, "
                  f"followed along the root locus): {m.damping * 100:.2f}% @ {m.freq_hz:.3f} Hz, "
                  f"shape MAC {mode_mac(open_crit, m):.2f}")
        except (ValueError, ArithmeticError) as exc:
            print(f"critical mode not followed: {exc}")
    print("least-damped electromechanical modes:")
    for line in mode_table(res, args.limit):
        print("  " + line)
    print(f"({len(res.modes)} oscillatory modes in all; --json lists every one; {wall:.2f} s)")
    return 0


# ------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="factsdse", description="wide-area damping control toolkit")
    sub = p.add_subparsers(dest="command", required=True)

    def case_args(sp, op=True):
        sp.add_argument("case", nargs="?", default="ieee50", help="built-in case name or case folder (default ieee50)")
        sp.add_argument("--data", help="run on a PST or MATPOWER .m file instead of a built-in case")
        sp.add_argument("--json", action="store_true", help="print one JSON object")
        sp.add_argument("-v", "--verbose", action="store_true")
        if op:
            sp.add_argument("--op", type=positive_float,
                            help="operating point: swept machines at OP MW each (ieee50: G93, G110)")

    sp = sub.add_parser("pf", help="power flow")
    case_args(sp)
    sp.add_argument("--all-buses", action="store_true", help="list PQ buses too")
    sp.add_argument("--all-classical", action="store_true", help=argparse.SUPPRESS)
    sp.set_defaults(func=cmd_pf)

    sp = sub.add_parser("modes", help="small-signal modes (SSAT-like table)")
    case_args(sp)
    sp.add_argument("--all-classical", action="store_true",
                    help="every machine classical (x'd, H, D of the data), no exciters/PSS/SVC")
    sp.add_argument("--limit", type=positive_int, default=12, help="rows of the table")
    sp.add_argument("--controller", help="closed loop with this controller JSON")
    sp.add_argument("--remote-lost", action="store_true", help="with --controller: remote signal lost")
    sp.add_argument("--band", metavar="F1,F2", type=frequency_band,
                    help="sparse shift-invert in the band F1-F2 Hz instead of all eigenvalues (large systems)")
    sp.set_defaults(func=cmd_modes)

    for extra in _extra_commands():
        extra(sub, case_args)
    return p


def _extra_commands():
    """Subcommands contributed by later stages (simulate, estimate, design, demo...)."""
    out = []
    for modname in ("analysis.cli_simulate", "analysis.cli_estimate", "analysis.cli_design", "analysis.cli_demo"):
        try:
            mod = __import__(modname, fromlist=["register"])
        except ModuleNotFoundError as exc:
            if exc.name != modname:             # the module exists but an import inside it fails
                raise
            continue
        out.append(mod.register)
    return out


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
