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
    watchdog = 1.0                   # embedded twin's watchdog [s]
    out = "gluedose-run"

    [controller]                     # parameters of the kind
    [loop]                           # LoopConfig: pv_min, pv_max, pv_rate_max, frozen_samples,
                                     # frozen_tolerance, frozen_output_move, sp_min, sp_max,
                                     # sp_rate_max, u_safe, u_substitute, fault_reaction,
                                     # recovery, recover_samples, resume_samples,
                                     # readback_tolerance, readback_samples, initial_mode, name
    [io]                             # timeout, connect_timeout, backoff_min, backoff_max,
                                     # drop_after
    [opcua.pv]   node = "ns=3;s=\\"DB_Glue\\".\\"Flow\\"", type = "Double", scale = 1, offset = 0
    [opcua.cv]   node = "...", type = "Float"
    [opcua.readback]                 optional: the pump's actual value (a VFD's frequency),
                                     checked against the command (status cv_readback)
    [opcua.y_true] / [opcua.watchdog]  optional diagnostics (the twin serves all three)
    [modbus]     device_id = 1
    [modbus.pv]  address = 0, table = "holding", encoding = "float32", word_order = "big",
                 scale = 1, offset = 0
    [modbus.cv]  address = 10, ...

Relative paths (scenario, faults, out) are relative to the CONFIG file. Command-line flags
override the file. Every unknown table or key, wrong type or bad value is a ConfigError naming
the file, the key and the value. Loop defaults the file leaves out are derived from the scenario
(:func:`derived_loop_defaults`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from gluedose._tables import TableReader
from gluedose.blocks._loop import LoopConfig
from gluedose.errors import ConfigError
from gluedose.runtime._faults import FaultSchedule, load_faults
from gluedose.runtime._tags import (
    MODBUS_ENCODINGS,
    MODBUS_TABLES,
    OPCUA_TYPES,
    WORD_ORDERS,
    ModbusTag,
    ModbusTags,
    OpcuaTag,
    OpcuaTags,
    check_scale,
)
from gluedose.runtime._twin_server import TWIN_MODBUS_TAGS, TWIN_OPCUA_TAGS
from gluedose.simulation import Scenario, load_scenario

IO_BUDGET = 0.9  # a cycle's read and write end by this fraction of the wall period
DEFAULT_SCENARIO = "plant-scale-noise"
DEFAULT_KIND = "improved"
DEFAULT_OUT = "gluedose-run"
CLOCKS = ("realtime", "lockstep")
_RUNTIME_KEYS = {"scenario", "plant", "controller", "period", "duration", "clock", "speed",
                 "faults", "watchdog", "out"}
_TOP = {"runtime", "controller", "loop", "io", "opcua", "modbus"}
_LOOP_KEYS = {f.name for f in fields(LoopConfig)} - {"period"}
_IO_KEYS = {"timeout", "connect_timeout", "backoff_min", "backoff_max", "drop_after"}
_OPCUA_TAG_KEYS = {"node", "type", "scale", "offset"}
_MODBUS_TAG_KEYS = {"address", "table", "encoding", "word_order", "scale", "offset"}
_SIGNALS: tuple[str, ...] = ("pv", "cv", "y_true", "watchdog", "readback")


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
    watchdog: float
    out: Path
    loop: LoopConfig
    io: IOConfig
    opcua: OpcuaTags
    modbus: ModbusTags
    source: str

    @property
    def io_timeout(self) -> float:
        """Bound of each read and each write [wall s] (default 0.6 × the wall period).

        A cycle's I/O also shares one budget: the write must end 0.9 periods after the cycle
        started (:data:`IO_BUDGET`), so the next cycle always starts on time.
        """
        wall_period = self.period / self.speed
        return self.io.timeout if self.io.timeout is not None else 0.6 * wall_period


def parse_plant(text: str, where: str = "--plant") -> tuple[str, str, int]:
    """``twin`` | ``opc.tcp://HOST:PORT[/path]`` | ``modbus://HOST:PORT`` → (scheme, host, port)."""
    if text == "twin":
        return "twin", "", 0
    try:
        u = urlsplit(text)
        port = u.port
    except ValueError:
        port, u = None, None
    if u is None or u.scheme not in ("opc.tcp", "modbus") or not u.hostname or port is None:
        raise ConfigError(f"{where} {text!r}: expected twin, opc.tcp://HOST:PORT or "
                          "modbus://HOST:PORT")
    return u.scheme, u.hostname, port


def _opcua_tag(t: TableReader, default_type: str) -> OpcuaTag:
    t.required("node")
    node = t.string("node")
    scale = t.number("scale", 1.0)
    tag = OpcuaTag(str(node), t.choice("type", default_type, OPCUA_TYPES),
                   check_scale(t.name("scale"), scale), t.number("offset", 0.0))
    t.done(tuple(sorted(_OPCUA_TAG_KEYS)))
    return tag


def _modbus_tag(t: TableReader, name: str, default_encoding: str) -> ModbusTag:
    t.required("address")
    addr = t.integer("address", 0)
    if not 0 <= addr <= 65535:
        raise ConfigError(f"{t.name('address')} must be in 0..65535, got {addr!r}")
    tag = ModbusTag(addr, t.choice("table", "holding", MODBUS_TABLES),
                    t.choice("encoding", default_encoding, tuple(MODBUS_ENCODINGS)),
                    t.choice("word_order", "big", WORD_ORDERS),
                    check_scale(t.name("scale"), t.number("scale", 1.0)),
                    t.number("offset", 0.0))
    t.done(tuple(sorted(_MODBUS_TAG_KEYS)))
    if name == "cv" and tag.table != "holding":
        raise ConfigError(f"{t.name('table')}: the output must be a holding register, got "
                          f"{tag.table!r}")
    return tag


def _sub(t: TableReader, key: str) -> TableReader | None:
    return t.table(key) if t.has(key) else None


def _tags(top: TableReader) -> tuple[OpcuaTags, ModbusTags]:
    if not top.has("opcua"):
        ua_tags = OpcuaTags(OpcuaTag(TWIN_OPCUA_TAGS["pv"]), OpcuaTag(TWIN_OPCUA_TAGS["cv"]),
                            y_true=OpcuaTag(TWIN_OPCUA_TAGS["y_true"]),
                            watchdog=OpcuaTag(TWIN_OPCUA_TAGS["watchdog"], "Boolean"),
                            readback=OpcuaTag(TWIN_OPCUA_TAGS["pump"]))
    else:
        t = top.table("opcua")
        t.required("pv", "cv")
        y_true, watchdog, rb = _sub(t, "y_true"), _sub(t, "watchdog"), _sub(t, "readback")
        ua_tags = OpcuaTags(_opcua_tag(t.table("pv"), "Double"),
                            _opcua_tag(t.table("cv"), "Double"),
                            None if y_true is None else _opcua_tag(y_true, "Double"),
                            None if watchdog is None else _opcua_tag(watchdog, "Boolean"),
                            None if rb is None else _opcua_tag(rb, "Double"))
        t.done(_SIGNALS)
    if not top.has("modbus"):
        mb_tags = ModbusTags(ModbusTag(TWIN_MODBUS_TAGS["pv"]), ModbusTag(TWIN_MODBUS_TAGS["cv"]),
                             device_id=1, y_true=ModbusTag(TWIN_MODBUS_TAGS["y_true"]),
                             watchdog=ModbusTag(TWIN_MODBUS_TAGS["watchdog"], encoding="uint16"),
                             readback=ModbusTag(TWIN_MODBUS_TAGS["pump"]))
    else:
        t = top.table("modbus")
        t.required("pv", "cv")
        dev = t.integer("device_id", 1)
        if not 0 <= dev <= 247:
            raise ConfigError(f"{t.name('device_id')} must be in 0..247, got {dev!r}")
        y_true, watchdog, rb = _sub(t, "y_true"), _sub(t, "watchdog"), _sub(t, "readback")
        mb_tags = ModbusTags(
            _modbus_tag(t.table("pv"), "pv", "float32"),
            _modbus_tag(t.table("cv"), "cv", "float32"), dev,
            None if y_true is None else _modbus_tag(y_true, "y_true", "float32"),
            None if watchdog is None else _modbus_tag(watchdog, "watchdog", "uint16"),
            None if rb is None else _modbus_tag(rb, "readback", "float32"))
        t.done((*_SIGNALS, "device_id"))
    return ua_tags, mb_tags


def derived_loop_defaults(sc: Scenario, period: float) -> dict[str, Any]:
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
    return out


def _loop_config(sc: Scenario, period: float, top: TableReader) -> LoopConfig:
    values = derived_loop_defaults(sc, period)
    t = top.table("loop")
    for key in sorted(_LOOP_KEYS):
        if not t.has(key):
            continue
        if key in ("frozen_samples", "recover_samples", "resume_samples", "readback_samples"):
            values[key] = t.integer(key, 0)
        elif key in ("fault_reaction", "recovery", "initial_mode", "name"):
            values[key] = t.string(key)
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
                   out: str | None = None, watchdog: float | None = None) -> RunSettings:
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
    f_watchdog = rt.positive("watchdog")
    f_duration = rt.nonnegative("duration")
    f_clock = rt.choice("clock", "realtime", CLOCKS)
    f_faults = rt.string("faults")
    f_out = rt.string("out")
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
    wd = flag_positive("--watchdog", watchdog, f_watchdog) or 1.0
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

    loop = _loop_config(sc, per, top)
    io = _io_config(top)
    ua_tags, mb_tags = _tags(top)
    top.done(tuple(sorted(_TOP)))
    settings = RunSettings(
        scenario=sc, scenario_given=scenario_given, plant=plant_s, kind=kind, params=params,
        period=per, cycles=cycles, clock=clk, speed=spd, faults=schedule, watchdog=wd,
        out=out_dir, loop=loop, io=io, opcua=ua_tags, modbus=mb_tags, source=source,
    )
    if clk == "realtime" and not settings.io_timeout < per / spd:
        raise ConfigError(f"{source}: [io].timeout ({settings.io_timeout!r} s) must be shorter "
                          f"than the wall period ({per / spd!r} s)")
    return settings
