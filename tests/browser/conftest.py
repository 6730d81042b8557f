"""Fixtures of the browser tests: one real server and one headless Chromium per session, a fresh
page (and browser context) per test with the arm reset to a still, unlatched state."""

from __future__ import annotations

import os
import time

import httpx
import pytest

from .harness import CHROMIUM, TEST_CLIENT_ID, ConsoleServer, launch_chromium


def _require_browser() -> None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing = "the playwright Python package is not installed (pip install playwright)"
    else:
        missing = None if CHROMIUM.exists() else (
            f"{CHROMIUM} is missing (apt-get install -y chromium); Playwright's own browser download is "
            "never used")
    if missing is None:
        return
    if os.environ.get("CI"):
        pytest.fail(f"browser tests cannot run in CI: {missing}", pytrace=False)
    pytest.skip(f"browser tests skipped: {missing}")


# Package scope, not session: Playwright's sync API runs an event loop on the main thread while
# the browser is open, which would break later tests that call asyncio.run(); and the server's
# CPU is given back as soon as the browser tests are done.
@pytest.fixture(scope="package")
def console_server(tmp_path_factory):
    _require_browser()
    # No viser view here: in a headless Chromium without a GPU its software WebGL takes the
    # page's main thread (same-site frames share it). test_viewer.py runs one with the view.
    server = ConsoleServer(tmp_path_factory.mktemp("wingbox-data"), viewer=False)
    server.start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="package")
def browser():
    _require_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = launch_chromium(pw)
        try:
            yield b
        finally:
            b.close()


def settle_arm(server: ConsoleServer, timeout_s: float = 10.0) -> None:
    """Bring the arm to a still, unlatched, idle state before a test (reset clears a latch at
    once; a stop lets the drives settle)."""
    with server.client() as client:
        mode = client.get("/api/state").json()["mode"]
        if mode in ("estopped", "fault"):
            client.post("/api/reset").raise_for_status()
        elif mode != "idle":
            client.post("/api/stop").raise_for_status()
        deadline = time.monotonic() + timeout_s
        while (mode := client.get("/api/state").json()["mode"]) != "idle":
            if time.monotonic() > deadline:
                raise AssertionError(f"the arm did not come to idle before the test (mode {mode})")
            time.sleep(0.05)


def new_test_context(browser):
    """A browser context whose pages all use the tests' client id (sessionStorage is per context,
    so each test would otherwise be a new client, refused control while the last one holds it)."""
    context = browser.new_context(viewport={"width": 1600, "height": 1200})
    context.add_init_script(f"sessionStorage.setItem('wingbox.clientId', '{TEST_CLIENT_ID}')")
    return context


@pytest.fixture
def page(browser, console_server):
    settle_arm(console_server)
    context = new_test_context(browser)
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.console_errors = errors
    try:
        yield pg
    finally:
        context.close()
    assert not errors, f"JavaScript errors on the page: {errors}"
