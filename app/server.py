"""The FastAPI app factory. Everything with a thread starts and stops in the lifespan.

`create_app(settings)` builds the app; on startup the lifespan makes the simulated lab, the
ControlCycle, the LiveLoop thread and (unless switched off) the viser view, and stores them on
app.state; on shutdown it stops the view, then the loop, which stops the arm first. Nothing
starts at import time. One process, one worker: several workers would mean several arms.
"""

from __future__ import annotations

import gc
from contextlib import AsyncExitStack, asynccontextmanager
from pathlib import Path
from typing import AsyncContextManager, Callable, Sequence

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from sim.lab import SimulatedLab

from .api import audit, control, controller_settings, encoders, motion, path, sequences, state, stream, system
from .api.audit import AuditTrail, AuditWriter
from .api.errors import ERROR_RESPONSES, BodyGuard, error_json, install_error_handlers
from .api.rendering import StateRenderer
from .controller import ControllerSettings
from .cycle import ControlCycle
from .store import DB_NAME as RUNS_DB_NAME
from .live import LiveLoop
from .security import AuditLog, Mastership, OperatorAuth, check_bind_policy
from .settings import ServiceSettings

LabFactory = Callable[[ServiceSettings], SimulatedLab]
Service = Callable[[FastAPI], AsyncContextManager]  # e.g. a sequence runner that needs app.state.loop


def static_dir() -> Path:
    """The browser console's files: app/static when installed, static/ in a checkout."""
    installed = Path(__file__).resolve().parent / "static"
    if (installed / "index.html").exists():
        return installed
    return Path(__file__).resolve().parent.parent / "static"


def simplify_tuples(node) -> None:
    """Fixed-length vectors of one type (joints_deg, limits...) as `items` + min/maxItems.

    Pydantic writes a tuple[float, float, float, float] as `prefixItems`; the same thing as
    `items` with minItems = maxItems = 4 reads more simply and more tools understand it
    (schemathesis's response checks among them). In place, the whole document.
    """
    if isinstance(node, dict):
        prefix = node.get("prefixItems")
        if isinstance(prefix, list) and prefix and "items" not in node and all(p == prefix[0] for p in prefix):
            del node["prefixItems"]
            node["items"] = prefix[0]
            node["minItems"] = node["maxItems"] = len(prefix)
        for value in node.values():
            simplify_tuples(value)
    elif isinstance(node, list):
        for value in node:
            simplify_tuples(value)


def default_lab(settings: ServiceSettings) -> SimulatedLab:
    return SimulatedLab(seed=settings.seed)


def create_app(settings: ServiceSettings | None = None, lab_factory: LabFactory = default_lab,
               static: Path | None = None, routers: Sequence[APIRouter] = (),
               services: Sequence[Service] = ()) -> FastAPI:
    """The console app. `routers` are included after the built-in ones (sequences, runs, ...);
    each of `services` is entered after the loop starts, with the app (app.state.loop is
    set), and exited before the loop stops, in reverse order."""
    settings = settings or ServiceSettings.from_env()
    static = static or static_dir()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        lab = lab_factory(settings)
        cycle = ControlCycle(lab, settings=ControllerSettings(loop_rate_hz=settings.rate_hz))
        loop = LiveLoop(cycle, tracker_interval_s=settings.tracker_interval_s, watchdog_s=settings.watchdog_s)
        # the audit table lives in the runs' SQLite store in the data directory
        app.state.audit = AuditLog(settings.data_dir / RUNS_DB_NAME)
        app.state.audit_writer = AuditWriter(app.state.audit)
        app.state.settings = settings
        app.state.loop = loop
        app.state.renderer = StateRenderer(loop)
        app.state.viewer = None
        loop.start()
        gc.collect()
        gc.freeze()  # startup's objects out of the collector's way: shorter pauses in any thread
        try:
            if settings.viewer:
                from .viewer import ArmViewer

                app.state.viewer = ArmViewer(loop, host=settings.host, port=settings.viewer_port)
                app.state.viewer.start()
            async with AsyncExitStack() as stack:
                for service in (sequences.runs_service, *services):
                    await stack.enter_async_context(service(app))
                yield
        finally:
            if app.state.viewer is not None:
                app.state.viewer.stop()
            loop.stop()  # controlled stop, zero velocity, then the thread ends
            speeds = ", ".join(f"{abs(w) * 57.29577951308232:.3f}" for w in lab.arm.shaft_velocities_rad_s)
            print(f"wingbox: arm stopped (velocity command zero; joint speeds {speeds} deg/s); "
                  f"control loop ended after {loop.ticks_started} ticks", flush=True)
            app.state.audit_writer = None
            app.state.audit.close()

    app = FastAPI(title="Wingbox console", version="0.1.0", lifespan=lifespan,
                  description="Operator console of the four-joint confined-space arm under inverse-Jacobian "
                              "control. Lengths in inches, angles in degrees, joints numbered 1-4. Every "
                              "error answer is an ErrorResponse.")
    app.state.settings = settings
    # refuse to build an app that would let anyone on the network move the arm
    check_bind_policy(settings.host, settings.auth, settings.allow_remote_no_auth)
    app.state.auth = OperatorAuth(settings.token, enabled=settings.auth)
    app.state.mastership = Mastership(timeout_s=settings.control_timeout_s)
    app.state.audit_writer = None
    install_error_handlers(app)
    app.add_middleware(BodyGuard)
    app.add_middleware(AuditTrail)  # outermost: it sees the body guard's refusals too
    for module in (system, state, motion, encoders, controller_settings, path, stream, sequences, control,
                   audit):
        app.include_router(module.router)
    for router in routers:
        app.include_router(router, responses=ERROR_RESPONSES)

    @app.get("/", include_in_schema=False)
    async def console_page():
        index = static / "index.html"
        if not index.exists():
            return error_json(404, f"the browser console is not installed ({index} is missing)")
        return FileResponse(index)

    app.mount("/static", StaticFiles(directory=static, check_dir=False), name="static")

    build_openapi = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            simplify_tuples(build_openapi())  # FastAPI caches the document it built in app.openapi_schema
        return app.openapi_schema

    app.openapi = openapi
    return app
