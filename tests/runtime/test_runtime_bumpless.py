"""Bumpless manual → auto through the loop block, for every kind (docs/runtime.md).

After ≥ 60 s of manual at output U with the PV steady at the setpoint, the first automatic
output is U within 1e-3 of the actuator span. The plant is the twin in lockstep (plant-scale,
noise-free), so PV settles at G(0)·U exactly; the block drives the core's LoopStep.
"""

import pytest

from gluedose.controllers import controller_kinds
from gluedose.runtime import Actuator, Commands, LoopBlock, LoopConfig, LoopStep, Reading
from gluedose.runtime._core import runtime_controller
from gluedose.runtime._twin import Twin
from gluedose.simulation import load_scenario

U = 10.0
DT = 0.02


@pytest.mark.parametrize("kind", sorted(controller_kinds()))
def test_manual_to_auto_is_bumpless_for_every_kind(kind):
    sc = load_scenario("plant-scale").override("disturbance", {})
    ctrl = runtime_controller(sc, kind, None, DT)
    act = Actuator.from_scenario(sc, DT)
    block = LoopBlock(LoopConfig(period=DT, initial_mode="manual"), LoopStep(ctrl, act, 0.0))
    twin = Twin(sc, lockstep=True)
    sp = U * sc.simulated_model.dc_gain
    out = None
    for k in range(round(65.0 / DT)):  # 65 s of manual (>= 60 s): settled after the dead time
        cmd = Commands(manual_value=U) if k == 0 else Commands()
        out = block.step(Reading(twin.measure()), sp, cmd)
        twin.command(out.cv_applied)
        twin.advance_to((k + 1) * DT)
    assert out.mode == "manual"
    assert out.cv_applied == U
    out = block.step(Reading(twin.measure()), sp, Commands(mode="auto"))
    assert out.mode == "auto"
    assert abs(out.cv_applied - U) <= 1e-3 * (sc.actuator.u_max - sc.actuator.u_min), kind
