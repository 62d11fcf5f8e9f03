"""The pump actuator: whatever the controller asks, the applied input respects the limits."""

import math

from hypothesis import given
from hypothesis import strategies as st

from gluedose.plants import actuator_limit

finite = st.floats(-1e9, 1e9, allow_nan=False, allow_infinity=False)


@given(u=finite, prev=st.floats(-15.0, 35.0), rate=st.floats(1e-6, 1e3))
def test_applied_input_is_within_limits_and_rate(u, prev, rate):
    ua = actuator_limit(u, prev, -15.0, 35.0, rate)
    assert -15.0 <= ua <= 35.0
    # prev ± rate is rounded once: allow one ulp of prev
    assert abs(ua - prev) <= rate + math.ulp(prev) or ua in (-15.0, 35.0)


@given(u=finite, prev=finite)
def test_no_limits_means_no_change(u, prev):
    assert actuator_limit(u, prev, -math.inf, math.inf, math.inf) == u


@given(u=st.floats(-15.0, 35.0), prev=st.floats(-15.0, 35.0))
def test_feasible_command_is_applied_exactly(u, prev):
    assert actuator_limit(u, prev, -15.0, 35.0, math.inf) == u
