"""A lockstep run is the simulation: same loop step, same plant, same numbers, same verdict.

The lockstep clock advances the embedded twin one period per cycle; the cycle, the loop block
and the LoopStep are the realtime ones. The twin integrates the plant exactly between command
changes, which on the sample grid is the simulation's exact ZOH plant operation for operation,
so the applied inputs agree bit for bit and the metrics to far better than 1e-9. Noise
scenarios compare the same way: the twin serves its true output, which the summary scores, as
``simulate`` scores its true output.
"""

import json
import sqlite3

import numpy as np
import pytest

from gluedose.cli.__main__ import main
from gluedose.metrics import compute_metrics
from gluedose.runtime._config import build_settings
from gluedose.runtime._runner import run
from gluedose.simulation import load_scenario, simulate

FIELDS = ("iae", "ise", "itae", "tv_u", "saturation_fraction", "late_error", "peak_abs_u",
          "overshoot_pct", "settling_time", "iae_lower_bound")


@pytest.mark.parametrize(("scenario", "kind", "duration"), [
    ("plant-scale", "pi-simc", 400.0),
    ("plant-scale-noise", "improved", 100.0),
    ("plant-scale-noise", "smith-pi", 100.0),
])
def test_lockstep_run_equals_simulate(tmp_path, scenario, kind, duration):
    sc = load_scenario(scenario).override("run.duration", duration)
    sim = simulate(sc, kind)
    expected = compute_metrics(sim, simulate(sc, kind, servo=True))  # simulate's record
    s = build_settings(scenario, controller=kind, clock="lockstep", duration=duration,
                       out=str(tmp_path))
    summary = run(s)
    for key in FIELDS:
        assert summary["metrics"][key] == pytest.approx(expected[key], rel=1e-9, abs=1e-12,
                                                        nan_ok=True), key
    assert summary["metrics"]["verdict"] == expected["verdict"]
    assert summary["figures"]["metrics"] == "exact"
    assert summary["samples"] == sc.run.steps
    assert summary["status_samples"] == dict.fromkeys(summary["status_samples"], 0)
    db = sqlite3.connect(tmp_path / "history.sqlite")
    rows = np.array(db.execute("select k, cv, cv_applied, sp from samples order by k").fetchall())
    db.close()
    assert np.array_equal(rows[:, 0], np.arange(sc.run.steps))
    assert np.array_equal(rows[:, 2], sim.u_applied)  # bit for bit
    assert np.array_equal(rows[:, 3], sim.r)


def test_cli_lockstep_and_cli_simulate_write_the_same_iae(tmp_path):
    sc_file = tmp_path / "short.toml"
    text = load_scenario("plant-scale-noise").raw
    lines = ['name = "short"', "[run]", "dt = 0.01", "duration = 30.0", "seed = 0"]
    plant = text["plant"]
    lines += ["[plant]", f"num = {list(plant['num'])}", f"den = {list(plant['den'])}",
              f"dead_time = {plant['dead_time']}"]
    lines += ["[actuator]", "u_min = -15.0", "u_max = 35.0"]
    lines += ["[reference]", 'shape = "square"', "low = 0.0", "high = 10.0", "period = 20.0"]
    lines += ["[measurement]", "noise_std = 0.01"]
    sc_file.write_text("\n".join(lines) + "\n")
    assert main(["simulate", str(sc_file), "--controller", "pid-simc",
                 "--out", str(tmp_path / "sim")]) == 0
    assert main(["run", str(sc_file), "--controller", "pid-simc", "--clock", "lockstep",
                 "--out", str(tmp_path / "run")]) == 0
    sim = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    rt = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert rt["metrics"]["iae"] == pytest.approx(sim["iae"], rel=1e-9)
    assert (tmp_path / "run" / "plot.png").stat().st_size > 10_000
    csv_out = tmp_path / "cut.csv"
    assert main(["history", str(tmp_path / "run" / "history.sqlite"), "--loop", "flow",
                 "--from", "1", "--to", "2", "--csv", str(csv_out)]) == 0
    lines = csv_out.read_text().splitlines()
    assert lines[0].startswith("run,loop,k,t,wall,sp,pv,pv_raw,cv,cv_applied,mode,status,late_ms")
    assert len(lines) == 1 + 101  # t = 1.00 ... 2.00
    twin = json.loads((tmp_path / "run" / "twin.json").read_text())
    assert twin["commands"] == rt["samples"] + 1  # one a period and the safe value at stop
    assert twin["watchdog_trips"] == []


def test_lockstep_with_faults_flags_them_in_the_historian(tmp_path):
    faults = tmp_path / "f.toml"
    faults.write_text('[[fault]]\nkind = "nan"\nstart = 2.0\nduration = 0.5\n'
                      '[[fault]]\nkind = "out-of-range"\nstart = 4.0\nduration = 0.3\n')
    s = build_settings("plant-scale-noise", controller="pi-simc", clock="lockstep",
                       duration=8.0, faults=str(faults), out=str(tmp_path))
    summary = run(s)
    assert summary["status_samples"]["pv_nan"] == 50
    assert summary["status_samples"]["pv_limit"] == 30
    db = sqlite3.connect(tmp_path / "history.sqlite")
    nan_rows = db.execute("select min(k), max(k) from samples where status & 512").fetchone()
    modes = [r[0] for r in db.execute("select text from events where kind = 'mode'")]
    db.close()
    assert nan_rows == (200, 249)
    assert any("auto -> substitute (pv_nan" in m for m in modes)
    assert sum("substitute -> auto" in m for m in modes) == 2


def test_a_period_other_than_the_scenario_dt_designs_for_the_period(tmp_path):
    s = build_settings("plant-scale", controller="pi-simc", clock="lockstep", period=0.05,
                       duration=20.0, out=str(tmp_path))
    summary = run(s)
    assert summary["samples"] == 400
    assert summary["period"] == 0.05
    assert summary["metrics"]["verdict"] in ("stable", "not-settled")


def test_an_operator_setpoint_takes_over_from_the_profile(tmp_path):
    """The command hook (CommandInbox) of the later OPC UA server and HMI, in a whole run."""
    import asyncio

    from gluedose.runtime import Commands
    from gluedose.runtime._runner import CommandInbox, run_async

    s = build_settings("plant-scale", controller="pi-simc", clock="lockstep", duration=60.0,
                       out=str(tmp_path))
    inbox = CommandInbox()
    posted = {}

    def ready(loop):
        loop_cycle = loop.cycle

        async def cycle(tm):
            if tm.k == 1000:
                inbox.post("flow", Commands(setpoint=4.0, source="hmi:alice"))
                posted["k"] = tm.k
            await loop_cycle(tm)

        loop.cycle = cycle

    summary = asyncio.run(run_async(s, asyncio.Event(), inbox, on_ready=ready))
    db = sqlite3.connect(tmp_path / "history.sqlite")
    sp = [r[0] for r in db.execute("select sp from samples order by k")]
    ev = db.execute("select t, text from events where kind = 'write'").fetchall()
    db.close()
    assert posted["k"] == 1000
    assert abs(sp[999] - 10.0) < 1.0  # the profile (10 with its interference) until then
    assert set(sp[1000:]) == {4.0}
    assert ev == [(10.0, "setpoint 4.0 by hmi:alice: takes over from the profile")]
    assert summary["samples"] == 6000


def test_a_crash_of_the_loop_still_writes_the_safe_output(tmp_path):
    import asyncio

    from gluedose.runtime._runner import run_async

    s = build_settings("plant-scale", controller="pi-simc", clock="lockstep", duration=5.0,
                       out=str(tmp_path))
    twin_pump = {}

    def ready(loop):
        orig = loop.cycle

        async def cycle(tm):
            if tm.k == 100:
                twin_pump["before"] = loop.link.io.twin.pump
                raise RuntimeError("a bug in a cycle")
            await orig(tm)

        loop.cycle = cycle
        twin_pump["io"] = loop.link.io

    with pytest.raises(RuntimeError, match="a bug in a cycle"):
        asyncio.run(run_async(s, asyncio.Event(), on_ready=ready))
    db = sqlite3.connect(tmp_path / "history.sqlite")
    last = db.execute("select text from events order by rowid desc limit 1").fetchone()[0]
    db.close()
    assert last == ("auto -> inactive (error): safe output 0 written, confirmed by the "
                    "readback after 1 attempt")
    assert twin_pump["before"] != 0.0
    assert twin_pump["io"].twin.pump == 0.0


def test_a_long_lockstep_run_bounds_its_servo_record(tmp_path, monkeypatch):
    """Past SERVO_RECORD_S the servo record is the first stretch's (memory bounded), said so."""
    import gluedose.runtime._runner as runner

    monkeypatch.setattr(runner, "SERVO_RECORD_S", 60.0)
    sc = load_scenario("plant-scale").override("run.duration", 150.0)
    s = build_settings("plant-scale", controller="pi-simc", clock="lockstep", duration=150.0,
                       out=str(tmp_path))
    summary = run(s)
    servo = simulate(sc.override("run.duration", 60.0), "pi-simc", servo=True)
    expected = compute_metrics(simulate(sc, "pi-simc"), servo)
    assert summary["metrics"]["overshoot_pct"] == pytest.approx(expected["overshoot_pct"])
    assert summary["metrics"]["iae"] == pytest.approx(expected["iae"], rel=1e-9)
    assert summary["figures"]["servo"].startswith("the first 60 s")
    full = compute_metrics(simulate(sc, "pi-simc"), simulate(sc, "pi-simc", servo=True))
    assert full["settling_time"] != expected["settling_time"] or \
        full["overshoot_pct"] != expected["overshoot_pct"]  # the bound is visible here
