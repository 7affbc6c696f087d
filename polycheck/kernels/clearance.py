"""The clearance of every plan: the minimum distance to any participating actor slot over the checked
interval (to 1 cm), by branch and bound on the slab bounds, below a cap.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from polycheck._typing import NDArrayFloat
from polycheck.kernels._common import (
    INF,
    STACK,
    buffers,
    clearance_at,
    hull_arrays,
    interval_gap,
    pair_speed,
    plan_arrays,
    slot_arrays,
    width,
)
from polycheck.kernels._layout import (
    KAPPA,
)
from polycheck.kernels.geometry import (
    box_distance,
    box_gap,
)
from polycheck.kernels.motion import (
    bound_gap,
    mover_pose,
    relative_speed_bound,
    spin_speed,
)

#: Branch-and-bound nodes the clearance may spend per (plan, slot, slab) before it settles for a lower bound.
CLEARANCE_NODES = 4096


@njit(cache=True, nogil=True)
def _box_clearance(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    emi,
    emf,
    emc,
    emw,
    ecore,
    smi,
    smf,
    smc,
    smw,
    abox,
    act: int,
    p: int,
    j: int,
    t: float,
    ep: NDArrayFloat,
    sp: NDArrayFloat,
) -> tuple[float, float, float, float]:
    """Exact clearance of a plain box actor (no margin, no confidence region) at t, with the best
    separating-axis gap and its axis ``(distance, gap, ex, ey)``; distance -1 when the slot's heading is
    undefined at t (the caller then takes the general path)."""
    mover_pose(emi, emf, emc, emw, p, t, ep)
    if not mover_pose(smi, smf, smc, smw, j, t, sp):
        return -1.0, 0.0, 1.0, 0.0
    off = 0.5 * (ecore[p, 0, 0] + ecore[p, 1, 0])
    cx = ep[0] + ep[2] * off
    cy = ep[1] + ep[3] * off
    h = 0.5 * (ecore[p, 0, 0] - ecore[p, 1, 0])
    w = ecore[p, 0, 1]
    gap, ex, ey = box_gap(cx, cy, ep[2], ep[3], h, w, sp[0], sp[1], sp[2], sp[3], abox[act, 0], abox[act, 1])
    if gap <= 0.0:
        return 0.0, gap, ex, ey
    dist = box_distance(cx, cy, ep[2], ep[3], h, w, sp[0], sp[1], sp[2], sp[3], abox[act, 0], abox[act, 1])
    return dist, gap, ex, ey


@njit(cache=True, nogil=True)
def _clearance_group(scene, g, groups, order, opts, slabs, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Minimum clearance over the checked interval per plan of group g, to 1 cm, below ``cap``.

    Branch and bound over time per (plan, slot): an interval's lower bound is the larger of the
    swept-region separation and ``c(mid) - V w / 2`` (clearance cannot shrink faster than the relative
    speed bound V); the upper bound is the best exact clearance found so far. Plans with a contact get 0.
    """
    margin, cap = opts.margin, opts.cap
    edges, ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid, _ = slabs
    first, clear = out.first, out.clear
    emi, emf, emc, emw, ecore, erho, estart, eend = plan_arrays(scene)
    smi, smf, smc, smw, sact, sstart, send = slot_arrays(scene)
    ahull, ahull_n, ahull_r, acrho, abox = hull_arrays(scene)
    plain = scene[KAPPA] == 0.0 and margin == 0.0
    n_slabs = edges.shape[0] - 1
    n_slots = sact.shape[0]
    buf = buffers(width(scene))
    ep, sp = buf[11], buf[4]
    lo_stack = np.empty(STACK)
    hi_stack = np.empty(STACK)
    lb_stack = np.empty(STACK)
    n_cand_max = n_slabs * n_slots
    cand_k = np.empty(n_cand_max, dtype=np.int64)
    cand_j = np.empty(n_cand_max, dtype=np.int64)
    cand_lb = np.empty(n_cand_max)
    for gi in range(groups[g], groups[g + 1]):
        p = order[gi]
        if first[p] < INF:
            clear[p] = 0.0
            continue
        # candidates (slab, slot) with their AABB-distance lower bound, nearest first: the best
        # clearance found early prunes most of the rest
        n_cand = 0
        for k in range(n_slabs):
            if not evalid[p, k]:
                continue
            for j in range(n_slots):
                if not svalid[j, k]:
                    continue
                dx = max(0.0, max(saabb[j, k, 0] - eaabb[p, k, 1], eaabb[p, k, 0] - saabb[j, k, 1]))
                dy = max(0.0, max(saabb[j, k, 2] - eaabb[p, k, 3], eaabb[p, k, 2] - saabb[j, k, 3]))
                lb = math.sqrt(dx * dx + dy * dy)
                if lb < cap:
                    cand_k[n_cand] = k
                    cand_j[n_cand] = j
                    cand_lb[n_cand] = lb
                    n_cand += 1
        ranked = np.argsort(cand_lb[:n_cand])
        best = cap
        unresolved = INF
        for r in range(n_cand):
            c = ranked[r]
            if cand_lb[c] >= best - 0.01:
                break
            k = cand_k[c]
            j = cand_j[c]
            act = sact[j]
            lower = (
                bound_gap(
                    ebound[p, k],
                    ecore[p],
                    4,
                    0.0,
                    erho[p],
                    buf[10],
                    sbound[j, k],
                    ahull[act],
                    ahull_n[act],
                    ahull_r[act],
                    acrho[act],
                    srect[j, k],
                )
                - 2.0 * margin
            )
            if lower >= best - 0.01:
                continue
            a = max(edges[k], estart[p], sstart[j])
            b = min(edges[k + 1], eend[p], send[j])
            if a > b:
                continue
            # how fast the clearance can shrink over the slab (inf if a heading rate is unbounded)
            speed = pair_speed(ebound[p, k], sbound[j, k], erho[p], acrho[act], srate[j, k])
            be = ebound[p, k]
            bs = sbound[j, k]
            # where rotation dominates the slab's speed bound (a fast turn), the sub-intervals' own bounds
            # are much tighter than the slab's: use them too (elsewhere they cost more than they prune)
            turning = not speed < INF or 2.0 * relative_speed_bound(be, bs) < speed
            top = 0
            lo_stack[0] = a
            hi_stack[0] = b
            lb_stack[0] = lower
            nodes = 0
            while top >= 0:
                lo = lo_stack[top]
                hi = hi_stack[top]
                inherited = lb_stack[top]
                top -= 1
                if inherited >= best - 0.01:
                    continue
                nodes += 1
                if nodes > CLEARANCE_NODES:  # the budget is spent: keep the node's proven lower bound
                    unresolved = min(unresolved, inherited)
                    continue
                mid = 0.5 * (lo + hi)
                half = 0.5 * (hi - lo)
                value = -1.0
                axis_low = -INF
                if plain and abox[act, 0] > 0.0:
                    value, gap, ex, ey = _box_clearance(
                        emi, emf, emc, emw, ecore, smi, smf, smc, smw, abox, act, p, j, mid, ep, sp
                    )
                    if value >= 0.0:
                        # along the fixed axis e the gap changes no faster than the closing velocity along
                        # e (either sign: the interval extends both ways from mid) plus the rotation terms
                        c_hi = max((be[8] - bs[9]) * ex, (be[9] - bs[8]) * ex) + max(
                            (be[10] - bs[11]) * ey, (be[11] - bs[10]) * ey
                        )
                        c_lo = min((be[8] - bs[9]) * ex, (be[9] - bs[8]) * ex) + min(
                            (be[10] - bs[11]) * ey, (be[11] - bs[10]) * ey
                        )
                        rate_e = (
                            max(c_hi, -c_lo, 0.0)
                            + spin_speed(be[12], erho[p])
                            + spin_speed(bs[12], acrho[act])
                        )
                        if rate_e < INF:
                            axis_low = gap - rate_e * half
                if value < 0.0:
                    value, _, _ = clearance_at(scene, p, j, mid, margin, True, buf)
                value = max(value, 0.0)
                if value < best:
                    best = value
                bound_low = max(inherited, axis_low)
                if speed < INF:
                    bound_low = max(bound_low, value - speed * half)
                if bound_low >= best - 0.01:
                    continue
                if turning:  # the slab's bounds leave it open: the interval's own (tighter as it shrinks)
                    gap_local, _, local = interval_gap(scene, p, j, lo, hi, margin, buf)
                    bound_low = max(bound_low, gap_local)
                    if local < INF:
                        bound_low = max(bound_low, value - local * half)
                    if bound_low >= best - 0.01:
                        continue
                if hi - lo < 1e-9 or top + 2 >= STACK:  # no finer split: keep its proven lower bound
                    unresolved = min(unresolved, bound_low)
                    continue
                top += 1
                lo_stack[top] = mid
                hi_stack[top] = hi
                lb_stack[top] = bound_low
                top += 1
                lo_stack[top] = lo
                hi_stack[top] = mid
                lb_stack[top] = bound_low
        # a lower bound wherever the search could not settle (never above the true minimum)
        best = min(best, max(unresolved, 0.0))
        clear[p] = best if best < cap else INF


@njit(cache=True, nogil=True)
def clearance_serial(scene, groups, order, opts, slabs, out, stop):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Continuous clearance per plan, serial: reads ``out.first`` (plans in contact get 0), writes
    ``out.clear``; the arguments as :func:`polycheck.kernels.contact.contact_serial` takes them."""
    for g in range(groups.shape[0] - 1):
        if stop[0] == 0:  # else the deadline passed or the work was cancelled
            _clearance_group(scene, g, groups, order, opts, slabs, out)


@njit(cache=True, nogil=True, parallel=True)
def clearance_parallel(scene, groups, order, opts, slabs, out, stop):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Parallel twin of :func:`clearance_serial`."""
    for g in prange(groups.shape[0] - 1):
        if stop[0] == 0:
            _clearance_group(scene, g, groups, order, opts, slabs, out)
