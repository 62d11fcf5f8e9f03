"""``gluedose run``: one loop against a plant, at a fixed period, until the end or a signal.

The shells around the pure core: the plant (the embedded twin in a child process of its own
and reached over OPC UA like a PLC, a PLC over any protocol of
:mod:`~gluedose.runtime._adapters`, or the twin in-process for ``--clock lockstep``), the link
(:class:`~gluedose.runtime._plantio.Link`), the historian, the scheduler, and
:class:`~gluedose.runtime._loop_run.LoopRun`'s cycle — the loop block and loop step inside are
the simulations' own (this is what makes a lockstep run equal ``gluedose simulate``).

Start: the plant must answer within ``--connect-timeout`` (default 10 s; the wait is shown) or
the run exits with status 2 and one line naming the address. The hot path is warmed up (one
read and one write of the safe value the plant rests at), the control thread raises its
priority (:mod:`~gluedose.runtime._priority`, said at start and in the summary), then the
first cycle runs. Stop (end of ``--duration``, SIGINT, SIGTERM, an error): the safe output is
written, retried for up to :data:`SAFE_RETRY_S` and confirmed by the readback where the plant
serves one, and the result is logged; the historian is closed; DIR/summary.json and DIR/plot.png
are written (DIR/twin.json by the twin).

Scoring (summary.json ``metrics``): :func:`gluedose.metrics.metrics_record` of the run's
measures (streamed, :mod:`~gluedose.runtime._loop_run`) — in lockstep against the same clean
servo run ``simulate`` makes, so a lockstep run and ``simulate`` give the same record (verdict,
itae, overshoot, settling); in realtime a real plant has no servo run, so the verdict is judged
on the run itself and overshoot and settling time are null.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gluedose._io import prepare_out_dir, write_json
from gluedose.errors import ConfigError
from gluedose.metrics import metrics_record
from gluedose.runtime._adapters import ADAPTERS, parse_plant
from gluedose.runtime._config import RunSettings
from gluedose.runtime._historian import Historian
from gluedose.runtime._io_twin import DirectTwinIO
from gluedose.runtime._loop_run import CommandInbox, LoopRun
from gluedose.runtime._plantio import Link, PlantIO
from gluedose.runtime._priority import normal_priority, raise_priority
from gluedose.runtime._run_plot import plot_run
from gluedose.runtime._scheduler import FixedRateScheduler, LockstepClock, RealtimeClock
from gluedose.runtime._services import Services
from gluedose.runtime._signals import run_until_signal
from gluedose.runtime._twin import Twin
from gluedose.runtime._twin_process import STARTUP_S, TwinProcess

log = logging.getLogger(__name__)

__all__ = ["CommandInbox", "LoopRun", "run", "run_async"]

SAFE_RETRY_S = 1.0  # [s] the safe output is retried this long at stop
#: [s] each attempt of the safe output at stop gets at least this long (the period's own bound,
#: 0.6 × a fast twin's wall period, is far shorter than a busy machine's reply)
SAFE_ATTEMPT_S = 0.2
METRIC_FIELDS = ("iae", "ise", "itae", "tv_u", "saturation_fraction", "late_error", "verdict")


def _say(text: str) -> None:
    """A line for the person at the terminal (stderr; the summary line goes to stdout)."""
    print(f"gluedose run: {text}", file=sys.stderr, flush=True)


def _plant_io(s: RunSettings, twin_url: str | None) -> PlantIO:
    if twin_url is not None:
        a = ADAPTERS["opc.tcp"]
        return a.make(twin_url, "127.0.0.1", 0, s.tags[a.table], s.io_timeout)
    scheme, host, port = parse_plant(s.plant)
    a = ADAPTERS[scheme]
    return a.make(s.plant, host, port, s.tags[a.table], s.io_timeout)


#: The longest clean servo run a lockstep summary simulates [plant s]: its whole-run arrays are
#: the one thing of a run that grows with its length, so a longer run's servo record (overshoot,
#: settling time, the verdict's servo check) is that of its first hour — equal to simulate's for
#: runs up to an hour; the profile repeats after that. The summary's ``figures.servo`` says so.
SERVO_RECORD_S = 3600.0


def _servo_samples(n: int, period: float) -> int:
    """Samples of the lockstep summary's servo run for a run of ``n`` samples."""
    return min(n, max(2, round(SERVO_RECORD_S / period)))


def _metrics(loop: LoopRun, s: RunSettings) -> tuple[dict[str, Any], bool]:
    """The summary's metrics record and whether its level measures are exact."""
    m = loop.measures()
    servo = None
    if s.clock == "lockstep" and m.n >= 2:
        from gluedose.simulation import simulate

        n_servo = _servo_samples(m.n, s.period)
        sc = s.scenario.override("run.duration", n_servo * s.period)  # the run's own length
        if s.period != s.scenario.run.dt:
            sc = sc.override("run.dt", s.period)
        servo = simulate(sc, s.kind, loop.params, servo=True)
    rec = metrics_record(m, diverged_at=None, servo=servo, iae_bound=m.iae_lower_bound,
                         parameters=loop.controller.parameters)
    if s.clock != "lockstep":
        rec = {k: rec[k] for k in METRIC_FIELDS}
    return rec, m.exact


def summarise(loop: LoopRun, scheduler: FixedRateScheduler, s: RunSettings, *, wall_s: float,
              cpu_s: float, priority: str) -> dict[str, Any]:
    """The summary.json record (contract fields first, then the run's facts)."""
    metrics, exact = _metrics(loop, s)
    lat = scheduler.stats.lateness

    def ms(v: float | None) -> float | None:
        return None if v is None else v * 1e3
    return {
        "samples": loop.rows,
        "overruns": scheduler.stats.overruns,
        "lateness_ms": {"p50": ms(lat.quantile(0.5)), "p99": ms(lat.quantile(0.99)),
                        "max": ms(lat.max if lat.count else None)},
        "reconnects": loop.link.reconnects,
        "status_samples": dict(loop.status_samples),
        "mode_changes": loop.mode_changes,
        "metrics": metrics,
        "figures": {
            "lateness_ms": f"p50 and p99 estimated within {100 * lat.accuracy:g} % "
                           "(a quantile sketch); max exact",
            "metrics": "exact" if exact else "level measures (late_error, verdict) estimated: "
                       "a level's staircase was thinned",
            "servo": None if s.clock != "lockstep" else
            "the whole run's clean servo run" if _servo_samples(loop.rows, s.period) >= loop.rows
            else f"the first {SERVO_RECORD_S:g} s of the clean servo run (bounded memory)",
        },
        "skipped_periods": scheduler.stats.skipped,
        "late_samples": loop.block.late_samples,
        "failed_reads": loop.link.failed_reads,
        "failed_writes": loop.link.failed_writes,
        "priority": priority,
        "run": loop.historian.run,
        "loop": loop.name,
        "scenario": s.scenario.name,
        "controller": loop.controller.kind,
        "plant": s.plant,
        "clock": s.clock,
        "period": s.period,
        "speed": s.speed,
        "io_timeout_ms": s.io_timeout * 1e3,
        "scored_output": "y_true (the twin's true output)" if loop.y_true_served else "pv",
        "wall_s": wall_s,
        "cpu_s": cpu_s,
        "cpu_percent": 100.0 * cpu_s / wall_s if wall_s > 0 else None,
        "historian_backlog_max": loop.historian.backlog_max,
        "bad_controller_outputs": loop.block.bad_outputs,
    }


class _Plant:
    """The plant of a run and how to reach it (the twin process, the in-process twin, a PLC)."""

    def __init__(self, s: RunSettings, no_disturbance: bool) -> None:
        self.twin: Twin | None = None
        self.process: TwinProcess | None = None
        if s.plant == "twin" and s.clock == "lockstep":
            sc = s.scenario.override("disturbance", {}) if no_disturbance else s.scenario
            self.twin = Twin(sc, s.faults, lockstep=True, u_safe=s.loop.u_safe)
            self.io: PlantIO = DirectTwinIO(self.twin)
        elif s.plant == "twin":
            self.process = TwinProcess(s, no_disturbance=no_disturbance)
            self.io = _plant_io(s, self.process.url)
        else:
            self.io = _plant_io(s, None)
        self.where = self.process.url if self.process is not None else s.plant

    def start(self) -> None:
        if self.process is not None:
            self.process.start()

    def stop(self) -> None:
        if self.process is not None:
            self.process.stop()


async def _connect(link: Link, plant: _Plant, s: RunSettings, stop: asyncio.Event,
                   announce: bool) -> bool:
    """The plant must answer within ``--connect-timeout``; False if stopped meanwhile."""
    if plant.process is not None:  # our own child first: it may take a while on a busy machine
        aloop = asyncio.get_running_loop()
        end, told = aloop.time() + STARTUP_S, aloop.time()
        while not plant.process.ready():
            if stop.is_set():
                return False
            if aloop.time() > end:
                raise ConfigError(f"the embedded twin did not start within {STARTUP_S:g} s")
            if announce and aloop.time() - told >= 2.0:
                _say("starting the embedded twin (a PLC of its own, in its own process)")
                told = aloop.time()
            await asyncio.sleep(0.05)

    def waiting(left: float, error: str) -> None:
        if plant.process is not None:
            plant.process.check()
        if announce:
            _say(f"waiting for the plant at {plant.where} ({left:.0f} s left)")

    start = asyncio.ensure_future(link.start(s.connect_timeout if s.clock == "realtime"
                                             else 1.0, waiting))
    stopped = asyncio.ensure_future(stop.wait())
    done, _ = await asyncio.wait({start, stopped}, return_when=asyncio.FIRST_COMPLETED)
    stopped.cancel()
    if start in done:
        start.result()  # a ConfigError (no answer) propagates
        return True
    start.cancel()
    with contextlib.suppress(asyncio.CancelledError, Exception):
        await start
    return False


async def run_async(s: RunSettings, stop: asyncio.Event, inbox: CommandInbox | None = None,
                    on_ready: Callable[[LoopRun], None] | None = None, *,
                    no_disturbance: bool = False, announce: bool = False,
                    station: Any = None) -> dict[str, Any]:
    """Run the loop of ``s`` until its periods ran or ``stop`` is set; return the summary.

    ``announce``: say on stderr what the run is doing while it starts (the CLI). ``station``:
    a mixing station's view (``station_view()``) for the HMI's mimic.
    """
    out = prepare_out_dir(s.out)
    inbox = inbox or CommandInbox()
    plant = _Plant(s, no_disturbance)
    plant.start()  # the twin's process starts while the controller is designed
    try:
        return await _run_started(s, stop, inbox, on_ready, plant, out, announce, station)
    finally:
        plant.stop()


async def _run_started(s: RunSettings, stop: asyncio.Event, inbox: CommandInbox,
                       on_ready: Callable[[LoopRun], None] | None, plant: _Plant, out: Path,
                       announce: bool, station: Any) -> dict[str, Any]:
    link = Link(plant.io, timeout=s.io_timeout if s.clock == "realtime" else None,
                connect_timeout=s.io.connect_timeout, backoff_min=s.io.backoff_min,
                backoff_max=s.io.backoff_max, drop_after=s.io.drop_after)
    if announce:
        _say(f"designing {s.kind} for a period of {s.period:g} s")
    loop = LoopRun(s, link, None, inbox)
    clock = LockstepClock(plant.twin.advance_to) if plant.twin is not None else RealtimeClock()
    scheduler = FixedRateScheduler(s.period if s.clock == "lockstep" else s.period / s.speed,
                                   clock)
    priority = "normal (lockstep: no timing to keep)"
    safe = {"done": False}

    async def write_safe(why: str) -> None:
        """The pump to its safe value, retried and confirmed (module docstring), logged."""
        if safe["done"]:
            return
        safe["done"] = True
        u = s.loop.u_safe
        aloop = asyncio.get_running_loop()
        end = aloop.time() + SAFE_RETRY_S
        attempts, wrote, confirmed = 0, False, None
        tol = s.loop.readback_tolerance
        while True:
            attempts += 1
            bound = max(s.io_timeout, min(SAFE_ATTEMPT_S, max(end - aloop.time(), 0.01)))
            wrote = await link.write(u, timeout=bound)
            if wrote:
                _, sample = await link.read(timeout=bound)
                rb = None if sample is None else sample.readback
                confirmed = None if rb is None else abs(rb - u) <= max(tol, 1e-9)
                if confirmed is not False:
                    break
            if aloop.time() >= end:
                break
            await asyncio.sleep(0.05)
        state = ("written" + ("" if confirmed is None else ", confirmed by the readback")
                 if wrote and confirmed is not False else
                 "written but NOT confirmed by the readback" if wrote else
                 "NOT written (plant unreachable)")
        text = (f"{loop.block.mode} -> inactive ({why}): safe output {u:g} {state} after "
                f"{attempts} attempt{'s' if attempts > 1 else ''}")
        (log.info if wrote else log.error)(text)
        loop.historian.event(loop.name, loop.block.t, "mode", text)

    summary: dict[str, Any] | None = None
    services: Services | None = None
    try:
        if announce and s.plant != "twin":
            _say(f"connecting to {s.plant}")
        if not await _connect(link, plant, s, stop, announce):
            summary = {"samples": 0, "stopped": "before the plant answered", "wrote": []}
            return summary
        historian = loop.historian = Historian(s.history_url, s.historian,
                                               block_when_full=s.clock == "lockstep")
        services = loop.services = Services(s, [loop], inbox, historian, s.history_file,
                                            station)
        for what in services.start():
            if announce:
                _say(f"serving the {what}")
        loop.listeners.append(services.period)
        historian.event(loop.name, 0.0, "mode",
                        f"start: {loop.controller.kind} on {link.io.description}, period "
                        f"{s.period:g} s, clock {s.clock}, mode {s.loop.initial_mode}")
        await loop.warm_up()
        if on_ready is not None:
            on_ready(loop)
        if s.clock == "realtime":
            priority = raise_priority(s.priority)
        await loop.touch_plant()
        if announce:
            what = "until Ctrl-C" if s.cycles is None else f"{s.cycles * s.period:g} s"
            if s.speed != 1.0 and s.plant != "twin":
                _say(f"speed {s.speed:g}: the plant must be a gluedose twin run with --speed "
                     f"{s.speed:g}")
            _say(f"running {s.kind} on {link.io.description} ({s.scenario.name}), period "
                 f"{s.period:g} s, priority {priority}, {what}: Ctrl-C to stop")
        wall0, cpu0 = time.monotonic(), time.process_time()
        try:
            await scheduler.run(loop.cycle, skip=loop.skip, cycles=s.cycles, stop=stop)
        except BaseException:
            await write_safe("error")  # a crash of the loop still leaves the pump safe
            raise
        finally:
            normal_priority()
        wall_s, cpu_s = time.monotonic() - wall0, time.process_time() - cpu0
        await write_safe("stop")
        summary = summarise(loop, scheduler, s, wall_s=wall_s, cpu_s=cpu_s, priority=priority)
    finally:
        if services is not None:
            services.stop()
        await link.stop()
        if loop.historian is not None:
            loop.historian.close()
        plant.stop()  # before _finish: the twin writes twin.json when it stops
        if summary is not None and loop.historian is not None:
            _finish(summary, s, out, loop, plant)
    return summary


def _finish(summary: dict[str, Any], s: RunSettings, out: Path, loop: LoopRun,
            plant: _Plant) -> None:
    """Write what the run leaves (summary, twin.json of the in-process twin, plot)."""
    wrote = [s.history_file] if s.history_is_sqlite else []
    summary["history"] = str(s.history_file) if s.history_is_sqlite else s.history_url
    if plant.twin is not None:
        write_json(out / "twin.json", plant.twin.report())
    if (out / "twin.json").exists() and s.plant == "twin":
        wrote.append(out / "twin.json")
    a = s.scenario.actuator
    title = f"gluedose run: {s.scenario.name}, {loop.controller.kind} ({s.clock})"
    if loop.rows >= 2 and s.history_is_sqlite and \
            plot_run(s.history_file, loop.historian.run, loop.name, loop.rows, title,
                     out / "plot.png", (a.u_min, a.u_max)):
        wrote.append(out / "plot.png")
    wrote.insert(1, out / "summary.json")
    summary["wrote"] = [str(p) for p in wrote]
    write_json(out / "summary.json", summary)


def run(s: RunSettings, *, announce: bool = False) -> dict[str, Any]:
    """Run until the end or SIGINT/SIGTERM (then: safe output, historian closed, summary)."""
    return run_until_signal(lambda stop: run_async(s, stop, announce=announce))
