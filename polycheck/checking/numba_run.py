"""The numba engine of :func:`polycheck.checking.check`: scene, buffers, threads, the kernel phases.

The only module of the package that runs the kernels (:mod:`polycheck.kernels`). It takes arguments that
:func:`polycheck.checking.request.validate` has checked, and actors whose shapes are all native
(:func:`polycheck.shapes.is_native`); :mod:`polycheck.checking.native` splits the others off.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from polycheck._typing import NDArrayFloat, NDArrayInt
from polycheck.checking.request import located_scalar, require_scales, threads_of
from polycheck.checking.result import CheckResult
from polycheck.deadline import Deadline, flag_of
from polycheck.errors import ArgumentError
from polycheck.kernels._layout import SMC
from polycheck.kernels.work import Instants, Options, Probability, Slabs, Verdicts
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.scene import Scene, build_scene, plan_groups
from polycheck.static import StaticObstacles

#: Default length of the broad phase's time slabs (s).
SLAB_SECONDS = 0.5
#: Below this many (plan, actor slot) pairs the kernels run serially whatever ``threads`` says.
PARALLEL_MIN_PAIRS = 20_000
#: Instants whose collision probability is provably below this count as 0.
PROBABILITY_FLOOR = 1e-6


def check_native(
    pred: Predictions,
    plans: EgoPlans,
    *,
    times: NDArrayFloat | None,
    plan_time_offset: float,
    margin: float,
    confidence: float | None,
    min_probability: float,
    probability: bool,
    clearance: bool,
    pairs: bool,
    detail: bool,
    static: Sequence[Any] | StaticObstacles | None,
    tol: float,
    clearance_cap: float,
    dt: float,
    deadline: Deadline | None,
    threads: int | None,
    started: float | None = None,
) -> CheckResult:
    """:func:`polycheck.checking.check` of native actors with validated arguments (see ``check``).

    Args:
        pred, plans: the predictions (every shape native) and the plans.
        times ... deadline: as :func:`polycheck.checking.request.validate` returns them / as ``check``
            takes them.
        threads: at most this many numba threads (None: the cores).
        started: ``time.perf_counter()`` when the check began (the ``prepare`` / ``total`` timings).

    Raises:
        ValueError: ``confidence`` / ``probability`` with a participating mode without scales, ``dt``.
        polycheck.errors.DeadlineExceeded / polycheck.errors.Cancelled: ``deadline`` stopped the work.
    """
    from polycheck.static import static_pieces

    started = time.perf_counter() if started is None else started
    stop = flag_of(deadline)
    offset, conf, minp = plan_time_offset, confidence, min_probability
    pieces, owner = static_pieces(static)
    kappa = 0.0 if conf is None else -math.log1p(-conf)
    require_scales(pred, minp, conf is not None, probability)
    scene = build_scene(pred, plans, offset, minp, pieces, kappa)
    n_threads = threads_of(threads)
    timing: dict[str, float] = {"prepare": 1e3 * (time.perf_counter() - started)}
    step = located_scalar("dt", dt)
    if probability and not step > 0:
        raise ArgumentError(f"dt = {step!r}: expected > 0 seconds", "dt")
    result = _run(
        scene,
        plans,
        offset,
        times,
        margin,
        tol,
        pairs,
        detail,
        clearance,
        clearance_cap,
        n_threads,
        timing,
        owner,
        pred.prob.copy() if probability else None,  # writable: numba types read-only arrays apart
        step,
        stop,
    )
    if deadline is not None:
        deadline.check("the check")  # a stopped kernel leaves partial results: never return them
    result.actor_ids = pred.ids
    timing["total"] = 1e3 * (time.perf_counter() - started)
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

    from polycheck.kernels import bounds as bk
    from polycheck.kernels import clearance as ck_
    from polycheck.kernels import contact as ct

    n_plans, n_actors, n_static, n_modes = scene.n_plans, scene.n_actors, scene.n_static, scene.n_modes
    n_all = n_actors + n_static
    out = Verdicts.empty(n_plans, n_all, n_modes, detail)
    opts = Options.of(
        n_modes,
        margin,
        tol=tol,
        pairs=pairs,
        detail=detail,
        clearance=clearance,
        cap=cap,
        floor=PROBABILITY_FLOOR,
    )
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
            cached = plans.derived.interleave
            if cached is not None and cached[0] is groups and cached[1] == n_threads:
                groups, order = cached[2], cached[3]
            else:
                key = groups
                groups, order = _interleave_groups(groups, order, n_threads)
                plans.derived.interleave = (key, n_threads, groups, order)
        previous = numba.get_num_threads() if parallel else 0
        if parallel:  # the serial kernels never start numba's threading layer
            numba.set_num_threads(n_threads)
        try:
            t0 = _time.perf_counter()
            n_slots = n_all * n_modes
            degenerate_bounds = 0
            if instants is None or mode_prob is not None:
                slabs = Slabs.zeros(edges, n_plans, n_slots)
                # the slab bounds (a discrete check without probability never reads them), with the
                # conversion matrices shared by the slots on the prediction's own horizon (most of them)
                mats = _slab_matrices(edges, scene.poly_horizon, scene.arrays[SMC].shape[1] // 10)
                if (clearance and instants is None) or mode_prob is not None:
                    # clearance and probability read every bound: compute them all
                    bounds = bk.slab_bounds_parallel if parallel else bk.slab_bounds_serial
                    degenerate_bounds = bounds(scene.arrays, slabs, margin, mats, scene.poly_horizon)
                    slabs.edone[:] = True
                else:
                    # the contact search alone: cheap boxes, full bounds only where a plan group reaches
                    needed = np.zeros((n_slots, n_slabs), dtype=np.bool_)
                    lazy = bk.lazy_bounds_parallel if parallel else bk.lazy_bounds_serial
                    args = (scene.arrays, slabs, margin, mats, scene.poly_horizon, groups, order, needed)
                    degenerate_bounds = lazy(*args)
                timing["bounds"] = 1e3 * (_time.perf_counter() - t0)
            if instants is None:
                total_degenerate += degenerate_bounds
                t1 = _time.perf_counter()
                kernel = ct.contact_parallel if parallel else ct.contact_serial
                kernel(scene.arrays, groups, order, opts, slabs, out, stop)
                timing["kernel"] = 1e3 * (_time.perf_counter() - t1)
                if clearance:
                    t2 = _time.perf_counter()
                    ck = ck_.clearance_parallel if parallel else ck_.clearance_serial
                    ck(scene.arrays, groups, order, opts, slabs, out, stop)
                    timing["clearance"] = 1e3 * (_time.perf_counter() - t2)
            else:
                from polycheck.kernels import discrete

                inst = Instants.empty(instants, n_plans, n_slots, discrete.CHUNK)
                kernel_d = discrete.discrete_parallel if parallel else discrete.discrete_serial
                t0 = _time.perf_counter()
                kernel_d(scene.arrays, groups, order, opts, inst, out, stop)
                timing["kernel"] = 1e3 * (_time.perf_counter() - t0)
            if mode_prob is not None:
                from polycheck.kernels import probability as pk

                t3 = _time.perf_counter()
                if instants is None:  # a dt grid; the contact instants are added per pair
                    grid = np.arange(0.0, horizon + 1e-9, dt)
                    contact = out.pair_first.copy()
                else:
                    grid = np.ascontiguousarray(instants)
                    contact = np.full((n_plans, n_all), np.inf)
                grid_lo = np.searchsorted(grid, edges[:-1], side="left").astype(np.int64)
                grid_hi = np.searchsorted(grid, edges[1:], side="left").astype(np.int64)
                grid_hi[-1] = np.searchsorted(grid, edges[-1], side="right")
                prob = Probability(
                    grid, grid_lo, grid_hi, contact, np.ones((n_slots, n_slabs)), slot_prob, integrals
                )
                kernel_p = pk.probability_parallel if parallel else pk.probability_serial
                kernel_p(scene.arrays, groups, order, opts, slabs, prob, stop)
                timing["probability"] = 1e3 * (_time.perf_counter() - t3)
        finally:
            if parallel:
                numba.set_num_threads(previous)
    elif clearance:
        out.clear[:] = np.inf
    first, first_actor, first_mode, pair_first, mode_first, degenerate, clear = out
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


__all__ = ["PARALLEL_MIN_PAIRS", "PROBABILITY_FLOOR", "SLAB_SECONDS", "check_native"]
