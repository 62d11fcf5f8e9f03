"""The HMI's pure parts and its HTTP layer, without a browser or a runtime.

Sample bus (bounded, drop-oldest, one wake per drain), sessions (expiry, CSRF), the historian
reader's min/max decimation (against a brute-force numpy reduction of the same rows), address
parsing, and the app's security rules through Starlette's TestClient.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from gluedose.errors import ConfigError
from gluedose.hmi import SampleBus, SessionStore, SqliteHistory, parse_hmi_address
from gluedose.hmi._app import create_app
from gluedose.runtime import Historian
from gluedose.runtime._access import LoopView, Principal, WriteResult

# -- bus ---------------------------------------------------------------------------------------


class FakeLoop:
    def __init__(self) -> None:
        self.calls: list[Any] = []

    def call_soon_threadsafe(self, fn: Any) -> None:
        self.calls.append(fn)


def test_bus_drops_the_oldest_and_counts_them() -> None:
    bus = SampleBus(capacity=3, clock=lambda: 1.0)
    for k in range(5):
        bus.publish("flow", k, 0.1 * k, 1.0, 2.0, 3.0, 3.0, "auto", 0)
    got = bus.drain()
    assert [s.k for s in got] == [2, 3, 4]
    assert (bus.published, bus.dropped) == (5, 2)
    assert bus.drain() == []


def test_bus_wakes_the_hmi_once_per_drain() -> None:
    bus = SampleBus(capacity=10)
    loop = FakeLoop()
    bus.attach(loop, lambda: None)  # type: ignore[arg-type]
    for k in range(4):
        bus.publish("flow", k, 0.0, 1.0, None, 0.0, 0.0, "auto", 0)
    assert len(loop.calls) == 1
    bus.drain()
    bus.publish("flow", 4, 0.0, 1.0, None, 0.0, 0.0, "auto", 0)
    assert len(loop.calls) == 2


def test_sample_rows_are_json_safe() -> None:
    bus = SampleBus(capacity=2, clock=lambda: 5.0)
    bus.publish("flow", 1, 0.1, math.nan, None, math.inf, 1.0, "manual", 8)
    row = bus.drain()[0].row()
    assert row == [1, 0.1, None, None, None, 1.0, "manual", 8, 5.0]


def test_bus_capacity_is_checked() -> None:
    with pytest.raises(ValueError, match="capacity"):
        SampleBus(capacity=0)


# -- sessions ----------------------------------------------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_sessions_expire_when_idle_and_absolutely() -> None:
    clk = Clock()
    store = SessionStore(clk, idle_timeout=10.0, absolute_timeout=25.0)
    s = store.create(Principal("op", "operator", "test"))
    clk.t = 9.0
    assert store.get(s.token) is s  # seen: idle timer restarts
    clk.t = 18.0
    assert store.get(s.token) is s
    clk.t = 26.0
    assert store.get(s.token) is None  # absolute expiry, although seen 8 s ago
    s2 = store.create(Principal("op", "operator", "test"))
    clk.t = 36.5
    assert store.get(s2.token) is None  # idle expiry


def test_session_csrf_and_logout() -> None:
    store = SessionStore(Clock())
    s = store.create(Principal("op", "operator", "test"))
    assert store.csrf_ok(s, s.csrf)
    assert not store.csrf_ok(s, s.csrf[:-1] + ("A" if s.csrf[-1] != "A" else "B"))
    assert not store.csrf_ok(s, None)
    assert s.token != s.csrf
    store.end(s.token)
    assert store.get(s.token) is None


def test_sessions_are_bounded_and_end_by_user() -> None:
    clk = Clock()
    store = SessionStore(clk, max_sessions=2)
    a = store.create(Principal("a", "viewer", "x"))
    clk.t = 1.0
    b = store.create(Principal("b", "viewer", "x"))
    clk.t = 2.0
    c = store.create(Principal("b", "viewer", "x"))
    assert store.get(a.token) is None
    assert len(store) == 2
    assert store.end_user("b") == 2
    assert store.get(b.token) is None
    assert store.get(c.token) is None


# -- history -----------------------------------------------------------------------------------

T = 0.1


def make_history(path: Path, n: int, *, gap: tuple[int, int] = (0, 0)) -> np.ndarray:
    """n periods of one loop through the real Historian; returns the pv column (nan = NULL)."""
    rng = np.random.default_rng(1)
    pv = np.cumsum(rng.normal(size=n))
    pv[gap[0]:gap[1]] = np.nan
    h = Historian(path)
    try:
        for k in range(n):
            p = None if math.isnan(pv[k]) else float(pv[k])
            h.period("flow", k, k * T, 1.0 + 0.001 * k, p, p, 0.5 * k, 0.5 * k, "auto", 0, 0.0)
    finally:
        h.close()
    return pv


def test_window_is_min_max_per_column(tmp_path: Path) -> None:
    n = 5000
    pv = make_history(tmp_path / "h.sqlite", n, gap=(1200, 1400))
    w = SqliteHistory(tmp_path / "h.sqlite").window("flow", 10.0, 450.0, 300)
    k0, k1 = 100, 4500
    m = math.ceil((k1 - k0 + 1) / 300)
    assert not w.raw
    assert w.resolution == pytest.approx(m * T)
    assert w.samples == k1 - k0 + 1
    seg = pv[k0:k1 + 1]
    cols = [seg[i:i + m] for i in range(0, len(seg), m)]
    exp_min = [None if np.all(np.isnan(c)) else float(np.nanmin(c)) for c in cols]
    exp_max = [None if np.all(np.isnan(c)) else float(np.nanmax(c)) for c in cols]
    assert w.pv[0::2] == exp_min
    assert w.pv[1::2] == exp_max
    assert None in w.pv  # the all-NULL columns of the gap are gaps, not zeros
    assert w.t[0::2] == pytest.approx([(k0 + i * m) * T for i in range(len(cols))])
    assert w.cv[1::2][-1] == pytest.approx(0.5 * k1)  # the last column's max is its last cv


def test_short_windows_are_raw(tmp_path: Path) -> None:
    make_history(tmp_path / "h.sqlite", 300)
    w = SqliteHistory(tmp_path / "h.sqlite").window("flow", 1.0, 5.0, 100)
    assert w.raw
    assert w.resolution == pytest.approx(T)
    assert w.samples == 41
    assert w.t[0] == pytest.approx(1.0)
    assert w.t[-1] == pytest.approx(5.0)
    assert w.sp[0] == pytest.approx(1.01)


def test_csv_of_a_window(tmp_path: Path) -> None:
    make_history(tmp_path / "h.sqlite", 300)
    n = SqliteHistory(tmp_path / "h.sqlite").export_csv("flow", 2.0, 3.0, tmp_path / "w.csv")
    lines = (tmp_path / "w.csv").read_text().splitlines()
    assert n == 11
    assert len(lines) == 12
    assert lines[0].startswith("run,loop,k,t")


# -- addresses ---------------------------------------------------------------------------------


def test_hmi_address_defaults_to_loopback() -> None:
    assert parse_hmi_address("8080") == ("127.0.0.1", 8080)
    assert parse_hmi_address("localhost:81") == ("127.0.0.1", 81)
    assert parse_hmi_address("0.0.0.0:80") == ("0.0.0.0", 80)


@pytest.mark.parametrize("bad", ["", "host:80", "127.0.0.1:99999", "127.0.0.1:x"])
def test_bad_hmi_addresses_are_one_line_errors(bad: str) -> None:
    with pytest.raises(ConfigError, match="--hmi"):
        parse_hmi_address(bad)


# -- the app's rules -----------------------------------------------------------------------------


@dataclass
class Auth:
    ok: bool
    role: str = ""
    reason: str = ""
    delay_s: float = 0.0


class Users:
    def authenticate(self, name: str, password: str, client: str, now: float) -> Auth:
        role = {"op": "operator", "eng": "engineer"}.get(name)
        return Auth(True, role) if role and password == "pw" else Auth(False, "", "bad")


class Access:
    """A fake runtime: one loop; writes are recorded and refused for the wrong role."""

    def __init__(self) -> None:
        self.writes: list[tuple[str, str, Any]] = []

    def loop_names(self) -> tuple[str, ...]:
        return ("flow",)

    def loop_view(self, name: str) -> LoopView:
        return LoopView("flow", 1, 0.1, 1.0, None, None, 0.0, 0.0, "auto", 0x208, 0, 0.0,
                        "pid", limits={"u_min": -1.0, "u_max": math.inf},
                        signals={"active": 2, "model": "fast"})

    def alarm_views(self) -> list[tuple[str, Any]]:
        return []

    def write(self, who: Principal, target: str, value: Any) -> WriteResult:
        self.writes.append((who.user, target, value))
        if target.endswith("Tuning/kp") and who.role != "engineer":
            return WriteResult("BadUserAccessDenied", "needs engineer")
        return WriteResult("Good")


@pytest.fixture
def client(tmp_path: Path) -> Any:
    access = Access()
    app = create_app(access, SqliteHistory(tmp_path / "none.sqlite"), Users(), bus=SampleBus())
    with TestClient(app, base_url="http://127.0.0.1:8000") as c:
        c.access = access
        yield c


def login(c: Any, user: str) -> str:
    r = c.post("/api/login", json={"user": user, "password": "pw"})
    assert r.status_code == 200
    return str(r.json()["csrf"])


def test_the_session_cookie_is_httponly_and_samesite_strict(client: Any) -> None:
    r = client.post("/api/login", json={"user": "op", "password": "pw"})
    cookie = r.headers["set-cookie"].lower()
    assert "httponly" in cookie
    assert "samesite=strict" in cookie
    assert "path=/" in cookie
    assert "default-src 'self'" in r.headers["content-security-policy"]


def test_a_wrong_password_says_nothing_about_why(client: Any) -> None:
    r = client.post("/api/login", json={"user": "op", "password": "nope"})
    assert r.status_code == 401
    assert "bad" not in r.json()["error"]
    assert "set-cookie" not in r.headers


def test_pages_and_api_need_a_session(client: Any) -> None:
    assert client.get("/", follow_redirects=False).headers["location"] == "/login"
    assert client.get("/api/loops").status_code == 401
    with pytest.raises(WebSocketDisconnect) as exc, client.websocket_connect("/ws") as ws:
        ws.receive_text()
    assert exc.value.code == 4401


def test_writes_need_the_csrf_token_and_this_origin(client: Any) -> None:
    csrf = login(client, "op")
    body = {"target": "Loops/flow/Setpoint", "value": 2.0}
    assert client.post("/api/write", json=body).status_code == 403
    r = client.post("/api/write", json=body, headers={"X-CSRF-Token": csrf,
                                                      "Origin": "http://evil.example"})
    assert r.status_code == 403
    assert client.access.writes == []
    r = client.post("/api/write", json=body, headers={"X-CSRF-Token": csrf,
                                                      "Origin": "http://127.0.0.1:8000"})
    assert r.status_code == 200
    assert client.access.writes == [("op", "Loops/flow/Setpoint", 2.0)]


def test_write_results_map_to_http_statuses(client: Any) -> None:
    csrf = login(client, "op")
    r = client.post("/api/write", json={"target": "Loops/flow/Tuning/kp", "value": 1.0},
                    headers={"X-CSRF-Token": csrf})
    assert r.status_code == 403
    assert r.json()["code"] == "BadUserAccessDenied"
    r = client.post("/api/write", content=b"{not json", headers={"X-CSRF-Token": csrf})
    assert r.status_code == 422


def test_role_gated_pages(client: Any) -> None:
    login(client, "op")
    assert client.get("/recipes").status_code == 403
    assert client.get("/audit").status_code == 403
    client.post("/api/login", json={"user": "eng", "password": "pw"})
    assert client.get("/recipes").status_code == 200
    assert client.get("/audit").status_code == 403


def test_loop_view_json_decodes_status_words(client: Any) -> None:
    login(client, "op")
    v = client.get("/api/loops").json()["loops"][0]
    assert v["status_names"] == ["io_read", "pv_nan"]
    assert v["limits"] == {"u_min": -1.0, "u_max": None}
    assert v["pv"] is None


def test_history_arguments_are_checked(client: Any) -> None:
    login(client, "op")
    assert client.get("/api/history?loop=core&t0=0&t1=1").status_code == 422
    assert client.get("/api/history?loop=flow&t0=2&t1=1").status_code == 422
    assert client.get("/api/history?loop=flow&t0=0&t1=1&columns=0").status_code == 422


def test_wide_windows_come_from_block_summaries(tmp_path: Path) -> None:
    """Hours-wide windows: columns of whole 5 s blocks (50 periods) + the unsummarised tail."""
    from gluedose.hmi._history import BLOCK_S

    n = 20_037  # 400 whole blocks and a tail of 37 periods
    pv = make_history(tmp_path / "h.sqlite", n, gap=(5000, 5230))
    hist = SqliteHistory(tmp_path / "h.sqlite")
    hist.refresh()
    w = hist.window("flow", 3.0, (n - 1) * T, 100)
    size = round(BLOCK_S / T)
    m = math.ceil((n - 30) / 100)
    per_col = math.ceil(m / size) * size  # whole blocks per column
    assert w.resolution == pytest.approx(per_col * T)
    assert w.samples == n
    cols = [pv[i:i + per_col] for i in range(0, n, per_col)]
    exp_min = [None if np.all(np.isnan(c)) else float(np.nanmin(c)) for c in cols]
    exp_max = [None if np.all(np.isnan(c)) else float(np.nanmax(c)) for c in cols]
    assert w.pv[0::2] == exp_min
    assert w.pv[1::2] == exp_max
    assert w.cv[-1] == pytest.approx(0.5 * (n - 1))  # the tail's newest output is there
    # the same window before any summary exists: the same answer
    assert SqliteHistory(tmp_path / "h.sqlite").window("flow", 3.0, (n - 1) * T, 100).pv == w.pv
