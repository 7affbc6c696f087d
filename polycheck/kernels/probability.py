"""Collision-probability kernel: the Laplace mass of the Minkowski region at grid instants.

At an instant t, the actor (heading at its mean) overlaps the ego iff its centre lies in the Minkowski
region ``E(t) ⊕ (-R(theta) piece)`` grown by ``piece radius + 2 margin``; its centre is independent
Laplace(mu_x, b_x) × Laplace(mu_y, b_y) along the scale frame, so the probability is the exact integral of
:mod:`polycheck.kernels.laplace` over that region (per piece; the largest piece value is used, a lower
bound for multi-piece shapes). Instants whose mass is provably below ``floor`` count as 0. Scene layout:
:mod:`polycheck.kernels._layout`.

Pruning (all bounds are upper bounds, so nothing that matters is skipped):

- per slab: the region lies within the ego's slab AABB grown by the actor's bounding radius and
  ``2 margin``; at a distance ``g`` from every possible mean, ``P <= 2 exp(-g / (sqrt(2) b_max))`` (a point
  at distance g has ``|x| >= g / sqrt 2`` or ``|y| >= g / sqrt 2``);
- per instant: the exact probability of the region's bounding box (:func:`laplace_tail_bound`);
- either bound at or below ``floor`` or below the pair's best value so far skips the work (only the
  maximum over time is wanted).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from polycheck._typing import NDArrayFloat
from polycheck.kernels._common import buffers, width
from polycheck.kernels._layout import (
    AFRAME,
    ARHO,
    ECORE,
    EEND,
    EMC,
    EMF,
    EMI,
    EMW,
    ESTART,
    HASCONF,
    LSC,
    LSDEG,
    PRAD,
    PSTART,
    SACT,
    SEND,
    SMC,
    SMF,
    SMI,
    SMW,
    SSTART,
    VERTS,
    VSTART,
    WSC,
)
from polycheck.kernels.geometry import convex_hull
from polycheck.kernels.laplace import (
    laplace_box_bound,
    laplace_polygon_probability,
    laplace_rounded_polygon_probability,
    laplace_tail_bound,
)
from polycheck.kernels.motion import mover_pose, to_bernstein, waypoint_segment

SQRT2 = math.sqrt(2.0)


@njit(cache=True, nogil=True)
def _scale_at(scene, j: int, t: float) -> tuple[float, float]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Laplace scales (b_x, b_y) of slot j's centre at t along its scale frame (m)."""
    smi, smf, smw = scene[SMI], scene[SMF], scene[SMW]
    lsc, lsdeg, wsc = scene[LSC], scene[LSDEG], scene[WSC]
    if smi[j, 0] == 0:
        ks = lsc.shape[1] // 4
        tau = (t - smf[j, 1]) / smf[j, 0]
        out0 = 0.0
        out1 = 0.0
        for n in range(lsdeg[j], -1, -1):
            out0 = out0 * tau + lsc[j, n]
            out1 = out1 * tau + lsc[j, ks + n]
        return math.exp(out0), math.exp(out1)
    count = smi[j, 3]
    if count == 1:
        return wsc[j, 0, 0], wsc[j, 0, 1]
    i = waypoint_segment(smw, j, count, t)
    f = min(1.0, max(0.0, (t - smw[j, i, 0]) / (smw[j, i + 1, 0] - smw[j, i, 0])))
    return (
        wsc[j, i, 0] + f * (wsc[j, i + 1, 0] - wsc[j, i, 0]),
        wsc[j, i, 1] + f * (wsc[j, i + 1, 1] - wsc[j, i, 1]),
    )


@njit(cache=True, nogil=True)
def _scale_max(scene, j: int, a: float, b: float, work: NDArrayFloat) -> float:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Largest Laplace scale of slot j on [a, b] (either axis), from Bernstein bounds of log b."""
    smi, smf, smw = scene[SMI], scene[SMF], scene[SMW]
    lsc, lsdeg, wsc = scene[LSC], scene[LSDEG], scene[WSC]
    if smi[j, 0] == 0:
        ks = lsc.shape[1] // 4
        ta = (a - smf[j, 1]) / smf[j, 0]
        tb = (b - smf[j, 1]) / smf[j, 0]
        hi = -math.inf
        for c in range(2):
            to_bernstein(lsc, j, c * ks, lsdeg[j], ta, tb, work, 6)
            for i in range(lsdeg[j] + 1):
                hi = max(hi, work[6, i])
        return math.exp(hi)
    count = smi[j, 3]
    i0 = waypoint_segment(smw, j, count, a)
    i1 = waypoint_segment(smw, j, count, b)
    hi = 0.0
    for i in range(i0, min(i1 + 2, count)):
        hi = max(hi, wsc[j, i, 0], wsc[j, i, 1])
    return hi


@njit(cache=True, nogil=True, inline="always")
def _slab_live(bd, box, reach: float) -> bool:  # type: ignore[no-untyped-def]  # pragma: no cover
    """False when the slot's mass over the ego's swept ``box`` (x0, x1, y0, y1) is provably <= the floor
    throughout the slab.

    With ``g`` the distance from the mean's path box (bound ``bd``) to ``box`` less the actor's bounding
    radius and the margin, ``P <= 2 exp(-g / (sqrt 2 smax))``, which is <= floor once
    ``g >= sqrt 2 smax ln(2 / floor)``; ``reach`` is that distance plus the radius and the margin, so the
    test needs neither a square root nor an exponential (it ran for every plan, slot and slab).
    """
    hx = bd[2] * abs(bd[4]) + bd[3] * abs(bd[5])
    hy = bd[2] * abs(bd[5]) + bd[3] * abs(bd[4])
    dx = max(0.0, max(bd[0] - hx - box[1], box[0] - bd[0] - hx))
    dy = max(0.0, max(bd[1] - hy - box[3], box[2] - bd[1] - hy))
    return dx * dx + dy * dy <= reach * reach


@njit(cache=True, nogil=True, inline="always")
def _region_bound(scene, p: int, j: int, margin: float, e0, e1, e2, e3, s0, s1, bx, by) -> float:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Upper bound of the collision probability with the ego at pose (e0, e1, e2, e3) = (x, y, cos, sin) and
    slot j's mean at (s0, s1), Laplace scales (bx, by): the mass of the region's bounding box in the scale
    frame (the ego box's corners grown by the actor's bounding radius and 2 margin)."""
    ecore, sact, arho, aframe = scene[ECORE], scene[SACT], scene[ARHO], scene[AFRAME]
    act = sact[j]
    fc = aframe[act, 0]
    fs = aframe[act, 1]
    xmin = math.inf
    xmax = -math.inf
    ymin = math.inf
    ymax = -math.inf
    for v in range(4):
        wx = e0 + e2 * ecore[p, v, 0] - e3 * ecore[p, v, 1] - s0
        wy = e1 + e3 * ecore[p, v, 0] + e2 * ecore[p, v, 1] - s1
        u = wx * fc + wy * fs
        w = -wx * fs + wy * fc
        xmin = min(xmin, u)
        xmax = max(xmax, u)
        ymin = min(ymin, w)
        ymax = max(ymax, w)
    grow = arho[act] + 2.0 * margin
    return laplace_box_bound(xmin - grow, xmax + grow, ymin - grow, ymax + grow, bx, by)


@njit(cache=True, nogil=True)
def _instant_bound(scene, p: int, j: int, t: float, margin: float, ep, sp) -> float:  # type: ignore[no-untyped-def]  # pragma: no cover
    """:func:`_region_bound` at any instant t (poses evaluated here, left in ``ep``, ``sp``)."""
    mover_pose(scene[EMI], scene[EMF], scene[EMC], scene[EMW], p, t, ep)
    mover_pose(scene[SMI], scene[SMF], scene[SMC], scene[SMW], j, t, sp)
    bx, by = _scale_at(scene, j, t)
    return _region_bound(scene, p, j, margin, ep[0], ep[1], ep[2], ep[3], sp[0], sp[1], bx, by)


@njit(cache=True, nogil=True)
def _grid_states(scene, grid, epose, sstate) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Mover states at every grid instant, once per call rather than once per (plan, slot, instant):
    ``epose (P, n, 4)`` the plans' poses (x, y, cos, sin), ``sstate (J, n, 6)`` the slots' mean poses and
    Laplace scales (x, y, cos, sin, b_x, b_y). Outside a mover's time range the values are unused."""
    for p in range(epose.shape[0]):
        for i in range(grid.shape[0]):
            mover_pose(scene[EMI], scene[EMF], scene[EMC], scene[EMW], p, grid[i], epose[p, i])
    for j in range(sstate.shape[0]):
        if not scene[HASCONF][j]:
            continue
        for i in range(grid.shape[0]):
            mover_pose(scene[SMI], scene[SMF], scene[SMC], scene[SMW], j, grid[i], sstate[j, i])
            bx, by = _scale_at(scene, j, grid[i])
            sstate[j, i, 4] = bx
            sstate[j, i, 5] = by


@njit(cache=True, nogil=True, inline="always")
def _grid_bound(scene, p: int, j: int, i: int, margin: float, epose, sstate) -> float:  # type: ignore[no-untyped-def]  # pragma: no cover
    """:func:`_region_bound` at grid instant i from the precomputed states (:func:`_grid_states`)."""
    return _region_bound(
        scene,
        p,
        j,
        margin,
        epose[p, i, 0],
        epose[p, i, 1],
        epose[p, i, 2],
        epose[p, i, 3],
        sstate[j, i, 0],
        sstate[j, i, 1],
        sstate[j, i, 4],
        sstate[j, i, 5],
    )


@njit(cache=True, nogil=True)
def _instant_probability(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene,
    p: int,
    j: int,
    t: float,
    margin: float,
    best: float,
    floor: float,
    buf,
    px,
    py,
    pts,
    hull,
) -> tuple[float, int]:
    """``(probability at t or 0 when provably <= max(floor, best), integrals evaluated)``."""
    ecore, sact = scene[ECORE], scene[SACT]
    pstart, vstart, prad, verts, arho, aframe = (
        scene[PSTART],
        scene[VSTART],
        scene[PRAD],
        scene[VERTS],
        scene[ARHO],
        scene[AFRAME],
    )
    ep, sp = buf[4], buf[11]
    mover_pose(scene[EMI], scene[EMF], scene[EMC], scene[EMW], p, t, ep)
    ok = mover_pose(scene[SMI], scene[SMF], scene[SMC], scene[SMW], j, t, sp)
    bx, by = _scale_at(scene, j, t)
    act = sact[j]
    fc = aframe[act, 0]
    fs = aframe[act, 1]
    integrals = 0
    value = 0.0
    for q in range(pstart[act], pstart[act + 1]):
        if ok:
            n = vstart[q + 1] - vstart[q]
            radius = prad[q] + 2.0 * margin
        else:  # heading undefined: the circumscribed disc
            n = 1
            radius = arho[act] + 2.0 * margin
        m = 0
        for v in range(4):
            ex = ep[0] + ep[2] * ecore[p, v, 0] - ep[3] * ecore[p, v, 1]
            ey = ep[1] + ep[3] * ecore[p, v, 0] + ep[2] * ecore[p, v, 1]
            for i in range(n):
                if ok:
                    qx = verts[vstart[q] + i, 0]
                    qy = verts[vstart[q] + i, 1]
                    rx = sp[2] * qx - sp[3] * qy
                    ry = sp[3] * qx + sp[2] * qy
                else:
                    rx = 0.0
                    ry = 0.0
                # a point of E minus a point of the rotated piece, relative to the mean, in the scale frame
                wx = ex - rx - sp[0]
                wy = ey - ry - sp[1]
                pts[m, 0] = wx * fc + wy * fs
                pts[m, 1] = -wx * fs + wy * fc
                m += 1
        h = convex_hull(pts, m, hull)
        for i in range(h):
            px[i] = hull[i, 0]
            py[i] = hull[i, 1]
        if laplace_tail_bound(px, py, h, radius, bx, by) <= max(floor, best, value):
            continue
        integrals += 1
        if radius > 0.0 or h < 3:
            piece = laplace_rounded_polygon_probability(px, py, h, radius, bx, by)
        else:
            piece = laplace_polygon_probability(px, py, h, bx, by)
        value = max(value, piece)
        if not ok:
            break
    return (value if value > floor else 0.0), integrals


@njit(cache=True, nogil=True)
def _probability_group(scene, g, groups, order, opts, slabs, prob, epose, sstate):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Max over instants of the collision probability per (plan, slot) for the plans of group g.

    ``grid`` holds the instants (sorted); slab k owns ``grid[grid_lo[k]:grid_hi[k]]``.
    """
    margin, floor = opts.margin, opts.floor
    edges, eaabb, sbound, svalid, evalid = slabs.edges, slabs.eaabb, slabs.sbound, slabs.svalid, slabs.evalid
    grid, grid_lo, grid_hi, contact, smax, slot_prob, integrals = prob
    sact, sstart, send, hasconf = scene[SACT], scene[SSTART], scene[SEND], scene[HASCONF]
    estart, eend, arho = scene[ESTART], scene[EEND], scene[ARHO]
    n_slabs = edges.shape[0] - 1
    n_slots = sact.shape[0]
    buf = buffers(width(scene))
    px = np.zeros(256)
    py = np.zeros(256)
    pts = np.zeros((256, 2))
    hull = np.zeros((256, 2))
    cand_t = np.zeros(grid.shape[0] + 1)
    cand_b = np.zeros(grid.shape[0] + 1)
    # the group's box per slab: a slot-slab pruned against it is pruned for every plan of the group (the
    # distance to the union is at most the distance to any member), which spares the per-plan tests
    g0, g1 = groups[g], groups[g + 1]
    gbox = np.empty((n_slabs, 4))
    for k in range(n_slabs):
        gbox[k, 0] = math.inf
        gbox[k, 1] = -math.inf
        gbox[k, 2] = math.inf
        gbox[k, 3] = -math.inf
        for gi in range(g0, g1):
            p = order[gi]
            if evalid[p, k]:
                gbox[k, 0] = min(gbox[k, 0], eaabb[p, k, 0])
                gbox[k, 1] = max(gbox[k, 1], eaabb[p, k, 1])
                gbox[k, 2] = min(gbox[k, 2], eaabb[p, k, 2])
                gbox[k, 3] = max(gbox[k, 3], eaabb[p, k, 3])
    live = np.zeros(n_slabs, dtype=np.bool_)
    reach = np.zeros(n_slabs)
    log_ratio = max(0.0, math.log(2.0 / floor))
    for j in range(n_slots):
        if not hasconf[j]:
            continue
        act = sact[j]
        any_live = False
        for k in range(n_slabs):
            live[k] = False
            reach[k] = SQRT2 * smax[j, k] * log_ratio + arho[act] + margin
            if not svalid[j, k] or gbox[k, 0] > gbox[k, 1]:
                continue
            if _slab_live(sbound[j, k], gbox[k], reach[k]):
                live[k] = True
                any_live = True
        for gi in range(g0, g1):
            p = order[gi]
            # the instants whose cheap bound exceeds the floor (the contact instant included)
            n = 0
            tc = contact[p, act]
            if tc < math.inf:
                bound = _instant_bound(scene, p, j, tc, margin, buf[4], buf[11])
                if bound > floor:
                    cand_t[n] = tc
                    cand_b[n] = bound
                    n += 1
            if not any_live and tc == math.inf:
                slot_prob[p, j] = 0.0
                continue
            for k in range(n_slabs):
                if not (live[k] and evalid[p, k]):
                    continue
                a = max(edges[k], estart[p], sstart[j])
                b = min(edges[k + 1], eend[p], send[j])
                if a > b:
                    continue
                if not _slab_live(sbound[j, k], eaabb[p, k], reach[k]):
                    continue
                for i in range(grid_lo[k], grid_hi[k]):
                    t = grid[i]
                    if t < a or t > b:
                        continue
                    bound = _grid_bound(scene, p, j, i, margin, epose, sstate)
                    if bound > floor:
                        cand_t[n] = t
                        cand_b[n] = bound
                        n += 1
            # exact integrals in decreasing order of the bound, until no bound can beat the best value
            best = 0.0
            while n > 0:
                top = 0
                for i in range(1, n):
                    if cand_b[i] > cand_b[top]:
                        top = i
                if cand_b[top] <= best:
                    break
                value, count = _instant_probability(
                    scene, p, j, cand_t[top], margin, best, floor, buf, px, py, pts, hull
                )
                integrals[p] += count
                best = max(best, value)
                n -= 1
                cand_t[top] = cand_t[n]
                cand_b[top] = cand_b[n]
            slot_prob[p, j] = best


@njit(cache=True, nogil=True)
def _slot_scale_max(scene, edges, svalid, smax) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    work = np.zeros((8, width(scene)))
    for j in range(smax.shape[0]):
        for k in range(edges.shape[0] - 1):
            if svalid[j, k] and scene[HASCONF][j]:
                a = max(edges[k], scene[SSTART][j])
                b = min(edges[k + 1], scene[SEND][j])
                smax[j, k] = _scale_max(scene, j, a, b, work)
            else:
                smax[j, k] = 1.0


@njit(cache=True, nogil=True)
def _grid_tables(scene, slabs, prob):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``prob.smax`` and every mover's state at the grid instants: ``(epose (P, G, 4), sstate (N, G, 6))``."""
    _slot_scale_max(scene, slabs.edges, slabs.svalid, prob.smax)
    epose = np.empty((scene[ECORE].shape[0], prob.grid.shape[0], 4))
    sstate = np.empty((scene[SACT].shape[0], prob.grid.shape[0], 6))
    _grid_states(scene, prob.grid, epose, sstate)
    return epose, sstate


@njit(cache=True, nogil=True)
def probability_serial(scene, groups, order, opts, slabs, prob, stop):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Per (plan, slot) maximum collision probability over the instants ``prob.grid`` (and contacts), serial.

    ``opts``, ``slabs``, ``prob``: :class:`polycheck.kernels.work.Options`, ``Slabs`` (every bound
    computed), ``Probability`` (``smax``, ``slot_prob``, ``integrals`` written); ``groups``, ``order``,
    ``stop`` as :func:`polycheck.kernels.contact.contact_serial` takes them."""
    epose, sstate = _grid_tables(scene, slabs, prob)
    for g in range(groups.shape[0] - 1):
        if stop[0] == 0:  # else the deadline passed or the work was cancelled
            _probability_group(scene, g, groups, order, opts, slabs, prob, epose, sstate)


@njit(cache=True, nogil=True, parallel=True)
def probability_parallel(scene, groups, order, opts, slabs, prob, stop):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Parallel twin of :func:`probability_serial` (prange over plan groups)."""
    epose, sstate = _grid_tables(scene, slabs, prob)
    for g in prange(groups.shape[0] - 1):
        if stop[0] == 0:
            _probability_group(scene, g, groups, order, opts, slabs, prob, epose, sstate)
