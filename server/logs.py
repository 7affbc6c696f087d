"""Structured logging: one JSON object per line on stderr, every record with the current request id.

The request id is a context variable set by the middleware (from a well-formed ``X-Request-ID`` header or a
fresh one) and copied into the worker threads that run the checks, so kernel-side log lines carry it too.
"""

from __future__ import annotations

import contextvars
import json
import logging
import sys
import time
from typing import Any

_request_id: contextvars.ContextVar[str] = contextvars.ContextVar("polycheck_request_id", default="-")

#: Attributes of every LogRecord; anything else passed with ``extra=`` is logged as a field.
_STANDARD = frozenset(vars(logging.LogRecord("", 0, "", 0, "", None, None))) | {
    "message",
    "asctime",
    "request_id",
}


def current_request_id() -> str:
    """Return the id of the request handled in this context ("-" outside a request)."""
    return _request_id.get()


def set_request_id(value: str) -> contextvars.Token[str]:
    """Set the request id of this context; returns the token to reset it with."""
    return _request_id.set(value)


def reset_request_id(token: contextvars.Token[str]) -> None:
    """Restore the previous request id."""
    _request_id.reset(token)


class RequestIdFilter(logging.Filter):
    """Adds ``record.request_id``."""

    def filter(self, record: logging.LogRecord) -> bool:
        """Attach the context's request id; never drops a record."""
        record.request_id = _request_id.get()
        return True


class JsonFormatter(logging.Formatter):
    """``{"ts", "level", "logger", "msg", "request_id", ...extra fields}`` on one line."""

    def format(self, record: logging.LogRecord) -> str:
        """Format the record as one JSON line."""
        out: dict[str, Any] = {
            "ts": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
            + f".{int(record.msecs):03d}Z",
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
            "request_id": getattr(record, "request_id", "-"),
        }
        for key, value in vars(record).items():
            if key not in _STANDARD and not key.startswith("_"):
                out[key] = value
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out, default=str)


_HANDLER_MARK = "_polycheck_handler"


def configure_logging(level: str = "info", as_json: bool = True) -> None:
    """Install (once; later calls replace it) the stderr handler on the root logger."""
    root = logging.getLogger()
    for handler in list(root.handlers):
        if getattr(handler, _HANDLER_MARK, False):
            root.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    setattr(handler, _HANDLER_MARK, True)
    handler.addFilter(RequestIdFilter())
    handler.setFormatter(
        JsonFormatter()
        if as_json
        else logging.Formatter("%(asctime)s %(levelname)s %(name)s [%(request_id)s] %(message)s")
    )
    root.addHandler(handler)
    numeric = getattr(logging, level.upper())
    root.setLevel(numeric)
    logging.getLogger("polycheck_server").setLevel(numeric)
    logging.getLogger("uvicorn.access").disabled = True  # the middleware logs every request itself
