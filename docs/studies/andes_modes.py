"""Electromechanical modes of imported PSS/E cases, ours against ANDES 2.0 (the stored reference).

Usage::

    python docs/studies/andes_modes.py            # needs `pip install andes`; rewrites andes_modes.csv
    python docs/studies/andes_modes.py --compare  # ours against the stored CSV (no ANDES needed)

For each case the DYR file is reduced to its machine records (GENROU, GENCLS: the models both
tools share), so the comparison isolates the machine models, the network conversion and the
power flow (with ANDES's PV set points, the generators' VS: ``pv_setpoint="vs"``; ANDES's
power flow of ieee14 differs from the stored RAW solution by 0.03 pu).  ANDES's eigenvalues
(``ss.EIG``) of the modes in 0.1-2.5 Hz are written to ``docs/studies/andes_modes.csv`` (case,
freq_hz, damping_pct); ``tests/test_andes_reference.py`` compares ours with that file.

Our machines follow PSS/E's swing equation, :math:`2H\\dot{\\Delta\\omega} = (P_m - D\\Delta\\omega)
/(1+\\Delta\\omega) - T_e`; ANDES's GENROU/GENCLS take a constant torque,
:math:`2H\\dot{\\Delta\\omega} = T_m - T_e - D\\Delta\\omega`.  Linearized, ours carries the extra damping
:math:`-P_{m0}\\Delta\\omega/(2H)` per machine.  ``ours_in_andes_form`` removes exactly that term from
our state matrix, which is what is compared with ANDES; ``ours`` is reported beside it
(docs/validation.md) to show the size of the PSS/E speed effect.
"""
from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
CSV = Path(__file__).resolve().parent / "andes_modes.csv"
MACHINES = ("GENROU", "GENCLS")
#: case -> (RAW, DYR) under ../shared/data
CASES = {
    "kundur_genrou": ("andes/kundur.raw", "andes/kundur_full.dyr"),
    "kundur_gencls": ("andes/kundur.raw", "andes/kundur_gencls.dyr"),
    "ieee14_genrou": ("andes/ieee14.raw", "andes/ieee14.dyr"),
    "ieee39_genrou": ("psse/IEEE_39_bus.RAW", "psse/IEEE_39_bus.dyr"),
    "npcc_machines": ("andes/npcc.raw", "andes/npcc_full.dyr"),
}
BAND_HZ = (0.1, 2.5)


def machine_dyr(src: Path, dst: Path) -> Path:
    """``dst``: the records of ``src`` whose model is a machine of :data:`MACHINES`."""
    from cases.psse.dyr import read_dyr
    dyr = read_dyr(src)
    lines = src.read_text().splitlines()
    keep = ["\n".join(lines[r.line - 1:r.last_line]) for r in dyr.records if r.model in MACHINES]
    dst.write_text("\n".join(keep) + "\n")
    return dst


def _band(lam: np.ndarray) -> list[tuple[float, float]]:
    f = lam.imag / (2 * np.pi)
    keep = (f > BAND_HZ[0]) & (f < BAND_HZ[1])
    return sorted((float(fi), float(-li.real / abs(li) * 100)) for fi, li in zip(f[keep], lam[keep]))


def andes_modes(raw: Path, dyr: Path) -> list[tuple[float, float]]:
    import andes
    andes.config_logger(stream_level=40, file=False, log_path=tempfile.gettempdir())  # no mkdtemp per call
    ss = andes.run(str(raw), addfile=str(dyr), no_output=True, default_config=True)
    ss.EIG.run()
    return _band(np.asarray(ss.EIG.mu))


def ours(raw: Path, dyr: Path) -> tuple[list, list]:
    """(our modes, our modes with ANDES's constant-torque swing equation) in the band."""
    from analysis.smallsignal.linearize import linearize
    from analysis.steady.operating_point import operating_point
    from cases.psse.convert import DyrTarget, from_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    from modelgen.device import Role
    from modelgen.devices import REGISTRY
    targets = {k: DyrTarget(v["table"], v["model"], v["columns"]) for k, v in REGISTRY.dyr_targets().items()}
    op = operating_point(from_psse(read_raw(raw), read_dyr(dyr), targets=targets, pv_setpoint="vs"))
    lin = linearize(op)
    A = lin.A.copy()
    s = op.system
    index = {n: i for i, n in enumerate(lin.state_names)}
    for gi, g in enumerate(s.groups):
        if g.model.role is not Role.MACHINE:
            continue
        tm = s.w_index[gi][:, list(g.model.names("inputs")).index("Tm")]
        zu = np.concatenate([op.z0, op.u0])
        for k, lab in enumerate(g.labels):
            A[index[f"{lab}.omega"], index[f"{lab}.omega"]] += zu[tm[k]] / (2 * g.params["H"][k])
    return _band(np.linalg.eigvals(lin.A)), _band(np.linalg.eigvals(A))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", action="store_true", help="ours against the stored CSV (no ANDES run)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    rows = []
    stored = {}
    if args.compare:
        with CSV.open() as fh:
            for r in csv.DictReader(line for line in fh if not line.startswith("#")):
                stored.setdefault(r["case"], []).append((float(r["freq_hz"]), float(r["damping_pct"])))
    for name, (raw, dyr) in CASES.items():
        mdyr = machine_dyr(DATA / dyr, tmp / f"{name}.dyr")
        ref = stored[name] if args.compare else andes_modes(DATA / raw, mdyr)
        rows += [{"case": name, "freq_hz": f"{f:.6f}", "damping_pct": f"{z:.4f}"} for f, z in ref]
        mine, andes_form = ours(DATA / raw, mdyr)
        print(f"{name}: {len(ref)} ANDES modes, {len(andes_form)} ours")  # noqa: T201
        for (fa, za), (fo, zo), (fp, zp) in zip(ref, andes_form, mine):
            print(f"   ANDES {fa:8.4f} Hz {za:7.3f} %   ours(ANDES form) {fo:8.4f} Hz {zo:7.3f} %   "  # noqa: T201
                  f"ours(PSS/E) {fp:8.4f} Hz {zp:7.3f} %")
    if not args.compare:
        with CSV.open("w", newline="") as fh:
            fh.write("# ANDES 2.0 eigenvalues (ss.EIG) of the PSS/E cases of ../shared/data with machine models "
                     "only; written by docs/studies/andes_modes.py\n")
            w = csv.DictWriter(fh, ["case", "freq_hz", "damping_pct"])
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
