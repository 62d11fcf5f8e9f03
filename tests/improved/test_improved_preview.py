"""Facts of kind ``improved`` with a setpoint preview (issue 14; module docstring, item 8).

Where the reference values come from:

* Gaussian smoothing of a parabola r(t) = c0 + c1·t + c2·t²/2 gives r(t) + c2·σ²/2, and its
  first and second derivatives are the parabola's, c1 + c2·t and c2 (the smoother's discrete
  normalisations make the derivatives exact; the value's second moment is that of a normal
  truncated at ±4σ, σ²·(1 − 1.07e−3)).
* Model inverse with the dead time: on the controller's own model the output of the loop is
  the smoothed setpoint (scipy's ``gaussian_filter1d`` with the same σ and ±4σ window), up to
  the zero-order hold (O(h²)) — a bound of 1e−3 on a 2-unit sine; without the preview the same
  loop is more than 1 unit off (one tracking delay late).
* The plan keeps the exponentially forgotten mean of the forecasts of each instant,
  P ← P + β·(f − P), β = 1 − e^(−h/T_p), the first forecast taken as it is.
* plant-scale IAE 527.7912081854505 and plant-scale-noise 528.250140161659: the no-preview
  path measured before the preview was added (tests/regression/test_closed_loop_pins.py).
"""

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from gluedose.controllers import DesignContext, accepts_preview, make_controller
from gluedose.controllers.kinds.improved import (
    Q_HIST,
    Q_HIST_N,
    X_HIST_HEAD,
    X_PLAN_FILLED,
    preview_target,
)
from gluedose.errors import ConfigError
from gluedose.metrics._integral import iae
from gluedose.plants import LinearModel, Plant, paper_plant
from gluedose.simulation import load_scenario, simulate

DT = 0.1
CTX = DesignContext(model=paper_plant(), dt=DT, u_min=-15.0, u_max=35.0, time_scale=80.0)
MODELS = {
    "second order, real poles (Eq. 4)": paper_plant(),
    "first order": LinearModel((1.0,), (10.0, 1.0), 3.0),
    "integrating": LinearModel((0.1,), (5.0, 1.0, 0.0), 3.0),
    "second order, complex poles": LinearModel((0.04,), (1.0, 0.16, 0.04), 3.0),
}


def setpoint(t):
    return 3.0 + 2.0 * np.sin(2.0 * np.pi * t / 60.0) + 0.02 * t


def run_loop(model, *, preview=True, rate=None, duration=200.0):
    """The loop on its own model with a previewed setpoint; returns (t, y, r, controller)."""
    ctx = DesignContext(model=model, dt=DT, u_min=-15.0, u_max=35.0, time_scale=80.0,
                        rate_max=rate)
    ctrl = make_controller("improved", {}, ctx)
    plant = Plant(model, DT)
    n = round(duration / DT)
    t = np.arange(n + 300) * DT
    r = setpoint(t)
    y = plant.output()
    ys = np.empty(n)
    ua = 0.0
    for k in range(n):
        if preview:
            ctrl.preview(r[k + 1 : k + 201])
        u = ctrl.update(y, r[k])
        lo, hi = -15.0, 35.0
        if rate is not None and k:
            lo, hi = max(lo, ua - rate * DT), min(hi, ua + rate * DT)
        ua = min(max(u, lo), hi)
        ctrl.track(ua)
        ys[k] = y
        y = plant.step(ua)
    return t[:n], ys, r, ctrl


@pytest.mark.parametrize(("name", "rate", "bound"), [
    *[(name, None, 1e-3) for name in MODELS],
    ("second order, real poles (Eq. 4)", 5.0, 1e-3),
    ("first order", 5.0, 5e-3),
])
def test_previewed_output_is_the_smoothed_setpoint_on_every_model_class(name, rate, bound):
    t, y, r, ctrl = run_loop(MODELS[name], rate=rate)
    sigma = ctrl.parameters["preview_smoothing"]
    smoothed = gaussian_filter1d(r, sigma / DT, truncate=4.0)[: t.size]
    after = t >= 100.0
    assert np.max(np.abs(y - smoothed)[after]) < bound
    assert ctrl.signals()["previewed"]


def test_without_the_preview_the_same_loop_is_one_tracking_delay_late():
    t, y, r, _ = run_loop(MODELS["second order, real poles (Eq. 4)"], preview=False)
    assert np.max(np.abs(y - r[: t.size])[t >= 100.0]) > 1.0


def test_smoother_reproduces_a_parabola_and_its_derivatives():
    c0, c1, c2 = 2.0, 0.3, -0.04
    ctrl = make_controller("improved", {}, CTX)
    spec = ctrl.spec
    for k in range(80):  # fills the plan's past
        t = k * DT
        ahead = t + DT * np.arange(1, 201)
        ctrl.preview(c0 + c1 * ahead + 0.5 * c2 * ahead**2)
        ctrl.update(0.0, c0 + c1 * t + 0.5 * c2 * t**2)
    sigma = ctrl.parameters["preview_smoothing"]
    now = 79 * DT
    for tc in (2.66, 3.78, 4.9):  # the shortest, nominal and longest dead time + h/2
        yd, vd, ad = preview_target(spec.params, spec.offsets, np.array(ctrl.state), tc)
        s = now + tc
        exact = c0 + c1 * s + 0.5 * c2 * s**2
        assert yd == pytest.approx(exact + 0.5 * c2 * sigma**2 * (1.0 - 1.07e-3), abs=1e-5)
        assert vd == pytest.approx(c1 + c2 * s, rel=1e-9)
        assert ad == pytest.approx(c2, rel=1e-9)


def test_plan_keeps_the_forgotten_mean_of_the_forecasts_of_each_instant():
    """A forecast level jittering ±δ from sample to sample (the encoder speed on the line)."""
    ctrl = make_controller("improved", {}, CTX)
    beta = -math.expm1(-DT / ctrl.parameters["preview_memory"])
    delta, n = 0.1, 200
    for k in range(n):
        level = 5.0 + (delta if k % 2 else -delta)
        ctrl.preview(np.full(200, level))
        ctrl.update(0.0, level)
    x = np.array(ctrl.state)
    q = ctrl.spec.offsets
    ring, size, head = int(q[Q_HIST]), int(q[Q_HIST_N]), int(x[X_HIST_HEAD])
    capacity = ctrl.spec.preview[1]
    assert int(x[X_PLAN_FILLED]) == capacity
    for i in (1, 40, capacity):
        # instant k_last + i was first forecast at sample k_last + i − capacity
        first = n - 1 + i - capacity
        p = 5.0 + (delta if first % 2 else -delta)
        for k in range(first + 1, n):
            p += beta * (5.0 + (delta if k % 2 else -delta) - p)
        assert x[ring + (head + i) % size] == pytest.approx(p, abs=1e-12)
    # seen many times, the instant's plan swings by δ·β/(2 − β) only
    assert abs(x[ring + (head + 1) % size] - 5.0) < 1.01 * delta * beta / (2.0 - beta)


def test_an_empty_preview_changes_nothing_and_a_preview_lasts_one_sample():
    rng = np.random.default_rng(3)
    plain = make_controller("improved", {}, CTX)
    emptied = make_controller("improved", {}, CTX)
    assert accepts_preview(emptied)
    r = np.repeat(rng.uniform(0.0, 20.0, 8), 150) + 0.1 * rng.standard_normal(1200)
    y = np.cumsum(0.02 * rng.standard_normal(1200))
    for yk, rk in zip(y, r, strict=True):
        emptied.preview([])
        assert emptied.update(yk, rk) == plain.update(yk, rk)  # bit for bit
    emptied.preview(np.full(200, 12.0))
    emptied.update(y[-1], r[-1])
    assert emptied.signals()["previewed"]
    emptied.update(y[-1], r[-1])
    assert not emptied.signals()["previewed"]


@pytest.mark.parametrize(("scenario", "value"), [
    ("plant-scale", 527.7912081854505),
    ("plant-scale-noise", 528.250140161659),
])
def test_without_a_preview_plant_scale_is_what_it_was(scenario, value):
    res = simulate(load_scenario(scenario), "improved")
    assert iae(res.t, res.r_clean - res.y) == pytest.approx(value, rel=1e-12)


def test_preview_parameters_follow_their_rules_and_are_checked():
    p = make_controller("improved", {}, CTX).parameters
    omega = p["bandwidth"]
    assert p["preview_smoothing"] == pytest.approx(1.0 / omega)
    assert p["preview_memory"] == pytest.approx(0.5 / omega)
    assert p["preview_observer_bandwidth"] == pytest.approx(0.5 * omega)
    with pytest.raises(ConfigError, match="preview_memory"):
        make_controller("improved", {"preview_memory": -1.0}, CTX)
    with pytest.raises(ConfigError, match="preview_smoothing"):
        make_controller("improved", {"preview_smoothing": 0.0}, CTX)
