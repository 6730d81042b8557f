"""The encoders panel's initialization: the live encoder_initialization run, step by step."""

from __future__ import annotations

from playwright.sync_api import expect

from .test_console import open_console


def test_initialization_shows_each_step_and_zeroes_every_encoder(page, console_server):
    open_console(page, console_server)
    page.get_by_role("button", name="Run initialization").click()
    steps = page.get_by_role("list", name="Initialization steps").get_by_role("listitem")
    expect(steps.first).to_contain_text("joint 1", timeout=15_000)
    expect(page.locator("#enc-msg")).to_contain_text("running")
    # One line per joint, each updated in place as its nest closes on its stored point.
    expect(steps.filter(has_text="joint 2")).to_have_count(1, timeout=60_000)
    expect(page.locator("#enc-msg")).to_have_text("Initialization done: every encoder is zeroed.", timeout=120_000)
    texts = steps.all_inner_texts()
    assert [t.split(":")[0] for t in texts[:4]] == ["joint 1", "joint 2", "joint 3", "joint 4"], texts
    assert "zeroing" in texts[-1]
    for item in steps.all():
        expect(item).to_have_class("done")
    expect(page.locator("#st-joints td.flag")).to_have_text(["yes"] * 4)
