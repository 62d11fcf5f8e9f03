"""Performance measures of closed-loop runs: integral errors, step response, effort, verdict.

Pure numpy. Input series must be uniformly sampled and finite (``InvalidSignalError`` otherwise);
measures that do not exist for a run (a step that never settles) are NaN, with the meaning given
in each function's docstring.
"""

from gluedose.metrics._integral import iae, ise, itae, saturation_fraction, total_variation
from gluedose.metrics._step import (
    LIMIT_CYCLE_MIN_SIGN_CHANGES,
    STABLE_REL_TOL,
    Edge,
    EdgeResponse,
    StepMetrics,
    Verdict,
    classify,
    iae_lower_bound,
    late_error,
    level_end_error_pct,
    reference_edges,
    servo_step_metrics,
)
from gluedose.metrics._streaming import RunAccumulator, RunMeasures
from gluedose.metrics._summary import (
    METRIC_KEYS,
    WINDUP_FRACTION,
    WINDUP_SPANS,
    compute_metrics,
    metrics_record,
    run_measures,
    verdict,
    windup_fraction,
)

__all__ = [
    "LIMIT_CYCLE_MIN_SIGN_CHANGES",
    "METRIC_KEYS",
    "STABLE_REL_TOL",
    "WINDUP_FRACTION",
    "WINDUP_SPANS",
    "Edge",
    "EdgeResponse",
    "RunAccumulator",
    "RunMeasures",
    "StepMetrics",
    "Verdict",
    "classify",
    "compute_metrics",
    "iae",
    "iae_lower_bound",
    "ise",
    "itae",
    "late_error",
    "level_end_error_pct",
    "metrics_record",
    "reference_edges",
    "run_measures",
    "saturation_fraction",
    "servo_step_metrics",
    "total_variation",
    "verdict",
    "windup_fraction",
]
