"""The line's plant: belts, pumps with their characteristic, flowmeters and the station hardware.

What the line's twin is, and what ``gluedose line`` runs its program against: everything a
control program cannot change but only read (load cells, encoders, flowmeters, the station's
sensors) or command (pump frequencies, the station's valves). Sample by sample on one time
line (:class:`LineClock`): the belts run from ``belt_lead`` samples before the flow loops start
(so the weighers have seen what reaches the blender first), the flow loops from sample
``belt_lead``, the warm-up first (the cases are not drawn, the station idles), then the shift,
where the station moves once per station step under the commands it was last given.

One flow sample k of one layer: the pump delivers ``Q = Q_pump(15 + y_k)``, cut to what the
case still holds over this station step, the flowmeter reads ``Q + n_k``; :meth:`LinePlant.advance`
applies the last pump command (``y_{k+1} = plant(u)``, Eq. (4) with its exact dead time) and, at
the end of a station step, moves the station hardware with the glue the pumps drew.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gluedose.line._dosing import OPERATING_HZ, BeltSignals, belt_signals
from gluedose.line._scenario import LineScenario
from gluedose.line._sequencer import ZERO, CaseCommands, CaseSensors, closed_commands
from gluedose.line._station import StationHardware
from gluedose.plants import Plant

__all__ = ["BeltReading", "LineClock", "LinePlant"]


@dataclass(frozen=True, slots=True)
class LineClock:
    """The time line of a line run, in flow-loop samples (module docstring).

    Attributes
    ----------
    dt : float
        Flow-loop sample [s].
    belt_lead : int
        Samples the belts run before the flow loops.
    n_warm, n_shift : int
        Flow samples of the warm-up and of the shift.
    sub : int
        Flow samples per station step.
    belt_start : dict of str to int
        Sample at which each layer's belt record starts.
    """

    dt: float
    belt_lead: int
    n_warm: int
    n_shift: int
    sub: int = 1
    belt_start: dict[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        """Samples of the whole run (belts first, warm-up, shift)."""
        return self.belt_lead + self.n_warm + self.n_shift

    @property
    def n_ticks(self) -> int:
        """Station steps of the shift."""
        return self.n_shift // self.sub

    def flow_index(self, g: int) -> int:
        """Flow-loop sample of run sample ``g`` (< 0 before the loops start)."""
        return g - self.belt_lead

    def tick(self, k: int) -> tuple[int, int] | None:
        """(station step j, sample within it) of flow sample k; None outside the shift."""
        i = k - self.n_warm
        if i < 0 or i >= self.n_ticks * self.sub:
            return None
        return divmod(i, self.sub)

    def time(self, g: int) -> float:
        """Shift time of run sample ``g`` [s] (< 0 before the shift)."""
        return (g - self.belt_lead - self.n_warm) * self.dt


def line_clock(sc: LineScenario) -> LineClock:
    """The time line of ``sc``: the longest belt history ahead of the warm-up."""
    run = sc.run
    dt = run.dt
    hist = {ly.name: math.ceil((1.2 * ly.belt.transport_distance / ly.belt.min_speed + 10.0) / dt)
            for ly in sc.layers}
    lead = max(hist.values())
    return LineClock(dt=dt, belt_lead=lead, n_warm=round(run.warm_up / dt),
                     n_shift=round(run.duration / dt), sub=run.substeps,
                     belt_start={n: lead - h for n, h in hist.items()})


@dataclass(frozen=True, slots=True)
class BeltReading:
    """One layer's weigher now: encoder position [m], load cell [kg/m], encoder speed [m/s]."""

    position: float
    load: float
    speed: float


class _Pump:
    """One layer's pump (Eq. (4) plant and its characteristic) and flowmeter."""

    def __init__(self, sc: LineScenario, name: str, noise: np.ndarray) -> None:
        ly = sc.layer(name)
        self.plant = Plant(sc.loop_model, sc.run.dt)
        self.curve = ly.pump
        self.noise = noise
        self.y = self.plant.output()
        self.command = 0.0
        self.q = 0.0
        self.q_meas = 0.0


class LinePlant:
    """The line's plant (module docstring) for one scenario; noise as ``gluedose line``'s.

    Parameters
    ----------
    sc : LineScenario
        The line.
    clock : LineClock, optional
        Its time line (default :func:`line_clock`).
    belts, flow_noise : dict, optional
        The belts' signals and the flowmeters' noise (default: drawn from ``sc.run.seed``).
    """

    def __init__(self, sc: LineScenario, clock: LineClock | None = None,
                 belts: dict[str, BeltSignals] | None = None,
                 flow_noise: dict[str, np.ndarray] | None = None) -> None:
        self.sc = sc
        self.clock = clock or line_clock(sc)
        self.names = [ly.name for ly in sc.layers]
        if belts is None or flow_noise is None:
            belts, flow_noise = draw_signals(sc, self.clock)
        self.belts = belts
        self.pumps = {n: _Pump(sc, n, flow_noise[n]) for n in self.names}
        self.station = StationHardware(
            sc.materials, {ly.name: ly.case for ly in sc.layers},
            {ly.name: ly.glue for ly in sc.layers}, sc.station, sc.faults, sc.refills)
        n = len(self.names)
        self.commands: list[CaseCommands] = [closed_commands(ZERO) for _ in range(n)]
        self.g = 0
        self._available = dict.fromkeys(self.names, math.inf)
        self._drawn = dict.fromkeys(self.names, 0.0)
        self.case_dry_s = dict.fromkeys(self.names, 0.0)
        c = self.clock
        self.levels = {m: np.empty(c.n_ticks) for m in self.names}
        self.tanks = np.empty((c.n_ticks, len(sc.materials)))
        self.flow = {m: np.empty(c.n_warm + c.n_shift) for m in self.names}
        self.flow_meas = {m: np.empty(c.n_warm + c.n_shift) for m in self.names}
        self._deliver()

    # -- what the I/O shows ------------------------------------------------------------------
    def belt(self, name: str) -> BeltReading | None:
        """The weigher of ``name`` now (None before its record starts)."""
        b = self.g - self.clock.belt_start[name]
        if b < 0:
            return None
        s = self.belts[name]
        b = min(b, s.t.size - 1)  # past the run's end: the last reading stays
        load = float(s.load_meas[b])
        t = self.clock.time(self.g)
        drift = self.station.faults.of_layer("belt-scale-drift", name, t)
        if drift is not None:  # the load cell reads value % more per minute of the fault
            load *= 1.0 + drift.value / 100.0 * (t - drift.start) / 60.0
        return BeltReading(float(s.position_meas[b]), load, float(s.speed_meas[b]))

    def flowmeter(self, name: str) -> float:
        """The flowmeter of ``name`` now [kg/s]."""
        return self.pumps[name].q_meas

    def pump(self, name: str, u: float) -> None:
        """The pump command of ``name``: frequency deviation from 15 Hz [Hz]."""
        self.pumps[name].command = u

    def case_mass(self, name: str) -> float:
        """The case of ``name``: its level transmitter [kg]."""
        return self.station.case_mass(name)

    def case_resin_solids_fraction(self, name: str) -> float | None:
        """The station's books of the case of ``name``: resin solids fraction [-]."""
        return self.station.case_resin_solids_fraction(name)

    def sensors(self, case: int, t: float, detector_setpoints: Sequence[float]) -> CaseSensors:
        """The station's sensors of ``case`` (detectors set to ``detector_setpoints``)."""
        return self.station.sensors(case, t, detector_setpoints)

    @property
    def tank_contents(self) -> np.ndarray:
        """The raw-material tanks' level transmitters [kg]."""
        return self.station.physics.tanks

    def station_commands(self, commands: Sequence[CaseCommands]) -> None:
        """The station program's commands for this station step."""
        self.commands = list(commands)

    # -- time --------------------------------------------------------------------------------
    def _deliver(self) -> None:
        """Flows of sample g (the pumps' output now, cut to what the case holds)."""
        c = self.clock
        k = c.flow_index(self.g)
        if not 0 <= k < c.n_warm + c.n_shift:
            return
        at = c.tick(k)
        if at is not None and at[1] == 0:  # a station step starts: books, refills
            j = at[0]
            for n in self.names:
                self.levels[n][j] = self.station.case_mass(n)
                self._available[n] = self.station.case_mass(n)
                self._drawn[n] = 0.0
                if self._available[n] <= 0.0:
                    self.case_dry_s[n] += self.sc.run.station_step
            self.tanks[j] = self.station.physics.tanks
            self.station.refill(j * self.sc.run.station_step)
        dt = c.dt
        for n in self.names:
            p = self.pumps[n]
            q = p.curve.flow_at(OPERATING_HZ + p.y)
            left = self._available[n] - self._drawn[n]
            if q * dt > left:
                q = max(left, 0.0) / dt
            p.q = q
            t = c.time(self.g)
            if self.station.faults.of_layer("flowmeter-frozen", n, t) is None:
                p.q_meas = q + p.noise[k]  # else: the meter repeats its last reading
            self.flow[n][k] = q
            self.flow_meas[n][k] = p.q_meas

    def advance(self) -> None:
        """One sample on: the pumps apply their commands, the station moves at a step's end."""
        c = self.clock
        k = c.flow_index(self.g)
        if 0 <= k < c.n_warm + c.n_shift:
            for n in self.names:
                p = self.pumps[n]
                self._drawn[n] += p.q * c.dt
                p.y = p.plant.step(p.command)
            at = c.tick(k)
            if at is not None and at[1] == c.sub - 1:
                step = self.sc.run.station_step
                self.station.move(self.commands, [self._drawn[n] for n in self.names],
                                  at[0] * step, step)
        self.g += 1
        self._deliver()


def draw_signals(sc: LineScenario, clock: LineClock
                 ) -> tuple[dict[str, BeltSignals], dict[str, np.ndarray]]:
    """The belts' signals and the flowmeters' noise of ``sc`` (seeded by ``[run].seed``)."""
    dt = clock.dt
    n_flow = clock.n_warm + clock.n_shift
    seq = np.random.SeedSequence(sc.run.seed)
    belts, noise = {}, {}
    for ly, child in zip(sc.layers, seq.spawn(len(sc.layers)), strict=True):
        rng_belt, rng_meter = (np.random.default_rng(s) for s in child.spawn(2))
        hist = clock.belt_lead - clock.belt_start[ly.name]
        tb = (np.arange(hist + n_flow) - hist - clock.n_warm) * dt
        belts[ly.name] = belt_signals(ly.belt, tb, rng_belt)
        noise[ly.name] = ly.flowmeter_noise_std * rng_meter.standard_normal(n_flow)
    return belts, noise
