"""What every command shares: the case and ``--op`` arguments, loading the case, the operating point."""
from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path

from analysis.cli.args import positive_float
from cases.errors import BadInputError
from cases.files import read_user_text
from modelgen.device import LIMIT_POLICIES

__all__ = ["DEFAULT_CASE", "add_case_args", "load_case_arg", "check_op", "op_from_args", "limit_kwargs",
           "THREAD_VARIABLES", "one_blas_thread_unless_set"]

log = logging.getLogger("factsdse")


DEFAULT_CASE = "ieee50"


def add_case_args(sp, op: bool = True, case_default: str | None = DEFAULT_CASE,
                  case_help: str = f"built-in case name or case folder (default {DEFAULT_CASE})",
                  limits: bool = False) -> None:
    """The positional CASE, ``--data``, ``--json``, ``-v`` and (``op=True``) ``--op`` of a command.

    ``case_default=None`` leaves ``args.case`` None when no case is typed, for a command that
    takes its case from elsewhere (``simulate``: the scenario's).  ``limits=True`` adds
    ``--on-limit-violation`` for a command whose operating point comes from :func:`op_from_args`."""
    sp.add_argument("case", nargs="?", default=case_default, help=case_help)
    sp.add_argument("--data", help="run on a PST or MATPOWER .m file instead of a built-in case")
    sp.add_argument("--raw", help="run on a PSS/E RAW file (power flow) instead of a built-in case")
    sp.add_argument("--dyr", help="with --raw: its PSS/E DYR file (machines, exciters, governors, stabilizers)")
    sp.add_argument("--on-unsupported", choices=("error", "skip"), default="error",
                    help="with --raw: PSS/E content that cannot be converted stops the run (default) or is "
                         "left out (listed by type and count)")
    sp.add_argument("--loads", choices=("bus", "zip"), default="bus",
                    help="with --raw: loads as the bus table's constant impedance (default, as ANDES) or as ZIP "
                         "devices with their P, I, Z parts (constant power down to 0.7 pu)")
    sp.add_argument("--overlay", help="with --raw: TOML overlay adding what PSS/E lacks (SVCs, a sweep; "
                                      "cases/psse/overlay.py)")
    sp.add_argument("--substitute", metavar="OLD=NEW[,...]",
                    help="with --dyr: read every DYR record of model OLD as model NEW, from the documented pairs "
                         "GENSAL=GENROU and GGOV1=TGOV1 (cases/psse/substitute.py; each record noted)")
    sp.add_argument("--json", action="store_true", help="print one JSON object")
    sp.add_argument("-v", "--verbose", action="store_true")
    if op:
        sp.add_argument("--op", type=positive_float,
                        help="operating point: swept machines at OP MW each (ieee50: G93, G110)")
    if limits:
        sp.add_argument("--on-limit-violation", choices=LIMIT_POLICIES, default="error",
                        help="a device limit the power-flow point violates (exciter V_R, governor valve or gate) "
                             "stops the run naming the device (default), or is widened to the initial value "
                             "(widen: every widened limit listed, as ANDES's limiter adjustment)")


def load_case_arg(args):
    """The case named by ``args.case``, or read from ``--data`` (a PST or MATPOWER ``.m`` file), or
    converted from ``--raw`` (and ``--dyr``) PSS/E files (:mod:`cases.psse.convert`)."""
    from cases.catalog import load_case
    if getattr(args, "raw", None):
        return _psse_case(args)
    if getattr(args, "dyr", None):
        raise BadInputError("--dyr needs --raw (the power-flow file the dynamic data belong to)")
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


def _psse_case(args):
    """The case converted from ``--raw``/``--dyr``; the conversion's report is logged."""
    from cases.psse.convert import DyrTarget, convert_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    from modelgen.devices import REGISTRY
    if getattr(args, "data", None):
        raise BadInputError("give either --data or --raw, not both")
    targets = {k: DyrTarget(v["table"], v["model"], v["columns"]) for k, v in REGISTRY.dyr_targets().items()}
    from cases.psse.substitute import parse_substitutions
    subs = parse_substitutions(getattr(args, "substitute", None))
    if subs and not args.dyr:
        raise BadInputError("--substitute needs --dyr (it renames DYR models)")
    conv = convert_psse(read_raw(args.raw), read_dyr(args.dyr) if args.dyr else None,
                        on_unsupported=args.on_unsupported, targets=targets,
                        loads=getattr(args, "loads", "bus"), substitute=subs)
    (log.warning if conv.unsupported else log.info)("%s: %s", args.raw, conv.summary())
    if conv.notes:
        log.info("%s: %d conversion note(s) (substitutions, dropped stabilizers, PV buses without a "
                 "generator; -v lists them)", args.raw, len(conv.notes))
    for note in conv.notes:
        log.debug("%s", note)
    if getattr(args, "overlay", None):
        from cases.psse.overlay import apply_overlay, read_overlay
        return apply_overlay(conv.case, read_overlay(args.overlay), args.overlay)[0]
    return conv.case


def check_op(args, case):
    """``--op`` checked against the case (sweep present, feasible range) before any work."""
    from analysis.steady.operating_point import check_op_mw
    op_mw = getattr(args, "op", None)
    if op_mw is None:
        return None
    if not case.sweep:
        raise BadInputError(f"--op applies only to cases with an operating-point sweep; {case.name} has none")
    return check_op_mw(case, op_mw, "--op")


def limit_kwargs(args, **kw) -> dict:
    """``kw`` for :func:`analysis.steady.operating_point.operating_point` with the command's
    ``--on-limit-violation`` (added by ``add_case_args(..., limits=True)``) in its
    ``system_kwargs``; unchanged when the option is absent or ``error``."""
    policy = getattr(args, "on_limit_violation", "error")
    if policy != "error":
        kw["system_kwargs"] = {**(kw.get("system_kwargs") or {}), "on_limit_violation": policy}
    return kw


def op_from_args(args, case, **kw):
    """The operating point of ``case`` at ``--op`` (checked first), ``--all-classical`` and
    ``--on-limit-violation`` honoured."""
    from analysis.steady.operating_point import operating_point
    op_mw = check_op(args, case)
    return operating_point(case, op_mw, all_classical=getattr(args, "all_classical", False),
                           **limit_kwargs(args, **kw))


#: The environment variables by which a user chooses the BLAS/OpenMP thread count.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def one_blas_thread_unless_set():
    """One BLAS thread for this process and the processes it starts, unless the user chose.

    Every ``factsdse`` command runs inside it: the designs' nonconvex steps then reach the same
    optimum whatever the machine's thread count (:mod:`optim.threads`), and nothing
    oversubscribes the cores. A multi-threaded OpenBLAS under contention made a 290 x 290
    Cholesky 200 times slower (docs/estimation.md), and two Dask workers with two BLAS threads
    each oversubscribe a 2-core machine.

    When none of :data:`THREAD_VARIABLES` is set, sets each to ``"1"`` (read by worker processes
    when they load their BLAS) and limits this process's BLAS pools to one thread; both are undone
    on exit.  When any is set, changes nothing.

    Yields
    ------
    bool
        True when the limit was applied, False when the user's setting was kept.
    """
    if any(v in os.environ for v in THREAD_VARIABLES):
        yield False
        return
    os.environ.update({v: "1" for v in THREAD_VARIABLES})
    try:
        from threadpoolctl import threadpool_limits
        with threadpool_limits(limits=1, user_api="blas"):
            yield True
    finally:
        for v in THREAD_VARIABLES:
            os.environ.pop(v, None)
