"""The embedded store: one SQLite file in WAL mode, a transaction per period.

``journal_mode=WAL`` and ``synchronous=NORMAL``: a committed period survives the process being
killed (it is in the OS's cache and the WAL), only a power cut can lose the last commits, and
WAL never leaves a torn file; readers (``gluedose history`` during a run) never block the
writer. A SIGKILL loses at most the period the writer had not committed yet.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

from gluedose.errors import ConfigError
from gluedose.historian._config import HistorianConfig
from gluedose.historian._schema import SAMPLE_COLUMNS, SQLITE_SCHEMA
from gluedose.historian._sql import Dialect, SqlReader, SqlStore, _one_line
from gluedose.historian._writer import StoreError

_RETENTION_TABLES = """
CREATE TEMP TABLE IF NOT EXISTS archive(
    run INTEGER, loop TEXT, k0 INTEGER, k1 INTEGER, t0 REAL, t1 REAL, wall0 REAL, wall1 REAL,
    points INTEGER, seconds INTEGER, data BLOB, agg BLOB, PRIMARY KEY (run, loop, k0));
"""


class SqliteDialect(Dialect):
    """SQLite: ``?`` placeholders, ``BEGIN IMMEDIATE`` for the run number."""

    errors = (sqlite3.Error,)

    def allocate_run(self, started: float, origin: str) -> int:
        """1 + the largest run in any table, registered in ``runs``."""
        try:
            self.conn.execute("BEGIN IMMEDIATE")
            try:
                row = self.conn.execute(
                    "SELECT max(r) FROM (SELECT max(run) AS r FROM runs UNION ALL "
                    "SELECT max(run) FROM samples UNION ALL SELECT max(run) FROM events "
                    "UNION ALL SELECT max(run) FROM archive)").fetchone()
                run = 1 if row[0] is None else int(row[0]) + 1
                self.conn.execute("INSERT INTO runs(run, origin, started) VALUES (?, ?, ?)",
                                  (run, origin, started))
                self.conn.execute("COMMIT")
            except BaseException:
                self.rollback()
                raise
        except sqlite3.Error as exc:
            raise StoreError(f"{self.label}: cannot start a run: {_one_line(exc)}") from None
        return run


def _connect(path: Path, *, readonly: bool) -> sqlite3.Connection:
    if readonly:
        return sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5.0,
                               isolation_level=None, check_same_thread=False)
    db = sqlite3.connect(str(path), timeout=5.0, isolation_level=None, check_same_thread=False)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")
    return db


def open_sqlite_store(path: str | Path, config: HistorianConfig) -> SqlStore:
    """The writer's store on ``path`` (created with the schema if new; runs are appended).

    Raises
    ------
    ConfigError
        The file cannot be created or is not a usable historian.
    """
    p = Path(path)
    try:
        db = _connect(p, readonly=False)
        db.executescript(SQLITE_SCHEMA)
        cols = [r[1] for r in db.execute("PRAGMA table_info(samples)")]
    except sqlite3.Error as exc:
        raise ConfigError(f"{p}: not a usable historian database: {_one_line(exc)}") from None
    if cols != list(SAMPLE_COLUMNS):
        db.close()
        raise ConfigError(f"{p}: not a gluedose historian (its samples table has columns "
                          f"{cols})")
    return SqlStore(SqliteDialect(db, (), str(p)), config)


def open_sqlite_reader(path: str | Path) -> SqlReader:
    """A reader of the SQLite historian at ``path`` (read-only): the one schema check.

    Raises
    ------
    ConfigError
        The file is missing, not SQLite, or has no ``samples`` table of the historian's
        columns.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{path}: no such historian database")
    try:
        db = _connect(p, readonly=True)
        cols = [r[1] for r in db.execute("PRAGMA table_info(samples)")]
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.DatabaseError as exc:
        raise ConfigError(f"{path}: not a historian database: {_one_line(exc)}") from None
    if cols != list(SAMPLE_COLUMNS):
        db.close()
        raise ConfigError(f"{path}: not a gluedose historian (no samples table with the "
                          f"columns {', '.join(SAMPLE_COLUMNS)})")
    try:
        if "archive" not in tables:  # a file of an earlier version: nothing archived yet
            db.executescript(_RETENTION_TABLES)
        if "events" not in tables:
            db.executescript("CREATE TEMP TABLE IF NOT EXISTS events(run INTEGER, t REAL, "
                             "wall REAL, loop TEXT, kind TEXT, text TEXT)")
        if "audit" not in tables:
            db.executescript("CREATE TEMP TABLE IF NOT EXISTS audit(id INTEGER PRIMARY KEY, "
                             "wall REAL, user TEXT, role TEXT, client TEXT, target TEXT, "
                             "old TEXT, new TEXT, result TEXT, prev_hash TEXT, hash TEXT)")
    except sqlite3.Error as exc:
        db.close()
        raise ConfigError(f"{path}: cannot read: {_one_line(exc)}") from None
    return SqlReader(SqliteDialect(db, (), str(p)))

