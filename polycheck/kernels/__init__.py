"""numba kernels. Each takes only C-contiguous float64 / int64 arrays; callers validate and convert first.

Nothing outside :mod:`polycheck` calls these directly: the public wrappers live beside the concepts
(``PolyTrajectory``, ``check``) and own the boundary checks.

The compiled kernels are cached (``cache=True``). numba keys a cached function on its own source file
only, so after an update that changes one kernel module, a kernel in another module could run stale
machine code that inlined the old one. A cache locator of this package's files only
(:class:`KernelCacheLocator`) therefore keeps them in a directory named after a hash of all kernel sources
(under ``NUMBA_CACHE_DIR`` when set, else the user's cache directory): a changed source set compiles
afresh, never mixes. Importing polycheck changes no numba setting and no environment variable; other
numba users in the process keep their own caches. (The OpenMP wait policy is the caller's:
:func:`polycheck.runtime.quiet_idle_threads`.)
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from numba.core.caching import CacheImpl, _CacheLocator, _SourceFileBackedLocatorMixin

_HERE = Path(__file__).resolve().parent


def _sources_digest() -> str:
    digest = hashlib.sha256()
    for path in sorted(_HERE.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


_DIGEST = _sources_digest()


def cache_dir() -> str:
    """The directory of this source set's compiled kernels."""
    root = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "polycheck"
    )
    return os.path.join(root, f"kernels-{_DIGEST}")


class KernelCacheLocator(_SourceFileBackedLocatorMixin, _CacheLocator):  # type: ignore[misc]
    """numba's cache locator for the functions of ``polycheck/kernels/*.py`` only (others: numba's own)."""

    def __init__(self, py_func: Any, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        subpath = self.get_suitable_cache_subpath(py_file)  # type: ignore[no-untyped-call]
        self._cache_path = os.path.join(cache_dir(), subpath)

    def get_cache_path(self) -> str:
        """The directory of this function's cache files."""
        return self._cache_path

    def get_source_stamp(self) -> str:
        """Every kernel source, not the one file: numba inlines callees from the other modules."""
        return _DIGEST

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> KernelCacheLocator | None:
        """A locator for a function of this package's kernel files; None for any other (numba's turn)."""
        if Path(py_file).resolve().parent != _HERE:
            return None
        locator: KernelCacheLocator | None = super().from_function(py_func, py_file)  # type: ignore[no-untyped-call]
        return locator


# must run before any kernel module is imported: numba picks the locator at decoration time
if KernelCacheLocator not in CacheImpl._locator_classes:
    CacheImpl._locator_classes.insert(0, KernelCacheLocator)
