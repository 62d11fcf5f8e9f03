"""Compression and 1 s aggregates of sampled signals: the pure core of retention.

Two rules, each with a stated deviation ``E`` (in the signal's unit) and each a guarantee, not
an estimate:

* **Swinging door** (``"swinging-door"``, PI's rule, Bristol 1990), for analog signals. From the
  last archived point ``(t_a, x_a)`` a sample ``(t_i, x_i)`` may be skipped while one straight
  line from the archived point passes within ``±E`` of every sample since. With

      L = max_j (x_j − E − x_a) / (t_j − t_a),   U = min_j (x_j + E − x_a) / (t_j − t_a)

  over the samples j after ``a`` and before ``i``, the line to sample ``i`` has the slope
  ``s_i = (x_i − x_a) / (t_i − t_a)``; it passes within ``±E`` of every ``x_j`` exactly when
  ``L ≤ s_i ≤ U``. The first ``i`` where that fails archives sample ``i − 1`` (whose line did
  pass) and restarts from it. Reconstruction: linear interpolation between archived points —
  within ``E`` of every raw sample, by construction (the archived points are raw samples).
* **Deadband** (``"deadband"``), for piecewise-constant signals (the setpoint, the mode, the
  status word): a sample is archived when it differs from the last archived value by more than
  ``E`` (``E = 0``: every change). Reconstruction: the last archived value (hold) — within ``E``.

A NULL (NaN) sample breaks a signal: the last finite sample before it and the first NaN are
archived, so the reconstruction is NaN exactly where the raw signal was NULL.

Aggregates (:func:`aggregate_seconds`) are computed from the raw samples, before compression (a
mean over swinging-door points is biased: the points are where the signal turns): per second of
``t``, the count, min, max, mean and last of every analog signal (NULL samples left out of
min/max/mean), the OR of the status words and the last mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gluedose.errors import ConfigError

METHODS = ("swinging-door", "deadband")
_WINDOW = 64  # first window of the vectorised door [samples]; doubles while the door is open


def _sdt_finite(t: np.ndarray, x: np.ndarray, e: float) -> list[int]:
    """Swinging door over finite samples: the indices archived (first and last included)."""
    n = x.size
    kept = [0]
    if n == 1:
        return kept
    a = 0
    w = _WINDOW
    while a < n - 1:
        end = min(n, a + 1 + w)
        dt = t[a + 1:end] - t[a]
        d = x[a + 1:end] - x[a]
        s = d / dt
        lower = np.maximum.accumulate((d - e) / dt)
        upper = np.minimum.accumulate((d + e) / dt)
        # sample a+1+j passes when L ≤ s ≤ U over the samples a+1 … a+j (j ≥ 1)
        bad = np.flatnonzero((s[1:] < lower[:-1]) | (s[1:] > upper[:-1]))
        if bad.size == 0:
            if end == n:
                kept.append(n - 1)
                break
            w *= 2
            continue
        a += int(bad[0]) + 1  # the last sample whose line passed
        kept.append(a)
        w = max(_WINDOW, 2 * (int(bad[0]) + 1))
    return kept


def _deadband_finite(x: np.ndarray, e: float) -> list[int]:
    """Deadband over finite samples: indices whose value left ``±E`` of the last archived."""
    kept = [0]
    n = x.size
    a = 0
    while True:
        rest = x[a + 1:]
        if rest.size == 0:
            return kept
        out = np.flatnonzero(np.abs(rest - x[a]) > e)
        if out.size == 0:
            return kept
        a += int(out[0]) + 1
        kept.append(a)
        if a >= n - 1:
            return kept


def compress(t: np.ndarray, x: np.ndarray, deviation: float, method: str) -> np.ndarray:
    """Indices of the samples archived by ``method`` with deviation ``deviation``.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s], strictly increasing.
    x : numpy.ndarray
        The signal (NaN where NULL).
    deviation : float
        ``E`` [signal unit], >= 0: every raw sample is within ``E`` of the reconstruction.
    method : str
        ``"swinging-door"`` (linear reconstruction) or ``"deadband"`` (hold).

    Returns
    -------
    numpy.ndarray
        Sorted indices into ``t`` (the first sample always; the last too for swinging door).

    Examples
    --------
    >>> t = np.arange(6.0)
    >>> compress(t, np.array([0.0, 1.0, 2.0, 3.0, 3.0, 3.0]), 0.01, "swinging-door").tolist()
    [0, 3, 5]
    >>> compress(t, np.array([1.0, 1.0, 2.0, 2.0, np.nan, 2.0]), 0.0, "deadband").tolist()
    [0, 2, 4, 5]
    """
    if method not in METHODS:
        raise ConfigError(f"compression method must be one of {list(METHODS)}, got {method!r}")
    if not (math.isfinite(deviation) and deviation >= 0):
        raise ConfigError(f"compression deviation must be a finite number >= 0, got "
                          f"{deviation!r}")
    n = x.size
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    finite = np.isfinite(x)
    # maximal runs of equal finiteness: [starts[i], starts[i+1])
    starts = np.concatenate(([0], np.flatnonzero(finite[1:] != finite[:-1]) + 1, [n]))
    kept: list[int] = []
    for lo, hi in zip(starts[:-1].tolist(), starts[1:].tolist(), strict=True):
        if not finite[lo]:
            kept.append(lo)  # a NULL run: its first sample says "NULL from here"
            continue
        xs = x[lo:hi]
        idx = (_sdt_finite(t[lo:hi], xs, deviation) if method == "swinging-door"
               else _deadband_finite(xs, deviation))
        kept.extend(lo + i for i in idx)
    return np.asarray(kept, dtype=np.int64)


def reconstruct(tk: np.ndarray, xk: np.ndarray, tq: np.ndarray, method: str) -> np.ndarray:
    """The signal at times ``tq`` from its archived points ``(tk, xk)`` (NaN: NULL).

    Swinging door: linear between archived points, NaN from a NULL point to the next one.
    Deadband: the last archived value at or before each time. Times before the first point
    are NaN.
    """
    tq = np.asarray(tq, dtype=np.float64)
    out = np.full(tq.shape, np.nan)
    if tk.size == 0:
        return out
    i = np.searchsorted(tk, tq, side="right") - 1
    inside = i >= 0
    ii = i[inside]
    left = xk[ii]
    if method == "deadband":
        out[inside] = left
        return out
    last = tk.size - 1
    nxt = np.minimum(ii + 1, last)
    right = xk[nxt]
    t0, t1 = tk[ii], tk[nxt]
    span = np.where(t1 > t0, t1 - t0, 1.0)
    frac = np.where(t1 > t0, (tq[inside] - t0) / span, 0.0)
    val = left + frac * (right - left)
    exact = tq[inside] == t0
    val = np.where(exact, left, val)
    # past the last point (or towards a NULL run) only the point itself is known
    val = np.where(~exact & ((ii == last) | ~np.isfinite(right)), np.nan, val)
    out[inside] = val
    return out


#: Fields of a 1 s aggregate of each analog signal.
AGG_STATS = ("min", "max", "mean", "last")


@dataclass(frozen=True, slots=True, eq=False)
class SecondAggregates:
    """1 s aggregates of one loop (one entry per second of ``t`` that has samples).

    Attributes
    ----------
    s : numpy.ndarray of int64
        The second: it covers ``s ≤ t < s + 1`` [s].
    n : numpy.ndarray of int64
        Samples in the second.
    stats : dict of str to numpy.ndarray
        ``"<signal>_<stat>"`` for every analog signal and stat of :data:`AGG_STATS` (NaN: no
        finite sample in the second).
    status : numpy.ndarray of int64
        OR of the status words of the second.
    mode : numpy.ndarray of int64
        Mode code of the last sample of the second.
    wall : numpy.ndarray
        Wall time of the first sample of the second [Unix s].
    """

    s: np.ndarray
    n: np.ndarray
    stats: dict[str, np.ndarray]
    status: np.ndarray
    mode: np.ndarray
    wall: np.ndarray


def second_of(t: np.ndarray) -> np.ndarray:
    """The second each time falls in (1 ns tolerance below the boundary)."""
    return np.floor(np.asarray(t, dtype=np.float64) + 1e-9).astype(np.int64)


def aggregate_seconds(t: np.ndarray, signals: dict[str, np.ndarray], status: np.ndarray,
                      mode: np.ndarray, wall: np.ndarray) -> SecondAggregates:
    """Per-second count, min, max, mean and last of each signal; status OR; last mode.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s], increasing.
    signals : dict of str to numpy.ndarray
        The analog signals (NaN where NULL).
    status, mode : numpy.ndarray of int
        Status words and mode codes of the samples.
    wall : numpy.ndarray
        Wall times of the samples [Unix s].

    Examples
    --------
    >>> a = aggregate_seconds(np.array([0.0, 0.5, 1.0]), {"pv": np.array([1.0, 3.0, np.nan])},
    ...                       np.array([1, 2, 0]), np.array([2, 2, 2]), np.zeros(3))
    >>> a.s.tolist(), a.stats["pv_mean"].tolist(), a.status.tolist()
    ([0, 1], [2.0, nan], [3, 0])
    """
    sec = second_of(t)
    n = sec.size
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return SecondAggregates(empty, empty, {}, empty, empty, np.zeros(0))
    first = np.concatenate(([0], np.flatnonzero(sec[1:] != sec[:-1]) + 1))
    lastidx = np.concatenate((first[1:] - 1, [n - 1]))
    count = np.diff(np.concatenate((first, [n])))
    stats: dict[str, np.ndarray] = {}
    for name, x in signals.items():
        x = np.asarray(x, dtype=np.float64)
        ok = np.isfinite(x)
        cnt = np.add.reduceat(ok.astype(np.int64), first)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.add.reduceat(np.where(ok, x, 0.0), first) / cnt
        lo = np.minimum.reduceat(np.where(ok, x, np.inf), first)
        hi = np.maximum.reduceat(np.where(ok, x, -np.inf), first)
        none = cnt == 0
        stats[f"{name}_min"] = np.where(none, np.nan, lo)
        stats[f"{name}_max"] = np.where(none, np.nan, hi)
        stats[f"{name}_mean"] = np.where(none, np.nan, mean)
        stats[f"{name}_last"] = x[lastidx]
    st = np.bitwise_or.reduceat(np.asarray(status, dtype=np.int64), first)
    return SecondAggregates(sec[first], count.astype(np.int64), stats, st,
                            np.asarray(mode, dtype=np.int64)[lastidx],
                            np.asarray(wall, dtype=np.float64)[first])
