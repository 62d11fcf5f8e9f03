"""The station's alarms after ISA-18.2: each sequencer and tank alarm as a stateful alarm.

The sequencers (:mod:`gluedose.line._sequencer`) raise *events* (a case below its low-low
level, a batch aborted, …) and latch their conditions; :class:`StationAlarms` turns the latched
conditions into :class:`~gluedose.blocks.Alarm` objects with states (unack, ack, rtn-unack,
shelved), priorities and an off-delay, evaluated once per station step — the same machinery as
the loop block's alarms, so one alarm list holds both. Ids: ``station:<layer>:<kind>`` and
``station:tank:<material>:<low|empty>``.

============================  ==============================================  =========
id (kind)                     condition                                       priority
============================  ==============================================  =========
``case-dry``                  the case is empty (re-armed above low-low)      critical
``case-low-low``              below low-low (re-armed at low)                 high
``batch-aborted``             the sequencer is in its fault step (a timeout,  high
                              a valve that did not close), until the retry
``batch-held``                a fill waits for an empty tank                  medium
``agitator-stuck``            the batch mixes but the agitator does not run   high
``tank:<m>:empty``            at the tank's empty switch                      high
``tank:<m>:low``              below the tank's low level                      low
============================  ==============================================  =========
"""

from __future__ import annotations

from gluedose.blocks import AlarmChange, AlarmConfig, AlarmSet
from gluedose.line._recipe import RAW_MATERIALS
from gluedose.line._sequencer import Step
from gluedose.line._station import StationProgram

__all__ = ["OFF_DELAY", "StationAlarms"]

OFF_DELAY = 5.0  #: [s] a station alarm returns after its condition was gone this long

_CASE = (("case-dry", "critical", "the glue case is empty"),
         ("case-low-low", "high", "the glue case is below its low-low level"),
         ("batch-aborted", "high", "a batch was aborted"),
         ("batch-held", "medium", "a batch waits for an empty tank"),
         ("agitator-stuck", "high", "the agitator does not run"))
_TANK = (("empty", "high", "at its empty switch"), ("low", "low", "below its low level"))
_ABORTS = ("level-detector-timeout", "valve-not-closed", "discharge-timeout")


class StationAlarms:
    """The station's ISA-18.2 alarms over a :class:`StationProgram` (module docstring)."""

    def __init__(self, program: StationProgram) -> None:
        self.program = program
        self.alarms = AlarmSet()
        for layer in program.layers:
            for kind, prio, msg in _CASE:
                self.alarms.add(AlarmConfig(id=f"station:{layer}:{kind}", priority=prio,
                                            message=f"{layer}: {msg}", off_delay=OFF_DELAY))
        for m in RAW_MATERIALS:
            for kind, prio, msg in _TANK:
                self.alarms.add(AlarmConfig(id=f"station:tank:{m}:{kind}", priority=prio,
                                            message=f"{m} tank {msg}", off_delay=OFF_DELAY))
        self._seen = 0

    def update(self, t: float) -> list[AlarmChange]:
        """The conditions after the station step at ``t``; the state changes."""
        prog = self.program
        messages: dict[str, str] = {}
        for a in prog.alarms[self._seen:]:  # the sequencers' texts name what happened
            if a.kind.startswith("raw-material-"):
                for m in RAW_MATERIALS:
                    if a.text.startswith(f"{m} "):
                        messages[f"station:tank:{m}:{a.kind.removeprefix('raw-material-')}"] = \
                            a.text
                continue
            kind = "batch-aborted" if a.kind in _ABORTS else a.kind
            for layer in prog.layers:
                if a.text.startswith(layer):
                    messages[f"station:{layer}:{kind}"] = a.text
        self._seen = len(prog.alarms)
        conditions: dict[str, bool] = {}
        for c, layer in enumerate(prog.layers):
            st = prog.states[c]
            latched = st.latched
            conditions[f"station:{layer}:case-dry"] = "dry" in latched
            conditions[f"station:{layer}:case-low-low"] = "low-low" in latched
            conditions[f"station:{layer}:batch-aborted"] = st.step is Step.FAULT
            conditions[f"station:{layer}:batch-held"] = any(k.startswith("held:")
                                                            for k in latched)
            conditions[f"station:{layer}:agitator-stuck"] = "agitator" in latched
        tanks = prog.tank_latched
        for i, m in enumerate(RAW_MATERIALS):
            conditions[f"station:tank:{m}:empty"] = f"empty:{i}" in tanks
            conditions[f"station:tank:{m}:low"] = f"low:{i}" in tanks
        return self.alarms.update(t, conditions, messages)
