"""SIMC's rules on the models the benchmarks never reach (from the mutation run).

Skogestad, "Simple analytic rules for model reduction and PID controller tuning", J. Process
Control 13 (2003) 291-309: the half rule (§3) splits the largest neglected time constant evenly
between the smallest retained one and the effective delay and adds every smaller one to the
delay; Table 1 gives the settings. Checked on Skogestad's fourth-order example
1/((s+1)(0.2s+1)(0.04s+1)(0.008s+1)) and on integrating, double-integrating and oscillating
processes with extra lags, each against the formula written out here.
"""

import numpy as np
import pytest

from gluedose.controllers import half_rule, simc_pi, simc_pid, simc_smith_pi
from gluedose.errors import ConfigError
from gluedose.plants import LinearModel


def lags(*taus, gain=1.0, dead_time=0.0, integrators=0):
    den = np.array([1.0])
    for tau in taus:
        den = np.polymul(den, [tau, 1.0])
    for _ in range(integrators):
        den = np.polymul(den, [1.0, 0.0])
    return LinearModel((gain,), tuple(den), dead_time)


FOURTH = lags(1.0, 0.2, 0.04, 0.008)


def test_half_rule_on_a_fourth_order_process():
    k, (tau1,), theta = half_rule(FOURTH, 1)  # PI: τ1 = 1 + 0.2/2, θ = 0.2/2 + 0.04 + 0.008
    assert (k, tau1, theta) == pytest.approx((1.0, 1.1, 0.148), rel=1e-12)
    k, (tau1, tau2), theta = half_rule(FOURTH, 2)  # PID: τ2 = 0.2 + 0.04/2, θ = 0.02 + 0.008
    assert (tau1, tau2, theta) == pytest.approx((1.0, 0.22, 0.028), rel=1e-12)


def test_pi_and_pid_settings_on_the_fourth_order_process():
    pi = simc_pi(FOURTH)  # τc = θ = 0.148: Kc = 1.1/(2·0.148), τI = min(1.1, 8·0.148)
    assert (pi.kc, pi.tau_i) == pytest.approx((1.1 / 0.296, 1.1), rel=1e-12)
    pid = simc_pid(FOURTH)  # τc = θ = 0.028: Kc = 1/(2·0.028), τI = min(1, 8·0.028), τD = 0.22
    assert (pid.kc, pid.tau_i, pid.tau_d) == pytest.approx((1 / 0.056, 0.224, 0.22), rel=1e-12)


def test_fewer_lags_than_asked_and_zeros():
    _, kept, theta = half_rule(lags(5.0, dead_time=1.0), 2)
    assert kept == (5.0, 0.0)
    assert theta == 1.0
    with pytest.raises(ConfigError, match="without zeros"):
        half_rule(LinearModel((2.0, 1.0), (1.0, 3.0, 2.0), 1.0), 1)


def test_integrating_process_with_two_lags():
    m = lags(10.0, 2.0, gain=0.05, dead_time=3.0, integrators=1)
    pi = simc_pi(m)  # θ = 3 + 10/2 + 2 = 10, Kc = 1/(k'·2θ), τI = 4·2θ
    assert pi.theta == pytest.approx(10.0, rel=1e-12)
    assert (pi.kc, pi.tau_i) == pytest.approx((1 / (0.05 * 20.0), 80.0), rel=1e-12)
    pid = simc_pid(m)  # τ2 = 10 + 2/2 = 11, θ = 3 + 1 = 4
    assert (pid.tau_d, pid.theta) == pytest.approx((11.0, 4.0), rel=1e-12)
    assert (pid.kc, pid.tau_i) == pytest.approx((1 / (0.05 * 8.0), 32.0), rel=1e-12)


def test_double_integrating_process():
    m = lags(gain=0.5, dead_time=2.0, integrators=2)
    pid = simc_pid(m)  # Kc = 1/(4k''(2θ)²), τI = τD = 4·2θ
    assert (pid.kc, pid.tau_i, pid.tau_d) == pytest.approx((1 / (4 * 0.5 * 16.0), 16.0, 16.0),
                                                           rel=1e-12)
    with pytest.raises(ConfigError, match="double"):
        simc_pi(m)


def test_oscillating_process_with_an_extra_lag():
    # τ0 = 5, ζ = 0.4 pair times a 1 s lag, 2 s delay: the lag goes into θ = 3
    den = np.polymul([25.0, 4.0, 1.0], [1.0, 1.0])
    m = LinearModel((1.0,), tuple(den), 2.0)
    pid = simc_pid(m)  # ideal form: Kc = 2ζτ0/(k(τc + θ)), τI = 2ζτ0, τD = τ0/(2ζ)
    assert pid.theta == pytest.approx(3.0, rel=1e-12)
    assert (pid.kc, pid.tau_i, pid.tau_d) == pytest.approx((4.0 / 6.0, 4.0, 6.25), rel=1e-12)
    assert pid.form == "ideal"


def test_smith_pi_without_effective_delay_uses_the_dead_time():
    t = simc_smith_pi(lags(20.0, gain=2.5, dead_time=6.2))
    assert t.tau_c == pytest.approx(6.2)
    assert (t.kc, t.tau_i) == pytest.approx((20.0 / (2.5 * 6.2), 20.0), rel=1e-12)


def test_zeros_with_a_unit_leading_coefficient_are_refused():
    with pytest.raises(ConfigError, match="without zeros"):
        half_rule(LinearModel((1.0, 2.0), (1.0, 3.0, 2.0), 1.0), 1)


def test_integrating_process_with_three_lags():
    m = lags(10.0, 2.0, 1.0, gain=0.05, dead_time=3.0, integrators=1)
    assert simc_pi(m).theta == pytest.approx(3.0 + 5.0 + 2.0 + 1.0, rel=1e-12)
    pid = simc_pid(m)  # τ2 = 10 + 2/2, θ = 3 + 2/2 + 1
    assert (pid.tau_d, pid.theta) == pytest.approx((11.0, 5.0), rel=1e-12)


def test_no_effective_delay_takes_the_dominant_time_constant():
    """τc = θ = 0 is no rule: a delay-free lag gets τc = its time constant (module notes)."""
    assert simc_pi(lags(10.0)).tau_c == pytest.approx(10.0)
    from gluedose.controllers._simc import dominant_time_constant

    osc = LinearModel((0.04,), (1.0, 0.16, 0.04), 2.0)
    assert dominant_time_constant(osc.structure()) == pytest.approx(5.0 / 0.4)  # τ0/ζ


def test_oscillating_process_with_a_second_pair():
    # pairs (τ0 = 5, ζ = 0.4) and (τ0 = 2, ζ = 0.1): the second goes into θ as 2ζτ0 = 0.4
    den = np.polymul([25.0, 4.0, 1.0], [4.0, 0.4, 1.0])
    pid = simc_pid(LinearModel((1.0,), tuple(den), 1.0))
    assert (pid.tau0, pid.zeta, pid.theta) == pytest.approx((5.0, 0.4, 1.4), rel=1e-12)


def test_smith_pi_on_an_oscillating_process_keeps_the_resonance_margin():
    from gluedose.controllers._simc import oscillating_pi_tau_c

    osc = LinearModel((0.04,), (1.0, 0.16, 0.04), 2.0)
    t = simc_smith_pi(osc)
    assert t.tau_c == pytest.approx(max(2.0, oscillating_pi_tau_c(5.0, 0.4, 0.0)), rel=1e-12)
    assert t.tau_c > 2.0


def test_pid_simc_tracking_time_is_the_geometric_mean_even_for_a_short_derivative():
    # Åström & Hägglund's rule for the back-calculation time: Tt = √(τI·τD) when there is a
    # derivative, τI without one. The fourth-order process has τD = 0.22 s < 1 s.
    from gluedose.controllers import DesignContext, make_controller

    ctx = DesignContext(model=FOURTH, dt=0.001, u_min=-10.0, u_max=10.0)
    used = make_controller("pid-simc", {}, ctx).parameters
    assert used["tt"] == pytest.approx(np.sqrt(0.224 * 0.22), rel=1e-12)
    used = make_controller("pid-simc", {"tau_d": 0.0}, ctx).parameters
    assert used["tt"] == pytest.approx(0.224, rel=1e-12)


def test_default_tau_c_for_short_time_scales_and_no_time_scale_at_all():
    # under a second: τc = θ for an integrator with a 0.5 s delay (Kc = 1/(k'·2θ), τI = 8θ),
    # τc = τ for a delay-free 0.5 s lag (Kc = τ/(k·τc) = 1, τI = min(τ, 4τc))
    pi = simc_pi(lags(gain=2.0, dead_time=0.5, integrators=1))
    assert (pi.tau_c, pi.kc, pi.tau_i) == pytest.approx((0.5, 0.5, 4.0), rel=1e-12)
    pi = simc_pi(lags(0.5))
    assert (pi.tau_c, pi.kc, pi.tau_i) == pytest.approx((0.5, 1.0, 0.5), rel=1e-12)
    # a pure integrator without delay has no time scale: refused in one line, never 1/0
    with pytest.raises(ConfigError, match="no time scale"):
        simc_pi(lags(integrators=1))
    with pytest.raises(ConfigError, match="effective delay > 0"):
        simc_pi(lags(5.0), tau_c=0.0)


def test_the_reduced_model_is_reported_as_it_was_used():
    pi, pid = simc_pi(FOURTH), simc_pid(FOURTH)
    assert (pi.process, pi.tau2, pi.tau_d) == ("foptd", 0.0, 0.0)
    assert (pid.process, pid.tau2) == ("soptd", pytest.approx(0.22, rel=1e-12))
    dbl = simc_pid(lags(gain=0.5, dead_time=2.0, integrators=2))
    assert (dbl.process, dbl.tau2, dbl.tau1) == ("double-integrating", 0.0, np.inf)
