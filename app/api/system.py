"""Health, service configuration (for the browser console) and loop timing."""

from __future__ import annotations

from fastapi import APIRouter, Request

from .deps import LoopDep, SettingsDep, run_on_loop
from .errors import ERROR_RESPONSES
from .models import ConfigOut, HealthOut, TimingOut
from .rendering import timing_dict

router = APIRouter(tags=["system"], responses=ERROR_RESPONSES)

UNITS = {"length": "inch", "angle": "degree", "time": "second", "joints": "numbered 1-4 as in the thesis"}


@router.get("/healthz", response_model=HealthOut, summary="Liveness: the control loop is running")
async def healthz(loop: LoopDep) -> HealthOut:
    snap = loop.snapshot
    running = loop.running
    return HealthOut(status="ok" if running else "degraded", loop_running=running, tick=snap.tick, mode=snap.mode)


@router.get("/api/config", response_model=ConfigOut, summary="Service configuration: viewer port, rate, seed")
async def get_config(request: Request, settings: SettingsDep, loop: LoopDep) -> ConfigOut:
    from importlib.metadata import PackageNotFoundError, version

    viewer = getattr(request.app.state, "viewer", None)
    port = viewer.port if viewer is not None else None
    host = request.url.hostname or settings.host
    try:
        ver = version("wingbox")
    except PackageNotFoundError:
        ver = "0+checkout"
    return ConfigOut(viewer_port=port, viewer_url=f"http://{host}:{port}/" if port else None,
                     loop_rate_hz=loop.snapshot.settings.loop_rate_hz, seed=settings.seed, version=ver,
                     units=UNITS)


@router.get("/api/timing", response_model=TimingOut, summary="Loop timing since the last reset")
def get_timing(loop: LoopDep) -> TimingOut:
    return TimingOut(**timing_dict(loop.timing()))


@router.post("/api/timing/reset", response_model=TimingOut, summary="Start a new timing window")
async def reset_timing(loop: LoopDep) -> TimingOut:
    await run_on_loop(loop, loop.timing_reset)
    return TimingOut(**timing_dict(loop.timing()))
