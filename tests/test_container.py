"""The Dockerfile, checked without a Docker engine.

No engine runs here, so this test reads the Dockerfile's instructions, checks what a container
needs (slim base, non-root user, ports, volume, healthcheck, binding 0.0.0.0), then runs the
file's own install command in a fresh virtual environment on a copy of exactly what it COPYs,
starts the console with the file's own CMD and ENV, and runs its HEALTHCHECK command.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCKERFILE = ROOT / "Dockerfile"


def parse_dockerfile(text: str) -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) pairs, with line continuations joined and comments dropped."""
    out, buf = [], ""
    for raw in text.splitlines():
        line = raw.strip()
        if not buf and (not line or line.startswith("#")):
            continue
        if line.endswith("\\"):
            buf += line[:-1] + " "
            continue
        buf += line
        instr, _, args = buf.strip().partition(" ")
        out.append((instr.upper(), args.strip()))
        buf = ""
    return out


def exec_form(args: str) -> list[str]:
    return json.loads(args) if args.startswith("[") else shlex.split(args)


def env_of(instructions) -> dict[str, str]:
    env = {}
    for instr, args in instructions:
        if instr == "ENV":
            for item in shlex.split(args):
                key, _, value = item.partition("=")
                env[key] = value
    return env


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def instructions():
    return parse_dockerfile(DOCKERFILE.read_text())


def test_dockerfile_has_what_a_lab_deployment_needs(instructions):
    names = [i for i, _ in instructions]
    base = dict(instructions)["FROM"]
    assert base.startswith("python:3.1") and base.endswith("-slim"), base
    users = [a for i, a in instructions if i == "USER"]
    assert users and users[-1] not in ("root", "0"), "must run as a non-root user"
    assert names.index("USER") > max(k for k, (i, a) in enumerate(instructions) if i == "RUN"), \
        "the user switch comes after the installs"
    exposed = {p for i, a in instructions if i == "EXPOSE" for p in a.split()}
    assert {"8000", "8080"} <= exposed
    volumes = [a for i, a in instructions if i == "VOLUME"]
    assert any("/data" in v for v in volumes)
    env = env_of(instructions)
    assert env["WINGBOX_DATA_DIR"] == "/data"
    health = dict(instructions)["HEALTHCHECK"]
    assert "/healthz" in health and "CMD" in health
    cmd = exec_form(dict(instructions)["CMD"])
    assert cmd[:2] == ["wingbox", "serve"]
    host = cmd[cmd.index("--host") + 1] if "--host" in cmd else env.get("WINGBOX_HOST")
    assert host == "0.0.0.0", "inside a container the console must bind every interface"
    assert "--no-auth" not in cmd, "a container on a lab network keeps operator auth on"


def test_install_and_start_commands_work_in_a_fresh_venv(instructions, tmp_path):
    work = tmp_path / "image"
    work.mkdir()
    # COPY exactly what the Dockerfile copies, nothing else of the checkout.
    for instr, args in instructions:
        if instr == "COPY":
            *sources, dest = shlex.split(args)
            target = work / dest if not dest.startswith("/") else work / Path(dest).name
            for src in sources:
                s = ROOT / src
                if s.is_dir():
                    shutil.copytree(s, target if dest not in ("./", ".") else work / src,
                                    ignore=shutil.ignore_patterns("__pycache__"))
                else:
                    shutil.copy(s, work / Path(src).name)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    env = os.environ.copy()
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env['PATH']}"
    env.pop("PYTHONPATH", None)
    env.pop("VIRTUAL_ENV", None)
    for instr, args in instructions:
        if instr == "RUN" and "pip install" in args:
            subprocess.run(args, shell=True, cwd=work, env=env, check=True, timeout=900,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    # The installed package must not need the checkout: run from elsewhere.
    image_env = {**env, **env_of(instructions)}
    port, viewer_port = free_port(), free_port()
    data = tmp_path / "data"
    image_env.update(WINGBOX_PORT=str(port), WINGBOX_VIEWER_PORT=str(viewer_port), WINGBOX_DATA_DIR=str(data))
    cmd = exec_form(dict(instructions)["CMD"])
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=image_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=2) as r:
                    assert r.status == 200
                    break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError(f"console did not start: {proc.stdout.read() if proc.poll() is not None else ''}")
                time.sleep(0.5)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
            assert b"<html" in r.read(2000).lower(), "the installed package serves the browser console"
        health = dict(instructions)["HEALTHCHECK"]
        check = exec_form(health[health.index("CMD") + 3:].strip())
        assert subprocess.run(check, env=image_env, timeout=30).returncode == 0
        assert data.is_dir(), "the data directory comes from WINGBOX_DATA_DIR"
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    assert proc.returncode == 0, out
    assert "arm stopped" in out
