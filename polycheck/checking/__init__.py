"""``check``: per ego plan, whether it collides, when first, with whom, how likely and how close.

The package reads top-down: :mod:`~polycheck.checking.api` (``check``: validate, pick an engine) →
:mod:`~polycheck.checking.request` (every argument validated once) → an engine:
:mod:`~polycheck.checking.numba_run` (the kernels), :mod:`~polycheck.checking.fcl` (python-fcl, the
fallback and the reference) or :mod:`~polycheck.checking.native` (both, for shapes the kernels do not take)
→ :mod:`~polycheck.checking.result` (:class:`CheckResult`). Dependencies point down that list only.
"""

from __future__ import annotations

from polycheck.checking.api import check
from polycheck.checking.numba_run import PARALLEL_MIN_PAIRS, PROBABILITY_FLOOR, SLAB_SECONDS
from polycheck.checking.request import HEADING_FLOOR
from polycheck.checking.result import CheckResult

__all__ = ["HEADING_FLOOR", "PARALLEL_MIN_PAIRS", "PROBABILITY_FLOOR", "SLAB_SECONDS", "CheckResult", "check"]
