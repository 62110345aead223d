"""ACTIVSg2000 with candidate SVCs: selection by residue and coordinated lead-lag SDCs (thesis sec. 4.4).

    OPENBLAS_NUM_THREADS=1 nice -n 10 python docs/studies/activsg2000_svcs.py [--k 30] [--no-delay]
    OPENBLAS_NUM_THREADS=1 nice -n 10 python docs/studies/activsg2000_svcs.py --candidates

The case: ``../shared/data/psse/ACTIVSg2000.RAW`` + ``_dynamics.dyr`` converted with
``on_unsupported="skip"``, the SVC overlay ``cases/psse/activsg2000_svcs.toml`` applied
(:func:`cases.psse.overlay.apply_overlay`), built with ``on_limit_violation="widen"``.  Every
SVC starts at B = 0 (the power flow has none), so the operating point is the RAW's.

Steps (:mod:`analysis.studies.large_system`):

1. the 0.1-2 Hz modes of the full DAE by the sparse pencil; the critical modes are the two
   least-damped inter-area modes of 0.1-1 Hz (the Table 4.2 analog of ``activsg2000_modes.py``)
   and the least-damped other electromechanical mode of 0.1-1 Hz (with the 12 SVCs' voltage
   regulators a 0.647 Hz mode, 4.85 %, as weak as the critical inter-area one; without it among
   the targets the joint loop takes it down by 1.6 points: ``--inter-area-only``);
2. the candidate SVCs ranked by |residue| of each critical mode from their V_sup to one fixed
   angle difference per mode (the two candidate PMU buses of largest opposite swing), the score
   the sum over the modes of the residue relative to the best SVC's; the three best chosen;
3. per chosen SVC, the angle differences between candidate PMU buses (every bus >= 230 kV)
   ranked by |residue| of the mode it is aimed at (the critical mode of its largest relative
   residue); the best one is its signal;
4. one washout + lead-lag per chosen SVC by the residue-angle method (Table 4.3 analog), all
   three loops closed together with a 100 ms second-order Pade delay on each signal, the modes
   recomputed sparsely, the gains iterated on the joint loop (``coordinate_sdcs``);
5. open- vs closed-loop damping of the critical modes, and the largest damping drop of any other
   0.1-2 Hz mode (matched to the closed loop by the MAC of its grid eigenvector).

``--candidates`` prints how the overlay's buses were chosen: without SVCs, for each of the two
critical modes, the bus-angle mode shape :math:`|\\theta_b\\phi|` (normalized to the largest)
at every bus >= 230 kV of the four RAW areas the two modes swing (by activsg2000_modes.py's
patterns: South Central, South, North Central, Coast), and per area the three buses of the
largest shape in either mode, skipping buses within two branches or transformers of one already
taken (so that the three are not one substation).
"""
from __future__ import annotations

import argparse
import logging
import resource
import time
from pathlib import Path

import numpy as np

from analysis.studies.large_study import critical_positions

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data" / "psse"
OVERLAY = ROOT / "cases" / "psse" / "activsg2000_svcs.toml"
#: RAW areas of the two critical modes (activsg2000_modes.py): South, North Central, South Central, Coast.
AREAS = (4, 5, 6, 7)
#: Candidate PMU buses and SVC buses: this voltage and above (kV); the RAW has no 345 kV level.
HV_KV = 230.0
ZETA_TARGET = 0.12


def build(overlay: bool = True):
    """(raw, case, operating point, seconds)."""
    from analysis.steady.operating_point import operating_point
    from cases.psse.convert import convert_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.overlay import apply_overlay, read_overlay
    from cases.psse.raw import read_raw
    t = time.perf_counter()
    raw = read_raw(DATA / "ACTIVSg2000.RAW")
    case = convert_psse(raw, read_dyr(DATA / "ACTIVSg2000_dynamics.dyr"), on_unsupported="skip").case
    if overlay:
        case, _ = apply_overlay(case, read_overlay(OVERLAY), str(OVERLAY))
    op = operating_point(case, system_kwargs={"on_limit_violation": "widen"})
    return raw, case, op, time.perf_counter() - t


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def choose_candidates(k: int) -> None:
    from analysis.studies.large_system import output_rows, sparse_modes
    from modelgen.outputs import angle_combination
    raw, case, op, t_build = build(overlay=False)
    s = op.system
    jz, ju = s.jacobian(op.z0, op.u0)
    sm = sparse_modes(jz, s.mass, s.z_names, s.machine_ports(), ju=ju, k=k, label="ACTIVSg2000")
    pos = critical_positions(sm, with_local=False)
    hv = [b for b in raw.buses if b.BASKV >= HV_KV and b.AREA in AREAS]
    buses = [b.I for b in hv]
    obs = np.abs(sm.residues.observability(output_rows(op, [angle_combination({x: 1.0}) for x in buses]))[:, pos])
    shape = (obs / obs.max(axis=0)).max(axis=1)
    adj: dict[int, set] = {}
    links = [(br.I, br.J) for br in raw.branches] + [
        (x, y) for tr in raw.transformers for x, y in ((tr.I, tr.J), (tr.I, tr.K), (tr.J, tr.K)) if x and y]
    for a, b in links:
        adj.setdefault(a, set()).add(b)
        adj.setdefault(b, set()).add(a)
    near = {b: adj.get(b, set()) | {c for n in adj.get(b, ()) for c in adj.get(n, ())} for b in buses}
    print("critical modes: " + "; ".join(f"{100 * sm.mode(p).damping:.2f} % @ "
                                           f"{sm.mode(p).freq_hz:.3f} Hz" for p in pos))
    for area in AREAS:
        idx = sorted((i for i, b in enumerate(hv) if b.AREA == area), key=lambda i: -shape[i])
        taken: list[int] = []
        for i in idx:
            if len(taken) == 3:
                break
            if any(buses[i] in near[t] for t in taken):
                continue
            taken.append(buses[i])
            print(f"area {area}: bus {buses[i]} ({hv[i].NAME.strip()}, {hv[i].BASKV:g} kV), shape {shape[i]:.3f}")


def main(argv=None):
    from analysis.control.closed_loop import signal_from_name
    from analysis.steady.devices import facts_devices
    from analysis.studies.large_system import (
        bus_angle_residues,
        coordinate_sdcs,
        rank_angle_pairs,
        rank_svcs,
        sparse_modes,
    )
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--k", type=int, default=30, help="eigenvalues per shift")
    p.add_argument("--zeta", type=float, default=ZETA_TARGET, help="damping target of the critical modes")
    p.add_argument("--inter-area-only", action="store_true",
                   help="only the two inter-area modes are critical (not also the least-damped other mode)")
    p.add_argument("--no-delay", action="store_true", help="close the loops without the 100 ms Pade delay")
    p.add_argument("--candidates", action="store_true", help="print how the overlay's buses were chosen, stop")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("analysis.studies.large_system").setLevel(logging.INFO)
    if args.candidates:
        return choose_candidates(args.k)
    raw, case, op, t_build = build()
    s = op.system
    print(f"ACTIVSg2000 + {case.svcs.rows} SVCs ({OVERLAY.name}): build {t_build:.1f} s; {s.n_z} unknowns, "
          f"{int(np.count_nonzero(s.mass))} states")
    jz, ju = s.jacobian(op.z0, op.u0)
    sm = sparse_modes(jz, s.mass, s.z_names, s.machine_ports(), ju=ju, k=args.k, label="ACTIVSg2000 + SVCs")
    pos = critical_positions(sm, with_local=not args.inter_area_only)
    crit = [sm.mode(q) for q in pos]
    print(f"open loop: {sm.pencil.eigenvalues.size} modes in 0.1-2 Hz in {sm.seconds:.1f} s; critical: "
          + "; ".join(f"{m.eigenvalue.real:.4f} ± j{m.eigenvalue.imag:.4f} ({100 * m.damping:.2f} % @ "
                      f"{m.freq_hz:.3f} Hz)" for m in crit))
    svcs = facts_devices(op)
    inputs = [f"{lab}.Vsup" for lab, _ in svcs]
    pmu = sorted(b.I for b in raw.buses if b.BASKV >= HV_KV)
    t = time.perf_counter()
    rk = rank_svcs(op, sm, pos, inputs, pmu)
    print(f"\nSVC ranking (|residue| of each critical mode to its fixed signal; {time.perf_counter() - t:.1f} s):")
    print("\n".join(rk.table()))
    chosen = rk.order[:3]
    R_ang = bus_angle_residues(op, sm, pos, pmu, [inputs[c] for c in chosen])     # (mode, bus, svc)
    designs = []
    print(f"\nwide-area signals ({len(pmu)} candidate PMU buses >= {HV_KV:g} kV, {len(pmu) * (len(pmu) - 1) // 2} "
          f"angle differences), best five per chosen SVC for its mode:")
    for j, c in enumerate(chosen):
        rel = np.abs(rk.residues[:, c]) / np.abs(rk.residues).max(axis=1)
        i = int(np.argmax(rel))
        pairs = rank_angle_pairs(R_ang[i, :, j], pmu, top=5)
        print(f"- {inputs[c]} (bus {rk.buses[c]}) for {crit[i].freq_hz:.3f} Hz: "
              + ", ".join(f"{q.name} |R| {abs(q.residue):.3e} @ {np.degrees(np.angle(q.residue)):.0f} deg"
                          for q in pairs))
        best = pairs[0]
        designs.append((inputs[c].partition(".")[0], i, signal_from_name(op.case, best.name, s), best.residue))
    delay = 0.0 if args.no_delay else 0.1
    t = time.perf_counter()
    cd = coordinate_sdcs(op, sm, pos, designs, zeta_target=args.zeta, delay_s=delay, k=args.k)
    t_cl = time.perf_counter() - t
    print(f"\nTable 4.3 analog: residue-angle lead-lag SDCs (washout Tw, m equal stages (1+sT1)/(1+sT2); "
          f"target {100 * args.zeta:.0f} % on each critical mode; loops closed together"
          f"{'' if args.no_delay else ' with a 100 ms 2nd-order Pade delay on each signal'}):")
    print("| SVC | signal | mode (Hz) | K | Tw (s) | T1 (s) | T2 (s) | stages |")
    print("|---|---|---|---|---|---|---|---|")
    for d, i in zip(cd.sdcs, cd.targets):
        print(f"| {d.svc} | {d.signal} | {crit[i].freq_hz:.3f} | {d.K:.4g} | {d.Tw:g} | {d.T1:.4f} | {d.T2:.4f} | "
              f"{d.stages} |")
    print(f"\ngain iterations on the joint loop ({t_cl:.1f} s):")
    for it, h in enumerate(cd.history):
        print(f"  {it}: K = {[f'{g:.4g}' for g in h['gains']]}, critical damping "
              f"{[f'{100 * z:.2f} %' for z in h['damping']]} ({h['seconds']:.1f} s)")
    print("\n| critical mode | open loop | closed loop |")
    print("|---|---|---|")
    for mo, mc in zip(cd.open_modes, cd.closed_modes):
        print(f"| {mo.freq_hz:.3f} Hz | {mo.eigenvalue.real:.4f} ± j{mo.eigenvalue.imag:.4f} "
              f"({100 * mo.damping:.2f} %) | {mc.eigenvalue.real:.4f} ± j{mc.eigenvalue.imag:.4f} "
              f"({100 * mc.damping:.2f} % @ {mc.freq_hz:.3f} Hz) |")
    ok = cd.worst_other_drop <= 1.0
    if cd.worst_other is None:
        print("\nno other 0.1-2 Hz mode loses damping in the closed loop")
    else:
        mo, mc, mac = cd.worst_other
        print(f"\nlargest damping drop of another 0.1-2 Hz mode (matched by MAC of the grid eigenvector): "
              f"{cd.worst_other_drop:.2f} points, {mo.kind} {100 * mo.damping:.2f} % @ {mo.freq_hz:.3f} Hz -> "
              f"{100 * mc.damping:.2f} % @ {mc.freq_hz:.3f} Hz (MAC {mac:.2f}): "
              f"{'within' if ok else 'MORE than'} one point")
        near = min(cd.closed.result.modes, key=lambda m: abs(m.eigenvalue - mo.eigenvalue))
        print(f"  (its nearest closed-loop eigenvalue: {100 * near.damping:.2f} % @ {near.freq_hz:.3f} Hz)")
    if cd.worst_other_near_modes is not None:
        mo, mc = cd.worst_other_near_modes
        print(f"largest drop with the nearest closed-loop eigenvalue as the match: {cd.worst_other_near:.2f} points, "
              f"{mo.kind} {100 * mo.damping:.2f} % @ {mo.freq_hz:.3f} Hz -> {100 * mc.damping:.2f} % @ "
              f"{mc.freq_hz:.3f} Hz: {'within' if cd.worst_other_near <= 1.0 else 'MORE than'} one point")
    lo_o = min(sm.result.modes, key=lambda m: m.damping)
    lo_c = min(cd.closed.result.modes, key=lambda m: m.damping)
    print(f"least-damped 0.1-2 Hz mode: open loop {100 * lo_o.damping:.2f} % @ {lo_o.freq_hz:.3f} Hz ({lo_o.kind}), "
          f"closed loop {100 * lo_c.damping:.2f} % @ {lo_c.freq_hz:.3f} Hz ({lo_c.kind})")
    print(f"peak RSS {rss_mib():.0f} MiB")


if __name__ == "__main__":
    main()
