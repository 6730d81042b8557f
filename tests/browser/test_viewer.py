"""The embedded viser view: found at the page's own host name and the viewer port."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from .conftest import _require_browser, new_test_context
from .harness import ConsoleServer
from .test_console import open_console, screenshot


@pytest.fixture(scope="module")
def server_with_viewer(tmp_path_factory):
    _require_browser()
    with ConsoleServer(tmp_path_factory.mktemp("wingbox-viewer"), viewer=True) as server:
        yield server


def test_viewer_is_embedded_from_the_page_host_and_the_viewer_port(browser, server_with_viewer, tmp_path):
    server = server_with_viewer
    context = new_test_context(browser)
    try:
        page = context.new_page()
        open_console(page, server)
        frame = page.get_by_title(re.compile("3D view of the arm"))
        expect(frame).to_have_attribute("src", f"http://127.0.0.1:{server.viewer_port}/")
        expect(page.get_by_role("link", name="Open view in a new tab")).to_have_attribute(
            "href", f"http://127.0.0.1:{server.viewer_port}/")
        # viser's own page loads in the frame and draws into a canvas.
        expect(page.frame_locator("#viewer").locator("canvas").first).to_be_attached(timeout=30_000)
        # Give the picture something to show: zeroed encoders, a target and a traced path.
        with server.client() as client:
            client.post("/api/encoders/zero", json={"joints": [1, 2, 3, 4]})
            client.put("/api/controller", json={"gain": 0.05})
            client.post("/api/move", json={"target_in": [12.0, 8.0, 2.46]})
            expect(page.locator("#st-code")).to_have_text("target_reached", timeout=30_000)
        page.wait_for_timeout(1500)
        screenshot(page, tmp_path, "console-with-viewer.png")
        # Opened by another name for the same machine, the page looks for the view there too:
        # never a fixed host name, so it works from another machine and from a container.
        page.goto(server.console_url.replace("127.0.0.1", "localhost"))
        expect(frame).to_have_attribute("src", f"http://localhost:{server.viewer_port}/")
    finally:
        context.close()
