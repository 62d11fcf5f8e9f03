"""A benchmark designs each controller once; its servo run equals one with its own design."""

import numpy as np

import gluedose.simulation._engine as engine
from gluedose.experiments.benchmark import benchmark, check_kinds, evaluate
from gluedose.simulation import controller_for, load_scenario, simulate


def short():
    return load_scenario("plant-scale-noise").override("run.duration", 60.0)


def counting(monkeypatch):
    calls = []
    real = engine.make_controller

    def make(kind, params=None, ctx=None):
        calls.append(kind)
        return real(kind, params, ctx)

    monkeypatch.setattr(engine, "make_controller", make)
    return calls


def test_benchmark_designs_each_kind_once(monkeypatch):
    calls = counting(monkeypatch)
    sc = short()
    runs = benchmark(sc, ["pi-simc", "smith-pi"])
    assert calls == ["pi-simc", "smith-pi"]
    assert [r.kind for r in runs] == ["pi-simc", "smith-pi"]
    calls.clear()
    ctrls = check_kinds(sc, ["pi-simc"])
    benchmark(sc, ["pi-simc"], controllers=ctrls)  # the CLI's path: the check's designs
    assert calls == ["pi-simc"]


def test_the_servo_run_of_a_reused_design_is_that_of_a_fresh_one():
    sc = short()
    run = evaluate(sc, "improved")
    fresh = simulate(sc, servo=True,
                     controller=controller_for(sc.without_disturbance_and_noise(), "improved"))
    np.testing.assert_array_equal(run.servo.u, fresh.u)
    np.testing.assert_array_equal(run.servo.y, fresh.y)
