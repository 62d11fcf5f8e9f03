"""``gluedose history``: the runs a historian holds, or one run's samples as CSV.

Light to import (the historian and the status bits only): listing a year-sized database does not
wait for the controllers' compiled kernels.
"""

from __future__ import annotations

import argparse
from typing import Any

from gluedose.cli._runtime import _number
from gluedose.errors import ConfigError


def add_parser(sub: Any) -> None:
    """Register ``history``."""
    h = sub.add_parser(
        "history",
        help="list a historian's runs, or export a run's samples (and events) as CSV",
        description="Without --csv: the runs of a historian (run, loop, scenario, kind, start, "
        "samples, faults, where raw rows begin). With --csv: the samples of one run as CSV (the "
        "samples columns plus status_names and resolution): raw rows where they are kept, rows "
        "reconstructed from the compressed signals (each within its stated deviation) where "
        "not, or 1 s aggregates with --resolution 1s. DB is a history.sqlite path, "
        "sqlite:///PATH or postgresql://user@host:port/db.",
    )
    h.add_argument("db", metavar="DB", help="history.sqlite, sqlite:///PATH or postgresql://…")
    h.add_argument("--loop", metavar="NAME", help="only this loop")
    h.add_argument("--from", dest="t_from", metavar="S", type=_number("--from"),
                   help="from t >= S [s]")
    h.add_argument("--to", dest="t_to", metavar="S", type=_number("--to"), help="to t <= S [s]")
    h.add_argument("--run", metavar="N", type=int, help="run number (default: the last)")
    h.add_argument("--resolution", default="auto", choices=("auto", "raw", "1s"),
                   help="auto (default: raw where kept, else compressed), raw (refuse a "
                   "compressed span), 1s (aggregates: n, min, max, mean, last)")
    h.add_argument("--events", metavar="OUT", help="also write the events as CSV here")
    h.add_argument("--csv", metavar="OUT", help="CSV file to write (default: list the runs)")
    h.set_defaults(func=run_history)


def run_history(args: argparse.Namespace) -> int:
    """``gluedose history``: the table of runs, or a CSV export of one run."""
    from gluedose.blocks import bit_names
    from gluedose.historian import export_csv, open_reader, select

    reader = open_reader(args.db)
    try:
        sel = select(reader, args.run, args.loop, args.t_from, args.t_to)
        if args.csv is None:
            if args.events:
                raise ConfigError("--events needs --csv (the samples file to write)")
            print(_runs_table(reader, sel.run if args.run is not None else None, args.loop))
            return 0
        done = export_csv(reader, args.csv, sel, resolution=args.resolution,
                          events_out=args.events, status_names=bit_names)
    finally:
        reader.close()
    how = ", ".join(f"{k} {v}" for k, v in done.resolutions.items())
    print(f"wrote {args.csv} (run {done.run}: {done.rows} rows; resolution: {how})"
          + (f" and {args.events} ({done.events} events)" if args.events else ""))
    return 0


def _runs_table(reader: Any, run: int | None, loop: str | None) -> str:
    from datetime import datetime

    rows = [r for r in reader.runs() if (run is None or r.run == run)
            and (loop is None or r.loop == loop)]
    scoped = any(r.plant for r in rows)
    head = ["run", *(["plant", "line"] if scoped else []), "loop", "scenario", "kind", "start",
            "samples", "faults", "raw from t [s]"]
    lines = [head]
    for r in rows:
        start = "—" if r.start is None else \
            datetime.fromtimestamp(r.start).strftime("%Y-%m-%d %H:%M:%S")
        raw = "—" if r.raw_from is None else f"{r.raw_from:g}"
        lines.append([str(r.run), *([r.plant, r.line] if scoped else []), r.loop,
                      r.scenario or "—", r.kind or "—", start, str(r.samples), str(r.faults),
                      raw])
    width = [max(len(x[i]) for x in lines) for i in range(len(head))]
    out = ["  ".join(x.ljust(w) for x, w in zip(line, width, strict=True)).rstrip()
           for line in lines]
    return "\n".join([out[0], "  ".join("-" * w for w in width), *out[1:],
                      f"({len(rows)} run(s) of {reader.source}; raw rows are kept from "
                      "'raw from t' on, older spans are compressed)"])
