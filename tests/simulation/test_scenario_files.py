"""Scenario parsing: the built-ins load, and every bad input names the file, key and value."""

import math

import pytest

from gluedose.errors import ConfigError
from gluedose.simulation import builtin_names, load_scenario

GOOD = """
name = "t"
[run]
dt = 0.01
duration = 10.0
seed = 1
[plant]
num = [0.01578]
den = [1.0, 0.276, 0.01578]
dead_time = 3.73
[actuator]
u_min = -15.0
u_max = 35.0
[reference]
shape = "square"
low = 0.0
high = 10.0
period = 4.0
[controller]
kind = "pi-simc"
"""


def write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", builtin_names())
def test_builtins_load(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.run.steps > 0


def test_plant_scale_figures():
    """The plant-scale figures of src/gluedose/scenarios/plant-scale.toml."""
    sc = load_scenario("plant-scale")
    assert (sc.run.dt, sc.run.duration, sc.run.steps) == (0.01, 400.0, 40000)
    assert sc.plant_model.dead_time == 3.73
    assert (sc.actuator.u_min, sc.actuator.u_max) == (-15.0, 35.0)
    assert sc.disturbance.steps == ((200.0, 5.0),)


def test_good_file_and_controller_model(tmp_path):
    sc = load_scenario(write(tmp_path, GOOD + "[controller.model]\ndead_time = 5.0\n"))
    assert sc.design_model.dead_time == 5.0
    assert sc.plant_model.dead_time == 3.73
    assert sc.controller.kind == "pi-simc"


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("dt = 0.01", "dt = 0.0", "dt"),
        ("dt = 0.01", "dt = -1.0", "dt"),
        ("dt = 0.01", "dt = nan", "dt"),
        ("dt = 0.01", 'dt = "fast"', "dt"),
        ("dead_time = 3.73", "dead_time = -0.5", "dead_time"),
        ("u_min = -15.0", "u_min = 40.0", "u_min"),
        ("seed = 1", "seed = 1.5", "seed"),
        ("[run]", "[runn]", "runn"),
        ("seed = 1", "seed = 1\nsetpiont = 3", "setpiont"),
        ('shape = "square"', 'shape = "sine"', "shape"),
        ("high = 10.0", "high = inf", "high"),
        ("num = [0.01578]", "num = [0.01578, 1.0, 2.0]", "strictly proper"),
        ("den = [1.0, 0.276, 0.01578]", "den = [1.0, nan]", "den"),
        ("period = 4.0", "period = 0", "period"),
    ],
)
def test_bad_values_name_file_and_key(tmp_path, old, new, key):
    path = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert str(path) in msg
    assert key in msg
    assert "\n" not in msg


def test_broken_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_scenario(write(tmp_path, "[run\ndt = 1"))
    with pytest.raises(ConfigError, match="no such scenario"):
        load_scenario(tmp_path / "missing.toml")


def test_disturbance_records_are_checked(tmp_path):
    text = GOOD + "[disturbance]\nsines = [{ amplitude = 1.0, omegaa = 2.0 }]\n"
    with pytest.raises(ConfigError, match="omegaa"):
        load_scenario(write(tmp_path, text))


def test_override_revalidates():
    sc = load_scenario("paper-scale")
    assert sc.override("plant.model", "transfer-function").plant_kind == "transfer-function"
    with pytest.raises(ConfigError, match="dt"):
        sc.override("run.dt", -1.0)


def test_servo_variant_is_clean():
    sc = load_scenario("plant-scale-noise").without_disturbance_and_noise()
    assert sc.disturbance.sines == ()
    assert sc.disturbance.steps == ()
    assert sc.measurement_noise_std == 0.0
    assert sc.reference.noise_std == 0.0
    assert math.isfinite(sc.actuator.u_max)


def test_a_run_too_large_for_memory_is_refused_up_front(tmp_path, monkeypatch, capsys):
    """duration = 1e7 s at dt = 0.01 (1e9 samples, ~190 GiB) exits 2 with one line saying
    what it would need and what is free, before anything is written (numpy's
    _ArrayMemoryError traceback, exit 1, before); the free memory is pinned for the test."""
    from gluedose.cli.__main__ import main

    monkeypatch.setenv("GLUEDOSE_MEMORY_LIMIT", str(2**30))
    path = write(tmp_path, GOOD.replace("duration = 10.0", "duration = 1e7"))
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "would need about 186 GiB of memory, 1 GiB is free" in err
    assert err.count("\n") == 1
    assert not out.exists()
    load_scenario(write(tmp_path, GOOD))  # an ordinary run is not refused
