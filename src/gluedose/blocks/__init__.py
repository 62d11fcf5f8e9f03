"""Function blocks shared by the simulations and the runtime: the loop block, status bits, alarms.

Pure synchronous objects (no clock, no I/O): the line's simulation and the runtime drive the
same blocks, so a lockstep run of the runtime is the simulation, and every fault case is a plain
unit test. Layer: above ``simulation`` (the loop block drives its ``LoopStep``), below ``line``
and ``runtime``.
"""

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
from gluedose.blocks._status import BIT_NAMES, PV_BAD, Status, bit_names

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
