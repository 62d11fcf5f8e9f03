"""Kind ``adrc`` designed from every model class (docs/design.md: model classes).

Facts checked: the plant-scale design is the bandwidth rule of the module docstring
(ω_c = min(16/T, 0.75/τ) = 0.2 rad/s, ω_o = 2ω_c, b0 = 0.01578); the linear core used by the
MIGO design (Tan & Fu 2016: the linear ADRC is an LTI feedback controller C(s)) is the
controller the compiled kernel runs; the MIGO design meets its Ms bound on a dense grid, sits on
its boundary, and its closed loop on the model settles; on the built-in scenario of every class
the default design settles (verdict ``stable``).
"""

import numpy as np
import pytest
from scipy import signal

from gluedose.controllers import DesignContext, make_controller
from gluedose.controllers.kinds.adrc import MIGO_MS, linear_core, migo_design
from gluedose.experiments.benchmark import evaluate
from gluedose.plants import LinearModel, Plant, paper_plant
from gluedose.simulation import controller_for, load_scenario

FOPTD = LinearModel((2.5,), (20.0, 1.0), 6.2)
COMPLEX = LinearModel((0.04,), (1.0, 0.16, 0.04), 2.0)


def test_plant_scale_design_is_the_bandwidth_rule():
    p = controller_for(load_scenario("plant-scale"), "adrc").parameters
    assert p["b0"] == 0.01578
    assert p["omega_c"] == min(16.0 / 80.0, 0.75 / 3.73)
    assert p["omega_o"] == 2.0 * p["omega_c"]
    assert (p["alpha"], p["delta"]) == ([0.75, 1.25], 1.0)
    assert p["td_r"] == 2.5 * p["omega_c"] * p["omega_c"]


def test_linear_core_is_what_the_kernel_computes():
    """r = 0, y a unit step: the kernel's u is the step response of −C(s) (forward Euler)."""
    b0, wc, wo, h = 0.05, 0.3, 0.9, 0.001
    ctrl = make_controller(
        "adrc",
        {"b0": b0, "omega_c": wc, "omega_o": wo, "alpha": [1.0, 1.0], "td_r": 1.0},
        DesignContext(model=COMPLEX, dt=h, time_scale=100.0),
    )
    n = 20_000
    y = np.ones(n)
    y[0] = 0.0
    u = np.array([ctrl.update(v, 0.0) for v in y])
    ac, beta, g = linear_core(2, b0, wc, wo)
    t = np.arange(n - 1) * h
    _, c_step = signal.step(signal.StateSpace(ac, beta[:, None], g[None, :], 0.0), T=t)
    scale = np.max(np.abs(c_step))
    np.testing.assert_allclose(u[1:], -c_step, atol=5e-3 * scale)


@pytest.mark.parametrize(("model", "n"), [(FOPTD, 1), (COMPLEX, 2)])
def test_migo_design_meets_its_bound_at_the_boundary(model, n):
    b = model.num[0] / model.den[0]
    d = migo_design(model, n, b, 0.01)
    assert d.factor >= 1.0
    assert d.omega_o == pytest.approx(2.0 * d.omega_c)

    def ms(omega_c):
        ac, beta, g = linear_core(n, d.b0, omega_c, 2.0 * omega_c)
        w = np.geomspace(1e-4, 1e2, 50_000)
        s = 1j * w
        rhs = np.broadcast_to(beta[:, None], (w.size, n + 1, 1))
        c = (np.linalg.solve(s[:, None, None] * np.eye(n + 1) - ac, rhs)[..., 0]) @ g
        loop = c * np.polyval(model.num, s) / np.polyval(model.den, s) * np.exp(
            -model.dead_time * s)
        return np.max(np.abs(1.0 / (1.0 + loop)))

    assert ms(d.omega_c) <= MIGO_MS * (1 + 1e-3)
    assert ms(1.05 * d.omega_c) > MIGO_MS  # on the boundary: a faster loop breaks the bound


@pytest.mark.parametrize(("model", "n"), [(FOPTD, 1), (COMPLEX, 2)])
def test_migo_loop_on_its_model_settles(model, n):
    """Closed loop of the kind (defaults) on the exact sampled model: a unit step settles."""
    ctrl = make_controller("adrc", {}, DesignContext(model=model, dt=0.01, time_scale=100.0))
    assert ctrl.parameters["b0"] > model.num[0] / model.den[0]
    plant = Plant(model, 0.01)
    ys = []
    for _ in range(60_000):
        y = plant.output()
        ys.append(y)
        plant.step(ctrl.update(y, 1.0))
    tail = np.asarray(ys[-5000:])
    assert np.max(np.abs(tail - 1.0)) < 1e-3


@pytest.mark.parametrize("scenario", ["foptd", "soptd-complex", "integrating"])
def test_default_design_settles_on_the_class_scenario(scenario):
    run = evaluate(load_scenario(scenario), "adrc")
    assert run.metrics["verdict"] == "stable"


def test_adrc_builds_for_the_paper_plant_unchanged():
    p = make_controller("adrc", {}, DesignContext(model=paper_plant(), dt=0.01)).parameters
    assert p["bandwidth_rule"]["rule"] == "omega_c = min(16/T, 0.75/tau)"
