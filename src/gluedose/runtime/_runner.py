"""``gluedose run``: one loop against a plant, at a fixed period, until the end or a signal.

The shells around the pure core (shared/STYLE.md B.8): the scheduler calls :meth:`LoopRun.cycle`
once per period — read (bounded) → :meth:`LoopBlock.step` → write (bounded) →
:meth:`LoopBlock.finish` → historian — and nothing else touches the loop. The clock decides
the rest: :class:`RealtimeClock` against a PLC or the twin over OPC UA/Modbus, or
:class:`LockstepClock` against the embedded twin called in-process (the same cycle, block and
loop step: this is what makes a lockstep run equal ``gluedose simulate``).

On stop (end of ``--duration``, SIGINT, SIGTERM): the safe output is written, the historian is
closed, and DIR/summary.json and DIR/plot.png are written (DIR/twin.json too for the embedded
twin).

Scoring (summary.json ``metrics``): the simulate fields that apply, by the same
:func:`gluedose.metrics.compute_metrics`, against the scenario's clean reference. The output
scored is the twin's true (noise-free) output when the plant serves it (the embedded twin and
``gluedose twin`` do, tag ``y_true``), as ``simulate`` scores its true output; otherwise the PV
(a failed read holds the last PV). No clean servo run exists for a real plant, so ``verdict`` is
judged on the run itself (``simulate`` judges settling on its servo run).
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import math
import signal
import threading
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gluedose._io import prepare_out_dir, write_json
from gluedose.blocks._loop import Commands, Event, LoopBlock
from gluedose.blocks._status import BIT_NAMES
from gluedose.runtime._config import IO_BUDGET, RunSettings, parse_plant
from gluedose.runtime._core import Actuator, LoopStep, runtime_controller
from gluedose.runtime._historian import Historian
from gluedose.runtime._plantio import DirectTwinIO, Link, ModbusIO, OpcuaIO, PlantIO
from gluedose.runtime._scheduler import (
    CycleTiming,
    FixedRateScheduler,
    LockstepClock,
    RealtimeClock,
)
from gluedose.runtime._twin import Twin
from gluedose.runtime._twin_server import EmbeddedTwin, TwinServer, free_port
from gluedose.simulation import SimulationResult, scenario_signals

log = logging.getLogger(__name__)

METRIC_FIELDS = ("iae", "ise", "tv_u", "saturation_fraction", "late_error", "verdict")
_TICKS_PER_S = 1_000_000


class CommandInbox:
    """Operator commands for the loops, posted from any thread, taken once per period.

    The hook for the runtime's OPC UA server and the HMI (later issues): they ``post``; the
    cycle ``take``s what arrived since the last period (the latest value of each field wins,
    acknowledgements accumulate).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: dict[str, Commands] = {}

    def post(self, loop: str, cmd: Commands) -> None:
        """Queue ``cmd`` for ``loop``."""
        with self._lock:
            old = self._pending.get(loop)
            if old is not None:
                cmd = Commands(
                    mode=cmd.mode if cmd.mode is not None else old.mode,
                    manual_value=cmd.manual_value if cmd.manual_value is not None
                    else old.manual_value,
                    setpoint=cmd.setpoint if cmd.setpoint is not None else old.setpoint,
                    ack=cmd.ack or old.ack, source=cmd.source)
            self._pending[loop] = cmd

    def take(self, loop: str) -> Commands | None:
        """What arrived for ``loop`` since the last call (None: nothing)."""
        if not self._pending:
            return None
        with self._lock:
            return self._pending.pop(loop, None)


@dataclass(slots=True)
class RunLog:
    """The per-period values the summary and the plot need (kept in memory as doubles)."""

    sp: array[float] = field(default_factory=lambda: array("d"))
    r_clean: array[float] = field(default_factory=lambda: array("d"))
    y: array[float] = field(default_factory=lambda: array("d"))
    cv: array[float] = field(default_factory=lambda: array("d"))
    cv_applied: array[float] = field(default_factory=lambda: array("d"))
    d: array[float] = field(default_factory=lambda: array("d"))
    status: array[int] = field(default_factory=lambda: array("q"))
    late: array[float] = field(default_factory=lambda: array("d"))


class LoopRun:
    """One loop of a run: profile, block, link, historian and the per-period cycle.

    Parameters
    ----------
    settings : RunSettings
        The validated run.
    link : Link
        The plant link (already started).
    historian : Historian
        Where each period goes.
    inbox : CommandInbox
        Operator commands.
    """

    def __init__(self, settings: RunSettings, link: Link, historian: Historian,
                 inbox: CommandInbox) -> None:
        s = settings
        sc = s.scenario
        self.settings = s
        self.name = s.loop.name
        self.link = link
        self.historian = historian
        self.inbox = inbox
        self.controller = runtime_controller(sc, s.kind, s.params, s.period)
        self.actuator = Actuator.from_scenario(sc, s.period)
        self.block = LoopBlock(s.loop, LoopStep(self.controller, self.actuator, 0.0))
        sig = scenario_signals(sc)
        self._r = sig.r.tolist()
        self._r_clean = sig.r_clean.tolist()
        self._d = sig.d.tolist()
        self._n = len(self._r)
        self._p_ticks = round(s.period * _TICKS_PER_S)
        self._dt_ticks = round(sc.run.dt * _TICKS_PER_S)
        self.log = RunLog()
        self.mode_changes = 0
        wall_period = s.period / s.speed
        self._budget = None if s.clock == "lockstep" else IO_BUDGET * wall_period
        self._io_timeout = s.io_timeout
        self._now = time.monotonic  # the realtime clock's time base
        self._y_last = 0.0
        self._watchdog: bool | None = None
        self._operator_sp = False

    async def warm_up(self) -> None:
        """Compile and touch the hot path before the first deadline (no state is kept).

        The first update of a kind loads its compiled kernel and the first request of a client
        allocates its buffers: done in the first period, that costs an overrun.
        """
        self.controller.update(0.0, 0.0)
        self.controller.track(0.0)
        self.controller.reset()
        self.actuator.limit(0.0, 0.0)
        if self.settings.clock == "realtime":
            await self.link.read()  # the value is discarded; the plant is only read
        # everything allocated so far (numba, scipy, asyncua) out of the collector's reach:
        # a full pass over it would stall a cycle by tens of ms
        gc.collect()
        gc.freeze()

    def profile_index(self, k: int) -> int:
        """Scenario sample of period k (the scenario repeats when a run outlasts it)."""
        return ((k * self._p_ticks) // self._dt_ticks) % self._n

    async def cycle(self, tm: CycleTiming) -> None:
        """One period: read → block → write → historian (never blocks: the I/O is bounded)."""
        link, block = self.link, self.block
        budget = self._budget
        if budget is None:  # lockstep: the in-process twin never waits
            reading, sample = await link.read()
        else:  # each call bounded by its timeout and both by the cycle's I/O budget
            reading, sample = await link.read(min(self._io_timeout, tm.start + budget
                                                  - self._now()))
        cmd = self.inbox.take(self.name)
        j = self.profile_index(tm.k)
        out = block.step(reading, self._r[j], cmd if cmd is not None else Commands(),
                         overrun=tm.overrun)
        if budget is None:
            ok = await link.write(out.cv_applied)
        else:
            ok = await link.write(out.cv_applied, max(0.1 * self._io_timeout, min(
                self._io_timeout, tm.start + budget - self._now())))
        out = block.finish(out, ok)
        events: list[Event] = out.events
        events.extend(link.drain_events())
        if sample is not None and sample.watchdog is not None and \
                sample.watchdog != self._watchdog:
            if sample.watchdog:
                events.append(Event("watchdog", "the plant's watchdog tripped: pump at its safe "
                                    "value"))
            elif self._watchdog is not None:
                events.append(Event("watchdog", "the plant's watchdog cleared"))
            self._watchdog = sample.watchdog
        if cmd is not None and cmd.setpoint is not None:
            self._operator_sp = True
        late_ms = tm.late * 1e3
        t = tm.k * self.settings.period
        self.historian.period(self.name, tm.k, t, out.sp, out.pv, out.pv_raw, out.cv,
                              out.cv_applied, out.mode, out.status, late_ms,
                              [(e.kind, e.text) for e in events])
        self.mode_changes += sum(1 for e in events if e.kind == "mode")
        if sample is not None and sample.y_true is not None and math.isfinite(sample.y_true):
            y = sample.y_true
        elif out.pv is not None:
            y = out.pv
        else:
            y = self._y_last
        self._y_last = y
        lg = self.log
        lg.sp.append(out.sp)
        lg.r_clean.append(out.sp if self._operator_sp else self._r_clean[j])
        lg.y.append(y)
        lg.cv.append(out.cv if math.isfinite(out.cv) else out.cv_applied)
        lg.cv_applied.append(out.cv_applied)
        lg.d.append(self._d[j])
        lg.status.append(out.status)
        lg.late.append(late_ms)

    def result(self) -> SimulationResult:
        """The run as a SimulationResult (for the metrics code and the plot)."""
        s, lg = self.settings, self.log
        n = len(lg.sp)
        sc = s.scenario
        return SimulationResult(
            t=np.arange(n) * s.period, r=np.asarray(lg.sp), r_clean=np.asarray(lg.r_clean),
            y=np.asarray(lg.y), y_meas=np.asarray(lg.y), u=np.asarray(lg.cv),
            u_applied=np.asarray(lg.cv_applied), d=np.asarray(lg.d), kind=self.controller.kind,
            parameters=dict(self.controller.parameters), u_min=sc.actuator.u_min,
            u_max=sc.actuator.u_max, dead_time=sc.simulated_model.dead_time,
            scenario_name=sc.name, dt=s.period, steps_planned=s.cycles or n)


def _percentiles(values: array[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "max": None}
    v = np.asarray(values)
    return {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)),
            "max": float(np.max(v))}


def summarise(loop: LoopRun, scheduler: FixedRateScheduler, *, wall_s: float, cpu_s: float,
              y_source: str) -> dict[str, Any]:
    """The summary.json record of DESIGN.md §6 (plus run facts)."""
    from gluedose.metrics import compute_metrics

    lg = loop.log
    status = np.asarray(lg.status, dtype=np.int64)
    metrics: dict[str, Any] = dict.fromkeys(METRIC_FIELDS)
    if len(lg.sp) >= 2:
        m = compute_metrics(loop.result())
        metrics = {k: m[k] for k in METRIC_FIELDS}
    s = loop.settings
    return {
        "samples": len(lg.sp),
        "overruns": scheduler.stats.overruns,
        "lateness_ms": _percentiles(lg.late),
        "reconnects": loop.link.reconnects,
        "status_samples": {name: int(np.count_nonzero(status & bit))
                           for bit, name in BIT_NAMES.items()},
        "mode_changes": loop.mode_changes,
        "metrics": metrics,
        "run": loop.historian.run,
        "loop": loop.name,
        "scenario": s.scenario.name,
        "controller": loop.controller.kind,
        "plant": s.plant,
        "clock": s.clock,
        "period": s.period,
        "speed": s.speed,
        "io_timeout_ms": s.io_timeout * 1e3,
        "scored_output": y_source,
        "wall_s": wall_s,
        "cpu_s": cpu_s,
        "cpu_percent": 100.0 * cpu_s / wall_s if wall_s > 0 else None,
        "historian_backlog_max": loop.historian.backlog_max,
        "bad_controller_outputs": loop.block.bad_outputs,
    }


def _plant_io(s: RunSettings, twin_url: str | None) -> PlantIO:
    timeout = s.io_timeout
    if twin_url is not None:
        return OpcuaIO(twin_url, s.opcua, timeout)
    scheme, host, port = parse_plant(s.plant)
    if scheme == "opc.tcp":
        return OpcuaIO(s.plant, s.opcua, timeout)
    return ModbusIO(host, port, s.modbus, timeout)


async def run_async(s: RunSettings, stop: asyncio.Event,
                    inbox: CommandInbox | None = None,
                    on_ready: Callable[[LoopRun], None] | None = None) -> dict[str, Any]:
    """Run the loop of ``s`` until its cycles ran or ``stop`` is set; return the summary."""
    out = prepare_out_dir(s.out)
    inbox = inbox or CommandInbox()
    twin: Twin | None = None
    embedded: EmbeddedTwin | None = None
    twin_url: str | None = None
    if s.plant == "twin":
        lockstep = s.clock == "lockstep"
        twin = Twin(s.scenario, s.faults, watchdog=s.watchdog, speed=s.speed,
                    lockstep=lockstep, u_safe=s.loop.u_safe)
        if not lockstep:
            port = free_port()
            embedded = EmbeddedTwin(TwinServer(twin, opcua=("127.0.0.1", port)))
            embedded.start()
            twin_url = f"opc.tcp://127.0.0.1:{port}/"
    io: PlantIO = DirectTwinIO(twin) if (twin is not None and twin_url is None) \
        else _plant_io(s, twin_url)
    link = Link(io, timeout=s.io_timeout if s.clock == "realtime" else None,
                connect_timeout=s.io.connect_timeout, backoff_min=s.io.backoff_min,
                backoff_max=s.io.backoff_max, drop_after=s.io.drop_after)
    historian = Historian(out / "history.sqlite")
    loop = LoopRun(s, link, historian, inbox)
    clock = LockstepClock(twin.advance_to) if s.clock == "lockstep" and twin is not None \
        else RealtimeClock()
    scheduler = FixedRateScheduler(s.period if s.clock == "lockstep" else s.period / s.speed,
                                   clock)
    y_source = "pv"
    safe_written = False

    async def write_safe(why: str) -> None:
        """The pump to its safe value (bounded), logged: on every way out of the loop."""
        nonlocal safe_written
        if safe_written:
            return
        safe_written = True
        wrote = await link.write(s.loop.u_safe)  # False at once when the link is down
        historian.event(loop.name, scheduler.stats.cycles * s.period, "mode",
                        f"{loop.block.mode} -> inactive ({why}): safe output {s.loop.u_safe:g} "
                        + ("written" if wrote else "NOT written (plant unreachable)"))

    try:
        connected = await link.start(first_connect_timeout=5.0)
        historian.event(loop.name, 0.0, "mode",
                        f"start: {loop.controller.kind} on {io.description}, period "
                        f"{s.period:g} s, clock {s.clock}, mode {s.loop.initial_mode}"
                        + ("" if connected else " (plant not reachable yet)"))
        if twin is not None or s.opcua.y_true is not None or s.modbus.y_true is not None:
            y_source = "y_true when served, else pv"
        await loop.warm_up()
        if on_ready is not None:
            on_ready(loop)
        wall0, cpu0 = time.monotonic(), time.process_time()
        try:
            await scheduler.run(loop.cycle, cycles=s.cycles, stop=stop)
        except BaseException:
            await write_safe("error")  # a crash of the loop still leaves the pump safe
            raise
        wall_s, cpu_s = time.monotonic() - wall0, time.process_time() - cpu0
        await write_safe("stop")
        summary = summarise(loop, scheduler, wall_s=wall_s, cpu_s=cpu_s, y_source=y_source)
    finally:
        await link.stop()
        historian.close()
        if embedded is not None:
            embedded.stop()
    summary["history"] = str(out / "history.sqlite")
    write_json(out / "summary.json", summary)
    if twin is not None:
        write_json(out / "twin.json", twin.report())
    _plot(loop, out / "plot.png")
    return summary


def _plot(loop: LoopRun, path: Path) -> None:
    from gluedose.report import plot_result, save

    if len(loop.log.sp) < 2:
        return
    res = loop.result()
    save(plot_result(res, f"gluedose run: {res.scenario_name}, {res.kind} "
                          f"({loop.settings.clock})"), path)


def run(s: RunSettings) -> dict[str, Any]:
    """Run until the end or SIGINT/SIGTERM (then: safe output, historian closed, summary)."""

    async def main() -> dict[str, Any]:
        stop = asyncio.Event()
        aloop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                aloop.add_signal_handler(sig, stop.set)
        try:
            return await run_async(s, stop)
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                    aloop.remove_signal_handler(sig)

    return asyncio.run(main())
