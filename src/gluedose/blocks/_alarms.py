"""Alarms after ISA-18.2: a small state machine per alarm, pure (no clock, no I/O).

References
----------
.. [ISA] ANSI/ISA-18.2-2016, *Management of Alarm Systems for the Process Industries*,
   section 11 (alarm states, Fig. 5: the alarm state transition diagram).

An :class:`Alarm` takes the *condition* (the process fact, e.g. "the read failed") once per
call with the time, and operator commands (acknowledge, shelve, unshelve); it returns the state
changes as :class:`AlarmChange` objects, which the caller logs as ``alarm`` events. Nothing here
waits or reads a clock: the flood test, the on/off delays and shelving expiry are unit tests.

States (the ``state`` token of an event)
----------------------------------------
==============  ======================================================  =====================
state           meaning                                                 annunciated
==============  ======================================================  =====================
``normal``      condition inactive, nothing to acknowledge              no
``unack``       active, not acknowledged (A in ISA's figure)            yes, flashing
``ack``         active, acknowledged (B)                                yes, steady
``rtn-unack``   returned to normal, not acknowledged (C)                yes, flashing, dim
``shelved``     taken off the operator's list by a person, with a       no (listed as
                reason and an expiry (E); the condition is still         shelved)
                followed underneath
==============  ======================================================  =====================

Transitions: normal → unack when the condition has been true for ``on_delay``; unack → ack by
acknowledgement; unack → rtn-unack and ack → normal when it has been false for ``off_delay``;
rtn-unack → normal by acknowledgement, → unack when it comes back; any state → shelved by a
person; shelved → unack (condition active) or normal at expiry or when unshelved. The delays
are the ISA-18.2 on-delay and off-delay: a condition that flickers faster than them makes one
alarm, not one per flicker. An analog condition gets its deadband from :class:`Hysteresis`.

Event text (the contract other parts parse, e.g. ``gluedose alarms``)::

    "<id> <state> <priority>: <message>[ (by <who>[: <reason>])]"

``id`` has no spaces (``io_read``, ``health:gain``, ``station:surface:case-dry``); health
alarms' ids begin with ``health:`` and name the parameter.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from gluedose.errors import ConfigError

PRIORITIES = ("low", "medium", "high", "critical")
_EPS = 1e-9  # [s] times that differ by less are equal
STATES = ("normal", "unack", "ack", "rtn-unack", "shelved")
#: States an operator sees on the alarm list (shelved alarms are listed apart).
ANNUNCIATED = ("unack", "ack", "rtn-unack")


@dataclass(frozen=True, slots=True, kw_only=True)
class AlarmConfig:
    """What one alarm is and how it is delayed.

    Parameters
    ----------
    id : str
        Unique name without spaces (the event text's first word).
    message : str
        What the condition means, for the operator.
    priority : str
        ``low`` | ``medium`` | ``high`` | ``critical``.
    on_delay : float
        The condition must hold this long before the alarm is raised [s], >= 0.
    off_delay : float
        The condition must be gone this long before the alarm returns [s], >= 0.
    """

    id: str
    message: str = ""
    priority: str = "medium"
    on_delay: float = 0.0
    off_delay: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id or any(c.isspace() for c in self.id):
            raise ConfigError(f"alarm id must be a non-empty word without spaces, got "
                              f"{self.id!r}")
        if self.priority not in PRIORITIES:
            raise ConfigError(f"alarm {self.id}: priority must be one of {list(PRIORITIES)}, "
                              f"got {self.priority!r}")
        for name in ("on_delay", "off_delay"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"alarm {self.id}: {name} must be a number >= 0 [s], got "
                                  f"{v!r}")


@dataclass(frozen=True, slots=True)
class AlarmChange:
    """One state change of one alarm (logged as an ``alarm`` event)."""

    id: str
    state: str
    previous: str
    t: float
    priority: str
    message: str
    by: str = ""
    reason: str = ""

    @property
    def text(self) -> str:
        """The event text (module docstring)."""
        who = ""
        if self.by:
            who = f" (by {self.by}" + (f": {self.reason}" if self.reason else "") + ")"
        return f"{self.id} {self.state} {self.priority}: {self.message}{who}"

    @property
    def raised(self) -> bool:
        """The condition became an alarm (normal or rtn-unack → unack, not by unshelving)."""
        return self.state == "unack" and self.previous in ("normal", "rtn-unack")

    @property
    def returned(self) -> bool:
        """The condition went away (unack → rtn-unack, ack → normal)."""
        return (self.previous, self.state) in (("unack", "rtn-unack"), ("ack", "normal"))


@dataclass(frozen=True, slots=True)
class AlarmView:
    """An alarm as an alarm list shows it."""

    id: str
    state: str
    priority: str
    message: str
    active: bool
    since: float  # time of the last state change [s]
    raised_count: int
    shelved_until: float | None
    shelve_reason: str


def parse_alarm_text(text: str) -> tuple[str, str, str, str]:
    """(id, state, priority, rest) of an ``alarm`` event text; ValueError if it is not one.

    Examples
    --------
    >>> parse_alarm_text("health:gain unack medium: gain 12 % low")
    ('health:gain', 'unack', 'medium', 'gain 12 % low')
    """
    head, sep, rest = text.partition(": ")
    parts = head.split(" ")
    if not sep or len(parts) != 3 or parts[1] not in STATES or parts[2] not in PRIORITIES:
        raise ValueError(f"not an alarm event text: {text!r}")
    return parts[0], parts[1], parts[2], rest


class Alarm:
    """One ISA-18.2 alarm (module docstring).

    Parameters
    ----------
    config : AlarmConfig
        Identity, priority and delays.
    """

    def __init__(self, config: AlarmConfig) -> None:
        self.config = config
        self.state = "normal"
        self.active = False  # the condition after the on/off delays
        self.since = 0.0
        self.raised_count = 0
        self.message = config.message
        self._raw = False
        self._raw_since = 0.0
        self._shelved_until: float | None = None
        self._shelve_reason = ""
        self._before_shelve = "normal"

    def _to(self, state: str, t: float, by: str = "", reason: str = "") -> AlarmChange:
        change = AlarmChange(self.config.id, state, self.state, t, self.config.priority,
                             self.message, by, reason)
        if change.raised:
            self.raised_count += 1
        self.state = state
        self.since = t
        return change

    def update(self, t: float, condition: bool, message: str | None = None
               ) -> list[AlarmChange]:
        """Feed the condition at time ``t`` [s]; return the state changes it causes.

        ``message`` (optional) replaces the alarm's text from this change on (e.g. with the
        value that tripped it).
        """
        cfg = self.config
        changes: list[AlarmChange] = []
        if condition != self._raw:
            self._raw, self._raw_since = condition, t
        held = t - self._raw_since + _EPS  # k·T − j·T differs from (k − j)·T in the last bit
        if message is not None and condition:
            self.message = message
        if self._raw and not self.active and held >= cfg.on_delay:
            self.active = True
        elif not self._raw and self.active and held >= cfg.off_delay:
            self.active = False
        if self.state == "shelved":
            if self._shelved_until is not None and t >= self._shelved_until:
                changes.append(self._unshelve(t, "expiry"))
            return changes
        if self.active and self.state in ("normal", "rtn-unack"):
            changes.append(self._to("unack", t))
        elif not self.active and self.state == "unack":
            changes.append(self._to("rtn-unack", t))
        elif not self.active and self.state == "ack":
            changes.append(self._to("normal", t))
        return changes

    def acknowledge(self, t: float, by: str) -> list[AlarmChange]:
        """An operator acknowledges: unack → ack, rtn-unack → normal (else nothing)."""
        if self.state == "unack":
            return [self._to("ack", t, by)]
        if self.state == "rtn-unack":
            return [self._to("normal", t, by)]
        return []

    def shelve(self, t: float, by: str, reason: str, until: float) -> list[AlarmChange]:
        """Shelve until ``until`` [s] with a reason (both required; ConfigError otherwise)."""
        if not reason.strip():
            raise ConfigError(f"alarm {self.config.id}: shelving needs a reason")
        if not (math.isfinite(until) and until > t):
            raise ConfigError(f"alarm {self.config.id}: shelving needs an expiry after now, got "
                              f"{until!r}")
        self._shelved_until = until
        self._shelve_reason = reason.strip()
        if self.state == "shelved":
            return []
        self._before_shelve = self.state
        return [self._to("shelved", t, by, self._shelve_reason)]

    def unshelve(self, t: float, by: str) -> list[AlarmChange]:
        """Return a shelved alarm to the list now (else nothing)."""
        return [self._unshelve(t, by)] if self.state == "shelved" else []

    def _unshelve(self, t: float, by: str) -> AlarmChange:
        self._shelved_until = None
        self._shelve_reason = ""
        return self._to("unack" if self.active else "normal", t, by)

    def view(self) -> AlarmView:
        """The alarm as a list shows it."""
        c = self.config
        return AlarmView(c.id, self.state, c.priority, self.message, self.active, self.since,
                         self.raised_count, self._shelved_until, self._shelve_reason)


class AlarmSet:
    """The alarms of one area (a loop, the station), by id.

    Parameters
    ----------
    configs : iterable of AlarmConfig
        The alarms; ids must be unique.
    """

    def __init__(self, configs: Iterable[AlarmConfig] = ()) -> None:
        self._alarms: dict[str, Alarm] = {}
        for c in configs:
            self.add(c)

    def add(self, config: AlarmConfig) -> Alarm:
        """Add one alarm (ConfigError if its id is taken)."""
        if config.id in self._alarms:
            raise ConfigError(f"alarm id {config.id!r} given twice")
        alarm = Alarm(config)
        self._alarms[config.id] = alarm
        return alarm

    def __contains__(self, alarm_id: object) -> bool:
        return alarm_id in self._alarms

    def __getitem__(self, alarm_id: str) -> Alarm:
        return self._alarms[alarm_id]

    def ids(self) -> list[str]:
        """Alarm ids in the order they were added."""
        return list(self._alarms)

    def update(self, t: float, conditions: Mapping[str, bool],
               messages: Mapping[str, str] | None = None) -> list[AlarmChange]:
        """Feed each named condition (ids not named keep their last condition)."""
        out: list[AlarmChange] = []
        msgs = messages or {}
        for aid, alarm in self._alarms.items():
            cond = conditions.get(aid, alarm._raw)
            out.extend(alarm.update(t, bool(cond), msgs.get(aid)))
        return out

    def acknowledge(self, t: float, by: str, alarm_id: str | None = None) -> list[AlarmChange]:
        """Acknowledge one alarm, or all of them (``alarm_id`` None)."""
        if alarm_id is not None:
            return self._get(alarm_id).acknowledge(t, by)
        out: list[AlarmChange] = []
        for alarm in self._alarms.values():
            out.extend(alarm.acknowledge(t, by))
        return out

    def shelve(self, t: float, by: str, alarm_id: str, reason: str, until: float
               ) -> list[AlarmChange]:
        """Shelve one alarm (see :meth:`Alarm.shelve`)."""
        return self._get(alarm_id).shelve(t, by, reason, until)

    def unshelve(self, t: float, by: str, alarm_id: str) -> list[AlarmChange]:
        """Unshelve one alarm."""
        return self._get(alarm_id).unshelve(t, by)

    def command(self, t: float, by: str, *, ack_all: bool = False, ack: str | None = None,
                shelve: tuple[str, str, float] | None = None, unshelve: str | None = None
                ) -> tuple[list[AlarmChange], str | None]:
        """An operator's alarm command: (the state changes, why it was refused or None).

        ``ack_all`` acknowledges every alarm, ``ack`` one; ``shelve`` = (id, reason, until);
        an unknown alarm or a shelving without reason or expiry is refused, not raised.
        """
        changes: list[AlarmChange] = self.acknowledge(t, by) if ack_all else []
        try:
            if ack is not None:
                changes += self.acknowledge(t, by, ack)
            if shelve is not None:
                changes += self.shelve(t, by, *shelve)
            if unshelve is not None:
                changes += self.unshelve(t, by, unshelve)
        except ConfigError as exc:
            return changes, str(exc)
        return changes, None

    def _get(self, alarm_id: str) -> Alarm:
        try:
            return self._alarms[alarm_id]
        except KeyError:
            raise ConfigError(f"no alarm {alarm_id!r}; expected one of "
                              f"{sorted(self._alarms)}") from None

    def views(self) -> list[AlarmView]:
        """Every alarm as a list shows it."""
        return [a.view() for a in self._alarms.values()]

    def annunciated(self) -> list[AlarmView]:
        """The alarms an operator must see now (unack, ack, rtn-unack)."""
        return [v for v in self.views() if v.state in ANNUNCIATED]


class Hysteresis:
    """An analog limit with a deadband: the condition of a high (or low) alarm.

    Active when the value passes ``limit``; inactive again only once it is back past
    ``limit ∓ deadband`` (ISA-18.2's deadband), so noise around the limit makes one alarm.

    Parameters
    ----------
    limit : float
        The alarm limit [units].
    deadband : float
        The return margin [units], >= 0.
    high : bool
        True: a high alarm (value > limit); False: a low alarm (value < limit).
    """

    def __init__(self, limit: float, deadband: float, *, high: bool = True) -> None:
        if not (math.isfinite(limit) and math.isfinite(deadband) and deadband >= 0):
            raise ConfigError(f"hysteresis: limit and deadband >= 0 must be finite, got "
                              f"{limit!r}, {deadband!r}")
        self.limit, self.deadband, self.high = float(limit), float(deadband), high
        self.active = False

    def __call__(self, value: float) -> bool:
        """The condition for ``value`` (a NaN keeps the last condition)."""
        if math.isnan(value):
            return self.active
        if self.high:
            edge = self.limit - self.deadband if self.active else self.limit
            self.active = value > edge
        else:
            edge = self.limit + self.deadband if self.active else self.limit
            self.active = value < edge
        return self.active
