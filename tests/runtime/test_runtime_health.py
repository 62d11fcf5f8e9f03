"""The pump's health in ``gluedose run``: a wearing twin raises ``health: gain``, a healthy one
nothing; the estimates against the twin's true values; ``[health]`` and ``wear`` refused when
wrong; ``gluedose health DB``.

The runs are lockstep on plant-scale-noisy at a period of 0.1 s, the health window shortened to
120 s (warm-up 240 s) so that a fast wear (gain −60 %/h from t = 300 s: −10 % at t = 900 s)
fits in 1500 s of plant time.
"""

from __future__ import annotations

import asyncio
import sqlite3

import pytest

from gluedose.cli.__main__ import main
from gluedose.errors import ConfigError
from gluedose.health import health_history
from gluedose.historian import open_reader
from gluedose.runtime import build_settings, run_async
from gluedose.runtime._faults import parse_faults

WEAR_START = 300.0
GAIN_PER_HOUR = -0.6
CROSSING = WEAR_START + 0.10 / abs(GAIN_PER_HOUR) * 3600.0  # 900 s


def _config(tmp_path, name, *, wear: bool, extra: str = "") -> str:
    faults = ""
    if wear:
        (tmp_path / "wear.toml").write_text(
            f'[[fault]]\nkind = "wear"\nstart = {WEAR_START}\n'
            f"gain_per_hour = {GAIN_PER_HOUR}\n", encoding="utf-8")
        faults = 'faults = "wear.toml"\n'
    cfg = tmp_path / f"{name}-run.toml"
    cfg.write_text(
        f'[runtime]\nscenario = "plant-scale-noisy"\nclock = "lockstep"\nperiod = 0.1\n'
        f'duration = 1500.0\nout = "{name}"\n{faults}'
        f"[health]\nwindow = 120.0\nwarmup = 240.0\nreport = 30.0\n{extra}", encoding="utf-8")
    return str(cfg)


def _run(path: str):
    s = build_settings(path)
    summary = asyncio.run(run_async(s, asyncio.Event()))
    reader = open_reader(s.out / "history.sqlite")
    try:
        hist = health_history(reader, summary["run"], summary["loop"])
    finally:
        reader.close()
    return s, hist


@pytest.fixture(scope="module")
def wearing(tmp_path_factory):
    return _run(_config(tmp_path_factory.mktemp("wear"), "wear", wear=True))


@pytest.fixture(scope="module")
def healthy(tmp_path_factory):
    return _run(_config(tmp_path_factory.mktemp("healthy"), "healthy", wear=False))


def test_a_wearing_pump_raises_health_gain_after_the_crossing_not_before(wearing):
    _, hist = wearing
    raised = hist.raised("gain")
    assert raised, "the wearing pump never raised health:gain"
    assert CROSSING < raised[0] < CROSSING + 400.0
    assert len(raised) == 1  # one alarm, no chatter
    assert not hist.raised("dead_time")
    assert not hist.raised("lag")
    alarm = next(a for a in hist.alarms if a.state == "unack")
    assert alarm.text.startswith("health:gain unack medium: pump gain")


def test_the_estimates_follow_the_twins_true_gain_and_dead_time(wearing, healthy):
    for s, hist in (wearing, healthy):
        model = s.scenario.simulated_model
        valid = [e for e in hist.estimates if e.valid]
        assert len(valid) >= 30
        for e in valid:
            # the estimate is a window's (120 s, weighted by the setpoint's edges): against
            # the truth of the last two windows, the span a drift of 1 %/min moves it in that
            truth = [s.faults.wear(e.t - lag) if s.faults is not None else (1.0, 0.0)
                     for lag in (0.0, 240.0)]
            gains = [g * model.dc_gain for g, _ in truth]
            assert min(gains) - 0.01 <= e.gain <= max(gains) + 0.01, e
            assert e.dead_time == pytest.approx(model.dead_time + truth[0][1], abs=0.1)


def test_a_healthy_noisy_run_raises_no_health_alarm(healthy):
    _, hist = healthy
    assert hist.alarms == ()
    assert all(abs(e.gain_rel) < 0.02 for e in hist.estimates if e.valid)


def test_gluedose_health_shows_the_trend_and_the_latest_estimate(wearing, capsys):
    s, hist = wearing
    db = s.out / "history.sqlite"
    assert main(["health", str(db), "--bucket", "300"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].split()[:4] == ["from", "t", "[s]", "to"]
    rows = [line.split() for line in out[3:] if line and line[0].isdigit()]
    assert [r[0] for r in rows] == ["0", "300", "600", "900", "1200"]
    gains = [float(r[3]) for r in rows]
    assert gains[-1] < gains[1] - 0.1  # the trend shows the wear
    bucket = int(hist.raised("gain")[0] // 300) * 300
    assert [r[-1] for r in rows if r[0] == str(bucket)] == ["gain"]  # when it was raised
    latest = next(line for line in out if line.startswith("latest"))
    assert "±" in latest
    assert "dead time" in latest
    assert main(["health", str(db), "--bucket", "-1"]) == 2
    assert "--bucket must be a positive number" in capsys.readouterr().err
    assert main(["health", str(db), "--run", "9"]) == 2
    assert "no run 9" in capsys.readouterr().err


def test_health_can_be_turned_off(tmp_path):
    s = build_settings(_config(tmp_path, "off", wear=False, extra="enabled = false\n"),
                       duration=20.0)
    assert not s.health.enabled
    asyncio.run(run_async(s, asyncio.Event()))
    db = sqlite3.connect(s.out / "history.sqlite")
    assert db.execute("select count(*) from events where kind = 'health'").fetchone() == (0,)


@pytest.mark.parametrize(("extra", "what"), [
    ("gain_limit = -0.1\n", "[health]: gain_limit must be a positive number, got -0.1"),
    ("windw = 10\n", "[health]: unknown key(s) ['windw']"),
    ("enabled = 1\n", "[health].enabled must be true or false"),
    ("decimation = 0.5\n", "[health].decimation must be an integer >= 1"),
    ("confidence = 2\n", "[health]: confidence must be a number in (0.5, 1)"),
])
def test_a_wrong_health_field_is_refused_naming_the_key(tmp_path, extra, what):
    with pytest.raises(ConfigError) as exc:
        build_settings(_config(tmp_path, "bad", wear=False, extra=extra))
    assert what in str(exc.value)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(("entry", "what"), [
    ({"kind": "wear", "start": 1.0}, "needs gain_per_hour"),
    ({"kind": "wear", "start": 1.0, "gain_per_hour": "x"}, "gain_per_hour must be a number"),
    ({"kind": "wear", "start": -1.0, "gain_per_hour": -0.1}, "start"),
    ({"kind": "wear", "start": 1.0, "value": 2.0, "gain_per_hour": 0.1}, "unknown key(s)"),
    ({"kind": "wear", "gain_per_hour": 0.1}, "missing required key 'start'"),
    ({"kind": "wear", "start": 0.0, "duration": 0.0, "dead_time_per_hour": 0.1}, "duration"),
])
def test_a_wrong_wear_fault_is_refused(entry, what):
    with pytest.raises(ConfigError) as exc:
        parse_faults({"fault": [entry]}, "f.toml")
    assert what in str(exc.value)
    assert "f.toml: [[fault]][0]" in str(exc.value)


def test_wear_drifts_from_its_start_and_holds_after_its_duration():
    sched = parse_faults({"fault": [{"kind": "wear", "start": 3600.0, "duration": 7200.0,
                                     "gain_per_hour": -0.05, "dead_time_per_hour": 0.25}]})
    assert sched.wear(0.0) == (1.0, 0.0)
    assert sched.wear(3600.0 + 1800.0) == pytest.approx((0.975, 0.125))
    assert sched.wear(3600.0 * 10) == pytest.approx((0.9, 0.5))  # held after start + duration
