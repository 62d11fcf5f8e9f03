"""Fixed-rate scheduler on absolute deadlines, with an injectable clock.

Deadlines are ``t0 + k·T`` (T the wall period). A cycle that starts more than one period after
its deadline is an *overrun*: it is counted, flagged (status 0x0800) and the schedule is
re-anchored at the late start, so missed deadlines are dropped — never run in a burst — and
``k`` still counts every cycle without a gap. A cycle late by less than a period keeps the
absolute schedule (the next deadline is still in the future).

Waiting (shared/DESIGN.md §6 traps): asyncio's sleeps wake about 1 ms late (epoll has
millisecond resolution), so :class:`RealtimeClock` sleeps with asyncio until ``deadline −
spin_margin`` (1.5 ms) and then finishes with ``time.sleep`` (``clock_nanosleep``, sub-0.1 ms)
for the rest — a short block of the event loop instead of a busy spin.

:class:`LockstepClock` is the same interface over plant time: "sleeping" to a deadline advances
the embedded twin to it, as fast as the machine allows. The scheduler, the cycle, the block and
the loop step are the realtime ones.
"""

from __future__ import annotations

import asyncio
import logging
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


@dataclass(slots=True)
class SchedulerStats:
    """Counters of a run."""

    cycles: int = 0
    overruns: int = 0
    lateness: list[float] = field(default_factory=list)  # [s], one per cycle


class FixedRateScheduler:
    """Run ``cycle(timing)`` every ``period`` seconds on absolute deadlines.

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

    async def run(self, cycle: Callable[[CycleTiming], Awaitable[None]], *,
                  cycles: int | None = None, stop: asyncio.Event | None = None) -> None:
        """Call ``cycle`` once per period until ``cycles`` ran or ``stop`` is set."""
        clock, period, stats = self.clock, self.period, self.stats
        anchor = clock.now()
        n = 0  # cycles since the anchor
        k = 0
        while (cycles is None or k < cycles) and not (stop is not None and stop.is_set()):
            deadline = anchor + n * period
            await clock.sleep_until(deadline)
            start = clock.now()
            late = start - deadline
            overrun = late > period
            if overrun:
                stats.overruns += 1
                log.warning("cycle %d started %.1f ms late (overrun): schedule re-anchored",
                            k, late * 1e3)
                anchor, n = start, 0
            await cycle(CycleTiming(k, deadline, start, late, overrun))
            stats.cycles += 1
            stats.lateness.append(late)
            k += 1
            n += 1
