"""A Python client of the polycheck service: ``Client(url).check(pred, plans) -> CheckResult``.

The same call as in-process :func:`polycheck.check`, answered by a running ``polycheck serve``. One
connection pool per client (``httpx``), a timeout per request, bounded retries of a 503 that carries
``Retry-After`` (the service is ``overloaded``: it says when to come back; a 503 ``deadline_exceeded``
has no ``Retry-After`` and is not retried: the same request would stop again), and every error answer
raised as a :class:`ServiceError` that carries the service's ``detail[].loc``.

Formats: ``"binary"`` (default) sends the array-native body (``application/vnd.polycheck.arrays+msgpack``,
:func:`polycheck.wire.arrays_check_request`) and, for what that body cannot say (mixed mode kinds, modes
with and without scales, per-mode horizons), the msgpack body of :func:`polycheck.wire.check_request`
(``last_format`` tells which went); ``"msgpack"`` and ``"json"`` always send that body. Answers are asked
for in msgpack. :class:`AsyncClient` is the same over ``httpx.AsyncClient``.

Needs ``httpx`` and ``msgpack`` (``pip install 'polycheck[client]'``).
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

try:
    import httpx
    import msgpack
except ImportError as exc:  # pragma: no cover - the extra is installed in CI
    raise ImportError(
        f"polycheck.client needs httpx and msgpack ({exc.name} is missing): pip install 'polycheck[client]'"
    ) from exc

from polycheck.checking import CheckResult
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.static import StaticObstacles, as_static
from polycheck.wire import (
    ARRAYS_MEDIA_TYPE,
    actors_body,
    arrays_check_request,
    check_request,
    result_from_response,
    static_body,
)

JSON = "application/json"
MSGPACK = "application/msgpack"
FORMATS = ("binary", "msgpack", "json")


class ServiceError(Exception):
    """An error answer of the service (or no answer at all: ``status`` 0).

    Attributes:
        status: the HTTP status (0: the service could not be reached or did not answer in time).
        code: the service's ``error`` code (``"overloaded"``, ``"request_validation_failed"``, ...).
        message: its ``message``.
        detail: its ``detail`` list, each ``{"loc": [...], "msg": ..., "type": ...}``.
        request_id: the service's request id (quote it when reporting a problem).
    """

    def __init__(
        self,
        url: str,
        status: int,
        code: str,
        message: str,
        detail: Sequence[Mapping[str, Any]] = (),
        request_id: str = "",
    ) -> None:
        super().__init__(f"{url}: HTTP {status} {code}: {message}" if status else f"{url}: {message}")
        self.url = url
        self.status = status
        self.code = code
        self.message = message
        self.detail = [dict(item) for item in detail]
        self.request_id = request_id

    @property
    def locs(self) -> list[tuple[str | int, ...]]:
        """The ``loc`` of every detail item, e.g. ``("body", "plans", "poses", 3, 10, 2)``."""
        return [tuple(item.get("loc", ())) for item in self.detail]


def _decode(response: httpx.Response) -> Any:
    media = response.headers.get("content-type", "").split(";")[0].strip()
    if media == MSGPACK:
        return msgpack.unpackb(response.content, raw=False)
    return json.loads(response.content)


def _error(url: str, response: httpx.Response) -> ServiceError:
    try:
        body = _decode(response)
    except (ValueError, msgpack.UnpackException):
        body = None
    if not isinstance(body, Mapping):
        return ServiceError(url, response.status_code, "http_error", response.text[:500])
    return ServiceError(
        url,
        response.status_code,
        str(body.get("error", "http_error")),
        str(body.get("message", "")),
        body.get("detail") or (),
        str(body.get("request_id", "")),
    )


def _retry_after(response: httpx.Response) -> float | None:
    """Seconds the service asks to wait (a 503 with ``Retry-After``), else None (not to be retried)."""
    if response.status_code != 503:
        return None
    value = response.headers.get("retry-after")
    try:
        seconds = float(value) if value is not None else math.nan
    except ValueError:
        return None
    return seconds if math.isfinite(seconds) and seconds >= 0 else None


def _transport_error(url: str, exc: httpx.TransportError) -> ServiceError:
    if isinstance(exc, httpx.TimeoutException):
        return ServiceError(url, 0, "timeout", f"no answer in time ({type(exc).__name__})")
    return ServiceError(url, 0, "unreachable", f"cannot reach the service ({exc})")


class _Requests:
    """What both clients share: the bodies, the headers and the answers' decoding."""

    def __init__(
        self,
        url: str,
        token: str | None,
        format: str,
        retries: int,
        max_retry_wait_s: float,
    ) -> None:
        if format not in FORMATS:
            raise ValueError(f"format = {format!r}: expected one of {FORMATS}")
        if retries < 0:
            raise ValueError(f"retries = {retries!r}: expected >= 0")
        if not max_retry_wait_s >= 0:
            raise ValueError(f"max_retry_wait_s = {max_retry_wait_s!r}: expected >= 0 seconds")
        self.url = url.rstrip("/")
        self.format = format
        self.retries = retries
        self.max_retry_wait_s = max_retry_wait_s
        self.headers = {"accept": MSGPACK}
        if token:
            self.headers["authorization"] = f"Bearer {token}"
        self.last_format: str | None = None

    def check_body(
        self,
        pred: Predictions,
        plans: EgoPlans,
        static: Any,
        prediction_time: float,
        plan_time_offset: float,
        plan_ids: Sequence[str] | None,
        actor_types: Mapping[str, str] | Sequence[str] | None,
        options: dict[str, Any],
    ) -> tuple[bytes, str]:
        """The encoded ``/v1/check`` body and its Content-Type."""
        if "pairs" in options or "threads" in options:
            raise ValueError("pairs / threads: the service decides these (its settings), not the request")
        obstacles = static_body(as_static(static)) if static is not None else []
        common: dict[str, Any] = {
            "prediction_time": prediction_time,
            "plan_time_offset": plan_time_offset,
            "plan_ids": plan_ids,
            "actor_types": actor_types,
        }
        if self.format == "binary":
            try:
                body = arrays_check_request(pred, plans, **common, **options)
            except ValueError:  # what the array-native body cannot say goes as the msgpack body
                pass
            else:
                body["static_obstacles"] = obstacles
                self.last_format = "binary"
                return msgpack.packb(body, use_bin_type=True), ARRAYS_MEDIA_TYPE
        body = check_request(pred, plans, **common, **options)
        body["static_obstacles"] = obstacles
        if self.format == "json":
            self.last_format = "json"
            return json.dumps(body, allow_nan=False).encode(), JSON
        self.last_format = "msgpack"
        return msgpack.packb(body, use_bin_type=True), MSGPACK

    @staticmethod
    def encode_dict(body: Mapping[str, Any], format: str) -> tuple[bytes, str]:
        if format == "json":
            return json.dumps(body, allow_nan=False).encode(), JSON
        return msgpack.packb(dict(body), use_bin_type=True), MSGPACK

    def result(
        self,
        answer: Mapping[str, Any],
        pred: Predictions,
        static: Any,
        options: Mapping[str, Any],
    ) -> CheckResult:
        obstacles = as_static(static)
        ids = () if obstacles is None else tuple(obstacles.ids)
        return result_from_response(
            answer, pred.ids, pred.n_modes, clearance=bool(options.get("clearance", True)), static_ids=ids
        )

    def wait_before_retry(self, url: str, response: httpx.Response, attempt: int) -> float | None:
        """None for an answer to decode; the seconds to wait before the next attempt (a 503 with
        ``Retry-After``, attempts left); else raises the answer as a :class:`ServiceError`."""
        if response.status_code == 200:
            return None
        wait = _retry_after(response)
        if wait is None or attempt == self.retries:
            raise _error(url, response)
        return min(wait, self.max_retry_wait_s)

    def headers_for(self, media: str, request_timeout_s: float | None) -> dict[str, str]:
        headers = dict(self.headers, **{"content-type": media})
        if request_timeout_s is not None:
            headers["x-request-timeout"] = f"{float(request_timeout_s):g}"
        return headers


class Client(_Requests):
    """A client of one polycheck service (``with Client(url) as c: c.check(pred, plans)``).

    Args:
        url: the service's base URL, e.g. ``"http://127.0.0.1:8000"``.
        token: the bearer token (``POLYCHECK_API_TOKEN``), if the service asks for one.
        format: ``"binary"`` (default), ``"msgpack"`` or ``"json"`` (see the module docstring).
        timeout: seconds per HTTP request (connect, send, wait, read), after which a :class:`ServiceError`
            with status 0 is raised.
        retries: how many times a 503 with ``Retry-After`` is retried (then raised).
        max_retry_wait_s: the longest wait honoured per retry (a longer ``Retry-After`` is cut to it).
        http: an ``httpx.Client`` to use instead of a new one (its base URL is not used).
    """

    def __init__(
        self,
        url: str,
        token: str | None = None,
        format: str = "binary",
        timeout: float = 30.0,
        retries: int = 3,
        max_retry_wait_s: float = 5.0,
        http: httpx.Client | None = None,
    ) -> None:
        super().__init__(url, token, format, retries, max_retry_wait_s)
        self._own = http is None
        self.http = http if http is not None else httpx.Client(timeout=timeout)

    def close(self) -> None:
        """Close the connection pool (when the client made it)."""
        if self._own:
            self.http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _post(self, path: str, content: bytes, headers: dict[str, str]) -> Any:
        url = self.url + path
        for attempt in range(self.retries + 1):
            try:
                response = self.http.post(url, content=content, headers=headers)
            except httpx.TransportError as exc:
                raise _transport_error(url, exc) from exc
            wait = self.wait_before_retry(url, response, attempt)
            if wait is None:
                return _decode(response)
            time.sleep(wait)
        raise AssertionError("unreachable")  # pragma: no cover

    def check(
        self,
        pred: Predictions,
        plans: EgoPlans,
        *,
        static: StaticObstacles | Sequence[Any] | None = None,
        prediction_time: float = 0.0,
        plan_time_offset: float = 0.0,
        plan_ids: Sequence[str] | None = None,
        actor_types: Mapping[str, str] | Sequence[str] | None = None,
        request_timeout_s: float | None = None,
        **options: Any,
    ) -> CheckResult:
        """``polycheck.check(pred, plans, static=..., plan_time_offset=..., **options)`` by the service.

        ``options``: ``times``, ``margin``, ``confidence``, ``min_probability``, ``probability``,
        ``clearance``, ``clearance_cap``, ``detail`` (the service decides ``pairs`` and ``threads``).
        The result equals the in-process one in every field the answer carries: ``collides``,
        ``first_time``, ``actor``, ``mode``, ``static``, ``probability``, ``clearance`` (a clearance above
        the cap is +inf), and with ``detail=True`` the pair, pair-mode and static matrices.
        ``request_timeout_s`` asks the service for a shorter deadline (``X-Request-Timeout``).

        Raises:
            ServiceError: an error answer (``locs`` points into the request), or no answer.
            ValueError: inputs the wire format cannot carry (e.g. plans with different ego boxes).
        """
        content, media = self.check_body(
            pred, plans, static, prediction_time, plan_time_offset, plan_ids, actor_types, options
        )
        answer = self._post("/v1/check", content, self.headers_for(media, request_timeout_s))
        return self.result(answer, pred, static, options)

    def check_raw(self, body: Mapping[str, Any] | bytes, media: str = JSON) -> dict[str, Any]:
        """POST a ready ``/v1/check`` body (a dict is sent as JSON, or msgpack with ``media=MSGPACK``;
        bytes as they are, with ``media`` as Content-Type); the decoded answer."""
        if isinstance(body, (bytes, bytearray)):
            content = bytes(body)
        else:
            content, media = self.encode_dict(body, "json" if media == JSON else "msgpack")
        return dict(self._post("/v1/check", content, self.headers_for(media, None)))

    def fit(
        self,
        pred: Predictions,
        *,
        degree: int | None = None,
        max_error: float = 0.1,
        horizon: float | None = None,
    ) -> dict[str, Any]:
        """``POST /v1/fit`` of waypoint predictions: the decoded answer (``actors`` with polynomial modes,
        ``fits`` with each mode's degree and max corner error, ``horizon``)."""
        body: dict[str, Any] = {"actors": actors_body(pred), "max_error": max_error}
        if degree is not None:
            body["degree"] = degree
        if horizon is not None:
            body["horizon"] = horizon
        content, media = self.encode_dict(body, "json" if self.format == "json" else "msgpack")
        return dict(self._post("/v1/fit", content, self.headers_for(media, None)))

    def predict(self, body: Mapping[str, Any]) -> dict[str, Any]:
        """``POST /v1/predict`` (the model plug-in) with a ready body: the decoded answer."""
        content, media = self.encode_dict(body, "json" if self.format == "json" else "msgpack")
        return dict(self._post("/v1/predict", content, self.headers_for(media, None)))


class AsyncClient(_Requests):
    """:class:`Client` over ``httpx.AsyncClient``: ``await c.check(pred, plans)``; same arguments."""

    def __init__(
        self,
        url: str,
        token: str | None = None,
        format: str = "binary",
        timeout: float = 30.0,
        retries: int = 3,
        max_retry_wait_s: float = 5.0,
        http: httpx.AsyncClient | None = None,
    ) -> None:
        super().__init__(url, token, format, retries, max_retry_wait_s)
        self._own = http is None
        self.http = http if http is not None else httpx.AsyncClient(timeout=timeout)

    async def aclose(self) -> None:
        """Close the connection pool (when the client made it)."""
        if self._own:
            await self.http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def _post(self, path: str, content: bytes, headers: dict[str, str]) -> Any:
        url = self.url + path
        for attempt in range(self.retries + 1):
            try:
                response = await self.http.post(url, content=content, headers=headers)
            except httpx.TransportError as exc:
                raise _transport_error(url, exc) from exc
            wait = self.wait_before_retry(url, response, attempt)
            if wait is None:
                return _decode(response)
            await asyncio.sleep(wait)
        raise AssertionError("unreachable")  # pragma: no cover

    async def check(
        self,
        pred: Predictions,
        plans: EgoPlans,
        *,
        static: StaticObstacles | Sequence[Any] | None = None,
        prediction_time: float = 0.0,
        plan_time_offset: float = 0.0,
        plan_ids: Sequence[str] | None = None,
        actor_types: Mapping[str, str] | Sequence[str] | None = None,
        request_timeout_s: float | None = None,
        **options: Any,
    ) -> CheckResult:
        """:meth:`Client.check`, awaited."""
        content, media = self.check_body(
            pred, plans, static, prediction_time, plan_time_offset, plan_ids, actor_types, options
        )
        answer = await self._post("/v1/check", content, self.headers_for(media, request_timeout_s))
        return self.result(answer, pred, static, options)


__all__ = ["FORMATS", "AsyncClient", "Client", "ServiceError"]
