"""The sampled plant against the analytic step response of Eq. (4).

G(s) = k·p1·p2/((s + p1)(s + p2))·e^(−τs) with the poles of s² + 0.276 s + 0.01578 (DC gain 1)
has the unit step response 1 − (p2·e^(−p1 t') − p1·e^(−p2 t'))/(p2 − p1), t' = t − τ ≥ 0
(partial fractions). A ZOH-sampled plant driven by a step matches it at every sample exactly,
so the tolerance is set by floating point only (1e-9 asked; ~4e-14 seen).
"""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gluedose.errors import ConfigError
from gluedose.plants import PAPER_DEN, PAPER_NUM, LinearModel, Plant, discretise


def analytic_step(t, tau):
    p1, p2 = sorted(-np.roots(PAPER_DEN).real)
    tp = np.maximum(t - tau, 0.0)
    y = 1.0 - (p2 * np.exp(-p1 * tp) - p1 * np.exp(-p2 * tp)) / (p2 - p1)
    return np.where(t >= tau, y, 0.0)


def sampled_step(tau, dt, n, step_at=0):
    plant = Plant(LinearModel(PAPER_NUM, PAPER_DEN, tau), dt)
    ys = []
    for k in range(n):
        ys.append(plant.output())
        plant.step(1.0 if k >= step_at else 0.0)
    return np.array(ys)


@pytest.mark.parametrize(
    ("tau", "dt"),
    [(3.73, 0.01), (0.0, 0.01), (3.735, 0.01), (0.004, 0.01), (3.73, 0.3), (1.0, 0.25)],
)
def test_step_response_is_exact_at_every_sample(tau, dt):
    n = int(60 / dt)
    t = np.arange(n) * dt
    np.testing.assert_allclose(sampled_step(tau, dt, n), analytic_step(t, tau), rtol=0, atol=1e-9)


def test_fractional_delay_split():
    d = discretise(LinearModel(PAPER_NUM, PAPER_DEN, 3.735), 0.01)
    assert d.delay_samples == 373
    assert d.delay_fraction == pytest.approx(0.005, abs=1e-12)
    whole = discretise(LinearModel(PAPER_NUM, PAPER_DEN, 3.73), 0.01)
    assert (whole.delay_samples, whole.delay_fraction) == (373, 0.0)


@given(tau=st.floats(0.0, 5.0), dt=st.sampled_from([0.01, 0.05, 0.2]))
def test_output_stays_zero_during_the_dead_time(tau, dt):
    n = int(tau / dt)
    ys = sampled_step(tau, dt, n + 1)
    assert np.all(ys[: n + 1][np.arange(n + 1) * dt <= tau] == 0.0)


def test_dc_gain_and_paper_approx_expansion():
    """Eq. (5) expansion: s³ + 0.5440965 s² + 0.0897746 s + 0.0042306 (docs/paper.md: facts)."""
    m = LinearModel(PAPER_NUM, PAPER_DEN, 3.73)
    assert m.dc_gain == pytest.approx(1.0)
    approx = m.with_first_order_delay()
    assert approx.dead_time == 0.0
    np.testing.assert_allclose(approx.companion, [0.5440965, 0.0897746, 0.0042306], atol=5e-8)
    assert approx.b == pytest.approx(0.0042306, abs=5e-8)
    taus = m.time_constants()
    assert taus == pytest.approx((12.366, 5.1248), abs=1e-3)


@pytest.mark.parametrize(
    ("num", "den", "tau"),
    [([1.0, 1.0], [1.0, 1.0], 0.0), ([1.0], [0.0], 0.0), ([1.0], [1.0, 1.0], -1.0),
     ([float("nan")], [1.0, 1.0], 0.0), ([0.0], [1.0, 1.0], 0.0)],
)
def test_bad_models_are_rejected(num, den, tau):
    with pytest.raises(ConfigError):
        LinearModel(tuple(num), tuple(den), tau)
