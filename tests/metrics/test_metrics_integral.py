"""Integral criteria, total variation and saturation share.

Reference values are exact sums, not approximations of integrals. Sampling e(t) = e^(−t/τ) at
t_k = k·dt gives e_k = q^k with q = e^(−dt/τ), and the rectangle-rule sums are geometric series:

    IAE  = Σ q^k dt           = dt (1 − q^N)/(1 − q)    → dt/(1 − e^(−dt/τ))  for N → ∞
    ISE  = Σ q^(2k) dt        = dt (1 − q^(2N))/(1 − q²)
    ITAE = Σ k dt q^k dt      = dt² q (1 − (N+1) q^N + N q^(N+1))/(1 − q)²

With N·dt = 40τ the tail q^N = e^(−40) ≈ 4e−18 is below float resolution, so the infinite-series
values are exact to rounding.
"""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gluedose.errors import ConfigError, InvalidSignalError
from gluedose.metrics import iae, ise, itae, saturation_fraction, total_variation

DT = 0.01


def decaying_error(tau: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(round(40 * tau / DT)) * DT
    return t, np.exp(-t / tau)


@pytest.mark.parametrize("tau", [0.5, 1.0, 3.73])
def test_iae_of_decaying_exponential_is_the_geometric_sum(tau):
    t, e = decaying_error(tau)
    q = math.exp(-DT / tau)
    assert iae(t, e) == pytest.approx(DT / (1 - q), rel=1e-12)
    assert iae(t, e) == pytest.approx(tau, abs=DT)  # the continuous integral, to O(dt)


@pytest.mark.parametrize("tau", [0.5, 1.0, 3.73])
def test_ise_of_decaying_exponential_is_the_geometric_sum(tau):
    t, e = decaying_error(tau)
    q = math.exp(-DT / tau)
    assert ise(t, e) == pytest.approx(DT / (1 - q * q), rel=1e-12)
    assert ise(t, e) == pytest.approx(tau / 2, abs=DT)


@pytest.mark.parametrize("tau", [0.5, 1.0, 3.73])
def test_itae_of_decaying_exponential_is_the_weighted_geometric_sum(tau):
    t, e = decaying_error(tau)
    q, n = math.exp(-DT / tau), t.size
    exact = DT**2 * q * (1 - (n + 1) * q**n + n * q ** (n + 1)) / (1 - q) ** 2
    assert itae(t, e) == pytest.approx(exact, rel=1e-12)
    assert itae(t, e) == pytest.approx(tau**2, rel=DT / tau)


def test_integrals_of_a_hand_computed_sequence():
    t, e = [0.0, 0.5, 1.0, 1.5], [2.0, -1.0, 0.0, 3.0]
    assert iae(t, e) == 0.5 * 6.0
    assert ise(t, e) == 0.5 * 14.0
    assert itae(t, e) == 0.5 * (0.0 + 0.5 + 0.0 + 4.5)


def test_total_variation_of_a_known_sequence():
    assert total_variation([0.0, 3.0, 1.0, 1.0, 4.0, -2.0]) == 3 + 2 + 0 + 3 + 6
    assert total_variation([7.0]) == 0.0


def test_saturation_fraction_counts_samples_on_either_limit():
    # −15 and 35 are the plant-scale pump limits;
    # 35 + 1e-12 is a clip with rounding, 35 − 1e-6 is not on the limit
    u = [-15.0, -15.0, 0.0, 35.0, 35.0 + 1e-12, 35.0 - 1e-6, 10.0, 34.0]
    assert saturation_fraction(u, -15.0, 35.0) == 4 / 8


def test_saturation_fraction_ignores_infinite_limits():
    u = [-1e9, 0.0, 5.0, 5.0]
    assert saturation_fraction(u, -math.inf, math.inf) == 0.0
    assert saturation_fraction(u, -math.inf, 5.0) == 0.5


@pytest.mark.parametrize(("u_min", "u_max"), [(1.0, 1.0), (2.0, 1.0), (math.nan, 1.0)])
def test_saturation_fraction_rejects_bad_limits(u_min, u_max):
    with pytest.raises(ConfigError):
        saturation_fraction([0.0], u_min, u_max)


@pytest.mark.parametrize(
    ("t", "e"),
    [
        ([0.0, 1.0, 2.0], [0.0, math.nan, 1.0]),  # NaN in the signal
        ([0.0, 1.0, 2.0], [0.0, math.inf, 1.0]),  # Inf in the signal
        ([0.0, 1.0, 1.0], [0.0, 0.0, 0.0]),  # repeated time
        ([1.0, 0.0, -1.0], [0.0, 0.0, 0.0]),  # decreasing time
        ([0.0, 1.0, 3.0], [0.0, 0.0, 0.0]),  # non-uniform time (a dropped sample)
        ([0.0, math.nan, 2.0], [0.0, 0.0, 0.0]),  # NaN in time
        ([0.0], [0.0]),  # one sample defines no dt
        ([0.0, 1.0, 2.0], [0.0, 0.0]),  # length mismatch
        ([0.0, 1.0], [[0.0, 0.0], [0.0, 0.0]]),  # not 1-D
    ],
)
@pytest.mark.parametrize("criterion", [iae, ise, itae])
def test_malformed_series_raise_invalid_signal(criterion, t, e):
    with pytest.raises(InvalidSignalError):
        criterion(t, e)


def test_non_finite_input_raises_in_effort_measures():
    with pytest.raises(InvalidSignalError):
        total_variation([0.0, math.nan])
    with pytest.raises(InvalidSignalError):
        saturation_fraction([], -1.0, 1.0)


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
series = st.lists(finite, min_size=2, max_size=50)


@given(e=series, c=st.floats(-1e3, 1e3, allow_nan=False))
def test_iae_is_nonnegative_and_scales_with_the_error(e, c):
    t = np.arange(len(e)) * DT
    scaled = c * np.asarray(e)
    assert iae(t, e) >= 0.0
    assert iae(t, scaled) == pytest.approx(abs(c) * iae(t, e), rel=1e-12, abs=1e-300)
    assert ise(t, scaled) == pytest.approx(c * c * ise(t, e), rel=1e-12, abs=1e-300)


@given(u=st.lists(finite, min_size=1, max_size=50))
def test_total_variation_bounds_the_net_change(u):
    assert total_variation(u) >= abs(u[-1] - u[0]) * (1 - 1e-12)


@given(u=st.lists(finite, min_size=1, max_size=50))
def test_saturation_fraction_of_clipped_input_counts_the_clipped_samples(u):
    raw = np.asarray(u)
    clipped = np.clip(raw, -15.0, 35.0)
    on_limit = np.count_nonzero((raw <= -15.0) | (raw >= 35.0))
    assert saturation_fraction(clipped, -15.0, 35.0) == on_limit / raw.size
