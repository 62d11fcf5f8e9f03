"""``identify`` reads a historian through the seam: a step test whose span was archived
(compressed) gives back the plant it was made with, and the data says which resolution it
read. The plant is stepped by gluedose.plants (exact ZOH), as in the identification tests."""

import numpy as np
import pytest
from helpers import FakeClock, wait_written

from gluedose.historian import HistorianConfig, Writer, open_store
from gluedose.identification import identify_data, load_data
from gluedose.plants import LinearModel, Plant

MODEL = LinearModel((2.0,), (8.0, 1.0), 1.55)


def test_identify_reads_an_archived_step_test_and_says_so(tmp_path):
    dt, n = 0.1, 3000
    plant = Plant(MODEL, dt)
    clock = FakeClock()
    cfg = HistorianConfig(retain_raw=60.0, deviations={"pv": 1e-6, "pv_raw": 1e-6,
                                                        "cv": 0.0, "cv_applied": 0.0})
    store = open_store(tmp_path / "h.sqlite", cfg)
    w = Writer(store, clock=clock, maintain=False)
    for k in range(n):
        u = 15.0 if k * dt >= 20.0 else 10.0
        y = plant.output() + 3.0
        plant.step(u - 10.0)
        w.period("flow", k, k * dt, 5.0, y, y, u, u, "manual", 0, 0.0)
        if k % 600 == 599:
            wait_written(w)
            clock.now += 60.0
    wait_written(w)
    clock.now += 3600.0
    while store.maintain(clock(), w.run + 1):
        pass
    w.close()
    data = load_data(tmp_path / "h.sqlite")
    assert data.samples == n
    assert any("compressed" in note for note in data.notes)
    fit = identify_data(data, "foptd")
    assert fit.parameters["gain"] == pytest.approx(2.0, rel=1e-4)
    assert fit.parameters["tau"] == pytest.approx(8.0, rel=1e-4)
    assert fit.parameters["dead_time"] == pytest.approx(1.55, abs=1e-3)
    part = load_data(f"sqlite:///{tmp_path / 'h.sqlite'}", t_from=10.0, t_to=200.0)
    assert part.t[0] == pytest.approx(10.0)
    assert part.t[-1] == pytest.approx(200.0)
    assert np.all(np.diff(part.t) > 0)
