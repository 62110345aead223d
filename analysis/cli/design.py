"""CLI subcommands ``signals`` (residue ranking, Table 2.2) and ``design`` (robust TISO SDC)."""
from __future__ import annotations

import json
import math

from analysis.cli.args import bounded_float, fraction, positive_int
from analysis.cli.common import add_case_args
from analysis.control.spec import DESIGN, ZETA_LOST_MAX
from analysis.studies.thesis import DESIGN_OPS
from cases.errors import BadInputError, NumericalFailure

__all__ = ["register"]


def _case(args):
    from analysis.cli.common import load_case_arg
    return load_case_arg(args)


def cmd_signals(args) -> int:
    from analysis.control.closed_loop import signal_from_name
    from analysis.smallsignal.signals import rank_signals, ranking_table
    from analysis.steady.operating_point import operating_point
    case = _case(args)
    op = operating_point(case, args.op)
    extra = [(signal_from_name(case, n), "extra", ()) for n in (args.extra or [])]
    from analysis.steady.devices import svc_input
    rk = rank_signals(op, args.mode_hz, input_name=svc_input(op, args.svc), extra=extra)
    if args.json:
        print(json.dumps({"mode": rk.mode.as_dict(), "controllability": [rk.controllability.real,
                          rk.controllability.imag], "notes": rk.notes,
                          "candidates": [c.as_dict() for c in rk.candidates]}))
        return 0
    for n in rk.notes:
        print(n)
    for line in ranking_table(rk, args.limit):
        print(line)
    for name in args.extra or []:
        c = rk.get(name)
        print(f"extra {name}: rank {rk.candidates.index(c) + 1}, R = {c.residue:.5f}, "
              f"|R| = {abs(c.residue):.5f}, |c phi| = {c.observability:.5f}")
    return 0


def cmd_design(args) -> int:
    try:
        return _cmd_design(args)
    except ArithmeticError as exc:
        # the design code's "unstable on the full model" / "target out of reach": a design that
        # failed its verification, reported with exit 3 (no file written), not as a traceback
        raise NumericalFailure(f"design: {exc}") from exc


def _cmd_design(args) -> int:
    from analysis.cli.paths import check_output_path
    from analysis.control.design import design_tiso, residue_tiso
    check_output_path(args.out, "--out", "file")
    case = _case(args)
    ops = _parse_ops(args.ops, "--ops")
    if args.method == "residue":
        r = residue_tiso(case, ops, remote=args.remote, local=args.local, out=args.out, svc=args.svc,
                         reason="residue-angle TISO requested with --method residue", mode_hz=args.mode_hz)
        print(f"residue-angle TISO SDC (not the LMI design): remote {r.signals[0]}, local {r.signals[1]}; "
              f"written to {args.out}")
        for v in r.verification:
            print(f"  {v['op_mw']:6g} {'lost' if v['remote_lost'] else 'ok':>7} "
                  f"{v['critical_damping'] * 100:7.2f}% @{v['critical_freq_hz']:5.3f} Hz, least inter-area "
                  f"{v['min_inter_area_damping'] * 100:.2f}%, least EM {v['min_em_damping'] * 100:.2f}%")
        return 0
    hold = _parse_ops(args.hold_ops, "--hold-ops") if args.hold_ops else []
    r = design_tiso(case, ops, args.zeta, remote=args.remote, local=args.local, out=args.out, svc=args.svc,
                    residue_fraction=args.residue_fraction, max_iter=args.max_iter, alpha=args.alpha,
                    zeta_lost=args.zeta_lost, mode_hz=args.mode_hz, refine=not args.no_refine,
                    hold_ops_mw=hold)
    if args.json:
        print(json.dumps({"signals": r.signals, "verification": r.verification, "reduction": r.reduction,
                          "timing": r.timing, "synthesis": {k: v for k, v in r.synthesis.items()
                                                            if k != "conventional"}}, default=str))
        return 0
    print(f"TISO SDC: remote {r.signals[0]} (delay), local {r.signals[1]}, controller order "
          f"{r.controller.order}; written to {args.out}")
    for v in r.reduction:
        print(f"  plant {v['op_mw']:g} MW: {v['full_order']} -> {v['reduced_order']} states, H-inf error "
              f"{v['hinf_error']:.3g}, peak error 0.1-2 Hz {v['band_error_0.1_2Hz']:.3g}")
    s = r.synthesis
    times = s["solve_times_s"]
    print(f"  synthesis: {s['n_solves']} LMI solves, {sum(times):.2f} s "
          f"(mean {sum(times) / max(len(times), 1):.3f} s), {s['iterations_region']} region + "
          f"{s['iterations_performance']} H-inf steps, gamma {s['gamma']:.4g}, stop: {s['stop_reason']}")
    ref = s.get("refinement")
    if s.get("lmi_error"):
        print(f"  LMI synthesis failed: {s['lmi_error']}")
    if ref:
        worst = min(ref["worst_margin"], key=lambda w: w["margin"])
        print(f"  refined on the full-order plants ({s['method']}): {ref['iterations']} iterations, "
              f"{ref['seconds']:.1f} s, penalty {ref['penalty_start']:.3g} -> {ref['penalty']:.3g}, targets "
              f"{'met' if ref['targets_met'] else 'not all met'} (worst margin {100 * worst['margin']:+.2f} points "
              f"at {worst['op_mw']:g} MW{', remote lost' if worst['remote_lost'] else ''}"
              f"{', hold point' if worst.get('hold') else ''})")
    o = s["order_reduction"]
    print(f"  controller order {o['synthesised_order']} -> {o['order']} (balanced truncation; tried "
          + (", ".join(f"{t['order']}: H-inf error {t['relative_error'] * 100:.1f} %, region margin "
                       f"{t['worst_region_margin']:+.3g}" for t in o["tried"]) or "none") + ")")
    print(f"  {'op MW':>6} {'remote':>7} {'critical mode':>18} {'min inter-area':>18} {'min EM mode':>18}")
    for v in r.verification:
        print(f"  {v['op_mw']:6g} {'lost' if v['remote_lost'] else 'ok':>7} "
              f"{v['critical_damping'] * 100:7.2f}% @{v['critical_freq_hz']:5.3f} Hz "
              f"{v['min_inter_area_damping'] * 100:7.2f}% @{v['min_inter_area_freq_hz']:5.3f} Hz "
              f"{v['min_em_damping'] * 100:7.2f}% @{v['min_em_freq_hz']:5.3f} Hz")
    for line in three_way_table(r.verification, s.get("sampled_verification", []),
                                s.get("nonlinear_verification", [])):
        print("  " + line)
    impl = s.get("implementation", {})
    if impl:
        print(f"  design model of the implementation: {1e3 * impl['ts']:g} ms frames, ZOH + "
              f"{impl['compute_frames']} frame(s) computation delay (Pade of {1e3 * impl['input_delay_s']:g} ms), "
              f"remote delay {impl['delay_s']:g} s as Pade order {impl['pade_order']} (phase error <= "
              f"{impl['pade_phase_error_deg']:.2g} deg up to {impl['pade_phase_error_band_hz']:g} Hz), roll-off "
              f"{impl['rolloff_hz']} Hz")
    print(f"  total {r.timing['total_s']:.1f} s (sampled + nonlinear checks "
          f"{r.timing.get('sampled_and_nonlinear_verification_s', 0):.1f} s)")
    return 0


def _parse_ops(text: str, option: str) -> list[float]:
    try:
        ops = [float(x) for x in text.split(",")]
    except ValueError:
        ops = []
    if not ops or not all(math.isfinite(x) and x > 0 for x in ops):
        raise BadInputError(f"{option} {text!r}: give MW per swept machine as positive numbers, "
                            f"e.g. {option} 1600,1700,1800")
    return ops


def three_way_table(cont: list[dict], sampled: list[dict], nonlinear: list[dict]) -> list[str]:
    """Critical-mode damping by the continuous model (b), the sampled loop (a) and the nonlinear
    co-simulation (c), with V_sup figures of (c), one row per op and remote state."""
    lines = [f"{'op MW':>6} {'remote':>7} {'(b) continuous':>15} {'(a) sampled':>12} {'|z| max':>8} "
             f"{'(c) identified':>15} {'noise gain l/r':>15} {'C: Vsup RMS':>12} {'at limit':>9}"]
    for k, v in enumerate(cont):
        a = sampled[k] if k < len(sampled) else {}
        c = nonlinear[k] if k < len(nonlinear) else {}
        ng = a.get("noise_gain", {})
        gains = "/".join(f"{g:.2f}" for g in list(ng.values())[::-1]) if ng else "-"
        lines.append(f"{v['op_mw']:6g} {'lost' if v['remote_lost'] else 'ok':>7} "
                     f"{v['critical_damping'] * 100:14.2f}% "
                     + (f"{a['critical_damping'] * 100:11.2f}% {a['max_abs_z']:8.5f} " if a else f"{'-':>12} {'-':>8} ")
                     + (f"{c['identified_damping'] * 100:14.2f}% " if c else f"{'-':>15} ")
                     + f"{gains:>15} "
                     + (f"{c['c_vsup_rms']:12.4f} {100 * c['c_at_limit']:8.1f}%" if c else ""))
    return lines


SVC_HELP = "label of the SVC controlled, e.g. SVC44 (default: the case's only FACTS device)"


def register(sub) -> None:
    sp = sub.add_parser("signals", help="rank stabilizing signals by modal residue (Table 2.2)")
    add_case_args(sp)
    sp.add_argument("--mode-hz", type=bounded_float(0.0, 50.0, unit="Hz"),
                    help="critical mode frequency (default: found automatically)")
    sp.add_argument("--limit", type=positive_int, default=8, help="remote rows shown")
    sp.add_argument("--svc", help=SVC_HELP)
    sp.add_argument("--extra", action="append", help="also rank this signal, e.g. th93+th110-th137-th140")
    sp.set_defaults(func=cmd_signals)
    sp = sub.add_parser("design", help="robust TISO SDC for the SVC by fixed-order LMI synthesis")
    add_case_args(sp)
    sp.add_argument("--ops", default=",".join(str(p) for p in DESIGN_OPS),
                    help="operating points, MW per swept machine (default: the thesis's design points)")
    sp.add_argument("--zeta", type=bounded_float(0.0, 0.9), default=DESIGN.zeta,
                    help="damping ratio sought for every design-plant mode with both signals")
    sp.add_argument("--max-iter", type=positive_int, default=DESIGN.max_iter,
                    help="H-inf (performance) steps of the LMI sequence")
    sp.add_argument("--alpha", type=bounded_float(0.0, 10.0, lo_open=False, unit="1/s"), default=DESIGN.alpha,
                    help="half-plane shift of the pole region: Re s <= -alpha (1/s)")
    sp.add_argument("--svc", help=SVC_HELP)
    sp.add_argument("--mode-hz", type=bounded_float(0.0, 50.0, unit="Hz"),
                    help="critical mode: the oscillatory mode nearest this frequency (default: the least-damped "
                         "inter-area mode of 0.2-0.35 Hz, the thesis's band; an imported grid's may lie elsewhere)")
    sp.add_argument("--remote", help="wide-area signal (default: best remote current)")
    sp.add_argument("--local", help="local signal (default: best local current)")
    sp.add_argument("--residue-fraction", type=fraction, default=DESIGN.residue_fraction,
                    help="plant reduction keeps in-band modes with residue >= this fraction of the largest")
    sp.add_argument("--zeta-lost", type=bounded_float(0.0, 0.9),
                    help=f"damping sought with the remote signal lost (default min(zeta, {ZETA_LOST_MAX:g}))")
    sp.add_argument("--method", choices=("lmi", "residue"), default="lmi",
                    help="lmi: fixed-order multi-plant LMI synthesis; residue: residue-angle lead-lags, verified")
    sp.add_argument("--hold-ops",
                    help="further operating points (MW) the full-model refinement keeps stable, e.g. 1900")
    sp.add_argument("--no-refine", action="store_true",
                    help="keep the LMI result as it is: no refinement on the full model when it misses its "
                         "targets there (nor when the LMI fails)")
    sp.add_argument("--out", default="ctrl.json", help="controller JSON")
    sp.set_defaults(func=cmd_design)
