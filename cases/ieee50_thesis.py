"""The ``ieee50-thesis`` case: ``ieee50`` configured for the thesis's Table 2.1 (issue 11).

``ieee50`` follows PSTess ``data50m.m`` as it is; on it the thesis's critical 0.28 Hz
inter-area mode is 15.5 % damped at every point of the sweep (``docs/validation.md`` section
2).  This module applies two kinds of changes to it, kept apart:

* *modelling choices* with a source (:func:`modelling_case`): the branch resistances with the
  sign of the IEEE data (MATPOWER ``case145.m``; PST keeps ``abs(r)``), IEEE Std 421.5 ESAC4A
  sample data on the seven AC4A exciters, the data's PSS set, constant-impedance loads (thesis
  appendix A.7), the sweep balanced by the slack (bus 145) as in ``ieee50``;
* at most six *calibrated parameters* (:data:`PARAMETERS`), each bounded to a documented
  range, fitted by ``python docs/studies/calibrate_ieee50_thesis.py`` to the 6 damping ratios
  and 6 frequencies of Table 2.1 and stored in :data:`FIT_FILE`
  (``cases/ieee50_thesis_fit.toml``), which :func:`build_ieee50_thesis` reads.  The fitted
  numbers are never typed here or in the case folder.

This module only handles data (no model or analysis code): the fit itself lives in
``docs/studies/``.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cases.errors import CaseDataError
from cases.model import Case

__all__ = ["Parameter", "PARAMETERS", "FIT_FILE", "THESIS_SWEEP", "SWEPT_EXCITERS", "ESAC4A_SAMPLE", "modelling_case",
           "apply_fit", "read_fit", "build_ieee50_thesis", "check_bounds"]

#: Fitted values written by the calibration script (never edited by hand).
FIT_FILE = Path(__file__).resolve().parent / "ieee50_thesis_fit.toml"
#: The sweep of the thesis (section 2.4): only the active power of G93 and G110 changes; their
#: machine data (889 MVA base) are kept, so at 2x1900 MW each runs at 2.14 x its MVA base.
THESIS_SWEEP = {"machines": [93, 110], "p_mw": [1400, 1500, 1600, 1700, 1800, 1900],
                "balance": "slack", "default_op_mw": 1700, "rating_rule": "none", "max_loading": 2.15}
#: The machines whose exciter data the fit may change: the thesis's swept units.
SWEPT_EXCITERS = (93, 110)
#: IEEE Std 421.5 / PSS/E ESAC4A sample data (same values as cases.convert.IEEE50_AC4A_FALLBACK).
ESAC4A_SAMPLE = {"TC": 1.0, "TB": 10.0, "KA": 200.0, "TA": 0.015, "VRmax": 5.64,
                 "VRmin": -4.53, "VImax": 1.0, "VImin": -1.0, "KC": 0.0}


@dataclass(frozen=True)
class Parameter:
    """One calibrated parameter: its name, unit, meaning, documented range and the range's source.

    Attributes
    ----------
    name : str
        Key in :data:`FIT_FILE` and in the calibration script's ``--bound``/``--start``.
    unit : str
        Unit of the value (``"-"``: a factor).
    meaning : str
        What the value sets in the case.
    lower, upper : float
        The documented range; the calibration refuses bounds outside it.
    start : float
        The fit's start point (a rounded earlier fit of the same script; the fitted value is in
        :data:`FIT_FILE`, never here).
    source : str
        Where the range comes from.
    """

    name: str
    unit: str
    meaning: str
    lower: float
    upper: float
    start: float
    source: str


#: The calibrated parameters, their documented ranges and where the ranges come from.  The
#: calibration script refuses a bound outside ``[lower, upper]``.
PARAMETERS: tuple[Parameter, ...] = (
    Parameter("d_factor", "-", "d_o of the 43 classical machines as a factor of data50m.m's d_o (= H)",
              0.0, 1.0, 0.9,
              "0: classical machines without damping (SSAT/PSS/E GENCLS practice); 1: data50m.m's d_o = H"),
    Parameter("KA", "pu", "AC4A regulator gain K_A of the G93 and G110 exciters",
              100.0, 400.0, 214.0,
              "IEEE Std 421.5 ESAC4A sample K_A = 200, a factor of 2 either way"),
    Parameter("TB", "s", "AC4A lag T_B (transient gain reduction) of the G93 and G110 exciters",
              5.0, 20.0, 15.9,
              "IEEE Std 421.5 ESAC4A sample T_B = 10 s, a factor of 2 either way"),
    Parameter("TC", "s", "AC4A lead T_C of the G93 and G110 exciters",
              0.5, 2.0, 0.55,
              "IEEE Std 421.5 ESAC4A sample T_C = 1 s, a factor of 2 either way"),
    Parameter("pss_gain", "-", "gain K_S of the five data50m.m PSSs as a factor of the data's K_S",
              0.1, 1.0, 0.35,
              "1: data50m.m's K_S; down to a tenth of it (a PSS in service but detuned; the thesis's "
              "system has its PSSs installed, so not 0)"),
    Parameter("H_factor", "-", "inertia constants H of all 50 machines as one common factor of data50m.m's H",
              0.8, 1.25, 1.15,
              "1: data50m.m; +/-25 %, inside the spread of H within one class of unit (Kundur 1994, "
              "Table 3.2: 2.5-6 s for 2-pole thermal units) -- an assumed band, no published value exists "
              "for these equivalents"),
)
_BY_NAME = {p.name: p for p in PARAMETERS}


def check_bounds(bounds: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    """``bounds`` (name -> (lo, hi)) checked against the documented ranges of :data:`PARAMETERS`.

    Parameters
    ----------
    bounds : dict
        Parameter name -> (lower, upper); names not given keep their documented range.

    Raises
    ------
    CaseDataError
        An unknown parameter, ``lo >= hi``, or a bound outside the documented range (the message
        names the parameter, its range and the range's source).
    """
    out = {p.name: (p.lower, p.upper) for p in PARAMETERS}
    for name, (lo, hi) in bounds.items():
        if name not in _BY_NAME:
            raise CaseDataError(f"unknown calibrated parameter {name!r}; known: {list(_BY_NAME)}")
        p = _BY_NAME[name]
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise CaseDataError(f"parameter {name}: bounds ({lo:g}, {hi:g}) must be finite with lower < upper")
        if lo < p.lower or hi > p.upper:
            raise CaseDataError(f"parameter {name}: bounds ({lo:g}, {hi:g}) {p.unit} lie outside its documented "
                                f"range [{p.lower:g}, {p.upper:g}] ({p.source})")
        out[name] = (float(lo), float(hi))
    return out


def _ieee_impedances(case: Case, data_dir: Path) -> Case:
    """Branch r and x with the signs of MATPOWER ``case145.m`` (the IEEE data); PST keeps |r|, |x|."""
    from cases.matpower import read_matpower
    src = data_dir / "matpower" / "case145.m"
    mp = read_matpower(src)
    br, mb = case.branches, mp.branches
    same = (br.rows == mb.rows and np.array_equal(br["from_bus"], mb["from_bus"])
            and np.array_equal(br["to_bus"], mb["to_bus"]) and np.allclose(np.abs(mb["r"]), br["r"], atol=1e-12)
            and np.allclose(np.abs(mb["x"]), np.abs(br["x"]), atol=1e-12))
    if not same:
        raise CaseDataError(f"{src}: its branch list (from, to, |r|) is not data50m.m's; cannot take the signs from it")
    return case.replace(branches=br.replace(r=np.asarray(mb["r"], float).copy(), x=np.asarray(mb["x"], float).copy()))


def modelling_case(ieee50: Case, data_dir: Path) -> Case:
    """``ieee50`` with the modelling choices of the thesis case (no calibrated value applied).

    Parameters
    ----------
    ieee50 : Case
        The ``ieee50`` case as :func:`cases.convert.build_ieee50` makes it.
    data_dir : Path
        Source-data folder (holding ``matpower/case145.m``).
    """
    case = _ieee_impedances(ieee50, data_dir)
    exc = case.exciters
    if not np.all(exc["model"] == "ac4a"):
        raise CaseDataError(f"{exc.source}: the thesis case expects AC4A exciters only")
    case = case.replace(exciters=exc.replace(**{k: np.full(exc.rows, v) for k, v in ESAC4A_SAMPLE.items()}))
    return case.replace(name="ieee50-thesis", sweep=dict(THESIS_SWEEP))


def apply_fit(case: Case, values: dict[str, float], reference: Case) -> Case:
    """``case`` (from :func:`modelling_case`) with the calibrated ``values`` applied.

    Parameters
    ----------
    case : Case
        The modelling-choice case.
    values : dict
        Parameter name -> value, every name of :data:`PARAMETERS`, each within its documented range.
    reference : Case
        ``ieee50`` as converted: the data the factors refer to (d_o, K_S).
    """
    missing = sorted(set(_BY_NAME) - set(values))
    unknown = sorted(set(values) - set(_BY_NAME))
    if missing or unknown:
        raise CaseDataError(f"calibrated values: missing {missing}, unknown {unknown}")
    for name, v in values.items():
        p = _BY_NAME[name]
        if not (np.isfinite(v) and p.lower <= v <= p.upper):
            raise CaseDataError(f"calibrated {name} = {v!r} {p.unit} outside its documented range "
                                f"[{p.lower:g}, {p.upper:g}] ({p.source})")
    m = case.machines
    classical = m["model"] == "classical"
    d = np.where(classical, values["d_factor"] * reference.machines["D"], m["D"])
    exc = case.exciters
    sw = np.isin(exc["bus"], SWEPT_EXCITERS)
    exc = exc.replace(KA=np.where(sw, values["KA"], exc["KA"]), TB=np.where(sw, values["TB"], exc["TB"]),
                      TC=np.where(sw, values["TC"], exc["TC"]))
    pss = case.stabilizers.replace(KS=values["pss_gain"] * reference.stabilizers["KS"])
    h = values["H_factor"] * reference.machines["H"]
    return case.replace(machines=m.replace(D=d, H=h), exciters=exc, stabilizers=pss)


def read_fit(path: Path = FIT_FILE) -> dict:
    """The fitted-values file as a dict; ``[parameters.<name>].value`` are the values to apply.

    Parameters
    ----------
    path : Path
        The TOML file the calibration script wrote (default :data:`FIT_FILE`).
    """
    if not path.is_file():
        raise CaseDataError(f"{path}: no fitted values; run python docs/studies/calibrate_ieee50_thesis.py")
    with open(path, "rb") as fh:
        fit = tomllib.load(fh)
    if "parameters" not in fit:
        raise CaseDataError(f"{path}: no [parameters] table")
    return fit


def fitted_values(fit: dict) -> dict[str, float]:
    return {name: float(entry["value"]) for name, entry in fit["parameters"].items()}


def build_ieee50_thesis(data_dir: Path, fit_file: Path | None = None) -> tuple[Case, str, str]:
    """The thesis-configured case: ``ieee50``, the modelling choices, the fitted values of ``fit_file``.

    Parameters
    ----------
    data_dir : Path
        Source-data folder (``pstess/data50m.m``, ``matpower/case145.m``).
    fit_file : Path, optional
        The calibration script's output (default :data:`FIT_FILE`).
    """
    from cases.convert import build_ieee50  # lazy: cases.convert registers this builder
    ieee50, _, _ = build_ieee50(data_dir)
    fit = read_fit(fit_file or FIT_FILE)
    case = apply_fit(modelling_case(ieee50, data_dir), fitted_values(fit), ieee50)
    cit = dict(ieee50.citation)
    cit["derived_from"] = (cit.get("derived_from", "") + "; branch r and x signs: MATPOWER case145.m; ESAC4A sample "
                           "data on all seven exciters; calibrated values: cases/ieee50_thesis_fit.toml "
                           "(docs/studies/calibrate_ieee50_thesis.py)")
    case = case.replace(citation=cit)
    return case, readme(case, fit), ("IEEE 145-bus, 50-machine system configured for the thesis's Table 2.1 "
                                     "(data50m.m, signed r and x, ESAC4A, calibrated)")


def _table(rows: list[list[str]], head: list[str]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def readme(case: Case, fit: dict) -> str:
    """README text of the case folder, from the fit file (values, bounds, residuals, sensitivity)."""
    params = fit["parameters"]
    unit = {n: "" if p.unit == "-" else f" {p.unit}" for n, p in _BY_NAME.items()}
    prow = [[f"`{n}`", _BY_NAME[n].meaning, f"{e['value']:.4g}{unit[n]}",
             f"[{e['lower']:g}, {e['upper']:g}]", e.get("binds", "") or "no", _BY_NAME[n].source]
            for n, e in params.items()]
    res = fit.get("points", {})
    rrow = [[f"2x{op}", f"{e['thesis_damping_pct']:.2f} % @ {e['thesis_freq_hz']:.3f} Hz",
             f"{e['damping_pct']:.2f} % @ {e['freq_hz']:.3f} Hz",
             f"{e['damping_pct'] - e['thesis_damping_pct']:+.2f}", f"{e['freq_hz'] - e['thesis_freq_hz']:+.3f}"]
            for op, e in sorted(res.items(), key=lambda kv: int(kv[0]))]
    sens = fit.get("sensitivity", {})
    srow = [[r["label"]] + list(r["cells"]) for r in sens.get("rows", [])]
    info = fit.get("fit", {})
    return _README.format(
        params=_table(prow, ["parameter", "meaning", "fitted", "bounds", "bound that binds", "range from"]),
        points=_table(rrow, ["G93 & G110", "thesis Table 2.1", "ieee50-thesis", "d damping (points)", "d f (Hz)"]),
        sens=_table(srow, ["variant"] + [f"2x{op}" for op in sens.get("ops", [])]) if srow else "(not measured)",
        status=info.get("message", "?"), evals=info.get("evaluations", "?"), cost=info.get("cost", float("nan")),
        goal=info.get("goal", "?"), pss=", ".join(str(int(b)) for b in case.stabilizers["bus"]))


_README = """# ieee50-thesis: ieee50 configured for the thesis's Table 2.1

Written by `python -m cases.convert ieee50-thesis` from PSTess `data/data50m.m` (as `ieee50`, see
`cases/ieee50/README.md` for everything not listed here), MATPOWER `case145.m` (signs of r and x), and the
fitted values in `cases/ieee50_thesis_fit.toml`, which only
`python docs/studies/calibrate_ieee50_thesis.py` writes: **no number of this folder is edited by hand**.
Goal (issue 11): the thesis's critical 0.28 Hz inter-area mode (G93, G110 with G105/G106/G99 against
G137/G139/G140) within +/-1.5 damping points and +/-0.01 Hz of Table 2.1 at all six points.

## (a) Modelling choices (each with a source)
1. **Branch r and x with the signs of the IEEE data.** `data50m.m` stores |r| and |x|; the IEEE data
   (MATPOWER `case145.m`, same branch order, checked by the builder) have r < 0 on 224 and x < 0 on
   24 of the 453 branches (network-reduction equivalents of the external system). The thesis's
   SSAT data ([33] there) are the IEEE data. The signed r is what makes the mode's frequency fall
   by ~0.03 Hz over the sweep as in Table 2.1 (data50m.m's |r| gives at most 0.016 Hz); the sign of
   x alone moves it little. P gen/load at buses 134, 136, 137, 141 stay data50m.m's: the IEEE values
   there (100 x) replace the 0.28 Hz mode by a 0.45 Hz one (measured, not shipped).
2. **IEEE Std 421.5 ESAC4A sample data on all seven exciters** (the thesis, sec. 2.4: two-axis
   machines "with the IEEE AC-4 excitation system"): TC = 1.0 s, TB = 10.0 s, KA = 200,
   TA = 0.015 s, VRmax = 5.64, VRmin = -4.53, VImax/VImin = +/-1, KC = 0, TR from the file; KA, TB
   and TC of G93/G110 are calibrated (b).
3. **Sweep: only the active power of G93 and G110 changes** (thesis sec. 2.4: "characterized by
   changing the active power at bus #93 and bus #110"); their machine data, 889 MVA base, are kept
   (`rating_rule = "none"`, `max_loading = 2.15`, so 2x1900 MW is 2.14 x the rating), where
   `ieee50` raises the MVA base with P (`scale_mva_base`, which also raises H x MVA). The slack
   (G145, bus 145) balances, as in `ieee50`; the thesis does not say how it balances, and
   balancing by G137/G139/G140 instead moves the mode little (table).
4. **The PSS set of data50m.m** (PSS1A at buses {pss}; the thesis: "speed-based PSS model", Table
   2.1 "system with PSS"), K_S scaled by one calibrated factor (b).
5. **Loads: constant impedance**, as the thesis's appendix A.7 ("the linear load is considered in
   this work") and as `ieee50`. The table's two `zip` rows measure the alternative (the `zip` load
   model drawing the same power at the power-flow voltage, Q constant impedance, P constant
   current or constant power): the damping falls less steeply with the transfer.
6. **Classical machines' damping d_o and all machines' H** stay data50m.m's up to one calibrated
   common factor each (b): data50m.m gives d_o = H on every classical machine, which SSAT-style data
   do not carry.

Measured effect on Table 2.1 (`python docs/studies/calibrate_ieee50_thesis.py` prints this table;
critical mode found by shape, damping % @ Hz; the rows (1)-(3) add one choice each to `ieee50`,
the rows after the case change one thing of it):

{sens}

## (b) Calibrated parameters
Fitted by `scipy.optimize.least_squares` on the 6 damping ratios (weight 1/1.5 point) and 6
frequencies (weight 1/0.01 Hz) of Table 2.1 by `python docs/studies/calibrate_ieee50_thesis.py`
(default start and budget); {evals} evaluations, cost {cost:.4g}, {status}. A bound "binds" when
the value lies within 1 % of the range from it: there the documented range, not Table 2.1, holds
the fit.

{params}

## Table 2.1: thesis vs this case
{points}

{goal}

## Everything else
Network (but for the signs of r and x), machine models, SVC and PMU placement as in `ieee50` (its
README).
"""
