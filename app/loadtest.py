"""A bounded, loopback-only load test of the console API: many clients for a fixed time.

    python3 -m app.loadtest                      # its own `wingbox serve`, 50 clients, 60 s
    python3 -m app.loadtest --clients 20 --duration 10
    WINGBOX_TOKEN=... python3 -m app.loadtest --url http://127.0.0.1:8000   # a console already running

One client is the operator: with the token and its own X-Client-Id it holds a joint jog
(renewed every 100 ms, hold-to-run) and reverses it every 2 s, so the loop works under load.
The others are observers, each on its own keep-alive connection and X-Client-Id, cycling
through the reads a console and lab scripts make (state, timing, path, control, audit, runs,
config, health) at `--rate` requests a second each. Every answer must be 2xx; anything else, or a
connection error or a timeout, is an error. Side by side, a bare sleep-until-deadline loop at the
same rate runs in another process (as in `wingbox bench --live`): the control loop's lateness
p99 over the bare loop's is the figure issue 3 bounds (at most 1.5 at 100 Hz).

Only 127.0.0.1 / localhost / ::1 are accepted as targets, and the run always ends after
`--duration` seconds. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import tempfile
import time
from urllib.parse import urlsplit

from .live_bench import _bare_loop, _Http, _Server
from .security import is_loopback

OBSERVER_PATHS = ("/api/state", "/api/state", "/api/state", "/api/timing", "/api/path?last=200", "/api/control",
                  "/api/audit?limit=20", "/api/runs", "/api/config", "/healthz")
LATENESS_RATIO_TARGET = 1.5  # issue 3, at 100 Hz
REQUEST_TIMEOUT_S = 5.0


class _Tally:
    def __init__(self):
        self.requests = 0
        self.errors = 0
        self.error_samples: list[str] = []
        self.latencies_ms: list[float] = []

    def add(self, started: float, status: int | None, what: str) -> None:
        self.requests += 1
        self.latencies_ms.append((time.monotonic() - started) * 1e3)
        if status is None or not 200 <= status < 300:
            self.errors += 1
            if len(self.error_samples) < 10:
                self.error_samples.append(f"{what}: {status}")


async def _call(http: _Http, tally: _Tally, method: str, path: str, body: bytes = b"") -> None:
    started = time.monotonic()
    try:
        status, _ = await asyncio.wait_for(http.request(method, path, body), REQUEST_TIMEOUT_S)
    except (OSError, asyncio.TimeoutError, asyncio.IncompleteReadError, ValueError) as exc:
        http.close()
        tally.add(started, None, f"{method} {path} {type(exc).__name__}")
        return
    tally.add(started, status, f"{method} {path}")


async def _observer(port: int, index: int, rate_hz: float, until: float, tally: _Tally) -> None:
    http = _Http(port, {"X-Client-Id": f"observer-{index}"})
    period = 1.0 / rate_hz
    next_at = time.monotonic() + (index % 10) * period / 10  # spread the clients over the period
    i = index
    try:
        while time.monotonic() < until:
            await asyncio.sleep(max(0.0, next_at - time.monotonic()))
            await _call(http, tally, "GET", OBSERVER_PATHS[i % len(OBSERVER_PATHS)])
            i += 1
            next_at += period
            if next_at < time.monotonic() - period:
                next_at = time.monotonic()  # fell behind: do not burst
    finally:
        http.close()


async def _operator(port: int, token: str | None, until: float, tally: _Tally) -> None:
    headers = {"X-Client-Id": "load-operator"}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    http = _Http(port, headers)
    direction, flipped = 1, time.monotonic()
    try:
        while time.monotonic() < until:
            if time.monotonic() - flipped > 2.0:
                direction, flipped = -direction, time.monotonic()
            body = json.dumps({"mode": "joint", "joint": 1, "direction": direction, "speed_deg_s": 3.0,
                               "timeout_ms": 300}).encode()
            await _call(http, tally, "POST", "/api/jog", body)
            await asyncio.sleep(0.1)
        await _call(http, tally, "POST", "/api/stop")
    finally:
        http.close()


def _pct(values: list[float], q: float) -> float:
    if not values:
        return 0.0
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


async def _load(port: int, token: str | None, clients: int, rate_hz: float, duration_s: float) -> dict:
    control = _Http(port, {"Authorization": f"Bearer {token}"} if token else {})
    tally = _Tally()
    until = time.monotonic() + duration_s
    tasks = [asyncio.ensure_future(_operator(port, token, until, tally))]
    tasks += [asyncio.ensure_future(_observer(port, i, rate_hz, until, tally)) for i in range(clients - 1)]
    await asyncio.sleep(0.5)  # connected and polling before the timing window opens
    status, data = await control.request("GET", "/api/config")
    loop_rate = json.loads(data)["loop_rate_hz"] if status == 200 else 100.0
    window_s = max(1.0, until - time.monotonic() - 0.5)
    bare = _bare_loop(loop_rate, window_s)
    await control.request("POST", "/api/timing/reset")
    t0 = time.monotonic()
    await asyncio.sleep(window_s)
    _, data = await control.request("GET", "/api/timing")
    timing = json.loads(data)
    bare_out, _ = await asyncio.get_running_loop().run_in_executor(None, bare.communicate)
    bare_timing = json.loads(bare_out)
    await asyncio.gather(*tasks)
    _, health = await control.request("GET", "/healthz")
    control.close()
    ratio = timing["lateness_ms_p99"] / max(bare_timing["lateness_ms_p99"], 1e-6)
    return {
        "clients": clients, "duration_s": duration_s, "rate_per_client_hz": rate_hz,
        "requests": tally.requests, "errors": tally.errors, "error_samples": tally.error_samples,
        "requests_per_s": tally.requests / duration_s,
        "latency_ms_p50": _pct(tally.latencies_ms, 0.5), "latency_ms_p99": _pct(tally.latencies_ms, 0.99),
        "latency_ms_max": max(tally.latencies_ms, default=0.0),
        "loop_rate_hz": loop_rate, "timing_window_s": time.monotonic() - t0,
        "loop_lateness_ms_p50": timing["lateness_ms_p50"], "loop_lateness_ms_p99": timing["lateness_ms_p99"],
        "bare_lateness_ms_p50": bare_timing["lateness_ms_p50"], "bare_lateness_ms_p99": bare_timing["lateness_ms_p99"],
        "lateness_p99_ratio": ratio, "lateness_ratio_target": LATENESS_RATIO_TARGET,
        "loop_cpu_ms_p99": timing["cpu_ms_p99"], "loop_overruns": timing["overruns"],
        "loop_alive_after": json.loads(health).get("loop_running", False),
    }


def run_load(url: str | None = None, token: str | None = None, clients: int = 50, rate_hz: float = 5.0,
             duration_s: float = 60.0) -> dict:
    """The load test; against `url` (loopback only) or a `wingbox serve` of its own."""
    if not 1 <= clients <= 200:
        raise ValueError("clients: 1-200")
    if not 0 < duration_s <= 600:
        raise ValueError("duration_s: at most 600 s (the load test is bounded)")
    if url is not None:
        parts = urlsplit(url)
        if not is_loopback(parts.hostname or ""):
            raise ValueError(f"the load test only targets this machine (127.0.0.1), not {parts.hostname}")
        return asyncio.run(_load(parts.port or 80, token, clients, rate_hz, duration_s))
    with tempfile.TemporaryDirectory(prefix="wingbox-load-") as data_dir:
        server = _Server(100.0, 0.0005, data_dir)
        try:
            asyncio.run(server.wait_ready())
            time.sleep(1.0)  # startup settled
            return asyncio.run(_load(server.port, server.token, clients, rate_hz, duration_s))
        finally:
            server.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default=None, help="a console on this machine (default: start one)")
    parser.add_argument("--token", default=os.environ.get("WINGBOX_TOKEN"), help="operator token (WINGBOX_TOKEN)")
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--rate", type=float, default=5.0, help="requests per second per observer client")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds (at most 600)")
    args = parser.parse_args(argv)
    try:
        result = run_load(args.url, args.token, args.clients, args.rate, args.duration)
    except ValueError as exc:
        raise SystemExit(f"loadtest: {exc}") from None
    print(json.dumps(result, indent=1))
    return 0 if result["errors"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
