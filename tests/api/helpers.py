"""Helpers shared by the API tests: polling the state, and a real `wingbox serve` process."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
TEST_TOKEN = "wingbox-test-token-0123456789"


def auth_headers(token: str = TEST_TOKEN, client_id: str | None = None) -> dict:
    headers = {"Authorization": f"Bearer {token}"}
    if client_id is not None:
        headers["X-Client-Id"] = client_id
    return headers


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_state(client, predicate, timeout_s: float = 10.0, poll_s: float = 0.05):
    """Poll GET /api/state until predicate(state) holds; the state, or fail with the last one."""
    end = time.monotonic() + timeout_s
    state = None
    while time.monotonic() < end:
        state = client.get("/api/state").json()
        if predicate(state):
            return state
        time.sleep(poll_s)
    raise AssertionError(f"state never matched within {timeout_s} s; last: {state}")


class LiveServer:
    def __init__(self, proc: subprocess.Popen, url: str, viewer_port: int | None, token: str = TEST_TOKEN):
        self.proc = proc
        self.url = url
        self.viewer_port = viewer_port
        self.token = token
        self.headers = auth_headers(token)


def start_server(tmp_path, viewer: bool = False, extra_env: dict | None = None,
                 extra_args: list[str] | None = None) -> LiveServer:
    """`python3 -m app.cli serve` with WINGBOX_TOKEN set to the test token (auth on)."""
    port = free_port()
    viewer_port = free_port() if viewer else None
    args = [sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--data-dir", str(tmp_path / "data")]
    args += ["--viewer-port", str(viewer_port)] if viewer else ["--no-viewer"]
    args += extra_args or []
    env = {**os.environ, "WINGBOX_TOKEN": TEST_TOKEN, **(extra_env or {})}
    proc = subprocess.Popen(args, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"
    end = time.monotonic() + 30.0
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise AssertionError(f"wingbox serve exited early:\n{proc.stdout.read()}")
        try:
            if httpx.get(url + "/healthz", timeout=1.0).status_code == 200:
                return LiveServer(proc, url, viewer_port, env["WINGBOX_TOKEN"])
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    stop_server(proc)
    raise AssertionError("wingbox serve did not answer /healthz within 30 s")


def stop_server(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(15.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)
    return proc.returncode
