"""The line's control program: ratio setpoints with the belt → blender preview, one loop block per
layer, and the station's sequencers at their slower period.

What runs on the line's controller, against any :class:`LineIO` (the in-process
:class:`~gluedose.line._plant.LinePlant` of ``gluedose line``, the twin or a PLC under
``gluedose run``): per flow sample, each layer's weigher reading goes into its
:class:`~gluedose.line._dosing.WeigherRecord`, the glue setpoint for the particles reaching
the blender ``lead`` seconds ahead is computed from it (:mod:`gluedose.line._dosing`), and the
layer's :class:`~gluedose.blocks.LoopBlock` (the one ``gluedose run`` drives: modes, PV
validation, fault reactions, alarms) turns the flowmeter reading into the pump command; once per
station step the :class:`~gluedose.line._station.StationProgram` reads the station's sensors and
gives its commands. Loop units: y = (Q − Q_op)/scale, u = pump frequency − 15 Hz.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Protocol

import numpy as np

from gluedose.blocks import Commands, LoopBlock, LoopConfig, LoopOutput, Reading
from gluedose.controllers import Controller, accepts_preview, make_controller
from gluedose.line._dosing import U_MAX, U_MIN, WeigherRecord
from gluedose.line._plant import BeltReading, LineClock
from gluedose.line._recipe import GlueRecipe
from gluedose.line._scenario import LayerConfig, LineScenario
from gluedose.line._sequencer import CaseCommands, CaseSensors
from gluedose.line._station import StationProgram
from gluedose.simulation import Actuator, LoopStep

log = logging.getLogger(__name__)

__all__ = ["LayerDosing", "LineIO", "LineProgram", "layer_loop_config", "ratio_schedule"]


class LineIO(Protocol):
    """What the line program reads and writes (the plant's tag list)."""

    def belt(self, name: str) -> BeltReading | None:
        """The weigher of layer ``name`` now (None: no reading yet)."""

    def flowmeter(self, name: str) -> float | None:
        """The flowmeter of layer ``name`` [kg/s] (None: not read)."""

    def pump(self, name: str, u: float) -> None:
        """The pump command of layer ``name`` [Hz from 15 Hz]."""

    def case_resin_solids_fraction(self, name: str) -> float | None:
        """The station's books: resin solids fraction of the case of ``name`` (None: empty)."""

    def sensors(self, case: int, t: float, detector_setpoints: Sequence[float]) -> CaseSensors:
        """The station's sensors of case ``case``, its detectors set as given (LookupError:
        never read; the station step is skipped)."""

    @property
    def tank_contents(self) -> np.ndarray:
        """The raw-material tanks [kg]."""

    def station_commands(self, commands: Sequence[CaseCommands]) -> None:
        """The station's commands of this station step."""


def ratio_schedule(changes: Sequence[tuple[float, float]], t: np.ndarray) -> np.ndarray:
    """Piecewise-constant recipe ratio [%] at times ``t`` from ``(time, ratio)`` changes."""
    out = np.full(t.shape, changes[0][1])
    for when, value in changes[1:]:
        out[t >= when] = value
    return out


def layer_loop_config(sc: LineScenario, ly: LayerConfig) -> LoopConfig:
    """The loop block of one layer's flow loop, in loop units.

    PV limits: the flowmeter's range, −5 % … 125 % of the pump's flow at 50 Hz; frozen check by
    the flowmeter's noise (a reading that repeats exactly is a frozen meter); a bad PV holds the
    pump (``hold``) after 3 bad samples, back to auto after 10 good ones; safe output: the pump
    at 0 Hz.
    """
    curve = ly.pump
    q_op, scale = curve.operating_flow, curve.flow_scale
    q_max = curve.flow[-1]
    noise = ly.flowmeter_noise_std / scale if ly.flowmeter_noise_std > 0 else None
    return LoopConfig(
        name=ly.name, period=sc.run.dt,
        pv_min=(-0.05 * q_max - q_op) / scale, pv_max=(1.25 * q_max - q_op) / scale,
        noise_std=noise, u_safe=U_MIN, fault_reaction="hold", fault_samples=3,
        recover_samples=10, alarm_off_delay=2.0,
    )


class LayerDosing:
    """One layer's dosing: weigher record, setpoint with preview, loop block (module docstring).

    Parameters
    ----------
    sc : LineScenario
        The line.
    ly : LayerConfig
        The layer.
    lead : float
        Preview lead [s] (0: no preview).
    clock : LineClock
        The run's time line.
    controller : Controller, optional
        Instead of the scenario's kind.
    """

    def __init__(self, sc: LineScenario, ly: LayerConfig, lead: float, clock: LineClock,
                 controller: Controller | None = None) -> None:
        dt = sc.run.dt
        self.name = ly.name
        self.ctrl = controller or make_controller(
            sc.controller_kind, sc.controller.params, sc.design_context())
        self.block = LoopBlock(layer_loop_config(sc, ly),
                               LoopStep(self.ctrl, Actuator(U_MIN, U_MAX, sc.loop_rate_max, dt)))
        self.q_op, self.scale = ly.pump.operating_flow, ly.pump.flow_scale
        self.record = WeigherRecord(ly.belt, clock.total - clock.belt_start[ly.name])
        # A loop that takes a preview gets the requirement now and the trajectory ahead, up to
        # the shortest transport delay (what the weigher has already seen); the others get the
        # requirement ``lead`` seconds ahead (their tracking delay) as their setpoint.
        self.previewing = lead > 0.0 and accepts_preview(self.ctrl)
        self.shift = 0.0 if self.previewing else lead
        n = clock.n_warm + clock.n_shift
        self.t = (np.arange(n) - clock.n_warm) * dt
        self.changes = sc.ratio_changes(ly.name)
        self.ratio_sp = ratio_schedule(self.changes, self.t + self.shift)
        horizon = ly.belt.transport_distance / ly.belt.max_speed
        self.leads = dt * np.arange(1, max(1, math.floor(horizon / dt)) + 1)
        self.dt = dt
        self.n_warm = clock.n_warm
        self.setpoint = np.empty(n)
        self.u = np.empty(n)
        self.rsf = np.empty(n)
        self.last: LoopOutput | None = None

    def sample(self, k: int, flow_meas: float | None, rsf: float,
               commands: Sequence[Commands] = ()) -> LoopOutput:
        """Flow sample k: setpoint, the loop block's step; returns its output (write cv_applied).

        ``flow_meas`` None: the flowmeter could not be read. ``commands``: the operator's.
        """
        q_sp = self.record.forecast(self.shift) * self.ratio_sp[k] / 100.0 / rsf
        q_op, scale = self.q_op, self.scale
        ahead = None
        if self.previewing:
            # the required glue flow along the preview horizon, in loop units
            ratio = ratio_schedule(self.changes, self.t[k] + self.leads)
            dry = self.record.forecast(self.leads)
            ahead = (dry * ratio / 100.0 / rsf - q_op) / scale
        pv = Reading(None, False, "not read") if flow_meas is None else \
            Reading((flow_meas - q_op) / scale)
        bad = self.block.bad_outputs
        out = self.block.step(pv, (q_sp - q_op) / scale, commands, preview=ahead)
        if self.block.bad_outputs > bad and bad == 0:
            # A diverged controller: the loop step held the pump at the last good command,
            # as the runtime's bad-output policy does; count it.
            log.warning(
                "%s loop: controller %r returned u = %r at t = %.1f s; holding the pump at "
                "%.2f Hz deviation",
                self.name, self.ctrl.kind, out.cv, (k - self.n_warm) * self.dt, out.cv_applied,
            )
        self.setpoint[k] = q_sp
        self.u[k] = out.cv_applied
        self.rsf[k] = rsf
        self.last = out
        return out


class LineProgram:
    """The line's control program (module docstring) for one scenario.

    Parameters
    ----------
    sc : LineScenario
        The line.
    lead : float
        Preview lead [s].
    clock : LineClock
        The run's time line.
    controllers : callable, optional
        ``controllers(layer)``: a fresh controller for that layer's loop.
    """

    def __init__(self, sc: LineScenario, lead: float, clock: LineClock,
                 controllers: Callable[[str], Controller] | None = None) -> None:
        self.sc = sc
        self.clock = clock
        self.names = [ly.name for ly in sc.layers]
        self.layers = {
            ly.name: LayerDosing(sc, ly, lead, clock, controllers(ly.name) if controllers
                                 else None)
            for ly in sc.layers
        }
        self.station = StationProgram(sc.station, sc.materials,
                                      {ly.name: ly.case for ly in sc.layers},
                                      {ly.name: ly.glue for ly in sc.layers})
        self._glue = {n: sc.glue_changes(n) for n in self.names}
        self._next_glue = dict.fromkeys(self.names, 0)
        recipe_rsf = {ly.name: ly.glue.resin_solids_fraction(sc.materials) for ly in sc.layers}
        self._recipe_rsf = recipe_rsf
        self.rsf: dict[str, float] = {}
        self._metered = dict.fromkeys(self.names, 0.0)
        self.steps = {n: np.empty(clock.n_ticks, dtype=int) for n in self.names}
        #: called after each flow sample with (flow sample, {layer: loop output})
        self.listeners: list[Callable[[int, dict[str, LoopOutput]], None]] = []

    def start(self, io: LineIO) -> None:
        """Before the first sample: each case's resin solids from the station's books."""
        for n in self.names:
            self.rsf[n] = io.case_resin_solids_fraction(n) or self._recipe_rsf[n]

    def cycle(self, io: LineIO, g: int,
              commands: Mapping[str, Sequence[Commands]] | None = None
              ) -> dict[str, LoopOutput]:
        """Run sample ``g`` of the time line: weighers, both loops, the station at a step's end.

        ``commands``: operator commands per layer for its loop block this period.
        """
        clock = self.clock
        for n, d in self.layers.items():
            b = io.belt(n)
            if b is not None and g >= clock.belt_start[n]:
                d.record.add(b.position, b.load, b.speed)
        k = clock.flow_index(g)
        if not 0 <= k < clock.n_warm + clock.n_shift:
            return {}
        at = clock.tick(k)
        step = self.sc.run.station_step
        if at is not None and at[1] == 0:
            t = at[0] * step
            for n in self.names:
                ch = self._glue[n]
                while self._next_glue[n] < len(ch) and ch[self._next_glue[n]][0] <= t:
                    self.station.set_recipe(n, ch[self._next_glue[n]][1])
                    self._next_glue[n] += 1
                rsf = io.case_resin_solids_fraction(n)
                if rsf is not None:
                    self.rsf[n] = rsf
                self.steps[n][at[0]] = int(self.station.step_of(n))
                self._metered[n] = 0.0
        outs = {}
        for n, d in self.layers.items():
            q_m = io.flowmeter(n)
            out = d.sample(k, q_m, self.rsf[n], (commands or {}).get(n, ()))
            io.pump(n, out.cv_applied)
            d.block.finish(out, True)
            outs[n] = out
            if q_m is not None and math.isfinite(q_m):
                self._metered[n] += q_m * clock.dt
        if at is not None and at[1] == clock.sub - 1:
            t = at[0] * step
            prog = self.station
            try:
                sensors = [io.sensors(c, t, prog.detector_setpoints(c))
                           for c in range(len(self.names))]
                tanks = io.tank_contents
            except LookupError:  # the station's sensors were never read: its commands stay
                log.warning("t = %.0f s: the station's sensors not read; station step skipped",
                            t)
            else:
                case_commands, _ = prog.tick(
                    t, step, sensors, tanks,
                    {n: max(v, 0.0) / step for n, v in self._metered.items()})
                io.station_commands(case_commands)
        for listener in self.listeners:
            listener(k, outs)
        return outs

    def switch_recipe(self, k: int, layer: str, resin_ratio_pct: float | None,
                      glue: GlueRecipe | None) -> float | None:
        """A recipe switched at flow sample k; returns when the new ratio reaches the blender.

        ``glue``: for the batches started from now on. ``resin_ratio_pct``: for the particles
        weighed from now on, so at the blender one transport delay later (the belt's length
        at the encoder's speed now); the preview sees it coming as it sees a planned change.
        """
        if glue is not None:
            self.station.set_recipe(layer, glue)
        if resin_ratio_pct is None:
            return None
        d = self.layers[layer]
        ly = self.sc.layer(layer)
        speed = d.record.speed if d.record.speed > 0 else ly.belt.speed
        t_now = (k - self.clock.n_warm) * self.clock.dt
        t_eff = t_now + ly.belt.transport_distance / speed
        d.changes = sorted([*d.changes, (t_eff, resin_ratio_pct)], key=lambda c: c[0])
        d.ratio_sp[k:] = ratio_schedule(d.changes, d.t[k:] + d.shift)
        return t_eff

    def skip(self, g: int) -> dict[str, LoopOutput]:
        """Sample ``g`` skipped by the scheduler (an overrun): nothing read, nothing written.

        Each loop block records the period (pv None, status overrun, output as it was); the
        weighers miss one reading (the record interpolates over it); a station step due now
        is not run (the station keeps its commands until the next).
        """
        k = self.clock.flow_index(g)
        if not 0 <= k < self.clock.n_warm + self.clock.n_shift:
            return {}
        outs = {}
        for n, d in self.layers.items():
            out = d.block.skip()
            d.setpoint[k] = d.setpoint[k - 1] if k else math.nan
            d.u[k] = out.cv_applied
            d.rsf[k] = self.rsf[n]
            outs[n] = out
        at = self.clock.tick(k)
        if at is not None and at[1] == 0:
            for n in self.names:
                self.steps[n][at[0]] = int(self.station.step_of(n))
        for listener in self.listeners:
            listener(k, outs)
        return outs
