"""Calibrate the ``ieee50-thesis`` case on the thesis's Table 2.1 and write it (issue 11).

    python docs/studies/calibrate_ieee50_thesis.py [--max-evals 60] [--bound NAME=LO,HI ...]
                                                   [--start NAME=V ...] [--dry-run] [--no-sensitivity]
                                                   [--keep-fit]

Takes ``ieee50`` with the modelling choices of :func:`cases.ieee50_thesis.modelling_case` and
fits the calibrated parameters of :data:`cases.ieee50_thesis.PARAMETERS` with
``scipy.optimize.least_squares`` to the 6 damping ratios (residual in points / 1.5) and the
6 frequencies (residual in Hz / 0.01) of Table 2.1, so a residual of magnitude <= 1 meets the
issue's goal.  The critical mode at each point is the thesis's by shape
(:func:`analysis.studies.thesis.thesis_mode`: G93, G110 against G137/G139/G140).  Prints every
evaluation, then the fitted values, which bounds bind and the residual per point; measures the sensitivity table of the
case README; then writes ``cases/ieee50_thesis_fit.toml`` and the case folder
``cases/ieee50-thesis`` (built from that file by the same builder as ``python -m
cases.convert ieee50-thesis``) into a temporary folder first and renames them into place:
nothing is written when the fit fails or a bound lies outside its documented range.

One evaluation = 6 operating points of ieee50 (about 4 s); never run two fits at once.
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.modal import modal_analysis
from analysis.steady.operating_point import dispatch_sweep, operating_point
from analysis.studies.thesis import THESIS_AREA_2, THESIS_TABLE_2_1, thesis_mode
from cases.catalog import load_case
from cases.convert import PLACEMENTS, build_ieee50, default_data_dir, write_placement
from cases.errors import FactsdseError
from cases.ieee50_thesis import (
    FIT_FILE,
    PARAMETERS,
    apply_fit,
    build_ieee50_thesis,
    check_bounds,
    fitted_values,
    modelling_case,
    read_fit,
)
from cases.store import write_case

OPS = tuple(sorted(THESIS_TABLE_2_1))
W_DAMPING = 1.5      # damping points per unit residual (the goal's tolerance)
W_FREQ = 0.01        # Hz per unit residual
FAILED = 10.0        # residual of a point whose mode cannot be found or whose power flow fails
NAME = "ieee50-thesis"


def critical_mode(case, op_mw, balance=None):
    """``(damping %, Hz, mode)`` of the thesis's critical mode of ``case`` at ``op_mw``."""
    c, _ = dispatch_sweep(case, op_mw)
    if balance is not None:
        c = balance(c, op_mw)
    m = thesis_mode(modal_analysis(linearize(operating_point(c))), area2=THESIS_AREA_2)
    return 100 * m.damping, m.freq_hz, m


def sweep_row(case, balance=None):
    """Per operating point ``(damping %, Hz)``, ``(nan, nan)`` where no mode is found."""
    out = []
    for op in OPS:
        try:
            z, f, _ = critical_mode(case, op, balance)
        except FactsdseError:
            z, f = math.nan, math.nan
        out.append((z, f))
    return out


def residuals(row):
    r = []
    for (z, f), op in zip(row, OPS):
        zt, ft = THESIS_TABLE_2_1[op]
        r += [(z - 100 * zt) / W_DAMPING if math.isfinite(z) else FAILED,
              (f - ft) / W_FREQ if math.isfinite(f) else FAILED]
    return np.array(r)


class _Budget(Exception):
    pass


def fit(base, ieee50, bounds, start, max_evals):
    names = [p.name for p in PARAMETERS]
    lo = np.array([bounds[n][0] for n in names])
    hi = np.array([bounds[n][1] for n in names])
    x0 = np.clip(np.array([start[n] for n in names]), lo, hi)
    best = {"cost": math.inf, "x": x0, "row": None}
    count = [0]

    def fun(x):
        if count[0] >= max_evals:
            raise _Budget
        count[0] += 1
        t = time.time()
        row = sweep_row(apply_fit(base, dict(zip(names, map(float, x))), ieee50))
        r = residuals(row)
        cost = 0.5 * float(r @ r)
        if cost < best["cost"]:
            best.update(cost=cost, x=x.copy(), row=row)
        print(f"  eval {count[0]:3d}  " + " ".join(f"{n}={v:.4g}" for n, v in zip(names, x))
              + f"  cost {cost:.4g}  ({time.time() - t:.1f} s)", flush=True)
        return r

    span = hi - lo
    message = "converged"
    try:
        res = least_squares(fun, x0, bounds=(lo, hi), x_scale=span, diff_step=0.01, max_nfev=max_evals,
                            method="trf")
        message = f"least_squares status {res.status}: {res.message}"
        if res.status < 0:
            raise RuntimeError(message)
    except _Budget:
        message = f"stopped at the evaluation budget ({max_evals}); best point kept"
    return names, best, count[0], message, lo, hi


def kept_fit(base, ieee50):
    """The committed fit (:data:`FIT_FILE`) re-measured, in the form :func:`fit` returns."""
    committed = read_fit()
    names = [p.name for p in PARAMETERS]
    entries = committed["parameters"]
    x = np.array([float(entries[n]["value"]) for n in names])
    lo = np.array([float(entries[n]["lower"]) for n in names])
    hi = np.array([float(entries[n]["upper"]) for n in names])
    row = sweep_row(apply_fit(base, dict(zip(names, map(float, x))), ieee50))
    r = residuals(row)
    info = committed["fit"]
    message = (info["message"].split(" (fitted values kept")[0]
               + f" (fitted values kept from {FIT_FILE.name}, re-measured)")
    return names, {"cost": 0.5 * float(r @ r), "x": x, "row": row}, info["evaluations"], message, lo, hi


def zip_loads(p_part):
    """Balance hook turning the bus loads into ``zip`` loads that draw the same power at the
    power-flow voltage: Q constant impedance, P constant ``p_part`` ("current" or "power")."""
    from analysis.steady.powerflow import solve_power_flow
    from cases.model import Table

    def convert(c, op):
        vm = np.abs(solve_power_flow(c).v)
        b = c.buses
        i = np.flatnonzero((b["p_load"] != 0) | (b["q_load"] != 0))
        cols = {"bus": b["number"][i].astype(int), "model": np.array(["zip"] * len(i)),
                "YQ": -b["q_load"][i] / vm[i] ** 2}
        if p_part == "current":
            cols["IP"] = b["p_load"][i] / vm[i]
        else:
            cols["PL"] = b["p_load"][i]
        zero = np.zeros(b.rows)
        return c.replace(loads=Table("loads", cols, f"zip loads (P constant {p_part})"),
                         buses=b.replace(p_load=zero, q_load=zero))
    return convert


def binding(x, lo, hi):
    span = hi - lo
    """Per parameter "lower"/"upper" when the value lies within 1 % of the range from that bound."""
    return ["lower" if v - a <= 1e-2 * s else "upper" if b - v <= 1e-2 * s else ""
            for v, a, b, s in zip(x, lo, hi, span)]


def sensitivity(ieee50, base, values, data_dir):
    """Rows of the README's sensitivity table: cumulative modelling choices, then alternatives."""
    sample = {p.name: p.start for p in PARAMETERS}
    no_fit = dict(sample, d_factor=1.0, KA=200.0, TB=10.0, TC=1.0, pss_gain=1.0, H_factor=1.0)
    abs_r = base.replace(branches=base.branches.replace(r=np.abs(base.branches["r"]), x=np.abs(base.branches["x"])))
    thesis = apply_fit(base, values, ieee50)
    scaled = {**dict(thesis.sweep), "rating_rule": "scale_mva_base", "max_loading": 1.0}
    pgen = ieee50.buses["p_gen"]
    pos = ieee50.bus_index()
    area2 = {b: float(pgen[pos[b]]) for b in (137, 139, 140)}

    def by_area2(c, op):
        extra = 2 * (op - 100 * pgen[pos[93]]) / c.base_mva
        p = c.buses["p_gen"].copy()
        tot = sum(area2.values())
        for b, w in area2.items():
            p[pos[b]] -= extra * w / tot
        return c.replace(buses=c.buses.replace(p_gen=p))

    esac4a = modelling_case(ieee50, data_dir).replace(branches=ieee50.branches, sweep=ieee50.sweep)
    rows = [
        ("ieee50 as shipped", ieee50, None),
        ("(1) ieee50 + signed r, x (case145.m)", ieee50.replace(branches=base.branches), None),
        ("(2) ieee50 + ESAC4A sample on all 7 exciters", esac4a, None),
        ("(3) ieee50 + MVA base of G93/G110 kept (889 MVA)", ieee50.replace(sweep=base.sweep), None),
        ("(1)+(2)+(3), d_o, H and PSS as data50m.m", apply_fit(base, no_fit, ieee50), None),
        ("(1)+(2)+(3), d_o = 0 on classical machines", apply_fit(base, dict(no_fit, d_factor=0.0), ieee50), None),
        ("**ieee50-thesis** (choices + fitted values)", thesis, None),
        ("ieee50-thesis with data50m.m's \\|r\\|, \\|x\\|", apply_fit(abs_r, values, ieee50), None),
        ("ieee50-thesis, MVA base of G93/G110 scaled with P (as ieee50)", thesis.replace(sweep=scaled), None),
        ("ieee50-thesis, sweep balanced by G137/G139/G140 (by P) instead of the slack", thesis, by_area2),
        ("ieee50-thesis, loads P constant current, Q constant impedance (zip)", thesis, zip_loads("current")),
        ("ieee50-thesis, loads P constant power, Q constant impedance (zip)", thesis, zip_loads("power")),
        ("ieee50-thesis without PSS", thesis.replace(
            stabilizers=thesis.stabilizers.select(np.zeros(thesis.stabilizers.rows, bool))), None),
        ("ieee50-thesis, H as data50m.m (H_factor = 1)", apply_fit(base, dict(values, H_factor=1.0), ieee50),
         None),
        ("ieee50-thesis, d_o = 0 (d_factor = 0)", apply_fit(base, dict(values, d_factor=0.0), ieee50), None),
    ]
    out = []
    for label, case, bal in rows:
        t = time.time()
        row = sweep_row(case, bal)
        cells = [f"{z:.2f} @ {f:.3f}" if math.isfinite(z) else "not found" for z, f in row]
        print(f"  | {label} | " + " | ".join(cells) + f" |  ({time.time() - t:.0f} s)", flush=True)
        out.append({"label": label, "cells": cells})
    return out


def _toml(fit_doc) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = ["# Written by python docs/studies/calibrate_ieee50_thesis.py -- do not edit by hand.",
             "# Read by python -m cases.convert ieee50-thesis (cases/ieee50_thesis.py).", ""]

    def table(prefix, d):
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict) and not
                   (isinstance(v, list) and v and isinstance(v[0], dict))}
        lines.append(f"[{prefix}]")
        lines.extend(f"{k} = {val(v)}" for k, v in scalars.items())
        lines.append("")
        for k, v in d.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}" if prefix else k, v)
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                for item in v:
                    lines.append(f"[[{prefix}.{k}]]")
                    lines.extend(f"{kk} = {val(vv)}" for kk, vv in item.items())
                    lines.append("")

    for key, sub in fit_doc.items():
        table(key, sub)
    return "\n".join(lines)


def write_outputs(fit_doc, data_dir, cases_dir, check_op=1800):
    """The fit file and the case folder, through a temporary folder renamed into place."""
    tmp = Path(tempfile.mkdtemp(prefix=".ieee50-thesis-", dir=cases_dir))
    try:
        fit_path = tmp / FIT_FILE.name
        fit_path.write_text(_toml(fit_doc))
        case, readme, title = build_ieee50_thesis(data_dir, fit_file=fit_path)
        folder = write_case(case, tmp / NAME, readme, title=title)
        write_placement(folder, *PLACEMENTS["ieee50"])
        z, f, _ = critical_mode(load_case(folder), check_op)
        want = fit_doc["points"][str(check_op)]
        if abs(z - want["damping_pct"]) > 1e-6 or abs(f - want["freq_hz"]) > 1e-9:
            raise RuntimeError(f"the written folder gives {z:.6f} % @ {f:.6f} Hz at {check_op} MW, the fit "
                               f"{want['damping_pct']:.6f} % @ {want['freq_hz']:.6f} Hz")
        target = cases_dir / NAME
        old = None
        if target.exists():
            old = tmp / "previous"
            os.replace(target, old)
        os.replace(folder, target)
        os.replace(fit_path, cases_dir / FIT_FILE.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def parse_pairs(items, n_values):
    out = {}
    for item in items or ():
        if "=" not in item:
            raise SystemExit(f"bad {item!r}: expected NAME=value" + (",value" if n_values == 2 else ""))
        name, text = item.split("=", 1)
        try:
            nums = [float(t) for t in text.split(",")]
        except ValueError:
            raise SystemExit(f"bad {item!r}: not numbers") from None
        if len(nums) != n_values:
            raise SystemExit(f"bad {item!r}: expected {n_values} number(s)")
        out[name] = tuple(nums) if n_values == 2 else nums[0]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-dir", type=Path, default=None)
    ap.add_argument("--cases-dir", type=Path, default=FIT_FILE.parent,
                    help="folder receiving ieee50_thesis_fit.toml and ieee50-thesis/ (default: cases/)")
    ap.add_argument("--max-evals", type=int, default=60, help="evaluations of the 6-point sweep (default 60)")
    ap.add_argument("--bound", action="append", help="NAME=LO,HI within the documented range")
    ap.add_argument("--start", action="append", help="NAME=VALUE start point")
    ap.add_argument("--dry-run", action="store_true", help="fit and print, write nothing")
    ap.add_argument("--keep-fit", action="store_true",
                    help="no new fit: re-measure the committed fitted values (points, sensitivity) and rewrite")
    ap.add_argument("--no-sensitivity", action="store_true", help="skip the sensitivity table (README keeps none)")
    args = ap.parse_args(argv)
    try:
        bounds = check_bounds(parse_pairs(args.bound, 2))
    except FactsdseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    start = {p.name: p.start for p in PARAMETERS}
    given = parse_pairs(args.start, 1)
    unknown = sorted(set(given) - set(start))
    if unknown:
        print(f"error: unknown parameter(s) {unknown} in --start; known: {list(start)}", file=sys.stderr)
        return 2
    start.update(given)
    data_dir = args.data_dir or default_data_dir()
    ieee50, _, _ = build_ieee50(data_dir)
    base = modelling_case(ieee50, data_dir)
    print(f"fitting {len(PARAMETERS)} parameters on Table 2.1 ({len(OPS)} points, <= {args.max_evals} evaluations)")
    for p in PARAMETERS:
        print(f"  {p.name:9s} in [{bounds[p.name][0]:g}, {bounds[p.name][1]:g}] {p.unit}  start {start[p.name]:g}"
              f"  ({p.meaning}; documented range [{p.lower:g}, {p.upper:g}]: {p.source})")
    try:
        if args.keep_fit:
            names, best, evals, message, lo, hi = kept_fit(base, ieee50)
        else:
            names, best, evals, message, lo, hi = fit(base, ieee50, bounds, start, args.max_evals)
    except Exception as exc:       # noqa: BLE001 - any failure of the fit: report it, write nothing
        print(f"error: the fit failed ({type(exc).__name__}: {exc}); nothing written", file=sys.stderr)
        return 1
    row = best["row"]
    if row is None or not all(math.isfinite(z) and math.isfinite(f) for z, f in row):
        print("error: the best point has operating points without the critical mode; nothing written",
              file=sys.stderr)
        return 1
    x = best["x"]
    binds = binding(x, lo, hi)
    print(f"\n{message}; {evals} evaluations; cost {best['cost']:.4g}")
    print("fitted values:")
    for n, v, b, a, c in zip(names, x, binds, lo, hi):
        print(f"  {n:9s} = {v:.5g}   bounds [{a:g}, {c:g}]" + (f"   ** binds at the {b} bound" if b else ""))
    print("per point (thesis vs fit; goal +/-1.5 points, +/-0.01 Hz):")
    points, met = {}, 0
    for (z, f), op in zip(row, OPS):
        zt, ft = 100 * THESIS_TABLE_2_1[op][0], THESIS_TABLE_2_1[op][1]
        ok = abs(z - zt) <= W_DAMPING and abs(f - ft) <= W_FREQ
        met += ok
        print(f"  2x{op}: thesis {zt:6.2f} % @ {ft:.3f} Hz   fit {z:6.2f} % @ {f:.3f} Hz   "
              f"d {z - zt:+5.2f} points, {f - ft:+.4f} Hz  {'ok' if ok else 'OUT'}")
        points[str(op)] = {"damping_pct": z, "freq_hz": f, "thesis_damping_pct": zt, "thesis_freq_hz": ft,
                           "within_goal": ok}
    goal = (f"The goal (+/-1.5 points, +/-0.01 Hz) is met at {met} of {len(OPS)} points."
            + ("" if met == len(OPS) else " The largest distances and the bounds that hold the fit are in the "
               "tables above."))
    print(goal)
    values = dict(zip(names, map(float, x)))
    doc = {"fit": {"written": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "message": message,
                   "evaluations": evals, "cost": best["cost"], "goal": goal,
                   "weights": f"damping residual / {W_DAMPING} points, frequency residual / {W_FREQ} Hz"},
           "parameters": {n: {"value": values[n], "lower": float(a), "upper": float(c), "binds": b}
                          for n, a, c, b in zip(names, lo, hi, binds)},
           "points": points}
    if not args.no_sensitivity:
        print("sensitivity (damping % @ Hz):")
        doc["sensitivity"] = {"ops": list(OPS), "rows": sensitivity(ieee50, base, values, data_dir)}
    if args.dry_run:
        print("dry run: nothing written")
        return 0
    if fitted_values(doc) != values:
        raise RuntimeError("the fit document does not hold the fitted values")
    try:
        target = write_outputs(doc, data_dir, args.cases_dir)
    except Exception as exc:       # noqa: BLE001 - report it; the temporary folder is removed
        print(f"error: writing the case failed ({type(exc).__name__}: {exc}); nothing written", file=sys.stderr)
        return 1
    print(f"wrote {args.cases_dir / FIT_FILE.name} and {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
