"""Dosing side: belt weigher, ratio setpoint, preview, pump characteristic.

Hand values: m = w·v, m_dry = m/(1 + mc), Q_sp = m_dry·R/s_glue (module docstring of
gluedose.line._dosing); the delays are exact on the sample grid because L/v is a whole number of
samples in these tests.
"""

import math

import numpy as np
import pytest

from gluedose.errors import ConfigError
from gluedose.line import (
    OPERATING_HZ,
    U_MAX,
    U_MIN,
    BeltChange,
    BeltConfig,
    GlueRecipe,
    PumpCurve,
    belt_mass_flow,
    belt_signals,
    default_materials,
    dry_mass_flow,
    glue_flow_setpoint,
    mean_tracking_delay,
)
from gluedose.plants import paper_plant


def test_belt_mass_flow_is_load_times_speed():
    assert belt_mass_flow(16.0, 0.5) == 8.0  # 16 kg/m · 0.5 m/s
    assert belt_mass_flow(8.0, 0.55) == pytest.approx(4.4)


def test_dry_mass_flow_uses_moisture_on_dry_basis():
    # 8 kg/s wet at 3 % moisture (dry basis) is 8 / 1.03 kg/s of dry particles
    assert dry_mass_flow(8.0, 3.0) == pytest.approx(7.766990291, rel=1e-9)
    assert dry_mass_flow(5.0, 0.0) == 5.0


def test_glue_setpoint_formula_against_hand_value():
    recipe = GlueRecipe(
        adhesive=82.0, curing_agent=8.0, waterproof_agent=5.0, curing_buffer_agent=2.0, water=3.0
    )
    s_glue = recipe.resin_solids_fraction(default_materials())
    assert s_glue == pytest.approx(0.82 * 0.65)  # only the adhesive carries resin solids
    q = glue_flow_setpoint(dry_mass_flow(8.0, 3.0), 7.5, s_glue)
    # 7.76699 kg/s · 0.075 / 0.533 = 1.092916 kg/s of mixed glue
    assert q == pytest.approx(8.0 / 1.03 * 0.075 / 0.533, rel=1e-12)
    assert q == pytest.approx(1.092916, abs=1e-6)


def _quiet_belt(**kw):
    base = dict(
        load=16.0, speed=0.5, transport_distance=10.0, moisture_pct=3.0, load_noise_std=0.0,
        speed_noise_std=0.0, variation_pct=0.0, changes=(BeltChange(time=50.0, load=20.0,
                                                                    ramp=0.0),),
    )
    return BeltConfig(**{**base, **kw})


def test_arrival_is_the_weigher_flow_delayed_by_the_transport():
    dt = 0.1
    t = np.arange(-60.0, 200.0, dt)
    sig = belt_signals(_quiet_belt(), t, np.random.default_rng(0))
    d = round(10.0 / 0.5 / dt)  # L/v = 20 s = 200 samples
    np.testing.assert_allclose(sig.arrival_dry[d:], sig.weigher_dry[:-d], rtol=0, atol=1e-9)
    k_step = int(np.argmax(sig.arrival_dry > 16.0 * 0.5 / 1.03 + 1e-9))
    assert t[k_step] == pytest.approx(50.0 + 20.0, abs=dt / 2)
    assert sig.arrival_dry[-1] == pytest.approx(20.0 * 0.5 / 1.03)


@pytest.mark.parametrize("lead", [0.0, 3.7, 12.5, 20.0])
def test_preview_predicts_the_arrival_lead_seconds_ahead(lead):
    dt = 0.1
    t = np.arange(-60.0, 200.0, dt)
    sig = belt_signals(_quiet_belt(), t, np.random.default_rng(0))
    pred = sig.predicted_arrival_dry(lead)
    n = round(lead / dt)
    # noise-free and constant speed: the prediction at t is the true arrival at t + lead
    np.testing.assert_allclose(pred[: pred.size - n], sig.arrival_dry[n:], atol=1e-9)


def test_preview_beyond_the_transport_delay_is_cut_to_what_was_weighed():
    dt = 0.1
    t = np.arange(-60.0, 200.0, dt)
    sig = belt_signals(_quiet_belt(), t, np.random.default_rng(0))
    np.testing.assert_allclose(sig.predicted_arrival_dry(60.0), sig.weigher_dry, atol=1e-9)


def test_arrival_follows_belt_speed_changes():
    dt = 0.1
    t = np.arange(-60.0, 300.0, dt)
    cfg = _quiet_belt(changes=(BeltChange(time=100.0, speed=1.0, ramp=0.0),))
    sig = belt_signals(cfg, t, np.random.default_rng(0))
    # the belt doubles its speed: the load per metre is unchanged, the mass flow doubles at once
    k = np.searchsorted(t, 150.0)
    assert sig.arrival_dry[k] == pytest.approx(16.0 * 1.0 / 1.03)
    assert sig.transport_delay[k] == pytest.approx(10.0)


def test_linear_pump_curve_and_loop_units():
    pump = PumpCurve.linear(2.5)
    assert pump.flow_at(50.0) == pytest.approx(2.5)
    assert pump.flow_scale == pytest.approx(0.05)  # kg/s per Hz = per loop unit
    assert pump.operating_flow == pytest.approx(15.0 * 0.05)
    assert pump.to_loop_units(pump.operating_flow) == pytest.approx(0.0)
    # u ∈ [−15, 35] is the 0–50 Hz inverter range around the 15 Hz operating point
    assert pump.flow_at(OPERATING_HZ + U_MIN) == 0.0
    assert pump.flow_at(OPERATING_HZ + U_MAX) == pytest.approx(2.5)
    assert pump.flow_at(80.0) == pytest.approx(2.5)  # clipped to the inverter range


def test_measured_pump_curve_interpolates_and_scales_at_15_hz():
    pump = PumpCurve((0.0, 10.0, 30.0, 50.0), (0.0, 0.3, 1.3, 2.1))
    assert pump.flow_at(20.0) == pytest.approx(0.8)
    assert pump.flow_scale == pytest.approx(0.05)  # slope of the 10–30 Hz segment
    assert pump.operating_flow == pytest.approx(0.55)


@pytest.mark.parametrize(
    ("freq", "flow", "match"),
    [
        ((0.0, 40.0), (0.0, 2.0), "span 0 to 50"),
        ((0.0, 30.0, 20.0, 50.0), (0.0, 1.0, 1.5, 2.0), "strictly increasing"),
        ((0.0, 50.0), (1.0, 1.0), "strictly increasing"),
        ((0.0, 50.0), (0.0, math.nan), "flow\\[1\\]"),
    ],
)
def test_bad_pump_curves_are_rejected(freq, flow, match):
    with pytest.raises(ConfigError, match=match):
        PumpCurve(freq, flow)


def test_mean_tracking_delay_exceeds_the_dead_time():
    delay, settled = mean_tracking_delay("pi-simc", {}, paper_plant(), 0.1)
    assert settled
    # no loop can follow faster than its dead time; SIMC PI adds about its τc + θ on top
    assert paper_plant().dead_time < delay < 4 * paper_plant().dead_time


def test_mean_tracking_delay_flags_an_open_loop():
    _, settled = mean_tracking_delay("constant", {"value": 0.0}, paper_plant(), 0.1)
    assert not settled
