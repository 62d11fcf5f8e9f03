"""The loop block: modes, PV validation, setpoint handling, fault reactions and alarms of a loop.

A pure synchronous object (after h11 and Siemens PID_Compact): the scheduler calls
:meth:`LoopBlock.step` once per period with this period's inputs (the reading and its quality,
the profile setpoint, operator commands, whether the cycle overran) and gets this period's
outputs and events back; :meth:`LoopBlock.finish` takes the outcome of the write. No ``await``,
no socket, no clock: every case below is a plain unit test. The sample step inside is the
core's :class:`~gluedose.simulation.LoopStep` (update → bad-output policy → actuator → track);
the block only decides *which* of its calls runs and with which output. Nothing here is specific
to a flow loop, but today only the runtime's loop (``gluedose run``) is this block: the dosing
line's two layer loops (:mod:`gluedose.line`) call ``LoopStep`` directly, without modes, PV
validation or fault reactions.

Modes (PID_Compact's states)
----------------------------
``inactive``
    Output = ``u_safe``. The controller follows the plant (``LoopStep.manual``).
``manual``
    Output = the manual value (set by the operator; on entry the last applied output).
``auto``
    Output = the controller's, through the actuator's absolute and rate limits.
``substitute``
    Auto with a bad PV: the fault reaction chooses the output; back to ``auto`` after
    ``recover_samples`` consecutive good samples (``recovery = "auto"``; the next good sample is
    automatic), or only after an acknowledgement once the PV is good again
    (``recovery = "latched"``). Each good sample in substitute lets the controller track the
    output (``LoopStep.manual``), so at least one tracked sample precedes every return to auto.

Reactions (a commissioning engineer's table; ``LoopStep`` call in the last column)
-------------------------------------------------------------------------------------
================================  ==========================================  =================
condition (status bit)            reaction                                    sample step
================================  ==========================================  =================
PV good, mode auto                controller output, limited                  ``auto(pv, sp)``
PV good, mode manual              manual value, limited                       ``manual(pv, sp,
                                                                              m)``
PV good, mode inactive            safe value, limited                         ``manual(pv, sp,
                                                                              s)``
bad PV in auto, fewer than        a *late sample*: stays auto, output held,   ``hold(out)``
``fault_samples`` in a row        controller paused, counted (no alarm)
bad PV in auto, ``fault_samples`` auto → substitute, reaction applies         ``hold(out)``
in a row: read failed (0x0008),
NaN/Inf (0x0200), outside limits
(0x0001), spike (0x0004), frozen
(0x0002)
  reaction ``hold``               output = last applied output before fault
  reaction ``substitute``         output = ``u_substitute``
  reaction ``safe``               output = ``u_safe``
  reaction ``manual``             mode → manual at the last applied output
bad PV in manual / inactive       manual / safe value, controller held        ``hold(m / s)``
PV good again in substitute       output as the reaction; controller follows  ``manual(pv, sp,
                                                                              out)``
  short fault, reaction hold      (≤ ``resume_samples`` bad) controller       ``hold(out)``
                                  paused
  ``recover_samples`` good        substitute → auto (``recovery = "auto"``)   next good:
                                                                              ``auto``
  latched                         stays substitute until ``ack`` and PV good
setpoint NaN/Inf (0x1000)         last valid setpoint kept                    (setpoint only)
setpoint outside limits (0x1000)  clamped to [sp_min, sp_max]                 (setpoint only)
controller output not finite      applied output held (core policy), alarm    ``auto`` →
                                                                              ok=False
actuator does not follow its      flagged; the controller tracks the          ``auto_readback``
command (0x0020)                  readback (external reset feedback)          (auto only)
write failed (0x0010)             flagged; the PLC's watchdog acts            (none)
cycle overrun (0x0800)            flagged and counted; no catch-up            (none)
period skipped by the scheduler   its row: pv NULL, status overrun, output    :meth:`skip`
                                  as it was, controller paused
================================  ==========================================  =================

PV validation: :mod:`gluedose.blocks._pv` (the rules, the frozen detection among them). A
sample with a PV bit is bad and never reaches ``update``. Setpoint: limits, then ramp
(``sp_rate_max`` [units/s]; the working setpoint moves at most ``sp_rate_max``·T a sample).
Actuator readback (when the tag map has one, e.g. a VFD's actual frequency): the readback read
this period is what the last *written* command made of the pump; |readback − last written| >
``readback_tolerance`` for ``readback_samples`` consecutive samples is ``cv_readback`` (a stuck
pump, a VFD in local or fault), flagged until one sample agrees again. While it is flagged in
auto the controller tracks the readback instead of its own command (external reset feedback):
no windup against a pump that does not move. The PV stays good: the mode does not change.
Bumpless: manual/inactive/substitute all call ``LoopStep.manual`` with a good PV, so the
controller tracks the applied output (``track(ua, manual=True)``) and takes over from it; on
auto → manual the manual value starts at the applied output. A short fault with reaction
``hold`` (at most ``resume_samples`` bad samples) and a late sample *pause* the controller
instead: the output never stopped being its own last one, so it resumes as if no time had
passed.

Alarms and events (ISA-18.2, :mod:`gluedose.blocks._alarms`)
------------------------------------------------------------
Each status bit but ``overrun`` is an alarm of the loop (id = the bit's name; priorities in
:data:`BIT_ALARMS`), plus ``controller_output`` (a bad controller output) and whatever the
runtime adds (:meth:`LoopBlock.add_alarm`, e.g. the link). On-delay ``fault_samples − 1``
periods, off-delay ``alarm_off_delay``: a bit that flickers makes one alarm. Each state change
is an ``alarm`` event (:attr:`AlarmChange.text`); a raised bit alarm is also a ``fault`` event
naming the bit, its return a ``fault-cleared`` event. ``overrun`` is counted, never an event.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from gluedose.blocks._alarms import AlarmConfig, AlarmSet, AlarmView
from gluedose.blocks._loop_types import (
    FAULT_REACTIONS,
    MODES,
    NO_COMMANDS,
    REQUESTABLE_MODES,
    Commands,
    Event,
    LoopConfig,
    LoopOutput,
    Reading,
)
from gluedose.blocks._pv import HOLD_ON_IO, FrozenDetector
from gluedose.blocks._status import BIT_NAMES, PV_BAD, Status, bit_names
from gluedose.errors import ConfigError
from gluedose.simulation import LoopStep, StepOutput

__all__ = ["FAULT_REACTIONS", "MODES", "Commands", "Event", "LoopBlock", "LoopConfig",
           "LoopOutput", "Reading"]

#: The loop's bit alarms: status bit → (priority, message).
BIT_ALARMS: dict[Status, tuple[str, str]] = {
    Status.IO_READ: ("high", "the PV cannot be read (link lost or plant not answering)"),
    Status.IO_WRITE: ("high", "the output cannot be written"),
    Status.PV_NAN: ("high", "the PV is not a number"),
    Status.PV_LIMIT: ("high", "the PV is outside its limits"),
    Status.PV_SPIKE: ("medium", "the PV changed faster than credible"),
    Status.PV_FROZEN: ("high", "the PV is frozen"),
    Status.CV_READBACK: ("high", "the pump does not follow its command"),
    Status.SP_INVALID: ("low", "the setpoint is invalid or outside its limits"),
}
_QUIET = int(Status.OVERRUN)


def _finite(v: float | None) -> bool:
    return v is not None and isinstance(v, int | float) and math.isfinite(v)


class LoopBlock:
    """Modes, validation, limits, fault reactions and alarms of one loop (module docstring).

    Parameters
    ----------
    config : LoopConfig
        Limits and reactions.
    step : LoopStep
        The core's sample step (controller + actuator) this block drives.
    """

    def __init__(self, config: LoopConfig, step: LoopStep) -> None:
        self.config = config
        self.loop_step = step
        self.mode = config.initial_mode
        self.manual_value = float(step.u_applied)
        self.latched = 0
        self.bad_outputs = 0
        self.late_samples = 0  # bad periods ridden through in auto
        self._k = 0
        self._status_prev = 0
        self._sp_work: float | None = None
        self._sp_target_valid: float | None = None
        self._sp_operator: float | None = None
        self._pv_good: float | None = None
        self._k_good = -1
        self._frozen = FrozenDetector(
            config.frozen_samples, config.frozen_output_move, config.frozen_tolerance,
            config.pv_resolution, config.noise_std, config.estimate_noise,
            config.frozen_repeats)
        self._bad_run = 0  # bad periods in a row in auto
        self._good_run = 0
        self._fault_bad = 0
        self._u_sub = 0.0
        self._acked = False
        self._cv_written: float | None = None
        self._rb_count = 0
        self._staged: tuple[LoopStep, int, str] | None = None
        on = (config.fault_samples - 1) * config.period
        self.alarms = AlarmSet(
            AlarmConfig(id=BIT_NAMES[bit], priority=prio, message=msg, on_delay=on,
                        off_delay=config.alarm_off_delay)
            for bit, (prio, msg) in BIT_ALARMS.items())
        self.alarms.add(AlarmConfig(id="controller_output", priority="high",
                                    message="the controller's output is not usable: output "
                                    "held", off_delay=config.alarm_off_delay))
        self._conditions: dict[str, bool] = {}

    @property
    def k(self) -> int:
        """The next period's number."""
        return self._k

    @property
    def t(self) -> float:
        """Loop time of the next period, k·T [s]."""
        return self._k * self.config.period

    def add_alarm(self, config: AlarmConfig) -> None:
        """Add an alarm whose condition the caller feeds (:meth:`set_condition`)."""
        self.alarms.add(config)

    def set_condition(self, alarm_id: str, active: bool, message: str | None = None) -> None:
        """The condition of an added alarm from this period on (evaluated in :meth:`finish`)."""
        self._conditions[alarm_id] = active
        if message is not None and active:
            self.alarms[alarm_id].message = message

    def alarm_views(self) -> list[AlarmView]:
        """Every alarm of the loop as an alarm list shows it."""
        return self.alarms.views()

    # -- setpoint ---------------------------------------------------------------------------
    def _setpoint(self, profile: float, status: int) -> tuple[float, int]:
        cfg = self.config
        target: float = self._sp_operator if self._sp_operator is not None else profile
        if not _finite(target):
            status |= Status.SP_INVALID
            if self._sp_target_valid is not None:
                target = self._sp_target_valid
            else:  # nothing valid yet: start from the low limit or 0
                target = cfg.sp_min if math.isfinite(cfg.sp_min) else 0.0
        elif not cfg.sp_min <= target <= cfg.sp_max:
            status |= Status.SP_INVALID
            target = min(max(target, cfg.sp_min), cfg.sp_max)
        self._sp_target_valid = target
        if self._sp_work is None or not math.isfinite(cfg.sp_rate_max):
            self._sp_work = target
        else:
            step = cfg.sp_rate_max * cfg.period
            self._sp_work += min(max(target - self._sp_work, -step), step)
        return self._sp_work, status

    # -- PV validation (rules: gluedose.blocks._pv) -----------------------------------------
    def _validate(self, reading: Reading, status: int) -> tuple[float | None, int]:
        cfg = self.config
        if not reading.ok:  # nothing read: the sensor's bits are held, not cleared
            return None, status | Status.IO_READ | (self._status_prev & HOLD_ON_IO)
        v = reading.value
        if not isinstance(v, int | float) or not math.isfinite(v):
            self._frozen.lost()
            return None, status | Status.PV_NAN
        pv = float(v)
        if not cfg.pv_min <= pv <= cfg.pv_max:
            status |= Status.PV_LIMIT
        if self._pv_good is not None and math.isfinite(cfg.pv_rate_max):
            allowed = cfg.pv_rate_max * cfg.period * (self._k - self._k_good)
            if abs(pv - self._pv_good) > allowed:
                status |= Status.PV_SPIKE
        if self._frozen.update(pv, self.loop_step.u_applied):
            status |= Status.PV_FROZEN
        if status & PV_BAD:
            return None, status
        return pv, status

    def _readback(self, reading: Reading, status: int) -> tuple[bool, int]:
        """(the actuator does not follow, status): the readback against the last write."""
        rb, cmd = reading.readback, self._cv_written
        if not reading.ok:
            return self._rb_count >= self.config.readback_samples, status
        if rb is None or not math.isfinite(rb) or cmd is None:
            return False, status  # nothing to compare this period (the count is kept)
        if abs(rb - cmd) > self.config.readback_tolerance:
            self._rb_count += 1
        else:
            self._rb_count = 0
        stuck = self._rb_count >= self.config.readback_samples
        return stuck, status | Status.CV_READBACK if stuck else status

    # -- operator commands ------------------------------------------------------------------
    def _commands(self, cmd: Commands, events: list[Event]) -> None:
        t = self.t
        if cmd.setpoint is not None:
            takes = "" if self._sp_operator is not None else ": takes over from the profile"
            events.append(Event("write", f"setpoint {cmd.setpoint!r} by {cmd.source}{takes}"))
            self._sp_operator = float(cmd.setpoint)
        if cmd.manual_value is not None:
            if _finite(cmd.manual_value):
                self.manual_value = float(cmd.manual_value)
                events.append(Event("write", f"manual value {cmd.manual_value!r} by "
                                    f"{cmd.source}"))
            else:
                events.append(Event("write", f"manual value {cmd.manual_value!r} by "
                                    f"{cmd.source} refused: not a finite number"))
        if cmd.ack:
            self.latched = 0
            self._acked = True
            events.append(Event("ack", f"acknowledged by {cmd.source}"))
        changes, refused = self.alarms.command(t, cmd.source, ack_all=cmd.ack,
                                               ack=cmd.ack_alarm, shelve=cmd.shelve,
                                               unshelve=cmd.unshelve)
        if refused is not None:  # an unknown alarm, a shelving without reason or expiry
            events.append(Event("write", f"alarm command by {cmd.source} refused: {refused}"))
        events.extend(Event("alarm", c.text) for c in changes)
        if cmd.mode is not None:
            self._mode_command(cmd, events)

    def _mode_command(self, cmd: Commands, events: list[Event]) -> None:
        if cmd.mode not in REQUESTABLE_MODES:
            events.append(Event("write", f"mode {cmd.mode!r} by {cmd.source} refused; "
                                f"expected one of {list(REQUESTABLE_MODES)}"))
        elif cmd.mode != self.mode and not (cmd.mode == "auto" and self.mode == "substitute"):
            if cmd.mode == "manual" and cmd.manual_value is None:
                self.manual_value = self.loop_step.u_applied
            self._set_mode(cmd.mode, f"by {cmd.source}", events)

    def _set_mode(self, mode: str, why: str, events: list[Event]) -> None:
        if mode != self.mode:
            events.append(Event("mode", f"{self.mode} -> {mode} ({why})"))
            self.mode = mode

    def _enter_fault(self, status: int, events: list[Event]) -> None:
        cfg = self.config
        why = ", ".join(bit_names(status & PV_BAD))
        ua = self.loop_step.u_applied
        if cfg.fault_reaction == "manual":
            self.manual_value = ua
            self._set_mode("manual", f"fault reaction to {why}", events)
            return
        self._u_sub = {"hold": ua, "substitute": cfg.u_substitute, "safe": cfg.u_safe}[
            cfg.fault_reaction]
        self._good_run = 0
        self._fault_bad = 0
        self._acked = False
        self._set_mode("substitute", f"{why}; reaction {cfg.fault_reaction}", events)

    # -- one period -------------------------------------------------------------------------
    def _transitions(self, bad: bool, status: int, events: list[Event]) -> bool:
        """Mode changes the PV drives; returns whether this period is a late sample."""
        cfg = self.config
        if self.mode == "auto":
            if not bad:
                self._bad_run = 0
                return False
            self._bad_run += 1
            if self._bad_run < cfg.fault_samples:
                self.late_samples += 1
                return True
            self._enter_fault(status, events)
            self._fault_bad = self._bad_run
            self._bad_run = 0
        elif self.mode == "substitute":
            # every good sample in substitute is a tracking sample (LoopStep.manual); after
            # recover_samples of them, the next good sample is automatic again
            if bad:
                self._good_run = 0
                self._fault_bad += 1
            elif self._good_run >= cfg.recover_samples and (
                    cfg.recovery == "auto" or self._acked):
                self._set_mode("auto", f"after {self._good_run} good samples"
                               + ("" if cfg.recovery == "auto" else ", acknowledged"), events)
            else:
                self._good_run += 1
        return False

    def _sample(self, pv: float | None, sp: float, stuck: bool, reading: Reading, late: bool,
                events: list[Event], preview: Any = None) -> tuple[StepOutput, float]:
        """The one LoopStep call of this period; returns it and the output the mode asks for."""
        cfg, step = self.config, self.loop_step
        if self.mode == "auto":
            if late or pv is None:  # in auto a bad PV is a late sample (_transitions)
                out = step.hold(step.u_applied)
                return out, out.ua
            if stuck and reading.readback is not None:  # the controller tracks the pump
                out = step.auto_readback(pv, sp, reading.readback)
            else:
                out = step.auto(pv, sp, preview)
            if not out.ok:
                self.bad_outputs += 1
            return out, out.u
        u_out = {"manual": self.manual_value, "inactive": cfg.u_safe,
                 "substitute": self._u_sub}[self.mode]
        paused = (self.mode == "substitute" and cfg.fault_reaction == "hold"
                  and cfg.recovery == "auto" and self._fault_bad <= cfg.resume_samples)
        if pv is None or paused:
            return step.hold(u_out), u_out
        return step.manual(pv, sp, u_out), u_out

    def step(self, reading: Reading, setpoint: float,
             commands: Commands | Sequence[Commands] = NO_COMMANDS, *,
             overrun: bool = False, preview: Any = None) -> LoopOutput:
        """Run one period.

        Parameters
        ----------
        reading : Reading
            The PV read this period (with its quality).
        setpoint : float
            The profile's setpoint (ignored once an operator wrote one).
        commands : Commands or sequence of Commands
            Operator commands of this period (applied in order).
        overrun : bool
            The cycle started later than its deadline + one period.
        preview : array, optional
            The setpoints of the coming periods, for a controller that takes them (handed to
            it in an automatic sample; the dosing line's belt → blender preview).

        Returns
        -------
        LoopOutput
            Row values and events; write ``cv_applied`` to the plant, then call
            :meth:`finish` with the outcome.
        """
        events: list[Event] = []
        status = int(Status.OVERRUN) if overrun else 0
        for cmd in (commands,) if isinstance(commands, Commands) else commands:
            self._commands(cmd, events)
        sp, status = self._setpoint(setpoint, status)
        pv, status = self._validate(reading, status)
        stuck, status = self._readback(reading, status)
        late = self._transitions(pv is None, status, events)
        out, cv = self._sample(pv, sp, stuck, reading, late, events, preview)
        self._advance_staged(pv, sp, out.ua, events)
        if pv is not None:
            self._pv_good, self._k_good = pv, self._k
        raw = reading.value if reading.ok and reading.value is not None else None
        result = LoopOutput(self._k, sp, pv, None if raw is None else float(raw), float(cv),
                            float(out.ua), self.mode, status, events, late)
        if self.mode == "auto" and not late and not out.ok:
            self._conditions["controller_output"] = True
            self.alarms["controller_output"].message = (
                f"the controller's output {out.u!r} is not usable: output held")
        else:
            self._conditions["controller_output"] = False
        self._k += 1
        return result

    def skip(self) -> LoopOutput:
        """A period the scheduler skipped: its row (pv None, overrun), output as it was."""
        out = self.loop_step.hold(self.loop_step.u_applied)
        status = int(Status.OVERRUN) | (self._status_prev & ~_QUIET)
        sp = self._sp_work if self._sp_work is not None else 0.0
        result = LoopOutput(self._k, sp, None, None, float(out.ua), float(out.ua), self.mode,
                            status, [], True)
        self._k += 1
        self._status_prev = status
        return result

    def finish(self, out: LoopOutput, write_ok: bool) -> LoopOutput:
        """Complete the period with the write's outcome: status bit, alarms, fault events."""
        if not write_ok:
            out.status |= Status.IO_WRITE
        else:
            self._cv_written = out.cv_applied
        conditions = dict(self._conditions)
        for bit in BIT_ALARMS:
            conditions[BIT_NAMES[bit]] = bool(out.status & bit)
        for change in self.alarms.update(out.k * self.config.period, conditions):
            if change.raised and change.id in _BIT_IDS:
                out.events.append(Event("fault", change.id))
            elif change.returned and change.id in _BIT_IDS:
                out.events.append(Event("fault-cleared", change.id))
            out.events.append(Event("alarm", change.text))
        self.latched |= out.status
        self._status_prev = out.status
        return out

    # -- bumpless swap of the controller (a tuning change) ----------------------------------
    def stage(self, step: LoopStep, samples: int, why: str) -> None:
        """Swap in ``step`` after it has tracked the live loop for ``samples`` periods.

        Meanwhile the live controller keeps the loop; the staged one sees every good PV and
        tracks the applied output (``LoopStep.manual``), so it takes over bumplessly.
        """
        if samples < 1:
            raise ConfigError(f"stage: samples must be >= 1, got {samples!r}")
        step.u_applied = self.loop_step.u_applied
        self._staged = (step, samples, why)

    @property
    def staged(self) -> bool:
        """Whether a controller is waiting to take over."""
        return self._staged is not None

    def _advance_staged(self, pv: float | None, sp: float, ua: float,
                        events: list[Event]) -> None:
        if self._staged is None:
            return
        step, left, why = self._staged
        if pv is None:
            step.hold(ua)
        else:
            step.manual(pv, sp, ua)
        left -= 1
        if left > 0:
            self._staged = (step, left, why)
            return
        self.loop_step = step
        self._staged = None
        events.append(Event("write", f"controller swapped in ({why})"))

    def controller_parameters(self) -> Mapping[str, object]:
        """The live controller's parameters."""
        return dict(getattr(self.loop_step.controller, "parameters", {}))


_BIT_IDS = frozenset(BIT_NAMES[b] for b in BIT_ALARMS)
