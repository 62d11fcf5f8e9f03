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
"""

from __future__ import annotations

import math
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from gluedose.runtime._historian import export_csv, open_history

#: Largest number of trend columns a client may ask for (a 4K screen is 3840 px wide).
MAX_COLUMNS = 4000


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
        """Samples of ``loop`` in [t0, t1] [s], decimated to ``columns`` (module docstring)."""

    def export_csv(self, loop: str, t0: float, t1: float, out: Path) -> int:
        """Write the raw samples of the window as CSV; return the row count."""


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

    def _connect(self) -> sqlite3.Connection:
        return open_history(self.path)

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
        """Samples of ``loop`` in [t0, t1] [s], decimated to ``columns`` (module docstring)."""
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
            rows = db.execute(
                "SELECT (k - ?) / ? AS c, count(*), min(sp), max(sp), min(pv), max(pv), "
                "min(cv_applied), max(cv_applied) FROM samples WHERE run = ? AND loop = ? AND "
                "k BETWEEN ? AND ? GROUP BY c ORDER BY c", (k0, m, run, loop, k0, k1)).fetchall()
            w = Window(loop, t0, t1, False, m * period, sum(int(r[1]) for r in rows))
            half = 0.5 * m * period
            for r in rows:
                tc = (k0 + int(r[0]) * m) * period
                w.t.extend((tc, tc + half))
                for series, lo, hi in ((w.sp, r[2], r[3]), (w.pv, r[4], r[5]),
                                       (w.cv, r[6], r[7])):
                    series.extend((_finite_or_none(lo), _finite_or_none(hi)))
            return w
        finally:
            db.close()

    def export_csv(self, loop: str, t0: float, t1: float, out: Path) -> int:
        """Write the raw samples of the window as CSV (``gluedose history``'s columns)."""
        db = self._connect()
        try:
            run = self._run(db)
        finally:
            db.close()
        return export_csv(self.path, out, loop=loop, t_from=t0, t_to=t1, run=run)
