"""End-to-end tests of the browser console in a real headless Chromium against the real server.

Controls are found by role and accessible name, the way an operator with a screen reader would
find them; figures are read from the live status panel, i.e. from what the page shows.
"""

from __future__ import annotations

import re
import shutil
import time

import httpx
import pytest
from playwright.sync_api import Page, expect

from .conftest import new_test_context

LIVE_TIMEOUT_MS = 15_000


# -- helpers -----------------------------------------------------------------------------------------
def open_console(page: Page, server) -> None:
    """Open the console the way `wingbox serve` prints its address: with the operator token."""
    page.goto(server.console_url)
    expect(page.locator("#conn")).to_have_text(re.compile("Live"), timeout=LIVE_TIMEOUT_MS)
    expect(page.locator("#st-joints tr").first.locator("td").first).not_to_have_text("—")


def joint_deg(page: Page, joint: int) -> float:
    return float(page.locator("#st-joints tr").nth(joint - 1).locator("td").nth(0).inner_text())


def tip_fk_in(page: Page) -> tuple[float, float, float]:
    cells = page.locator("#st-tip tr").nth(0).locator("td")
    return tuple(float(cells.nth(k).inner_text()) for k in range(3))


def mode(page: Page) -> str:
    return page.get_by_label("Mode").inner_text()


def wait_until(predicate, timeout_s: float = 10.0, interval_s: float = 0.05, what: str = "condition"):
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(interval_s)


def wait_still(page: Page, joint: int, window_s: float = 0.5, tolerance_deg: float = 0.02,
               timeout_s: float = 5.0) -> float:
    """Wait until the joint's displayed angle stays within tolerance over a window; return it."""
    deadline = time.monotonic() + timeout_s
    while True:
        a = joint_deg(page, joint)
        time.sleep(window_s)
        b = joint_deg(page, joint)
        if abs(b - a) <= tolerance_deg:
            return b
        if time.monotonic() > deadline:
            raise AssertionError(f"J{joint} kept moving: {a} -> {b} deg")


def wait_still_tip(page: Page, window_s: float = 0.5, tolerance_in: float = 0.002, timeout_s: float = 5.0) -> float:
    """Wait until the FK tip's x stays within tolerance over a window; return it."""
    deadline = time.monotonic() + timeout_s
    while True:
        a = tip_fk_in(page)[0]
        time.sleep(window_s)
        b = tip_fk_in(page)[0]
        if abs(b - a) <= tolerance_in:
            return b
        if time.monotonic() > deadline:
            raise AssertionError(f"the tip kept moving: x {a} -> {b} in")


def hold(page: Page, button, seconds: float) -> None:
    button.hover()
    page.mouse.down()
    time.sleep(seconds)
    page.mouse.up()


def zero_all_from_page(page: Page) -> None:
    page.get_by_role("button", name="Zero all").click()
    expect(page.locator("#st-joints td.flag")).to_have_text(["yes"] * 4)


def screenshot(page: Page, tmp_path, name: str) -> None:
    path = tmp_path / name
    page.evaluate("window.scrollTo(0, 0)")  # a full-page shot keeps the sticky header where it is
    page.screenshot(path=str(path), full_page=True)
    assert path.stat().st_size > 10_000
    shutil.copyfile(path, "/tmp/wingbox-console.png")


# -- tests ----------------------------------------------------------------------------------------------
def test_page_shows_live_status(page, console_server):
    open_console(page, console_server)
    tick = lambda: int(page.locator("#st-kv .kv-item").nth(2).locator("dd").inner_text())  # noqa: E731
    first = tick()
    wait_until(lambda: tick() > first, what="the tick counter to advance on the page")
    expect(page.get_by_label("Mode")).to_have_text("idle")
    expect(page.locator("#st-message")).to_contain_text("No motion command")
    for label in ("Condition number of J", "Error to target", "Loop rate", "Overruns"):
        expect(page.locator("#st-kv")).to_contain_text(label)
    timing = page.get_by_role("table", name="Loop timing")
    for row in ("Period", "Lateness", "Compute"):
        expect(timing.get_by_role("row", name=re.compile(f"^{row}"))).to_contain_text(".")
    period_p50 = float(timing.get_by_role("row", name=re.compile("^Period")).locator("td").first.inner_text())
    assert 5.0 < period_p50 < 20.0  # the 100 Hz loop's 10 ms period, as the server measured it
    # This server runs without the viser view (see conftest); the page says so instead of a blank frame.
    expect(page.locator("#viewer-msg")).to_have_text("The 3D view is not running on this server.")


def test_every_control_has_an_accessible_name_and_the_page_has_landmarks(page, console_server):
    open_console(page, console_server)
    expect(page.get_by_role("banner")).to_be_visible()
    expect(page.get_by_role("main")).to_be_visible()
    for region in ("3D view", "Live status", "Jog (hold to run)", "Move", "Encoders", "Controller settings", "Tests"):
        expect(page.get_by_role("region", name=region)).to_be_visible()
    for name in ("STOP", "E-STOP", "Jog +X", "Jog -X", "Jog +Y", "Jog -Y", "Jog +Z", "Jog -Z",
                 "Jog J1 +", "Jog J4 -", "Move to point", "Move joints", "Zero J1", "Zero all",
                 "Run initialization", "Save settings", "Clear path", "Run offline", "Run live"):
        expect(page.get_by_role("button", name=name, exact=True)).to_have_count(1)
    expect(page.get_by_role("spinbutton", name="x (in)", exact=True)).to_be_visible()
    expect(page.get_by_role("spinbutton", name="J3 (deg)", exact=True)).to_be_visible()
    expect(page.get_by_role("combobox", name="Speed").first).to_be_visible()
    expect(page.get_by_role("spinbutton", name="Gain k (per tick)", exact=True)).to_be_visible()
    expect(page.get_by_role("combobox", name="Inversion")).to_be_visible()
    unnamed = page.evaluate("""() => {
        const bad = [];
        for (const n of document.querySelectorAll('button, input:not([type=hidden]), select, iframe, a[href]')) {
            const name = (n.getAttribute('aria-label') || (n.labels && [...n.labels].map(l => l.textContent).join(' '))
                          || n.getAttribute('title') || n.textContent || '').trim();
            if (!name) bad.push(n.outerHTML.slice(0, 120));
        }
        return bad;
    }""")
    assert unnamed == []
    expect(page.get_by_text("Keyboard shortcuts")).to_be_visible()


def test_holding_a_joint_jog_button_moves_the_joint_and_release_stops_it(page, console_server, tmp_path):
    open_console(page, console_server)
    start = wait_still(page, 1)
    button = page.get_by_role("button", name="Jog J1 +")
    button.hover()
    page.mouse.down()
    try:
        wait_until(lambda: mode(page) == "jogging", what="mode jogging while the button is held")
        time.sleep(0.8)  # held well past the server's 250 ms hold-to-run timeout: renewals keep it going
        expect(page.get_by_label("Mode")).to_have_text("jogging")
        moving = joint_deg(page, 1)
        assert moving > start + 0.5, f"J1 should have moved while held: {start} -> {moving} deg"
    finally:
        page.mouse.up()
    stopped = wait_still(page, 1)
    wait_until(lambda: mode(page) in ("stopping", "idle"), what="the jog to end after release")
    time.sleep(0.5)
    assert abs(joint_deg(page, 1) - stopped) < 0.02, "J1 moved on after the jog button was released"
    # The other direction brings it back.
    hold(page, page.get_by_role("button", name="Jog J1 -"), 0.6)
    back = wait_still(page, 1)
    assert back < stopped - 0.5


def test_jog_stops_on_pointer_leave_pointer_cancel_window_blur_and_hidden_tab(page, console_server):
    open_console(page, console_server)
    button = page.get_by_role("button", name="Jog J2 +")
    for leave in ("pointer leaves", "pointer cancel", "window blur", "tab hidden"):
        before = wait_still(page, 2)
        button.hover()
        page.mouse.down()
        wait_until(lambda: joint_deg(page, 2) > before + 0.2, what=f"J2 moving before '{leave}'")
        if leave == "pointer leaves":
            page.mouse.move(5, 700)  # off the button, mouse still down
        elif leave == "pointer cancel":  # what a touch screen sends when it takes the gesture over
            button.dispatch_event("pointercancel")
        elif leave == "window blur":
            page.evaluate("window.dispatchEvent(new Event('blur'))")
        else:
            page.evaluate("""() => {
                Object.defineProperty(document, 'visibilityState', { value: 'hidden', configurable: true });
                document.dispatchEvent(new Event('visibilitychange'));
                delete document.visibilityState;
            }""")
        stopped = wait_still(page, 2)
        time.sleep(0.4)
        assert abs(joint_deg(page, 2) - stopped) < 0.02, f"J2 kept moving after '{leave}'"
        page.mouse.up()


def test_keyboard_jog_runs_while_the_key_is_held_and_not_while_typing(page, console_server):
    open_console(page, console_server)
    before = wait_still(page, 3)
    page.locator("body").click(position={"x": 5, "y": 700})
    page.keyboard.down("e")  # J3 +
    try:
        wait_until(lambda: joint_deg(page, 3) > before + 0.3, what="J3 moving while E is held")
    finally:
        page.keyboard.up("e")
    after = wait_still(page, 3)
    # Typing the same letter into a form field must not jog.
    field = page.get_by_role("spinbutton", name="J1 (deg)", exact=True)
    field.focus()
    page.keyboard.down("e")
    time.sleep(0.5)
    page.keyboard.up("e")
    assert abs(joint_deg(page, 3) - after) < 0.02
    assert mode(page) != "jogging"


def test_estop_latches_from_button_and_keys_and_reset_clears_it(page, console_server, tmp_path):
    open_console(page, console_server)
    reset = page.get_by_role("button", name="Reset", exact=True)
    expect(reset).to_be_hidden()
    page.get_by_role("button", name="E-STOP").click()
    expect(page.get_by_label("Mode")).to_have_text("estopped")
    expect(page.get_by_role("alert").filter(has_text="E-STOP latched")).to_be_visible()
    expect(page.get_by_role("button", name="Jog J1 +")).to_be_disabled()
    expect(page.get_by_role("button", name="Move to point")).to_be_disabled()
    expect(page.get_by_role("button", name="STOP", exact=True)).to_be_enabled()
    time.sleep(0.3)
    expect(page.get_by_label("Mode")).to_have_text("estopped")  # latched, not a pulse
    screenshot(page, tmp_path, "console-estopped.png")
    reset.click()
    expect(page.get_by_label("Mode")).to_have_text("idle")
    expect(page.get_by_role("alert").filter(has_text="E-STOP latched")).to_be_hidden()
    expect(page.get_by_role("button", name="Jog J1 +")).to_be_enabled()

    # Space in a form field types; Space elsewhere, and Escape anywhere, e-stop.
    field = page.get_by_role("spinbutton", name="x (in)", exact=True)
    field.focus()
    page.keyboard.press("Space")
    time.sleep(0.3)
    assert mode(page) == "idle"
    page.keyboard.press("Escape")
    expect(page.get_by_label("Mode")).to_have_text("estopped")
    reset.click()
    expect(page.get_by_label("Mode")).to_have_text("idle")
    page.get_by_role("button", name="Jog J1 +").focus()
    page.keyboard.press("Space")
    expect(page.get_by_label("Mode")).to_have_text("estopped")
    reset.click()
    expect(page.get_by_label("Mode")).to_have_text("idle")


def test_zero_encoders_then_move_to_a_point_and_see_it_arrive(page, console_server, tmp_path):
    open_console(page, console_server)
    page.get_by_role("button", name="Zero J2").click()
    expect(page.locator("#st-joints tr").nth(1).locator("td.flag")).to_have_text("yes")
    zero_all_from_page(page)
    expect(page.locator("#enc-msg")).to_contain_text("All encoders zeroed")

    # A faster gain through the settings panel, so the exponential approach settles quickly.
    gain = page.get_by_role("spinbutton", name="Gain k (per tick)", exact=True)
    gain.fill("5")
    page.get_by_role("button", name="Save settings").click()
    expect(page.locator("#settings-form .field-error").first).to_contain_text("less than or equal to 1")
    expect(gain).to_have_attribute("aria-invalid", "true")
    gain.fill("0.05")
    page.get_by_role("button", name="Save settings").click()
    expect(page.locator("#settings-msg")).to_contain_text("Saved")
    assert httpx.get(console_server.url + "/api/controller").json()["gain"] == 0.05

    # An unreachable point: the server's message is shown in the move form, nothing moves.
    x, y, z = (page.get_by_role("spinbutton", name=f"{a} (in)", exact=True) for a in "xyz")
    x.fill("60")
    y.fill("0")
    z.fill("2.46")
    page.get_by_role("button", name="Move to point").click()
    expect(page.locator("#move-form .form-error")).to_contain_text("reach")
    # A value that is not a number is caught beside its field.
    y.fill("")
    page.get_by_role("button", name="Move to point").click()
    expect(page.locator("#move-form .field-error").nth(1)).to_have_text("enter a number")

    target = (16.0, 5.0, 2.46)
    for field, v in zip((x, y, z), target):
        field.fill(str(v))
    page.get_by_role("button", name="Move to point").click()
    wait_until(lambda: mode(page) == "moving" or page.locator("#st-code").inner_text() == "target_reached",
               what="the move to start")
    cells = page.locator("#st-tip tr").nth(2).locator("td")
    expect(cells).to_have_text(["16.00000", "5.00000", "2.46000"])

    def arrived():
        p = tip_fk_in(page)
        return max(abs(a - b) for a, b in zip(p, target)) < 0.002

    wait_until(arrived, timeout_s=30, what="the tool tip to arrive at the target")
    expect(page.locator("#st-code")).to_have_text("target_reached", timeout=10_000)
    err = float(page.locator("#st-kv .kv-item").nth(0).locator("dd").inner_text())
    assert err < 0.002
    screenshot(page, tmp_path, "console.png")

    # Cartesian jog now that the encoders are zeroed: -X by keyboard moves the tip toward the base.
    x0 = tip_fk_in(page)[0]
    page.locator("body").click(position={"x": 5, "y": 700})
    page.keyboard.down("ArrowLeft")
    wait_until(lambda: tip_fk_in(page)[0] < x0 - 0.05, what="x decreasing while ArrowLeft is held")
    page.keyboard.up("ArrowLeft")
    wait_until(lambda: mode(page) in ("stopping", "idle"), what="the jog to end after the key is released")
    x1 = wait_still_tip(page)
    assert x1 < x0 - 0.05

    # Joint move form: J4 to 10 deg.
    page.get_by_role("button", name="Use present joints").click()
    page.get_by_role("spinbutton", name="J4 (deg)", exact=True).fill("10")
    page.get_by_role("button", name="Move joints").click()
    wait_until(lambda: abs(joint_deg(page, 4) - 10.0) < 0.01, timeout_s=20, what="J4 at 10 deg")
    # Out of its limits: the message names joint 4 beside the J4 field.
    page.get_by_role("spinbutton", name="J4 (deg)", exact=True).fill("120")
    page.get_by_role("button", name="Move joints").click()
    expect(page.locator("#joints-form .field-error").nth(3)).to_contain_text("joint 4")
    # Clear path answers.
    page.get_by_role("button", name="Clear path").click()
    expect(page.locator("#path-msg")).to_have_text("Traced path cleared.")
    # Put the settings back for the other tests, from outside the page: the panel follows.
    with console_server.client() as client:
        client.put("/api/controller", json={"gain": 0.01}).raise_for_status()
    expect(gain).to_have_value("0.01", timeout=5_000)
    expect(page.locator("#settings-msg")).to_contain_text("changed elsewhere")


def test_lost_stream_turns_the_indicator_red_disables_motion_stops_the_jog_and_reconnects(page, console_server):
    sockets = []
    allow = {"on": True}

    def route(ws):
        if not allow["on"]:
            ws.close()
            return
        ws.connect_to_server()
        sockets.append(ws)

    page.route_web_socket(re.compile(r".*/api/stream.*"), route)
    open_console(page, console_server)
    before = wait_still(page, 1)
    page.get_by_role("button", name="Jog J1 +").hover()
    page.mouse.down()
    wait_until(lambda: joint_deg(page, 1) > before + 0.2, what="J1 moving")
    allow["on"] = False
    sockets[-1].close()
    expect(page.locator("#conn")).to_have_class(re.compile(r"\bdown\b"))
    expect(page.locator("#conn-text")).to_contain_text("Disconnected")
    expect(page.get_by_role("button", name="Jog J1 +")).to_be_disabled()
    expect(page.get_by_role("button", name="Zero all")).to_be_disabled()
    expect(page.get_by_role("button", name="E-STOP")).to_be_enabled()
    page.mouse.up()
    # The server stopped the jog when the socket closed: the arm is still (seen over REST).
    with httpx.Client(base_url=console_server.url) as client:
        wait_until(lambda: client.get("/api/state").json()["mode"] in ("stopping", "idle"),
                   what="the jog to end when the socket closed")
        j1 = lambda: client.get("/api/state").json()["joints_deg"][0]  # noqa: E731

        def still():
            a = j1()
            time.sleep(0.4)
            return abs(j1() - a) < 0.02  # a held jog would have moved 2 deg in this window

        wait_until(still, timeout_s=3, what="the arm to come to rest with the page disconnected")
    allow["on"] = True
    expect(page.locator("#conn-text")).to_have_text("Live", timeout=LIVE_TIMEOUT_MS)
    expect(page.get_by_role("button", name="Jog J1 +")).to_be_enabled()


def test_status_panel_reuses_its_nodes_while_streaming(page, console_server):
    open_console(page, console_server)
    count = "document.getElementsByTagName('*').length"
    n0 = page.evaluate(count)
    frames0 = page.evaluate("window.wingbox.frames")
    hold(page, page.get_by_role("button", name="Jog J1 -"), 1.0)
    time.sleep(1.0)
    assert page.evaluate("window.wingbox.frames") > frames0 + 10, "the panel should have re-rendered"
    assert page.evaluate(count) == n0


def test_before_zeroing_a_cartesian_jog_is_refused_with_the_servers_reason(browser, tmp_path):
    # A server of its own: the shared one has its encoders zeroed by the move test.
    from .harness import ConsoleServer

    with ConsoleServer(tmp_path / "data", viewer=False) as server:
        context = new_test_context(browser)
        try:
            page = context.new_page()
            open_console(page, server)
            expect(page.locator("#st-joints td.flag")).to_have_text(["no"] * 4)
            button = page.get_by_role("button", name="Jog +Y")
            button.hover()
            page.mouse.down()
            expect(page.locator("#jog-msg")).to_contain_text("zeroed")
            expect(button).not_to_have_class(re.compile(r"\bheld\b"))  # the page let go of the jog
            page.mouse.up()
            assert mode(page) == "idle"
            # A Cartesian move is refused too, with the message in the move form.
            page.get_by_role("button", name="Move to point").click()
            expect(page.locator("#move-form .form-error")).to_contain_text("zeroed")
        finally:
            context.close()


def test_every_request_carries_the_token_and_the_tabs_client_id(browser, console_server):
    context = browser.new_context()  # no fixed client id here: the page makes its own
    try:
        page = context.new_page()
        seen = []
        page.on("request", lambda r: seen.append((r.url, r.headers)) if "/api/" in r.url else None)
        sockets = []
        page.on("websocket", lambda ws: sockets.append(ws.url))
        open_console(page, console_server)
        assert "token" not in page.url  # taken out of the address bar, kept for the tab
        page.get_by_role("button", name="Clear path").click()
        expect(page.locator("#path-msg")).to_have_text("Traced path cleared.")
        assert seen, "the page made no API requests"
        ids = {h.get("x-client-id") for _, h in seen}
        assert len(ids) == 1 and None not in ids
        assert all(h.get("authorization") == f"Bearer {console_server.token}" for _, h in seen)
        assert any(f"token={console_server.token}" in u and f"client_id={ids.pop()}" in u for u in sockets)
        # A reload keeps the token (sessionStorage); another tab is another client.
        page.reload()
        expect(page.locator("#conn-text")).to_have_text("Live", timeout=LIVE_TIMEOUT_MS)
        first_id = page.evaluate("sessionStorage.getItem('wingbox.clientId')")
        other = context.new_page()
        other.goto(console_server.console_url)
        expect(other.locator("#conn-text")).to_have_text("Live", timeout=LIVE_TIMEOUT_MS)
        assert other.evaluate("sessionStorage.getItem('wingbox.clientId')") != first_id
    finally:
        context.close()


def test_without_the_token_a_command_shows_the_servers_401_message(page, console_server):
    page.goto(console_server.url + "/")  # no ?token=
    expect(page.locator("#conn-text")).to_have_text("Live", timeout=LIVE_TIMEOUT_MS)
    page.get_by_role("button", name="Zero all").click()
    expect(page.locator("#enc-msg")).to_contain_text("operator token")


def test_a_second_operator_sees_who_holds_control_and_can_take_it_over(browser, page, console_server):
    open_console(page, console_server)
    page.get_by_role("button", name="Zero J1").click()  # takes control implicitly
    expect(page.get_by_label("Holder of control")).to_have_text("this tab")
    expect(page.get_by_role("button", name="Release control")).to_be_visible()

    other_context = browser.new_context(viewport={"width": 1600, "height": 1200})
    other_context.add_init_script("sessionStorage.setItem('wingbox.clientId', 'second-operator')")
    try:
        other = other_context.new_page()
        open_console(other, console_server)
        expect(other.get_by_label("Holder of control")).to_have_text("browser-tests")
        other.get_by_role("button", name="Zero J1").click()
        expect(other.locator("#enc-msg")).to_contain_text("browser-tests")  # the 409 names the holder
        other.get_by_role("button", name="Take over control").click()
        expect(other.get_by_label("Holder of control")).to_have_text("this tab")
        expect(page.get_by_label("Holder of control")).to_have_text("second-operator", timeout=10_000)
        page.get_by_role("button", name="Zero J1").click()
        expect(page.locator("#enc-msg")).to_contain_text("second-operator")
        other.get_by_role("button", name="Release control").click()
        expect(other.get_by_label("Holder of control")).to_have_text("free")
    finally:
        other_context.close()
    page.get_by_role("button", name="Zero J1").click()
    expect(page.locator("#enc-msg")).to_have_text("J1 zeroed at the present pose.")
    expect(page.get_by_label("Holder of control")).to_have_text("this tab")
