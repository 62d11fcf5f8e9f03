"""The line's twin: the line's physics served as a PLC's tag list (``gluedose twin LINE``).

The plant is :class:`~gluedose.line.LinePlant` — the physics ``gluedose line`` runs, with the
scenario's faults — behind a tag list as a line's PLC exposes it: a folder per device, each
variable typed and carrying its engineering unit (OPC UA ``EngineeringUnits``, UNECE codes).
Node ids are ``ns=2;s=<Folder>.<Variable>``; ``<L>`` is ``Surface`` or ``Core``, ``<M>`` a raw
material (``Adhesive``, ``CuringAgent``, ``WaterproofAgent``, ``CuringBufferAgent``, ``Water``):

==========================  ===========================================  =======  =========
folder                      variables                                    type     unit
==========================  ===========================================  =======  =========
``Belt<L>``                 ``LoadCell``, ``EncoderPosition``,           Double   kg/m, m,
                            ``EncoderSpeed``                                      m/s
``Pump<L>``                 ``FrequencyCommand`` (write), ``Frequency``  Double   Hz
``Flowmeter<L>``            ``MassFlow``                                 Double   kg/s
``Case<L>``                 ``Level``, ``ResinSolids`` (the station's    Double   kg, %
                            books), ``AgitatorRunning``                  Boolean
``Barrel<L><M>``            ``DetectorSetpoint`` (write), ``LevelDetector``,  Double  kg
                            ``Empty``                                    Boolean
``ThrottleValve<L><M>``     ``Open`` (write), ``Closed`` (feedback)      Boolean
``BallValve<L><M>``,        ``Open`` (write)                             Boolean
``WasteValve<L><M>``
``Tank<M>``                 ``Level``, ``Empty``                         Double,  kg
                                                                         Boolean
``Line``                    ``Time`` (plant time since the belts         Double   s
                            started), ``Sample``
==========================  ===========================================  =======  =========

Plant time: in realtime it starts at the first write or the first read of a weigher or a
flowmeter (a program's first period; the line rests before) and runs
``speed`` times wall time; a read or a write first brings the plant to the present, sample by
sample (the flow-loop sample ``[run].dt``), so a command takes effect from the next sample. In
lockstep (:meth:`LineTwin.advance_to`) it moves only when told.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

from gluedose.errors import ConfigError, MissingDependency
from gluedose.line import LineScenario
from gluedose.line._dosing import OPERATING_HZ
from gluedose.line._plant import LinePlant
from gluedose.line._recipe import RAW_MATERIALS
from gluedose.line._sequencer import N_MAT, CaseCommands

log = logging.getLogger(__name__)

__all__ = ["LINE_NAMESPACE", "LineTag", "LineTwin", "LineTwinServer", "line_tags"]

LINE_NAMESPACE = "urn:gluedose:line-twin"
#: UNECE Recommendation 20 codes of the units used (OPC UA EUInformation.UnitId)
UNECE = {"kg": ("KGM", 4933453), "kg/m": ("KL", 19276), "m": ("MTR", 5067858),
         "m/s": ("MTS", 5067859), "Hz": ("HTZ", 4740186), "kg/s": ("KGS", 4933459),
         "%": ("P1", 20529), "s": ("SEC", 5457219)}


def camel(name: str) -> str:
    """``curing_agent`` → ``CuringAgent``."""
    return "".join(p.capitalize() for p in name.split("_"))


@dataclass(frozen=True, slots=True)
class LineTag:
    """One variable of the tag list: node name (``Folder.Variable``), type, unit, direction."""

    name: str
    type: str
    unit: str = ""
    writable: bool = False
    description: str = ""

    @property
    def folder(self) -> str:
        """The device folder."""
        return self.name.split(".")[0]

    @property
    def node(self) -> str:
        """The OPC UA node id."""
        return f"ns=2;s={self.name}"


def line_tags(layers: list[str]) -> list[LineTag]:
    """The tag list of a line with ``layers`` (module docstring)."""
    d, b = "Double", "Boolean"
    out: list[LineTag] = []
    for layer in layers:
        L = camel(layer)
        out += [
            LineTag(f"Belt{L}.LoadCell", d, "kg/m", description="weighing sensor: belt load"),
            LineTag(f"Belt{L}.EncoderPosition", d, "m", description="belt encoder: travel"),
            LineTag(f"Belt{L}.EncoderSpeed", d, "m/s", description="belt encoder: speed"),
            LineTag(f"Pump{L}.FrequencyCommand", d, "Hz", True, "inverter setpoint, 0–50 Hz"),
            LineTag(f"Pump{L}.Frequency", d, "Hz", description="inverter output frequency"),
            LineTag(f"Flowmeter{L}.MassFlow", d, "kg/s", description="glue mass flow"),
            LineTag(f"Case{L}.Level", d, "kg", description="glue mixing case content"),
            LineTag(f"Case{L}.ResinSolids", d, "%", description="resin solids of the glue in "
                    "the case (the station's batch books)"),
            LineTag(f"Case{L}.Agitator", b, "", True, "agitator on"),
            LineTag(f"Case{L}.AgitatorRunning", b, "", description="agitator running feedback"),
        ]
        for m in RAW_MATERIALS:
            M = camel(m)
            out += [
                LineTag(f"Barrel{L}{M}.DetectorSetpoint", d, "kg", True,
                        "quantitative barrel: the level detector's set quantity"),
                LineTag(f"Barrel{L}{M}.LevelDetector", b, description="level detector tripped"),
                LineTag(f"Barrel{L}{M}.Empty", b, description="barrel-empty switch"),
                LineTag(f"ThrottleValve{L}{M}.Open", b, "", True, "fill valve open command"),
                LineTag(f"ThrottleValve{L}{M}.Closed", b, description="fill valve closed "
                        "feedback"),
                LineTag(f"BallValve{L}{M}.Open", b, "", True, "release to the case"),
                LineTag(f"WasteValve{L}{M}.Open", b, "", True, "drain to waste"),
            ]
    for m in RAW_MATERIALS:
        M = camel(m)
        out += [LineTag(f"Tank{M}.Level", d, "kg", description="raw-material tank content"),
                LineTag(f"Tank{M}.Empty", b, description="tank empty switch")]
    out += [LineTag("Line.Time", d, "s", description="plant time since the belts started"),
            LineTag("Line.Sample", d, "", description="flow-loop sample of the plant")]
    return out


class LineTwin:
    """The line's physics behind the tag list (module docstring).

    Parameters
    ----------
    sc : LineScenario
        The line (its faults and refills included).
    lockstep : bool
        Plant time moves only through :meth:`advance_to`.
    speed : float
        Realtime: plant time per wall time, > 0.
    wall : callable
        Monotonic wall clock [s] (injectable for tests).
    """

    def __init__(self, sc: LineScenario, *, lockstep: bool = False, speed: float = 1.0,
                 wall: Callable[[], float] = time.monotonic) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise ConfigError(f"--speed must be > 0, got {speed!r}")
        self.sc = sc
        self.scenario = sc
        self.plant = LinePlant(sc)
        self.lockstep = lockstep
        self.speed = speed
        self._wall = wall
        self._wall0: float | None = None
        self.layers = [ly.name for ly in sc.layers]
        self.tags = line_tags(self.layers)
        self.by_name = {t.name: t for t in self.tags}
        n = len(self.layers)
        self._setpoints = [[0.0] * N_MAT for _ in range(n)]
        self._throttle = [[False] * N_MAT for _ in range(n)]
        self._ball = [[False] * N_MAT for _ in range(n)]
        self._waste = [[False] * N_MAT for _ in range(n)]
        self._agitator = [True] * n
        self._hz = dict.fromkeys(self.layers, OPERATING_HZ)
        self.reads = 0
        self.writes = 0
        self._readers = self._read_map()

    # -- time --------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Plant time since the belts started [s]."""
        return self.plant.g * self.plant.clock.dt

    def advance_to(self, t: float) -> None:
        """Move the plant to plant time ``t`` [s] (whole samples; never past the run)."""
        p = self.plant
        dt, last = p.clock.dt, p.clock.total
        while p.g < last and (p.g + 1) * dt <= t + 1e-9:
            p.advance()

    def catch_up(self) -> None:
        """Bring the plant to the present (realtime; the plant moves on between requests)."""
        self._catch_up()

    def _catch_up(self) -> None:
        if self.lockstep or self._wall0 is None:
            return
        self.advance_to(self.speed * (self._wall() - self._wall0))

    # -- the tag list ------------------------------------------------------------------------
    def _read_map(self) -> dict[str, Callable[[], Any]]:
        p = self.plant
        out: dict[str, Callable[[], Any]] = {}
        for c, n in enumerate(self.layers):
            L = camel(n)
            for var, what in (("LoadCell", "load"), ("EncoderPosition", "position"),
                              ("EncoderSpeed", "speed")):
                out[f"Belt{L}.{var}"] = partial(self._belt, n, what)
            out[f"Pump{L}.FrequencyCommand"] = partial(self._hz.__getitem__, n)
            out[f"Pump{L}.Frequency"] = partial(self._frequency, n)
            out[f"Flowmeter{L}.MassFlow"] = partial(p.flowmeter, n)
            out[f"Case{L}.Level"] = partial(p.case_mass, n)
            out[f"Case{L}.ResinSolids"] = partial(self._resin_solids, n)
            out[f"Case{L}.Agitator"] = partial(self._agitator.__getitem__, c)
            out[f"Case{L}.AgitatorRunning"] = partial(self._sensed, c, "agitator_running", None)
            for i, m in enumerate(RAW_MATERIALS):
                M = camel(m)
                out[f"Barrel{L}{M}.DetectorSetpoint"] = partial(self._setpoints[c].__getitem__,
                                                                i)
                out[f"Barrel{L}{M}.LevelDetector"] = partial(self._sensed, c, "full", i)
                out[f"Barrel{L}{M}.Empty"] = partial(self._sensed, c, "barrel_empty", i)
                out[f"ThrottleValve{L}{M}.Open"] = partial(self._throttle[c].__getitem__, i)
                out[f"ThrottleValve{L}{M}.Closed"] = partial(self._sensed, c, "valve_closed", i)
                out[f"BallValve{L}{M}.Open"] = partial(self._ball[c].__getitem__, i)
                out[f"WasteValve{L}{M}.Open"] = partial(self._waste[c].__getitem__, i)
        for i, m in enumerate(RAW_MATERIALS):
            M = camel(m)
            out[f"Tank{M}.Level"] = partial(self._tank, i)
            out[f"Tank{M}.Empty"] = partial(self._sensed, 0, "tank_empty", i)
        out["Line.Time"] = lambda: self.time
        out["Line.Sample"] = lambda: float(p.g)
        return out

    def _belt(self, name: str, what: str) -> float:
        b = self.plant.belt(name)
        return math.nan if b is None else float(getattr(b, what))

    def _frequency(self, name: str) -> float:
        return OPERATING_HZ + self.plant.pumps[name].command

    def _resin_solids(self, name: str) -> float:
        return 100.0 * (self.plant.case_resin_solids_fraction(name) or math.nan)

    def _tank(self, i: int) -> float:
        return float(self.plant.tank_contents[i])

    def _sensed(self, c: int, field: str, i: int | None) -> bool:
        v = getattr(self._sense(c), field)
        return bool(v if i is None else v[i])

    def _sense(self, c: int) -> Any:
        p = self.plant
        t = max(p.clock.time(p.g), 0.0)
        t = math.floor(t / self.sc.run.station_step + 1e-9) * self.sc.run.station_step
        return p.sensors(c, t, self._setpoints[c])

    def read(self, names: list[str]) -> list[Any]:
        """The values of ``names`` now (the plant brought to the present first)."""
        if self._wall0 is None and any(n.startswith(("Belt", "Flowmeter")) for n in names):
            self._wall0 = self._wall()  # a program's first period: plant time starts
        self._catch_up()
        self.reads += 1
        return [self._readers[n]() for n in names]

    def write(self, name: str, value: Any) -> None:
        """Write one variable (KeyError: unknown; ConfigError: read-only or a bad value)."""
        tag = self.by_name[name]
        if not tag.writable:
            raise ConfigError(f"{name} is read-only")
        if self._wall0 is None:
            self._wall0 = self._wall()  # plant time starts at the first write or weigher read
        self._catch_up()
        self.writes += 1
        folder = name.split(".")[0]
        for c, n in enumerate(self.layers):
            L = camel(n)
            if folder == f"Pump{L}":
                hz = float(value)
                if not math.isfinite(hz):
                    raise ConfigError(f"{name}: not a number: {value!r}")
                self._hz[n] = hz
                self.plant.pump(n, min(max(hz, 0.0), 50.0) - OPERATING_HZ)
                return
            if folder == f"Case{L}":
                self._agitator[c] = bool(value)
            for i, m in enumerate(RAW_MATERIALS):
                M = camel(m)
                if folder == f"Barrel{L}{M}":
                    sp = float(value)
                    if not (math.isfinite(sp) and sp >= 0):
                        raise ConfigError(f"{name}: a set quantity >= 0 kg, got {value!r}")
                    self._setpoints[c][i] = sp
                for key, flags in (("ThrottleValve", self._throttle), ("BallValve", self._ball),
                                   ("WasteValve", self._waste)):
                    if folder == f"{key}{L}{M}":
                        flags[c][i] = bool(value)
        self.plant.station_commands([
            CaseCommands(tuple(self._setpoints[c]), tuple(self._throttle[c]),
                         tuple(self._ball[c]), tuple(self._waste[c]),
                         agitator=self._agitator[c])
            for c in range(len(self.layers))])

    def report(self) -> dict[str, Any]:
        """What the twin did (twin.json)."""
        return {"scenario": self.sc.name, "plant_time_s": self.time, "samples": self.plant.g,
                "reads": self.reads, "writes": self.writes, "speed": self.speed,
                "faults": [{"kind": f.kind, "layer": f.layer, "material": f.material,
                            "start": f.start, "end": None if math.isinf(f.end) else f.end,
                            "value": f.value} for f in self.sc.faults],
                "tags": len(self.tags)}


class LineTwinServer:
    """Serve a :class:`LineTwin` over OPC UA on loopback (a folder per device)."""

    def __init__(self, twin: LineTwin, opcua: tuple[str, int]) -> None:
        self.twin = twin
        self.opcua = opcua
        self._ua: Any = None

    @property
    def opcua_url(self) -> str:
        """The endpoint URL."""
        return f"opc.tcp://{self.opcua[0]}:{self.opcua[1]}/"

    async def start(self) -> None:
        """Build the address space and start serving."""
        try:
            from asyncua import ua as _ua
            from asyncua.server.server import Server
        except ImportError as e:
            raise MissingDependency("asyncua is missing: pip install gluedose") from e
        ua: Any = _ua
        logging.getLogger("asyncua").setLevel(logging.ERROR)
        logging.getLogger("asyncua.server.server").setLevel(logging.CRITICAL)
        srv = Server()
        await srv.init()
        srv.set_endpoint(self.opcua_url)
        srv.set_server_name(f"gluedose line twin {self.twin.sc.name}")
        srv.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        idx = await srv.register_namespace(LINE_NAMESPACE)
        line = await srv.nodes.objects.add_object(ua.NodeId.from_string(f"ns={idx};s=LinePLC"),
                                                  "LinePLC")
        folders: dict[str, Any] = {}
        twin = self.twin
        vtypes = {"Double": ua.VariantType.Double, "Boolean": ua.VariantType.Boolean}
        for tag in twin.tags:
            if tag.folder not in folders:
                folders[tag.folder] = await line.add_folder(
                    ua.NodeId.from_string(f"ns={idx};s={tag.folder}"), tag.folder)
            vt = vtypes[tag.type]
            init = 0.0 if tag.type == "Double" else False
            node = await folders[tag.folder].add_variable(
                ua.NodeId.from_string(f"ns={idx};s={tag.name}"), tag.name.split(".")[1],
                ua.Variant(init, vt))
            if tag.unit:
                code, uid = UNECE.get(tag.unit, ("", -1))
                eu = ua.EUInformation(NamespaceUri="http://www.opcfoundation.org/UA/units/un/"
                                      "cefact", UnitId=uid,
                                      DisplayName=ua.LocalizedText(tag.unit),
                                      Description=ua.LocalizedText(code))
                await node.add_property(idx, "EngineeringUnits", eu,
                                        datatype=ua.NodeId(ua.ObjectIds.EUInformation))
            if tag.description:
                await node.write_attribute(ua.AttributeIds.Description, ua.DataValue(
                    ua.Variant(ua.LocalizedText(tag.description),
                               ua.VariantType.LocalizedText)))
            srv.set_attribute_value_callback(node.nodeid, self._getter(tag.name, vt, ua))
            if tag.writable:
                await node.set_writable()
                srv.set_attribute_value_setter(node.nodeid, self._setter(tag.name))
        await srv.start()
        self._ua = srv
        gc.collect()
        gc.freeze()
        log.info("line twin OPC UA on %s", self.opcua_url)

    def _getter(self, name: str, vt: Any, ua: Any) -> Callable[[Any, Any], Any]:
        twin = self.twin

        def cb(_nodeid: Any, _attr: Any) -> Any:
            return ua.DataValue(ua.Variant(twin.read([name])[0], vt))
        return cb

    def _setter(self, name: str) -> Callable[[Any, Any, Any], None]:
        twin = self.twin

        def on_write(node: Any, attr: Any, dv: Any) -> None:
            v = dv.Value.Value if dv.Value is not None else None
            try:
                twin.write(name, v)
            except (ConfigError, TypeError, ValueError) as exc:
                log.warning("write %s = %r refused: %s", name, v, exc)
                return
            node.attributes[attr].value = dv
        return on_write

    async def stop(self) -> None:
        """Stop serving (bounded)."""
        if self._ua is not None:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._ua.stop(), 2.0)


class TagLineIO:
    """The line program's I/O over the tag list: reads from this period's fetched values,
    writes queued for the period's write call (:class:`~gluedose.line.LineIO`).

    Parameters
    ----------
    layers : list of str
        The line's layers, in the scenario's order.
    """

    def __init__(self, layers: list[str]) -> None:
        self.layers = layers
        self.values: dict[str, Any] = {}
        self.writes: dict[str, Any] = {}
        self.failed: set[str] = set()  # not read this period (the last values stay)
        L = {n: camel(n) for n in layers}
        self.loop_names = [f"{f}{L[n]}.{v}" for n in layers for f, v in (
            ("Belt", "LoadCell"), ("Belt", "EncoderPosition"), ("Belt", "EncoderSpeed"),
            ("Flowmeter", "MassFlow"))]
        self.books_names = [f"Case{L[n]}.ResinSolids" for n in layers]
        self.station_names = [f"Case{L[n]}.Level" for n in layers] + \
            [f"Case{L[n]}.AgitatorRunning" for n in layers] + \
            [f"{f}{L[n]}{camel(m)}.{v}" for n in layers for m in RAW_MATERIALS
             for f, v in (("Barrel", "LevelDetector"), ("Barrel", "Empty"),
                          ("ThrottleValve", "Closed"))] + \
            [f"Tank{camel(m)}.{v}" for m in RAW_MATERIALS for v in ("Level", "Empty")]

    def take_writes(self) -> dict[str, Any]:
        """The writes queued since the last call."""
        w, self.writes = self.writes, {}
        return w

    def belt(self, name: str) -> Any:
        from gluedose.line._plant import BeltReading

        B = f"Belt{camel(name)}"
        if f"{B}.LoadCell" in self.failed:
            return None
        v = [self.values.get(f"{B}.{x}", math.nan)
             for x in ("EncoderPosition", "LoadCell", "EncoderSpeed")]
        if not all(isinstance(x, float) and math.isfinite(x) for x in v):
            return None
        return BeltReading(*v)

    def flowmeter(self, name: str) -> float | None:
        tag = f"Flowmeter{camel(name)}.MassFlow"
        v = self.values.get(tag)
        if tag in self.failed or not isinstance(v, int | float):
            return None
        return float(v)

    def pump(self, name: str, u: float) -> None:
        self.writes[f"Pump{camel(name)}.FrequencyCommand"] = OPERATING_HZ + u

    def case_resin_solids_fraction(self, name: str) -> float | None:
        v = self.values.get(f"Case{camel(name)}.ResinSolids")
        return v / 100.0 if isinstance(v, float) and math.isfinite(v) and v > 0 else None

    def sensors(self, case: int, t: float, detector_setpoints: Any) -> Any:
        from gluedose.line._sequencer import CaseSensors

        L = camel(self.layers[case])
        v = self.values  # a KeyError: never read (the program skips this station step)

        def each(folder: str, var: str) -> tuple[bool, ...]:
            return tuple(bool(v[f"{folder}{L}{camel(m)}.{var}"]) for m in RAW_MATERIALS)
        return CaseSensors(
            level=float(v[f"Case{L}.Level"]), full=each("Barrel", "LevelDetector"),
            barrel_empty=each("Barrel", "Empty"), valve_closed=each("ThrottleValve", "Closed"),
            tank_empty=tuple(bool(v[f"Tank{camel(m)}.Empty"]) for m in RAW_MATERIALS),
            agitator_running=bool(v[f"Case{L}.AgitatorRunning"]))

    @property
    def tank_contents(self) -> Any:
        import numpy as np

        return np.array([float(self.values[f"Tank{camel(m)}.Level"]) for m in RAW_MATERIALS])

    def station_commands(self, commands: Any) -> None:
        for c, cmd in enumerate(commands):
            L = camel(self.layers[c])
            self.writes[f"Case{L}.Agitator"] = bool(cmd.agitator)
            for i, m in enumerate(RAW_MATERIALS):
                M = camel(m)
                self.writes[f"Barrel{L}{M}.DetectorSetpoint"] = float(cmd.setpoints[i])
                self.writes[f"ThrottleValve{L}{M}.Open"] = bool(cmd.throttle_open[i])
                self.writes[f"BallValve{L}{M}.Open"] = bool(cmd.ball_open[i])
                self.writes[f"WasteValve{L}{M}.Open"] = bool(cmd.waste_open[i])


def serve_line_twin(sc: LineScenario, opcua: tuple[str, int] | None, *, speed: float,
                    out: Any, priority: str = "normal", ready: Callable[[], None] | None = None,
                    modbus: tuple[str, int] | None = None) -> dict[str, Any]:
    """``gluedose twin LINE``: serve until SIGINT/SIGTERM, then write DIR/twin.json and the
    plant's record (:data:`PLANT_RECORD`); ``ready()`` is called once it serves."""
    from gluedose._io import prepare_out_dir, write_json
    from gluedose.runtime._line_modbus import LineModbusServer
    from gluedose.runtime._priority import raise_priority
    from gluedose.runtime._signals import run_until_signal

    twin = LineTwin(sc, speed=speed)
    servers: list[Any] = []
    where = []
    if opcua is not None:
        servers.append(LineTwinServer(twin, opcua))
        where.append(servers[-1].opcua_url)
    if modbus is not None:
        servers.append(LineModbusServer(twin, modbus))
        where.append(f"modbus://{modbus[0]}:{modbus[1]}")

    async def main(stop: asyncio.Event) -> None:
        try:
            for srv in servers:
                await srv.start()
        except OSError as exc:
            for srv in servers:
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(srv.stop(), 5.0)
            raise ConfigError(f"cannot serve {' '.join(where)}: {exc.strerror or exc}") \
                from None
        prio = raise_priority(priority)
        print(f"gluedose twin {sc.name}: serving the line's tag list ({len(twin.tags)} "
              f"variables in {len({t.folder for t in twin.tags})} device folders) on "
              f"{' and '.join(where)} "
              f"(speed {speed:g}, priority {prio}; plant time starts with a client's first "
              "period, no "
              "watchdog); Ctrl-C to stop", flush=True)
        if ready is not None:
            ready()
        try:
            await stop.wait()
        finally:
            for srv in servers:
                await srv.stop()
            twin.catch_up()  # the plant ran on since the last request

    t0 = time.monotonic()
    run_until_signal(main)
    report = twin.report()
    if modbus is not None:
        from gluedose.runtime._line_modbus import modbus_map

        report["modbus_map"] = modbus_map(twin.tags)
    report["wall_s"] = time.monotonic() - t0
    folder = prepare_out_dir(out)
    write_json(folder / "twin.json", report)
    save_plant_record(twin.plant, folder / PLANT_RECORD)
    print(f"wrote {folder / 'twin.json'}, {folder / PLANT_RECORD}", flush=True)
    return report


#: What the line twin leaves for scoring a run against it (the true flows, the station's books)
PLANT_RECORD = "line-plant.npz"


def save_plant_record(plant: LinePlant, path: Any) -> None:
    """The plant's true signals and books (what :func:`load_plant_record` restores)."""
    import numpy as np

    arrays: dict[str, Any] = {"g": np.array([plant.g])}
    for n in plant.names:
        arrays[f"flow_{n}"] = plant.flow[n]
        arrays[f"flow_meas_{n}"] = plant.flow_meas[n]
        arrays[f"levels_{n}"] = plant.levels[n]
        arrays[f"dry_{n}"] = np.array([plant.case_dry_s[n]])
    arrays["tanks"] = plant.tanks
    ph = plant.station.physics
    for f in ("tanks", "barrels", "case", "throttle_open", "waste", "drawn_from_tanks"):
        arrays[f"physics_{f}"] = getattr(ph, f)
    arrays["refilled"] = plant.station.refilled_kg
    arrays["drained"] = plant.station.drained_kg
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def load_plant_record(sc: LineScenario, path: Any) -> LinePlant:
    """A :class:`LinePlant` of ``sc`` holding what the twin recorded at ``path``."""
    import numpy as np

    from gluedose.line._physics import StationPhysics

    plant = LinePlant(sc)
    with np.load(path) as z:
        plant.g = int(z["g"][0])
        for n in plant.names:
            plant.flow[n] = z[f"flow_{n}"]
            plant.flow_meas[n] = z[f"flow_meas_{n}"]
            plant.levels[n] = z[f"levels_{n}"]
            plant.case_dry_s[n] = float(z[f"dry_{n}"][0])
        plant.tanks = z["tanks"]
        plant.station.physics = StationPhysics(**{
            f: z[f"physics_{f}"] for f in ("tanks", "barrels", "case", "throttle_open",
                                            "waste", "drawn_from_tanks")})
        plant.station.refilled_kg = z["refilled"]
        plant.station.drained_kg = z["drained"]
    return plant
