"""Electromechanical modes with the exciter models, ours against ANDES 2.0 (the stored reference).

Usage::

    python docs/studies/andes_exciter_modes.py            # needs `pip install andes`; rewrites the CSV
    python docs/studies/andes_exciter_modes.py --compare  # ours against the stored CSV (no ANDES needed)

Two kinds of case, each a RAW and a DYR of ``../shared/data`` reduced to machine and exciter
records (so that governors and stabilizers, compared elsewhere, do not enter):

* the shared cases with their own exciters: ANDES's kundur (EXDC2), npcc (IEEEX1), ieee14 (EXST1;
  its ESST3A records are compound-source, not modelled here, and are dropped) and wecc (EXST1,
  ESDC2A; ESST3A dropped);
* ANDES's kundur with one exciter model on all four machines, its parameters those of the model's
  setup in ``tests/test_devices_exciters.py`` written as a DYR record, for every model ANDES
  also has (not EXPIC1, ESAC6A, SCRX, which ANDES lacks); EXAC1, ESDC2A and EXAC2 once more
  with the data that avoid ANDES's known differences (:data:`ON_KUNDUR`).

ANDES's eigenvalues (``ss.EIG``) in 0.1-2.5 Hz go to ``docs/studies/andes_exciter_modes.csv``
(case, freq_hz, damping_pct).  Ours are computed with the machines' swing equation in ANDES's
constant-torque form (``ours`` of ``docs/studies/andes_modes.py``, which removes the PSS/E speed
effect from our state matrix), so that the difference left is the exciters'.
"""
from __future__ import annotations

import argparse
import csv
import importlib.util
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
CSV = Path(__file__).resolve().parent / "andes_exciter_modes.csv"
MACHINES = ("GENROU", "GENCLS")
#: shared case -> (RAW, DYR, exciter models kept)
SHARED = {
    "kundur_exdc2": ("andes/kundur.raw", "andes/kundur_full.dyr", ("EXDC2",)),
    "npcc_ieeex1": ("andes/npcc.raw", "andes/npcc_full.dyr", ("IEEEX1",)),
    "ieee14_exst1": ("andes/ieee14.raw", "andes/ieee14.dyr", ("EXST1",)),
    "wecc_exst1_esdc2a": ("andes/wecc.raw", "andes/wecc_full.dyr", ("EXST1", "ESDC2A")),
}
#: models placed on all four kundur machines (the ones ANDES has): case -> (model, data changes);
#: EXAC1 and ESDC2A also with T_R = 0 (ANDES's feed the unfiltered V_t: their T_R lag is unused),
#: EXAC2 also with T_R = 0 and K_L = K_H (ANDES initializes its V_ref with K_L where K_H belongs)
ON_KUNDUR = {f"kundur_{m.lower()}_x4": (m, {}) for m in (
    "ESST4B", "EXST1", "ESST3A", "IEEEX1", "IEEET1", "EXDC2", "ESDC2A", "ESST1A", "EXAC2", "ESDC1A", "EXAC1", "ESAC1A")}
ON_KUNDUR["kundur_exac1_tr0_x4"] = ("EXAC1", {"TR": 0.0})
ON_KUNDUR["kundur_esdc2a_tr0_x4"] = ("ESDC2A", {"TR": 0.0})
ON_KUNDUR["kundur_exac2_tr0_klkh_x4"] = ("EXAC2", {"TR": 0.0, "KH": 0.1, "KL": 0.1, "VLR": 1000.0})


def _module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _test_setups() -> dict:
    """``SETUPS`` of ``tests/test_devices_exciters.py`` (with the test helpers it imports)."""
    for helper in ("conftest", "devicekit"):
        if helper not in sys.modules:
            _module(ROOT / "tests" / f"{helper}.py", helper)
    return _module(ROOT / "tests" / "test_devices_exciters.py", "_exciter_tests").SETUPS


def reduced_dyr(src: Path, dst: Path, keep: tuple[str, ...]) -> Path:
    """``dst``: the machine records of ``src`` and its exciter records of the models ``keep``."""
    from cases.psse.dyr import read_dyr
    dyr = read_dyr(src)
    lines = src.read_text().splitlines()
    rows = ["\n".join(lines[r.line - 1:r.last_line]) for r in dyr.records if r.model in MACHINES + keep]
    dst.write_text("\n".join(rows) + "\n")
    return dst


def kundur_with(model: str, dst: Path, changes: dict | None = None) -> Path:
    """``dst``: kundur's GENROU records and, at each machine, ``model`` with its test setup's data
    (and ``changes``)."""
    from cases.psse.dyr import MODELS, read_dyr
    data = {**_test_setups()[model.lower()].data, **(changes or {})}
    src = DATA / "andes" / "kundur_full.dyr"
    dyr = read_dyr(src)
    lines = src.read_text().splitlines()
    out = []
    for r in dyr.records:
        if r.model in MACHINES:
            out.append("\n".join(lines[r.line - 1:r.last_line]))
            values = " ".join(repr(float(data[n])) for n in MODELS[model].names)
            out.append(f"{r.bus} '{model}' {r.id} {values} /")
    dst.write_text("\n".join(out) + "\n")
    return dst


def cases(tmp: Path) -> dict[str, tuple[Path, Path]]:
    """case name -> (RAW, reduced DYR)."""
    out = {name: (DATA / raw, reduced_dyr(DATA / dyr, tmp / f"{name}.dyr", keep))
           for name, (raw, dyr, keep) in SHARED.items()}
    for name, (model, changes) in ON_KUNDUR.items():
        out[name] = (DATA / "andes" / "kundur.raw", kundur_with(model, tmp / f"{name}.dyr", changes))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", action="store_true", help="ours against the stored CSV (no ANDES run)")
    args = ap.parse_args(argv)
    machines = _module(Path(__file__).resolve().parent / "andes_modes.py", "_andes_modes")
    tmp = Path(tempfile.mkdtemp())
    stored: dict[str, list] = {}
    if args.compare:
        with CSV.open() as fh:
            for r in csv.DictReader(line for line in fh if not line.startswith("#")):
                stored.setdefault(r["case"], []).append((float(r["freq_hz"]), float(r["damping_pct"])))
    rows = []
    for name, (raw, dyr) in cases(tmp).items():
        if args.compare:
            ref = stored.get(name, [])
        else:
            try:
                ref = machines.andes_modes(raw, dyr)
            except Exception as err:        # noqa: BLE001 (an ANDES failure is reported, the rest goes on)
                print(f"{name}: ANDES failed ({type(err).__name__}: {err})")  # noqa: T201
                continue
        rows += [{"case": name, "freq_hz": f"{f:.6f}", "damping_pct": f"{z:.4f}"} for f, z in ref]
        _, mine = machines.ours(raw, dyr)
        df = max((abs(fo - fa) / fa * 100 for (fa, _), (fo, _) in zip(ref, mine)), default=float("nan"))
        dz = max((abs(zo - za) for (_, za), (_, zo) in zip(ref, mine)), default=float("nan"))
        print(f"{name}: {len(ref)} ANDES modes, {len(mine)} ours; max |df| {df:.3g} %, "  # noqa: T201
              f"max |dzeta| {dz:.3g} points")
        for (fa, za), (fo, zo) in zip(ref, mine):
            print(f"   ANDES {fa:8.4f} Hz {za:7.3f} %   ours {fo:8.4f} Hz {zo:7.3f} %")  # noqa: T201
    if not args.compare:
        with CSV.open("w", newline="") as fh:
            fh.write("# ANDES 2.0 eigenvalues (ss.EIG) in 0.1-2.5 Hz of PSS/E cases with machine and exciter "
                     "models; written by docs/studies/andes_exciter_modes.py\n")
            w = csv.DictWriter(fh, ["case", "freq_hz", "damping_pct"])
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
