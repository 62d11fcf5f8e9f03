"""Recipes switched while the line runs: validated, switched at the blender when the particles
of the new recipe arrive, refused in one line naming the key (the running one kept), every switch
in the historian and the audit trail."""

import asyncio
import dataclasses
import sqlite3

import pytest

from gluedose.line import load_line_scenario
from gluedose.runtime._line_program import LineRunner

GOOD = """
[layers.core]
resin_ratio_pct = 8.5
[layers.core.glue]
adhesive = 80.0
curing_agent = 8.0
waterproof_agent = 5.0
curing_buffer_agent = 2.0
water = 5.0
"""
BAD = """
[layers.core.glue]
adhesive = 80.0
water = 5.0
"""


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    sc = load_line_scenario("line-shift")
    sc = dataclasses.replace(sc, run=dataclasses.replace(sc.run, duration=120.0, warm_up=30.0),
                             recipe_changes=(), refills=())
    folder = tmp_path_factory.mktemp("recipes")
    out = tmp_path_factory.mktemp("run")
    runner = LineRunner(sc, out, clock="lockstep", plant="twin", recipes=folder)
    n_warm = runner.timeline.n_warm

    def operator(k, outs):  # the operator drops two files 30 s into the shift
        if k == n_warm + 295:
            (folder / "a-bad.toml").write_text(BAD)
            (folder / "b-grade.toml").write_text(GOOD)

    runner.program.listeners.append(operator)
    summary = asyncio.run(runner.run(asyncio.Event()))
    return sc, runner, summary, out


def test_a_good_recipe_switches_at_the_blender_when_its_particles_arrive(ran):
    sc, runner, s, _ = ran
    applied = [r for r in s["recipe_switches"] if "refused" not in r]
    assert len(applied) == 1
    sw = applied[0]
    assert sw["layer"] == "core"
    assert sw["resin_ratio_pct"] == 8.5
    belt = sc.layer("core").belt
    # switched at the station step after the file came (30 s), at the blender one belt later
    assert sw["ratio_at_blender_from"] == pytest.approx(30.0 + belt.transport_distance
                                                        / belt.speed, abs=0.5)
    d = runner.program.layers["core"]
    assert d.changes[-1] == (sw["ratio_at_blender_from"], 8.5)
    # the shift's target: 7.5 % before, 8.5 % after the arrival
    target = s["layers"]["core"]["resin_ratio_target_pct"]
    assert 7.5 < target < 8.5
    assert runner.program.station.recipes["core"].adhesive == 80.0


def test_a_bad_recipe_is_refused_naming_the_key_and_the_running_one_kept(ran):
    _, runner, s, _ = ran
    assert runner.program.station.recipes["surface"].adhesive == 76.0  # untouched
    refused = [r for r in s["recipe_switches"] if "refused" in r]
    assert len(refused) == 1
    assert "a-bad.toml" in refused[0]["refused"]
    assert "100" in refused[0]["refused"]  # the shares do not sum to 100 %
    assert "\n" not in refused[0]["refused"]


def test_every_switch_is_in_the_historian_and_the_audit_trail(ran):
    _, _, _, out = ran
    with sqlite3.connect(out / "history.sqlite") as db:
        events = [r[0] for r in db.execute("select text from events where kind = 'recipe'")]
        audit = db.execute("select target, result from audit").fetchall()
    assert any("b-grade.toml switched on core" in e for e in events)
    assert any("a-bad.toml refused" in e for e in events)
    assert ("recipe core", "applied") in audit
    assert any(t == "recipe a-bad.toml" and r.startswith("refused") for t, r in audit)


def test_an_operator_acknowledges_and_shelves_station_alarms_and_takes_a_loop(tmp_path):
    from gluedose.blocks import Commands
    from gluedose.runtime._alarm_report import alarm_report

    sc = load_line_scenario("line-shift")
    sc = dataclasses.replace(sc, run=dataclasses.replace(sc.run, duration=40.0, warm_up=10.0),
                             recipe_changes=(), refills=())
    runner = LineRunner(sc, tmp_path, clock="lockstep", plant="twin")
    n_warm, inbox = runner.timeline.n_warm, runner.inbox
    tank = "station:tank:curing_agent:low"  # below its low level from the start
    modes = []

    def operator(k, outs):
        modes.append(outs["core"].mode)
        if k == n_warm + 50:
            inbox.post("station", Commands(ack_alarm=tank, source="alice"))
        if k == n_warm + 100:
            inbox.post("station", Commands(shelve=(tank, "delivery ordered", 35.0),
                                           source="alice"))
            inbox.post("station", Commands(ack_alarm="station:nope", source="alice"))
            inbox.post("core", Commands(mode="manual", manual_value=2.0, source="bob"))

    runner.program.listeners.append(operator)
    asyncio.run(runner.run(asyncio.Event()))
    assert modes[n_warm + 99] == "auto"
    assert modes[-1] == "manual"
    assert runner.program.layers["core"].u[-1] == 2.0
    view = {v.id: v for v in runner.station_alarms.alarms.views()}[tank]
    assert view.state == "unack"  # the shelving expired at 35 s with the tank still low
    rep = alarm_report(tmp_path / "history.sqlite")
    assert rep["alarms"][tank]["raised"] == 1
    with sqlite3.connect(tmp_path / "history.sqlite") as db:
        texts = [r[0] for r in db.execute("select text from events where loop = 'station'")]
        audit = db.execute("select user, target, old, new from audit").fetchall()
    assert any(t.startswith(f"{tank} ack ") for t in texts)
    assert any(t.startswith(f"{tank} shelved ") and "delivery ordered" in t for t in texts)
    assert any("refused" in t and "station:nope" in t for t in texts)
    assert ("alice", f"alarm {tank}", "unack", "ack") in audit
