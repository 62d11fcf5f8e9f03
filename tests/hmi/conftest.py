"""Fixtures of the HMI tests: one runtime + HMI for the module, a headless Debian chromium."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from hmi_rig import CHROMIUM_ARGS, PASSWORDS, Rig, chromium_path, start_rig

FAULTS = """
[[fault]]
kind = "nan"
start = 0.5
duration = 1.0
"""


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    out = tmp_path_factory.mktemp("hmi-rig")
    faults = out / "faults.toml"
    faults.write_text(FAULTS, encoding="utf-8")
    r = start_rig(out, faults=str(faults))
    try:
        yield r
    finally:
        r.close()


@pytest.fixture(scope="session")
def artefacts(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Screenshots: under pytest's base temp (it keeps the last three runs), not in the tree."""
    return tmp_path_factory.mktemp("hmi-artefacts", numbered=False)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS,
                              timeout=60_000)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def login(browser: Any, rig: Rig) -> Iterator[Callable[..., Any]]:
    """``login(user)`` → a logged-in page on the operator screen (closed after the test)."""
    contexts: list[Any] = []

    def do(user: str, width: int = 1280, height: int = 800) -> Any:
        ctx = browser.new_context(viewport={"width": width, "height": height})
        contexts.append(ctx)
        page = ctx.new_page()
        page.set_default_timeout(20_000)
        page.goto(rig.url + "login")
        page.get_by_test_id("login-user").fill(user)
        page.get_by_test_id("login-password").fill(PASSWORDS[user])
        page.get_by_test_id("login-submit").click()
        page.wait_for_url(rig.url)
        page.wait_for_selector("body[data-ready='1']")
        return page

    yield do
    for c in contexts:
        c.close()
