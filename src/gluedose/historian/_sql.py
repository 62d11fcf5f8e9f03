"""The store and the reader over SQL, once for both databases (a dialect says what differs).

SQL here is written with ``?`` placeholders; a dialect turns them into its own. Every table of a
PostgreSQL database is scoped by ``plant`` and ``line`` (a dialect's ``scope``): the same
statements then read and write one runtime's rows in a database several runtimes share.
"""

from __future__ import annotations

import logging
import math
import re
import uuid
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from gluedose.errors import ConfigError
from gluedose.historian._audit import GENESIS
from gluedose.historian._compress import second_of
from gluedose.historian._config import HistorianConfig
from gluedose.historian._protocol import RESOLUTIONS, RunInfo, SampleChunk
from gluedose.historian._retention import (
    AGG_COLUMNS,
    UNIT_SECONDS,
    aggregate_rows,
    archive_unit,
    cut_at_second,
    decode_aggregates,
    decode_points,
)
from gluedose.historian._schema import AUDIT_COLUMNS, SAMPLE_COLUMNS
from gluedose.historian._writer import StoreError

log = logging.getLogger(__name__)

UNIT_ROWS = 200_000  # at most this many raw rows in one retention unit
EVENTS_PER_CALL = 5_000  # events deleted per retention call
_SAMPLE_SQL = ", ".join(SAMPLE_COLUMNS)
_AUDIT_SQL = ", ".join('"user"' if c == "user" else c for c in AUDIT_COLUMNS)
_START = re.compile(r"^start: (?P<kind>[\w.-]+)")
_SCENARIO = re.compile(r"\b(?:scenario|twin) (?P<name>[\w.-]+)")


def parse_start(text: str) -> tuple[str | None, str | None]:
    """``(scenario, kind)`` from a run's start event, as far as it says them.

    Examples
    --------
    >>> parse_start("start: improved on twin plant-scale-noise (in-process, lockstep), ...")
    ('plant-scale-noise', 'improved')
    >>> parse_start("start: pi-simc on OPC UA opc.tcp://10.0.0.5:4840/, scenario plant-scale")
    ('plant-scale', 'pi-simc')
    """
    m = _START.match(text or "")
    if m is None:
        return None, None
    s = _SCENARIO.search(text)
    return (s.group("name") if s else None), m.group("kind")


class Dialect:
    """What one database does differently (subclassed by the SQLite and PostgreSQL modules).

    Parameters
    ----------
    conn : object
        A DB-API connection in autocommit mode.
    scope : tuple of (str, str)
        ``(column, value)`` pairs that prefix every key (PostgreSQL: plant, line).
    label : str
        How messages name the store (path or URL without password).
    """

    placeholder = "?"
    event_seq = False  # PostgreSQL keeps the event's number in its run (the idempotence key)
    errors: tuple[type[BaseException], ...] = ()

    def __init__(self, conn: Any, scope: tuple[tuple[str, str], ...], label: str) -> None:
        self.conn = conn
        self.scope = scope
        self.label = label

    # -- SQL text ----------------------------------------------------------------------------
    def sql(self, text: str) -> str:
        """``text`` with this dialect's placeholders."""
        return text if self.placeholder == "?" else text.replace("?", self.placeholder)

    def insert_ignore(self, table: str, columns: Sequence[str]) -> str:
        """An INSERT that skips rows whose key exists (store-and-forward sends again)."""
        cols = [c for c, _ in self.scope] + list(columns)
        names = ", ".join('"user"' if c == "user" else c for c in cols)
        marks = ", ".join("?" * len(cols))
        return f"INSERT INTO {table}({names}) VALUES ({marks}) ON CONFLICT DO NOTHING"

    def where(self, *conds: str) -> str:
        """``WHERE`` with the scope's columns first."""
        parts = [f"{c} = ?" for c, _ in self.scope] + [c for c in conds if c]
        return ("WHERE " + " AND ".join(parts)) if parts else ""

    def args(self, *values: Any) -> list[Any]:
        """The scope's values, then ``values``."""
        return [v for _, v in self.scope] + list(values)

    def key(self) -> str:
        """The scope's columns as a key prefix (``plant, line, `` or empty)."""
        return "".join(f"{c}, " for c, _ in self.scope)

    # -- execution ---------------------------------------------------------------------------
    def query(self, text: str, args: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        """All rows of a SELECT."""
        try:
            cur = self.conn.execute(self.sql(text), list(args))
            return [tuple(r) for r in cur.fetchall()]
        except self.errors as exc:
            raise StoreError(f"{self.label}: {_one_line(exc)}") from None

    def one(self, text: str, args: Sequence[Any] = ()) -> tuple[Any, ...] | None:
        """The first row of a SELECT (None when empty)."""
        rows = self.query(text, args)
        return rows[0] if rows else None

    def cursor_rows(self, text: str, args: Sequence[Any], size: int
                    ) -> Iterator[list[tuple[Any, ...]]]:
        """A SELECT's rows in lists of at most ``size``."""
        try:
            cur = self.conn.execute(self.sql(text), list(args))
            while True:
                rows = cur.fetchmany(size)
                if not rows:
                    return
                yield [tuple(r) for r in rows]
        except self.errors as exc:
            raise StoreError(f"{self.label}: {_one_line(exc)}") from None

    def transaction(self, statements: Sequence[tuple[str, Sequence[Sequence[Any]]]]) -> None:
        """Run ``(sql, rows)`` pairs (executemany) in one transaction; StoreError if refused."""
        try:
            self.conn.execute("BEGIN")
            try:
                for text, rows in statements:
                    if rows:
                        self.executemany(self.sql(text), rows)
                self.conn.execute("COMMIT")
            except BaseException:
                self.rollback()
                raise
        except self.errors as exc:
            raise StoreError(f"{self.label}: {_one_line(exc)}") from None

    def executemany(self, text: str, rows: Sequence[Sequence[Any]]) -> None:
        """``executemany`` on the connection."""
        self.conn.executemany(text, rows)

    def rollback(self) -> None:
        """Roll back, ignoring a connection that is already gone."""
        try:
            self.conn.execute("ROLLBACK")
        except self.errors:
            pass

    def begin_read(self) -> None:
        """Start a read transaction (one snapshot for a whole span)."""
        self.conn.execute("BEGIN")

    def end_read(self) -> None:
        """End the read transaction."""
        try:
            self.conn.execute("COMMIT")
        except self.errors:
            pass

    def blob(self, v: Any) -> bytes:
        """A BLOB/BYTEA value as bytes."""
        return bytes(v)

    def allocate_run(self, started: float, origin: str) -> int:
        """A new run number, registered in ``runs`` (one transaction)."""
        raise NotImplementedError

    def close(self) -> None:
        """Close the connection."""
        try:
            self.conn.close()
        except self.errors:
            pass


def pairs(d: Dialect, table: str, limit: int | None = None) -> list[tuple[int, str]]:
    """The (run, loop) pairs of ``table`` in key order: one index seek each.

    (A row-value comparison ``(run, loop) > (?, ?)`` is not a range SQLite seeks on: two
    single-column seeks are.)
    """
    out: list[tuple[int, str]] = []
    row = d.one(f"SELECT run, loop FROM {table} {d.where()} ORDER BY run, loop LIMIT 1",
                d.args())
    while row is not None and (limit is None or len(out) < limit):
        run, loop = int(row[0]), str(row[1])
        out.append((run, loop))
        nxt = d.one(f"SELECT loop FROM {table} {d.where('run = ?', 'loop > ?')} "
                    "ORDER BY loop LIMIT 1", d.args(run, loop))
        row = (run, nxt[0]) if nxt is not None else d.one(
            f"SELECT run, loop FROM {table} {d.where('run > ?')} ORDER BY run, loop LIMIT 1",
            d.args(run))
    return out


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class SqlStore:
    """The writer's :class:`~gluedose.historian._writer.Store` over a dialect."""

    def __init__(self, dialect: Dialect, config: HistorianConfig) -> None:
        self.d = dialect
        self.config = config
        self.origin = uuid.uuid4().hex
        self.duplicates = 0

    def open_run(self, started: float) -> int:
        """Allocate and register a new run number."""
        return self.d.allocate_run(started, self.origin)

    def audit_head(self) -> tuple[int, str]:
        """The last audit id and hash (0 and the chain's start when empty)."""
        d = self.d
        row = d.one(f"SELECT id, hash FROM audit {d.where()} ORDER BY id DESC LIMIT 1",
                    d.args())
        return (0, GENESIS) if row is None else (int(row[0]), str(row[1]))

    def write(self, samples: list[list[Any]], events: list[list[Any]],
              audit: list[list[Any]]) -> None:
        """Write rows in one transaction (idempotent by primary key)."""
        d = self.d
        scope = [v for _, v in d.scope]
        ev_cols = ("run", "seq", "t", "wall", "loop", "kind", "text") if d.event_seq else \
            ("run", "t", "wall", "loop", "kind", "text")
        ev_rows = [scope + (e if d.event_seq else [e[0], *e[2:]]) for e in events]
        ev_sql = (d.insert_ignore("events", ev_cols) if d.event_seq else
                  f"INSERT INTO events({', '.join(ev_cols)}) VALUES "
                  f"({', '.join('?' * len(ev_cols))})")
        d.transaction([
            (d.insert_ignore("samples", SAMPLE_COLUMNS), [scope + r for r in samples]),
            (ev_sql, ev_rows),
            (d.insert_ignore("audit", AUDIT_COLUMNS), [scope + a for a in audit]),
        ])
        if audit:
            self._check_audit(audit)

    def _check_audit(self, audit: list[list[Any]]) -> None:
        """An audit id taken by another writer is a conflict, never a silent skip."""
        d = self.d
        last = audit[-1]
        row = d.one(f"SELECT hash FROM audit {d.where('id = ?')}", d.args(last[0]))
        if row is None or row[0] != last[10]:
            raise StoreError(f"{d.label}: audit row {last[0]} was written by another writer "
                             "(two runtimes with the same plant and line?)")

    # -- retention ---------------------------------------------------------------------------
    def maintain(self, now: float, active_run: int) -> bool:
        """One bounded unit: archive the oldest raw unit, or drop the oldest expired rows."""
        cfg = self.config
        if self._archive_one(now - cfg.retain_raw, active_run):
            return True
        return self._expire(now - cfg.retain)

    def _archive_one(self, cutoff: float, active_run: int) -> bool:
        d = self.d
        for run, loop in pairs(self.d, "samples", 8):
            first = d.one(f"SELECT k, t, wall FROM samples {d.where('run = ?', 'loop = ?')} "
                          "ORDER BY k LIMIT 1", d.args(run, loop))
            if first is None or first[2] is None or not first[2] < cutoff:
                continue
            t_end = (math.floor(first[1] / UNIT_SECONDS + 1e-9) + 1) * UNIT_SECONDS
            unit: list[tuple[Any, ...]] = []
            later = False
            sql = (f"SELECT {_SAMPLE_SQL} FROM samples "
                   f"{d.where('run = ?', 'loop = ?', 'k >= ?')} ORDER BY k")
            for rows in d.cursor_rows(sql, d.args(run, loop, first[0]), 4096):
                for r in rows:
                    if r[3] >= t_end - 1e-9 or len(unit) >= UNIT_ROWS:
                        later = True
                        break
                    unit.append(r)
                if later:
                    break
            if len(unit) >= UNIT_ROWS:
                unit = unit[:cut_at_second(unit)]
            if not unit or not (later or run != active_run):
                continue  # the active run's unit is not complete yet
            if unit[-1][4] is None or not unit[-1][4] < cutoff:
                continue
            self._write_unit(run, loop, unit)
            return True
        return False

    def _write_unit(self, run: int, loop: str, unit: list[tuple[Any, ...]]) -> None:
        d = self.d
        a = archive_unit(unit, self.config)
        cols = ("run", "loop", "k0", "k1", "t0", "t1", "wall0", "wall1", "points", "seconds",
                "data", "agg")
        row = [*d.args(), run, loop, a.k0, a.k1, a.t0, a.t1, a.wall0, a.wall1, a.points,
               a.seconds, a.data, a.agg]
        d.transaction([
            (d.insert_ignore("archive", cols), [row]),
            (f"DELETE FROM samples {d.where('run = ?', 'loop = ?', 'k >= ?', 'k <= ?')}",
             [d.args(run, loop, a.k0, a.k1)]),
        ])

    def _expire(self, cutoff: float) -> bool:
        d = self.d
        more = False
        for run, loop in pairs(self.d, "archive", 4):
            old = d.query(f"SELECT k0 FROM archive {d.where('run = ?', 'loop = ?', 'wall1 < ?')} "
                          "ORDER BY k0 LIMIT 100", d.args(run, loop, cutoff))
            if old:
                d.transaction([(f"DELETE FROM archive "
                                f"{d.where('run = ?', 'loop = ?', 'k0 >= ?', 'k0 <= ?')}",
                                [d.args(run, loop, old[0][0], old[-1][0])])])
                return True
            first = d.one(f"SELECT wall1 FROM archive {d.where('run = ?', 'loop = ?')} "
                          "ORDER BY k0 LIMIT 1", d.args(run, loop))
            if first is not None and first[0] is not None and first[0] < cutoff:
                more = True
        ev = d.one(f"SELECT min(wall) FROM events {d.where('wall < ?')}", d.args(cutoff))
        if ev is not None and ev[0] is not None:
            d.transaction([(f"DELETE FROM events {d.where('wall < ?', 'wall <= ?')}",
                            [d.args(cutoff, ev[0] + 3600.0)])])
            return True
        return more

    def state(self) -> tuple[int, int, str]:
        """Nothing is spooled by a store that writes directly."""
        return 0, 0, ""

    def close(self) -> None:
        """Close the connection."""
        self.d.close()


class SqlReader:
    """The :class:`~gluedose.historian.HistoryReader` over a dialect."""

    def __init__(self, dialect: Dialect) -> None:
        self.d = dialect
        self.source = dialect.label

    def close(self) -> None:
        """Close the connection."""
        self.d.close()

    # -- runs --------------------------------------------------------------------------------
    def _bounds(self, run: int, loop: str) -> tuple[Any, Any, Any, Any]:
        """(first raw k, t, wall), last raw (k, t), first archive (k0, t0, wall0), last (k1, t1)."""
        d = self.d
        w = d.where("run = ?", "loop = ?")
        a = d.args(run, loop)
        raw0 = d.one(f"SELECT k, t, wall FROM samples {w} ORDER BY k LIMIT 1", a)
        raw1 = d.one(f"SELECT k, t FROM samples {w} ORDER BY k DESC LIMIT 1", a)
        ar0 = d.one(f"SELECT k0, t0, wall0 FROM archive {w} ORDER BY k0 LIMIT 1", a)
        ar1 = d.one(f"SELECT k1, t1 FROM archive {w} ORDER BY k0 DESC LIMIT 1", a)
        return raw0, raw1, ar0, ar1

    def runs(self) -> list[RunInfo]:
        """Every run and loop, in run order."""
        d = self.d
        found = set(pairs(d, "samples")) | set(pairs(d, "archive"))
        out = []
        for run, loop in sorted(found):
            raw0, raw1, ar0, ar1 = self._bounds(run, loop)
            first = ar0 if ar0 is not None else raw0
            last = raw1 if raw1 is not None else ar1
            start_ev = d.one(f"SELECT text FROM events "
                             f"{d.where('run = ?', 'kind = ?', 'text LIKE ?')} "
                             "ORDER BY t LIMIT 1", d.args(run, "mode", "start:%"))
            scenario, kind = parse_start(start_ev[0] if start_ev else "")
            faults = d.one(f"SELECT count(*) FROM events "
                           f"{d.where('run = ?', 'loop = ?', 'kind = ?')}",
                           d.args(run, loop, "fault"))
            scope = dict(d.scope)
            out.append(RunInfo(
                run=run, loop=loop, scenario=scenario, kind=kind,
                start=None if first is None else first[2],
                samples=0 if last is None else int(last[0]) + 1,
                faults=int(faults[0]) if faults else 0, plant=scope.get("plant", ""),
                line=scope.get("line", ""), raw_from=None if raw0 is None else raw0[1],
                t_end=None if last is None else last[1]))
        return out

    # -- spans -------------------------------------------------------------------------------
    def _k_at(self, run: int, loop: str, t: float, lo: int, hi: int) -> int:
        """The smallest raw k in [lo, hi] with t(k) >= ``t`` (hi + 1 if none): bisection.

        t grows with k, so "the first row at or after k = mid has t >= ``t``" is monotone in
        mid; each probe is one key lookup (no index on t is needed).
        """
        d = self.d
        sql = (f"SELECT k, t FROM samples {d.where('run = ?', 'loop = ?', 'k >= ?')} "
               "ORDER BY k LIMIT 1")
        a, b = lo, hi + 1
        while a < b:
            mid = (a + b) // 2
            row = d.one(sql, d.args(run, loop, mid))
            if row is None or row[0] > hi or row[1] >= t:
                b = mid
            else:
                a = int(row[0]) + 1
        row = d.one(sql, d.args(run, loop, a))
        return hi + 1 if row is None or row[0] > hi else int(row[0])

    def samples(self, run: int, loop: str, t_from: float | None = None,
                t_to: float | None = None, *, resolution: str = "auto",
                regular: bool = False, chunk_rows: int = 10_000) -> Iterator[SampleChunk]:
        """The samples of ``run``/``loop`` with ``t_from <= t <= t_to``, in chunks."""
        if resolution not in ("auto", *RESOLUTIONS) or resolution == "compressed":
            raise ConfigError(f"resolution {resolution!r}: expected auto, raw or 1s")
        d = self.d
        d.begin_read()
        try:
            yield from self._span(run, loop, t_from, t_to, resolution, regular,
                                  max(1, int(chunk_rows)))
        finally:
            d.end_read()

    def _span(self, run: int, loop: str, t_from: float | None, t_to: float | None,
              resolution: str, regular: bool, chunk_rows: int) -> Iterator[SampleChunk]:
        d = self.d
        w = d.where("run = ?", "loop = ?")
        lo = -math.inf if t_from is None else float(t_from)
        hi = math.inf if t_to is None else float(t_to)
        # units are in t order and span less than UNIT_SECONDS: t1 >= lo implies
        # t0 > lo - UNIT_SECONDS, which the (run, loop, t0) index turns into a range
        conds = ["run = ?", "loop = ?"]
        args: list[Any] = [run, loop]
        if math.isfinite(lo):
            conds += ["t0 > ?", "t1 >= ?"]
            args += [lo - UNIT_SECONDS - 1.0, lo]
        if math.isfinite(hi):
            conds.append("t0 <= ?")
            args.append(hi)
        arch_sql = f"SELECT k0, data, agg FROM archive {d.where(*conds)} ORDER BY k0"
        if resolution == "raw":
            hit = d.one(f"SELECT t0, t1 FROM archive {d.where(*conds)} LIMIT 1", d.args(*args))
            if hit is not None:
                raise ConfigError(f"{self.source}: run {run} loop {loop!r} is kept compressed "
                                  f"from t = {hit[0]:g} s on (raw rows are kept for "
                                  "retain_raw only): ask for resolution auto or 1s")
        for batch in d.cursor_rows(arch_sql, d.args(*args), 16):
            for _k0, data, agg in batch:
                if resolution == "1s":
                    rows = decode_aggregates(d.blob(agg), run, loop, t_from, t_to)
                    if rows:
                        yield SampleChunk("1s", AGG_COLUMNS, rows)
                else:
                    rows = decode_points(d.blob(data)).rows(run, loop, regular=regular,
                                                            t_from=t_from, t_to=t_to)
                    if rows:
                        yield SampleChunk("compressed", SAMPLE_COLUMNS, rows)
        raw0 = d.one(f"SELECT k FROM samples {w} ORDER BY k LIMIT 1", d.args(run, loop))
        if raw0 is None:
            return
        raw1 = d.one(f"SELECT k FROM samples {w} ORDER BY k DESC LIMIT 1", d.args(run, loop))
        if raw1 is None:
            return
        k_lo = int(raw0[0]) if not math.isfinite(lo) else \
            self._k_at(run, loop, lo, int(raw0[0]), int(raw1[0]))
        k_hi = int(raw1[0]) if not math.isfinite(hi) else \
            self._k_at(run, loop, math.nextafter(hi, math.inf), int(raw0[0]), int(raw1[0])) - 1
        if k_hi < k_lo:
            return
        sel = ", ".join(SAMPLE_COLUMNS)
        sql = (f"SELECT {sel} FROM samples {d.where('run = ?', 'loop = ?', 'k >= ?', 'k <= ?')}"
               " ORDER BY k")
        carry: list[tuple[Any, ...]] = []
        for rows in d.cursor_rows(sql, d.args(run, loop, k_lo, k_hi), chunk_rows):
            if resolution != "1s":
                yield SampleChunk("raw", SAMPLE_COLUMNS, rows)
                continue
            rows = carry + rows  # a second may go on in the next fetch: keep it back
            n = len(rows) - _tail_second(rows)
            carry = rows[n:]
            if n:
                yield SampleChunk("1s", AGG_COLUMNS, aggregate_rows(rows[:n], run, loop))
        if carry:
            yield SampleChunk("1s", AGG_COLUMNS, aggregate_rows(carry, run, loop))

    # -- events, audit -----------------------------------------------------------------------
    def events(self, run: int, loop: str | None = None, t_from: float | None = None,
               t_to: float | None = None) -> Iterator[tuple[Any, ...]]:
        """Events ``(run, t, wall, loop, kind, text)`` in the order written."""
        d = self.d
        conds = ["run = ?"]
        args: list[Any] = [run]
        for cond, v in (("loop = ?", loop), ("t >= ?", t_from), ("t <= ?", t_to)):
            if v is not None:
                conds.append(cond)
                args.append(v)
        order = "seq" if d.event_seq else "rowid"
        sql = (f"SELECT run, t, wall, loop, kind, text FROM events {d.where(*conds)} "
               f"ORDER BY {order}")
        for rows in d.cursor_rows(sql, d.args(*args), 5000):
            yield from rows

    def audit_rows(self) -> Iterator[tuple[Any, ...]]:
        """Audit rows in id order (the ``audit`` columns)."""
        d = self.d
        for rows in d.cursor_rows(f"SELECT {_AUDIT_SQL} FROM audit {d.where()} ORDER BY id",
                                  d.args(), 5000):
            yield from rows


def _tail_second(rows: list[tuple[Any, ...]]) -> int:
    """Rows of the last (possibly incomplete) second at the end of ``rows``."""
    sec = second_of(np.array([r[3] for r in rows]))
    return int(np.count_nonzero(sec == sec[-1])) if len(rows) else 0
