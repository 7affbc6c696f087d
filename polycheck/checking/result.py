"""The verdicts of :func:`polycheck.checking.check`: :class:`CheckResult`.

Imports nothing of the checking engines: every engine (numba, python-fcl) and the merge of both return it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from polycheck._typing import NDArrayBool, NDArrayFloat, NDArrayInt


@dataclass
class CheckResult:
    """Per-plan verdicts of :func:`polycheck.checking.check`.

    Times are seconds on the prediction clock (t = 0 = the reference time).

    Attributes:
        collides: ``(P,)`` any participating actor mode (or static obstacle) makes contact.
        first_time: ``(P,)`` earliest contact (NaN if none).
        actor: ``(P,)`` actor index of the earliest contact (-1 if none or a static obstacle).
        mode: ``(P,)`` its mode (-1 if none).
        static: ``(P,)`` static obstacle index of the earliest contact (-1 otherwise).
        probability: ``(P,)`` lower bound on the horizon collision probability (NaN unless requested).
        clearance: ``(P,)`` m, minimum distance between the (margin-grown) shapes over the checked
            interval; 0 on contact; +inf beyond ``clearance_cap``; NaN when ``clearance=False``.
        pair_first_time: ``(P, A)`` earliest contact per actor (NaN if none; with ``pairs=False`` only the
            plan's earliest pair is filled).
        static_first_time: ``(P, S)`` earliest contact per static obstacle.
        pair_mode_first_time: ``(P, A, M)`` with ``detail=True``, else None.
        pair_mode_probability: ``(P, A, M)`` with ``detail=True`` and ``probability=True``, else None.
        degenerate_heading_intervals: slabs and intervals whose Bernstein hull of an actor's (s, c) contains
            the origin (the heading turns by more than pi there), where the swept bound used the actor's
            circumscribed disc (contact is still decided on the true shape).
        integrals: number of probability integrals evaluated.
        actor_ids: the prediction's actor ids (``actor`` indexes them).
        timing_ms: wall-clock milliseconds of the phases.
    """

    collides: NDArrayBool
    first_time: NDArrayFloat
    actor: NDArrayInt
    mode: NDArrayInt
    static: NDArrayInt
    probability: NDArrayFloat
    clearance: NDArrayFloat
    pair_first_time: NDArrayFloat
    static_first_time: NDArrayFloat
    pair_mode_first_time: NDArrayFloat | None = None
    pair_mode_probability: NDArrayFloat | None = None
    degenerate_heading_intervals: int = 0
    integrals: int = 0
    actor_ids: tuple[str, ...] = ()
    timing_ms: dict[str, float] = field(default_factory=dict)


__all__ = ["CheckResult"]
