"""numba kernels. Each takes only C-contiguous float64 / int64 arrays; callers validate and convert first.

Nothing outside :mod:`polycheck` calls these directly: the public wrappers live beside the concepts
(``PolyTrajectory``, ``check``) and own the boundary checks.

The compiled kernels are cached (``cache=True``). numba keys a cached function on its own source file
only, so after an update that changes one kernel module, a kernel in another module could run stale
machine code that inlined the old one. The cache therefore lives in a directory named after a hash of
all kernel sources (under ``NUMBA_CACHE_DIR`` when set, else the user's cache directory): a changed
source set compiles afresh, never mixes.

numba's OpenMP threads wait passively (``OMP_WAIT_POLICY=PASSIVE``) unless the environment says otherwise:
spinning idle threads slowed 2-thread calls by 5-40x whenever the machine was shared.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _cache_dir() -> str:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(here.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    root = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "polycheck"
    )
    return os.path.join(root, f"kernels-{digest.hexdigest()[:16]}")


def _configure_threads() -> None:
    # numba's OpenMP layer spins its idle threads by default; on a shared machine (a planner beside other
    # processes, CI runners) that made 2-thread calls 5-40x slower than 1-thread ones in our benchmarks.
    # Passive waiting costs microseconds per parallel region. An explicit setting wins.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _configure_cache() -> None:
    import numba

    # must run before any kernel module is imported: numba picks the cache directory at decoration time
    setattr(numba.config, "CACHE_DIR", _cache_dir())  # noqa: B010  (numba.config has no stubs)


_configure_threads()
_configure_cache()
