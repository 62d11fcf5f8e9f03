"""The line's loops: every registered kind (a kind without a compiled kernel too), designed from
the scenario's ``[controller.model]`` when the pumps' true plant differs from it."""

import dataclasses

import numpy as np
import pytest

from gluedose.controllers import DesignContext, make_controller
from gluedose.experiments.line_benchmark import line_benchmark
from gluedose.line import parse_line_scenario, simulate_line
from gluedose.plants import PAPER_DEAD_TIME, PAPER_DEN, PAPER_NUM, LinearModel
from gluedose.simulation import read_document


def mismatched_doc():
    """The built-in shift's core layer for 60 s, its pumps' true plant 40 % more dead time and
    20 % more gain than the design model (Eq. (4)) the controllers are given."""
    doc, _ = read_document("line-shift", "line")
    doc["name"] = "mismatched"
    doc["run"].update(duration=60.0, warm_up=40.0, seed=5)
    doc["layers"].pop("surface")
    for key in ("recipe_changes", "refills", "faults"):
        doc.pop(key, None)
    doc["layers"]["core"]["belt"].pop("changes")
    doc["loop"] = {"num": [0.018936], "den": list(PAPER_DEN), "dead_time": 5.222}
    doc["controller"]["model"] = {"num": list(PAPER_NUM), "den": list(PAPER_DEN),
                                  "dead_time": PAPER_DEAD_TIME}
    doc["preview"] = {"lead": 6.0}
    return doc


NOMINAL = LinearModel(PAPER_NUM, PAPER_DEN, PAPER_DEAD_TIME)


@pytest.fixture(scope="module")
def scenario():
    return parse_line_scenario(mismatched_doc(), "mismatched.toml")


@pytest.mark.parametrize("kind", ["pi-simc", "smith-pi", "improved"])
def test_another_kind_is_designed_from_the_design_model(scenario, kind):
    sc = scenario.with_controller(kind)
    assert sc.controller.model == NOMINAL
    assert sc.loop_model.dead_time == pytest.approx(5.222)
    ctx = sc.design_context()
    assert ctx.model == NOMINAL
    nominal = make_controller(kind, {}, DesignContext(model=NOMINAL, dt=0.1, u_min=ctx.u_min,
                                                      u_max=ctx.u_max, time_scale=80.0))
    true = make_controller(kind, {}, dataclasses.replace(ctx, model=sc.loop_model))
    got = make_controller(kind, {}, ctx)
    assert dict(got.parameters) == dict(nominal.parameters)
    assert dict(got.parameters) != dict(true.parameters)  # the test can tell them apart


def test_the_loops_run_the_design_models_controller(scenario):
    sc = scenario.with_controller("smith-pi")
    res = simulate_line(sc, compare=False)
    assert res.controller_parameters == dict(
        make_controller("smith-pi", {}, sc.design_context()).parameters)
    # designed from the true plant instead, the loop does something else
    told = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, model=None))
    other = simulate_line(told, compare=False)
    assert not np.array_equal(res.preview.layers["core"].u, other.preview.layers["core"].u)


def test_a_kind_without_a_compiled_kernel_runs_on_the_line(scenario):
    sc = scenario.with_controller("mpc")
    res = simulate_line(sc, compare=False)
    lr = res.preview.layers["core"]
    assert lr.controller_nonfinite_samples == 0
    assert np.all(np.isfinite(lr.flow))
    assert abs(lr.metrics.resin_ratio_error_pct) < 5.0


def test_the_comparison_runs_mpc_beside_a_compiled_kind(scenario):
    bench = line_benchmark(scenario, ["pi-simc", "mpc"])  # what --controllers runs
    assert set(bench["kinds"]) == {"pi-simc", "mpc"}
    for kind, rec in bench["kinds"].items():
        assert np.isfinite(rec["layers"]["core"]["resin_ratio_mad_pct"]), kind
    assert bench["kinds"]["mpc"]["parameters"] != bench["kinds"]["pi-simc"]["parameters"]
