"""The estimator on an IEEE C37.118.2 stream: 34 PMUs of the thesis placement on ieee50, 100 frames/s.

Two measurements, each over ``--runs`` runs (medians of the runs are printed):

* **per snapshot** (in one process, no network): decode the 34 data frames of a snapshot
  (CRC, size, configuration checks), align them, and take one exact EKF step (generated C
  estimator when a compiler is present, else Python); median and 99th percentile over the
  frames of a run.  Target: <= 5 ms median, <= 10 ms p99 (C).
* **loopback** at ``--speeds`` times real time (default 10): a publisher process sends one TCP
  stream per PMU to 127.0.0.1, this process receives, aligns and runs the estimator in its
  worker thread.  Printed: frames sent, frames the receiver lost (rejected, late, or never in a
  snapshot), snapshots complete, snapshots the estimator skipped because its queue was full
  (the exact step is slower than 1 ms: at 10x it cannot keep up and steps over them by
  prediction), RSS of this process at the start and the end of the run.
  Default ``--seconds 30`` of stream per run; ``--minutes 10`` gives the full 60 000 snapshots.

The frames are a steady state (power flow of the stored case) with white noise sigma = 0.001,
repeated; P0 = Q = R = sigma^2 I, alpha = 0.8, beta = 0.1 (Section 3.4).  OpenBLAS is held to
one thread (a shared machine; set before numpy is imported); the load average is printed.

Run: ``python benchmarks/bench_stream.py [--runs 3] [--seconds 30 | --minutes 10] [--speeds 1,10]``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import multiprocessing as mp  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from analysis.estimation.c37118 import PmuData, Stat, TimeTag, encode_config, encode_data  # noqa: E402
from analysis.estimation.codegen import EstimatorConfig, find_compiler  # noqa: E402
from analysis.estimation.pmu import MeasurementModel, case_placement, state_from_voltages, synthesize_measurements  # noqa: E402
from analysis.estimation.stream import Aligner, Ingest, Publisher, Receiver, StreamLayout  # noqa: E402
from analysis.estimation.stream_estimator import EstimatorThread, StreamEstimator, build_c_library  # noqa: E402
from analysis.steady.powerflow import solve_power_flow  # noqa: E402
from cases.catalog import load_case  # noqa: E402

SIGMA = 1e-3
T0 = 1_700_000_000.0


def rss_mb() -> float:
    """Resident set size of this process (MB) from /proc/self/status."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def encoded_frames(layout, z, n):
    """Bytes of the data frames of snapshots 0..n-1, one list of per-PMU frames per snapshot."""
    cfgs = layout.configs()
    out = []
    for k in range(n):
        zk = z[k % len(z)]
        out.append([encode_data(c, TimeTag.at(T0 + k / layout.rate, c.time_base),
                                [PmuData(Stat(), layout.phasors_of(zk, layout.slot_of[c.pmus[0].idcode]), 60.0, 0.0)])
                    for c in cfgs])
    return cfgs, out


def per_snapshot(layout, model, x0, z, n, engine, lib, kw):
    """ms per snapshot: decode 34 frames + align + one estimator step."""
    cfgs, frames = encoded_frames(layout, z, n)
    ing = Ingest(layout)
    al = Aligner(layout, wait=0.05)
    for c in cfgs:
        ing.frame(encode_config(c))
    est = StreamEstimator(model, x0, engine=engine, c_library=lib, **kw)
    times, decode = [], []
    for k in range(n):
        t = time.perf_counter()
        ready = []
        for raw in frames[k]:
            for slot, key, values in ing.frame(raw):
                ready += al.add(slot, key, values, now=0.0)
        t1 = time.perf_counter()
        for snap in ready:
            est(snap)
        times.append(time.perf_counter() - t)
        decode.append(t1 - t)
    if sum(ing.errors.values()) or est.steps != n:
        raise RuntimeError(f"per-snapshot run: errors {ing.errors}, {est.steps} steps of {n}")
    return np.array(times) * 1e3, np.array(decode) * 1e3


def _publish(layout, z, port, speed, n, out):
    sent = Publisher(layout, z, port=port, protocol="tcp", speed=speed, t0=T0, n_frames=n,
                     connect_timeout=30.0).run(max_seconds=3600.0)
    out.put(sent)


def loopback(layout, model, x0, z, n, speed, engine, lib, kw):
    rss0 = rss_mb()
    est = StreamEstimator(model, x0, engine=engine, c_library=lib, **kw)
    worker = EstimatorThread(est, max_queue=200)
    rx = Receiver(layout, worker, protocol="tcp", wait=0.2, speed=speed, max_snapshots=n,
                  max_seconds=3600.0, idle_timeout=3.0, max_predicted=0)
    q = mp.get_context("fork").Queue()
    proc = mp.get_context("fork").Process(target=_publish, args=(layout, z, rx.address[1], speed, n, q))
    t = time.perf_counter()
    proc.start()
    summ = rx.run()
    wall = time.perf_counter() - t
    sent = q.get(timeout=60)
    proc.join(60)
    worker.close()
    present = summ["snapshots_complete"] * layout.n_pmus
    lost = sent["data"] - summ["frames"]["data"] + sum(summ["errors"].values())
    return {"sent": sent["data"], "received": summ["frames"]["data"], "lost": lost,
            "complete": summ["snapshots_complete"], "snapshots": summ["snapshots"], "skipped": worker.dropped,
            "in_complete": present, "wall": wall, "rss0": rss0, "rss1": rss_mb(), "errors": summ["errors"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--snapshots", type=int, default=500, help="snapshots timed per run (per-snapshot part)")
    ap.add_argument("--seconds", type=float, default=30.0, help="stream seconds per loopback run")
    ap.add_argument("--minutes", type=float, help="stream minutes per loopback run (10: 60 000 snapshots)")
    ap.add_argument("--speeds", default="10", help="comma-separated speeds (times real time) of the loopback")
    ap.add_argument("--engine", choices=("c", "python"), help="default: c when a compiler is present")
    ap.add_argument("--no-loopback", action="store_true", help="only the per-snapshot timing")
    ap.add_argument("--fast", action="store_true", help="the estimator's fast mode (frozen gain) instead of exact")
    args = ap.parse_args()
    engine = args.engine or ("c" if find_compiler() else "python")
    case = load_case("ieee50")
    v = solve_power_flow(case).v
    model = MeasurementModel(case, case_placement(case))
    x0 = state_from_voltages(v)
    z, _ = synthesize_measurements(model, np.repeat(np.asarray(v)[None], 1000, axis=0), SIGMA, seed=1)
    layout = StreamLayout(model)
    kw = dict(alpha=0.8, beta=0.1, P0=SIGMA ** 2, Q=SIGMA ** 2, R=SIGMA ** 2, fast=args.fast)
    lib = None
    if engine == "c":
        lib = build_c_library(model, EstimatorConfig.build(model, x0, Q=SIGMA ** 2, R=SIGMA ** 2, P0=SIGMA ** 2))
    frame_bytes = len(encoded_frames(layout, z, 1)[1][0][0])
    print(f"ieee50, {layout.n_pmus} PMUs (thesis placement), n = {model.n_states}, m = {model.n_measurements}; "
          f"one TCP stream per PMU, float32 polar phasors, {frame_bytes}-byte data frames, 100 frames/s; "
          f"{engine} estimator, {'fast' if args.fast else 'exact'} mode")
    print(f"load average {tuple(round(x, 2) for x in os.getloadavg())}, OPENBLAS_NUM_THREADS = "
          f"{os.environ.get('OPENBLAS_NUM_THREADS')}")

    med, p99, dec, dec99 = [], [], [], []
    for _ in range(args.runs):
        ms, dms = per_snapshot(layout, model, x0, z, args.snapshots, engine, lib, kw)
        med.append(np.median(ms))
        p99.append(np.percentile(ms, 99))
        dec.append(np.median(dms))
        dec99.append(np.percentile(dms, 99))
    mode = "fast" if args.fast else "exact"
    print(f"\ndecode 34 frames + align + {mode} EKF step, per snapshot ({args.snapshots} snapshots x "
          f"{args.runs} runs):")
    print(f"  median {np.median(med):.3f} ms (runs {', '.join(f'{x:.3f}' for x in med)}), "
          f"p99 {np.median(p99):.3f} ms (runs {', '.join(f'{x:.3f}' for x in p99)});  targets 5 / 10 ms")
    print(f"  of which decode + align: median {np.median(dec):.3f} ms, p99 {np.median(dec99):.3f} ms")

    n = int(round((args.minutes * 60 if args.minutes else args.seconds) * layout.rate))
    for speed in () if args.no_loopback else (float(s) for s in args.speeds.split(",")):
        rows = [loopback(layout, model, x0, z, n, speed, engine, lib, kw) for _ in range(args.runs)]
        mid = {k: float(np.median([r[k] for r in rows])) for k in ("sent", "lost", "complete", "skipped", "wall",
                                                                     "rss0", "rss1")}
        print(f"\nloopback TCP at {speed:g}x real time, {n} snapshots ({n / layout.rate:g} s of stream) x "
              f"{args.runs} runs (medians):")
        print(f"  frames sent {mid['sent']:.0f}, lost by the receiver {mid['lost']:.0f} (runs "
              f"{', '.join(str(r['lost']) for r in rows)}), complete snapshots {mid['complete']:.0f} of {n}")
        print(f"  estimator: {mid['skipped']:.0f} snapshots stepped over by prediction (queue full); wall "
              f"{mid['wall']:.1f} s, so {n / layout.rate / mid['wall']:.1f}x real time achieved end to end")
        print(f"  RSS {mid['rss0']:.0f} MB at the start, {mid['rss1']:.0f} MB at the end")
        for r in rows:
            if r["errors"]:
                print(f"  receiver errors in a run: {r['errors']}")


if __name__ == "__main__":
    main()
