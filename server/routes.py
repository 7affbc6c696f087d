"""The HTTP routes: ``POST /v1/check``, ``POST /v1/fit``, ``GET /livez``, ``/readyz``, ``/metrics``.

The POST routes read the raw body (``openapi_extra`` documents it, in both formats), dispatch on
Content-Type, and hand the bytes to a worker thread through admission control; nothing CPU-heavy runs on
the event loop, so the probes stay answerable while checks run.

Every POST request has a :class:`polycheck.deadline.Deadline` (``POLYCHECK_REQUEST_TIMEOUT_S``, or less
with ``X-Request-Timeout``) from its arrival: an unread body past it is a 408, work past it stops and is a
503 ``deadline_exceeded``. While the work runs, a task waits for the client's ``http.disconnect``; if it
comes first the deadline is cancelled (the worker thread stops within one plan group and frees its slot)
and the request is logged as a disconnect (status 499), never as an error.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Request
from starlette.requests import ClientDisconnect
from starlette.responses import JSONResponse, Response

from polycheck.deadline import Deadline

from . import codec, schema, service
from .admission import Admission
from .api_error import ApiError
from .errors import ERROR_RESPONSES
from .examples import EXAMPLES
from .metrics import Metrics
from .settings import Settings

router = APIRouter()


def _ref(name: str) -> dict[str, str]:
    return {"$ref": f"#/components/schemas/{name}"}


#: Models of raw request bodies (the routes never take them as parameters, so FastAPI does not put them
#: in the OpenAPI components: the app adds these, plug-ins' included).
REQUEST_MODELS: list[type[Any]] = []


def raw_body_openapi(
    model: type[Any], arrays: type[Any] | None = None, example: str | None = None
) -> dict[str, Any]:
    """``openapi_extra`` of a raw-body route that takes ``model`` as JSON or msgpack, and ``arrays`` (the
    array-native body, :mod:`polycheck_server.arrays`) when given, with the JSON example of
    :data:`polycheck_server.examples.EXAMPLES` for the route ``example``; the models are added to the
    document's components."""
    content: dict[str, Any] = {}
    for media, body in ((codec.JSON, model), (codec.MSGPACK, model), (codec.ARRAYS, arrays)):
        if body is None:
            continue
        if body not in REQUEST_MODELS:
            REQUEST_MODELS.append(body)
        content[media] = {"schema": _ref(body.__name__)}
    if example is not None:
        summary, value = EXAMPLES[example]
        content[codec.JSON]["examples"] = {"example": {"summary": summary, "value": value}}
    return {"requestBody": {"required": True, "content": content}}


def responses_openapi(model: type[Any]) -> dict[int | str, dict[str, Any]]:
    """Document the responses of a POST route: ``model`` on 200 (JSON or msgpack), errors otherwise."""
    out: dict[int | str, dict[str, Any]] = {
        200: {"content": {codec.MSGPACK: {"schema": _ref(model.__name__)}}}
    }
    for status, doc in ERROR_RESPONSES.items():
        content = {media: {"schema": _ref("ErrorResponse")} for media in (codec.JSON, codec.MSGPACK)}
        out[status] = {**doc, "content": content}
    return out


#: Header with which a client asks for a shorter deadline than POLYCHECK_REQUEST_TIMEOUT_S (seconds).
TIMEOUT_HEADER = "x-request-timeout"
#: Status logged for a request whose client went away before the answer (nginx's convention).
CLIENT_CLOSED = 499


def request_timeout(request: Request, settings: Settings) -> float:
    """Seconds this request may take: ``X-Request-Timeout`` capped by ``POLYCHECK_REQUEST_TIMEOUT_S``.

    Raises:
        ApiError: 422 at ``["header", "x-request-timeout"]`` unless the header is a number > 0.
    """
    cap = settings.request_timeout_s
    raw = request.headers.get(TIMEOUT_HEADER)
    if raw is None:
        return cap
    try:
        asked = float(raw)
    except ValueError:
        asked = math.nan
    if not (math.isfinite(asked) and asked > 0):
        message = f"X-Request-Timeout = {raw[:40]!r}: expected seconds > 0 (at most {cap:g} are used)"
        raise ApiError(
            422,
            "validation_error",
            message,
            [{"loc": ["header", TIMEOUT_HEADER], "msg": message, "type": "value_error"}],
        )
    return min(asked, cap)


def _check_encoding(request: Request) -> None:
    encoding = request.headers.get("content-encoding", "identity").strip().lower()
    if encoding not in ("", "identity"):
        message = f"Content-Encoding {encoding[:40]!r} is not supported: send the body unencoded (identity)"
        raise ApiError(
            415,
            "unsupported_media_type",
            message,
            [{"loc": ["header", "content-encoding"], "msg": message, "type": "unsupported_media_type"}],
        )


async def _disconnected(request: Request) -> None:
    """Return when the client has gone (the body is already read: the next ASGI message is the
    disconnect, or uvicorn's note that the response is complete)."""
    while True:
        message = await request.receive()
        if message["type"] == "http.disconnect":
            return


async def run_job(request: Request, job: Callable[..., Any], *args: object, route: str) -> Any:
    """Read the body and run ``job(body, media_in, media_out, *args, enqueued, deadline)`` under the
    request's deadline, cancelled if the client disconnects: the job's result.

    Raises:
        ApiError: 408 (body not read in time), 415, 413, 406, 503 (overloaded, or the deadline passed),
            499 (client gone: logged, never sent), or whatever the job raised.
    """
    state = request.app.state
    settings: Settings = state.settings
    metrics: Metrics = state.metrics
    admission: Admission = state.admission
    try:
        timeout = request_timeout(request, settings)
        deadline = Deadline(timeout, timer=False)
        loop = asyncio.get_running_loop()
        expiry = loop.call_later(timeout, deadline.expire)
        try:
            _check_encoding(request)
            media_in = codec.request_media_type(request.headers.get("content-type"))
            media_out = codec.negotiate(request.headers.get("accept"))
            try:
                body = await asyncio.wait_for(codec.read_body(request, settings.max_body_bytes), timeout)
            except ClientDisconnect:
                metrics.disconnects.labels(route).inc()
                raise ApiError(CLIENT_CLOSED, "client_disconnected", "the client disconnected") from None
            except TimeoutError:
                message = f"the body was not received within {timeout:g} s (POLYCHECK_REQUEST_TIMEOUT_S)"
                raise ApiError(
                    408, "body_timeout", message, [{"loc": ["body"], "msg": message, "type": "body_timeout"}]
                ) from None
            request.state.bytes_in = len(body)
            enqueued = time.perf_counter()
            work = asyncio.ensure_future(
                admission.run(job, body, media_in, media_out, *args, enqueued, deadline)
            )
            gone = asyncio.ensure_future(_disconnected(request))
            try:
                await asyncio.wait({work, gone}, return_when=asyncio.FIRST_COMPLETED)
            finally:
                gone.cancel()
            if not work.done():
                deadline.cancel("the client disconnected")
                work.cancel()  # a job still queued never starts; a running one stops at the flag
                metrics.disconnects.labels(route).inc()
                raise ApiError(CLIENT_CLOSED, "client_disconnected", "the client disconnected")
            result, _ = work.result()
        finally:
            expiry.cancel()
    except ApiError as exc:
        if exc.error == "deadline_exceeded":
            metrics.deadline_stops.labels(route).inc()
        if exc.status != CLIENT_CLOSED:
            metrics.rejected.labels(exc.error).inc()
        raise
    return result


async def _run(request: Request, job: Callable[..., service.Outcome], route: str) -> Response:
    metrics: Metrics = request.app.state.metrics
    settings: Settings = request.app.state.settings
    outcome: service.Outcome = await run_job(request, job, settings, route=route)
    media_out = codec.negotiate(request.headers.get("accept"))
    body_size = getattr(request.state, "bytes_in", 0)
    for stage in ("queue", "parse", "convert", "check", "respond"):
        if stage in outcome.timing_ms:
            metrics.stage.labels(stage).observe(outcome.timing_ms[stage] / 1e3)
    if "check" in outcome.timing_ms:
        metrics.kernel.labels(route).observe(outcome.timing_ms["check"] / 1e3)
    metrics.plans.inc(outcome.plans)
    request.state.log_fields = {
        "bytes_in": body_size,
        "plans": outcome.plans,
        **{f"{k}_ms": round(v, 3) for k, v in outcome.timing_ms.items() if "_" not in k},
    }
    timing = ", ".join(f"{k};dur={v:.3f}" for k, v in outcome.timing_ms.items() if "_" not in k)
    return Response(outcome.body, media_type=media_out, headers={"Server-Timing": timing})


@router.post(
    "/v1/check",
    response_model=schema.CheckResponse,
    openapi_extra=raw_body_openapi(schema.CheckRequest, schema.ArraysCheckRequest, "/v1/check"),
    responses=responses_openapi(schema.CheckResponse),
    summary="Check candidate plans against predictions",
    tags=["check"],
)
async def post_check(request: Request) -> Response:
    """Per-plan verdicts for predictions and candidate plans (JSON or msgpack, see the schemas; or the
    array-native ``application/vnd.polycheck.arrays+msgpack`` body, whose numeric blocks are
    ``{"dtype": "<f8", "shape": [...], "data": <bin>}`` maps of little-endian float64).

    Times in the response are seconds after ``prediction_time``. Results equal ``polycheck.check`` run
    in-process on the same data, field by field.
    """
    return await _run(request, service.check, "/v1/check")


@router.post(
    "/v1/check/autoware",
    response_model=schema.CheckResponse,
    openapi_extra=raw_body_openapi(schema.AutowareCheckRequest, example="/v1/check/autoware"),
    responses=responses_openapi(schema.CheckResponse),
    summary="Check Autoware trajectories against Autoware predicted objects",
    tags=["check"],
)
async def post_check_autoware(request: Request) -> Response:
    """``autoware_perception_msgs/PredictedObjects`` and ``autoware_planning_msgs/Trajectory`` messages as
    ``ros2 topic echo`` / a rosbridge gives them (JSON or msgpack), checked as ``/v1/check`` does; a field
    the conversion refuses is a 422 whose ``loc`` is its path in the message."""
    return await _run(request, service.check_autoware, "/v1/check/autoware")


@router.post(
    "/v1/check/apollo",
    response_model=schema.CheckResponse,
    openapi_extra=raw_body_openapi(schema.ApolloCheckRequest, example="/v1/check/apollo"),
    responses=responses_openapi(schema.CheckResponse),
    summary="Check Apollo ADC trajectories against Apollo prediction obstacles",
    tags=["check"],
)
async def post_check_apollo(request: Request) -> Response:
    """``apollo.prediction.PredictionObstacles`` and ``apollo.planning.ADCTrajectory`` messages in
    protobuf's JSON mapping (JSON or msgpack), checked as ``/v1/check`` does; a field the conversion
    refuses is a 422 whose ``loc`` is its path in the message (proto field names)."""
    return await _run(request, service.check_apollo, "/v1/check/apollo")


@router.post(
    "/v1/check/nuplan",
    response_model=schema.CheckResponse,
    openapi_extra=raw_body_openapi(schema.NuplanCheckRequest, example="/v1/check/nuplan"),
    responses=responses_openapi(schema.CheckResponse),
    summary="Check plans against nuPlan agents' predictions",
    tags=["check"],
)
async def post_check_nuplan(request: Request) -> Response:
    """NuPlan ``Agent`` s with their ``PredictedTrajectory`` s (nuplan-devkit's field names, as JSON or
    msgpack) and ``/v1/check`` plans, checked as ``/v1/check`` does."""
    return await _run(request, service.check_nuplan, "/v1/check/nuplan")


@router.post(
    "/v1/check/commonroad",
    response_model=schema.CheckResponse,
    openapi_extra=raw_body_openapi(schema.CommonRoadCheckRequest, example="/v1/check/commonroad"),
    responses=responses_openapi(schema.CheckResponse),
    summary="Check plans against a CommonRoad scenario's predictions",
    tags=["check"],
)
async def post_check_commonroad(request: Request) -> Response:
    """A CommonRoad scenario's XML text (its trajectory and set-based predictions) and ``/v1/check``
    plans, checked as ``/v1/check`` does."""
    return await _run(request, service.check_commonroad, "/v1/check/commonroad")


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
