"""The twin's PLC face: an OPC UA server and/or a Modbus TCP server on loopback.

Tags (the twin's tag map; :data:`TWIN_OPCUA_TAGS`, :data:`TWIN_MODBUS_TAGS`):

=================  ==========================  =====================  =======================
signal             OPC UA node (ns=2)          Modbus holding regs    type
=================  ==========================  =====================  =======================
flowmeter PV       ``s=Flowmeter.PV``          0–1                    Double / float32 ABCD
true output        ``s=Twin.TrueOutput``       2–3                    Double / float32 (diag.)
pump value         ``s=Pump.Applied``          4–5                    Double / float32
watchdog tripped   ``s=Watchdog.Tripped``      6                      Boolean / uint16 0|1
pump command       ``s=Pump.Command`` (write)  10–11 (write)          Double / float32
=================  ==========================  =====================  =======================

Reads are computed when they are served (the plant is integrated to that instant); a command
takes effect at the instant it is received. The OPC UA endpoint is ``None``-secured: the twin is
a test PLC and serves on loopback addresses only. With ``link-down`` or ``slow`` faults in the
schedule a small TCP gate sits in front of the servers: it closes its port and drops open
connections while the link is down, and delays every reply by the fault's value (pipelined, so
the delay does not accumulate).
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import ipaddress
import logging
import socket
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

from gluedose.errors import ConfigError, MissingDependency
from gluedose.runtime._twin import Twin

log = logging.getLogger(__name__)

TWIN_NAMESPACE = "urn:gluedose:twin"
TWIN_OPCUA_TAGS = {
    "pv": "ns=2;s=Flowmeter.PV",
    "y_true": "ns=2;s=Twin.TrueOutput",
    "pump": "ns=2;s=Pump.Applied",
    "watchdog": "ns=2;s=Watchdog.Tripped",
    "cv": "ns=2;s=Pump.Command",
}
TWIN_MODBUS_TAGS = {"pv": 0, "y_true": 2, "pump": 4, "watchdog": 6, "cv": 10}
MODBUS_REGISTERS = 20
POLL_S = 0.02  # [s] wall: watchdog and link checks when no request comes


def loopback_only(host: str, what: str) -> str:
    """``host`` if it is a loopback address or ``localhost``; ConfigError otherwise."""
    if host == "localhost":
        return "127.0.0.1"
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise ConfigError(f"{what}: the twin serves on loopback addresses only, got {host!r}")
    return host


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on ``host`` now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def f32_registers(v: float) -> tuple[int, int]:
    """float32, big-endian words (ABCD)."""
    hi, lo = struct.unpack(">HH", struct.pack(">f", v))
    return hi, lo


def registers_f32(hi: int, lo: int) -> float:
    """Inverse of :func:`f32_registers`."""
    return float(struct.unpack(">f", struct.pack(">HH", hi, lo))[0])


class _LinkGate:
    """A TCP gate in front of a server: link-down closes it, slow delays replies."""

    def __init__(self, host: str, port: int, target: tuple[str, int],
                 state: Callable[[], tuple[bool, float]]) -> None:
        self.host, self.port, self.target = host, port, target
        self.state = state
        self._server: asyncio.Server | None = None
        self._conns: set[asyncio.StreamWriter] = set()
        self._tasks: set[asyncio.Task[None]] = set()
        self.down = False

    async def open(self) -> None:
        self._server = await asyncio.start_server(self._handle, self.host, self.port,
                                                  reuse_address=True)

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._server.wait_closed(), 1.0)
            self._server = None
        for w in list(self._conns):
            w.close()
        self._conns.clear()
        for t in list(self._tasks):
            t.cancel()

    async def poll(self) -> None:
        down, _ = self.state()
        if down and not self.down:
            log.info("link-down: gate on port %d closed", self.port)
            self.down = True
            await self.close()
        elif not down and self.down:
            log.info("link up: gate on port %d open", self.port)
            self.down = False
            await self.open()

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self.state()[0]:
            writer.close()
            return
        try:
            up_r, up_w = await asyncio.wait_for(asyncio.open_connection(*self.target), 1.0)
        except (TimeoutError, OSError):
            writer.close()
            return
        self._conns.update((writer, up_w))
        for coro in (self._pipe(reader, up_w, delayed=False),
                     self._pipe(up_r, writer, delayed=True)):
            task = asyncio.ensure_future(coro)
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)

    async def _pipe(self, r: asyncio.StreamReader, w: asyncio.StreamWriter, *,
                    delayed: bool) -> None:
        queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()

        async def sender() -> None:
            while True:
                due, data = await queue.get()
                wait = due - time.monotonic()
                if wait > 0:
                    await asyncio.sleep(wait)
                w.write(data)
                await w.drain()

        send = asyncio.ensure_future(sender())
        try:
            while True:
                data = await r.read(65536)
                if not data:
                    break
                delay = self.state()[1] if delayed else 0.0
                queue.put_nowait((time.monotonic() + delay, data))
            t_end = time.monotonic() + 2.0  # flush what was read before the peer closed
            while not queue.empty() and time.monotonic() < t_end:
                await asyncio.sleep(0.001)
        except (OSError, asyncio.IncompleteReadError):
            pass
        finally:
            send.cancel()
            w.close()
            self._conns.discard(w)


class TwinServer:
    """Serve a :class:`Twin` over OPC UA and/or Modbus TCP (module docstring).

    Parameters
    ----------
    twin : Twin
        The plant behind the servers.
    opcua : (host, port) or None
        Where to serve OPC UA (``opc.tcp://host:port/``).
    modbus : (host, port) or None
        Where to serve Modbus TCP (device id 1; any id answers).
    """

    def __init__(self, twin: Twin, opcua: tuple[str, int] | None = None,
                 modbus: tuple[str, int] | None = None) -> None:
        if opcua is None and modbus is None:
            raise ConfigError("the twin needs --opcua and/or --modbus")
        self.twin = twin
        self.opcua = opcua
        self.modbus = modbus
        self._gates: list[_LinkGate] = []
        self._ua: Any = None
        self._mb: Any = None
        self._mb_task: asyncio.Task[Any] | None = None
        self._poll_task: asyncio.Task[None] | None = None

    @property
    def opcua_url(self) -> str | None:
        """The OPC UA endpoint URL."""
        return None if self.opcua is None else f"opc.tcp://{self.opcua[0]}:{self.opcua[1]}/"

    def _inner(self, public: tuple[str, int]) -> tuple[str, int]:
        """Where the real server listens: behind a gate if the schedule needs one."""
        if not self.twin.faults.has_link_faults:
            return public
        inner = (public[0], free_port(public[0]))
        self._gates.append(_LinkGate(public[0], public[1], inner, self.twin.link_state))
        return inner

    async def start(self) -> None:
        """Start the servers (and gates); return when they accept connections."""
        if self.opcua is not None:
            await self._start_opcua(self._inner(self.opcua))
        if self.modbus is not None:
            await self._start_modbus(self._inner(self.modbus))
        for g in self._gates:
            await g.open()
        self._poll_task = asyncio.ensure_future(self._poll())
        # asyncua's address space is tens of thousands of objects: a full GC pass over them
        # takes tens of ms and stalls replies; freeze them out of the collector's reach.
        gc.collect()
        gc.freeze()

    async def stop(self) -> None:
        """Stop everything (bounded waits)."""
        if self._poll_task is not None:
            self._poll_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._poll_task
        for g in self._gates:
            await g.close()
        if self._mb is not None:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._mb.shutdown(), 2.0)
            if self._mb_task is not None:
                self._mb_task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await self._mb_task
        if self._ua is not None:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._ua.stop(), 2.0)

    async def _poll(self) -> None:
        while True:
            self.twin.poll()
            for g in self._gates:
                await g.poll()
            await asyncio.sleep(POLL_S)

    # -- OPC UA -----------------------------------------------------------------------------
    async def _start_opcua(self, where: tuple[str, int]) -> None:
        try:
            from asyncua import ua
            from asyncua.server.server import Server
        except ImportError as e:
            raise MissingDependency("asyncua is missing: pip install gluedose") from e
        logging.getLogger("asyncua").setLevel(logging.ERROR)
        # a failed bind is raised to the caller, which says it in one line: not a traceback
        logging.getLogger("asyncua.server.server").setLevel(logging.CRITICAL)
        srv = Server()
        await srv.init()
        srv.set_endpoint(f"opc.tcp://{where[0]}:{where[1]}/")
        srv.set_server_name("gluedose twin")
        srv.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        idx = await srv.register_namespace(TWIN_NAMESPACE)
        twin = self.twin
        objects = srv.nodes.objects
        folder = await objects.add_object(ua.NodeId.from_string(f"ns={idx};s=Twin"), "Twin")

        async def var(name: str, value: Any, vtype: Any) -> Any:
            return await folder.add_variable(ua.NodeId.from_string(f"ns={idx};s={name}"),
                                             name.split(".")[-1],
                                             ua.Variant(value, vtype))

        double, boolean = ua.VariantType.Double, ua.VariantType.Boolean
        pv = await var("Flowmeter.PV", 0.0, double)
        y_true = await var("Twin.TrueOutput", 0.0, double)
        pump = await var("Pump.Applied", 0.0, double)
        wd = await var("Watchdog.Tripped", False, boolean)
        cmd = await var("Pump.Command", 0.0, double)
        await cmd.set_writable()

        def value(get: Callable[[], Any], vtype: Any) -> Callable[[Any, Any], Any]:
            def cb(_nodeid: Any, _attr: Any) -> Any:
                return ua.DataValue(ua.Variant(get(), vtype))
            return cb

        srv.set_attribute_value_callback(pv.nodeid, value(twin.measure, double))
        srv.set_attribute_value_callback(y_true.nodeid, value(twin.true_output, double))
        srv.set_attribute_value_callback(pump.nodeid, value(lambda: twin.pump, double))
        srv.set_attribute_value_callback(wd.nodeid, value(lambda: twin.tripped, boolean))

        def on_command(node: Any, attr: Any, dv: Any) -> None:
            node.attributes[attr].value = dv
            v = dv.Value.Value if dv.Value is not None else None
            if isinstance(v, int | float) and not isinstance(v, bool):
                twin.command(float(v))

        srv.set_attribute_value_setter(cmd.nodeid, on_command)
        await srv.start()
        self._ua = srv
        log.info("twin OPC UA on opc.tcp://%s:%d/", *where)

    # -- Modbus -----------------------------------------------------------------------------
    async def _start_modbus(self, where: tuple[str, int]) -> None:
        try:
            from pymodbus.server import ModbusTcpServer
            from pymodbus.simulator import DataType, SimData, SimDevice
        except ImportError as e:
            raise MissingDependency("pymodbus is missing: pip install gluedose") from e
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
        twin = self.twin
        tags = TWIN_MODBUS_TAGS

        async def action(fc: int, start: int, address: int, count: int, regs: list[int],
                         values: list[int] | list[bool] | None) -> None:
            if values is None:  # a read: fill in the values of this instant
                regs[tags["pv"] - start: tags["pv"] - start + 2] = f32_registers(twin.measure())
                regs[tags["y_true"] - start: tags["y_true"] - start + 2] = f32_registers(
                    twin.true_output())
                regs[tags["pump"] - start: tags["pump"] - start + 2] = f32_registers(twin.pump)
                regs[tags["watchdog"] - start] = int(twin.tripped)
            elif address <= tags["cv"] and address + count >= tags["cv"] + 2:
                o = tags["cv"] - address
                vals = [int(v) for v in values]
                twin.command(registers_f32(vals[o], vals[o + 1]))
            return None

        dev = SimDevice(id=0, simdata=[SimData(0, count=MODBUS_REGISTERS, values=0,
                                               datatype=DataType.REGISTERS)], action=action)
        srv = ModbusTcpServer(dev, address=where)
        self._mb = srv
        self._mb_task = asyncio.ensure_future(srv.serve_forever())
        for _ in range(200):  # bounded: until the port accepts
            await asyncio.sleep(0.01)
            try:
                _, w = await asyncio.open_connection(*where)
                w.close()
                break
            except OSError:
                continue
        log.info("twin Modbus TCP on %s:%d", *where)


class EmbeddedTwin:
    """A :class:`TwinServer` in a thread of its own (its own event loop), for ``gluedose run``.

    The runtime reaches it over loopback exactly as it would a PLC.
    """

    def __init__(self, server: TwinServer) -> None:
        self.server = server
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._error: BaseException | None = None

    def start(self, timeout: float = 20.0) -> None:
        """Start the thread and wait (bounded) until the servers accept connections."""
        self._thread = threading.Thread(target=self._main, name="gluedose-twin", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise RuntimeError("the embedded twin did not start in time")
        if self._error is not None:
            raise self._error

    def _main(self) -> None:
        async def body() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()
            try:
                await self.server.start()
            except Exception as e:  # reported to the starting thread (and raised there)
                self._error = e
                self._ready.set()
                return
            self._ready.set()
            await self._stop.wait()
            await self.server.stop()

        asyncio.run(body())

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the servers and join the thread (bounded)."""
        if self._loop is not None and self._stop is not None and self._thread is not None \
                and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stop.set)
            self._thread.join(timeout)
