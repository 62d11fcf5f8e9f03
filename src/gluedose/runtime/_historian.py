"""The runtime's historian: :mod:`gluedose.historian` (a layer below the runtime).

Kept here so the runner's ``Historian(url, config)`` and
``gluedose.runtime.export_csv`` stay what they were; the store, its schema, retention and the
readers live in :mod:`gluedose.historian`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from gluedose.blocks._status import bit_names
from gluedose.historian import (
    EVENT_COLUMNS,
    SAMPLE_COLUMNS,
    HistorianConfig,
    Writer,
    open_reader,
    open_store,
    select,
)
from gluedose.historian import export_csv as _export_csv

__all__ = ["EVENT_COLUMNS", "SAMPLE_COLUMNS", "Historian", "export_csv"]


class Historian(Writer):
    """The historian of one run at a path or URL (:func:`gluedose.historian.open_historian`).

    Parameters
    ----------
    url : str or Path
        ``history.sqlite`` path, ``sqlite:///PATH`` or ``postgresql://…``.
    config : HistorianConfig, optional
        The ``[historian]`` settings.
    clock : callable, optional
        Wall time [Unix s].
    block_when_full : bool, optional
        Wait for room instead of dropping rows when ``buffer_rows`` are held (lockstep: the
        loop must not outrun the store; bounded, see :class:`~gluedose.historian.Writer`).
    """

    def __init__(self, url: str | Path, config: HistorianConfig | None = None, *,
                 clock: Callable[[], float] = time.time, block_when_full: bool = False) -> None:
        cfg = config or HistorianConfig()
        super().__init__(open_store(url, cfg, clock=clock), cfg.buffer_rows, clock=clock,
                         block_when_full=block_when_full)


def export_csv(db_path: str | Path, out: str | Path, *, loop: str | None = None,
               t_from: float | None = None, t_to: float | None = None,
               run: int | None = None, events_out: str | Path | None = None) -> int:
    """Write the samples (and optionally the events) of one run as CSV; return the row count.

    The samples columns plus ``status_names`` and ``resolution`` (see
    :func:`gluedose.historian.export_csv`); ``run`` defaults to the last run; an unknown run or
    loop or an empty span is a ConfigError.
    """
    reader = open_reader(db_path)
    try:
        sel = select(reader, run, loop, t_from, t_to)
        return _export_csv(reader, out, sel, events_out=events_out,
                           status_names=bit_names).rows
    finally:
        reader.close()
