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
shrinks.  :data:`UNDOCUMENTED_MODULES` names packages still being written (not checked yet).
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
        if name.startswith(tuple(f"{m}." for m in UNDOCUMENTED_MODULES)):
            continue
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
    stale += [f"{m}: no such package" for m in UNDOCUMENTED_MODULES if not any(n.startswith(m + ".") for n in api)]
    assert not new, "undocumented parameters (add them to the docstring's Parameters section):\n" + "\n".join(new)
    assert not stale, "documented now or gone: remove from UNDOCUMENTED in tests/test_docstrings.py:\n" + \
        "\n".join(stale)


#: For an object whose signature is being changed by other work: any parameter may be missing.
ANY = "*"
_TODO_CONTROL = ("TODO (issue 12 item 5): analysis.control's signatures are being reworked (one controller/"
                 "task defaults object, issue 12 item 4); document them once they settle")

#: Packages being written right now by other work: their objects are not checked yet.
UNDOCUMENTED_MODULES = {
    "cases.psse": "TODO (issue 13, PSS/E import, in progress): the RAW/DYR records carry the PSS/E POM field "
                  "names listed in the module docstrings' record-layout tables; check it once the layout settles",
}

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
}
