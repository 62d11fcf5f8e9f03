"""The runtime's own services: its OPC UA server (``--serve``) and web HMI (``--hmi``).

Both read the loops through one :class:`RuntimeCore` and write through one
:class:`~gluedose.runtime._gateway.Gateway` (role check → validation → audit row → the loop's
command inbox), so a check is written once. The core keeps a snapshot of each loop, refreshed by
the control thread after each period (:meth:`RuntimeCore.refresh`, a few microseconds; the
controller's named signals every :data:`SIGNALS_EVERY` seconds), and hands the servers their
copies under a lock; the servers run on threads and event loops of their own, started before
the control thread raises its priority, so they keep the normal one. Audit rows go to the
historian (hash-chained there).
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gluedose.blocks import AlarmView, Commands, LoopOutput
from gluedose.runtime._access import LoopView
from gluedose.runtime._config import RunSettings
from gluedose.runtime._loop_run import CommandInbox, LoopRun

log = logging.getLogger(__name__)

SIGNALS_EVERY = 0.1  # [s] of loop time between two reads of the controller's named signals


def _floats(m: Mapping[str, Any]) -> dict[str, Any]:
    """Numbers as floats, text as text (the faceplate shows both), the rest dropped."""
    out: dict[str, Any] = {}
    for k, v in m.items():
        if isinstance(v, bool):
            continue
        if isinstance(v, int | float):
            out[str(k)] = float(v)
        elif isinstance(v, str):
            out[str(k)] = v
    return out


class RuntimeCore:
    """The running loops as the gateway sees them (the gateway's ``GatewayCore``; thread-safe).

    Parameters
    ----------
    loops : sequence of LoopRun
        The run's loops.
    inbox : CommandInbox
        Where accepted commands go.
    historian : object
        The run's historian (its ``audit`` stores the rows).
    """

    def __init__(self, loops: list[LoopRun], inbox: CommandInbox, historian: Any) -> None:
        self._loops = {lp.name: lp for lp in loops}
        self._inbox = inbox
        self._historian = historian
        self._lock = threading.Lock()
        self._views: dict[str, LoopView] = {}
        self._alarms: dict[str, list[tuple[str, AlarmView]]] = {}
        self._signals: dict[str, dict[str, Any]] = {}
        self._next_signals: dict[str, int] = {}
        for lp in loops:
            self.refresh(lp)

    def refresh(self, loop: LoopRun, out: LoopOutput | None = None) -> None:
        """The loop's snapshot after its last period (control thread)."""
        name = loop.name
        k = out.k if out is not None else -1
        if k >= self._next_signals.get(name, -1):
            try:
                sig = _floats(loop.controller.signals())
            except (AttributeError, NotImplementedError, ValueError, TypeError):
                sig = {}
            self._signals[name] = sig
            self._next_signals[name] = k + max(1, round(SIGNALS_EVERY / loop.settings.period))
        f = loop.view_fields()
        view = LoopView(
            name=name, k=f["k"], t=f["t"], sp=f["sp"], pv=f["pv"], pv_raw=f["pv_raw"],
            cv=f["cv"], cv_applied=f["cv_applied"], mode=f["mode"], status=f["status"],
            latched=f["latched"], manual_value=f["manual_value"], kind=f["kind"],
            pv_unit=loop.settings.pv_unit, cv_unit=loop.settings.cv_unit, limits=f["limits"],
            tuning=f["tuning"], signals=self._signals.get(name, {}))
        alarms = [(name, v) for v in loop.block.alarm_views()]
        with self._lock:
            self._views[name] = view
            self._alarms[name] = alarms

    # -- GatewayCore ----------------------------------------------------------------------------
    def loop_names(self) -> tuple[str, ...]:
        """The loops."""
        return tuple(self._loops)

    def loop_view(self, name: str) -> LoopView:
        """One loop after its last period (KeyError for an unknown loop)."""
        with self._lock:
            return self._views[name]

    def alarm_views(self) -> list[tuple[str, Any]]:
        """(area, AlarmView) of every alarm."""
        with self._lock:
            return [a for lst in self._alarms.values() for a in lst]

    def post(self, area: str, cmd: Commands) -> None:
        """Queue ``cmd`` for the loop ``area`` (KeyError for an unknown one)."""
        if area not in self._loops:
            raise KeyError(area)
        self._inbox.post(area, cmd)

    def audit(self, user: str, role: str, client: str, target: str, old: str, new: str,
              result: str) -> None:
        """One audit row into the historian (it raises if it cannot take it)."""
        self._historian.audit(user, role, client, target, old, new, result)


class Services:
    """The OPC UA server and the HMI of one run, as its settings ask (either may be off).

    Parameters
    ----------
    s : RunSettings
        ``serve``, ``hmi``, ``users``, ``pki``, ``insecure``.
    loops : list of LoopRun
        The run's loops.
    inbox : CommandInbox
        Their command inbox.
    historian : object
        The run's historian (audit rows, the HMI's trend).
    history_path : Path
        The historian's file (the HMI reads it).
    station : object, optional
        The mixing station's view for the HMI's mimic (``station_view()``), when the run has one.
    """

    def __init__(self, s: RunSettings, loops: list[LoopRun], inbox: CommandInbox,
                 historian: Any, history_path: Path, station: Any = None) -> None:
        self.server: Any = None
        self.hmi: Any = None
        self.core: RuntimeCore | None = None
        self.gateway: Any = None
        if s.serve is None and s.hmi is None:
            return
        from gluedose.runtime._gateway import Gateway

        self.core = RuntimeCore(loops, inbox, historian)
        self.gateway = gateway = Gateway(self.core)
        users = None
        if s.users is not None:
            from gluedose.security import load_users

            users = load_users(s.users)
        if s.serve is not None:
            from gluedose.runtime._server import OpcuaServer

            self.server = OpcuaServer(gateway, s.serve, users=users, pki_dir=s.pki,
                                      insecure=s.insecure)
        if s.hmi is not None:
            from gluedose.hmi import HmiServer, SqliteHistory, parse_hmi_address

            host, port = parse_hmi_address(s.hmi)
            self.hmi = HmiServer(gateway, SqliteHistory(history_path, run=historian.run),
                                 users, host=host, port=port, station=station,
                                 audit_rows=lambda n: _audit_rows(history_path, n))

    def start(self) -> list[str]:
        """Start what is on (bounded waits; ConfigError if a port or the PKI is wrong)."""
        said = []
        if self.server is not None:
            self.server.start()
            said.append(f"OPC UA server {self.server.url}")
        if self.hmi is not None:
            self.hmi.start()
            said.append(f"HMI http://{self.hmi.host}:{self.hmi.port}/")
        return said

    def period(self, loop: LoopRun, out: LoopOutput) -> None:
        """After each period of each loop (control thread): refresh, publish (non-blocking)."""
        if self.core is None:
            return
        self.core.refresh(loop, out)
        if self.server is not None:
            self.server.publish()
        if self.hmi is not None:
            self.hmi.publish(loop.name, out.k, out.k * loop.settings.period, out.sp, out.pv,
                             out.cv if math.isfinite(out.cv) else out.cv_applied,
                             out.cv_applied, out.mode, out.status)

    def stop(self) -> None:
        """Stop both (bounded)."""
        for svc in (self.hmi, self.server):
            if svc is not None:
                try:
                    svc.stop()
                except (OSError, RuntimeError, TimeoutError) as exc:  # the run ends anyway
                    log.error("stopping %s: %s", type(svc).__name__, exc)


def _audit_rows(path: Path, n: int) -> list[dict[str, Any]]:
    """The newest ``n`` audit rows of the historian file (the HMI's audit view)."""
    import sqlite3

    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5.0)
    try:
        cur = db.execute("SELECT id, wall, user, role, client, target, old, new, result "
                         "FROM audit ORDER BY id DESC LIMIT ?", (int(n),))
        cols = [c[0] for c in cur.description]
        return [dict(zip(cols, r, strict=True)) for r in cur.fetchall()]
    finally:
        db.close()
