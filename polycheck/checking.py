"""``check``: per ego plan, whether it collides, when first, with whom, how likely and how close.

See :func:`check` for the semantics and the continuous-time guarantee.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from polycheck._typing import ArrayLike, NDArrayBool, NDArrayFloat, NDArrayInt
from polycheck._validation import as_float_array, as_scalar
from polycheck.deadline import Deadline, flag_of
from polycheck.errors import ArgumentError
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.scene import Scene, build_scene, plan_groups
from polycheck.shapes import is_native
from polycheck.static import StaticObstacles

#: Default length of the broad phase's time slabs (s).
SLAB_SECONDS = 0.5
#: Below this many (plan, actor slot) pairs the kernels run serially whatever ``threads`` says.
PARALLEL_MIN_PAIRS = 20_000
#: Instants whose collision probability is provably below this count as 0.
PROBABILITY_FLOOR = 1e-6
#: Every polynomial mode's (and polynomial plan's) ``|(s, c)|`` must stay at or above this over its checked
#: interval, unless its shape is a centred disc (whose heading never matters): below it the heading is
#: (nearly) undefined, and the check refuses the input rather than answer outside its guarantee. Half the
#: floor :func:`polycheck.fit` keeps on its samples (``(s, c)`` about unit length, as sin and cos).
HEADING_FLOOR = 5e-3


@dataclass
class CheckResult:
    """Per-plan verdicts of :func:`check`. Times are seconds on the prediction clock (t = 0 = reference).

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


def _threads(threads: int | None) -> int:
    import numba

    cores = int(getattr(numba.config, "NUMBA_NUM_THREADS"))  # noqa: B009  (no stubs; reading it starts no threads)
    if threads is None:  # numba's default: the cores
        return cores
    if not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads = {threads!r}: expected a positive int or None")
    return min(threads, cores)


def _validate(
    pred: Any,
    plans: Any,
    times: ArrayLike | None,
    plan_time_offset: float,
    margin: float,
    confidence: float | None,
    min_probability: float,
    tol: float,
    clearance_cap: float,
) -> tuple[NDArrayFloat | None, float, float, float | None, float, float, float]:
    if not isinstance(pred, Predictions):
        raise TypeError(f"pred: expected polycheck.Predictions, got {type(pred).__name__}")
    if not isinstance(plans, EgoPlans):
        raise TypeError(f"plans: expected polycheck.EgoPlans, got {type(plans).__name__}")
    offset = as_scalar("plan_time_offset", plan_time_offset)
    m = as_scalar("margin", margin)
    if m < 0:
        raise ValueError(f"margin = {m!r}: expected >= 0 (metres)")
    conf = None
    if confidence is not None:
        conf = as_scalar("confidence", confidence)
        if not 0.0 < conf < 1.0:
            raise ValueError(f"confidence = {conf!r}: expected 0 < alpha < 1")
    minp = as_scalar("min_probability", min_probability)
    if not 0.0 <= minp <= 1.0:
        raise ValueError(f"min_probability = {minp!r}: expected a probability in [0, 1]")
    tolerance = as_scalar("tol", tol)
    if not tolerance > 0:
        raise ValueError(f"tol = {tolerance!r}: expected > 0 seconds")
    cap = as_scalar("clearance_cap", clearance_cap) if math.isfinite(float(clearance_cap)) else math.inf
    if not cap > 0:
        raise ValueError(f"clearance_cap = {cap!r}: expected > 0 metres")
    instants = None
    if times is not None:
        instants = np.atleast_1d(as_float_array("times", times))
        if instants.ndim != 1 or instants.shape[0] == 0:
            raise ValueError(f"times: expected a non-empty shape (n,), got {instants.shape}")
        steps = np.diff(instants)
        if (steps <= 0).any():
            i = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise ValueError(f"times[{i}] = {float(instants[i])!r}: expected strictly increasing instants")
    _check_heading_floor(pred, plans)
    starts = plans._start + offset
    late = starts > pred.horizon + 1e-9
    if late.any():
        p = int(np.flatnonzero(late)[0])
        raise ValueError(
            f"plans: plan {p} starts at {float(starts[p])!r} s on the prediction clock, after the horizon "
            f"{pred.horizon} s (plan_time_offset = {offset})"
        )
    return instants, offset, m, conf, minp, tolerance, cap


def _floor_witness(
    coef: NDArrayFloat, lo: NDArrayFloat, hi: NDArrayFloat
) -> tuple[NDArrayFloat, NDArrayFloat]:
    from polycheck.kernels.motion import heading_floor_witness

    n = coef.shape[0]
    tau, ratio = np.full(n, np.nan), np.full(n, np.nan)
    if n:
        heading_floor_witness(
            np.ascontiguousarray(coef, dtype=np.float64),
            np.ascontiguousarray(lo, dtype=np.float64),
            np.ascontiguousarray(hi, dtype=np.float64),
            HEADING_FLOOR,
            tau,
            ratio,
        )
    return tau, ratio


def _check_heading_floor(pred: Predictions, plans: EgoPlans) -> None:
    """Refuse polynomial modes and plans whose heading is (nearly) undefined (:data:`HEADING_FLOOR`).

    Checked once per object (both are immutable): over each mode's validity inside ``[0, T]`` (discs
    excepted) and each polynomial plan's whole horizon.
    """
    from polycheck.shapes import is_rotation_invariant

    if not getattr(pred, "_heading_floor_ok", False):
        turning = np.array([not is_rotation_invariant(s) for s in pred.shapes], dtype=bool)
        rows = np.argwhere((pred._kind == 0) & (pred._prob > 0) & turning[:, None])
        if rows.size:
            a, m = rows[:, 0], rows[:, 1]
            T = pred._poly_horizon[a, m]
            lo = np.maximum(pred._start[a, m], 0.0) / T
            hi = np.minimum(pred._end[a, m], pred.horizon) / T
            tau, norm = _floor_witness(pred._mean[a, m], lo, np.maximum(hi, lo))
            bad = np.flatnonzero(np.isfinite(tau))
            if bad.size:
                i = int(bad[0])
                raise ArgumentError(
                    f"pred: actor {int(a[i])} ({pred.ids[int(a[i])]!r}) mode {int(m[i])}: |(s, c)| = "
                    f"{float(norm[i]):.3g} at t = {float(tau[i] * T[i]):.6g} s, below the heading floor "
                    f"{HEADING_FLOOR:g} (the heading is undefined there; a disc shape needs none)",
                    "pred",
                    (int(a[i]), int(m[i])),
                )
        pred._heading_floor_ok = True  # type: ignore[attr-defined]
    if not getattr(plans, "_heading_floor_ok", False):
        rows_p = np.flatnonzero(plans._kind == 0)
        if rows_p.size:
            zeros, ones = np.zeros(rows_p.size), np.ones(rows_p.size)
            tau, norm = _floor_witness(plans._mean[rows_p], zeros, ones)
            bad = np.flatnonzero(np.isfinite(tau))
            if bad.size:
                i = int(bad[0])
                p = int(rows_p[i])
                raise ArgumentError(
                    f"plans: plan {p}: |(s, c)| = {float(norm[i]):.3g} at t = "
                    f"{float(tau[i] * plans._poly_horizon[p]):.6g} s (plan clock), below the heading floor "
                    f"{HEADING_FLOOR:g} (the heading is undefined there)",
                    "plans",
                    (p,),
                )
        plans._heading_floor_ok = True  # type: ignore[attr-defined]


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
    :data:`HEADING_FLOOR` over every checked interval, for every polynomial plan and every polynomial mode
    of an actor that is not a centred disc (a disc's heading never matters, so its (s, c) may even vanish);
    below the floor the check raises ``ValueError`` naming the actor and mode (or plan). Heading rates are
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
            than ``PARALLEL_MIN_PAIRS`` (plan, actor slot) pairs run serially.
        backend: "numba" (default) or "fcl" (python-fcl reference: discrete at ``times``, continuous by
            conservative advancement, with the same guarantee).
        deadline: optional :class:`polycheck.deadline.Deadline`: the kernels stop between plan groups
            (python-fcl: between pairs) once it expires or is cancelled.

    Raises:
        ValueError / TypeError: bad arguments (named), a plan starting after the horizon, a polynomial
            heading below :data:`HEADING_FLOOR`.
        polycheck.errors.DeadlineExceeded / polycheck.errors.Cancelled: ``deadline`` stopped the work (no
            partial result).
    """
    import time as _time

    started = _time.perf_counter()
    stop = flag_of(deadline)
    if deadline is not None:
        deadline.check("the check")
    instants, offset, m, conf, minp, tolerance, cap = _validate(
        pred, plans, times, plan_time_offset, margin, confidence, min_probability, tol, clearance_cap
    )
    if backend not in ("numba", "fcl"):
        raise ValueError(f"backend = {backend!r}: expected 'numba' or 'fcl'")
    # the validated arguments, as both python-fcl routes take them
    validated: dict[str, Any] = {
        "times": instants,
        "plan_time_offset": offset,
        "margin": m,
        "confidence": conf,
        "min_probability": minp,
        "probability": probability,
        "clearance": clearance,
        "pairs": pairs,
        "detail": detail,
        "static": static,
        "tol": tolerance,
        "clearance_cap": cap,
        "dt": dt,
        "deadline": deadline,
    }
    if backend == "fcl":
        from polycheck.fcl_backend import check_fcl

        return check_fcl(pred, plans, **validated)
    non_native = getattr(pred, "_non_native", None)  # shapes are immutable: decided once per prediction set
    if non_native is None:
        non_native = [a for a, shape in enumerate(pred.shapes) if not is_native(shape)]
        pred._non_native = non_native  # type: ignore[attr-defined]
    if non_native:
        from polycheck.fcl_backend import check_mixed

        return check_mixed(pred, plans, non_native, threads=threads, **validated)
    from polycheck.static import static_pieces

    pieces, owner = static_pieces(static)
    kappa = 0.0 if conf is None else -math.log1p(-conf)
    if conf is not None:
        part = pred.participating(minp) & ~pred._has_scale
        if part.any():
            a, mode = (int(i) for i in np.argwhere(part)[0])
            raise ValueError(
                f"confidence: actor {a} ({pred.ids[a]!r}) mode {mode} has no scales (log_scale/scales)"
            )
    if probability:
        part = pred.participating(minp) & ~pred._has_scale
        if part.any():
            a, mode = (int(i) for i in np.argwhere(part)[0])
            raise ValueError(
                f"probability: actor {a} ({pred.ids[a]!r}) mode {mode} has no scales (log_scale/scales)"
            )
    scene = build_scene(pred, plans, offset, minp, pieces, kappa)
    n_threads = _threads(threads)
    timing: dict[str, float] = {"prepare": 1e3 * (_time.perf_counter() - started)}
    step = as_scalar("dt", dt)
    if probability and not step > 0:
        raise ValueError(f"dt = {step!r}: expected > 0 seconds")
    result = _run(
        scene,
        plans,
        offset,
        instants,
        m,
        tolerance,
        pairs,
        detail,
        clearance,
        cap,
        n_threads,
        timing,
        owner,
        pred._prob if probability else None,
        step,
        stop,
    )
    if deadline is not None:
        deadline.check("the check")  # a stopped kernel leaves partial results: never return them
    result.actor_ids = pred.ids
    timing["total"] = 1e3 * (_time.perf_counter() - started)
    result.timing_ms = timing
    return result


_MATRICES: dict[tuple[bytes, float, int], NDArrayFloat] = {}


def _slab_matrices(edges: NDArrayFloat, horizon: float, size: int) -> NDArrayFloat:
    """:func:`polycheck.kernels.motion.bernstein_matrices`, kept for the next call with the same slabs.

    A planner checks the same horizon every cycle; the matrices only depend on it (the kernels read them).
    """
    key = (edges.tobytes(), horizon, size)
    mats = _MATRICES.get(key)
    if mats is None:
        from polycheck.kernels.motion import bernstein_matrices

        if len(_MATRICES) >= 32:
            _MATRICES.clear()
        mats = bernstein_matrices(edges, horizon, size)
        _MATRICES[key] = mats
    return mats


def _interleave_groups(
    groups: NDArrayInt, order: NDArrayInt, n_threads: int
) -> tuple[NDArrayInt, NDArrayInt]:
    """Reorder the plan groups so that numba's static ``prange`` blocks get comparable work.

    Groups are spatially sorted, so neighbouring groups cost alike (those near the traffic much more);
    ``prange`` hands each thread one contiguous block. Thread r gets groups r, r + T, r + 2T, ...
    """
    n_groups = groups.shape[0] - 1
    sequence = [g for r in range(n_threads) for g in range(r, n_groups, n_threads)]
    sizes = np.diff(groups)[sequence]
    new_groups = np.zeros(n_groups + 1, dtype=np.int64)
    new_groups[1:] = np.cumsum(sizes)
    new_order = np.concatenate([order[groups[g] : groups[g + 1]] for g in sequence]) if sequence else order
    return new_groups, np.ascontiguousarray(new_order, dtype=np.int64)


def _run(
    scene: Scene,
    plans: EgoPlans,
    offset: float,
    instants: NDArrayFloat | None,
    margin: float,
    tol: float,
    pairs: bool,
    detail: bool,
    clearance: bool,
    cap: float,
    n_threads: int,
    timing: dict[str, float],
    owner: list[int],
    mode_prob: NDArrayFloat | None,
    dt: float,
    stop: NDArrayInt,
) -> CheckResult:
    import time as _time

    import numba

    from polycheck.kernels import collide

    n_plans, n_actors, n_static, n_modes = scene.n_plans, scene.n_actors, scene.n_static, scene.n_modes
    n_all = n_actors + n_static
    first = np.full(n_plans, np.inf)
    first_actor = np.full(n_plans, -1, dtype=np.int64)
    first_mode = np.full(n_plans, -1, dtype=np.int64)
    pair_first = np.full((n_plans, max(n_all, 0)), np.inf)
    mode_first = np.full((n_plans, n_all, n_modes) if detail else (1, 1, 1), np.inf)
    degenerate = np.zeros(n_plans, dtype=np.int64)
    clear = np.full(n_plans, np.nan)
    slot_prob = np.zeros((n_plans, n_all * n_modes) if mode_prob is not None else (1, 1))
    integrals = np.zeros(n_plans, dtype=np.int64)
    total_degenerate = 0
    if n_plans and n_all:
        horizon = scene.horizon
        n_slabs = max(1, math.ceil(horizon / SLAB_SECONDS - 1e-9))
        edges = np.minimum(np.arange(n_slabs + 1) * SLAB_SECONDS, horizon)
        edges[-1] = horizon
        groups, order = plan_groups(plans, offset)
        # threads are a maximum: below PARALLEL_MIN_PAIRS (plan, slot) pairs the parallel regions'
        # fork/join (~0.05-0.1 ms each on these machines) costs more than it saves
        parallel = n_threads > 1 and n_plans * n_all * n_modes >= PARALLEL_MIN_PAIRS
        if parallel:  # kept on the plans, as the grouping is: a planner re-checks the same plans
            cached = getattr(plans, "_interleave_cache", None)
            if cached is not None and cached[0] is groups and cached[1] == n_threads:
                groups, order = cached[2], cached[3]
            else:
                key = groups
                groups, order = _interleave_groups(groups, order, n_threads)
                plans._interleave_cache = (key, n_threads, groups, order)  # type: ignore[attr-defined]
        previous = numba.get_num_threads() if parallel else 0
        if parallel:  # the serial kernels never start numba's threading layer
            numba.set_num_threads(n_threads)
        try:
            t0 = _time.perf_counter()
            from polycheck.kernels.motion import BOUND_SIZE

            n_slots = n_all * n_modes
            degenerate_bounds = 0
            if instants is None or mode_prob is not None:
                # the slab bounds: a discrete check without probability never reads them
                ebound = np.zeros((n_plans, n_slabs, BOUND_SIZE))
                eaabb = np.zeros((n_plans, n_slabs, 4))
                sbound = np.zeros((n_slots, n_slabs, BOUND_SIZE))
                saabb = np.zeros((n_slots, n_slabs, 4))
                srect = np.zeros((n_slots, n_slabs, 4))
                srate = np.zeros((n_slots, n_slabs))
                svalid = np.zeros((n_slots, n_slabs), dtype=np.bool_)
                evalid = np.zeros((n_plans, n_slabs), dtype=np.bool_)
                edone = np.zeros((n_plans, n_slabs), dtype=np.bool_)
                # shared conversion matrices for the slots on the prediction's own horizon (most of them)
                mats = _slab_matrices(edges, scene.poly_horizon, scene.arrays[10].shape[1] // 10)
                if (clearance and instants is None) or mode_prob is not None:
                    # clearance and probability read every bound: compute them all
                    bounds = collide.slab_bounds_parallel if parallel else collide.slab_bounds_serial
                    degenerate_bounds = bounds(
                        scene.arrays,
                        edges,
                        margin,
                        mats,
                        scene.poly_horizon,
                        ebound,
                        eaabb,
                        sbound,
                        saabb,
                        srect,
                        srate,
                        svalid,
                        evalid,
                    )
                    edone[:] = True
                else:
                    # the contact search alone: cheap boxes, full bounds only where a plan group reaches
                    needed = np.zeros((n_slots, n_slabs), dtype=np.bool_)
                    lazy = collide.lazy_bounds_parallel if parallel else collide.lazy_bounds_serial
                    degenerate_bounds = lazy(
                        scene.arrays,
                        edges,
                        margin,
                        mats,
                        scene.poly_horizon,
                        groups,
                        order,
                        eaabb,
                        evalid,
                        sbound,
                        saabb,
                        srect,
                        srate,
                        svalid,
                        needed,
                    )
                timing["bounds"] = 1e3 * (_time.perf_counter() - t0)
            if instants is None:
                total_degenerate += degenerate_bounds
                t1 = _time.perf_counter()
                kernel = collide.contact_parallel if parallel else collide.contact_serial
                kernel(
                    scene.arrays,
                    edges,
                    groups,
                    order,
                    n_modes,
                    margin,
                    tol,
                    tol * 2.0**-20,
                    pairs,
                    detail,
                    ebound,
                    eaabb,
                    sbound,
                    saabb,
                    srect,
                    srate,
                    svalid,
                    evalid,
                    edone,
                    first,
                    first_actor,
                    first_mode,
                    pair_first,
                    mode_first,
                    degenerate,
                    stop,
                )
                timing["kernel"] = 1e3 * (_time.perf_counter() - t1)
                if clearance:
                    t2 = _time.perf_counter()
                    ck = collide.clearance_parallel if parallel else collide.clearance_serial
                    ck(
                        scene.arrays,
                        edges,
                        groups,
                        order,
                        margin,
                        cap,
                        first,
                        ebound,
                        eaabb,
                        sbound,
                        saabb,
                        srect,
                        srate,
                        svalid,
                        evalid,
                        clear,
                        stop,
                    )
                    timing["clearance"] = 1e3 * (_time.perf_counter() - t2)
            else:
                from polycheck.kernels import discrete

                n_t = instants.shape[0]
                n_chunks = max(1, -(-n_t // discrete.CHUNK))
                n_slots = n_all * n_modes
                # the kernel writes every entry it reads of these (poses and flags where the mover is
                # active, every chunk box), except the confidence rectangles: zero unless confident
                epose = np.empty((n_plans, n_t, 4))
                eok = np.empty((n_plans, n_t), dtype=np.bool_)
                chunk_eaabb = np.empty((n_plans, n_chunks, 4))
                spose = np.empty((n_slots, n_t, 4))
                sok = np.empty((n_slots, n_t), dtype=np.bool_)
                sdefined = np.empty((n_slots, n_t), dtype=np.bool_)
                chunk_srect = np.zeros((n_slots, n_t, 2))
                chunk_saabb = np.empty((n_slots, n_chunks, 4))
                kernel_d = discrete.discrete_parallel if parallel else discrete.discrete_serial
                t0 = _time.perf_counter()
                kernel_d(
                    scene.arrays,
                    np.ascontiguousarray(instants),
                    groups,
                    order,
                    n_modes,
                    margin,
                    pairs,
                    detail,
                    clearance,
                    cap,
                    epose,
                    eok,
                    chunk_eaabb,
                    spose,
                    sok,
                    sdefined,
                    chunk_srect,
                    chunk_saabb,
                    first,
                    first_actor,
                    first_mode,
                    pair_first,
                    mode_first,
                    degenerate,
                    clear,
                    stop,
                )
                timing["kernel"] = 1e3 * (_time.perf_counter() - t0)
            if mode_prob is not None:
                from polycheck.kernels import probability as pk

                t3 = _time.perf_counter()
                if instants is None:  # a dt grid; the contact instants are added per pair
                    grid = np.arange(0.0, horizon + 1e-9, dt)
                    contact = pair_first.copy()
                else:
                    grid = np.ascontiguousarray(instants)
                    contact = np.full((n_plans, n_all), np.inf)
                grid_lo = np.searchsorted(grid, edges[:-1], side="left").astype(np.int64)
                grid_hi = np.searchsorted(grid, edges[1:], side="left").astype(np.int64)
                grid_hi[-1] = np.searchsorted(grid, edges[-1], side="right")
                smax = np.ones((n_slots, n_slabs))
                kernel_p = pk.probability_parallel if parallel else pk.probability_serial
                kernel_p(
                    scene.arrays,
                    groups,
                    order,
                    edges,
                    grid,
                    grid_lo,
                    grid_hi,
                    margin,
                    PROBABILITY_FLOOR,
                    contact,
                    sbound,
                    svalid,
                    evalid,
                    eaabb,
                    smax,
                    slot_prob,
                    integrals,
                    stop,
                )
                timing["probability"] = 1e3 * (_time.perf_counter() - t3)
        finally:
            if parallel:
                numba.set_num_threads(previous)
    elif clearance:
        clear[:] = np.inf
    total_degenerate += int(degenerate.sum())
    if not clearance:
        clear[:] = np.nan
    collides = np.isfinite(first)
    if not pairs:  # only the plan's earliest pair is reported
        rows = np.flatnonzero(collides)
        kept = pair_first[rows, first_actor[rows]]
        pair_first = np.full_like(pair_first, np.inf)
        pair_first[rows, first_actor[rows]] = kept
        if detail:
            kept3 = mode_first[rows, first_actor[rows], first_mode[rows]]
            mode_first = np.full_like(mode_first, np.inf)
            mode_first[rows, first_actor[rows], first_mode[rows]] = kept3
    n_obstacles = max(owner) + 1 if owner else 0
    static_first = np.full((n_plans, n_obstacles), np.inf)
    if owner:
        is_static = first_actor >= n_actors
        owner_arr = np.array([*owner, -1], dtype=np.int64)
        static_idx = np.where(is_static, owner_arr[np.clip(first_actor - n_actors, 0, None)], -1)
        for piece, obstacle in enumerate(owner):
            static_first[:, obstacle] = np.minimum(static_first[:, obstacle], pair_first[:, n_actors + piece])
        actor = np.where(is_static, -1, first_actor)
        mode = np.where(collides & ~is_static, first_mode, -1)
    else:  # no static obstacle: the kernel's arrays are the answer
        static_idx = np.full(n_plans, -1, dtype=np.int64)
        actor = first_actor
        mode = np.where(collides, first_mode, -1)

    def nan_inf(x: NDArrayFloat) -> NDArrayFloat:
        x = np.array(x, dtype=np.float64)  # a fresh array: never a view of the kernel's buffers
        x[np.isinf(x)] = np.nan
        return x

    plan_prob = np.full(n_plans, np.nan)
    pm_prob = None
    if mode_prob is not None:
        per_mode = slot_prob[:, : n_actors * n_modes].reshape(n_plans, n_actors, n_modes)
        per_actor = np.minimum(np.einsum("pam,am->pa", per_mode, mode_prob), 1.0)
        # static obstacles are certain: a contact with one makes the plan's probability 1
        static_hit = np.isfinite(static_first).any(axis=1) if n_obstacles else np.zeros(n_plans, dtype=bool)
        plan_prob = np.where(static_hit, 1.0, 1.0 - np.prod(1.0 - per_actor, axis=1))
        if detail:
            pm_prob = per_mode

    return CheckResult(
        collides=collides,
        first_time=nan_inf(first),
        actor=actor,
        mode=mode,
        static=static_idx,
        probability=plan_prob,
        clearance=clear,
        pair_first_time=nan_inf(pair_first[:, :n_actors]),
        static_first_time=nan_inf(static_first),
        pair_mode_first_time=nan_inf(mode_first[:, :n_actors]) if detail else None,
        pair_mode_probability=pm_prob,
        degenerate_heading_intervals=total_degenerate,
        integrals=int(integrals.sum()),
    )
