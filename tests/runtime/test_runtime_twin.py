"""The twin without a network: faults, pump-stuck, watchdog, plant clock, fault files."""

import math

import pytest

from gluedose.errors import ConfigError
from gluedose.runtime._faults import load_faults, parse_faults
from gluedose.runtime._twin import Twin
from gluedose.simulation import load_scenario, scenario_signals


class Wall:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def schedule(*faults):
    keys = ("kind", "start", "duration", "value")
    return parse_faults({"fault": [{k: v for k, v in zip(keys, f, strict=False) if v is not None}
                                   for f in faults]})


@pytest.fixture
def sc():
    return load_scenario("plant-scale-noise")


def test_plant_clock_starts_at_the_first_command_and_runs_at_speed(sc):
    wall = Wall()
    twin = Twin(sc, speed=4.0, wall=wall)
    wall.t += 5.0
    assert twin.time == 0.0  # at rest until commanded
    twin.command(1.0)
    wall.t += 0.5
    assert twin.time == pytest.approx(2.0)


def test_flowmeter_reads_true_output_plus_the_scenario_noise_sample(sc):
    twin = Twin(sc, lockstep=True)
    noise = scenario_signals(sc).noise
    twin.command(10.0)
    twin.advance_to(5.0)
    assert twin.measure() == twin.true_output() + noise[500]


@pytest.mark.parametrize(("kind", "value", "check"), [
    ("nan", None, math.isnan),
    ("out-of-range", 1e4, lambda v: v == 1e4),
    ("spike", 20.0, lambda v: v > 15.0),
    ("offset", 1.0, lambda v: 0.5 < v < 1.5),
])
def test_pv_faults_act_only_in_their_window(sc, kind, value, check):
    twin = Twin(sc, schedule((kind, 1.0, 0.5, value)), lockstep=True)
    twin.advance_to(0.99)
    assert not check(twin.measure())
    twin.advance_to(1.2)
    assert check(twin.measure())
    twin.advance_to(1.5)
    assert not check(twin.measure())
    rep = twin.report()["faults"][0]
    assert rep["applied"]
    assert rep["hits"] == 1
    assert rep["first_seen"] == pytest.approx(1.2)


def test_frozen_repeats_the_reading_of_its_start(sc):
    twin = Twin(sc, schedule(("frozen", 1.0, 1.0)), lockstep=True)
    twin.command(30.0)
    twin.advance_to(1.0)
    first = twin.measure()
    twin.advance_to(1.9)
    assert twin.measure() == first
    twin.advance_to(2.1)
    assert twin.measure() != first


def test_pump_stuck_ignores_commands(sc):
    twin = Twin(sc, schedule(("pump-stuck", 1.0, 1.0)), lockstep=True)
    twin.command(5.0)
    twin.advance_to(1.0)
    twin.command(20.0)
    assert twin.pump == 5.0
    twin.advance_to(2.0)
    twin.command(20.0)
    assert twin.pump == 20.0


def test_watchdog_drives_the_pump_safe_and_records_the_trip(sc):
    wall = Wall()
    twin = Twin(sc, watchdog=1.0, wall=wall, u_safe=0.0)
    twin.command(12.0)
    wall.t += 0.9
    twin.poll()
    assert not twin.tripped
    assert twin.pump == 12.0
    wall.t += 0.2
    twin.poll()
    assert twin.tripped
    assert twin.pump == 0.0
    assert len(twin.log.watchdog_trips) == 1
    assert twin.log.watchdog_trips[0]["command_age"] == pytest.approx(1.1)
    twin.command(3.0)
    assert not twin.tripped
    assert twin.pump == 3.0
    assert len(twin.log.watchdog_clears) == 1


def test_commands_are_clipped_to_the_pump_and_nan_is_refused(sc):
    twin = Twin(sc, lockstep=True)
    twin.command(1e6)
    assert twin.pump == sc.actuator.u_max
    twin.command(math.nan)
    assert twin.pump == sc.actuator.u_max


def test_link_state_follows_the_schedule(sc):
    twin = Twin(sc, schedule(("link-down", 1.0, 1.0), ("slow", 3.0, 1.0, 0.2)), lockstep=True)
    assert twin.link_state() == (False, 0.0)
    twin.advance_to(1.5)
    assert twin.link_state() == (True, 0.0)
    twin.advance_to(3.5)
    assert twin.link_state() == (False, 0.2)


@pytest.mark.parametrize(("text", "match"), [
    ('[[fault]]\nkind = "melt"\nstart = 1\nduration = 1\n', r"\[\[fault\]\]\[0\]\.kind"),
    ('[[fault]]\nkind = "nan"\nstart = 1\nduration = 0\n', "duration must be a positive"),
    ('[[fault]]\nkind = "nan"\nstart = 1\nduration = 1\nvalue = 2\n', "takes no value"),
    ('[[fault]]\nkind = "nan"\nstart = 1\nlength = 1\n', r"unknown key\(s\) \['length'\]"),
    ('[[fault]]\nkind = "slow"\nstart = 1\nduration = 1\nvalue = -1\n', "delay"),
    ('[[fault]]\nkind = "nan"\nstart = -1\nduration = 1\n', "start must be a finite number >= 0"),
    ('[[fault]]\nkind = "nan"\nduration = 1\n', "missing required key 'start'"),
    ("fault = 3\n", "list of tables"),
    ("[[faults]]\nkind = 1\n", r"unknown table\(s\) or key\(s\) \['faults'\]"),
    ("[[fault]\n", "invalid TOML"),
])
def test_bad_fault_files_name_file_entry_and_key(tmp_path, text, match):
    f = tmp_path / "faults.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match) as err:
        load_faults(f)
    assert str(f) in str(err.value)


def test_missing_fault_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_faults(tmp_path / "nope.toml")
