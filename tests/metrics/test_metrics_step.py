"""Reference edges, dead-time bound, step-response measures, late error and verdict.

Reference values:
- first-order step y = 1 − e^(−t/τ): the 2 % settling time is τ·ln(50), overshoot 0;
- second-order step, 0 < ζ < 1: overshoot Mp = exp(−ζπ/√(1 − ζ²)) at t_p = π/ω_d
  (Franklin, Powell & Emami-Naeini, Feedback Control of Dynamic Systems, §3.4). Near the peak
  |y''| ≤ ω_n², so the best sample is within ω_n²·(dt/2)²/2 of the true peak;
- plant-scale dead-time bound: 5 edges of size 10 and τ = 3.73 s give Σ|Δr|·τ = 186.5
  (docs/paper.md (facts); edges and τ read from src/gluedose/scenarios/plant-scale.toml).
"""

import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from gluedose.errors import ConfigError, InvalidSignalError
from gluedose.metrics import (
    Edge,
    classify,
    iae,
    iae_lower_bound,
    late_error,
    reference_edges,
    servo_step_metrics,
)

DT = 1e-3


def square(n_levels: int, level_len: int, low: float = 0.0, high: float = 10.0) -> np.ndarray:
    """Square wave starting high, `level_len` samples per level."""
    k = np.arange(n_levels * level_len)
    return np.where((k // level_len) % 2 == 0, high, low)


def first_order(r: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """Exact ZOH samples of τ·y' = r − y from rest: y_{k+1} = q y_k + (1 − q) r_k."""
    q = math.exp(-dt / tau)
    y = np.zeros(r.size)
    for k in range(1, r.size):
        y[k] = q * y[k - 1] + (1 - q) * r[k - 1]
    return y


# --- edges and the dead-time bound -------------------------------------------------------------


def test_edges_of_a_square_wave_include_the_start_from_rest():
    r = square(4, 5)
    assert reference_edges(r) == [
        Edge(0, 0.0, 10.0), Edge(5, 10.0, 0.0), Edge(10, 0.0, 10.0), Edge(15, 10.0, 0.0)
    ]
    assert [e.size for e in reference_edges(r)] == [10.0, -10.0, 10.0, -10.0]


def test_no_initial_edge_when_the_reference_starts_at_y0():
    assert reference_edges(square(2, 3), y0=10.0) == [Edge(3, 10.0, 0.0)]
    assert reference_edges(np.zeros(7)) == []


def test_lower_bound_on_a_square_wave():
    r = square(6, 100, low=2.0, high=5.0)  # initial edge 0 → 5, then five edges of 3
    assert iae_lower_bound(r, 1.5) == pytest.approx((5.0 + 5 * 3.0) * 1.5, rel=1e-15)
    assert iae_lower_bound(r, 0.0) == 0.0


def test_lower_bound_of_the_plant_scale_scenario_is_186_5():
    text = resources.files("gluedose").joinpath("scenarios/plant-scale.toml").read_text()
    sc = tomllib.loads(text)
    dt, duration = sc["run"]["dt"], sc["run"]["duration"]
    ref, tau = sc["reference"], sc["plant"]["dead_time"]
    level_len = round(ref["period"] / 2 / dt)
    r = square(round(duration / dt) // level_len, level_len, ref["low"], ref["high"])
    edges = reference_edges(r)
    assert len(edges) == 5
    assert all(abs(e.size) == 10.0 for e in edges)
    assert iae_lower_bound(r, tau) == pytest.approx(186.5, rel=1e-12)
    assert iae_lower_bound(r, tau, dt=dt) == pytest.approx(186.5, rel=1e-12)


def test_lower_bound_clips_an_edge_near_the_end_of_the_data():
    r = np.r_[np.full(1000, 10.0), np.zeros(20)]  # the last edge has 20 samples = 0.2 s left
    assert iae_lower_bound(r, 1.0, dt=0.01) == pytest.approx(10.0 * 1.0 + 10.0 * 0.2, rel=1e-12)
    assert iae_lower_bound(r, 1.0) == 20.0


def test_lower_bound_holds_for_an_output_that_stays_put_for_one_dead_time():
    # best causal response: y jumps to the new level exactly one dead time after every edge
    dt, m = 0.01, 373
    r = square(5, 8000)
    y = np.r_[np.zeros(m), r[:-m]]
    bound = iae_lower_bound(r, m * dt)
    assert iae(np.arange(r.size) * dt, r - y) == pytest.approx(bound, rel=1e-12)


def test_lower_bound_rejects_a_negative_dead_time():
    with pytest.raises(ConfigError):
        iae_lower_bound([1.0, 1.0], -0.1)


# --- overshoot and settling time ----------------------------------------------------------------


@pytest.mark.parametrize("tau", [0.5, 1.0, 3.0])
def test_first_order_settling_time_is_tau_ln50(tau):
    t = np.arange(round(10 * tau / DT)) * DT
    m = servo_step_metrics(t, np.ones(t.size), 1.0 - np.exp(-t / tau))
    assert m.settling_time == pytest.approx(tau * math.log(50), abs=DT)
    assert m.overshoot_pct == 0.0


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_second_order_overshoot_is_the_textbook_value(zeta, direction):
    wn = 1.0
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.arange(round(30 / wn / DT)) * DT
    c = zeta / math.sqrt(1 - zeta**2)
    step = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + c * np.sin(wd * t))
    # an upward step 0 → 2 and a downward step 2 → 0 (from y0 = 2), scaled by 2
    r, y0 = (2.0, 0.0) if direction > 0 else (0.0, 2.0)
    y = y0 + 2.0 * direction * step
    m = servo_step_metrics(t, np.full(t.size, r), y, y0=y0)
    mp = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m.overshoot_pct == pytest.approx(mp, abs=100 * wn**2 * DT**2 / 8 + 1e-9)


def test_settling_time_is_nan_when_the_level_ends_outside_the_band():
    t = np.arange(1000) * DT
    y = 1.0 - np.exp(-t / 1.0)  # after 1 s still 37 % away
    m = servo_step_metrics(t, np.ones(t.size), y)
    assert math.isnan(m.settling_time)
    assert math.isnan(m.edges[0].settling_time)


def test_worst_edge_over_a_square_wave():
    dt, tau, level = 0.01, 2.0, 4000  # 40 s levels, 20 τ: every edge settles
    r = square(4, level)
    y = first_order(r, dt, tau)
    m = servo_step_metrics(np.arange(r.size) * dt, r, y)
    assert [e.edge.index for e in m.edges] == [0, level, 2 * level, 3 * level]
    assert [e.time for e in m.edges] == pytest.approx([0.0, 40.0, 80.0, 120.0])
    # the ZOH first-order lags one sample, hence the + dt
    for e in m.edges:
        assert e.settling_time == pytest.approx(tau * math.log(50) + dt, abs=dt)
    assert m.settling_time == max(e.settling_time for e in m.edges)
    assert m.overshoot_pct == 0.0


def test_one_unsettled_edge_makes_the_worst_settling_time_nan():
    r = square(2, 100)
    y = np.r_[np.full(100, 10.0), np.full(100, 5.0)]  # the second level stays halfway
    m = servo_step_metrics(np.arange(200) * 0.1, r, y, y0=10.0)
    assert len(m.edges) == 1
    assert math.isnan(m.settling_time)
    m = servo_step_metrics(np.arange(200) * 0.1, r, y)
    assert m.edges[0].settling_time == 0.0
    assert math.isnan(m.settling_time)


def test_no_edge_gives_nan_measures():
    m = servo_step_metrics([0.0, 1.0, 2.0], [0.0, 0.0, 0.0], [0.1, 0.0, 0.0])
    assert m.edges == ()
    assert math.isnan(m.overshoot_pct)
    assert math.isnan(m.settling_time)


@pytest.mark.parametrize("band", [0.0, -0.02, math.nan, math.inf])
def test_bad_band_is_a_config_error(band):
    with pytest.raises(ConfigError):
        servo_step_metrics([0.0, 1.0], [1.0, 1.0], [0.0, 1.0], band=band)


def test_nan_in_y_raises_invalid_signal():
    with pytest.raises(InvalidSignalError):
        servo_step_metrics([0.0, 1.0, 2.0], [1.0, 1.0, 1.0], [0.0, math.nan, 1.0])
    with pytest.raises(InvalidSignalError):
        late_error([0.0, 1.0, 2.0], [1.0, 1.0, 1.0], [0.0, math.nan, 1.0])
    with pytest.raises(InvalidSignalError):
        classify([0.0, 2.0, 1.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0])


# --- late error ---------------------------------------------------------------------------------


def test_late_error_looks_only_at_the_last_30_percent_of_each_level():
    r = square(2, 100)  # levels [0, 100) at 10 and [100, 200) at 0; late windows are 30 samples
    y = r.copy()
    y[:70] = 0.0  # the first 70 % of level 1 are ignored however large the error
    y[170] = 0.4  # first sample of the second late window
    y[169] = 3.0  # just before it: ignored
    t = np.arange(200) * 0.1
    assert late_error(t, r, y) == pytest.approx(0.4, rel=1e-15)
    y[70] = 9.0  # first sample of the first late window
    assert late_error(t, r, y) == pytest.approx(1.0, rel=1e-15)
    assert late_error(t, r, y, fraction=1.0) == 10.0


def test_late_error_rejects_a_bad_fraction():
    with pytest.raises(ConfigError):
        late_error([0.0, 1.0], [1.0, 1.0], [1.0, 1.0], fraction=0.0)


# --- verdict ------------------------------------------------------------------------------------

LEVEL = 800  # 80 s at dt = 0.1, as in plant-scale
T = np.arange(5 * LEVEL) * 0.1
R = square(5, LEVEL)


def test_settled_response_is_stable():
    assert classify(T, R, first_order(R, 0.1, 5.0)) == "stable"


def test_square_oscillation_around_the_level_is_a_limit_cycle():
    y = R + 5.0 * np.where(np.sin(2 * np.pi * T / 10.0) >= 0, 1.0, -1.0)
    assert classify(T, R, y) == "limit-cycle"


def test_oscillation_inside_the_tolerance_is_stable():
    y = first_order(R, 0.1, 5.0) + 0.4 * np.sin(2 * np.pi * T / 10.0)  # tol = 0.5
    assert classify(T, R, y) == "stable"


def test_slow_drift_is_not_settled():
    y = first_order(R, 0.1, 5.0) + 0.01 * T  # 4 units off by the end, no oscillation
    assert classify(T, R, y) == "not-settled"


def test_a_stopped_run_is_diverged_whatever_its_signals():
    y = np.full(T.size, math.nan)
    assert classify(T, R, y, diverged_at=12.3) == "diverged"
