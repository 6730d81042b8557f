"""A real `wingbox serve` (uvicorn, one worker) on free ports: HTTP, WebSocket, the 3D view,
the REST scripting example, and Ctrl-C stopping the arm."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import time

import httpx
import pytest
import websockets

from app.api.models import StateOut

from .helpers import REPO, start_server, stop_server


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    srv = start_server(tmp_path_factory.mktemp("served"), viewer=True)
    try:
        yield srv
    finally:
        stop_server(srv.proc)


def test_healthz_state_and_config_over_http(server):
    assert httpx.get(server.url + "/healthz").json()["status"] == "ok"
    state = StateOut.model_validate(httpx.get(server.url + "/api/state").json())
    assert state.controller.loop_rate_hz == 100.0
    config = httpx.get(server.url + "/api/config").json()
    assert config["viewer_port"] == server.viewer_port
    assert httpx.get(server.url + "/openapi.json").status_code == 200


def test_the_viewer_serves_its_page_and_accepts_websocket_clients(server):
    page = httpx.get(f"http://127.0.0.1:{server.viewer_port}/")
    assert page.status_code == 200 and "<html" in page.text.lower()

    async def connect():
        async with websockets.connect(f"ws://127.0.0.1:{server.viewer_port}",
                                      subprotocols=["viser-v1.1.1"], max_size=None) as ws:
            return await asyncio.wait_for(ws.recv(), 10)

    first = asyncio.run(connect())
    assert len(first) > 0  # the scene is sent to each new client


def test_stream_over_a_real_websocket_and_jog_stop_on_close(server):
    async def scenario():
        async with websockets.connect(server.url.replace("http", "ws") + f"/api/stream?hz=25&token={server.token}") as ws:
            states = []
            while len(states) < 5:
                msg = json.loads(await ws.recv())
                if "type" not in msg:
                    states.append(msg)
            await ws.send(json.dumps({"type": "jog", "mode": "joint", "joint": 3, "direction": -1,
                                      "speed_deg_s": 4.0, "timeout_ms": 2000}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("type") == "ack":
                    return states, msg

    states, ack = asyncio.run(scenario())
    assert [s["tick"] for s in states] == sorted(s["tick"] for s in states)
    assert ack["mode"] == "jogging"
    closed = time.monotonic()
    while time.monotonic() - closed < 1.0:
        if httpx.get(server.url + "/api/state").json()["mode"] != "jogging":
            break
        time.sleep(0.02)
    assert httpx.get(server.url + "/api/state").json()["mode"] != "jogging"


def test_the_rest_scripting_example_runs_against_a_real_server(server):
    httpx.post(server.url + "/api/stop")
    env = {**os.environ, "WINGBOX_TOKEN": server.token}  # the script reads the token as a lab script would
    run = subprocess.run([sys.executable, "examples/rest_scripting.py", "--url", server.url, "--gain", "0.05",
                          "--speed-limit", "30", "--samples", "3"], cwd=REPO, capture_output=True, text=True,
                         timeout=120, env=env)
    assert run.returncode == 0, run.stdout + run.stderr
    rows = [line.split() for line in run.stdout.splitlines()[1:] if line.strip()]
    assert len(rows) == 3
    for row in rows:
        fk_error, tracker_error = float(row[3]), float(row[4])
        assert fk_error <= 0.001  # the controller's tolerance
        assert 0.0 < tracker_error < 1.5  # the power-on offset of un-initialised encoders, seen by the tracker


def test_ctrl_c_stops_the_arm_before_the_loop_ends(tmp_path):
    srv = start_server(tmp_path)
    try:
        r = httpx.post(srv.url + "/api/jog", json={"mode": "joint", "joint": 1, "direction": 1, "speed_deg_s": 8.0,
                                                   "timeout_ms": 2000}, headers=srv.headers)
        assert r.json()["mode"] == "jogging"
        time.sleep(0.3)
    finally:
        rc = stop_server(srv.proc)
    out = srv.proc.stdout.read()
    assert rc == 0, out
    assert "Wingbox console: http://127.0.0.1:" in out
    line = next(li for li in out.splitlines() if li.startswith("wingbox: arm stopped"))
    speeds = [float(v) for v in line.split("joint speeds ")[1].split(" deg/s")[0].split(", ")]
    assert max(speeds) < 1.5  # from 8 deg/s to the drives' hold jitter


def test_settings_come_from_wingbox_environment_variables(tmp_path):
    srv = start_server(tmp_path, extra_env={"WINGBOX_RATE_HZ": "200", "WINGBOX_SEED": "7"})
    try:
        state = httpx.get(srv.url + "/api/state").json()
        config = httpx.get(srv.url + "/api/config").json()
    finally:
        stop_server(srv.proc)
    assert state["controller"]["loop_rate_hz"] == 200.0 and config["seed"] == 7
