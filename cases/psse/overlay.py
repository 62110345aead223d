"""What PSS/E files lack, as a small TOML overlay on an imported case; and writing the case folder.

The overlay (any of its sections may be absent)::

    # SVCs to add: one table per SVC, the columns of svcs.csv (FORMAT.md: bus, model, and the
    # model's parameter columns)
    [[svc]]
    bus = 5
    model = "svc_type1"
    mva_base = 100.0
    Bmax = 1.0
    Bmin = -1.0
    K = 100.0
    T5 = 0.05

    # the PMU placement written to pmus.txt (read by analysis.estimation.pmu.case_placement)
    [pmus]
    buses = [1, 2, 5]
    source = "utility placement 2024"     # optional, quoted in pmus.txt

    # the operating-point sweep of case.toml (keys and rules of cases/FORMAT.md)
    [sweep]
    machines = [2, 3]
    p_mw = [100, 150, 200]
    balance = "slack"
    default_op_mw = 150
    rating_rule = "scale_mva_base"
    max_loading = 1.0

:func:`apply_overlay` returns the case with the SVCs and the sweep added (validated as every
case is) and the PMU buses (checked to be buses of the case); an unknown section or key is an
error naming the file and the key.  :func:`write_psse_case` is ``python -m cases.convert --raw
FILE [--dyr FILE] [--overlay FILE] --out DIR``: the converted case as a case folder, with a
README listing the conversion report.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from cases.errors import CaseDataError
from cases.files import read_user_text
from cases.model import Case, Table

__all__ = ["apply_overlay", "read_overlay", "write_psse_case", "OVERLAY_SECTIONS"]

#: The sections an overlay may have.
OVERLAY_SECTIONS = ("svc", "pmus", "sweep")


def read_overlay(path: str | Path) -> dict:
    """The overlay TOML as a dict (sections checked by name)."""
    text = read_user_text(path, "overlay file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseDataError(f"{path}: not valid TOML ({exc})") from None
    unknown = sorted(set(data) - set(OVERLAY_SECTIONS))
    if unknown:
        raise CaseDataError(f"{path}: unknown section(s) {unknown}; an overlay has {list(OVERLAY_SECTIONS)}")
    return data


def apply_overlay(case: Case, overlay: dict, source: str = "<overlay>") -> tuple[Case, list[int]]:
    """``(case with the overlay's SVCs and sweep, PMU buses)`` (see the module docstring)."""
    svcs = overlay.get("svc", [])
    if not isinstance(svcs, list) or not all(isinstance(s, dict) for s in svcs):
        raise CaseDataError(f"{source}: [[svc]] must be a list of tables (one [[svc]] per SVC)")
    changes: dict = {}
    if svcs:
        old = case.svcs
        keys = list(dict.fromkeys(["bus", "model", *old, *(k for s in svcs for k in s)]))
        cols = {k: [old[k][i] if k in old else (math.nan if k not in ("bus", "model") else None)
                    for i in range(old.rows)] for k in keys}
        for k, s in enumerate(svcs, start=1):
            for need in ("bus", "model"):
                if need not in s:
                    raise CaseDataError(f"{source}: SVC {k}: {need!r} missing")
            rating = s.get("mva_base")
            if rating is not None and (isinstance(rating, bool) or not isinstance(rating, (int, float))
                                       or not rating > 0):
                raise CaseDataError(f"{source}: SVC {k} (bus {s['bus']}): mva_base = {rating!r}, the rating "
                                    f"must be > 0 MVA")
            for key in keys:
                cols[key].append(s.get(key, math.nan))
        changes["svcs"] = Table("svcs", cols, source)
    if "sweep" in overlay:
        if not isinstance(overlay["sweep"], dict):
            raise CaseDataError(f"{source}: [sweep] must be a table")
        changes["sweep"] = dict(overlay["sweep"])
    new = case.replace(**changes) if changes else case
    pmus = overlay.get("pmus", {})
    if not isinstance(pmus, dict) or set(pmus) - {"buses", "source"}:
        raise CaseDataError(f"{source}: [pmus] takes 'buses' (a list of bus numbers) and 'source'")
    buses = pmus.get("buses", [])
    known = set(int(b) for b in new.buses["number"])
    bad = [b for b in buses if not isinstance(b, int) or b not in known]
    if bad:
        raise CaseDataError(f"{source}: [pmus] buses {bad[:8]} are not buses of case {new.name}")
    if buses:            # carried in memory too (a --raw --overlay run writes no pmus.txt)
        new = new.replace(pmus=tuple(int(b) for b in buses))
    return new, list(buses)


def write_psse_case(raw_path, dyr_path, out, *, overlay_path=None, on_unsupported: str = "error",
                    targets=None) -> Path:
    """Convert RAW (+ DYR), apply the overlay, write the case folder ``out``; returns ``out``."""
    from cases.convert import write_placement
    from cases.psse.convert import convert_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    from cases.store import write_case
    raw = read_raw(raw_path)
    dyr = read_dyr(dyr_path) if dyr_path else None
    out = Path(out)
    conv = convert_psse(raw, dyr, on_unsupported=on_unsupported, targets=targets, name=out.name)
    case, pmus = conv.case, []
    if overlay_path:
        case, pmus = apply_overlay(conv.case, read_overlay(overlay_path), str(overlay_path))
    lines = [f"# {case.name}", "", f"Converted by `python -m cases.convert --raw` from `{raw_path}`"
             + (f" and `{dyr_path}`" if dyr_path else "") + (f" with the overlay `{overlay_path}`" if overlay_path
                                                               else "") + " (cases/psse/convert.py).", "",
             f"- {conv.summary()}"] + [f"- {n}" for n in conv.notes]
    folder = write_case(case, out, "\n".join(lines) + "\n", title=f"PSS/E case {Path(str(raw_path)).name}")
    if pmus:
        write_placement(folder, (overlay_path and read_overlay(overlay_path).get("pmus", {}).get("source"))
                        or f"the overlay {overlay_path}", pmus)
    return folder
