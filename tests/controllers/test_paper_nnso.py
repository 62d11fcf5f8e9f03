"""The NNSO (Eq. 9-25) against exact states, and the two facts about its network.

* The current estimator predicts with the exact ZOH model, so on a plant that *is* the model
  its estimate equals the plant's phase variables [y, ẏ, ÿ] (plants.phase_variables).
* The forward-Euler form takes its innovation at the newest sample and so leads the plant by
  one sample: x̂1 = x1 + h·x2 + O(h²).
* With the paper's numbers (ρ = 100, η = 300, κ = 600, ε = 0.001) the network is inert:
  docs/paper.md (facts) bounds |f̂| by (η/κ)ε³‖σ‖² ≈ 4.5e-9.
* With NON_INERT_NN_PARAMS (normalised law, third output injected, current estimator, exact
  model) f̂ follows a constant input disturbance d: f = b·d in Eq. (6) terms.
"""

import numpy as np
import pytest

from gluedose.controllers._nnso import (
    NQ_M,
    NQ_PHI,
    NZ_SIZE,
    NZ_XH,
    nnso_design,
    nnso_start,
    nnso_step,
    rbf_activations,
)
from gluedose.controllers.kinds.paper_compound import (
    NON_INERT_NN_PARAMS,
    PAPER_BETA,
    PAPER_CENTRES,
    PAPER_EPS,
)
from gluedose.errors import ConfigError
from gluedose.plants import Plant, paper_plant, phase_variables
from gluedose.simulation import load_scenario, simulate

MODEL = paper_plant().with_first_order_delay()  # Eq. (5), exact coefficients


def design(h, method, **kw):
    args = dict(
        a=MODEL.companion,
        b=MODEL.b,
        beta=PAPER_BETA,
        eps=PAPER_EPS,
        centres=PAPER_CENTRES,
        rho=100.0,
        eta=300.0,
        kappa=600.0,
        h=h,
        method=method,
    )
    args.update(kw)
    return nnso_design(**args)


def observe_open_loop(h, method, duration=2.0):
    """Drive the exact model with u = 50 + 100 sin 3t; return t, x̂ and the true states."""
    q = design(h, method).params
    plant, z = Plant(MODEL, h), np.zeros(NZ_SIZE)
    n = int(duration / h)
    est, true = np.zeros((n, 3)), np.zeros((n, 3))
    u_prev = 0.0
    for k in range(n):
        y = plant.output()
        if k == 0:
            nnso_start(q, z, y)
        else:
            nnso_step(q, z, y, u_prev)
        est[k] = z[NZ_XH : NZ_XH + 3]
        true[k] = phase_variables(plant.discrete, plant.state)
        u_prev = 50.0 + 100.0 * np.sin(3.0 * k * h)
        plant.step(u_prev)
    return np.arange(n) * h, est, true


@pytest.mark.parametrize("h", [1e-3, 1e-2])
def test_current_estimator_is_exact_on_its_own_model(h):
    _, est, true = observe_open_loop(h, "current")
    scale = np.max(np.abs(true), axis=0)
    assert np.all(np.max(np.abs(est[2:] - true[2:]), axis=0) <= 1e-8 * scale)


def test_euler_estimate_leads_the_plant_by_one_sample():
    h = 1e-3
    t, est, true = observe_open_loop(h, "euler")
    late = t > 0.05
    lead = true[late, 0] + h * true[late, 1]
    assert np.max(np.abs(est[late, 0] - lead)) < h**2 * (1.0 + np.max(np.abs(true[:, 2])))
    assert np.max(np.abs(est[late, 0] - true[late, 0])) > 0.5 * h * np.max(np.abs(true[:, 1]))


@pytest.mark.parametrize("h", [1e-3, 1e-2])
def test_current_estimator_maps_the_continuous_observer_poles(h):
    """M places eig((I − MC)Φ) at exp(λh), λ = eig(A − LC) (a near-triple root: atol 1e-6)."""
    d = design(h, "current")
    phi = d.params[NQ_PHI : NQ_PHI + 9].reshape(3, 3)
    m = d.params[NQ_M : NQ_M + 3]
    closed = (np.eye(3) - np.outer(m, [1.0, 0.0, 0.0])) @ phi
    lam = np.array([complex(re, im) for re, im in d.report["observer_poles"]])
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(closed)), np.sort_complex(np.exp(lam * h)), atol=1e-6
    )


def test_paper_width_makes_every_gaussian_nearly_one():
    """ρ = 100 and centres in [−6, 6]: on the operating range all σ_j ≈ 1 (docs/paper.md: facts)."""
    sigma = np.zeros(9)
    centres = np.array(PAPER_CENTRES)
    for xh in ([0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 5.0, -5.0]):
        rbf_activations(np.array(xh), centres, 100.0, sigma)
        assert np.all(sigma > 0.98)
    rbf_activations(np.full(3, 2.0), centres, 1.0, sigma)
    assert sigma[6] == 1.0  # the neuron centred at 2·[1, 1, 1]


def test_non_hurwitz_observer_is_rejected():
    with pytest.raises(ConfigError, match="Hurwitz"):
        design(1e-3, "euler", beta=(-3.0, 3.0, 1.0))


def record_fhat(sc, params):
    f = np.zeros(sc.run.steps)

    def probe(k, ctrl, _px):
        f[k] = ctrl.signals()["f_hat"]

    res = simulate(sc, "paper-compound", params, probe=probe)
    return res, f[: res.t.size]


def test_paper_nn_is_inert_on_paper_scale():
    res, f = record_fhat(load_scenario("paper-scale"), {})
    assert res.diverged_at is None
    assert np.max(np.abs(f)) < 1e-8


def test_non_inert_set_follows_a_constant_input_disturbance():
    sc = (
        load_scenario("paper-scale")
        .override("disturbance.sines", [])
        .override("disturbance.steps", [{"time": 3.0, "size": 5.0}])
    )
    res, f = record_fhat(sc, NON_INERT_NN_PARAMS)
    assert res.diverged_at is None
    f_true = MODEL.b * res.d  # input-equivalent disturbance: f = b·d (docs/paper.md: reading)
    size = MODEL.b * 5.0
    before, after = res.t < 3.0, res.t > 3.5
    assert np.max(np.abs(f[before])) < 1e-3 * size
    assert np.max(np.abs(f[after] - f_true[after])) < 0.15 * size  # σ varies a little with x̂
    assert np.mean(f[after]) == pytest.approx(size, rel=0.01)
    # the rate is η = 20 /s: 1 − e^{−2} ≈ 0.86 of the step after 0.1 s
    k = round(3.1 / sc.run.dt)
    assert f[k] / size == pytest.approx(1 - np.exp(-2.0), abs=0.1)
