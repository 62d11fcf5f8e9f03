"""Bumpless manual → auto transfer of every registered kind (docs/runtime.md).

After at least 60 s of ``update(pv, sp)`` + ``track(U, manual=True)`` with the PV steady at the
setpoint, the first automatic ``update`` returns U within 1e-3 of the actuator span — for any U
in the actuator range and any operating point — and in auto ``track(u)`` changes nothing the
closed-loop results depend on (the regression tests pin those).
"""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gluedose.checks import ContractViolation, check_bumpless
from gluedose.controllers import DesignContext, controller_kinds, make_controller
from gluedose.plants import paper_plant

KINDS = sorted(controller_kinds())
U_MIN, U_MAX = -15.0, 35.0
CTX = DesignContext(model=paper_plant(), dt=0.01, u_min=U_MIN, u_max=U_MAX, time_scale=80.0)


@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=6)
@given(u=st.floats(U_MIN, U_MAX), sp=st.floats(0.0, 30.0))
def test_first_automatic_output_is_the_manual_output(kind, u, sp):
    check_bumpless(lambda: make_controller(kind, {}, CTX), u, sp, U_MAX - U_MIN, dt=CTX.dt)


def test_the_check_sees_a_bump():
    """A PI whose tracking is switched off (manual flag never raised) bumps: the check fails."""

    class NoTracking:
        def __init__(self):
            self.c = make_controller("pi-simc", {}, CTX)
            self.kind = "pi-simc"

        def update(self, y, r):
            return self.c.update(y, r)

        def track(self, u, manual=False):
            self.c.track(u)  # ignores the manual flag

    with pytest.raises(ContractViolation, match="bump"):
        check_bumpless(NoTracking, 30.0, 2.0, U_MAX - U_MIN, dt=CTX.dt)


def test_back_to_manual_and_auto_again_is_bumpless_too():
    """Auto → manual → auto twice, with the PV at the setpoint: no bump at either return."""
    for kind in ("pi-simc", "smith-pi", "adrc", "improved"):
        c = make_controller(kind, {}, CTX)
        for u_manual in (20.0, -5.0):
            for _ in range(6000):
                c.update(4.0, 4.0)
                c.track(u_manual, manual=True)
            u = c.update(4.0, 4.0)
            c.track(u)
            assert abs(u - u_manual) <= 1e-3 * (U_MAX - U_MIN), kind
            for _ in range(100):
                c.track(c.update(4.0, 4.0))


@pytest.mark.parametrize("kind", ["adrc", "smc", "paper-compound", "improved"])
def test_offset_fades_with_the_length_of_the_manual_stretch(kind):
    """One substituted sample leaves an offset that is gone within a few samples; a minute of
    manual one that fades over the model's time constant (T_b = 12.4 s for Eq. (4))."""
    for manual_samples, after_10 in ((1, (0.0, 0.01)), (6000, (0.99, 1.0))):
        c = make_controller(kind, {}, CTX)
        for _ in range(200):
            c.track(min(U_MAX, max(U_MIN, c.update(4.0, 4.0))))
        u_own = c.update(4.0, 4.0)
        for _ in range(manual_samples):
            c.track(u_own + 5.0, manual=True)
            c.update(4.0, 4.0)
        c.track(u_own + 5.0, manual=True)
        c.track(c.update(4.0, 4.0))
        first = c.signals()["bumpless_offset"]
        for _ in range(10):
            c.track(c.update(4.0, 4.0))
        ratio = c.signals()["bumpless_offset"] / first
        assert after_10[0] <= abs(ratio) <= after_10[1], (kind, manual_samples, ratio)
