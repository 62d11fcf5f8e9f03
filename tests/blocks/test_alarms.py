"""ISA-18.2 alarm states (ANSI/ISA-18.2-2016, Fig. 5): transitions, delays, shelving, flood."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gluedose.blocks import AlarmConfig, AlarmSet, Hysteresis, parse_alarm_text
from gluedose.blocks._alarms import Alarm
from gluedose.errors import ConfigError


def states(changes):
    return [c.state for c in changes]


def test_the_full_cycle_of_figure_5():
    a = Alarm(AlarmConfig(id="io_read", message="read failed", priority="high"))
    assert states(a.update(0.0, True)) == ["unack"]
    assert states(a.acknowledge(1.0, "op")) == ["ack"]
    assert states(a.update(2.0, False)) == ["normal"]
    assert states(a.update(3.0, True)) == ["unack"]
    assert states(a.update(4.0, False)) == ["rtn-unack"]
    assert states(a.update(5.0, True)) == ["unack"]  # back before anyone acknowledged
    assert states(a.update(6.0, False)) == ["rtn-unack"]
    assert states(a.acknowledge(7.0, "op")) == ["normal"]
    assert a.raised_count == 3
    assert a.acknowledge(8.0, "op") == []  # nothing to acknowledge


def test_on_delay_and_off_delay_make_one_alarm_of_a_flickering_condition():
    a = Alarm(AlarmConfig(id="pv_spike", on_delay=0.5, off_delay=1.0))
    changes = []
    t = 0.0
    for i in range(400):  # 4 s of a condition flipping every 10 ms sample
        changes += a.update(t, i % 2 == 0)
        t += 0.01
    assert changes == []  # never held for 0.5 s
    for _ in range(60):  # held 0.6 s
        changes += a.update(t, True)
        t += 0.01
    assert states(changes) == ["unack"]
    for i in range(90):  # gaps of 10 ms never last the 1 s off-delay
        changes += a.update(t, i % 3 != 0)
        t += 0.01
    assert states(changes) == ["unack"]
    for _ in range(110):
        changes += a.update(t, False)
        t += 0.01
    assert states(changes) == ["unack", "rtn-unack"]


def test_on_delay_is_exact_in_time():
    a = Alarm(AlarmConfig(id="x", on_delay=0.3))
    assert a.update(1.0, True) == []
    assert a.update(1.29, True) == []
    assert states(a.update(1.3, True)) == ["unack"]


def test_shelving_needs_reason_and_expiry_and_hides_until_expiry():
    a = Alarm(AlarmConfig(id="x"))
    a.update(0.0, True)
    with pytest.raises(ConfigError, match="reason"):
        a.shelve(1.0, "op", " ", 100.0)
    with pytest.raises(ConfigError, match="expiry"):
        a.shelve(1.0, "op", "maintenance", 0.5)
    ch = a.shelve(1.0, "op", "flowmeter swapped", 10.0)
    assert states(ch) == ["shelved"]
    assert "flowmeter swapped" in ch[0].text
    assert "by op" in ch[0].text
    assert a.update(5.0, False) == []
    assert a.update(6.0, True) == []
    assert a.view().shelve_reason == "flowmeter swapped"
    assert states(a.update(10.0, True)) == ["unack"]  # expired while active
    b = Alarm(AlarmConfig(id="y"))
    b.update(0.0, True)
    b.shelve(1.0, "op", "r", 10.0)
    b.update(2.0, False)
    assert states(b.unshelve(3.0, "op")) == ["normal"]


def test_event_text_round_trips():
    a = Alarm(AlarmConfig(id="health:gain", message="gain 12 % low", priority="medium"))
    (c,) = a.update(0.0, True)
    assert c.text == "health:gain unack medium: gain 12 % low"
    assert parse_alarm_text(c.text) == ("health:gain", "unack", "medium", "gain 12 % low")
    (d,) = a.acknowledge(1.0, "anna")
    assert parse_alarm_text(d.text)[:3] == ("health:gain", "ack", "medium")
    with pytest.raises(ValueError, match="not an alarm"):
        parse_alarm_text("io_read flashing high: x")


def test_config_errors_name_the_alarm():
    with pytest.raises(ConfigError, match="priority"):
        AlarmConfig(id="a", priority="urgent")
    with pytest.raises(ConfigError, match="on_delay"):
        AlarmConfig(id="a", on_delay=float("nan"))
    with pytest.raises(ConfigError, match="without spaces"):
        AlarmConfig(id="a b")
    s = AlarmSet([AlarmConfig(id="a")])
    with pytest.raises(ConfigError, match="twice"):
        s.add(AlarmConfig(id="a"))
    with pytest.raises(ConfigError, match="no alarm 'b'"):
        s.acknowledge(0.0, "op", "b")


def test_set_acknowledges_all_and_lists_annunciated():
    s = AlarmSet([AlarmConfig(id="a"), AlarmConfig(id="b"), AlarmConfig(id="c")])
    s.update(0.0, {"a": True, "b": True})
    assert [v.id for v in s.annunciated()] == ["a", "b"]
    assert states(s.acknowledge(1.0, "op")) == ["ack", "ack"]
    s.update(2.0, {"a": False})  # b keeps its last condition
    assert [(v.id, v.state) for v in s.views()] == [("a", "normal"), ("b", "ack"),
                                                     ("c", "normal")]


def test_hysteresis_deadband():
    h = Hysteresis(10.0, 1.0)
    assert [h(v) for v in (9.9, 10.1, 9.5, 9.1, 8.9, 10.05)] == [False, True, True, True,
                                                                 False, True]
    low = Hysteresis(2.0, 0.5, high=False)
    assert [low(v) for v in (2.1, 1.9, 2.4, 2.6, float("nan"))] == [False, True, True, False,
                                                                   False]


@given(st.lists(st.tuples(st.booleans(), st.sampled_from(["c", "a", "s", "u"])), max_size=60))
def test_states_stay_in_the_diagram(ops):
    """Whatever the sequence, the state is one of ISA's and each change starts where the last
    ended; an annunciated alarm is never `normal` while active and unacknowledged."""
    a = Alarm(AlarmConfig(id="p", on_delay=0.02, off_delay=0.03))
    t, state = 0.0, "normal"
    for cond, op in ops:
        t += 0.01
        if op == "a":
            ch = a.acknowledge(t, "op")
        elif op == "s":
            ch = a.shelve(t, "op", "r", t + 0.05)
        elif op == "u":
            ch = a.unshelve(t, "op")
        else:
            ch = a.update(t, cond)
        for c in ch:
            assert c.previous == state
            state = c.state
        assert a.state == state
        if a.active and a.state == "normal":
            pytest.fail("an active alarm shown as normal")
