"""Fixtures: the app under FastAPI's TestClient, and a real `wingbox serve` on free ports."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.server import create_app
from app.settings import ServiceSettings

from .helpers import start_server, stop_server


@pytest.fixture
def client(tmp_path):
    app = create_app(ServiceSettings(viewer=False, data_dir=tmp_path, seed=3))
    with TestClient(app) as c:
        yield c


@pytest.fixture
def loop(client):
    return client.app.state.loop


@pytest.fixture(scope="module")
def live_server(tmp_path_factory):
    server = start_server(tmp_path_factory.mktemp("live"))
    try:
        yield server
    finally:
        stop_server(server.proc)
