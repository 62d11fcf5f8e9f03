"""The loop block on a busy machine: late samples, debounced alarms, held bits, frozen PVs.

Each test is one numbered item of the busy-machine issue, on the pure block (no network):
a late reply is a late sample, not a fault; a flickering bit makes one event pair; an I/O
failure holds the sensor's bits; a noisy PV that repeats is frozen within a few samples; a
skipped period gets its row; a tuning change swaps the controller in bumplessly.
"""

import math

import numpy as np
import pytest

from gluedose.blocks import Commands, LoopBlock, LoopConfig, Reading, Status
from gluedose.blocks._pv import FrozenDetector, repeat_chance, repeats_needed
from gluedose.simulation import Actuator, LoopStep, controller_for, load_scenario

T = 0.01


class Prop:
    """u = r − y (a pure P controller: its output tells which PV it saw)."""

    kind = "prop"
    parameters: dict = {}  # noqa: RUF012

    def __init__(self):
        self.calls = 0

    def update(self, measurement, setpoint):
        self.calls += 1
        return setpoint - measurement

    def track(self, u_applied, manual=False):
        pass

    def reset(self):
        self.calls = 0


def block(**cfg):
    c = Prop()
    return LoopBlock(LoopConfig(period=T, **cfg), LoopStep(c, Actuator(-50, 50, None, T))), c


def run(b, readings, sp=1.0, write_ok=True):
    return [b.finish(b.step(r, sp), write_ok) for r in readings]


LOST = Reading(None, False, "timeout")


def test_late_replies_fewer_than_fault_samples_ride_through_in_auto():
    b, c = block(fault_samples=3)
    outs = run(b, [Reading(0.0), LOST, LOST, Reading(0.0), LOST, LOST, Reading(0.0)])
    assert {o.mode for o in outs} == {"auto"}
    assert [o.late for o in outs] == [False, True, True, False, True, True, False]
    assert [bool(o.status & Status.IO_READ) for o in outs] == [0, 1, 1, 0, 1, 1, 0]
    assert all(not o.events for o in outs)  # counted, not alarmed
    assert b.late_samples == 4
    assert c.calls == 3  # paused while late
    assert [o.cv_applied for o in outs] == [1.0] * 7  # held at the last output
    outs = run(b, [LOST, LOST, LOST])  # the third in a row: the fault reaction starts
    assert [o.mode for o in outs] == ["auto", "auto", "substitute"]
    assert [e.kind for e in outs[2].events] == ["mode", "fault", "alarm"]


def test_a_flickering_bit_makes_one_event_pair():
    b, _ = block(fault_samples=1, alarm_off_delay=0.5, pv_max=10.0)
    readings = [Reading(20.0 if k % 3 == 0 else 1.0) for k in range(300)]  # 3 s of flicker
    readings += [Reading(1.0)] * 100
    events = [e for o in run(b, readings) for e in o.events]
    faults = [e.text for e in events if e.kind == "fault"]
    cleared = [e.text for e in events if e.kind == "fault-cleared"]
    assert faults == ["pv_limit"]
    assert cleared == ["pv_limit"]


def test_an_io_failure_holds_the_other_bits_instead_of_clearing_them():
    b, _ = block(fault_samples=1, pv_max=10.0)
    outs = run(b, [Reading(20.0), LOST, LOST, Reading(20.0)])
    assert [o.status for o in outs] == [Status.PV_LIMIT, Status.PV_LIMIT | Status.IO_READ,
                                        Status.PV_LIMIT | Status.IO_READ, Status.PV_LIMIT]
    kinds = [(e.kind, e.text) for o in outs for e in o.events if e.kind.startswith("fault")]
    assert kinds == [("fault", "pv_limit"), ("fault", "io_read"),
                     ("fault-cleared", "io_read")]


def test_noise_rule_repeats_needed():
    assert repeats_needed(0.0) == 5
    assert repeats_needed(0.1) == 9  # 0.1**9 = 1e-9
    assert repeats_needed(0.5) == 30
    assert repeats_needed(0.95) is None
    assert repeats_needed(0.95, fixed=7) == 7
    # two readings of noise sigma agree within q with the chance erf(q/(2 sigma))
    rng = np.random.default_rng(1)
    d = np.diff(np.round(rng.normal(0.0, 0.1, 200_000) / 0.02) * 0.02)
    assert repeat_chance(0.1, 0.01) == pytest.approx(np.mean(np.abs(d) < 1e-9), abs=0.01)


def test_a_noisy_pv_that_repeats_is_frozen_within_a_few_samples():
    rng = np.random.default_rng(0)
    b, _ = block(fault_samples=1, noise_std=0.01)
    noisy = [Reading(1.0 + 0.01 * rng.standard_normal()) for _ in range(500)]
    assert all(o.status == 0 for o in run(b, noisy))
    frozen = [Reading(noisy[-1].value)] * 20
    outs = run(b, frozen)
    first = next(i for i, o in enumerate(outs) if o.status & Status.PV_FROZEN)
    assert first == 4  # the fifth repeat in a row (the first frozen one repeats the last)
    assert outs[first].mode == "substitute"


def test_the_repeat_chance_is_estimated_online_when_the_noise_is_not_given():
    rng = np.random.default_rng(2)
    det = FrozenDetector(estimate=True)
    for _ in range(1000):
        det.update(1.0 + 0.01 * rng.standard_normal(), 0.0)
    assert det.repeat_p() < 0.005
    assert det.repeats_needed() == 5
    # a PV the PLC updates every other period repeats half the time: 30 repeats needed
    det = FrozenDetector(estimate=True)
    v = 0.0
    for k in range(4000):
        if k % 2 == 0:
            v = 1.0 + 0.01 * rng.standard_normal()
        assert not det.update(v, 0.0)
    assert det.repeat_p() == pytest.approx(0.5, abs=0.02)
    assert det.repeats_needed() == 30


def test_a_noiseless_pv_falls_back_to_the_model_rule():
    b, _ = block(fault_samples=1, frozen_samples=50, estimate_noise=True)
    outs = run(b, [Reading(0.0)] * 49)  # constant while the output is 1: the plant is at rest
    assert all(o.status == 0 for o in outs)
    outs = run(b, [Reading(0.0)] * 3, sp=5.0)  # the output moved: frozen after 50 repeats
    assert outs[-1].status & Status.PV_FROZEN


def test_a_skipped_period_gets_its_row_and_pauses_the_controller():
    b, c = block()
    run(b, [Reading(0.0)])
    row = b.skip()
    assert (row.k, row.pv, row.status, row.mode, row.cv_applied) == (1, None, Status.OVERRUN,
                                                                      "auto", 1.0)
    assert c.calls == 1
    assert b.step(Reading(0.0), 1.0).k == 2


def test_alarm_commands_acknowledge_and_shelve():
    b, _ = block(fault_samples=1, pv_max=10.0)
    run(b, [Reading(20.0)])
    out = b.step(Reading(20.0), 1.0, Commands(ack_alarm="pv_limit", source="anna"))
    assert [e.text for e in out.events] == [
        "pv_limit ack high: the PV is outside its limits (by anna)"]
    out = b.step(Reading(20.0), 1.0, Commands(shelve=("pv_limit", "sensor swap", 100.0)))
    assert out.events[0].text.endswith("(by operator: sensor swap)")
    assert {v.id: v.state for v in b.alarm_views()}["pv_limit"] == "shelved"
    out = b.step(Reading(20.0), 1.0, Commands(shelve=("pv_limit", "", 100.0)))
    assert "refused" in out.events[0].text


def test_staged_controller_takes_over_bumplessly():
    sc = load_scenario("plant-scale")
    act = Actuator.from_scenario(sc, 0.01)
    live = LoopStep(controller_for(sc, "pi-simc", dt=0.01), act)
    b = LoopBlock(LoopConfig(period=0.01), live)
    y = 0.0
    for _ in range(3000):  # 30 s at the setpoint 1 (y follows u through a lag)
        out = b.finish(b.step(Reading(y), 1.0), True)
        y += 0.01 * (out.cv_applied - y) / 5.0
    new = LoopStep(controller_for(sc, "pi-simc", {"kc": 0.5}, dt=0.01), act)
    b.stage(new, 500, "kc 0.5 by engineer")
    outs = []
    for _ in range(501):
        outs.append(b.finish(b.step(Reading(y), 1.0), True))
        y += 0.01 * (outs[-1].cv_applied - y) / 5.0
    swapped = [e.text for o in outs for e in o.events]
    assert swapped == ["controller swapped in (kc 0.5 by engineer)"]
    assert b.loop_step is new
    before = outs[-2].cv_applied
    after = b.finish(b.step(Reading(y), 1.0), True).cv_applied
    assert abs(after - before) < 1e-3 * (act.u_max - act.u_min)
    assert math.isfinite(after)
