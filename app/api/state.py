"""GET /api/state: the latest snapshot of the control loop, in inches and degrees."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import Response

from .deps import RendererDep
from .errors import ERROR_RESPONSES
from .models import StateOut

router = APIRouter(tags=["state"], responses=ERROR_RESPONSES)


@router.get("/api/state", response_model=StateOut, summary="Latest state of the arm and the control loop")
async def get_state(renderer: RendererDep) -> Response:
    # Returned as bytes, bypassing response-model validation (the model documents it; the
    # tests check the two agree): this route is polled by every client.
    return Response(renderer.render(), media_type="application/json")

