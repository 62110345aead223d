"""Can a fixed filter quiet V_sup after a large fault on ieee50-thesis?  (issue 16, docs/design.md sec. 6)

    python docs/studies/thesis_vsup_filters.py [--variant NAME ...] [--scenario fault-bus7]
                                               [--zeta Z] [--zeta-lost Z] [--band-top HZ]
                                               [--band2 LO,HI,ZETA] [--no-limits]

Each variant puts one fixed block into the design plants and refines the order-4 TISO on the full
plants exactly as ``design_tiso`` does when its LMI fails (same start, targets, hold point), then
prints the continuous-time critical-mode damping at 2x1600/1700/1800/1900 MW (both signals and
remote lost), the least-damped inter-area mode, the controller's gain per input at 0.26/0.5/1/2 Hz,
and case B of the scenario in the co-simulation (V_sup RMS and frames at a limit from 10 s after
the fault), the frequencies that dominate V_sup there and each input's RMS there.  Variants:

``none``          the shipped structure (3 Hz roll-off and 3 s washout in front of V_sup);
``lowpass-vsup``  plus a 2nd-order 0.8 Hz low-pass on V_sup;
``notch-vsup``    plus a notch at 0.96 Hz (zeros at zeta 0.05, poles at zeta 0.5) on V_sup;
``lowpass-local`` plus a 1st-order 0.4 Hz low-pass on the local input only;
``butter4-vsup``  plus a 4th-order Butterworth low-pass at 0.45 Hz on V_sup (|K| at 1 Hz about a
                  tenth of the shipped one's).

Options change the refinement's targets: ``--zeta`` / ``--zeta-lost`` the critical band's damping
with both signals / remote lost (default: the demo's), ``--band-top`` the top of that band (Hz;
default the design's :data:`analysis.control.design.KEEP_HZ`), ``--band2 LO,HI,ZETA`` a second band
whose modes must reach ``ZETA`` (each plant enters the penalty once more with that target: the
question of issue 11 item 4, whether this SVC can lift the 0.9-1.0 Hz inter-area modes).
``--no-limits`` also runs case B with the V_sup limits at +/-10 pu.

About 1-2 min per variant.  The refinement is a local method, so it runs with one BLAS thread
(``optim.threads``), as in ``factsdse design`` (docs/validation.md section 2).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from analysis.control import design as D  # noqa: E402
from analysis.control.closed_loop import hold_and_compute_delay, save_controller  # noqa: E402
from analysis.control.conventional_sdc import tune_conventional_sdc  # noqa: E402
from analysis.control.spec import DESIGN  # noqa: E402
from analysis.dynamics.events import load_scenario  # noqa: E402
from analysis.studies.case_studies import run_task  # noqa: E402
from analysis.studies.thesis import DESIGN_OPS, DESIGN_ZETA, HOLD_OPS  # noqa: E402
from cases.catalog import load_case  # noqa: E402
from optim.controller import Controller  # noqa: E402
from optim.plant import Plant, append, frequency_response, lowpass, series, static_gain, washout  # noqa: E402
from optim.refine import ModeTargets, pad_controller, refine_controller  # noqa: E402

CASE = "ieee50-thesis"
VARIANTS = ("none", "lowpass-vsup", "notch-vsup", "lowpass-local", "butter4-vsup")


def notch(f_hz: float, zeta_zero: float = 0.05, zeta_pole: float = 0.5) -> Plant:
    """(s^2 + 2 zeta_zero w s + w^2) / (s^2 + 2 zeta_pole w s + w^2), unit gain away from ``f_hz``."""
    w = 2 * math.pi * f_hz
    A = np.array([[0.0, 1.0], [-w * w, -2 * zeta_pole * w]])
    return Plant(A, np.array([[0.0], [1.0]]), np.array([[0.0, 2 * (zeta_zero - zeta_pole) * w]]), [[1.0]],
                 ["in"], ["out"], ["notch0", "notch1"])


def butterworth(f_hz: float, order: int) -> Plant:
    """Butterworth low-pass of even ``order`` (unit DC gain), cascaded second-order sections."""
    w = 2 * math.pi * f_hz
    out = None
    for k in range(order // 2):
        z = math.sin(math.pi * (2 * k + 1) / (2 * order))
        sec = Plant(np.array([[0.0, 1.0], [-w * w, -2 * z * w]]), np.array([[0.0], [w * w]]),
                    np.array([[1.0, 0.0]]), [[0.0]], ["in"], ["out"], [f"bw{k}a", f"bw{k}b"])
        out = sec if out is None else series(out, sec)
    return out


def _window_spectrum(t, x, t0):
    """The three strongest frequencies (Hz) of ``x`` over ``t >= t0`` (mean removed, Hann window)."""
    m = t >= t0
    xs = x[m] - x[m].mean()
    f = np.fft.rfftfreq(xs.size, t[1] - t[0])
    X = np.abs(np.fft.rfft(xs * np.hanning(xs.size)))
    return [round(float(f[i]), 2) for i in np.argsort(X)[::-1][:3]], float(np.sqrt(np.mean(xs ** 2)))


def _rename(P: Plant, inputs, outputs) -> Plant:
    return Plant(P.A, P.B, P.C, P.D, list(inputs), list(outputs), P.state_names)


def run_variant(name: str, scenario: str, out_dir: Path, zeta: float = DESIGN_ZETA,
                zeta_lost: float | None = None, band_top: float | None = None, band2=None,
                no_limits: bool = False) -> None:
    case = load_case(CASE)
    ops, hold = tuple(DESIGN_OPS), tuple(HOLD_OPS)
    op_mid, remote, local, sdc, _ = D._signals_and_local_sdc(case, ops, None, None, DESIGN.sdc_zeta, DESIGN.Tw)
    rsdc, _ = tune_conventional_sdc(op_mid, DESIGN.remote_zeta, signal=remote, Tw=DESIGN.Tw, svc=sdc.svc,
                                    accept_best=True)
    K0 = D.initial_tiso(sdc, remote, rsdc)
    wash = series(lowpass(DESIGN.rolloff_hz), washout(DESIGN.Tw))
    if name == "lowpass-vsup":
        wash = series(lowpass(0.8, 2), wash)
    elif name == "butter4-vsup":
        wash = series(butterworth(0.45, 4), wash)
    elif name == "notch-vsup":
        wash = series(notch(0.96), wash)
    in_filter = None
    if name == "lowpass-local":
        lp = lowpass(0.4, 1)
        in_filter = append(static_gain(1.0, ["r"], ["r"]), _rename(lp, ["l"], ["l"]))
    idl = hold_and_compute_delay(DESIGN.loop.ts, DESIGN.loop.compute_frames)
    vsup = f"{sdc.svc}.Vsup"
    plants = D.full_design_plants(case, ops + hold, (remote, local), remote, wash, delay_s=DESIGN.loop.delay_s,
                                  pade_order=DESIGN.loop.pade_order, input_delay_s=idl, input_name=vsup)
    if in_filter is not None:
        plants = [(mw, lost, series(P, _rename(in_filter, P.output_names, P.output_names)))
                  for mw, lost, P in plants]
    zeta_lost = DESIGN.zeta_lost_target(zeta) if zeta_lost is None else zeta_lost
    band = (min(D.REFINE_BAND_LOW_HZ, D.keep_band(None)[0]), band_top or D.keep_band(None)[1])
    targets = [ModeTargets(0.03 if mw in hold else zeta_lost if lost else zeta, band, harm=D.REFINE_HARM)
               for mw, lost, _ in plants]
    systems = [P for _, _, P in plants]
    if band2 is not None:
        lo, hi, z2 = band2
        targets += [ModeTargets(z2, (lo, hi), harm=D.REFINE_HARM) for _ in plants]
        systems += systems
    print(f"\n-- {name}: critical band {band[0]:g}-{band[1]:g} Hz at zeta {zeta:g} (remote lost {zeta_lost:g}, "
          f"held points 0.03)" + (f"; second band {band2[0]:g}-{band2[1]:g} Hz at {band2[2]:g}" if band2 else ""),
          flush=True)
    t0 = time.perf_counter()
    r = refine_controller(systems, pad_controller(K0, 4), targets)
    names = dict(inputs=[remote, local], outputs=[vsup])
    total = D._with_washout(r.controller, wash, names, f"thesis_vsup_filters: {name}")
    if in_filter is not None:
        c = Controller.from_plant(series(_rename(in_filter, [remote, local], ["a", "b"]),
                                         _rename(total.as_plant(), ["a", "b"], [vsup])))
        total = Controller(c.A, c.B, c.C, c.D, [remote, local], [vsup], total.notes)
    print(f"\n== {name}: refinement {r.iterations} iterations, {time.perf_counter() - t0:.1f} s, "
          f"worst margin {100 * min(r.worst):+.2f} points ({r.message})", flush=True)
    ver = D.verify_controller(case, ops + hold, total, remote, DESIGN.loop.delay_s, DESIGN.loop.pade_order, idl)
    for lost in (False, True):
        rows = [v for v in ver if v["remote_lost"] == lost]
        print(f"  critical mode, {'remote lost ' if lost else 'both signals'}: "
              + " / ".join(f"{100 * v['critical_damping']:.2f}" for v in rows) + " %  (2x"
              + "/".join(str(v["op_mw"]) for v in rows) + " MW); least inter-area "
              + ", ".join(f"{100 * v['min_inter_area_damping']:.2f} % @ {v['min_inter_area_freq_hz']:.2f} Hz"
                          for v in rows), flush=True)
    f = [0.26, 0.5, 1.0, 2.0]
    h = np.abs(frequency_response(total.as_plant(), f))
    print(f"  |K| at {f} Hz: {remote} {np.round(h[:, 0, 0], 3).tolist()}, {local} "
          f"{np.round(h[:, 0, 1], 3).tolist()}")
    path = out_dir / f"tiso_{name}.json"
    save_controller(total, path, remote_inputs=[remote], delay_s=DESIGN.loop.delay_s,
                    pade_order=DESIGN.loop.pade_order, svc=sdc.svc,
                    extra={"sample_s": DESIGN.loop.ts, "compute_delay_frames": DESIGN.loop.compute_frames})
    sc = load_scenario(scenario)
    t_after = max(a.t for e in sc.events for a in e.actions()) + 10.0     # the "after" window of run_task
    runs = [(None, "limited +/-0.1 pu")]
    if no_limits:
        runs.append(((-10.0, 10.0), "limits at +/-10 pu"))
    for limits in runs:
        task = {"scenario": scenario, "kind": "B", "case": CASE, "controller": str(path), "noise": 0.001,
                "seed": 0, "fast_estimator": True}
        if limits[0] is not None:
            task["vsup_limits"] = limits[0]
        row, run = run_task(task, keep_run=True)
        t = np.asarray(run.t)
        peaks, _ = _window_spectrum(t, np.asarray(run.signals["Vsup"]), t_after)
        inputs = ", ".join(f"{k}: {_window_spectrum(t, np.asarray(run.signals[k + '.used']), t_after)[1]:.3f} pu"
                           for k in (remote, local))
        print(f"  {scenario} case B, {limits[1]}: identified damping {100 * row['damping']:.2f} %, V_sup from "
              f"10 s after the fault: RMS {row['vsup_rms_after']:.4f} pu, at a limit "
              f"{100 * row['vsup_at_limit_after']:.1f} % (issue 16: <= 0.005 pu, < 1 %); strongest at "
              f"{peaks} Hz; input RMS there {inputs}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", choices=VARIANTS, help="default: all")
    ap.add_argument("--scenario", default="fault-bus7")
    ap.add_argument("--zeta", type=float, default=DESIGN_ZETA)
    ap.add_argument("--zeta-lost", type=float, default=None)
    ap.add_argument("--band-top", type=float, default=None)
    ap.add_argument("--band2", default=None, help="LO,HI,ZETA")
    ap.add_argument("--no-limits", action="store_true")
    a = ap.parse_args(argv)
    band2 = None
    if a.band2:
        try:
            band2 = tuple(float(v) for v in a.band2.split(","))
            if len(band2) != 3:
                raise ValueError("give LO,HI,ZETA")
            ModeTargets(band2[2], band2[:2])          # refuses a band that is none, a zeta outside (0, 1)
        except ValueError as exc:
            ap.error(f"--band2 {a.band2!r}: {exc}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in a.variant or VARIANTS:
            run_variant(name, a.scenario, Path(tmp), a.zeta, a.zeta_lost, a.band_top, band2, a.no_limits)
    return 0


if __name__ == "__main__":
    sys.exit(main())
