"""The run measures of metrics.json, fed in chunks: one code for arrays and for endless runs.

:class:`RunAccumulator` takes a run in pieces (``feed`` of equal-length arrays, any number of
times) and keeps a bounded state: sums for the integrals, the effort and the windup count,
and for the level-wise measures (``late_error``, the limit-cycle test of ``classify``) a
*staircase* of the current level — the samples that are larger (smaller) than every sample
after them, which answers "the largest |e| from sample s to now" for any s. :func:`compute_metrics`
feeds a stored run as one chunk; the runtime feeds its periods in chunks as they come, so a run
of months keeps the same few kilobytes.

The measures are exactly those of :mod:`gluedose.metrics._integral` and
:mod:`gluedose.metrics._step` (the same definitions; a test holds the two against each other):

* IAE, ISE, ITAE: Σ|e|·dt, Σe²·dt, Σt|e|·dt over e = r_clean − y (rectangle rule);
* ``peak_abs_u``, ``tv_u`` (Σ|Δu|, across chunk boundaries), ``saturation_fraction``
  (|u_applied − L| ≤ 1e-9·max(1, |L|) for a finite limit L);
* ``late_error``: max |e| over the last round(0.3·L) samples of every level of L samples
  (levels between the edges of r_clean, the first edge against ``y0``);
* the classification of :func:`~gluedose.metrics.classify` (stable / limit-cycle /
  not-settled from the final level), and the windup share of the verdict.

A staircase is bounded by the stretch over which the signal keeps falling (rising): a settling
transient, not the run's length; :data:`STAIR_MAX` caps it, and a capped staircase makes the
level measures *estimates* (:attr:`RunAccumulator.exact` False) — never met by a settling loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gluedose.metrics._step import LIMIT_CYCLE_MIN_SIGN_CHANGES, STABLE_REL_TOL, _late_start

STAIR_MAX = 200_000  #: entries of one staircase before it is thinned (then: estimated)
WINDUP_FRACTION = 0.01
WINDUP_SPANS = 10.0


class _Stair:
    """Suffix maxima of a sequence fed in chunks: (global index, value), values decreasing."""

    __slots__ = ("pos", "thinned", "val")

    def __init__(self) -> None:
        self.pos = np.empty(0, dtype=np.int64)
        self.val = np.empty(0)
        self.thinned = False

    def feed(self, start: int, x: np.ndarray) -> None:
        """Append samples ``x`` whose first has global index ``start``."""
        if x.size == 0:
            return
        # suffix maxima of the chunk: x[i] larger than everything after it
        sufmax = np.maximum.accumulate(x[::-1])[::-1]
        after = np.empty_like(sufmax)
        after[:-1] = sufmax[1:]
        after[-1] = -np.inf
        rec = np.flatnonzero(x > after)
        keep = self.val > sufmax[0]  # old records still larger than all of the chunk
        self.pos = np.concatenate((self.pos[keep], rec + start))
        self.val = np.concatenate((self.val[keep], x[rec]))
        if self.pos.size > STAIR_MAX:  # thin: keep every other record (upper bound kept)
            self.pos, self.val = self.pos[1::2], self.val[1::2]
            self.thinned = True

    def max_from(self, s: int) -> float:
        """max of the samples with index >= s (-inf if none)."""
        i = int(np.searchsorted(self.pos, s, side="left"))
        return float(self.val[i]) if i < self.pos.size else -math.inf

    def clear(self) -> None:
        """Forget everything (a new level)."""
        self.pos = self.pos[:0]
        self.val = self.val[:0]


@dataclass(frozen=True, slots=True)
class RunMeasures:
    """What :class:`RunAccumulator` measured (NaN: fewer than two samples)."""

    n: int
    iae: float
    ise: float
    itae: float
    peak_abs_u: float
    tv_u: float
    saturation_fraction: float
    late_error: float
    classification: str  # stable | limit-cycle | not-settled
    windup_fraction: float
    iae_lower_bound: float
    exact: bool


class RunAccumulator:
    """Run measures of a uniformly sampled run fed in chunks (module docstring).

    Parameters
    ----------
    dt : float
        Sample time [s] (the integrals' weight).
    u_min, u_max : float
        Actuator limits [input units] (±inf: none).
    y0 : float
        Output at rest before the run (an edge at the first sample if r_clean[0] ≠ y0).
    fraction : float
        Late part of each level, in (0, 1].
    dead_time : float
        The plant's dead time τ [s] for ``iae_lower_bound`` (Σ|Δr|·min(τ, time left)).
    """

    def __init__(self, dt: float, u_min: float, u_max: float, y0: float = 0.0,
                 fraction: float = 0.3, dead_time: float = 0.0) -> None:
        self.dt, self.u_min, self.u_max, self.fraction = float(dt), u_min, u_max, fraction
        self.dead_time = float(dead_time)
        self._bound_done = 0.0  # Σ|Δr|·τ of edges at least τ before the end
        self._bound_recent: list[tuple[int, float]] = []  # the other edges (index, |Δr|)
        self.n = 0
        self._abs_sum = 0.0
        self._sq_sum = 0.0
        self._tabs_sum = 0.0
        self._peak = 0.0
        self._tv = 0.0
        self._u_last: float | None = None
        self._on_limit = 0
        self._windup = 0
        self._r_last = float(y0)
        self._max_step = 0.0  # largest |Δr| over the edges
        self._late = -math.inf
        self._level_start = 0
        self._abs = _Stair()  # |e| of the current level
        self._hi = _Stair()  # e = y − r of the current level
        self._lo = _Stair()  # −e
        self._changes: list[tuple[int, int]] = []  # last sign changes (at, previous nonzero)
        self._last_sign = 0
        self._last_sign_at = -1
        self._n_edges = 0
        self._thinned = False

    def feed(self, t: np.ndarray, r_clean: np.ndarray, y: np.ndarray, u: np.ndarray,
             u_applied: np.ndarray) -> None:
        """Add the next samples (finite values; ``t`` at the run's uniform sample times)."""
        n = r_clean.size
        if n == 0:
            return
        e = r_clean - y
        ae = np.abs(e)
        self._abs_sum += float(np.sum(ae))
        self._sq_sum += float(np.sum(e * e))
        self._tabs_sum += float(np.sum(t * ae))
        self._peak = max(self._peak, float(np.max(np.abs(u))))
        du = np.abs(np.diff(u))
        self._tv += float(np.sum(du))
        if self._u_last is not None:
            self._tv += abs(float(u[0]) - self._u_last)
        self._u_last = float(u[-1])
        on = np.zeros(n, dtype=bool)
        for lim in (float(self.u_min), float(self.u_max)):
            if math.isfinite(lim):
                on |= np.abs(u_applied - lim) <= 1e-9 * max(1.0, abs(lim))
        self._on_limit += int(np.count_nonzero(on))
        span = self.u_max - self.u_min
        if math.isfinite(span):
            self._windup += int(np.count_nonzero(np.abs(u - u_applied) > WINDUP_SPANS * span))
        self._levels(r_clean, -e)
        self.n += n

    def _levels(self, r: np.ndarray, err: np.ndarray) -> None:
        """Split at the edges of r; close finished levels, carry the open one."""
        prev = np.empty_like(r)
        prev[0] = self._r_last
        prev[1:] = r[:-1]
        edges = np.flatnonzero(r != prev)
        if edges.size:
            sizes = np.abs(r[edges] - prev[edges])
            self._max_step = max(self._max_step, float(np.max(sizes)))
            self._n_edges += int(edges.size)
            self._bound_recent += list(zip((edges + self.n).tolist(), sizes.tolist(),
                                           strict=True))
        horizon = self.n + r.size - self.dead_time / self.dt  # edges before it count fully
        while self._bound_recent and self._bound_recent[0][0] <= horizon - 1:
            self._bound_done += self._bound_recent.pop(0)[1] * self.dead_time
        self._r_last = float(r[-1])
        a = 0
        for i in (*edges.tolist(), r.size):
            if i > a:
                self._add(self.n + a, err[a:i])
            if i < r.size:
                self._close(self.n + i)
            a = i

    def _add(self, start: int, err: np.ndarray) -> None:
        self._abs.feed(start, np.abs(err))
        self._hi.feed(start, err)
        self._lo.feed(start, -err)
        nz = np.flatnonzero(err != 0)
        if nz.size == 0:
            return
        signs = np.sign(err[nz])
        at = nz + start
        prev_sign = np.concatenate(([self._last_sign], signs[:-1]))
        prev_at = np.concatenate(([self._last_sign_at], at[:-1]))
        ch = np.flatnonzero((signs != prev_sign) & (prev_sign != 0))
        for j in ch[-LIMIT_CYCLE_MIN_SIGN_CHANGES:]:
            self._changes.append((int(at[j]), int(prev_at[j])))
        del self._changes[:-LIMIT_CYCLE_MIN_SIGN_CHANGES]
        self._last_sign, self._last_sign_at = int(signs[-1]), int(at[-1])

    def _close(self, stop: int) -> None:
        """The level [level_start, stop) ended at an edge."""
        if stop > self._level_start:
            s = _late_start(self._level_start, stop, self.fraction)
            self._late = max(self._late, self._abs.max_from(s))
        self._level_start = stop
        self._thinned = self._thinned or any(st.thinned for st in (self._abs, self._hi,
                                                                    self._lo))
        for st in (self._abs, self._hi, self._lo):
            st.clear()
            st.thinned = False
        self._changes.clear()
        self._last_sign, self._last_sign_at = 0, -1

    @property
    def exact(self) -> bool:
        """False once a staircase was thinned (the level measures are then estimates)."""
        return not (self._thinned or self._abs.thinned or self._hi.thinned or self._lo.thinned)

    def result(self) -> RunMeasures:
        """The measures of everything fed so far (the open level counts as the final one)."""
        n = self.n
        if n < 2:
            nan = math.nan
            return RunMeasures(n, nan, nan, nan, nan, nan, nan, nan, "not-settled", 0.0,
                               self.iae_lower_bound(), True)
        dt = self.dt
        start, stop = self._level_start, n
        late = max(self._late, self._abs.max_from(_late_start(start, stop, self.fraction)))
        tol = STABLE_REL_TOL * (self._max_step if self._n_edges else 1.0)
        if late <= tol:
            cls = "stable"
        else:
            mid = _late_start(start, stop, 0.5)
            changes = sum(1 for at, before in self._changes if at >= mid and before >= mid)
            ptp = self._hi.max_from(mid) + self._lo.max_from(mid)
            cls = "limit-cycle" if changes >= LIMIT_CYCLE_MIN_SIGN_CHANGES and \
                ptp > 2.0 * tol else "not-settled"
        return RunMeasures(
            n, self._abs_sum * dt, self._sq_sum * dt, self._tabs_sum * dt, self._peak,
            self._tv, self._on_limit / n, late, cls,
            self._windup / n if math.isfinite(self.u_max - self.u_min) else 0.0,
            self.iae_lower_bound(), self.exact)

    def iae_lower_bound(self) -> float:
        """Σ|Δr|·min(τ, (n − index)·dt) over the edges so far (:func:`iae_lower_bound`)."""
        tau, dt, n = self.dead_time, self.dt, self.n
        return float(self._bound_done + sum(
            size * min(tau, (n - i) * dt) for i, size in self._bound_recent))
