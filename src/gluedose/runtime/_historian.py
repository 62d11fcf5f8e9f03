"""The historian: SQLite in WAL mode, one committed transaction per period.

Schema (shared/DESIGN.md §6, exactly)::

    samples(run INTEGER, loop TEXT, k INTEGER, t REAL, wall REAL, sp REAL, pv REAL, pv_raw REAL,
            cv REAL, cv_applied REAL, mode TEXT, status INTEGER, late_ms REAL,
            PRIMARY KEY (run, loop, k))
    events(run INTEGER, t REAL, wall REAL, loop TEXT, kind TEXT, text TEXT)
    audit(id INTEGER PRIMARY KEY, wall REAL, user TEXT, role TEXT, client TEXT, target TEXT,
          old TEXT, new TEXT, result TEXT, prev_hash TEXT, hash TEXT)

One ``samples`` row per loop per period, k = 0, 1, 2, … without gaps: a period whose I/O failed
still gets its row (pv NULL, status saying why). The writes run on a thread of their own so a
slow disk (a WAL checkpoint) never delays the control path; each period (its row and its events)
is one transaction, committed as soon as the writer gets it — normally well within the period,
so a SIGKILL loses at most the period in flight, and WAL never leaves a torn file.
``synchronous=NORMAL``: a committed period survives the process being killed (it is in the OS);
only a power cut can lose the last commits. The ``audit`` table is created now and filled by the
runtime's OPC UA server and HMI (a later issue).
"""

from __future__ import annotations

import csv
import logging
import math
import queue
import sqlite3
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gluedose.blocks._status import bit_names
from gluedose.errors import ConfigError

log = logging.getLogger(__name__)

SCHEMA = """
CREATE TABLE IF NOT EXISTS samples(
    run INTEGER, loop TEXT, k INTEGER, t REAL, wall REAL, sp REAL, pv REAL, pv_raw REAL,
    cv REAL, cv_applied REAL, mode TEXT, status INTEGER, late_ms REAL,
    PRIMARY KEY (run, loop, k));
CREATE TABLE IF NOT EXISTS events(run INTEGER, t REAL, wall REAL, loop TEXT, kind TEXT, text TEXT);
CREATE TABLE IF NOT EXISTS audit(
    id INTEGER PRIMARY KEY, wall REAL, user TEXT, role TEXT, client TEXT, target TEXT,
    old TEXT, new TEXT, result TEXT, prev_hash TEXT, hash TEXT);
"""
SAMPLE_COLUMNS = ("run", "loop", "k", "t", "wall", "sp", "pv", "pv_raw", "cv", "cv_applied",
                  "mode", "status", "late_ms")
EVENT_COLUMNS = ("run", "t", "wall", "loop", "kind", "text")

_STOP = object()


def _num(v: float | None) -> float | None:
    """SQLite REAL or NULL (NaN/Inf are stored as NULL; pv_raw keeps what was read otherwise)."""
    if v is None or not math.isfinite(v):
        return None
    return float(v)


def _connect(path: Path) -> sqlite3.Connection:
    db = sqlite3.connect(str(path), timeout=5.0, isolation_level=None,
                         check_same_thread=False)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")
    return db


class Historian:
    """Write samples and events of one run (module docstring).

    Parameters
    ----------
    path : Path
        The SQLite file (created with the schema if new; a new run is appended otherwise).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        try:
            db = _connect(self.path)
            db.executescript(SCHEMA)
            row = db.execute("SELECT max(run) FROM (SELECT run FROM samples UNION ALL "
                             "SELECT run FROM events)").fetchone()
        except sqlite3.DatabaseError as exc:
            raise ConfigError(f"{self.path}: not a usable historian database: {exc}") from None
        self.run = 1 if row[0] is None else int(row[0]) + 1
        self._db = db
        self._q: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.backlog_max = 0
        self._pending = 0
        self._lock = threading.Lock()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._writer, name="gluedose-historian",
                                        daemon=True)
        self._thread.start()

    def period(self, loop: str, k: int, t: float, sp: float | None, pv: float | None,
               pv_raw: float | None, cv: float | None, cv_applied: float | None, mode: str,
               status: int, late_ms: float | None,
               events: Sequence[tuple[str, str]] = ()) -> None:
        """Queue one period: its row and its events (one transaction)."""
        if self._error is not None:
            raise RuntimeError("the historian writer failed") from self._error
        row = (self.run, loop, k, t, None, _num(sp), _num(pv), _num(pv_raw), _num(cv),
               _num(cv_applied), mode, int(status), _num(late_ms))
        with self._lock:
            self._pending += 1
            self.backlog_max = max(self.backlog_max, self._pending)
        self._q.put((row, [(self.run, t, None, loop, kind, text) for kind, text in events]))

    def event(self, loop: str, t: float, kind: str, text: str) -> None:
        """Queue an event outside a period (start, stop)."""
        with self._lock:
            self._pending += 1
        self._q.put((None, [(self.run, t, None, loop, kind, text)]))

    def _writer(self) -> None:
        db = self._db
        ins_s = f"INSERT INTO samples VALUES ({','.join('?' * len(SAMPLE_COLUMNS))})"
        ins_e = f"INSERT INTO events VALUES ({','.join('?' * len(EVENT_COLUMNS))})"
        while True:
            item = self._q.get()
            if item is _STOP:
                break
            row, events = item
            wall = time.time()
            try:
                db.execute("BEGIN")
                if row is not None:
                    db.execute(ins_s, (*row[:4], wall, *row[5:]))
                for e in events:
                    db.execute(ins_e, (*e[:2], wall, *e[3:]))
                db.execute("COMMIT")
            except sqlite3.Error as exc:  # disk full, locked: the run must know
                log.error("historian write failed: %s", exc)
                self._error = exc
                return
            finally:
                with self._lock:
                    self._pending -= 1

    def close(self, timeout: float = 10.0) -> None:
        """Write what is queued, stop the writer (bounded) and close the file."""
        self._q.put(_STOP)
        self._thread.join(timeout)
        if self._thread.is_alive():
            log.error("historian writer did not finish in %.0f s", timeout)
            return
        try:
            self._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        except sqlite3.Error as exc:
            log.warning("historian checkpoint: %s", exc)
        self._db.close()


def open_history(path: str | Path) -> sqlite3.Connection:
    """Open a historian file read-only; ConfigError if it is missing or not one."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{path}: no such historian database")
    try:
        db = sqlite3.connect(f"file:{p}?mode=ro", uri=True, timeout=5.0)
        cols = [r[1] for r in db.execute("PRAGMA table_info(samples)")]
    except sqlite3.DatabaseError as exc:
        raise ConfigError(f"{path}: not a historian database: {exc}") from None
    if list(cols) != list(SAMPLE_COLUMNS):
        db.close()
        raise ConfigError(f"{path}: not a gluedose historian (no samples table of DESIGN §6)")
    return db


def export_csv(db_path: str | Path, out: str | Path, *, loop: str | None = None,
               t_from: float | None = None, t_to: float | None = None,
               run: int | None = None, events_out: str | Path | None = None) -> int:
    """Write the samples (and optionally the events) of one run as CSV; return the row count.

    Parameters
    ----------
    db_path : path
        The historian file.
    out : path
        CSV of the samples: the DESIGN §6 columns plus ``status_names``.
    loop : str, optional
        Only this loop.
    t_from, t_to : float, optional
        Only samples with t_from ≤ t ≤ t_to [s].
    run : int, optional
        The run (default: the last one in the file).
    events_out : path, optional
        CSV of the run's events in the same window.
    """
    db = open_history(db_path)
    try:
        if run is None:
            got = db.execute("SELECT max(run) FROM samples").fetchone()[0]
            run = 0 if got is None else int(got)
        where = ["run = ?"]
        args: list[Any] = [run]
        if loop is not None:
            where.append("loop = ?")
            args.append(loop)
        if t_from is not None:
            where.append("t >= ?")
            args.append(t_from)
        if t_to is not None:
            where.append("t <= ?")
            args.append(t_to)
        sql = (f"SELECT {', '.join(SAMPLE_COLUMNS)} FROM samples WHERE {' AND '.join(where)} "
               "ORDER BY loop, k")
        n = 0
        try:
            with Path(out).open("w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow([*SAMPLE_COLUMNS, "status_names"])
                for row in db.execute(sql, args):
                    w.writerow([("" if v is None else v) for v in row]
                               + ["|".join(bit_names(int(row[11] or 0)))])
                    n += 1
            if events_out is not None:
                ev_sql = (f"SELECT {', '.join(EVENT_COLUMNS)} FROM events WHERE "
                          f"{' AND '.join(where)} ORDER BY rowid")
                with Path(events_out).open("w", newline="", encoding="utf-8") as f:
                    w = csv.writer(f)
                    w.writerow(EVENT_COLUMNS)
                    for row in db.execute(ev_sql, args):
                        w.writerow([("" if v is None else v) for v in row])
        except OSError as exc:
            raise ConfigError(f"--csv {str(out)!r}: cannot write: {exc}") from None
        return n
    finally:
        db.close()
