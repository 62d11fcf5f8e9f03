"""The HMI in a real headless Chromium against a real runtime (embedded twin, realtime, 10 Hz).

One runtime + HMI for the module (fixture ``rig``, tests/hmi/conftest.py); the tests run in file
order on it. The twin injects a 1 s NaN fault at t = 0.5 s, which raises the ``pv_nan`` alarm.
Every wait is bounded polling (``wait_for`` or Playwright's own bounded waits).
"""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx2 as httpx
import pytest
from hmi_rig import PASSWORDS, Rig, wait_for
from websockets.sync.client import connect

pytestmark = pytest.mark.integration

SPAN = 50.0  # the pump's span u_max - u_min of plant-scale-noise [Hz]


def faceplate(page: Any, loop: str = "flow") -> Any:
    return page.get_by_test_id(f"loop-{loop}")


def number(page: Any, testid: str, loop: str = "flow") -> float:
    return float(faceplate(page, loop).get_by_test_id(testid).inner_text())


def last_row(rig: Rig) -> tuple[Any, ...]:
    return rig.rows("SELECT k, sp, pv, cv_applied, mode FROM samples WHERE loop = 'flow' "
                    "ORDER BY k DESC LIMIT 1")[0]


@contextlib.contextmanager
def api_session(rig: Rig, user: str) -> Iterator[tuple[httpx.Client, str]]:
    """A logged-in HTTP client (no browser) and its CSRF token."""
    with httpx.Client(base_url=rig.url, timeout=20.0) as c:
        r = c.post("/api/login", json={"user": user, "password": PASSWORDS[user]})
        assert r.status_code == 200, r.text
        yield c, r.json()["csrf"]


def test_login_shows_live_pv_and_a_moving_trend(login: Any, rig: Rig, artefacts: Path) -> None:
    page = login("op")
    fp = faceplate(page)
    wait_for(lambda: fp.get_by_test_id("mode").inner_text() == "auto", 20, "auto after the fault")
    assert "kg/min" in fp.inner_text()
    assert "Hz" in fp.inner_text()
    first_pv = fp.get_by_test_id("pv").inner_text()
    wait_for(lambda: fp.get_by_test_id("pv").inner_text() != first_pv, 20, "the PV to move")
    trend = page.get_by_test_id("trend")
    t1 = float(wait_for(lambda: trend.get_attribute("data-last-t"), 20, "a drawn trend"))
    wait_for(lambda: float(trend.get_attribute("data-last-t") or 0) > t1 + 0.5, 20,
             "the trend to move")
    assert page.locator("[data-testid='trend'] canvas").count() >= 1
    # the controller's named signals and the status in words
    assert fp.get_by_test_id("signals").locator("tr").count() > 3
    assert fp.get_by_test_id("status").inner_text() in ("ok", "") or \
        re.fullmatch(r"[a-z_, ]+", fp.get_by_test_id("status").inner_text())
    wait_for(lambda: page.evaluate("window.hmi.latencies.length") > 5, 20, "drawn samples")
    fp.screenshot(path=str(artefacts / "faceplate.png"))
    assert (artefacts / "faceplate.png").stat().st_size > 1000


def test_setpoint_from_the_faceplate_reaches_the_historian(login: Any, rig: Rig) -> None:
    page = login("op")
    fp = faceplate(page)
    fp.get_by_test_id("sp-input").fill("7.25")
    fp.get_by_test_id("sp-apply").click()
    wait_for(lambda: abs(last_row(rig)[1] - 7.25) < 1e-12, 20, "sp = 7.25 in the historian")
    wait_for(lambda: fp.get_by_test_id("sp").inner_text() == "7.250", 20, "the faceplate's SP")
    assert rig.rows("SELECT count(*) FROM events WHERE kind = 'write' AND text LIKE "
                    "'setpoint 7.25 by op%'")[0][0] == 1


def test_manual_mode_and_value_reach_the_pump_bumplessly(login: Any, rig: Rig) -> None:
    page = login("op")
    fp = faceplate(page)
    fp.get_by_test_id("mode-manual").click()
    wait_for(lambda: fp.get_by_test_id("mode").inner_text() == "manual", 20, "manual mode")
    k_m = wait_for(lambda: rig.rows("SELECT min(k) FROM samples WHERE loop = 'flow' AND "
                                    "mode = 'manual'")[0][0], 20, "a manual row")
    before, after = rig.rows("SELECT cv_applied FROM samples WHERE loop = 'flow' AND k IN "
                             "(?, ?) ORDER BY k", (k_m - 1, k_m))
    assert abs(after[0] - before[0]) <= 1e-6 * SPAN  # auto -> manual: the output does not jump
    fp.get_by_test_id("manual-input").fill("3.5")
    fp.get_by_test_id("manual-apply").click()
    wait_for(lambda: abs(last_row(rig)[3] - 3.5) < 1e-12, 20, "cv_applied = 3.5 at the pump")
    wait_for(lambda: fp.get_by_test_id("cv").inner_text() == "3.500", 20, "the faceplate's CV")
    wait_for(lambda: fp.get_by_test_id("manual-value").inner_text() == "3.500", 20,
             "the manual value shown")
    k_a0 = last_row(rig)[0]
    fp.get_by_test_id("mode-auto").click()
    wait_for(lambda: fp.get_by_test_id("mode").inner_text() == "auto", 20, "auto again")
    k_a = rig.rows("SELECT min(k) FROM samples WHERE loop = 'flow' AND mode = 'auto' AND "
                   "k > ?", (k_a0,))[0][0]
    m_last, a_first = rig.rows("SELECT cv_applied FROM samples WHERE loop = 'flow' AND k IN "
                               "(?, ?) ORDER BY k", (k_a - 1, k_a))
    # manual -> auto: the controller tracked the manual output, so it starts from it (the
    # controller's first move is its reaction to the error, not a jump to an old output)
    assert abs(a_first[0] - m_last[0]) < 0.1 * SPAN


def test_operator_acknowledges_an_alarm(login: Any, rig: Rig) -> None:
    page = login("op")
    row = page.get_by_test_id("alarm-flow-pv_nan")
    row.wait_for(timeout=30_000)
    state = row.get_attribute("data-state")
    assert state in ("unack", "rtn-unack")
    cell = row.get_by_test_id("alarm-state")
    assert cell.evaluate("e => getComputedStyle(e).animationName") == "blink"  # flashing
    page.get_by_test_id("ack-flow-pv_nan").click()
    wanted = "normal" if state == "rtn-unack" else "ack"
    wait_for(lambda: rig.rows("SELECT count(*) FROM events WHERE kind = 'alarm' AND text LIKE "
                              f"'pv_nan {wanted} high:%(by op)'")[0][0] == 1, 20,
             "the acknowledgement in the historian")
    if wanted == "normal":
        row.wait_for(state="detached", timeout=20_000)
    else:
        wait_for(lambda: row.get_attribute("data-state") == "ack", 20, "state ack")


def test_shelved_alarm_shows_reason_and_expiry_and_unshelves(login: Any, rig: Rig) -> None:
    page = login("op")
    with api_session(rig, "op") as (c, csrf):
        r = c.post("/api/write", json={"target": "Alarms/flow/pv_spike/Shelve",
                                       "value": {"reason": "sensor swap", "duration": 600}},
                   headers={"X-CSRF-Token": csrf})
        assert r.status_code == 200, r.text
    row = page.get_by_test_id("alarm-flow-pv_spike")
    row.wait_for(timeout=20_000)
    assert row.get_attribute("data-state") == "shelved"
    assert "shelved: sensor swap, until" in row.inner_text()
    page.get_by_test_id("unshelve-flow-pv_spike").click()
    row.wait_for(state="detached", timeout=20_000)  # back to normal: off the list
    assert rig.rows("SELECT count(*) FROM events WHERE kind = 'alarm' AND text LIKE "
                    "'pv_spike shelved %(by op: sensor swap)'")[0][0] == 1


def test_operator_cannot_open_the_recipe_editor_or_write_tuning(login: Any, rig: Rig) -> None:
    page = login("op")
    assert page.get_by_test_id("nav-recipes").count() == 0  # hidden ...
    r = page.goto(rig.url + "recipes")
    assert r is not None
    assert r.status == 403
    # the endpoints themselves, without a browser
    with api_session(rig, "op") as (c, csrf):
        kp = next(iter(rig.access.loop_view("flow").tuning))
        r = c.post("/api/write", json={"target": f"Loops/flow/Tuning/{kp}", "value": 1.0},
                   headers={"X-CSRF-Token": csrf})
        assert r.status_code == 403
        assert r.json()["code"] == "BadUserAccessDenied"
        r = c.post("/api/recipe/preview", headers={"X-CSRF-Token": csrf},
                   json={"layer": "surface", "shares": {"adhesive": 100}})
        assert r.status_code == 403
        r = c.post("/api/write", json={"target": "Station/Recipe/surface",
                                       "value": {"adhesive": 100}},
                   headers={"X-CSRF-Token": csrf})
        assert r.status_code == 403
        assert r.json()["code"] == "BadUserAccessDenied"
        assert c.get("/api/audit").status_code == 403
        # a write without the CSRF token is refused before anything else
        r = c.post("/api/write", json={"target": "Loops/flow/Setpoint", "value": 5.0})
        assert r.status_code == 403
        assert "CSRF" in r.json()["error"]
        # the websocket: pushes only; a write sent on it is refused and changes nothing
        token = c.cookies["gluedose_session"]
    sp_before = last_row(rig)[1]
    ws_url = rig.url.replace("http://", "ws://") + "ws"
    with connect(ws_url, additional_headers={"Cookie": f"gluedose_session={token}"},
                 open_timeout=10) as ws:
        ws.send(json.dumps({"type": "write", "target": "Loops/flow/Setpoint", "value": 1.0}))
        for _ in range(200):
            m = json.loads(ws.recv(timeout=10))
            if m["type"] == "error":
                assert "refused" in m["error"]
                break
        else:
            pytest.fail("no refusal on the websocket")
    assert last_row(rig)[1] == sp_before
    refused = rig.rows("SELECT count(*) FROM audit WHERE user = 'op' AND result LIKE "
                       "'BadUserAccessDenied%'")[0][0]
    assert refused >= 2  # refused attempts are audited too


def test_engineer_edits_a_recipe_with_a_diff_before_apply(login: Any, rig: Rig) -> None:
    page = login("eng")
    page.get_by_test_id("nav-recipes").click()
    page.get_by_test_id("recipe-editor").wait_for()
    page.get_by_test_id("edit-surface-adhesive").fill("80")
    page.get_by_test_id("edit-surface-water").fill("4")
    page.get_by_test_id("preview-surface").click()
    diff = page.get_by_test_id("diff-surface")
    wait_for(lambda: "sum to 100" in diff.inner_text(), 20, "a refused sum")  # 99 %: invalid
    assert page.get_by_test_id("apply-surface").is_disabled()
    page.get_by_test_id("edit-surface-water").fill("5")
    page.get_by_test_id("preview-surface").click()
    wait_for(lambda: "82.00 → 80.00" in diff.inner_text(), 20, "the diff")
    assert "3.00 → 5.00" in diff.inner_text()
    page.get_by_test_id("apply-surface").click()
    # the apply is a write through the runtime's one write path, audited as the engineer's; a
    # runtime without the line program refuses it (the line-on-runtime work accepts it)
    row = wait_for(lambda: rig.rows("SELECT user, role, result FROM audit WHERE target = "
                                    "'Station/Recipe/surface' ORDER BY id DESC LIMIT 1"), 20,
                   "the audited recipe write")[0]
    assert row[:2] == ("eng", "engineer")
    result = page.get_by_test_id("write-result")
    if row[2] == "Good":
        wait_for(lambda: "applied" in result.inner_text(), 20, "the applied message")
    else:
        assert row[2].startswith("BadNodeIdUnknown")
        wait_for(lambda: "refused (BadNodeIdUnknown)" in result.inner_text(), 20,
                 "the refusal shown")


def test_admin_sees_the_audit_log(login: Any, rig: Rig) -> None:
    page = login("admin")
    page.get_by_test_id("nav-audit").click()
    rows = page.get_by_test_id("audit-row")
    wait_for(lambda: rows.count() >= 3, 20, "audit rows")
    assert "Station/Recipe/surface" in page.get_by_test_id("audit-log").inner_text()
    # an engineer is refused the audit page by the server
    with api_session(rig, "eng") as (c, _):
        assert c.get("/audit").status_code == 403
        assert c.get("/api/audit").status_code == 403


def test_station_mimic_shows_steps_valves_and_levels(login: Any, rig: Rig) -> None:
    page = login("viewer")
    case = page.get_by_test_id("case-surface")
    case.wait_for()
    assert case.get_attribute("data-step") == "fill"
    assert page.get_by_test_id("step-surface").text_content().startswith("FILL 12 s / 90 s")
    assert page.get_by_test_id("throttle-surface-adhesive").get_attribute("data-open") == "1"
    assert page.get_by_test_id("agitator-core").get_attribute("data-on") == "1"
    assert page.get_by_test_id("case-mass-core").text_content() == "1700 kg"
    # a viewer may not operate: the buttons are disabled, and the server refuses anyway
    assert faceplate(page).get_by_test_id("sp-apply").is_disabled()
    with api_session(rig, "viewer") as (c, csrf):
        r = c.post("/api/write", json={"target": "Loops/flow/Setpoint", "value": 5.0},
                   headers={"X-CSRF-Token": csrf})
        assert r.status_code == 403


def test_trend_zoom_pan_back_through_the_historian_and_csv(login: Any, rig: Rig) -> None:
    page = login("op")
    wait_for(lambda: page.evaluate("window.hmi.draws") > 3, 20, "a live trend")
    page.get_by_test_id("trend-back").click()
    h = wait_for(lambda: page.evaluate("window.hmi.history"), 20, "a history window")
    assert page.get_by_test_id("trend").get_attribute("data-mode") == "history"
    assert h["t0"] == 0
    assert h["samples"] > 0
    page.get_by_test_id("trend-zoom-in").click()
    wait_for(lambda: page.evaluate("window.hmi.history.t1 - window.hmi.history.t0")
             < 0.6 * (h["t1"] - h["t0"]), 20, "a zoomed window")
    href = page.get_by_test_id("trend-csv").get_attribute("href")
    r = page.request.get(rig.url.rstrip("/") + href)
    assert r.status == 200
    lines = r.text().splitlines()
    assert lines[0].startswith("run,loop,k,t,wall,sp,pv")
    t_col = [float(x.split(",")[3]) for x in lines[1:]]
    h2 = page.evaluate("window.hmi.history")
    assert t_col
    assert h2["t0"] - 1e-6 <= min(t_col)
    assert max(t_col) <= h2["t1"] + 1e-6
    page.get_by_test_id("trend-live").click()
    wait_for(lambda: page.get_by_test_id("trend").get_attribute("data-mode") == "live", 20,
             "live again")


def test_page_loads_with_the_network_off(browser: Any, rig: Rig) -> None:
    """Every request goes to the HMI itself: nothing from the internet at run time."""
    ctx = browser.new_context(viewport={"width": 1280, "height": 800})
    seen: list[str] = []
    blocked: list[str] = []

    def route(r: Any) -> None:
        url = r.request.url
        seen.append(url)
        if url.startswith(rig.url) or url.startswith(rig.url.replace("http", "ws", 1)) \
                or url.startswith("data:"):
            r.continue_()
        else:
            blocked.append(url)
            r.abort()

    try:
        ctx.route("**/*", route)
        page = ctx.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(rig.url + "login")
        page.get_by_test_id("login-user").fill("op")
        page.get_by_test_id("login-password").fill(PASSWORDS["op"])
        page.get_by_test_id("login-submit").click()
        page.wait_for_selector("body[data-ready='1']")
        wait_for(lambda: page.evaluate("window.hmi.draws") > 2, 20, "a drawn trend")
        assert blocked == []
        assert errors == []
        assert any(u.endswith("uPlot.iife.min.js") for u in seen)
    finally:
        ctx.close()


@pytest.mark.parametrize(("width", "height"), [(1280, 800), (1920, 1080)])
def test_page_fits_panel_and_desktop_screens(login: Any, rig: Rig, artefacts: Path,
                                            width: int, height: int) -> None:
    page = login("op", width, height)
    wait_for(lambda: page.evaluate("window.hmi.draws") > 2, 20, "a drawn trend")
    assert page.evaluate("document.documentElement.scrollWidth") <= width  # no sideways scroll
    box = page.get_by_test_id("trend").bounding_box()
    assert box is not None
    assert box["width"] >= 0.45 * width
    assert box["y"] < height
    fp = faceplate(page).bounding_box()
    assert fp is not None
    assert fp["y"] + 120 < height
    page.screenshot(path=str(artefacts / f"hmi-{width}x{height}.png"))

