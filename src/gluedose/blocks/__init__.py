"""Function blocks shared by the simulations and the runtime: the loop block, status bits, alarms.

Pure synchronous objects (no clock, no I/O): the line's simulation and the runtime drive the
same blocks, so a lockstep run of the runtime is the simulation, and every fault case is a plain
unit test. Layer: above ``simulation`` (the loop block drives its ``LoopStep``), below ``line``
and ``runtime``.
"""

from typing import TYPE_CHECKING, Any

from gluedose.blocks._alarms import (
    ANNUNCIATED,
    PRIORITIES,
    STATES,
    Alarm,
    AlarmChange,
    AlarmConfig,
    AlarmSet,
    AlarmView,
    Hysteresis,
    parse_alarm_text,
)
from gluedose.blocks._status import BIT_NAMES, PV_BAD, Status, bit_names

if TYPE_CHECKING:
    from gluedose.blocks._loop import (
        FAULT_REACTIONS,
        MODES,
        Commands,
        Event,
        LoopBlock,
        LoopConfig,
        LoopOutput,
        Reading,
    )

#: Names of the loop block, imported on first use: the block pulls in the controllers (numba,
#: scipy), which readers of the status bits and alarms (``gluedose history``) do not need.
_LOOP_NAMES = ("FAULT_REACTIONS", "MODES", "Commands", "Event", "LoopBlock", "LoopConfig",
               "LoopOutput", "Reading")


def __getattr__(name: str) -> Any:
    if name in _LOOP_NAMES:
        from gluedose.blocks import _loop

        return getattr(_loop, name)
    raise AttributeError(f"module 'gluedose.blocks' has no attribute {name!r}")

__all__ = [
    "ANNUNCIATED",
    "BIT_NAMES",
    "FAULT_REACTIONS",
    "MODES",
    "PRIORITIES",
    "PV_BAD",
    "STATES",
    "Alarm",
    "AlarmChange",
    "AlarmConfig",
    "AlarmSet",
    "AlarmView",
    "Commands",
    "Event",
    "Hysteresis",
    "LoopBlock",
    "LoopConfig",
    "LoopOutput",
    "Reading",
    "Status",
    "bit_names",
    "parse_alarm_text",
]
