"""``gluedose steptest``: a bounded step through the runtime, then the model (issue 12, item 3).

On the twin of plant-scale-noise (Eq. (4), flowmeter noise σ = 0.01) a 10-unit step gives back
the plant: gain and time constants within 5 %, dead time within 0.05 s (the issue's targets; a
5-minute test at a 50 ms period here, lockstep, to keep the suite short). A PV that leaves its
limits aborts the test back to the start value; a step that leaves the actuator limits is
refused before anything runs.
"""

import sqlite3

import pytest

from gluedose.cli.__main__ import main
from gluedose.errors import ConfigError
from gluedose.runtime import build_settings, plan_step, run_steptest

TRUE = {"gain": 1.0, "tau1": 12.3657, "tau2": 5.12475, "dead_time": 3.73}


def test_step_test_on_the_twin_gives_back_eq4(tmp_path):
    s = build_settings(None, clock="lockstep", period=0.05, duration=300.0, out=str(tmp_path))
    plan = plan_step(s, 10.0, settle=20.0)
    report = run_steptest(s, plan, "soptd")
    assert report["aborted_at"] is None
    p = report["model"]["parameters"]
    for key in ("gain", "tau1", "tau2"):
        assert p[key] == pytest.approx(TRUE[key], rel=0.05), key
    assert p["dead_time"] == pytest.approx(TRUE["dead_time"], abs=0.05)
    con = sqlite3.connect(tmp_path / "history.sqlite")
    modes = {m for (m,) in con.execute("select distinct mode from samples")}
    assert modes == {"manual"}  # the pump was never in the controller's hands
    cv = [c for (c,) in con.execute("select cv_applied from samples order by k")]
    assert cv[0] == 0.0
    assert cv[-1] == 10.0


def test_a_pv_beyond_its_limits_aborts_back_to_the_start_value(tmp_path):
    cfg = tmp_path / "plant.toml"
    cfg.write_text('[runtime]\nscenario = "plant-scale-noise"\n[loop]\npv_min = -1.0\n'
                   "pv_max = 4.0\n")
    s = build_settings(str(cfg), clock="lockstep", period=0.05, duration=200.0,
                       out=str(tmp_path / "out"))
    report = run_steptest(s, plan_step(s, 10.0, settle=10.0))
    assert report["aborted_at"] is not None
    assert "left its limits" in report["abort_reason"]
    assert report["model"] is None
    con = sqlite3.connect(tmp_path / "out" / "history.sqlite")
    rows = con.execute("select t, cv_applied from samples order by k").fetchall()
    after = [cv for t, cv in rows if t > report["aborted_at"] + 0.1]
    assert after
    assert all(cv == 0.0 for cv in after)  # back at the start value at once
    assert rows[-1][0] < 200.0 - 50.0  # and the test ended early


def test_a_step_outside_the_actuator_is_refused(tmp_path, capsys):
    s = build_settings(None, clock="lockstep", period=0.05, duration=100.0, out=str(tmp_path))
    with pytest.raises(ConfigError, match="leaves the actuator limits"):
        plan_step(s, 40.0)
    code = main(["steptest", "--step", "0", "--clock", "lockstep", "--out", str(tmp_path)])
    assert code == 2
    assert "--step must not be 0" in capsys.readouterr().err
    assert not (tmp_path / "history.sqlite").exists()
