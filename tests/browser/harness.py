"""Shared by the browser tests and the console benchmark: the real server in a subprocess, and
Debian's Chromium under Playwright (never Playwright's own browser download)."""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
TEST_CLIENT_ID = "browser-tests"  # one client for every test page and REST call: no mastership clashes
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ConsoleServer:
    """`python3 -m app.cli serve` (what `wingbox serve` runs) on free loopback ports, in a
    subprocess; always stopped (terminate, then kill)."""

    def __init__(self, data_dir: Path, viewer: bool = True, seed: int = 0):
        self.port = free_port()
        self.viewer_port = free_port()
        self.data_dir = data_dir
        self.viewer = viewer
        self.seed = seed
        self.token = secrets.token_urlsafe(18)  # the operator token (WINGBOX_TOKEN)
        self.proc: subprocess.Popen | None = None
        self.log_path = data_dir / "server.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def console_url(self) -> str:
        """The console as `wingbox serve` prints it: with the operator token."""
        return f"{self.url}/?token={self.token}"

    def client(self, client_id: str = TEST_CLIENT_ID) -> httpx.Client:
        """REST client with the operator token and a client id, as the page sends them."""
        return httpx.Client(base_url=self.url, timeout=5.0,
                            headers={"Authorization": f"Bearer {self.token}", "X-Client-Id": client_id})

    def start(self, timeout_s: float = 60.0) -> "ConsoleServer":
        self.data_dir.mkdir(parents=True, exist_ok=True)
        env = {k: v for k, v in os.environ.items() if not k.startswith("WINGBOX_")}
        env["PYTHONPATH"] = str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")
        env["WINGBOX_TOKEN"] = self.token
        cmd = [sys.executable, "-m", "app.cli", "serve", "--host", "127.0.0.1", "--port", str(self.port),
               "--viewer-port", str(self.viewer_port), "--data-dir", str(self.data_dir), "--seed", str(self.seed)]
        if not self.viewer:
            cmd.append("--no-viewer")
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                self.stop()
                raise RuntimeError(f"the server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                if httpx.get(f"{self.url}/healthz", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"the server did not answer /healthz within {timeout_s:g} s:\n{self.log()}")

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-4000:]
        except OSError:
            return ""

    def stop(self) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._log.close()
        self.proc = None

    def __enter__(self) -> "ConsoleServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def launch_chromium(playwright):
    return playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
