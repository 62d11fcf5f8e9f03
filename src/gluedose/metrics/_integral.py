"""Integral error criteria and actuator-effort measures of a sampled run.

The integrals use the rectangle rule on uniformly sampled data, the sum a digital controller's
own bookkeeping would produce: each sample e_k is held for one sample time dt,

    IAE  = Σ_k |e_k| · dt
    ISE  = Σ_k e_k² · dt
    ITAE = Σ_k t_k · |e_k| · dt

with dt = t[1] − t[0]. For an error that is constant over each sample interval (a zero-order-hold
loop) this is exact; for a smooth error it differs from the integral by O(dt).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gluedose.errors import ConfigError
from gluedose.metrics._checks import sampling, signal


def _error(t: Any, e: Any) -> tuple[np.ndarray, np.ndarray, float]:
    ts, dt = sampling(t)
    return ts, signal("e", e, ts.size), dt


def iae(t: Any, e: Any) -> float:
    """Integral of the absolute error, Σ|e_k|·dt (rectangle rule).

    Parameters
    ----------
    t : array_like
        Sample times [s], uniformly spaced and strictly increasing (at least two samples).
    e : array_like
        Error samples [output units], same length as `t`.

    Returns
    -------
    float
        IAE [output units · s].

    Raises
    ------
    InvalidSignalError
        If `t` is not uniform and strictly increasing, the lengths differ, or a value is not finite.

    Examples
    --------
    >>> iae([0.0, 0.5, 1.0], [1.0, -1.0, 2.0])
    2.0
    """
    _, err, dt = _error(t, e)
    return float(np.sum(np.abs(err)) * dt)


def ise(t: Any, e: Any) -> float:
    """Integral of the squared error, Σe_k²·dt (rectangle rule).

    Parameters
    ----------
    t : array_like
        Sample times [s], uniformly spaced and strictly increasing (at least two samples).
    e : array_like
        Error samples [output units], same length as `t`.

    Returns
    -------
    float
        ISE [output units² · s].

    Raises
    ------
    InvalidSignalError
        If `t` is not uniform and strictly increasing, the lengths differ, or a value is not finite.

    Examples
    --------
    >>> ise([0.0, 0.5, 1.0], [1.0, -1.0, 2.0])
    3.0
    """
    _, err, dt = _error(t, e)
    return float(np.sum(err * err) * dt)


def itae(t: Any, e: Any) -> float:
    """Integral of time-weighted absolute error, Σt_k·|e_k|·dt (rectangle rule).

    The weight is the sample time t_k as given (simulation runs start at t = 0).

    Parameters
    ----------
    t : array_like
        Sample times [s], uniformly spaced and strictly increasing (at least two samples).
    e : array_like
        Error samples [output units], same length as `t`.

    Returns
    -------
    float
        ITAE [output units · s²].

    Raises
    ------
    InvalidSignalError
        If `t` is not uniform and strictly increasing, the lengths differ, or a value is not finite.

    Examples
    --------
    >>> itae([0.0, 0.5, 1.0], [1.0, -1.0, 2.0])
    1.25
    """
    ts, err, dt = _error(t, e)
    return float(np.sum(ts * np.abs(err)) * dt)


def total_variation(u: Any) -> float:
    """Total variation Σ|u_k − u_{k−1}| of a sampled input.

    Parameters
    ----------
    u : array_like
        Input samples [input units] (0 for a single sample).

    Returns
    -------
    float
        Total variation [input units].

    Raises
    ------
    InvalidSignalError
        If `u` is empty or holds a non-finite value.

    Examples
    --------
    >>> total_variation([0.0, 2.0, -1.0, -1.0])
    5.0
    """
    return float(np.sum(np.abs(np.diff(signal("u", u)))))


def saturation_fraction(u_applied: Any, u_min: float, u_max: float) -> float:
    """Share of samples on an actuator limit.

    A sample counts as on a finite limit L when |u − L| ≤ 1e-9·max(1, |L|), which absorbs the
    rounding of a clipped value and nothing else. Infinite limits are never reached, so with both
    limits infinite the share is 0.

    Parameters
    ----------
    u_applied : array_like
        Input the actuator applied [input units].
    u_min, u_max : float
        Actuator limits [input units], u_min < u_max; either may be infinite.

    Returns
    -------
    float
        Fraction in [0, 1].

    Raises
    ------
    InvalidSignalError
        If `u_applied` is empty or holds a non-finite value.
    ConfigError
        If the limits are NaN or not ordered.

    Examples
    --------
    >>> saturation_fraction([-1.0, 0.0, 0.5, 1.0], -1.0, 1.0)
    0.5
    """
    u = signal("u_applied", u_applied)
    if not float(u_min) < float(u_max):  # also False when either is NaN
        raise ConfigError(f"u_min ({u_min!r}) must be less than u_max ({u_max!r})")
    on_limit = np.zeros(u.size, dtype=bool)
    for limit in (float(u_min), float(u_max)):
        if math.isfinite(limit):
            on_limit |= np.abs(u - limit) <= 1e-9 * max(1.0, abs(limit))
    return float(np.mean(on_limit))
