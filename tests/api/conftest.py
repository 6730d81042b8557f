"""Fixtures: the app under FastAPI's TestClient, and a real `wingbox serve` on free ports."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.server import create_app
from app.settings import ServiceSettings

from .helpers import TEST_TOKEN, auth_headers, start_server, stop_server


@pytest.fixture
def client(tmp_path):
    """The operator's client: auth on, with the known test token on every request."""
    app = create_app(ServiceSettings(viewer=False, data_dir=tmp_path, seed=3, token=TEST_TOKEN))
    with TestClient(app, headers=auth_headers()) as c:
        yield c


@pytest.fixture
def anon(client):
    """A client of the same app that sends no token (an observer, or someone without it)."""
    return TestClient(client.app)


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
