"""A linear controller and a branch-current signal as DAE devices (for simulation in the grid).

``linear_controller_model(name, A, B, C, D, inputs, ymin, ymax, w0)`` declares

.. math::
    \\dot x = A x + B (w - w_0),\\qquad 0 = \\mathrm{clamp}(C x + D (w - w_0), y_{min}, y_{max}) - y

with every state of mass 1 and the output ``y`` an algebraic variable with a windup clamp (the
+/-0.1 pu V_sup limiter of thesis sec. 2.6); ``w`` are the inputs, bound by name (e.g. to
``"I63_66.I"`` of a :func:`branch_current_model` device or ``"G93.omega"``) and ``w_0`` their
values at the operating point, so the controller rests at ``x = 0, y = 0``.  Bind the SVC's
V_sup to ``"<label>.y"`` (``build_system(..., vsup_source={44: "SDC.y"})``).

``branch_current_model(case, p, q)`` declares the algebraic signal
:math:`0 = |y_{self} V_p + y_{mutual} V_q| - I` (system pu, eq. 2.16-2.17 with the two-port of
:func:`modelgen.network.branch_admittances`) so a controller can read :math:`|I_{pq}|`.

Matrices and limits are constants of the generated class (one class per controller); no
parameters.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from cases.errors import BadInputError
from modelgen import blocks
from modelgen.device import EXOGENOUS, DeviceModel, InitResult, Role, Variable

__all__ = ["linear_controller_model", "branch_current_model"]


def _mat(name, M, shape, label):
    M = np.atleast_2d(np.asarray(M, float))
    if M.shape != shape:
        raise BadInputError(f"linear controller {label}: matrix {name} has shape {M.shape}, expected {shape}")
    if not np.all(np.isfinite(M)):
        raise BadInputError(f"linear controller {label}: matrix {name} has non-finite entries")
    return M


def linear_controller_model(name, A, B, C, D, inputs, ymin=-0.1, ymax=0.1, w0=None) -> type[DeviceModel]:
    """Device class of the controller (see the module docstring)."""
    inputs = list(inputs)
    n = np.atleast_2d(np.asarray(A, float)).shape[0] if np.size(A) else 0
    m = len(inputs)
    A = _mat("A", A, (n, n), name) if n else np.zeros((0, 0))
    B = _mat("B", B, (n, m), name) if n else np.zeros((0, m))
    C = _mat("C", C, (1, n), name) if n else np.zeros((1, 0))
    D = _mat("D", D, (1, m), name)
    w0 = np.zeros(m) if w0 is None else np.asarray(w0, float).reshape(-1)
    if w0.shape != (m,):
        raise BadInputError(f"linear controller {name}: w0 has {w0.size} values, expected {m}")
    if not ymin < ymax:
        raise BadInputError(f"linear controller {name}: ymin = {ymin} must be < ymax = {ymax}")
    local = [f"u{k}" for k in range(m)]

    class LinearController(DeviceModel):
        role = Role.CONTROLLER
        states = tuple(Variable(f"x{k}", "-", f"controller state {k}") for k in range(n))
        algebraics = (Variable("y", "pu", "limited controller output"),)
        parameters = ()

        @classmethod
        def mass(cls, p):
            return {f"x{k}": ca.SX(1.0) for k in range(n)}

        @classmethod
        def equations(cls, x, y, w, p, flags):
            xv = [x[f"x{k}"] for k in range(n)]
            dw = [w[local[j]] - w0[j] for j in range(m)]
            rhs = {f"x{i}": sum(A[i, k] * xv[k] for k in range(n)) + sum(B[i, j] * dw[j] for j in range(m))
                   for i in range(n)}
            out = sum(C[0, k] * xv[k] for k in range(n)) + sum(D[0, j] * dw[j] for j in range(m))
            return rhs, {"y": blocks.clamp(out, ymin, ymax) - y["y"]}, None

        @classmethod
        def initialize(cls, p, ctx):
            """At rest (``w = w_0``): every state and the output at 0."""
            z = np.zeros(ctx.n)
            return InitResult({v: z for v in cls.names("states") + cls.names("algebraics")})

    LinearController.name = f"linear_controller_{name}"
    LinearController.prefix = name
    LinearController.inputs = tuple(Variable(local[j], "-", f"input {inputs[j]}") for j in range(m))
    LinearController.takes = {f"u{k}": EXOGENOUS for k in range(m)}
    LinearController.bound_inputs = tuple(inputs)
    return LinearController


def branch_current_model(case, from_bus: int, to_bus: int) -> type[DeviceModel]:
    """Algebraic :math:`|I_{pq}|` device (see the module docstring)."""
    from modelgen.network import branch_admittances
    from modelgen.outputs import find_branch
    k, rev = find_branch(case, from_bus, to_bus)
    br = branch_admittances(case)
    ys, ym = (br.ytt[k], br.ytf[k]) if rev else (br.yff[k], br.yft[k])

    class BranchCurrent(DeviceModel):
        role = Role.CONTROLLER
        states = ()
        algebraics = (Variable("I", "pu", f"|I| from bus {from_bus} to {to_bus}"),)
        inputs = (Variable("Vpre", "pu", "V_p re"), Variable("Vpim", "pu", "V_p im"),
                  Variable("Vqre", "pu", "V_q re"), Variable("Vqim", "pu", "V_q im"))
        parameters = ()
        takes = {n: EXOGENOUS for n in ("Vpre", "Vpim", "Vqre", "Vqim")}

        @classmethod
        def mass(cls, p):
            return {}

        @classmethod
        def equations(cls, x, y, w, p, flags):
            i_re = ys.real * w["Vpre"] - ys.imag * w["Vpim"] + ym.real * w["Vqre"] - ym.imag * w["Vqim"]
            i_im = ys.real * w["Vpim"] + ys.imag * w["Vpre"] + ym.real * w["Vqim"] + ym.imag * w["Vqre"]
            return {}, {"I": ca.sqrt(i_re ** 2 + i_im ** 2) - y["I"]}, None

        @classmethod
        def initialize(cls, p, ctx):
            """|I| at the bound (bus-voltage) inputs."""
            w = ctx.inputs
            vals = [abs(ys * complex(a, b) + ym * complex(c, d))
                    for a, b, c, d in zip(w["Vpre"], w["Vpim"], w["Vqre"], w["Vqim"])]
            return InitResult({"I": np.array(vals)})

    BranchCurrent.name = f"branch_current_{from_bus}_{to_bus}"
    BranchCurrent.prefix = f"I{from_bus}_{to_bus}"
    return BranchCurrent
