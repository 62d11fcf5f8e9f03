"""``gluedose run LINE``: the line program on the runtime (lockstep) is ``gluedose line``'s shift,
sample for sample; the CLI takes a line scenario and refuses what a line run does not take."""

import argparse
import dataclasses
import json
import sqlite3

import pytest

from gluedose.cli._runtime import add_parser
from gluedose.errors import ConfigError
from gluedose.line import load_line_scenario, simulate_line
from gluedose.runtime._line_program import run_line


def short_shift(duration=240.0):
    """The built-in shift cut to its first ``duration`` seconds (its events in that time)."""
    sc = load_line_scenario("line-shift")
    return dataclasses.replace(
        sc, run=dataclasses.replace(sc.run, duration=duration, warm_up=60.0),
        recipe_changes=tuple(c for c in sc.recipe_changes if c.time <= duration),
        refills=tuple(r for r in sc.refills if r.time <= duration))


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    sc = short_shift()
    out = tmp_path_factory.mktemp("line-run")
    summary = run_line(sc, out, clock="lockstep", plant="twin")  # over the twin's tag list
    return sc, out, summary, simulate_line(sc, compare=False)


def test_lockstep_is_the_line_simulation(both):
    _, _, s, sim = both
    assert s["complete"]
    for name, lr in sim.preview.layers.items():
        got = s["layers"][name]
        assert got["resin_ratio_error_pct"] == pytest.approx(
            lr.metrics.resin_ratio_error_pct, abs=1e-6)
        assert got["resin_ratio_mad_pct"] == pytest.approx(lr.metrics.resin_ratio_mad_pct,
                                                          abs=1e-6)
        assert got["glue_used_kg"] == pytest.approx(lr.metrics.glue_used_kg, rel=1e-12)
        assert got["batches_completed"] == lr.batches_completed
    assert [(a["time"], a["kind"]) for a in s["alarms"]] == \
        [(round(a.time, 3), a.kind) for a in sim.preview.alarms]
    assert s["alarms"]  # the curing-agent tank starts below its low level: an alarm to compare


def test_every_period_of_both_loops_is_in_the_historian(both):
    sc, out, s, _ = both
    c = sc.run
    flow_periods = round((c.warm_up + c.duration) / c.dt)
    assert s["samples"] == {"surface": flow_periods, "core": flow_periods}
    for name in ("surface", "core"):
        assert s["historian"][name] == {"rows": flow_periods, "written": flow_periods, "gaps": 0}
    with sqlite3.connect(out / "history.sqlite") as db:
        n = db.execute("select count(*), count(distinct k) from samples where loop = 'core'"
                       ).fetchone()
        station = db.execute("select count(*) from events where loop = 'station' and "
                             "kind = 'station'").fetchone()[0]
        raised = db.execute("select count(*) from events where loop = 'station' and "
                            "kind = 'alarm' and text like '% unack %'").fetchone()[0]
    assert n == (flow_periods, flow_periods)
    assert station == len(s["alarms"])
    assert raised == sum(s["station_alarms_raised"].values()) >= 1


def test_the_station_books_close(both):
    _, _, s, _ = both
    assert abs(s["mass_balance_kg"]) < 1e-9
    assert s["overruns"] == 0


def _cli(argv):
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_runs_the_first_minute_of_the_shift(tmp_path, capsys):
    assert _cli(["run", "line-shift", "--clock", "lockstep", "--duration", "60",
                 "--out", str(tmp_path / "o")]) == 0
    doc = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert set(doc["layers"]) == {"surface", "core"}
    for ly in doc["layers"].values():
        assert {"resin_ratio_error_pct", "glue_used_kg", "batches_completed"} <= set(ly)
    assert doc["samples"]["core"] == round((300.0 + 60.0) / 0.1)
    out = capsys.readouterr().out
    assert "resin ratio error" in out
    assert "historian gaps 0" in out


@pytest.mark.parametrize("flag", [["--period", "0.2"], ["--plant", "s7://127.0.0.1:102"],
                                  ["--duration", "-5"], ["--plant", "opc.tcp://127.0.0.1:1"]])
def test_cli_refuses_what_a_line_run_does_not_take(tmp_path, flag):
    with pytest.raises(ConfigError, match=flag[0]):
        _cli(["run", "line-shift", "--clock", "lockstep", *flag, "--out", str(tmp_path)])


def test_alarms_lists_the_station_alarms_with_durations(both, capsys):
    _, out, s, _ = both
    assert _cli(["alarms", str(out / "history.sqlite"), "--json", str(out / "alarms.json")]) == 0
    rep = json.loads((out / "alarms.json").read_text())
    tank = rep["alarms"]["station:tank:curing_agent:low"]  # below its low level from the start
    assert tank["raised"] == 1
    assert tank["priority"] == "low"
    assert tank["state_at_end"] == "unack"  # active, nobody acknowledged it
    assert tank["active_s"] == pytest.approx(rep["t_end_s"] - 60.0, abs=1.0)  # from shift start
    assert rep["raised"] == sum(s["station_alarms_raised"].values())
    assert "station:tank:curing_agent:low" in capsys.readouterr().out


def test_alarms_refuses_an_unknown_run(both):
    _, out, _, _ = both
    with pytest.raises(ConfigError, match="--run 99"):
        _cli(["alarms", str(out / "history.sqlite"), "--run", "99"])


def test_an_unreachable_line_plc_is_one_line(tmp_path):
    from gluedose.runtime._twin_server import free_port

    port = free_port()  # nobody serves there
    with pytest.raises(ConfigError, match=f"127.0.0.1:{port}.*did not answer"):
        _cli(["run", "line-shift", "--plant", f"opc.tcp://127.0.0.1:{port}", "--duration", "10",
              "--out", str(tmp_path / "o")])
