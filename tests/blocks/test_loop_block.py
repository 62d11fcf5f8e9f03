"""The loop block, every case without any network (docs/runtime.md: modes, reactions, bits).

A recording controller stands in where the test is about *which* call the block makes; the
real kinds where it is about what the loop does.
"""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gluedose.errors import ConfigError
from gluedose.runtime import (
    Actuator,
    Commands,
    LoopBlock,
    LoopConfig,
    LoopStep,
    Reading,
    Status,
    bit_names,
)
from gluedose.runtime._core import runtime_controller
from gluedose.simulation import load_scenario

T = 0.1


class Recorder:
    """A controller that returns ``gain·(r − y)`` and records every call."""

    kind = "recorder"
    parameters: dict = {}  # noqa: RUF012

    def __init__(self, gain=1.0):
        self.gain = gain
        self.updates = []
        self.tracks = []

    def update(self, measurement, setpoint):
        assert math.isfinite(measurement)
        assert math.isfinite(setpoint)
        self.updates.append((measurement, setpoint))
        return self.gain * (setpoint - measurement)

    def track(self, u_applied, manual=False):
        self.tracks.append((u_applied, manual))

    def reset(self):
        self.updates.clear()
        self.tracks.clear()


def block(ctrl=None, u_min=-10.0, u_max=10.0, rate=None, **cfg):
    ctrl = ctrl or Recorder()
    act = Actuator(u_min, u_max, rate, T)
    cfg.setdefault("recover_samples", 3)
    return LoopBlock(LoopConfig(period=T, **cfg), LoopStep(ctrl, act, 0.0)), ctrl


def good(v):
    return Reading(v, True)


def test_auto_passes_the_controller_output_through_the_actuator():
    b, c = block()
    out = b.step(good(1.0), 3.0)
    assert (out.cv, out.cv_applied, out.mode, out.status) == (2.0, 2.0, "auto", 0)
    assert c.updates == [(1.0, 3.0)]
    assert c.tracks == [(2.0, False)]
    out = b.step(good(0.0), 30.0)  # clipped to u_max
    assert (out.cv, out.cv_applied) == (30.0, 10.0)


@pytest.mark.parametrize(
    ("reading", "bit"),
    [(Reading(None, False, "timeout"), Status.IO_READ), (good(math.nan), Status.PV_NAN),
     (good(math.inf), Status.PV_NAN), (good(500.0), Status.PV_LIMIT)],
)
def test_a_bad_pv_never_reaches_the_controller_and_holds_the_output(reading, bit):
    b, c = block(pv_min=-100.0, pv_max=100.0)
    b.step(good(1.0), 5.0)
    n_updates, held = len(c.updates), b.loop_step.u_applied
    out = b.step(reading, 5.0)
    assert out.status == bit
    assert out.mode == "substitute"
    assert out.pv is None
    assert len(c.updates) == n_updates  # controller held: no call at all
    assert out.cv_applied == held
    assert [e.kind for e in out.events] == ["mode"]
    out = b.finish(out, True)
    assert [e.kind for e in out.events] == ["mode", "fault", "alarm"]
    assert out.events[1].text == bit_names(bit)[0]
    assert out.events[2].text.startswith(f"{bit_names(bit)[0]} unack high: ")


def test_pv_raw_keeps_what_was_read_and_pv_is_none_when_invalid():
    b, _ = block(pv_max=100.0)
    out = b.step(good(250.0), 0.0)
    assert (out.pv, out.pv_raw) == (None, 250.0)
    out = b.step(good(2.5), 0.0)
    assert (out.pv, out.pv_raw) == (2.5, 2.5)


def test_spike_is_a_rate_beyond_pv_rate_max_from_the_last_good_pv():
    b, _ = block(pv_rate_max=10.0)  # 1.0 per sample
    assert b.step(good(0.0), 0.0).status == 0
    assert b.step(good(0.9), 0.0).status == 0
    out = b.step(good(5.0), 0.0)
    assert out.status == Status.PV_SPIKE
    assert out.mode == "substitute"
    # two samples after the last good one, 2.0 is allowed again
    assert b.step(good(2.8), 0.0).status == 0


def test_frozen_needs_an_unchanged_pv_while_the_output_moves():
    b, _ = block(frozen_samples=4, u_min=-100.0, u_max=100.0)
    statuses = [b.step(good(1.0), 10.0 + k).status for k in range(8)]  # output moves
    assert statuses[:4] == [0, 0, 0, 0]
    assert all(s == Status.PV_FROZEN for s in statuses[4:])
    assert b.mode == "substitute"
    assert b.step(good(1.5), 10.0).status == 0  # the PV changed: cleared


def test_an_unchanged_pv_with_a_steady_output_is_not_frozen():
    b, _ = block(frozen_samples=3)
    statuses = [b.step(good(1.0), 1.0).status for _ in range(10)]  # e = 0: output steady
    assert statuses == [0] * 10


@pytest.mark.parametrize(
    ("reaction", "expected"), [("hold", 4.0), ("substitute", -2.0), ("safe", 1.5)]
)
def test_fault_reactions_choose_the_output(reaction, expected):
    b, _ = block(fault_reaction=reaction, u_substitute=-2.0, u_safe=1.5)
    b.step(good(0.0), 4.0)  # applied 4.0
    out = b.step(good(math.nan), 4.0)
    assert out.mode == "substitute"
    assert out.cv_applied == expected


def test_fault_reaction_manual_goes_to_manual_at_the_last_output_and_stays():
    b, _ = block(fault_reaction="manual")
    b.step(good(0.0), 4.0)
    out = b.step(good(math.nan), 4.0)
    assert (out.mode, out.cv_applied, b.manual_value) == ("manual", 4.0, 4.0)
    for _ in range(10):
        out = b.step(good(0.0), 8.0)
    assert (out.mode, out.cv_applied) == ("manual", 4.0)


def test_recovery_after_recover_samples_good_samples():
    b, c = block(recover_samples=3, resume_samples=0)
    b.step(good(0.0), 4.0)
    b.step(good(math.nan), 4.0)
    modes = [b.step(good(0.5), 4.0).mode for _ in range(5)]
    assert modes == ["substitute", "substitute", "substitute", "auto", "auto"]
    # recovering samples keep the controller following the plant (manual=True)
    assert c.tracks[-5:-2] == [(4.0, True), (4.0, True), (4.0, True)]
    assert c.tracks[-2][1] is False


def test_a_short_fault_with_reaction_hold_pauses_the_controller():
    """A lost read: the controller is not called at all and resumes from its own output."""
    b, c = block(recover_samples=1, resume_samples=2)
    b.step(good(0.0), 4.0)
    n_updates, n_tracks = len(c.updates), len(c.tracks)
    outs = [b.step(r, 4.0) for r in (Reading(None, False), Reading(None, False), good(0.5),
                                     good(0.5))]
    assert [o.mode for o in outs] == ["substitute", "substitute", "substitute", "auto"]
    assert [o.cv_applied for o in outs[:3]] == [4.0, 4.0, 4.0]
    assert len(c.updates) == n_updates + 1  # only the automatic sample
    assert c.tracks[n_tracks:] == [(3.5, False)]  # never told manual: nothing to fade


def test_a_fault_longer_than_resume_samples_is_tracked():
    b, c = block(recover_samples=1, resume_samples=2)
    b.step(good(0.0), 4.0)
    for _ in range(3):
        b.step(Reading(None, False), 4.0)
    b.step(good(0.5), 4.0)
    assert c.tracks[-1] == (4.0, True)  # the recovery sample tracks the held output


def test_latched_recovery_waits_for_an_acknowledgement():
    b, _ = block(recover_samples=2, recovery="latched")
    b.step(good(0.0), 4.0)
    b.step(good(math.nan), 4.0)
    assert b.latched & Status.PV_NAN == 0  # latched only after finish()
    modes = [b.step(good(0.5), 4.0).mode for _ in range(5)]
    assert set(modes) == {"substitute"}
    out = b.step(good(0.5), 4.0, Commands(ack=True))
    assert out.mode == "auto"
    assert [e.kind for e in out.events] == ["ack", "mode"]


def test_nan_setpoint_keeps_the_last_valid_one_and_flags_it():
    b, c = block()
    b.step(good(0.0), 3.0)
    out = b.step(good(0.0), math.nan)
    assert out.status == Status.SP_INVALID
    assert out.sp == 3.0
    assert c.updates[-1] == (0.0, 3.0)


def test_setpoint_outside_limits_is_clamped_and_flagged():
    b, _ = block(sp_min=0.0, sp_max=5.0)
    out = b.step(good(0.0), 9.0)
    assert out.status == Status.SP_INVALID
    assert out.sp == 5.0
    assert b.step(good(0.0), 4.0).status == 0


def test_setpoint_ramp_limits_the_rate():
    b, _ = block(sp_rate_max=2.0)  # 0.2 per sample
    sps = [b.step(good(0.0), v).sp for v in (0.0, 1.0, 1.0, 1.0, -1.0)]
    assert sps == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.4])


def test_operator_setpoint_takes_over_from_the_profile():
    b, _c = block()
    b.step(good(0.0), 1.0)
    out = b.step(good(0.0), 1.0, Commands(setpoint=7.0, source="hmi:alice"))
    assert out.sp == 7.0
    assert out.events[0].kind == "write"
    assert "alice" in out.events[0].text
    assert b.step(good(0.0), 1.0).sp == 7.0  # the profile no longer applies


def test_manual_mode_applies_the_manual_value_through_the_rate_limit():
    b, c = block(rate=5.0)  # 0.5 per sample
    out = b.step(good(0.0), 0.0, Commands(mode="manual", manual_value=2.0))
    assert (out.mode, out.cv_applied) == ("manual", 0.5)
    outs = [b.step(good(0.0), 0.0).cv_applied for _ in range(4)]
    assert outs == pytest.approx([1.0, 1.5, 2.0, 2.0])
    assert all(manual for _, manual in c.tracks[-4:])
    assert len(c.updates) == 5  # the controller keeps following the plant


def test_auto_to_manual_starts_at_the_applied_output():
    b, _ = block()
    b.step(good(0.0), 3.0)
    out = b.step(good(0.0), 9.0, Commands(mode="manual"))
    assert (out.mode, out.cv_applied, b.manual_value) == ("manual", 3.0, 3.0)


def test_inactive_applies_the_safe_value():
    b, _ = block(u_safe=-1.0)
    out = b.step(good(0.0), 3.0, Commands(mode="inactive"))
    assert (out.mode, out.cv_applied) == ("inactive", -1.0)


def test_bad_commands_are_refused_with_an_event():
    b, _ = block()
    out = b.step(good(0.0), 0.0, Commands(mode="turbo", manual_value=math.nan,
                                          ack_alarm="nope"))
    assert [e.kind for e in out.events] == ["write", "write", "write"]
    assert all("refused" in e.text for e in out.events)
    assert "no alarm 'nope'" in out.events[1].text
    assert out.mode == "auto"


def test_bad_controller_output_is_held_with_an_alarm():
    class Bad(Recorder):
        def update(self, measurement, setpoint):
            super().update(measurement, setpoint)
            return math.nan

    b, _ = block(Bad())
    out = b.finish(b.step(good(0.0), 1.0), True)
    assert out.cv_applied == 0.0
    assert [e.text for e in out.events] == [
        "controller_output unack high: the controller's output nan is not usable: output held"]
    assert b.bad_outputs == 1
    for _ in range(5):  # one alarm, not one per sample
        assert b.finish(b.step(good(0.0), 1.0), True).events == []
    assert b.bad_outputs == 6


def test_write_failure_and_overrun_bits_and_events():
    b, _ = block()
    out = b.finish(b.step(good(0.0), 1.0, overrun=True), False)
    assert out.status == Status.IO_WRITE | Status.OVERRUN
    assert [e.text for e in out.events if e.kind == "fault"] == ["io_write"]
    out = b.finish(b.step(good(0.0), 1.0), True)
    assert out.status == 0
    assert [e.kind for e in out.events] == ["fault-cleared", "alarm"]
    assert out.events[1].text.startswith("io_write rtn-unack high: ")
    assert b.latched == Status.IO_WRITE | Status.OVERRUN
    b.step(good(0.0), 1.0, Commands(ack=True))
    assert b.latched == 0


def test_k_counts_every_period():
    b, _ = block()
    ks = [b.step(r, 0.0).k for r in (good(0.0), Reading(None, False), good(math.nan), good(1.0))]
    assert ks == [0, 1, 2, 3]


@pytest.mark.parametrize(
    ("key", "value"),
    [("period", 0.0), ("pv_min", 5.0), ("pv_rate_max", -1.0), ("frozen_samples", -1),
     ("recover_samples", 0), ("fault_reaction", "panic"), ("recovery", "never"),
     ("u_safe", math.nan), ("name", "two words")],
)
def test_bad_loop_config_names_the_key(key, value):
    args = {"period": T, "pv_max": 1.0} if key == "pv_min" else {"period": T}
    args[key] = value
    with pytest.raises(ConfigError, match=key):
        LoopConfig(**args)


reading_st = st.one_of(
    st.builds(Reading, st.floats(-1e3, 1e3), st.just(True)),
    st.just(Reading(None, False, "timeout")),
    st.sampled_from([Reading(math.nan), Reading(math.inf), Reading(1e9)]),
)
command_st = st.one_of(
    st.none(),
    st.builds(Commands, mode=st.sampled_from([None, "auto", "manual", "inactive"]),
              manual_value=st.one_of(st.none(), st.floats(-1e3, 1e3)),
              setpoint=st.one_of(st.none(), st.floats(-50, 50)), ack=st.booleans()),
)


@given(steps=st.lists(st.tuples(reading_st, st.floats(-50, 50), command_st), max_size=40),
       reaction=st.sampled_from(["hold", "substitute", "safe", "manual"]))
def test_output_never_leaves_its_limits_and_the_controller_never_sees_a_bad_sample(
        steps, reaction):
    sc = load_scenario("plant-scale")
    ctrl = runtime_controller(sc, "pi-simc", None, 0.1)
    calls = []
    real_update = ctrl.update

    def spy(y, r):
        calls.append((y, r))
        return real_update(y, r)

    ctrl.update = spy
    act = Actuator(-15.0, 35.0, 20.0, 0.1)
    b = LoopBlock(LoopConfig(period=0.1, pv_min=-100.0, pv_max=100.0, fault_reaction=reaction,
                             u_substitute=40.0, u_safe=-20.0, sp_min=-20.0, sp_max=20.0),
                  LoopStep(ctrl, act, 0.0))
    prev = 0.0
    for reading, sp, cmd in steps:
        out = b.finish(b.step(reading, sp, cmd or Commands()), True)
        assert -15.0 <= out.cv_applied <= 35.0
        assert abs(out.cv_applied - prev) <= 2.0 + 1e-12
        prev = out.cv_applied
    for y, r in calls:
        assert math.isfinite(y)
        assert -100.0 <= y <= 100.0
        assert -20.0 <= r <= 20.0
