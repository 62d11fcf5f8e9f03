"""SIMC numbers for the paper's Eq. (4) plant and the published rule of every model class.

Expected values: Skogestad (2003) rules applied by hand to the poles −0.0809, −0.1951
(τ1 = 12.366 s, τ2 = 5.125 s, θ = 3.73 s); the same figures are listed in docs/paper.md (facts):
PI Kc = 1.186, τI = 14.93 s; series PID Kc = 1.658, τI = 12.37 s, τD = 5.12 s;
Smith + PI on the delay-free part Kc = 2.913, τI = 14.93 s.

The other classes (docs/design.md) against the formulas of S. Skogestad, J. Process Control
13 (2003) 291-309, Table 1 and §4 (τc = θ unless given):
first order       Kc = τ1/(k(τc+θ)),      τI = min(τ1, 4(τc+θ))
integrating       Kc = 1/(k'(τc+θ)),      τI = 4(τc+θ),   τD = τ2 (with a lag)
double integr.    Kc = 1/(4k''(τc+θ)²),   τI = τD = 4(τc+θ)
oscillating       Kc = 2ζτ0/(k(τc+θ)),    τI = 2ζτ0,      τD = τ0/(2ζ)   (ideal form)
"""

import math

import numpy as np
import pytest

from gluedose.controllers import DesignContext, make_controller, simc_pi, simc_pid, simc_smith_pi
from gluedose.controllers._simc import oscillating_pi_tau_c, simc_tuning
from gluedose.errors import ConfigError
from gluedose.plants import LinearModel, paper_plant

FOPTD = LinearModel((2.5,), (20.0, 1.0), 6.2)
COMPLEX = LinearModel((0.04,), (1.0, 0.16, 0.04), 2.0)  # τ0 = 5 s, ζ = 0.4
INTEGRATING = LinearModel((0.05,), (10.0, 1.0, 0.0), 3.0)  # k' = 0.05, τ2 = 10 s


def test_simc_pi():
    t = simc_pi(paper_plant())
    assert t.kc == pytest.approx(1.186, abs=5e-4)
    assert t.tau_i == pytest.approx(14.93, abs=5e-3)
    assert t.theta == pytest.approx(3.73 + 5.1248 / 2, abs=1e-3)


def test_simc_pid():
    t = simc_pid(paper_plant())
    assert (t.kc, t.tau_i, t.tau_d) == pytest.approx((1.658, 12.37, 5.12), abs=5e-3)
    assert t.form == "series"


def test_simc_smith_pi():
    t = simc_smith_pi(paper_plant())
    assert (t.kc, t.tau_i) == pytest.approx((2.913, 14.93), abs=5e-3)


@pytest.mark.parametrize(("k", "tau1", "theta", "tau_c"),
                         [(2.5, 20.0, 6.2, None), (1.0, 100.0, 2.0, None), (0.5, 10.0, 1.0, 4.0)])
def test_first_order_rule(k, tau1, theta, tau_c):
    """Both branches of τI = min(τ1, 4(τc+θ)): 20 s (τ1), 16 s (4(τc+θ)), 10 s (τ1)."""
    t = simc_pi(LinearModel((k,), (tau1, 1.0), theta), tau_c)
    tc = theta if tau_c is None else tau_c
    assert t.kc == pytest.approx(tau1 / (k * (tc + theta)), rel=1e-12)
    assert t.tau_i == pytest.approx(min(tau1, 4.0 * (tc + theta)), rel=1e-12)
    assert t.tau_d == 0.0
    assert simc_pid(LinearModel((k,), (tau1, 1.0), theta), tau_c) == t  # τ2 = 0: a PI


def test_first_order_without_delay_defaults_to_its_time_constant():
    """θ = 0: τc = θ is meaningless; the default is the lag itself (Kc = 1/k, τI = τ1)."""
    t = simc_pi(LinearModel((1.0,), (10.0, 1.0), 0.0))
    assert (t.tau_c, t.kc, t.tau_i) == pytest.approx((10.0, 1.0, 10.0))
    assert simc_pi(LinearModel((1.0,), (10.0, 1.0), 0.0), tau_c=2.0).kc == pytest.approx(5.0)


def test_integrating_with_lag_rules():
    """0.05/(s(10s+1))·e^(−3s): PID keeps τ2 = 10 s (θ = 3), PI moves half of it into θ = 8."""
    pid = simc_pid(INTEGRATING)
    assert (pid.kc, pid.tau_i, pid.tau_d) == pytest.approx((1.0 / (0.05 * 6.0), 24.0, 10.0))
    pi = simc_pi(INTEGRATING)
    assert pi.theta == pytest.approx(3.0 + 10.0 / 2.0)
    assert (pi.kc, pi.tau_i, pi.tau_d) == pytest.approx((1.0 / (0.05 * 16.0), 64.0, 0.0))
    assert pi.process == "integrating"


def test_integrating_rule_is_the_lag_dominant_limit_of_the_first_order_rule():
    """[S03]: k'/s is the τ1 → ∞ limit of k/(τ1 s + 1) with k' = k/τ1."""
    kp, theta, tau1 = 0.2, 2.0, 1e7
    integ = simc_pi(LinearModel((kp,), (1.0, 0.0), theta))
    lag = simc_pi(LinearModel((kp * tau1,), (tau1, 1.0), theta))
    assert (integ.kc, integ.tau_i) == pytest.approx((1.0 / (kp * 4.0), 16.0), rel=1e-12)
    assert (lag.kc, lag.tau_i) == pytest.approx((integ.kc, integ.tau_i), rel=1e-6)


def test_double_integrating_rule():
    m = LinearModel((0.5,), (1.0, 0.0, 0.0), 1.5)
    t = simc_pid(m, tau_c=2.5)
    assert t.kc == pytest.approx(1.0 / (4.0 * 0.5 * 4.0**2))
    assert (t.tau_i, t.tau_d) == pytest.approx((16.0, 16.0))
    with pytest.raises(ConfigError, match="double-integrating") as err:
        simc_pi(m)
    assert "\n" not in str(err.value)


def test_oscillating_ideal_pid_cancels_the_complex_poles():
    """[S03] §4: τIτD s² + τI s + 1 of the ideal PID equals τ0²s² + 2ζτ0 s + 1."""
    t = simc_pid(COMPLEX)
    tau0, zeta = 5.0, 0.4
    assert (t.tau0, t.zeta, t.form) == (pytest.approx(tau0), pytest.approx(zeta), "ideal")
    assert t.kc == pytest.approx(2 * zeta * tau0 / (1.0 * (2.0 + 2.0)))
    assert (t.tau_i, t.tau_d) == pytest.approx((2 * zeta * tau0, tau0 / (2 * zeta)))
    np.testing.assert_allclose([t.tau_i * t.tau_d, t.tau_i, 1.0], np.array(COMPLEX.den) / 0.04)


def test_oscillating_pi_keeps_a_gain_margin_of_two_at_the_resonance():
    """PI = the ideal rule without D; τc from |L(jω̂)| = 1/2 at the peak of |R(jω)|."""
    t = simc_pi(COMPLEX)
    assert t.tau_c == pytest.approx(oscillating_pi_tau_c(5.0, 0.4, 2.0))
    assert (t.tau_i, t.tau_d) == pytest.approx((4.0, 0.0))
    w = np.geomspace(1e-3, 10.0, 400_001)
    s = 1j * w
    r = np.abs((4.0 * s + 1.0) / (25.0 * s**2 + 4.0 * s + 1.0))
    k = int(np.argmax(r))
    loop = r[k] / ((t.tau_c + t.theta) * w[k])  # |R|/((τc+θ)ω) at the peak
    assert loop == pytest.approx(0.5, rel=1e-5)
    # the whole loop Kc(1 + 1/(τI s))·G(s) (with its delay) is stable with a gain margin ≥ 2
    lp = t.kc * (1 + 1 / (t.tau_i * s)) * 0.04 / (s**2 + 0.16 * s + 0.04) * np.exp(-2.0 * s)
    phase = np.unwrap(np.angle(lp))
    cross = np.flatnonzero(np.diff(np.sign(phase + np.pi)))
    assert min(1.0 / np.abs(lp[cross])) > 2.0


def test_smith_pi_default_tau_c_when_the_delay_free_part_has_no_delay():
    """FOPTD: G0 = k/(τ1 s + 1) has θ = 0; τc defaults to the dead time τ = 6.2 s."""
    t = simc_smith_pi(FOPTD)
    assert t.tau_c == pytest.approx(6.2)
    assert (t.kc, t.tau_i) == pytest.approx((20.0 / (2.5 * 6.2), min(20.0, 4 * 6.2)))
    assert simc_smith_pi(FOPTD, tau_c=3.0).kc == pytest.approx(20.0 / (2.5 * 3.0))


@pytest.mark.parametrize(
    ("model", "name"),
    [(LinearModel((1.0,), (10.0, -1.0), 2.0), "unstable"),
     (LinearModel((1.0, 1.0), (1.0, 3.0, 2.0), 1.0), "zeros")],
)
def test_refusals_are_one_line_naming_the_class(model, name):
    for rule in (simc_pi, simc_pid, simc_smith_pi):
        with pytest.raises(ConfigError, match=name) as err:
            rule(model)
        text = str(err.value)
        assert "np." not in text
        assert "\n" not in text


def test_complex_poles_message_names_the_class():
    with pytest.raises(ConfigError, match="complex poles") as err:
        COMPLEX.time_constants()
    assert "np." not in str(err.value)
    assert "ζ = 0.4" in str(err.value)


@pytest.mark.parametrize("model", [FOPTD, COMPLEX, INTEGRATING, paper_plant()])
@pytest.mark.parametrize("kind", ["pi-simc", "pid-simc", "smith-pi", "adrc"])
def test_every_baseline_designs_from_every_class(kind, model):
    ctrl = make_controller(kind, {}, DesignContext(model=model, dt=0.01, u_min=-15.0, u_max=35.0,
                                                   time_scale=100.0))
    us = [ctrl.update(0.0, 1.0) for _ in range(200)]
    assert all(math.isfinite(u) for u in us)
    assert us[-1] > 0.0


def test_pid_kind_uses_the_ideal_form_for_complex_poles():
    ctrl = make_controller("pid-simc", {}, DesignContext(model=COMPLEX, dt=0.01))
    p = ctrl.parameters
    assert (p["kp"], p["ki"], p["kd"]) == pytest.approx((1.0, 1.0 / 4.0, 6.25))
    series = simc_tuning(paper_plant(), "PID")
    q = make_controller("pid-simc", {}, DesignContext(model=paper_plant(), dt=0.01)).parameters
    assert q["kp"] == pytest.approx(series.kc * (1 + series.tau_d / series.tau_i))
