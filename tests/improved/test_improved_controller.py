"""Facts of kind ``improved`` (src/gluedose/controllers/_improved.py).

Where the reference values come from:

* LP bound of the pump limits on plant-scale, 479 (docs/paper.md: facts): the IAE that the five
  reference edges cost at least with u in [−15, 35]; an IAE below 490 means a bug.
* Targets of issue 6: plant-scale IAE <= 0.85 x the best of pi-simc, pid-simc, smith-pi, servo
  overshoot <= 1 %, TV(u) <= 3 x pi-simc's; plant-scale-noise <= 1 % of samples on a pump limit,
  IAE <= 0.9 x best, TV(u) <= 4 x pi-simc's; robustness box dead time ±30 %, gain ±20 %,
  time constants ±20 %: stable, settled, overshoot <= 10 %.
* The braking curve is checked against the exact solution e(T) = e^(AT)e(0) + ∫e^(As)ds·B·V of
  the phase-variable model (scipy.linalg.expm, Van Loan), so the tolerance is rounding only; the
  same for the rate-limited braking plans (piecewise-linear input: expm of the model augmented
  with the input and its slope), for real, complex and integrating poles.
* LP bounds of one reference edge with the pump limits and a rate limit of 5 units/s (issue 15),
  from rest, without overshoot, input held over 0.05 s: 124.85 rising (0 → 10), 128.61 falling.
* Model classes (docs/design.md, issue 12): the built-in scenarios foptd, soptd-complex and
  integrating; targets overshoot <= 2 % and a stable verdict.
"""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from gluedose.controllers import DesignContext, make_controller
from gluedose.controllers._improved_surface import (
    braking_curve,
    mode_block,
    ramp_plan_state,
    rate_limited_surface,
    unit_braking_state,
)
from gluedose.controllers._simc import half_rule
from gluedose.controllers.kinds.improved import noise_update, reduced_model, setpoint_filter
from gluedose.errors import ConfigError
from gluedose.experiments.benchmark import evaluate
from gluedose.metrics._integral import iae
from gluedose.metrics._step import reference_edges, servo_step_metrics
from gluedose.plants import LinearModel, paper_plant
from gluedose.simulation import controller_for, load_scenario, simulate

NOMINAL = {"num": [0.01578], "den": [1.0, 0.276, 0.01578], "dead_time": 3.73}
TAU1, TAU2 = 12.3667, 5.1240  # lags of Eq. (4) [s] (poles −0.0809, −0.1951)
BASELINES = ("pi-simc", "pid-simc", "smith-pi")
CTX = DesignContext(model=paper_plant(), dt=0.01, u_min=-15.0, u_max=35.0, time_scale=80.0)


def plant_around_model(sc, tau=1.0, gain=1.0, lags=(1.0, 1.0)):
    """True plant perturbed around the Eq. (4) model the controller keeps."""
    t1, t2 = TAU1 * lags[0], TAU2 * lags[1]
    return (
        sc.override("controller.model", NOMINAL)
        .override("plant.num", [gain])
        .override("plant.den", [t1 * t2, t1 + t2, 1.0])
        .override("plant.dead_time", 3.73 * tau)
    )


def level_end_errors(result):
    """|r_clean − y| at the last sample of every level."""
    ends = [*[e.index for e in reference_edges(result.r_clean)][1:], len(result.t)]
    return [abs(result.r_clean[i - 1] - result.y[i - 1]) for i in ends]


# ---- the sliding surface --------------------------------------------------------------------


MODELS = {  # (a0, a1, b) of ÿ = −a0·y − a1·ẏ + b·v
    "real": (1.0 / (TAU1 * TAU2), 1.0 / TAU1 + 1.0 / TAU2, 1.0 / (TAU1 * TAU2)),
    "complex": (0.04, 0.16, 0.04),
    "integrating": (0.0, 0.1, 0.005),
}


def _end_state(a0, a1, b, e0, pieces):
    """Exact end state of ÿ = −a0·y − a1·ẏ + b·v from e0 under piecewise-linear v.

    ``pieces`` = [(duration, v_start, slope), ...]; each piece is one expm of the model augmented
    with the input and its slope (state [e1, e2, v, dv/dt]).
    """
    x = np.array([*e0, 0.0, 0.0])
    big = np.zeros((4, 4))
    big[:2, :2] = [[0.0, 1.0], [-a0, -a1]]
    big[1, 2] = b
    big[2, 3] = 1.0
    for length, v, slope in pieces:
        x[2], x[3] = v, slope
        x = expm(big * length) @ x
    return x[:2]


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize(("v", "t_brake"), [(-20.0, 3.0), (-5.0, 8.0), (12.0, 5.0)])
def test_braking_curve_ends_at_rest_on_the_target(model, v, t_brake):
    """A state on the curve, e = V·φ(T), driven by the constant input V reaches rest at e = 0."""
    a0, a1, b = MODELS[model]
    m = mode_block(a0, a1, b)
    f1, f2, d1, d2 = unit_braking_state(m, 0, t_brake)
    e_end = _end_state(a0, a1, b, v * np.array([f1, f2]), [(t_brake, v, 0.0)])
    np.testing.assert_allclose(e_end, 0.0, atol=1e-9 * (1.0 + abs(v)))
    phi2, slope = braking_curve(m, 0, b, f1)
    assert phi2 == pytest.approx(f2, rel=1e-9)
    assert slope == pytest.approx(d2 / d1, rel=1e-9)  # the curve's slope: ratio of the rates


def _plan_pieces(v0, vb, r, par):
    """The rate-limited braking plan of :func:`ramp_plan_state` as (duration, v, slope) pieces."""
    p_sat = (v0 - vb) / r
    if par <= p_sat:
        vm = v0 - r * par
        return [(par, v0, -r), (-vm / r, vm, r)]
    return [(p_sat, v0, -r), (par - p_sat, vb, 0.0), (-vb / r, vb, r)]


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize(
    ("v0", "par"), [(20.0, 6.0), (20.0, 9.0), (-3.0, 0.5), (5.0, 3.0), (0.0, 1.5)]
)
def test_rate_limited_plan_ends_at_rest_on_the_target(model, v0, par):
    """From E(par; v0) the plan (ramp towards V−, rest on it, ramp back to 0 at rate R) ends
    exactly at rest on the target, and the returned derivatives are those of E."""
    a0, a1, b = MODELS[model]
    m = mode_block(a0, a1, b)
    vb, r = -13.5, 5.0
    e1, e2, d1, d2, s1, s2 = ramp_plan_state(m, 0, v0, vb, r, par)
    e_end = _end_state(a0, a1, b, (e1, e2), _plan_pieces(v0, vb, r, par))
    np.testing.assert_allclose(e_end, 0.0, atol=1e-9 * (1.0 + abs(e1)))
    step = 1e-6
    ep = ramp_plan_state(m, 0, v0, vb, r, par + step)
    ev = ramp_plan_state(m, 0, v0 + step, vb, r, par)
    np.testing.assert_allclose([d1, d2], np.subtract(ep[:2], (e1, e2)) / step, rtol=1e-4,
                               atol=1e-7)
    np.testing.assert_allclose([s1, s2], np.subtract(ev[:2], (e1, e2)) / step, rtol=1e-4,
                               atol=1e-7)


def test_rate_limited_surface_is_the_plan_through_the_state():
    """g(e1; v0) is E2 of the plan whose E1 is e1 (the state on the surface is brakeable)."""
    a0, a1, b = MODELS["real"]
    m = mode_block(a0, a1, b)
    for v0, e1 in ((0.0, -9.7), (20.0, -5.0), (-3.0, -1.0), (5.0, -0.2)):
        g, slope, g_v = rate_limited_surface(e1, m, 0, b, v0, -13.5, 5.0)
        assert g > 0.0
        assert slope < 0.0
        assert g_v < 0.0  # more push now: less speed allowed
        # bisection on the plan parameter reproduces g
        lo, hi = max(0.0, v0 / 5.0), 200.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ramp_plan_state(m, 0, v0, -13.5, 5.0, mid)[0] > e1 else (lo, mid)
        assert g == pytest.approx(ramp_plan_state(m, 0, v0, -13.5, 5.0, lo)[1], rel=1e-8)


def test_noise_estimate_from_second_differences_of_the_residual():
    """White noise σ = 0.1 on a slow residual: σ̂ within 5 % after 4000 samples (memory τ1)."""
    ctrl = make_controller("improved", {}, CTX)
    p, x = ctrl.spec.params.copy(), np.zeros_like(ctrl.state)
    from gluedose.controllers.kinds import improved as kind

    x[kind.X_NCOUNT] = -2.0
    rng = np.random.default_rng(1)
    for k in range(4000):
        noise_update(p, x, 0.3 * math.sin(0.05 * k * 0.01) + 0.1 * rng.standard_normal())
    assert math.sqrt(x[kind.X_NVAR]) == pytest.approx(0.1, rel=0.05)
    p[kind.P_NOISE] = 0.02  # a given noise level is used as is
    noise_update(p, x, 0.0)
    assert x[kind.X_NVAR] == pytest.approx(4e-4)


def test_setpoint_filter_passes_steps_and_filters_interference():
    assert setpoint_filter(0.0, 10.0, 0.5, 0.01) == (10.0, 10.0)
    rbar, jump = setpoint_filter(10.0, 10.2, 0.5, 0.01)
    assert jump == 0.0
    assert rbar == pytest.approx(10.002)


# ---- closed-loop facts ----------------------------------------------------------------------


def test_servo_run_does_not_overshoot_and_is_near_the_lp_bound():
    """Clean servo run of plant-scale: no overshoot > 1 %, IAE within 3 % of the LP bound 479.

    The plan keeps 3 % (braking) and 1 % (driving) of the pump range in reserve, which costs
    about 1.5 % of the bound; the rest is the linear tail of the surface and the cautious
    choice of the network while it cannot yet tell the plant (first edge).
    """
    r = simulate(load_scenario("plant-scale"), "improved", servo=True)
    steps = servo_step_metrics(r.t, r.r_clean, r.y)
    assert steps.overshoot_pct <= 1.0
    assert 479.0 <= iae(r.t, r.r_clean - r.y) <= 479.0 * 1.03
    assert max(level_end_errors(r)) <= 1e-3


@pytest.mark.parametrize(
    ("tau", "gain", "lags", "model"),
    [(1.0, 1.0, (1.0, 1.0), "constant"), (1.3, 1.2, (1.0, 1.0), "constant"),
     (1.0, 0.8, (1.2, 1.2), "constant"), (1.3, 1.2, (1.0, 1.0), "ramp")],
)
def test_zero_offset_under_a_constant_input_disturbance(tau, gain, lags, model):
    """The integrating disturbance state leaves no offset, also with the plant off its model
    (and with the ramp disturbance model)."""
    sc = (
        load_scenario("plant-scale")
        .override("reference", {"shape": "step", "high": 10.0})
        .override("disturbance", {"steps": [{"time": 60.0, "size": 5.0}]})
        .override("run.duration", 200.0)
    )
    r = simulate(plant_around_model(sc, tau, gain, lags), "improved",
                 {"disturbance_model": model})
    late = np.abs(r.r_clean - r.y)[r.t >= 160.0]
    assert late.max() < 1e-6


def test_nn_identifies_the_plant_and_beats_the_nominal_observer():
    """On a plant 30 % slower in dead time and 20 % stronger the network moves off the nominal
    unit and its choice removes the overshoot that the nominal observer alone produces."""
    sc = plant_around_model(load_scenario("plant-scale").override("run.duration", 160.0), 1.3, 1.2)
    ctrl = controller_for(sc, "improved")
    servo = simulate(sc, servo=True, controller=ctrl)
    sig = ctrl.signals()
    assert sig["switches"] >= 1
    assert sig["active_factors"] != (1.0, 1.0, 1.0)
    assert sig["active_factors"][2] > 1.0  # it found the longer dead time
    on = evaluate(sc, "improved")
    off = evaluate(sc, "improved", {"nn": False})
    assert on.metrics["overshoot_pct"] <= 1.0 < 20.0 < off.metrics["overshoot_pct"]
    assert on.metrics["iae"] < 0.8 * off.metrics["iae"]
    assert servo.y.max() <= 10.1


CORNERS = [(t, g, c) for t in (0.7, 1.3) for g in (0.8, 1.2) for c in (0.8, 1.2)]


@pytest.mark.parametrize(("tau", "gain", "lag"), CORNERS)
def test_robustness_corners_are_stable_settled_and_overshoot_at_most_10_percent(tau, gain, lag):
    sc = load_scenario("plant-scale").override("run.duration", 160.0)
    run = evaluate(plant_around_model(sc, tau, gain, (lag, lag)), "improved")
    assert run.metrics["verdict"] == "stable"
    assert run.metrics["overshoot_pct"] <= 10.0
    assert max(level_end_errors(run.servo)) <= 0.025 * 10.0


@pytest.fixture(scope="module")
def plant_scale_runs():
    sc = load_scenario("plant-scale")
    return {k: evaluate(sc, k).metrics for k in ("improved", *BASELINES)}


def test_plant_scale_beats_the_best_baseline_by_15_percent(plant_scale_runs):
    m = plant_scale_runs["improved"]
    best = min(plant_scale_runs[k]["iae"] for k in BASELINES)
    assert 490.0 < m["iae"] <= 0.85 * best
    assert m["overshoot_pct"] <= 1.0
    assert m["tv_u"] <= 3.0 * plant_scale_runs["pi-simc"]["tv_u"]
    assert m["verdict"] == "stable"


def test_plant_scale_noise_targets():
    sc = load_scenario("plant-scale-noise")
    runs = {k: evaluate(sc, k).metrics for k in ("improved", *BASELINES)}
    m = runs["improved"]
    assert m["saturation_fraction"] <= 0.01
    assert m["iae"] <= 0.9 * min(runs[k]["iae"] for k in BASELINES)
    assert m["tv_u"] <= 4.0 * runs["pi-simc"]["tv_u"]


# ---- the shell ------------------------------------------------------------------------------


def test_bumpless_start_from_a_tracked_manual_output():
    ctrl = make_controller("improved", {}, CTX)
    ctrl.track(4.0)
    assert ctrl.update(4.0, 4.0) == pytest.approx(4.0, abs=1e-9)


def test_output_stays_inside_the_clip_limits():
    ctrl = make_controller("improved", {}, CTX)
    out = [ctrl.update(0.0, 10.0) for _ in range(100)]
    out += [ctrl.update(20.0, 0.0) for _ in range(100)]
    lo, hi = ctrl.parameters["output_limits"]
    assert (lo, hi) == pytest.approx((-14.5, 34.5))
    assert lo <= min(out)
    assert max(out) <= hi


def test_signals_decode_a_state_snapshot():
    ctrl = make_controller("improved", {}, CTX)
    for _ in range(5):
        ctrl.track(ctrl.update(0.0, 10.0))
    sig = ctrl.signals()
    assert sig["r_bar"] == 10.0
    assert sig["transition"] is True
    assert len(sig["scores"]) == len(ctrl.parameters["nn_units"]) == 75
    assert math.isfinite(sig["y_pred"])
    assert math.isfinite(sig["sigma"])
    assert sig["law"] == "ideal"
    assert sig["noise_std"] >= 0.0


def test_higher_orders_are_reduced_by_the_half_rule():
    """[S03] half rule: 2/((3s+1)(2s+1)(s+1))·e^(−s) → lags 3 and 2.5, dead time 1.5 (as SIMC's
    own rule); a triple pole (np.roots spreads it into a complex triple) is still real; an
    integrator is kept and the rest reduced to one lag."""
    model = LinearModel((2.0,), (6.0, 11.0, 6.0, 1.0), 1.0)
    reduced, cls = reduced_model(model)
    k, (t1, t2), theta = half_rule(model, 2)
    np.testing.assert_allclose(reduced.den, (t1 * t2, t1 + t2, 1.0), rtol=1e-9)
    assert (reduced.num[0], reduced.dead_time) == pytest.approx((k, theta), rel=1e-9)
    assert cls == "second order + dead time, real poles"
    triple, cls = reduced_model(LinearModel((1.0,), (1.0, 3.0, 3.0, 1.0), 0.5))
    np.testing.assert_allclose(triple.den, (1.5, 2.5, 1.0), rtol=1e-4)
    assert triple.dead_time == pytest.approx(1.0, rel=1e-4)
    integ, cls = reduced_model(LinearModel((1.0,), (6.0, 5.0, 1.0, 0.0), 1.0))
    np.testing.assert_allclose(integ.den, (4.0, 1.0, 0.0), rtol=1e-9)
    assert (integ.num[0], integ.dead_time) == pytest.approx((1.0, 2.0), rel=1e-9)
    assert cls == "integrating + dead time"


@pytest.mark.parametrize(
    ("num", "den", "words"),
    [
        ((1.0, 1.0), (10.0, 7.0, 1.0), "without zeros"),
        ((1.0,), (10.0, -1.0), "unstable"),
        ((1.0,), (1.0, 0.0, 0.0), "poles at 0"),
        ((1.0,), (1.0, 1.0, 1.0, 1.0), "complex poles"),
        ((1.0,), (1.0, 0.0, 1.0), "undamped"),
    ],
)
def test_models_it_cannot_use_are_refused_in_one_line_naming_the_class(num, den, words):
    ctx = DesignContext(model=LinearModel(num, den, 2.0), dt=0.01, u_min=-15.0, u_max=35.0)
    with pytest.raises(ConfigError, match=words) as err:
        make_controller("improved", {}, ctx)
    assert "\n" not in str(err.value)
    assert "np." not in str(err.value)
    with pytest.raises(ConfigError, match="clip_margin"):
        make_controller("improved", {"clip_margin": 0.1}, CTX)


# ---- issue 15: the real pump ----------------------------------------------------------------


def test_rate_limited_pump_servo_near_its_lp_bound_without_overshoot():
    """plant-scale with a 5 units/s ramp (plant-scale-vfd), first 160 s: no overshoot, and the
    edges after the first within 5 % of their LP bounds (124.85 rising, 128.61 falling); the
    controller's own command never asks for more than the rate limit on the surface."""
    sc = load_scenario("plant-scale-vfd").override("run.duration", 240.0)
    r = simulate(sc, "improved", servo=True)
    steps = servo_step_metrics(r.t, r.r_clean, r.y)
    assert steps.overshoot_pct <= 1.0
    e = np.abs(r.r_clean - r.y) * sc.run.dt
    falling, rising = e[8000:16000].sum(), e[16000:24000].sum()
    assert 128.61 * 0.99 <= falling <= 128.61 * 1.05
    assert 124.85 * 0.99 <= rising <= 124.85 * 1.05
    assert max(level_end_errors(r)) <= 1e-3


@pytest.mark.parametrize("rate", [None, 5.0])
def test_noisy_flowmeter_costs_the_network_almost_nothing(rate):
    """plant-scale-noisy (σ = 0.1), nominal plant, with and without a 5 units/s ramp: stable, no
    overshoot, σ̂ ≈ 0.1, and the network within 3 % of the nominal unit alone, 5 % behind the
    ramp, where the first edge's cautious choice (the plant not yet known) costs more (issue 15:
    34 % above it with the noise-blind consistency test, 700.3 against 524.4)."""
    sc = load_scenario("plant-scale-noisy").override("run.duration", 160.0)
    sc = sc.override("disturbance.steps", [{"time": 120.0, "size": 5.0}])
    if rate is not None:
        sc = sc.override("actuator.rate_max", rate)
    ctrl = controller_for(sc, "improved")
    run = evaluate(sc, "improved")
    nominal = evaluate(sc, "improved", {"nn": False})
    simulate(sc, controller=ctrl)
    assert run.metrics["verdict"] == "stable"
    assert run.metrics["overshoot_pct"] <= 1.0
    assert run.metrics["iae"] <= (1.03 if rate is None else 1.05) * nominal.metrics["iae"]
    assert ctrl.signals()["noise_std"] == pytest.approx(0.1, rel=0.1)
    assert ctrl.parameters["rate_max"] == rate


# ---- issue 12: every model class --------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "cls"),
    [
        ("foptd", "first order + dead time"),
        ("soptd-complex", "second order + dead time, complex poles"),
        ("integrating", "integrating + dead time"),
    ],
)
def test_every_model_class_is_served_without_overshoot(name, cls):
    """The first two levels of each class scenario: stable, overshoot <= 2 %, levels end on the
    setpoint (the servo run), and the parameters name the class."""
    sc = load_scenario(name)
    level = sc.reference.period / 2.0
    sc = sc.override("run.duration", 2.0 * level).override(
        "disturbance.steps", [{"time": 1.5 * level, "size": 5.0}]
    )
    run = evaluate(sc, "improved")
    assert run.metrics["verdict"] == "stable"
    assert run.metrics["overshoot_pct"] <= 2.0
    assert max(level_end_errors(run.servo)) <= 0.01 * sc.reference.high
    assert run.result.parameters["model_class"] == cls


def test_bumpless_start_of_an_integrating_model():
    """The integrating unit starts at rest with d̂ = −u0 (no steady state under a held input)."""
    ctx = DesignContext(model=LinearModel((0.05,), (10.0, 1.0, 0.0), 3.0), dt=0.01,
                        u_min=-15.0, u_max=35.0)
    ctrl = make_controller("improved", {}, ctx)
    ctrl.track(4.0)
    assert ctrl.update(3.0, 3.0) == pytest.approx(4.0, abs=1e-9)
    ctrl.track(4.0)
    assert ctrl.update(3.0, 3.0) == pytest.approx(4.0, abs=1e-6)


@pytest.mark.parametrize("name", ["plant-scale-vfd", "foptd", "integrating"])
def test_batch_engine_gives_the_scalar_numbers_on_the_new_laws(name):
    """Rate-limited surface (with flowmeter noise), first-order and integrating laws: the batch
    engine runs the same compiled kernel, bit for bit (docs/design.md (architecture))."""
    from gluedose.simulation._batch import BatchCase, simulate_batch

    sc = load_scenario(name).override("run.duration", 40.0).override("measurement.noise_std",
                                                                       0.05)
    if name != "plant-scale-vfd":
        sc = sc.override("actuator.rate_max", 5.0) if name == "integrating" else sc
    cases = [BatchCase(sc.override("run.seed", i), "improved", {}) for i in range(2)]
    for case, b in zip(cases, simulate_batch(cases, chunk_size=2, workers=1), strict=True):
        a = simulate(case.scenario, "improved")
        for col, values in a.columns().items():
            np.testing.assert_array_equal(b.columns()[col], values, err_msg=col)
