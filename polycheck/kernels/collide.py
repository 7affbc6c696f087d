"""Collision kernels: many ego plans against many predicted actor slots, continuous and discrete.

The scene is passed as one tuple (built by :func:`polycheck.checking._scene`):

``(E, ecore, erho, estart, eend, S, sact, sstart, send, sactive, pstart, vstart, prad, verts, arho, ahull,
ahull_n, ahull_r, kappa, ls, lsdeg, wsc, hasconf, aframe, acrho)``

- ``E``, ``S``: mover tables (:mod:`polycheck.kernels.motion`) of the P plans and the N actor slots;
- ``ecore (P, 4, 2)`` the ego box in the reference point's frame, ``erho (P,)`` its bounding radius;
- ``estart, eend (P,)``, ``sstart, send (N,)`` validity on the prediction clock; ``sact (N,)`` the actor of a
  slot, ``sactive (N,)`` whether it takes part;
- actor shapes as pieces: actor a owns pieces ``pstart[a]:pstart[a + 1]``, piece q has vertices
  ``verts[vstart[q]:vstart[q + 1]]`` (body frame) and radius ``prad[q]``; ``arho (A,)`` bounding radius,
  ``ahull (A, H, 2)`` / ``ahull_n`` / ``ahull_r`` the convex hull of all pieces and their largest radius
  (used for bounds);
- confidence regions: ``kappa = -ln(1 - alpha)`` (0 = off), polynomial log-scales ``ls (N, 2, Ks)`` of
  degree ``lsdeg``, waypoint scales ``wsc (N, K, 2)``, ``hasconf (N,)``, ``aframe (A, 2)`` cos/sin of
  each actor's scale frame; ``acrho (A,)`` the largest distance of a core vertex from the reference point
  (rotation moves no shape point faster than ``|omega| acrho``: discs turn into themselves).

Contact means the shapes, grown by ``margin`` each, overlap: ``dist - radii - 2 margin <= 0`` ("touching
counts"). All times are seconds on the prediction clock.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from polycheck._typing import NDArrayFloat
from polycheck.kernels.geometry import minkowski_rect, place, polygon_distance, sat_best_axis, sat_gap
from polycheck.kernels.motion import (
    BOUND_SIZE,
    bound_aabb,
    bound_gap,
    mover_bound,
    mover_pose,
    relative_speed_bound,
    to_bernstein,
)

INF = math.inf
MAX_POLY = 64  # vertices of a placed piece, incl. a confidence rectangle
STACK = 256


@njit(cache=True, nogil=True)
def _buffers(width: int):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Thread-local scratch: (work, bound_e, bound_s, rect, pose, poly_e, poly_s, poly_t, stack_lo, stack_hi,
    no_rect)."""
    no_rect = np.zeros(4)
    no_rect[2] = 1.0
    return (
        np.zeros((8, width)),
        np.zeros(BOUND_SIZE),
        np.zeros(BOUND_SIZE),
        np.zeros(4),
        np.zeros(4),
        np.zeros((MAX_POLY, 2)),
        np.zeros((MAX_POLY, 2)),
        np.zeros((MAX_POLY, 2)),
        np.zeros(STACK),
        np.zeros(STACK),
        no_rect,
    )


@njit(cache=True, nogil=True)
def _conf_rect(scene, j: int, t: float, rect: NDArrayFloat) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Confidence rectangle of slot j at t: ``(qx, qy, cos, sin)`` with ``q = kappa b(t)``; zeros if off."""
    S = scene[5]
    kappa, ls, lsdeg, wsc, hasconf, aframe = scene[18], scene[19], scene[20], scene[21], scene[22], scene[23]
    a = scene[6][j]
    rect[2] = aframe[a, 0]
    rect[3] = aframe[a, 1]
    if kappa == 0.0 or not hasconf[j]:
        rect[0] = 0.0
        rect[1] = 0.0
        return
    kind, T, t0, wt, wc = S[0], S[3], S[4], S[9], S[11]
    if kind[j] == 0:
        tau = (t - t0[j]) / T[j]
        for c in range(2):
            acc = 0.0
            for n in range(lsdeg[j], -1, -1):
                acc = acc * tau + ls[j, c, n]
            rect[c] = kappa * math.exp(acc)
        return
    count = wc[j]
    row = wt[j]
    if count == 1:
        rect[0] = kappa * wsc[j, 0, 0]
        rect[1] = kappa * wsc[j, 0, 1]
        return
    i = 0
    while i < count - 2 and row[i + 1] <= t:
        i += 1
    f = min(1.0, max(0.0, (t - row[i]) / (row[i + 1] - row[i])))
    rect[0] = kappa * (wsc[j, i, 0] + f * (wsc[j, i + 1, 0] - wsc[j, i, 0]))
    rect[1] = kappa * (wsc[j, i, 1] + f * (wsc[j, i + 1, 1] - wsc[j, i, 1]))


@njit(cache=True, nogil=True)
def _conf_bound(scene, j: int, a: float, b: float, work: NDArrayFloat, rect: NDArrayFloat) -> float:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Largest confidence rectangle of slot j over [a, b] into ``rect``; returns a bound on |dq/dt|."""
    S = scene[5]
    kappa, ls, lsdeg, wsc, hasconf, aframe = scene[18], scene[19], scene[20], scene[21], scene[22], scene[23]
    act = scene[6][j]
    rect[2] = aframe[act, 0]
    rect[3] = aframe[act, 1]
    if kappa == 0.0 or not hasconf[j]:
        rect[0] = 0.0
        rect[1] = 0.0
        return 0.0
    kind, T, t0, wt, wc = S[0], S[3], S[4], S[9], S[11]
    rate2 = 0.0
    if kind[j] == 0:
        ta = (a - t0[j]) / T[j]
        tb = (b - t0[j]) / T[j]
        d = lsdeg[j]
        for c in range(2):
            to_bernstein(ls[j, c], d, ta, tb, work[7], work[6])
            hi = -INF
            for i in range(d + 1):
                hi = max(hi, work[6, i])
            q = kappa * math.exp(hi)
            rect[c] = q
            # d/dt exp(p) = exp(p) p' / T; bound p' by the Bernstein points of its derivative
            slope = 0.0
            if d >= 1:
                for n in range(d):
                    work[5, n] = ls[j, c, n + 1] * (n + 1)
                to_bernstein(work[5], d - 1, ta, tb, work[7], work[6])
                for i in range(d):
                    slope = max(slope, abs(work[6, i]))
            rate2 += (q * slope / T[j]) ** 2
        return math.sqrt(rate2)
    count = wc[j]
    row = wt[j]
    if count == 1:
        rect[0] = kappa * wsc[j, 0, 0]
        rect[1] = kappa * wsc[j, 0, 1]
        return 0.0
    i0 = 0
    while i0 < count - 2 and row[i0 + 1] <= a:
        i0 += 1
    i1 = i0
    while i1 < count - 2 and row[i1 + 1] < b:
        i1 += 1
    for c in range(2):
        hi = 0.0
        slope = 0.0
        for i in range(i0, i1 + 2):
            hi = max(hi, wsc[j, i, c])
        for i in range(i0, i1 + 1):
            slope = max(slope, abs(wsc[j, i + 1, c] - wsc[j, i, c]) / (row[i + 1] - row[i]))
        rect[c] = kappa * hi
        rate2 += (kappa * slope) ** 2
    return math.sqrt(rate2)


@njit(cache=True, nogil=True)
def _clearance_at(scene, p: int, j: int, t: float, margin: float, exact: bool, buf) -> tuple[float, bool, bool]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Clearance of plan p and slot j at t: ``(value, contact, degenerate)``.

    ``value`` = distance between the shapes grown by ``margin`` (<= 0 on contact). With ``exact=False``
    a positive value may be a lower bound (the separating-axis gap) when the shapes are apart by more
    than the threshold; contact is always decided exactly.
    """
    E, ecore, S = scene[0], scene[1], scene[5]
    pstart, vstart, prad, verts, arho = scene[10], scene[11], scene[12], scene[13], scene[14]
    pose, poly_e, poly_s, poly_t, rect = buf[4], buf[5], buf[6], buf[7], buf[3]
    mover_pose(E, p, t, pose)
    place(ecore[p], 4, pose[0], pose[1], pose[2], pose[3], poly_e)
    ok = mover_pose(S, j, t, pose)
    _conf_rect(scene, j, t, rect)
    act = scene[6][j]
    best = INF
    contact = False
    if not ok:  # heading undefined at this instant: the circumscribed disc
        poly_s[0, 0] = pose[0]
        poly_s[0, 1] = pose[1]
        n = 1
        radius = arho[act]
        if rect[0] > 0.0 or rect[1] > 0.0:
            n = minkowski_rect(poly_s, 1, rect[0], rect[1], rect[2], rect[3], poly_t)
            for i in range(n):
                poly_s[i, 0] = poly_t[i, 0]
                poly_s[i, 1] = poly_t[i, 1]
        d = polygon_distance(poly_e, 4, poly_s, n) - radius - 2.0 * margin
        return d, d <= 0.0, True
    for q in range(pstart[act], pstart[act + 1]):
        n = vstart[q + 1] - vstart[q]
        place(verts[vstart[q]:], n, pose[0], pose[1], pose[2], pose[3], poly_s)
        if rect[0] > 0.0 or rect[1] > 0.0:
            n = minkowski_rect(poly_s, n, rect[0], rect[1], rect[2], rect[3], poly_t)
            for i in range(n):
                poly_s[i, 0] = poly_t[i, 0]
                poly_s[i, 1] = poly_t[i, 1]
        threshold = prad[q] + 2.0 * margin
        gap = sat_gap(poly_e, 4, poly_s, n)
        if not exact and gap > threshold:
            value = gap - threshold
        elif threshold == 0.0 and n >= 3:
            value = gap if gap > 0.0 else 0.0
            if exact and gap > 0.0:
                value = polygon_distance(poly_e, 4, poly_s, n)
        else:
            value = polygon_distance(poly_e, 4, poly_s, n) - threshold
        if value <= 0.0:
            contact = True
        best = min(best, value)
    return best, contact, False


@njit(cache=True, nogil=True)
def _interval_gap(scene, p: int, j: int, a: float, b: float, margin: float, buf) -> tuple[float, bool]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Separation of the regions plan p and slot j sweep over [a, b] minus ``2 margin`` (> 0: no contact
    anywhere in the interval), and whether the slot's heading was undefined somewhere."""
    E, ecore, erho, S = scene[0], scene[1], scene[2], scene[5]
    arho, ahull, ahull_n, ahull_r = scene[14], scene[15], scene[16], scene[17]
    work, be, bs, rect = buf[0], buf[1], buf[2], buf[3]
    mover_bound(E, p, a, b, work, be)
    defined = mover_bound(S, j, a, b, work, bs)
    _conf_bound(scene, j, a, b, work, rect)
    act = scene[6][j]
    gap = bound_gap(be, ecore[p], 4, 0.0, erho[p], buf[10], bs, ahull[act], ahull_n[act], ahull_r[act],
                    scene[24][act], rect)
    return gap - 2.0 * margin, not defined


@njit(cache=True, nogil=True)
def _subdivide(scene, p: int, j: int, a: float, b: float, margin: float, tol: float, tol_min: float, buf) -> tuple[float, int]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Earliest contact in [a, b] by bisection on swept bounds: ``(time or inf, degenerate intervals)``.

    Intervals whose bounds separate are free. A leaf no longer than ``tol`` is tested exactly at its start,
    middle and end; contact there reports the leaf start (everything before it is certified free, and a
    contact lies within ``tol`` after it). A leaf without such contact is split further, down to
    ``tol_min``, and reported as a near miss if its bounds still touch.
    """
    lo_stack, hi_stack = buf[8], buf[9]
    top = 0
    lo_stack[0] = a
    hi_stack[0] = b
    degenerate = 0
    while top >= 0:
        lo = lo_stack[top]
        hi = hi_stack[top]
        top -= 1
        gap, degen = _interval_gap(scene, p, j, lo, hi, margin, buf)
        if degen:
            degenerate += 1
        if gap > 0.0:
            continue
        width = hi - lo
        if width <= tol:
            for k in range(3):
                t = lo if k == 0 else (0.5 * (lo + hi) if k == 1 else hi)
                value, contact, _ = _clearance_at(scene, p, j, t, margin, False, buf)
                if contact:
                    return lo, degenerate
            if width <= tol_min or top + 2 >= lo_stack.shape[0]:
                return lo, degenerate
        mid = 0.5 * (lo + hi)
        top += 1
        lo_stack[top] = mid
        hi_stack[top] = hi
        top += 1
        lo_stack[top] = lo
        hi_stack[top] = mid
    return INF, degenerate


@njit(cache=True, nogil=True)
def _advance(scene, p: int, j: int, t: float, margin: float, be: NDArrayFloat, bs: NDArrayFloat, rate: float, buf) -> tuple[float, bool, bool]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """One conservative-advancement step at t: ``(safe step in s, contact at t, heading undefined)``.

    Per piece, the best separating axis e at t (fixed in the world from then on) gives a gap g that
    lower-bounds the distance; it can shrink no faster than the largest closing velocity along e allowed
    by the velocity boxes of ``be`` / ``bs`` plus each shape's heading rate times its bounding radius plus
    the confidence growth ``rate``. So no contact happens within ``(g - threshold) / V_e``.
    """
    E, ecore, erho, S = scene[0], scene[1], scene[2], scene[5]
    pstart, vstart, prad, verts, arho, acrho = scene[10], scene[11], scene[12], scene[13], scene[14], scene[24]
    pose, poly_e, poly_s, poly_t, rect = buf[4], buf[5], buf[6], buf[7], buf[3]
    mover_pose(E, p, t, pose)
    place(ecore[p], 4, pose[0], pose[1], pose[2], pose[3], poly_e)
    ok = mover_pose(S, j, t, pose)
    _conf_rect(scene, j, t, rect)
    act = scene[6][j]
    spin = be[12] * erho[p] + bs[12] * acrho[act] + rate
    step = INF
    if not ok:
        poly_s[0, 0] = pose[0]
        poly_s[0, 1] = pose[1]
        n = 1
        if rect[0] > 0.0 or rect[1] > 0.0:
            n = minkowski_rect(poly_s, 1, rect[0], rect[1], rect[2], rect[3], poly_t)
            for i in range(n):
                poly_s[i, 0] = poly_t[i, 0]
                poly_s[i, 1] = poly_t[i, 1]
        d = polygon_distance(poly_e, 4, poly_s, n) - arho[act] - 2.0 * margin
        if d <= 0.0:
            return 0.0, True, True
        speed = relative_speed_bound(be, bs) + spin
        return d / speed, False, True
    for q in range(pstart[act], pstart[act + 1]):
        n = vstart[q + 1] - vstart[q]
        place(verts[vstart[q]:], n, pose[0], pose[1], pose[2], pose[3], poly_s)
        if rect[0] > 0.0 or rect[1] > 0.0:
            n = minkowski_rect(poly_s, n, rect[0], rect[1], rect[2], rect[3], poly_t)
            for i in range(n):
                poly_s[i, 0] = poly_t[i, 0]
                poly_s[i, 1] = poly_t[i, 1]
        threshold = prad[q] + 2.0 * margin
        gap, ex, ey = sat_best_axis(poly_e, 4, poly_s, n)
        if gap <= threshold:
            if threshold == 0.0 and n >= 3:
                return 0.0, True, False
            d = polygon_distance(poly_e, 4, poly_s, n)
            if d <= threshold:
                return 0.0, True, False
            # apart, but the axis gap is no use: advance isotropically on the true distance
            speed = relative_speed_bound(be, bs) + spin
            step = min(step, (d - threshold) / speed)
            continue
        # closing velocity along e: max over the velocity boxes of (v_ego - v_slot) . e
        lo_x = be[8] - bs[9]
        hi_x = be[9] - bs[8]
        lo_y = be[10] - bs[11]
        hi_y = be[11] - bs[10]
        closing = max(lo_x * ex, hi_x * ex) + max(lo_y * ey, hi_y * ey)
        speed = max(closing, 0.0) + spin
        if speed > 0.0:
            step = min(step, (gap - threshold) / speed)
    return step, False, False


@njit(cache=True, nogil=True)
def _first_contact(
    scene, p: int, j: int, a: float, b: float, be: NDArrayFloat, bs: NDArrayFloat, rate: float, margin: float,
    tol: float, tol_min: float, buf,
) -> tuple[float, int]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Earliest contact of plan p and slot j in [a, b]: ``(time or inf, undefined-heading intervals)``.

    Conservative advancement (:func:`_advance`, with the slab's velocity and heading-rate bounds ``be``,
    ``bs``) certifies ``[a, t)`` free step by step. When a step falls below ``tol / 8`` a contact at
    ``t + tol`` settles it (``t* in [t, t + tol]``); otherwise (a graze) the rest of the interval goes to
    :func:`_subdivide`.
    """
    if a == b:
        value, contact, degen = _clearance_at(scene, p, j, a, margin, False, buf)
        return (a if contact else INF), (1 if degen else 0)
    t = a
    degenerate = 0
    for _ in range(200):
        step, contact, degen = _advance(scene, p, j, t, margin, be, bs, rate, buf)
        if degen:
            degenerate += 1
        if contact:
            return t, degenerate
        if not step < INF:
            return INF, degenerate
        if step < 0.125 * tol:
            probe = min(t + tol, b)
            value, contact, _ = _clearance_at(scene, p, j, probe, margin, False, buf)
            if contact:
                return t, degenerate
            break
        t += step
        if t > b:
            return INF, degenerate
    hit, degen_sub = _subdivide(scene, p, j, t, b, margin, tol, tol_min, buf)
    return hit, degenerate + degen_sub


@njit(cache=True, nogil=True)
def _plan_slab_bound(scene, p: int, k: int, edges: NDArrayFloat, margin: float, width: int, ebound, eaabb, evalid) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Bound and swept AABB (grown by ``margin``) of plan p over slab k."""
    E, ecore, erho, estart, eend = scene[0], scene[1], scene[2], scene[3], scene[4]
    a = max(edges[k], estart[p])
    b = min(edges[k + 1], eend[p])
    if a > b:
        evalid[p, k] = False
        return
    evalid[p, k] = True
    work = np.zeros((8, width))
    mover_bound(E, p, a, b, work, ebound[p, k])
    no_rect = np.zeros(4)
    no_rect[2] = 1.0
    bound_aabb(ebound[p, k], ecore[p], 4, 0.0, erho[p], no_rect, eaabb[p, k])
    eaabb[p, k, 0] -= margin
    eaabb[p, k, 1] += margin
    eaabb[p, k, 2] -= margin
    eaabb[p, k, 3] += margin


@njit(cache=True, nogil=True)
def _slot_slab_bound(scene, j: int, k: int, edges: NDArrayFloat, margin: float, width: int, sbound, saabb, srect, srate, svalid) -> int:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Bound, confidence rectangle and swept AABB of slot j over slab k; 1 if its heading is undefined."""
    S, sact, sstart, send, sactive = scene[5], scene[6], scene[7], scene[8], scene[9]
    ahull, ahull_n, ahull_r = scene[15], scene[16], scene[17]
    a = max(edges[k], sstart[j])
    b = min(edges[k + 1], send[j])
    if a > b or not sactive[j]:
        svalid[j, k] = False
        return 0
    svalid[j, k] = True
    work = np.zeros((8, width))
    defined = mover_bound(S, j, a, b, work, sbound[j, k])
    act = sact[j]
    srate[j, k] = _conf_bound(scene, j, a, b, work, srect[j, k])
    bound_aabb(sbound[j, k], ahull[act], ahull_n[act], ahull_r[act], scene[24][act], srect[j, k], saabb[j, k])
    saabb[j, k, 0] -= margin
    saabb[j, k, 1] += margin
    saabb[j, k, 2] -= margin
    saabb[j, k, 3] += margin
    return 0 if defined else 1


@njit(cache=True, nogil=True)
def _width(scene) -> int:  # type: ignore[no-untyped-def]  # pragma: no cover
    return max(scene[5][1].shape[2] * 2 + 2, scene[0][1].shape[2] * 2 + 2, scene[19].shape[2] + 2)


@njit(cache=True, nogil=True, inline="always")
def _aabb_overlap(a: NDArrayFloat, b: NDArrayFloat) -> bool:
    return a[0] <= b[1] and b[0] <= a[1] and a[2] <= b[3] and b[2] <= a[3]


@njit(cache=True, nogil=True)
def _contact_group(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene, g, edges, groups, order, n_modes, margin, tol, tol_min, pairs, detail,
    ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid,
    first, first_actor, first_mode, pair_first, mode_first, degenerate,
):
    """Earliest contacts of the plans of group g (slab by slab, earliest first)."""
    ecore, erho, estart, eend = scene[1], scene[2], scene[3], scene[4]
    sact, sstart, send = scene[6], scene[7], scene[8]
    n_slabs = edges.shape[0] - 1
    n_slots = sact.shape[0]
    buf = _buffers(_width(scene))
    cand = np.empty(n_slots, dtype=np.int64)
    gbox = np.empty(4)
    g0 = groups[g]
    g1 = groups[g + 1]
    best_slot = np.full(g1 - g0, -1, dtype=np.int64)
    for k in range(n_slabs):
        # the group's box in this slab, then the slots that reach it
        gbox[0] = INF
        gbox[1] = -INF
        gbox[2] = INF
        gbox[3] = -INF
        live = False
        for gi in range(g0, g1):
            p = order[gi]
            if not evalid[p, k]:
                continue
            if not pairs and first[p] < edges[k]:
                continue
            live = True
            gbox[0] = min(gbox[0], eaabb[p, k, 0])
            gbox[1] = max(gbox[1], eaabb[p, k, 1])
            gbox[2] = min(gbox[2], eaabb[p, k, 2])
            gbox[3] = max(gbox[3], eaabb[p, k, 3])
        if not live:
            continue
        n_cand = 0
        for j in range(n_slots):
            if svalid[j, k] and _aabb_overlap(gbox, saabb[j, k]):
                cand[n_cand] = j
                n_cand += 1
        if n_cand == 0:
            continue
        for gi in range(g0, g1):
            p = order[gi]
            if not evalid[p, k]:
                continue
            for c in range(n_cand):
                j = cand[c]
                act = sact[j]
                mode = j - act * n_modes
                if not pairs:
                    cutoff = first[p]
                elif detail:
                    cutoff = mode_first[p, act, mode]
                else:
                    cutoff = pair_first[p, act]
                a = max(edges[k], estart[p], sstart[j])
                b = min(edges[k + 1], eend[p], send[j])
                # a contact exactly at the cutoff still competes for the tie-break (lowest slot)
                if a > b or a > cutoff:
                    continue
                if not _aabb_overlap(eaabb[p, k], saabb[j, k]):
                    continue
                gap = bound_gap(ebound[p, k], ecore[p], 4, 0.0, erho[p], buf[10],
                                sbound[j, k], scene[15][act], scene[16][act], scene[17][act],
                                scene[24][act], srect[j, k]) - 2.0 * margin
                if gap > 0.0:
                    continue
                hit, degen = _first_contact(scene, p, j, a, min(b, cutoff), ebound[p, k], sbound[j, k], srate[j, k],
                                            margin, tol, tol_min, buf)
                degenerate[p] += degen
                if hit > cutoff:
                    hit = INF
                if hit < INF:
                    if detail and hit < mode_first[p, act, mode]:
                        mode_first[p, act, mode] = hit
                    if hit < pair_first[p, act]:
                        pair_first[p, act] = hit
                    if hit < first[p] or (hit == first[p] and j < best_slot[gi - g0]):
                        first[p] = hit
                        best_slot[gi - g0] = j
    for gi in range(g0, g1):
        p = order[gi]
        j = best_slot[gi - g0]
        if j >= 0:
            first_actor[p] = sact[j]
            first_mode[p] = j - sact[j] * n_modes


@njit(cache=True, nogil=True)
def _clearance_group(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene, g, edges, groups, order, margin, cap, first,
    ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid, clear,
):
    """Minimum clearance over the checked interval per plan of group g, to 1 cm, below ``cap``.

    Branch and bound over time per (plan, slot): an interval's lower bound is the larger of the
    swept-region separation and ``c(mid) - V w / 2`` (clearance cannot shrink faster than the relative
    speed bound V); the upper bound is the best exact clearance found so far. Plans with a contact get 0.
    """
    ecore, erho, estart, eend = scene[1], scene[2], scene[3], scene[4]
    sact, sstart, send = scene[6], scene[7], scene[8]
    n_slabs = edges.shape[0] - 1
    n_slots = sact.shape[0]
    buf = _buffers(_width(scene))
    lo_stack = np.empty(STACK)
    hi_stack = np.empty(STACK)
    for gi in range(groups[g], groups[g + 1]):
        p = order[gi]
        if first[p] < INF:
            clear[p] = 0.0
            continue
        best = cap
        for k in range(n_slabs):
            if not evalid[p, k]:
                continue
            for j in range(n_slots):
                if not svalid[j, k]:
                    continue
                # AABB distance (both boxes include the margin) as a first lower bound
                dx = max(0.0, max(saabb[j, k, 0] - eaabb[p, k, 1], eaabb[p, k, 0] - saabb[j, k, 1]))
                dy = max(0.0, max(saabb[j, k, 2] - eaabb[p, k, 3], eaabb[p, k, 2] - saabb[j, k, 3]))
                if dx * dx + dy * dy >= best * best:
                    continue
                act = sact[j]
                lower = bound_gap(ebound[p, k], ecore[p], 4, 0.0, erho[p], buf[10],
                                  sbound[j, k], scene[15][act], scene[16][act], scene[17][act],
                                  scene[24][act], srect[j, k]) - 2.0 * margin
                if lower >= best:
                    continue
                a = max(edges[k], estart[p], sstart[j])
                b = min(edges[k + 1], eend[p], send[j])
                if a > b:
                    continue
                speed = INF
                if sbound[j, k, 7] < 0.5 and ebound[p, k, 7] < 0.5:
                    speed = (relative_speed_bound(ebound[p, k], sbound[j, k])
                             + ebound[p, k, 12] * erho[p] + sbound[j, k, 12] * scene[24][act] + srate[j, k])
                top = 0
                lo_stack[0] = a
                hi_stack[0] = b
                while top >= 0:
                    lo = lo_stack[top]
                    hi = hi_stack[top]
                    top -= 1
                    mid = 0.5 * (lo + hi)
                    value, _, _ = _clearance_at(scene, p, j, mid, margin, True, buf)
                    value = max(value, 0.0)
                    if value < best:
                        best = value
                    bound_low = value - speed * 0.5 * (hi - lo) if speed < INF else -INF
                    if bound_low >= best - 0.01 or hi - lo < 1e-9:
                        continue
                    gap, _ = _interval_gap(scene, p, j, lo, hi, margin, buf)
                    if gap >= best - 0.01:
                        continue
                    if top + 2 >= STACK:
                        continue
                    top += 1
                    lo_stack[top] = mid
                    hi_stack[top] = hi
                    top += 1
                    lo_stack[top] = lo
                    hi_stack[top] = mid
        clear[p] = best if best < cap else INF


# -- entry points: serial (nogil, for callers with their own threads) and parallel over plan groups ------
@njit(cache=True, nogil=True)
def slab_bounds_serial(scene, edges, margin, ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Per mover and slab: bounds, swept AABBs, confidence rectangles; returns undefined-heading count."""
    width = _width(scene)
    n_slabs = edges.shape[0] - 1
    for p in range(scene[1].shape[0]):
        for k in range(n_slabs):
            _plan_slab_bound(scene, p, k, edges, margin, width, ebound, eaabb, evalid)
    count = 0
    for j in range(scene[6].shape[0]):
        for k in range(n_slabs):
            count += _slot_slab_bound(scene, j, k, edges, margin, width, sbound, saabb, srect, srate, svalid)
    return count


@njit(cache=True, nogil=True, parallel=True)
def slab_bounds_parallel(scene, edges, margin, ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Parallel twin of :func:`slab_bounds_serial`."""
    # numba cannot pass tuples into a parallel loop body: unpack here, rebuild inside
    (e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11,) = scene[0]
    (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11,) = scene[5]
    ecore, erho, estart, eend = scene[1], scene[2], scene[3], scene[4]
    sact, sstart, send, sactive = scene[6], scene[7], scene[8], scene[9]
    pstart, vstart, prad, verts, arho = scene[10], scene[11], scene[12], scene[13], scene[14]
    ahull, ahull_n, ahull_r, kappa, ls = scene[15], scene[16], scene[17], scene[18], scene[19]
    lsdeg, wsc, hasconf, aframe, acrho = scene[20], scene[21], scene[22], scene[23], scene[24]
    width = _width(scene)
    n_slabs = edges.shape[0] - 1
    n_plans = ecore.shape[0]
    n_slots = sact.shape[0]
    for idx in prange(n_plans * n_slabs):
        sc = ((e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11), ecore, erho, estart, eend, (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11), sact, sstart, send, sactive, pstart, vstart, prad, verts, arho, ahull, ahull_n, ahull_r, kappa, ls, lsdeg, wsc, hasconf, aframe, acrho)
        _plan_slab_bound(sc, idx // n_slabs, idx % n_slabs, edges, margin, width, ebound, eaabb, evalid)
    counts = np.zeros(n_slots * n_slabs, dtype=np.int64)
    for idx in prange(n_slots * n_slabs):
        sc = ((e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11), ecore, erho, estart, eend, (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11), sact, sstart, send, sactive, pstart, vstart, prad, verts, arho, ahull, ahull_n, ahull_r, kappa, ls, lsdeg, wsc, hasconf, aframe, acrho)
        counts[idx] = _slot_slab_bound(sc, idx // n_slabs, idx % n_slabs, edges, margin, width,
                                       sbound, saabb, srect, srate, svalid)
    return counts.sum()


@njit(cache=True, nogil=True)
def contact_serial(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene, edges, groups, order, n_modes, margin, tol, tol_min, pairs, detail,
    ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid,
    first, first_actor, first_mode, pair_first, mode_first, degenerate,
):
    """Certified continuous contact search (see :func:`polycheck.checking.check`), serial."""
    for g in range(groups.shape[0] - 1):
        _contact_group(scene, g, edges, groups, order, n_modes, margin, tol, tol_min, pairs, detail,
                       ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid,
                       first, first_actor, first_mode, pair_first, mode_first, degenerate)


@njit(cache=True, nogil=True, parallel=True)
def contact_parallel(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene, edges, groups, order, n_modes, margin, tol, tol_min, pairs, detail,
    ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid,
    first, first_actor, first_mode, pair_first, mode_first, degenerate,
):
    """Parallel twin of :func:`contact_serial` (prange over plan groups)."""
    # numba cannot pass tuples into a parallel loop body: unpack here, rebuild inside
    (e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11,) = scene[0]
    (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11,) = scene[5]
    ecore, erho, estart, eend = scene[1], scene[2], scene[3], scene[4]
    sact, sstart, send, sactive = scene[6], scene[7], scene[8], scene[9]
    pstart, vstart, prad, verts, arho = scene[10], scene[11], scene[12], scene[13], scene[14]
    ahull, ahull_n, ahull_r, kappa, ls = scene[15], scene[16], scene[17], scene[18], scene[19]
    lsdeg, wsc, hasconf, aframe, acrho = scene[20], scene[21], scene[22], scene[23], scene[24]
    for g in prange(groups.shape[0] - 1):
        sc = ((e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11), ecore, erho, estart, eend, (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11), sact, sstart, send, sactive, pstart, vstart, prad, verts, arho, ahull, ahull_n, ahull_r, kappa, ls, lsdeg, wsc, hasconf, aframe, acrho)
        _contact_group(sc, g, edges, groups, order, n_modes, margin, tol, tol_min, pairs, detail,
                       ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid,
                       first, first_actor, first_mode, pair_first, mode_first, degenerate)


@njit(cache=True, nogil=True)
def clearance_serial(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene, edges, groups, order, margin, cap, first, ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid, clear,
):
    """Continuous clearance per plan, serial."""
    for g in range(groups.shape[0] - 1):
        _clearance_group(scene, g, edges, groups, order, margin, cap, first,
                         ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid, clear)


@njit(cache=True, nogil=True, parallel=True)
def clearance_parallel(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene, edges, groups, order, margin, cap, first, ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid, clear,
):
    """Parallel twin of :func:`clearance_serial`."""
    # numba cannot pass tuples into a parallel loop body: unpack here, rebuild inside
    (e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11,) = scene[0]
    (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11,) = scene[5]
    ecore, erho, estart, eend = scene[1], scene[2], scene[3], scene[4]
    sact, sstart, send, sactive = scene[6], scene[7], scene[8], scene[9]
    pstart, vstart, prad, verts, arho = scene[10], scene[11], scene[12], scene[13], scene[14]
    ahull, ahull_n, ahull_r, kappa, ls = scene[15], scene[16], scene[17], scene[18], scene[19]
    lsdeg, wsc, hasconf, aframe, acrho = scene[20], scene[21], scene[22], scene[23], scene[24]
    for g in prange(groups.shape[0] - 1):
        sc = ((e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11), ecore, erho, estart, eend, (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11), sact, sstart, send, sactive, pstart, vstart, prad, verts, arho, ahull, ahull_n, ahull_r, kappa, ls, lsdeg, wsc, hasconf, aframe, acrho)
        _clearance_group(sc, g, edges, groups, order, margin, cap, first,
                         ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid, clear)
