"""Exceptions raised by polycheck beyond the standard ``ValueError`` / ``TypeError``."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class DataError(ValueError):
    """A data file could not be read: names the file, the element (or record) and the reason.

    Subclasses ``ValueError`` so callers that validate generic input catch it too.
    """

    def __init__(self, file: str, element: str, reason: str) -> None:
        self.file = str(file)
        self.element = str(element)
        self.reason = str(reason)
        super().__init__(f"{self.file}: {self.element}: {self.reason}")

    def __reduce__(self) -> tuple[type[DataError], tuple[str, str, str]]:
        return (type(self), (self.file, self.element, self.reason))


class _Located(Exception):
    """``field`` / ``index`` / ``path`` of a located argument error (see :class:`ArgumentError`)."""

    def __init__(
        self,
        message: str,
        field: str,
        index: tuple[int, ...] = (),
        path: tuple[str | int, ...] | None = None,
    ) -> None:
        self.field = str(field)
        self.index = tuple(int(i) for i in index)
        self.path: tuple[str | int, ...] = (self.field, *self.index) if path is None else tuple(path)
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.field, self.index, self.path))


class ArgumentError(_Located, ValueError):
    """A bad argument of a library call, located: ``field`` names the argument (``"pred"``, ``"plans"``,
    ``"margin"``, ``"actors"``, ...), ``index`` the position inside it (e.g. ``(actor, mode)`` of ``pred``,
    ``(plan,)`` of ``plans``) and ``path`` the whole location (``("actors", 0, "modes", 1, "log_scale")``;
    default ``(field, *index)``), so a caller can point at its own input without parsing the message."""


class ArgumentTypeError(_Located, TypeError):
    """:class:`ArgumentError`'s twin for an argument of the wrong type (the same ``field`` / ``index`` /
    ``path``)."""


@contextmanager
def located(
    field: str, index: tuple[int, ...] = (), path: tuple[str | int, ...] | None = None
) -> Iterator[None]:
    """Give a plain ``ValueError`` / ``TypeError`` raised in the block its location: it leaves as
    :class:`ArgumentError` / :class:`ArgumentTypeError` with the same message (one already located, or a
    :class:`DataError`, passes unchanged)."""
    try:
        yield
    except (ArgumentError, ArgumentTypeError, DataError):
        raise
    except ValueError as exc:
        raise ArgumentError(str(exc), field, index, path) from exc
    except TypeError as exc:
        raise ArgumentTypeError(str(exc), field, index, path) from exc


class Stopped(RuntimeError):
    """Work stopped before it finished, on purpose: a :class:`polycheck.deadline.Deadline` expired or was
    cancelled. ``reason`` says which; ``seconds`` is the time the work had run."""

    def __init__(self, message: str, reason: str, seconds: float) -> None:
        self.reason = str(reason)
        self.seconds = float(seconds)
        super().__init__(message)

    def __reduce__(self) -> tuple[type[Stopped], tuple[str, str, float]]:
        return (type(self), (str(self), self.reason, self.seconds))


class DeadlineExceeded(Stopped, TimeoutError):
    """The deadline passed: the work was stopped and its partial results discarded."""


class Cancelled(Stopped):
    """The deadline was cancelled (e.g. the client that asked for the work went away)."""
