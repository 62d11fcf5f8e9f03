"""Runtime CONFIG files (TOML) and the settings of one run, validated like scenarios.

A CONFIG is recognised by its ``[runtime]`` table (a scenario file has none)::

    [runtime]
    scenario = "plant-scale-noise"   # model, limits and setpoint profile (file or built-in)
    plant = "twin"                   # twin | opc.tcp://HOST:PORT[/path] | modbus://HOST:PORT
    controller = "improved"          # kind; parameters in [controller]
    period = 0.01                    # [s]; default: the scenario's dt
    duration = 120.0                 # [s]; default: the scenario's (0: until Ctrl-C)
    clock = "realtime"               # realtime | lockstep (twin only)
    speed = 1.0                      # plant time / wall time (twins only)
    faults = "faults.toml"           # twin fault schedule (twin only)
    watchdog = 1.0                   # embedded twin's watchdog [s] (0: off)
    connect_timeout = 10.0           # [s] the plant must answer within this at start
    priority = "fifo"                # fifo | nice | normal: scheduling of the control loop
    out = "gluedose-run"
    pv_unit = "kg/min"               # engineering units shown by the HMI and the OPC UA server
    cv_unit = "Hz"
    serve = "opc.tcp://0.0.0.0:4841" # the runtime's own OPC UA server (needs users and pki)
    hmi = "127.0.0.1:8080"           # the web HMI (needs users)
    users = "users.toml"             # gluedose users add NAME --role ROLE --file users.toml
    pki = "pki"                      # own/ trusted/ rejected/ of the OPC UA server
    insecure = false                 # a None endpoint and anonymous viewers: loopback only

    [controller]                     # parameters of the kind
    [loop]                           # LoopConfig: pv_min, pv_max, pv_rate_max, frozen_samples,
                                     # frozen_tolerance, frozen_output_move, noise_std,
                                     # estimate_noise, pv_resolution, frozen_repeats, sp_min,
                                     # sp_max, sp_rate_max, u_safe, u_substitute,
                                     # fault_reaction, fault_samples, recovery,
                                     # recover_samples, resume_samples, readback_tolerance,
                                     # readback_samples, alarm_off_delay, initial_mode, name
    [io]                             # timeout, connect_timeout, backoff_min, backoff_max,
                                     # drop_after
    [health]                         # the pump's health (on by default): enabled, gain_limit,
                                     # dead_time_limit, lag_limit, window, decimation,
                                     # confidence, on_delay, off_delay, warmup, report,
                                     # dead_time_span (gluedose.health.HealthConfig)
    [opcua.pv]   node = "ns=3;s=\\"DB_Glue\\".\\"Flow\\"", type = "Double", scale = 1, offset = 0
    [opcua.cv]   node = "...", type = "Float"
    [opcua.readback]                 optional: the pump's actual value (a VFD's frequency),
                                     checked against the command (status cv_readback)
    [opcua.y_true] / [opcua.watchdog]  optional diagnostics (the twin serves all three)
    [historian]                      url = "sqlite:///history.sqlite" | "postgresql://…",
                                     retain_raw, retain, buffer_rows, plant, line, spool,
                                     [historian.deviation] (:mod:`gluedose.historian._config`)
    [modbus]     device_id = 1
    [modbus.pv]  address = 0, table = "holding", encoding = "float32", word_order = "big",
                 scale = 1, offset = 0
    [modbus.cv]  address = 10, ...

A protocol's tag table is read by its adapter (:mod:`gluedose.runtime._adapters`). Relative
paths (scenario, faults, out) are relative to the CONFIG file. Command-line flags
override the file. Every unknown table or key, wrong type or bad value is a ConfigError naming
the file, the key and the value. Loop defaults the file leaves out are derived from the scenario
(:func:`derived_loop_defaults`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from gluedose._tables import TableReader
from gluedose.blocks._loop import LoopConfig
from gluedose.errors import ConfigError
from gluedose.health import HealthConfig
from gluedose.historian import HistorianConfig, default_deviations, parse_historian
from gluedose.historian._url import parse_url
from gluedose.runtime._adapters import ADAPTERS, parse_plant
from gluedose.runtime._faults import FaultSchedule, load_faults
from gluedose.simulation import Scenario, load_scenario

DEFAULT_SCENARIO = "plant-scale-noise"
DEFAULT_KIND = "improved"
DEFAULT_OUT = "gluedose-run"
CLOCKS = ("realtime", "lockstep")
PRIORITIES = ("fifo", "nice", "normal")
_RUNTIME_KEYS = {"scenario", "plant", "controller", "period", "duration", "clock", "speed",
                 "faults", "watchdog", "out", "connect_timeout", "priority", "pv_unit",
                 "cv_unit", "serve", "hmi", "users", "pki", "insecure"}
_TOP = {"runtime", "controller", "loop", "io", "historian", "health"} | \
    {a.table for a in ADAPTERS.values()}
_LOOP_KEYS = {f.name for f in fields(LoopConfig)} - {"period"}
_IO_KEYS = {"timeout", "connect_timeout", "backoff_min", "backoff_max", "drop_after"}


@dataclass(frozen=True, slots=True)
class IOConfig:
    """Bounds of the plant I/O [s] (``timeout`` None: 0.6 × the wall period)."""

    timeout: float | None = None
    connect_timeout: float = 1.0
    backoff_min: float = 0.05
    backoff_max: float = 0.25
    drop_after: int = 10


@dataclass(frozen=True, slots=True)
class RunSettings:
    """Everything one ``gluedose run`` needs, validated."""

    scenario: Scenario
    scenario_given: bool
    plant: str  # "twin" or a URL
    kind: str
    params: dict[str, Any]
    period: float
    cycles: int | None  # None: until stopped
    clock: str
    speed: float
    faults: FaultSchedule | None
    watchdog: float | None  # None: off
    out: Path
    loop: LoopConfig
    io: IOConfig
    tags: dict[str, Any]  # tag map by adapter table (opcua, modbus)
    source: str
    scenario_ref: str  # the scenario as given (a path or a built-in name)
    connect_timeout: float
    priority: str
    pv_unit: str = ""
    cv_unit: str = ""
    serve: str | None = None  # the runtime's OPC UA server URL
    hmi: str | None = None  # the HMI's HOST:PORT
    users: Path | None = None
    pki: Path | None = None
    insecure: bool = False
    historian: HistorianConfig = field(default_factory=HistorianConfig)

    @property
    def history_url(self) -> str:
        """Where the run's historian writes: ``[historian] url``, default ``DIR/history.sqlite``."""
        return self.historian.url or str(self.out / "history.sqlite")

    @property
    def history_is_sqlite(self) -> bool:
        """The historian is a SQLite file (the HMI's trend and plot.png read it)."""
        return parse_url(self.history_url)[0] == "sqlite"

    @property
    def history_file(self) -> Path:
        """The SQLite file of the historian (only when :attr:`history_is_sqlite`)."""
        return Path(parse_url(self.history_url)[1])
    health: HealthConfig = field(default_factory=HealthConfig)

    @property
    def scheme(self) -> str:
        """``twin`` or the plant URL's scheme."""
        return parse_plant(self.plant)[0]

    @property
    def plant_tags(self) -> Any:
        """The tag map the plant is reached with (the twin's own OPC UA map for ``twin``)."""
        return self.tags[ADAPTERS["opc.tcp" if self.scheme == "twin" else self.scheme].table]

    @property
    def io_timeout(self) -> float:
        """Bound of each read and of each write [wall s] (default 0.6 × the wall period).

        Each call gets it in full from the moment it starts (:mod:`gluedose.runtime._plantio`).
        """
        wall_period = self.period / self.speed
        return self.io.timeout if self.io.timeout is not None else 0.6 * wall_period


def _services(serve: str | None, hmi: str | None, users: str | None, pki: str | None,
              insecure: bool) -> dict[str, Any]:
    """The OPC UA server's and the HMI's settings, checked (one line naming the flag)."""
    if serve is not None:
        from gluedose.runtime._server import parse_serve_url

        parse_serve_url(serve, insecure=insecure)
        if not insecure and (users is None or pki is None):
            raise ConfigError("--serve needs --users FILE and --pki DIR (or --insecure, "
                              "loopback only)")
    elif insecure:
        raise ConfigError("--insecure applies to --serve only")
    if hmi is not None:
        from gluedose.hmi import parse_hmi_address

        parse_hmi_address(hmi)
        if users is None:
            raise ConfigError("--hmi needs --users FILE (gluedose users add NAME --role ROLE "
                              "--file FILE)")
    if users is not None and (serve is not None or hmi is not None):
        from gluedose.security import load_users

        load_users(users)  # a missing or bad users file fails before anything starts
    return {"serve": serve, "hmi": hmi, "users": None if users is None else Path(users),
            "pki": None if pki is None else Path(pki), "insecure": insecure}


def _loopback(url: str) -> bool:
    """Whether the plant URL names a loopback address (where a ``gluedose twin`` may run)."""
    import ipaddress
    from urllib.parse import urlsplit

    host = urlsplit(url).hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _tags(top: TableReader) -> dict[str, Any]:
    """Every adapter's tag map: from its CONFIG table, or the twin's."""
    return {a.table: a.parse_tags(top.table(a.table) if top.has(a.table) else None)
            for a in ADAPTERS.values()}


def derived_loop_defaults(sc: Scenario, period: float, *, twin: bool = True) -> dict[str, Any]:
    """Loop limits a scenario implies, for the keys a CONFIG leaves out.

    * ``pv_min``/``pv_max``: what the pump can drive the flow to, G(0)·[u_min − d̂, u_max + d̂]
      (d̂ = the scenario's largest disturbance), widened by half the reference span; off
      (±inf) for unbounded pumps.
    * ``pv_rate_max``: twice the fastest credible change — the plant's steepest step response
      over the pump's span plus six σ of the flowmeter noise difference per period.
    * ``frozen_samples``: two dead times plus one second of samples (a plant at rest during its
      dead time reads a constant PV while the pump moves: that is not a frozen sensor).
    * ``u_safe``: 0 (the operating point), clipped into the pump's limits.
    * ``recover_samples``: 1 (PID_Compact returns to automatic as soon as the error is gone; a
      lone lost read costs one held and one tracking sample).
    * ``readback_tolerance``: 2 % of the pump's span plus one period of its rate limit (a VFD
      ramping as fast as the actuator allows lags its command by that much), and
      ``readback_samples``: one second of samples; no check for an unbounded pump.
    * ``fault_samples``: 50 ms of periods, at least 3 (a reply late by a stall of the machine
      is a late sample; three in a row, or 50 ms, is a fault).
    * ``alarm_off_delay``: 1 s (a condition that flickers makes one alarm).
    * frozen detection's noise rule: on the twin (``twin``) ``noise_std`` is the scenario's
      flowmeter noise when there is some and every period reads a fresh noise sample (period ≥
      the scenario's dt), and the noise rule is off for a noiseless twin; against a real plant
      the chance of a repeated reading is estimated online (``estimate_noise``).
    """
    from scipy.signal import step

    a = sc.actuator
    model = sc.simulated_model
    d_max = sum(abs(s[0]) for s in sc.disturbance.sines) + sum(abs(s[1])
                                                              for s in sc.disturbance.steps)
    span_r = abs(sc.reference.high - sc.reference.low) or 1.0
    out: dict[str, Any] = {}
    g = model.dc_gain
    if math.isfinite(a.u_min) and math.isfinite(a.u_max) and math.isfinite(g):
        ys = sorted((g * (a.u_min - d_max), g * (a.u_max + d_max)))
        out["pv_min"], out["pv_max"] = ys[0] - 0.5 * span_r, ys[1] + 0.5 * span_r
        try:
            poles = model.poles
            slowest = max(1.0 / abs(p.real) for p in poles if p.real < 0)
        except ValueError:
            slowest = 100.0
        t = np.linspace(0.0, 10.0 * slowest, 4001)
        _, y = step((list(model.num), list(model.den)), T=t)
        slope = float(np.max(np.abs(np.diff(y)) / np.diff(t)))
        u_span = (a.u_max - a.u_min) + 2 * d_max
        noise = 6.0 * math.sqrt(2.0) * sc.measurement_noise_std / period
        out["pv_rate_max"] = 2.0 * (slope * u_span + noise) + 1e-9
    out["frozen_samples"] = math.ceil((2.0 * model.dead_time + 1.0) / period)
    out["u_safe"] = min(max(0.0, a.u_min), a.u_max)
    out["recover_samples"] = 1
    if math.isfinite(a.u_min) and math.isfinite(a.u_max):
        ramp = a.rate_max * period if a.rate_max is not None else 0.0
        out["readback_tolerance"] = 0.02 * (a.u_max - a.u_min) + ramp
    out["readback_samples"] = max(1, math.ceil(1.0 / period))
    out["fault_samples"] = max(3, math.ceil(0.05 / period - 1e-9))
    out["alarm_off_delay"] = 1.0
    if not twin:
        out["estimate_noise"] = True
    elif sc.measurement_noise_std > 0 and period >= sc.run.dt * (1 - 1e-9):
        out["noise_std"] = float(sc.measurement_noise_std)
    return out


_LOOP_INTEGERS = {"frozen_samples", "recover_samples", "resume_samples", "readback_samples",
                  "fault_samples", "frozen_repeats"}
_LOOP_STRINGS = {"fault_reaction", "recovery", "initial_mode", "name"}


def _loop_config(sc: Scenario, period: float, top: TableReader, twin: bool) -> LoopConfig:
    values = derived_loop_defaults(sc, period, twin=twin)
    t = top.table("loop")
    for key in sorted(_LOOP_KEYS):
        if not t.has(key):
            continue
        if key in _LOOP_INTEGERS:
            values[key] = t.integer(key, 0)
        elif key in _LOOP_STRINGS:
            values[key] = t.string(key)
        elif key == "estimate_noise":
            values[key] = t.boolean(key, False)
        else:
            values[key] = t.number(key, allow_inf=True)
    t.done(tuple(sorted(_LOOP_KEYS)))
    return t.build(LoopConfig, period=period, **values)


def _io_config(top: TableReader) -> IOConfig:
    t = top.table("io")
    vals: dict[str, Any] = {key: t.positive(key) for key in
                            ("timeout", "connect_timeout", "backoff_min", "backoff_max")}
    if t.has("drop_after"):
        vals["drop_after"] = t.integer("drop_after", 3, minimum=1)
    t.done(tuple(sorted(_IO_KEYS)))
    io = t.build(IOConfig, **vals)
    if not io.backoff_min <= io.backoff_max <= 0.5:
        raise ConfigError(f"{t.where()}: backoff_min ({io.backoff_min!r}) <= backoff_max "
                          f"({io.backoff_max!r}) <= 0.5 s is required")
    return io


def parse_health(top: TableReader) -> HealthConfig:
    """The ``[health]`` table (every key optional; the defaults of :class:`HealthConfig`)."""
    t = top.table("health")
    keys = tuple(f.name for f in fields(HealthConfig))
    vals: dict[str, Any] = {}
    for key in keys:
        if not t.has(key):
            continue
        if key == "enabled":
            vals[key] = t.boolean(key, True)
        elif key == "decimation":
            vals[key] = t.integer(key, 1, minimum=1)
        else:
            vals[key] = t.number(key)
    t.done(keys)
    return t.build(HealthConfig, **vals)


def is_runtime_config(path: str) -> bool:
    """Whether ``path`` is a TOML file with a ``[runtime]`` table."""
    p = Path(path)
    if not p.is_file():
        return False
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False
    return isinstance(doc.get("runtime"), dict)


def build_settings(target: str | None, *, plant: str | None = None,
                   controller: str | None = None, period: float | None = None,
                   duration: float | None = None, clock: str | None = None,
                   speed: float | None = None, faults: str | None = None,
                   out: str | None = None, watchdog: float | None = None,
                   connect_timeout: float | None = None,
                   priority: str | None = None, serve: str | None = None,
                   hmi: str | None = None, users: str | None = None, pki: str | None = None,
                   insecure: bool | None = None) -> RunSettings:
    """Resolve a run from SCENARIO|CONFIG and the command-line flags (flags win).

    Raises
    ------
    ConfigError
        For any bad file, key, flag or combination (one line naming it).
    """
    doc: dict[str, Any] = {}
    base = Path.cwd()
    source = "<command line>"
    scenario_ref: str | None = None
    if target is not None and is_runtime_config(target):
        source = target
        base = Path(target).resolve().parent
        doc = tomllib.loads(Path(target).read_text(encoding="utf-8"))
    elif target is not None:
        scenario_ref = target
    top = TableReader(doc, source)
    rt = top.table("runtime")

    def rel(v: str | None, must_exist: bool = True) -> str | None:
        """A CONFIG's relative path is relative to the CONFIG (built-in names stay names)."""
        if v is None or Path(v).is_absolute() or source == "<command line>":
            return v
        cand = base / v
        return str(cand) if cand.exists() or not must_exist else v

    # the file's [runtime] values, every key read and checked; a flag then wins over it
    f_scenario = rt.string("scenario")
    f_plant = rt.string("plant")
    f_controller = rt.string("controller")
    f_period = rt.positive("period")
    f_speed = rt.positive("speed")
    f_watchdog = rt.nonnegative("watchdog")
    f_connect = rt.positive("connect_timeout")
    f_priority = rt.choice("priority", "fifo", PRIORITIES)
    f_duration = rt.nonnegative("duration")
    f_clock = rt.choice("clock", "realtime", CLOCKS)
    f_faults = rt.string("faults")
    f_out = rt.string("out")
    f_units = (rt.string("pv_unit") or "", rt.string("cv_unit") or "")
    f_serve, f_hmi = rt.string("serve"), rt.string("hmi")
    f_users, f_pki = rt.string("users"), rt.string("pki")
    f_insecure = rt.boolean("insecure", False)
    rt.done(tuple(sorted(_RUNTIME_KEYS)))

    if scenario_ref is None and f_scenario is not None:
        scenario_ref = rel(f_scenario)
    sc = load_scenario(scenario_ref or DEFAULT_SCENARIO)
    scenario_given = scenario_ref is not None

    plant_s = plant if plant is not None else (f_plant or "twin")
    scheme, _, _ = parse_plant(plant_s, "--plant" if plant is not None else rt.name("plant"))

    kind = controller or f_controller or sc.controller.kind or DEFAULT_KIND
    params: dict[str, Any] = {}
    if kind == sc.controller.kind:
        params.update(sc.controller.params)
    if top.has("controller"):
        params.update(top.table("controller").data)  # checked by the kind's builder

    def flag_positive(flag: str, v: float | None, from_file: float | None) -> float | None:
        if v is None:
            return from_file
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{flag} must be a positive number, got {v!r}")
        return v

    per = flag_positive("--period", period, f_period) or sc.run.dt
    spd = flag_positive("--speed", speed, f_speed) or 1.0
    if scheme != "twin" and spd != 1.0 and not _loopback(plant_s):
        raise ConfigError(f"--speed acts on a twin only (a plant's time is its own), got "
                          f"{spd!r} with the plant {plant_s!r}")
    if watchdog is not None and not (math.isfinite(watchdog) and watchdog >= 0):
        raise ConfigError(f"--watchdog must be a number >= 0 [s] (0: off), got {watchdog!r}")
    wd_s = watchdog if watchdog is not None else (f_watchdog if f_watchdog is not None else 1.0)
    wd = None if wd_s == 0 else float(wd_s)
    conn = flag_positive("--connect-timeout", connect_timeout, f_connect) or 10.0
    prio = priority or f_priority
    if prio not in PRIORITIES:
        raise ConfigError(f"--priority must be one of {list(PRIORITIES)}, got {prio!r}")
    if duration is not None and not (math.isfinite(duration) and duration >= 0):
        raise ConfigError(f"--duration must be a number >= 0 [s], got {duration!r}")
    if duration is None:
        duration = f_duration
    if duration is None:
        duration = sc.run.duration if scenario_given else 0.0
    cycles = None if duration == 0 else max(1, round(duration / per))

    clk = clock or f_clock
    if clk not in CLOCKS:
        raise ConfigError(f"--clock must be one of {list(CLOCKS)}, got {clk!r}")
    if clk == "lockstep" and scheme != "twin":
        raise ConfigError(f"--clock lockstep needs the embedded twin (--plant twin), got "
                          f"{plant_s!r}")
    if clk == "lockstep" and cycles is None:
        raise ConfigError("--clock lockstep needs a finite --duration")
    fault_file = faults or rel(f_faults)
    schedule = None
    if fault_file is not None:
        if scheme != "twin":
            raise ConfigError(f"--faults acts on the embedded twin (--plant twin); for the "
                              f"plant {plant_s!r} give it to 'gluedose twin --faults'")
        schedule = load_faults(fault_file)
        if clk == "lockstep" and schedule.has_link_faults:
            raise ConfigError(f"{fault_file}: link-down and slow faults need --clock realtime "
                              "(lockstep reaches the twin in-process)")
    out_dir = Path(out or rel(f_out, must_exist=False) or DEFAULT_OUT)

    hist = _historian_config(top, sc, out_dir, base if source != "<command line>" else None)
    if (hmi or f_hmi) is not None and hist.url is not None and \
            parse_url(hist.url)[0] != "sqlite":
        raise ConfigError(f"{source}: [runtime] hmi needs a SQLite historian (its trend reads "
                          f"the file); [historian] url is {hist.url!r}")
    svc = _services(serve or f_serve, hmi or f_hmi, users or rel(f_users), pki or
                    rel(f_pki, must_exist=False), f_insecure if insecure is None else insecure)
    loop = _loop_config(sc, per, top, twin=scheme == "twin")
    io = _io_config(top)
    tags = _tags(top)
    health = parse_health(top)
    top.done(tuple(sorted(_TOP)))
    settings = RunSettings(
        scenario=sc, scenario_given=scenario_given, plant=plant_s, kind=kind, params=params,
        period=per, cycles=cycles, clock=clk, speed=spd, faults=schedule, watchdog=wd,
        out=out_dir, loop=loop, io=io, tags=tags, source=source,
        scenario_ref=scenario_ref or DEFAULT_SCENARIO, connect_timeout=conn, priority=prio,
        pv_unit=f_units[0], cv_unit=f_units[1], historian=hist, health=health, **svc,
    )
    if clk == "realtime" and not settings.io_timeout < per / spd:
        raise ConfigError(f"{source}: [io].timeout ({settings.io_timeout!r} s) must be shorter "
                          f"than the wall period ({per / spd!r} s)")
    return settings


def _historian_config(top: TableReader, sc: Scenario, out_dir: Path,
                      base: Path | None) -> HistorianConfig:
    """The ``[historian]`` table, its deviations defaulted from the scenario's noise and spans.

    The spool of a PostgreSQL historian defaults to ``DIR/historian-spool.sqlite``.
    """
    cfg = parse_historian(top.table("historian"), base)
    pv_span = max(abs(sc.reference.high), abs(sc.reference.low))
    a = sc.actuator
    cv_span = a.u_max - a.u_min if math.isfinite(a.u_max - a.u_min) else 0.0
    noise = sc.measurement_noise_std
    defaults = default_deviations(noise, pv_span if pv_span > 0 else 1.0,
                                  cv_span if cv_span > 0 else 1.0)
    cfg = cfg.with_defaults(defaults)
    if cfg.spool is None:
        cfg = HistorianConfig(url=cfg.url, retain_raw=cfg.retain_raw, retain=cfg.retain,
                              buffer_rows=cfg.buffer_rows, deviations=cfg.deviations,
                              plant=cfg.plant, line=cfg.line,
                              spool=str(out_dir / "historian-spool.sqlite"))
    return cfg
