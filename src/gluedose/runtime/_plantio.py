"""Plant I/O: the adapters (OPC UA, Modbus TCP, in-process twin) and the link supervisor.

An adapter only moves values: ``connect`` / ``read`` / ``write`` / ``close``, each raising
:class:`PlantIOError` on any failure. :class:`Link` wraps one and owns the policy:

* every call is bounded by ``timeout`` (shorter than the period) — nothing blocks the loop;
* a lost connection, or ``drop_after`` failed calls in a row (timeouts, bad replies), drops
  the connection and wakes the reconnect supervisor; a single timeout only fails that call
  (OPC UA and Modbus TCP both match replies to requests, so a late reply is discarded);
* the supervisor reconnects with a backoff from ``backoff_min`` doubling to ``backoff_max``
  (≤ 0.5 s), each attempt bounded by ``connect_timeout``; meanwhile calls fail at once;
* pymodbus' own retries and reconnects are off (``retries=0``, ``reconnect_delay=0``: its
  defaults stall a caller 12 s and back off to 300 s), asyncua's auto-reconnect is not used
  (its cap defaults to 30 s): this supervisor is the one reconnect policy.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from dataclasses import dataclass
from typing import Any, Protocol

from gluedose.blocks._loop import Event, Reading
from gluedose.errors import ConfigError, MissingDependency
from gluedose.runtime._tags import (
    ModbusTag,
    ModbusTags,
    OpcuaTag,
    OpcuaTags,
    decode_registers,
    encode_registers,
    to_engineering,
    to_raw,
)

log = logging.getLogger(__name__)


class PlantIOError(Exception):
    """A read, write or connect to the plant failed (the link policy decides what follows).

    ``lost`` True: the connection itself is gone (closed, refused, reset).
    """

    def __init__(self, message: str, *, lost: bool = False) -> None:
        super().__init__(message)
        self.lost = lost


@dataclass(frozen=True, slots=True)
class PlantSample:
    """One read: the PV and, when the plant serves them, the actuator readback and diagnostics."""

    pv: float
    y_true: float | None = None
    watchdog: bool | None = None
    readback: float | None = None


class PlantIO(Protocol):
    """An adapter to a plant."""

    description: str

    async def connect(self, timeout: float) -> None:
        """Open the connection (raise PlantIOError)."""

    async def read(self) -> PlantSample:
        """Read PV and diagnostics (raise PlantIOError)."""

    async def write(self, cv: float) -> None:
        """Write the output (raise PlantIOError)."""

    async def close(self) -> None:
        """Close (never raises)."""


# -- in-process twin (lockstep) ----------------------------------------------------------------
class DirectTwinIO:
    """The embedded twin called directly (``--clock lockstep``): same values, no network."""

    def __init__(self, twin: Any) -> None:
        self.twin = twin
        self.description = f"twin {twin.scenario.name} (in-process, lockstep)"

    async def connect(self, timeout: float) -> None:
        """Nothing to open."""

    async def read(self) -> PlantSample:
        """The twin's flowmeter and true output now."""
        return PlantSample(self.twin.measure(), self.twin.true_output(), self.twin.tripped,
                           self.twin.pump)

    async def write(self, cv: float) -> None:
        """A pump command now."""
        self.twin.command(cv)

    async def close(self) -> None:
        """Nothing to close."""


# -- OPC UA ------------------------------------------------------------------------------------
class OpcuaIO:
    """An OPC UA server (asyncua client; security None; one Read and one Write a period)."""

    def __init__(self, url: str, tags: OpcuaTags, timeout: float) -> None:
        try:
            from asyncua import ua
        except ImportError as e:
            raise MissingDependency("pip install 'gluedose[opcua]'") from e
        self._ua = ua
        self.url = url
        self.tags = tags
        self.timeout = timeout
        self.description = f"OPC UA {url}"
        self._client: Any = None
        self._read_nodes: list[Any] = []
        self._read_tags: list[tuple[str, OpcuaTag]] = []
        self._cv_node: Any = None
        self._cv_type = getattr(ua.VariantType, tags.cv.type)
        logging.getLogger("asyncua").setLevel(logging.ERROR)

    async def connect(self, timeout: float) -> None:
        """Connect and resolve the tag map's node ids."""
        from asyncua.client.client import Client

        ua = self._ua
        # asyncua's own per-request timeout must let the session handshake through under load;
        # the per-period bound is the Link's wait_for. Its health probe is slowed to 10 s: a
        # lost link shows in the very next period's read.
        client = Client(self.url, timeout=max(timeout, 0.05), watchdog_intervall=10.0)
        try:
            await asyncio.wait_for(client.connect(), timeout)
        except (OSError, ua.UaError, EOFError) as exc:  # OSError covers timeouts, refusals
            await self._drop(client)
            raise PlantIOError(f"connect {self.url}: {type(exc).__name__}: {exc}",
                               lost=True) from None
        try:
            self._read_tags = [(name, tag) for name, tag in
                               (("pv", self.tags.pv), ("y_true", self.tags.y_true),
                                ("watchdog", self.tags.watchdog),
                                ("readback", self.tags.readback)) if tag is not None]
            self._read_nodes = [client.get_node(tag.node) for _, tag in self._read_tags]
            self._cv_node = client.get_node(self.tags.cv.node)
        except (ValueError, ua.UaError) as exc:
            await self._drop(client)
            raise ConfigError(f"OPC UA tag map: bad node id: {exc}") from None
        # the server must know every node of the tag map: a wrong id is a configuration error
        try:
            res = await asyncio.wait_for(
                client.read_attributes([*self._read_nodes, self._cv_node]), timeout)
        except (OSError, ua.UaError, EOFError) as exc:
            await self._drop(client)
            raise PlantIOError(f"connect {self.url}: {type(exc).__name__}: {exc}",
                               lost=True) from None
        tags = [t for _, t in self._read_tags] + [self.tags.cv]
        for tag, dv in zip(tags, res, strict=True):
            code = dv.StatusCode
            if code is not None and code.value in (ua.StatusCodes.BadNodeIdUnknown,
                                                   ua.StatusCodes.BadNodeIdInvalid):
                await self._drop(client)
                raise ConfigError(f"OPC UA tag map: {self.url} has no node {tag.node!r} "
                                  f"({code.name})")
        self._client = client

    async def _drop(self, client: Any) -> None:
        with contextlib.suppress(Exception):  # a dead connection may fail in any way
            await asyncio.wait_for(client.disconnect(), 0.3)
        with contextlib.suppress(Exception):
            client.uaclient.protocol.transport.abort()

    async def read(self) -> PlantSample:
        """One Read service call of PV (+ diagnostics); a bad status fails the read."""
        if self._client is None:
            raise PlantIOError("not connected", lost=True)
        ua = self._ua
        try:
            res = await self._client.read_attributes(self._read_nodes)
        except (TimeoutError, ua.UaError) as exc:  # first: TimeoutError is an OSError
            raise PlantIOError(f"read: {type(exc).__name__}: {exc}") from None
        except (OSError, EOFError) as exc:
            raise PlantIOError(f"read: {type(exc).__name__}: {exc}", lost=True) from None
        values: dict[str, Any] = {}
        for (name, tag), dv in zip(self._read_tags, res, strict=True):
            if dv.StatusCode is not None and not dv.StatusCode.is_good():
                if name == "pv":
                    raise PlantIOError(f"read {tag.node}: status {dv.StatusCode.name}")
                continue
            v = dv.Value.Value if dv.Value is not None else None
            if name == "watchdog":
                values[name] = bool(v)
            elif isinstance(v, int | float) and not isinstance(v, bool):
                values[name] = to_engineering(float(v), tag.scale, tag.offset)
            elif name == "pv":
                raise PlantIOError(f"read {tag.node}: not a number: {v!r}")
        return PlantSample(values["pv"], values.get("y_true"), values.get("watchdog"),
                           values.get("readback"))

    async def write(self, cv: float) -> None:
        """One Write service call of the output."""
        if self._client is None:
            raise PlantIOError("not connected", lost=True)
        ua = self._ua
        tag = self.tags.cv
        raw: float | int = to_raw(cv, tag.scale, tag.offset)
        if tag.type not in ("Double", "Float"):
            raw = round(raw)
        try:
            await self._client.write_values(
                [self._cv_node], [ua.DataValue(ua.Variant(raw, self._cv_type))])
        except (TimeoutError, ua.UaError) as exc:  # first: TimeoutError is an OSError
            raise PlantIOError(f"write: {type(exc).__name__}: {exc}") from None
        except (OSError, EOFError) as exc:
            raise PlantIOError(f"write: {type(exc).__name__}: {exc}", lost=True) from None

    async def close(self) -> None:
        """Disconnect (bounded)."""
        client, self._client = self._client, None
        if client is not None:
            await self._drop(client)


# -- Modbus TCP --------------------------------------------------------------------------------
class ModbusIO:
    """A Modbus TCP server (pymodbus client; no retries, no own reconnect)."""

    def __init__(self, host: str, port: int, tags: ModbusTags, timeout: float) -> None:
        try:
            import pymodbus  # noqa: F401
        except ImportError as e:
            raise MissingDependency("pip install 'gluedose[modbus]'") from e
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
        self.host, self.port = host, port
        self.tags = tags
        self.timeout = timeout
        self.description = f"Modbus TCP {host}:{port} device {tags.device_id}"
        self._client: Any = None
        # one request for PV and the diagnostics when they share a table and are close
        reads = [t for t in (tags.pv, tags.y_true, tags.watchdog, tags.readback)
                 if t is not None]
        lo = min(t.address for t in reads)
        hi = max(t.address + t.count for t in reads)
        self._block = (lo, hi - lo) if (all(t.table == tags.pv.table for t in reads)
                                         and hi - lo <= 32) else None

    async def connect(self, timeout: float) -> None:
        """Open the TCP connection."""
        from pymodbus.client import AsyncModbusTcpClient

        client = AsyncModbusTcpClient(self.host, port=self.port, timeout=max(timeout, 0.05),
                                      retries=0, reconnect_delay=0, reconnect_delay_max=0)
        try:
            ok = await asyncio.wait_for(client.connect(), timeout)
        except OSError as exc:  # refused, reset, timed out (TimeoutError is an OSError)
            client.close()
            raise PlantIOError(f"connect {self.host}:{self.port}: {exc!r}", lost=True) from None
        if not ok:
            client.close()
            raise PlantIOError(f"connect {self.host}:{self.port}: refused or timed out",
                               lost=True)
        self._client = client
        # the device must answer every register of the tag map: an illegal address (exception
        # code 2) is a configuration error, anything else a failed connect
        from pymodbus.exceptions import ModbusException

        t = self.tags
        for name, tag in (("pv", t.pv), ("cv", t.cv), ("y_true", t.y_true),
                          ("watchdog", t.watchdog), ("readback", t.readback)):
            if tag is None:
                continue
            fn = client.read_input_registers if tag.table == "input" else \
                client.read_holding_registers
            try:
                rr = await asyncio.wait_for(fn(tag.address, count=tag.count,
                                               device_id=t.device_id), timeout)
            except (OSError, ModbusException) as exc:
                await self.close()
                raise PlantIOError(f"connect {self.host}:{self.port}: {exc!r}",
                                   lost=True) from None
            if rr.isError() and getattr(rr, "exception_code", None) == 2:
                await self.close()
                raise ConfigError(f"Modbus tag map: {self.host}:{self.port} device "
                                  f"{t.device_id} has no {tag.table} register {tag.address} "
                                  f"({name}, {tag.count} registers)")
        # connected: from now on pymodbus gives up on a request after the I/O timeout itself
        # (one timeout governs its connect and its requests: pymodbus 3.16's transaction
        # manager keeps its own copy of the parameters), so no late reply is left pending
        client.ctx.comm_params.timeout_connect = self.timeout

    async def _registers(self, table: str, address: int, count: int) -> list[int]:
        from pymodbus.exceptions import ModbusException

        c = self._client
        if c is None or not c.connected:
            raise PlantIOError("not connected", lost=True)
        fn = c.read_holding_registers if table == "holding" else c.read_input_registers
        try:
            rr = await fn(address, count=count, device_id=self.tags.device_id)
        except (TimeoutError, ModbusException) as exc:  # first: TimeoutError is an OSError
            raise PlantIOError(f"read {table} {address}: {exc!r}",
                               lost=not c.connected) from None
        except OSError as exc:
            raise PlantIOError(f"read {table} {address}: {exc!r}", lost=True) from None
        if rr.isError():
            raise PlantIOError(f"read {table} {address}: {rr}")
        return list(rr.registers)

    async def read(self) -> PlantSample:
        """PV (+ diagnostics) in one request when the map allows it."""
        tags = self.tags

        async def value(tag: ModbusTag, block: tuple[int, list[int]] | None) -> float:
            if block is not None:
                o = tag.address - block[0]
                return decode_registers(block[1][o:o + tag.count], tag)
            regs = await self._registers(tag.table, tag.address, tag.count)
            return decode_registers(regs, tag)

        blk = None
        if self._block is not None:
            blk = (self._block[0], await self._registers(tags.pv.table, *self._block))
        pv = await value(tags.pv, blk)
        y_true = None if tags.y_true is None else await value(tags.y_true, blk)
        wd = None if tags.watchdog is None else bool(await value(tags.watchdog, blk))
        rb = None if tags.readback is None else await value(tags.readback, blk)
        return PlantSample(pv, y_true, wd, rb)

    async def write(self, cv: float) -> None:
        """Write the output registers (function 16)."""
        from pymodbus.exceptions import ModbusException

        c = self._client
        if c is None or not c.connected:
            raise PlantIOError("not connected", lost=True)
        try:
            regs = encode_registers(cv, self.tags.cv)
        except ValueError as exc:
            raise PlantIOError(f"write: {exc}") from None
        try:
            rr = await c.write_registers(self.tags.cv.address, regs,
                                         device_id=self.tags.device_id)
        except (TimeoutError, ModbusException) as exc:  # first: TimeoutError is an OSError
            raise PlantIOError(f"write: {exc!r}", lost=not c.connected) from None
        except OSError as exc:
            raise PlantIOError(f"write: {exc!r}", lost=True) from None
        if rr.isError():
            raise PlantIOError(f"write: {rr}")

    async def close(self) -> None:
        """Close the connection."""
        c, self._client = self._client, None
        if c is not None:
            c.close()


# -- the link supervisor -----------------------------------------------------------------------
class Link:
    """Bounded calls and one reconnect policy around an adapter (module docstring).

    Parameters
    ----------
    io : PlantIO
        The adapter.
    timeout : float or None
        Bound of each read and each write [s] (shorter than the period); None only for the
        in-process twin of a lockstep run, whose calls never wait.
    connect_timeout : float
        Bound of each connection attempt [s].
    backoff_min, backoff_max : float
        Reconnect backoff [s]: doubles from min to max (max ≤ 0.5 s).
    drop_after : int
        Failed calls in a row (timeouts, bad replies) that drop the connection.
    """

    def __init__(self, io: PlantIO, *, timeout: float | None, connect_timeout: float = 1.0,
                 backoff_min: float = 0.05, backoff_max: float = 0.25,
                 drop_after: int = 10) -> None:
        if not (0 < backoff_min <= backoff_max <= 0.5):
            raise ConfigError(f"reconnect backoff must satisfy 0 < min <= max <= 0.5 s, got "
                              f"{backoff_min!r}, {backoff_max!r}")
        self.io = io
        self.timeout = timeout
        self.connect_timeout = connect_timeout
        self.backoff_min, self.backoff_max = backoff_min, backoff_max
        self.drop_after = drop_after
        self._failures = 0
        self.connected = False
        self.reconnects = 0
        self.events: list[Event] = []
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._lost_at: float | None = None
        self._closing = False

    async def start(self, first_connect_timeout: float) -> bool:
        """Try to connect once (bounded), then leave the supervisor running."""
        try:
            await self.io.connect(min(first_connect_timeout, self.connect_timeout * 10))
            self.connected = True
        except PlantIOError as exc:
            log.warning("%s: %s; retrying in the background", self.io.description, exc)
            self._lost("first connect failed")
        self._task = asyncio.ensure_future(self._supervise())
        return self.connected

    def _failed(self, why: str, lost: bool) -> None:
        self._failures += 1
        if lost or self._failures >= self.drop_after:
            self._lost(why if lost else f"{self._failures} failed calls in a row: {why}")

    def _lost(self, why: str) -> None:
        if self.connected or self._lost_at is None:
            self._lost_at = time.monotonic()
            self.events.append(Event("alarm", f"link to {self.io.description} lost: {why}"))
        self.connected = False
        self._wake.set()

    async def _supervise(self) -> None:
        while not self._closing:
            await self._wake.wait()
            self._wake.clear()
            if self.connected:
                continue
            await self.io.close()
            delay = self.backoff_min
            attempts = 0
            while not self.connected and not self._closing:
                attempts += 1
                try:
                    await self.io.connect(self.connect_timeout)
                except (PlantIOError, ConfigError) as exc:  # a changed PLC program: keep trying
                    log.log(logging.ERROR if isinstance(exc, ConfigError) else logging.DEBUG,
                            "reconnect attempt %d: %s", attempts, exc)
                    await asyncio.sleep(delay)
                    delay = min(2 * delay, self.backoff_max)
                    continue
                self.connected = True
                self._failures = 0
                self.reconnects += 1
                down = time.monotonic() - (self._lost_at or time.monotonic())
                self._lost_at = None
                text = f"link to {self.io.description} back after {down:.2f} s " \
                       f"({attempts} attempt{'s' if attempts > 1 else ''})"
                log.info(text)
                self.events.append(Event("reconnect", text))

    async def read(self, timeout: float | None = None) -> tuple[Reading, PlantSample | None]:
        """Read, bounded by ``timeout`` (default: the link's); a failure is ok False."""
        if not self.connected:
            return Reading(None, False, "not connected"), None
        bound = self.timeout if timeout is None else timeout
        try:
            s = await (self.io.read() if bound is None
                       else asyncio.wait_for(self.io.read(), bound))
        except TimeoutError:
            self._failed(f"read timed out after {bound * 1e3:.1f} ms", False)  # type: ignore[operator]
            return Reading(None, False, "timeout"), None
        except PlantIOError as exc:
            self._failed(str(exc), exc.lost)
            return Reading(None, False, str(exc)), None
        self._failures = 0
        return Reading(s.pv, True, readback=s.readback), s

    async def write(self, cv: float, timeout: float | None = None) -> bool:
        """Write, bounded by ``timeout`` (default: the link's); False when it failed."""
        if not self.connected:
            return False
        bound = self.timeout if timeout is None else timeout
        try:
            await (self.io.write(cv) if bound is None
                   else asyncio.wait_for(self.io.write(cv), bound))
        except TimeoutError:
            self._failed(f"write timed out after {bound * 1e3:.1f} ms", False)  # type: ignore[operator]
            return False
        except PlantIOError as exc:
            self._failed(str(exc), exc.lost)
            return False
        return True

    def drain_events(self) -> list[Event]:
        """Events since the last call."""
        ev, self.events = self.events, []
        return ev

    async def stop(self) -> None:
        """Stop the supervisor and close the adapter (bounded)."""
        self._closing = True
        self._wake.set()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(self.io.close(), 1.0)
