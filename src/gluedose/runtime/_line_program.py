"""``gluedose run LINE-SCENARIO``: the dosing line's control program on the runtime.

The program is :class:`~gluedose.line.LineProgram` — the ratio setpoints with the belt →
blender preview, one :class:`~gluedose.blocks.LoopBlock` per layer (the block ``gluedose run``
drives for one loop), the station's sequencers at the station step — and the plant is the line's
physics, :class:`~gluedose.line.LinePlant` (belts with load cell and encoder, pumps with their
characteristic, flowmeters, the station hardware with its faults and refills), both those of
``gluedose line``: nothing is re-implemented. One :class:`~gluedose.runtime.FixedRateScheduler`
runs both loops every flow period and the station every ``station_dt``; each period of each loop
is a historian row (loop = the layer), each station alarm and each loop alarm an event.

The plant (``--plant``): ``twin`` (default), the line's twin
(:mod:`~gluedose.runtime._line_twin`) reached through its tag list — called directly in
lockstep, served on a loopback port and reached over OPC UA in realtime (one Read and one Write
service call per period, the station's variables once per station step) — or
``opc.tcp://HOST:PORT`` for a line PLC (or a ``gluedose twin LINE`` of its own) serving that tag
list.

``--clock lockstep``: one period per cycle as fast as the machine allows; the run is then
``gluedose line``'s shift with preview, sample for sample (the same scores, batches and alarms).
``--clock realtime`` (``--speed X``): the same periods on the wall clock, X times faster; a
period the scheduler skips (an overrun) is lost as in ``gluedose run``: its rows say so, the
twin's plant moves on meanwhile.

DIR/summary.json: the runtime's facts (samples per loop, overruns, lateness, CPU, historian rows
and gaps) and, per layer, line.json's fields (``layers``: ``resin_ratio_error_pct``,
``glue_used_kg``, ``batches_completed``, …; ``alarms``; ``station``), the station's mass balance.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import json
import logging
import math
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from gluedose._io import prepare_out_dir, write_json
from gluedose.blocks import LoopOutput
from gluedose.errors import ConfigError
from gluedose.historian import open_reader
from gluedose.line import LineResult, LineScenario, line_summary
from gluedose.line._alarms import StationAlarms
from gluedose.line._plant import LinePlant, line_clock
from gluedose.line._program import LineProgram
from gluedose.line._scenario import parse_recipe
from gluedose.line._simulate import choose_lead, line_run
from gluedose.runtime._historian import Historian
from gluedose.runtime._line_io import DirectTagLink, LineTwinProcess, OpcuaTagLink, TagLink
from gluedose.runtime._line_modbus import ModbusTagLink
from gluedose.runtime._line_twin import PLANT_RECORD, LineTwin, TagLineIO, load_plant_record
from gluedose.runtime._loop_run import CommandInbox
from gluedose.runtime._plantio import PlantIOError
from gluedose.runtime._priority import normal_priority, raise_priority
from gluedose.runtime._scheduler import (
    CycleTiming,
    FixedRateScheduler,
    LockstepClock,
    RealtimeClock,
)
from gluedose.runtime._signals import run_until_signal

__all__ = ["LineRunner", "run_line"]

log = logging.getLogger(__name__)

CLOCKS = ("lockstep", "realtime")
PLANTS = ("in-process", "twin", "twin-thread")


def _say(text: str) -> None:
    print(f"gluedose run: {text}", file=sys.stderr, flush=True)


class LineRunner:
    """One line run: plant, program, historian, scheduler (module docstring).

    Parameters
    ----------
    sc : LineScenario
        The line (its ``[controller]`` drives both loops).
    out : path
        Output folder.
    clock : str
        ``lockstep`` or ``realtime``.
    speed : float
        Realtime only: plant time per wall time, > 0.
    """

    def __init__(self, sc: LineScenario, out: str | Path, *, clock: str = "lockstep",
                 speed: float = 1.0, plant: str = "in-process",
                 recipes: str | Path | None = None) -> None:
        if clock not in CLOCKS:
            raise ConfigError(f"--clock must be one of {list(CLOCKS)}, got {clock!r}")
        if not (math.isfinite(speed) and speed > 0):
            raise ConfigError(f"--speed must be a number > 0, got {speed!r}")
        if plant not in PLANTS and not plant.startswith(("opc.tcp://", "modbus://")):
            raise ConfigError(f"--plant must be twin, opc.tcp://HOST:PORT or modbus://HOST:PORT "
                              f"for a line run, got {plant!r}")
        if plant.startswith(("opc.tcp://", "modbus://")) and clock == "lockstep":
            raise ConfigError(f"--plant {plant}: --clock lockstep needs the line's own twin "
                              "(--plant twin)")
        self.sc = sc
        self.out = Path(out)
        self.clock_kind = clock
        self.speed = speed
        self.where = plant
        self.lead, self.lead_rule, self.mean_delay = choose_lead(sc)
        self.timeline = line_clock(sc)
        self.program = LineProgram(sc, self.lead, self.timeline)
        self.twin: LineTwin | None = None
        self.process: LineTwinProcess | None = None
        self.link: TagLink | None = None
        self.plant: LinePlant | None = None
        self.tag_io: TagLineIO | None = None
        if plant == "in-process":
            self.plant = LinePlant(sc, self.timeline)
        else:  # the tag list: the twin called directly (lockstep) or over OPC UA
            self.tag_io = TagLineIO(self.program.names)
            timeout = max(0.5, 20 * sc.run.dt / speed)
            if plant == "twin" and clock == "realtime":  # the twin in a process of its own
                self.process = LineTwinProcess(sc, speed=speed, out=self.out)
                self.link = OpcuaTagLink(None, None, timeout=timeout, process=self.process,
                                         layers=self.program.names)
            elif plant == "twin-thread" and clock == "realtime":
                self.twin = LineTwin(sc, speed=speed)
                self.link = OpcuaTagLink(None, self.twin, timeout=timeout)
            elif plant.startswith("opc.tcp://"):
                self.link = OpcuaTagLink(plant, None, timeout=timeout,
                                         layers=self.program.names)
            elif plant.startswith("modbus://"):
                from gluedose.runtime._adapters import parse_plant

                _, host, port = parse_plant(plant)
                self.link = ModbusTagLink(host, port, self.program.names, timeout=timeout)
            else:
                self.twin = LineTwin(sc, lockstep=True)
                self.link = DirectTagLink(self.twin)
            self.plant = None if self.twin is None else self.twin.plant
        self.historian: Historian | None = None
        self.rows = dict.fromkeys(self.program.names, 0)
        self._alarms_seen = 0
        self.loop_alarms = dict.fromkeys(self.program.names, 0)
        self.program.listeners.append(self._record)
        self.failed_io = 0
        self.station_alarms = StationAlarms(self.program.station)
        self.recipes = None if recipes is None else Path(recipes)
        if self.recipes is not None and not self.recipes.is_dir():
            raise ConfigError(f"--recipes {recipes}: no such folder")
        self._recipe_seen: set[str] = set()
        self.recipe_switches: list[dict[str, Any]] = []
        #: operator commands: per layer for its loop block, ``station`` for the station's alarms
        self.inbox = CommandInbox()
        self.raised: dict[str, int] = {}  # ISA-18.2 raises per station alarm

    # -- the historian ----------------------------------------------------------------------
    def _record(self, k: int, outs: dict[str, LoopOutput]) -> None:
        h = self.historian
        if h is None:
            return
        dt = self.timeline.dt
        t = k * dt
        for name, out in outs.items():
            events = [(e.kind, e.text) for e in out.events]
            self.loop_alarms[name] += sum(1 for e in out.events if e.kind == "alarm")
            h.period(name, out.k, t, out.sp, out.pv, out.pv_raw, out.cv, out.cv_applied,
                     out.mode, out.status, None, events)
            self.rows[name] += 1
        alarms = self.program.station.alarms
        for a in alarms[self._alarms_seen:]:
            h.event("station", t, "station", f"{a.kind} at shift time {a.time:g} s: {a.text}")
        self._alarms_seen = len(alarms)
        c = self.timeline
        at = c.tick(k)
        if at is not None and at[1] == c.sub - 1:  # a station step ran: its ISA-18.2 alarms
            for change in self.station_alarms.update(t):
                h.event("station", t, "alarm", change.text)
                if change.raised:
                    self.raised[change.id] = self.raised.get(change.id, 0) + 1

    # -- the run ----------------------------------------------------------------------------
    @property
    def cycles(self) -> int:
        """Periods of the run: the weighers' lead, the warm-up, the shift."""
        c = self.timeline
        return c.belt_lead + c.n_warm + c.n_ticks * c.sub

    async def run(self, stop: asyncio.Event, *, announce: bool = False) -> dict[str, Any]:
        """Run until the shift ends or ``stop`` is set; write DIR; return the summary."""
        out = prepare_out_dir(self.out)
        sc, plant, program = self.sc, self.plant, self.program
        h = self.historian = Historian(out / "history.sqlite")
        kind = sc.controller_kind
        (out / PLANT_RECORD).unlink(missing_ok=True)  # a record is this run's or none
        for name in program.names:
            h.event(name, 0.0, "mode", f"start: {kind} on {self._plant_text()}, scenario "
                    f"{sc.name}, clock {self.clock_kind}, loop {name}, period {sc.run.dt:g} s, "
                    f"station step {sc.run.station_step:g} s, preview lead {self.lead:.2f} s")
        dt = self.timeline.dt
        period = dt if self.clock_kind == "lockstep" else dt / self.speed
        if self.clock_kind == "realtime":
            clk: Any = RealtimeClock()
        elif self.twin is not None:
            clk = LockstepClock(self.twin.advance_to)
        else:
            clk = LockstepClock(lambda t: None)
        scheduler = FixedRateScheduler(period, clk)
        link, io = self.link, self.tag_io
        if link is not None and io is not None:
            try:
                await link.start()
            except BaseException:  # no plant: nothing ran, nothing is left running
                await link.stop()
                h.close()
                raise
            await self._fetch(io.books_names)
            program.start(io)
        else:
            assert plant is not None
            program.start(plant)

        async def cycle(tm: CycleTiming) -> None:
            await self._period(tm.k)

        async def skip(g: int) -> None:
            if self.plant is not None and link is None:  # the plant moves with the program
                await self._period(g)
            else:  # the twin moves by itself: the period is lost, its row says so
                program.skip(g)

        if announce:
            _say(f"running {kind} on both loops of {sc.name} ({self.clock_kind}"
                 + (f", speed {self.speed:g}" if self.clock_kind == "realtime" else "")
                 + f"), {self.cycles} periods of {dt:g} s: Ctrl-C to stop")
        wall0, cpu0 = time.monotonic(), time.process_time()
        gc.collect()
        gc.freeze()
        prio = raise_priority("fifo") if self.clock_kind == "realtime" else "normal"
        try:
            await scheduler.run(cycle, skip=skip, cycles=self.cycles, stop=stop)
        finally:
            normal_priority()
            wall_s, cpu_s = time.monotonic() - wall0, time.process_time() - cpu0
            for name in program.names:
                h.event(name, self.rows[name] * dt, "mode", "stop: the pump to its safe value")
                u_safe = program.layers[name].block.config.u_safe
                if self.plant is not None and link is None:
                    self.plant.pump(name, u_safe)
                elif io is not None:
                    io.pump(name, u_safe)
            if link is not None and io is not None:
                with contextlib.suppress(Exception):
                    await link.send(io.take_writes())
                await link.stop()
            if self.twin is not None and scheduler.periods >= self.cycles:
                # the last period's commands act over its sample: the plant to the run's end
                self.twin.advance_to(self.cycles * dt)
            if self.process is not None and (self.out / PLANT_RECORD).exists():
                self.plant = load_plant_record(sc, self.out / PLANT_RECORD)
            h.close()
        self.priority = prio
        summary = self.summary(scheduler, wall_s, cpu_s)
        summary["wrote"] = [str(out / "history.sqlite"), str(out / "summary.json")]
        if self.twin is not None:
            write_json(out / "twin.json", self.twin.report())
        for extra in ("twin.json", PLANT_RECORD):
            if (out / extra).exists():
                summary["wrote"].append(str(out / extra))
        write_json(out / "summary.json", summary)
        return summary

    async def _fetch(self, names: list[str]) -> bool:
        assert self.link is not None
        assert self.tag_io is not None
        try:
            values = await self.link.fetch(names)
        except PlantIOError as exc:
            self.failed_io += 1
            self.tag_io.failed = set(names)  # no flowmeter, no weigher reading this period
            log.debug("read failed: %s", exc)
            return False
        self.tag_io.failed = set()
        self.tag_io.values.update(zip(names, values, strict=True))
        return True

    def _poll_recipes(self, k: int) -> None:
        """New recipe files in the recipes folder: each validated, switched or refused."""
        assert self.recipes is not None
        h = self.historian
        t = k * self.timeline.dt
        for path in sorted(self.recipes.glob("*.toml")):
            if path.name in self._recipe_seen:
                continue
            self._recipe_seen.add(path.name)
            try:
                doc = tomllib.loads(path.read_text(encoding="utf-8"))
                changes = parse_recipe(doc, self.sc, str(path))
            except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, ConfigError) as exc:
                text = f"recipe {path.name} refused, the running recipe kept: {exc}"
                log.warning(text)
                if h is not None:
                    h.event("station", t, "recipe", text)
                    h.audit("operator", "operator", str(self.recipes), f"recipe {path.name}",
                            None, None, f"refused: {exc}")
                self.recipe_switches.append({"file": path.name, "t": t, "refused": str(exc)})
                continue
            for ch in changes:
                d = self.program.layers[ch.layer]
                old = {"resin_ratio_pct": d.ratio_sp[k] if k < d.ratio_sp.size else None,
                       "glue": self.program.station.recipes[ch.layer].as_dict()}
                t_eff = self.program.switch_recipe(k, ch.layer, ch.resin_ratio_pct, ch.glue)
                new = {"resin_ratio_pct": ch.resin_ratio_pct,
                       "glue": None if ch.glue is None else ch.glue.as_dict()}
                when = "" if t_eff is None else \
                    f", the ratio at the blender from shift time {t_eff:.1f} s"
                text = (f"recipe {path.name} switched on {ch.layer}: {new}{when}; glue for the "
                        "batches started from now on")
                log.info(text)
                if h is not None:
                    h.event(ch.layer, t, "recipe", text)
                    h.audit("operator", "operator", str(self.recipes), f"recipe {ch.layer}",
                            json.dumps(old), json.dumps(new), "applied")
                self.recipe_switches.append({"file": path.name, "t": t, "layer": ch.layer,
                                             **new, "ratio_at_blender_from": t_eff})

    def _station_commands(self, k: int) -> None:
        """The operator's commands for the station's alarms (ack, shelve, unshelve)."""
        h = self.historian
        t = k * self.timeline.dt
        for cmd in self.inbox.take("station"):
            changes, refused = self.station_alarms.alarms.command(
                t, cmd.source, ack_all=cmd.ack, ack=cmd.ack_alarm, shelve=cmd.shelve,
                unshelve=cmd.unshelve)
            if h is None:
                continue
            if refused is not None:
                h.event("station", t, "write", f"alarm command by {cmd.source} refused: "
                        f"{refused}")
            for change in changes:
                h.event("station", t, "alarm", change.text)
                h.audit(cmd.source, "operator", "line run", f"alarm {change.id}",
                        change.previous, change.state, "applied")

    async def _period(self, g: int) -> None:
        """Period ``g``: read what the program needs, run it, write what it commands."""
        program, link, io = self.program, self.link, self.tag_io
        c = self.timeline
        k = c.flow_index(g)
        commands = {n: self.inbox.take(n) for n in program.names} if k >= 0 else None
        if k >= 0:
            self._station_commands(k)
        if self.recipes is not None and 0 <= k < c.n_warm + c.n_shift and \
                (k - c.n_warm) % c.sub == 0:
            self._poll_recipes(k)
        if link is None or io is None:
            assert self.plant is not None
            program.cycle(self.plant, g, commands)
            self.plant.advance()
            return
        c = self.timeline
        names = list(io.loop_names)
        at = c.tick(c.flow_index(g)) if 0 <= c.flow_index(g) < c.n_warm + c.n_shift else None
        if at is not None and at[1] == 0:
            names += io.books_names
        if at is not None and at[1] == c.sub - 1:
            names += io.station_names
        await self._fetch(names)
        program.cycle(io, g, commands)
        try:
            await link.send(io.take_writes())
        except PlantIOError as exc:
            self.failed_io += 1
            log.debug("write failed: %s", exc)

    def summary(self, scheduler: FixedRateScheduler, wall_s: float, cpu_s: float
                ) -> dict[str, Any]:
        """The summary.json record (module docstring)."""
        sc, plant, program = self.sc, self.plant, self.program
        lat = scheduler.stats.lateness
        c = self.timeline
        complete = scheduler.periods >= self.cycles

        def ms(v: float | None) -> float | None:
            return None if v is None else v * 1e3
        doc: dict[str, Any] = {
            "samples": {n: self.rows[n] for n in program.names},
            "overruns": scheduler.stats.overruns,
            "lateness_ms": {"p50": ms(lat.quantile(0.5)), "p99": ms(lat.quantile(0.99)),
                            "max": ms(lat.max if lat.count else None)},
            "skipped_periods": scheduler.stats.skipped,
            "scenario": sc.name,
            "controller": sc.controller_kind,
            "plant": self._plant_text(),
            "failed_io": self.failed_io,
            "priority": getattr(self, "priority", "normal"),
            "clock": self.clock_kind,
            "period": c.dt,
            "station_period": sc.run.station_step,
            "speed": self.speed if self.clock_kind == "realtime" else None,
            "preview_lead_s": self.lead,
            "wall_s": wall_s,
            "cpu_s": cpu_s,
            "cpu_percent": 100.0 * cpu_s / wall_s if wall_s > 0 else None,
            "historian": self._historian_facts(),
            "loop_alarms": dict(self.loop_alarms),
            "station_alarms_raised": dict(self.raised),
            "recipe_switches": list(self.recipe_switches),
            "bad_controller_outputs": {n: d.block.bad_outputs
                                       for n, d in program.layers.items()},
            "complete": complete,
        }
        if complete and plant is not None:
            res = LineResult(scenario=sc, lead=self.lead, lead_rule=self.lead_rule,
                             mean_tracking_delay=self.mean_delay,
                             preview=line_run(sc, plant, program, self.lead), no_preview=None,
                             controller_parameters=dict(next(iter(
                                 program.layers.values())).ctrl.parameters))
            line = line_summary(res)
            doc["layers"] = line["layers"]
            doc["alarms"] = line["alarms"]
            doc["station"] = line["station"]
            doc["mass_balance_kg"] = self.mass_balance()
        return doc

    def _plant_text(self) -> str:
        if self.where == "in-process":
            return "the line's physics, in-process"
        if self.where.startswith("twin"):
            how = "called directly" if self.clock_kind == "lockstep" else \
                f"over OPC UA at {self.link.url if self.link else ''}, " + (
                    "a process of its own" if self.process is not None else "a thread")
            return f"the line's twin (its tag list, {how})"
        return f"a line PLC at {self.where}"

    def mass_balance(self) -> float:
        """Raw materials drawn − (cases gained + barrels + waste + glue pumped) [kg]: 0 when
        the books close."""
        assert self.plant is not None
        st = self.plant.station
        phys = st.physics
        c = self.timeline
        case0 = sum((self.sc.layer(n).case.initial or 0.0) for n in self.program.names)
        pumped = sum(float(np.sum(self.plant.flow[n][c.n_warm:c.n_warm + c.n_ticks * c.sub]))
                     * c.dt for n in self.program.names)
        return float(np.sum(phys.drawn_from_tanks) - (np.sum(phys.case) - case0)
                     - np.sum(phys.barrels) - np.sum(phys.waste) - pumped)

    def _historian_facts(self) -> dict[str, Any]:
        """Rows per loop as read back, and the gaps: periods of k missing from 0 to the last."""
        reader = open_reader(self.out / "history.sqlite")
        try:
            runs = [r for r in reader.runs() if r.loop in self.rows]
            facts: dict[str, Any] = {}
            for r in runs:
                ks: list[int] = []
                for chunk in reader.samples(r.run, r.loop, resolution="raw"):
                    i = chunk.columns.index("k")
                    ks.extend(int(row[i]) for row in chunk.rows)
                kk = np.asarray(sorted(ks))
                gaps = int(np.sum(np.diff(kk) > 1)) + (1 if kk.size and kk[0] != 0 else 0)
                facts[r.loop] = {"rows": int(kk.size), "written": self.rows[r.loop],
                                 "gaps": gaps}
            return facts
        finally:
            reader.close()


def run_line(sc: LineScenario, out: str | Path, *, clock: str = "lockstep", speed: float = 1.0,
             plant: str = "in-process", recipes: str | Path | None = None,
             announce: bool = False) -> dict[str, Any]:
    """Run the line until the shift ends or SIGINT/SIGTERM; return the summary."""
    runner = LineRunner(sc, out, clock=clock, speed=speed, plant=plant, recipes=recipes)
    return run_until_signal(lambda stop: runner.run(stop, announce=announce))


#: ``gluedose run`` flags a line run does not take (yet), with what their value would mean
_NOT_FOR_LINES = ("period", "faults", "watchdog", "connect_timeout", "priority", "serve", "hmi",
                  "users", "pki", "insecure")


def line_target(target: str | None) -> LineScenario | None:
    """The line scenario ``target`` names (a built-in line or a TOML file with ``[layers]``)."""
    import tomllib

    from gluedose.line import load_line_scenario
    from gluedose.simulation import builtin_scenarios

    if target is None:
        return None
    if builtin_scenarios().get(target) == "line":
        return load_line_scenario(target)
    path = Path(target)
    if path.suffix == ".toml" and path.is_file():
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            return None  # the flow-scenario reader names the problem
        if "layers" in doc:
            return load_line_scenario(path)
    return None


def run_line_cli(args: Any, sc: LineScenario) -> int:
    """``gluedose run LINE``: check the flags, run, print the per-layer table."""
    import dataclasses

    for name in _NOT_FOR_LINES:
        if getattr(args, name, None) not in (None, False):
            flag = "--" + name.replace("_", "-")
            raise ConfigError(f"{flag}: not available for a line run ({sc.name} is a line "
                              "scenario: both loops and the station against its twin)")
    plant = args.plant or "twin"
    if plant != "twin" and not plant.startswith(("opc.tcp://", "modbus://")):
        raise ConfigError(f"--plant {plant}: a line run drives the line's twin or a line PLC "
                          "(twin | opc.tcp://HOST:PORT | modbus://HOST:PORT)")
    if args.controller:
        try:
            sc = sc.with_controller(args.controller)
        except ConfigError as e:
            raise ConfigError(f"--controller {args.controller}: {e}") from None
    if args.duration is not None:
        if not args.duration > 0:
            raise ConfigError(f"--duration must be > 0 s for a line run (a shift), got "
                              f"{args.duration!r}")
        end = args.duration
        try:  # the first ``end`` seconds of the shift: what happens later is not played
            sc = dataclasses.replace(
                sc, run=dataclasses.replace(sc.run, duration=end),
                recipe_changes=tuple(c for c in sc.recipe_changes if c.time <= end),
                refills=tuple(r for r in sc.refills if r.time <= end),
                faults=tuple(f for f in sc.faults if f.start <= end))
        except ConfigError as e:
            raise ConfigError(f"--duration {args.duration:g}: {e}") from None
    s = run_line(sc, args.out or "gluedose-run", clock=args.clock or "realtime",
                 speed=1.0 if args.speed is None else args.speed, plant=plant,
                 recipes=getattr(args, "recipes", None), announce=True)
    print(f"{sc.name}: {sum(s['samples'].values())} samples on {len(s['samples'])} loops, "
          f"{s['overruns']} overruns, CPU {s['cpu_percent'] or 0:.0f} %, historian gaps "
          f"{sum(h['gaps'] for h in s['historian'].values())}")
    if "layers" in s:
        print("| layer | resin ratio error % | MAD % | glue kg | batches |")
        print("|---|---|---|---|---|")
        for name, ly in s["layers"].items():
            print(f"| {name} | {ly['resin_ratio_error_pct']:+.4f} | "
                  f"{ly['resin_ratio_mad_pct']:.3f} | {ly['glue_used_kg']:.0f} | "
                  f"{ly['batches_completed']} |")
        print(f"{len(s['alarms'])} station alarm(s), mass balance {s['mass_balance_kg']:.2e} kg")
    print(f"wrote {', '.join(s['wrote'])}")
    return 0
