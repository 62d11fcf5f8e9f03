"""The historian's tables: the runtime contract plus the retention tables.

The three contract tables (their columns are what every reader and the contract check rely on)::

    samples(run INTEGER, loop TEXT, k INTEGER, t REAL, wall REAL, sp REAL, pv REAL, pv_raw REAL,
            cv REAL, cv_applied REAL, mode TEXT, status INTEGER, late_ms REAL,
            PRIMARY KEY (run, loop, k))
    events(run INTEGER, t REAL, wall REAL, loop TEXT, kind TEXT, text TEXT)
    audit(id INTEGER PRIMARY KEY, wall REAL, user TEXT, role TEXT, client TEXT, target TEXT,
          old TEXT, new TEXT, result TEXT, prev_hash TEXT, hash TEXT)

One ``samples`` row per loop per period, k = 0, 1, 2, … without gaps (a period whose I/O failed
still gets its row: ``pv`` NULL, ``status`` saying why). ``pv_raw`` is what was read, ``pv`` what
the controller used; ``t`` = k·period [s]; ``wall`` = Unix time of the write [s]. In SQLite,
``samples`` is a ``WITHOUT ROWID`` table: the primary key is the table itself (no second
B-tree), which is what keeps a row at about 1.15 × its record size on disk. ``archive`` rows
(≈ 6 kB each) are in a rowid table on purpose: there SQLite splits a large row so that its
overflow pages are full, where an index B-tree (``WITHOUT ROWID``) leaves half of one empty.

Retention adds (see :mod:`gluedose.historian._retention`)::

    archive(run, loop, k0, k1, t0, t1, wall0, wall1, points, seconds, data, agg,
            PRIMARY KEY (run, loop, k0))     -- compressed points and 1 s aggregates
    runs(run INTEGER PRIMARY KEY, origin TEXT, started REAL)

The PostgreSQL schema is the same with ``plant`` and ``line`` first in every table and key, and
an ``events.seq`` column (the event's number in its run) as the key that makes store-and-forward
idempotent.
"""

from __future__ import annotations

SAMPLE_COLUMNS = ("run", "loop", "k", "t", "wall", "sp", "pv", "pv_raw", "cv", "cv_applied",
                  "mode", "status", "late_ms")
EVENT_COLUMNS = ("run", "t", "wall", "loop", "kind", "text")
AUDIT_COLUMNS = ("id", "wall", "user", "role", "client", "target", "old", "new", "result",
                 "prev_hash", "hash")
#: Index of each sample column in a row tuple.
S = {name: i for i, name in enumerate(SAMPLE_COLUMNS)}

SQLITE_SCHEMA = """
CREATE TABLE IF NOT EXISTS samples(
    run INTEGER, loop TEXT, k INTEGER, t REAL, wall REAL, sp REAL, pv REAL, pv_raw REAL,
    cv REAL, cv_applied REAL, mode TEXT, status INTEGER, late_ms REAL,
    PRIMARY KEY (run, loop, k)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS events(run INTEGER, t REAL, wall REAL, loop TEXT, kind TEXT, text TEXT);
CREATE INDEX IF NOT EXISTS events_run_t ON events(run, t);
CREATE INDEX IF NOT EXISTS events_wall ON events(wall);
CREATE TABLE IF NOT EXISTS audit(
    id INTEGER PRIMARY KEY, wall REAL, user TEXT, role TEXT, client TEXT, target TEXT,
    old TEXT, new TEXT, result TEXT, prev_hash TEXT, hash TEXT);
CREATE TABLE IF NOT EXISTS archive(
    run INTEGER, loop TEXT, k0 INTEGER, k1 INTEGER, t0 REAL, t1 REAL, wall0 REAL, wall1 REAL,
    points INTEGER, seconds INTEGER, data BLOB, agg BLOB,
    PRIMARY KEY (run, loop, k0));
CREATE INDEX IF NOT EXISTS archive_t ON archive(run, loop, t0);
CREATE TABLE IF NOT EXISTS runs(run INTEGER PRIMARY KEY, origin TEXT, started REAL);
"""


def pg_schema() -> list[str]:
    """PostgreSQL DDL: the SQLite tables plus ``plant``, ``line`` (and ``events.seq``).

    ``samples`` and ``events`` carry a BRIN index on ``wall``: a few pages per year of rows,
    and a span read by time touches only the block ranges of that span. Reads by run and t use
    the primary key.
    """
    return [
        """CREATE TABLE IF NOT EXISTS runs(
            plant TEXT NOT NULL, line TEXT NOT NULL, run INTEGER NOT NULL, origin TEXT,
            started DOUBLE PRECISION, PRIMARY KEY (plant, line, run))""",
        """CREATE TABLE IF NOT EXISTS samples(
            plant TEXT NOT NULL, line TEXT NOT NULL, run INTEGER NOT NULL, loop TEXT NOT NULL,
            k BIGINT NOT NULL, t DOUBLE PRECISION, wall DOUBLE PRECISION, sp DOUBLE PRECISION,
            pv DOUBLE PRECISION, pv_raw DOUBLE PRECISION, cv DOUBLE PRECISION,
            cv_applied DOUBLE PRECISION, mode TEXT, status INTEGER, late_ms DOUBLE PRECISION,
            PRIMARY KEY (plant, line, run, loop, k))""",
        "CREATE INDEX IF NOT EXISTS samples_wall_brin ON samples USING brin (wall)",
        """CREATE TABLE IF NOT EXISTS events(
            plant TEXT NOT NULL, line TEXT NOT NULL, run INTEGER NOT NULL, seq INTEGER NOT NULL,
            t DOUBLE PRECISION, wall DOUBLE PRECISION, loop TEXT, kind TEXT, text TEXT,
            PRIMARY KEY (plant, line, run, seq))""",
        "CREATE INDEX IF NOT EXISTS events_wall_brin ON events USING brin (wall)",
        """CREATE TABLE IF NOT EXISTS audit(
            plant TEXT NOT NULL, line TEXT NOT NULL, id BIGINT NOT NULL,
            wall DOUBLE PRECISION, "user" TEXT, role TEXT, client TEXT, target TEXT, old TEXT,
            new TEXT, result TEXT, prev_hash TEXT, hash TEXT, PRIMARY KEY (plant, line, id))""",
        """CREATE TABLE IF NOT EXISTS archive(
            plant TEXT NOT NULL, line TEXT NOT NULL, run INTEGER NOT NULL, loop TEXT NOT NULL,
            k0 BIGINT NOT NULL, k1 BIGINT, t0 DOUBLE PRECISION, t1 DOUBLE PRECISION,
            wall0 DOUBLE PRECISION, wall1 DOUBLE PRECISION, points INTEGER, seconds INTEGER,
            data BYTEA, agg BYTEA, PRIMARY KEY (plant, line, run, loop, k0))""",
        "CREATE INDEX IF NOT EXISTS archive_t ON archive(plant, line, run, loop, t0)",
    ]
