"""Choosing a store by URL: ``open_historian`` (write) and ``open_reader`` (read)."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from gluedose.errors import ConfigError
from gluedose.historian._config import HistorianConfig
from gluedose.historian._protocol import Historian, HistoryReader
from gluedose.historian._url import parse_url
from gluedose.historian._writer import Store, Writer


def open_store(url: str | Path, config: HistorianConfig | None = None, *,
               clock: Callable[[], float] = time.time,
               spool: str | Path | None = None) -> Store:
    """The store at ``url`` (what :func:`open_historian` writes through).

    Parameters
    ----------
    url : str or Path
        ``sqlite:///PATH``, a bare path (SQLite), or ``postgresql://user@host:port/db``.
    config : HistorianConfig, optional
        Retention, buffer, deviations, plant and line (defaults otherwise).
    clock : callable, optional
        Wall time [Unix s] (the store-and-forward spool stamps with it).
    spool : path, optional
        PostgreSQL: the local store-and-forward file (default ``config.spool``, else
        ``historian-spool.sqlite`` in the current folder).

    Raises
    ------
    ConfigError
        A bad URL, a file that is not a historian, a missing PostgreSQL driver.
    """
    cfg = config or HistorianConfig()
    kind, target = parse_url(str(url))
    if kind == "sqlite":
        from gluedose.historian._sqlite import open_sqlite_store

        p = Path(target)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"{url}: cannot create the folder {p.parent}: {exc}") from None
        return open_sqlite_store(p, cfg)
    from gluedose.historian._forward import open_forwarding_store

    spool_path = Path(spool if spool is not None else cfg.spool or "historian-spool.sqlite")
    return open_forwarding_store(target, cfg, spool_path, clock=clock)


def open_historian(url: str | Path, config: HistorianConfig | None = None, *,
                   clock: Callable[[], float] = time.time,
                   spool: str | Path | None = None) -> Historian:
    """The writer of a new run into the store at ``url`` (arguments of :func:`open_store`).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     h = open_historian(pathlib.Path(d) / "h.sqlite")
    ...     h.period("flow", 0, 0.0, 1.0, 1.0, 1.0, 0.5, 0.5, "auto", 0, 0.1)
    ...     h.close()
    ...     (h.run, h.health().written)
    (1, 1)
    """
    cfg = config or HistorianConfig()
    return Writer(open_store(url, cfg, clock=clock, spool=spool), cfg.buffer_rows, clock=clock)


def open_reader(url_or_path: str | Path) -> HistoryReader:
    """A reader of the historian at a path or URL (one schema check, in the store's reader).

    Raises
    ------
    ConfigError
        Missing, not a historian, unreachable server (one line naming it).
    """
    kind, target = parse_url(str(url_or_path), where="DB")
    if kind == "sqlite":
        from gluedose.historian._sqlite import open_sqlite_reader

        return open_sqlite_reader(target)
    from gluedose.historian._postgres import open_pg_reader

    return open_pg_reader(target)
