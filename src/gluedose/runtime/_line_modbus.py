"""The line's tag list as a second map: Modbus TCP holding registers.

The same variables as the OPC UA tag list (:func:`~gluedose.runtime._line_twin.line_tags`),
in holding registers from address 0: a ``Double`` is a float32 in two registers (big-endian
words, ABCD), a ``Boolean`` one register (0 or 1). The order groups what a program reads every
period (belts, flowmeters) first, then what it writes every period (the pumps' frequency
commands), then the station's readings, then its commands, each group in the tag list's
order: a period's reads and its writes are one request each. :func:`modbus_map` gives the
addresses (``gluedose twin LINE --modbus`` writes them into twin.json).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from functools import partial
from typing import Any

from gluedose.errors import ConfigError, MissingDependency
from gluedose.runtime._line_twin import LineTag, LineTwin, line_tags
from gluedose.runtime._plantio import PlantIOError, bounded
from gluedose.runtime._twin_server import f32_registers, registers_f32

log = logging.getLogger(__name__)

__all__ = ["LineModbusServer", "ModbusTagLink", "modbus_map"]

MAX_READ = 120  # registers per read request (Modbus allows 125)


def _group(tag: LineTag) -> int:
    folder = tag.folder
    if folder.startswith(("Belt", "Flowmeter")):
        return 0
    if tag.name.endswith(".FrequencyCommand"):
        return 1
    return 3 if tag.writable else 2


def width(tag: LineTag) -> int:
    """Registers of one variable."""
    return 2 if tag.type == "Double" else 1


def modbus_map(tags: list[LineTag]) -> dict[str, int]:
    """Variable name → first holding register (module docstring)."""
    out: dict[str, int] = {}
    address = 0
    for tag in sorted(tags, key=_group):  # stable: the tag list's order within a group
        out[tag.name] = address
        address += width(tag)
    return out


def _runs(addresses: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """(start, count) requests covering (address, width) pairs, gaps bridged, <= MAX_READ."""
    out: list[tuple[int, int]] = []
    for a, w in sorted(addresses):
        if out and a + w - out[-1][0] <= MAX_READ and a <= out[-1][0] + out[-1][1] + 8:
            start, count = out[-1]
            out[-1] = (start, max(count, a + w - start))
        else:
            out.append((a, w))
    return out


class LineModbusServer:
    """Serve a :class:`LineTwin`'s tag list as Modbus TCP holding registers (loopback)."""

    def __init__(self, twin: LineTwin, where: tuple[str, int]) -> None:
        self.twin = twin
        self.where = where
        self.map = modbus_map(twin.tags)
        self.size = max(a + width(twin.by_name[n]) for n, a in self.map.items())
        self._srv: Any = None
        self._task: asyncio.Task[Any] | None = None

    async def start(self) -> None:
        """Serve; return once the port accepts connections."""
        try:
            from pymodbus.server import ModbusTcpServer
            from pymodbus.simulator import DataType, SimData, SimDevice
        except ImportError as e:
            raise MissingDependency("pymodbus is missing: pip install gluedose") from e
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
        twin, mapping = self.twin, self.map
        names = list(mapping)
        by_address = {a: n for n, a in mapping.items()}

        async def action(fc: int, start: int, address: int, count: int, regs: list[int],
                         values: list[int] | list[bool] | None) -> None:
            if values is None:  # a read: the values of this instant
                wanted = [n for n in names if address <= mapping[n] < address + count]
                for n, v in zip(wanted, twin.read(wanted), strict=True):
                    a = mapping[n] - start
                    if twin.by_name[n].type == "Double":
                        regs[a:a + 2] = f32_registers(float(v))
                    else:
                        regs[a] = int(bool(v))
                return None
            vals = [int(v) for v in values]
            a = address
            while a < address + len(vals):
                name = by_address.get(a)
                if name is None:
                    a += 1
                    continue
                tag = twin.by_name[name]
                o = a - address
                if tag.writable and o + width(tag) <= len(vals):
                    new: Any = registers_f32(vals[o], vals[o + 1]) if tag.type == "Double" \
                        else bool(vals[o])
                    try:
                        twin.write(name, new)
                    except ConfigError as exc:
                        log.warning("Modbus write %s = %r refused: %s", name, new, exc)
                a += width(tag)
            return None

        dev = SimDevice(id=0, simdata=[SimData(0, count=self.size, values=0,
                                               datatype=DataType.REGISTERS)], action=action)
        self._srv = ModbusTcpServer(dev, address=self.where)
        self._task = asyncio.ensure_future(self._srv.serve_forever())
        for _ in range(200):  # bounded: until the port accepts
            await asyncio.sleep(0.01)
            try:
                _, w = await asyncio.open_connection(*self.where)
                w.close()
                break
            except OSError:
                continue

    async def stop(self) -> None:
        """Stop serving (bounded)."""
        if self._srv is not None:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._srv.shutdown(), 2.0)
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task


class ModbusTagLink:
    """A line PLC serving the tag list's Modbus map (:class:`~gluedose.runtime._line_io.TagLink`).

    Parameters
    ----------
    host, port : str, int
        The server.
    layers : list of str
        The line's layers.
    timeout : float
        Bound of each request [s].
    """

    def __init__(self, host: str, port: int, layers: list[str], *, timeout: float) -> None:
        try:
            import pymodbus  # noqa: F401
        except ImportError as e:
            raise MissingDependency("pymodbus is missing: pip install gluedose") from e
        self.url = f"modbus://{host}:{port}"
        self.host, self.port = host, port
        tags = line_tags(layers)
        self.tags = {t.name: t for t in tags}
        self.map = modbus_map(tags)
        self.timeout = timeout
        self._client: Any = None

    async def start(self) -> None:
        """Connect (ConfigError when the server does not answer)."""
        from pymodbus.client import AsyncModbusTcpClient

        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
        client = AsyncModbusTcpClient(self.host, port=self.port, timeout=max(self.timeout, 1.0),
                                      retries=0, reconnect_delay=0, reconnect_delay_max=0)
        ok = False
        with contextlib.suppress(OSError):
            ok = await asyncio.wait_for(client.connect(), 10.0)
        if not ok:
            client.close()
            raise ConfigError(f"the line PLC at {self.url} did not answer")
        self._client = client

    async def fetch(self, names: list[str]) -> list[Any]:
        """Read the holding registers of ``names`` (few requests: contiguous runs)."""
        from pymodbus.exceptions import ModbusException

        regs: dict[int, int] = {}
        for start, count in _runs([(self.map[n], width(self.tags[n])) for n in names]):
            try:
                rr = await bounded(partial(self._client.read_holding_registers, start,
                                           count=count, device_id=1), self.timeout)
            except (TimeoutError, ModbusException, OSError) as exc:
                raise PlantIOError(f"read {start}: {exc!r}") from None
            if rr.isError():
                raise PlantIOError(f"read {start}: {rr}")
            regs.update(zip(range(start, start + count), rr.registers, strict=True))
        out: list[Any] = []
        for n in names:
            a = self.map[n]
            out.append(registers_f32(regs[a], regs[a + 1]) if self.tags[n].type == "Double"
                       else bool(regs[a]))
        return out

    async def send(self, writes: dict[str, Any]) -> None:
        """Write ``writes``: one request per contiguous run of registers."""
        from pymodbus.exceptions import ModbusException

        items = sorted((self.map[n], n) for n in writes)
        runs: list[tuple[int, list[int]]] = []
        for a, n in items:
            words = list(f32_registers(float(writes[n]))) if self.tags[n].type == "Double" \
                else [int(bool(writes[n]))]
            if runs and runs[-1][0] + len(runs[-1][1]) == a:
                runs[-1][1].extend(words)
            else:
                runs.append((a, words))
        for start, words in runs:
            try:
                rr = await bounded(partial(self._client.write_registers, start, words,
                                           device_id=1), self.timeout)
            except (TimeoutError, ModbusException, OSError) as exc:
                raise PlantIOError(f"write {start}: {exc!r}") from None
            if rr.isError():
                raise PlantIOError(f"write {start}: {rr}")

    async def stop(self) -> None:
        """Disconnect."""
        if self._client is not None:
            self._client.close()
            self._client = None
