"""Every registered controller kind obeys the protocol (docs/design.md (architecture))."""

import numpy as np
import pytest

from gluedose.checks import check_controller
from gluedose.controllers import DesignContext, controller_kinds, make_controller
from gluedose.plants import paper_plant

KINDS = sorted(controller_kinds())
CONTEXTS = {
    "plant-scale": DesignContext(
        model=paper_plant(), dt=0.01, u_min=-15.0, u_max=35.0, time_scale=80.0
    ),
    "paper-scale": DesignContext(
        model=paper_plant(), dt=0.001, time_scale=2.0, plant_kind="paper-approx"
    ),
}


@pytest.mark.parametrize("context", sorted(CONTEXTS))
@pytest.mark.parametrize("kind", KINDS)
def test_contract(kind, context):
    ctx = CONTEXTS[context]
    check_controller(lambda: make_controller(kind, {}, ctx), uses_applied_input=kind != "constant")


def test_builtin_kinds_are_registered():
    assert {"constant", "pi-simc", "pid-simc", "smith-pi"} <= set(KINDS)


@pytest.mark.parametrize("kind", KINDS)
def test_unknown_parameter_is_rejected(kind):
    from gluedose.errors import ConfigError

    with pytest.raises(ConfigError, match="setpiont"):
        make_controller(kind, {"setpiont": 1.0})


@pytest.mark.parametrize("kind", KINDS)
def test_tiny_signals_do_not_raise(kind):
    """Denormal and tiny finite samples (a PV at rest, a setpoint of 1e-95) are ordinary values:
    no kernel may raise (numba raises ZeroDivisionError where numpy would give inf)."""
    ctrl = make_controller(kind, {}, CONTEXTS["plant-scale"])
    for y, r in [(0.0, 1e-95), (5e-324, 5e-324), (1e-300, -1e-300), (0.0, 0.0), (1e-95, 1e-95)]:
        for _ in range(50):
            u = ctrl.update(y, r)
            ctrl.track(min(35.0, max(-15.0, u)))
            assert np.isfinite(u), (kind, y, r)
