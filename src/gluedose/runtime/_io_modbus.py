"""The Modbus TCP adapter: holding/input registers read and written with pymodbus.

PV and the diagnostics in one request when the tag map allows it; the output by function 16.
The runtime is only a Modbus *client*: it writes no register but the output's, and it never
serves Modbus (Modbus TCP has no security: it belongs on an isolated control network). Tag map:
the ``[modbus]`` table of a runtime CONFIG (``device_id``; ``pv``, ``cv`` and the optional
``y_true``, ``watchdog``, ``readback``, each ``address``, ``table``, ``encoding``,
``word_order``, ``scale``, ``offset``); without one, the twin's registers
(:data:`~gluedose.runtime._twin_server.TWIN_MODBUS_TAGS`). pymodbus' own retries and reconnects
are off (its defaults stall a caller 12 s and back off to 300 s): the link supervisor is the
one reconnect policy.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from gluedose._tables import TableReader
from gluedose.errors import ConfigError, MissingDependency
from gluedose.runtime._plantio import Adapter, PlantIOError, PlantSample, sub_table
from gluedose.runtime._tags import (
    MODBUS_ENCODINGS,
    MODBUS_TABLES,
    WORD_ORDERS,
    ModbusTag,
    ModbusTags,
    check_scale,
    decode_registers,
    encode_registers,
)
from gluedose.runtime._twin_server import TWIN_MODBUS_TAGS

_TAG_KEYS = ("address", "encoding", "offset", "scale", "table", "word_order")
_SIGNALS = ("cv", "device_id", "pv", "readback", "watchdog", "y_true")


class ModbusIO:
    """A Modbus TCP server (pymodbus client; no retries, no own reconnect)."""

    def __init__(self, host: str, port: int, tags: ModbusTags, timeout: float) -> None:
        try:
            import pymodbus  # noqa: F401
        except ImportError as e:
            raise MissingDependency("pymodbus is missing: pip install gluedose") from e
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


def _tag(t: TableReader, name: str, default_encoding: str) -> ModbusTag:
    t.required("address")
    addr = t.integer("address", 0)
    if not 0 <= addr <= 65535:
        raise ConfigError(f"{t.name('address')} must be in 0..65535, got {addr!r}")
    tag = ModbusTag(addr, t.choice("table", "holding", MODBUS_TABLES),
                    t.choice("encoding", default_encoding, tuple(MODBUS_ENCODINGS)),
                    t.choice("word_order", "big", WORD_ORDERS),
                    check_scale(t.name("scale"), t.number("scale", 1.0)),
                    t.number("offset", 0.0))
    t.done(_TAG_KEYS)
    if name == "cv" and tag.table != "holding":
        raise ConfigError(f"{t.name('table')}: the output must be a holding register, got "
                          f"{tag.table!r}")
    return tag


def parse_tags(t: TableReader | None) -> ModbusTags:
    """The ``[modbus]`` tag map (None: the twin's)."""
    if t is None:
        return ModbusTags(ModbusTag(TWIN_MODBUS_TAGS["pv"]), ModbusTag(TWIN_MODBUS_TAGS["cv"]),
                          device_id=1, y_true=ModbusTag(TWIN_MODBUS_TAGS["y_true"]),
                          watchdog=ModbusTag(TWIN_MODBUS_TAGS["watchdog"], encoding="uint16"),
                          readback=ModbusTag(TWIN_MODBUS_TAGS["pump"]))
    t.required("pv", "cv")
    dev = t.integer("device_id", 1)
    if not 0 <= dev <= 247:
        raise ConfigError(f"{t.name('device_id')} must be in 0..247, got {dev!r}")
    y_true, watchdog, rb = sub_table(t, "y_true"), sub_table(t, "watchdog"), \
        sub_table(t, "readback")
    tags = ModbusTags(
        _tag(t.table("pv"), "pv", "float32"), _tag(t.table("cv"), "cv", "float32"), dev,
        None if y_true is None else _tag(y_true, "y_true", "float32"),
        None if watchdog is None else _tag(watchdog, "watchdog", "uint16"),
        None if rb is None else _tag(rb, "readback", "float32"))
    t.done(_SIGNALS)
    return tags


def _make(url: str, host: str, port: int, tags: ModbusTags, timeout: float) -> ModbusIO:
    return ModbusIO(host, port, tags, timeout)


ADAPTER = Adapter(scheme="modbus", table="modbus", parse_tags=parse_tags, make=_make,
                  serves_y_true=lambda tags: tags.y_true is not None,
                  serves_readback=lambda tags: tags.readback is not None)
