"""The loop block: modes, PV validation, setpoint handling and fault reactions of one loop.

A pure synchronous object (shared/STYLE.md B.8, after h11 and Siemens PID_Compact): the
scheduler calls :meth:`LoopBlock.step` once per period with this period's inputs (the reading
and its quality, the profile setpoint, operator commands, whether the cycle overran) and gets
this period's outputs and events back; :meth:`LoopBlock.finish` takes the outcome of the write.
No ``await``, no socket, no clock: every case below is a plain unit test. The sample step inside
is the core's ``LoopStep`` (update → bad-output policy → actuator → track); the block only
decides *which* of its three calls runs and with which output. Nothing here is specific to a
flow loop: the line's two loops use the same block with their own :class:`LoopConfig`.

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
==============================  ===========================================  ===================
condition (status bit)          reaction                                     sample step
==============================  ===========================================  ===================
PV good, mode auto              controller output, limited                   ``auto(pv, sp)``
PV good, mode manual            manual value, limited                        ``manual(pv, sp, m)``
PV good, mode inactive          safe value, limited                          ``manual(pv, sp, s)``
read failed/timed out (0x0008)  auto → substitute, reaction applies          ``hold(out)``
PV NaN/Inf (0x0200)             auto → substitute, reaction applies          ``hold(out)``
PV outside limits (0x0001)      auto → substitute, reaction applies          ``hold(out)``
PV spike (0x0004)               auto → substitute, reaction applies          ``hold(out)``
PV frozen (0x0002)              auto → substitute, reaction applies          ``hold(out)``
  reaction ``hold``             output = last applied output before fault
  reaction ``substitute``       output = ``u_substitute``
  reaction ``safe``             output = ``u_safe``
  reaction ``manual``           mode → manual at the last applied output
bad PV in manual / inactive     manual / safe value, controller held         ``hold(m / s)``
PV good again in substitute     output as the reaction; controller follows   ``manual(pv, sp, out)``
  short fault, reaction hold    (≤ ``resume_samples`` bad) controller paused  ``hold(out)``
  ``recover_samples`` good      substitute → auto (``recovery = "auto"``)    next good: ``auto``
  latched                       stays substitute until ``ack`` and PV good
setpoint NaN/Inf (0x1000)       last valid setpoint kept                     (setpoint only)
setpoint outside limits (0x1000) clamped to [sp_min, sp_max]                 (setpoint only)
controller output not finite    applied output held (core policy), ``alarm``  ``auto`` → ok=False
actuator does not follow        flagged and logged; the controller tracks    ``auto_readback``
  its command (0x0020)          the readback (external reset feedback)       (auto only)
write failed (0x0010)           flagged and logged; the PLC's watchdog acts  (none)
cycle overrun (0x0800)          flagged and counted; no catch-up             (none)
==============================  ===========================================  ===================

PV validation (in this order, each a status bit): read failed → NaN/Inf → limits → spike
(|pv − last good pv| > ``pv_rate_max``·T·samples since) → frozen (pv exactly unchanged, within
``frozen_tolerance``, for ``frozen_samples`` samples while the applied output moved by more than
``frozen_output_move``; flagged until the PV changes). A sample with any of these bits is bad
and never reaches ``update``: the controller is held. Setpoint: limits, then ramp
(``sp_rate_max`` [units/s]; the working setpoint moves at most ``sp_rate_max``·T a sample).
Actuator readback (when the tag map has one, e.g. a VFD's actual frequency): the readback read
this period is what the last *written* command made of the pump; |readback − last written| >
``readback_tolerance`` for ``readback_samples`` consecutive samples is ``cv_readback`` (a stuck
pump, a VFD in local or fault), flagged until one sample agrees again. While it is flagged in
auto the controller tracks the readback instead of its own command (external reset feedback, as
a DCS's back-calculation input): no windup against a pump that does not move, and when the pump
frees it takes over from where the pump really is. The PV stays good: the mode does not change.
Bumpless: manual/inactive/substitute all call ``LoopStep.manual`` with a good PV, so the
controller tracks the applied output (``track(ua, manual=True)``) and takes over from it; on
auto → manual the manual value starts at the applied output. The one exception is a short fault
with reaction ``hold`` (at most ``resume_samples`` bad samples): the output never stopped being
the controller's own last one, so the controller is paused instead of tracked and resumes as
if no time had passed — a lost read then costs nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gluedose.blocks._status import PV_BAD, Status, bit_names
from gluedose.errors import ConfigError
from gluedose.simulation import StepOutput

MODES = ("inactive", "manual", "auto", "substitute")
REQUESTABLE_MODES = ("inactive", "manual", "auto")
FAULT_REACTIONS = ("hold", "substitute", "safe", "manual")
RECOVERY = ("auto", "latched")


@dataclass(frozen=True, slots=True, kw_only=True)
class LoopConfig:
    """Limits, validation and fault reactions of one loop.

    Parameters
    ----------
    name : str
        Loop name (historian ``loop`` column, OPC UA folder): ``flow``; ``surface``/``core``.
    period : float
        Control period T [s], > 0.
    pv_min, pv_max : float
        PV limits [PV units]; outside is ``pv_limit``. ±inf: no check.
    pv_rate_max : float
        Largest credible PV rate [PV units/s]; faster is ``pv_spike``. inf: no check.
    frozen_samples : int
        Samples of an exactly unchanged PV while the output moved that make ``pv_frozen``
        (0: no check).
    frozen_tolerance : float
        |Δpv| up to this counts as unchanged [PV units], >= 0.
    frozen_output_move : float
        The applied output must have moved by more than this over the stretch [output units].
    sp_min, sp_max : float
        Setpoint limits [PV units].
    sp_rate_max : float
        Setpoint ramp [PV units/s]; inf: steps pass unchanged.
    u_safe : float
        Safe output [output units] (mode ``inactive``, reaction ``safe``, shutdown).
    u_substitute : float
        Substitute output [output units] (reaction ``substitute``).
    fault_reaction : str
        ``hold`` | ``substitute`` | ``safe`` | ``manual``.
    recovery : str
        ``auto`` (back to auto after ``recover_samples`` good samples) or ``latched``.
    recover_samples : int
        Consecutive good (tracking) samples in substitute before the loop is automatic again,
        >= 1 (1, PID_Compact's behaviour: back to auto as soon as the error is gone).
    readback_tolerance : float
        |readback − command| above this is a mismatch [output units], > 0; inf: no check.
        Allow for the readback's resolution and the VFD's own ramp over one period.
    readback_samples : int
        Consecutive mismatching samples that make ``cv_readback``, >= 1.
    resume_samples : int
        With reaction ``hold`` and ``recovery = "auto"``, a fault of at most this many bad
        samples *pauses* the controller: it is not called during the fault nor the recovery,
        and resumes from its own held output as if no time had passed (no bumpless offset to
        fade; a lost read costs nothing). Longer faults are tracked (``LoopStep.manual``).
        0: always track.
    initial_mode : str
        ``auto`` | ``manual`` | ``inactive``.
    """

    name: str = "flow"
    period: float
    pv_min: float = -math.inf
    pv_max: float = math.inf
    pv_rate_max: float = math.inf
    frozen_samples: int = 0
    frozen_tolerance: float = 0.0
    frozen_output_move: float = 0.0
    sp_min: float = -math.inf
    sp_max: float = math.inf
    sp_rate_max: float = math.inf
    u_safe: float = 0.0
    u_substitute: float = 0.0
    fault_reaction: str = "hold"
    recovery: str = "auto"
    recover_samples: int = 1
    resume_samples: int = 5
    readback_tolerance: float = math.inf
    readback_samples: int = 5
    initial_mode: str = "auto"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ConfigError(f"loop name must be an identifier, got {self.name!r}")
        if not (isinstance(self.period, int | float) and math.isfinite(self.period)
                and self.period > 0):
            raise ConfigError(f"period must be a positive finite number [s], got {self.period!r}")
        for lo, hi in (("pv_min", "pv_max"), ("sp_min", "sp_max")):
            a, b = getattr(self, lo), getattr(self, hi)
            if not (isinstance(a, int | float) and isinstance(b, int | float)) or not a < b:
                raise ConfigError(f"{lo} ({a!r}) must be less than {hi} ({b!r})")
        for name in ("pv_rate_max", "sp_rate_max", "readback_tolerance"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and v > 0):
                raise ConfigError(f"{name} must be > 0 (inf: no limit), got {v!r}")
        for name in ("frozen_tolerance", "frozen_output_move"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a finite number >= 0, got {v!r}")
        for name in ("u_safe", "u_substitute"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ConfigError(f"{name} must be a finite number, got {v!r}")
        if isinstance(self.frozen_samples, bool) or not isinstance(self.frozen_samples, int) \
                or self.frozen_samples < 0:
            raise ConfigError(f"frozen_samples must be an integer >= 0, got "
                              f"{self.frozen_samples!r}")
        if isinstance(self.resume_samples, bool) or not isinstance(self.resume_samples, int) \
                or self.resume_samples < 0:
            raise ConfigError(f"resume_samples must be an integer >= 0, got "
                              f"{self.resume_samples!r}")
        for name in ("recover_samples", "readback_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"{name} must be an integer >= 1, got {v!r}")
        for name, options in (("fault_reaction", FAULT_REACTIONS), ("recovery", RECOVERY),
                              ("initial_mode", REQUESTABLE_MODES)):
            if getattr(self, name) not in options:
                raise ConfigError(f"{name} must be one of {list(options)}, got "
                                  f"{getattr(self, name)!r}")


@dataclass(frozen=True, slots=True)
class Reading:
    """The PV as the I/O delivered it this period.

    ``ok`` False: the read failed or timed out (``value`` is then None); ``error`` says why.
    ``readback``: the actuator's readback read with it (None: the plant serves none).
    """

    value: float | None
    ok: bool = True
    error: str = ""
    readback: float | None = None


@dataclass(frozen=True, slots=True)
class Commands:
    """Operator commands of this period (OPC UA server, HMI, tests); None: no command.

    ``setpoint`` takes over from the profile from then on (an event says so).
    """

    mode: str | None = None
    manual_value: float | None = None
    setpoint: float | None = None
    ack: bool = False
    source: str = "operator"


NO_COMMANDS = Commands()


@dataclass(frozen=True, slots=True)
class Event:
    """Something the historian logs (kind of DESIGN.md §6: mode, fault, fault-cleared, …)."""

    kind: str
    text: str


@dataclass(slots=True)
class LoopOutput:
    """This period's outputs: the row of the historian and the value to write.

    ``cv`` is the output the mode asks for (auto: the controller's; manual: the manual value;
    substitute: the reaction's; inactive: the safe value), ``cv_applied`` what the actuator
    limits made of it and what is written.
    """

    k: int
    sp: float
    pv: float | None
    pv_raw: float | None
    cv: float
    cv_applied: float
    mode: str
    status: int
    events: list[Event] = field(default_factory=list)


def _finite(v: float | None) -> bool:
    return v is not None and isinstance(v, int | float) and math.isfinite(v)


class LoopBlock:
    """Modes, validation, limits and fault reactions of one loop (module docstring).

    Parameters
    ----------
    config : LoopConfig
        Limits and reactions.
    step : LoopStep
        The core's sample step (controller + actuator) this block drives.
    """

    def __init__(self, config: LoopConfig, step: object) -> None:
        self.config = config
        self.loop_step = step
        self.mode = config.initial_mode
        self.manual_value = float(step.u_applied)  # type: ignore[attr-defined]
        self.latched = 0
        self._k = 0
        self._status_prev = 0
        self._sp_work: float | None = None
        self._sp_target_valid: float | None = None
        self._sp_operator: float | None = None
        self._pv_good: float | None = None
        self._k_good = -1
        self._pv_last_raw: float | None = None
        self._frozen_count = 0
        self._frozen_u0 = 0.0
        self._frozen = False
        self._good_run = 0
        self._fault_bad = 0
        self._u_sub = 0.0
        self._acked = False
        self.bad_outputs = 0
        self._cv_written: float | None = None
        self._rb_count = 0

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

    # -- PV validation ----------------------------------------------------------------------
    def _validate(self, reading: Reading, status: int) -> tuple[float | None, int]:
        cfg = self.config
        if not reading.ok:
            return None, status | Status.IO_READ
        v = reading.value
        if not _finite(v):
            self._pv_last_raw = None
            self._frozen_count = 0
            self._frozen = False
            return None, status | Status.PV_NAN
        pv = float(v)  # type: ignore[arg-type]
        if not cfg.pv_min <= pv <= cfg.pv_max:
            status |= Status.PV_LIMIT
        if self._pv_good is not None and math.isfinite(cfg.pv_rate_max):
            allowed = cfg.pv_rate_max * cfg.period * (self._k - self._k_good)
            if abs(pv - self._pv_good) > allowed:
                status |= Status.PV_SPIKE
        if cfg.frozen_samples:
            ua = float(self.loop_step.u_applied)  # type: ignore[attr-defined]
            if self._pv_last_raw is not None and abs(pv - self._pv_last_raw) <= \
                    cfg.frozen_tolerance:
                self._frozen_count += 1
            else:
                self._frozen_count = 0
                self._frozen_u0 = ua
                self._frozen = False
            if self._frozen_count >= cfg.frozen_samples and \
                    abs(ua - self._frozen_u0) > cfg.frozen_output_move:
                self._frozen = True
            if self._frozen:
                status |= Status.PV_FROZEN
        self._pv_last_raw = pv
        if status & PV_BAD:
            return None, status
        return pv, status

    def _readback(self, reading: Reading, status: int) -> tuple[bool, int]:
        """(the actuator does not follow, status): the readback against the last write."""
        rb, cmd = reading.readback, self._cv_written
        if not (reading.ok and _finite(rb) and cmd is not None):
            return False, status  # nothing to compare this period (the count is kept)
        if abs(rb - cmd) > self.config.readback_tolerance:  # type: ignore[operator]
            self._rb_count += 1
        else:
            self._rb_count = 0
        stuck = self._rb_count >= self.config.readback_samples
        return stuck, status | Status.CV_READBACK if stuck else status

    # -- operator commands ------------------------------------------------------------------
    def _commands(self, cmd: Commands, events: list[Event]) -> None:
        if cmd.setpoint is not None:
            if self._sp_operator is None:
                events.append(Event("write", f"setpoint {cmd.setpoint!r} by {cmd.source}: "
                                    "takes over from the profile"))
            else:
                events.append(Event("write", f"setpoint {cmd.setpoint!r} by {cmd.source}"))
            self._sp_operator = float(cmd.setpoint)
        if cmd.manual_value is not None:
            if _finite(cmd.manual_value):
                self.manual_value = float(cmd.manual_value)
                events.append(Event("write", f"manual value {cmd.manual_value!r} by "
                                    f"{cmd.source}"))
            else:
                events.append(Event("alarm", f"manual value {cmd.manual_value!r} by "
                                    f"{cmd.source} refused: not a finite number"))
        if cmd.ack:
            self.latched = 0
            self._acked = True
            events.append(Event("ack", f"acknowledged by {cmd.source}"))
        if cmd.mode is not None:
            if cmd.mode not in REQUESTABLE_MODES:
                events.append(Event("alarm", f"mode {cmd.mode!r} by {cmd.source} refused; "
                                    f"expected one of {list(REQUESTABLE_MODES)}"))
            elif cmd.mode != self.mode and not (cmd.mode == "auto" and self.mode == "substitute"):
                if cmd.mode == "manual" and cmd.manual_value is None:
                    self.manual_value = float(self.loop_step.u_applied)  # type: ignore[attr-defined]
                self._set_mode(cmd.mode, f"by {cmd.source}", events)

    def _set_mode(self, mode: str, why: str, events: list[Event]) -> None:
        if mode != self.mode:
            events.append(Event("mode", f"{self.mode} -> {mode} ({why})"))
            self.mode = mode

    def _enter_fault(self, status: int, events: list[Event]) -> None:
        cfg = self.config
        why = ", ".join(bit_names(status & PV_BAD))
        ua = float(self.loop_step.u_applied)  # type: ignore[attr-defined]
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
    def step(self, reading: Reading, setpoint: float, commands: Commands = NO_COMMANDS,
             *, overrun: bool = False) -> LoopOutput:
        """Run one period.

        Parameters
        ----------
        reading : Reading
            The PV read this period (with its quality).
        setpoint : float
            The profile's setpoint (ignored once an operator wrote one).
        commands : Commands
            Operator commands of this period.
        overrun : bool
            The cycle started later than its deadline + one period.

        Returns
        -------
        LoopOutput
            Row values and events; write ``cv_applied`` to the plant, then call
            :meth:`finish` with the outcome.
        """
        cfg = self.config
        events: list[Event] = []
        status = int(Status.OVERRUN) if overrun else 0
        self._commands(commands, events)
        sp, status = self._setpoint(setpoint, status)
        pv, status = self._validate(reading, status)
        stuck, status = self._readback(reading, status)
        bad = pv is None
        step = self.loop_step
        # mode transitions driven by the PV
        if self.mode == "auto" and bad:
            self._enter_fault(status, events)
            self._fault_bad = 1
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
        # the sample step (one LoopStep call in every case)
        out: StepOutput
        u_out = 0.0
        if self.mode == "auto":
            if stuck:  # the controller tracks what the pump really does (module docstring)
                out = step.auto_readback(pv, sp, reading.readback)  # type: ignore[attr-defined]
            else:
                out = step.auto(pv, sp)  # type: ignore[attr-defined]
            if not out.ok:
                self.bad_outputs += 1
                events.append(Event("alarm", f"controller output {out.u!r} not usable: "
                                    "applied output held"))
        else:
            u_out = {"manual": self.manual_value, "inactive": cfg.u_safe,
                     "substitute": self._u_sub}[self.mode]
            paused = (self.mode == "substitute" and cfg.fault_reaction == "hold"
                      and cfg.recovery == "auto" and self._fault_bad <= cfg.resume_samples)
            if bad or paused:
                out = step.hold(u_out)  # type: ignore[attr-defined]
            else:
                out = step.manual(pv, sp, u_out)  # type: ignore[attr-defined]
        if pv is not None:
            self._pv_good, self._k_good = pv, self._k
        raw = reading.value if reading.ok and reading.value is not None else None
        cv = out.u if self.mode == "auto" else u_out  # the output this mode asks for
        result = LoopOutput(self._k, sp, pv, None if raw is None else float(raw), float(cv),
                            float(out.ua), self.mode, status, events)
        self._k += 1
        return result

    def finish(self, out: LoopOutput, write_ok: bool) -> LoopOutput:
        """Complete the period with the write's outcome: status bit, fault/cleared events."""
        if not write_ok:
            out.status |= Status.IO_WRITE
        else:
            self._cv_written = out.cv_applied
        new = out.status & ~self._status_prev
        gone = self._status_prev & ~out.status
        quiet = int(Status.OVERRUN)  # counted, not an event each time
        if new & ~quiet:
            out.events.append(Event("fault", ", ".join(bit_names(new & ~quiet))))
        if gone & ~quiet:
            out.events.append(Event("fault-cleared", ", ".join(bit_names(gone & ~quiet))))
        self.latched |= out.status
        self._status_prev = out.status
        return out
