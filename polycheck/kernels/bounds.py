"""The broad phase: conservative bounds of every plan and actor slot over 0.5 s slabs, computed all at once
(clearance, probability) or lazily, only where a plan group reaches (the contact search).

See :mod:`polycheck.kernels.motion` for what a bound contains and why it is conservative.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from polycheck._typing import NDArrayFloat
from polycheck.kernels._common import (
    INF,
    aabb_overlap,
    conf_bound,
    spread_order,
    width,
)
from polycheck.kernels._layout import (
    ACRHO,
    AFRAME,
    AHULL,
    AHULL_N,
    AHULL_R,
    ARHO,
    ECORE,
    EEND,
    EMC,
    EMF,
    EMI,
    EMW,
    ERHO,
    ESTART,
    KAPPA,
    SACT,
    SACTIVE,
    SEND,
    SMC,
    SMF,
    SMI,
    SMW,
    SSTART,
)
from polycheck.kernels.motion import (
    bound_aabb,
    mover_bound,
    path_box,
)


@njit(cache=True, nogil=True)
def _plan_slab_bounds(
    scene, p0: int, p1: int, edges: NDArrayFloat, margin: float, ebound, eaabb, evalid
) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Bound and swept AABB (grown by ``margin``) of plans p0..p1-1 over every slab."""
    emi, emf, emc, emw = scene[EMI], scene[EMF], scene[EMC], scene[EMW]
    ecore, erho, estart, eend = scene[ECORE], scene[ERHO], scene[ESTART], scene[EEND]
    work = np.zeros((8, width(scene)))
    no_rect = np.zeros(4)
    no_rect[2] = 1.0
    no_matrices = np.zeros((1, 1, 1, 1))
    for p in range(p0, p1):
        for k in range(edges.shape[0] - 1):
            a = max(edges[k], estart[p])
            b = min(edges[k + 1], eend[p])
            if a > b:
                evalid[p, k] = False
                continue
            evalid[p, k] = True
            mover_bound(emi, emf, emc, emw, p, a, b, work, ebound[p, k], no_matrices, -1)
            bound_aabb(ebound[p, k], ecore[p], 4, 0.0, erho[p], no_rect, eaabb[p, k])
            eaabb[p, k, 0] -= margin
            eaabb[p, k, 1] += margin
            eaabb[p, k, 2] -= margin
            eaabb[p, k, 3] += margin


@njit(cache=True, nogil=True)
def _slot_slab_bounds(
    scene,
    j0: int,
    j1: int,
    edges: NDArrayFloat,
    margin: float,
    mats,
    horizon: float,
    sbound,
    saabb,
    srect,
    srate,
    svalid,
) -> int:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Bound, confidence rectangle and swept AABB of slots j0..j1-1 over every slab; returns how many
    slot-slabs have an undefined heading. Polynomial slots with this ``horizon`` and no time shift that
    cover a whole slab use the slab's precomputed Bernstein matrices ``mats``."""
    smi, smf, smc, smw = scene[SMI], scene[SMF], scene[SMC], scene[SMW]
    sact, sstart, send, sactive = scene[SACT], scene[SSTART], scene[SEND], scene[SACTIVE]
    ahull, ahull_n, ahull_r, acrho, aframe = (
        scene[AHULL],
        scene[AHULL_N],
        scene[AHULL_R],
        scene[ACRHO],
        scene[AFRAME],
    )
    confident = scene[KAPPA] > 0.0
    work = np.zeros((8, width(scene)))
    degenerate = 0
    for j in range(j0, j1):
        act = sact[j]
        for k in range(edges.shape[0] - 1):
            a = max(edges[k], sstart[j])
            b = min(edges[k + 1], send[j])
            if a > b or not sactive[j]:
                svalid[j, k] = False
                continue
            svalid[j, k] = True
            shared = (
                smi[j, 0] == 0
                and smf[j, 0] == horizon
                and smf[j, 1] == 0.0
                and a == edges[k]
                and b == edges[k + 1]
            )
            if not mover_bound(smi, smf, smc, smw, j, a, b, work, sbound[j, k], mats, k if shared else -1):
                degenerate += 1
            if confident:
                srate[j, k] = conf_bound(scene, j, a, b, work, srect[j, k])
            else:
                srect[j, k, 0] = 0.0
                srect[j, k, 1] = 0.0
                srect[j, k, 2] = aframe[act, 0]
                srect[j, k, 3] = aframe[act, 1]
                srate[j, k] = 0.0
            bound_aabb(
                sbound[j, k], ahull[act], ahull_n[act], ahull_r[act], acrho[act], srect[j, k], saabb[j, k]
            )
            saabb[j, k, 0] -= margin
            saabb[j, k, 1] += margin
            saabb[j, k, 2] -= margin
            saabb[j, k, 3] += margin
    return degenerate


@njit(cache=True, nogil=True)
def _cheap_plan_boxes(scene, p0: int, p1: int, edges: NDArrayFloat, margin: float, eaabb, evalid) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Swept AABB of plans p0..p1-1 per slab from the path box grown by the ego's bounding radius and
    ``margin`` (rotation-free, so cheaper than a bound; the full bound follows only where needed)."""
    emi, emf, emc, emw, erho, estart, eend = (
        scene[EMI],
        scene[EMF],
        scene[EMC],
        scene[EMW],
        scene[ERHO],
        scene[ESTART],
        scene[EEND],
    )
    work = np.zeros((8, width(scene)))
    no_matrices = np.zeros((1, 1, 1, 1))
    n_slabs = edges.shape[0] - 1
    for p in range(p0, p1):
        grow = erho[p] + margin
        walk = emi[p, 0] == 1 and emi[p, 3] > 1
        seg = 0
        for k in range(n_slabs):
            a = max(edges[k], estart[p])
            b = min(edges[k + 1], eend[p])
            evalid[p, k] = a <= b
            if a > b:
                continue
            box = eaabb[p, k]
            if walk:  # slabs come in time order: walk the waypoints once instead of searching per slab
                count = emi[p, 3]
                ta = a - emf[p, 1]
                tb = b - emf[p, 1]
                while seg < count - 2 and emw[p, seg + 1, 0] <= ta:
                    seg += 1
                f = min(1.0, max(0.0, (ta - emw[p, seg, 0]) / (emw[p, seg + 1, 0] - emw[p, seg, 0])))
                x = emw[p, seg, 1] + f * (emw[p, seg + 1, 1] - emw[p, seg, 1])
                y = emw[p, seg, 2] + f * (emw[p, seg + 1, 2] - emw[p, seg, 2])
                x0 = x
                x1 = x
                y0 = y
                y1 = y
                i = seg + 1
                while i < count - 1 and emw[p, i, 0] < tb:
                    x0 = min(x0, emw[p, i, 1])
                    x1 = max(x1, emw[p, i, 1])
                    y0 = min(y0, emw[p, i, 2])
                    y1 = max(y1, emw[p, i, 2])
                    i += 1
                e = i - 1  # the segment holding tb
                f = min(1.0, max(0.0, (tb - emw[p, e, 0]) / (emw[p, e + 1, 0] - emw[p, e, 0])))
                x = emw[p, e, 1] + f * (emw[p, e + 1, 1] - emw[p, e, 1])
                y = emw[p, e, 2] + f * (emw[p, e + 1, 2] - emw[p, e, 2])
                box[0] = min(x0, x) - grow
                box[1] = max(x1, x) + grow
                box[2] = min(y0, y) - grow
                box[3] = max(y1, y) + grow
            else:
                path_box(emi, emf, emc, emw, p, a, b, work, box, no_matrices, -1)
                box[0] -= grow
                box[1] += grow
                box[2] -= grow
                box[3] += grow


@njit(cache=True, nogil=True)
def _cheap_slot_boxes(
    scene,
    j0: int,
    j1: int,
    edges: NDArrayFloat,
    margin: float,
    mats,
    horizon: float,
    saabb,
    srect,
    srate,
    svalid,
) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Swept AABB of slots j0..j1-1 per slab (path box grown by the bounding radius, the confidence
    rectangle and ``margin``), and the confidence rectangle and its growth rate."""
    smi, smf, smc, smw = scene[SMI], scene[SMF], scene[SMC], scene[SMW]
    sact, sstart, send, sactive, arho, aframe = (
        scene[SACT],
        scene[SSTART],
        scene[SEND],
        scene[SACTIVE],
        scene[ARHO],
        scene[AFRAME],
    )
    confident = scene[KAPPA] > 0.0
    work = np.zeros((8, width(scene)))
    size = smc.shape[1] // 10
    for j in range(j0, j1):
        act = sact[j]
        for k in range(edges.shape[0] - 1):
            a = max(edges[k], sstart[j])
            b = min(edges[k + 1], send[j])
            svalid[j, k] = a <= b and sactive[j]
            if not svalid[j, k]:
                continue
            shared = (
                smi[j, 0] == 0
                and smf[j, 0] == horizon
                and smf[j, 1] == 0.0
                and a == edges[k]
                and b == edges[k + 1]
            )
            if shared:
                # path_box with the shared matrices, written out: the call (array arguments and the
                # view of saabb[j, k], each with its reference count) cost 5x the arithmetic here
                d = smi[j, 1]
                x0 = INF
                x1 = -INF
                y0 = INF
                y1 = -INF
                for i in range(d + 1):
                    px = 0.0
                    py = 0.0
                    for n in range(d + 1):
                        m = mats[k, d, i, n]
                        px += m * smc[j, n]
                        py += m * smc[j, size + n]
                    x0 = min(x0, px)
                    x1 = max(x1, px)
                    y0 = min(y0, py)
                    y1 = max(y1, py)
                saabb[j, k, 0] = x0
                saabb[j, k, 1] = x1
                saabb[j, k, 2] = y0
                saabb[j, k, 3] = y1
            else:
                path_box(smi, smf, smc, smw, j, a, b, work, saabb[j, k], mats, -1)
            if confident:
                srate[j, k] = conf_bound(scene, j, a, b, work, srect[j, k])
            else:
                srect[j, k, 0] = 0.0
                srect[j, k, 1] = 0.0
                srect[j, k, 2] = aframe[act, 0]
                srect[j, k, 3] = aframe[act, 1]
                srate[j, k] = 0.0
            r0, r1, r2, r3 = srect[j, k, 0], srect[j, k, 1], srect[j, k, 2], srect[j, k, 3]
            gx = arho[act] + margin + r0 * abs(r2) + r1 * abs(r3)
            gy = arho[act] + margin + r0 * abs(r3) + r1 * abs(r2)
            saabb[j, k, 0] -= gx
            saabb[j, k, 1] += gx
            saabb[j, k, 2] -= gy
            saabb[j, k, 3] += gy


@njit(cache=True, nogil=True)
def group_box(eaabb, evalid, order, g0: int, g1: int, k: int, first, pairs: bool, edge: float, gbox) -> bool:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Union of the slab-k boxes of the group's live plans into ``gbox``; False if none is live."""
    gbox[0] = INF
    gbox[1] = -INF
    gbox[2] = INF
    gbox[3] = -INF
    live = False
    for gi in range(g0, g1):
        p = order[gi]
        if not evalid[p, k] or (not pairs and first[p] < edge):
            continue
        live = True
        gbox[0] = min(gbox[0], eaabb[p, k, 0])
        gbox[1] = max(gbox[1], eaabb[p, k, 1])
        gbox[2] = min(gbox[2], eaabb[p, k, 2])
        gbox[3] = max(gbox[3], eaabb[p, k, 3])
    return live


@njit(cache=True, nogil=True)
def slot_whole_boxes(saabb, svalid, whole) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Each slot's box over the whole horizon (union of its valid slab boxes) into ``whole`` (J, 4);
    ``x0 > x1`` for a slot valid nowhere."""
    for j in range(saabb.shape[0]):
        x0 = INF
        x1 = -INF
        y0 = INF
        y1 = -INF
        for k in range(saabb.shape[1]):
            if svalid[j, k]:
                x0 = min(x0, saabb[j, k, 0])
                x1 = max(x1, saabb[j, k, 1])
                y0 = min(y0, saabb[j, k, 2])
                y1 = max(y1, saabb[j, k, 3])
        whole[j, 0] = x0
        whole[j, 1] = x1
        whole[j, 2] = y0
        whole[j, 3] = y1


@njit(cache=True, nogil=True)
def group_slots(eaabb, evalid, order, g0: int, g1: int, swhole, out) -> int:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Slots whose box over the whole horizon (``swhole``) meets the group's (a cheap first filter):
    into ``out``."""
    whole = np.empty(4)
    whole[0] = INF
    whole[1] = -INF
    whole[2] = INF
    whole[3] = -INF
    for gi in range(g0, g1):
        p = order[gi]
        for k in range(eaabb.shape[1]):
            if evalid[p, k]:
                whole[0] = min(whole[0], eaabb[p, k, 0])
                whole[1] = max(whole[1], eaabb[p, k, 1])
                whole[2] = min(whole[2], eaabb[p, k, 2])
                whole[3] = max(whole[3], eaabb[p, k, 3])
    n = 0
    for j in range(swhole.shape[0]):
        if (
            swhole[j, 0] <= whole[1]
            and whole[0] <= swhole[j, 1]
            and swhole[j, 2] <= whole[3]
            and whole[2] <= swhole[j, 3]
        ):
            out[n] = j
            n += 1
    return n


@njit(cache=True, nogil=True)
def _mark_group(groups, order, g: int, edges, eaabb, evalid, saabb, svalid, swhole, needed) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Mark the slot-slabs that reach group g's box: only those get full bounds."""
    gbox = np.empty(4)
    no_first = np.zeros(1)
    near = np.empty(saabb.shape[0], dtype=np.int64)
    n_near = group_slots(eaabb, evalid, order, groups[g], groups[g + 1], swhole, near)
    for k in range(edges.shape[0] - 1):
        if not group_box(eaabb, evalid, order, groups[g], groups[g + 1], k, no_first, True, 0.0, gbox):
            continue
        for i in range(n_near):
            j = near[i]
            if svalid[j, k] and aabb_overlap(gbox, saabb[j, k]):
                needed[j, k] = True


@njit(cache=True, nogil=True)
def _needed_slot_bounds(scene, j0: int, j1: int, edges, mats, horizon: float, needed, sbound) -> int:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Full bounds of the needed slot-slabs of slots j0..j1-1; returns how many have an undefined heading."""
    smi, smf, smc, smw, sstart, send = (
        scene[SMI],
        scene[SMF],
        scene[SMC],
        scene[SMW],
        scene[SSTART],
        scene[SEND],
    )
    work = np.zeros((8, width(scene)))
    degenerate = 0
    for j in range(j0, j1):
        for k in range(edges.shape[0] - 1):
            if not needed[j, k]:
                continue
            a = max(edges[k], sstart[j])
            b = min(edges[k + 1], send[j])
            shared = (
                smi[j, 0] == 0
                and smf[j, 0] == horizon
                and smf[j, 1] == 0.0
                and a == edges[k]
                and b == edges[k + 1]
            )
            if not mover_bound(smi, smf, smc, smw, j, a, b, work, sbound[j, k], mats, k if shared else -1):
                degenerate += 1
    return degenerate


# -- entry points: serial (nogil, for callers with their own threads) and parallel over plan groups ------
BOUND_CHUNK = 32


@njit(cache=True, nogil=True)
def slab_bounds_serial(scene, slabs, margin, mats, horizon):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Every mover's bound, swept box and confidence rectangle per slab, written into ``slabs``
    (:class:`polycheck.kernels.work.Slabs`, but ``edone``); returns the undefined-heading count.

    ``mats``: :func:`polycheck.kernels.motion.bernstein_matrices` of the slabs on ``horizon`` (s)."""
    _plan_bounds(scene, slabs, margin, 0, scene[ECORE].shape[0])
    return _slot_bounds(scene, slabs, margin, mats, horizon, 0, scene[SACT].shape[0])


@njit(cache=True, nogil=True, parallel=True)
def slab_bounds_parallel(scene, slabs, margin, mats, horizon):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Parallel twin of :func:`slab_bounds_serial` (prange over chunks of movers)."""
    n_plans = scene[ECORE].shape[0]
    n_slots = scene[SACT].shape[0]
    n_pc = (n_plans + BOUND_CHUNK - 1) // BOUND_CHUNK
    n_sc = (n_slots + BOUND_CHUNK - 1) // BOUND_CHUNK
    counts = np.zeros(n_pc + n_sc, dtype=np.int64)
    spread = spread_order(n_pc + n_sc)
    for q in prange(n_pc + n_sc):
        c = spread[q]
        if c < n_pc:
            _plan_bounds(scene, slabs, margin, c * BOUND_CHUNK, min(n_plans, (c + 1) * BOUND_CHUNK))
        else:
            i = c - n_pc
            j0, j1 = i * BOUND_CHUNK, min(n_slots, (i + 1) * BOUND_CHUNK)
            counts[c] = _slot_bounds(scene, slabs, margin, mats, horizon, j0, j1)
    return counts.sum()


@njit(cache=True, nogil=True, inline="always")
def _plan_bounds(scene, slabs, margin, p0, p1):  # type: ignore[no-untyped-def]  # pragma: no cover
    _plan_slab_bounds(scene, p0, p1, slabs.edges, margin, slabs.ebound, slabs.eaabb, slabs.evalid)


@njit(cache=True, nogil=True, inline="always")
def _slot_bounds(scene, slabs, margin, mats, horizon, j0, j1):  # type: ignore[no-untyped-def]  # pragma: no cover
    e, sb, sa, sr, rate, sv = slabs.edges, slabs.sbound, slabs.saabb, slabs.srect, slabs.srate, slabs.svalid
    return _slot_slab_bounds(scene, j0, j1, e, margin, mats, horizon, sb, sa, sr, rate, sv)


@njit(cache=True, nogil=True, inline="always")
def _cheap_boxes(scene, slabs, margin, mats, horizon, j0, j1):  # type: ignore[no-untyped-def]  # pragma: no cover
    e, sa, sr, rate, sv = slabs.edges, slabs.saabb, slabs.srect, slabs.srate, slabs.svalid
    _cheap_slot_boxes(scene, j0, j1, e, margin, mats, horizon, sa, sr, rate, sv)


@njit(cache=True, nogil=True, inline="always")
def _mark(groups, order, g, slabs, swhole, needed):  # type: ignore[no-untyped-def]  # pragma: no cover
    e, ea, ev, sa, sv = slabs.edges, slabs.eaabb, slabs.evalid, slabs.saabb, slabs.svalid
    _mark_group(groups, order, g, e, ea, ev, sa, sv, swhole, needed)


@njit(cache=True, nogil=True)
def lazy_bounds_serial(scene, slabs, margin, mats, horizon, groups, order, needed):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Cheap swept boxes of every mover, then full bounds of the slot-slabs some plan group reaches
    (``needed``, ``(N, K)`` bool, marked here); returns the undefined-heading count. Plan bounds are left
    to the contact search (``slabs.edone``)."""
    _cheap_plan_boxes(scene, 0, scene[ECORE].shape[0], slabs.edges, margin, slabs.eaabb, slabs.evalid)
    _cheap_boxes(scene, slabs, margin, mats, horizon, 0, scene[SACT].shape[0])
    swhole = np.empty((slabs.saabb.shape[0], 4))
    slot_whole_boxes(slabs.saabb, slabs.svalid, swhole)
    for g in range(groups.shape[0] - 1):
        _mark(groups, order, g, slabs, swhole, needed)
    n_slots = scene[SACT].shape[0]
    return _needed_slot_bounds(scene, 0, n_slots, slabs.edges, mats, horizon, needed, slabs.sbound)


@njit(cache=True, nogil=True, parallel=True)
def lazy_bounds_parallel(scene, slabs, margin, mats, horizon, groups, order, needed):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Parallel twin of :func:`lazy_bounds_serial`."""
    n_plans = scene[ECORE].shape[0]
    n_slots = scene[SACT].shape[0]
    n_pc = (n_plans + BOUND_CHUNK - 1) // BOUND_CHUNK
    n_sc = (n_slots + BOUND_CHUNK - 1) // BOUND_CHUNK
    spread = spread_order(n_pc + n_sc)
    for q in prange(n_pc + n_sc):
        c = spread[q]
        if c < n_pc:
            p0, p1 = c * BOUND_CHUNK, min(n_plans, (c + 1) * BOUND_CHUNK)
            _cheap_plan_boxes(scene, p0, p1, slabs.edges, margin, slabs.eaabb, slabs.evalid)
        else:
            i = c - n_pc
            _cheap_boxes(
                scene, slabs, margin, mats, horizon, i * BOUND_CHUNK, min(n_slots, (i + 1) * BOUND_CHUNK)
            )
    # marking writes only True: concurrent groups cannot conflict
    swhole = np.empty((slabs.saabb.shape[0], 4))
    slot_whole_boxes(slabs.saabb, slabs.svalid, swhole)
    for g in prange(groups.shape[0] - 1):
        _mark(groups, order, g, slabs, swhole, needed)
    counts = np.zeros(n_sc, dtype=np.int64)
    spread_slots = spread_order(n_sc)
    for q in prange(n_sc):
        c = spread_slots[q]
        j0, j1 = c * BOUND_CHUNK, min(n_slots, (c + 1) * BOUND_CHUNK)
        counts[c] = _needed_slot_bounds(scene, j0, j1, slabs.edges, mats, horizon, needed, slabs.sbound)
    return counts.sum()
