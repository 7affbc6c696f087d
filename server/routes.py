"""The HTTP routes: ``POST /v1/check``, ``POST /v1/fit``, ``GET /livez``, ``/readyz``, ``/metrics``.

The POST routes read the raw body (``openapi_extra`` documents it, in both formats), dispatch on
Content-Type, and hand the bytes to a worker thread through admission control; nothing CPU-heavy runs on
the event loop, so the probes stay answerable while checks run.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Request
from starlette.responses import JSONResponse, Response

from . import codec, schema, service
from .admission import Admission
from .errors import ERROR_RESPONSES, ApiError
from .metrics import Metrics
from .settings import Settings

router = APIRouter()


def _ref(name: str) -> dict[str, str]:
    return {"$ref": f"#/components/schemas/{name}"}


def raw_body_openapi(model: type[Any]) -> dict[str, Any]:
    """``openapi_extra`` of a raw-body route that takes ``model`` as JSON or msgpack."""
    schema_ref = _ref(model.__name__)
    return {
        "requestBody": {
            "required": True,
            "content": {codec.JSON: {"schema": schema_ref}, codec.MSGPACK: {"schema": schema_ref}},
        }
    }


def responses_openapi(model: type[Any]) -> dict[int | str, dict[str, Any]]:
    """Document the responses of a POST route: ``model`` on 200 (JSON or msgpack), errors otherwise."""
    out: dict[int | str, dict[str, Any]] = {
        200: {"content": {codec.MSGPACK: {"schema": _ref(model.__name__)}}}
    }
    for status, doc in ERROR_RESPONSES.items():
        content = {media: {"schema": _ref("ErrorResponse")} for media in (codec.JSON, codec.MSGPACK)}
        out[status] = {**doc, "content": content}
    return out


async def _run(request: Request, job: Callable[..., service.Outcome], route: str) -> Response:
    state = request.app.state
    settings: Settings = state.settings
    metrics: Metrics = state.metrics
    admission: Admission = state.admission
    try:
        media_in = codec.request_media_type(request.headers.get("content-type"))
        media_out = codec.negotiate(request.headers.get("accept"))
        body = await codec.read_body(request, settings.max_body_bytes)
        enqueued = time.perf_counter()
        outcome, _ = await admission.run(job, body, media_in, media_out, settings, enqueued)
    except ApiError as exc:
        metrics.rejected.labels(exc.error).inc()
        raise
    for stage in ("queue", "parse", "convert", "check", "respond"):
        if stage in outcome.timing_ms:
            metrics.stage.labels(stage).observe(outcome.timing_ms[stage] / 1e3)
    if "check" in outcome.timing_ms:
        metrics.kernel.labels(route).observe(outcome.timing_ms["check"] / 1e3)
    metrics.plans.inc(outcome.plans)
    request.state.log_fields = {
        "bytes_in": len(body),
        "plans": outcome.plans,
        **{f"{k}_ms": round(v, 3) for k, v in outcome.timing_ms.items() if "_" not in k},
    }
    timing = ", ".join(f"{k};dur={v:.3f}" for k, v in outcome.timing_ms.items() if "_" not in k)
    return Response(outcome.body, media_type=media_out, headers={"Server-Timing": timing})


@router.post(
    "/v1/check",
    response_model=schema.CheckResponse,
    openapi_extra=raw_body_openapi(schema.CheckRequest),
    responses=responses_openapi(schema.CheckResponse),
    summary="Check candidate plans against predictions",
    tags=["check"],
)
async def post_check(request: Request) -> Response:
    """Per-plan verdicts for predictions and candidate plans (JSON or msgpack, see the schemas).

    Times in the response are seconds after ``prediction_time``. Results equal ``polycheck.check`` run
    in-process on the same data, field by field.
    """
    return await _run(request, service.check, "/v1/check")


@router.post(
    "/v1/fit",
    response_model=schema.FitResponse,
    openapi_extra=raw_body_openapi(schema.FitRequest),
    responses=responses_openapi(schema.FitResponse),
    summary="Fit polynomials to waypoint predictions",
    tags=["fit"],
)
async def post_fit(request: Request) -> Response:
    """Polynomial predictions fitted to waypoint predictions, with each mode's max corner error (m)."""
    return await _run(request, service.fit, "/v1/fit")


@router.get("/livez", response_model=schema.Status, tags=["probes"])
async def livez() -> schema.Status:
    """Answer 200 while the process serves HTTP (no work, no auth, no admission)."""
    return schema.Status(status="ok")


@router.get(
    "/readyz",
    response_model=schema.Status,
    tags=["probes"],
    responses={
        503: {"model": schema.Status, "description": "Not ready (kernels compiling, a plug-in not ready)"}
    },
)
async def readyz(request: Request) -> Response:
    """Answer 200 once every check in ``app.state.readiness_checks`` returns True, else 503.

    The kernels' compilation is one of the checks; a 503 names the failing ones.
    """
    failing = []
    for check in list(request.app.state.readiness_checks):
        try:
            ok = bool(check())
        except Exception:
            ok = False
        if not ok:
            failing.append(getattr(check, "__name__", repr(check)))
    status = schema.Status(status="not_ready" if failing else "ready", failing=failing)
    return JSONResponse(status.model_dump(), status_code=503 if failing else 200)


@router.get(
    "/metrics",
    tags=["probes"],
    response_class=Response,
    responses={
        200: {
            "content": {"text/plain": {"schema": {"type": "string"}}},
            "description": "Prometheus text exposition",
        }
    },
)
async def metrics(request: Request) -> Response:
    """Prometheus metrics (every worker's, aggregated, when started with ``--workers`` > 1)."""
    body, content_type = request.app.state.metrics.render()
    return Response(body, media_type=content_type)
