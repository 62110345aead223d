"""GENSAL against ANDES 2.0, which has none: GENSAL in ours, GENROU with X'_q = X_q in ANDES.

Usage::

    python docs/studies/andes_gensal.py            # needs ANDES; rewrites andes_gensal.csv, andes_tds_gensal_*.csv
    python docs/studies/andes_gensal.py --compare  # ours against the stored CSVs (no ANDES needed)

Why the substitution is exact without saturation (PSS/E Model Library, GENROU and GENSAL block
diagrams; OpenIPSL's PSS/E-verified ``GENROU``/``GENSAL``; ``modelgen/devices/genrou.py`` and
``gensal.py``).  The d axes of the two models are the same (:math:`E'_q`, :math:`\\psi_{kd}`,
:math:`X_{ad}I_{fd}`); so are the stator (:math:`X''_d = X''_q`) and the swing equation.  GENROU's
q axis, unsaturated, is

.. math::
    T'_{q0}\\dot E'_d = -E'_d + (X_q - X'_q)\\,[\\ldots],\\qquad
    T''_{q0}\\dot\\psi_{kq} = E'_d - \\psi_{kq} + (X'_q - X_l) i_q,\\qquad
    \\psi''_q = \\tfrac{X''_q - X_l}{X'_q - X_l} E'_d + \\tfrac{X'_q - X''_q}{X'_q - X_l}\\psi_{kq}.

With :math:`X'_q = X_q` the first equation loses its input: :math:`E'_d` decays on its own
(:math:`-1/T'_{q0}`, a real mode no input excites) from its steady state 0, and
:math:`\\psi''_q = \\frac{X_q - X''}{X_q - X_l}\\psi_{kq}` obeys
:math:`T''_{q0}\\dot\\psi''_q = -\\psi''_q + (X_q - X'') i_q`, which is GENSAL's q axis.  With saturation
the two differ by design: GENROU saturates both axes as :math:`S(|\\psi''|)` (the q axis scaled by
:math:`(X_q - X_l)/(X_d - X_l)`), GENSAL only the d axis, as :math:`S(E'_q)\\,E'_q`.

Cases (ANDES's kundur, its GENROU records, fault at bus 8 with line 7-8 tripped as in
``andes_tds.py``): :data:`CASES`.  ``genrou_xq1_saturated`` is the control of the saturated row:
GENROU with X'_q = X_q in both tools, so whatever the saturated GENSAL row shows beyond it is
GENSAL's saturation.  Our machines in ANDES's constant-torque swing form (``andes_common``).
Modes (0.1-2.5 Hz) go to ``docs/studies/andes_gensal.csv`` (case, freq_hz, damping_pct), the
TDS traces to ``docs/studies/andes_tds_gensal_<case>.csv``; ``tests/test_andes_reference.py``
checks ours against both.
"""
from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import andes_common as ac  # noqa: E402
import andes_modes as am  # noqa: E402
import andes_tds as tds  # noqa: E402

CSV = Path(__file__).resolve().parent / "andes_gensal.csv"
RAW = "andes/kundur.raw"
SOURCE_DYR = "andes/kundur_full.dyr"
#: an illustrative saturation (S(1.0), S(1.2)) for the saturated rows; kundur's own data have none
SATURATION = (0.1, 0.3)
#: case -> buses whose machine is GENSAL in ours (GENROU with X'_q = X_q in ANDES), the saturation
#: of those machines (None: the records' own, zero), ``xq1_eq_xq``: the other machines too get X'_q = X_q
CASES = {
    "all_gensal": dict(gensal=(1, 2, 3, 4), saturation=None),
    "one_gensal": dict(gensal=(3,), saturation=None),
    "all_gensal_saturated": dict(gensal=(1, 2, 3, 4), saturation=SATURATION),
    "genrou_xq1_saturated": dict(gensal=(), saturation=SATURATION, xq1_eq_xq=True),
}
TDS_CASES = ("all_gensal", "all_gensal_saturated", "genrou_xq1_saturated")
# the TDS scenario of andes_tds.py's kundur cases, registered under these names
for _name in TDS_CASES:
    tds.CASES[f"gensal_{_name}"] = dict(raw=RAW, dyr=SOURCE_DYR, models=("GENROU",), fault_bus=8, trip=(7, 8),
                                        reference=1)


def _record(bus: int, ident: str, model: str, values) -> str:
    return f"{bus} '{model}' {ident} " + " ".join(repr(float(v)) for v in values) + " /"


def case_dyrs(name: str, directory: Path) -> tuple[Path, Path]:
    """(our DYR, ANDES's DYR) of case ``name`` under ``directory``, from kundur's GENROU records.

    GENROU's CONs: T'd0 T''d0 T'q0 T''q0 H D Xd Xq X'd X'q X''d Xl S(1.0) S(1.2); GENSAL's: the
    same without T'q0 and X'q.
    """
    from cases.psse.dyr import read_dyr
    c = CASES[name]
    ours, theirs = [], []
    for r in read_dyr(ac.DATA / SOURCE_DYR).records:
        if r.model != "GENROU":
            continue
        p = list(r.params)
        if c["saturation"] is not None and (r.bus in c["gensal"] or c.get("xq1_eq_xq")):
            p[12], p[13] = c["saturation"]
        if r.bus in c["gensal"] or c.get("xq1_eq_xq"):
            p[9] = p[7]                                   # X'q = Xq
        theirs.append(_record(r.bus, r.id, "GENROU", p))
        if r.bus in c["gensal"]:
            ours.append(_record(r.bus, r.id, "GENSAL", p[:2] + p[3:9] + p[10:]))
        else:
            ours.append(_record(r.bus, r.id, "GENROU", p))
    paths = directory / f"{name}_ours.dyr", directory / f"{name}_andes.dyr"
    for path, lines in zip(paths, (ours, theirs)):
        path.write_text("\n".join(lines) + "\n")
    return paths


def our_modes(name: str, directory: Path) -> list[tuple[float, float]]:
    """Our modes in 0.1-2.5 Hz (Hz, %), machines in ANDES's swing form."""
    return am.ours(ac.DATA / RAW, case_dyrs(name, directory)[0])[1]


def andes_modes(name: str, directory: Path) -> list[tuple[float, float]]:
    return am.andes_modes(ac.DATA / RAW, case_dyrs(name, directory)[1])


def read_csv(path: Path = CSV) -> dict[str, list[tuple[float, float]]]:
    """The stored ANDES modes: case -> [(freq_hz, damping_pct)]."""
    out: dict = {}
    with path.open() as fh:
        for r in csv.DictReader(line for line in fh if not line.startswith("#")):
            out.setdefault(r["case"], []).append((float(r["freq_hz"]), float(r["damping_pct"])))
    return out


def mode_differences(ref, mine) -> tuple[float, float]:
    """(max relative frequency difference, max damping difference in points), pairs in order."""
    if len(ref) != len(mine):
        raise ValueError(f"{len(ref)} reference modes, {len(mine)} ours")
    return (max(abs(fo - fa) / fa for (fa, _), (fo, _) in zip(ref, mine)),
            max(abs(zo - za) for (_, za), (_, zo) in zip(ref, mine)))


def tds_differences(name: str, directory: Path) -> dict:
    """Ours (ANDES's swing form) against the stored ANDES traces of TDS case ``name``."""
    key = f"gensal_{name}"
    ref = ac.read_traces(tds.csv_path(key))
    return tds.differences(ref, tds.ours_on(key, ref, case_dyrs(name, directory)[0], andes_form=True))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", action="store_true", help="ours against the stored CSVs (no ANDES run)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    stored = read_csv() if args.compare else {}
    rows = []
    for name in CASES:
        ref = stored[name] if args.compare else andes_modes(name, tmp)
        rows += [{"case": name, "freq_hz": f"{f:.6f}", "damping_pct": f"{z:.4f}"} for f, z in ref]
        mine = our_modes(name, tmp)
        df, dz = mode_differences(ref, mine)
        print(f"{name}: {len(ref)} modes, max df {df * 100:.1e} %, max dzeta {dz:.1e} points")  # noqa: T201
        for (fa, za), (fo, zo) in zip(ref, mine):
            print(f"   ANDES {fa:8.4f} Hz {za:7.3f} %   ours {fo:8.4f} Hz {zo:7.3f} %")  # noqa: T201
    if not args.compare:
        with CSV.open("w", newline="") as fh:
            fh.write("# ANDES 2.0 eigenvalues (ss.EIG) of kundur with GENROU X'q = Xq where ours has GENSAL "
                     "(docs/studies/andes_gensal.py)\n")
            w = csv.DictWriter(fh, ["case", "freq_hz", "damping_pct"])
            w.writeheader()
            w.writerows(rows)
        for name in TDS_CASES:
            key = f"gensal_{name}"
            t, delta, volts = tds.andes_traces(tds.andes_run(key, case_dyrs(name, tmp)[1]))
            ac.write_traces(tds.csv_path(key), f"ANDES 2.0 TDS of {RAW}, GENROU X'q = Xq where ours has GENSAL "
                            f"(case {name}): fault at bus 8 {tds.T_FAULT}-{tds.T_CLEAR} s, branch 7-8 tripped; "
                            f"written by docs/studies/andes_gensal.py", tds.on_grid(key, t, delta, volts, subset=True))
    for name in TDS_CASES:
        r = tds_differences(name, tmp)
        print(f"TDS {name}: max |d angle| {r['angle']:.2e} rad ({r['angle_at']}), "  # noqa: T201
              f"max |dV| {r['voltage']:.2e} pu ({r['voltage_at']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
