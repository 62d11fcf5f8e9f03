"""The HMI against a real runtime: run_async with the embedded twin, tapped, plus an HmiServer.

Shared by tests/hmi and benchmarks/ (the benchmark loads this file by its path).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import shutil
import sqlite3
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from gluedose.blocks import Commands
from gluedose.hmi import HmiServer, SqliteHistory, StationView
from gluedose.hmi.demo import AlarmCommand, RuntimeTap, TapAccess
from gluedose.runtime import CommandInbox, build_settings, run_async
from gluedose.runtime._access import (
    ALARM_WRITE_ROLE,
    LOOP_WRITE_ROLE,
    STATION_WRITE_ROLE,
    Principal,
    WriteResult,
    role_allows,
)
from gluedose.security import add_user, load_users

PASSWORDS = {"viewer": "viewer-pass-1", "op": "operator-pass-1", "eng": "engineer-pass-1",
             "admin": "admin-pass-01"}
ROLES = {"viewer": "viewer", "op": "operator", "eng": "engineer", "admin": "admin"}

CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


def chromium_path() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        raise RuntimeError("Debian's chromium is not installed (make test installs it)")
    return path


def wait_for(cond: Callable[[], Any], timeout: float = 20.0, what: str = "condition",
             interval: float = 0.05) -> Any:
    """Poll ``cond`` until truthy (bounded in time); return its value."""
    end = time.monotonic() + timeout
    while True:
        v = cond()
        if v:
            return v
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


class InterimWriter:
    """The runtime's write path for the rig until the security branch's gateway is merged.

    Role check by the shared role table (:func:`role_allows` and the ``*_WRITE_ROLE`` maps of
    runtime._access), values checked, commands to the inbox, alarm commands to the tap, an
    audit row in the historian's ``audit`` table for every attempt.
    """

    def __init__(self, inbox: CommandInbox, access: TapAccess, db: Path,
                 station: FakeStation | None = None) -> None:
        self.inbox, self.access, self.db, self.station = inbox, access, db, station
        self.lock = threading.Lock()

    def _audit(self, who: Principal, target: str, value: Any, res: WriteResult) -> WriteResult:
        with self.lock, contextlib.closing(sqlite3.connect(self.db, timeout=5.0)) as db:
            db.execute("INSERT INTO audit(wall, user, role, client, target, old, new, result) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                       (time.time(), who.user, who.role, who.client, target, res.old,
                        repr(value), res.code))
            db.commit()
        return res

    def __call__(self, who: Principal, target: str, value: Any) -> WriteResult:
        return self._audit(who, target, value, self._write(who, target, value))

    def _write(self, who: Principal, target: str, value: Any) -> WriteResult:
        parts = target.split("/")
        if parts[0] == "Loops" and len(parts) >= 3:
            loop, what = parts[1], parts[2]
            need = LOOP_WRITE_ROLE.get(what)
            if need is None:
                return WriteResult("BadNodeIdUnknown", f"no target {target}")
            if not role_allows(who.role, need):
                return WriteResult("BadUserAccessDenied", f"{target} needs role {need}")
            if what == "Mode":
                if value not in ("auto", "manual", "inactive"):
                    return WriteResult("BadOutOfRange", f"mode {value!r}")
                self.inbox.post(loop, Commands(mode=value, source=who.user))
            elif what in ("Setpoint", "ManualValue"):
                if isinstance(value, bool) or not isinstance(value, int | float) or \
                        not math.isfinite(value):
                    return WriteResult("BadTypeMismatch", "a finite number is needed")
                self.inbox.post(loop, Commands(setpoint=float(value), source=who.user)
                                if what == "Setpoint" else
                                Commands(manual_value=float(value), source=who.user))
            else:
                return WriteResult("BadNotWritable", f"{target} is not applied by this rig")
            return WriteResult("Good", new=repr(value))
        if parts[0] == "Alarms" and len(parts) == 4:
            need = ALARM_WRITE_ROLE.get(parts[3])
            if need is None:
                return WriteResult("BadNodeIdUnknown", f"no target {target}")
            if not role_allows(who.role, need):
                return WriteResult("BadUserAccessDenied", f"{target} needs role {need}")
            action = {"Acknowledge": "ack", "Shelve": "shelve", "Unshelve": "unshelve"}[parts[3]]
            reason, duration = "", 0.0
            if action == "shelve":
                if not (isinstance(value, dict) and str(value.get("reason", "")).strip()
                        and isinstance(value.get("duration"), int | float)
                        and value["duration"] > 0):
                    return WriteResult("BadInvalidArgument", "shelving needs reason + duration")
                reason, duration = str(value["reason"]), float(value["duration"])
            self.access.post_alarm(AlarmCommand(parts[1], parts[2], action, who.user, reason,
                                                duration))
            return WriteResult("Good")
        if parts[0] == "Station" and len(parts) == 3 and parts[1] == "Recipe":
            need = STATION_WRITE_ROLE["Recipe"]
            if not role_allows(who.role, need):
                return WriteResult("BadUserAccessDenied", f"{target} needs role {need}")
            if self.station is None:
                return WriteResult("BadNodeIdUnknown", "no station")
            from gluedose.errors import ConfigError
            from gluedose.hmi import parse_recipe
            try:
                recipe = parse_recipe(value)
            except ConfigError as exc:
                return WriteResult("BadOutOfRange", str(exc))
            old = self.station.set_recipe(parts[2], recipe.as_dict())
            return WriteResult("Good", old=repr(old), new=repr(recipe.as_dict()))
        return WriteResult("BadNodeIdUnknown", f"no target {target}")


class FakeStation:
    """A StationSource for the mimic: a fixed station whose recipes the writer changes."""

    def __init__(self, view: StationView) -> None:
        self._view = view
        self._lock = threading.Lock()

    def station_view(self) -> StationView:
        with self._lock:
            return self._view

    def set_recipe(self, layer: str, shares: dict[str, float]) -> dict[str, float]:
        with self._lock:
            cases = list(self._view.cases)
            for i, c in enumerate(cases):
                if c.layer == layer:
                    old = dict(c.recipe)
                    cases[i] = replace(c, recipe=shares)
            self._view = replace(self._view, cases=tuple(cases))
            return old


def fake_station() -> StationView:
    from gluedose.hmi import BarrelView, CaseView, TankView
    from gluedose.line._recipe import MATERIAL_DEFAULTS, RAW_MATERIALS

    tanks = tuple(TankView(m, MATERIAL_DEFAULTS[m]["tank_initial"],
                           MATERIAL_DEFAULTS[m]["tank_capacity"], MATERIAL_DEFAULTS[m]["tank_low"],
                           MATERIAL_DEFAULTS[m]["tank_empty"]) for m in RAW_MATERIALS)
    recipe = {"adhesive": 82.0, "curing_agent": 8.0, "waterproof_agent": 5.0,
              "curing_buffer_agent": 2.0, "water": 3.0}

    def case(layer: str, step: str, level: float) -> CaseView:
        barrels = tuple(BarrelView(m, 0.4 * 600 * recipe[m] / 100, 600 * recipe[m] / 100,
                                   MATERIAL_DEFAULTS[m]["barrel_capacity"], False, False,
                                   step == "fill", False, False, 12.0, 90.0)
                        for m in RAW_MATERIALS)
        return CaseView(layer, level, 3000.0, 300.0, 1200.0, 1800.0, step, 12.0,
                        90.0 if step == "fill" else None, step == "agitate", 3, barrels,
                        dict(recipe))

    return StationView(120.0, tanks, (case("surface", "fill", 1100.0),
                                      case("core", "agitate", 1700.0)))


@dataclass
class Rig:
    """A running runtime with its HMI."""

    out: Path
    hmi: HmiServer
    access: TapAccess
    inbox: CommandInbox
    station: FakeStation
    thread: threading.Thread
    stop: Callable[[], None]
    errors: list[BaseException] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def db(self) -> Path:
        return self.out / "history.sqlite"

    @property
    def url(self) -> str:
        return self.hmi.url

    def rows(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        with contextlib.closing(sqlite3.connect(f"file:{self.db}?mode=ro", uri=True,
                                                timeout=5.0)) as db:
            return db.execute(sql, args).fetchall()

    def close(self) -> None:
        self.stop()
        self.thread.join(30.0)
        self.hmi.stop()
        if self.thread.is_alive():
            raise RuntimeError("the runtime thread did not stop")


def start_rig(out: Path, *, period: float = 0.1, faults: str | None = None,
              users: Path | None = None) -> Rig:
    """Start the runtime (embedded twin, realtime) and the HMI; return once both serve."""
    out.mkdir(parents=True, exist_ok=True)
    if users is None:
        users = out / "users.toml"
        for name, pw in PASSWORDS.items():
            add_user(users, name, ROLES[name], pw)
    settings = build_settings(None, plant="twin", period=period, clock="realtime",
                              duration=0.0, faults=faults, out=str(out / "run"))
    inbox = CommandInbox()
    station = FakeStation(fake_station())
    access = TapAccess(lambda who, target, value: writer(who, target, value))
    run_dir = out / "run"
    run_dir.mkdir(parents=True, exist_ok=True)
    hmi = HmiServer(access, SqliteHistory(run_dir / "history.sqlite"), load_users(users),
                    station=station, audit_rows=lambda n: audit_rows(run_dir / "history.sqlite", n))
    writer = InterimWriter(inbox, access, run_dir / "history.sqlite", station)
    tap = RuntimeTap(access, hmi.publish, pv_unit="kg/min", cv_unit="Hz")
    ready = threading.Event()
    box: dict[str, Any] = {}
    errors: list[BaseException] = []

    def on_ready(loop: Any) -> None:
        tap.attach(loop)
        ready.set()

    def run() -> None:
        async def main() -> dict[str, Any]:
            box["loop"] = asyncio.get_running_loop()
            box["stop"] = stop = asyncio.Event()
            return await run_async(settings, stop, inbox, on_ready=on_ready)
        try:
            box["summary"] = asyncio.run(main())
        except BaseException as exc:
            errors.append(exc)
            ready.set()

    t = threading.Thread(target=run, name="rig-runtime", daemon=True)
    t.start()
    if not ready.wait(180.0) or errors:
        raise RuntimeError(f"the runtime did not start: {errors}")
    hmi.start()

    def stop() -> None:
        loop = box.get("loop")
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(box["stop"].set)

    rig = Rig(run_dir, hmi, access, inbox, station, t, stop, errors)
    wait_for(lambda: access.loop_names(), 20.0, "the loop's first period")
    return rig


def audit_rows(db: Path, limit: int) -> list[dict[str, Any]]:
    cols = ("id", "wall", "user", "role", "client", "target", "old", "new", "result")
    with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True)) as c:
        rows = c.execute(f"SELECT {', '.join(cols)} FROM audit ORDER BY id DESC LIMIT ?",
                         (limit,)).fetchall()
    return [dict(zip(cols, r, strict=True)) for r in rows]
