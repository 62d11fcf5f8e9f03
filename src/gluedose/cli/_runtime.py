"""``gluedose run``, ``gluedose twin`` and ``gluedose steptest``.

Every bad flag, file or key is a :class:`~gluedose.errors.ConfigError` raised before anything is
written; the main CLI prints it on one line and exits with status 2. Runtime logging goes to
stderr (``--log-level``).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import math
import signal
import sys
import time
from typing import Any

from gluedose.errors import ConfigError


def _number(flag: str) -> Any:
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{flag} must be a finite number, got {text!r}")
        return v
    return parse


def _log_level(args: argparse.Namespace) -> None:
    level = getattr(logging, str(args.log_level).upper(), None)
    if not isinstance(level, int):
        raise ConfigError(f"--log-level {args.log_level!r}: expected debug, info, warning or "
                          "error")
    logging.basicConfig(level=level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def add_parser(sub: Any) -> None:
    """Register ``run``, ``twin`` and ``steptest``."""
    from gluedose.controllers import controller_kinds

    kinds = ", ".join(sorted(controller_kinds()))
    r = sub.add_parser(
        "run",
        help="drive the pump through a PLC (OPC UA/Modbus) or the embedded twin",
        description="Run one loop at a fixed period against a plant: the embedded twin of "
        "plant-scale-noise over OPC UA (the default, until Ctrl-C), a PLC over OPC UA or Modbus "
        "TCP, or the twin in lockstep. Writes DIR/history.sqlite, DIR/summary.json, "
        "DIR/plot.png (and DIR/twin.json for the embedded twin).",
    )
    r.add_argument("target", nargs="?", metavar="SCENARIO|CONFIG",
                   help="scenario (file or built-in name) or a runtime CONFIG (TOML with a "
                   "[runtime] table); default plant-scale-noise until Ctrl-C")
    r.add_argument("--plant", metavar="twin|opc.tcp://HOST:PORT|modbus://HOST:PORT",
                   help="the plant (default twin: embedded, reached over OPC UA on loopback)")
    r.add_argument("--controller", metavar="KIND", help=f"controller kind ({kinds})")
    r.add_argument("--period", metavar="S", type=_number("--period"),
                   help="control period [s] (default: the scenario's dt)")
    r.add_argument("--duration", metavar="S", type=_number("--duration"),
                   help="run time [s] of plant time (default: the scenario's; 0: until Ctrl-C)")
    r.add_argument("--clock", metavar="realtime|lockstep",
                   help="realtime (default) or lockstep (twin only: one period per cycle, as "
                   "fast as possible)")
    r.add_argument("--speed", metavar="X", type=_number("--speed"),
                   help="plant time runs X times wall time (twins only; default 1)")
    r.add_argument("--faults", metavar="FILE", help="fault schedule for the embedded twin")
    r.add_argument("--watchdog", metavar="S", type=_number("--watchdog"),
                   help="the embedded twin's watchdog [s] (default 1; 0: off)")
    r.add_argument("--connect-timeout", metavar="S", type=_number("--connect-timeout"),
                   help="the plant must answer within S seconds at start (default 10)")
    r.add_argument("--priority", metavar="fifo|nice|normal",
                   help="scheduling of the control loop where permitted (default fifo: "
                   "SCHED_FIFO, else nice -10, else normal)")
    r.add_argument("--serve", metavar="opc.tcp://HOST:PORT",
                   help="serve the loops over OPC UA (Basic256Sha256 / Aes256_Sha256_RsaPss, "
                   "Sign or SignAndEncrypt; needs --users and --pki)")
    r.add_argument("--hmi", metavar="HOST:PORT",
                   help="serve the web HMI (loopback unless a host is given; needs --users)")
    r.add_argument("--users", metavar="FILE", help="the users file (gluedose users add)")
    r.add_argument("--pki", metavar="DIR",
                   help="the OPC UA server's PKI folder (own/, trusted/, rejected/)")
    r.add_argument("--insecure", action="store_true", default=None,
                   help="--serve also without security (None endpoint, anonymous viewers): "
                   "loopback addresses only")
    r.add_argument("--recipes", metavar="DIR",
                   help="a line run: recipe files (TOML, [layers.<layer>] resin_ratio_pct "
                   "and/or glue) dropped here while it runs are validated and switched")
    r.add_argument("--out", metavar="DIR", help="output folder (default gluedose-run)")
    r.add_argument("--log-level", default="warning", metavar="LEVEL",
                   help="debug, info, warning (default), error")
    r.set_defaults(func=run_run)

    t = sub.add_parser(
        "twin",
        help="serve a scenario's plant as a PLC would (OPC UA and/or Modbus TCP, loopback)",
        description="Serve the digital twin of SCENARIO: flowmeter PV and pump command over "
        "OPC UA and/or Modbus TCP on loopback, integrated exactly between command changes, with "
        "the scenario's disturbance and noise, a fault schedule and a PLC watchdog. Writes "
        "DIR/twin.json when stopped (SIGINT/SIGTERM).",
    )
    t.add_argument("scenario", nargs="?", default="plant-scale-noise", metavar="SCENARIO",
                   help="scenario file or built-in name (default plant-scale-noise)")
    t.add_argument("--opcua", metavar="opc.tcp://HOST:PORT",
                   help="serve OPC UA here (default opc.tcp://127.0.0.1:4840 when neither "
                   "--opcua nor --modbus is given)")
    t.add_argument("--modbus", metavar="HOST:PORT", help="serve Modbus TCP here")
    t.add_argument("--faults", metavar="FILE", help="fault schedule (TOML, [[fault]] entries)")
    t.add_argument("--watchdog", metavar="S", type=_number("--watchdog"), default=1.0,
                   help="pump to its safe value after S s without a command (default 1; 0: off)")
    t.add_argument("--speed", metavar="X", type=_number("--speed"), default=1.0,
                   help="plant time runs X times wall time (default 1)")
    t.add_argument("--safe-value", metavar="U", type=_number("--safe-value"), default=0.0,
                   help="the pump's value when the watchdog trips (default 0)")
    t.add_argument("--priority", metavar="fifo|nice|normal", default="normal",
                   help="raise the twin's scheduling priority as a PLC's task runs (default "
                   "normal; gluedose run starts its embedded twin with its own priority)")
    t.add_argument("--no-disturbance", action="store_true",
                   help="play the plant and the flowmeter noise only (the step test's twin)")
    t.add_argument("--out", metavar="DIR", default="gluedose-twin",
                   help="output folder for twin.json (default gluedose-twin)")
    t.add_argument("--log-level", default="warning", metavar="LEVEL",
                   help="debug, info, warning (default), error")
    t.set_defaults(func=run_twin)

    st = sub.add_parser(
        "steptest",
        help="commission a plant's own pump: a bounded step in manual, then its model",
        description="Hold the pump in manual at --start, step it by --step (within the "
        "actuator limits) after --settle seconds, abort back to the start value if the PV leaves "
        "its limits, record everything to DIR/history.sqlite through the runtime, then identify "
        "the model from it: DIR/model.json, DIR/model.toml, DIR/fit.png (and the run's "
        "summary.json, plot.png).",
    )
    st.add_argument("target", nargs="?", metavar="SCENARIO|CONFIG",
                    help="scenario (the twin's plant) or a runtime CONFIG (a real plant's tag "
                    "map); default plant-scale-noise")
    st.add_argument("--plant", metavar="twin|opc.tcp://HOST:PORT|modbus://HOST:PORT",
                    help="the plant (default twin)")
    st.add_argument("--step", dest="du", metavar="DU", type=_number("--step"), required=True,
                    help="size of the step of the pump command [input units]")
    st.add_argument("--start", dest="u0", metavar="U0", type=_number("--start"), default=0.0,
                    help="the pump command before the step (default 0)")
    st.add_argument("--settle", metavar="S", type=_number("--settle"),
                    help="time at the start value before the step [s] (default 10 %% of the "
                    "test)")
    st.add_argument("--duration", metavar="S", type=_number("--duration"), default=600.0,
                    help="length of the test [s] (default 600)")
    st.add_argument("--model", default="auto",
                    choices=("auto", "foptd", "soptd", "soptd-complex", "integrating"),
                    help="model class to fit (default auto: by BIC)")
    st.add_argument("--period", metavar="S", type=_number("--period"),
                    help="sample period [s] (default the scenario's dt)")
    st.add_argument("--clock", metavar="realtime|lockstep",
                    help="realtime (default) or lockstep (twin only)")
    st.add_argument("--speed", metavar="X", type=_number("--speed"),
                    help="plant time runs X times wall time (twins only)")
    st.add_argument("--with-disturbance", action="store_true",
                    help="the twin also plays the scenario's load disturbance (default: plant and "
                    "flowmeter noise only)")
    st.add_argument("--out", metavar="DIR", default="gluedose-steptest",
                    help="output folder (default gluedose-steptest)")
    st.add_argument("--log-level", default="warning", metavar="LEVEL",
                    help="debug, info, warning (default), error")
    st.set_defaults(func=run_steptest_cli)

    al = sub.add_parser(
        "alarms",
        help="list a run's alarms from its historian: durations and counts per hour",
        description="The alarms of one run (ISA-18.2 events of the loops and of a line's "
        "station) from DB (history.sqlite, sqlite:///PATH or postgresql://…): per alarm how "
        "often it was raised, how long it was active in total and at most, its state at the "
        "end; then the raises per hour of run time.",
    )
    al.add_argument("db", metavar="DB", help="history.sqlite, sqlite:///PATH or postgresql://…")
    al.add_argument("--run", metavar="N", type=int, help="run number (default: the last)")
    al.add_argument("--json", metavar="OUT", help="also write the report as JSON here")
    al.set_defaults(func=run_alarms)


def run_run(args: argparse.Namespace) -> int:
    """``gluedose run``: validate everything, then run until the end or a signal."""
    from gluedose.runtime import build_settings, run, runtime_controller

    _log_level(args)
    from gluedose.runtime._line_program import line_target, run_line_cli

    line = line_target(args.target)
    if line is not None:  # a line scenario: both loops and the station against its twin
        return run_line_cli(args, line)
    if args.recipes:
        raise ConfigError(f"--recipes {args.recipes}: only for a line scenario (a recipe "
                          "is the mixing station's)")
    s = build_settings(args.target, plant=args.plant, controller=args.controller,
                       period=args.period, duration=args.duration, clock=args.clock,
                       speed=args.speed, faults=args.faults, out=args.out,
                       watchdog=args.watchdog, connect_timeout=args.connect_timeout,
                       priority=args.priority, serve=args.serve, hmi=args.hmi,
                       users=args.users, pki=args.pki, insecure=args.insecure)
    runtime_controller(s.scenario, s.kind, s.params, s.period)  # bad kind/params fail here
    summary = run(s, announce=True)
    if not summary.get("samples"):
        wrote = ", ".join(summary.get("wrote", [])) or "nothing"
        print(f"stopped before the first period ({summary.get('stopped', 'no period ran')}); "
              f"wrote {wrote}")
        return 0
    m = summary["metrics"]
    print(f"{summary['samples']} samples, {summary['overruns']} overruns, lateness p99 "
          f"{_fmt(summary['lateness_ms']['p99'])} ms, {summary['reconnects']} reconnects, "
          f"{summary['mode_changes']} mode changes, IAE {_fmt(m.get('iae'))}, verdict "
          f"{m.get('verdict')}")
    print(f"wrote {', '.join(summary['wrote'])}")
    return 0


def _fmt(v: Any) -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def _host_port(text: str, flag: str) -> tuple[str, int]:
    from gluedose.runtime import loopback_only

    body = text.removeprefix("opc.tcp://").removeprefix("modbus://").rstrip("/")
    host, sep, port_s = body.rpartition(":")
    if not sep or not host or not port_s.isdigit() or not 0 < int(port_s) < 65536:
        raise ConfigError(f"{flag} {text!r}: expected HOST:PORT with a port in 1..65535")
    return loopback_only(host, flag), int(port_s)


def run_twin(args: argparse.Namespace) -> int:
    """``gluedose twin``: serve until SIGINT/SIGTERM, then write DIR/twin.json."""
    from gluedose._io import prepare_out_dir, write_json
    from gluedose.runtime import Twin, TwinServer, load_faults
    from gluedose.runtime._priority import raise_priority
    from gluedose.simulation import load_scenario

    _log_level(args)
    from gluedose.runtime._line_program import line_target

    line = line_target(args.scenario)
    if line is not None:  # the line's twin: its tag list over OPC UA
        return _line_twin(args, line)
    sc = load_scenario(args.scenario)
    if args.no_disturbance:
        sc = sc.override("disturbance", {})
    opcua = _host_port(args.opcua, "--opcua") if args.opcua else None
    modbus = _host_port(args.modbus, "--modbus") if args.modbus else None
    if opcua is None and modbus is None:
        opcua = ("127.0.0.1", 4840)
    if not args.watchdog >= 0:
        raise ConfigError(f"--watchdog must be >= 0 [s] (0: off), got {args.watchdog!r}")
    if not args.speed > 0:
        raise ConfigError(f"--speed must be > 0, got {args.speed!r}")
    if args.priority not in ("fifo", "nice", "normal"):
        raise ConfigError(f"--priority must be one of fifo, nice, normal, got "
                          f"{args.priority!r}")
    faults = load_faults(args.faults) if args.faults else None
    twin = Twin(sc, faults, watchdog=args.watchdog or None, speed=args.speed,
                u_safe=args.safe_value)
    server = TwinServer(twin, opcua=opcua, modbus=modbus)
    where = " ".join(x for x in (
        server.opcua_url and f"opcua={server.opcua_url}",
        modbus and f"modbus={modbus[0]}:{modbus[1]}") if x)

    async def main() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        try:
            await server.start()
        except OSError as exc:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(server.stop(), 5.0)
            raise ConfigError(f"cannot serve {where}: {exc.strerror or exc}") from None
        prio = raise_priority(args.priority)
        print(f"gluedose twin {sc.name}: serving {where} (speed {args.speed:g}, watchdog "
              f"{args.watchdog:g} s, priority {prio}); Ctrl-C to stop", flush=True)
        try:
            await stop.wait()
        finally:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(server.stop(), 5.0)

    t0 = time.monotonic()
    asyncio.run(main())  # a ConfigError (busy port) leaves before anything is written
    out = prepare_out_dir(args.out)
    report = twin.report()
    report["wall_s"] = time.monotonic() - t0
    write_json(out / "twin.json", report)
    print(f"wrote {out / 'twin.json'} ({len(twin.log.watchdog_trips)} watchdog trip(s))",
          flush=True)
    return 0


def _line_twin(args: argparse.Namespace, line: Any) -> int:
    """``gluedose twin LINE``: the line's tag list over OPC UA and/or its Modbus map."""
    from gluedose.runtime._line_twin import serve_line_twin

    if args.faults:
        raise ConfigError(f"--faults {args.faults}: a line's faults are its scenario's "
                          "[[faults]] table")
    if not args.speed > 0:
        raise ConfigError(f"--speed must be > 0, got {args.speed!r}")
    opcua = _host_port(args.opcua, "--opcua") if args.opcua else None
    modbus = _host_port(args.modbus, "--modbus") if args.modbus else None
    if opcua is None and modbus is None:
        opcua = ("127.0.0.1", 4840)
    serve_line_twin(line, opcua, speed=args.speed, out=args.out, priority=args.priority,
                    modbus=modbus)
    return 0


def run_alarms(args: argparse.Namespace) -> int:
    """``gluedose alarms DB``: the run's alarm table."""
    from pathlib import Path

    from gluedose._io import write_json
    from gluedose.runtime._alarm_report import alarm_report, markdown_alarms

    rep = alarm_report(args.db, args.run)
    print(markdown_alarms(rep))
    if args.json:
        write_json(Path(args.json), rep)
    return 0


def run_steptest_cli(args: argparse.Namespace) -> int:
    """``gluedose steptest``: check the plan, run it through the runtime, identify, write.

    Exit status 0 with a model, 1 without one (aborted, not identifiable), 130 when stopped by
    Ctrl-C / SIGTERM (the data so far kept, and identified when the step was taken).
    """
    from gluedose._io import write_json
    from gluedose.cli._identify import summary_table
    from gluedose.report import plot_identification, save
    from gluedose.runtime import build_settings, plan_step, run_steptest

    _log_level(args)
    s = build_settings(args.target, plant=args.plant, period=args.period,
                       duration=args.duration, clock=args.clock, speed=args.speed, out=args.out)
    plan = plan_step(s, args.du, u0=args.u0, settle=args.settle)

    def progress(text: str) -> None:
        print(f"gluedose steptest: {text}", file=sys.stderr, flush=True)

    report = run_steptest(s, plan, args.model, with_disturbance=args.with_disturbance,
                          progress=progress)
    out = s.out
    result = report.pop("result", None)
    write_json(out / "steptest.json", report)
    stopped = 130 if report["interrupted"] else None
    if result is None:
        print(f"step test: {report['abort_reason'] or ('stopped' if stopped else 'done')}; "
              f"no model: {report['identify_error']}", file=sys.stderr)
        print(f"wrote {out / 'steptest.json'}, {out / 'history.sqlite'}")
        return stopped or 1
    write_json(out / "model.json", result.as_dict())
    (out / "model.toml").write_text(result.toml(), encoding="utf-8")
    save(plot_identification(result), out / "fit.png")
    print(f"step test {plan.u0:g} -> {plan.u1:g} at t = {plan.settle:g} s, "
          f"{plan.duration:g} s on {s.plant}" + (" (stopped early)" if stopped else ""))
    print(summary_table(result))
    print(f"\nwrote {out / 'model.json'}, {out / 'model.toml'}, {out / 'fit.png'}, "
          f"{out / 'steptest.json'}, {out / 'history.sqlite'}")
    return stopped or 0
