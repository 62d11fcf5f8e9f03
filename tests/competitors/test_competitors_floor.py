"""The competitors table's floor column: every row's IAE as a ratio to the scenario's floor."""

import pytest

from gluedose.experiments.benchmark import evaluate
from gluedose.experiments.competitors import (
    CONSTRAINED_VARIANTS,
    VARIANTS,
    _floor,
    markdown_table,
    verdicts,
)
from gluedose.experiments.floor import solve_floor
from gluedose.simulation import controller_for, parse_scenario

SHORT = parse_scenario({
    "name": "short",
    "run": {"dt": 0.05, "duration": 60.0},
    "plant": {"num": [0.01578], "den": [1.0, 0.276, 0.01578], "dead_time": 3.73},
    "actuator": {"u_min": -15.0, "u_max": 35.0},
    "reference": {"shape": "step", "high": 10.0},
    "disturbance": {"steps": [{"time": 30.0, "size": 5.0}]},
})


def test_each_row_gets_its_iae_over_the_floor_and_the_table_shows_it():
    bench = {k: evaluate(SHORT, k).metrics for k in ("improved", "pi-simc")}
    bench["fsp-pi"] = {"refused": "no model"}
    fl = _floor(SHORT, bench, lambda _m: None)
    assert fl["iae_floor"] == pytest.approx(solve_floor(SHORT).iae)
    for k in ("improved", "pi-simc"):
        assert bench[k]["iae_to_floor"] == pytest.approx(bench[k]["iae"] / fl["iae_floor"])
        assert bench[k]["iae_to_floor"] >= 1.0
    assert "iae_to_floor" not in bench["fsp-pi"]
    study = {"kinds": ["improved", "fsp-pi"], "reference_kinds": ["pi-simc"], "variants": {},
             "scenarios": {"short": {"benchmark": bench, "robustness": {}, "floor": fl}}}
    v = verdicts(study)["short"]
    assert v["improved_to_floor"] == pytest.approx(bench["improved"]["iae_to_floor"])
    table = markdown_table(study)
    assert f"IAE floor {fl['iae_floor']:.1f}" in table
    assert f"| improved | {bench['improved']['iae']:.1f} | " \
           f"{bench['improved']['iae_to_floor']:.3f} |" in table
    assert "| fsp-pi | no model |" in table


def test_the_constrained_mpc_is_a_variant_that_designs():
    assert CONSTRAINED_VARIANTS["mpc-constrained"][0] == "mpc"
    assert "mpc-constrained" in VARIANTS
    kind, params = VARIANTS["mpc-constrained"]
    ctrl = controller_for(SHORT.override("controller", {"kind": kind, **params}), kind)
    for k, v in params.items():
        assert ctrl.parameters[k] == v
