"""The twin's exact variable-interval integrator against the exact ZOH plant and analytic forms.

References: a first-order lag K/(Ts+1)·e^(−τs) driven by a step of size A at t0 has
y(t) = A·K·(1 − e^{−(t − t0 − τ)/T}) for t ≥ t0 + τ (any control text); the ZOH plant of
gluedose.plants.discretise is exact at the samples (Åström & Wittenmark §2.3).
"""

import math

import numpy as np
import pytest

from gluedose.errors import InvalidSignalError
from gluedose.plants import (
    ContinuousPlant,
    LinearModel,
    discretise,
    paper_plant,
    plant_advance,
    plant_output,
)


def drive(model, dt, inputs):
    dp = discretise(model, dt)
    p, x = dp.params, dp.initial_state()
    ticks = round(dt / 1e-6)
    theta = round(model.dead_time / 1e-6) % ticks
    cp = ContinuousPlant(model, grid=(ticks, theta, ticks - theta))
    ys = []
    for k, v in enumerate(inputs):
        ys.append((plant_output(p, x), cp.output()))
        plant_advance(p, x, v)
        cp.set_input_ticks(k * ticks, v)
        cp.advance_to_ticks((k + 1) * ticks)
    return np.array(ys)


def test_on_the_sample_grid_it_is_the_exact_zoh_plant_bit_for_bit():
    v = np.random.default_rng(3).normal(0, 5, 2000)
    ys = drive(paper_plant(), 0.01, v)
    assert np.array_equal(ys[:, 0], ys[:, 1])  # whole-sample delay: same operations


def test_fractional_delay_matches_the_modified_z_transform():
    model = LinearModel((0.01578,), (1.0, 0.276, 0.01578), dead_time=3.735)
    v = np.random.default_rng(4).normal(0, 5, 1500)
    ys = drive(model, 0.01, v)
    np.testing.assert_allclose(ys[:, 1], ys[:, 0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("t", [0.7, 1.234567, 3.0, 10.0])
def test_step_response_at_arbitrary_instants_is_analytic(t):
    gain, tau_lag, delay, size, t0 = 2.0, 1.5, 0.4, 3.0, 0.123
    cp = ContinuousPlant(LinearModel((gain,), (tau_lag, 1.0), dead_time=delay))
    cp.set_input(t0, size)
    cp.advance_to(t)
    expected = size * gain * (1 - math.exp(-(t - t0 - delay) / tau_lag)) if t > t0 + delay else 0
    assert cp.output() == pytest.approx(expected, abs=1e-12)


def test_many_small_intervals_equal_one_long_one():
    m = paper_plant()
    a, b = ContinuousPlant(m), ContinuousPlant(m)
    for p in (a, b):
        p.set_input(0.0, 1.0)
    a.advance_to(10.0)
    for k in range(1, 1001):
        b.advance_to(k * 0.01 + (0.000003 if k % 7 == 0 else 0.0))
    b.advance_to(10.0)
    assert b.output() == pytest.approx(a.output(), rel=1e-12)


def test_input_changes_must_be_in_order_and_finite():
    cp = ContinuousPlant(paper_plant())
    cp.set_input(1.0, 1.0)
    with pytest.raises(ValueError, match="time order"):
        cp.set_input(0.5, 2.0)
    with pytest.raises(InvalidSignalError):
        cp.set_input(2.0, math.nan)


@pytest.mark.parametrize("h", [1, 37, 1234, 10_001, 2_500_000])
def test_the_modal_form_equals_expm_at_any_length(h):
    """Off the grid the twin uses e^{Ah} = V e^{Λh} V⁻¹; on it expm: the same to rounding."""
    m = paper_plant()
    modal, exact = ContinuousPlant(m), ContinuousPlant(m, grid=(h,))
    for p in (modal, exact):
        p.set_input(0.0, 2.0)
        p.advance_to(4.0)  # past the dead time
        p.advance_to_ticks(p.time_ticks + h)
    np.testing.assert_allclose(modal.state, exact.state, rtol=1e-12, atol=1e-15)


def test_repeated_poles_fall_back_to_expm():
    m = LinearModel((1.0,), (1.0, 2.0, 1.0))  # (s + 1)²: not diagonalisable
    cp = ContinuousPlant(m)
    cp.set_input(0.0, 1.0)
    cp.advance_to(3.0)
    # unit step of 1/(s+1)²: 1 − e^{−t}(1 + t)
    assert cp.output() == pytest.approx(1 - math.exp(-3.0) * 4.0, abs=1e-12)
