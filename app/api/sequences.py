"""Lab test sequences and their runs, and the encoder initialization routine that is one of them.

A thin layer over app.runs.RunManager: it validates, starts, lists, cancels and serves results.
Offline runs go to worker processes (never this interpreter, so they cannot take the GIL from
the control thread); live ones drive the console's arm through a LiveStation on a thread.
"""

from __future__ import annotations

from contextlib import asynccontextmanager
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, FastAPI, Path
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import PlainTextResponse
from pydantic import BaseModel, ConfigDict, Field
from starlette.requests import HTTPConnection

from ..runs import RunManager, UnknownRun
from ..sequences.live_station import LiveStation
from ..sequences.registry import UnknownSequence, describe_all
from ..store import Run, RunStore
from .deps import MotionDep, OperatorDep
from .errors import ERROR_RESPONSES, error_json

router = APIRouter(tags=["sequences"], responses=ERROR_RESPONSES)

# Run ids are the store's hex strings: anything else (path tricks included) is refused unseen.
RunId = Annotated[str, Path(pattern=r"^[A-Za-z0-9_-]{1,64}$", description="Run id, as returned at start")]
SequenceName = Annotated[str, Path(pattern=r"^[a-z0-9_]{1,64}$", description="Sequence name, e.g. baseline")]


class SequenceInfo(BaseModel):
    name: str
    title: str
    thesis_section: str = Field(description="Thesis section the sequence reproduces")
    description: str
    params_schema: dict[str, Any] = Field(description="JSON schema of the parameters, defaults = the thesis's")


class RunRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mode: Literal["live", "offline"] = Field("offline", description="live: on the console's arm, in real "
                                             "time; offline: a fresh simulated lab in a worker process")
    params: dict[str, Any] = Field(default_factory=dict, description="Sequence parameters; see its schema")
    seed: int | None = Field(None, ge=0, le=2**31 - 1, strict=True,
                             description="Seed of the offline simulated lab (default: the console's)")


class RunResult(BaseModel):
    summary: dict[str, Any] = Field(description="Headline numbers (lengths in inches)")
    series: dict[str, list[float | None]] = Field(description="Columns behind the charts; null = no value")
    charts: list[dict[str, Any]] = Field(description="Chart specs naming series columns")


def get_runs(conn: HTTPConnection) -> RunManager:
    return conn.app.state.runs


RunsDep = Annotated[RunManager, Depends(get_runs)]


def _lookup(fn, *args):
    """Call into the manager, mapping unknown names and ids to 404 answers."""
    try:
        return fn(*args)
    except UnknownSequence as exc:
        return error_json(404, str(exc), field="name")
    except UnknownRun as exc:
        return error_json(404, str(exc), field="id")


@router.get("/api/sequences", response_model=list[SequenceInfo], summary="The lab test sequences")
async def list_sequences() -> list[dict]:
    return describe_all()


@router.post("/api/sequences/{name}/runs", status_code=202, response_model=Run,
             summary="Start a run of a sequence, live or offline")
async def start_run(name: SequenceName, body: RunRequest, runs: RunsDep, _operator: OperatorDep) -> Any:
    """Answers 202 with the run object at once; follow it with GET /api/runs/{id}. Bad parameters
    get 422 naming the field; a live run while the arm is jogging, faulted, e-stopped or running
    another live run gets 409."""
    return await run_in_threadpool(_lookup, runs.submit, name, body.mode, body.params, body.seed)


@router.get("/api/runs", response_model=list[Run], summary="Runs, newest first")
async def list_runs(runs: RunsDep) -> list[Run]:
    return await run_in_threadpool(runs.list)


@router.get("/api/runs/{run_id}", response_model=Run, summary="One run: status, progress, step, timings")
async def get_run(run_id: RunId, runs: RunsDep) -> Any:
    return await run_in_threadpool(_lookup, runs.get, run_id)


def _finished(runs: RunManager, run_id: str, fetch, what: str):
    """fetch(run_id) for a finished run; 404 for an unknown id, 409 while it has no `what`."""
    value = _lookup(fetch, run_id)
    if value is None:
        run = runs.get(run_id)
        return error_json(409, f"run {run_id} has no {what}: it is {run.status}"
                               + (f" ({run.error})" if run.error else ""), field="id")
    return value


@router.get("/api/runs/{run_id}/result", response_model=RunResult,
            summary="A finished run's result: summary, series and chart specs")
async def get_result(run_id: RunId, runs: RunsDep) -> Any:
    return await run_in_threadpool(_finished, runs, run_id, runs.result, "result")


@router.get("/api/runs/{run_id}/data.csv", response_model=None,
            responses={200: {"content": {"text/csv": {"schema": {"type": "string"}}},
                             "description": "The result's series, one column each"}},
            summary="A finished run's series as CSV")
async def get_csv(run_id: RunId, runs: RunsDep) -> Any:
    text = await run_in_threadpool(_finished, runs, run_id, runs.csv, "data")
    if not isinstance(text, str):
        return text  # an error answer
    return PlainTextResponse(text, media_type="text/csv", headers={
        "Content-Disposition": f'attachment; filename="{run_id}.csv"'})


@router.delete("/api/runs/{run_id}", response_model=Run, summary="Cancel a queued or running run")
async def cancel_run(run_id: RunId, runs: RunsDep, _operator: OperatorDep) -> Any:
    """A cancelled live run stops the arm (controlled stop). Cancelling a finished run changes nothing."""
    return await run_in_threadpool(_lookup, runs.cancel, run_id)


@router.post("/api/encoders/initialize", status_code=202, response_model=Run, tags=["encoders"],
             summary="Run the thesis's tracker-guided encoder initialization (3.2.3) on the arm")
async def initialize_encoders(runs: RunsDep, _motion: MotionDep) -> Any:
    """Starts the live `encoder_initialization` sequence and answers 202 with its run object:
    SMR on link 1's nest, joint 1 driven until the nest is within 0.001 in of its stored point,
    then joint 2, 3 and 4 on their nests, then all counts zeroed. Follow it with GET /api/runs/{id}."""
    return await run_in_threadpool(runs.submit, "encoder_initialization", "live", {})


def runs_service(app: FastAPI):
    """Lifespan service: the run manager over the data directory's store and the live loop."""

    @asynccontextmanager
    async def service():
        settings = app.state.settings
        store = RunStore.in_data_dir(settings.data_dir)
        manager = RunManager(store, live_station_factory=lambda: LiveStation(app.state.loop),
                             default_seed=settings.seed)
        app.state.runs = manager
        try:
            yield
        finally:
            await run_in_threadpool(manager.shutdown)
            store.close()
    return service()


# The kinematic parameters a calibration run identified are applied through this resource too.
from .kinematics import router as _kinematics_router  # noqa: E402

router.include_router(_kinematics_router)
