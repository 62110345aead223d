"""Documented DYR model substitutions: read a record of one model as another model's record.

Every model of the issue's list has its own file here, so no substitution is needed to import
ACTIVSg2000 or the ANDES cases.  A substitution is for a user who wants the simpler model
(comparisons with a tool that lacks one, a reduced study) or whose DYR carries a model of the
pair's first kind in a form we do not take.  The pairs (``--substitute OLD=NEW``):

``GENSAL=GENROU``
    GENROU with :math:`X'_q = X_q` and :math:`T'_{q0}` = 1 s: unsaturated, the two are the same
    machine (:math:`E'_d` loses its input and stays 0; :math:`\\psi''_q` follows GENSAL's one
    q-axis circuit; checked against ANDES in ``docs/studies/andes_gensal.py``).  Saturated they
    differ by design: GENROU saturates both axes through :math:`|\\psi''|`, GENSAL only the
    d axis through :math:`E'_q`.
``GGOV1=TGOV1``
    The GGOV1 reduction of ``docs/studies/andes_only_difference.py``: with Rselect = -1,
    K_igov = K_dgov = 0, Flag = 0 and no limit reached, :math:`\\Delta P_m = -\\frac{K_{turb}
    K_{pgov}}{1 + K_{pgov} R}\\frac{1}{1 + sT_{act}}\\frac{1 + sT_c}{1 + sT_b}\\Delta\\omega`, i.e.
    TGOV1 with :math:`R' = (1 + K_{pgov} R)/(K_{turb} K_{pgov})`, :math:`T_1 = T_{act}`,
    :math:`T_2 = T_c`, :math:`T_3 = T_b`, the valve limits V_max/V_min and :math:`D_t = D_m`.
    With other GGOV1 data (its integral and derivative action, the load limiter, the
    acceleration control) it is an approximation: each such record is named in the notes.

Every substituted record is listed in the conversion's notes with its file line.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

from cases.errors import CaseDataError
from cases.psse.dyr import MODELS, DyrData, DyrRecord

__all__ = ["SUBSTITUTIONS", "parse_substitutions", "substitute"]


def _gensal_as_genrou(p: dict, rec: DyrRecord, path) -> tuple[dict, str]:
    out = {k: p[k] for k in ("Td10", "Td20", "Tq20", "H", "D", "Xd", "Xq", "Xd1", "Xd2", "Xl", "S10", "S12")}
    out.update(Tq10=1.0, Xq1=p["Xq"])
    sat = " (saturated: GENROU saturates both axes, GENSAL the d axis only)" if p["S10"] or p["S12"] else ""
    return out, f"X'q = Xq = {p['Xq']:g}, T'q0 = 1 s{sat}"


def _ggov1_as_tgov1(p: dict, rec: DyrRecord, path) -> tuple[dict, str]:
    where = f"{path} line {rec.line}: GGOV1 at bus {rec.bus} ID '{rec.id}'"
    if not p["Kpgov"] > 0 or not p["Kturb"] > 0:
        raise CaseDataError(f"{where}: Kpgov = {p['Kpgov']:g}, Kturb = {p['Kturb']:g}: the TGOV1 substitute needs "
                            f"both > 0 (its droop is (1 + Kpgov R)/(Kturb Kpgov))")
    r = (1.0 + p["Kpgov"] * p["R"]) / (p["Kturb"] * p["Kpgov"])
    out = {"R": r, "T1": p["Tact"], "VMAX": p["Vmax"], "VMIN": p["Vmin"], "T2": p["Tc"], "T3": p["Tb"],
           "Dt": p["Dm"]}
    exact = p["Rselect"] == -1 and p["Kigov"] == 0 and p["Kdgov"] == 0 and p["Flag"] == 0
    return out, (f"R = {r:.4g}, T1 = Tact, T2 = Tc, T3 = Tb"
                 + ("" if exact else f" (an approximation: Rselect = {p['Rselect']:g}, Kigov = {p['Kigov']:g}, "
                                     f"Kdgov = {p['Kdgov']:g}, Flag = {p['Flag']:g}; exact for -1, 0, 0, 0)"))


#: ``(old model, new model)`` -> the function mapping an old record's named parameters to the new
#: model's, with a one-line note (module docstring).
SUBSTITUTIONS = {("GENSAL", "GENROU"): _gensal_as_genrou, ("GGOV1", "TGOV1"): _ggov1_as_tgov1}


def parse_substitutions(text: str | None) -> dict[str, str]:
    """``"GENSAL=GENROU,GGOV1=TGOV1"`` -> ``{"GENSAL": "GENROU", "GGOV1": "TGOV1"}``.

    Parameters
    ----------
    text : str or None
        Comma-separated ``OLD=NEW`` pairs (None or empty: no substitution).

    Returns
    -------
    dict

    Raises
    ------
    CaseDataError
        On a malformed item or a pair that is not in :data:`SUBSTITUTIONS` (the known pairs listed).
    """
    out: dict[str, str] = {}
    for item in (text or "").split(","):
        item = item.strip()
        if not item:
            continue
        old, eq, new = item.partition("=")
        old, new = old.strip().upper(), new.strip().upper()
        if not eq or not old or not new:
            raise CaseDataError(f"--substitute {item!r}: give OLD=NEW, e.g. GENSAL=GENROU")
        if (old, new) not in SUBSTITUTIONS:
            known = ", ".join(f"{a}={b}" for a, b in SUBSTITUTIONS)
            raise CaseDataError(f"--substitute {old}={new}: no documented substitution; the known ones are {known}")
        out[old] = new
    return out


def substitute(dyr: DyrData, pairs: Mapping[str, str]) -> tuple[DyrData, list[str]]:
    """``dyr`` with every record of a model in ``pairs`` read as the substitute model's record.

    Parameters
    ----------
    dyr : DyrData
        The parsed DYR file.
    pairs : mapping
        Old model -> new model, each pair in :data:`SUBSTITUTIONS` (:func:`parse_substitutions`).

    Returns
    -------
    (DyrData, list of str)
        The new records (same lines, buses, IDs) and one note per substituted record.
    """
    for old, new in pairs.items():
        if (old, new) not in SUBSTITUTIONS:
            raise CaseDataError(f"substitution {old}={new}: not documented (known: {sorted(SUBSTITUTIONS)})")
    notes, records = [], []
    for rec in dyr.records:
        new = pairs.get(rec.model)
        if new is None:
            records.append(rec)
            continue
        params, how = SUBSTITUTIONS[(rec.model, new)](rec.named(), rec, dyr.path)
        names = MODELS[new].names
        records.append(replace(rec, model=new, params=tuple(float(params[n]) for n in names)))
        notes.append(f"{dyr.path} line {rec.line}: {rec.model} at bus {rec.bus} ID '{rec.id}' read as {new} "
                     f"(--substitute {rec.model}={new}): {how}")
    return replace(dyr, records=tuple(records)), notes
