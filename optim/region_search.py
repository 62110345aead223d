"""Derivative-free start-point search for :func:`optim.fixed_order.fixed_order_synthesis`.

Optional (``warm_start=True``) and *not* an LMI method: it only moves the start point; the
returned controller always comes out of the LMI sequence.
"""

from __future__ import annotations

import logging

import numpy as np

__all__ = ["region_search"]

_log = logging.getLogger(__name__)


def region_search(plants, th0, mask, n_u, n_y, region, target, controller, check):
    """Maximise the worst region margin over the plants from the eigenvalues.

    A pragmatic start in the spirit of HIFOO (Burke, Henrion, Lewis & Overton,
    ROCOND 2006): the non-smooth function
    :math:`f(\\Theta) = -\\min_i \\text{margin}_i(\\Theta)` is minimised by
    Nelder-Mead until every plant is inside the region by ``target``.
    ``controller(theta, n_u, n_y)`` builds the controller, ``check(plants, K, region)`` returns
    the per-plant region margins first.

    Parameters
    ----------
    plants : sequence of Plant
        Generalised plants (last ``n_u`` inputs / ``n_y`` outputs are u / y).
    th0 : ndarray
        Start controller :math:`\\Theta_0`.
    mask : ndarray
        Structure of :math:`\\Theta`: entries > 0 are free, the others are held at 0.
    n_u, n_y : int
        Number of control inputs and measurements.
    region : PoleRegion or sequence of PoleRegion
        One region, or one per plant.
    target : float
        Worst margin sought; the search stops once every plant reaches it.
    controller, check : callable
        As above.
    """
    from scipy.optimize import minimize

    free = mask > 0

    def unpack(v):
        th = np.zeros_like(th0)
        th[free] = v
        return th

    def f(v):
        try:
            m, _, _ = check(plants, controller(unpack(v), n_u, n_y), region)
        except (ArithmeticError, np.linalg.LinAlgError):
            return 1e6
        return -min(min(m), 10 * target)

    v0 = th0[free]
    if -f(v0) >= target:
        return th0, 0
    res = minimize(f, v0, method="Nelder-Mead",
                   options=dict(maxfev=4000, xatol=1e-6, fatol=1e-9, adaptive=True))
    v = res.x
    if -f(v) < target:  # a second restart from the best point
        res = minimize(f, v, method="Nelder-Mead", options=dict(maxfev=4000, adaptive=True))
        v = res.x
    _log.info("region search: worst margin %.4g after %d evaluations", -f(v), res.nfev)
    return unpack(v), int(res.nfev)
