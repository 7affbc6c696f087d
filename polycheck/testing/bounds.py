"""A hang detector for tests: run a call with a generous time bound (never a timing threshold)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def bounded(fn: Callable[[], T], seconds: float) -> T:
    """Run ``fn`` in a daemon thread; fail unless it returns within ``seconds``.

    The bound is for hangs and blow-ups (work that grows without limit), far above any honest run time,
    so a slow shared machine does not fail it. A daemon thread, because a hung numba kernel cannot be
    interrupted: the test fails and the process still exits.

    Raises:
        AssertionError: ``fn`` did not return in time.
        Whatever ``fn`` raised.
    """
    box: dict[str, object] = {}

    def target() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # re-raised in the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), f"did not return within {seconds} s"
    if "error" in box:
        raise box["error"]  # type: ignore[misc]
    return box["value"]  # type: ignore[return-value]
