"""The loop block's configuration and the values it takes and gives each period."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from gluedose._validation import (
    bool_param,
    choice_param,
    count_param,
    finite_param,
    limits_param,
    nonnegative_param,
    positive_param,
    rate_limit_param,
)
from gluedose.errors import ConfigError

MODES = ("inactive", "manual", "auto", "substitute")
REQUESTABLE_MODES = ("inactive", "manual", "auto")
FAULT_REACTIONS = ("hold", "substitute", "safe", "manual")
RECOVERY = ("auto", "latched")


@dataclass(frozen=True, slots=True, kw_only=True)
class LoopConfig:
    """Limits, validation, fault reactions and alarm delays of one loop.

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
        Model rule of the frozen check: samples of an unchanged PV while the output moved
        (0: model rule off).
    frozen_tolerance : float
        |Δpv| up to this counts as unchanged [PV units], >= 0.
    frozen_output_move : float
        Model rule: the applied output must have moved by more than this [output units].
    noise_std : float or None
        The PV's noise σ [PV units], > 0, for the noise rule of the frozen check (None: not
        known; see ``estimate_noise``).
    estimate_noise : bool
        Without ``noise_std``: estimate the chance of a repeated reading online and use the
        noise rule once it is known (False: noise rule off).
    pv_resolution : float
        Smallest step the PV can show [PV units], >= 0 (0: a floating-point value).
    frozen_repeats : int
        Noise rule's repeats in a row, > 0 to fix it (0: from the noise, the rule of
        :mod:`gluedose.blocks._pv`).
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
    fault_samples : int
        Bad periods in a row before the fault reaction starts, >= 1 (1: at the first, as
        PID_Compact does). Fewer are *late samples*: the loop stays automatic, the output is
        held and the controller paused, and they are counted, not alarmed.
    recovery : str
        ``auto`` (back to auto after ``recover_samples`` good samples) or ``latched``.
    recover_samples : int
        Consecutive good (tracking) samples in substitute before the loop is automatic again,
        >= 1.
    resume_samples : int
        With reaction ``hold`` and ``recovery = "auto"``, a fault of at most this many bad
        samples *pauses* the controller instead of tracking it (0: always track).
    readback_tolerance : float
        |readback − command| above this is a mismatch [output units], > 0; inf: no check.
    readback_samples : int
        Consecutive mismatching samples that make ``cv_readback``, >= 1.
    alarm_off_delay : float
        A loop alarm returns only after its condition has been gone this long [s], >= 0
        (ISA-18.2 off-delay; its on-delay is ``fault_samples − 1`` periods).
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
    noise_std: float | None = None
    estimate_noise: bool = False
    pv_resolution: float = 0.0
    frozen_repeats: int = 0
    sp_min: float = -math.inf
    sp_max: float = math.inf
    sp_rate_max: float = math.inf
    u_safe: float = 0.0
    u_substitute: float = 0.0
    fault_reaction: str = "hold"
    fault_samples: int = 1
    recovery: str = "auto"
    recover_samples: int = 1
    resume_samples: int = 5
    readback_tolerance: float = math.inf
    readback_samples: int = 5
    alarm_off_delay: float = 0.0
    initial_mode: str = "auto"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ConfigError(f"loop name must be an identifier, got {self.name!r}")
        positive_param("period [s]", self.period)
        for lo, hi in (("pv_min", "pv_max"), ("sp_min", "sp_max")):
            limits_param(lo, getattr(self, lo), hi, getattr(self, hi))
        for name in ("pv_rate_max", "sp_rate_max", "readback_tolerance"):
            rate_limit_param(name, getattr(self, name))
        for name in ("frozen_tolerance", "frozen_output_move", "pv_resolution",
                     "alarm_off_delay"):
            nonnegative_param(name, getattr(self, name))
        for name in ("u_safe", "u_substitute"):
            finite_param(name, getattr(self, name))
        if self.noise_std is not None:
            positive_param("noise_std", self.noise_std)
        bool_param("estimate_noise", self.estimate_noise)
        for name in ("frozen_samples", "resume_samples", "frozen_repeats"):
            count_param(name, getattr(self, name), 0)
        for name in ("recover_samples", "readback_samples", "fault_samples"):
            count_param(name, getattr(self, name), 1)
        choice_param("fault_reaction", self.fault_reaction, FAULT_REACTIONS)
        choice_param("recovery", self.recovery, RECOVERY)
        choice_param("initial_mode", self.initial_mode, REQUESTABLE_MODES)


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

    ``setpoint`` takes over from the profile from then on (an event says so). ``ack``
    acknowledges the latched status word and every alarm of the loop; ``ack_alarm`` one alarm;
    ``shelve`` = (alarm id, reason, until [s of loop time]); ``tuning``: parameters of the
    controller to change (the runtime re-designs it and the block swaps it in bumplessly,
    :meth:`~gluedose.blocks.LoopBlock.stage`).
    """

    mode: str | None = None
    manual_value: float | None = None
    setpoint: float | None = None
    ack: bool = False
    source: str = "operator"
    tuning: Mapping[str, float] | None = None
    ack_alarm: str | None = None
    shelve: tuple[str, str, float] | None = None
    unshelve: str | None = None


NO_COMMANDS = Commands()


@dataclass(frozen=True, slots=True)
class Event:
    """Something the historian logs (kinds: mode, fault, fault-cleared, alarm, ack, write, …)."""

    kind: str
    text: str


@dataclass(slots=True)
class LoopOutput:
    """This period's outputs: the row of the historian and the value to write.

    ``cv`` is the output the mode asks for (auto: the controller's; manual: the manual value;
    substitute: the reaction's; inactive: the safe value), ``cv_applied`` what the actuator
    limits made of it and what is written. ``late`` marks a bad period the loop rode through
    in auto (fewer than ``fault_samples`` in a row).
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
    late: bool = False
