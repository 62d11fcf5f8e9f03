"""The scalar engine: determinism, actuator limits, divergence handling."""

import numpy as np

from gluedose.simulation import load_scenario, simulate


def short(name="plant-scale-noise", duration=60.0):
    return load_scenario(name).override("run.duration", duration)


def test_deterministic_for_a_seed():
    a = simulate(short(), "pi-simc")
    b = simulate(short(), "pi-simc")
    for name, col in a.columns().items():
        np.testing.assert_array_equal(col, b.columns()[name], err_msg=name)


def test_seed_changes_the_noise_only():
    a = simulate(short(), "pi-simc")
    b = simulate(short().override("run.seed", 7), "pi-simc")
    np.testing.assert_array_equal(a.r_clean, b.r_clean)
    np.testing.assert_array_equal(a.d, b.d)
    assert not np.array_equal(a.r, b.r)
    assert not np.array_equal(a.y_meas - a.y, b.y_meas - b.y)


def test_applied_input_respects_limits_and_rate():
    sc = short().override("actuator.rate_max", 2.0)
    res = simulate(sc, "pid-simc")
    assert res.u_applied.min() >= -15.0
    assert res.u_applied.max() <= 35.0
    assert np.max(np.abs(np.diff(res.u_applied))) <= 2.0 * 0.01 + 1e-12
    assert np.any(np.abs(res.u - res.u_applied) > 1.0)  # the limiter was really active


def test_open_loop_constant_reaches_its_dc_gain():
    """Open loop u = 2 on Eq. (4) (DC gain 1): y → 2 (final-value theorem)."""
    res = simulate(short("plant-scale", 150.0), "constant", {"value": 2.0}, servo=True)
    assert abs(res.y[-1] - 2.0) < 1e-3
    assert np.all(res.y[: 373] == 0.0)  # nothing moves during the 3.73 s dead time


def test_divergence_stops_the_run_and_reports_the_time():
    """A P gain of 5 is far beyond the ultimate gain of Eq. (4) with its delay."""
    sc = load_scenario("plant-scale").override("actuator.u_min", -1e300)
    sc = sc.override("actuator.u_max", 1e300)
    res = simulate(sc, "pi-simc", {"kc": 20.0, "tau_i": 1e9})
    assert res.diverged_at is not None
    assert 0.0 < res.diverged_at < 400.0
    assert res.t.size < res.steps_planned
    assert np.all(np.isfinite(res.y))
