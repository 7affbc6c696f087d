"""A deadline that long-running work checks, so that no input holds a thread for longer than allowed.

:func:`polycheck.check` (and :func:`polycheck.fit`, the python-fcl path) take ``deadline=``. The numba
kernels read one shared flag between plan groups (at most 16 plans against every actor mode), the Python
loops call :meth:`Deadline.check`; either way a stopped check raises
:class:`~polycheck.errors.DeadlineExceeded` (or :class:`~polycheck.errors.Cancelled`) and discards its
partial results. ::

    with Deadline(0.5) as deadline:
        result = polycheck.check(pred, plans, deadline=deadline)   # or DeadlineExceeded after ~0.5 s

The flag is set by a timer thread when the time is up, or by :meth:`Deadline.cancel` from any thread (the
service cancels when the client disconnects). How far past the deadline the work runs is the time of one
plan group (16 plans against every actor mode) or one python-fcl pair: milliseconds for ordinary scenes,
more for many actors with the probability.
"""

from __future__ import annotations

import math
import threading
import time
from types import TracebackType

import numpy as np

from polycheck._typing import NDArrayInt
from polycheck.errors import Cancelled, DeadlineExceeded

#: Flag values: running, expired, cancelled.
RUNNING, EXPIRED, CANCELLED = 0, 1, 2


class Deadline:
    """Stop work after ``seconds`` (None: never by itself, only by :meth:`cancel`).

    Args:
        seconds: time allowed from construction (s), > 0, or None.
        timer: start a daemon timer thread that sets the flag when the time is up (False: whoever owns
            the deadline calls :meth:`expire`, e.g. an event loop's ``call_later``; :attr:`stopped` and
            :meth:`check` read the clock either way).

    Attributes:
        flag: ``(1,)`` int64 shared with the kernels: 0 running, 1 expired, 2 cancelled.
        started: ``time.perf_counter()`` at construction.
    """

    def __init__(self, seconds: float | None = None, timer: bool = True) -> None:
        if seconds is not None and not (isinstance(seconds, (int, float)) and seconds > 0):
            raise ValueError(f"seconds = {seconds!r}: expected a number > 0, or None")
        self.seconds = None if seconds is None else float(seconds)
        self.flag: NDArrayInt = np.zeros(1, dtype=np.int64)
        self.started = time.perf_counter()
        self.reason = ""
        self._timer: threading.Timer | None = None
        if timer and self.seconds is not None and math.isfinite(self.seconds):
            self._timer = threading.Timer(self.seconds, self.expire)
            self._timer.daemon = True
            self._timer.start()

    def expire(self) -> None:
        """Stop the work now as if the time were up (thread-safe)."""
        if self.flag[0] == RUNNING:
            self.reason = f"the deadline of {self.seconds:g} s passed"
            self.flag[0] = EXPIRED

    def cancel(self, reason: str = "cancelled") -> None:
        """Stop the work now (thread-safe); the first reason given is kept."""
        if self.flag[0] == RUNNING:
            self.reason = reason
            self.flag[0] = CANCELLED

    @property
    def stopped(self) -> bool:
        """Whether the work must stop (the timer may lag a little: the clock is read too)."""
        if self.flag[0] == RUNNING and self.seconds is not None:
            if time.perf_counter() - self.started >= self.seconds:
                self.expire()
        return bool(self.flag[0] != RUNNING)

    def elapsed(self) -> float:
        """Seconds since construction."""
        return time.perf_counter() - self.started

    def remaining(self) -> float:
        """Seconds left (inf without a time limit; 0 once stopped)."""
        if self.stopped:
            return 0.0
        return math.inf if self.seconds is None else max(0.0, self.seconds - self.elapsed())

    def check(self, what: str = "the work") -> None:
        """Raise if stopped.

        Raises:
            DeadlineExceeded: the time is up.
            Cancelled: :meth:`cancel` was called.
        """
        if not self.stopped:
            return
        elapsed = self.elapsed()
        message = f"{what} stopped after {elapsed:.3f} s: {self.reason}"
        if self.flag[0] == EXPIRED:
            raise DeadlineExceeded(message, "deadline", elapsed)
        raise Cancelled(message, self.reason, elapsed)

    def close(self) -> None:
        """Stop the timer thread (the deadline keeps its state)."""
        if self._timer is not None:
            self._timer.cancel()

    def __enter__(self) -> Deadline:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def flag_of(deadline: Deadline | None) -> NDArrayInt:
    """The ``(1,)`` int64 array the kernels read: the deadline's flag, or a fresh one never set (writable
    either way: numba compiles read-only arrays as another type)."""
    if deadline is None:
        return np.zeros(1, dtype=np.int64)
    if not isinstance(deadline, Deadline):
        raise TypeError(f"deadline: expected a polycheck.Deadline or None, got {type(deadline).__name__}")
    return deadline.flag
