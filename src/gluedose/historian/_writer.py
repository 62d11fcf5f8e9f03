"""The historian writer: a queue the control loop hands periods to, and a thread that stores them.

The control loop calls :meth:`Writer.period` once per period. It stamps the row's ``wall`` (the
Unix time the runtime wrote it: a row that waits in the buffer through a full disk keeps the
time of its period), appends it to a queue and returns: no lock held for more than an append,
no I/O, no exception (a store error shows in :meth:`Writer.health`). The writer thread takes
what is queued and writes it in one transaction — normally one period, committed as soon as it
arrives, so a SIGKILL loses at most the period in flight; after a stall, everything that queued
up meanwhile, still in order.

When the store refuses (disk full, file locked, server away) the rows stay in memory, in order,
and the thread retries with a backoff (50 ms doubling to 1 s); ``failing`` is set so the runtime
raises its alarm. At most ``buffer_rows`` rows are held: beyond, new rows are dropped and
counted (``overflowed``), and once the store accepts again an ``historian`` event says how many
rows of which times were lost. Audit rows are never dropped (they are a person's actions, not a
100 Hz stream). Idle time goes to retention (:meth:`Store.maintain`, one bounded unit a call).

The audit chain is computed here, as each audit row is first handed to the store, so ids and
hashes are sequential whatever the store (:mod:`gluedose.historian._audit`).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from gluedose.errors import GluedoseError
from gluedose.historian._audit import chain_hash
from gluedose.historian._protocol import HistorianHealth

log = logging.getLogger(__name__)

MAX_BATCH = 2000  # items in one transaction while catching up
BACKOFF_MIN, BACKOFF_MAX = 0.05, 1.0  # [s]
MAINTAIN_EVERY = 1.0  # [s] at least one retention unit this often, even when busy


class StoreError(GluedoseError):
    """A store refused a write or a read (the message says why, in one line)."""


class Store(Protocol):
    """What a store module implements for the writer (one transaction per call)."""

    def open_run(self, started: float) -> int:
        """Allocate and register a new run number."""
        ...

    def audit_head(self) -> tuple[int, str]:
        """The last audit id and hash (0 and the chain's start when empty)."""
        ...

    def write(self, samples: list[list[Any]], events: list[list[Any]],
              audit: list[list[Any]]) -> None:
        """Write rows in one transaction (idempotent by primary key); StoreError if refused.

        ``samples`` rows are the ``samples`` columns; ``events`` rows are ``(run, seq, t,
        wall, loop, kind, text)``; ``audit`` rows the ``audit`` columns.
        """
        ...

    def maintain(self, now: float, active_run: int) -> bool:
        """One bounded unit of retention work; True if more is waiting."""
        ...

    def state(self) -> tuple[int, int, str]:
        """Rows spooled, rows forwarded, the server's error (store-and-forward; else 0, 0, "")."""
        ...

    def close(self) -> None:
        """Release the store."""
        ...


def _num(v: Any) -> float | None:
    """A REAL or NULL: None, NaN and ±inf are NULL."""
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


class _Item:
    __slots__ = ("audit", "events", "rows", "sample")

    def __init__(self, sample: list[Any] | None, events: list[list[Any]],
                 audit: list[Any] | None = None) -> None:
        self.sample = sample
        self.events = events
        self.audit = audit
        self.rows = (sample is not None) + len(events) + (audit is not None)


#: The longest a blocking writer's producer waits for room [s] before a row is dropped.
BLOCK_LIMIT = 10.0


class Writer:
    """The :class:`~gluedose.historian.Historian` over any :class:`Store`.

    Parameters
    ----------
    store : Store
        Where rows go.
    buffer_rows : int
        Rows held in memory at most while the store does not accept them.
    clock : callable, optional
        Wall time [Unix s] for ``wall`` and for retention (injectable: tests and benchmarks
        simulate a year).
    maintain : bool, optional
        Run retention in idle time (default True).
    block_when_full : bool, optional
        A period that finds ``buffer_rows`` held waits for room (at most
        :data:`BLOCK_LIMIT` s, then it is dropped and counted) instead of being dropped: a
        lockstep run must not outrun its store.
    """

    def __init__(self, store: Store, buffer_rows: int = 100_000, *,
                 clock: Callable[[], float] = time.time, maintain: bool = True,
                 block_when_full: bool = False) -> None:
        self._block = bool(block_when_full)
        self._store = store
        self._clock = clock
        self._buffer_rows = int(buffer_rows)
        self._run = store.open_run(clock())
        self._audit_id, self._audit_hash = store.audit_head()
        self._seq = 0
        self._inbox: deque[_Item] = deque()
        self._pending: list[_Item] = []  # taken by the thread, not yet committed
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._deadline = math.inf
        self._maintain = maintain
        # counters (under _lock)
        self._items = 0
        self._rows = 0
        self._backlog_max = 0
        self._overflowed = 0
        self._overflow_reported = 0
        self._overflow_first: tuple[str, float] | None = None
        self._overflow_last: tuple[str, float] | None = None
        self._failing = False
        self._last_error = ""
        self._written = 0
        self._thread = threading.Thread(target=self._loop, name="gluedose-historian",
                                        daemon=True)
        self._thread.start()

    @property
    def run(self) -> int:
        """This run's number."""
        return self._run

    @property
    def backlog_max(self) -> int:
        """The largest backlog so far (periods)."""
        return self._backlog_max

    @property
    def store(self) -> Store:
        """The store (for tests and the benchmarks)."""
        return self._store

    # -- the producer side (control loop, servers): append and return ----------------------

    def _put(self, item: _Item, *, droppable: bool, where: tuple[str, float]) -> None:
        if self._block and droppable:
            self._wait_for_room(item.rows)
        with self._lock:
            if droppable and self._rows + item.rows > self._buffer_rows:
                self._overflowed += item.rows
                if self._overflow_first is None:
                    self._overflow_first = where
                self._overflow_last = where
                return
            self._inbox.append(item)
            self._items += 1
            self._rows += item.rows
            if self._items > self._backlog_max:
                self._backlog_max = self._items
        self._wake.set()

    def _wait_for_room(self, rows: int) -> None:
        """Wait (bounded) until ``rows`` more fit into the buffer or the writer has failed."""
        deadline = time.monotonic() + BLOCK_LIMIT
        while True:
            with self._lock:
                if self._rows + rows <= self._buffer_rows or self._failing:
                    return
            self._wake.set()
            if time.monotonic() >= deadline:
                return
            time.sleep(0.001)

    def period(self, loop: str, k: int, t: float, sp: float | None, pv: float | None,
               pv_raw: float | None, cv: float | None, cv_applied: float | None, mode: str,
               status: int, late_ms: float | None,
               events: Sequence[tuple[str, str]] = ()) -> None:
        """Queue one period: its row and its events, written in one transaction."""
        try:
            run = self._run
            wall = self._clock()
            row = [run, str(loop), int(k), float(t), wall, _num(sp), _num(pv), _num(pv_raw),
                   _num(cv), _num(cv_applied), str(mode), int(status), _num(late_ms)]
            evs = [[run, None, float(t), wall, str(loop), str(kind), str(text)]
                   for kind, text in events]
        except (TypeError, ValueError) as exc:  # a bad value must not stop the loop
            self._note_error(f"period {k!r} of {loop!r} not recorded: {exc}")
            return
        self._put(_Item(row, evs), droppable=True, where=(str(loop), float(t)))

    def event(self, loop: str, t: float, kind: str, text: str) -> None:
        """Queue an event outside a period (start, stop)."""
        try:
            ev = [self._run, None, float(t), self._clock(), str(loop), str(kind), str(text)]
        except (TypeError, ValueError) as exc:
            self._note_error(f"event {kind!r} not recorded: {exc}")
            return
        self._put(_Item(None, [ev]), droppable=True, where=(str(loop), float(t)))

    def audit(self, user: str, role: str, client: str, target: str, old: str | None,
              new: str | None, result: str) -> None:
        """Queue an audit row; its id, wall and hash are assigned in order by the writer."""
        row = [None, self._clock(), _text(user), _text(role), _text(client), _text(target),
               _text(old), _text(new), _text(result), None, None]
        self._put(_Item(None, [], row), droppable=False, where=("", math.nan))

    def health(self) -> HistorianHealth:
        """Backlog, buffer, overflow and the store's state, now."""
        spooled, forwarded, server_error = self._store.state()
        with self._lock:
            return HistorianHealth(
                backlog=self._items, backlog_max=self._backlog_max, buffered=self._rows,
                overflowed=self._overflowed, failing=self._failing,
                last_error=self._last_error, written=self._written, spooled=spooled,
                forwarded=forwarded, server_error=server_error)

    def _note_error(self, text: str) -> None:
        with self._lock:
            self._last_error = text
        log.error("historian: %s", text)

    # -- the writer thread -------------------------------------------------------------------

    def _take(self) -> None:
        """Move queued items to the pending list (bounded per lock hold)."""
        with self._lock:
            room = MAX_BATCH - len(self._pending)
            while room > 0 and self._inbox:
                self._pending.append(self._inbox.popleft())
                room -= 1

    def _overflow_event(self) -> list[Any] | None:
        with self._lock:
            lost = self._overflowed - self._overflow_reported
            if lost <= 0 or self._failing:
                return None
            first, last = self._overflow_first, self._overflow_last
            self._overflow_reported = self._overflowed
            self._overflow_first = self._overflow_last = None
        loop, t0 = first or ("", math.nan)
        t1 = (last or ("", math.nan))[1]
        text = (f"{lost} rows dropped while the store did not accept them (buffer_rows "
                f"{self._buffer_rows} full), t = {t0:g} … {t1:g} s")
        log.error("historian: %s", text)
        return [self._run, None, t0 if math.isfinite(t0) else 0.0, None, loop, "historian",
                text]

    def _batch(self, n: int) -> tuple[list[list[Any]], list[list[Any]], list[list[Any]]]:
        """The rows of the first ``n`` pending items (seq and the audit chain set once)."""
        wall = self._clock()
        samples: list[list[Any]] = []
        events: list[list[Any]] = []
        audit: list[list[Any]] = []
        for item in self._pending[:n]:
            if item.sample is not None:
                if item.sample[4] is None:
                    item.sample[4] = wall
                samples.append(item.sample)
            for ev in item.events:
                if ev[1] is None:
                    ev[1] = self._seq
                    self._seq += 1
                    if ev[3] is None:
                        ev[3] = wall
                events.append(ev)
            if item.audit is not None:
                a = item.audit
                if a[0] is None:
                    self._audit_id += 1
                    h = chain_hash(self._audit_id, a[1], a[2], a[3], a[4], a[5], a[6], a[7],
                                   a[8], self._audit_hash)
                    a[0], a[9], a[10] = self._audit_id, self._audit_hash, h
                    self._audit_hash = h
                audit.append(a)
        return samples, events, audit

    def _write_pending(self) -> bool:
        """Write the pending items; False if the store refused (they stay pending)."""
        extra = self._overflow_event()
        if extra is not None:
            self._pending.insert(0, _Item(None, [extra]))
            with self._lock:
                self._items += 1
                self._rows += 1
        n = len(self._pending)
        samples, events, audit = self._batch(n)
        try:
            self._store.write(samples, events, audit)
        except StoreError as exc:
            with self._lock:
                if not self._failing:
                    log.error("historian: the store refused a write: %s", exc)
                self._failing = True
                self._last_error = str(exc)
            return False
        rows = sum(it.rows for it in self._pending)
        del self._pending[:]
        with self._lock:
            if self._failing:
                log.warning("historian: the store accepts writes again")
            self._failing = False
            self._items -= n
            self._rows -= rows
            self._written += rows
        return True

    def _write_safely(self) -> bool:
        try:
            return self._write_pending()
        except Exception as exc:  # a bug in a store: keep the rows, show it, retry
            log.exception("historian: write failed")
            with self._lock:
                self._failing = True
                self._last_error = f"{type(exc).__name__}: {exc}"
            return False

    def _maintain_once(self) -> bool:
        try:
            return self._store.maintain(self._clock(), self._run)
        except StoreError as exc:
            log.warning("historian: retention: %s", exc)
        except Exception:  # a bug in retention must not stop the writes
            log.exception("historian: retention failed")
        return False

    def _loop(self) -> None:
        backoff = BACKOFF_MIN
        more = False
        next_maintain = time.monotonic() + MAINTAIN_EVERY
        while True:
            self._wake.clear()
            self._take()
            if self._pending:
                if not self._write_safely():
                    if self._stopping.is_set() and time.monotonic() > self._deadline:
                        return
                    # new rows do not shorten the backoff; a close does, once
                    if self._stopping.is_set():
                        time.sleep(backoff)
                    else:
                        self._stopping.wait(backoff)
                    backoff = min(BACKOFF_MAX, 2 * backoff)
                    continue
                backoff = BACKOFF_MIN
            elif self._stopping.is_set():
                return
            if self._stopping.is_set():
                continue
            now = time.monotonic()
            due = now >= next_maintain
            if self._inbox and not due:
                continue
            if self._maintain and not self._failing and (more or due):
                more = self._maintain_once()
                next_maintain = now + MAINTAIN_EVERY
                continue
            if not self._inbox:
                self._wake.wait(max(0.0, next_maintain - time.monotonic()))

    def close(self, timeout: float = 10.0) -> None:
        """Write what is queued (for at most ``timeout`` [s]), stop the thread, close."""
        self._deadline = time.monotonic() + timeout
        self._stopping.set()
        self._wake.set()
        self._thread.join(timeout + 2.0)
        if self._thread.is_alive():
            log.error("historian: the writer did not finish in %.0f s", timeout)
            return
        left = self.health()
        if left.buffered:
            log.error("historian: %d rows not written at close (the store refused: %s)",
                      left.buffered, left.last_error)
        try:
            self._store.close()
        except StoreError as exc:
            log.warning("historian: close: %s", exc)


def _text(v: Any) -> str | None:
    return None if v is None else str(v)
