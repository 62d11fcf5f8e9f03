"""The chunked run measures equal the array definitions, whatever the chunking.

The definitions are the functions of ``gluedose.metrics`` (rectangle-rule integrals, late error
per level, classify); :class:`RunAccumulator` must give the same numbers fed in any chunks,
with a state that does not grow with the run's length.
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gluedose.metrics import (
    RunAccumulator,
    classify,
    iae,
    iae_lower_bound,
    ise,
    itae,
    late_error,
    saturation_fraction,
    total_variation,
)


def signals(seed, n, levels, osc):
    rng = np.random.default_rng(seed)
    edges = np.sort(rng.choice(np.arange(1, n), size=min(levels, n - 1), replace=False))
    r = np.zeros(n)
    value = float(rng.integers(-3, 4))
    last = 0
    for e in [*edges.tolist(), n]:
        r[last:e] = value
        value = float(rng.integers(-3, 4))
        last = e
    t = np.arange(n) * 0.1
    y = r - np.exp(-t / 3.0) * rng.normal(0, 1) + 0.02 * rng.standard_normal(n)
    if osc:
        y += 0.8 * np.sin(t * 2.0)
    u = rng.normal(0, 3, n)
    ua = np.clip(u, -2.0, 2.0)
    return t, r, y, u, ua


def fed(t, r, y, u, ua, cuts, dead_time=0.7):
    acc = RunAccumulator(0.1, -2.0, 2.0, dead_time=dead_time)
    bounds = [0, *sorted(set(cuts)), t.size]
    for a, b in itertools.pairwise(bounds):
        acc.feed(t[a:b], r[a:b], y[a:b], u[a:b], ua[a:b])
    return acc.result()


@settings(max_examples=60)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 600), levels=st.integers(0, 8),
       osc=st.booleans(), cuts=st.lists(st.integers(1, 599), max_size=12))
def test_chunked_measures_equal_the_array_definitions(seed, n, levels, osc, cuts):
    t, r, y, u, ua = signals(seed, n, levels, osc)
    m = fed(t, r, y, u, ua, [c for c in cuts if c < n])
    e = r - y
    assert m.iae == pytest.approx(iae(t, e), rel=1e-12)
    assert m.ise == pytest.approx(ise(t, e), rel=1e-12)
    assert m.itae == pytest.approx(itae(t, e), rel=1e-12)
    assert m.tv_u == pytest.approx(total_variation(u), rel=1e-12)
    assert m.peak_abs_u == float(np.max(np.abs(u)))
    assert m.saturation_fraction == saturation_fraction(ua, -2.0, 2.0)
    assert m.late_error == late_error(t, r, y)
    assert m.classification == classify(t, r, y)
    assert m.iae_lower_bound == pytest.approx(iae_lower_bound(r, 0.7, dt=0.1), rel=1e-12)
    assert m.exact


def test_a_limit_cycle_in_the_last_level_is_seen_across_chunks():
    t = np.arange(4000) * 0.1
    r = np.where(t < 100, 1.0, 2.0)
    y = r + 0.5 * np.sign(np.sin(t / 3.0))
    u = np.zeros_like(t)
    m = fed(t, r, y, u, u, list(range(7, 4000, 333)))
    assert classify(t, r, y) == "limit-cycle"
    assert m.classification == "limit-cycle"


def test_state_stays_bounded_over_a_long_noisy_level():
    rng = np.random.default_rng(5)
    acc = RunAccumulator(0.01, -1.0, 1.0)
    n = 0
    for _ in range(200):  # 2 million samples at one level: settling transient, then noise
        t = (n + np.arange(10_000)) * 0.01
        e = np.exp(-t / 5.0) + 0.01 * rng.standard_normal(10_000)
        acc.feed(t, np.ones_like(t), 1.0 - e, np.zeros_like(t), np.zeros_like(t))
        n += 10_000
    sizes = [st.pos.size for st in (acc._abs, acc._hi, acc._lo)]
    assert max(sizes) < 5_000
    assert acc.result().exact
    assert math.isfinite(acc.result().late_error)


@pytest.mark.parametrize(("spans", "share", "windup"), [
    (10.5, 0.02, True),   # just past 10 spans in 2 % of the samples
    (9.5, 0.5, False),    # under 10 spans however often
    (50.0, 0.009, False),  # past them in under 1 % of the samples
    (50.0, 0.011, True),
])
def test_the_windup_rule_is_ten_spans_in_one_percent_of_the_samples(spans, share, windup):
    from gluedose.metrics import compute_metrics
    from gluedose.simulation import SimulationResult

    n = 10_000
    t = np.arange(n) * 0.1
    r = np.ones(n)
    y = np.ones(n)  # settled: only the windup rule can spoil the verdict
    ua = np.full(n, 2.0)
    u = ua.copy()
    u[: round(share * n)] = 2.0 + spans * 4.0  # the actuator span is 4
    res = SimulationResult(t=t, r=r, r_clean=r, y=y, y_meas=y, u=u, u_applied=ua, d=0 * t,
                           kind="x", parameters={}, u_min=-2.0, u_max=2.0, dead_time=0.0,
                           scenario_name="synthetic", dt=0.1, steps_planned=n)
    assert (compute_metrics(res)["verdict"] == "windup") is windup
