"""The batch sequencer of one glue mixing case: a pure state machine on sensor readings.

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, section 2, Fig. 1.

Batch sequencer (one per case)
------------------------------
An explicit state machine, advanced by the pure function :func:`sequencer_step` on sensor
readings only (level transmitter of the case, level detectors, barrel-empty switches, valve closed
feedback, tank empty switches), as a PLC would::

    IDLE ──level < low──▶ FILL ──all barrels full, valves closed──▶ DISCHARGE ──barrels empty──▶
    AGITATE ──agitate_time──▶ IDLE (batch completed)
    FILL ◀──tank refilled── HOLD ◀──tank empty switch── FILL
    FILL / DISCHARGE ──timeout or valve fault──▶ FAULT (barrels drained to waste)
    FAULT ──retry_delay passed and barrels empty──▶ IDLE

A batch is ``high − low`` kg of the layer's glue recipe (shares fixed when the batch starts).
Step timeouts: a barrel's fill is limited to ``timeout_factor × set/fill_rate + timeout_margin``
of *open-valve* time (time on hold does not count); the discharge to ``timeout_factor ×`` the
slowest Torricelli drain time ``+ timeout_margin``; the closed feedback of a valve must come within
``valve_check_time`` of its detector tripping. Only batches that pass every step reach the case,
so the case composition is always a mix of correct batches.

Alarms (``kind``): ``level-detector-timeout``, ``valve-not-closed``, ``discharge-timeout``,
``batch-held`` (a fill waits for an empty tank), ``raw-material-low``, ``raw-material-empty``,
``case-low-low`` (with the estimated time to dry), ``case-dry``, ``agitator-stuck`` (the
agitator's running feedback is off while the batch mixes: the mixing time waits for it). Level
alarms are latched and
re-armed when the condition clears; step alarms are raised once per batch attempt.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from enum import IntEnum
from typing import Any

from gluedose._validation import nonnegative_param, positive_param
from gluedose.errors import ConfigError
from gluedose.line._recipe import RAW_MATERIALS, GlueRecipe, RawMaterial

log = logging.getLogger(__name__)

N_MAT = len(RAW_MATERIALS)


class Step(IntEnum):
    """Sequencer step of one case (the integer is the plotted value)."""

    IDLE = 0
    FILL = 1
    HOLD = 2
    DISCHARGE = 3
    AGITATE = 4
    FAULT = 5


@dataclass(frozen=True, slots=True, kw_only=True)
class CaseConfig:
    """Levels of one glue mixing case, as glue mass [kg].

    Parameters
    ----------
    capacity : float
        Case capacity [kg], > 0.
    low_low : float
        Low-low alarm level [kg], >= 0.
    low : float
        Batch start level [kg]: a batch starts when the case falls below it.
    high : float
        Level a batch fills the case up to; the batch size is ``high − low`` [kg].
    initial : float, optional
        Case content at the start of the shift [kg]; default ``high``.

    Notes
    -----
    Requires 0 ≤ low_low < low < high ≤ capacity and 0 ≤ initial ≤ capacity.
    """

    capacity: float
    low_low: float
    low: float
    high: float
    initial: float | None = None

    def __post_init__(self) -> None:
        cap = positive_param("capacity", self.capacity)
        ll = nonnegative_param("low_low", self.low_low)
        lo = nonnegative_param("low", self.low)
        hi = nonnegative_param("high", self.high)
        init = hi if self.initial is None else nonnegative_param("initial", self.initial)
        if not ll < lo:
            raise ConfigError(f"low_low ({ll!r}) must be below low ({lo!r})")
        if not lo < hi:
            raise ConfigError(f"low ({lo!r}) must be below high ({hi!r})")
        if not hi <= cap:
            raise ConfigError(f"high ({hi!r}) must not exceed capacity ({cap!r})")
        if not init <= cap:
            raise ConfigError(f"initial ({init!r}) must not exceed capacity ({cap!r})")
        for name, v in (("capacity", cap), ("low_low", ll), ("low", lo), ("high", hi)):
            object.__setattr__(self, name, v)
        object.__setattr__(self, "initial", init)

    @property
    def batch_size(self) -> float:
        """Glue mass of one batch [kg]."""
        return self.high - self.low


@dataclass(frozen=True, slots=True, kw_only=True)
class StationConfig:
    """Timing of the batch sequencer.

    Parameters
    ----------
    agitate_time : float
        Agitator run time after the discharge [s], >= 0.
    timeout_factor : float
        Step timeouts are this multiple of the expected step time (plus the margin), >= 1.
    timeout_margin : float
        Added to every step timeout [s], >= 0.
    valve_check_time : float
        Time a throttle valve may take to report closed after its detector trips [s], > 0.
    retry_delay : float
        Time from an aborted batch (operator reset) to the next attempt [s], >= 0.
    barrel_empty_level : float
        Barrel-empty switch [kg], > 0.
    """

    agitate_time: float = 180.0
    timeout_factor: float = 1.5
    timeout_margin: float = 10.0
    valve_check_time: float = 3.0
    retry_delay: float = 120.0
    barrel_empty_level: float = 0.5

    def __post_init__(self) -> None:
        for name in ("agitate_time", "timeout_margin", "retry_delay"):
            object.__setattr__(self, name, nonnegative_param(name, getattr(self, name)))
        for name in ("valve_check_time", "barrel_empty_level"):
            object.__setattr__(self, name, positive_param(name, getattr(self, name)))
        tf = positive_param("timeout_factor", self.timeout_factor)
        if not tf >= 1.0:
            raise ConfigError(f"timeout_factor must be >= 1, got {self.timeout_factor!r}")
        object.__setattr__(self, "timeout_factor", tf)


@dataclass(frozen=True, slots=True)
class Alarm:
    """One alarm event.

    Attributes
    ----------
    time : float
        When it was raised [s from shift start].
    kind : str
        Alarm kind (module docstring).
    text : str
        Operator message, naming the case and the material.
    """

    time: float
    kind: str
    text: str

    def as_dict(self) -> dict[str, Any]:
        """``{time, kind, text}`` for line.json."""
        return {"time": round(self.time, 3), "kind": self.kind, "text": self.text}


@dataclass(frozen=True, slots=True)
class CaseSensors:
    """What one case's sequencer can read (tuples in :data:`RAW_MATERIALS` order).

    Attributes
    ----------
    level : float
        Case content from its level transmitter [kg].
    full : tuple of bool
        Barrel level detector tripped.
    barrel_empty : tuple of bool
        Barrel-empty switch.
    valve_closed : tuple of bool
        Closed feedback of the throttle valve.
    tank_empty : tuple of bool
        Raw-material tank empty switch.
    agitator_running : bool
        Running feedback of the case's agitator.
    """

    level: float
    full: tuple[bool, ...]
    barrel_empty: tuple[bool, ...]
    valve_closed: tuple[bool, ...]
    tank_empty: tuple[bool, ...]
    agitator_running: bool = True


@dataclass(frozen=True, slots=True)
class CaseCommands:
    """Outputs of one case's sequencer (tuples in :data:`RAW_MATERIALS` order).

    Attributes
    ----------
    setpoints : tuple of float
        Level-detector set quantities of the barrels [kg].
    throttle_open, ball_open, waste_open : tuple of bool
        Valve commands: fill, discharge to the case, drain to waste.
    agitator : bool
        Agitator on.
    """

    setpoints: tuple[float, ...]
    throttle_open: tuple[bool, ...]
    ball_open: tuple[bool, ...]
    waste_open: tuple[bool, ...]
    agitator: bool = True


NO = (False,) * N_MAT
ZERO = (0.0,) * N_MAT


@dataclass(frozen=True, slots=True)
class SequencerState:
    """State of one case's batch sequencer.

    Attributes
    ----------
    step : Step
        Current step.
    t_step : float
        Time spent in the step [s].
    attempt : int
        Batch attempts started so far.
    setpoints : tuple of float
        Barrel set quantities of the current batch [kg].
    fill_time, fill_timeout : tuple of float
        Open-valve fill time so far and its limit, per barrel [s].
    discharge_timeout : float
        Limit of the discharge step [s].
    done : tuple of bool
        Barrel filled and its valve closed.
    trip_wait : tuple of float
        Time since the detector tripped without closed feedback [s].
    held : frozenset of int
        Materials whose fill waits for an empty tank.
    batches_completed, batches_aborted : int
        Counters.
    latched : frozenset of str
        Level alarms currently latched.
    """

    step: Step = Step.IDLE
    t_step: float = 0.0
    attempt: int = 0
    setpoints: tuple[float, ...] = ZERO
    fill_time: tuple[float, ...] = ZERO
    fill_timeout: tuple[float, ...] = ZERO
    discharge_timeout: float = 0.0
    done: tuple[bool, ...] = NO
    trip_wait: tuple[float, ...] = ZERO
    held: frozenset[int] = frozenset()
    batches_completed: int = 0
    batches_aborted: int = 0
    latched: frozenset[str] = frozenset()


@dataclass(frozen=True, slots=True)
class SequencerConfig:
    """Everything one case's sequencer is configured with.

    Attributes
    ----------
    layer : str
        Case name, used in alarm texts.
    case : CaseConfig
        Levels.
    materials : tuple of RawMaterial
        The five raw materials (barrel hardware), :data:`RAW_MATERIALS` order.
    station : StationConfig
        Timing.
    """

    layer: str
    case: CaseConfig
    materials: tuple[RawMaterial, ...]
    station: StationConfig


def closed_commands(setpoints: tuple[float, ...], waste: bool = False) -> CaseCommands:
    """All valves closed (waste valves open if ``waste``), agitator on."""
    return CaseCommands(setpoints, NO, NO, (waste,) * N_MAT, agitator=True)


def _level_alarms(
    cfg: SequencerConfig, latched: set[str], level: float, draw_rate: float, t: float
) -> list[Alarm]:
    alarms = []
    case = cfg.case
    if level < case.low_low and "low-low" not in latched:
        latched.add("low-low")
        eta = f"dry in ≈ {level / draw_rate / 60.0:.1f} min" if draw_rate > 0 else "not drawn"
        alarms.append(
            Alarm(
                t,
                "case-low-low",
                f"{cfg.layer} glue case at {level:.0f} kg, below low-low {case.low_low:.0f} kg "
                f"({eta} at {draw_rate:.2f} kg/s)",
            )
        )
    elif level >= case.low:
        latched.discard("low-low")
    if level <= 0.0 and "dry" not in latched:
        latched.add("dry")
        alarms.append(Alarm(t, "case-dry", f"{cfg.layer} glue case is empty: glue pump runs dry"))
    elif level > case.low_low:
        latched.discard("dry")
    return alarms


def _start_batch(
    cfg: SequencerConfig, s: SequencerState, recipe: GlueRecipe
) -> SequencerState:
    st = cfg.station
    size = cfg.case.batch_size
    setpoints = tuple(size * p for p in recipe.shares())
    timeouts = tuple(
        st.timeout_factor * sp / m.fill_rate + st.timeout_margin
        for sp, m in zip(setpoints, cfg.materials, strict=True)
    )
    drain = max(
        (2.0 * math.sqrt(sp) / m.discharge_coefficient for sp, m in zip(
            setpoints, cfg.materials, strict=True) if sp > 0),
        default=0.0,
    )
    log.debug("%s: batch %d started, set quantities %s kg", cfg.layer, s.attempt + 1, setpoints)
    return replace(
        s,
        step=Step.FILL,
        t_step=0.0,
        attempt=s.attempt + 1,
        setpoints=setpoints,
        fill_time=ZERO,
        fill_timeout=timeouts,
        discharge_timeout=st.timeout_factor * drain + st.timeout_margin,
        done=tuple(sp <= 0.0 for sp in setpoints),
        trip_wait=ZERO,
        held=frozenset(),
    )


def _abort(
    cfg: SequencerConfig, s: SequencerState, latched: set[str], kind: str, text: str, t: float
) -> tuple[SequencerState, CaseCommands, Alarm]:
    new = replace(
        s,
        step=Step.FAULT,
        t_step=0.0,
        batches_aborted=s.batches_aborted + 1,
        held=frozenset(),
        latched=frozenset(k for k in latched if not k.startswith("held:")),
    )
    msg = (
        f"{cfg.layer} case batch {s.attempt} aborted: {text}; barrels drained to waste, "
        f"retry in {cfg.station.retry_delay:.0f} s"
    )
    return new, closed_commands(s.setpoints, waste=True), Alarm(t, kind, msg)


def sequencer_step(
    cfg: SequencerConfig,
    s: SequencerState,
    sensors: CaseSensors,
    recipe: GlueRecipe,
    t: float,
    dt: float,
    draw_rate: float = 0.0,
) -> tuple[SequencerState, CaseCommands, list[Alarm]]:
    """Advance one case's batch sequencer by one station step.

    Parameters
    ----------
    cfg : SequencerConfig
        Case levels, barrel hardware and timing.
    s : SequencerState
        State at time ``t``.
    sensors : CaseSensors
        Readings at time ``t``.
    recipe : GlueRecipe
        Recipe a batch started now would use.
    t : float
        Time [s] (for alarm stamps only; the logic uses ``dt``).
    dt : float
        Station step [s]; the commands hold over [t, t + dt).
    draw_rate : float
        Current glue draw from the case [kg/s] (for the time-to-dry estimate).

    Returns
    -------
    state, commands, alarms
        State at ``t + dt``, commands for [t, t + dt) and alarms raised at ``t``.
    """
    latched = set(s.latched)
    alarms = _level_alarms(cfg, latched, sensors.level, draw_rate, t)
    s = replace(s, latched=frozenset(latched))
    step = s.step
    st = cfg.station

    if step is Step.IDLE:
        if sensors.level < cfg.case.low:
            s = _start_batch(cfg, s, recipe)
            step = Step.FILL
        else:
            return replace(s, t_step=s.t_step + dt), closed_commands(ZERO), alarms

    if step in (Step.FILL, Step.HOLD):
        done = list(s.done)
        fill_time = list(s.fill_time)
        trip_wait = list(s.trip_wait)
        held = set(s.held)
        throttle = [False] * N_MAT
        for i, name in enumerate(RAW_MATERIALS):
            if done[i]:
                continue
            if sensors.full[i]:
                # The detector tripped; the valve closes itself. Wait for its closed feedback.
                if sensors.valve_closed[i]:
                    done[i] = True
                    held.discard(i)
                    continue
                trip_wait[i] += dt
                if trip_wait[i] > st.valve_check_time:
                    new, cmd, alarm = _abort(
                        cfg,
                        s,
                        latched,
                        "valve-not-closed",
                        f"{name} throttle valve did not close {st.valve_check_time:g} s after "
                        "its level detector tripped",
                        t,
                    )
                    return new, cmd, [*alarms, alarm]
                continue
            if sensors.tank_empty[i]:
                if i not in held:
                    held.add(i)
                    latched.add(f"held:{i}")
                    alarms.append(
                        Alarm(
                            t,
                            "batch-held",
                            f"{cfg.layer} case batch {s.attempt} on hold: {name} tank empty "
                            f"switch, {name} barrel waiting for a refill",
                        )
                    )
                continue
            if i in held:
                held.discard(i)
                latched.discard(f"held:{i}")
                log.info("%s: %s tank refilled, batch %d resumes", cfg.layer, name, s.attempt)
            if fill_time[i] >= s.fill_timeout[i]:
                new, cmd, alarm = _abort(
                    cfg,
                    s,
                    latched,
                    "level-detector-timeout",
                    f"{name} level detector did not trip within {s.fill_timeout[i]:.0f} s of "
                    f"filling (set {s.setpoints[i]:.1f} kg at {cfg.materials[i].fill_rate:g} "
                    "kg/s)",
                    t,
                )
                return new, cmd, [*alarms, alarm]
            throttle[i] = True
            fill_time[i] += dt
        if all(done):
            s = replace(
                s, step=Step.DISCHARGE, t_step=0.0, done=tuple(done), held=frozenset(),
                latched=frozenset(latched), fill_time=tuple(fill_time),
            )
            cmd = CaseCommands(s.setpoints, NO, (True,) * N_MAT, NO, agitator=True)
            return s, cmd, alarms
        s = replace(
            s,
            step=Step.HOLD if held else Step.FILL,
            t_step=s.t_step + dt if (step is Step.HOLD) == bool(held) else dt,
            done=tuple(done),
            fill_time=tuple(fill_time),
            trip_wait=tuple(trip_wait),
            held=frozenset(held),
            latched=frozenset(latched),
        )
        return s, CaseCommands(s.setpoints, tuple(throttle), NO, NO), alarms

    if step is Step.DISCHARGE:
        if all(sensors.barrel_empty):
            s = replace(s, step=Step.AGITATE, t_step=dt)
            return s, closed_commands(s.setpoints), alarms
        if s.t_step >= s.discharge_timeout:
            new, cmd, alarm = _abort(
                cfg,
                s,
                latched,
                "discharge-timeout",
                f"barrels not empty {s.discharge_timeout:.0f} s after the ball valves were "
                "opened",
                t,
            )
            return new, cmd, [*alarms, alarm]
        s = replace(s, t_step=s.t_step + dt)
        return s, CaseCommands(s.setpoints, NO, (True,) * N_MAT, NO), alarms

    if step is Step.AGITATE:
        if not sensors.agitator_running:  # agitation time counts only while it runs
            if "agitator" not in latched:
                latched.add("agitator")
                alarms.append(Alarm(t, "agitator-stuck", f"{cfg.layer} case agitator not "
                                    f"running: batch {s.attempt} waits, "
                                    f"{max(st.agitate_time - s.t_step, 0.0):.0f} s of mixing "
                                    "left"))
            return replace(s, latched=frozenset(latched)), closed_commands(s.setpoints), alarms
        if "agitator" in latched:
            latched.discard("agitator")
            s = replace(s, latched=frozenset(latched))
        if s.t_step >= st.agitate_time:
            s = replace(
                s, step=Step.IDLE, t_step=0.0, batches_completed=s.batches_completed + 1,
                setpoints=ZERO,
            )
            log.info("%s: batch %d completed at t = %.0f s", cfg.layer, s.attempt, t)
            return s, closed_commands(ZERO), alarms
        return replace(s, t_step=s.t_step + dt), closed_commands(s.setpoints), alarms

    # Step.FAULT: barrels drain to waste until the operator reset (retry_delay) has passed.
    if s.t_step >= st.retry_delay and all(sensors.barrel_empty):
        return replace(s, step=Step.IDLE, t_step=0.0, setpoints=ZERO), closed_commands(
            ZERO
        ), alarms
    return replace(s, t_step=s.t_step + dt), closed_commands(s.setpoints, waste=True), alarms
