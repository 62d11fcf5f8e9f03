"""Identification of known plants of every class from noise-free data, to 1e-6 (relative).

The data are the exact sampled response of the class's model (with a fractional dead time and
an operating point u0 = 10, y0 = 3; the integrating case with a drift) made by
:class:`gluedose.plants.Plant`; the fit simulates the same exact model, so its least-squares
optimum is the true parameter vector and must be found to the solver's precision.
"""

import numpy as np
import pytest
from identify_cases import CASES, known_plant

from gluedose.identification import MODEL_CLASSES, identify


@pytest.mark.parametrize(("name", "gain", "phi"), CASES)
def test_noise_free_data_give_the_true_parameters(make_step, name, gain, phi):
    _, model, drift, truth = known_plant(name, gain, phi)
    t, u, y = make_step(model, 0.1, 600.0, drift=drift)
    res = identify(t, u, y, name)
    for key, value in truth.items():
        assert res.parameters[key] == pytest.approx(value, rel=1e-6), key
    assert res.best.rmse < 1e-9
    assert res.u0 == 10.0


def test_integrating_drift_gives_the_balancing_input(make_step):
    """d = k'·(u0 − u_bal): with d = 0.002 and k' = 0.05 the load is balanced at u0 − 0.04."""
    cls = MODEL_CLASSES["integrating"]
    t, u, y = make_step(cls.model(0.05, np.array([10.0, 3.0041])), 0.1, 600.0, drift=0.002)
    op = identify(t, u, y, "integrating").as_dict()["operating_point"]
    assert op["u_balance"] == pytest.approx(10.0 - 0.002 / 0.05, rel=1e-6)


def test_auto_picks_the_class_of_the_data(make_step):
    rng = np.random.default_rng(3)
    for name, gain, phi in CASES:
        _, model, _, _ = known_plant(name, gain, phi)
        t, u, y = make_step(model, 0.2, 600.0)
        res = identify(t, u, y + 0.01 * rng.standard_normal(t.size), "auto")
        assert res.model_class == name
        assert res.criterion == "BIC"
        assert set(res.candidates) == set(MODEL_CLASSES)
        for fit in res.candidates.values():  # BIC = N ln(RSS/N) + p ln N (Schwarz 1978)
            n, p = fit.samples, fit.n_parameters
            assert fit.bic == pytest.approx(n * np.log(fit.rss / n) + p * np.log(n))
            assert fit.aic == pytest.approx(n * np.log(fit.rss / n) + 2 * p)
        assert res.best.bic == min(f.bic for f in res.candidates.values())
