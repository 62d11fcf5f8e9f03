"""``gluedose floor SCENARIO``: the least IAE any controller could reach on a scenario."""

from __future__ import annotations

import argparse
from typing import Any

from gluedose._io import prepare_out_dir, write_json
from gluedose.experiments.floor import floor
from gluedose.simulation import builtin_names, load_scenario


def add_parser(sub: Any) -> None:
    """Register ``floor``."""
    p = sub.add_parser(
        "floor",
        help="the IAE floor of a scenario (LP over the exact plant within the pump limits)",
        description="The least IAE any controller could reach knowing the plant and the whole "
        "disturbance, within the pump's limits and ramp, learning of each setpoint change when "
        "it happens (one LP a reference level, scipy's HiGHS), and the servo floor without the "
        "disturbance; the optimal input is played back through the engine and scored as the "
        "benchmark scores a controller. Writes DIR/floor.json (iae_floor, iae_floor_servo).",
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help=f"scenario file (TOML) or built-in name ({', '.join(builtin_names())})")
    p.add_argument("--preview", action="store_true",
                   help="also the floors with the setpoint's edges known in advance (one LP "
                   "over the whole horizon each; slower)")
    p.add_argument("--out", metavar="DIR", default="gluedose-floor", help="output folder")
    p.set_defaults(func=run_floor)


def run_floor(args: argparse.Namespace) -> int:
    """Solve, print both floors, write floor.json."""
    sc = load_scenario(args.scenario)
    doc = floor(sc, preview=args.preview)  # a refused scenario writes nothing
    out = prepare_out_dir(args.out)
    write_json(out / "floor.json", doc)
    print(f"{sc.name}: IAE floor {doc['iae_floor']:.1f} (servo, no disturbance: "
          f"{doc['iae_floor_servo']:.1f}); dead-time bound {doc['iae_lower_bound']:.1f}; "
          f"{doc['levels']} levels, {doc['solve_seconds']:.1f} s of LP")
    if args.preview:
        print(f"with the setpoint known in advance: {doc['iae_floor_preview']:.1f} "
              f"(servo {doc['iae_floor_servo_preview']:.1f})")
    print(f"wrote {out / 'floor.json'}")
    return 0
