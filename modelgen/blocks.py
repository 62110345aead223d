"""Reusable control blocks, written in the ``T * dx/dt = rhs`` form.

Each function returns CasADi expressions.  With a lag time constant ``T`` the
state equation is ``T * dx/dt = rhs``; a block whose ``T`` is 0 for an instance
becomes algebraic (``0 = rhs``) for it without any division.

* lag :math:`K/(1+sT)`:            ``rhs = K u - x``, output ``x``
* washout :math:`K sT/(1+sT)`:     ``rhs = u - x``,   output ``K (u - x)``
* lead-lag :math:`(1+sT_a)/(1+sT_b)`: ``rhs = u - x``, output ``x + r (u - x)``
  with the derived parameter ``r = T_a/T_b`` (``r = 1`` when ``T_a = T_b = 0``:
  the block is bypassed; ``T_b = 0`` with ``T_a > 0`` is rejected at data load).
* non-windup limited lag (IEEE 421.5-2016 Annex E.4): the state stops at its
  limit and leaves it as soon as its derivative points back inside.  The limit
  status is a flag per instance (-1 at the lower limit, 0 free, +1 at the upper),
  set and released by the integrator between steps (see ``limiter_update``).
* windup limiter: a plain clamp of an output, :math:`\\min(\\max(v, lo), hi)`.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["lag_rhs", "washout_output", "lead_lag_output", "lead_lag_ratio", "clamp",
           "nonwindup_lag_residual", "limiter_update"]


def lag_rhs(x, u, K=1.0):
    """Right-hand side of ``T dx/dt = K u - x``."""
    return K * u - x


def washout_output(x, u, K=1.0):
    """Output ``K (u - x)`` of the washout whose state obeys ``T dx/dt = u - x``."""
    return K * (u - x)


def lead_lag_output(x, u, ratio):
    """Output of ``(1+sT_a)/(1+sT_b)`` realized with ``T_b dx/dt = u - x``."""
    return x + ratio * (u - x)


def lead_lag_ratio(t_lead: np.ndarray, t_lag: np.ndarray) -> np.ndarray:
    """Numeric derived parameter ``T_lead/T_lag`` (1 where both are zero)."""
    t_lead = np.asarray(t_lead, float)
    t_lag = np.asarray(t_lag, float)
    out = np.ones_like(t_lag)
    np.divide(t_lead, t_lag, out=out, where=t_lag > 0)
    return out


def clamp(v, lo, hi):
    """Windup (output) limiter."""
    return ca.fmin(ca.fmax(v, lo), hi)


def nonwindup_lag_residual(x, target, lo, hi, flag, is_algebraic):
    """Residual of a lag ``T dx/dt = target - x`` with non-windup limits [lo, hi].

    ``flag`` (-1, 0, +1) says whether the state is held at a limit: then the
    residual pins the state to that limit (``lim - x``), which keeps it there.
    When ``T = 0`` (``is_algebraic = 1``) the block is a plain clamp.
    """
    free = (1 - flag * flag) * (target - x)
    held = ca.if_else(flag > 0, hi - x, ca.if_else(flag < 0, lo - x, 0))
    dynamic = free + flag * flag * held
    return is_algebraic * (clamp(target, lo, hi) - x) + (1 - is_algebraic) * dynamic


def limiter_update(x: np.ndarray, rhs: np.ndarray, flag: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray, dynamic: np.ndarray):
    """New flags and clipped states after a step (non-windup semantics).

    A free state that crossed a limit is clipped to it and held; a held state is
    released when its free right-hand side ``rhs`` points back inside.  Only
    instances with a dynamic (T > 0) lag take part.
    Returns ``(new_flag, new_x, changed)``.
    """
    flag = flag.copy()
    x = x.copy()
    release = dynamic & (((flag > 0) & (rhs < 0)) | ((flag < 0) & (rhs > 0)))
    flag[release] = 0
    over = dynamic & (flag == 0) & (x > hi)
    under = dynamic & (flag == 0) & (x < lo)
    flag[over] = 1
    x[over] = hi[over]
    flag[under] = -1
    x[under] = lo[under]
    changed = bool(np.any(release | over | under))
    return flag, x, changed
