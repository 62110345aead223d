"""Every parameter of the public API is documented (after python-control's
``control/tests/docstrings_test.py``).

Scope: the functions and classes the README names by dotted path, and everything in the
``__all__`` of the modules of ``analysis.control``, ``optim`` and ``cases`` (defined there, not
re-exported).  For each, every parameter of the signature (``self``, ``*args`` and ``**kwargs``
excepted) must appear in the numpydoc ``Parameters`` (or ``Other Parameters``) section of its
docstring; a class may document its constructor in its own docstring or in ``__init__``'s, and a
data class its fields under ``Attributes``.

:data:`UNDOCUMENTED` lists what is known to be missing, per object, with the reason; the test
also fails when an entry is stale (the parameter got documented, or removed), so the list only
shrinks.
"""
from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("analysis.control", "optim", "cases")

_SECTION = re.compile(r"^(?P<indent>[ \t]*)(?P<title>[A-Z][A-Za-z ]+)\n(?P=indent)-{3,}[ \t]*$", re.M)


def documented_names(doc: str, sections=("Parameters", "Other Parameters")) -> set[str] | None:
    """Names of the entries (``name : type`` or ``a, b : type`` lines at the section's own
    indentation) of the numpydoc ``sections`` of ``doc``; ``None`` when it has none of them."""
    if not doc:
        return None
    heads = list(_SECTION.finditer(doc))
    found = None
    for k, m in enumerate(heads):
        if m.group("title").strip() not in sections:
            continue
        found = found or set()
        end = heads[k + 1].start() if k + 1 < len(heads) else len(doc)
        body = doc[m.end():end].splitlines()
        indent = len(m.group("indent"))
        for line in body:
            if not line.strip() or len(line) - len(line.lstrip()) != indent:
                continue
            head = line.split(" : ", 1)[0].strip()
            found |= {n.strip().lstrip("*") for n in head.split(",") if n.strip()}
    return found


def _modules():
    for name in PACKAGES:
        pkg = importlib.import_module(name)
        yield pkg
        for info in pkgutil.walk_packages(pkg.__path__, name + "."):
            if not info.name.endswith("__main__"):
                yield importlib.import_module(info.name)


def _readme_objects() -> dict[str, object]:
    out = {}
    for dotted in set(re.findall(r"`((?:analysis|optim|cases|modelgen)(?:\.\w+)+)`", (REPO / "README.md").read_text())):
        mod_name, _, attr = dotted.rpartition(".")
        try:
            obj = getattr(importlib.import_module(mod_name), attr)
        except (ImportError, AttributeError, ValueError):
            continue                               # a module or package name, not a function or class
        if callable(obj):
            out[dotted] = obj
    return out


def public_api() -> dict[str, object]:
    """Qualified name -> function or class, for the scope in the module docstring."""
    api = _readme_objects()
    for mod in _modules():
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name, None)
            if callable(obj) and getattr(obj, "__module__", None) == mod.__name__:
                api[f"{mod.__name__}.{name}"] = obj
    return api


def missing_parameters(obj) -> list[str]:
    """Parameters of ``obj``'s signature that its docstring does not document."""
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):                # builtins, some C extensions
        return []
    params = [p.name for p in sig.parameters.values()
              if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    if not params:
        return []
    names: set[str] = set()
    docs = [inspect.getdoc(obj) or ""]
    sections = ("Parameters", "Other Parameters")
    if inspect.isclass(obj):
        docs.append(inspect.getdoc(obj.__init__) or "" if "__init__" in vars(obj) else "")
        sections += ("Attributes",)
    for doc in docs:
        names |= documented_names(doc, sections) or set()
    return [p for p in params if p not in names]


def test_the_section_parser_on_a_numpydoc_docstring():
    doc = """Summary.

    Parameters
    ----------
    a : float
        First; a line ``b : int`` here is description, not an entry.
    c, d : int
    *e

    Returns
    -------
    f : float
    """
    assert documented_names(inspect.cleandoc(doc)) == {"a", "c", "d", "e"}
    assert documented_names("no sections") is None

    def f(a, c, d, e, g=1, *args, **kw):
        pass
    f.__doc__ = doc
    assert missing_parameters(f) == ["g"]


def test_every_public_parameter_is_documented_or_listed():
    api = public_api()
    assert len(api) > 50 and "analysis.control.design.design_tiso" in api and "cases.catalog.load_case" in api
    new, stale = [], []
    for name, obj in sorted(api.items()):
        missing = set(missing_parameters(obj))
        allowed = set(UNDOCUMENTED.get(name, ((), ""))[0])
        if allowed == {ANY}:                       # a signature under rework: any gap, but some gap
            if not missing:
                stale.append(f"{name}: every parameter is documented now")
            continue
        if missing - allowed:
            new.append(f"{name}: {sorted(missing - allowed)}")
        if allowed - missing:
            stale.append(f"{name}: {sorted(allowed - missing)}")
    stale += [f"{n}: not in the public API any more" for n in sorted(set(UNDOCUMENTED) - set(api))]
    assert not new, "undocumented parameters (add them to the docstring's Parameters section):\n" + "\n".join(new)
    assert not stale, "documented now or gone: remove from UNDOCUMENTED in tests/test_docstrings.py:\n" + \
        "\n".join(stale)


_TODO = "TODO (issue 12 item 5): parameters not yet in the docstring"
#: For an object whose signature is being changed by other work: any parameter may be missing.
ANY = "*"
_TODO_CONTROL = ("TODO (issue 12 item 5): analysis.control's signatures are being reworked (one controller/"
                 "task defaults object, issue 12 item 4); document them once they settle")
_TODO_REWORK = ("TODO (issue 12 item 5): its module is being edited by the defaults/dead-code work of "
                "issue 12 item 4; document the parameters once it lands")
_PSSE_RECORD = ("a PSS/E RAW record: its fields are the POM v33 names, listed in the record-layout table "
                "of the cases.psse.raw module docstring (plus ``line``, the record's first line)")

#: name -> (parameters allowed to be undocumented, reason).  Shrinks only: the test fails on a
#: stale entry.
UNDOCUMENTED: dict[str, tuple[tuple[str, ...], str]] = {
    "analysis.control.closed_loop.closed_loop_linear": ((ANY,), _TODO_CONTROL),
    "analysis.control.closed_loop.input_delay_of": ((ANY,), _TODO_CONTROL),
    "analysis.control.closed_loop.load_controller": ((ANY,), _TODO_CONTROL),
    "analysis.control.closed_loop.measured_plant": ((ANY,), _TODO_CONTROL),
    "analysis.control.closed_loop.save_controller": ((ANY,), _TODO_CONTROL),
    "analysis.control.closed_loop.signal_from_name": ((ANY,), _TODO_CONTROL),
    "analysis.control.conventional_sdc.LeadLagSDC": ((ANY,), _TODO_CONTROL),
    "analysis.control.conventional_sdc.residue_angle_design": ((ANY,), _TODO_CONTROL),
    "analysis.control.conventional_sdc.tune_conventional_sdc": ((ANY,), _TODO_CONTROL),
    "analysis.control.cosim.ClosedLoopRun": ((ANY,), _TODO_CONTROL),
    "analysis.control.cosim.LoopConfig": ((ANY,), _TODO_CONTROL),
    "analysis.control.cosim.run_closed_loop": ((ANY,), _TODO_CONTROL),
    "analysis.control.cosim.signal_function": ((ANY,), _TODO_CONTROL),
    "analysis.control.design.DesignResult": ((ANY,), _TODO_CONTROL),
    "analysis.control.design.design_plants": ((ANY,), _TODO_CONTROL),
    "analysis.control.design.design_tiso": ((ANY,), _TODO_CONTROL),
    "analysis.control.design.initial_tiso": ((ANY,), _TODO_CONTROL),
    "analysis.control.design.verify_controller": ((ANY,), _TODO_CONTROL),
    "analysis.control.loop_check.nonlinear_check": ((ANY,), _TODO_CONTROL),
    "analysis.control.loop_check.vsup_stats": ((ANY,), _TODO_CONTROL),
    "analysis.control.sampled.SampledLoop": ((ANY,), _TODO_CONTROL),
    "analysis.control.sampled.discretize_controller": ((ANY,), _TODO_CONTROL),
    "analysis.control.sampled.sampled_loop": ((ANY,), _TODO_CONTROL),
    "analysis.control.sampled.verify_sampled": ((ANY,), _TODO_CONTROL),
    "analysis.control.sampled.zoh": ((ANY,), _TODO_CONTROL),
    "analysis.control.spec.DesignSpec": ((ANY,), _TODO_CONTROL),
    "analysis.control.spec.LoopSpec": ((ANY,), _TODO_CONTROL),
    "analysis.dynamics.simulate.simulate": ((ANY,), _TODO_REWORK),
    "analysis.smallsignal.modal.modal_analysis": ((ANY,), _TODO_REWORK),
    "analysis.studies.case_studies.run_task": ((ANY,), _TODO_REWORK),
    "cases.model.Case": (
        ('name', 'base_mva', 'frequency_hz', 'buses', 'branches', 'machines', 'exciters', 'stabilizers',
         'svcs', 'citation', 'sweep', 'source', 'governors'),
        _TODO),
    "cases.model.Column": (
        ('name', 'unit', 'meaning', 'lo', 'hi', 'lo_open', 'default', 'integer', 'finite', 'text'),
        _TODO),
    "cases.model.check_topology": (('case',), _TODO),
    "cases.model.non_integer_rows": (('values', 'lo', 'hi'), _TODO),
    "cases.psse.dyr.Attachments": (('machines', 'issues'), _TODO),
    "cases.psse.dyr.DyrData": (('path', 'records', 'non_psse'), _TODO),
    "cases.psse.dyr.DyrRecord": (('bus', 'model', 'id', 'params', 'line', 'last_line', 'text'), _TODO),
    "cases.psse.dyr.Issue": (('severity', 'message', 'lines'), _TODO),
    "cases.psse.dyr.MachineModels": (
        ('bus', 'id', 'machine', 'exciter', 'governor', 'stabilizer', 'other', 'raw_line'),
        _TODO),
    "cases.psse.dyr.ModelSpec": (('name', 'family', 'icons', 'cons', 'source'), _TODO),
    "cases.psse.dyr.NonPsseRecord": (('fields', 'line', 'last_line'), _TODO),
    "cases.psse.dyr.parse_dyr": (('text', 'path'), _TODO),
    "cases.psse.dyr.read_dyr": (('path',), _TODO),
    "cases.psse.raw.Area": (('I', 'ISW', 'PDES', 'PTOL', 'ARNAME', 'line'), _PSSE_RECORD),
    "cases.psse.raw.Branch": (
        ('I', 'J', 'CKT', 'R', 'X', 'B', 'RATEA', 'RATEB', 'RATEC', 'GI', 'BI', 'GJ', 'BJ', 'ST', 'MET',
         'LEN', 'O1', 'F1', 'O2', 'F2', 'O3', 'F3', 'O4', 'F4', 'line'),
        _PSSE_RECORD),
    "cases.psse.raw.Bus": (
        ('I', 'NAME', 'BASKV', 'IDE', 'AREA', 'ZONE', 'OWNER', 'VM', 'VA', 'NVHI', 'NVLO', 'EVHI', 'EVLO',
         'line'),
        _PSSE_RECORD),
    "cases.psse.raw.CaseId": (
        ('IC', 'SBASE', 'REV', 'XFRRAT', 'NXFRAT', 'BASFRQ', 'title1', 'title2', 'line'),
        _PSSE_RECORD),
    "cases.psse.raw.FixedShunt": (('I', 'ID', 'STATUS', 'GL', 'BL', 'line'), _PSSE_RECORD),
    "cases.psse.raw.Generator": (
        ('I', 'ID', 'PG', 'QG', 'QT', 'QB', 'VS', 'IREG', 'MBASE', 'ZR', 'ZX', 'RT', 'XT', 'GTAP', 'STAT',
         'RMPCT', 'PT', 'PB', 'O1', 'F1', 'O2', 'F2', 'O3', 'F3', 'O4', 'F4', 'WMOD', 'WPF', 'line'),
        _PSSE_RECORD),
    "cases.psse.raw.Load": (
        ('I', 'ID', 'STATUS', 'AREA', 'ZONE', 'PL', 'QL', 'IP', 'IQ', 'YP', 'YQ', 'OWNER', 'SCALE', 'INTRPT',
         'line'),
        _PSSE_RECORD),
    "cases.psse.raw.Owner": (('I', 'OWNAME', 'line'), _PSSE_RECORD),
    "cases.psse.raw.RawData": (
        ('path', 'case', 'buses', 'loads', 'fixed_shunts', 'generators', 'branches', 'transformers', 'areas',
         'zones', 'owners', 'switched_shunts', 'unsupported'),
        _TODO),
    "cases.psse.raw.SwitchedShunt": (
        ('I', 'MODSW', 'ADJM', 'STAT', 'VSWHI', 'VSWLO', 'SWREM', 'RMPCT', 'RMIDNT', 'BINIT', 'N1', 'B1',
         'N2', 'B2', 'N3', 'B3', 'N4', 'B4', 'N5', 'B5', 'N6', 'B6', 'N7', 'B7', 'N8', 'B8', 'line'),
        _PSSE_RECORD),
    "cases.psse.raw.Transformer": (
        ('I', 'J', 'K', 'CKT', 'CW', 'CZ', 'CM', 'MAG1', 'MAG2', 'NMETR', 'NAME', 'STAT', 'O1', 'F1', 'O2',
         'F2', 'O3', 'F3', 'O4', 'F4', 'VECGRP', 'R1_2', 'X1_2', 'SBASE1_2', 'R2_3', 'X2_3', 'SBASE2_3',
         'R3_1', 'X3_1', 'SBASE3_1', 'VMSTAR', 'ANSTAR', 'WINDV1', 'NOMV1', 'ANG1', 'RATA1', 'RATB1',
         'RATC1', 'COD1', 'CONT1', 'RMA1', 'RMI1', 'VMA1', 'VMI1', 'NTP1', 'TAB1', 'CR1', 'CX1', 'CNXA1',
         'WINDV2', 'NOMV2', 'ANG2', 'RATA2', 'RATB2', 'RATC2', 'COD2', 'CONT2', 'RMA2', 'RMI2', 'VMA2',
         'VMI2', 'NTP2', 'TAB2', 'CR2', 'CX2', 'CNXA2', 'WINDV3', 'NOMV3', 'ANG3', 'RATA3', 'RATB3', 'RATC3',
         'COD3', 'CONT3', 'RMA3', 'RMI3', 'VMA3', 'VMI3', 'NTP3', 'TAB3', 'CR3', 'CX3', 'CNXA3', 'line'),
        _PSSE_RECORD),
    "cases.psse.raw.Unsupported": (('section', 'spans'), _TODO),
    "cases.psse.raw.Zone": (('I', 'ZONAME', 'line'), _PSSE_RECORD),
    "cases.psse.raw.column": (('records', 'name'), _TODO),
    "cases.psse.raw.columns": (('records',), _TODO),
    "cases.psse.raw.parse_raw": (('text', 'path'), _TODO),
    "cases.psse.raw.read_raw": (('path',), _TODO),
    "cases.psse.raw.split_fields": (('text',), _TODO),
    "optim.ico.Frame": (('A', 'B', 'C', 'B1', 'C1', 'D12', 'D21', 'D11', 'blocks'), _TODO),
    "optim.ico.brl_lmi": (('f', 'theta0', 'dP', 'dth', 'gamma', 'w', 'eps'), _TODO),
    "optim.ico.modal_basis": (('A', 'cluster_tol'), _TODO),
    "optim.ico.region_blocks": (('region', 'PA', 'P', 'N'), _TODO),
    "optim.ico.region_lmis": (('f', 'region', 'theta0', 'dP', 'dth', 'w', 'rhs', 'margin'), _TODO),
    "optim.ico.region_measure": (('region', 'A_cl', 'P'), _TODO),
    "optim.region_search.region_search": (
        ('plants', 'th0', 'mask', 'n_u', 'n_y', 'region', 'target', 'controller', 'check'),
        _TODO),
}
