"""Accuracy indices of the tracking state estimator (thesis eqs. 3.25-3.28).

.. math::
    \\mathrm{MAPE}(k) &= \\frac{1}{N}\\sum_{i=1}^N \\left|\\frac{V_{i,k} - \\hat V_{i,k}}{V_{i,k}}\\right| 100\\%
    && (3.25) \\qquad \\mathrm{MAPE} = \\frac{1}{T}\\sum_{k=1}^T \\mathrm{MAPE}(k) \\quad (3.26)\\\\
    \\mathrm{MAE}(k) &= \\frac{1}{N}\\sum_{i=1}^N \\left|\\theta_{i,k} - \\hat\\theta_{i,k}\\right|
    && (3.27) \\qquad \\mathrm{MAE} = \\frac{1}{T}\\sum_{k=1}^T \\mathrm{MAE}(k) \\quad (3.28)

Magnitudes in pu, angles in rad; arrays are (T, N) (time by bus) or (N,) for one step.
Angle errors are taken modulo :math:`2\\pi` (wrapped to :math:`(-\\pi, \\pi]`): a PMU and a
simulator report angles in that range, while the estimate is continuous, so a bus whose
angle crosses :math:`\\pm\\pi` would otherwise count an error of :math:`2\\pi` for the same phasor.
"""
from __future__ import annotations

import numpy as np

__all__ = ["mape_k", "mape", "mae_k", "mae"]


def _pair(true, est, name: str) -> tuple[np.ndarray, np.ndarray]:
    true = np.atleast_2d(np.asarray(true, dtype=float))
    est = np.atleast_2d(np.asarray(est, dtype=float))
    if true.shape != est.shape:
        raise ValueError(f"{name}: true values have shape {true.shape}, estimates {est.shape}; "
                         f"they must match (T, N)")
    if not (np.all(np.isfinite(true)) and np.all(np.isfinite(est))):
        raise ValueError(f"{name}: inputs contain NaN or inf")
    return true, est


def mape_k(v_true, v_hat) -> np.ndarray:
    """MAPE(k) of voltage magnitudes in percent, eq. 3.25; shape (T,)."""
    v_true, v_hat = _pair(v_true, v_hat, "mape_k")
    if np.any(v_true == 0):
        raise ValueError("mape_k: a true voltage magnitude is 0 pu; the percentage error is undefined")
    return 100.0 * np.mean(np.abs((v_true - v_hat) / v_true), axis=1)


def mape(v_true, v_hat) -> float:
    """Total MAPE over T steps in percent, eq. 3.26."""
    return float(np.mean(mape_k(v_true, v_hat)))


def mae_k(theta_true, theta_hat) -> np.ndarray:
    """MAE(k) of voltage angles in rad, eq. 3.27; shape (T,)."""
    theta_true, theta_hat = _pair(theta_true, theta_hat, "mae_k")
    return np.mean(np.abs(np.angle(np.exp(1j * (theta_true - theta_hat)))), axis=1)


def mae(theta_true, theta_hat) -> float:
    """Total MAE over T steps in rad, eq. 3.28."""
    return float(np.mean(mae_k(theta_true, theta_hat)))
