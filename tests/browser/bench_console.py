"""Speed figures of the browser console on loopback (a benchmark, not a test).

    python3 tests/browser/bench_console.py [--runs N] [--soak-s S] [--viewer] [--json]

Starts the real server (no 3D view unless --viewer) and Debian's Chromium, then measures:
- first paint with live data: navigation start to the first status render of a streamed state
  (median over N fresh page loads), next to the browser's own first-contentful-paint;
- jog latency: key press (its event timestamp) to the first streamed state in which the joint
  has moved, and to the first state in mode "jogging" (medians over N presses);
- status refresh rate: rendered frames per second over 5 s while jogging;
- with --soak-s: the page's JS heap (after a forced GC) and DOM node count at the start and end
  of S seconds of streaming with the arm jogging back and forth.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from tests.browser.harness import ConsoleServer, launch_chromium
else:
    from .harness import ConsoleServer, launch_chromium

JOG_PROBE = """(joint) => {
  const ui = window.wingbox;
  window.__probeResult = null;
  const base = ui.latest.joints_deg[joint - 1];
  let pressedAt = null, jogging = null;
  const onKey = (e) => { if (pressedAt === null) pressedAt = e.timeStamp; };
  window.addEventListener('keydown', onKey, { capture: true, once: true });
  const ws = ui.stream.ws;
  const onMsg = (ev) => {
    if (pressedAt === null) return;
    const s = JSON.parse(ev.data);
    if (s.type) return;
    const now = performance.now();
    if (jogging === null && s.mode === 'jogging') jogging = now - pressedAt;
    if (s.joints_deg[joint - 1] - base > 0.005) {
      ws.removeEventListener('message', onMsg);
      window.__probeResult = { motion_ms: now - pressedAt, jogging_ms: jogging };
    }
  };
  ws.addEventListener('message', onMsg);
}"""


def _median(xs):
    xs = [x for x in xs if x is not None]
    return round(statistics.median(xs), 1) if xs else None


def first_paint(browser, url: str, runs: int) -> dict:
    live, fcp = [], []
    for _ in range(runs):
        context = browser.new_context(viewport={"width": 1600, "height": 1200})
        page = context.new_page()
        page.goto(url)
        page.wait_for_function("window.wingbox && window.wingbox.firstRenderAt !== null", timeout=15_000)
        live.append(page.evaluate("window.wingbox.firstRenderAt"))
        fcp.append(page.evaluate("(performance.getEntriesByName('first-contentful-paint')[0] || {}).startTime || null"))
        context.close()
    return {"first_live_render_ms_median": _median(live), "first_live_render_ms_max": round(max(live), 1),
            "first_contentful_paint_ms_median": _median(fcp), "loads": runs}


def open_live(browser, url: str):
    context = browser.new_context(viewport={"width": 1600, "height": 1200})
    page = context.new_page()
    page.goto(url)
    page.wait_for_function("window.wingbox && window.wingbox.stream.up && window.wingbox.latest", timeout=15_000)
    return context, page


def jog_latency(page, presses: int) -> dict:
    motion, jogging = [], []
    page.locator("body").click(position={"x": 5, "y": 5})
    for i in range(presses):
        key, joint = ("q", 1)
        page.wait_for_function("window.wingbox.latest.mode === 'idle' || window.wingbox.latest.mode === 'stopping'")
        time.sleep(0.3)
        page.evaluate(JOG_PROBE, joint)
        page.keyboard.down(key)
        page.wait_for_function("window.__probeResult !== null", timeout=5_000)
        result = page.evaluate("window.__probeResult")
        time.sleep(0.1)
        page.keyboard.up(key)
        motion.append(result["motion_ms"])
        jogging.append(result["jogging_ms"])
        # bring the joint back so repeated presses stay inside its limits
        page.keyboard.down("a")
        time.sleep(0.1)
        page.keyboard.up("a")
    return {"jog_press_to_first_motion_ms_median": _median(motion), "jog_press_to_first_motion_ms_max": round(max(motion), 1),
            "jog_press_to_jogging_state_ms_median": _median(jogging), "presses": presses}


def refresh_rate(page, seconds: float = 5.0) -> dict:
    page.locator("body").click(position={"x": 5, "y": 5})
    f0 = page.evaluate("window.wingbox.frames")
    m0 = page.evaluate("window.wingbox.stream.messages")
    t0 = time.monotonic()
    end = t0 + seconds
    key = "q"
    while time.monotonic() < end:  # keep the numbers changing
        page.keyboard.down(key)
        time.sleep(0.5)
        page.keyboard.up(key)
        key = "a" if key == "q" else "q"
    dt = time.monotonic() - t0
    return {"status_renders_per_s": round((page.evaluate("window.wingbox.frames") - f0) / dt, 1),
            "stream_states_per_s": round((page.evaluate("window.wingbox.stream.messages") - m0) / dt, 1)}


def soak(page, seconds: float) -> dict:
    cdp = page.context.new_cdp_session(page)

    def sample():
        cdp.send("HeapProfiler.collectGarbage")
        heap = cdp.send("Runtime.getHeapUsage")["usedSize"]
        nodes = cdp.send("Memory.getDOMCounters")["nodes"]
        return heap, nodes, page.evaluate("document.getElementsByTagName('*').length")

    rate = refresh_rate(page, 10.0)  # warm up: JIT, caches
    h0, n0, e0 = sample()
    rate = refresh_rate(page, seconds)
    h1, n1, e1 = sample()
    return {"soak_s": seconds, "heap_bytes_start": h0, "heap_bytes_end": h1, "heap_growth_bytes": h1 - h0,
            "dom_nodes_start": n0, "dom_nodes_end": n1, "elements_start": e0, "elements_end": e1, **rate}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="page loads and jog presses to take medians over")
    ap.add_argument("--soak-s", type=float, default=0.0, help="seconds of streaming for the memory check")
    ap.add_argument("--viewer", action="store_true", help="run the server with the viser 3D view")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    figures: dict = {}
    with tempfile.TemporaryDirectory() as tmp, ConsoleServer(Path(tmp), viewer=args.viewer) as server, \
            sync_playwright() as pw:
        browser = launch_chromium(pw)
        try:
            figures.update(first_paint(browser, server.console_url, args.runs))
            context, page = open_live(browser, server.console_url)
            figures.update(jog_latency(page, args.runs))
            figures.update(refresh_rate(page))
            if args.soak_s > 0:
                figures.update(soak(page, args.soak_s))
            context.close()
        finally:
            browser.close()
    if args.json:
        print(json.dumps(figures))
    else:
        for k, v in figures.items():
            print(f"{k:40s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
