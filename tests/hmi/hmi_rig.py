"""The HMI against a real runtime: run_async with the embedded twin, tapped, plus an HmiServer.

Shared by tests/hmi and benchmarks/ (the benchmark loads this file by its path).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import shutil
import sqlite3
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gluedose.hmi import HmiServer, StationView
from gluedose.runtime import build_settings, run_async
from gluedose.runtime._gateway import Gateway
from gluedose.security import add_user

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


class FakeStation:
    """A StationSource for the mimic: a fixed station."""

    def __init__(self, view: StationView) -> None:
        self._view = view
        self._lock = threading.Lock()

    def station_view(self) -> StationView:
        with self._lock:
            return self._view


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
    """A running runtime with its HMI (``gluedose run --hmi``, the runner's own services)."""

    out: Path
    hmi: HmiServer
    access: Gateway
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
        self.thread.join(60.0)
        if self.thread.is_alive():
            raise RuntimeError("the runtime thread did not stop")


def start_rig(out: Path, *, period: float = 0.1, faults: str | None = None,
              users: Path | None = None) -> Rig:
    """Start the runtime (embedded twin, realtime) with its HMI; return once both serve."""
    out.mkdir(parents=True, exist_ok=True)
    if users is None:
        users = out / "users.toml"
        for name, pw in PASSWORDS.items():
            add_user(users, name, ROLES[name], pw)
    run_dir = out / "run"
    settings = build_settings(None, plant="twin", period=period, clock="realtime",
                              duration=0.0, faults=faults, out=str(run_dir),
                              hmi="127.0.0.1:0", users=str(users))
    settings = dataclasses.replace(settings, pv_unit="kg/min", cv_unit="Hz")
    station = FakeStation(fake_station())
    ready = threading.Event()
    box: dict[str, Any] = {}
    errors: list[BaseException] = []

    def on_ready(loop: Any) -> None:
        box["services"] = loop.services
        ready.set()

    def run() -> None:
        async def main() -> dict[str, Any]:
            box["loop"] = asyncio.get_running_loop()
            box["stop"] = stop = asyncio.Event()
            return await run_async(settings, stop, on_ready=on_ready, station=station)
        try:
            box["summary"] = asyncio.run(main())
        except BaseException as exc:
            errors.append(exc)
            ready.set()

    t = threading.Thread(target=run, name="rig-runtime", daemon=True)
    t.start()
    if not ready.wait(300.0) or errors:
        raise RuntimeError(f"the runtime did not start: {errors}")

    def stop() -> None:
        loop = box.get("loop")
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(box["stop"].set)

    svc = box["services"]
    rig = Rig(run_dir, svc.hmi, svc.gateway, station, t, stop, errors)
    wait_for(lambda: rig.rows("SELECT count(*) FROM samples")[0][0] > 0
             if rig.db.exists() else False, 60.0, "the loop's first period")
    return rig
