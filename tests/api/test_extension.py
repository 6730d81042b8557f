"""create_app(routers=..., services=...): how sequences and runs plug into the console."""

from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import APIRouter
from fastapi.testclient import TestClient

from app.api.deps import LoopDep, run_on_loop
from app.server import create_app
from app.settings import ServiceSettings


def test_extra_routers_and_services_share_the_loop(tmp_path):
    events = []
    router = APIRouter(prefix="/api/extra")

    @router.get("")
    async def extra(loop: LoopDep) -> dict:
        return {"mode": await run_on_loop(loop, lambda c: c.mode)}

    @asynccontextmanager
    async def service(app):
        events.append(("enter", app.state.loop.running))
        yield
        events.append(("exit", app.state.loop.running))

    app = create_app(ServiceSettings(viewer=False, data_dir=tmp_path), routers=[router], services=[service])
    with TestClient(app) as client:
        assert client.get("/api/extra").json() == {"mode": "idle"}
        doc = client.get("/openapi.json").json()
        assert doc["paths"]["/api/extra"]["get"]["responses"]["422"]["content"]["application/json"][
            "schema"]["$ref"].endswith("/ErrorResponse")
    assert events == [("enter", True), ("exit", True)]  # inside the loop's lifetime
