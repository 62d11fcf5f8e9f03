"""``gluedose tune``: optimal tuning of a kind's parameters on the batch engine."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from tqdm import tqdm

from gluedose._io import prepare_out_dir, write_json
from gluedose.cli._sweep import _positive_int
from gluedose.errors import ConfigError
from gluedose.experiments.sweep import connect_scheduler
from gluedose.experiments.tune import (
    OBJECTIVES,
    best_toml,
    check_candidate,
    parse_constraint,
    parse_space,
    tune,
)
from gluedose.report import plot_convergence, save
from gluedose.simulation import load_scenario


def add_parser(sub: Any) -> None:
    """Register ``tune``."""
    t = sub.add_parser(
        "tune",
        help="optimise a controller kind's parameters (differential evolution, batch engine)",
        description="Seeded differential evolution over the kind's search space; each "
        "candidate is the scenario's main and clean servo run (×9 plants with --robust: nominal "
        "and the 8 corners of the robustness box, scored by the worst). Writes DIR/tune.json "
        "(best parameters, metrics, every trial), DIR/best.toml (a [controller] table) and "
        "DIR/convergence.png.",
    )
    t.add_argument("scenario", metavar="SCENARIO")
    t.add_argument("--controller", metavar="KIND", required=True)
    t.add_argument("--objective", default="iae", metavar="|".join(OBJECTIVES))
    t.add_argument("--constraint", action="append", default=[], metavar="METRIC<=VALUE",
                   help="bound on a metrics.json field, e.g. overshoot_pct<=1 (repeatable)")
    t.add_argument("--space", action="append", default=[], metavar="NAME=LO:HI[:log]",
                   help="search range of a parameter (replaces or adds to the kind's space)")
    t.add_argument("--robust", action="store_true",
                   help="score the worst case over the robustness box corners")
    t.add_argument("--budget", type=_positive_int, default=300, metavar="N",
                   help="largest number of candidates evaluated (default 300)")
    t.add_argument("--seed", type=int, default=0, help="seed of the optimiser (default 0)")
    t.add_argument("--workers", type=_positive_int, default=None, help="threads (all cores)")
    t.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler, e.g. tcp://host:8786")
    t.add_argument("--out", metavar="DIR", default="gluedose-tune")
    t.set_defaults(func=run_tune)


def _updater(bar: tqdm[Any]) -> Callable[[int], None]:
    def update(n: int) -> None:
        bar.update(n)

    return update


def run_tune(args: argparse.Namespace) -> int:
    """Tune; every flag is validated (and one candidate built) before anything is written."""
    sc = load_scenario(args.scenario)
    if args.objective not in OBJECTIVES:
        raise ConfigError(f"--objective {args.objective!r}: expected one of {list(OBJECTIVES)}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed!r}")
    constraints = [parse_constraint(c) for c in args.constraint]
    spaces = [parse_space(s) for s in args.space]
    check_candidate(sc, args.controller, spaces)
    client = connect_scheduler(args.scheduler) if args.scheduler else None
    try:
        out = prepare_out_dir(args.out)
        with tqdm(total=args.budget, desc=f"tune {args.controller}", unit="cand", leave=False,
                  file=sys.stderr) as bar:
            res = tune(sc, args.controller, objective=args.objective, constraints=constraints,
                       robust=args.robust, budget=args.budget, seed=args.seed, spaces=spaces,
                       workers=args.workers, scheduler=client, progress=_updater(bar))
    finally:
        if client is not None:
            client.close()
    write_json(out / "tune.json", res.as_dict())
    (out / "best.toml").write_text(best_toml(res), encoding="utf-8")
    save(plot_convergence(res), out / "convergence.png")
    b = res.best
    print(f"{len(res.trials)} candidates of {args.controller} on {sc.name} "
          f"({'robust: worst of 9 plants' if args.robust else 'nominal plant'})")
    if b is not None:
        state = "feasible" if b.feasible else "no feasible candidate; least violation"
        value = "—" if b.objective is None else f"{b.objective:.2f}"
        print(f"best {args.objective} {value} ({state}); "
              + ", ".join(f"{k} = {v:.4g}" for k, v in b.params.items()))
    print(f"wrote {out / 'tune.json'}, {out / 'best.toml'}, {out / 'convergence.png'}")
    return 0
