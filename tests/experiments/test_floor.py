"""gluedose floor: the LP floor against exact analytic minima and every controller's IAE."""

import json
import math

import numpy as np
import pytest

from gluedose.cli.__main__ import main
from gluedose.experiments.benchmark import evaluate
from gluedose.experiments.floor import floor, solve_floor
from gluedose.metrics import compute_metrics
from gluedose.simulation import parse_scenario

K, T, TAU, DT = 1.5, 2.0, 0.5, 0.1  # first order K/(Ts+1)·e^(−τs) at h = 0.1 s: D = 5 samples
D = 5


def first_order(*, u_max=math.inf, rate_max=None, steps=(), high=2.0, duration=12.0, shape="step",
                period=None):
    act = {"u_min": -math.inf if math.isinf(u_max) else -u_max, "u_max": u_max}
    if rate_max is not None:
        act["rate_max"] = rate_max
    ref = {"shape": shape, "high": high, "low": 0.0}
    if period is not None:
        ref["period"] = period
    return parse_scenario({
        "name": "first-order",
        "run": {"dt": DT, "duration": duration},
        "plant": {"num": [K], "den": [T, 1.0], "dead_time": TAU},
        "actuator": act,
        "reference": ref,
        "disturbance": {"steps": [{"time": t, "size": s} for t, s in steps]},
    })


def test_unlimited_first_order_step_floor_is_the_step_times_dead_time_plus_one_sample():
    # with an unlimited pump the output reaches r one sample after the dead time and stays
    # (a first-order ZOH plant is deadbeat in one sample): IAE = r·(D + 1)·h
    sc = first_order(steps=[(4.0, 3.0)])
    full, servo = solve_floor(sc), solve_floor(sc, servo=True)
    assert servo.iae == pytest.approx(2.0 * (D + 1) * DT, rel=1e-6)
    # d enters with u: an unlimited pump cancels it exactly, so it costs nothing
    assert full.iae == pytest.approx(servo.iae, rel=1e-6)
    assert np.allclose(full.y[D + 1 :], 2.0, atol=1e-6)


def test_saturated_first_order_floor_is_full_pump_until_the_crossing():
    # u ≤ u_max: every output sample is at most the full-pump response y_k = K·u_max·(1 − φ^(k−D)),
    # and full pump until y would pass r, then landing on r and holding it, reaches that bound at
    # every sample at once, so the floor is Σ max(r − y_k, 0)·h exactly
    u_max, r = 2.0, 2.0
    sc = first_order(u_max=u_max, high=r)
    k = np.arange(sc.run.steps)
    phi = math.exp(-DT / T)
    y_full = np.where(k > D, K * u_max * (1.0 - phi ** np.maximum(k - D, 0)), 0.0)
    expected = float(np.sum(np.maximum(r - y_full, 0.0)) * DT)
    got = solve_floor(sc)
    assert got.iae == pytest.approx(expected, rel=1e-6)
    assert got.u.max() <= u_max


def test_rate_limit_holds_and_only_raises_the_floor():
    free = solve_floor(first_order(u_max=4.0))
    ramped = solve_floor(first_order(u_max=4.0, rate_max=5.0))
    assert np.max(np.abs(np.diff(np.concatenate([[0.0], ramped.u])))) <= 5.0 * DT * (1 + 1e-9)
    assert ramped.iae > free.iae + 0.1


def test_a_disturbance_beyond_the_pump_only_adds_error():
    # r = 2 needs u = 4/3; a −3 step from t = 4 s needs 4.33 > u_max = 3. Before the step every
    # output is at most the full-pump response (the servo floor reaches that bound, then holds r
    # at no error); once the step reaches the output (sample 40 + D + 1 = 46) the plant's input
    # is ≤ 0, so y_(45+m) ≤ K·u_max·φ^m and the error is at least 2 − K·u_max·φ^m
    sc = first_order(u_max=3.0, steps=[(4.0, -3.0)])
    full, servo = solve_floor(sc), solve_floor(sc, servo=True)
    phi = math.exp(-DT / T)
    m = np.arange(1, sc.run.steps - 45)
    after = float(np.sum(np.maximum(0.0, 2.0 - K * 3.0 * phi**m)) * DT)
    assert after > 5.0
    assert full.iae - servo.iae >= after * (1 - 1e-9)


def test_knowing_the_edges_in_advance_only_lowers_the_floor():
    sc = first_order(u_max=3.0, shape="square", period=8.0, duration=16.0, steps=[(6.0, 0.5)])
    causal = solve_floor(sc)
    ahead = solve_floor(sc, preview=True)
    assert causal.stages == 4
    assert ahead.iae < causal.iae - 0.1
    # the causal floor is above the benchmark's dead-time bound, the preview floor need not be
    assert causal.iae >= floor(sc)["iae_lower_bound"]


PLANT_SCALE_SHORT = {
    "name": "plant-scale-short",
    "run": {"dt": 0.05, "duration": 120.0},
    "plant": {"num": [0.01578], "den": [1.0, 0.276, 0.01578], "dead_time": 3.73},
    "actuator": {"u_min": -15.0, "u_max": 35.0},
    "reference": {"shape": "square", "low": 0.0, "high": 10.0, "period": 120.0},
    "disturbance": {
        "sines": [{"amplitude": 1.0, "omega": 0.0225, "phase": 0.0}],
        "steps": [{"time": 30.0, "size": 5.0}],
    },
}


@pytest.fixture(scope="module")
def short_floors():
    sc = parse_scenario(PLANT_SCALE_SHORT)
    return sc, solve_floor(sc).iae, solve_floor(sc, servo=True).iae


@pytest.mark.parametrize("kind", ["pi-simc", "pid-simc", "smith-pi", "pid-2dof", "fsp-pi",
                                  "adrc", "improved", "mpc"])
def test_no_controller_beats_the_floor(kind, short_floors):
    sc, full, servo = short_floors
    run = evaluate(sc, kind)
    assert full <= run.metrics["iae"]
    assert servo <= compute_metrics(run.servo)["iae"]


def _floor_cli(tmp_path, toml):
    path = tmp_path / "sc.toml"
    path.write_text(toml)
    return main(["floor", str(path), "--out", str(tmp_path / "o")])


def test_cli_prints_both_floors_and_writes_floor_json(tmp_path, capsys):
    assert _floor_cli(tmp_path, (
        '[run]\ndt = 0.1\nduration = 12.0\n[plant]\nnum = [1.5]\nden = [2.0, 1.0]\n'
        'dead_time = 0.5\n[actuator]\nu_min = -3.0\nu_max = 3.0\n[reference]\nshape = "step"\n'
        'high = 2.0\n[disturbance]\nsteps = [{ time = 4.0, size = -1.0 }]\n')) == 0
    doc = json.loads((tmp_path / "o" / "floor.json").read_text())
    out = capsys.readouterr().out
    assert f"IAE floor {doc['iae_floor']:.1f}" in out
    assert f"{doc['iae_floor_servo']:.1f}" in out
    assert doc["iae_floor_servo"] <= doc["iae_floor"]
    assert (doc["levels"], doc["samples"]) == (1, 120)


def test_cli_refuses_a_floor_beyond_the_engine_without_pump_limits(tmp_path, capsys):
    # the paper's third-order model at 1 ms without limits: the deadbeat optimum needs ≈ 5e12
    assert _floor_cli(tmp_path, (
        '[run]\ndt = 0.001\nduration = 0.1\n[plant]\nnum = [0.004]\n'
        'den = [1.0, 0.544, 0.09, 0.004]\ndead_time = 0.0\n'
        '[reference]\nshape = "step"\nhigh = 10.0\n')) == 2
    err = capsys.readouterr().err
    assert "give [actuator] u_min and u_max" in err
    assert err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_cli_refuses_a_missing_scenario_in_one_line(tmp_path, capsys):
    assert main(["floor", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gluedose floor: error:")
    assert "nope.toml" in err
    assert "\n" not in err
    assert not (tmp_path / "o").exists()
