"""Store-and-forward: PostgreSQL when it answers, a local SQLite spool when it does not.

While the server answers and nothing is spooled, each batch goes straight to PostgreSQL (one
transaction). When a write fails — the server stopped, the network gone, a commit whose
acknowledgement never came — the same batch is written to the spool (a SQLite file of the
same tables, events keyed by ``(run, seq)``), and so is every later batch, so order is kept.
The writer thread then tries the server again with a backoff (0.5 s doubling to 5 s); once it
answers, the spool is forwarded oldest first, a bounded batch per call, each batch deleted from
the spool only after the server committed it. Every insert on the server is
``ON CONFLICT DO NOTHING`` on the primary keys, so a batch sent twice (the lost
acknowledgement) doubles nothing, and a row is never lost: it is in the server or in the spool.

A runtime started while the server is away numbers its run from the spool (the largest run it
has seen for its plant and line, + 1) and registers it when forwarding; if another runtime took
that number meanwhile, forwarding stops with ``failing`` and the rows stay in the spool (never
merged into another runtime's run).
"""

from __future__ import annotations

import logging
import sqlite3
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gluedose.errors import ConfigError
from gluedose.historian._audit import GENESIS
from gluedose.historian._config import HistorianConfig
from gluedose.historian._postgres import PgDialect, open_pg_store, safe_label
from gluedose.historian._schema import AUDIT_COLUMNS, SAMPLE_COLUMNS, SQLITE_SCHEMA
from gluedose.historian._sql import SqlStore
from gluedose.historian._sqlite import SqliteDialect, _connect
from gluedose.historian._writer import StoreError

log = logging.getLogger(__name__)

FORWARD_ROWS = 5_000  # rows of each table forwarded per call
RETRY_MIN, RETRY_MAX = 0.5, 5.0  # [s] between attempts to reach the server

SPOOL_SCHEMA = SQLITE_SCHEMA.replace(
    "CREATE TABLE IF NOT EXISTS events(run INTEGER, t REAL, wall REAL, loop TEXT, kind TEXT, "
    "text TEXT);",
    "CREATE TABLE IF NOT EXISTS events(run INTEGER, seq INTEGER, t REAL, wall REAL, loop TEXT, "
    "kind TEXT, text TEXT, PRIMARY KEY (run, seq)) WITHOUT ROWID;") + """
CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT);
"""


class SpoolDialect(SqliteDialect):
    """The spool's SQLite: events keyed by their number in the run, like the server's."""

    event_seq = True


class ForwardingStore:
    """A :class:`~gluedose.historian._writer.Store`: PostgreSQL with a local spool.

    Parameters
    ----------
    url : str
        The server.
    config : HistorianConfig
        Plant, line, retention.
    spool : Path
        The local SQLite file.
    clock : callable
        Wall time [Unix s].
    """

    def __init__(self, url: str, config: HistorianConfig, spool: Path,
                 clock: Callable[[], float] = time.time) -> None:
        self.url = url
        self.label = safe_label(url)
        self.config = config
        self.clock = clock
        try:
            spool.parent.mkdir(parents=True, exist_ok=True)
            db = _connect(spool, readonly=False)
            db.executescript(SPOOL_SCHEMA)
        except (OSError, sqlite3.Error) as exc:
            raise ConfigError(f"{spool}: cannot open the store-and-forward spool: {exc}"
                              ) from None
        self.spool = SqlStore(SpoolDialect(db, (), str(spool)), config)
        self.origin = self.spool.origin
        self.pg: SqlStore | None = None
        self._retry_at = 0.0
        self._retry = RETRY_MIN
        self.forwarded = 0
        self.last_error = ""
        self._pending_runs: list[tuple[int, float]] = []
        self._connect()
        self.spooled = self._count_spooled()

    # -- the server link ---------------------------------------------------------------------
    def _connect(self) -> bool:
        if self.pg is not None:
            return True
        now = time.monotonic()
        if now < self._retry_at:
            return False
        try:
            self.pg = open_pg_store(self.url, self.config)
            self.pg.origin = self.origin
        except StoreError as exc:
            self._down(str(exc))
            return False
        if self.last_error:
            log.warning("historian: %s answers again", self.label)
        self._retry = RETRY_MIN
        self.last_error = ""
        return True

    def _down(self, why: str) -> None:
        if self.pg is not None:
            self.pg.close()
            self.pg = None
        if not self.last_error:
            log.warning("historian: %s is away (%s); spooling locally", self.label, why)
        self.last_error = why
        self._retry_at = time.monotonic() + self._retry
        self._retry = min(RETRY_MAX, 2 * self._retry)

    @property
    def online(self) -> bool:
        """Connected to the server with nothing spooled."""
        return self.pg is not None and self.spooled == 0

    def _meta(self, key: str) -> str | None:
        row = self.spool.d.one("SELECT value FROM meta WHERE key = ?", (key,))
        return None if row is None else str(row[0])

    def _set_meta(self, pairs: dict[str, str]) -> None:
        self.spool.d.transaction([("INSERT INTO meta(key, value) VALUES (?, ?) ON CONFLICT(key) "
                                   "DO UPDATE SET value = excluded.value",
                                   list(pairs.items()))])

    def _count_spooled(self) -> int:
        d = self.spool.d
        n = 0
        for table in ("samples", "events", "audit"):
            row = d.one(f"SELECT count(*) FROM {table}")
            n += int(row[0]) if row else 0
        return n

    # -- Store -------------------------------------------------------------------------------
    def open_run(self, started: float) -> int:
        """A run number from the server, or (server away) from the spool's last one + 1."""
        seen = int(self._meta("last_run") or 0)
        if self.pg is not None:
            d = self.pg.d
            if isinstance(d, PgDialect):
                try:
                    run = d.allocate_run(started, self.origin, at_least=seen + 1)
                    self._set_meta({"last_run": str(run)})
                    return run
                except StoreError as exc:
                    self._down(str(exc))
        run = seen + 1
        self._set_meta({"last_run": str(run), f"run.{run}": f"{self.origin} {started!r}"})
        log.warning("historian: %s is away: run %d numbered from the spool", self.label, run)
        return run

    def audit_head(self) -> tuple[int, str]:
        """The chain's head: the spool's last row, else the server's (else the start)."""
        head = self.spool.audit_head()
        if head[0]:
            return head
        got = self._meta("audit_head")
        local = (0, GENESIS) if got is None else (int(got.split()[0]), got.split()[1])
        if self.pg is not None:
            try:
                remote = self.pg.audit_head()
                return remote if remote[0] >= local[0] else local
            except StoreError as exc:
                self._down(str(exc))
        return local

    def write(self, samples: list[list[Any]], events: list[list[Any]],
              audit: list[list[Any]]) -> None:
        """Straight to the server when nothing is spooled; to the spool otherwise."""
        if self.spooled == 0 and self._connect() and self.pg is not None:
            try:
                self.pg.write(samples, events, audit)
                self._remember_audit(audit)
                return
            except StoreError as exc:
                self._down(str(exc))
        self.spool.write(samples, events, audit)
        self.spooled += len(samples) + len(events) + len(audit)
        self._remember_audit(audit)

    def _remember_audit(self, audit: list[list[Any]]) -> None:
        if audit:
            self._set_meta({"audit_head": f"{audit[-1][0]} {audit[-1][10]}"})

    def forward(self) -> bool:
        """Forward one batch of the spool; True if more is waiting."""
        if self.spooled == 0 or not self._connect() or self.pg is None:
            return False
        d = self.spool.d
        pgd = self.pg.d
        try:
            for key, value in d.query("SELECT key, value FROM meta WHERE key LIKE 'run.%'"):
                origin, started = str(value).split()
                if isinstance(pgd, PgDialect):
                    pgd.register_run(int(key.split(".")[1]), origin, float(started))
                d.transaction([("DELETE FROM meta WHERE key = ?", [(key,)])])
            samples = d.query(f"SELECT {', '.join(SAMPLE_COLUMNS)} FROM samples "
                              "ORDER BY run, loop, k LIMIT ?", (FORWARD_ROWS,))
            events = d.query("SELECT run, seq, t, wall, loop, kind, text FROM events "
                             "ORDER BY run, seq LIMIT ?", (FORWARD_ROWS,))
            cols = ", ".join('"user"' if c == "user" else c for c in AUDIT_COLUMNS)
            audit = d.query(f"SELECT {cols} FROM audit ORDER BY id LIMIT ?", (FORWARD_ROWS,))
            self.pg.write([list(r) for r in samples], [list(r) for r in events],
                          [list(r) for r in audit])
        except StoreError as exc:
            self._down(str(exc))
            return False
        deletes: list[tuple[str, list[Any]]] = []
        if samples:
            s = samples[-1]
            deletes.append(("DELETE FROM samples WHERE (run, loop, k) <= (?, ?, ?)",
                            [(s[0], s[1], s[2])]))
        if events:
            e = events[-1]
            deletes.append(("DELETE FROM events WHERE (run, seq) <= (?, ?)", [(e[0], e[1])]))
        if audit:
            deletes.append(("DELETE FROM audit WHERE id <= ?", [(audit[-1][0],)]))
        d.transaction(deletes)
        n = len(samples) + len(events) + len(audit)
        self.forwarded += n
        self.spooled = max(0, self.spooled - n)
        if self.spooled == 0:
            self.spooled = self._count_spooled()
            if self.spooled == 0:
                log.warning("historian: the spool is forwarded to %s (%d rows so far)",
                            self.label, self.forwarded)
        return self.spooled > 0

    def maintain(self, now: float, active_run: int) -> bool:
        """Forward the spool first; then the server's retention for this plant and line."""
        if self.spooled:
            return self.forward()
        if not self._connect() or self.pg is None:
            return False
        try:
            return self.pg.maintain(now, active_run)
        except StoreError as exc:
            self._down(str(exc))
            return False

    def state(self) -> tuple[int, int, str]:
        """Rows spooled, rows forwarded, the server's last error (empty when it answers)."""
        return self.spooled, self.forwarded, self.last_error

    def close(self) -> None:
        """Forward what the server takes now (bounded), then close both."""
        deadline = time.monotonic() + 5.0
        while self.spooled and self.pg is not None and time.monotonic() < deadline:
            if not self.forward():
                break
        if self.spooled:
            log.warning("historian: %d rows stay in the spool %s (forwarded at the next "
                        "start)", self.spooled, self.spool.d.label)
        if self.pg is not None:
            self.pg.close()
        self.spool.close()


def open_forwarding_store(url: str, config: HistorianConfig, spool: Path, *,
                          clock: Callable[[], float] = time.time) -> ForwardingStore:
    """The PostgreSQL store with its spool (the server may be away: rows wait in the spool)."""
    return ForwardingStore(url, config, spool, clock)
