"""The tests panel: a short offline sequence run from the page, its progress, numbers and charts,
its downloads, the list of earlier runs, and cancelling a run."""

from __future__ import annotations

import re

import httpx
from playwright.sync_api import expect

from .test_console import open_console, screenshot


def test_offline_run_shows_progress_summary_charts_downloads_and_is_listed(page, console_server, tmp_path):
    open_console(page, console_server)
    page.get_by_role("combobox", name="Sequence").select_option("tracker_noise")
    expect(page.locator("#seq-desc")).to_contain_text("3.3.1")
    points = page.get_by_role("spinbutton", name="Points", exact=True)
    expect(points).to_have_value("1000")  # the thesis's value, from the schema's default
    points.fill("1")
    page.get_by_role("button", name="Run offline").click()
    expect(points).to_have_attribute("aria-invalid", "true")  # the server's 422, beside the field
    expect(page.locator("#seq-form .field-error").filter(has_text="greater than or equal to 2")).to_have_count(1)
    points.fill("300")
    page.get_by_role("button", name="Run offline").click()

    expect(page.locator("#run-title")).to_contain_text("tracker_noise · offline · done", timeout=60_000)
    expect(page.get_by_role("progressbar", name="Run progress")).to_have_attribute("value", "1")
    summary = page.get_by_role("table", name="Result summary")
    expect(summary.get_by_role("row", name=re.compile(r"^std_in"))).to_contain_text("e-5")
    expect(summary.get_by_role("row", name=re.compile(r"^points"))).to_contain_text("300")
    charts = page.locator("#run-charts figure")
    expect(charts).to_have_count(2)
    expect(charts.first.locator("figcaption")).to_have_text("Tracker points about their mean")
    expect(charts.first.locator("canvas")).to_be_visible()
    # the chart drew its points: some pixels of the canvas are not background
    painted = charts.first.locator("canvas").evaluate("""c => {
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0; for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++; return n; }""")
    assert painted > 500

    run_id = httpx.get(console_server.url + "/api/runs").json()[0]["id"]
    expect(page.get_by_role("link", name="Download result (JSON)")).to_have_attribute("href", f"/api/runs/{run_id}/result")
    expect(page.get_by_role("link", name="Download data (CSV)")).to_have_attribute("href", f"/api/runs/{run_id}/data.csv")
    with page.expect_download() as dl:
        page.get_by_role("link", name="Download data (CSV)").click()
    csv_path = tmp_path / "data.csv"
    dl.value.save_as(csv_path)
    assert csv_path.read_text().splitlines()[0].startswith("point,")
    assert len(csv_path.read_text().splitlines()) == 301
    screenshot(page, tmp_path, "console-tests.png")

    # Listed among earlier runs, and reopened from there after a reload.
    page.reload()
    row = page.get_by_role("table", name="Earlier runs").get_by_role("row").filter(has_text="tracker_noise")
    expect(row.first).to_contain_text("done")
    page.get_by_role("button", name=f"Open run {run_id} (tracker_noise)").click()
    expect(page.locator("#run-charts figure")).to_have_count(2)


def test_a_run_can_be_cancelled_from_the_page(page, console_server):
    open_console(page, console_server)
    page.get_by_role("combobox", name="Sequence").select_option("servo_steady_state")
    page.get_by_role("spinbutton", name="Points", exact=True).fill("100000")
    page.get_by_role("button", name="Run offline").click()
    cancel = page.get_by_role("button", name="Cancel run")
    expect(cancel).to_be_enabled()
    cancel.click()
    expect(page.locator("#run-title")).to_contain_text("cancelled", timeout=30_000)
    expect(cancel).to_be_disabled()
