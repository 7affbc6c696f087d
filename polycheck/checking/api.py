"""``check``: per ego plan, whether it collides, when first, with whom, how likely and how close.

The top of the checking package: arguments are validated once (:mod:`polycheck.checking.request`), then one
engine runs — the numba kernels (:mod:`polycheck.checking.numba_run`), python-fcl
(:mod:`polycheck.checking.fcl`), or both with one merged result when some shapes are not native
(:mod:`polycheck.checking.native`) — and every engine returns a :class:`CheckResult`
(:mod:`polycheck.checking.result`). See :func:`check` for the semantics and the continuous-time guarantee.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from polycheck._typing import ArrayLike
from polycheck.checking.fcl import check_fcl
from polycheck.checking.native import check_mixed
from polycheck.checking.numba_run import check_native
from polycheck.checking.request import options
from polycheck.checking.result import CheckResult
from polycheck.deadline import Deadline, flag_of
from polycheck.errors import ArgumentError
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import is_native
from polycheck.static import StaticObstacles


def check(
    pred: Predictions,
    plans: EgoPlans,
    times: ArrayLike | None = None,
    plan_time_offset: float = 0.0,
    margin: float = 0.0,
    confidence: float | None = None,
    min_probability: float = 0.0,
    probability: bool = False,
    clearance: bool = True,
    pairs: bool = True,
    detail: bool = False,
    static: Sequence[Any] | StaticObstacles | None = None,
    tol: float = 1e-3,
    clearance_cap: float = 10.0,
    dt: float = 0.1,
    threads: int | None = None,
    backend: str = "numba",
    deadline: Deadline | None = None,
) -> CheckResult:
    r"""Check every ego plan against every predicted actor mode (and static obstacles).

    **Time.** ``t = 0`` is the prediction's reference time; ``plan_time_offset`` = plan clock − prediction
    clock (s). A plan is checked on ``[max(0, start), min(T, end)]`` (each actor slot on the part it covers);
    a plan starting after T raises. A plan with one waypoint is checked at that instant only.

    **Who takes part.** A mode takes part iff ``prob > 0`` and ``prob >= min_probability``. ``collides`` is
    any participating contact; ``first_time`` the earliest over all of them (whatever their
    probabilities), ``actor``/``mode`` the pair attaining it (ties: lowest actor, then lowest mode).
    ``probability`` never changes ``collides``.

    **Contact** means the shapes, each grown by ``margin`` (a Minkowski sum with a disc: equivalently, the
    shapes come within ``2 margin``), overlap; touching counts. With ``confidence = alpha`` every actor's
    footprint becomes ``box ⊕ [±q_x] × [±q_y]`` in its scale frame, ``q = -b(t) ln(1 - alpha)``: per-axis
    central coverage alpha of the Laplace centre, jointly alpha² (independent axes).

    **Continuous time** (``times=None``) is certified. The motion of each plan and actor mode over a time
    interval is bounded conservatively: the reference point lies in the convex hull of the Bernstein
    control points of (x, y) (waypoints: the polyline through the interval's points), the heading within
    ``h`` of a reference heading because every Bernstein control point of (s, c) does (waypoints: exact
    range), so a body point ``q`` stays within ``2 |q| sin(h / 2)`` of its position at the reference
    heading; the swept region is thus inside a box along the reference heading grown by the rotated
    shape. Two swept regions separated along any axis (both reference frames' axes and the centre axis)
    cannot meet during the interval. The broad phase bounds whole 0.5 s slabs (per plan group, per plan,
    per actor mode); surviving pairs advance conservatively — at a clearance lower bound ``c`` (the
    separating-axis gap) nothing can touch for ``c / V`` seconds, ``V`` bounding the relative speed of
    any two points (velocity boxes from the Bernstein hull of the derivatives, heading rate times
    bounding radius, confidence growth) — and where the steps stall, bisect on swept bounds down to
    leaves of ``tol`` seconds tested exactly (separating axes at three instants). Hence:

    - no contact is missed (every excluded interval is proven free);
    - for a true first contact ``t*``, ``first_time ∈ [t* − tol, t*]`` (everything before
      ``first_time`` is proven free; a leaf is reported only with a contact inside it);
    - a leaf whose bounds still touch without a contact at its sample instants is split down to
      ``tol · 2^-20`` and then reported: a graze whose true distance is below ``V · tol · 2^-21``, ``V`` the
      leaf's own bound on the relative speed of the two shapes' points (6e-8 m at 120 m/s with the default
      ``tol``).

    **Where it holds**: finite inputs whose polynomial headings stay defined — ``|(s, c)| >=``
    :data:`~polycheck.checking.request.HEADING_FLOOR` over every checked interval, for every polynomial plan
    and every polynomial mode of an actor that is not a centred disc (a disc's heading never matters, so its
    (s, c) may even vanish); below the floor the check raises ``ValueError`` naming the actor and mode (or
    plan). Heading rates are
    bounded by ``max |c s' - s c'| / min (s^2 + c^2)`` over Bernstein points on pieces refined until the
    denominator's points are within 4x of each other, so fast turns near the floor are bounded, not
    skipped; discs contribute no rotation term at all. Where a slab's Bernstein hull of (s, c) contains the
    origin (the heading is defined but turns by more than pi inside the slab) the swept region uses the
    shape's circumscribed disc, and the slab is counted in ``degenerate_heading_intervals``; contact is
    still decided on the true shape.

    **Discrete time** (``times`` given): exact separating-axis tests at exactly those instants
    (prediction clock), as the peers do.

    **Clearance** (continuous: minimum over the checked interval, to 1 cm; discrete: over the instants) is
    computed only below ``clearance_cap``; +inf beyond; 0 on contact.

    **Probability** (``probability=True``): at each instant of a ``dt`` grid (continuous mode: plus the
    contact instants) the probability that the actor's box (grown by ``margin``, not by ``confidence``)
    overlaps the ego's when its centre is independent Laplace(μ_x, b_x) × Laplace(μ_y, b_y) along the
    scale frame, heading at its mean — the exact integral over the Minkowski region of the two boxes.
    Instants whose tail mass is provably < 1e-6 count as 0. Per (actor, mode) the maximum over time, per
    actor ``Σ_m p_m · max``, per plan ``1 − Π_a (1 − P_a)``: a **lower bound** on the horizon collision
    probability (the maximum over instants of a union probability bounds it from below; modes and actors
    combined as if independent).

    Args:
        pred: the predictions.
        plans: the ego plans.
        times: optional ``(n,)`` instants (s, prediction clock) for a discrete check.
        plan_time_offset: plan clock minus prediction clock (s).
        margin: metres each shape is grown by (>= 0).
        confidence: alpha in (0, 1) or None.
        min_probability: modes below it do not take part.
        probability: compute the collision-probability lower bound.
        clearance: compute the clearance.
        pairs: find every (plan, actor) first contact; False stops each plan at its earliest contact.
        detail: also per (plan, actor, mode) first contact (and probability).
        static: shapely polygons (world frame, convex or not) or :class:`polycheck.static.StaticObstacles`.
        tol: continuous-mode time tolerance (s).
        clearance_cap: metres.
        dt: probability grid step (s).
        threads: at most this many numba threads (None = numba's default, the cores); problems with fewer
            than ``polycheck.checking.numba_run.PARALLEL_MIN_PAIRS`` (plan, actor slot) pairs run serially.
        backend: "numba" (default) or "fcl" (python-fcl reference: discrete at ``times``, continuous by
            conservative advancement, with the same guarantee).
        deadline: optional :class:`polycheck.deadline.Deadline`: the kernels stop between plan groups
            (python-fcl: between pairs) once it expires or is cancelled.

    Raises:
        ValueError / TypeError: bad arguments (named), a plan starting after the horizon, a polynomial
            heading below :data:`polycheck.checking.request.HEADING_FLOOR`.
        polycheck.errors.DeadlineExceeded / polycheck.errors.Cancelled: ``deadline`` stopped the work (no
            partial result).
    """
    started = time.perf_counter()
    flag_of(deadline)  # a deadline that is not a Deadline is a TypeError before any work
    if deadline is not None:
        deadline.check("the check")
    validated = options(
        pred,
        plans,
        times=times,
        plan_time_offset=plan_time_offset,
        margin=margin,
        confidence=confidence,
        min_probability=min_probability,
        probability=probability,
        clearance=clearance,
        pairs=pairs,
        detail=detail,
        static=static,
        tol=tol,
        clearance_cap=clearance_cap,
        dt=dt,
        deadline=deadline,
    )
    del validated["threads"], validated["backend"]
    if backend not in ("numba", "fcl"):
        raise ArgumentError(f"backend = {backend!r}: expected 'numba' or 'fcl'", "backend")
    if backend == "fcl":
        return check_fcl(pred, plans, **validated)
    non_native = pred.derived.non_native  # shapes are immutable: decided once per prediction set
    if non_native is None:
        non_native = (
            [] if pred.boxes_only else [a for a, shape in enumerate(pred.shapes) if not is_native(shape)]
        )
        pred.derived.non_native = non_native
    if non_native:
        return check_mixed(pred, plans, non_native, threads=threads, **validated)
    return check_native(pred, plans, threads=threads, started=started, **validated)


__all__ = ["CheckResult", "check"]
