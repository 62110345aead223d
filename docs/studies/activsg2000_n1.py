"""ACTIVSg2000: N-1 small-signal screen of the coordinated SDC loops through Dask (issue 14, item 6).

    nice -n 10 python docs/studies/activsg2000_n1.py [--out /tmp/activsg2000_n1.jsonl] [--scheduler ADDR]
                                                     [--workers 2] [--limit N] [--min-kv 500] [--andes-check]

The design (the SDCs and the critical modes they are aimed at) comes by the steps of
``activsg2000_svcs.py`` (its ``build`` and ``critical_positions``, then
:mod:`analysis.studies.large_system`: sparse modes, SVC ranking, bus-angle signals,
``coordinate_sdcs`` with the 100 ms Pade delay); it is written to ``<out>.design.json`` and read
back on a rerun with the same ``--out`` (the screen's rows refer to it).

The outages: every in-service 500 kV line of the RAW (158; the 500 kV grid is the backbone the
inter-area modes swing over, :func:`analysis.studies.n1_screen.psse_line_outages`), ``--min-kv
230`` adds the 230 kV lines.  Each trip is screened by :func:`analysis.studies.n1_screen.run_screen`
(rebuild with the branch out, power flow, initialization, the three loops closed on the sparse
pencil, shift-invert at each critical mode's base-case eigenvalue open and closed loop, 6
eigenvalues each; matched by MAC), the rows appended to ``--out`` as they finish; a rerun skips
what is there.  Prints: counts per status, the worst ten outages by the least closed-loop damping
of the critical modes (with the least MAC of the match: below 0.9 the trip has reshaped the mode),
each critical mode's range over the trips, wall time, peak RSS of the client and of each worker,
the file.

``--andes-check``: the trips whose power flow failed, and one that converged, solved again by
ANDES 2.0 from a copy of the RAW with the line's status 0, and by our power flow of the RAW alone
(no DYR).  Both converge on ACTIVSg2000's three failures: the screened dynamic case differs from
the RAW in that generators without a supported DYR model (``on_unsupported="skip"``) are
constant-power injections, their buses PQ (294 PV buses instead of 391), and without their
voltage support those trips have no Newton solution from the base point or a flat start.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import sys
import time
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _svcs_study():
    """``docs/studies/activsg2000_svcs.py`` as a module (its build and critical-mode choice)."""
    name = "activsg2000_svcs"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, HERE / "activsg2000_svcs.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


def design(k: int = 30) -> dict:
    """The coordinated SDCs and critical modes of ``activsg2000_svcs.py`` (JSON-ready), designed by
    :func:`analysis.studies.large_study.design_sdcs` (the demo's design)."""
    from analysis.studies.large_study import design_sdcs
    st = _svcs_study()
    t = time.perf_counter()
    raw, case, op, _ = st.build()
    pmu = sorted(b.I for b in raw.buses if b.BASKV >= st.HV_KV)
    cd = design_sdcs(op, pmu, n_sdc=3, zeta=st.ZETA_TARGET, k=k, delay_s=0.1).coordinated
    return {"sdcs": [{"signal": d.signal, "K": float(d.K), "Tw": d.Tw, "T1": d.T1, "T2": d.T2, "stages": d.stages,
                      "svc": d.svc} for d in cd.sdcs],
            "targets": [{"label": f"{mo.freq_hz:.3f} Hz {mo.kind}", "open": [mo.eigenvalue.real, mo.eigenvalue.imag],
                         "closed": [mc.eigenvalue.real, mc.eigenvalue.imag], "open_damping": mo.damping,
                         "closed_damping": mc.damping} for mo, mc in zip(cd.open_modes, cd.closed_modes)],
            "seconds": time.perf_counter() - t}


def andes_check(raw_path: Path, lines: list) -> list[tuple[str, bool, int]]:
    """ANDES 2.0's power flow of the RAW with each of ``lines`` (RAW ``Branch`` records) out of service.

    The record's status field (the 14th, ST, of a v33 branch record) is set to 0 in a copy of the
    RAW text; ANDES reads the copy (``PFlow``, tol 1e-8, its default 25 iterations raised to 50).
    Returns ``(line, converged, iterations)`` per line: an independent power-flow program on the
    same trip, for the rows whose power flow did not converge here.
    """
    import tempfile

    import andes
    andes.config_logger(stream_level=40, file=False, log_path=tempfile.gettempdir())  # no mkdtemp per call
    logging.getLogger("andes").propagate = False         # its DEBUG records are not ours to print
    text = raw_path.read_text().splitlines(keepends=True)
    out = []
    for br in lines:
        rec = text[br.line - 1].rstrip("\n").split(",")
        if int(rec[0]) != br.I or abs(int(rec[1])) != abs(br.J) or int(rec[13]) != 1:
            raise RuntimeError(f"RAW line {br.line} is not the in-service branch {br.I}-{br.J}: {rec[:3]}")
        rec[13] = "0"
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "trip.raw"
            path.write_text("".join(text[:br.line - 1]) + ",".join(rec) + "\n" + "".join(text[br.line:]))
            ss = andes.load(str(path), setup=False, no_output=True, default_config=True)
            ss.setup()
            ss.PFlow.config.tol = 1e-8
            ss.PFlow.config.max_iter = 50
            ss.PFlow.run()
        out.append((f"{br.I}-{abs(br.J)}({br.CKT.strip()})", bool(ss.PFlow.converged), int(ss.PFlow.niter)))
    return out


def main(argv=None):
    import numpy as np

    from analysis.control.conventional_sdc import LeadLagSDC
    from analysis.steady.powerflow import PowerFlowDivergence, solve_power_flow
    from analysis.studies.n1_screen import (
        CaseSource,
        ModeTarget,
        ScreenSpec,
        psse_line_outages,
        psse_line_records,
        resolve_outages,
        run_screen,
    )
    from cases.model import BUS_PV
    from cases.psse.raw import read_raw
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("/tmp/activsg2000_n1.jsonl"), help="rows (JSONL)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster")
    p.add_argument("--limit", type=int, help="screen only the first N outages")
    p.add_argument("--min-kv", type=float, default=500.0, help="lines with both ends at or above this voltage")
    p.add_argument("--k", type=int, default=6, help="eigenvalues per shift of the screen")
    p.add_argument("--andes-check", action="store_true",
                   help="after the screen, ANDES's power flow of each trip whose power flow failed (and of one that "
                        "converged)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    t0 = time.perf_counter()
    st = _svcs_study()
    design_file = args.out.with_suffix(".design.json")
    if design_file.exists():
        d = json.loads(design_file.read_text())
        print(f"design read from {design_file}")
    else:
        d = design()
        design_file.parent.mkdir(parents=True, exist_ok=True)
        design_file.write_text(json.dumps(d, indent=1))
        print(f"design ({d['seconds']:.0f} s) written to {design_file}")
    for sd in d["sdcs"]:
        print(f"  SDC {sd['svc']} on {sd['signal']}: K = {sd['K']:.4g}, Tw = {sd['Tw']:g} s, T1 = {sd['T1']:.4f} s, "
              f"T2 = {sd['T2']:.4f} s, {sd['stages']} stage(s)")
    for t in d["targets"]:
        print(f"  critical {t['label']}: {100 * t['open_damping']:.2f} % open, {100 * t['closed_damping']:.2f} % "
              f"closed loop (coordinate_sdcs' band scan)")
    source = CaseSource(raw=str(st.DATA / "ACTIVSg2000.RAW"), dyr=str(st.DATA / "ACTIVSg2000_dynamics.dyr"),
                        overlay=str(st.OVERLAY), on_unsupported="skip")
    spec = ScreenSpec(source, tuple(LeadLagSDC(**sd) for sd in d["sdcs"]),
                      tuple(ModeTarget(t["label"], complex(*t["open"]), complex(*t["closed"])) for t in d["targets"]),
                      delay_s=0.1, pade_order=2, k=args.k, system_kwargs=(("on_limit_violation", "widen"),))
    base_case = source.build()
    outages = psse_line_outages(read_raw(source.raw), base_case, min_kv=args.min_kv)
    if args.limit:
        outages = outages[:args.limit]
    print(f"{len(outages)} branch trips (RAW lines with both ends >= {args.min_kv:g} kV) -> {args.out}")
    res = run_screen(spec, outages, args.out, scheduler=args.scheduler, n_workers=args.workers, progress=print)
    rows = res.rows
    base = next((r for r in rows if r["outage"] == "base"), None)
    trips = [r for r in rows if r["outage"] != "base" and r["outage"] in {o.key for o in outages}]
    count = Counter(r["status"] for r in trips)
    print(f"\nthis run: {res.computed} computed, {res.skipped} skipped (already in the file); "
          f"{len(trips)} trips: " + ", ".join(f"{k} {v}" for k, v in sorted(count.items())))
    if base is not None and base["modes"]:
        print("base case (screen, shift-invert at the design's eigenvalues): "
              + "; ".join(f"{m['target']}: {100 * m['open']['damping']:.2f} -> {100 * m['closed']['damping']:.2f} %"
                          for m in base["modes"]))
    done = sorted((r for r in trips if r["cl_critical_min_damping"] is not None),
                  key=lambda r: r["cl_critical_min_damping"])
    labels = [t.label for t in spec.targets]
    print("\nworst 10 outages by the least closed-loop damping of the critical modes:")
    print("| outage | status | " + " | ".join(f"{lab} open / closed (%)" for lab in labels)
          + " | least found closed (%) | least MAC | s |")
    print("|---|---|" + "---|" * len(labels) + "---|---|---|")
    for r in done[:10]:
        cells = [f"{100 * m['open']['damping']:.2f} / {100 * m['closed']['damping']:.2f} @ "
                 f"{m['closed']['freq_hz']:.3f} Hz" for m in r["modes"]]
        print(f"| {r['outage']} | {r['status']} | " + " | ".join(cells)
              + f" | {100 * r['cl_min_damping']:.2f} | {min(m['closed']['mac'] for m in r['modes']):.3f} | "
                f"{r['seconds']:.1f} |")
    low = [r["outage"] for r in done if min(m["closed"]["mac"] for m in r["modes"]) < 0.9]
    print(f"{len(low)} of {len(done)} trips match a critical mode with a closed-loop MAC below 0.9 (the trip reshapes "
          f"the mode; the damping quoted is of the most similar eigenvector near the base eigenvalue): "
          + ", ".join(low))
    print("\nper critical mode over the trips (closed loop; open loop in brackets):")
    for i, lab in enumerate(labels):
        if not done:
            break
        cl = sorted(done, key=lambda r: r["modes"][i]["closed"]["damping"])
        ol = sorted(done, key=lambda r: r["modes"][i]["open"]["damping"])
        macs = [r["modes"][i]["closed"]["mac"] for r in done]
        print(f"  {lab}: closed {100 * cl[0]['modes'][i]['closed']['damping']:.2f} % ({cl[0]['outage']}) to "
              f"{100 * cl[-1]['modes'][i]['closed']['damping']:.2f} % ({cl[-1]['outage']}) "
              f"[open {100 * ol[0]['modes'][i]['open']['damping']:.2f} % ({ol[0]['outage']}) to "
              f"{100 * ol[-1]['modes'][i]['open']['damping']:.2f} %]; least MAC of the match {min(macs):.3f}")
    for r in trips:
        if r["status"] not in ("stable", "unstable"):
            print(f"  {r['outage']}: {r['status']}: {r['detail'][:200]}")
    secs = sorted(r["seconds"] for r in trips)
    if secs:
        print(f"\nper trip: median {secs[len(secs) // 2]:.1f} s, max {secs[-1]:.1f} s")
    print(f"wall {time.perf_counter() - t0:.0f} s (screen {res.seconds:.0f} s, {args.workers} workers); peak RSS: "
          f"client {res.client_rss_mib:.0f} MiB, workers "
          + ", ".join(f"pid {pid} {mib:.0f} MiB" for pid, mib in sorted(res.workers.items())))
    print(f"rows: {args.out}")
    if args.andes_check:
        raw = read_raw(source.raw)
        failed = {r["outage"] for r in trips if r["status"] == "no_power_flow"}
        ok = next((r["outage"] for r in trips if r["status"] == "stable"), None)
        records = {o.key: br for o, br in psse_line_records(raw, base_case, min_kv=args.min_kv)}
        picked = [o for o in outages if o.key in failed or o.key == ok]
        t = time.perf_counter()
        res = andes_check(Path(source.raw), [records[o.key] for o in picked])
        raw_only = CaseSource(raw=source.raw).build()
        pv_raw, pv_dyn = (int(np.count_nonzero(c.buses["kind"] == BUS_PV)) for c in (raw_only, base_case))
        print(f"\nthe same trips by ANDES 2.0 (the RAW: every generator at its PV bus; {time.perf_counter() - t:.0f} s)"
              " "
              f"and by our power flow of the RAW alone ({pv_raw} PV buses; the screened dynamic case has {pv_dyn}: "
              f"generators without a supported DYR model are constant-power injections there):")
        for (_, conv, it), o in zip(res, picked):
            r = resolve_outages(raw_only, [o])[0]
            status = np.array(raw_only.branches["status"])
            status[r] = 0
            try:
                pf = solve_power_flow(raw_only.replace(branches=raw_only.branches.replace(status=status)))
                mine = f"converged in {pf.iterations} iterations"
            except PowerFlowDivergence as exc:
                mine = f"did not converge ({exc})"
            print(f"  {o.key}: screen row {'stable' if o.key == ok else 'no_power_flow'}; ANDES "
                  f"{'converged' if conv else 'did NOT converge'} in {it} iterations; ours on the RAW alone {mine}")


if __name__ == "__main__":
    main()
