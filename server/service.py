"""The work behind each POST route, run on a worker thread: decode, validate, convert, check, encode.

The only module that calls into ``polycheck.check`` (the HTTP layer never touches numba).

Threads: every check runs with ``threads=POLYCHECK_KERNEL_THREADS`` (default 1, i.e. the serial ``nogil``
kernels: concurrent requests run truly in parallel, one per core, and numba's parallel kernels stay
idle). With more kernel threads the admission limit shrinks to match (``settings``), so requests ×
threads never exceeds the cores. ``check`` calls ``numba.set_num_threads`` even for one thread, which
starts numba's OpenMP layer: nothing here ever forks after that (uvicorn's workers are spawned).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from polycheck.deadline import Deadline
from polycheck.errors import DeadlineExceeded, Stopped

from . import arrays, codec, convert, cost, formats, schema
from .api_error import ApiError
from .settings import Settings

log = logging.getLogger("polycheck_server.service")


@dataclass
class Outcome:
    """A finished job: the encoded body and what the metrics and the log record."""

    body: bytes
    timing_ms: dict[str, float] = field(default_factory=dict)
    plans: int = 0


def _input_error(exc: convert.InputError) -> Exception:
    from fastapi.exceptions import RequestValidationError

    return RequestValidationError([{"loc": ("body", *exc.loc), "msg": exc.msg, "type": exc.kind}])


def _kernel_error(exc: Exception, keys: convert.ResponseKeys) -> Exception:
    """Locate a ValueError/TypeError from ``check`` itself by the field it carries
    (:class:`polycheck.errors.ArgumentError` / ``ArgumentTypeError``): an actor mode maps to the request's
    actor (the library keeps the request's actor order: index a is ``actors[a]``, the horizon carrier
    after them), a plan to its index, an option to ``options.<name>``; no message is parsed."""
    from polycheck.errors import ArgumentError, ArgumentTypeError

    message = str(exc)
    loc: tuple[str | int, ...] = ()
    if isinstance(exc, (ArgumentError, ArgumentTypeError)):
        if exc.field == "pred" and len(exc.index) == 2 and exc.index[0] < len(keys.modes_per_actor):
            a, m = exc.index
            loc = keys.mode_loc(a, m)
        elif exc.field == "plans":
            loc = exc.path  # the library's plan p is the request's plans[p]
        elif exc.field in schema.CheckOptions.model_fields:
            loc = ("options", exc.field)
    return _input_error(convert.InputError(loc, message))


def stopped_error(exc: Stopped, settings: Settings) -> ApiError:
    """The answer to work a deadline stopped: 503 ``deadline_exceeded`` (or 499 when the client went)."""
    if not isinstance(exc, DeadlineExceeded):
        return ApiError(499, "client_disconnected", str(exc))
    message = (
        f"{exc}: the request took longer than its deadline (POLYCHECK_REQUEST_TIMEOUT_S = "
        f"{settings.request_timeout_s:g} s, or X-Request-Timeout); send fewer plans, actors or modes, "
        "or a shorter horizon"
    )
    return ApiError(
        503, "deadline_exceeded", message, [{"loc": ["body"], "msg": message, "type": "deadline_exceeded"}]
    )


def check(
    body: bytes, media_in: str, media_out: str, settings: Settings, enqueued: float, deadline: Deadline
) -> Outcome:
    """Answer ``POST /v1/check``: raw bytes in, encoded bytes out.

    Raises ApiError / RequestValidationError. ``enqueued`` is the ``time.perf_counter()`` at which the
    job was handed to admission control; ``deadline`` stops the work (503) or cancels it (client gone).
    """
    try:
        return _check(body, media_in, media_out, settings, enqueued, deadline)
    except Stopped as exc:
        raise stopped_error(exc, settings) from exc


def _check(
    body: bytes, media_in: str, media_out: str, settings: Settings, enqueued: float, deadline: Deadline
) -> Outcome:
    deadline.check("waiting for a slot")
    t0 = time.perf_counter()
    request: schema.CheckRequest | schema.ArraysCheckRequest
    if media_in == codec.ARRAYS:
        request = codec.decode(schema.ArraysCheckRequest, body, media_in)
        t1 = time.perf_counter()
        cost.over_budget(arrays.cost_terms(request, settings))
        deadline.check("validating the request")
        try:
            inputs, keys = arrays.check_inputs(request)
        except convert.InputError as exc:
            raise _input_error(exc) from exc
    else:
        request = codec.decode(
            schema.CheckRequest,
            body,
            media_in,
            lambda raw: cost.over_budget(cost.raw_check_terms(raw, settings)),
            cost.PRECHECK_BYTES,
        )
        t1 = time.perf_counter()
        cost.over_budget(cost.check_terms(request, settings))
        deadline.check("validating the request")
        try:
            inputs = convert.check_inputs(request, deadline)
        except convert.InputError as exc:
            raise _input_error(exc) from exc
        keys = convert.ResponseKeys.of(request)
    return _answer(inputs, keys, media_out, settings, enqueued, deadline, t0, t1)


def check_autoware(
    body: bytes, media_in: str, media_out: str, settings: Settings, enqueued: float, deadline: Deadline
) -> Outcome:
    """Answer ``POST /v1/check/autoware`` (:mod:`polycheck_server.formats`), as :func:`check` does."""
    return _check_format(
        "autoware",
        schema.AutowareCheckRequest,
        formats.autoware_inputs,
        body,
        media_in,
        media_out,
        settings,
        enqueued,
        deadline,
    )


def check_apollo(
    body: bytes, media_in: str, media_out: str, settings: Settings, enqueued: float, deadline: Deadline
) -> Outcome:
    """Answer ``POST /v1/check/apollo`` (:mod:`polycheck_server.formats`), as :func:`check` does."""
    return _check_format(
        "apollo",
        schema.ApolloCheckRequest,
        formats.apollo_inputs,
        body,
        media_in,
        media_out,
        settings,
        enqueued,
        deadline,
    )


def check_nuplan(
    body: bytes, media_in: str, media_out: str, settings: Settings, enqueued: float, deadline: Deadline
) -> Outcome:
    """Answer ``POST /v1/check/nuplan`` (:mod:`polycheck_server.formats`), as :func:`check` does."""
    return _check_format(
        "nuplan",
        schema.NuplanCheckRequest,
        formats.nuplan_inputs,
        body,
        media_in,
        media_out,
        settings,
        enqueued,
        deadline,
    )


def check_commonroad(
    body: bytes, media_in: str, media_out: str, settings: Settings, enqueued: float, deadline: Deadline
) -> Outcome:
    """Answer ``POST /v1/check/commonroad`` (:mod:`polycheck_server.formats`), as :func:`check` does."""
    return _check_format(
        "commonroad",
        schema.CommonRoadCheckRequest,
        formats.commonroad_inputs,
        body,
        media_in,
        media_out,
        settings,
        enqueued,
        deadline,
    )


def _check_format(
    name: str,
    model: type[Any],
    to_inputs: Callable[[Any, Settings], tuple[convert.CheckInputs, convert.ResponseKeys]],
    body: bytes,
    media_in: str,
    media_out: str,
    settings: Settings,
    enqueued: float,
    deadline: Deadline,
) -> Outcome:
    try:
        deadline.check("waiting for a slot")
        if media_in == codec.ARRAYS:
            message = (
                f"POST /v1/check/{name} takes application/json or application/msgpack, not {codec.ARRAYS}"
            )
            detail = [{"loc": ["header", "content-type"], "msg": message, "type": "unsupported_media_type"}]
            raise ApiError(415, "unsupported_media_type", message, detail)
        t0 = time.perf_counter()
        request = codec.decode(model, body, media_in)
        t1 = time.perf_counter()
        deadline.check("validating the request")
        try:
            inputs, keys = to_inputs(request, settings)
        except convert.InputError as exc:
            raise _input_error(exc) from exc
        return _answer(inputs, keys, media_out, settings, enqueued, deadline, t0, t1)
    except Stopped as exc:
        raise stopped_error(exc, settings) from exc


def _answer(
    inputs: convert.CheckInputs,
    keys: convert.ResponseKeys,
    media_out: str,
    settings: Settings,
    enqueued: float,
    deadline: Deadline,
    t0: float,
    t1: float,
) -> Outcome:
    """Check the converted request and encode the answer (every body format ends here)."""
    from polycheck.checking import check as polycheck_check

    n_plans = len(keys.plan_ids)
    t2 = time.perf_counter()
    try:
        result = polycheck_check(
            inputs.predictions,
            inputs.plans,
            static=inputs.static,
            threads=settings.kernel_threads,
            deadline=deadline,
            **inputs.options,
        )
    except (ValueError, TypeError) as exc:
        raise _kernel_error(exc, keys) from exc
    t3 = time.perf_counter()
    timing = {
        "queue": 1e3 * (t0 - enqueued),
        "parse": 1e3 * (t1 - t0),
        "convert": 1e3 * (t2 - t1),
        "check": 1e3 * (t3 - t2),
    }
    timing.update({f"check_{k}": float(v) for k, v in result.timing_ms.items() if k != "total"})
    response = convert.check_response(keys, inputs, result, timing)
    t4 = time.perf_counter()
    timing["respond"] = 1e3 * (t4 - t3)
    timing["total"] = 1e3 * (t4 - enqueued)
    return Outcome(codec.encode_data(response, media_out), timing, n_plans)


def fit(
    body: bytes, media_in: str, media_out: str, settings: Settings, enqueued: float, deadline: Deadline
) -> Outcome:
    """Answer ``POST /v1/fit``: raw bytes in, encoded bytes out (``deadline`` as for :func:`check`)."""
    try:
        return _fit(body, media_in, media_out, settings, enqueued, deadline)
    except Stopped as exc:
        raise stopped_error(exc, settings) from exc


def _fit(
    body: bytes, media_in: str, media_out: str, settings: Settings, enqueued: float, deadline: Deadline
) -> Outcome:
    if media_in == codec.ARRAYS:
        raise ApiError(
            415,
            "unsupported_media_type",
            f"POST /v1/fit takes application/json or application/msgpack, not {codec.ARRAYS}",
            [
                {
                    "loc": ["header", "content-type"],
                    "msg": "not taken by /v1/fit",
                    "type": "unsupported_media_type",
                }
            ],
        )
    deadline.check("waiting for a slot")
    t0 = time.perf_counter()
    request = codec.decode(schema.FitRequest, body, media_in, lambda raw: _fit_precheck(raw, settings))
    t1 = time.perf_counter()
    timing = {"queue": 1e3 * (t0 - enqueued), "parse": 1e3 * (t1 - t0)}
    try:
        response = convert.fit_response(request, settings.max_fit_work, {}, deadline)
    except convert.InputError as exc:
        if exc.kind == "fit_budget":
            raise ApiError(
                413,
                "fit_budget_exceeded",
                exc.msg,
                [{"loc": ["body", *exc.loc], "msg": exc.msg, "type": exc.kind}],
            ) from exc
        raise _input_error(exc) from exc
    t2 = time.perf_counter()
    timing["fit"] = 1e3 * (t2 - t1)
    timing["total"] = 1e3 * (t2 - enqueued)
    response.timing_ms = timing
    return Outcome(codec.encode(response, media_out), timing, 0)


def _fit_precheck(raw: object, settings: Settings) -> None:
    waypoints = cost.raw_fit_work(raw)
    cost.over_budget(
        [
            cost.Term(
                "fit_work",
                waypoints,
                settings.max_fit_work,
                "POLYCHECK_MAX_FIT_WORK",
                ("actors",),
                "waypoints × candidate degrees",
            )
        ]
    )


def warm_up(threads: int) -> None:
    """Compile (or load from numba's cache) every kernel a request can reach, on a tiny scene.

    Continuous with clearance, polynomial and waypoint actors, both plan kinds, a static polygon, then
    the discrete, probability and confidence paths, and the JSON duplicate-key scanner.
    """
    import shapely

    from polycheck.checking import check as polycheck_check
    from polycheck.plans import EgoPlans
    from polycheck.predictions import Actor, PolyMode, Predictions, WaypointMode
    from polycheck.shapes import Box, Circle
    from polycheck.static import StaticObstacles

    times = np.arange(0.0, 2.01, 0.5)
    poses = np.stack([times * 5.0, np.zeros_like(times), np.zeros_like(times)], axis=-1)
    actors = [
        Actor(
            "poly",
            Box(4.5, 2.0),
            [
                PolyMode(
                    np.array([[20.0, -5.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]),
                    1.0,
                    np.array([[-1.0, 0.5], [-1.0, 0.5]]),
                )
            ],
        ),
        Actor(
            "wp", Circle(0.4), [WaypointMode(times, poses[::-1].copy(), 1.0, np.full((times.size, 2), 0.3))]
        ),
    ]
    pred = Predictions.from_actors(actors, horizon=2.0)
    plans = EgoPlans.concat(
        EgoPlans.from_waypoints(times, poses[None], np.array([4.8, 1.9]), 1.3),
        EgoPlans.from_polynomials(
            np.array([[[0.0, 8.0], [0.0, 1.0], [0.0, 0.0], [1.0, 0.0]]]), 2.0, np.array([4.8, 1.9]), 1.3
        ),
    )
    static = StaticObstacles([shapely.Polygon([(30, -1), (32, -1), (32, 1), (30, 1)])], ["kerb"])
    variants: list[tuple[str, dict[str, object]]] = [
        ("continuous", {"detail": True}),
        ("continuous-no-clearance", {"clearance": False, "pairs": False}),
        ("confidence", {"confidence": 0.9}),
        ("discrete", {"times": np.linspace(0.0, 2.0, 5), "detail": True}),
        ("probability", {"probability": True, "detail": True}),
        ("discrete-probability", {"times": np.linspace(0.0, 2.0, 5), "probability": True}),
    ]
    for name, kwargs in variants:
        started = time.perf_counter()
        polycheck_check(pred, plans, static=static, threads=threads, **kwargs)  # type: ignore[arg-type]
        log.info("warm-up", extra={"variant": name, "ms": round(1e3 * (time.perf_counter() - started), 1)})
    from .duplicates import duplicate_json_key

    started = time.perf_counter()
    duplicate_json_key(b'{"a": 1, "b": {"c": [1, "x\\u0041"]}}')  # the JSON duplicate-key scanner
    log.info(
        "warm-up", extra={"variant": "json-scanner", "ms": round(1e3 * (time.perf_counter() - started), 1)}
    )
