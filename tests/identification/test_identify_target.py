"""Issue 12 target: Eq. (4) from a 10-minute step test with plant-scale-noise's flowmeter.

Eq. (4): 0.01578/(s² + 0.276 s + 0.01578)·e^(−3.73 s), time constants 12.37 s and 5.12 s
(docs/paper.md: facts). The test: the pump command steps from the operating point u0 = 10 by +5
at t = 60 s, 600 s at 10 ms (60 000 samples), flowmeter noise σ = 0.01 drawn by the scenario's
own generator. Target: gain and time constants within 5 %, dead time within 0.05 s (and the
class found by ``auto``).
"""

import numpy as np
import pytest

from gluedose.identification import identify
from gluedose.signals import STREAM_MEASUREMENT_NOISE, measurement_noise, rng_for
from gluedose.simulation import load_scenario


def test_eq4_from_a_ten_minute_step_test(make_step):
    sc = load_scenario("plant-scale-noise")
    t, u, y = make_step(sc.plant_model, sc.run.dt, 600.0, u0=10.0, du=5.0, t_step=60.0,
                        y0=10.0)
    y = y + measurement_noise(t.size, sc.measurement_noise_std,
                              rng_for(sc.run.seed, STREAM_MEASUREMENT_NOISE))
    assert sc.measurement_noise_std == 0.01
    assert t.size == 60_000
    res = identify(t, u, y, "auto")
    assert res.model_class == "soptd"
    p = res.parameters
    poles = np.roots(sc.plant_model.den)
    tau1, tau2 = sorted((-1.0 / poles.real), reverse=True)
    assert p["gain"] == pytest.approx(1.0, rel=0.05)
    assert p["tau1"] == pytest.approx(tau1, rel=0.05)
    assert p["tau2"] == pytest.approx(tau2, rel=0.05)
    assert p["dead_time"] == pytest.approx(3.73, abs=0.05)
    for key, value in (("gain", 1.0), ("tau1", tau1), ("tau2", tau2), ("dead_time", 3.73)):
        lo, hi = res.ci95[key]
        assert lo <= value <= hi, key
    assert res.best.whiteness.white
