"""Sweeps: the points, the plant perturbations, and identical results however they run."""

import math

import pytest

from gluedose.errors import ConfigError
from gluedose.experiments.sweep import (
    apply_point,
    make_tasks,
    parse_vary,
    run_tasks,
    sample_points,
)
from gluedose.simulation import load_scenario


def short():
    return load_scenario("plant-scale-noise").override("run.duration", 120.0)


@pytest.mark.parametrize(
    "text", ["plant.dead_time", "plant.dead_time=1", "plant.dead_time=a:b", "x=1:2",
             "plant.dead_time=3:1", "plant.dead_time=nan:1"],
)
def test_bad_vary_is_a_config_error(text):
    with pytest.raises(ConfigError, match="--vary"):
        parse_vary(text)


def test_points_are_seeded_and_within_range():
    v = [parse_vary("plant.dead_time=2.6:4.8"), parse_vary("controller.kc=0.5:1.5")]
    a, b = sample_points(v, 50, seed=3), sample_points(v, 50, seed=3)
    assert a == b
    assert all(2.6 <= p["plant.dead_time"] <= 4.8 and 0.5 <= p["controller.kc"] <= 1.5 for p in a)
    assert len(sample_points(v, 4, grid=True)) == 16


def test_scale_keys_change_the_plant_not_the_model():
    sc, params = apply_point(short(), {"plant.gain_scale": 1.2, "plant.tau1_scale": 0.8,
                                       "plant.dead_time_scale": 1.3, "controller.kc": 2.0})
    assert sc.plant_model.dc_gain == pytest.approx(1.2)
    nominal = short().plant_model.time_constants()
    taus = sc.plant_model.time_constants()
    assert taus[0] == pytest.approx(0.8 * nominal[0]) or taus[1] == pytest.approx(0.8 * nominal[0])
    assert sc.plant_model.dead_time == pytest.approx(1.3 * 3.73)
    assert sc.design_model.dead_time == 3.73
    assert sc.design_model.dc_gain == pytest.approx(1.0)
    assert params == {"kc": 2.0}


def test_threads_and_dask_give_identical_rows():
    distributed = pytest.importorskip("distributed")
    sc = short()
    points = sample_points([parse_vary("plant.dead_time=3:4.5")], 6, seed=1)
    tasks = make_tasks(sc, "pi-simc", points, chunk=2)
    one = run_tasks(tasks, workers=1)
    two = run_tasks(tasks, workers=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dask_rows = run_tasks(tasks, scheduler=cluster.scheduler_address)

    def same(a, b):
        assert a.keys() == b.keys()
        for k in a:
            va, vb = a[k], b[k]
            assert va == vb or (isinstance(va, float) and math.isnan(va) and math.isnan(vb)), k

    for a, b, c in zip(one, two, dask_rows, strict=True):
        same(a, b)
        same(a, c)
