"""``gluedose health DB``: the pump's health over a run — the trend and the latest estimate."""

from __future__ import annotations

import argparse
import math
from typing import Any


def add_parser(sub: Any) -> None:
    """Register ``health``."""
    h = sub.add_parser(
        "health",
        help="the pump's health over a run: gain, lag, dead time (trend and latest, with CIs)",
        description="The health estimates the runtime wrote to DB (a 'health' event every "
        "[health].report seconds) grouped in time buckets, the latest estimate with its "
        "confidence intervals, and the health alarms raised. DB is a history.sqlite path, "
        "sqlite:///PATH or postgresql://…",
    )
    h.add_argument("db", metavar="DB", help="history.sqlite, sqlite:///PATH or postgresql://…")
    h.add_argument("--run", type=int, metavar="N", help="run number (default: the last)")
    h.add_argument("--loop", metavar="NAME", help="loop name (default: the run's only loop)")
    h.add_argument("--bucket", type=float, metavar="S",
                   help="bucket length [s] (default: the run's span in about 12 buckets)")
    h.set_defaults(func=run_health)


def run_health(args: argparse.Namespace) -> int:
    """Print the trend table and the latest estimate."""
    from gluedose.errors import ConfigError
    from gluedose.health import health_history, trend_table
    from gluedose.historian import open_reader, select

    if args.bucket is not None and not (math.isfinite(args.bucket) and args.bucket > 0):
        raise ConfigError(f"--bucket must be a positive number [s], got {args.bucket!r}")
    reader = open_reader(args.db)
    try:
        sel = select(reader, args.run, args.loop, one_loop=True)
        info = sel.loops[0]
        hist = health_history(reader, sel.run, info.loop)
    finally:
        reader.close()
    bucket = args.bucket
    if bucket is None:
        span = (info.t_end or 0.0) or 60.0
        raw = span / 12.0
        nice = [60, 120, 300, 600, 900, 1800, 3600, 7200, 14400]
        bucket = next((float(n) for n in nice if n >= raw), float(nice[-1]))
    print(f"health of run {sel.run}, loop {info.loop} ({len(hist.estimates)} estimates, "
          f"buckets of {bucket:g} s)")
    print(trend_table(hist, bucket))
    return 0
