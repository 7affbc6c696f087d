"""Errors the API answers with, and the exception handlers that render them (never a 500 for bad input).

Every error body is an :class:`~polycheck_server.schema.ErrorResponse`: ``error`` (a code), ``message``,
``detail`` (items with the JSON path ``loc``) and ``request_id``. FastAPI's default validation handler echoes
the offending input back, and JSON cannot encode a NaN input, so a NaN would turn into a 500: the handler
here keeps only ``loc``, ``msg`` and ``type``.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

from . import codec, schema
from .api_error import ApiError
from .logs import current_request_id

log = logging.getLogger("polycheck_server")

#: At most this many problems are listed in one response (a body of 50,000 NaNs gets the first ones).
MAX_ERRORS = 20


def clean_loc(loc: Iterable[Any]) -> list[str | int]:
    """Turn a pydantic location into a JSON path: union tags dropped, every element a str or an int."""
    out: list[str | int] = []
    for part in loc:
        if isinstance(part, str) and part in schema.UNION_TAGS and out:
            previous = out[-1]
            if previous in schema.UNION_FIELDS or (
                isinstance(previous, int) and len(out) >= 2 and out[-2] in schema.UNION_LISTS
            ):
                continue
        out.append(part if isinstance(part, int) and not isinstance(part, bool) else str(part))
    return out


def clean_errors(errors: Sequence[Any]) -> list[dict[str, Any]]:
    """pydantic/FastAPI error dicts reduced to ``loc``, ``msg``, ``type`` (no ``input``, no ``ctx``)."""
    out = []
    for error in errors[:MAX_ERRORS]:
        msg = str(error.get("msg", "invalid"))
        out.append(
            {
                "loc": clean_loc(error.get("loc", ())),
                "msg": msg.removeprefix("Value error, "),
                "type": str(error.get("type", "value_error")),
            }
        )
    return out


def validation_message(detail: Sequence[Mapping[str, Any]], total: int) -> str:
    """One sentence naming the first problem and how many there are."""
    if not detail:
        return "invalid request"
    first = detail[0]
    path = ".".join(str(p) for p in first["loc"])
    more = f" (and {total - 1} more)" if total > 1 else ""
    return f"{path}: {first['msg']}{more}"


def error_response(
    request: Request,
    status: int,
    error: str,
    message: str,
    detail: Sequence[Mapping[str, Any]] = (),
    headers: Mapping[str, str] | None = None,
) -> Response:
    """Render an :class:`ErrorResponse` in the format the client accepts (else JSON)."""
    body = schema.ErrorResponse.model_construct(
        error=error,
        message=message,
        detail=[schema.ErrorItem.model_construct(**item) for item in detail],
        request_id=current_request_id(),
    )
    media = codec.negotiate_quietly(request.headers.get("accept"))
    return Response(
        codec.encode(body, media), status_code=status, media_type=media, headers=dict(headers or {})
    )


async def _api_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, ApiError)
    return error_response(request, exc.status, exc.error, exc.message, exc.detail, exc.headers)


async def _validation_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestValidationError)
    errors = list(exc.errors())
    detail = clean_errors(errors)
    return error_response(request, 422, "validation_error", validation_message(detail, len(errors)), detail)


async def _http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)
    code = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http_error")
    return error_response(request, exc.status_code, code, str(exc.detail), (), exc.headers)


async def _unexpected(request: Request, exc: Exception) -> Response:
    log.error("unhandled error", exc_info=exc)
    return error_response(request, 500, "internal_error", "internal error (logged with this request id)")


def install_handlers(app: FastAPI) -> None:
    """Register the handlers on ``app``."""
    app.add_exception_handler(ApiError, _api_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(Exception, _unexpected)


#: The error statuses every POST route documents in OpenAPI.
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: {"description": "Malformed body: invalid JSON or msgpack, not UTF-8, nested too deeply"},
    401: {"description": "Missing or wrong bearer token (when POLYCHECK_API_TOKEN is set)"},
    406: {"description": "The Accept header names no format the service speaks (JSON, msgpack)"},
    408: {"description": "The body did not arrive within POLYCHECK_REQUEST_TIMEOUT_S"},
    413: {"description": "Body larger than POLYCHECK_MAX_BODY_BYTES, or work over a budget"},
    415: {
        "description": "Content-Type is neither application/json nor application/msgpack, or a "
        "Content-Encoding other than identity"
    },
    422: {"description": "A field is invalid; `detail[].loc` is its JSON path"},
    503: {
        "description": "Too many checks running and waiting (`overloaded`, Retry-After: 1), or the work "
        "took longer than its deadline (`deadline_exceeded`: POLYCHECK_REQUEST_TIMEOUT_S, X-Request-Timeout)"
    },
    500: {"description": "Internal error"},
}
