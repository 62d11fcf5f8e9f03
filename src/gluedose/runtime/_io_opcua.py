"""The OPC UA adapter: a PLC's variables read and written with asyncua (one module a protocol).

One Read service call of PV and the diagnostics a period, one Write of the output; a bad status
code fails the read. Tag map: the ``[opcua]`` table of a runtime CONFIG (``pv``, ``cv`` and the
optional ``y_true``, ``watchdog``, ``readback``, each ``node``, ``type``, ``scale``,
``offset``); without one, the twin's tags (:data:`~gluedose.runtime._twin_server.TWIN_OPCUA_TAGS`).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any

from gluedose._tables import TableReader
from gluedose.errors import ConfigError, MissingDependency
from gluedose.runtime._plantio import Adapter, PlantIOError, PlantSample, sub_table
from gluedose.runtime._tags import (
    OPCUA_TYPES,
    OpcuaTag,
    OpcuaTags,
    check_scale,
    to_engineering,
    to_raw,
)
from gluedose.runtime._twin_server import TWIN_OPCUA_TAGS

_TAG_KEYS = ("node", "offset", "scale", "type")
_SIGNALS = ("cv", "pv", "readback", "watchdog", "y_true")


class OpcuaIO:
    """An OPC UA server (asyncua client; security None; one Read and one Write a period)."""

    def __init__(self, url: str, tags: OpcuaTags, timeout: float) -> None:
        try:
            from asyncua import ua
        except ImportError as e:
            raise MissingDependency("asyncua is missing: pip install gluedose") from e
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


def _tag(t: TableReader, default_type: str) -> OpcuaTag:
    t.required("node")
    node = t.string("node")
    scale = t.number("scale", 1.0)
    tag = OpcuaTag(str(node), t.choice("type", default_type, OPCUA_TYPES),
                   check_scale(t.name("scale"), scale), t.number("offset", 0.0))
    t.done(_TAG_KEYS)
    return tag


def parse_tags(t: TableReader | None) -> OpcuaTags:
    """The ``[opcua]`` tag map (None: the twin's)."""
    if t is None:
        return OpcuaTags(OpcuaTag(TWIN_OPCUA_TAGS["pv"]), OpcuaTag(TWIN_OPCUA_TAGS["cv"]),
                         y_true=OpcuaTag(TWIN_OPCUA_TAGS["y_true"]),
                         watchdog=OpcuaTag(TWIN_OPCUA_TAGS["watchdog"], "Boolean"),
                         readback=OpcuaTag(TWIN_OPCUA_TAGS["pump"]))
    t.required("pv", "cv")
    y_true, watchdog, rb = sub_table(t, "y_true"), sub_table(t, "watchdog"), \
        sub_table(t, "readback")
    tags = OpcuaTags(_tag(t.table("pv"), "Double"), _tag(t.table("cv"), "Double"),
                     None if y_true is None else _tag(y_true, "Double"),
                     None if watchdog is None else _tag(watchdog, "Boolean"),
                     None if rb is None else _tag(rb, "Double"))
    t.done(_SIGNALS)
    return tags


def _make(url: str, host: str, port: int, tags: OpcuaTags, timeout: float) -> OpcuaIO:
    return OpcuaIO(url, tags, timeout)


ADAPTER = Adapter(scheme="opc.tcp", table="opcua", parse_tags=parse_tags, make=_make,
                  serves_y_true=lambda tags: tags.y_true is not None,
                  serves_readback=lambda tags: tags.readback is not None)
