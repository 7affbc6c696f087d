"""The outermost layer (pure ASGI): request id, bearer-token auth, the log line and metrics of a request.

- Request id: a well-formed ``X-Request-ID`` header (1-128 characters of ``[A-Za-z0-9._:-]``) is kept,
  otherwise a fresh one is made; it is echoed in the ``X-Request-ID`` response header, every error body
  and every log line of the request.
- Auth: with ``POLYCHECK_API_TOKEN`` set, every path but the probes needs ``Authorization: Bearer <token>``
  (compared in constant time); otherwise 401 with ``WWW-Authenticate: Bearer``.
"""

from __future__ import annotations

import hmac
import json
import logging
import re
import time
import uuid
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .logs import current_request_id, reset_request_id, set_request_id
from .metrics import Metrics

log = logging.getLogger("polycheck_server.access")
errors_log = logging.getLogger("polycheck_server")

#: Paths that never need a token and bypass admission control.
PROBES = frozenset({"/livez", "/readyz"})
_REQUEST_ID = re.compile(r"^[A-Za-z0-9._:\-]{1,128}$")


async def _send_json(
    send: Send, status: int, body: bytes, headers: tuple[tuple[bytes, bytes], ...] = ()
) -> None:
    """Answer with a JSON ``body`` straight from the ASGI layer (before or instead of the app)."""
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                *headers,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class ServiceMiddleware:
    """Wraps the FastAPI app: see the module docstring."""

    def __init__(self, app: ASGIApp, metrics: Metrics, token: str | None) -> None:
        self.app = app
        self.metrics = metrics
        self._token = None if token is None else f"Bearer {token}".encode()

    def _authorised(self, scope: Scope) -> bool:
        if self._token is None or scope["path"] in PROBES:
            return True
        for name, value in scope.get("headers", ()):
            if name == b"authorization":
                return hmac.compare_digest(value, self._token)
        return False

    async def _unauthorised(self, send: Send) -> int:
        body = json.dumps(
            {
                "error": "unauthorized",
                "message": "missing or wrong bearer token",
                "detail": [
                    {
                        "loc": ["header", "authorization"],
                        "msg": "expected 'Bearer <token>'",
                        "type": "unauthorized",
                    }
                ],
                "request_id": current_request_id(),
            }
        ).encode()
        await _send_json(send, 401, body, ((b"www-authenticate", b"Bearer"),))
        return 401

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Handle one ASGI connection scope."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = time.perf_counter()
        request_id = ""
        for name, value in scope.get("headers", ()):
            if name == b"x-request-id":
                candidate = value.decode("latin-1")
                if _REQUEST_ID.match(candidate):
                    request_id = candidate
                break
        request_id = request_id or uuid.uuid4().hex
        token = set_request_id(request_id)
        status = 500
        started_response = False
        rid_header = (b"x-request-id", request_id.encode())

        async def send_with_id(message: Message) -> None:
            nonlocal status, started_response
            if message["type"] == "http.response.start":
                status = int(message["status"])
                started_response = True
                message = {**message, "headers": [*message.get("headers", ()), rid_header]}
            await send(message)

        try:
            if not self._authorised(scope):
                status = await self._unauthorised(send_with_id)
            else:
                await self.app(scope, receive, send_with_id)
        except Exception as exc:
            # answered here, while the request id is still set: Starlette's outermost error middleware
            # would run after it is reset and log and answer with "-"
            errors_log.error("unhandled error", exc_info=exc)
            if not started_response:
                await self._internal_error(send_with_id)
        finally:
            self._record(scope, status, time.perf_counter() - started)
            reset_request_id(token)

    async def _internal_error(self, send: Send) -> None:
        body = json.dumps(
            {
                "error": "internal_error",
                "message": "internal error (logged with this request id)",
                "detail": [],
                "request_id": current_request_id(),
            }
        ).encode()
        await _send_json(send, 500, body)

    def _record(self, scope: Scope, status: int, seconds: float) -> None:
        route: Any = scope.get("route")
        label = getattr(route, "path", None) or "unmatched"
        method = scope.get("method", "")
        self.metrics.requests.labels(label, method, str(status)).inc()
        self.metrics.latency.labels(label, method).observe(seconds)
        level = logging.WARNING if status >= 500 else logging.INFO
        if scope["path"] in PROBES:
            level = logging.DEBUG  # polled often; a 503 from /readyz is expected during start-up
        client = scope.get("client")
        log.log(
            level,
            "request",
            extra={
                "method": method,
                "path": scope["path"],
                "status": status,
                "duration_ms": round(1e3 * seconds, 3),
                "client": f"{client[0]}:{client[1]}" if client else None,
                **scope.get("state", {}).get("log_fields", {}),
            },
        )
