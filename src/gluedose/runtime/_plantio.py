"""Plant I/O: the adapter protocol, the adapter seam, bounded calls and the link supervisor.

An adapter only moves values: ``connect`` / ``read`` / ``write`` / ``close``, each raising
:class:`PlantIOError` on any failure; a protocol is one module (``_io_opcua``, ``_io_modbus``)
that exports an :class:`Adapter` — its URL scheme, its CONFIG table of tags, its tag parser and
its factory — listed in :data:`gluedose.runtime._adapters.ADAPTERS`. :class:`Link` wraps one
and owns the policy:

* every call is bounded by its own full ``timeout`` from the moment it starts (a deadline, not
  what is left of the period): a write started late still gets all of it;
* a busy machine is not a slow plant: when the timer of a call fires late because *this*
  process could not run (it was descheduled, or the event loop was blocked), the call gets the
  time it lost once more, and a reply that arrived meanwhile is taken (:func:`bounded`);
* a failed call fails only that period (a late sample, counted; the loop block decides when a
  run of them is a fault); a lost connection, or ``drop_after`` failed calls in a row, drops the
  connection and wakes the reconnect supervisor (OPC UA and Modbus TCP both match replies to
  requests, so a late reply is discarded);
* the supervisor reconnects with a backoff from ``backoff_min`` doubling to ``backoff_max``
  (≤ 0.5 s), each attempt bounded by ``connect_timeout``; meanwhile calls fail at once;
* at start the plant must answer within the run's ``--connect-timeout``
  (:meth:`Link.start` raises :class:`~gluedose.errors.ConfigError` naming the address).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from gluedose._tables import TableReader
from gluedose.blocks import Event, Reading
from gluedose.errors import ConfigError

log = logging.getLogger(__name__)

T = TypeVar("T")
STALL_FACTOR = 0.5  # a timer late by more than this share of its timeout was our own stall


class PlantIOError(Exception):
    """A read, write or connect to the plant failed (the link policy decides what follows).

    ``lost`` True: the connection itself is gone (closed, refused, reset).
    """

    def __init__(self, message: str, *, lost: bool = False) -> None:
        super().__init__(message)
        self.lost = lost


@dataclass(frozen=True, slots=True)
class PlantSample:
    """One read: the PV and, when the plant serves them, the actuator readback and diagnostics."""

    pv: float
    y_true: float | None = None
    watchdog: bool | None = None
    readback: float | None = None


class PlantIO(Protocol):
    """An adapter to a plant."""

    description: str

    async def connect(self, timeout: float) -> None:
        """Open the connection (raise PlantIOError)."""

    async def read(self) -> PlantSample:
        """Read PV and diagnostics (raise PlantIOError)."""

    async def write(self, cv: float) -> None:
        """Write the output (raise PlantIOError)."""

    async def close(self) -> None:
        """Close (never raises)."""


@dataclass(frozen=True, slots=True)
class Adapter:
    """One PLC protocol: what the runtime needs to know of it (the seam of a new protocol).

    ``parse_tags(table)`` reads the protocol's CONFIG table (``None``: the twin's tag map);
    ``make(url, host, port, tags, timeout)`` builds the :class:`PlantIO`.
    """

    scheme: str
    table: str
    parse_tags: Callable[[TableReader | None], Any]
    make: Callable[[str, str, int, Any, float], PlantIO]
    serves_y_true: Callable[[Any], bool]
    serves_readback: Callable[[Any], bool]


def sub_table(t: TableReader, key: str) -> TableReader | None:
    """An optional sub-table of a tag map."""
    return t.table(key) if t.has(key) else None


async def bounded(make: Callable[[], Awaitable[T]], timeout: float) -> T:
    """Await ``make()`` for at most ``timeout`` seconds of the plant's time (module docstring).

    Raises TimeoutError when the plant did not answer in time; a timer that fired late by more
    than :data:`STALL_FACTOR`·timeout (this process was not running) grants the lost time once.
    """
    loop = asyncio.get_running_loop()
    task = asyncio.ensure_future(make())
    t0 = loop.time()
    done, _ = await asyncio.wait({task}, timeout=timeout)
    if not done:
        await asyncio.sleep(0)  # let a reply that arrived during a stall be processed
        await asyncio.sleep(0)
        stalled = loop.time() - t0 - timeout
        if not task.done() and stalled > STALL_FACTOR * timeout:
            await asyncio.wait({task}, timeout=min(stalled, 10 * timeout))
    if task.done():
        return task.result()
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError, Exception):
        await task
    raise TimeoutError(f"no answer in {timeout * 1e3:.1f} ms")


class Link:
    """Bounded calls and one reconnect policy around an adapter (module docstring).

    Parameters
    ----------
    io : PlantIO
        The adapter.
    timeout : float or None
        Bound of each read and each write [s]; None only for the in-process twin of a
        lockstep run, whose calls never wait.
    connect_timeout : float
        Bound of each reconnection attempt [s].
    backoff_min, backoff_max : float
        Reconnect backoff [s]: doubles from min to max (max ≤ 0.5 s).
    drop_after : int
        Failed calls in a row (timeouts, bad replies) that drop the connection.
    sleep : callable
        The supervisor's wait between attempts (``asyncio.sleep``; injectable for tests).
    """

    def __init__(self, io: PlantIO, *, timeout: float | None, connect_timeout: float = 1.0,
                 backoff_min: float = 0.05, backoff_max: float = 0.25,
                 drop_after: int = 10,
                 sleep: Callable[[float], Awaitable[None]] = asyncio.sleep) -> None:
        if not (0 < backoff_min <= backoff_max <= 0.5):
            raise ConfigError(f"reconnect backoff must satisfy 0 < min <= max <= 0.5 s, got "
                              f"{backoff_min!r}, {backoff_max!r}")
        self.io = io
        self.timeout = timeout
        self.connect_timeout = connect_timeout
        self.backoff_min, self.backoff_max = backoff_min, backoff_max
        self.drop_after = drop_after
        self._failures = 0
        self.connected = False
        self.reconnects = 0
        self.attempts = 0  # reconnection attempts since the last loss (tests, the summary)
        self.events: list[Event] = []
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._lost_at: float | None = None
        self._closing = False
        self.failed_reads = 0
        self.failed_writes = 0
        self.loss = ""  # why the link was last lost
        self._sleep = sleep

    async def start(self, deadline_s: float,
                    waiting: Callable[[float, str], None] | None = None) -> None:
        """Connect within ``deadline_s`` seconds (retrying), then run the supervisor.

        ``waiting(seconds_left, last_error)`` is called about once a second while the plant
        does not answer. Raises ConfigError (one line naming the address) if it never does.
        """
        loop = asyncio.get_running_loop()
        end = loop.time() + deadline_s
        last, told = "", loop.time()
        delay = self.backoff_min
        while True:
            left = end - loop.time()
            try:
                await self.io.connect(max(min(left, max(self.connect_timeout, 2.0)), 0.05))
                break
            except PlantIOError as exc:
                last = str(exc)
            left = end - loop.time()
            if left <= 0:
                raise ConfigError(f"the plant at {self.io.description} did not answer within "
                                  f"{deadline_s:g} s (--connect-timeout): {last}")
            if waiting is not None and loop.time() - told >= 1.0:
                waiting(left, last)
                told = loop.time()
            await asyncio.sleep(min(delay, left))
            delay = min(2 * delay, 0.5)
        self.connected = True
        self._task = asyncio.ensure_future(self._supervise())

    def _failed(self, why: str, lost: bool) -> None:
        self._failures += 1
        if lost or self._failures >= self.drop_after:
            self._lost(why if lost else f"{self._failures} failed calls in a row: {why}")

    def _lost(self, why: str) -> None:
        if self.connected:  # the runtime raises the loop's ``link`` alarm with this text
            self._lost_at = time.monotonic()
            self.loss = f"link to {self.io.description} lost: {why}"
            log.info(self.loss)
        self.connected = False
        self._wake.set()

    async def _supervise(self) -> None:
        while not self._closing:
            await self._wake.wait()
            self._wake.clear()
            if self.connected:
                continue
            await self.io.close()
            delay = self.backoff_min
            self.attempts = 0
            while not self.connected and not self._closing:
                self.attempts += 1
                try:
                    await self.io.connect(self.connect_timeout)
                except (PlantIOError, ConfigError) as exc:  # a changed PLC program: keep trying
                    log.log(logging.ERROR if isinstance(exc, ConfigError) else logging.DEBUG,
                            "reconnect attempt %d: %s", self.attempts, exc)
                    await self._sleep(delay)
                    delay = min(2 * delay, self.backoff_max)
                    continue
                self.connected = True
                self._failures = 0
                self.reconnects += 1
                down = time.monotonic() - (self._lost_at or time.monotonic())
                self._lost_at = None
                text = f"link to {self.io.description} back after {down:.2f} s " \
                       f"({self.attempts} attempt{'s' if self.attempts > 1 else ''})"
                log.info(text)
                self.events.append(Event("reconnect", text))

    async def read(self, timeout: float | None = None) -> tuple[Reading, PlantSample | None]:
        """Read, bounded by ``timeout`` (default: the link's); a failure is ok False."""
        if not self.connected:
            self.failed_reads += 1
            return Reading(None, False, "not connected"), None
        bound = self.timeout if timeout is None else timeout
        try:
            s = await (self.io.read() if bound is None else bounded(self.io.read, bound))
        except TimeoutError as exc:
            self.failed_reads += 1
            self._failed(f"read: {exc}", False)
            return Reading(None, False, "timeout"), None
        except PlantIOError as exc:
            self.failed_reads += 1
            self._failed(str(exc), exc.lost)
            return Reading(None, False, str(exc)), None
        self._failures = 0
        return Reading(s.pv, True, readback=s.readback), s

    async def write(self, cv: float, timeout: float | None = None) -> bool:
        """Write, bounded by ``timeout`` (default: the link's); False when it failed."""
        if not self.connected:
            self.failed_writes += 1
            return False
        bound = self.timeout if timeout is None else timeout
        try:
            await (self.io.write(cv) if bound is None
                   else bounded(lambda: self.io.write(cv), bound))
        except TimeoutError as exc:
            self.failed_writes += 1
            self._failed(f"write: {exc}", False)
            return False
        except PlantIOError as exc:
            self.failed_writes += 1
            self._failed(str(exc), exc.lost)
            return False
        return True

    def drain_events(self) -> list[Event]:
        """Events since the last call."""
        ev, self.events = self.events, []
        return ev

    async def stop(self) -> None:
        """Stop the supervisor and close the adapter (bounded)."""
        self._closing = True
        self._wake.set()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(self.io.close(), 1.0)
