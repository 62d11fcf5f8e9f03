"""The health estimator on closed loops of the simulation engine (period 0.1 s, 30 min each).

Reference values are the simulated plant's own: plant-scale's G(s) = 0.01578/(s² + 0.276 s +
0.01578)·e^(−3.73 s) has DC gain 1, dead time 3.73 s and dominant lag 1/0.0809 = 12.37 s (the
slower root of s² + 0.276 s + 0.01578). A plant changed to 0.85 × the gain and 4.4 s of dead
time is measured against the unchanged design model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gluedose.errors import ConfigError
from gluedose.health import HealthConfig, HealthEstimator
from gluedose.simulation import load_scenario, simulate

PERIOD = 0.1
LAG = 1.0 / ((0.276 - math.sqrt(0.276**2 - 4 * 0.01578)) / 2)


def _scenario(gain: float = 1.0, dead_time: float = 3.73):
    sc = load_scenario("plant-scale-noisy").override("run.dt", PERIOD)
    sc = sc.override("run.duration", 1800.0)
    if gain != 1.0:
        sc = sc.override("plant.num", [0.01578 * gain])
    if dead_time != 3.73:
        sc = sc.override("plant.dead_time", dead_time)
    return sc


@pytest.fixture(scope="module")
def healthy():
    return simulate(_scenario(), "pi-simc")


@pytest.fixture(scope="module")
def worn():
    return simulate(_scenario(0.85, 4.4), "pi-simc")


def _feed(res, cfg=None, *, drop=None):
    design = load_scenario("plant-scale-noisy").plant_model
    h = HealthEstimator(design, PERIOD, cfg or HealthConfig())
    out = []
    for k, (u, y) in enumerate(zip(res.u_applied, res.y_meas, strict=True)):
        e = h.update(float(u), None if drop is not None and drop[k] else float(y))
        if e is not None:
            out.append(e)
    return h, out


def test_the_healthy_plant_is_estimated_with_its_own_values(healthy):
    h, out = _feed(healthy)
    assert not out[0].valid  # before the window filled
    last = out[-1]
    assert last.valid
    assert abs(last.gain - 1.0) <= 0.01
    assert last.dead_time == pytest.approx(3.73, abs=0.05)
    assert last.lag == pytest.approx(LAG, rel=0.03)
    assert 0 < last.gain_ci < 0.02
    assert 0 < last.dead_time_ci < 0.2
    assert h.conditions == {"gain": False, "lag": False, "dead_time": False}
    assert "gain=" in last.text
    assert "dead_time=" in last.text


def test_a_changed_plant_is_measured_against_the_design_and_alarms(worn):
    h, out = _feed(worn)
    last = out[-1]
    assert last.valid
    assert last.gain_rel == pytest.approx(-0.15, abs=0.015)
    assert last.dead_time == pytest.approx(4.4, abs=0.1)
    assert h.conditions == {"gain": True, "lag": False, "dead_time": False}
    # a dead-time limit of 0.5 s makes the 0.67 s of extra dead time an alarm too
    h2, _ = _feed(worn, HealthConfig(dead_time_limit=0.5))
    assert h2.conditions["dead_time"]
    assert "pump gain" in h.message("gain")
    assert "limit ±10 %" in h.message("gain")


def test_the_interval_grows_when_the_limit_is_near_and_decides_the_alarm(worn):
    # at a limit of 15 % the true change (−15 %) is inside the interval: no alarm
    h, out = _feed(worn, HealthConfig(gain_limit=0.15))
    e = out[-1]
    assert e.gain_rel == pytest.approx(-0.15, abs=0.015)
    assert not h.conditions["gain"]


def test_lost_samples_are_gaps_not_errors(healthy):
    rng = np.random.default_rng(1)
    drop = rng.random(len(healthy.y_meas)) < 0.002  # one read in 500 lost
    _, out = _feed(healthy, drop=drop)
    last = out[-1]
    assert last.valid
    assert abs(last.gain - 1.0) <= 0.015
    assert last.dead_time == pytest.approx(3.73, abs=0.05)


def test_an_unexcited_loop_gives_no_valid_estimate():
    design = load_scenario("plant-scale-noisy").plant_model
    h = HealthEstimator(design, PERIOD, HealthConfig(window=60.0))
    for _ in range(3000):
        h.update(1.0, 1.0)
    assert h.estimate is None or not h.estimate.valid
    assert not any(h.conditions.values())


@pytest.mark.parametrize(("kwargs", "what"), [
    ({"gain_limit": 0.0}, "gain_limit must be a positive number"),
    ({"gain_limit": 1.5}, "gain_limit must be < 1"),
    ({"window": math.nan}, "window must be a positive number"),
    ({"dead_time_limit": -1.0}, "dead_time_limit must be a positive number"),
    ({"confidence": 1.0}, "confidence must be a number in (0.5, 1)"),
    ({"decimation": 0}, "decimation must be an integer >= 1"),
    ({"on_delay": -1.0}, "on_delay must be a number >= 0"),
    ({"enabled": "yes"}, "enabled must be true or false"),
])
def test_bad_settings_are_refused_naming_the_key(kwargs, what):
    with pytest.raises(ConfigError, match=None) as exc:
        HealthConfig(**kwargs)
    assert what in str(exc.value)


def test_a_drift_at_its_limit_is_one_alarm_not_one_per_wobble():
    from gluedose.health import HealthEstimate

    design = load_scenario("plant-scale-noisy").plant_model
    h = HealthEstimator(design, PERIOD)

    def est(rel, ci=0.005, valid=True):
        return HealthEstimate(t=0.0, gain=1 + rel, gain_ci=ci, gain_rel=rel, lag=LAG,
                              lag_ci=0.1, dead_time=3.73, dead_time_ci=0.01, fit=1.0,
                              valid=valid)

    seq = [-0.098, -0.106, -0.099, -0.101, -0.104, est(-0.2, valid=False), -0.097, -0.09]
    states = []
    for x in seq:
        e = x if not isinstance(x, float) else est(x)
        h.conditions = h._conditions(e)
        states.append(h.conditions["gain"])
    # raised at −10.6 % (beyond −10 % by 1.645σ), held at −9.7 % and through an invalid
    # estimate, cleared once confidently back inside (−9.0 %: inside by more than 1.645σ)
    assert states == [False, True, True, True, True, True, True, False]
