"""Input checks shared by the metric functions; each names the array it rejects."""

from __future__ import annotations

from typing import Any

import numpy as np

from gluedose.errors import InvalidSignalError

# Relative tolerance on the sample spacing: t_k = k·dt computed in float64 deviates from exact
# multiples by far less than this, while a dropped or doubled sample deviates by 100 %.
_UNIFORM_RTOL = 1e-6


def signal(name: str, x: Any, n: int | None = None) -> np.ndarray:
    """Return `x` as a 1-D float64 array; raise InvalidSignalError if it is empty or not finite."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise InvalidSignalError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    if n is not None and a.size != n:
        raise InvalidSignalError(f"{name} has {a.size} samples, expected {n} (the length of t)")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        k = int(bad[0])
        raise InvalidSignalError(f"{name}[{k}] must be a finite number, got {a[k]!r}")
    return a


def sampling(t: Any) -> tuple[np.ndarray, float]:
    """Return ``(t, dt)``; raise InvalidSignalError unless `t` is uniform and increasing."""
    a = signal("t", t)
    if a.size < 2:
        raise InvalidSignalError("t needs at least two samples to define the sample time")
    steps = np.diff(a)
    dt = float(steps[0])
    if not dt > 0:
        raise InvalidSignalError(f"t must be strictly increasing, got t[0]={a[0]!r}, t[1]={a[1]!r}")
    off = np.flatnonzero(np.abs(steps - dt) > _UNIFORM_RTOL * dt)
    if off.size:
        k = int(off[0]) + 1
        raise InvalidSignalError(
            f"t must be uniformly sampled with dt = {dt!r} and strictly increasing, "
            f"got t[{k - 1}]={a[k - 1]!r}, t[{k}]={a[k]!r}"
        )
    return a, dt
