"""The runtime → HMI hand-over: a bounded, drop-oldest queue of samples, posted from any thread.

The control loop calls :meth:`SampleBus.publish` once per loop per period. It must never wait
on the HMI: the call appends one tuple to a bounded :class:`collections.deque` under a lock held
for that append only, and wakes the HMI's event loop at most once until the HMI has drained the
queue (``call_soon_threadsafe`` is a write to a self-pipe; one per drain, not per sample). When
the HMI falls behind (a stalled browser, a busy machine), the oldest samples are dropped and
counted (:attr:`SampleBus.dropped`): the trend then has a gap the historian fills on the next
zoom, and the control loop is never slowed.
"""

from __future__ import annotations

import asyncio
import collections
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

#: Default bound of the queue [samples]: 10 s of two loops at 100 Hz.
DEFAULT_CAPACITY = 2000


@dataclass(frozen=True, slots=True)
class Sample:
    """One loop's period as the HMI draws it.

    ``wall`` is the Unix time the runtime published it [s] (the benchmark's "sample" instant);
    ``pv`` is None when the PV was not usable this period.
    """

    loop: str
    k: int
    t: float
    sp: float
    pv: float | None
    cv: float
    cv_applied: float
    mode: str
    status: int
    wall: float

    def row(self) -> list[float | int | str | None]:
        """The JSON row of the websocket ``samples`` message (``ROW_FIELDS`` order)."""
        return [self.k, _js(self.t), _js(self.sp), _js(self.pv), _js(self.cv),
                _js(self.cv_applied), self.mode, self.status, round(self.wall, 4)]


#: Field order of :meth:`Sample.row` (sent once in the websocket ``hello``).
ROW_FIELDS = ("k", "t", "sp", "pv", "cv", "cv_applied", "mode", "status", "wall")


def _js(v: float | None) -> float | None:
    """A JSON-safe number: NaN/Inf become null (JSON has no NaN)."""
    if v is None or not math.isfinite(v):
        return None
    return float(v)


class SampleBus:
    """Bounded drop-oldest queue from the control thread to the HMI's event loop.

    Parameters
    ----------
    capacity : int
        Samples kept at most; older ones are dropped and counted, >= 1.
    clock : callable, optional
        Wall clock [s] stamped on each sample (default :func:`time.time`).
    """

    def __init__(self, capacity: int = DEFAULT_CAPACITY,
                 clock: Callable[[], float] = time.time) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be an integer >= 1, got {capacity!r}")
        self.capacity = capacity
        self._q: collections.deque[Sample] = collections.deque(maxlen=capacity)
        self._lock = threading.Lock()
        self._clock = clock
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake: Callable[[], None] | None = None
        self._wake_pending = False
        self.published = 0
        self.dropped = 0

    def attach(self, loop: asyncio.AbstractEventLoop, wake: Callable[[], None]) -> None:
        """Call ``wake()`` on ``loop`` (thread-safely) when samples arrive after a drain."""
        with self._lock:
            self._loop, self._wake = loop, wake
            self._wake_pending = False

    def detach(self) -> None:
        """Stop waking anyone (samples are still queued and dropped when full)."""
        with self._lock:
            self._loop, self._wake = None, None

    def publish(self, loop: str, k: int, t: float, sp: float, pv: float | None, cv: float,
                cv_applied: float, mode: str, status: int) -> None:
        """Queue one period of ``loop`` (never blocks, never raises for the HMI's state).

        Parameters
        ----------
        loop : str
            Loop name.
        k : int
            Period index.
        t : float
            Loop time k·T [s].
        sp, pv, cv, cv_applied : float
            Working setpoint and PV [PV units] (pv None: not usable), requested and applied
            output [output units].
        mode : str
            Loop mode after the period.
        status : int
            Status bits of the period.
        """
        s = Sample(loop, k, t, sp, pv, cv, cv_applied, mode, status, self._clock())
        wake = None
        with self._lock:
            if len(self._q) == self.capacity:
                self.dropped += 1
            self._q.append(s)
            self.published += 1
            if self._wake is not None and not self._wake_pending:
                self._wake_pending = True
                wake, ev = self._wake, self._loop
        if wake is not None and ev is not None:
            try:
                ev.call_soon_threadsafe(wake)
            except RuntimeError:  # the HMI's loop closed meanwhile: nobody to wake
                with self._lock:
                    self._wake_pending = False

    def drain(self) -> list[Sample]:
        """Everything queued, oldest first (the next publish wakes the HMI again)."""
        with self._lock:
            out = list(self._q)
            self._q.clear()
            self._wake_pending = False
        return out
