"""What the exciter models share: their inputs and where they come from, the PSS/E saturation
columns, and the operating-point checks of their initialization.  Not a model (it registers
nothing): each exciter is its own file that uses these pieces.

Inputs of every exciter: the terminal voltage (D and Q components, system pu = machine pu of
voltage), the stabilizer signal :math:`V_s` (0 without a stabilizer) and the set point
:math:`V_{ref}`; the models with a rectifier or a field-current limit also take the machine's
field current :math:`X_{ad}I_{fd}` (port ``XadIfd`` of the machine, exciter per unit: 1 pu
field current gives 1 pu air-gap voltage on the air-gap line).

Saturation as PSS/E (:func:`modelgen.blocks.quadratic_saturation`): data columns E1, SE1, E2,
SE2 (the exciter output E and the saturation factor :math:`S_E(E)` at two points; SE1 = SE2 = 0
means none), fitted to :math:`S_E(E) = B (E - A)^2 / E`.  The two points may be given in either
order (PSS/E does not require E1 < E2).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from cases.errors import CaseDataError
from modelgen import blocks
from modelgen.device import EXOGENOUS, TERMINAL_IM, TERMINAL_RE, DeviceInitError, Parameter, Role, Variable, from_port

__all__ = ["INPUTS", "TAKES", "FIELD_CURRENT", "FIELD_CURRENT_TAKE", "terminal_voltage", "saturation_data",
           "saturation_coefficients", "require_within", "need_field_current", "rectifier_source",
           "rectifier_source_value"]

INPUTS = (
    Variable("Vre", "pu", "terminal voltage, D component"),
    Variable("Vim", "pu", "terminal voltage, Q component"),
    Variable("Vs", "pu", "stabilizer signal"),
    Variable("Vref", "pu", "voltage reference"),
)
TAKES = {"Vre": TERMINAL_RE, "Vim": TERMINAL_IM, "Vs": from_port(Role.STABILIZER, "Vs"), "Vref": EXOGENOUS}
FIELD_CURRENT = Variable("XadIfd", "pu", "machine field current X_ad I_fd")
FIELD_CURRENT_TAKE = from_port(Role.MACHINE, "XadIfd")


def terminal_voltage(w):
    """:math:`V_t = |V_{re} + jV_{im}|` (CasADi)."""
    return ca.sqrt(w["Vre"] ** 2 + w["Vim"] ** 2)


def saturation_data(what: str = "exciter output") -> tuple[Parameter, ...]:
    """The PSS/E saturation columns E1, SE1, E2, SE2 (default 0: no saturation)."""
    return (
        Parameter("E1", "pu", "-", "E_1", f"{what} at the first saturation point", lo=0, default=0.0),
        Parameter("SE1", "-", "-", "S_E(E_1)", "saturation factor at E1", lo=0, default=0.0),
        Parameter("E2", "pu", "-", "E_2", f"{what} at the second saturation point", lo=0, default=0.0),
        Parameter("SE2", "-", "-", "S_E(E_2)", "saturation factor at E2", lo=0, default=0.0),
    )


def saturation_coefficients(model: str, data) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of :math:`S_E(E) = B (E - A)^2/E` through (E1, SE1), (E2, SE2) in either order;
    :class:`~cases.errors.CaseDataError` naming the model and the points when no such curve exists."""
    e1, s1, e2, s2 = (np.asarray(data[k], float) for k in ("E1", "SE1", "E2", "SE2"))
    swap = e1 > e2
    x1, y1 = np.where(swap, e2, e1), np.where(swap, s2, s1)
    x2, y2 = np.where(swap, e1, e2), np.where(swap, s1, s2)
    try:
        return blocks.quadratic_saturation_coefficients(x1, y1, x2, y2)
    except ValueError as err:
        none = (y1 == 0) & (y2 == 0)
        bad = ~none & ~((x1 > 0) & (x2 > x1) & (y1 > 0) & (y2 * x2 > y1 * x1))
        k = int(np.flatnonzero(bad)[0]) if np.any(bad) else 0
        raise CaseDataError(f"model {model}, row {k + 1} of its rows: saturation points (E1, SE1) = "
                            f"({e1[k]:g}, {s1[k]:g}), (E2, SE2) = ({e2[k]:g}, {s2[k]:g}) admit no curve "
                            f"S_E(E) = B (E - A)^2 / E: {err}") from None


def require_within(model: str, labels, what: str, value, lo, hi, bounds: str) -> None:
    """:class:`DeviceInitError` naming the device, the quantity and the limit it violates (and by how
    much) when the operating point needs ``value`` outside [``lo``, ``hi``]."""
    value, lo, hi = np.broadcast_arrays(*(np.asarray(a, float) for a in (value, lo, hi)))
    tol = 1e-9 * np.maximum(1.0, np.abs(value))
    bad = (value > hi + tol) | (value < lo - tol)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        over = value[i] - hi[i] if value[i] > hi[i] else lo[i] - value[i]
        side = "above the upper" if value[i] > hi[i] else "below the lower"
        raise DeviceInitError(f"{model} {labels[i]}: the operating point needs {what} = {value[i]:.4f} pu, "
                              f"{over:.4f} pu {side} limit of [{bounds}] = [{lo[i]:.4g}, {hi[i]:.4g}]")


def need_field_current(model: str, ctx) -> np.ndarray:
    """The machine's field current :math:`X_{ad}I_{fd}` from the context, or :class:`DeviceInitError`
    when the machine does not give it."""
    ifd = np.asarray(ctx.inputs["XadIfd"], float)
    known = np.asarray(ctx.known.get("XadIfd", np.ones(ctx.n, bool)), bool)
    if not np.all(known):
        i = int(np.flatnonzero(~known)[0])
        raise DeviceInitError(f"{model} {ctx.labels[i]}: its machine gives no field current XadIfd, which "
                              f"{model} needs (its rectifier or field-current terms)")
    return ifd


def rectifier_source(vt, kp, kc, ifd, vbmax):
    """The potential-source rectifier voltage :math:`V_B = \\min(V_E F_{EX}(I_N), V_{Bmax})`,
    :math:`V_E = K_P V_t`, :math:`I_N = K_C X_{ad}I_{fd}/V_E` (CasADi; ST3A, ST4B)."""
    v_e = ca.fmax(kp * vt, 1e-6)
    return ca.fmin(v_e * blocks.rectifier_regulation(kc * ifd / v_e), vbmax)


def rectifier_source_value(vt, kp, kc, ifd, vbmax) -> np.ndarray:
    """Numeric :func:`rectifier_source`."""
    v_e = np.maximum(kp * vt, 1e-6)
    return np.minimum(v_e * blocks.rectifier_regulation_value(kc * ifd / v_e), vbmax)
