"""SIMC numbers for the paper's Eq. (4) plant.

Expected values: Skogestad (2003) rules applied by hand to the poles −0.0809, −0.1951
(τ1 = 12.366 s, τ2 = 5.125 s, θ = 3.73 s); the same figures are listed in shared/DESIGN.md §1:
PI Kc = 1.186, τI = 14.93 s; series PID Kc = 1.658, τI = 12.37 s, τD = 5.12 s;
Smith + PI on the delay-free part Kc = 2.913, τI = 14.93 s.
"""

import pytest

from gluedose.controllers import simc_pi, simc_pid, simc_smith_pi
from gluedose.errors import ConfigError
from gluedose.plants import LinearModel, paper_plant


def test_simc_pi():
    t = simc_pi(paper_plant())
    assert t.kc == pytest.approx(1.186, abs=5e-4)
    assert t.tau_i == pytest.approx(14.93, abs=5e-3)
    assert t.theta == pytest.approx(3.73 + 5.1248 / 2, abs=1e-3)


def test_simc_pid():
    t = simc_pid(paper_plant())
    assert (t.kc, t.tau_i, t.tau_d) == pytest.approx((1.658, 12.37, 5.12), abs=5e-3)


def test_simc_smith_pi():
    t = simc_smith_pi(paper_plant())
    assert (t.kc, t.tau_i) == pytest.approx((2.913, 14.93), abs=5e-3)


def test_first_order_without_delay_needs_tau_c():
    with pytest.raises(ConfigError, match="tau_c"):
        simc_pi(LinearModel((1.0,), (10.0, 1.0), 0.0))
    assert simc_pi(LinearModel((1.0,), (10.0, 1.0), 0.0), tau_c=2.0).kc == pytest.approx(5.0)


def test_complex_poles_are_rejected():
    with pytest.raises(ConfigError, match="real stable poles"):
        simc_pi(LinearModel((1.0,), (1.0, 0.2, 1.0), 1.0))
