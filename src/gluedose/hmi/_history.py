"""The HMI's one reader of the historian: windows of samples for the trend, CSV of a window.

Everything the HMI reads of the history goes through :class:`HistoryReader` (a protocol) so the
store behind it can change in one place; :class:`SqliteHistory` reads the ``samples`` table of
the runtime's SQLite historian directly::

    samples(run, loop, k, t, wall, sp, pv, pv_raw, cv, cv_applied, mode, status, late_ms,
            PRIMARY KEY (run, loop, k))

with ``t = k·T`` (T the loop period), one row per loop per period.

Decimation (a trend is at most a few thousand pixels wide): a window with more samples than
``2 × columns`` is cut into ``columns`` runs of ``m = ceil(n / columns)`` consecutive periods, and
each run is drawn by its minimum and its maximum, computed by SQLite over the primary key's range
(``GROUP BY (k − k0) / m``)::

    column c  =  periods k0 + c·m … k0 + (c+1)·m − 1
    points    =  (t_c, min_c)  and  (t_c + m·T/2, max_c)         for sp, pv and cv_applied

so every peak and every dip of the raw signal stays visible at any zoom (a mean would flatten a
spike; a stride would miss it). A column whose PV was never usable has no PV point (a gap). A
window with at most ``2 × columns`` samples is sent raw; :attr:`Window.resolution` says which
(the period, or the column width m·T) [s].

Wide windows (hours): the reader keeps the min, max and count of every block of
``B = round(BLOCK_S / T)`` periods of the current run in memory (aggregates computed from raw,
as a historian's do), extended every few seconds by :meth:`SqliteHistory.refresh` and before
each wide window over the rows not yet summarised (bounded work per call). A window with at
least ``2·B`` periods per column is then cut into columns of ``ceil(m / B)`` whole blocks,
reduced from memory (``numpy.fmin/fmax.reduceat``: NULL PVs are NaN and ignored), with the
periods after the last summarised block read from the table; the window's start is rounded
down to a block boundary (at most ``BLOCK_S`` earlier). Exact min/max either way: a block's
min is the min of its rows. Memory: 6 doubles and a count per block, at most
``MAX_BLOCKS`` blocks per loop (30 days at 5 s; older windows are read from the table).
"""

from __future__ import annotations

import math
import sqlite3
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from gluedose.errors import ConfigError
from gluedose.runtime._historian import export_csv

#: Largest number of trend columns a client may ask for (a 4K screen is 3840 px wide).
MAX_COLUMNS = 4000
#: Length of one summary block [s of loop time].
BLOCK_S = 5.0
#: Blocks kept per loop (30 days of 5 s blocks: 12.4 MB).
MAX_BLOCKS = 518_400
#: Rows summarised at most per call (bounds the time a window or a refresh spends on it).
SUMMARY_ROWS_PER_CALL = 400_000

_AGG = ("count(*), min(sp), max(sp), min(pv), max(pv), min(cv_applied), max(cv_applied)")


@dataclass(frozen=True, slots=True)
class Window:
    """Samples of one loop in [t0, t1] as the trend draws them.

    ``t``, ``sp``, ``pv``, ``cv`` are aligned lists (``pv`` None where unusable, ``cv`` the
    applied output); ``resolution`` [s] is the loop period when ``raw`` and the column width
    otherwise; ``samples`` is how many historian rows the window covers.
    """

    loop: str
    t0: float
    t1: float
    raw: bool
    resolution: float
    samples: int
    t: list[float] = field(default_factory=list)
    sp: list[float | None] = field(default_factory=list)
    pv: list[float | None] = field(default_factory=list)
    cv: list[float | None] = field(default_factory=list)

    def as_json(self) -> dict[str, object]:
        """The ``/api/history`` answer."""
        return {"loop": self.loop, "t0": self.t0, "t1": self.t1, "raw": self.raw,
                "resolution": self.resolution, "samples": self.samples,
                "t": self.t, "sp": self.sp, "pv": self.pv, "cv": self.cv}


class HistoryReader(Protocol):
    """What the HMI reads of the history."""

    def window(self, loop: str, t0: float, t1: float, columns: int) -> Window:
        """Samples of ``loop`` in [t0, t1] (s), decimated to ``columns`` (module docstring)."""

    def export_csv(self, loop: str, t0: float, t1: float, out: Path) -> int:
        """Write the raw samples of the window as CSV; return the row count."""

    def refresh(self) -> None:
        """Bring any in-memory summary up to the newest rows (called every few seconds)."""


class _Blocks:
    """Min/max/count of consecutive blocks of ``size`` periods (module docstring)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.n = 0  # blocks 0 … n-1 are summarised
        self.vals = np.full((6, 1024), np.nan)  # sp_min, sp_max, pv_min, pv_max, cv_min, cv_max
        self.count = np.zeros(1024, dtype=np.int64)

    def extend(self, db: sqlite3.Connection, run: int, loop: str) -> None:
        """Summarise the complete blocks not yet summarised (bounded work)."""
        row = db.execute("SELECT max(k) FROM samples WHERE run = ? AND loop = ?",
                         (run, loop)).fetchone()
        if row[0] is None:
            return
        complete = (int(row[0]) + 1) // self.size  # blocks 0 … complete-1 are fully written
        hi = min(complete, self.n + max(1, SUMMARY_ROWS_PER_CALL // self.size), MAX_BLOCKS)
        if hi <= self.n:
            return
        if hi > self.vals.shape[1]:
            cap = min(MAX_BLOCKS, max(hi, 2 * self.vals.shape[1]))
            vals = np.full((6, cap), np.nan)
            vals[:, :self.n] = self.vals[:, :self.n]
            count = np.zeros(cap, dtype=np.int64)
            count[:self.n] = self.count[:self.n]
            self.vals, self.count = vals, count
        for r in db.execute(f"SELECT k / ? AS b, {_AGG} FROM samples WHERE run = ? AND "
                            "loop = ? AND k BETWEEN ? AND ? GROUP BY b",
                            (self.size, run, loop, self.n * self.size, hi * self.size - 1)):
            b = int(r[0])
            self.count[b] = int(r[1])
            self.vals[:, b] = [np.nan if v is None else float(v) for v in r[2:]]
        self.n = hi


def _finite_or_none(v: object) -> float | None:
    if v is None:
        return None
    f = float(v)  # type: ignore[arg-type]
    return f if math.isfinite(f) else None


class SqliteHistory:
    """:class:`HistoryReader` over the runtime's SQLite historian file.

    Parameters
    ----------
    path : Path
        The historian database (``DIR/history.sqlite``).
    run : int, optional
        The run to read (default: the newest run in the file, looked up at each call).
    """

    def __init__(self, path: Path, run: int | None = None) -> None:
        self.path = Path(path)
        self.run = run
        self._period: dict[tuple[int, str], float] = {}
        self._blocks: dict[tuple[int, str], _Blocks] = {}
        self._lock = threading.Lock()  # one summariser at a time (windows run on threads)

    def refresh(self) -> None:
        """Extend the block summaries of every loop of the run (bounded work)."""
        if not self.path.is_file():
            return
        db = self._connect()
        try:
            run = self._run(db)
            for (loop,) in db.execute("SELECT DISTINCT loop FROM samples WHERE run = ?",
                                      (run,)).fetchall():
                period = self._loop_period(db, run, loop)
                if period is None:
                    continue
                with self._lock:
                    b = self._blocks.setdefault((run, loop),
                                                _Blocks(max(1, round(BLOCK_S / period))))
                    b.extend(db, run, loop)
        finally:
            db.close()

    def _connect(self) -> sqlite3.Connection:
        """The historian file, read-only (the runtime writes it; the HMI never does)."""
        try:
            return sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=5.0)
        except sqlite3.Error as exc:
            raise ConfigError(f"{self.path}: cannot read the historian: {exc}") from None

    def _run(self, db: sqlite3.Connection) -> int:
        if self.run is not None:
            return self.run
        got = db.execute("SELECT max(run) FROM samples").fetchone()[0]
        return 0 if got is None else int(got)

    def _loop_period(self, db: sqlite3.Connection, run: int, loop: str) -> float | None:
        """T [s] of ``loop`` in ``run`` from its rows (t = k·T), or None before k = 1."""
        key = (run, loop)
        if key not in self._period:
            row = db.execute("SELECT k, t FROM samples WHERE run = ? AND loop = ? AND k > 0 "
                             "ORDER BY k LIMIT 1", (run, loop)).fetchone()
            if row is None:
                return None
            self._period[key] = float(row[1]) / int(row[0])
        return self._period[key]

    def window(self, loop: str, t0: float, t1: float, columns: int) -> Window:
        """Samples of ``loop`` in [t0, t1] (s), decimated to ``columns`` (module docstring)."""
        columns = max(1, min(int(columns), MAX_COLUMNS))
        db = self._connect()
        try:
            run = self._run(db)
            period = self._loop_period(db, run, loop)
            if period is None or not t1 >= t0:
                return Window(loop, t0, t1, True, period or 0.0, 0)
            k0 = max(0, math.ceil(t0 / period - 1e-9))
            k1 = math.floor(t1 / period + 1e-9)
            n = max(0, k1 - k0 + 1)
            if n <= 2 * columns:
                rows = db.execute(
                    "SELECT t, sp, pv, cv_applied FROM samples WHERE run = ? AND loop = ? AND "
                    "k BETWEEN ? AND ? ORDER BY k", (run, loop, k0, k1)).fetchall()
                return Window(loop, t0, t1, True, period, len(rows),
                              [float(r[0]) for r in rows],
                              [_finite_or_none(r[1]) for r in rows],
                              [_finite_or_none(r[2]) for r in rows],
                              [_finite_or_none(r[3]) for r in rows])
            m = math.ceil(n / columns)
            with self._lock:
                blocks = self._blocks.setdefault((run, loop),
                                                 _Blocks(max(1, round(BLOCK_S / period))))
                if m >= 2 * blocks.size:
                    blocks.extend(db, run, loop)
            if m >= 2 * blocks.size:
                return self._block_window(db, run, loop, t0, t1, k0, k1, m, period, blocks)
            rows = db.execute(
                f"SELECT (k - ?) / ? AS c, {_AGG} FROM samples WHERE run = ? AND loop = ? AND "
                "k BETWEEN ? AND ? GROUP BY c ORDER BY c", (k0, m, run, loop, k0, k1)).fetchall()
            return self._columns(loop, t0, t1, k0, m, period,
                                 [(int(r[0]), int(r[1]), *r[2:]) for r in rows])
        finally:
            db.close()

    @staticmethod
    def _columns(loop: str, t0: float, t1: float, k0: int, m: int, period: float,
                 cols: list[tuple[Any, ...]]) -> Window:
        """A decimated window from (column, count, 6 aggregates) rows, columns of m periods."""
        w = Window(loop, t0, t1, False, m * period, sum(int(c[1]) for c in cols))
        half = 0.5 * m * period
        for c in cols:
            tc = (k0 + int(c[0]) * m) * period
            w.t.extend((tc, tc + half))
            for series, lo, hi in ((w.sp, c[2], c[3]), (w.pv, c[4], c[5]),
                                   (w.cv, c[6], c[7])):
                series.extend((_finite_or_none(lo), _finite_or_none(hi)))
        return w

    def _block_window(self, db: sqlite3.Connection, run: int, loop: str, t0: float, t1: float,
                      k0: int, k1: int, m: int, period: float, blocks: _Blocks) -> Window:
        """Columns of whole blocks from memory, the unsummarised tail from the table."""
        size = blocks.size
        mb = math.ceil(m / size)  # blocks per column
        b0, b1 = k0 // size, k1 // size
        cols: dict[int, list[Any]] = {}
        with self._lock:  # a consistent snapshot of the summary
            bc = min(b1, blocks.n - 1)  # the last summarised block in the window
            v = blocks.vals[:, b0:bc + 1].copy() if bc >= b0 else None
            count = blocks.count[b0:bc + 1].copy() if bc >= b0 else None
        if v is not None and count is not None:
            idx = np.arange(0, bc - b0 + 1, mb)
            cnt = np.add.reduceat(count, idx)
            lo = np.fmin.reduceat(v[0::2], idx, axis=1)
            hi = np.fmax.reduceat(v[1::2], idx, axis=1)
            for j, col in enumerate(idx // mb):
                if cnt[j]:
                    cols[int(col)] = [int(cnt[j]), lo[0, j], hi[0, j], lo[1, j], hi[1, j],
                                    lo[2, j], hi[2, j]]
        k_tail = b0 * size if bc < b0 else (bc + 1) * size
        if k_tail <= k1:
            for r in db.execute(
                    f"SELECT ((k / ?) - ?) / ? AS c, {_AGG} FROM samples WHERE run = ? AND "
                    "loop = ? AND k BETWEEN ? AND ? GROUP BY c",
                    (size, b0, mb, run, loop, k_tail, k1)):
                c = int(r[0])
                if c not in cols:
                    cols[c] = [int(r[1]), *r[2:]]
                    continue
                old = cols[c]
                old[0] += int(r[1])
                for i, x in enumerate(r[2:], start=1):
                    if x is not None:
                        old[i] = x if old[i] is None or math.isnan(old[i]) else (
                            min(old[i], x) if i % 2 == 1 else max(old[i], x))
        return self._columns(loop, t0, t1, b0 * size, mb * size, period,
                             [(c, *cols[c]) for c in sorted(cols)])

    def export_csv(self, loop: str, t0: float, t1: float, out: Path) -> int:
        """Write the raw samples of the window as CSV (``gluedose history``'s columns)."""
        db = self._connect()
        try:
            run = self._run(db)
        finally:
            db.close()
        return export_csv(self.path, out, loop=loop, t_from=t0, t_to=t1, run=run)
