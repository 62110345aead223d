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
* quadratic saturation as PSS/E models it (machines: S(1.0), S(1.2) of the air-gap flux;
  exciters: S_E at two field voltages E_1, E_2): :math:`S(x) = B\\,(x - A)^2 / x` for
  :math:`x > A`, else 0, with A and B fitted through the two given points
  (:func:`quadratic_saturation_coefficients`); an exciter's saturation enters its field
  equation as the product :math:`S_E(E)\\,E = B (E - A)^2` (:func:`quadratic_saturation_product`).
* non-windup integrator (IEEE 421.5-2016 Annex E.6, the integral part of a PI block):
  ``dx/dt = rate`` held at its limit like the non-windup lag (:func:`nonwindup_integrator_rhs`).
* rate (derivative) feedback :math:`sK/(1+sT)`: the washout with gain ``K/T``
  (:func:`derivative_feedback_gain`).
* rectifier regulation :math:`F_{EX}(I_N)` of IEEE 421.5-2016 Annex D (the commutation voltage
  drop of a rectifier bridge, :math:`I_N = K_C I_{fd}/V_E`): :func:`rectifier_regulation` (CasADi),
  :func:`rectifier_regulation_value` (numeric) and its inverse in the source voltage
  :func:`rectifier_source_voltage` (for initialization).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["lag_rhs", "washout_output", "lead_lag_output", "lead_lag_ratio", "clamp",
           "nonwindup_lag_residual", "limiter_update", "quadratic_saturation",
           "quadratic_saturation_coefficients"]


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


def quadratic_saturation_coefficients(x1, s1, x2, s2) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of :math:`S(x) = B (x - A)^2 / x` through :math:`S(x_1) = s_1`, :math:`S(x_2) = s_2`.

    Vectorized over instances.  ``s1 = s2 = 0`` means no saturation (``A = 0``, ``B = 0``).
    Requires ``0 < x1 < x2`` and ``0 < s1 < s2 * x2 / x1`` (so that :math:`A < x_1`), else
    :class:`ValueError` naming the rule; the caller names the device.

    With :math:`r = \\sqrt{s_2 x_2 / (s_1 x_1)}`: :math:`A = (x_2 - r x_1)/(1 - r)`,
    :math:`B = s_1 x_1 / (x_1 - A)^2` (PSS/E's machine saturation with x = 1.0, 1.2 pu).
    """
    x1, s1, x2, s2 = (np.asarray(a, float) for a in (x1, s1, x2, s2))
    none = (s1 == 0) & (s2 == 0)
    if np.any(~none & ~((x1 > 0) & (x2 > x1) & (s1 > 0) & (s2 * x2 > s1 * x1))):
        raise ValueError("quadratic saturation needs 0 < x1 < x2 and 0 < s1 x1 < s2 x2 (or s1 = s2 = 0)")
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.sqrt(np.where(none, 4.0, s2 * x2 / np.where(none, 1.0, s1 * x1)))
        A = np.where(none, 0.0, (x2 - r * x1) / (1.0 - r))
        B = np.where(none, 0.0, s1 * x1 / (x1 - A) ** 2)
    return A, B


def quadratic_saturation(x, A, B):
    """:math:`S(x) = B (x - A)^2 / x` for :math:`x > A`, else 0 (CasADi; ``x > 0`` where it matters)."""
    return ca.if_else(x > A, B * (x - A) ** 2 / ca.fmax(x, 1e-6), 0.0)


def quadratic_saturation_product(x, A, B):
    """:math:`S(x)\\,x = B (x - A)^2` for :math:`x > A`, else 0 (CasADi): an exciter's saturation
    term :math:`S_E(E_{fd}) E_{fd}` without dividing by :math:`E_{fd}`."""
    return ca.if_else(x > A, B * (x - A) ** 2, 0.0)


def quadratic_saturation_value(x, A, B) -> np.ndarray:
    """Numeric :math:`S(x) = B (x - A)^2 / x` for :math:`x > A` (and :math:`x > 0`), else 0."""
    x, A, B = (np.asarray(a, float) for a in (x, A, B))
    on = (x > A) & (x > 0)
    return np.where(on, B * (x - A) ** 2 / np.where(on, x, 1.0), 0.0)


def nonwindup_integrator_rhs(x, rate, lo, hi, flag):
    """Right-hand side of the integrator ``dx/dt = rate`` with non-windup limits [lo, hi].

    As :func:`nonwindup_lag_residual`: while ``flag`` (-1, 0, +1) holds the state at a limit
    the right-hand side pins it there (``lim - x``); the integrator (``limiter_update``) releases
    it when ``rate`` points back inside.
    """
    held = ca.if_else(flag > 0, hi - x, ca.if_else(flag < 0, lo - x, 0))
    return (1 - flag * flag) * rate + flag * flag * held


def derivative_feedback_gain(K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Gain ``K/T`` of the washout ``T dx/dt = u - x``, output ``(K/T)(u - x)``, that realizes
    the rate feedback :math:`sK/(1+sT)` (0 where ``T = 0``: then ``K`` must be 0 too)."""
    K = np.asarray(K, float)
    T = np.asarray(T, float)
    out = np.zeros(np.broadcast(K, T).shape)
    np.divide(K, T, out=out, where=T > 0)
    return out


def rectifier_regulation(i_n):
    """:math:`F_{EX}(I_N)` of IEEE 421.5-2016 Annex D (CasADi): 1 for :math:`I_N \\le 0`,
    :math:`1 - 0.577 I_N` up to 0.433, :math:`\\sqrt{0.75 - I_N^2}` up to 0.75,
    :math:`1.732 (1 - I_N)` up to 1, and 0 beyond."""
    return ca.if_else(i_n <= 0, 1.0, ca.if_else(
        i_n <= 0.433, 1 - 0.577 * i_n, ca.if_else(
            i_n <= 0.75, ca.sqrt(ca.fmax(0.75 - i_n ** 2, 0.0)), ca.if_else(
                i_n <= 1.0, 1.732 * (1 - i_n), 0.0))))


def rectifier_regulation_value(i_n) -> np.ndarray:
    """Numeric :math:`F_{EX}(I_N)` (see :func:`rectifier_regulation`)."""
    i_n = np.asarray(i_n, float)
    return np.select([i_n <= 0, i_n <= 0.433, i_n <= 0.75, i_n <= 1.0],
                     [np.ones_like(i_n), 1 - 0.577 * i_n, np.sqrt(np.clip(0.75 - i_n ** 2, 0, None)),
                      1.732 * (1 - i_n)], 0.0)


def rectifier_source_voltage(output, kc_ifd) -> np.ndarray:
    """The source voltage :math:`V_E` with :math:`V_E F_{EX}(K_C I_{fd}/V_E) = ` ``output``.

    :math:`V_E F_{EX}(K_C I_{fd}/V_E)` rises monotonically with :math:`V_E`, and on each branch
    of :math:`F_{EX}` it inverts in closed form: :math:`V_E = E + 0.577 k`,
    :math:`\\sqrt{(E^2 + k^2)/0.75}`, :math:`E/1.732 + k` (:math:`k = K_C I_{fd} \\ge 0`,
    :math:`E > 0`); the branch whose :math:`I_N = k/V_E` lies in its own range is the answer.
    """
    e = np.asarray(output, float)
    k = np.asarray(kc_ifd, float)
    e, k = np.broadcast_arrays(e, k)
    cands = [e + 0.577 * k, np.sqrt((e ** 2 + k ** 2) / 0.75), e / 1.732 + k]
    bounds = [(-np.inf, 0.433), (0.433, 0.75), (0.75, 1.0)]
    out = np.full(e.shape, np.nan)
    for ve, (lo, hi) in zip(cands, bounds):
        with np.errstate(divide="ignore", invalid="ignore"):
            i_n = np.where(ve > 0, k / np.where(ve > 0, ve, 1.0), 0.0)
        ok = np.isnan(out) & (i_n > lo - 1e-12) & (i_n <= hi + 1e-12)
        out[ok] = ve[ok]
    return out
