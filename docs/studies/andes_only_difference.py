"""EXPIC1, ESAC6A and GGOV1, which ANDES 2.0 lacks, against the ANDES model each reduces to (issue 13 item 5).

Usage::

    python docs/studies/andes_only_difference.py [CASE ...]            # needs ANDES; rewrites the CSVs
    python docs/studies/andes_only_difference.py --compare [CASE ...]  # ours against the stored CSVs

Each case is ANDES's kundur (``../shared/data/andes/kundur.raw`` and the GENROU records of
``kundur_full.dyr``) with one exciter or governor on all four machines: ours has the model under
test, ANDES the model it reduces to (AC8B for the exciters, TGOV1 for GGOV1), so that this model
is the only difference.  Compared: every mode in 0.1-2.5 Hz (ANDES's ``ss.EIG`` against ours with
ANDES's constant-torque swing equation, as in ``andes_modes.py``), stored in
``docs/studies/andes_only_difference.csv``; and the fault of ``andes_tds.py``'s kundur cases (bus 8
through 1e-4j pu, 1.0-1.1 s, line 7-8 tripped, 10 s at 1/120 s, angles relative to G1), ANDES's
traces stored in ``docs/studies/andes_only_difference_tds_<case>.csv``.

**The reductions.**  ANDES's AC8B (PSS/E's ESAC8B) is
:math:`V_i = V_{ref} + V_s - \\frac{V_t}{1+sT_R}`, a PID
:math:`(k_P + k_I/s + \\frac{s k_D}{1+sT_d})V_i` (anti-windup by tracking, limits
[V_Pmin, V_Pmax]), the regulator :math:`V_R = \\frac{K_A}{1+sT_A}` of it (anti-windup [V_Rmin,
V_Rmax]), the exciter :math:`T_E \\dot V_E = V_R - V_{FE}`, :math:`V_{FE} = K_E V_E + B(V_E -
A)^2 + K_D X_{ad}I_{fd}`, :math:`E_{fd} = V_E F_{EX}(K_C X_{ad}I_{fd}/V_E)` (IEEE 421.5 Annex D).

* **EXPIC1** (``modelgen/devices/expic1.py``): :math:`V_A = K_A\\frac{1+sT_{A1}}{s} e
  = (K_A T_{A1} + K_A/s)\\,e`, then :math:`\\frac{1+sT_{A3}}{1+sT_{A2}}\\frac{1}{1+sT_{A4}}`,
  rate feedback :math:`\\frac{sK_F}{(1+sT_{F1})(1+sT_{F2})}` from V_R, the source
  :math:`V_B` (1 for K_P = 0), :math:`T_E\\dot E_{fd} = V_B V_R - (K_E + S_E)E_{fd}`.  With
  T_A2 = T_A3 = 0 (filter 1), K_F = 0, K_P = K_I = 0 (V_B = 1) and T_E > 0 it is
  :math:`T_E\\dot E_{fd} = \\frac{1}{1+sT_{A4}}(K_A T_{A1} + K_A/s)e - (K_E + S_E)E_{fd}`:
  AC8B with k_P = K_A T_A1, k_I = K_A, k_D = 0, its K_A = 1, T_A = T_A4, K_C = K_D = 0
  (F_EX = 1, E_fd = V_E) and the same K_E and saturation (both B(E - A)^2).  Exact while no limit
  is reached (the limits are set out of reach: EXPIC1's are non-windup, AC8B's anti-windup).
* **ESAC6A** (``modelgen/devices/esac6a.py``): :math:`K_A\\frac{1+sT_K}{1+sT_A}`, then
  :math:`\\frac{1+sT_C}{1+sT_B}`, minus V_H, the same exciter, F_EX, K_C, K_D and saturation as
  AC8B.  With T_K = 0, T_C = T_B (lead-lag 1) and V_H = 0 (V_FE below V_FELIM, so the limiter's
  output is clamped at 0) it is :math:`\\frac{K_A}{1+sT_A}` into that exciter: AC8B with k_P = 1,
  k_I = k_D = 0 and the same K_A, T_A, T_E, K_E, K_C, K_D, saturation.  Its V_R limits
  (:math:`V_t V_{Rmax}`) and AC8B's are not reached.

* **GGOV1** (``modelgen/devices/ggov1.py``), with Rselect = -1 (droop on the governor output
  f_sr), K_igov = K_dgov = 0, Flag = 0, no deadband, K_imw = 0, D_m = 0, T_eng = 0 and every limit
  (error, valve, rates, load limit L_dref) out of reach: :math:`f_{sr} = K_{pgov}(P_{ref} - \\Delta\\omega
  - R f_{sr}) + x_i` with x_i constant, so :math:`\\Delta f_{sr} = -\\frac{K_{pgov}}{1 + K_{pgov}R}\\Delta\\omega`;
  the actuator :math:`\\frac{1}{1+sT_{act}}`, the fuel flow :math:`w_f = x_a`, the turbine
  :math:`\\Delta P_m = K_{turb}\\frac{1+sT_c}{1+sT_b}\\Delta w_f`.  TGOV1 is
  :math:`\\Delta P_m = -\\frac{1}{R_t}\\frac{1}{1+sT_1}\\frac{1+sT_2}{1+sT_3}\\Delta\\omega - D_t\\Delta\\omega`:
  equal with :math:`1/R_t = K_{turb}K_{pgov}/(1 + K_{pgov}R)`, T_1 = T_act, T_2 = T_c, T_3 = T_b,
  D_t = 0 (kundur's TGOV1 time constants; K_turb = 1.5, K_pgov = 10, R = 0.05 give R_t = 0.1).  The
  load limiter, temperature and power transducer states are decoupled real modes (the low-value
  gate passes f_srn).  Both take P_m as the torque (ANDES's swing form on our machines).

The "features on" rows use the non-reducing data of ``tests/test_devices_exciters.py``'s setups
(EXPIC1: the filter T_A2 = 0.2, T_A3 = 0.1 s and the rate feedback K_F = 0.05, T_F2 = 0.1 s;
ESAC6A: T_K = 2, T_B = 0.15, T_C = 0.9 s; GGOV1: K_igov = 2 and Flag = 1) against the same ANDES
model, so they must depart; ``esac6a_limited`` is the reduced ESAC6A with its regulator limit
(9 pu) reached during the fault: ours clamps V_A (windup, as documented in esac6a.py), AC8B's lag
is anti-windup.
"""
from __future__ import annotations

import argparse
import csv
import importlib.util
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import andes_common as ac  # noqa: E402

HERE = Path(__file__).resolve().parent
CSV = HERE / "andes_only_difference.csv"
WIDE = 99.0
SAT_DC = {"E1": 2.5, "SE1": 0.05, "E2": 3.4, "SE2": 0.3}
SAT_AC = {"E1": 3.5, "SE1": 0.02, "E2": 4.5, "SE2": 0.1}
#: ANDES 2.0's AC8B DYR fields (its io/psse-dyr.yaml)
AC8B_FIELDS = ("TR", "kP", "kI", "kD", "Td", "VPMAX", "VPMIN", "VRMAX", "VRMIN", "VFEMAX", "VEMIN", "TA", "KA",
               "TE", "KC", "KD", "KE", "E1", "SE1", "E2", "SE2")

_EXPIC1 = {"TR": 0.02, "KA": 3.0, "TA1": 1.0, "VR1": WIDE, "VR2": -WIDE, "TA2": 0.0, "TA3": 0.0, "TA4": 0.05,
           "VRMAX": WIDE, "VRMIN": -WIDE, "KF": 0.0, "TF1": 1.0, "TF2": 0.0, "EFDMAX": WIDE, "EFDMIN": -WIDE,
           "KE": 1.0, "TE": 0.5, **SAT_DC, "KP": 0.0, "KI": 0.0, "KC": 0.0}
_EXPIC1_AC8B = {"TR": 0.02, "kP": 3.0 * 1.0, "kI": 3.0, "kD": 0.0, "Td": 0.01, "VPMAX": WIDE, "VPMIN": -WIDE,
                "VRMAX": WIDE, "VRMIN": -WIDE, "VFEMAX": WIDE, "VEMIN": 0.0, "TA": 0.05, "KA": 1.0, "TE": 0.5,
                "KC": 0.0, "KD": 0.0, "KE": 1.0, **SAT_DC}
_ESAC6A = {"TR": 0.02, "KA": 20.0, "TA": 0.1, "TK": 0.0, "TB": 0.0, "TC": 0.0, "VAMAX": WIDE, "VAMIN": -WIDE,
           "VRMAX": WIDE, "VRMIN": -WIDE, "TE": 1.0, "VFELIM": 10.0, "KH": 2.0, "VHMAX": 10.0, "TH": 0.1, "TJ": 0.05,
           "KC": 0.1, "KD": 0.5, "KE": 1.0, **SAT_AC}
_ESAC6A_AC8B = {"TR": 0.02, "kP": 1.0, "kI": 0.0, "kD": 0.0, "Td": 0.01, "VPMAX": WIDE, "VPMIN": -WIDE,
                "VRMAX": WIDE, "VRMIN": -WIDE, "VFEMAX": WIDE, "VEMIN": 0.0, "TA": 0.1, "KA": 20.0, "TE": 1.0,
                "KC": 0.1, "KD": 0.5, "KE": 1.0, **SAT_AC}

_GGOV1 = {"Rselect": -1, "Flag": 0, "R": 0.05, "Tpelec": 1.0, "maxerr": WIDE, "minerr": -WIDE, "Kpgov": 10.0,
          "Kigov": 0.0, "Kdgov": 0.0, "Tdgov": 1.0, "Vmax": WIDE, "Vmin": -WIDE, "Tact": 0.49, "Kturb": 1.5,
          "Wfnl": 0.2, "Tb": 7.0, "Tc": 2.1, "Teng": 0.0, "Tfload": 3.0, "Kpload": 2.0, "Kiload": 0.67,
          "Ldref": WIDE, "Dm": 0.0, "Ropen": WIDE, "Rclose": -WIDE, "Kimw": 0.0, "Aset": WIDE, "Ka": 10.0,
          "Ta": 0.1, "Trate": 0.0, "db": 0.0, "Tsa": 4.0, "Tsb": 5.0, "Rup": WIDE, "Rdown": -WIDE}
#: TGOV1 with 1/R = K_turb K_pgov/(1 + K_pgov R) = 1.5 * 10/1.5 = 10, T1 = T_act, T2 = T_c, T3 = T_b, D_t = D_m
_GGOV1_TGOV1 = {"R": 0.1, "T1": 0.49, "VMAX": WIDE, "VMIN": -WIDE, "T2": 2.1, "T3": 7.0, "Dt": 0.0}
TGOV1_FIELDS = ("R", "T1", "VMAX", "VMIN", "T2", "T3", "Dt")

#: case -> (our model, its data, ANDES's model, its DYR fields, its data); ``reduces``: whether the data
#: reduce exactly
CASES = {
    "expic1_reduced": dict(model="EXPIC1", ours=_EXPIC1, andes=_EXPIC1_AC8B, reduces=True),
    "expic1_features": dict(model="EXPIC1", ours={**_EXPIC1, "TA2": 0.2, "TA3": 0.1, "KF": 0.05, "TF2": 0.1},
                            andes=_EXPIC1_AC8B, reduces=False),
    "esac6a_reduced": dict(model="ESAC6A", ours=_ESAC6A, andes=_ESAC6A_AC8B, reduces=True),
    # the regulator limit reached during the fault: ours clamps V_A (windup), AC8B's lag is anti-windup
    "esac6a_limited": dict(model="ESAC6A", ours={**_ESAC6A, "VAMAX": 9.0, "VAMIN": -9.0},
                           andes={**_ESAC6A_AC8B, "VRMAX": 9.0, "VRMIN": -9.0}, reduces=False),
    "esac6a_features": dict(model="ESAC6A", ours={**_ESAC6A, "TK": 2.0, "TB": 0.15, "TC": 0.9},
                            andes=_ESAC6A_AC8B, reduces=False),
    "ggov1_reduced": dict(model="GGOV1", ours=_GGOV1, andes_model="TGOV1", andes=_GGOV1_TGOV1, reduces=True),
    # the PID's integral action on (K_igov = 2/s: the valve returns to where the droop on f_sr puts it
    # more slowly) and the fuel flow times the speed (Flag = 1)
    "ggov1_features": dict(model="GGOV1", ours={**_GGOV1, "Kigov": 2.0, "Flag": 1}, andes_model="TGOV1",
                           andes=_GGOV1_TGOV1, reduces=False),
}
RAW = ac.DATA / "andes" / "kundur.raw"


def _module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


_modes = _module(HERE / "andes_modes.py", "_andes_modes_for_only_difference")
_tds = _module(HERE / "andes_tds.py", "_andes_tds_for_only_difference")


def kundur_dyr(dst: Path, model: str, fields, data: dict) -> Path:
    """``dst``: kundur's GENROU records and at each machine a ``model`` record of ``data`` in the
    order ``fields``."""
    from cases.psse.dyr import read_dyr
    src = ac.DATA / "andes" / "kundur_full.dyr"
    lines = src.read_text().splitlines()
    out = []
    for r in read_dyr(src).records:
        if r.model == "GENROU":
            out.append("\n".join(lines[r.line - 1:r.last_line]))
            out.append(f"{r.bus} '{model}' {r.id} " + " ".join(repr(float(data[n])) for n in fields) + " /")
    dst.write_text("\n".join(out) + "\n")
    return dst


def case_dyrs(name: str, directory: Path) -> tuple[Path, Path]:
    """(our DYR, ANDES's DYR) of the case."""
    from cases.psse.dyr import MODELS
    c = CASES[name]
    ours = kundur_dyr(directory / f"{name}_ours.dyr", c["model"], MODELS[c["model"]].names, c["ours"])
    model = c.get("andes_model", "AC8B")
    theirs = kundur_dyr(directory / f"{name}_andes.dyr", model, {"AC8B": AC8B_FIELDS, "TGOV1": TGOV1_FIELDS}[model],
                        c["andes"])
    return ours, theirs


def tds_csv(name: str) -> Path:
    return HERE / f"andes_only_difference_tds_{name}.csv"


def _register_tds(name: str) -> None:
    _tds.CASES[name] = dict(raw="andes/kundur.raw", dyr="andes/kundur_full.dyr",
                            models=("GENROU", CASES[name].get("andes_model", "AC8B")),
                            fault_bus=8, trip=(7, 8), reference=1)


def our_modes(name: str, directory: Path) -> list[tuple[float, float]]:
    """Our modes in 0.1-2.5 Hz, ANDES's swing form."""
    return _modes.ours(RAW, case_dyrs(name, directory)[0])[1]


def mode_differences(ref: list, mine: list) -> tuple[int, float, float]:
    """(number of modes, max |Δf| %, max |Δζ| points); the counts must agree."""
    if len(ref) != len(mine):
        raise ValueError(f"{len(ref)} ANDES modes against {len(mine)} ours in 0.1-2.5 Hz")
    df = max(abs(fo - fa) / fa * 100 for (fa, _), (fo, _) in zip(ref, mine))
    dz = max(abs(zo - za) for (_, za), (_, zo) in zip(ref, mine))
    return len(ref), df, dz


def inter_area(modes: list, f_min: float = 0.5) -> tuple[float, float]:
    """kundur's inter-area mode: the lowest-frequency mode above ``f_min`` Hz (its exciter modes
    lie below 0.3 Hz or are damped by more than 20 %, its local modes near 1.1 Hz)."""
    return min((m for m in modes if m[0] > f_min and m[1] < 20.0), key=lambda m: m[0])


def tds_differences(name: str, directory: Path) -> dict:
    """Ours (ANDES's swing form) against the stored ANDES traces: max angle (rad), voltage (pu)."""
    _register_tds(name)
    ref = ac.read_traces(tds_csv(name))
    return _tds.differences(ref, _tds.ours_on(name, ref, case_dyrs(name, directory)[0], andes_form=True))


def stored_modes() -> dict[str, list]:
    out: dict[str, list] = {}
    with CSV.open() as fh:
        for r in csv.DictReader(line for line in fh if not line.startswith("#")):
            out.setdefault(r["case"], []).append((float(r["freq_hz"]), float(r["damping_pct"])))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", help=f"cases (default all: {', '.join(CASES)})")
    ap.add_argument("--compare", action="store_true", help="ours against the stored CSVs (no ANDES run)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    names = args.cases or list(CASES)
    stored = stored_modes() if args.compare or CSV.exists() else {}
    for name in names:
        if name not in CASES:
            ap.error(f"unknown case {name!r}; cases: {', '.join(CASES)}")
        ours_dyr, andes_dyr = case_dyrs(name, tmp)
        if args.compare:
            ref = stored[name]
        else:
            ref = _modes.andes_modes(RAW, andes_dyr)
            stored[name] = ref
            _register_tds(name)
            t, delta, volts = _tds.andes_traces(_tds.andes_run(name, andes_dyr))
            ac.write_traces(tds_csv(name), f"ANDES 2.0 TDS of andes/kundur.raw + GENROU x4 + "
                            f"{CASES[name].get('andes_model', 'AC8B')} x4 ({name}): "
                            f"fault at bus 8 1.0-1.1 s, branch 7-8 tripped; written by "
                            f"docs/studies/andes_only_difference.py", _tds.on_grid(name, t, delta, volts, subset=False))
        mine = our_modes(name, tmp)
        if len(ref) == len(mine):
            n, df, dz = mode_differences(ref, mine)
            modes = f"{n} modes, max |df| {df:.2g} %, max |dzeta| {dz:.2g} points"
        else:
            modes = f"{len(ref)} ANDES modes, {len(mine)} ours"
        (fa, za), (fo, zo) = inter_area(ref), inter_area(mine)
        modes += f"; inter-area mode ANDES {fa:.4f} Hz {za:.3f} %, ours {fo:.4f} Hz {zo:.3f} %"
        r = tds_differences(name, tmp)
        print(f"{name:16s} {modes}; TDS max |d angle| {r['angle']:.2e} rad ({r['angle_at']}), "  # noqa: T201
              f"max |dV| {r['voltage']:.2e} pu ({r['voltage_at']})")
        for (fa, za), (fo, zo) in zip(ref, mine):
            print(f"   ANDES {fa:8.4f} Hz {za:7.3f} %   ours {fo:8.4f} Hz {zo:7.3f} %")  # noqa: T201
    if not args.compare:
        with CSV.open("w", newline="") as fh:
            fh.write("# ANDES 2.0 eigenvalues (ss.EIG) in 0.1-2.5 Hz of kundur with AC8B x4 (TGOV1 x4) standing in "
                     "for EXPIC1, ESAC6A (GGOV1); written by docs/studies/andes_only_difference.py\n")
            w = csv.DictWriter(fh, ["case", "freq_hz", "damping_pct"])
            w.writeheader()
            w.writerows({"case": k, "freq_hz": f"{f:.6f}", "damping_pct": f"{z:.4f}"}
                        for k in CASES if k in stored for f, z in stored[k])
    return 0


if __name__ == "__main__":
    sys.exit(main())
