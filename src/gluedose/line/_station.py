"""Glue mixing station (paper Fig. 1): barrels, valves, cases and the batch sequencer.

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, section 2, Fig. 1.

Plant (what [P] describes)
--------------------------
Five raw materials (adhesive, curing agent, waterproof agent, curing buffer agent, water) are
stored in tanks shared by the two glue mixing cases (surface layer, core layer). Each case has one
*quantitative barrel* per material. A barrel is filled through an *electronic throttle valve*
that "controls itself": its *liquid level detector* is set in advance to the recipe quantity of
the batch and, when it trips, the valve closes by itself (a local loop, not through the
sequencer). *Ball valves* then release the barrels by gravity into the *glue mixing case*, where
the *agitator* mixes the batch. Modelled:

* throttle valve: flow ``fill_rate`` [kg/s] while open and the tank holds material; a tank
  feeding several open valves shares what it has;
* level detector: trips when the barrel holds the set quantity; the self-closing valve stops the
  fill exactly there (event-accurate within a station step);
* barrel: above ``barrel_capacity`` it overflows to waste;
* ball valve: Torricelli discharge q = c·√m [kg/s], integrated exactly over a step,
  √m(t+h) = max(0, √m(t) − c·h/2); the same law drains an aborted batch to waste;
* glue mixing case: well mixed (agitator running), composition tracked per material, so its resin
  solids fraction is known; the glue pump draws from it. Levels are masses [kg].

Injected faults (:class:`Fault`): ``level-detector-stuck`` (never trips), ``valve-stuck-open``
(the throttle valve opens but will not close), ``ball-valve-stuck-closed`` (no discharge). An empty
raw-material tank needs no injection: it follows from the tank contents and refills.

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
``case-low-low`` (with the estimated time to dry), ``case-dry``. Level alarms are latched and
re-armed when the condition clears; step alarms are raised once per batch attempt.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from enum import IntEnum
from typing import Any

import numpy as np

from gluedose._validation import nonnegative_param, positive_param
from gluedose.errors import ConfigError
from gluedose.line._recipe import RAW_MATERIALS, GlueRecipe, RawMaterial, material_index

log = logging.getLogger(__name__)

N_MAT = len(RAW_MATERIALS)

#: Faults that can be injected into one (case, material) element.
FAULT_KINDS: tuple[str, ...] = (
    "level-detector-stuck",
    "valve-stuck-open",
    "ball-valve-stuck-closed",
)

#: The two glue mixing cases of [P], one per board layer.
LAYERS: tuple[str, ...] = ("surface", "core")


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


@dataclass(frozen=True, slots=True, kw_only=True)
class Fault:
    """An injected equipment fault on one barrel of one case.

    Parameters
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    layer : str
        Case ("surface" or "core").
    material : str
        Raw material whose barrel equipment fails.
    start : float
        Fault onset [s], >= 0.
    end : float
        Repair time [s], > start (default: never repaired).
    """

    kind: str
    layer: str
    material: str
    start: float = 0.0
    end: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(f"kind must be one of {list(FAULT_KINDS)}, got {self.kind!r}")
        if self.layer not in LAYERS:
            raise ConfigError(f"layer must be one of {list(LAYERS)}, got {self.layer!r}")
        material_index(self.material)
        start = nonnegative_param("start", self.start)
        end = float(self.end)
        if not end > start:
            raise ConfigError(f"end ({self.end!r}) must be after start ({self.start!r})")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)

    def active(self, t: float) -> bool:
        """Whether the fault is present at time ``t`` [s]."""
        return self.start <= t < self.end


@dataclass(frozen=True, slots=True, kw_only=True)
class Refill:
    """An operator refilling a raw-material tank.

    Parameters
    ----------
    time : float
        When [s], >= 0.
    material : str
        Raw material.
    mass : float
        Mass delivered [kg], > 0 (anything above the tank capacity is not taken).
    """

    time: float
    material: str
    mass: float

    def __post_init__(self) -> None:
        material_index(self.material)
        object.__setattr__(self, "time", nonnegative_param("time", self.time))
        object.__setattr__(self, "mass", positive_param("mass", self.mass))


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
    """

    level: float
    full: tuple[bool, ...]
    barrel_empty: tuple[bool, ...]
    valve_closed: tuple[bool, ...]
    tank_empty: tuple[bool, ...]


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


_NO = (False,) * N_MAT
_ZERO = (0.0,) * N_MAT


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
    setpoints: tuple[float, ...] = _ZERO
    fill_time: tuple[float, ...] = _ZERO
    fill_timeout: tuple[float, ...] = _ZERO
    discharge_timeout: float = 0.0
    done: tuple[bool, ...] = _NO
    trip_wait: tuple[float, ...] = _ZERO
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


def _closed_commands(setpoints: tuple[float, ...], waste: bool = False) -> CaseCommands:
    return CaseCommands(setpoints, _NO, _NO, (waste,) * N_MAT, agitator=True)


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
        fill_time=_ZERO,
        fill_timeout=timeouts,
        discharge_timeout=st.timeout_factor * drain + st.timeout_margin,
        done=tuple(sp <= 0.0 for sp in setpoints),
        trip_wait=_ZERO,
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
    return new, _closed_commands(s.setpoints, waste=True), Alarm(t, kind, msg)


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
            return replace(s, t_step=s.t_step + dt), _closed_commands(_ZERO), alarms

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
            cmd = CaseCommands(s.setpoints, _NO, (True,) * N_MAT, _NO, agitator=True)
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
        return s, CaseCommands(s.setpoints, tuple(throttle), _NO, _NO), alarms

    if step is Step.DISCHARGE:
        if all(sensors.barrel_empty):
            s = replace(s, step=Step.AGITATE, t_step=dt)
            return s, _closed_commands(s.setpoints), alarms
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
        return s, CaseCommands(s.setpoints, _NO, (True,) * N_MAT, _NO), alarms

    if step is Step.AGITATE:
        if s.t_step >= st.agitate_time:
            s = replace(
                s, step=Step.IDLE, t_step=0.0, batches_completed=s.batches_completed + 1,
                setpoints=_ZERO,
            )
            log.info("%s: batch %d completed at t = %.0f s", cfg.layer, s.attempt, t)
            return s, _closed_commands(_ZERO), alarms
        return replace(s, t_step=s.t_step + dt), _closed_commands(s.setpoints), alarms

    # Step.FAULT: barrels drain to waste until the operator reset (retry_delay) has passed.
    if s.t_step >= st.retry_delay and all(sensors.barrel_empty):
        return replace(s, step=Step.IDLE, t_step=0.0, setpoints=_ZERO), _closed_commands(
            _ZERO
        ), alarms
    return replace(s, t_step=s.t_step + dt), _closed_commands(s.setpoints, waste=True), alarms


@dataclass(frozen=True, slots=True, eq=False)
class StationPhysics:
    """Physical state of the station (numpy arrays; rows are cases, columns materials).

    Attributes
    ----------
    tanks : numpy.ndarray
        Raw-material tank contents [kg], shape (5,).
    barrels : numpy.ndarray
        Barrel contents [kg], shape (cases, 5).
    case : numpy.ndarray
        Case composition by raw material [kg], shape (cases, 5).
    throttle_open : numpy.ndarray
        Actual throttle valve positions (bool), shape (cases, 5).
    waste : numpy.ndarray
        Raw material lost to waste (overflow, aborted batches) [kg], shape (5,).
    drawn_from_tanks : numpy.ndarray
        Raw material taken from the tanks [kg], shape (5,).
    """

    tanks: np.ndarray
    barrels: np.ndarray
    case: np.ndarray
    throttle_open: np.ndarray
    waste: np.ndarray
    drawn_from_tanks: np.ndarray


@dataclass(frozen=True, slots=True)
class FaultSet:
    """Injected faults, looked up by (kind, case index, material index) at a time."""

    faults: tuple[Fault, ...] = ()
    layers: tuple[str, ...] = LAYERS

    def active(self, kind: str, case: int, material: int, t: float) -> bool:
        """Whether fault ``kind`` is present on that barrel at ``t``."""
        name = RAW_MATERIALS[material]
        layer = self.layers[case]
        return any(
            f.kind == kind and f.layer == layer and f.material == name and f.active(t)
            for f in self.faults
        )


def read_sensors(
    materials: Sequence[RawMaterial],
    station: StationConfig,
    phys: StationPhysics,
    case: int,
    setpoints: Sequence[float],
    faults: FaultSet,
    t: float,
) -> CaseSensors:
    """Sensor readings of case ``case`` at time ``t`` (pure)."""
    b = phys.barrels[case]
    full = tuple(
        bool(sp > 0 and b[i] >= sp * (1 - 1e-9))
        and not faults.active("level-detector-stuck", case, i, t)
        for i, sp in enumerate(setpoints)
    )
    return CaseSensors(
        level=float(phys.case[case].sum()),
        full=full,
        barrel_empty=tuple(bool(x < station.barrel_empty_level) for x in b),
        valve_closed=tuple(not bool(v) for v in phys.throttle_open[case]),
        tank_empty=tuple(
            bool(phys.tanks[i] <= m.tank_empty) for i, m in enumerate(materials)
        ),
    )


def _drain(mass: float, c: float, h: float) -> float:
    # Torricelli q = c·√m integrated exactly: √m(t+h) = max(0, √m(t) − c·h/2).
    r = max(0.0, math.sqrt(max(mass, 0.0)) - 0.5 * c * h)
    return r * r


def physics_step(
    materials: Sequence[RawMaterial],
    phys: StationPhysics,
    commands: Sequence[CaseCommands],
    draws: Sequence[float],
    faults: FaultSet,
    t: float,
    dt: float,
) -> StationPhysics:
    """Advance the station's hardware over [t, t + dt) (pure; returns a new state).

    Parameters
    ----------
    materials : sequence of RawMaterial
        The five raw materials.
    phys : StationPhysics
        State at ``t``.
    commands : sequence of CaseCommands
        One per case.
    draws : sequence of float
        Glue drawn from each case by its pump over the step [kg].
    faults : FaultSet
        Injected faults.
    t, dt : float
        Step start and length [s].
    """
    tanks = phys.tanks.copy()
    barrels = phys.barrels.copy()
    case = phys.case.copy()
    valve = phys.throttle_open.copy()
    waste = phys.waste.copy()
    drawn = phys.drawn_from_tanks.copy()
    n_cases = barrels.shape[0]

    # Pump draw: the case is well mixed, so each material leaves in proportion.
    for c in range(n_cases):
        total = case[c].sum()
        if total > 0.0:
            case[c] *= max(0.0, total - draws[c]) / total

    # Throttle valves: commanded open, self-closing at the detector trip, unless stuck open.
    demand = np.zeros((n_cases, N_MAT))
    limit = np.full((n_cases, N_MAT), np.inf)
    for c in range(n_cases):
        cmd = commands[c]
        for i in range(N_MAT):
            stuck = faults.active("valve-stuck-open", c, i, t)
            detector_ok = not faults.active("level-detector-stuck", c, i, t)
            sp = cmd.setpoints[i]
            tripped = detector_ok and sp > 0 and barrels[c, i] >= sp * (1 - 1e-9)
            want = cmd.throttle_open[i] and not tripped
            valve[c, i] = (valve[c, i] or want) if stuck else want
            if valve[c, i]:
                demand[c, i] = materials[i].fill_rate * dt
                if detector_ok and not stuck and sp > 0:
                    limit[c, i] = max(0.0, sp - barrels[c, i])
    demand = np.minimum(demand, limit)
    for i in range(N_MAT):
        need = demand[:, i].sum()
        if need <= 0.0:
            continue
        share = min(1.0, max(tanks[i], 0.0) / need)
        for c in range(n_cases):
            q = demand[:, i][c] * share
            tanks[i] -= q
            drawn[i] += q
            barrels[c, i] += q
            over = barrels[c, i] - materials[i].barrel_capacity
            if over > 0.0:
                barrels[c, i] -= over
                waste[i] += over
    # Post-step: a healthy detector that tripped has closed its healthy valve.
    for c in range(n_cases):
        for i in range(N_MAT):
            sp = commands[c].setpoints[i]
            if (
                valve[c, i]
                and sp > 0
                and barrels[c, i] >= sp * (1 - 1e-9)
                and not faults.active("level-detector-stuck", c, i, t)
                and not faults.active("valve-stuck-open", c, i, t)
            ):
                valve[c, i] = False

    # Ball valves (to the case) and drain valves (to waste), Torricelli discharge.
    for c in range(n_cases):
        cmd = commands[c]
        for i, m in enumerate(materials):
            if barrels[c, i] <= 0.0:
                continue
            if cmd.ball_open[i] and not faults.active("ball-valve-stuck-closed", c, i, t):
                left = _drain(barrels[c, i], m.discharge_coefficient, dt)
                case[c, i] += barrels[c, i] - left
                barrels[c, i] = left
            elif cmd.waste_open[i]:
                left = _drain(barrels[c, i], m.discharge_coefficient, dt)
                waste[i] += barrels[c, i] - left
                barrels[c, i] = left
    return StationPhysics(tanks, barrels, case, valve, waste, drawn)


class MixingStation:
    """The glue mixing station: shared tanks, one case and sequencer per layer.

    A thin stateful shell over :func:`sequencer_step` and :func:`physics_step`; ``tick`` runs one
    station step: read sensors, advance each sequencer, monitor the tanks, move the hardware.

    Parameters
    ----------
    materials : sequence of RawMaterial
        The five raw materials in :data:`RAW_MATERIALS` order.
    cases : mapping of str to CaseConfig
        Case levels per layer (keys from :data:`LAYERS`).
    recipes : mapping of str to GlueRecipe
        Glue recipe per layer at the start.
    station : StationConfig, optional
        Sequencer timing.
    faults : iterable of Fault, optional
        Injected faults.
    refills : iterable of Refill, optional
        Operator refills of the tanks.
    """

    def __init__(
        self,
        materials: Sequence[RawMaterial],
        cases: Mapping[str, CaseConfig],
        recipes: Mapping[str, GlueRecipe],
        station: StationConfig | None = None,
        faults: Iterable[Fault] = (),
        refills: Iterable[Refill] = (),
    ) -> None:
        self.materials = tuple(materials)
        self.station = station or StationConfig()
        self.layers = tuple(cases)
        for layer in self.layers:
            if layer not in LAYERS:
                raise ConfigError(f"unknown layer {layer!r}; expected one of {list(LAYERS)}")
            if layer not in recipes:
                raise ConfigError(f"no glue recipe for layer {layer!r}")
        self.configs = tuple(
            SequencerConfig(layer, cases[layer], self.materials, self.station)
            for layer in self.layers
        )
        self.recipes = {layer: recipes[layer] for layer in self.layers}
        self.faults = FaultSet(
            tuple(f for f in faults if f.layer in self.layers), self.layers
        )
        self.refills = sorted(refills, key=lambda r: r.time)
        self._next_refill = 0
        n = len(self.layers)
        case = np.zeros((n, N_MAT))
        for c, layer in enumerate(self.layers):
            init = cases[layer].initial
            case[c] = (init or 0.0) * np.array(recipes[layer].shares())
        self.physics = StationPhysics(
            tanks=np.array([m.tank_initial for m in self.materials]),
            barrels=np.zeros((n, N_MAT)),
            case=case,
            throttle_open=np.zeros((n, N_MAT), dtype=bool),
            waste=np.zeros(N_MAT),
            drawn_from_tanks=np.zeros(N_MAT),
        )
        self.states = [SequencerState() for _ in self.layers]
        self._commands = [_closed_commands(_ZERO) for _ in self.layers]
        self.alarms: list[Alarm] = []
        self._tank_latched: set[str] = set()
        self.refilled_kg = np.zeros(N_MAT)

    def set_recipe(self, layer: str, recipe: GlueRecipe) -> None:
        """Use ``recipe`` for the batches of ``layer`` started from now on."""
        self.recipes[layer] = recipe

    def case_mass(self, layer: str) -> float:
        """Glue in the case of ``layer`` [kg]."""
        return float(self.physics.case[self.layers.index(layer)].sum())

    def case_resin_solids_fraction(self, layer: str) -> float | None:
        """Resin solids fraction of the glue in the case [-]; None when the case is empty."""
        comp = self.physics.case[self.layers.index(layer)]
        total = comp.sum()
        if not total > 1e-9:
            return None
        rs = np.array([m.resin_solids_pct / 100.0 for m in self.materials])
        return float(comp @ rs / total)

    def step_of(self, layer: str) -> Step:
        """Current sequencer step of ``layer``."""
        return self.states[self.layers.index(layer)].step

    def _refill(self, t: float) -> None:
        while self._next_refill < len(self.refills) and self.refills[self._next_refill].time <= t:
            r = self.refills[self._next_refill]
            self._next_refill += 1
            i = material_index(r.material)
            room = self.materials[i].tank_capacity - self.physics.tanks[i]
            taken = min(r.mass, max(room, 0.0))
            if taken < r.mass:
                log.warning(
                    "t = %.0f s: %s refill of %.0f kg, tank takes only %.0f kg",
                    t, r.material, r.mass, taken,
                )
            self.physics.tanks[i] += taken
            self.refilled_kg[i] += taken
            log.info("t = %.0f s: %s tank refilled with %.0f kg", t, r.material, taken)

    def _tank_alarms(self, t: float) -> list[Alarm]:
        out = []
        for i, m in enumerate(self.materials):
            content = self.physics.tanks[i]
            for key, level, kind, what in (
                (f"low:{i}", m.tank_low, "raw-material-low", "below its low level"),
                (f"empty:{i}", m.tank_empty, "raw-material-empty", "at its empty switch"),
            ):
                if content <= level and key not in self._tank_latched:
                    self._tank_latched.add(key)
                    out.append(
                        Alarm(
                            t,
                            kind,
                            f"{m.name} tank {what}: {content:.0f} kg left "
                            f"(switch {level:.0f} kg)",
                        )
                    )
                elif content > level:
                    self._tank_latched.discard(key)
        return out

    def tick(self, t: float, dt: float, draws: Mapping[str, float]) -> list[Alarm]:
        """Run one station step [t, t + dt).

        Parameters
        ----------
        t, dt : float
            Step start and length [s].
        draws : mapping of str to float
            Glue each layer's pump draws over the step [kg].

        Returns
        -------
        list of Alarm
            Alarms raised at ``t`` (also appended to :attr:`alarms`).
        """
        self._refill(t)
        alarms: list[Alarm] = []
        commands = []
        for c, cfg in enumerate(self.configs):
            layer = cfg.layer
            sens = read_sensors(
                self.materials, self.station, self.physics, c,
                self._commands[c].setpoints if self.states[c].step is not Step.IDLE else _ZERO,
                self.faults, t,
            )
            state, cmd, raised = sequencer_step(
                cfg, self.states[c], sens, self.recipes[layer], t, dt,
                draw_rate=draws.get(layer, 0.0) / dt,
            )
            self.states[c] = state
            commands.append(cmd)
            alarms.extend(raised)
        self._commands = commands
        alarms.extend(self._tank_alarms(t))
        self.physics = physics_step(
            self.materials, self.physics, commands,
            [draws.get(layer, 0.0) for layer in self.layers], self.faults, t, dt,
        )
        for a in alarms:
            log.info("alarm at t = %.0f s: %s: %s", a.time, a.kind, a.text)
        self.alarms.extend(alarms)
        return alarms
