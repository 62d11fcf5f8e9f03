"""``gluedose reproduce``: the paper's study and the honest evaluation, as report.html."""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from gluedose._io import prepare_out_dir, write_json
from gluedose.errors import ConfigError
from gluedose.experiments.reproduce import FIGURES_ESTIMATE, run_reproduce
from gluedose.experiments.reproduce_sections import SECTIONS
from gluedose.experiments.reproduce_store import (
    SECTIONS_FILE,
    STORED_PATH,
    default_cache_dir,
    store_from,
    write_sections,
)
from gluedose.report import build_report, png_bytes, reproduce_figures

FIGURES = "figures"


def add_parser(sub: Any) -> None:
    """Register ``reproduce``."""
    p = sub.add_parser(
        "reproduce",
        help="regenerate the paper's figures and the honest evaluation (report.html)",
        description="Runs the paper's simulation study (Figs. 4, 7-12) on its own model and "
        "the same controllers on the real plant; writes DIR/report.html (self-contained), "
        "DIR/metrics.json, DIR/sections.json and one PNG per figure. The long sections "
        "(competitors, the real pump, robustness, the line) come from the result stored in the "
        "package, or from the cache when this code computed them before; the report marks "
        "each with its date and commit, and as stale when the code changed since. --full "
        "computes them.",
    )
    p.add_argument("--out", metavar="DIR", default="gluedose-report")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--fast", action="store_true",
                      help="shorter runs, every section computed (tests)")
    mode.add_argument("--full", action="store_true",
                      help="compute the long sections too, in --jobs processes (minutes: the "
                      "competitors alone take about 5 min on a quiet 2-core machine)")
    mode.add_argument("--store-from", metavar="DIR", type=Path,
                      help="copy DIR/sections.json of a --full run of this code into the "
                      "package's stored result, then exit")
    p.add_argument("--jobs", type=int, default=min(4, os.cpu_count() or 1), metavar="N",
                   help="processes for the long sections (default: the cores, at most 4)")
    p.add_argument("--cache-dir", metavar="DIR", type=Path, default=None,
                   help=f"cache of computed sections (default {default_cache_dir()})")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")
    p.set_defaults(func=run)


def _clock(seconds: float) -> str:
    s = max(0, round(seconds))
    return f"{s // 60}:{s % 60:02d}"


class StageProgress:
    """Per-stage progress on stderr: the stage, elapsed time and the estimated time left.

    One line per event: a stage starting or ending, a long section's own messages, and every
    30 s while only worker processes run. The time left sums the estimates of the stages to
    come (the long sections shared over the worker processes), each scaled by how the
    finished stages compared with their estimates on this machine.
    """

    def __init__(self, stream: TextIO = sys.stderr, heartbeat: float = 30.0,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.stream = stream
        self.heartbeat = heartbeat
        self.clock = clock
        self.t0 = clock()
        self.last = self.t0
        self.titles: dict[str, str] = {}
        self.estimate: dict[str, float] = {}
        self.started: dict[str, float] = {}
        self.finished: dict[str, float] = {}
        self.jobs = 0
        self.core: list[str] = []

    def plan(self, stages: Sequence[tuple[str, str, float]], jobs: int) -> None:
        """Take the plan; the figures are the last stage."""
        for key, title, est in [*stages, (FIGURES, "drawing the figures", FIGURES_ESTIMATE)]:
            self.titles[key] = title
            self.estimate[key] = est
        self.jobs = jobs
        self.core = [k for k, _, _ in stages if jobs == 0 or k not in SECTIONS]
        self.core.append(FIGURES)

    def _pace(self) -> float:
        done = [k for k in self.finished if self.estimate.get(k, 0) >= 2.0]
        est = sum(self.estimate[k] for k in done)
        took = sum(self.finished[k] - self.started.get(k, self.finished[k]) for k in done)
        return min(4.0, max(0.5, took / est)) if est > 0 else 1.0

    def left(self) -> float:
        """Estimated seconds until the report is written."""
        now = self.clock()
        pace = self._pace()

        def rest(key: str) -> float:
            if key in self.finished:
                return 0.0
            ran = now - self.started.get(key, now)
            return max(pace * self.estimate[key] - ran, 0.1 * ran)  # overran: a little more

        sequential = sum(rest(k) for k in self.core)
        parallel = [k for k in self.estimate if k not in self.core]
        if not parallel:
            return sequential
        free = [0.0] * max(1, self.jobs)
        for key in sorted(parallel, key=lambda k: (k not in self.started, -rest(k))):
            i = free.index(min(free))
            free[i] += rest(key)
        return max(sequential, max(free) + rest(FIGURES))

    def _say(self, text: str) -> None:
        self.last = self.clock()
        print(f"reproduce {_clock(self.last - self.t0)} elapsed, ~{_clock(self.left())} left"
              f" | {text}", file=self.stream, flush=True)

    def start(self, key: str) -> None:
        """Stage ``key`` starts."""
        self.started[key] = self.clock()
        self._say(f"{self.titles.get(key, key)} (est. {_clock(self.estimate.get(key, 0))})")

    def note(self, key: str, text: str) -> None:
        """A long section's own message."""
        self._say(f"  {key}: {text}")

    def done(self, key: str) -> None:
        """Stage ``key`` has finished."""
        now = self.clock()
        self.finished[key] = now
        took = now - self.started.get(key, now)
        self._say(f"  done in {took:.1f} s: {self.titles.get(key, key)}")

    def tick(self) -> None:
        """A heartbeat line when nothing was said for a while."""
        if self.clock() - self.last >= self.heartbeat:
            running = [k for k in self.started if k not in self.finished]
            self._say("running: " + ", ".join(running))


def run(args: argparse.Namespace) -> int:
    """Compute, then write every artefact."""
    if args.store_from is not None:
        stored = store_from(args.store_from)
        print(f"stored {', '.join(stored)} from {args.store_from / SECTIONS_FILE} in "
              f"{STORED_PATH}")
        return 0
    if args.jobs < 1:
        raise ConfigError(f"--jobs {args.jobs}: must be at least 1")
    out = prepare_out_dir(args.out)
    cache = None if args.no_cache else (args.cache_dir or default_cache_dir())
    progress = StageProgress()
    res = run_reproduce(fast=args.fast, full=args.full, jobs=args.jobs, cache_dir=cache,
                        progress=progress)
    progress.start(FIGURES)
    figures = reproduce_figures(res.data)
    pngs = {name: png_bytes(fig) for name, fig in figures.items()}
    progress.done(FIGURES)
    for name, data in pngs.items():
        (out / f"{name}.png").write_bytes(data)
    (out / "report.html").write_text(build_report(res.doc, pngs), encoding="utf-8")
    write_json(out / "metrics.json", res.doc)
    write_sections(out / SECTIONS_FILE, res.sections)
    stale = [k for k, p in res.doc["provenance"].items() if not p["current"]]
    print(f"wrote {out / 'report.html'} and {len(figures)} figures in "
          f"{progress.clock() - progress.t0:.0f} s"
          + (f"; STALE stored sections (code changed since): {', '.join(stale)} — run "
             "gluedose reproduce --full" if stale else ""))
    return 0
