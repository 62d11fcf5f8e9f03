"""Tracking differentiators against exact solutions.

* fhan (Han 2009) is the exact discrete time-optimal synthesis: from rest, a step Δ is reached
  at T = 2√(Δ/r) with |v̈| = r, no overshoot, and v1 stays within the forward-Euler offset r·h·T/4
  of the continuous bang-bang profile (v1_k = h·Σ v2_j with v2 a sampled ramp).
* Eq. (7) is forward Euler of ẍ = −r²(x − yd) − 2rẋ, whose step response is the critically
  damped Δ(1 − (1 + rt)e^{−rt}); the Euler error is O(h).
* Eq. (8) by forward Euler reaches the target like the bang-bang law and then chatters at the
  sampling scale (|v2| ~ r·h, |v1 − yd| ~ r·h²), which fhan does not.
"""

import numpy as np
import pytest

from gluedose.controllers._td import td_defaults, td_trajectory
from gluedose.errors import ConfigError

DELTA, R, H = 10.0, 40.0, 1e-3
T_OPT = 2.0 * np.sqrt(DELTA / R)


def bang_bang(t):
    return np.where(
        t <= T_OPT / 2, R * t**2 / 2, np.where(t <= T_OPT, DELTA - R * (T_OPT - t) ** 2 / 2, DELTA)
    )


def step(method, n, h=H, r=R, h0=None):
    return td_trajectory(method, np.full(n, DELTA), h, r, h0)


def test_fhan_is_time_optimal_without_overshoot():
    n = int(2 * T_OPT / H)
    t = np.arange(n) * H
    v1, v2, acc = step("fhan", n)
    assert np.max(np.abs(v1 - bang_bang(t))) <= R * H * T_OPT / 4 * (1 + 1e-9)
    assert v1.max() <= DELTA + 1e-9
    assert np.max(np.abs(v2)) <= np.sqrt(DELTA * R) + 1e-9  # peak speed of the profile
    assert np.max(np.abs(acc)) <= R + 1e-9
    reached = t[np.argmax(np.abs(v1 - DELTA) < 1e-9)]
    assert reached == pytest.approx(T_OPT, abs=2 * H)
    assert np.max(np.abs(v2[t > T_OPT + 2 * H])) < 1e-9  # at rest on the target: no chattering


def test_fhan_filter_factor_smooths_the_end_without_overshoot():
    n = int(2 * T_OPT / H)
    v1, _, _ = step("fhan", n, h0=0.01)
    assert v1.max() <= DELTA + 1e-9
    assert abs(v1[-1] - DELTA) < 1e-6


@pytest.mark.parametrize("r", [5.0, 20.0])
def test_linear_td_eq7_converges_to_the_critically_damped_response(r):
    errors = []
    for h in (1e-3, 1e-4):
        n = int(3.0 / h)
        t = np.arange(n) * h
        v1, _, _ = step("linear", n, h=h, r=r)
        exact = DELTA * (1 - (1 + r * t) * np.exp(-r * t))
        errors.append(np.max(np.abs(v1 - exact)))
    assert errors[0] < 0.2 * r * H * DELTA
    assert errors[0] / errors[1] == pytest.approx(10.0, rel=0.05)  # first order in h


def test_sign_td_eq8_reaches_the_target_and_chatters_at_the_sampling_scale():
    n = int(3 * T_OPT / H)
    t = np.arange(n) * H
    v1, v2, _ = step("sign", n)
    late = t > 1.5 * T_OPT
    assert np.max(np.abs(v1[late] - DELTA)) <= 10 * R * H**2
    assert np.max(np.abs(v2[late])) <= 4 * R * H
    assert np.max(np.abs(v2[late])) >= R * H / 2  # it does chatter (fhan does not)


def test_default_td_completes_a_paper_step_in_half_a_level():
    """td_defaults: a 10-unit step in T/2 (T = level duration), here T = 2 s as paper-scale."""
    r, h0 = td_defaults(2.0, H)
    n = int(2.0 / H)
    v1, _, _ = td_trajectory("fhan", np.full(n, 10.0), H, r, h0)
    t = np.arange(n) * H
    assert np.all(np.abs(v1[t >= 1.05] - 10.0) < 1e-3)
    assert np.all(np.abs(v1[t <= 0.9] - 10.0) > 1e-3)


def test_unknown_td_method_is_rejected():
    with pytest.raises(ConfigError, match="fhan"):
        td_trajectory("bessel", np.zeros(3), H, R)
