"""compute_metrics: the metrics.json record (docs/design.md: outputs) from SimulationResult arrays.

Expected values are the metric functions applied to the same arrays (tested on their own in
test_metrics_integral.py and test_metrics_step.py), plus the plant-scale bound 186.5 of
docs/paper.md (facts).
"""

import json
import math

import numpy as np
import pytest

from gluedose.errors import InvalidSignalError
from gluedose.metrics import METRIC_KEYS, compute_metrics, iae, servo_step_metrics
from gluedose.simulation._result import SimulationResult

DT = 0.01
LEVEL = 8000  # 80 s levels, five of them: the plant-scale reference
TAU = 3.73


def run(y_offset: float = 0.0, *, n: int | None = None, diverged_at: float | None = None,
        **overrides) -> SimulationResult:
    """A plant-scale-shaped run: first-order response (τ = 5 s) to the square wave, u = r."""
    k = np.arange(5 * LEVEL)
    r = np.where((k // LEVEL) % 2 == 0, 10.0, 0.0)
    q = math.exp(-DT / 5.0)
    y = np.zeros(r.size)
    for i in range(1, r.size):
        y[i] = q * y[i - 1] + (1 - q) * r[i - 1]
    y = y + y_offset
    u = np.clip(3.0 * (r - y) + r, -15.0, 35.0)
    cols = {"t": k * DT, "r": r, "r_clean": r, "y": y, "y_meas": y, "u": 3.0 * (r - y) + r,
            "u_applied": u, "d": np.zeros(r.size)}
    cols = {name: c[:n] for name, c in cols.items()}
    fields = {"kind": "test", "u_min": -15.0, "u_max": 35.0, "dead_time": TAU, "dt": DT,
              "steps_planned": r.size, "diverged_at": diverged_at,
              "parameters": {"kc": np.float64(1.186), "beta": np.array([3.0, 3.0, 1.0]),
                             "name": "x", "n": np.int64(3)}}
    fields.update(overrides)
    return SimulationResult(**cols, **fields)


def assert_plain_json(value):
    if isinstance(value, dict):
        for k, v in value.items():
            assert type(k) is str
            assert_plain_json(v)
    elif isinstance(value, list):
        for v in value:
            assert_plain_json(v)
    else:
        assert value is None or type(value) in (float, int, str, bool), (value, type(value))


def test_record_has_exactly_the_design_keys_and_plain_values():
    main, servo = run(), run()
    m = compute_metrics(main, servo)
    assert tuple(m) == METRIC_KEYS
    assert_plain_json(m)
    json.dumps(m)
    assert m["parameters"] == {"kc": 1.186, "beta": [3.0, 3.0, 1.0], "name": "x", "n": 3}


def test_record_values_match_the_metric_functions():
    main, servo = run(y_offset=0.1), run()
    m = compute_metrics(main, servo)
    assert m["iae"] == iae(main.t, main.r_clean - main.y)
    step = servo_step_metrics(servo.t, servo.r_clean, servo.y)
    assert m["overshoot_pct"] == step.overshoot_pct == 0.0
    assert m["settling_time"] == step.settling_time
    assert m["peak_abs_u"] == float(np.max(np.abs(main.u)))
    assert m["late_error"] == pytest.approx(0.1, abs=2e-4)  # + 10·e^(−56 s/5 s) of transient
    assert m["verdict"] == "stable"
    assert m["diverged_at"] is None
    assert m["iae_lower_bound"] == pytest.approx(186.5, rel=1e-12)
    assert 0.0 < m["saturation_fraction"] < 1.0  # the first samples after each edge clip


def test_without_servo_run_the_step_measures_are_nan():
    m = compute_metrics(run())
    assert math.isnan(m["overshoot_pct"])
    assert math.isnan(m["settling_time"])


def test_a_diverged_servo_run_gives_nan_step_measures():
    m = compute_metrics(run(), run(n=500, diverged_at=5.0))
    assert math.isnan(m["overshoot_pct"])
    assert math.isnan(m["settling_time"])


def test_diverged_run_is_reported_over_the_samples_that_ran():
    n = LEVEL + 100  # stopped 1 s after the second edge
    m = compute_metrics(run(n=n, diverged_at=n * DT))
    full = run()
    assert m["verdict"] == "diverged"
    assert m["diverged_at"] == n * DT
    assert m["iae"] == iae(full.t[:n], (full.r_clean - full.y)[:n])
    # the first edge counts the full τ, the second only the 1 s that ran after it
    assert m["iae_lower_bound"] == pytest.approx(10 * TAU + 10 * 1.0, rel=1e-12)


def test_non_finite_tail_of_a_diverged_run_is_dropped():
    res = run(n=1000, diverged_at=9.99)
    res.y[-3:] = [1e9, np.inf, np.nan]
    m = compute_metrics(res)
    assert m["iae"] == iae(res.t[:998], (res.r_clean - res.y)[:998])
    assert m["verdict"] == "diverged"


def test_a_run_stopped_at_its_first_sample_has_nan_run_measures():
    m = compute_metrics(run(n=0, diverged_at=0.0))
    assert m["verdict"] == "diverged"
    assert m["diverged_at"] == 0.0
    for key in ("iae", "ise", "itae", "peak_abs_u", "tv_u", "saturation_fraction", "late_error"):
        assert math.isnan(m[key])
    assert m["iae_lower_bound"] == 0.0


def test_non_finite_samples_in_a_complete_run_are_an_error():
    res = run()
    res.y[123] = np.nan
    with pytest.raises(InvalidSignalError, match=r"\[123\]"):
        compute_metrics(res)
