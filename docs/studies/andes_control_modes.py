"""Electromechanical modes with the governor and stabilizer models, ours against ANDES 2.0 (the stored reference).

Usage::

    python docs/studies/andes_control_modes.py            # needs `pip install andes`; rewrites the CSV
    python docs/studies/andes_control_modes.py --compare  # ours against the stored CSV (no ANDES needed)

ANDES's kundur (``../shared/data/andes``) with its GENROU records and one governor or stabilizer
model on all four machines, its parameters those of the model's setup in
``tests/test_devices_control.py`` written as a DYR record (:data:`CASES`):

* governors on the machines alone (no exciter: constant field voltage), so that what differs is the
  governor's: IEEEG1 with its high-pressure fractions only (ANDES sends only P_HP to a machine without
  a second one; ``_lp``: with low-pressure fractions too, which ours sends to the same machine),
  HYGOV (ANDES's differs from PSS/E's diagram: its integral gain is 1 instead of :math:`1/(rT_r)`,
  and its gate, flow, limits and turbine damping are on the system base, where the nonlinear water
  column linearizes at another gate; ``_andes_form``: ours with the data that make PSS/E's HYGOV
  ANDES's, :data:`HYGOV_ANDES_FORM`);
* stabilizers behind IEEEX1 exciters (a model both tools share exactly,
  ``docs/studies/andes_exciter_modes.py``): IEEEST on the speed, ST2CUT on the speed and the
  electrical power.

ANDES's eigenvalues (``ss.EIG``) in 0.1-2.5 Hz go to ``docs/studies/andes_control_modes.csv``
(case, freq_hz, damping_pct).  Ours are computed with the machines' swing equation in ANDES's
constant-torque form (``ours`` of ``docs/studies/andes_modes.py``), so that the difference left is
the governors' and stabilizers'.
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
CSV = Path(__file__).resolve().parent / "andes_control_modes.csv"

_HP_ONLY = {"K1": 0.3, "K2": 0.0, "K3": 0.3, "K4": 0.0, "K5": 0.3, "K6": 0.0, "K7": 0.1, "K8": 0.0}
#: kundur settings of the stabilizers (in the range of kundur2's PSS1A)
_IEEEST = {"MODE": 1, "A1": 0.01, "A2": 0.0, "A3": 0.0, "A4": 0.0, "A5": 0.0, "A6": 0.0, "T1": 0.05, "T2": 0.01,
           "T3": 0.05, "T4": 0.01, "T5": 10.0, "T6": 10.0, "KS": 10.0, "VCU": 0.0, "VCL": 0.0}
_ST2CUT = {"K1": 10.0, "T1": 0.02, "K2": -0.2, "T2": 0.05, "T3": 10.0, "T4": 10.0, "T5": 0.05, "T6": 0.01,
           "T7": 0.05, "T8": 0.01, "T9": 0.0, "T10": 0.0}
#: ANDES's HYGOV on a machine of base S_n under a system base S_b is PSS/E's with, k = S_n/S_b (9 on
#: kundur): the water starting time and the turbine damping times k (its gate and flow are k times
#: the machine's) and r T_r = k (its integral gain is 1 on the system-base gate)
_K = 900.0 / 100.0
HYGOV_ANDES_FORM = {"TW": 1.25 * _K, "Dturb": 0.5 * _K, "Tr": _K / 0.3}
#: case -> (model, changes to its test setup's data, exciter model under it or None, further changes
#: for ours only: ANDES runs the data without them)
CASES = {
    "kundur_ieeeg1_x4": ("IEEEG1", _HP_ONLY, None, {}),
    "kundur_ieeeg1_lp_x4": ("IEEEG1", {}, None, {}),
    "kundur_hygov_x4": ("HYGOV", {}, None, {}),
    "kundur_hygov_andes_form_x4": ("HYGOV", {}, None, HYGOV_ANDES_FORM),
    "kundur_ieeest_x4": ("IEEEST", _IEEEST, "IEEEX1", {}),
    "kundur_st2cut_x4": ("ST2CUT", _ST2CUT, "IEEEX1", {}),
}


def _module(path: Path, name: str):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _setups(tests: str) -> dict:
    """``SETUPS`` of ``tests/<tests>.py`` (with the test helpers it imports)."""
    for helper in ("conftest", "devicekit"):
        _module(ROOT / "tests" / f"{helper}.py", helper)
    return _module(ROOT / "tests" / f"{tests}.py", f"_{tests}").SETUPS


def _record(bus: int, ident: str, model: str, data: dict) -> str:
    from cases.psse.dyr import MODELS
    return f"{bus} '{model}' {ident} " + " ".join(repr(float(data[n])) for n in MODELS[model].names) + " /"


def kundur_with(model: str, dst: Path, changes: dict, exciter: str | None) -> Path:
    """``dst``: kundur's GENROU records and, at each machine, ``exciter`` (its test setup's data) and
    ``model`` with its test setup's data and ``changes``."""
    from cases.psse.dyr import read_dyr
    data = {**_setups("test_devices_control")[model.lower()].data, **changes}
    src = DATA / "andes" / "kundur_full.dyr"
    lines = src.read_text().splitlines()
    out = []
    for r in read_dyr(src).records:
        if r.model == "GENROU":
            out.append("\n".join(lines[r.line - 1:r.last_line]))
            if exciter:
                out.append(_record(r.bus, r.id, exciter, _setups("test_devices_exciters")[exciter.lower()].data))
            out.append(_record(r.bus, r.id, model, data))
    dst.write_text("\n".join(out) + "\n")
    return dst


def cases(tmp: Path) -> dict[str, tuple[Path, Path, Path]]:
    """case name -> (RAW, DYR for ANDES, DYR for ours)."""
    out = {}
    for name, (model, changes, exc, ours) in CASES.items():
        dyr = kundur_with(model, tmp / f"{name}.dyr", changes, exc)
        out[name] = (DATA / "andes" / "kundur.raw", dyr,
                     kundur_with(model, tmp / f"{name}_ours.dyr", {**changes, **ours}, exc) if ours else dyr)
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
    for name, (raw, dyr, dyr_ours) in cases(tmp).items():
        ref = stored.get(name, []) if args.compare else machines.andes_modes(raw, dyr)
        rows += [{"case": name, "freq_hz": f"{f:.6f}", "damping_pct": f"{z:.4f}"} for f, z in ref]
        _, mine = machines.ours(raw, dyr_ours)
        df = max((abs(fo - fa) / fa * 100 for (fa, _), (fo, _) in zip(ref, mine)), default=float("nan"))
        dz = max((abs(zo - za) for (_, za), (_, zo) in zip(ref, mine)), default=float("nan"))
        print(f"{name}: {len(ref)} ANDES modes, {len(mine)} ours; max |df| {df:.3g} %, "  # noqa: T201
              f"max |dzeta| {dz:.3g} points")
        for (fa, za), (fo, zo) in zip(ref, mine):
            print(f"   ANDES {fa:8.4f} Hz {za:7.3f} %   ours {fo:8.4f} Hz {zo:7.3f} %")  # noqa: T201
    if not args.compare:
        with CSV.open("w", newline="") as fh:
            fh.write("# ANDES 2.0 eigenvalues (ss.EIG) in 0.1-2.5 Hz of kundur with governor or stabilizer "
                     "models; written by docs/studies/andes_control_modes.py\n")
            w = csv.DictWriter(fh, ["case", "freq_hz", "damping_pct"])
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
