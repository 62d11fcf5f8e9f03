"""Selecting a run, loop and span of a historian, and exporting it as CSV."""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from gluedose.errors import ConfigError
from gluedose.historian._protocol import HistoryReader, RunInfo
from gluedose.historian._schema import EVENT_COLUMNS


@dataclass(frozen=True, slots=True)
class Selection:
    """The run and loops a command reads, checked against what the historian holds."""

    run: int
    loops: tuple[RunInfo, ...]
    t_from: float | None
    t_to: float | None


def select(reader: HistoryReader, run: int | None = None, loop: str | None = None,
           t_from: float | None = None, t_to: float | None = None, *,
           one_loop: bool = False) -> Selection:
    """Check a selection; ConfigError (one line) for an unknown run or loop or an empty span.

    Parameters
    ----------
    reader : HistoryReader
        The historian.
    run : int, optional
        Run number (default: the last run).
    loop : str, optional
        Loop name (default: every loop of the run; with ``one_loop``, the only one).
    t_from, t_to : float, optional
        The span of t [s].
    one_loop : bool
        Exactly one loop must be chosen.
    """
    where = reader.source
    if t_from is not None and t_to is not None and not t_from <= t_to:
        raise ConfigError(f"--from {t_from:g} is after --to {t_to:g}: the selection is empty")
    runs = reader.runs()
    if not runs:
        raise ConfigError(f"{where}: the historian holds no samples")
    numbers = sorted({r.run for r in runs})
    if run is None:
        run = numbers[-1]
    elif run not in numbers:
        shown = ", ".join(map(str, numbers[-10:])) + (" (the last 10)" if len(numbers) > 10
                                                      else "")
        raise ConfigError(f"{where}: no run {run}; runs: {shown}")
    of_run = [r for r in runs if r.run == run]
    names = [r.loop for r in of_run]
    if loop is not None:
        if loop not in names:
            raise ConfigError(f"{where}: run {run} has no loop {loop!r}; loops: {names}")
        of_run = [r for r in of_run if r.loop == loop]
    elif one_loop and len(of_run) != 1:
        raise ConfigError(f"{where}: run {run} has loops {names}; choose one with --loop")
    lo = -math.inf if t_from is None else t_from
    hi = math.inf if t_to is None else t_to
    hit = [r for r in of_run if r.t_end is not None and r.t_end >= lo and hi >= 0.0]
    if not hit:
        covers = ", ".join(f"{r.loop} 0 … {r.t_end:g} s" for r in of_run
                           if r.t_end is not None)
        raise ConfigError(f"{where}: run {run} has no samples with t in "
                          f"[{lo:g}, {hi:g}] s (it covers {covers or 'nothing'})")
    return Selection(run, tuple(of_run), t_from, t_to)


@dataclass(frozen=True, slots=True)
class Export:
    """What :func:`export_csv` wrote."""

    rows: int
    run: int
    resolutions: dict[str, int] = field(default_factory=dict)
    events: int = 0


def export_csv(reader: HistoryReader, out: str | Path, sel: Selection, *,
               resolution: str = "auto", events_out: str | Path | None = None,
               status_names: Callable[[int], list[str]] | None = None) -> Export:
    """Write the selected samples (and events) as CSV, chunk by chunk.

    Columns: those of the resolution returned (the ``samples`` columns for raw and
    compressed rows, the aggregate columns for ``1s``), then ``status_names`` (when given) and
    ``resolution``. ConfigError if the selection holds no row or a file cannot be written.
    """
    n = 0
    res: dict[str, int] = {}
    n_events = 0
    names: dict[int, str] = {}  # status word -> its bit names (a run has a handful of words)
    try:
        with Path(out).open("w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            header: tuple[str, ...] | None = None
            for info in sel.loops:
                for chunk in reader.samples(sel.run, info.loop, sel.t_from, sel.t_to,
                                            resolution=resolution):
                    if header is None:
                        header = chunk.columns
                        w.writerow([*header, *(["status_names"] if status_names else []),
                                    "resolution"])
                    elif chunk.columns != header:
                        raise ConfigError(
                            f"{reader.source}: the span mixes {chunk.resolution} rows with "
                            "other columns; export it with --resolution 1s")
                    si = header.index("status")
                    for row in chunk.rows:
                        extra: list[str] = []
                        if status_names is not None:
                            word = int(row[si] or 0)
                            if word not in names:
                                names[word] = "|".join(status_names(word))
                            extra = [names[word]]
                        w.writerow([*("" if v is None else v for v in row), *extra,
                                    chunk.resolution])
                    n += len(chunk.rows)
                    res[chunk.resolution] = res.get(chunk.resolution, 0) + len(chunk.rows)
        if events_out is not None:
            loop = sel.loops[0].loop if len(sel.loops) == 1 else None
            with Path(events_out).open("w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(EVENT_COLUMNS)
                for ev in reader.events(sel.run, loop, sel.t_from, sel.t_to):
                    w.writerow(["" if v is None else v for v in ev])
                    n_events += 1
    except OSError as exc:
        raise ConfigError(f"--csv {str(out)!r}: cannot write: {exc}") from None
    if n == 0:
        raise ConfigError(f"{reader.source}: run {sel.run} has no samples with t in "
                          f"[{'…' if sel.t_from is None else f'{sel.t_from:g}'}, "
                          f"{'…' if sel.t_to is None else f'{sel.t_to:g}'}] s")
    return Export(n, sel.run, res, n_events)
