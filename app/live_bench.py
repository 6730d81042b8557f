"""`wingbox bench --live`: the live control loop's timing under load, against a bare loop.

Each phase starts a real `wingbox serve` in a subprocess and, at the same time, a bare
sleep-until-deadline loop at the same rate in another subprocess, so both see the same machine
in the same seconds (this machine has 2 shared cores and stalls of 10-150 ms: only ratios
measured side by side mean anything). The load comes from this process, all to 127.0.0.1 and
bounded in time:

- phase "100hz":  20 clients polling GET /api/state at 20 Hz (keep-alive HTTP/1.1), 2 WebSocket
  streams at 30 Hz, 1 viser client (a websocket on the viewer port); switch interval 0.5 ms;
  then 20 e-stops during a jog, each answer saying how many ticks after the request it applied;
- phase "100hz_switch5ms": the same load with Python's default 5 ms switch interval, to show
  what sys.setswitchinterval buys;
- phase "1khz": the loop at 1 kHz with no clients;
- "gil": a LiveLoop in this process beside a pure-Python busy thread, at both switch
  intervals, which isolates what sys.setswitchinterval does.

Lateness is when a tick starts after its deadline; compute is the work of one tick (lab step,
commands, read-update-write, snapshot).
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

PHASE_S = 8.0
POLLERS = 20
POLL_HZ = 20.0
STREAMS = 2
STREAM_HZ = 30
ESTOPS = 20

BARE_LOOP = textwrap.dedent("""
    import json, sys, time
    rate, duration = float(sys.argv[1]), float(sys.argv[2])
    period = 1.0 / rate
    clock = time.monotonic
    late = []
    deadline = clock() + period
    end = deadline + duration
    while deadline < end:
        remaining = deadline - clock()
        if remaining > 0:
            time.sleep(remaining)
        late.append(clock() - deadline)
        deadline += period
        now = clock()
        if now - deadline > period:  # the same stall policy as the live loop
            deadline += (int((now - deadline) / period) + 1) * period
    late.sort()
    pick = lambda q: late[min(len(late) - 1, int(q * len(late)))] * 1e3
    print(json.dumps({"samples": len(late), "lateness_ms_p50": pick(0.5), "lateness_ms_p90": pick(0.9),
                      "lateness_ms_p99": pick(0.99),
                      "lateness_ms_max": late[-1] * 1e3}))
""")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Server:
    """A `wingbox serve` subprocess on free ports, stopped with Ctrl-C (SIGINT)."""

    def __init__(self, rate_hz: float, switch_interval_s: float, data_dir: str):
        import secrets

        self.port = _free_port()
        self.viewer_port = _free_port()
        self.token = secrets.token_urlsafe(24)  # auth stays on, as served; our client sends it
        env = {**os.environ, "WINGBOX_SWITCH_INTERVAL_S": str(switch_interval_s), "WINGBOX_TOKEN": self.token}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "serve", "--port", str(self.port), "--viewer-port",
             str(self.viewer_port), "--rate", str(rate_hz), "--data-dir", data_dir],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    async def wait_ready(self, timeout_s: float = 30.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError("wingbox serve exited during startup")
            try:
                status, _ = await _get_once(self.port, "/healthz")
                if status == 200:
                    return
            except OSError:
                pass
            await asyncio.sleep(0.1)
        raise RuntimeError("wingbox serve did not answer /healthz")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


# -- a minimal keep-alive HTTP/1.1 client: the load should cost this process little ------------
class _Http:
    def __init__(self, port: int, headers: dict[str, str] | None = None):
        self.port = port
        self.reader = self.writer = None
        self.extra = "".join(f"{k}: {v}\r\n" for k, v in (headers or {}).items())

    async def request(self, method: str, path: str, body: bytes = b"") -> tuple[int, bytes]:
        if self.writer is not None:
            try:
                return await self._exchange(method, path, body)
            except (asyncio.IncompleteReadError, ConnectionError):
                self.close()  # the server closed an idle keep-alive connection: open a new one
        self.reader, self.writer = await asyncio.open_connection("127.0.0.1", self.port)
        return await self._exchange(method, path, body)

    async def _exchange(self, method: str, path: str, body: bytes) -> tuple[int, bytes]:
        head = (f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: {len(body)}\r\n"
                + ("Content-Type: application/json\r\n" if body else "") + self.extra + "\r\n")
        self.writer.write(head.encode() + body)
        await self.writer.drain()
        header = await self.reader.readuntil(b"\r\n\r\n")
        lines = header.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        length = 0
        for line in lines[1:]:
            if line.lower().startswith("content-length:"):
                length = int(line.split(":", 1)[1])
        data = await self.reader.readexactly(length)
        return status, data

    async def json(self, method: str, path: str, payload=None) -> dict:
        body = json.dumps(payload).encode() if payload is not None else b""
        status, data = await self.request(method, path, body)
        if status >= 400:
            raise RuntimeError(f"{method} {path}: {status} {data[:200]!r}")
        return json.loads(data)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None


async def _get_once(port: int, path: str) -> tuple[int, bytes]:
    http = _Http(port)
    try:
        return await asyncio.wait_for(http.request("GET", path), 2.0)
    finally:
        http.close()


async def _poller(port: int, until: float, counter: list) -> None:
    http = _Http(port)
    period = 1.0 / POLL_HZ
    next_at = time.monotonic()
    try:
        while time.monotonic() < until:
            await http.request("GET", "/api/state")
            counter[0] += 1
            next_at += period
            await asyncio.sleep(max(0.0, next_at - time.monotonic()))
    finally:
        http.close()


async def _stream(port: int, until: float, counter: list) -> None:
    import websockets

    async with websockets.connect(f"ws://127.0.0.1:{port}/api/stream?hz={STREAM_HZ}") as ws:
        while time.monotonic() < until:
            try:
                await asyncio.wait_for(ws.recv(), 1.0)
                counter[0] += 1
            except asyncio.TimeoutError:
                pass


async def _viser_client(port: int, until: float, counter: list) -> None:
    import viser
    import websockets

    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"],
                                  max_size=None) as ws:
        while time.monotonic() < until:
            try:
                await asyncio.wait_for(ws.recv(), 1.0)
                counter[0] += 1
            except asyncio.TimeoutError:
                pass


def _bare_loop(rate_hz: float, duration_s: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", BARE_LOOP, str(rate_hz), str(duration_s)],
                            stdout=subprocess.PIPE, text=True)


async def _estops(http: _Http) -> list[int]:
    """E-stop a held jog ESTOPS times; how many ticks after the request each one applied."""
    ticks = []
    for _ in range(ESTOPS):
        await http.json("POST", "/api/jog", {"mode": "joint", "joint": 1, "direction": 1, "speed_deg_s": 2.0,
                                             "timeout_ms": 1000})
        await asyncio.sleep(0.05)
        answer = await http.json("POST", "/api/estop")
        ticks.append(answer["ticks_after_request"])
        await http.json("POST", "/api/reset")
    return ticks


async def _phase(rate_hz: float, switch_interval_s: float, load: bool, duration_s: float, data_dir: str,
                 estops: bool = False) -> dict:
    server = _Server(rate_hz, switch_interval_s, data_dir)
    try:
        await server.wait_ready()
        control = _Http(server.port, {"Authorization": f"Bearer {server.token}"})
        await asyncio.sleep(1.0)  # let startup (imports, viser's first frames) settle
        polls, frames, viser_msgs = [0], [0], [0]
        until = time.monotonic() + duration_s + 1.0
        tasks = []
        if load:
            tasks += [asyncio.ensure_future(_poller(server.port, until, polls)) for _ in range(POLLERS)]
            tasks += [asyncio.ensure_future(_stream(server.port, until, frames)) for _ in range(STREAMS)]
            tasks.append(asyncio.ensure_future(_viser_client(server.viewer_port, until, viser_msgs)))
            await asyncio.sleep(0.5)  # clients connected and polling before the window opens
        bare = _bare_loop(rate_hz, duration_s)
        await control.json("POST", "/api/timing/reset")
        t0 = time.monotonic()
        polls_at_start, frames_at_start = polls[0], frames[0]
        await asyncio.sleep(duration_s)
        timing = await control.json("GET", "/api/timing")
        window = time.monotonic() - t0
        achieved_polls = (polls[0] - polls_at_start) / window
        achieved_frames = (frames[0] - frames_at_start) / window
        bare_out, _ = await asyncio.get_running_loop().run_in_executor(None, bare.communicate)
        bare_timing = json.loads(bare_out)
        estop_ticks = await _estops(control) if estops else []
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        control.close()
    finally:
        server.stop()
    result = {
        "rate_hz": rate_hz, "switch_interval_ms": switch_interval_s * 1e3, "loop": timing, "bare": bare_timing,
        "lateness_p99_ratio": timing["lateness_ms_p99"] / max(bare_timing["lateness_ms_p99"], 1e-6),
        "lateness_p50_ratio": timing["lateness_ms_p50"] / max(bare_timing["lateness_ms_p50"], 1e-6),
        "compute_fraction_p99": timing["cpu_ms_p99"] / (1e3 / rate_hz),
        "compute_fraction_p50": timing["cpu_ms_p50"] / (1e3 / rate_hz),
        "wall_compute_fraction_p99": timing["compute_ms_p99"] / (1e3 / rate_hz),
    }
    if load:
        result.update(polls_per_s=achieved_polls, stream_frames_per_s=achieved_frames,
                      viser_messages=viser_msgs[0])
    if estops:
        result["estop_ticks"] = estop_ticks
    return result


def gil_contention(switch_interval_s: float, duration_s: float = 3.0) -> dict:
    """Lateness of a LiveLoop in this process beside one pure-Python busy thread.

    Isolates what the switch interval does: a thread that never sleeps holds the GIL until the
    interpreter makes it hand over, every switch interval, so the control thread waits up to
    that long after its sleep ends. (Under uvicorn the web threads are mostly idle, so the
    effect there is smaller and drowned by this machine's stalls.)
    """
    import threading

    from sim.lab import SimulatedLab

    from .cycle import ControlCycle
    from .live import LiveLoop

    old = sys.getswitchinterval()
    sys.setswitchinterval(switch_interval_s)
    stop = threading.Event()

    def busy() -> None:
        x = 0
        while not stop.is_set():
            for _ in range(1000):
                x += 1

    loop = LiveLoop(ControlCycle(SimulatedLab(seed=0)))
    worker = threading.Thread(target=busy, daemon=True)
    try:
        loop.start()
        worker.start()
        time.sleep(0.3)
        loop.reset_timing().result(timeout=5)
        time.sleep(duration_s)
        t = loop.timing()
    finally:
        stop.set()
        worker.join(2)
        loop.stop()
        sys.setswitchinterval(old)
    return {"switch_interval_ms": switch_interval_s * 1e3, "lateness_ms_p50": t.lateness_ms_p50,
            "lateness_ms_p90": t.lateness_ms_p90, "lateness_ms_p99": t.lateness_ms_p99}


def bench_live(duration_s: float = PHASE_S) -> dict:
    """Run the three phases (about 40 s in all) and return the figures."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="wingbox-bench-") as data_dir:
        loaded = asyncio.run(_phase(100.0, 0.0005, True, duration_s, data_dir, estops=True))
        default_switch = asyncio.run(_phase(100.0, 0.005, True, duration_s, data_dir))
        fast = asyncio.run(_phase(1000.0, 0.0005, False, duration_s, data_dir))
    gil_short, gil_default = gil_contention(0.0005), gil_contention(0.005)
    estop = loaded.pop("estop_ticks")
    return {
        "lateness_p99_ratio_100hz": loaded["lateness_p99_ratio"],
        "lateness_p99_ratio_1khz": fast["lateness_p99_ratio"],
        "compute_fraction_100hz": loaded["compute_fraction_p99"],
        "estop_ticks": max(estop),
        "estop_ticks_median": sorted(estop)[len(estop) // 2],
        "lateness_p99_ms_100hz": loaded["loop"]["lateness_ms_p99"],
        "bare_lateness_p99_ms_100hz": loaded["bare"]["lateness_ms_p99"],
        "lateness_p99_ms_1khz": fast["loop"]["lateness_ms_p99"],
        "bare_lateness_p99_ms_1khz": fast["bare"]["lateness_ms_p99"],
        "compute_fraction_p50_100hz": loaded["compute_fraction_p50"],
        "compute_fraction_1khz": fast["compute_fraction_p99"],
        "wall_compute_fraction_100hz": loaded["wall_compute_fraction_p99"],
        "lateness_p99_ratio_100hz_switch5ms": default_switch["lateness_p99_ratio"],
        "lateness_p99_ms_100hz_switch5ms": default_switch["loop"]["lateness_ms_p99"],
        # the GIL's share shows below the machine's stalls: the median and the 90th percentile
        "lateness_p50_ms_100hz": loaded["loop"]["lateness_ms_p50"],
        "lateness_p90_ms_100hz": loaded["loop"]["lateness_ms_p90"],
        "lateness_p50_ms_100hz_switch5ms": default_switch["loop"]["lateness_ms_p50"],
        "lateness_p90_ms_100hz_switch5ms": default_switch["loop"]["lateness_ms_p90"],
        "bare_lateness_p90_ms_100hz": loaded["bare"]["lateness_ms_p90"],
        "polls_per_s": loaded["polls_per_s"],
        "stream_frames_per_s": loaded["stream_frames_per_s"],
        "overruns_100hz": loaded["loop"]["overruns"],
        "overruns_1khz": fast["loop"]["overruns"],
        "gil_busy_thread_lateness_p50_ms_switch05ms": gil_short["lateness_ms_p50"],
        "gil_busy_thread_lateness_p50_ms_switch5ms": gil_default["lateness_ms_p50"],
        "gil_busy_thread_lateness_p90_ms_switch05ms": gil_short["lateness_ms_p90"],
        "gil_busy_thread_lateness_p90_ms_switch5ms": gil_default["lateness_ms_p90"],
        "phase_s": duration_s,
        "phases": {"100hz": loaded, "100hz_switch5ms": default_switch, "1khz": fast,
                   "gil_switch05ms": gil_short, "gil_switch5ms": gil_default},
    }


def format_live(f: dict) -> str:
    p = f["phases"]
    lines = [
        f"live control loop, {f['phase_s']:g} s per phase, each beside a bare sleep-until-deadline loop",
        "",
        f"100 Hz, {POLLERS} pollers at {POLL_HZ:g} Hz ({f['polls_per_s']:.0f} req/s achieved), {STREAMS} WS streams "
        f"({f['stream_frames_per_s']:.0f} frames/s), 1 viser client; switch interval 0.5 ms",
        f"  lateness p50/p99/max  loop {p['100hz']['loop']['lateness_ms_p50']:.3f} / "
        f"{p['100hz']['loop']['lateness_ms_p99']:.3f} / {p['100hz']['loop']['lateness_ms_max']:.3f} ms   "
        f"bare {p['100hz']['bare']['lateness_ms_p50']:.3f} / {p['100hz']['bare']['lateness_ms_p99']:.3f} / "
        f"{p['100hz']['bare']['lateness_ms_max']:.3f} ms",
        f"  lateness p99 ratio    {f['lateness_p99_ratio_100hz']:.2f}  (target <= 1.5)",
        f"  compute per tick      CPU p50 {p['100hz']['loop']['cpu_ms_p50']:.3f} ms, p99 "
        f"{p['100hz']['loop']['cpu_ms_p99']:.3f} ms = {f['compute_fraction_100hz']:.1%} of the period "
        f"(target < 10%)",
        f"                        wall p50 {p['100hz']['loop']['compute_ms_p50']:.3f} ms, p99 "
        f"{p['100hz']['loop']['compute_ms_p99']:.3f} ms = {f['wall_compute_fraction_100hz']:.1%} (includes waits "
        "for the GIL and the CPU)",
        f"  overruns              {f['overruns_100hz']}",
        f"  e-stop                applied {f['estop_ticks']} tick(s) after the request at worst, median "
        f"{f['estop_ticks_median']} (target 1)",
        "100 Hz, same load, Python's default 5 ms switch interval",
        f"  lateness p99          loop {f['lateness_p99_ms_100hz_switch5ms']:.3f} ms, ratio "
        f"{f['lateness_p99_ratio_100hz_switch5ms']:.2f}",
        f"  lateness p50 / p90    switch 0.5 ms: {f['lateness_p50_ms_100hz']:.3f} / {f['lateness_p90_ms_100hz']:.3f} ms;"
        f" 5 ms: {f['lateness_p50_ms_100hz_switch5ms']:.3f} / {f['lateness_p90_ms_100hz_switch5ms']:.3f} ms;"
        f" bare p90 {f['bare_lateness_p90_ms_100hz']:.3f} ms",
        "1 kHz, no clients",
        f"  lateness p99          loop {f['lateness_p99_ms_1khz']:.3f} ms, bare {f['bare_lateness_p99_ms_1khz']:.3f} ms,"
        f" ratio {f['lateness_p99_ratio_1khz']:.2f} (target <= 2)",
        f"  compute per tick      p99 {f['compute_fraction_1khz']:.1%} of the period; overruns {f['overruns_1khz']}",
        "100 Hz in one process beside a pure-Python busy thread (the GIL alone)",
        f"  lateness p50 / p90    switch 0.5 ms: {p['gil_switch05ms']['lateness_ms_p50']:.3f} / "
        f"{p['gil_switch05ms']['lateness_ms_p90']:.3f} ms;  5 ms: {p['gil_switch5ms']['lateness_ms_p50']:.3f} / "
        f"{p['gil_switch5ms']['lateness_ms_p90']:.3f} ms",
    ]
    return "\n".join(lines)
