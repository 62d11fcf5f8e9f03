"""The hardware of the glue mixing station: tanks, barrels, valves, cases (pure physics).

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
(the throttle valve opens but will not close), ``ball-valve-stuck-closed`` (no discharge),
``agitator-stuck`` (its running feedback stays off), ``tank-empty`` (a tank drained at once);
the sensor faults of the dosing side (``belt-scale-drift``, ``flowmeter-frozen``) act in
:mod:`gluedose.line._plant`. A tank running empty needs no injection: it follows from the tank
contents and refills.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gluedose._validation import nonnegative_param, positive_param
from gluedose.errors import ConfigError
from gluedose.line._recipe import RAW_MATERIALS, RawMaterial, material_index
from gluedose.line._sequencer import N_MAT, CaseCommands, CaseSensors, StationConfig

#: Faults that can be injected into one (case, material) element.
BARREL_FAULTS: tuple[str, ...] = (
    "level-detector-stuck",
    "valve-stuck-open",
    "ball-valve-stuck-closed",
)
#: Faults of one layer's equipment: its agitator, its belt scale, its flowmeter.
LAYER_FAULTS: tuple[str, ...] = ("agitator-stuck", "belt-scale-drift", "flowmeter-frozen")
#: Faults of one raw-material tank (shared by the cases).
TANK_FAULTS: tuple[str, ...] = ("tank-empty",)
#: Every fault kind of a line scenario.
FAULT_KINDS: tuple[str, ...] = BARREL_FAULTS + LAYER_FAULTS + TANK_FAULTS

#: The two glue mixing cases of [P], one per board layer.
LAYERS: tuple[str, ...] = ("surface", "core")


@dataclass(frozen=True, slots=True, kw_only=True)
class Fault:
    """An injected equipment fault.

    Parameters
    ----------
    kind : str
        One of :data:`FAULT_KINDS`: a barrel's (:data:`BARREL_FAULTS`: layer and material), a
        layer's (:data:`LAYER_FAULTS`: layer; ``agitator-stuck`` the agitator does not run
        whatever its command, ``belt-scale-drift`` the load cell reads ``value`` % more per
        minute of the fault, ``flowmeter-frozen`` the flowmeter repeats its reading of the
        fault's start) or a tank's (``tank-empty``: material; the tank is drained at the
        fault's start, a leak).
    layer : str or None
        Case ("surface" or "core"); None for a tank.
    material : str or None
        Raw material whose barrel equipment or tank fails; None for a layer's fault.
    start : float
        Fault onset [s], >= 0.
    end : float
        Repair time [s], > start (default: never repaired).
    value : float
        ``belt-scale-drift``: drift rate [% of the reading per minute], finite.
    """

    kind: str
    layer: str | None = None
    material: str | None = None
    start: float = 0.0
    end: float = math.inf
    value: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(f"kind must be one of {list(FAULT_KINDS)}, got {self.kind!r}")
        if self.kind not in TANK_FAULTS and self.layer not in LAYERS:
            raise ConfigError(f"layer must be one of {list(LAYERS)}, got {self.layer!r}")
        if self.kind not in LAYER_FAULTS:
            material_index(self.material or "")
        if not math.isfinite(self.value):
            raise ConfigError(f"value must be a finite number, got {self.value!r}")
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

    def of_layer(self, kind: str, layer: str, t: float) -> Fault | None:
        """The fault ``kind`` of ``layer``'s equipment present at ``t`` (None: healthy)."""
        for f in self.faults:
            if f.kind == kind and f.layer == layer and f.active(t):
                return f
        return None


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
        agitator_running=faults.of_layer("agitator-stuck", faults.layers[case], t) is None,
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
