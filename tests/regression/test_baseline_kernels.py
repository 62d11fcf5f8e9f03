"""Facts of the baseline kernels the closed-loop pins do not reach (from the mutation run).

A controller started at an operating point (y = r = 5, not 0 as in every benchmark) gives no
derivative kick and no proportional step on its first sample: the derivative filter starts at
the first measurement (Åström & Hägglund, *Advanced PID Control*, §3.5).
"""

import pytest

from gluedose.controllers import make_controller


@pytest.mark.parametrize("kind", ["pi-simc", "pid-simc", "smith-pi"])
def test_first_samples_at_an_operating_point_are_quiet(kind):
    c = make_controller(kind)
    for _ in range(3):
        u = c.update(5.0, 5.0)
        c.track(u)
        assert u == 0.0


@pytest.mark.parametrize("kind", ["pi-simc", "pid-simc", "smith-pi"])
def test_tracking_is_exact_while_the_pv_moves(kind):
    """Manual at U while the PV ramps and the setpoint steps: every update returns U exactly
    (integral = U − P − D, derivative included), and so does the first automatic one."""
    c = make_controller(kind)
    u_manual = 12.5
    for k in range(3000):
        y = 2.0 + 0.01 * k + 0.3 * (k % 7 == 0)
        u = c.update(y, 4.0 if k < 1500 else 9.0)
        c.track(u_manual, manual=True)
        if k > 0:
            assert u == pytest.approx(u_manual, abs=1e-9), k
    assert c.update(33.0, 9.0) == pytest.approx(u_manual, abs=1e-9)


def test_a_pi_has_no_derivative_action():
    """pi-simc answers a measurement step with the proportional step alone: Δu = −Kc·Δy."""
    c = make_controller("pi-simc")
    c.track(c.update(0.0, 0.0))
    assert c.update(1.0, 0.0) == pytest.approx(-c.parameters["Kc"], rel=1e-12)


def test_tracking_time_rule():
    """Tt = √(τI·τD) for a PID, τI when there is no derivative (Åström & Hägglund §3.5)."""
    from gluedose.controllers import DesignContext
    from gluedose.plants import LinearModel, paper_plant

    p = make_controller("pid-simc").parameters
    assert p["tt"] == pytest.approx((p["tau_i"] * p["tau_d"]) ** 0.5, rel=1e-12)
    foptd = DesignContext(model=LinearModel((2.5,), (20.0, 1.0), 6.2), dt=0.01)
    q = make_controller("pid-simc", {}, foptd).parameters
    assert q["tau_d"] == 0.0
    assert q["tt"] == q["tau_i"]
    pi = make_controller("pi-simc", {}, DesignContext(model=paper_plant(), dt=0.01)).parameters
    assert pi["tt"] == pi["tau_i"]


def test_short_tracking_time_still_back_calculates():
    """With Tt = 0.5 s the integral stays at the limit during 100 s of saturation: the
    computed output exceeds the applied one by the proportional part and Tt·ki·e only."""
    from gluedose.simulation import load_scenario, simulate

    sc = (load_scenario("plant-scale")
          .override("reference", {"shape": "square", "low": 10.0, "high": 40.0, "period": 400.0})
          .override("disturbance", {}).override("run.duration", 200.0))
    r = simulate(sc, "pi-simc", {"tt": 0.5})
    late = (r.t > 150) & (r.t < 199)
    assert r.u_applied[late].min() == 35.0
    assert (r.u - r.u_applied)[late].max() < 10.0


def test_smith_layout_blocks_tile_the_vectors():
    # the kernel runs without bounds checks: a block that ends early would still read the right
    # memory by accident, so the layout itself is checked: p = header | G0 | G, x = … | G0 | G
    from gluedose.controllers import DesignContext
    from gluedose.simulation import load_scenario

    sc = load_scenario("plant-scale")
    ctx = DesignContext(model=sc.simulated_model, dt=sc.run.dt, u_min=-15.0, u_max=35.0)
    spec = make_controller("smith-pi", {}, ctx).spec
    p0, pd, pend, x0, xd, xend = (int(v) for v in spec.offsets)
    assert 0 < p0 < pd < pend == spec.params.size
    assert 0 < x0 < xd < xend == spec.initial_state.size
