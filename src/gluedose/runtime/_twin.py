"""The digital twin: a scenario's plant as a PLC's I/O shows it (flowmeter PV, pump command).

Physics: :class:`~gluedose.plants.ContinuousPlant`, integrated exactly between the instants the
plant input really changed. The input is v = pump + d: the pump value changes when a command
arrives (at the plant time it arrives: real-time jitter is simulated, not ignored) and the
scenario's disturbance d is held per scenario sample (d[j] on [j·dt, (j+1)·dt)); both enter
before the dead time, as in the simulation engine. The flowmeter reads y + n[j] (the scenario's
seeded noise sample of that instant), then the fault schedule applies. Signals repeat with the
scenario's period when a run outlasts the scenario.

Plant time: in realtime it starts at the first command (the plant rests at y = 0 before it) and
runs ``speed`` times wall time; in lockstep it moves only through :meth:`Twin.advance_to`.

Watchdog (realtime): like a PLC, when no command arrived for ``watchdog`` seconds of wall time,
the pump goes to its safe value and the trip is recorded; the next command clears it.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gluedose.plants import ContinuousPlant
from gluedose.runtime._faults import FaultSchedule
from gluedose.simulation import Scenario, scenario_signals

log = logging.getLogger(__name__)

TICK = 1e-6  # [s] plant time quantum


@dataclass(slots=True)
class FaultRecord:
    """What a fault did (for twin.json)."""

    kind: str
    start: float
    duration: float
    value: float | None
    first_seen: float | None = None  # plant time it first acted [s]
    first_seen_wall: float | None = None  # Unix time
    hits: int = 0  # reads or commands it changed


@dataclass(slots=True)
class TwinLog:
    """The twin's record of a run (written as twin.json)."""

    faults: list[FaultRecord] = field(default_factory=list)
    watchdog_trips: list[dict[str, float]] = field(default_factory=list)
    watchdog_clears: list[dict[str, float]] = field(default_factory=list)
    reads: int = 0
    commands: int = 0


class Twin:
    """A scenario's plant, disturbance, noise and fault schedule behind PLC-like I/O.

    Parameters
    ----------
    sc : Scenario
        The plant (``simulated_model``), actuator limits, disturbance and noise.
    faults : FaultSchedule, optional
        Scheduled faults (plant time).
    watchdog : float or None
        Wall seconds without a command before the pump goes to ``u_safe`` (None: off).
    speed : float
        Plant time per wall time (realtime only), > 0.
    lockstep : bool
        Plant time moves only through :meth:`advance_to` (no wall clock, no watchdog).
    u_safe : float
        The pump's safe value [pump units] (clipped into the actuator limits).
    wall : callable
        Monotonic wall clock [s] (injectable for tests).
    """

    def __init__(self, sc: Scenario, faults: FaultSchedule | None = None, *,
                 watchdog: float | None = 1.0, speed: float = 1.0, lockstep: bool = False,
                 u_safe: float = 0.0, wall: Callable[[], float] = time.monotonic) -> None:
        if not (speed > 0 and math.isfinite(speed)):
            raise ValueError(f"speed must be > 0, got {speed!r}")
        self.scenario = sc
        self.faults = faults or FaultSchedule()
        self.watchdog = None if lockstep else watchdog
        self.speed = float(speed)
        self.lockstep = lockstep
        self._wall = wall
        a = sc.actuator
        self.u_min, self.u_max = a.u_min, a.u_max
        self.u_safe = min(max(float(u_safe), a.u_min), a.u_max)
        sig = scenario_signals(sc)
        self._d = [float(v) for v in sig.d]
        self._noise = [float(v) for v in sig.noise]
        self._n = len(self._d)
        self._dts = round(sc.run.dt / TICK)  # scenario sample [ticks]
        theta = round(sc.simulated_model.dead_time / TICK) % max(self._dts, 1)
        # the sample and the two parts a fractional dead time cuts it into: expm, as the
        # simulation's discretisation (a lockstep run is then that plant bit for bit)
        self.plant = ContinuousPlant(sc.simulated_model, TICK,
                                     grid=(self._dts, theta, self._dts - theta))
        if self._dts <= 0 or abs(self._dts * TICK - sc.run.dt) > 1e-9 * sc.run.dt + 1e-12:
            raise ValueError(f"scenario dt {sc.run.dt!r} must be a whole number of µs")
        self._next_j = 0  # next disturbance boundary not yet fed to the plant
        self.pump = 0.0  # the pump's value now [pump units]
        self._started = lockstep
        self._wall0 = 0.0
        self._t_lock = 0
        self._last_cmd_wall: float | None = None
        self.tripped = False
        self.log = TwinLog(faults=[FaultRecord(f.kind, f.start, f.duration, f.value)
                                   for f in self.faults.faults])
        self._wear = self.faults.has_wear
        self._delay0 = round(sc.simulated_model.dead_time / TICK)
        self._frozen_value: dict[int, float] = {}
        self._stuck_value: dict[int, float] = {}

    # -- time -------------------------------------------------------------------------------
    def now_ticks(self) -> int:
        """Plant time now [ticks]."""
        if self.lockstep:
            return self._t_lock
        if not self._started:
            return 0
        return max(self.plant.time_ticks,
                   round((self._wall() - self._wall0) * self.speed / TICK))

    @property
    def time(self) -> float:
        """Plant time now [s]."""
        return self.now_ticks() * TICK

    def _sync(self, t: int) -> None:
        """Feed disturbance boundaries up to tick ``t`` and integrate the plant to it."""
        dts, plant = self._dts, self.plant
        while self._next_j * dts <= t:
            j = self._next_j
            plant.advance_to_ticks(j * dts)
            self._input(j * dts, self._d[j % self._n])
            self._next_j = j + 1
        plant.advance_to_ticks(t)

    def advance_to(self, t: float) -> None:
        """Lockstep: move plant time to ``t`` [s]."""
        self._t_lock = max(self._t_lock, self.plant.ticks(t))
        self._sync(self._t_lock)

    def _set_pump(self, t: int, u: float) -> None:
        self.pump = u
        j = t // self._dts
        self._input(t, self._d[j % self._n])

    def _input(self, t: int, d: float) -> None:
        """The plant input v = pump + d changes at tick ``t`` (a worn pump: gain·pump + d)."""
        if not self._wear:
            self.plant.set_input_ticks(t, self.pump + d)
            return
        gain, dead = self.faults.wear(t * TICK)
        for i, f in enumerate(self.faults.faults):
            if f.kind == "wear" and t * TICK >= f.start and self.log.faults[i].first_seen is None:
                self._note(i, t)
        self.plant.set_input_ticks(t, gain * self.pump + d,
                                   delay=self._delay0 + round(dead / TICK))

    def wear(self) -> tuple[float, float]:
        """The plant's gain and dead time [s] now (the scenario's, worn by ``wear`` faults)."""
        gain, dead = self.faults.wear(self.time)
        return gain * self.scenario.simulated_model.dc_gain, \
            self.scenario.simulated_model.dead_time + dead

    # -- PLC I/O ----------------------------------------------------------------------------
    def poll(self) -> int:
        """Advance to now and run the watchdog (on every request and periodically); → now."""
        t = self.now_ticks()
        self._sync(t)
        if self.watchdog is not None and self._last_cmd_wall is not None and not self.tripped:
            age = self._wall() - self._last_cmd_wall
            if age > self.watchdog:
                self.tripped = True
                self._set_pump(t, self.u_safe)
                trip = {"t": t * TICK, "wall": time.time(), "command_age": age}
                self.log.watchdog_trips.append(trip)
                log.warning("watchdog: no command for %.2f s: pump to its safe value %g",
                            age, self.u_safe)
        return t

    def command(self, u: float) -> None:
        """A pump command arrives now (clipped to the pump's range; NaN is refused)."""
        if not self._started:
            self._started = True
            self._wall0 = self._wall()
        self._last_cmd_wall = self._wall()
        self.log.commands += 1
        t = self.poll()
        if self.tripped:
            self.tripped = False
            self.log.watchdog_clears.append({"t": t * TICK, "wall": time.time()})
            log.info("watchdog: commands are back")
        if not math.isfinite(u):
            log.warning("pump command %r refused (not finite)", u)
            return
        u = min(max(float(u), self.u_min), self.u_max)
        hit = self.faults.active("pump-stuck", t * TICK)
        if hit is not None:
            i, f = hit
            stuck = self._stuck_value.setdefault(i, self.pump if f.value is None else f.value)
            self._note(i, t)
            if stuck != self.pump:
                self._set_pump(t, stuck)
            return
        if u != self.pump:
            self._set_pump(t, u)

    def true_output(self) -> float:
        """The plant's output now, without noise or faults (a twin-only diagnostic)."""
        self.poll()
        return self.plant.output()  # the plant is at the instant poll() synced to

    def measure(self) -> float:
        """The flowmeter's reading now: y + noise, then the PV faults."""
        t = self.poll()
        self.log.reads += 1
        j = t // self._dts
        pv = self.plant.output() + self._noise[j % self._n]
        ts = t * TICK
        for i, f in enumerate(self.faults.faults):
            if not f.active(ts):
                continue
            if f.kind == "nan":
                pv = math.nan
            elif f.kind == "frozen":
                pv = self._frozen_value.setdefault(i, pv)
            elif f.kind in ("spike", "offset"):
                pv = pv + (f.value or 0.0)
            elif f.kind == "out-of-range":
                pv = float(f.value if f.value is not None else 1e4)
            else:
                continue
            self._note(i, t)
        return pv

    def link_state(self) -> tuple[bool, float]:
        """(link down now, reply delay now [s]) from the schedule (plant time)."""
        ts = self.now_ticks() * TICK
        down = self.faults.active("link-down", ts)
        slow = self.faults.active("slow", ts)
        for hit in (down, slow):
            if hit is not None:
                self._note(hit[0], self.now_ticks())
        return down is not None, (slow[1].value or 0.0) if slow is not None else 0.0

    def _note(self, i: int, t: int) -> None:
        rec = self.log.faults[i]
        if rec.first_seen is None:
            rec.first_seen = t * TICK
            rec.first_seen_wall = time.time()
            log.info("fault %s active from plant time %.3f s", rec.kind, rec.first_seen)
        rec.hits += 1

    def report(self) -> dict[str, Any]:
        """The twin.json record: scenario, faults applied, watchdog trips, counters."""
        return {
            "scenario": self.scenario.name,
            "plant_time": self.time,
            "speed": self.speed,
            "watchdog_s": self.watchdog,
            "u_safe": self.u_safe,
            "reads": self.log.reads,
            "commands": self.log.commands,
            "faults": [
                {"kind": f.kind, "start": f.start,
                 "duration": f.duration if math.isfinite(f.duration) else None,
                 "value": f.value,
                 "applied": f.first_seen is not None, "first_seen": f.first_seen,
                 "first_seen_wall": f.first_seen_wall, "hits": f.hits}
                for f in self.log.faults
            ],
            "watchdog_trips": list(self.log.watchdog_trips),
            "watchdog_clears": list(self.log.watchdog_clears),
            "pump": self.pump,
            **({"wear": dict(zip(("gain", "dead_time"), self.wear(), strict=True))}
               if self._wear else {}),
            "state": np.asarray(self.plant.state).tolist(),
        }
