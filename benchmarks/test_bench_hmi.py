"""Web HMI targets (issue 20), measured in Debian's headless chromium.

Targets on the 2-core reference machine:

* sample → drawn on screen: p95 ≤ 100 ms (the runtime's publish stamps the sample's wall time;
  the page records ``Date.now()`` in the animation frame that drew it: same clock);
* first page load ≤ 1 s (navigation start → the operator screen ready with its trend drawn),
  and the CPU time chromium spends on it (all its processes, from /proc: on a busy machine the
  wall time is mostly waiting for a core);
* HMI CPU ≤ 5 % of one core with one browser attached at 10 Hz (the HMI's thread and its
  worker threads, from /proc; the control loop and the twin are not counted);
* 8 hours of 10 Hz history (288 000 rows) drawn in ≤ 1 s (request → min/max columns → drawn);
* the page works at 1280×800 and 1920×1080 (screenshots in ``.benchmarks/hmi/``).

Figures are recorded in ``extra_info`` and ``.benchmarks/hmi.json``, not asserted (the machine
is shared). ``GLUEDOSE_BENCH_S`` sets the live measurement's length (default 60 s).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import sqlite3
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
OUT = HERE.parent / ".benchmarks"
_spec = importlib.util.spec_from_file_location("hmi_rig", HERE.parent / "tests/hmi/hmi_rig.py")
assert _spec is not None
assert _spec.loader is not None
rig_mod = importlib.util.module_from_spec(_spec)
sys.modules["hmi_rig"] = rig_mod  # its dataclasses look their module up
_spec.loader.exec_module(rig_mod)

LIVE_S = float(os.environ.get("GLUEDOSE_BENCH_S", "60"))


def _record(name: str, figures: dict[str, Any]) -> None:
    OUT.mkdir(exist_ok=True)
    path = OUT / "hmi.json"
    doc = json.loads(path.read_text()) if path.exists() else {}
    doc[name] = figures
    path.write_text(json.dumps(doc, indent=2))


def _thread_cpu(tids: list[int]) -> float:
    """CPU seconds (user + system) of the given threads of this process."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for tid in tids:
        try:
            fields = Path(f"/proc/self/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
        except FileNotFoundError:
            continue
        total += int(fields[11]) + int(fields[12])
    return total / tick


def _hmi_threads() -> list[int]:
    return [t.native_id for t in threading.enumerate()
            if t.native_id is not None and (t.name == "gluedose-hmi"
                                           or t.name.startswith("asyncio_"))]


def _browser_cpu_s() -> float:
    """CPU seconds (user + system) of this process's descendants (the driver and chromium)."""
    tick = os.sysconf("SC_CLK_TCK")
    parent: dict[int, int] = {}
    cpu: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            f = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        parent[int(d.name)] = int(f[1])
        cpu[int(d.name)] = int(f[11]) + int(f[12])
    mine, todo = set(), [os.getpid()]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p and c not in mine]
        mine.update(kids)
        todo.extend(kids)
    return sum(cpu[p] for p in mine) / tick


def _login(browser: Any, url: str, w: int = 1280, h: int = 800,
           busy: list[float] | None = None) -> tuple[Any, Any, float]:
    ctx = browser.new_context(viewport={"width": w, "height": h})
    page = ctx.new_page()
    page.goto(url + "login")
    page.get_by_test_id("login-user").fill("op")
    page.get_by_test_id("login-password").fill(rig_mod.PASSWORDS["op"])
    b0 = _browser_cpu_s()
    t0 = time.perf_counter()
    page.get_by_test_id("login-submit").click()
    page.wait_for_selector("body[data-ready='1']", timeout=30_000)
    rig_mod.wait_for(lambda: page.evaluate("window.hmi.marks.firstData"), 30,
                     "the first samples drawn", interval=0.005)
    if busy is not None:  # the browser's CPU for the load: what an idle panel PC would spend
        busy.append(1e3 * (_browser_cpu_s() - b0))
    return ctx, page, time.perf_counter() - t0


@pytest.fixture(scope="module")
def browser() -> Any:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=rig_mod.chromium_path(),
                              args=rig_mod.CHROMIUM_ARGS)
        yield b
        b.close()


def test_bench_hmi_live(benchmark: Any, browser: Any, tmp_path: Path) -> None:
    """Latency, page load and HMI CPU against the runtime with the embedded twin at 10 Hz."""
    rig = rig_mod.start_rig(tmp_path, period=0.1)
    figures: dict[str, Any] = {}
    try:
        def run() -> None:
            # first page load: a fresh context (no cache), navigation → ready + trend drawn
            loads: list[float] = []
            busy: list[float] = []  # chromium's CPU time for the load [ms]
            for _ in range(3):
                ctx, page, _ = _login(browser, rig.url, busy=busy)
                loads.append(page.evaluate("window.hmi.marks.firstData - performance"
                                           ".getEntriesByType('navigation')[0].startTime"))
                ctx.close()
            figures["first_page_load_ms"] = {"each": loads, "median": float(np.median(loads))}
            figures["first_page_browser_cpu_ms"] = {"each": busy,
                                                      "median": float(np.median(busy))}
            ctx, page, _ = _login(browser, rig.url)
            page.evaluate("window.hmi.latencies.length = 0")
            tids = _hmi_threads()
            c0, w0 = _thread_cpu(tids), time.monotonic()
            end = time.monotonic() + LIVE_S
            while time.monotonic() < end:
                page.wait_for_timeout(1000)
            c1, w1 = _thread_cpu(_hmi_threads()), time.monotonic()
            lat = np.asarray(page.evaluate("window.hmi.latencies"))
            figures.update({
                "live_s": LIVE_S, "samples_drawn": int(lat.size),
                "latency_ms": {q: float(np.percentile(lat, p)) for q, p in
                               (("p50", 50), ("p95", 95), ("p99", 99))} | {
                                   "max": float(lat.max())},
                "hmi_cpu_percent": 100.0 * (c1 - c0) / (w1 - w0),
                "bus_dropped": rig.hmi.bus.dropped,
                "loadavg": os.getloadavg(),
            })
            ctx.close()
            shots = OUT / "hmi"
            shots.mkdir(parents=True, exist_ok=True)
            for w, h in ((1280, 800), (1920, 1080)):
                ctx, page, _ = _login(browser, rig.url, w, h)
                page.wait_for_timeout(1500)
                figures[f"overflow_{w}x{h}"] = page.evaluate(
                    "document.documentElement.scrollWidth") > w
                page.screenshot(path=str(shots / f"hmi-{w}x{h}.png"))
                ctx.close()

        benchmark.pedantic(run, rounds=1, iterations=1)
    finally:
        rig.close()
    benchmark.extra_info.update(figures)
    _record("live", figures)


class _StaticAccess:
    """A runtime that ran 8 h: one loop whose last period is t = 28 800 s."""

    def __init__(self, t: float) -> None:
        self.t = t

    def loop_names(self) -> tuple[str, ...]:
        return ("flow",)

    def loop_view(self, name: str) -> Any:
        from gluedose.runtime._access import LoopView

        return LoopView("flow", int(self.t * 10), self.t, 10.0, 10.0, 10.0, 5.0, 5.0, "auto",
                        0, 0, 0.0, "improved", "kg/min", "Hz",
                        limits={"u_min": -15.0, "u_max": 35.0})

    def alarm_views(self) -> list[Any]:
        return []

    def write(self, who: Any, target: str, value: Any) -> Any:
        from gluedose.runtime._access import WriteResult

        return WriteResult("BadNotWritable", "benchmark")


def _eight_hours(path: Path, n: int = 288_000, period: float = 0.1) -> None:
    from gluedose.runtime._historian import SCHEMA

    k = np.arange(n)
    t = k * period
    rng = np.random.default_rng(0)
    sp = np.where((t // 160) % 2 == 0, 10.0, 0.0)
    pv = sp + np.cumsum(rng.normal(0, 0.02, n)) * 0.1
    cv = np.clip(5 + rng.normal(0, 1, n), -15, 35)
    with sqlite3.connect(path) as db:
        db.executescript(SCHEMA)
        db.executemany("INSERT INTO samples VALUES (1, 'flow', ?, ?, ?, ?, ?, ?, ?, ?, 'auto', 0, "
                       "0.0)", ((int(a), float(b), float(b), float(c), float(d), float(d),
                                 float(e), float(e)) for a, b, c, d, e in zip(k, t, sp, pv, cv,
                                                                               strict=True)))


def test_bench_hmi_eight_hours(benchmark: Any, browser: Any, tmp_path: Path) -> None:
    """8 hours of 10 Hz history zoomed out in the browser: request → decimated → drawn."""
    from gluedose.hmi import HmiServer, SqliteHistory
    from gluedose.security import add_user, load_users

    db = tmp_path / "history.sqlite"
    _eight_hours(db)
    users = tmp_path / "users.toml"
    add_user(users, "op", "operator", rig_mod.PASSWORDS["op"])
    cold = SqliteHistory(db)  # no summary yet: the first window builds it
    t_sql = time.perf_counter()
    cold.window("flow", 0.0, 28_800.0, 1200)
    cold_ms = 1e3 * (time.perf_counter() - t_sql)
    hist = SqliteHistory(db)
    t_sql = time.perf_counter()
    hist.refresh()  # what the HMI's 5 s refresh has done by the time anyone zooms out
    refresh_ms = 1e3 * (time.perf_counter() - t_sql)
    t_sql = time.perf_counter()
    w = hist.window("flow", 0.0, 28_800.0, 1200)
    warm_ms = 1e3 * (time.perf_counter() - t_sql)
    figures: dict[str, Any] = {"rows": 288_000, "server_window_cold_ms": cold_ms,
                               "summary_refresh_ms": refresh_ms, "server_window_ms": warm_ms,
                               "points": len(w.t), "resolution_s": w.resolution,
                               "loadavg": os.getloadavg()}
    with HmiServer(_StaticAccess(28_800.0), hist, load_users(users)) as hmi:
        ctx, page, _ = _login(browser, hmi.url, 1920, 1080)
        try:
            def run() -> None:
                page.evaluate("window.hmi.history = null")
                page.evaluate("window.hmi.showWindow(0, 28800)")
                h = rig_mod.wait_for(lambda: page.evaluate("window.hmi.history"), 30,
                                     "the 8 h window", interval=0.01)
                figures.update({"drawn_ms": h["ms"], "browser_points": h["points"],
                                "raw": h["raw"]})

            benchmark.pedantic(run, rounds=1, iterations=1)
            (OUT / "hmi").mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(OUT / "hmi" / "hmi-8h.png"))
        finally:
            ctx.close()
    assert not math.isnan(figures["drawn_ms"])
    benchmark.extra_info.update(figures)
    _record("eight_hours", figures)
