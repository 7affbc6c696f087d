"""The exception every layer of the service raises for an answer that is not a 2xx.

Its own module, below everything: the codec (which refuses bodies) and the error handlers (which render
it, :mod:`polycheck_server.errors`) both use it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


class ApiError(Exception):
    """An error with its HTTP status, code, message, problems and extra headers."""

    def __init__(
        self,
        status: int,
        error: str,
        message: str,
        detail: Sequence[Mapping[str, Any]] = (),
        headers: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__(message)
        self.status = status
        self.error = error
        self.message = message
        self.detail = list(detail)
        self.headers = dict(headers or {})


__all__ = ["ApiError"]
