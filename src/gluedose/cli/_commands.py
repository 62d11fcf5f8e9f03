"""``gluedose simulate`` and ``gluedose benchmark``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gluedose._io import prepare_out_dir, write_csv, write_json
from gluedose.cli._progress import progress_bar
from gluedose.controllers import controller_kinds
from gluedose.experiments.benchmark import (
    benchmark,
    check_kinds,
    evaluate,
    markdown_table,
    parse_kinds,
)
from gluedose.report import plot_comparison, plot_result, save
from gluedose.simulation import builtin_names, controller_for, load_scenario


def _kinds_help() -> str:
    return ", ".join(sorted(controller_kinds()))


def add_parser(sub: Any) -> None:
    """Register ``simulate`` and ``benchmark``."""
    scen_help = f"scenario file (TOML) or built-in name ({', '.join(builtin_names())})"
    p = sub.add_parser(
        "simulate",
        help="run one closed loop; write timeseries.csv, metrics.json, plot.png",
        description="Run one closed loop of SCENARIO and write DIR/timeseries.csv "
        "(t, r, r_clean, y, y_meas, u, u_applied, d), DIR/metrics.json and DIR/plot.png.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help=scen_help)
    p.add_argument("--controller", metavar="KIND", help=f"controller kind ({_kinds_help()})")
    p.add_argument("--out", metavar="DIR", default="gluedose-out", help="output folder")
    p.set_defaults(func=run_simulate)

    b = sub.add_parser(
        "benchmark",
        help="compare controller kinds on one scenario; Markdown table on stdout",
        description="Run every KIND on SCENARIO (plus a clean servo run each) and write "
        "DIR/metrics.json and DIR/comparison.png; print a Markdown table.",
    )
    b.add_argument("scenario", metavar="SCENARIO", help=scen_help)
    b.add_argument(
        "--controllers", metavar="KIND,KIND,...", required=True, help=f"kinds ({_kinds_help()})"
    )
    b.add_argument("--out", metavar="DIR", default="gluedose-out", help="output folder")
    b.set_defaults(func=run_benchmark)




def run_simulate(args: argparse.Namespace) -> int:
    """Simulate; validate everything before anything is written."""
    sc = load_scenario(args.scenario)
    ctrl = controller_for(sc, args.controller)  # a bad kind or parameter fails before output
    out = prepare_out_dir(args.out)
    label = f"simulate {args.controller or sc.controller.kind}"
    with progress_bar(2 * sc.run.steps, label) as step:
        run = evaluate(sc, progress=step, controller=ctrl)
    write_csv(out / "timeseries.csv", run.result.columns())
    write_json(out / "metrics.json", {"scenario": sc.name, "controller": run.kind, **run.metrics})
    save(plot_result(run.result), out / "plot.png")
    print(markdown_table([run], run.metrics.get("iae_lower_bound")))
    if run.result.diverged:
        print(f"\n{run.kind} diverged at t = {run.result.diverged_at:g} s", file=sys.stderr)
    print(f"\nwrote {out / 'timeseries.csv'}, {out / 'metrics.json'}, {out / 'plot.png'}")
    return 0


def run_benchmark(args: argparse.Namespace) -> int:
    """Benchmark; validate every kind before anything is written."""
    sc = load_scenario(args.scenario)
    kinds = parse_kinds(args.controllers)
    ctrls = check_kinds(sc, kinds)
    out = prepare_out_dir(args.out)
    with progress_bar(2 * sc.run.steps * len(kinds), f"benchmark {sc.name}") as step:
        runs = benchmark(sc, kinds, progress=step, controllers=ctrls)
    bound = runs[0].metrics.get("iae_lower_bound") if runs else None
    write_json(
        out / "metrics.json",
        {"scenario": sc.name, "controllers": {r.kind: r.metrics for r in runs}},
    )
    u_lim = (sc.actuator.u_min, sc.actuator.u_max)
    finite = all(abs(v) < float("inf") for v in u_lim)
    fig = plot_comparison(
        [r.result for r in runs],
        f"{sc.name}: {', '.join(kinds)}",
        u_ylim=(u_lim[0] - 5, u_lim[1] + 5) if finite else None,
    )
    save(fig, out / "comparison.png")
    print(markdown_table(runs, bound))
    print(f"\nwrote {Path(out) / 'metrics.json'}, {Path(out) / 'comparison.png'}")
    return 0
