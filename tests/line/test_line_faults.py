"""The line's fault schedule beyond the barrels: a stuck agitator, an empty tank, a drifting belt
scale, a frozen flowmeter (the physics of ``gluedose line`` and the twin)."""

import dataclasses

import numpy as np
import pytest

from gluedose.errors import ConfigError
from gluedose.line import parse_line_scenario, simulate_line
from gluedose.simulation import read_document


def doc_with(faults, duration=420.0, core_initial=1010.0):
    """The built-in shift for ``duration`` s, the core case just above its low level (a batch
    starts at once), its own events replaced by ``faults``."""
    doc, _ = read_document("line-shift", "line")
    doc["run"].update(duration=duration, warm_up=60.0)
    for key in ("recipe_changes", "refills"):
        doc.pop(key, None)
    doc["layers"]["core"]["case"]["initial"] = core_initial
    doc["materials"]["curing_agent"]["tank_initial"] = 2000.0
    doc["faults"] = faults
    return doc


def run(faults, **kw):
    sc = parse_line_scenario(doc_with(faults, **kw), "faults.toml")
    return simulate_line(dataclasses.replace(sc, lead=5.0), compare=False).preview


@pytest.fixture(scope="module")
def healthy():
    return run([])


def kinds(r):
    return [a.kind for a in r.alarms]


def test_a_stuck_agitator_is_alarmed_and_the_batch_waits(healthy):
    assert healthy.layers["core"].batches_completed == 1
    r = run([{"kind": "agitator-stuck", "layer": "core"}])
    assert kinds(r).count("agitator-stuck") == 1  # one alarm, not one per station step
    assert r.layers["core"].batches_completed == 0


def test_an_empty_tank_holds_the_batch(healthy):
    assert "batch-held" not in kinds(healthy)
    r = run([{"kind": "tank-empty", "material": "adhesive", "start": 5.0}])
    assert "raw-material-empty" in kinds(r)
    assert "batch-held" in kinds(r)
    assert r.layers["core"].batches_completed == 0


def test_a_drifting_belt_scale_overdoses(healthy):
    r = run([{"kind": "belt-scale-drift", "layer": "surface", "value": 1.0, "start": 60.0}])
    err = r.layers["surface"].metrics.resin_ratio_error_pct
    assert err > healthy.layers["surface"].metrics.resin_ratio_error_pct + 1.0
    # the core's weigher is its own
    assert r.layers["core"].metrics.resin_ratio_error_pct == pytest.approx(
        healthy.layers["core"].metrics.resin_ratio_error_pct, abs=1e-12)


def test_a_frozen_flowmeter_repeats_and_the_loop_holds_the_pump(healthy):
    r = run([{"kind": "flowmeter-frozen", "layer": "core", "start": 100.0, "end": 110.0}])
    lr = r.layers["core"]
    k0, k1 = round(100.0 / 0.1), round(110.0 / 0.1)
    assert np.all(lr.flow_meas[k0:k1] == lr.flow_meas[k0 - 1])
    held = lr.u[k0 + 10:k1]  # the loop block saw the repeats (noise rule) and holds
    assert np.all(held == held[0])
    assert not np.all(healthy.layers["core"].u[k0 + 10:k1] == held[0])


@pytest.mark.parametrize(("fault", "words"), [
    ({"kind": "valve-stuck-open", "layer": "core"}, "material"),
    ({"kind": "belt-scale-drift", "layer": "core"}, "value"),
    ({"kind": "agitator-stuck"}, "layer"),
    ({"kind": "tank-empty", "material": "glue"}, "glue"),
])
def test_an_incomplete_fault_is_refused_naming_the_key(fault, words):
    with pytest.raises(ConfigError, match=words):
        parse_line_scenario(doc_with([fault]), "faults.toml")
