"""Admission control: a bounded pool of worker threads with a bounded queue in front of it.

At most ``max_inflight`` jobs run (each on its own worker thread), at most ``max_queue`` wait; anything
beyond is refused at once with 503 + ``Retry-After: 1`` (never dropped).

The executor has exactly ``max_inflight`` threads, so admitted work never queues inside it, and a slot is
released only when its thread has finished (not when the awaiting request goes away), so a client that
disconnects cannot make the service run more kernels than cores. The request's context (its request id)
is copied into the thread.
"""

from __future__ import annotations

import asyncio
import contextvars
import itertools
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

from .api_error import ApiError

T = TypeVar("T")


class Overloaded(ApiError):
    """503: every slot busy and the queue full."""

    def __init__(self, running: int, waiting: int) -> None:
        super().__init__(
            503,
            "overloaded",
            f"{running} checks running and {waiting} waiting (the limits are "
            "POLYCHECK_MAX_INFLIGHT and POLYCHECK_MAX_QUEUE); retry in a second",
            headers={"Retry-After": "1"},
        )


class Admission:
    """The bounded worker pool behind every CPU-heavy route (created inside the running event loop)."""

    def __init__(
        self,
        max_inflight: int,
        max_queue: int,
        on_change: Callable[[int, int], None] | None = None,
        thread_name: str = "polycheck-worker",
    ) -> None:
        self.max_inflight = max_inflight
        self._on_change = on_change
        self.max_queue = max_queue
        self.running = 0
        self.waiting = 0
        self.rejected = 0
        self._slots = asyncio.Semaphore(max_inflight)
        self._started: dict[int, float] = {}  # running job -> time.perf_counter() at its start
        self._keys = itertools.count()
        self._loop = asyncio.get_running_loop()
        self._executor = ThreadPoolExecutor(max_workers=max_inflight, thread_name_prefix=thread_name)

    def _changed(self) -> None:
        if self._on_change is not None:
            self._on_change(self.running, self.waiting)

    def _release(self, key: int) -> None:
        self._started.pop(key, None)
        self.running -= 1
        self._slots.release()
        self._changed()

    def stuck(self, seconds: float) -> bool:
        """Whether every slot has been busy with one job for longer than ``seconds`` (a job that ignores
        its deadline): readiness turns false, so an orchestrator stops sending traffic here."""
        now = time.perf_counter()
        return self.running >= self.max_inflight and all(now - t > seconds for t in self._started.values())

    async def run(self, fn: Callable[..., T], *args: object) -> tuple[T, float]:
        """Run ``fn(*args)`` on a worker thread once a slot is free: ``(result, queue wait in ms)``.

        ``on_change(running, waiting)`` is called on the event loop after every change of the counts.

        Raises:
            Overloaded: every slot is busy and ``max_queue`` jobs already wait.
        """
        if self._slots.locked() and self.waiting >= self.max_queue:
            self.rejected += 1
            raise Overloaded(self.running, self.waiting)
        queued = time.perf_counter()
        self.waiting += 1
        self._changed()
        try:
            await self._slots.acquire()
        finally:
            self.waiting -= 1
        wait_ms = 1e3 * (time.perf_counter() - queued)
        self.running += 1
        key = next(self._keys)
        self._started[key] = time.perf_counter()
        self._changed()
        try:
            context = contextvars.copy_context()
            future = self._executor.submit(context.run, fn, *args)
        except BaseException:
            self._release(key)
            raise
        future.add_done_callback(lambda _f: self._loop.call_soon_threadsafe(self._release, key))
        return await asyncio.wrap_future(future), wait_ms

    def shutdown(self) -> None:
        """Stop accepting work; running jobs finish."""
        self._executor.shutdown(wait=False, cancel_futures=True)
