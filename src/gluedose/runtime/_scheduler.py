"""Fixed-rate scheduler on absolute deadlines, with an injectable clock.

Deadlines are ``t0 + k·T`` (T the wall period) and never re-anchored: ``k`` counts periods of
wall time, so ``t = k·T`` stays within one period of the clock however busy the machine is. A
cycle that starts more than one period after its deadline is an *overrun* (status 0x0800): the
periods whose deadlines passed meanwhile are *skipped* — each gets its call of ``skip(k)`` (the
runtime writes its row: pv NULL, status overrun) — and the cycle runs as the period it started
in, flagged; missed deadlines are never run in a burst. A cycle late by less than a period keeps
the schedule (the next deadline is still in the future). The schedule of a PLC's cyclic task
(CODESYS, ABB): a late cycle is a statistic; a fault needs its count in a row (the loop block's
``fault_samples``).

Overruns are logged at most once per :data:`WARN_EVERY` seconds ("N overruns in the last 10 s,
worst lateness X ms"), never a line each. Lateness is kept in a :class:`QuantileSketch`
(bounded memory, relative error ≤ 1 %), not a list of every period.

Waiting: asyncio's sleeps wake about 1 ms late (epoll has millisecond resolution), so
:class:`RealtimeClock` sleeps with asyncio until ``deadline − spin_margin`` (1.5 ms) and then
finishes with ``time.sleep`` (``clock_nanosleep``, sub-0.1 ms) for the rest — a short block of
the event loop instead of a busy spin.

:class:`LockstepClock` is the same interface over plant time: "sleeping" to a deadline advances
the embedded twin to it, as fast as the machine allows. The scheduler, the cycle, the block and
the loop step are the realtime ones.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Protocol

log = logging.getLogger(__name__)

SPIN_MARGIN = 1.5e-3  # [s] finish the wait with a precise sleep from deadline − this


class Clock(Protocol):
    """What the scheduler needs: a monotonic time and a wait until a deadline."""

    def now(self) -> float:
        """Monotonic time [s]."""

    async def sleep_until(self, deadline: float) -> None:
        """Return at (or just after) ``deadline``."""


class RealtimeClock:
    """Wall clock: ``time.monotonic``; asyncio sleep then a precise ``time.sleep``.

    Parameters
    ----------
    spin_margin : float
        The last part of a wait [s] done with ``time.sleep`` (blocks the event loop that long).
    monotonic, precise_sleep : callable, optional
        Injectable for tests.
    """

    def __init__(self, spin_margin: float = SPIN_MARGIN,
                 monotonic: Callable[[], float] = time.monotonic,
                 precise_sleep: Callable[[float], None] = time.sleep) -> None:
        self.spin_margin = spin_margin
        self._monotonic = monotonic
        self._precise_sleep = precise_sleep

    def now(self) -> float:
        """Monotonic wall time [s]."""
        return self._monotonic()

    async def sleep_until(self, deadline: float) -> None:
        """Sleep with asyncio to ``deadline − spin_margin``, then precisely to ``deadline``."""
        rest = deadline - self._monotonic()
        if rest > self.spin_margin:
            await asyncio.sleep(rest - self.spin_margin)
        else:
            await asyncio.sleep(0)  # always let the I/O tasks run once per cycle
        rest = deadline - self._monotonic()
        if rest > 0:
            self._precise_sleep(rest)


class LockstepClock:
    """Plant time of an embedded twin: waiting to a deadline advances the plant to it.

    Parameters
    ----------
    advance_to : callable
        ``advance_to(t)`` integrates the plant to time ``t`` [s].
    """

    def __init__(self, advance_to: Callable[[float], None]) -> None:
        self._advance_to = advance_to
        self._t = 0.0

    def now(self) -> float:
        """Plant time [s]."""
        return self._t

    async def sleep_until(self, deadline: float) -> None:
        """Advance the plant to ``deadline`` (no waiting)."""
        if deadline > self._t:
            self._advance_to(deadline)
            self._t = deadline


@dataclass(slots=True)
class CycleTiming:
    """Timing of one cycle as the scheduler saw it."""

    k: int
    deadline: float
    start: float
    late: float  # start − deadline [s]
    overrun: bool


class QuantileSketch:
    """Quantiles of a stream of non-negative values in bounded memory (after DDSketch).

    Values fall into logarithmic buckets of relative width 2α (α = ``accuracy``): a quantile is
    returned within α of the true sample's value (relative), whatever the stream's length;
    values below ``floor`` count as 0. Count, maximum and mean are exact.

    Parameters
    ----------
    accuracy : float
        Relative accuracy α of the quantiles, in (0, 0.5).
    floor : float
        Values up to this are 0 [same units].
    """

    def __init__(self, accuracy: float = 0.01, floor: float = 1e-6) -> None:
        self.accuracy = accuracy
        self.floor = floor
        self._gamma = (1 + accuracy) / (1 - accuracy)
        self._log_gamma = math.log(self._gamma)
        self._buckets: dict[int, int] = {}
        self._zeros = 0
        self.count = 0
        self.max = 0.0
        self._sum = 0.0

    def add(self, x: float) -> None:
        """Count one value (negative values count as 0)."""
        self.count += 1
        if x > self.max:
            self.max = x
        if x <= self.floor:
            self._zeros += 1
            return
        self._sum += x
        i = math.ceil(math.log(x) / self._log_gamma)
        self._buckets[i] = self._buckets.get(i, 0) + 1

    @property
    def mean(self) -> float:
        """Mean of the values (values under the floor as 0); NaN when empty."""
        return self._sum / self.count if self.count else math.nan

    def quantile(self, q: float) -> float | None:
        """The q-quantile (None when empty), within ``accuracy`` relative of the sample's."""
        if not self.count:
            return None
        rank = q * (self.count - 1)
        seen = self._zeros
        if rank < seen:
            return 0.0
        for i in sorted(self._buckets):
            seen += self._buckets[i]
            if rank < seen:
                return min(2.0 * self._gamma ** i / (self._gamma + 1.0), self.max)
        return self.max


@dataclass(slots=True)
class SchedulerStats:
    """Counters of a run (bounded: nothing is kept per period)."""

    cycles: int = 0
    overruns: int = 0
    skipped: int = 0  # periods that got no cycle (their rows come from ``skip``)
    lateness: QuantileSketch = field(default_factory=QuantileSketch)  # [s] of each cycle


WARN_EVERY = 10.0  # [s] of the scheduler's clock between two overrun warnings


class FixedRateScheduler:
    """Run ``cycle(timing)`` every ``period`` seconds on absolute deadlines (module docstring).

    Parameters
    ----------
    period : float
        Wall period T [s] (the control period divided by ``--speed``).
    clock : Clock
        :class:`RealtimeClock` or :class:`LockstepClock` (or a fake in tests).
    """

    def __init__(self, period: float, clock: Clock) -> None:
        if not period > 0:
            raise ValueError(f"period must be > 0, got {period!r}")
        self.period = period
        self.clock = clock
        self.stats = SchedulerStats()
        self._warn_at: float | None = None
        self._warn_n = 0
        self._warn_worst = 0.0

    def _note_overrun(self, now: float, late: float) -> None:
        self._warn_n += 1
        self._warn_worst = max(self._warn_worst, late)
        if self._warn_at is None:
            self._warn_at = now
        if now - self._warn_at >= WARN_EVERY or self.stats.overruns == 1:
            log.warning("%d overrun%s in the last %.0f s, worst lateness %.1f ms",
                        self._warn_n, "" if self._warn_n == 1 else "s",
                        max(now - self._warn_at, 0.0), self._warn_worst * 1e3)
            self._warn_at, self._warn_n, self._warn_worst = now, 0, 0.0

    async def run(self, cycle: Callable[[CycleTiming], Awaitable[None]], *,
                  skip: Callable[[int], Awaitable[None]] | None = None,
                  cycles: int | None = None, stop: asyncio.Event | None = None) -> None:
        """Call ``cycle`` once per period until ``cycles`` periods passed or ``stop`` is set.

        ``skip(k)`` is called for each period an overrun skipped (before the late cycle);
        skipped periods count towards ``cycles``.
        """
        clock, period, stats = self.clock, self.period, self.stats
        t0 = clock.now()
        k = 0
        while (cycles is None or k < cycles) and not (stop is not None and stop.is_set()):
            deadline = t0 + k * period
            await clock.sleep_until(deadline)
            start = clock.now()
            late = start - deadline
            overrun = late > period
            if overrun:
                stats.overruns += 1
                self._note_overrun(start, late)
                missed = int(late / period)  # whole periods whose deadlines passed
                if cycles is not None:
                    missed = min(missed, cycles - k - 1)
                for j in range(k, k + missed):
                    stats.skipped += 1
                    if skip is not None:
                        await skip(j)
                k += missed
                deadline = t0 + k * period
                late = start - deadline
            await cycle(CycleTiming(k, deadline, start, late, overrun))
            stats.cycles += 1
            stats.lateness.add(late)
            k += 1

    @property
    def periods(self) -> int:
        """Periods run or skipped so far."""
        return self.stats.cycles + self.stats.skipped
