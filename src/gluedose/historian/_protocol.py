"""The historian seam: one writer protocol, one reader protocol, and the records they pass.

A store (SQLite, PostgreSQL, PostgreSQL with a local spool) is one module behind these; the
runtime writes through :class:`Historian`, and ``gluedose history``, ``identify`` and
``steptest`` read through :class:`HistoryReader` — one schema check, in the store's reader.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

#: Resolutions a reader returns: every raw row; points reconstructed from the compressed
#: signals (each within its stated deviation); 1 s aggregates (count, min, max, mean, last).
RESOLUTIONS = ("raw", "compressed", "1s")


@dataclass(frozen=True, slots=True)
class HistorianHealth:
    """What the runtime reads every period (a copy; taking it locks for microseconds).

    Attributes
    ----------
    backlog : int
        Periods (and lone events) handed to the historian and not yet committed.
    backlog_max : int
        The largest backlog so far.
    buffered : int
        Rows (samples, events, audit) held in memory, not yet committed.
    overflowed : int
        Rows dropped because ``buffer_rows`` were already held (never silent: also written as
        an event once the store accepts again).
    failing : bool
        The last write was refused (disk full, server away, file locked): raise an alarm.
    last_error : str
        The last store error (empty if none).
    written : int
        Rows committed so far.
    spooled : int
        Rows in the local store-and-forward spool, waiting for the server (PostgreSQL only).
    forwarded : int
        Rows forwarded from the spool to the server so far.
    server_error : str
        Why the server is away (empty while it answers, and for SQLite).
    """

    backlog: int = 0
    backlog_max: int = 0
    buffered: int = 0
    overflowed: int = 0
    failing: bool = False
    last_error: str = ""
    written: int = 0
    spooled: int = 0
    forwarded: int = 0
    server_error: str = ""


@dataclass(frozen=True, slots=True)
class RunInfo:
    """One run of one loop as the reader sees it.

    Attributes
    ----------
    run : int
        Run number (unique per plant and line).
    loop : str
        Loop name.
    scenario, kind : str or None
        From the run's start event when it says so.
    start : float or None
        Wall time of the first sample [Unix s].
    samples : int
        Periods recorded (k of the last sample + 1).
    faults : int
        ``fault`` events of the run and loop.
    plant, line : str
        Identification (PostgreSQL; empty for SQLite).
    raw_from : float or None
        First t still kept raw [s] (None: nothing raw; older spans are compressed).
    t_end : float or None
        t of the last sample [s].
    """

    run: int
    loop: str
    scenario: str | None
    kind: str | None
    start: float | None
    samples: int
    faults: int
    plant: str = ""
    line: str = ""
    raw_from: float | None = None
    t_end: float | None = None


@dataclass(frozen=True, slots=True, eq=False)
class SampleChunk:
    """A bounded piece of a span, in one resolution.

    Attributes
    ----------
    resolution : str
        One of :data:`RESOLUTIONS`.
    columns : tuple of str
        Column names: the ``samples`` columns for raw and compressed; for ``1s`` ``run``,
        ``loop``, ``t`` (start of the second), ``n``, ``<signal>_<min|max|mean|last>``,
        ``status`` (OR), ``mode`` (last), ``wall``.
    rows : list of tuple
        The rows (None where NULL).
    """

    resolution: str
    columns: tuple[str, ...]
    rows: list[tuple[Any, ...]]

    def column(self, name: str) -> np.ndarray:
        """One column as a float array (NULL as NaN)."""
        i = self.columns.index(name)
        return np.array([np.nan if r[i] is None else r[i] for r in self.rows], dtype=np.float64)

    def __len__(self) -> int:
        return len(self.rows)


class Historian(Protocol):
    """The writer: the runtime hands it each period and never waits for it.

    Every method queues and returns at once and never raises into the control loop; a store
    that fails shows in :meth:`health`.
    """

    @property
    def run(self) -> int:
        """This run's number."""
        ...

    @property
    def backlog_max(self) -> int:
        """The largest backlog so far (periods)."""
        ...

    def period(self, loop: str, k: int, t: float, sp: float | None, pv: float | None,
               pv_raw: float | None, cv: float | None, cv_applied: float | None, mode: str,
               status: int, late_ms: float | None,
               events: Sequence[tuple[str, str]] = ()) -> None:
        """Queue one period: its ``samples`` row and its events (one transaction)."""
        ...

    def event(self, loop: str, t: float, kind: str, text: str) -> None:
        """Queue an event outside a period (start, stop)."""
        ...

    def audit(self, user: str, role: str, client: str, target: str, old: str | None,
              new: str | None, result: str) -> None:
        """Queue an audit row (hash-chained in the writer, in order)."""
        ...

    def health(self) -> HistorianHealth:
        """The writer's health now."""
        ...

    def close(self, timeout: float = 10.0) -> None:
        """Write what is queued (bounded by ``timeout`` [s]) and close the store."""
        ...


class HistoryReader(Protocol):
    """Reads a historian written by any store: runs, spans of samples, events, audit."""

    source: str

    def runs(self) -> list[RunInfo]:
        """Every run and loop, in run order."""
        ...

    def samples(self, run: int, loop: str, t_from: float | None = None,
                t_to: float | None = None, *, resolution: str = "auto",
                regular: bool = False, chunk_rows: int = 10_000) -> Iterator[SampleChunk]:
        """The samples of ``run``/``loop`` with ``t_from <= t <= t_to``, in chunks.

        ``resolution="auto"`` gives raw rows where they are kept and reconstructed
        (compressed) rows where not; ``"1s"`` gives 1 s aggregates over the whole span (from
        the raw rows where they are kept). With ``regular``, a compressed span is
        reconstructed at every k (what identification needs); otherwise at the archived
        points.
        """
        ...

    def events(self, run: int, loop: str | None = None, t_from: float | None = None,
               t_to: float | None = None) -> Iterator[tuple[Any, ...]]:
        """Events ``(run, t, wall, loop, kind, text)`` in the order written."""
        ...

    def audit_rows(self) -> Iterator[tuple[Any, ...]]:
        """Audit rows in id order (the ``audit`` columns)."""
        ...

    def close(self) -> None:
        """Release the connection."""
        ...
