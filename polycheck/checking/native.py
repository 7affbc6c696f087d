"""Actors the numba kernels do not take natively: python-fcl checks them, numba the rest, one result.

:func:`check_mixed` is what :func:`polycheck.checking.check` runs when a prediction set holds a shape with
a piece of more than :data:`polycheck.shapes.MAX_NATIVE_VERTICES` vertices.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from typing import Any

import numpy as np

from polycheck.checking.fcl import check_fcl
from polycheck.checking.numba_run import check_native
from polycheck.checking.request import options
from polycheck.checking.result import CheckResult
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions


def check_mixed(pred: Predictions, plans: EgoPlans, non_native: Sequence[int], **kwargs: Any) -> CheckResult:
    """``check`` when some actors are not native: numba on the others, python-fcl on these, one result.

    Args:
        pred: the predictions.
        plans: the ego plans.
        non_native: actor indices with a piece of more than 16 vertices (:func:`polycheck.shapes.is_native`).
        **kwargs: the arguments of :func:`polycheck.checking.check` (``times``, ``plan_time_offset``,
            ``margin``, ``confidence``, ``min_probability``, ``probability``, ``clearance``, ``pairs``,
            ``detail``, ``static``, ``tol``, ``clearance_cap``, ``dt``, ``threads``); static obstacles go to
            the numba part.

    Returns:
        One :class:`polycheck.checking.CheckResult` over the original actor indices: earliest contact first,
        ties to the lowest actor, then the lowest mode (static obstacles after every actor, as in the kernel);
        clearance the smaller of the two; probability ``1 - (1 - P_numba)(1 - P_fcl)``.
    """
    started = _time.perf_counter()
    n_plans, n_actors, n_modes = plans.n_plans, pred.n_actors, pred.n_modes
    fallback = sorted({int(a) for a in non_native})
    bad = [a for a in fallback if not 0 <= a < n_actors]
    if bad:
        raise ValueError(f"non_native: actor index {bad[0]} outside [0, {n_actors})")
    native = [a for a in range(n_actors) if a not in set(fallback)]
    kwargs = options(pred, plans, **kwargs)  # a direct call gets check's defaults and validation
    pairs, detail, probability = bool(kwargs["pairs"]), bool(kwargs["detail"]), bool(kwargs["probability"])
    threads = kwargs.pop("threads")
    kwargs.pop("backend")
    r1 = check_native(pred.select(native), plans, threads=threads, **kwargs)
    fcl_kwargs = {k: v for k, v in kwargs.items() if k != "static"}
    r2 = check_fcl(pred.select(fallback), plans, **fcl_kwargs)

    native_idx = np.array(native, dtype=np.int64)
    fallback_idx = np.array(fallback, dtype=np.int64)
    n_obstacles = r1.static_first_time.shape[1]
    first = np.full(n_plans, np.nan)
    actor = np.full(n_plans, -1, dtype=np.int64)
    mode = np.full(n_plans, -1, dtype=np.int64)
    static_idx = np.full(n_plans, -1, dtype=np.int64)
    winner = np.zeros(n_plans, dtype=np.int64)  # 0 none, 1 numba, 2 fcl
    for p in range(n_plans):
        key1 = key2 = None
        if r1.collides[p]:
            a1 = int(native_idx[r1.actor[p]]) if r1.actor[p] >= 0 else n_actors + int(r1.static[p])
            key1 = (float(r1.first_time[p]), a1, int(r1.mode[p]))
        if r2.collides[p]:
            key2 = (float(r2.first_time[p]), int(fallback_idx[r2.actor[p]]), int(r2.mode[p]))
        if key1 is None and key2 is None:
            continue
        winner[p] = 1 if key2 is None or (key1 is not None and key1 < key2) else 2
        if winner[p] == 1:
            first[p] = r1.first_time[p]
            actor[p] = int(native_idx[r1.actor[p]]) if r1.actor[p] >= 0 else -1
            mode[p] = r1.mode[p]
            static_idx[p] = r1.static[p]
        else:
            first[p] = r2.first_time[p]
            actor[p] = int(fallback_idx[r2.actor[p]])
            mode[p] = r2.mode[p]
    pair_first = np.full((n_plans, n_actors), np.nan)
    pair_first[:, native_idx] = r1.pair_first_time
    pair_first[:, fallback_idx] = r2.pair_first_time
    static_first = np.array(r1.static_first_time, copy=True)
    mode_first = None
    if detail:
        mode_first = np.full((n_plans, n_actors, n_modes), np.nan)
        assert r1.pair_mode_first_time is not None and r2.pair_mode_first_time is not None
        mode_first[:, native_idx] = r1.pair_mode_first_time
        mode_first[:, fallback_idx] = r2.pair_mode_first_time
    if not pairs:  # only the plan's earliest pair survives
        for p in range(n_plans):
            keep_actor = actor[p] if winner[p] else -1
            row = np.full(n_actors, np.nan)
            if keep_actor >= 0:
                row[keep_actor] = pair_first[p, keep_actor]
            pair_first[p] = row
            srow = np.full(n_obstacles, np.nan)
            if winner[p] == 1 and static_idx[p] >= 0:
                srow[static_idx[p]] = static_first[p, static_idx[p]]
            static_first[p] = srow
            if mode_first is not None:
                mrow = np.full((n_actors, n_modes), np.nan)
                if keep_actor >= 0:
                    mrow[keep_actor, mode[p]] = mode_first[p, keep_actor, mode[p]]
                mode_first[p] = mrow
    prob = np.full(n_plans, np.nan)
    mode_prob = None
    if probability:
        prob = 1.0 - (1.0 - np.nan_to_num(r1.probability)) * (1.0 - np.nan_to_num(r2.probability))
        if detail and r1.pair_mode_probability is not None and r2.pair_mode_probability is not None:
            mode_prob = np.full((n_plans, n_actors, n_modes), np.nan)
            mode_prob[:, native_idx] = r1.pair_mode_probability
            mode_prob[:, fallback_idx] = r2.pair_mode_probability
    timing = {
        "numba": r1.timing_ms.get("total", math.nan),
        "fcl": r2.timing_ms.get("total", math.nan),
        "total": 1e3 * (_time.perf_counter() - started),
    }
    return CheckResult(
        collides=np.asarray(r1.collides | r2.collides),
        first_time=first,
        actor=actor,
        mode=np.where(actor >= 0, mode, -1),
        static=static_idx,
        probability=prob,
        clearance=np.minimum(r1.clearance, r2.clearance),
        pair_first_time=pair_first,
        static_first_time=static_first,
        pair_mode_first_time=mode_first,
        pair_mode_probability=mode_prob,
        degenerate_heading_intervals=r1.degenerate_heading_intervals + r2.degenerate_heading_intervals,
        integrals=r1.integrals + r2.integrals,
        actor_ids=pred.ids,
        timing_ms=timing,
    )


__all__ = ["check_mixed"]
