"""How a line run reaches the line's tag list: the twin called directly, or OPC UA.

A :class:`TagLink` fetches a list of variables in one call and writes a set in one call (one
Read and one Write service call per period over OPC UA); the line program's
:class:`~gluedose.runtime._line_twin.TagLineIO` turns them into readings and commands.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import os
import signal
import time
from pathlib import Path
from typing import Any, Protocol

from gluedose.errors import ConfigError, MissingDependency
from gluedose.line import LineScenario
from gluedose.runtime._line_twin import LineTwin, LineTwinServer, serve_line_twin
from gluedose.runtime._plantio import PlantIOError, bounded
from gluedose.runtime._twin_server import EmbeddedTwin, free_port

__all__ = ["DirectTagLink", "LineTwinProcess", "OpcuaTagLink", "TagLink"]

STARTUP_S = 120.0  #: [s] bound of the twin process's start (imports, the plant, the server)


def _twin_main(sc: LineScenario, port: int, speed: float, out: str, ready: Any) -> None:
    """The twin process: a session of its own (Ctrl-C reaches the runtime, which stops it)."""
    os.setsid()
    serve_line_twin(sc, ("127.0.0.1", port), speed=speed, out=out, priority="fifo",
                    ready=ready.set)


class LineTwinProcess:
    """The line's twin in a child process of its own, as a PLC is a machine of its own.

    No interpreter lock or garbage collector in common with the runtime; stopped by its own pid
    (SIGTERM: it writes twin.json and its plant record into ``out``; SIGKILL after a bound).
    """

    def __init__(self, sc: LineScenario, *, speed: float, out: str | Path) -> None:
        self.port = free_port()
        self.url = f"opc.tcp://127.0.0.1:{self.port}/"
        self.out = Path(out)
        ctx = multiprocessing.get_context("spawn")
        self._ready = ctx.Event()
        self.proc = ctx.Process(target=_twin_main, name="gluedose-line-twin",
                                args=(sc, self.port, speed, str(self.out), self._ready))

    def start(self) -> None:
        """Start the child; return once it serves (ConfigError if it dies or takes too long)."""
        self.out.mkdir(parents=True, exist_ok=True)
        self.proc.start()
        end = time.monotonic() + STARTUP_S
        while not self._ready.wait(0.1):
            if not self.proc.is_alive():
                raise ConfigError(f"the line twin exited with status {self.proc.exitcode} "
                                  "before it served")
            if time.monotonic() > end:
                self.stop()
                raise ConfigError(f"the line twin did not serve within {STARTUP_S:g} s")

    def stop(self, timeout: float = 10.0) -> None:
        """SIGTERM, then SIGKILL after ``timeout`` seconds (by its own pid)."""
        p = self.proc
        if p.pid is None or not p.is_alive():
            return
        with contextlib.suppress(ProcessLookupError):
            os.kill(p.pid, signal.SIGTERM)
        p.join(timeout)
        if p.is_alive():
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGKILL)
            p.join(5.0)


class TagLink(Protocol):
    """One line PLC's tag list, read and written in one call each."""

    url: str

    async def start(self) -> None:
        """Connect (raise ConfigError when the plant does not answer)."""

    async def fetch(self, names: list[str]) -> list[Any]:
        """The values of ``names`` (raise PlantIOError)."""

    async def send(self, writes: dict[str, Any]) -> None:
        """Write ``writes`` (raise PlantIOError)."""

    async def stop(self) -> None:
        """Disconnect (never raises)."""


class DirectTagLink:
    """The line twin in this process, called directly (lockstep)."""

    def __init__(self, twin: LineTwin) -> None:
        self.twin = twin
        self.url = "in-process"

    async def start(self) -> None:
        """Nothing to open."""

    async def fetch(self, names: list[str]) -> list[Any]:
        """The twin's values now."""
        return self.twin.read(names)

    async def send(self, writes: dict[str, Any]) -> None:
        """Each write, in order."""
        for name, value in writes.items():
            self.twin.write(name, value)

    async def stop(self) -> None:
        """Nothing to close."""


class OpcuaTagLink:
    """A line PLC over OPC UA (or the line's twin served in a thread of this process).

    Parameters
    ----------
    url : str or None
        ``opc.tcp://HOST:PORT/`` of the PLC; None with ``twin``: serve it on a free loopback
        port first.
    twin : LineTwin or None
        The twin to serve.
    timeout : float
        Bound of each call [s].
    """

    def __init__(self, url: str | None, twin: LineTwin | None, *, timeout: float,
                 process: LineTwinProcess | None = None, layers: list[str] | None = None
                 ) -> None:
        if url is None and twin is None and process is None:
            raise ConfigError("a line run over OPC UA needs a URL or the twin")
        self.url = url or (process.url if process is not None else "")
        self.twin = twin
        self.process = process
        self.layers = layers or (twin.layers if twin is not None else ["surface", "core"])
        self.timeout = timeout
        self._embedded: EmbeddedTwin | None = None
        self._client: Any = None
        self._nodes: dict[str, Any] = {}
        self._types: dict[str, Any] = {}
        self._ua: Any = None

    async def start(self) -> None:
        """Serve the twin if given, connect, resolve every node of the tag list."""
        try:
            from asyncua import ua as _ua
            from asyncua.client.client import Client
        except ImportError as e:
            raise MissingDependency("asyncua is missing: pip install gluedose") from e
        ua: Any = _ua
        self._ua = ua
        if self.process is not None:
            await asyncio.get_running_loop().run_in_executor(None, self.process.start)
        elif self.twin is not None:
            server = LineTwinServer(self.twin, ("127.0.0.1", free_port()))
            self._embedded = EmbeddedTwin(server)  # type: ignore[arg-type]  # same interface
            await asyncio.get_running_loop().run_in_executor(None, self._embedded.start)
            self.url = server.opcua_url
        client = Client(self.url, timeout=max(self.timeout, 1.0))
        try:
            await asyncio.wait_for(client.connect(), 10.0)
        except (OSError, ua.UaError, EOFError) as exc:
            raise ConfigError(f"the line PLC at {self.url} did not answer: "
                              f"{type(exc).__name__}: {exc}") from None
        self._client = client
        from gluedose.runtime._line_twin import line_tags

        tags = line_tags(self.layers)
        vt = {"Double": ua.VariantType.Double, "Boolean": ua.VariantType.Boolean}
        for tag in tags:
            self._nodes[tag.name] = client.get_node(tag.node)
            self._types[tag.name] = vt[tag.type]

    async def fetch(self, names: list[str]) -> list[Any]:
        """One Read service call; a bad status fails the whole read."""
        ua = self._ua
        try:
            res = await bounded(lambda: self._client.read_attributes(
                [self._nodes[n] for n in names]), self.timeout)
        except (TimeoutError, ua.UaError, OSError, EOFError) as exc:
            raise PlantIOError(f"read: {type(exc).__name__}: {exc}") from None
        out = []
        for name, dv in zip(names, res, strict=True):
            if dv.StatusCode is not None and not dv.StatusCode.is_good():
                raise PlantIOError(f"read {name}: status {dv.StatusCode.name}")
            out.append(dv.Value.Value if dv.Value is not None else None)
        return out

    async def send(self, writes: dict[str, Any]) -> None:
        """One Write service call."""
        if not writes:
            return
        ua = self._ua
        names = list(writes)
        values = [ua.DataValue(ua.Variant(writes[n], self._types[n])) for n in names]
        try:
            await bounded(lambda: self._client.write_values([self._nodes[n] for n in names],
                                                            values), self.timeout)
        except (TimeoutError, ua.UaError, OSError, EOFError) as exc:
            raise PlantIOError(f"write: {type(exc).__name__}: {exc}") from None

    async def stop(self) -> None:
        """Disconnect and stop the served twin (bounded)."""
        if self._client is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._client.disconnect(), 1.0)
            self._client = None
        if self._embedded is not None:
            await asyncio.get_running_loop().run_in_executor(None, self._embedded.stop)
            self._embedded = None
        if self.process is not None:
            await asyncio.get_running_loop().run_in_executor(None, self.process.stop)
