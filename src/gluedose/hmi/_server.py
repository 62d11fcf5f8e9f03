"""The HMI server: uvicorn on a thread and an event loop of its own, inside the runtime process.

The control loop's event loop never runs HMI work: :class:`HmiServer` starts a thread that runs
its own asyncio loop with uvicorn serving the app of :func:`~gluedose.hmi.create_app`. The only
call the control loop makes is :meth:`HmiServer.publish` (a bounded drop-oldest append, see
:class:`~gluedose.hmi.SampleBus`); the HMI reads the runtime through the thread-safe
:class:`~gluedose.runtime._access.RuntimeAccess` and the historian file, and writes only through
``RuntimeAccess.write``. The listening socket is bound by :meth:`start` before the thread runs,
so a port in use is a one-line :class:`ConfigError` at start, and port 0 takes a free port.

Addresses: ``--hmi HOST:PORT``, ``--hmi :PORT`` or ``--hmi PORT`` (loopback), default host
``127.0.0.1``. A non-loopback host is served (a panel PC on the line's network) with a warning:
the HMI speaks plain HTTP, so put it behind a TLS proxy on such a network.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import logging
import socket
import threading
from collections.abc import Callable
from typing import Any

from gluedose.errors import ConfigError, MissingDependency
from gluedose.hmi._bus import DEFAULT_CAPACITY, SampleBus
from gluedose.hmi._history import HistoryReader
from gluedose.hmi._sessions import SessionStore
from gluedose.hmi._station import StationSource
from gluedose.runtime._access import RuntimeAccess

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
#: Bound on the start (bind + app startup) and on the stop [s].
START_TIMEOUT = 10.0
STOP_TIMEOUT = 5.0


def parse_hmi_address(text: str, where: str = "--hmi") -> tuple[str, int]:
    """``HOST:PORT`` | ``:PORT`` | ``PORT`` | ``[V6]:PORT`` → (host, port); loopback by default.

    Examples
    --------
    >>> parse_hmi_address("8080"), parse_hmi_address(":8080"), parse_hmi_address("[::1]:80")
    (('127.0.0.1', 8080), ('127.0.0.1', 8080), ('::1', 80))

    Raises
    ------
    ConfigError
        One line naming ``where`` and the value.
    """
    s = text.strip()
    host, sep, port_s = s.rpartition(":")
    if not sep:
        host, port_s = "", s
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    host = host or DEFAULT_HOST
    if host == "localhost":
        host = DEFAULT_HOST
    try:
        port = int(port_s)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise ConfigError(f"{where} {text!r}: expected HOST:PORT with a port 0..65535")
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise ConfigError(f"{where} {text!r}: the host must be an IP address "
                          "(127.0.0.1 for this machine only)") from None
    return host, port


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(64)
        sock.setblocking(False)
    except OSError as exc:
        sock.close()
        raise ConfigError(f"--hmi {host}:{port}: cannot listen: {exc.strerror or exc}") from None
    return sock


class HmiServer:
    """The web HMI of a running runtime (module docstring).

    Parameters
    ----------
    access : RuntimeAccess
        The runtime: loop views, alarms, the one write path.
    history : HistoryReader
        The historian (trend zoom/pan, CSV export).
    users : Authenticator
        The runtime's users (``gluedose.security.load_users(path)``).
    host, port : str, int
        Where to listen (default loopback; port 0: a free port, see :attr:`port`).
    station : StationSource, optional
        The mixing station, when the runtime runs the line.
    audit_rows : callable, optional
        ``audit_rows(limit)`` → newest audit rows as dicts, for the admin's audit view.
    queue_capacity : int, optional
        Bound of the sample queue between the control loop and the HMI [samples].
    """

    def __init__(self, access: RuntimeAccess, history: HistoryReader, users: Any, *,
                 host: str = DEFAULT_HOST, port: int = 0, station: StationSource | None = None,
                 audit_rows: Callable[[int], list[dict[str, Any]]] | None = None,
                 queue_capacity: int = DEFAULT_CAPACITY) -> None:
        self.access = access
        self.history = history
        self.users = users
        self.host, self.port = parse_hmi_address(f"[{host}]:{port}" if ":" in host
                                                 else f"{host}:{port}")
        self.station = station
        self.audit_rows = audit_rows
        self.bus = SampleBus(queue_capacity)
        self.sessions = SessionStore()
        self._thread: threading.Thread | None = None
        self._server: Any = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    @property
    def url(self) -> str:
        """The HMI's address (``http://127.0.0.1:PORT/``)."""
        h = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{h}:{self.port}/"

    def publish(self, loop: str, k: int, t: float, sp: float, pv: float | None, cv: float,
                cv_applied: float, mode: str, status: int) -> None:
        """Hand one period to the HMI (never blocks; see :meth:`SampleBus.publish`)."""
        self.bus.publish(loop, k, t, sp, pv, cv, cv_applied, mode, status)

    def start(self) -> None:
        """Bind, start the thread and wait (bounded) until the app serves.

        Raises
        ------
        ConfigError
            The address cannot be listened on.
        MissingDependency
            ``gluedose[hmi]`` is not installed.
        """
        try:
            import uvicorn
        except ImportError as exc:
            raise MissingDependency("the web HMI needs: pip install 'gluedose[hmi]'") from exc
        from gluedose.hmi._app import create_app

        if not ipaddress.ip_address(self.host).is_loopback:
            log.warning("HMI on %s: plain HTTP on a non-loopback address; use a TLS proxy "
                        "on the plant network", self.host)
        sock = _bind(self.host, self.port)
        self.port = int(sock.getsockname()[1])
        app = create_app(self.access, self.history, self.users, bus=self.bus,
                         station=self.station, sessions=self.sessions,
                         audit_rows=self.audit_rows, on_started=self._ready.set)
        config = uvicorn.Config(app, log_level="warning", lifespan="on", ws="websockets-sansio",
                                access_log=False, timeout_graceful_shutdown=2)
        server = uvicorn.Server(config)
        self._server = server

        def run() -> None:
            try:
                asyncio.run(server.serve(sockets=[sock]))
            except BaseException as exc:  # reported to start() / stop(), logged
                self._error = exc
                log.exception("HMI server stopped with an error")
            finally:
                sock.close()
                self._ready.set()

        self._thread = threading.Thread(target=run, name="gluedose-hmi", daemon=True)
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT) or self._error is not None:
            self.stop()
            raise ConfigError(f"--hmi {self.host}:{self.port}: the HMI did not start"
                              + (f": {self._error}" if self._error else
                                 f" within {START_TIMEOUT:g} s"))
        log.info("HMI serving on %s", self.url)

    def stop(self) -> None:
        """Close the browsers' connections and stop the thread (bounded)."""
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(STOP_TIMEOUT)
            if self._thread.is_alive():
                self._server.force_exit = True
                self._thread.join(STOP_TIMEOUT)
                if self._thread.is_alive():
                    log.error("HMI thread did not stop within %.0f s", 2 * STOP_TIMEOUT)
        self._thread = None

    def __enter__(self) -> HmiServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        with contextlib.suppress(Exception):
            self.stop()
