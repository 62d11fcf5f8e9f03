"""Runtime: the loop block, the scheduler, plant I/O (OPC UA, Modbus), the twin, the historian.

Importing this package never imports asyncua or pymodbus: the adapters import them inside
their functions and raise :class:`~gluedose.errors.MissingDependency` when they are missing.
"""

from gluedose.blocks import (
    BIT_NAMES,
    FAULT_REACTIONS,
    MODES,
    PV_BAD,
    Commands,
    Event,
    LoopBlock,
    LoopConfig,
    LoopOutput,
    Reading,
    Status,
    bit_names,
)
from gluedose.runtime._config import RunSettings, build_settings
from gluedose.runtime._core import Actuator, LoopStep, StepOutput, runtime_controller
from gluedose.runtime._faults import load_faults
from gluedose.runtime._historian import Historian, export_csv
from gluedose.runtime._runner import CommandInbox, LoopRun, run, run_async
from gluedose.runtime._scheduler import (
    CycleTiming,
    FixedRateScheduler,
    LockstepClock,
    RealtimeClock,
)
from gluedose.runtime._steptest import StepPlan, StepProgram, plan_step, run_steptest
from gluedose.runtime._twin import Twin
from gluedose.runtime._twin_server import TwinServer, loopback_only

__all__ = [
    "BIT_NAMES",
    "FAULT_REACTIONS",
    "MODES",
    "PV_BAD",
    "Actuator",
    "CommandInbox",
    "Commands",
    "CycleTiming",
    "Event",
    "FixedRateScheduler",
    "Historian",
    "LockstepClock",
    "LoopBlock",
    "LoopConfig",
    "LoopOutput",
    "LoopRun",
    "LoopStep",
    "Reading",
    "RealtimeClock",
    "RunSettings",
    "Status",
    "StepOutput",
    "StepPlan",
    "StepProgram",
    "Twin",
    "TwinServer",
    "bit_names",
    "build_settings",
    "export_csv",
    "load_faults",
    "loopback_only",
    "plan_step",
    "run",
    "run_async",
    "run_steptest",
    "runtime_controller",
]
