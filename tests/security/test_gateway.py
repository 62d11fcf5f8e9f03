"""The gateway: role table, validation like any input, one audit row per attempt, commands."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from security_fakes import FakeCore, alarm, flow_view

from gluedose.runtime._access import ROLES, Principal, role_allows, write_role
from gluedose.runtime._gateway import MAX_SHELVE_S, Gateway


def who(role, user=None):
    return Principal(user or f"{role}-user", role, "opc.tcp 127.0.0.1:50000")


@pytest.fixture
def core():
    return FakeCore()


@pytest.fixture
def gw(core):
    return Gateway(core)


def test_operator_writes_the_setpoint_audited_and_posted(gw, core):
    r = gw.write(who("operator", "alice"), "Loops/flow/Setpoint", 60.0)
    assert r.ok
    assert (r.old, r.new) == ("50.0", "60.0")
    assert core.rows == [{"user": "alice", "role": "operator", "client":
                          "opc.tcp 127.0.0.1:50000", "target": "Loops/flow/Setpoint",
                          "old": "50.0", "new": "60.0", "result": "Good"}]
    [(area, cmd)] = core.posted
    assert area == "flow"
    assert cmd.setpoint == 60.0
    assert cmd.source == "alice"


def test_operator_may_not_tune_refused_audited_nothing_posted(gw, core):
    r = gw.write(who("operator"), "Loops/flow/Tuning/kc", 2.0)
    assert r.code == "BadUserAccessDenied"
    assert core.rows[0]["result"].startswith("BadUserAccessDenied")
    assert core.rows[0]["old"] == "1.5"
    assert core.rows[0]["new"] == "2.0"
    assert core.posted == []


def test_engineer_tunes_a_parameter_the_kind_has(gw, core):
    assert gw.write(who("engineer"), "Loops/flow/Tuning/kc", 2.0).ok
    assert core.posted[0][1].tuning == {"kc": 2.0}
    r = gw.write(who("engineer"), "Loops/flow/Tuning/kd", 2.0)
    assert r.code == "BadNodeIdUnknown"
    assert "pi-simc has no parameter 'kd'" in r.message
    assert len(core.posted) == 1
    assert len(core.rows) == 2


@pytest.mark.parametrize("target", ["Loops/flow/Setpoint", "Loops/flow/Mode",
                                    "Loops/flow/ManualValue", "Loops/flow/Tuning/kc",
                                    "Alarms/flow/io_read/Acknowledge", "Loops/flow/Acknowledge",
                                    "Station/Recipe/core"])
def test_viewer_writes_nothing(gw, core, target):
    r = gw.write(who("viewer"), target, 1.0)
    assert r.code == "BadUserAccessDenied"
    assert core.posted == []
    assert len(core.rows) == 1


@pytest.mark.parametrize(("value", "code"), [
    (math.nan, "BadOutOfRange"), (math.inf, "BadOutOfRange"), (-math.inf, "BadOutOfRange"),
    (120.5, "BadOutOfRange"), (-0.1, "BadOutOfRange"), ("60", "BadTypeMismatch"),
    (True, "BadTypeMismatch"), (None, "BadTypeMismatch"), ([60.0], "BadTypeMismatch"),
])
def test_bad_setpoint_refused_loop_unchanged(gw, core, value, code):
    r = gw.write(who("admin"), "Loops/flow/Setpoint", value)
    assert r.code == code
    assert r.message
    core.apply()
    assert core.loop_view("flow").sp == 50.0
    assert core.posted == []
    assert core.rows[0]["result"].startswith(code)


def test_setpoint_limits_are_inclusive_and_ints_accepted(gw, core):
    assert gw.write(who("operator"), "Loops/flow/Setpoint", 120).ok
    assert gw.write(who("operator"), "Loops/flow/Setpoint", 0.0).ok
    assert [c.setpoint for _, c in core.posted] == [120.0, 0.0]


@pytest.mark.parametrize(("value", "code"), [(100.01, "BadOutOfRange"), (math.nan,
                                             "BadOutOfRange"), ("x", "BadTypeMismatch")])
def test_manual_value_within_the_output_limits(gw, core, value, code):
    assert gw.write(who("operator"), "Loops/flow/ManualValue", value).code == code
    assert gw.write(who("operator"), "Loops/flow/ManualValue", 100.0).ok


@pytest.mark.parametrize(("value", "code"), [("substitute", "BadInvalidArgument"),
                                             ("Auto", "BadInvalidArgument"),
                                             (2, "BadTypeMismatch")])
def test_mode_is_one_of_inactive_manual_auto(gw, core, value, code):
    assert gw.write(who("operator"), "Loops/flow/Mode", value).code == code
    for m in ("inactive", "manual", "auto"):
        assert gw.write(who("operator"), "Loops/flow/Mode", m).ok
    assert [c.mode for _, c in core.posted] == ["inactive", "manual", "auto"]


def test_unknown_loop_and_unknown_target(gw, core):
    assert gw.write(who("operator"), "Loops/core/Setpoint", 1.0).code == "BadNodeIdUnknown"
    assert gw.write(who("admin"), "Loops/flow/ProcessValue", 1.0).code == "BadNodeIdUnknown"
    assert gw.write(who("admin"), "../../etc/passwd", 1.0).code == "BadNodeIdUnknown"
    assert gw.write(who("admin"), "Station/Recipe/core", "r1").code == "BadNodeIdUnknown"
    assert len(core.rows) == 4
    assert core.posted == []


def test_limits_are_shown_not_written(gw, core):
    r = gw.write(who("engineer"), "Loops/flow/Limits/sp_max", 200.0)
    assert r.code == "BadNotWritable"
    assert r.old == "120.0"
    assert gw.write(who("operator"), "Loops/flow/Limits/sp_max", 200.0).code == \
        "BadUserAccessDenied"


def test_alarm_acknowledge_shelve_unshelve(gw, core):
    op = who("operator")
    assert gw.write(op, "Alarms/flow/io_read/Acknowledge", True).ok
    assert gw.write(op, "Alarms/flow/io_read/Shelve", ("sensor swap", 600.0)).ok
    assert gw.write(op, "Alarms/flow/io_read/Shelve", {"reason": "x", "duration": 60}).ok
    assert gw.write(op, "Alarms/flow/io_read/Unshelve", True).ok
    cmds = [c for _, c in core.posted]
    assert cmds[0].ack_alarm == "io_read"
    assert cmds[1].shelve == ("io_read", "sensor swap", 5.0 + 600.0)  # the loop's t + duration
    assert cmds[3].unshelve == "io_read"
    assert core.rows[0]["old"] == "unack"


@pytest.mark.parametrize("value", [("", 60.0), ("ok", 0.0), ("ok", MAX_SHELVE_S + 1),
                                   ("ok", math.nan), ("a\nb", 60.0), ("x" * 201, 60.0),
                                   "reason", 60.0, {"reason": "x"}])
def test_bad_shelve_refused(gw, core, value):
    r = gw.write(who("operator"), "Alarms/flow/io_read/Shelve", value)
    assert r.code in ("BadInvalidArgument", "BadTypeMismatch", "BadOutOfRange")
    assert core.posted == []


def test_unknown_alarm_and_ack_needs_true(gw, core):
    assert gw.write(who("operator"), "Alarms/flow/nope/Acknowledge", True).code == \
        "BadNodeIdUnknown"
    assert gw.write(who("operator"), "Alarms/core/io_read/Acknowledge", True).code == \
        "BadNodeIdUnknown"
    assert gw.write(who("operator"), "Alarms/flow/io_read/Acknowledge", False).code == \
        "BadInvalidArgument"
    assert gw.write(who("operator"), "Alarms/flow/io_read/Acknowledge", 1).code == \
        "BadTypeMismatch"
    assert core.posted == []


def test_loop_acknowledge_clears_latched(gw, core):
    core.views["flow"] = flow_view(latched=0x0008)
    r = gw.write(who("operator"), "Loops/flow/Acknowledge", True)
    assert r.ok
    assert r.old == "latched 0x0008"
    assert core.posted[0][1].ack


def test_audit_failure_refuses_the_write(gw, core):
    core.fail_audit = True
    r = gw.write(who("operator"), "Loops/flow/Setpoint", 60.0)
    assert r.code == "BadInternalError"
    assert core.posted == []


def test_refuse_is_audited(gw, core):
    r = gw.refuse(who("operator"), "ns=0;i=2259", 1, "BadUserAccessDenied", "not ours")
    assert not r.ok
    assert core.rows[0]["target"] == "ns=0;i=2259"
    assert core.posted == []


def test_audit_values_are_bounded_and_one_line(gw, core):
    gw.write(who("operator"), "Loops/flow/Mode", "auto\n" + "x" * 1000)
    row = core.rows[0]
    assert "\n" not in row["new"]
    assert len(row["new"]) <= 201


TARGETS = ["Loops/flow/Setpoint", "Loops/flow/Mode", "Loops/flow/ManualValue",
           "Loops/flow/Tuning/kc", "Loops/flow/Tuning/zz", "Loops/flow/Limits/u_max",
           "Loops/flow/Acknowledge", "Loops/flow/ProcessValue", "Loops/x/Setpoint",
           "Alarms/flow/io_read/Acknowledge", "Alarms/flow/io_read/Shelve",
           "Alarms/flow/io_read/Unshelve", "Station/Recipe/core", "", "Loops//Setpoint"]
VALUES = st.one_of(st.floats(), st.integers(-10**6, 10**6), st.booleans(), st.none(),
                   st.sampled_from(["auto", "manual", "inactive", "x"]),
                   st.tuples(st.text(max_size=5), st.floats()))


@given(attempts=st.lists(st.tuples(st.sampled_from([*ROLES, "", "root"]),
                                   st.sampled_from(TARGETS), VALUES), max_size=30))
def test_every_attempt_is_one_audit_row_and_only_allowed_valid_writes_post(attempts):
    core = FakeCore(alarms=[("flow", alarm())])
    gw = Gateway(core)
    for role, target, value in attempts:
        n_posted = len(core.posted)
        r = gw.write(who(role), target, value)
        assert (len(core.posted) == n_posted + 1) == r.ok
        if r.ok:
            assert role_allows(role, write_role(target))
    assert len(core.rows) == len(attempts)
    assert all(row["result"] == "Good" or row["result"].startswith("Bad") for row in core.rows)
