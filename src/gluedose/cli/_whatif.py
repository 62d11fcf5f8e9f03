"""``gluedose whatif HISTORY --controller KIND [--set K=V …]``: try a change on a twin first."""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path
from typing import Any


def add_parser(sub: Any) -> None:
    """Register ``whatif``."""
    w = sub.add_parser(
        "whatif",
        help="replay the last minutes of a run with the current and a proposed controller",
        description="Identify the plant from the last N minutes of HISTORY (closed loop, the "
        "health estimator), replay the recorded setpoint and disturbance on a twin of it with "
        "the current controller and the proposed one (--controller, --set), and print IAE, "
        "overshoot and TV(u) side by side, with the recorded loop's. Nothing is applied.",
    )
    w.add_argument("history", metavar="HISTORY",
                   help="history.sqlite, sqlite:///PATH or postgresql://…")
    w.add_argument("--controller", metavar="KIND", required=True, help="the proposed kind")
    w.add_argument("--set", metavar="K=V", action="append", default=[],
                   help="a parameter of the proposed controller (TOML value), repeatable")
    w.add_argument("--current-set", metavar="K=V", action="append", default=[],
                   help="a parameter the running controller has beyond its scenario's")
    w.add_argument("--minutes", type=float, default=30.0, metavar="N",
                   help="history used [min] (default 30)")
    w.add_argument("--scenario", metavar="SCENARIO",
                   help="the run's scenario (default: the one its start event names)")
    w.add_argument("--run", type=int, metavar="N", help="run number (default: the last)")
    w.add_argument("--loop", metavar="NAME", help="loop name (default: the run's only loop)")
    w.add_argument("--out", metavar="DIR", help="also write DIR/whatif.json")
    w.set_defaults(func=run_whatif)


def parse_assignments(flag: str, items: list[str]) -> dict[str, Any]:
    """``K=V`` pairs, V a TOML value (a bare word is a string); one-line error naming it."""
    from gluedose.errors import ConfigError

    out: dict[str, Any] = {}
    for item in items:
        key, eq, text = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"{flag} {item!r}: expected KEY=VALUE")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        out[key.strip()] = value
    return out


def run_whatif(args: argparse.Namespace) -> int:
    """Print the comparison table (and write whatif.json with --out)."""
    from gluedose._io import prepare_out_dir, write_json
    from gluedose.errors import ConfigError
    from gluedose.experiments.whatif import whatif
    from gluedose.historian import open_reader, select
    from gluedose.simulation import load_scenario

    proposed = parse_assignments("--set", args.set)
    current = parse_assignments("--current-set", args.current_set)
    reader = open_reader(args.history)
    try:
        sel = select(reader, args.run, args.loop, one_loop=True)
        info = sel.loops[0]
        name = args.scenario or info.scenario
        if name is None:
            raise ConfigError(f"{reader.source}: run {sel.run} names no scenario; give "
                              "--scenario")
        sc = load_scenario(name)
        res = whatif(reader, sel.run, info.loop, sc, kind=args.controller, params=proposed,
                     current_kind=info.kind, current=current, minutes=args.minutes)
    finally:
        reader.close()
    m = res.model
    print(f"plant from t = {res.span[0]:g} … {res.span[1]:g} s of run {sel.run}: gain "
          f"{100 * res.gain_rel:+.1f} % of the design's, dead time {m.dead_time:.2f} s")
    rows: list[tuple[str, ...]] = [("", "recorded", f"current ({res.current_kind})",
                                    f"proposed ({res.proposed_kind})")]
    for label, attr, fmt in (("IAE", "iae", "{:.4g}"), ("overshoot %", "overshoot_pct",
                                                         "{:.2f}"), ("TV(u)", "tv_u", "{:.4g}")):
        rows.append((label, *(fmt.format(getattr(x, attr))
                              for x in (res.recorded, res.current, res.proposed))))
    width = [max(len(r[i]) for r in rows) for i in range(4)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, width, strict=True)).rstrip())
    if args.out:
        out = prepare_out_dir(Path(args.out))
        write_json(out / "whatif.json", res.as_dict())
        print(f"wrote {out / 'whatif.json'}")
    return 0
