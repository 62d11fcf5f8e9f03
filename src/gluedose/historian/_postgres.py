"""The plant store: PostgreSQL (psycopg 3), several runtimes into one database.

Every table carries ``plant`` and ``line`` first in its key, so the runtimes of several lines
write side by side; a run is identified by (plant, line, loop, run), and run numbers are
allocated in the database (``runs``: ``max + 1`` per plant and line, inserted under its primary
key and retried on a conflict), so two runtimes never share one. ``samples`` and ``events``
have a BRIN index on ``wall`` (a few pages for a year of rows) next to their primary keys; a
span of a run is read by its key. Every insert is ``ON CONFLICT DO NOTHING``: a batch sent again
after a lost acknowledgement doubles nothing.

The connection is bounded everywhere: ``connect_timeout`` 2 s, ``tcp_user_timeout`` 5 s and
keepalives, so a server that vanishes without closing its sockets fails a write in seconds, not
after the kernel's quarter of an hour. The writer never talks to it directly: see
:mod:`gluedose.historian._forward`.

The URL is libpq's (``postgresql://user:password@host:port/db?sslmode=…``); ``plant=`` and
``line=`` in its query choose whose rows a reader reads (default: every plant and line).
"""

from __future__ import annotations

import logging
import zlib
from collections.abc import Iterator
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

from gluedose.errors import ConfigError, MissingDependency
from gluedose.historian._config import HistorianConfig
from gluedose.historian._protocol import RunInfo, SampleChunk
from gluedose.historian._schema import pg_schema
from gluedose.historian._sql import Dialect, SqlReader, SqlStore, _one_line
from gluedose.historian._writer import StoreError

log = logging.getLogger(__name__)

CONNECT_TIMEOUT = 2  # [s]
_BOUNDS = {"connect_timeout": str(CONNECT_TIMEOUT), "tcp_user_timeout": "5000",
           "keepalives": "1", "keepalives_idle": "5", "keepalives_interval": "2",
           "keepalives_count": "2", "application_name": "gluedose-historian"}
_OWN = ("plant", "line")


def _psycopg() -> Any:
    try:
        import psycopg
    except ImportError as exc:
        raise MissingDependency("the PostgreSQL historian needs psycopg: pip install "
                                "'gluedose[postgresql]'") from exc
    return psycopg


def split_url(url: str) -> tuple[str, dict[str, str]]:
    """libpq's URL with timeouts added, and our own ``plant``/``line`` query keys.

    Examples
    --------
    >>> u, own = split_url("postgresql://gd@127.0.0.1:5433/h?plant=p1&sslmode=disable")
    >>> own, "sslmode=disable" in u, "connect_timeout=2" in u
    ({'plant': 'p1'}, True, True)
    """
    parts = urlsplit(url)
    query = dict(parse_qsl(parts.query, keep_blank_values=True))
    own = {k: query.pop(k) for k in _OWN if k in query}
    for k, v in _BOUNDS.items():
        query.setdefault(k, v)
    return urlunsplit(parts._replace(query=urlencode(query))), own


def safe_label(url: str) -> str:
    """The URL without its password and query (for messages)."""
    parts = urlsplit(url)
    host = parts.hostname or ""
    user = f"{parts.username}@" if parts.username else ""
    port = f":{parts.port}" if parts.port else ""
    return f"postgresql://{user}{host}{port}{parts.path}"


class PgDialect(Dialect):
    """PostgreSQL: ``%s`` placeholders, scoped by plant and line, events keyed by seq."""

    placeholder = "%s"
    event_seq = True

    def __init__(self, conn: Any, scope: tuple[tuple[str, str], ...], label: str) -> None:
        super().__init__(conn, scope, label)
        self.errors = (_psycopg().Error,)

    def executemany(self, text: str, rows: Any) -> None:
        """``executemany`` through a cursor (psycopg pipelines it)."""
        with self.conn.cursor() as cur:
            cur.executemany(text, rows)

    def begin_read(self) -> None:
        """One snapshot for a whole span."""
        self.conn.execute("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")

    def allocate_run(self, started: float, origin: str, at_least: int = 1) -> int:
        """``max + 1`` of this plant and line (at least ``at_least``), under the runs key."""
        plant, line = (v for _, v in self.scope)
        for _ in range(20):
            row = self.one("INSERT INTO runs(plant, line, run, origin, started) "
                           "SELECT ?, ?, greatest(coalesce(max(run), 0) + 1, ?), ?, ? FROM runs "
                           "WHERE plant = ? AND line = ? ON CONFLICT DO NOTHING RETURNING run",
                           (plant, line, at_least, origin, started, plant, line))
            if row is not None:
                return int(row[0])
        raise StoreError(f"{self.label}: cannot allocate a run number for plant {plant!r} "
                         f"line {line!r} (20 conflicts in a row)")

    def register_run(self, run: int, origin: str, started: float) -> None:
        """Register a run numbered offline; StoreError if another runtime has it."""
        plant, line = (v for _, v in self.scope)
        self.one("INSERT INTO runs(plant, line, run, origin, started) VALUES (?, ?, ?, ?, ?) "
                 "ON CONFLICT DO NOTHING RETURNING run", (plant, line, run, origin, started))
        row = self.one("SELECT origin FROM runs WHERE plant = ? AND line = ? AND run = ?",
                       (plant, line, run))
        if row is None or row[0] != origin:
            raise StoreError(f"{self.label}: run {run} of plant {plant!r} line {line!r} was "
                             "taken by another runtime while this one was offline; its rows "
                             "stay in the spool")

    def last_run(self) -> int:
        """The largest run number of this plant and line (0: none)."""
        row = self.one(f"SELECT max(run) FROM runs {self.where()}", self.args())
        return 0 if row is None or row[0] is None else int(row[0])


def connect(url: str) -> Any:
    """An autocommit connection, bounded in time; StoreError if the server cannot be reached."""
    psycopg = _psycopg()
    conninfo, _ = split_url(url)
    try:
        return psycopg.connect(conninfo, autocommit=True)
    except psycopg.Error as exc:
        raise StoreError(f"{safe_label(url)}: cannot connect: {_one_line(exc)}") from None


def create_schema(conn: Any, label: str) -> None:
    """The tables and indexes (under an advisory lock: runtimes may start together)."""
    psycopg = _psycopg()
    try:
        with conn.transaction():
            conn.execute("SELECT pg_advisory_xact_lock(%s)", (zlib.crc32(b"gluedose"),))
            for ddl in pg_schema():
                conn.execute(ddl)
    except psycopg.Error as exc:
        raise StoreError(f"{label}: cannot create the historian tables: {_one_line(exc)}"
                         ) from None


def open_pg_store(url: str, config: HistorianConfig) -> SqlStore:
    """The store of this runtime's plant and line (connected, schema made); StoreError."""
    conn = connect(url)
    label = safe_label(url)
    create_schema(conn, label)
    return SqlStore(PgDialect(conn, (("plant", config.plant), ("line", config.line)), label),
                    config)


class MultiReader:
    """Reads every plant and line of a database (one :class:`SqlReader` per pair)."""

    def __init__(self, readers: list[SqlReader], label: str) -> None:
        self.readers = readers
        self.source = label

    def close(self) -> None:
        """Close the connection (shared by the readers)."""
        if self.readers:
            self.readers[0].close()

    def runs(self) -> list[RunInfo]:
        """Every run and loop of every plant and line."""
        out = [r for rd in self.readers for r in rd.runs()]
        return sorted(out, key=lambda r: (r.run, r.plant, r.line, r.loop))

    def _one(self, run: int) -> SqlReader:
        have = [rd for rd in self.readers if any(r.run == run for r in rd.runs())]
        if len(have) == 1:
            return have[0]
        if not have:
            return self.readers[0]
        pairs = ", ".join("/".join(v for _, v in rd.d.scope) for rd in have)
        raise ConfigError(f"{self.source}: run {run} exists for plant/line {pairs}: add "
                          "?plant=…&line=… to the URL")

    def samples(self, run: int, loop: str, t_from: float | None = None,
                t_to: float | None = None, *, resolution: str = "auto",
                regular: bool = False, chunk_rows: int = 10_000) -> Iterator[SampleChunk]:
        """The samples of ``run``/``loop`` of the one plant and line that has the run."""
        return self._one(run).samples(run, loop, t_from, t_to, resolution=resolution,
                                      regular=regular, chunk_rows=chunk_rows)

    def events(self, run: int, loop: str | None = None, t_from: float | None = None,
               t_to: float | None = None) -> Iterator[tuple[Any, ...]]:
        """Events of the run (its plant and line)."""
        return self._one(run).events(run, loop, t_from, t_to)

    def audit_rows(self) -> Iterator[tuple[Any, ...]]:
        """Audit rows: one chain per plant and line, so one pair must be chosen."""
        if len(self.readers) != 1:
            pairs = ", ".join("/".join(v for _, v in rd.d.scope) for rd in self.readers)
            raise ConfigError(f"{self.source}: one audit chain per plant and line ({pairs}): "
                              "add ?plant=…&line=… to the URL")
        return self.readers[0].audit_rows()


def open_pg_reader(url: str) -> MultiReader:
    """A reader of a PostgreSQL historian; ConfigError if unreachable or not a historian."""
    psycopg = _psycopg()
    label = safe_label(url)
    _, own = split_url(url)
    try:
        conn = connect(url)
    except StoreError as exc:
        raise ConfigError(str(exc)) from None
    try:
        have = {r[0] for r in conn.execute(
            "SELECT table_name FROM information_schema.tables WHERE table_schema = "
            "current_schema()").fetchall()}
        if not {"samples", "events", "runs", "archive", "audit"} <= have:
            raise ConfigError(f"{label}: not a gluedose historian (no samples/runs tables)")
        pairs = [tuple(r) for r in conn.execute(
            "SELECT DISTINCT plant, line FROM runs ORDER BY plant, line").fetchall()]
    except psycopg.Error as exc:
        conn.close()
        raise ConfigError(f"{label}: cannot read: {_one_line(exc)}") from None
    if "plant" in own:
        pairs = [p for p in pairs if p[0] == own["plant"]]
    if "line" in own:
        pairs = [p for p in pairs if p[1] == own["line"]]
    if not pairs and own:
        conn.close()
        raise ConfigError(f"{label}: no runs of plant/line "
                          f"{own.get('plant', '*')}/{own.get('line', '*')}")
    readers = [SqlReader(PgDialect(conn, (("plant", p), ("line", ln)), label))
               for p, ln in pairs]
    return MultiReader(readers, label)
