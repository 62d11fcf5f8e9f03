"""The web HMI on today's runner, attached from outside: the HMI's harness and the runner's model.

Attaches an :class:`HmiServer` to a run of :func:`gluedose.runtime.run_async` (the real
runner, loop block, scheduler, historian; its ``on_ready`` hook) from outside, the way the
runner will do it itself (``gluedose run --hmi HOST:PORT --users FILE``); the HMI's tests and
benchmarks run it with the embedded twin:

- :class:`RuntimeTap` wraps the run's historian writes: after each period it updates the
  loop's :class:`LoopView` snapshot, feeds the loop's alarms (one ISA-18.2 alarm per status
  condition, their changes logged as ``alarm`` events), applies the alarm commands posted since
  the last period and calls :meth:`HmiServer.publish`;
- :class:`TapCore` is the :class:`~gluedose.runtime._gateway.GatewayCore` behind the runtime's
  one write path, :class:`~gluedose.runtime._gateway.Gateway` (role check, validation, audit
  row, command inbox): loop commands go to the run's :class:`CommandInbox`, alarm commands to
  the tap, audit rows to the ``audit`` callable given.

The HMI reads and writes through ``Gateway(TapCore(...))`` only.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from gluedose.blocks import AlarmConfig, AlarmSet, AlarmView, Commands, Status
from gluedose.errors import ConfigError
from gluedose.runtime._access import LoopView

log = logging.getLogger(__name__)

#: The loop's alarms: one per status condition (id = the bit's contract name).
LOOP_ALARMS: tuple[tuple[Status, str, str], ...] = (
    (Status.IO_READ, "high", "the PV read failed or timed out"),
    (Status.IO_WRITE, "high", "the pump command write failed or timed out"),
    (Status.PV_NAN, "high", "the PV is not a number"),
    (Status.PV_LIMIT, "medium", "the PV is outside its limits"),
    (Status.PV_FROZEN, "medium", "the PV is frozen while the output moves"),
    (Status.PV_SPIKE, "low", "the PV jumped faster than credible"),
    (Status.CV_READBACK, "high", "the pump does not follow its command"),
    (Status.SP_INVALID, "low", "the setpoint was invalid and is held or clamped"),
)


@dataclass(frozen=True, slots=True)
class AlarmCommand:
    """An operator's alarm command, applied by the tap on the control thread."""

    area: str
    alarm_id: str
    action: str  # "ack" | "shelve" | "unshelve"
    by: str
    reason: str = ""
    until: float = 0.0  # shelved until [s, the loop's t]


def loop_alarm_set(off_delay: float = 1.0) -> AlarmSet:
    """The alarms of one loop (:data:`LOOP_ALARMS`), with an off-delay [s] against chatter."""
    from gluedose.blocks import BIT_NAMES

    return AlarmSet(AlarmConfig(id=BIT_NAMES[bit], message=msg, priority=prio,
                                off_delay=off_delay) for bit, prio, msg in LOOP_ALARMS)


class TapCore:
    """The runtime as the gateway and the HMI see it (thread-safe snapshots; module docstring).

    Parameters
    ----------
    inbox : CommandInbox
        The run's operator command inbox.
    audit : callable
        ``audit(user, role, client, target, old, new, result)``: stores one audit row (raises
        if it could not).
    """

    def __init__(self, inbox: Any, audit: Callable[[str, str, str, str, str, str, str], None]
                 ) -> None:
        self._inbox = inbox
        self._audit = audit
        self._lock = threading.Lock()
        self._views: dict[str, LoopView] = {}
        self._alarms: list[tuple[str, AlarmView]] = []
        self._alarm_cmds: list[AlarmCommand] = []
        self.unapplied: list[tuple[str, Any]] = []  # accepted commands this runner cannot apply

    # -- GatewayCore ----------------------------------------------------------------------------
    def loop_names(self) -> tuple[str, ...]:
        """The loops (known after their first period)."""
        with self._lock:
            return tuple(self._views)

    def loop_view(self, name: str) -> LoopView:
        """One loop after its last period (KeyError for an unknown loop)."""
        with self._lock:
            return self._views[name]

    def alarm_views(self) -> list[tuple[str, Any]]:
        """(area, AlarmView) of every alarm."""
        with self._lock:
            return list(self._alarms)

    def post(self, area: str, cmd: Commands) -> None:
        """Loop fields to the inbox, alarm fields to the tap's next period."""
        if cmd.ack_alarm is not None:
            self._post_alarm(AlarmCommand(area, cmd.ack_alarm, "ack", cmd.source))
        if cmd.unshelve is not None:
            self._post_alarm(AlarmCommand(area, cmd.unshelve, "unshelve", cmd.source))
        if cmd.shelve is not None:
            aid, reason, until = cmd.shelve
            self._post_alarm(AlarmCommand(area, aid, "shelve", cmd.source, reason, until))
        if cmd.tuning:
            log.warning("tuning %s by %s accepted but not applied: this runner applies no "
                        "tuning", dict(cmd.tuning), cmd.source)
            with self._lock:
                self.unapplied.append((area, cmd))
        if cmd.mode is not None or cmd.manual_value is not None or cmd.setpoint is not None \
                or cmd.ack:
            self._inbox.post(area, Commands(mode=cmd.mode, manual_value=cmd.manual_value,
                                            setpoint=cmd.setpoint, ack=cmd.ack,
                                            source=cmd.source))

    def audit(self, user: str, role: str, client: str, target: str, old: str, new: str,
              result: str) -> None:
        """One audit row (the ``audit`` callable)."""
        self._audit(user, role, client, target, old, new, result)

    # -- the control thread's side ------------------------------------------------------------
    def _post_alarm(self, cmd: AlarmCommand) -> None:
        with self._lock:
            self._alarm_cmds.append(cmd)

    def take_alarm_commands(self) -> list[AlarmCommand]:
        """The alarm commands posted since the last period."""
        with self._lock:
            out, self._alarm_cmds = self._alarm_cmds, []
        return out

    def update(self, view: LoopView, alarms: list[tuple[str, AlarmView]]) -> None:
        """Replace the loop's snapshot and its alarms (control thread, once a period)."""
        with self._lock:
            self._views[view.name] = view
            self._alarms = [a for a in self._alarms if a[0] != view.name] + alarms


def _floats(m: Mapping[str, Any]) -> dict[str, float]:
    out = {}
    for k, v in m.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            continue
        out[str(k)] = float(v)
    return out


class RuntimeTap:
    """Taps a :class:`~gluedose.runtime.LoopRun` for the HMI (module docstring).

    Parameters
    ----------
    core : TapCore
        Where the snapshots go and the alarm commands come from.
    publish : callable
        :meth:`HmiServer.publish`.
    pv_unit, cv_unit : str
        Engineering units of the PV and the output.
    """

    def __init__(self, core: TapCore, publish: Callable[..., None], *,
                 pv_unit: str = "", cv_unit: str = "") -> None:
        self.core = core
        self.publish = publish
        self.pv_unit, self.cv_unit = pv_unit, cv_unit
        self.alarms = loop_alarm_set()
        self.loop: Any = None

    def attach(self, loop: Any) -> None:
        """``on_ready`` of :func:`run_async`: wrap the run's historian writes."""
        self.loop = loop
        period = loop.historian.period

        def tapped(name: str, k: int, t: float, sp: float | None, pv: float | None,
                   pv_raw: float | None, cv: float | None, cv_applied: float | None, mode: str,
                   status: int, late_ms: float | None,
                   events: list[tuple[str, str]] | tuple[()] = ()) -> None:
            ev = list(events)
            ev.extend(self._alarms_step(t, status))
            period(name, k, t, sp, pv, pv_raw, cv, cv_applied, mode, status, late_ms, ev)
            self._snapshot(name, k, t, sp, pv, pv_raw, cv, cv_applied, mode, status)
            self.publish(name, k, t, math.nan if sp is None else sp, pv,
                         math.nan if cv is None else cv,
                         math.nan if cv_applied is None else cv_applied, mode, status)

        loop.historian.period = tapped

    def _alarms_step(self, t: float, status: int) -> list[tuple[str, str]]:
        from gluedose.blocks import BIT_NAMES

        changes = []
        for c in self.core.take_alarm_commands():
            try:
                if c.action == "ack":
                    changes += self.alarms.acknowledge(t, c.by, c.alarm_id)
                elif c.action == "shelve":
                    changes += self.alarms.shelve(t, c.by, c.alarm_id, c.reason, c.until)
                elif c.action == "unshelve":
                    changes += self.alarms.unshelve(t, c.by, c.alarm_id)
            except ConfigError as exc:  # an id gone, an expiry passed meanwhile: say so
                changes_text = f"{c.action} of {c.alarm_id} by {c.by} not applied: {exc}"
                log.warning("%s", changes_text)
        changes += self.alarms.update(t, {BIT_NAMES[bit]: bool(status & bit)
                                          for bit, _, _ in LOOP_ALARMS})
        return [("alarm", ch.text) for ch in changes]

    def _snapshot(self, name: str, k: int, t: float, sp: float | None, pv: float | None,
                  pv_raw: float | None, cv: float | None, cv_applied: float | None, mode: str,
                  status: int) -> None:
        lp = self.loop
        s = lp.settings
        ctrl = lp.controller
        try:
            signals = _floats(ctrl.signals())
        except (AttributeError, NotImplementedError, ValueError):
            signals = {}
        view = LoopView(
            name=name, k=k, t=t, sp=math.nan if sp is None else sp, pv=pv, pv_raw=pv_raw,
            cv=math.nan if cv is None else cv,
            cv_applied=math.nan if cv_applied is None else cv_applied, mode=mode,
            status=status, latched=int(lp.block.latched),
            manual_value=float(lp.block.manual_value), kind=str(ctrl.kind),
            pv_unit=self.pv_unit, cv_unit=self.cv_unit,
            limits={"sp_min": s.loop.sp_min, "sp_max": s.loop.sp_max,
                    "u_min": s.scenario.actuator.u_min, "u_max": s.scenario.actuator.u_max},
            tuning=_floats(ctrl.parameters), signals=signals)
        self.core.update(view, [(name, v) for v in self.alarms.views()])
