"""Benchmark: several controller kinds on one scenario, each with its clean servo run."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from gluedose.controllers import Controller
from gluedose.errors import ConfigError
from gluedose.metrics import compute_metrics
from gluedose.simulation import Scenario, SimulationResult, controller_for, simulate


@dataclass(frozen=True, slots=True)
class ControllerRun:
    """A controller's main run, its servo run and its metrics."""

    kind: str
    result: SimulationResult
    servo: SimulationResult
    metrics: dict[str, Any]


def evaluate(
    scenario: Scenario,
    kind: str | None = None,
    params: dict[str, Any] | None = None,
    progress: Callable[[int], None] | None = None,
    controller: Controller | None = None,
) -> ControllerRun:
    """Main run + clean servo run of one controller, with every metric of metrics.json.

    The controller is designed once (or ``controller``, already designed, is used) and runs
    both: :func:`~gluedose.simulation.simulate` resets it first, and the servo variant has
    the same design context.
    """
    ctrl = controller if controller is not None else controller_for(scenario, kind, params)
    main = simulate(scenario, controller=ctrl, progress=progress)
    servo = simulate(scenario, servo=True, controller=ctrl, progress=progress)
    return ControllerRun(ctrl.kind, main, servo, compute_metrics(main, servo))


def parse_kinds(text: str) -> list[str]:
    """Split ``"a,b,c"``; ConfigError on an empty or duplicated name."""
    kinds = [k.strip() for k in text.split(",")]
    if not kinds or any(not k for k in kinds):
        raise ConfigError(f"--controllers {text!r}: give a comma-separated list of kinds")
    dup = sorted({k for k in kinds if kinds.count(k) > 1})
    if dup:
        raise ConfigError(f"--controllers {text!r}: kind(s) {dup} listed twice")
    return kinds


def check_kinds(scenario: Scenario, kinds: Sequence[str]) -> list[Controller]:
    """Build every controller once so a bad kind or parameter fails before any run."""
    return [controller_for(scenario, k) for k in kinds]


def benchmark(
    scenario: Scenario,
    kinds: Sequence[str],
    progress: Callable[[int], None] | None = None,
    controllers: Sequence[Controller] | None = None,
) -> list[ControllerRun]:
    """Evaluate each kind on ``scenario`` (servo metrics from a separate clean run).

    Every controller is designed once, all before the first run (:func:`check_kinds`), unless
    ``controllers`` (that check's result, one per kind) are given.
    """
    ctrls = check_kinds(scenario, kinds) if controllers is None else controllers
    if len(ctrls) != len(kinds):
        raise ValueError(f"benchmark: {len(ctrls)} controllers for {len(kinds)} kinds")
    return [evaluate(scenario, progress=progress, controller=c) for c in ctrls]


TABLE_COLUMNS = (
    ("iae", "IAE", "{:.1f}"),
    ("overshoot_pct", "overshoot %", "{:.2f}"),
    ("settling_time", "settling [s]", "{:.1f}"),
    ("peak_abs_u", "peak |u|", "{:.3g}"),
    ("tv_u", "TV(u)", "{:.3g}"),
    ("saturation_fraction", "on limit", "{:.1%}"),
    ("late_error", "late |e|", "{:.3g}"),
    ("verdict", "verdict", "{}"),
)


def markdown_table(runs: Sequence[ControllerRun], lower_bound: float | None = None) -> str:
    """The metrics of each run as a Markdown table (one row per controller)."""
    head = "| controller | " + " | ".join(c[1] for c in TABLE_COLUMNS) + " |"
    sep = "|---|" + "---|" * len(TABLE_COLUMNS)
    rows = [head, sep]
    for run in runs:
        cells = []
        for key, _, fmt in TABLE_COLUMNS:
            v = run.metrics.get(key)
            if v is None or (isinstance(v, float) and v != v):
                cells.append("—")
            else:
                cells.append(fmt.format(v))
        if run.metrics.get("diverged_at") is not None:
            cells[-1] += f" at {run.metrics['diverged_at']:g} s"
        rows.append(f"| {run.kind} | " + " | ".join(cells) + " |")
    if lower_bound is not None:
        rows.append("")
        rows.append(f"Dead-time lower bound on IAE (Σ|Δr|·τ): {lower_bound:.1f}")
    return "\n".join(rows)
