"""The metrics.json record of one controller (the fields of the metrics reference)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from gluedose._io import plain
from gluedose.metrics._checks import sampling, signal
from gluedose.metrics._step import iae_lower_bound, servo_step_metrics
from gluedose.metrics._streaming import (
    WINDUP_FRACTION,
    WINDUP_SPANS,
    RunAccumulator,
    RunMeasures,
)
from gluedose.simulation import SimulationResult

METRIC_KEYS = (
    "iae", "ise", "itae", "overshoot_pct", "settling_time", "peak_abs_u", "tv_u",
    "saturation_fraction", "late_error", "verdict", "diverged_at", "iae_lower_bound", "parameters",
)
"""Keys of the dict :func:`compute_metrics` returns, in the order they are written."""

__all__ = ["WINDUP_FRACTION", "WINDUP_SPANS", "compute_metrics", "metrics_record", "run_measures",
           "verdict", "windup_fraction"]


def _samples_that_ran(result: SimulationResult) -> tuple[np.ndarray, ...]:
    """``(t, r_clean, y, u, u_applied)``; for a diverged run only its leading finite samples."""
    cols = tuple(np.asarray(c, dtype=float)
                 for c in (result.t, result.r_clean, result.y, result.u, result.u_applied))
    if not result.diverged:
        return cols  # non-finite values here are a malformed run: the metric functions reject them
    finite = np.logical_and.reduce([np.isfinite(c) for c in cols])
    n = int(np.argmin(finite)) if not finite.all() else finite.size
    return tuple(c[:n] for c in cols)


def verdict(main: RunMeasures, diverged_at: float | None,
            servo: SimulationResult | None) -> str:
    """Verdict of a run: divergence and limit cycles from the main run, settling from the servo.

    A mid-level disturbance step (plant-scale: +5 at t = 200 s) is a rejection task scored by
    IAE and `late_error`, not a sign of instability, so whether the loop *settles* is judged on
    the clean servo run when there is one:

    * ``diverged``: the main run (or the servo run) was stopped as diverged;
    * ``limit-cycle``: either run oscillates in its last level (rule of :func:`classify`);
    * ``windup``: the controller's computed output lies beyond the actuator by more than
      ``WINDUP_SPANS`` = 10 actuator spans (|u − u_applied| > 10·(u_max − u_min)) in more than
      ``WINDUP_FRACTION`` = 1 % of the samples of either run — an integrator winding up against
      the limits, whatever the output does meanwhile (:func:`windup_fraction`). Proportional and
      derivative action on a large error stay well below it (a SIMC PID asked for an unreachable
      setpoint peaks at 2.4 spans); a PID with its anti-windup sign flipped reaches 4.5e6 spans
      with 26 % of the samples beyond it on plant-scale;
    * ``stable``: the servo run settles within the tolerance of :func:`classify` in the late
      window of every level (the main run, when no servo run is given);
    * ``not-settled``: otherwise.

    ``main`` holds the main run's classification and windup share (:class:`RunAccumulator`).
    """
    if diverged_at is not None:
        return "diverged"
    if servo is not None and servo.diverged:
        return "diverged"
    clean = main.classification
    windup = main.windup_fraction
    if servo is not None:
        sm = run_measures(servo)
        clean = sm.classification
        windup = max(windup, sm.windup_fraction)
    if "limit-cycle" in (main.classification, clean):
        return "limit-cycle"
    if windup > WINDUP_FRACTION:
        return "windup"
    return clean


def windup_fraction(result: SimulationResult) -> float:
    """Share of samples whose computed output is beyond the actuator by > WINDUP_SPANS spans.

    0 without finite actuator limits (nothing to wind up against).
    """
    return run_measures(result).windup_fraction if result.u.size else 0.0


def run_measures(result: SimulationResult) -> RunMeasures:
    """The run measures of a stored run (its samples that ran), checked, as one chunk."""
    t, r, y, u, u_applied = _samples_that_ran(result)
    acc = RunAccumulator(1.0, result.u_min, result.u_max, dead_time=result.dead_time)
    if t.size >= 2:
        ts, dt = sampling(t)
        acc = RunAccumulator(dt, result.u_min, result.u_max, dead_time=result.dead_time)
        acc.feed(ts, signal("r_clean", r, ts.size), signal("y", y, ts.size),
                 signal("u", u, ts.size), signal("u_applied", u_applied, ts.size))
    return acc.result()


def metrics_record(main: RunMeasures, *, diverged_at: float | None,
                   servo: SimulationResult | None, iae_bound: float,
                   parameters: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics.json record from a run's measures (stored or streamed) and its servo run."""
    if servo is None or servo.diverged:
        overshoot = settling = math.nan
    else:
        step = servo_step_metrics(servo.t, servo.r_clean, servo.y, band=0.02)
        overshoot, settling = step.overshoot_pct, step.settling_time
    if diverged_at is None and servo is not None and servo.diverged_at is not None:
        diverged_at = float(servo.diverged_at)
    out = {
        "iae": main.iae, "ise": main.ise, "itae": main.itae, "peak_abs_u": main.peak_abs_u,
        "tv_u": main.tv_u, "saturation_fraction": main.saturation_fraction,
        "late_error": main.late_error,
        "overshoot_pct": float(overshoot),
        "settling_time": float(settling),
        "verdict": verdict(main, diverged_at, servo),
        "diverged_at": diverged_at,
        "iae_lower_bound": iae_bound,
        "parameters": plain(dict(parameters)),
    }
    return {k: out[k] for k in METRIC_KEYS}


def compute_metrics(result: SimulationResult,
                    servo: SimulationResult | None = None) -> dict[str, Any]:
    """Metrics of one run, as the plain dict written to metrics.json.

    Parameters
    ----------
    result : SimulationResult
        The main run (with disturbance and noise). Errors are taken against ``r_clean`` and the
        true output ``y``; effort measures use the controller output ``u`` (`peak_abs_u`, `tv_u`)
        and the applied input ``u_applied`` (`saturation_fraction`).
    servo : SimulationResult, optional
        The same scenario without disturbance and noise, for `overshoot_pct` and
        `settling_time` (worst edge, 2 % band). Without it, or if it diverged, both are NaN.

    Returns
    -------
    dict
        Exactly the keys of :data:`METRIC_KEYS`; every value is a Python ``float``, ``str``,
        ``None`` or (``parameters``) a dict of plain values. NaN stands for "not available"
        (no servo run, never settled, too few samples); the JSON writer maps it to null.

    Notes
    -----
    A diverged run (``result.diverged_at`` set) is reported over the samples that ran: the arrays
    stop where the engine stopped, and samples from the first non-finite value on are dropped.
    With fewer than two such samples the run measures are NaN. `iae_lower_bound` is
    Σ|Δr|·dead_time over the edges of ``result.r_clean`` as stored, each clipped to the run time
    left after it (:func:`iae_lower_bound` with ``dt=result.dt``). For a complete run whose last
    edge is at least one dead time before the end that is exactly Σ|Δr|·dead_time of the planned
    reference; for a diverged run it counts only the edges reached before the stop, so it stays a
    bound on the IAE reported for it but is smaller than the planned run's bound.

    Raises
    ------
    InvalidSignalError
        If a run that did not diverge holds non-finite samples or non-uniform times.
    """
    main = run_measures(result)
    diverged_at = None if result.diverged_at is None else float(result.diverged_at)
    bound = (iae_lower_bound(result.r_clean, result.dead_time, dt=result.dt)
             if len(result.r_clean) else 0.0)
    return metrics_record(main, diverged_at=diverged_at, servo=servo, iae_bound=bound,
                          parameters=result.parameters)
