"""The one write path of the runtime: role check → validation → audit row → command inbox.

:class:`Gateway` is the :class:`~gluedose.runtime._access.RuntimeAccess` that the OPC UA server
and the web HMI share. Every write attempt, from either, goes through :meth:`Gateway.write`:

1. **role**: the least role of the target (:func:`~gluedose.runtime._access.write_role`, the
   role table) against the writer's; below it → ``BadUserAccessDenied``;
2. **validation**, like any input from outside: the target must exist (``BadNodeIdUnknown``),
   the value have the target's type (``BadTypeMismatch``: a number for ``Setpoint``,
   ``ManualValue`` and ``Tuning/<name>``, a string for ``Mode``, ``True`` for an
   acknowledgement), be finite and within the loop's limits (``BadOutOfRange``: ``sp_min`` ≤
   setpoint ≤ ``sp_max``, ``u_min`` ≤ manual value ≤ ``u_max``, from ``LoopView.limits``), and
   be one of its choices (``BadInvalidArgument``: a mode of ``inactive`` / ``manual`` /
   ``auto``, a shelve reason and a duration up to :data:`MAX_SHELVE_S`). ``Limits/<name>`` are
   shown but set only in the runtime's configuration (``BadNotWritable``);
3. **audit**: one row for every attempt, accepted or refused — who, role, client address,
   target, old value, new value, result (``Good`` or ``<code>: <why>``). The core's
   ``audit`` writes it (the historian hash-chains the rows); if it fails, the write is not
   applied (``BadInternalError``): nothing changes that the trail does not show;
4. **apply** (accepted only): the loop block's :class:`~gluedose.blocks.Commands` are posted to
   the area's inbox; the block applies them at its next period (and logs a ``write`` event).

A refused write changes nothing. The gateway holds no state; the core is the runtime
(:class:`GatewayCore`), a fake in the tests.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

from gluedose.blocks._loop import REQUESTABLE_MODES, Commands
from gluedose.runtime._access import LoopView, Principal, WriteResult, role_allows, write_role

log = logging.getLogger(__name__)

MAX_SHELVE_S = 24 * 3600.0  # [s] the longest a person may shelve an alarm
MAX_REASON_CHARS = 200
MAX_SHOWN_CHARS = 200  # values longer than this are cut in the audit row


class GatewayCore(Protocol):
    """What the gateway needs of the runtime (thread-safe: called from the server's thread)."""

    def loop_names(self) -> tuple[str, ...]:
        """The loops (``flow``; ``surface``, ``core``)."""

    def loop_view(self, name: str) -> LoopView:
        """One loop after its last period (KeyError for an unknown loop)."""

    def alarm_views(self) -> list[tuple[str, Any]]:
        """(area, :class:`~gluedose.blocks.AlarmView`) of every alarm."""

    def post(self, area: str, cmd: Commands) -> None:
        """Queue ``cmd`` for the block of ``area`` (a loop; later the station), non-blocking."""

    def audit(self, user: str, role: str, client: str, target: str, old: str, new: str,
              result: str) -> None:
        """Append one audit row (raises if it could not be stored)."""


class _Refused(Exception):
    """A write refused with an OPC UA status code name and a one-line reason."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.old = ""  # the target's value when it is known


def show(value: Any) -> str:
    """A value as the audit row's ``old`` / ``new`` text (bounded, one line).

    Examples
    --------
    >>> show(50.0), show(float("nan")), show("auto"), show("a\\nb"), show(None)
    ('50.0', 'nan', 'auto', "'a\\\\nb'", '')
    """
    if value is None:
        return ""
    text = value if isinstance(value, str) and value.isprintable() else repr(value)
    return text if len(text) <= MAX_SHOWN_CHARS else text[:MAX_SHOWN_CHARS] + "…"


def _current(view: LoopView, parts: list[str]) -> str:
    """The value a loop target has now (the audit row's ``old``; "" if there is none)."""
    item = parts[2]
    if item == "Setpoint":
        return show(view.sp)
    if item == "ManualValue":
        return show(view.manual_value)
    if item == "Mode":
        return view.mode
    if item == "Acknowledge":
        return f"latched 0x{view.latched:04x}"
    table = view.tuning if item == "Tuning" else view.limits
    return show(table.get(parts[3]))


def _number(what: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _Refused("BadTypeMismatch", f"{what} must be a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise _Refused("BadOutOfRange", f"{what} must be a finite number, got {v!r}")
    return v


def _within(what: str, v: float, lo: float, hi: float) -> float:
    if not lo <= v <= hi:
        raise _Refused("BadOutOfRange", f"{what} {v!r} outside [{lo!r}, {hi!r}]")
    return v


def _true(what: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise _Refused("BadTypeMismatch", f"{what} takes True, got {type(value).__name__}")
    if not value:
        raise _Refused("BadInvalidArgument", f"{what} takes True, got False")


def _shelve_args(value: Any, max_s: float) -> tuple[str, float]:
    if isinstance(value, Mapping):
        if set(value) != {"reason", "duration"}:
            raise _Refused("BadInvalidArgument", "Shelve takes reason and duration [s]")
        reason, duration = value["reason"], value["duration"]
    elif isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 2:
        reason, duration = value
    else:
        raise _Refused("BadTypeMismatch", "Shelve takes (reason, duration [s])")
    if not isinstance(reason, str):
        raise _Refused("BadTypeMismatch", "the shelve reason must be a string")
    reason = reason.strip()
    if not reason or len(reason) > MAX_REASON_CHARS or not reason.isprintable():
        raise _Refused("BadInvalidArgument", f"the shelve reason must be 1-{MAX_REASON_CHARS} "
                       "printable characters")
    d = _number("the shelve duration [s]", duration)
    if not 0 < d <= max_s:
        raise _Refused("BadInvalidArgument", f"the shelve duration must be in (0, {max_s:g}] s, "
                       f"got {d!r}")
    return reason, d


class Gateway:
    """The runtime's :class:`~gluedose.runtime._access.RuntimeAccess` (module docstring).

    Parameters
    ----------
    core : GatewayCore
        The runtime: views, command inboxes and the audit trail.
    max_shelve_s : float, optional
        The longest shelving a person may ask for [s].
    """

    def __init__(self, core: GatewayCore, *, max_shelve_s: float = MAX_SHELVE_S) -> None:
        self.core = core
        self.max_shelve_s = max_shelve_s

    def loop_names(self) -> tuple[str, ...]:
        """The loops."""
        return self.core.loop_names()

    def loop_view(self, name: str) -> LoopView:
        """One loop after its last period (KeyError for an unknown loop)."""
        return self.core.loop_view(name)

    def alarm_views(self) -> list[tuple[str, Any]]:
        """(area, AlarmView) of every alarm."""
        return self.core.alarm_views()

    def write(self, who: Principal, target: str, value: Any) -> WriteResult:
        """Check the role, validate, audit and apply one write (never raises for bad input).

        Parameters
        ----------
        who : Principal
            The authenticated writer (user, role, client address).
        target : str
            The value's path under ``Objects/Gluedose/`` (``Loops/flow/Setpoint``, …).
        value : Any
            The new value (a number, a mode string, True for an acknowledgement, (reason,
            duration [s]) for ``Shelve``).

        Returns
        -------
        WriteResult
            ``Good`` or the refusal's OPC UA status code name, with the old and new values.
        """
        area, cmd = "", None
        try:
            old, area, cmd = self._decide(who, target, value)
            result = WriteResult("Good", "", old, show(value))
        except _Refused as r:
            result = WriteResult(r.code, r.message, r.old, show(value))
        return self._audited(who, target, result, area, cmd)

    def refuse(self, who: Principal, target: str, value: Any, code: str,
               message: str) -> WriteResult:
        """Audit and refuse an attempt the caller itself decided to refuse (a write of a node
        attribute other than the value, a node outside ``Objects/Gluedose``, …)."""
        return self._audited(who, target, WriteResult(code, message, "", show(value)), "", None)

    # -- the steps --------------------------------------------------------------------------
    def _audited(self, who: Principal, target: str, result: WriteResult, area: str,
                 cmd: Commands | None) -> WriteResult:
        text = result.code if result.ok else f"{result.code}: {result.message}"
        try:
            self.core.audit(who.user, who.role, who.client, show(target), result.old,
                            result.new, text)
        except Exception:  # the trail is the condition of a write: fail closed, and say why
            log.exception("audit row not stored: write of %s by %r refused", target, who.user)
            return WriteResult("BadInternalError", "the audit trail could not be written",
                               result.old, result.new)
        if result.ok and cmd is not None:
            self.core.post(area, cmd)
            log.info("write %s = %s by %r (%s, %s)", target, result.new, who.user, who.role,
                     who.client)
        else:
            log.warning("write %s refused for %r (%s, %s): %s", show(target), who.user,
                        who.role, who.client, text)
        return result

    def _decide(self, who: Principal, target: str, value: Any) -> tuple[str, str, Commands]:
        """(old value, area, commands) of an accepted write; raises _Refused otherwise."""
        needed = write_role(target)
        if needed is None:
            raise _Refused("BadNodeIdUnknown", f"{show(target)!r} is not a writable value")
        parts = target.split("/")
        if not role_allows(who.role, needed):
            r = _Refused("BadUserAccessDenied", f"{needed} or above may write this "
                         f"({who.user!r} is {who.role or 'nobody'})")
            r.old = self._old(parts)
            raise r
        if parts[0] == "Loops":
            return self._loop(who, parts, value)
        if parts[0] == "Alarms":
            return self._alarm(who, parts, value)
        raise _Refused("BadNodeIdUnknown", "this runtime has no mixing station")

    def _old(self, parts: list[str]) -> str:
        """The target's value now, "" when it does not exist (a refused write's row)."""
        if parts[0] == "Loops" and parts[1] in self.core.loop_names():
            return _current(self.core.loop_view(parts[1]), parts)
        if parts[0] == "Alarms":
            return next((str(v.state) for a, v in self.core.alarm_views()
                         if a == parts[1] and v.id == parts[2]), "")
        return ""

    def _view(self, loop: str) -> LoopView:
        if loop not in self.core.loop_names():
            raise _Refused("BadNodeIdUnknown", f"no loop {loop!r}")
        return self.core.loop_view(loop)

    def _loop(self, who: Principal, parts: list[str], value: Any
              ) -> tuple[str, str, Commands]:
        view = self._view(parts[1])
        old = _current(view, parts)
        try:
            return old, parts[1], self._loop_command(who, view, parts, value)
        except _Refused as r:
            r.old = old
            raise

    def _loop_command(self, who: Principal, view: LoopView, parts: list[str], value: Any
                      ) -> Commands:
        item, lim, src = parts[2], view.limits, who.user
        if item == "Setpoint":
            v = _within("setpoint", _number("the setpoint", value),
                        lim.get("sp_min", -math.inf), lim.get("sp_max", math.inf))
            return Commands(setpoint=v, source=src)
        if item == "ManualValue":
            v = _within("manual value", _number("the manual value", value),
                        lim.get("u_min", -math.inf), lim.get("u_max", math.inf))
            return Commands(manual_value=v, source=src)
        if item == "Mode":
            if not isinstance(value, str):
                raise _Refused("BadTypeMismatch", f"the mode must be a string, got "
                               f"{type(value).__name__}")
            if value not in REQUESTABLE_MODES:
                raise _Refused("BadInvalidArgument", f"mode {show(value)!r}: expected one of "
                               f"{list(REQUESTABLE_MODES)}")
            return Commands(mode=value, source=src)
        if item == "Acknowledge":
            _true("Acknowledge", value)
            return Commands(ack=True, source=src)
        name = parts[3]
        if item == "Tuning":
            if name not in view.tuning:
                raise _Refused("BadNodeIdUnknown", f"{view.kind} has no parameter {name!r}; "
                               f"expected one of {sorted(view.tuning)}")
            v = _number(f"tuning {name}", value)
            return Commands(tuning={name: v}, source=src)
        # Limits/<name>
        if name not in lim:
            raise _Refused("BadNodeIdUnknown", f"no limit {name!r}; expected one of "
                           f"{sorted(lim)}")
        raise _Refused("BadNotWritable", "limits are set in the runtime's configuration")

    def _alarm(self, who: Principal, parts: list[str], value: Any
               ) -> tuple[str, str, Commands]:
        area, aid = parts[1], parts[2]
        found = [v for a, v in self.core.alarm_views() if a == area and v.id == aid]
        if not found:
            raise _Refused("BadNodeIdUnknown", f"no alarm {aid!r} in {area!r}")
        old = str(found[0].state)
        try:
            return old, area, self._alarm_command(who, parts, value)
        except _Refused as r:
            r.old = old
            raise

    def _alarm_command(self, who: Principal, parts: list[str], value: Any) -> Commands:
        area, aid, action, src = parts[1], parts[2], parts[3], who.user
        if action == "Acknowledge":
            _true("Acknowledge", value)
            return Commands(ack_alarm=aid, source=src)
        if action == "Unshelve":
            _true("Unshelve", value)
            return Commands(unshelve=aid, source=src)
        reason, duration = _shelve_args(value, self.max_shelve_s)
        # the alarm's clock is its area's: a loop's t (the station's: the run's first loop)
        loops = self.core.loop_names()
        clock = area if area in loops else (loops[0] if loops else None)
        if clock is None:
            raise _Refused("BadNodeIdUnknown", f"no clock for the alarms of {area!r}")
        until = self.core.loop_view(clock).t + duration
        return Commands(shelve=(aid, reason, until), source=src)
