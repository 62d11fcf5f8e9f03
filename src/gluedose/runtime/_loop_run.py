"""One loop of a run: profile, block, link, historian and the per-period cycle (bounded memory).

The shell around the pure core: the scheduler calls :meth:`LoopRun.cycle` once per period —
read (bounded) → :meth:`~gluedose.blocks.LoopBlock.step` → write (bounded) →
:meth:`~gluedose.blocks.LoopBlock.finish` → historian — and :meth:`LoopRun.skip` for a period
it skipped (the row still gets written). Nothing that grows with the run's length is kept: the
summary's measures are fed in chunks to :class:`~gluedose.metrics.RunAccumulator`, the
counters are counters, and the plot is drawn from the historian afterwards.

Scoring: the output scored is the twin's true (noise-free) output when the plant serves it
(tag ``y_true``), as ``simulate`` scores its true output; otherwise the PV (a failed read holds
the last PV), against the scenario's clean reference — or the operator's setpoint once one was
written.
"""

from __future__ import annotations

import gc
import logging
import math
import threading
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from gluedose.blocks import PV_BAD, AlarmConfig, Commands, Event, LoopBlock, LoopOutput
from gluedose.blocks._status import BIT_NAMES
from gluedose.errors import ConfigError
from gluedose.health import PARAMETERS, HealthEstimate, HealthEstimator
from gluedose.metrics import RunAccumulator
from gluedose.runtime._config import RunSettings
from gluedose.runtime._core import Actuator, LoopStep, runtime_controller
from gluedose.runtime._plantio import Link, PlantSample
from gluedose.runtime._scheduler import CycleTiming
from gluedose.simulation import design_context, scenario_signals

log = logging.getLogger(__name__)

CHUNK = 4096  # periods buffered before they are fed to the accumulator
_TICKS_PER_S = 1_000_000


class CommandInbox:
    """Operator commands for the loops, posted from any thread, taken once per period.

    The OPC UA server, the HMI and programs (the step test) ``post``; the cycle ``take``s what
    arrived since the last period, in order.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: dict[str, list[Commands]] = {}

    def post(self, loop: str, cmd: Commands) -> None:
        """Queue ``cmd`` for ``loop``."""
        with self._lock:
            self._pending.setdefault(loop, []).append(cmd)

    def take(self, loop: str) -> list[Commands]:
        """What arrived for ``loop`` since the last call, in order (empty: nothing)."""
        if not self._pending:
            return []
        with self._lock:
            return self._pending.pop(loop, [])


class _Chunk:
    """A fixed buffer of the scored signals, fed to the accumulator when full."""

    def __init__(self, acc: RunAccumulator) -> None:
        self.acc = acc
        self.cols = np.empty((5, CHUNK))
        self.n = 0

    def add(self, t: float, r: float, y: float, u: float, ua: float) -> None:
        c = self.cols
        i = self.n
        c[0, i], c[1, i], c[2, i], c[3, i], c[4, i] = t, r, y, u, ua
        self.n = i + 1
        if self.n == CHUNK:
            self.flush()

    def flush(self) -> None:
        if self.n:
            c = self.cols[:, : self.n]
            self.acc.feed(c[0].copy(), c[1].copy(), c[2].copy(), c[3].copy(), c[4].copy())
            self.n = 0


class LoopRun:
    """One loop of a run (module docstring).

    Parameters
    ----------
    settings : RunSettings
        The validated run.
    link : Link
        The plant link (started before the first cycle).
    historian : object
        Where each period goes (``period(...)``, ``event(...)``, ``run``).
    inbox : CommandInbox
        Operator commands.
    """

    def __init__(self, settings: RunSettings, link: Link, historian: Any,
                 inbox: CommandInbox) -> None:
        s = settings
        sc = s.scenario
        self.settings = s
        self.name = s.loop.name
        self.link = link
        self.historian = historian
        self.inbox = inbox
        self.params: dict[str, Any] = dict(s.params)
        self.controller = runtime_controller(sc, s.kind, self.params, s.period)
        self.actuator = Actuator.from_scenario(sc, s.period)
        self.block = LoopBlock(s.loop, LoopStep(self.controller, self.actuator, 0.0))
        self.block.add_alarm(AlarmConfig(id="link", priority="high", message="link lost",
                                         off_delay=s.loop.alarm_off_delay))
        self.block.add_alarm(AlarmConfig(id="watchdog", priority="high",
                                         message="the plant's watchdog tripped: pump at its "
                                         "safe value"))
        self.block.add_alarm(AlarmConfig(id="historian", priority="medium",
                                         message="historian: rows not stored",
                                         off_delay=s.loop.alarm_off_delay))
        self.block.add_alarm(AlarmConfig(id="historian_server", priority="low",
                                         message="historian: server away, rows spooled locally",
                                         off_delay=s.loop.alarm_off_delay))
        self._overflowed = 0
        self.health: HealthEstimator | None = None
        self._health_next = 0.0
        if s.health.enabled:
            self.health = HealthEstimator(sc.design_model, s.period, s.health)
            for p in PARAMETERS:
                self.block.add_alarm(AlarmConfig(
                    id=f"health:{p}", priority="medium", message=self.health.message(p),
                    on_delay=s.health.on_delay, off_delay=s.health.off_delay))
        sig = scenario_signals(sc)
        self._r = sig.r.tolist()
        self._r_clean = sig.r_clean.tolist()
        self._n = len(self._r)
        self._p_ticks = round(s.period * _TICKS_PER_S)
        self._dt_ticks = round(sc.run.dt * _TICKS_PER_S)
        self.acc = RunAccumulator(s.period, sc.actuator.u_min, sc.actuator.u_max,
                                  dead_time=sc.simulated_model.dead_time)
        self._chunk = _Chunk(self.acc)
        self.mode_changes = 0
        self.status_samples = dict.fromkeys(BIT_NAMES.values(), 0)
        self.rows = 0
        self.last: LoopOutput | None = None
        self._y_last = 0.0
        self._watchdog: bool | None = None
        self._operator_sp = False
        self.y_true_served = False
        #: called after each period's row with (loop, output): the OPC UA server and the HMI
        self.listeners: list[Callable[[LoopRun, LoopOutput], None]] = []
        self.services: Any = None  # the run's OPC UA server and HMI (set by the runner)

    # -- start ------------------------------------------------------------------------------
    async def warm_up(self) -> None:
        """Compile and touch the hot path before the first deadline (no state is kept).

        The first update of a kind loads its compiled kernel and the first request of a client
        allocates its buffers: done in the first period, that costs an overrun (and, over
        OPC UA, made the first write of a run fail). The plant is read and sent the safe value
        it rests at.
        """
        self.controller.update(0.0, 0.0)
        self.controller.track(0.0)
        self.controller.reset()
        self.actuator.limit(0.0, 0.0)
        # everything allocated so far (numba, scipy, asyncua) out of the collector's reach:
        # a full pass over it would stall a cycle by tens of ms
        gc.collect()
        gc.freeze()

    async def touch_plant(self) -> None:
        """Read and write the plant once (its first requests allocate), right before k = 0.

        The write is the safe value the pump rests at; a twin's clock starts at its first
        command, so this runs last before the first cycle.
        """
        if self.settings.clock == "realtime":
            await self.link.read()
            await self.link.write(self.block.loop_step.u_applied)

    def profile_index(self, k: int) -> int:
        """Scenario sample of period k (the scenario repeats when a run outlasts it)."""
        return ((k * self._p_ticks) // self._dt_ticks) % self._n

    # -- one period -------------------------------------------------------------------------
    async def cycle(self, tm: CycleTiming) -> None:
        """One period: read → block → write → historian (each call bounded)."""
        link, block = self.link, self.block
        reading, sample = await link.read()
        commands = self.inbox.take(self.name)
        for cmd in commands:
            if cmd.tuning:
                self._retune(cmd)
        j = self.profile_index(block.k)
        out = block.step(reading, self._r[j], commands, overrun=tm.overrun)
        ok = await link.write(out.cv_applied)
        self._conditions(sample, out.events)
        out = block.finish(out, ok)
        events = out.events
        events.extend(link.drain_events())
        if self.health is not None:
            self._health(out, ok, events)
        if any(c.setpoint is not None for c in commands):
            self._operator_sp = True
        self._record(out, sample, j, tm.late * 1e3, events)

    async def skip(self, k: int) -> None:
        """A period the scheduler skipped: its row (pv NULL, status overrun)."""
        out = self.block.skip()
        self._record(out, None, self.profile_index(out.k), None, [])

    def _conditions(self, sample: PlantSample | None, events: list[Event]) -> None:
        link, block = self.link, self.block
        block.set_condition("link", not link.connected, link.loss or None)
        if sample is not None and sample.watchdog is not None and \
                sample.watchdog != self._watchdog:
            if sample.watchdog:
                events.append(Event("watchdog", "the plant's watchdog tripped: pump at its "
                                    "safe value"))
            elif self._watchdog is not None:
                events.append(Event("watchdog", "the plant's watchdog cleared"))
            self._watchdog = sample.watchdog
        block.set_condition("watchdog", bool(self._watchdog))
        self._historian_conditions()

    def _historian_conditions(self) -> None:
        """Alarms of the historian: rows refused or dropped; the server away (spooling)."""
        health = getattr(self.historian, "health", None)
        if health is None:
            return
        h = health()
        dropped = h.overflowed - self._overflowed
        self._overflowed = h.overflowed
        failing = h.failing or dropped > 0
        text = None
        if failing:
            text = (f"historian: {dropped} rows dropped (buffer full)" if dropped > 0 else
                    f"historian: rows not stored: {h.last_error or 'the store refuses them'}")
        self.block.set_condition("historian", failing, text)
        self.block.set_condition("historian_server", bool(h.server_error),
                                 f"historian: server away ({h.server_error}), rows spooled "
                                 "locally" if h.server_error else None)

    def _health(self, out: LoopOutput, wrote: bool, events: list[Event]) -> None:
        """Feed the health estimator this period's applied u and measured y; its alarms.

        A failed write or a PV the block refused is a gap for the estimator; the alarm
        conditions take effect in the block's next period (on-delay ``[health].on_delay``).
        A ``health`` event carries the estimate every ``[health].report`` seconds.
        """
        h = self.health
        assert h is not None  # the caller checks
        y = out.pv_raw if out.pv is not None and not out.status & PV_BAD else None
        est = h.update(out.cv_applied if wrote else math.nan, y)
        if est is None:
            return
        for p in PARAMETERS:
            active = h.conditions[p]
            self.block.set_condition(f"health:{p}", active, h.message(p) if active else None)
        if est.t >= self._health_next:
            events.append(Event("health", est.text))
            self._health_next = est.t + self.settings.health.report

    @property
    def health_estimate(self) -> HealthEstimate | None:
        """The health estimator's latest estimate (None: off, or none yet)."""
        return self.health.estimate if self.health is not None else None

    def _record(self, out: LoopOutput, sample: PlantSample | None, j: int,
                late_ms: float | None, events: Iterable[Event]) -> None:
        s = self.settings
        ev = list(events)
        t = out.k * s.period
        self.historian.period(self.name, out.k, t, out.sp, out.pv, out.pv_raw, out.cv,
                              out.cv_applied, out.mode, out.status, late_ms,
                              [(e.kind, e.text) for e in ev])
        self.rows += 1
        self.last = out
        self.mode_changes += sum(1 for e in ev if e.kind == "mode")
        for bit, name in BIT_NAMES.items():
            if out.status & bit:
                self.status_samples[name] += 1
        if sample is not None and sample.y_true is not None and math.isfinite(sample.y_true):
            y = sample.y_true
            self.y_true_served = True
        elif out.pv is not None:
            y = out.pv
        else:
            y = self._y_last
        self._y_last = y
        r = out.sp if self._operator_sp else self._r_clean[j]
        u = out.cv if math.isfinite(out.cv) else out.cv_applied
        self._chunk.add(t, r, y, u, out.cv_applied)
        for listener in self.listeners:
            listener(self, out)

    # -- a tuning change --------------------------------------------------------------------
    def _retune(self, cmd: Commands) -> None:
        """Design the controller with the changed parameters and stage it (bumpless)."""
        s = self.settings
        params = {**self.params, **dict(cmd.tuning or {})}
        what = ", ".join(f"{k} {v!r}" for k, v in (cmd.tuning or {}).items())
        try:
            ctrl = runtime_controller(s.scenario, s.kind, params, s.period)
        except ConfigError as exc:
            self.historian.event(self.name, self.block.t, "write",
                                 f"tuning {what} by {cmd.source} refused: {exc}")
            return
        self.params = params
        self.controller = ctrl
        fade = design_context(s.scenario, s.period).bumpless_time
        samples = max(1, min(round(fade / s.period), round(60.0 / s.period)))
        self.block.stage(LoopStep(ctrl, self.actuator, self.block.loop_step.u_applied),
                         samples, f"tuning {what} by {cmd.source}")
        self.historian.event(self.name, self.block.t, "write",
                             f"tuning {what} by {cmd.source}: the new controller tracks the "
                             f"loop for {samples * s.period:g} s, then takes over")

    # -- the end ----------------------------------------------------------------------------
    def measures(self) -> Any:
        """The run measures of every period so far (:class:`~gluedose.metrics.RunMeasures`)."""
        self._chunk.flush()
        return self.acc.result()

    def view_fields(self) -> dict[str, Any]:
        """The loop now, for the HMI and the OPC UA server (a copy, safe across threads)."""
        out = self.last
        b = self.block
        sc = self.settings.scenario
        return {
            "name": self.name, "k": out.k if out else -1,
            "t": out.k * self.settings.period if out else 0.0,
            "sp": out.sp if out else math.nan, "pv": out.pv if out else None,
            "pv_raw": out.pv_raw if out else None, "cv": out.cv if out else math.nan,
            "cv_applied": out.cv_applied if out else b.loop_step.u_applied,
            "mode": b.mode, "status": out.status if out else 0, "latched": b.latched,
            "manual_value": b.manual_value, "kind": self.controller.kind,
            "limits": {"sp_min": b.config.sp_min, "sp_max": b.config.sp_max,
                       "u_min": sc.actuator.u_min, "u_max": sc.actuator.u_max},
            "tuning": {k: float(v) for k, v in dict(getattr(self.controller, "parameters",
                                                              {})).items()
                       if isinstance(v, int | float) and not isinstance(v, bool)},
        }
