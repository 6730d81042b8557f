"""One error schema for every 4xx and 5xx answer, its handlers, and the body guard.

Every error body is an `ErrorResponse`: `detail` (one sentence for the operator), `field` (the
value at fault, e.g. "target_in[2]", or null) and `errors` (every problem found, each naming
its field). Input values are never echoed back, so a NaN sent in can never come back out as
invalid JSON.

`BodyGuard` is a pure ASGI middleware in front of the routes: it refuses bodies over 1 MB with
413 before anything parses them (by Content-Length, and by counting the bytes of chunked
bodies as they arrive), and refuses JSON containing NaN, Infinity or numbers that overflow to
infinity (Python's json module accepts them) with 422 naming the field.
"""

from __future__ import annotations

import json
import math
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field, ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException

from sim.errors import InvalidInput

from ..cycle import CommandRefused

MAX_BODY_BYTES = 1_000_000


class ErrorItem(BaseModel):
    field: str | None = Field(None, description="The value at fault, e.g. target_in[2]; null if none")
    message: str
    type: str = Field(description="Machine-readable kind, e.g. float_type, missing, non_finite")


class ErrorResponse(BaseModel):
    """The body of every 4xx and 5xx answer."""

    detail: str = Field(description="What went wrong, in one sentence for the operator")
    field: str | None = Field(None, description="The first value at fault, or null")
    errors: list[ErrorItem] = Field(default_factory=list, description="Every problem found")


def _doc(description: str) -> dict[str, Any]:
    return {"model": ErrorResponse, "description": description}


# The documented error answers; every router passes these as `responses=`.
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    401: _doc("Motion and settings commands need 'Authorization: Bearer <token>' (stop and e-stop do not)"),
    404: _doc("No such resource"),
    409: _doc("Refused in the present state (e-stop latched, fault, encoders not zeroed, arm moving), "
              "another client holds control (named), or a live test run drives the arm"),
    413: _doc("Request body over 1 MB"),
    422: _doc("Invalid input: malformed, wrong type, non-finite, out of range or unreachable; names the field"),
    500: _doc("Internal error (the arm is unaffected: the control loop runs on its own thread)"),
    503: _doc("The control loop did not take the command in time; it was not applied"),
}


UNION_TAGS = ("cartesian", "joint")  # the jog body's discriminator values, which pydantic puts in loc


def field_name(loc) -> str | None:
    """('body', 'target_in', 2) -> 'target_in[2]'; ('query', 'hz') -> 'hz'."""
    parts = [p for p in loc if p not in ("body", "query", "path", "header")]
    if len(parts) > 1 and parts[0] in UNION_TAGS:
        parts = parts[1:]
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += f".{p}" if out else str(p)
    return out or None


def error_body(detail: str, field: str | None = None, errors: list[ErrorItem] | None = None) -> dict:
    if errors is None:
        errors = [ErrorItem(field=field, message=detail, type="error")]
    return ErrorResponse(detail=detail, field=field, errors=errors).model_dump()


def error_json(status: int, detail: str, field: str | None = None, errors: list[ErrorItem] | None = None,
               headers: dict | None = None) -> JSONResponse:
    return JSONResponse(error_body(detail, field, errors), status_code=status, headers=headers)


def items_from_pydantic(errors) -> list[ErrorItem]:
    items = []
    for err in errors:
        msg = err.get("msg", "invalid")
        ctx_error = (err.get("ctx") or {}).get("error")
        if isinstance(ctx_error, InvalidInput):  # raised inside a validator: keep its own field
            items.append(ErrorItem(field=ctx_error.field, message=str(ctx_error), type="invalid_input"))
            continue
        kind = err.get("type", "invalid")
        if kind == "json_invalid":  # loc holds the character position, not a field
            position = [p for p in err.get("loc", ()) if isinstance(p, int)]
            where = f" at character {position[0]}" if position else ""
            items.append(ErrorItem(field=None, message=f"the body is not valid JSON{where}", type=kind))
            continue
        field = field_name(err.get("loc", ()))
        if kind == "union_tag_invalid" or kind == "union_tag_not_found":
            field = str((err.get("ctx") or {}).get("discriminator", "mode")).strip("'")
        items.append(ErrorItem(field=field, message=msg, type=kind))
    return items


def validation_error_json(errors) -> JSONResponse:
    items = items_from_pydantic(errors)
    first = items[0] if items else ErrorItem(message="invalid input", type="invalid")
    detail = f"{first.field}: {first.message}" if first.field else first.message
    if len(items) > 1:
        detail += f" (and {len(items) - 1} more)"
    return error_json(422, detail, first.field, items)


async def _request_validation(_request: Request, exc: RequestValidationError) -> JSONResponse:
    return validation_error_json(exc.errors())


async def _pydantic_validation(_request: Request, exc: ValidationError) -> JSONResponse:
    return validation_error_json(exc.errors(include_input=False))


async def _invalid_input(_request: Request, exc: InvalidInput) -> JSONResponse:
    status = 409 if isinstance(exc, CommandRefused) else 422
    kind = "refused" if status == 409 else "invalid_input"
    return error_json(status, str(exc), exc.field, [ErrorItem(field=exc.field, message=str(exc), type=kind)])


async def _http_exception(_request: Request, exc: StarletteHTTPException) -> JSONResponse:
    if exc.status_code == 400:  # FastAPI's "error parsing the body": bytes that are not JSON text
        return error_json(422, "body: could not be parsed as JSON (is it UTF-8 text?)", "body",
                          [ErrorItem(field="body", message="could not be parsed as JSON", type="json_invalid")])
    detail = exc.detail if isinstance(exc.detail, str) else "error"
    return error_json(exc.status_code, detail, None, headers=getattr(exc, "headers", None))


async def _unexpected(_request: Request, exc: Exception) -> JSONResponse:
    return error_json(500, f"internal error: {type(exc).__name__}; the control loop is unaffected")


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, _request_validation)
    app.add_exception_handler(ValidationError, _pydantic_validation)
    app.add_exception_handler(InvalidInput, _invalid_input)
    app.add_exception_handler(StarletteHTTPException, _http_exception)
    app.add_exception_handler(Exception, _unexpected)


# -- the body guard -----------------------------------------------------------------------------
class _NonFinite:
    __slots__ = ("text",)

    def __init__(self, text: str):
        self.text = text


def _parse_float(text: str):
    value = float(text)
    return value if math.isfinite(value) else _NonFinite(text)


def find_non_finite(body: bytes) -> str | None:
    """The field path of the first NaN/Infinity (or overflowing number) in a JSON body, else None.

    Returns None for bodies that are not JSON at all: the route's own validation reports those.
    """
    try:
        doc = json.loads(body, parse_constant=_NonFinite, parse_float=_parse_float)
    except (ValueError, RecursionError):
        return None
    stack: list[tuple[Any, str]] = [(doc, "")]
    while stack:
        value, path = stack.pop()
        if isinstance(value, _NonFinite):
            return path or "body"
        if isinstance(value, dict):
            stack.extend((v, f"{path}.{k}" if path else str(k)) for k, v in reversed(value.items()))
        elif isinstance(value, list):
            stack.extend((v, f"{path}[{i}]") for i, v in reversed(list(enumerate(value))))
    return None


class BodyGuard:
    """ASGI middleware: 413 for bodies over `max_bytes`, 422 for non-finite numbers in JSON."""

    def __init__(self, app, max_bytes: int = MAX_BODY_BYTES):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] not in ("POST", "PUT", "PATCH", "DELETE"):
            await self.app(scope, receive, send)
            return
        too_large = error_body(f"request body is over {self.max_bytes} bytes", "body")
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = 0
                if declared > self.max_bytes:
                    await _send_json(send, 413, too_large)
                    return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await _send_json(send, 413, too_large)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        if body:
            path = find_non_finite(body)
            if path is not None:
                detail = f"{path}: must be a finite number"
                await _send_json(send, 422, error_body(detail, path, [
                    ErrorItem(field=path, message="must be a finite number", type="non_finite")]))
                return
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


async def _send_json(send, status: int, body: dict) -> None:
    data = json.dumps(body).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(data)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": data})
