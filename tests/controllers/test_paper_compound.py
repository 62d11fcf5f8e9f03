"""The paper's compound controller (TD + NNSO + SMC, kind ``paper-compound``) on its own scale.

Facts of docs/paper.md, each checked by a closed-loop run of the built-in scenarios:
with the paper's §4 parameters the loop is stable on the Eq. (5)/(6) model (paper-scale) but
needs |u| of millions; it diverges on the true dead-time plant (delay margin ≈ 10 ms against
3.73 s); the printed signs of Eq. (33) diverge within a fraction of a second; the forward-Euler
observer is stable at h = 1 ms and not at 2 ms, the current estimator is stable at 10 ms.
"""

import json

import numpy as np
import pytest

from gluedose.cli.__main__ import main
from gluedose.controllers import DesignContext, make_controller
from gluedose.errors import ConfigError
from gluedose.metrics import compute_metrics
from gluedose.plants import LinearModel, paper_plant
from gluedose.simulation import load_scenario, simulate


@pytest.fixture(scope="module")
def paper_scale():
    return load_scenario("paper-scale")


@pytest.fixture(scope="module")
def nominal(paper_scale):
    """The default run, with the TD output v1 and ŝ recorded through the engine's probe."""
    rec = np.zeros((paper_scale.run.steps, 2))

    def probe(k, ctrl, _px):
        sig = ctrl.signals()
        rec[k] = sig["yd"], sig["s"]

    res = simulate(paper_scale, "paper-compound", probe=probe)
    servo = simulate(paper_scale, "paper-compound", servo=True)
    return res, rec, compute_metrics(res, servo), servo


def test_stable_on_the_paper_model_and_tracks_the_td_output(nominal):
    res, rec, metrics, _ = nominal
    assert res.diverged_at is None
    assert metrics["verdict"] == "stable"
    after = res.t >= 1.0
    assert np.max(np.abs(res.y - rec[:, 0])[after]) < 0.05


def test_needs_an_enormous_input(nominal):
    _, _, metrics, servo = nominal
    assert metrics["peak_abs_u"] > 1e5
    # against tens at the end of every level of the clean servo run (static u = r = 10)
    level_end = (servo.t % 2.0) > 1.9
    assert np.max(np.abs(servo.u[level_end])) < 100.0


def test_reports_the_paper_parameters(nominal):
    p = nominal[0].parameters
    assert (p["c1"], p["c2"], p["kg"]) == (50.0, 15.0, 150.0)
    assert (p["beta"], p["eps"], p["rho"], p["eta"], p["kappa"]) == (
        [3.0, 3.0, 1.0],
        0.001,
        100.0,
        300.0,
        600.0,
    )
    assert p["centres"] == [-6.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 6.0]
    assert p["a"] == [0.544, 0.09, 0.004]
    assert p["b"] == 0.004
    assert p["design_model"]["dead_time"] == 0.0
    assert p["observer_gain_L"] == pytest.approx([3e3, 3e6, 1e9])


def test_diverges_on_the_true_dead_time_plant(paper_scale):
    res = simulate(paper_scale.override("plant.model", "transfer-function"), "paper-compound")
    assert res.diverged_at is not None


def test_printed_signs_of_eq33_diverge_within_half_a_second(paper_scale):
    res = simulate(paper_scale, "paper-compound", {"paper_signs": True})
    assert res.diverged_at is not None
    assert res.diverged_at < 0.5


def test_euler_observer_diverges_at_two_milliseconds(paper_scale):
    res = simulate(paper_scale.override("run.dt", 0.002), "paper-compound",
                   {"discretisation": "euler"})
    assert res.diverged_at is not None


def test_current_estimator_is_stable_at_ten_milliseconds(paper_scale):
    sc = paper_scale.override("run.dt", 0.01)
    params = {"discretisation": "current"}
    res = simulate(sc, "paper-compound", params)
    servo = simulate(sc, "paper-compound", params, servo=True)
    assert res.diverged_at is None
    assert compute_metrics(res, servo)["verdict"] == "stable"


def test_cli_reports_the_dead_time_divergence_cleanly(tmp_path, capsys):
    from importlib import resources

    text = (resources.files("gluedose") / "scenarios" / "paper-scale.toml").read_text()
    text = text.replace('model = "paper-approx"', 'model = "transfer-function"')
    path = tmp_path / "paper-dead-time.toml"
    path.write_text(text + '\n[controller]\nkind = "paper-compound"\n')
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 0
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["verdict"] == "diverged"
    assert metrics["diverged_at"] is not None
    assert "diverged" in capsys.readouterr().err


def test_model_coefficients_need_a_third_order_model():
    ctx = DesignContext(model=LinearModel((1.0,), (1.0, 1.0, 1.0, 1.0, 1.0)), dt=0.001)
    with pytest.raises(ConfigError, match="third-order"):
        make_controller("paper-compound", {"coefficients": "model"}, ctx)


def test_model_coefficients_are_the_exact_expansion():
    ctx = DesignContext(model=paper_plant(), dt=0.001, time_scale=2.0)
    p = make_controller("paper-compound", {"coefficients": "model"}, ctx).parameters
    expansion = np.polymul([1.0, 0.276, 0.01578], [3.73, 1.0]) / 3.73
    assert p["a"] == pytest.approx(list(expansion[1:]), rel=1e-12)
    assert p["b"] == pytest.approx(0.01578 / 3.73, rel=1e-12)
