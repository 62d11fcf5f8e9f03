"""Glue mixing station (paper Fig. 1): the station that drives the hardware and the sequencers.

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, section 2, Fig. 1.

Three modules: :mod:`gluedose.line._physics` (tanks, barrels, valves, cases: the pure
:func:`~gluedose.line._physics.physics_step` and sensor readings), :mod:`gluedose.line._sequencer`
(one batch sequencer per case: the pure state machine
:func:`~gluedose.line._sequencer.sequencer_step`) and this one, :class:`MixingStation`, the thin
stateful shell that reads the sensors, advances each sequencer, monitors the tanks, applies the
operator's refills and moves the hardware, one station step at a time. It is two halves a
plant keeps apart: :class:`StationHardware` (tanks, barrels, valves, cases, the injected faults
and the operator's refills: what the line's twin serves) and :class:`StationProgram` (the
sequencers, the tank monitoring and the recipes: what the control program runs); ``gluedose
line`` and ``gluedose run`` drive the same two. Its bookkeeping holds
exactly: raw materials drawn from the tanks = case contents gained + waste + glue drawn by the
pumps (a test checks it to 1e-9).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from gluedose.errors import ConfigError
from gluedose.line._physics import (
    FAULT_KINDS,
    LAYERS,
    Fault,
    FaultSet,
    Refill,
    StationPhysics,
    physics_step,
    read_sensors,
)
from gluedose.line._recipe import GlueRecipe, RawMaterial, material_index
from gluedose.line._sequencer import (
    N_MAT,
    ZERO,
    Alarm,
    CaseCommands,
    CaseConfig,
    CaseSensors,
    SequencerConfig,
    SequencerState,
    StationConfig,
    Step,
    closed_commands,
    sequencer_step,
)

__all__ = [
    "FAULT_KINDS",
    "LAYERS",
    "Alarm",
    "CaseCommands",
    "CaseConfig",
    "CaseSensors",
    "Fault",
    "MixingStation",
    "Refill",
    "SequencerConfig",
    "SequencerState",
    "StationConfig",
    "StationHardware",
    "StationPhysics",
    "StationProgram",
    "Step",
    "physics_step",
    "read_sensors",
    "sequencer_step",
]

log = logging.getLogger(__name__)


class StationHardware:
    """The station's hardware: shared tanks, one set of barrels and one case per layer.

    What the line's twin serves: sensors (:meth:`sensors`), the books of each case (composition,
    so its resin solids fraction), the operator's refills at their times and the injected
    faults; :meth:`move` advances it over one station step under the program's commands.

    Parameters
    ----------
    materials : sequence of RawMaterial
        The five raw materials in :data:`RAW_MATERIALS` order.
    cases : mapping of str to CaseConfig
        Case levels per layer (keys from :data:`LAYERS`).
    recipes : mapping of str to GlueRecipe
        The recipe the glue in each case was mixed to at the start.
    station : StationConfig
        Sequencer timing (the barrel-empty switch level).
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
        station: StationConfig,
        faults: Iterable[Fault] = (),
        refills: Iterable[Refill] = (),
    ) -> None:
        self.materials = tuple(materials)
        self.station = station
        self.layers = tuple(cases)
        self.faults = FaultSet(
            tuple(f for f in faults if f.layer is None or f.layer in self.layers), self.layers
        )
        self._drained: set[int] = set()
        self.drained_kg = np.zeros(N_MAT)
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
        self.refilled_kg = np.zeros(N_MAT)
        self._rs = np.array([m.resin_solids_pct / 100.0 for m in self.materials])

    def case_mass(self, layer: str) -> float:
        """Glue in the case of ``layer`` [kg]."""
        return float(self.physics.case[self.layers.index(layer)].sum())

    def case_resin_solids_fraction(self, layer: str) -> float | None:
        """Resin solids fraction of the glue in the case [-]; None when the case is empty."""
        comp = self.physics.case[self.layers.index(layer)]
        total = comp.sum()
        if not total > 1e-9:
            return None
        return float(comp @ self._rs / total)

    def refill(self, t: float) -> None:
        """The operator's refills due at ``t`` (and a ``tank-empty`` fault starting)."""
        for i, f in enumerate(self.faults.faults):
            if f.kind == "tank-empty" and f.active(t) and i not in self._drained:
                self._drained.add(i)
                m = material_index(f.material or "")
                self.drained_kg[m] += self.physics.tanks[m]
                log.info("t = %.0f s: %s tank drained (%.0f kg lost)", t, f.material,
                         self.physics.tanks[m])
                self.physics.tanks[m] = 0.0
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

    def sensors(self, case: int, t: float, detector_setpoints: Sequence[float]) -> CaseSensors:
        """What the sequencer of ``case`` reads at ``t`` (the detectors set as given)."""
        return read_sensors(self.materials, self.station, self.physics, case,
                            detector_setpoints, self.faults, t)

    def move(self, commands: Sequence[CaseCommands], draws: Sequence[float], t: float,
             dt: float) -> None:
        """Advance over [t, t + dt) under ``commands``, the pumps drawing ``draws`` [kg]."""
        self.physics = physics_step(self.materials, self.physics, commands, draws,
                                    self.faults, t, dt)


class StationProgram:
    """The station's control program: one batch sequencer per case, tank monitoring, recipes.

    :meth:`tick` reads what :class:`StationHardware` (or the twin's tags) shows and returns
    the commands of this station step and the alarms raised.

    Parameters
    ----------
    station, materials, cases, recipes
        As :class:`StationHardware` (``recipes``: those of the batches started from now on).
    """

    def __init__(self, station: StationConfig, materials: Sequence[RawMaterial],
                 cases: Mapping[str, CaseConfig], recipes: Mapping[str, GlueRecipe]) -> None:
        self.materials = tuple(materials)
        self.station = station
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
        self.states = [SequencerState() for _ in self.layers]
        self.commands = [closed_commands(ZERO) for _ in self.layers]
        self.alarms: list[Alarm] = []
        self._tank_latched: set[str] = set()

    def set_recipe(self, layer: str, recipe: GlueRecipe) -> None:
        """Use ``recipe`` for the batches of ``layer`` started from now on."""
        self.recipes[layer] = recipe

    def step_of(self, layer: str) -> Step:
        """Current sequencer step of ``layer``."""
        return self.states[self.layers.index(layer)].step

    @property
    def tank_latched(self) -> frozenset[str]:
        """The tank alarms latched now (``low:<i>``, ``empty:<i>``, i the material index)."""
        return frozenset(self._tank_latched)

    def detector_setpoints(self, case: int) -> tuple[float, ...]:
        """The barrels' level-detector set quantities now (none while the case is idle)."""
        return self.commands[case].setpoints if self.states[case].step is not Step.IDLE \
            else ZERO

    def _tank_alarms(self, t: float, tanks: np.ndarray) -> list[Alarm]:
        out = []
        for i, m in enumerate(self.materials):
            content = tanks[i]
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

    def tick(self, t: float, dt: float, sensors: Sequence[CaseSensors],
             tanks: np.ndarray, draw_rates: Mapping[str, float]
             ) -> tuple[list[CaseCommands], list[Alarm]]:
        """One station step at ``t``: each case's sequencer, then the tanks' alarms.

        ``sensors`` one per case, ``tanks`` the tank contents [kg], ``draw_rates`` each pump's
        draw [kg/s] (for the time-to-dry estimate). Returns the commands and the alarms raised
        (also appended to :attr:`alarms`).
        """
        alarms: list[Alarm] = []
        commands = []
        for c, cfg in enumerate(self.configs):
            layer = cfg.layer
            state, cmd, raised = sequencer_step(
                cfg, self.states[c], sensors[c], self.recipes[layer], t, dt,
                draw_rate=draw_rates.get(layer, 0.0),
            )
            self.states[c] = state
            commands.append(cmd)
            alarms.extend(raised)
        self.commands = commands
        alarms.extend(self._tank_alarms(t, tanks))
        for a in alarms:
            log.info("alarm at t = %.0f s: %s: %s", a.time, a.kind, a.text)
        self.alarms.extend(alarms)
        return commands, alarms


class MixingStation:
    """The glue mixing station: shared tanks, one case and sequencer per layer.

    :class:`StationHardware` and :class:`StationProgram` in one process; ``tick`` runs one
    station step: the refills due, read sensors, advance each sequencer, monitor the tanks, move
    the hardware.

    Parameters: those of :class:`StationHardware` (``recipes``: also the recipes of the
    batches to come; ``station`` optional, the default timing).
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
        self.station = station or StationConfig()
        self.program = StationProgram(self.station, materials, cases, recipes)
        self.hardware = StationHardware(materials, cases, recipes, self.station, faults,
                                        refills)
        self.materials = self.program.materials
        self.layers = self.program.layers

    @property
    def physics(self) -> StationPhysics:
        """The hardware's state."""
        return self.hardware.physics

    @property
    def states(self) -> list[SequencerState]:
        """The sequencers' states, one per case."""
        return self.program.states

    @property
    def alarms(self) -> list[Alarm]:
        """Every alarm raised so far."""
        return self.program.alarms

    @property
    def refilled_kg(self) -> np.ndarray:
        """Raw material the operator refilled, per material [kg]."""
        return self.hardware.refilled_kg

    def set_recipe(self, layer: str, recipe: GlueRecipe) -> None:
        """Use ``recipe`` for the batches of ``layer`` started from now on."""
        self.program.set_recipe(layer, recipe)

    def case_mass(self, layer: str) -> float:
        """Glue in the case of ``layer`` [kg]."""
        return self.hardware.case_mass(layer)

    def case_resin_solids_fraction(self, layer: str) -> float | None:
        """Resin solids fraction of the glue in the case [-]; None when the case is empty."""
        return self.hardware.case_resin_solids_fraction(layer)

    def step_of(self, layer: str) -> Step:
        """Current sequencer step of ``layer``."""
        return self.program.step_of(layer)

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
        hw, prog = self.hardware, self.program
        hw.refill(t)
        sensors = [hw.sensors(c, t, prog.detector_setpoints(c)) for c in range(len(self.layers))]
        commands, alarms = prog.tick(t, dt, sensors, hw.physics.tanks,
                                     {n: v / dt for n, v in draws.items()})
        hw.move(commands, [draws.get(layer, 0.0) for layer in self.layers], t, dt)
        return alarms
