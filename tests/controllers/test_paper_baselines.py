"""The paper's comparison controllers: traditional ADRC (kind ``adrc``) and plain SMC (``smc``).

* fal (Han 2009) is odd, continuous at the edge of its linear zone, and the identity for α = 1,
  so the fal ESO with every α = 1 is the linear ESO.
* A linear ESO on y''' = f + b0·u recovers a constant f in its extended state (Gao 2003).
* Both kinds are stable on paper-scale with their derived defaults; ``adrc`` also on the true
  dead-time plant (plant-scale), where its defaults design on the delay-free part.
"""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gluedose.checks import check_controller
from gluedose.controllers import DesignContext, make_controller
from gluedose.controllers._eso import eso_gains, eso_step, fal
from gluedose.metrics import compute_metrics
from gluedose.plants import LinearModel, Plant, paper_plant
from gluedose.simulation import load_scenario, simulate

finite = st.floats(-1e3, 1e3, allow_nan=False)
alphas = st.floats(0.1, 2.0)
deltas = st.floats(1e-3, 10.0)


@given(e=finite, alpha=alphas, delta=deltas)
def test_fal_is_odd(e, alpha, delta):
    assert fal(-e, alpha, delta) == -fal(e, alpha, delta)


@given(alpha=alphas, delta=deltas)
def test_fal_is_continuous_at_the_edge_of_its_linear_zone(alpha, delta):
    inside = fal(delta, alpha, delta)
    outside = fal(math.nextafter(delta, math.inf), alpha, delta)
    assert inside == pytest.approx(outside, rel=1e-9)
    assert inside == pytest.approx(delta**alpha, rel=1e-12)


@given(e=finite, delta=deltas)
def test_fal_with_alpha_one_is_the_identity(e, delta):
    assert fal(e, 1.0, delta) == e


def test_linear_eso_recovers_a_constant_disturbance():
    """Triple integrator y''' = b0·(u + d): with u = 0, z4 must converge to f = b0·d."""
    h, b0, d, omega_o = 1e-3, 0.5, 2.0, 20.0
    plant = Plant(LinearModel((b0,), (1.0, 0.0, 0.0, 0.0)), h)
    z = np.zeros(4)
    beta, alpha = eso_gains(omega_o, 3), np.ones(4)
    for _ in range(int(3.0 / h)):
        eso_step(z, plant.output(), 0.0, b0, beta, alpha, 1.0, h)
        plant.step(d)
    assert z[3] == pytest.approx(b0 * d, rel=1e-3)
    assert z[0] == pytest.approx(plant.output(), rel=1e-3)


def verdict(sc, kind, params=None):
    res = simulate(sc, kind, params)
    servo = simulate(sc, kind, params, servo=True)
    return res, compute_metrics(res, servo)["verdict"]


@pytest.mark.parametrize(
    ("kind", "params"),
    [
        ("adrc", {}),
        ("adrc", {"eso": "fal"}),
        ("smc", {}),
        ("smc", {"differentiator": "free"}),
    ],
)
def test_baselines_are_stable_on_paper_scale(kind, params):
    res, v = verdict(load_scenario("paper-scale"), kind, params)
    assert res.diverged_at is None
    assert v == "stable"


def test_adrc_defaults_are_stable_on_the_dead_time_plant():
    res, v = verdict(load_scenario("plant-scale"), "adrc")
    assert v == "stable"
    assert res.parameters["order"] == 2  # designed on the delay-free part G0(s)
    assert res.parameters["b0"] == pytest.approx(0.01578)


def test_adrc_reports_its_derived_defaults_and_honours_overrides():
    ctx = DesignContext(model=paper_plant(), dt=1e-3, time_scale=2.0, plant_kind="paper-approx")
    p = make_controller("adrc", {}, ctx).parameters
    assert p["order"] == 3
    assert p["b0"] == pytest.approx(paper_plant().with_first_order_delay().b)
    assert p["omega_o"] == pytest.approx(4 * p["omega_c"])
    assert {"omega_c", "bandwidth_rule", "td_r", "td_h0", "nlsef_gains"} <= set(p)
    q = make_controller("adrc", {"omega_c": 2.0, "order": 1, "b0": 0.1}, ctx).parameters
    assert (q["omega_c"], q["order"], q["b0"]) == (2.0, 1, 0.1)


def test_smc_free_differentiator_ignores_the_applied_input():
    ctx = DesignContext(model=paper_plant(), dt=1e-3, time_scale=2.0, plant_kind="paper-approx")
    check_controller(
        lambda: make_controller("smc", {"differentiator": "free"}, ctx), uses_applied_input=False
    )
    a = make_controller("smc", {"differentiator": "free"}, ctx)
    b = make_controller("smc", {"differentiator": "free"}, ctx)
    for c, shift in ((a, 0.0), (b, 5.0)):
        for y in (0.0, 0.1, 0.3):
            c.track(c.update(y, 1.0) + shift)
    assert a.update(0.4, 1.0) == b.update(0.4, 1.0)


def test_adrc_order_is_validated():
    from gluedose.errors import ConfigError

    with pytest.raises(ConfigError, match="order"):
        make_controller("adrc", {"order": 4})
    assert np.isfinite(make_controller("adrc", {"order": 1}).update(0.0, 1.0))
