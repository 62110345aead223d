"""Output signals declared symbolically on the system's variables.

An :class:`OutputSignal` names the global variables it reads and builds a
CasADi expression of them; :func:`output_function` turns a list of signals
into one ``casadi.Function`` of the full ``z`` whose exact Jacobian gives the C
rows of the linear model.  Signals (all per unit / rad):

* :func:`branch_current` -- :math:`|I_{pq}|` at the p end of branch p-q (two-port
  model, eq. 2.16-2.19 generalized to taps and charging);
* :func:`angle_combination` -- :math:`\\sum_k c_k\\,\\theta_k`, e.g.
  :math:`\\theta_{93}+\\theta_{110}-\\theta_{137}-\\theta_{140}` (eq. 2.26);
* :func:`voltage_magnitude` -- :math:`|V_k|`;
* :func:`state_signal` -- any variable, e.g. ``"G93.omega"``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable

import casadi as ca

from cases.errors import BadInputError
from cases.model import Case
from modelgen.network import branch_admittances
from modelgen.system import System, bus_var

__all__ = ["OutputSignal", "branch_current", "branch_power", "angle_combination", "voltage_magnitude", "state_signal",
           "output_function", "find_branch", "bus_frequency", "parse_angle_combination"]

_ANGLE_TERM = re.compile(r"([+-]?)(\d*(?:\.\d+)?)th(\d+)")


def parse_angle_combination(name: str) -> dict[int, float] | None:
    """Coefficients of a name like ``th93+th110-th137-th140`` (``None`` if it is not one)."""
    terms = _ANGLE_TERM.findall(name)
    if not terms or "".join(s + c + "th" + b for s, c, b in terms) != name:
        return None
    return {int(b): (-1.0 if s == "-" else 1.0) * (float(c) if c else 1.0) for s, c, b in terms}


@dataclass(frozen=True)
class OutputSignal:
    name: str
    variables: tuple[str, ...]
    expression: Callable[[dict], ca.SX]
    unit: str = "pu"
    derivative: bool = False      # the signal is d/dt of the expression (e.g. bus frequency)


def find_branch(case: Case, from_bus: int, to_bus: int) -> tuple[int, bool]:
    """Position (in :func:`branch_admittances` order) of the first in-service branch p-q.

    Returns ``(k, reversed)``; ``reversed`` when the data lists it as q-p.
    """
    br = branch_admittances(case)
    fb = case.buses["number"][br.f]
    tb = case.buses["number"][br.t]
    for k in range(len(fb)):
        if fb[k] == from_bus and tb[k] == to_bus:
            return k, False
    for k in range(len(fb)):
        if fb[k] == to_bus and tb[k] == from_bus:
            return k, True
    raise BadInputError(f"case {case.name}: no in-service branch between buses {from_bus} and {to_bus}")


def _branch_phasors(case: Case, from_bus: int, to_bus: int):
    """``(names, phasors)``: the four voltage variables of branch ``from_bus``-``to_bus`` and a
    function of them giving ``(vp_re, vp_im, i_re, i_im)``, the sending-end voltage and the current
    leaving ``from_bus`` (two-port model, first parallel circuit)."""
    k, rev = find_branch(case, from_bus, to_bus)
    br = branch_admittances(case)
    y_self, y_mutual = (br.ytt[k], br.ytf[k]) if rev else (br.yff[k], br.yft[k])
    names = (bus_var(from_bus, "re"), bus_var(from_bus, "im"), bus_var(to_bus, "re"), bus_var(to_bus, "im"))

    def phasors(v):
        vp_re, vp_im, vq_re, vq_im = (v[n] for n in names)
        i_re = y_self.real * vp_re - y_self.imag * vp_im + y_mutual.real * vq_re - y_mutual.imag * vq_im
        i_im = y_self.real * vp_im + y_self.imag * vp_re + y_mutual.real * vq_im + y_mutual.imag * vq_re
        return vp_re, vp_im, i_re, i_im

    return names, phasors


def branch_current(case: Case, from_bus: int, to_bus: int) -> OutputSignal:
    """:math:`|I_{pq}|` leaving bus ``from_bus`` towards ``to_bus`` (first parallel circuit)."""
    names, phasors = _branch_phasors(case, from_bus, to_bus)

    def expr(v):
        _, _, i_re, i_im = phasors(v)
        return ca.sqrt(i_re ** 2 + i_im ** 2)

    return OutputSignal(f"I{from_bus}-{to_bus}", names, expr)


def branch_power(case: Case, from_bus: int, to_bus: int) -> OutputSignal:
    """:math:`P_{pq} = \\mathrm{Re}(V_p I_{pq}^*)` leaving bus ``from_bus`` towards ``to_bus`` (pu).

    Unlike :math:`|I_{pq}|`, it stays linear when a shunt device at ``from_bus`` changes the
    voltage: a reactive injection moves the current phasor almost perpendicular to itself, so the
    current *magnitude* responds to it mainly at second order (it rectifies), the active power not.
    """
    names, phasors = _branch_phasors(case, from_bus, to_bus)

    def expr(v):
        vp_re, vp_im, i_re, i_im = phasors(v)
        return vp_re * i_re + vp_im * i_im

    return OutputSignal(f"P{from_bus}-{to_bus}", names, expr)


def angle_combination(coefficients: dict[int, float], name: str | None = None) -> OutputSignal:
    """:math:`\\sum_k c_k \\theta_k` (rad)."""
    names = tuple(n for b in coefficients for n in (bus_var(b, "re"), bus_var(b, "im")))
    if name is None:
        name = "".join(f"{'+' if c > 0 else '-'}{'' if abs(c) == 1 else abs(c)}th{b}"
                       for b, c in coefficients.items()).lstrip("+")

    def expr(v):
        return sum(c * ca.atan2(v[bus_var(b, "im")], v[bus_var(b, "re")]) for b, c in coefficients.items())

    return OutputSignal(name, names, expr, unit="rad")


def voltage_magnitude(bus: int) -> OutputSignal:
    names = (bus_var(bus, "re"), bus_var(bus, "im"))
    return OutputSignal(f"V{bus}", names, lambda v: ca.sqrt(v[names[0]] ** 2 + v[names[1]] ** 2))


def bus_frequency(bus: int, omega0: float) -> OutputSignal:
    """Bus frequency deviation in pu: :math:`\\dot\\theta_k/\\omega_0` (a derivative output)."""
    names = (bus_var(bus, "re"), bus_var(bus, "im"))
    return OutputSignal(f"f{bus}", names, lambda v: ca.atan2(v[names[1]], v[names[0]]) / omega0,
                        derivative=True)


def state_signal(name: str) -> OutputSignal:
    return OutputSignal(name, (name,), lambda v: v[name], unit="")


def output_function(system: System, signals: list[OutputSignal]) -> tuple[ca.Function, ca.Function]:
    """(value, Jacobian) functions of ``z`` for the given signals."""
    z = ca.SX.sym("z", system.n_z)
    exprs = []
    for s in signals:
        missing = [n for n in s.variables if n not in system.z_index]
        if missing:
            raise BadInputError(f"output {s.name}: unknown variable(s) {missing}")
        exprs.append(s.expression({n: z[system.z_index[n]] for n in s.variables}))
    y = ca.vertcat(*exprs) if exprs else ca.SX(0, 1)
    f = ca.Function("outputs", [z], [y], ["z"], ["y"])
    jf = ca.Function("outputs_jac_z", [z], [ca.jacobian(y, z)], ["z"], ["dy_dz"])
    return f, jf
