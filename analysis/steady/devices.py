"""Which device of a case plays a part an analysis needs: the SVC it controls, the reference machine.

Library functions take these from the case, never from a study's numbers:

* :func:`the_svc` -- the case's only FACTS device (its label, ``SVC<bus>``), whose exogenous
  supplementary input :func:`svc_input` (``<label>.Vsup``) a damping controller drives.  A case
  with none or several is an error that lists them: name the one meant (``--svc`` of
  ``factsdse signals``/``design``, ``svc=`` or ``input_name=`` of the library functions).
* :func:`reference_machine` -- the rotor-angle reference: the machine at the slack bus (the
  power flow's angle reference), else the first machine.  On ieee50 that is G145 (slack bus
  145), on kundur2 G1.
"""
from __future__ import annotations

from cases.errors import BadInputError
from modelgen.device import Role

__all__ = ["facts_devices", "the_svc", "svc_input", "device_bus", "reference_machine", "SVC_INPUT"]

#: The port of a FACTS device that a supplementary damping controller drives.
SVC_INPUT = "Vsup"


def _system(where):
    return getattr(where, "system", where)


def facts_devices(where) -> list[tuple[str, int]]:
    """``(label, bus)`` of every FACTS device of a :class:`~modelgen.system.System` or an
    :class:`~analysis.steady.operating_point.OperatingPoint`, in system order."""
    return [(lab, int(b)) for _, g in _system(where).groups_of(Role.FACTS) for lab, b in zip(g.labels, g.bus)]


def the_svc(where) -> str:
    """Label of the only FACTS device of ``where`` (a System or an OperatingPoint), e.g. ``"SVC44"``.

    Raises :class:`~cases.errors.BadInputError` listing the FACTS devices when there is none or
    more than one."""
    found = facts_devices(where)
    if len(found) != 1:
        system = _system(where)
        listed = ", ".join(f"{lab} (bus {b})" for lab, b in found) or "none"
        raise BadInputError(f"{system.name}: a damping controller drives one SVC, the case has "
                            f"{len(found)} FACTS devices ({listed}); name the one meant (--svc, or svc=/input_name=)")
    return found[0][0]


def svc_input(where, svc: str | None = None) -> str:
    """The exogenous input ``<svc>.Vsup`` of ``svc`` (default :func:`the_svc`), checked to exist."""
    svc = the_svc(where) if svc is None else svc
    name = f"{svc}.{SVC_INPUT}"
    system = _system(where)
    if name not in system.u_index:
        raise BadInputError(f"{system.name}: no exogenous input {name!r} (FACTS devices: "
                            f"{', '.join(lab for lab, _ in facts_devices(system)) or 'none'})")
    return name


def device_bus(where, label: str) -> int:
    """Bus number of the device instance ``label`` (``"SVC44"`` -> 44)."""
    for g in _system(where).groups:
        if label in g.labels:
            return int(g.bus[g.labels.index(label)])
    raise BadInputError(f"{_system(where).name}: no device {label!r}")


def reference_machine(case, machines: list[str], buses) -> str:
    """The rotor-angle reference among ``machines`` (labels, terminal ``buses`` alike ordered):
    the machine at the slack bus of ``case``, else the first one ("" when there is none)."""
    slack = case.slack_bus
    for lab, b in zip(machines, buses):
        if int(b) == slack:
            return lab
    return machines[0] if machines else ""
