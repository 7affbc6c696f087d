"""Process settings for programs built on polycheck (the CLI, the service, the benchmarks).

``import polycheck`` changes nothing process-wide: a planner that embeds the library decides these itself.
"""

from __future__ import annotations

import os


def quiet_idle_threads() -> None:
    """Let numba's idle OpenMP threads wait passively (``OMP_WAIT_POLICY=PASSIVE``) unless the environment
    already says otherwise.

    OpenMP spins idle threads by default; on a shared machine (a planner beside other processes, CI
    runners) that made 2-thread checks 5-40x slower than 1-thread ones in our benchmarks, while passive
    waiting costs microseconds per parallel region. It takes effect only if called before the first
    parallel kernel of the process starts the threading layer; the ``polycheck`` CLI and the service do.
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


__all__ = ["quiet_idle_threads"]
