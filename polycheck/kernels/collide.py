"""Continuous-time collision kernels: many ego plans against many predicted actor slots.

The scene is one flat tuple (built by :func:`polycheck.scene.build_scene`; flat because numba increfs
every array of a nested tuple it unpacks, which costs tens of nanoseconds per call in the hot loops):

====  =========  =================================================================================
0-3   emi..emw   mover table of the P plans (:mod:`polycheck.kernels.motion`)
4     ecore      ``(P, 4, 2)`` ego box corners in the reference point's frame (ref_offset applied)
5     erho       ``(P,)`` largest distance of an ego corner from the reference point
6-7   estart/end ``(P,)`` validity on the prediction clock
8-11  smi..smw   mover table of the N = (A + S) × M actor slots (static pieces appended as actors)
12    sact       ``(N,)`` actor of each slot
13-14 sstart/end ``(N,)`` validity
15    sactive    ``(N,)`` slot takes part
16    pstart     ``(A + 1,)`` actor a owns pieces ``pstart[a]:pstart[a + 1]``
17    vstart     ``(Q + 1,)`` piece q has body-frame vertices ``verts[vstart[q]:vstart[q + 1]]``
18    prad       ``(Q,)`` piece radius (a piece is a convex polygon grown by its radius)
19    verts      ``(V, 2)``
20    arho       ``(A,)`` bounding radius (vertex norm + radius)
21-23 ahull...   ``(A, H, 2)`` convex hull of all pieces, its vertex count, the largest piece radius
24    kappa      ``-ln(1 - alpha)`` of the confidence region (0 = off)
25    lsc        ``(N, 4 Ks)`` log-scale polynomials of c_x, c_y and their d/dtau (offsets 0, Ks, 2Ks, 3Ks)
26    lsdeg      ``(N,)`` their degree
27    wsc        ``(N, K, 2)`` waypoint Laplace scales (linear in between)
28    hasconf    ``(N,)`` slot has scales
29    aframe     ``(A, 2)`` cos, sin of each actor's scale frame
30    acrho      ``(A,)`` largest core-vertex norm (rotation moves no shape point faster than
                 ``|omega| acrho``: discs turn into themselves)
31    abox       ``(A, 2)`` half length and width when the actor is one centred box (fast path), else 0
====  =========  =================================================================================

Contact means the shapes, grown by ``margin`` each, overlap: ``dist - radii - 2 margin <= 0`` (touching
counts). All times are seconds on the prediction clock. See :func:`polycheck.checking.check` for the
guarantee of the continuous search.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from polycheck._typing import NDArrayFloat
from polycheck.kernels.geometry import (
    box_distance,
    box_gap,
    minkowski_rect,
    place,
    polygon_distance,
    sat_best_axis,
    sat_gap,
)
from polycheck.kernels.motion import (
    BOUND_SIZE,
    bound_aabb,
    bound_gap,
    mover_bound,
    mover_pose,
    path_box,
    relative_speed_bound,
    safe_step,
    spin_speed,
    to_bernstein,
    waypoint_segment,
)

INF = math.inf
MAX_POLY = 64  # vertices of a placed piece, incl. a confidence rectangle
STACK = 256
#: Branch-and-bound nodes the clearance may spend per (plan, slot, slab) before it settles for a lower bound.
CLEARANCE_NODES = 4096


@njit(cache=True, nogil=True)
def _buffers(width: int):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Thread-local scratch: (work, bound_e, bound_s, rect, pose_e, poly_e, poly_s, poly_t, stack_lo,
    stack_hi, no_rect, pose_s, no_matrices)."""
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
        np.zeros(4),
        np.zeros((1, 1, 1, 1)),
    )


@njit(cache=True, nogil=True)
def _width(scene) -> int:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Columns the ``work`` scratch needs (Bernstein points of degree <= 2 D and of the log-scales)."""
    return max(scene[2].shape[1] // 5 + 2, scene[10].shape[1] // 5 + 2, scene[25].shape[1] // 4 + 2)


@njit(cache=True, nogil=True)
def conf_rect(scene, j: int, t: float, rect: NDArrayFloat) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Confidence rectangle of slot j at t: ``(qx, qy, cos, sin)`` with ``q = kappa b(t)``; zeros if off."""
    kappa, hasconf, aframe = scene[24], scene[28], scene[29]
    a = scene[12][j]
    rect[2] = aframe[a, 0]
    rect[3] = aframe[a, 1]
    if kappa == 0.0 or not hasconf[j]:
        rect[0] = 0.0
        rect[1] = 0.0
        return
    smi, smf, smw = scene[8], scene[9], scene[11]
    lsc, lsdeg, wsc = scene[25], scene[26], scene[27]
    if smi[j, 0] == 0:
        ks = lsc.shape[1] // 4
        tau = (t - smf[j, 1]) / smf[j, 0]
        for c in range(2):
            acc = 0.0
            for n in range(lsdeg[j], -1, -1):
                acc = acc * tau + lsc[j, c * ks + n]
            rect[c] = kappa * math.exp(acc)
        return
    count = smi[j, 3]
    if count == 1:
        rect[0] = kappa * wsc[j, 0, 0]
        rect[1] = kappa * wsc[j, 0, 1]
        return
    i = waypoint_segment(smw, j, count, t)
    f = min(1.0, max(0.0, (t - smw[j, i, 0]) / (smw[j, i + 1, 0] - smw[j, i, 0])))
    rect[0] = kappa * (wsc[j, i, 0] + f * (wsc[j, i + 1, 0] - wsc[j, i, 0]))
    rect[1] = kappa * (wsc[j, i, 1] + f * (wsc[j, i + 1, 1] - wsc[j, i, 1]))


@njit(cache=True, nogil=True)
def conf_bound(scene, j: int, a: float, b: float, work: NDArrayFloat, rect: NDArrayFloat) -> float:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Largest confidence rectangle of slot j over [a, b] into ``rect``; returns a bound on |dq/dt| (m/s)."""
    kappa, hasconf, aframe = scene[24], scene[28], scene[29]
    act = scene[12][j]
    rect[2] = aframe[act, 0]
    rect[3] = aframe[act, 1]
    if kappa == 0.0 or not hasconf[j]:
        rect[0] = 0.0
        rect[1] = 0.0
        return 0.0
    smi, smf, smw = scene[8], scene[9], scene[11]
    lsc, lsdeg, wsc = scene[25], scene[26], scene[27]
    rate2 = 0.0
    if smi[j, 0] == 0:
        ks = lsc.shape[1] // 4
        T = smf[j, 0]
        ta = (a - smf[j, 1]) / T
        tb = (b - smf[j, 1]) / T
        d = lsdeg[j]
        for c in range(2):
            to_bernstein(lsc, j, c * ks, d, ta, tb, work, 6)
            hi = -INF
            for i in range(d + 1):
                hi = max(hi, work[6, i])
            q = kappa * math.exp(hi)
            rect[c] = q
            # d/dt exp(p) = exp(p) p' / T; bound p' by the Bernstein points of its derivative
            slope = 0.0
            if d >= 1:
                to_bernstein(lsc, j, (2 + c) * ks, d - 1, ta, tb, work, 6)
                for i in range(d):
                    slope = max(slope, abs(work[6, i]))
            rate2 += (q * slope / T) ** 2
        return math.sqrt(rate2)
    count = smi[j, 3]
    if count == 1:
        rect[0] = kappa * wsc[j, 0, 0]
        rect[1] = kappa * wsc[j, 0, 1]
        return 0.0
    i0 = waypoint_segment(smw, j, count, a)
    i1 = waypoint_segment(smw, j, count, b)
    for c in range(2):
        hi = 0.0
        slope = 0.0
        for i in range(i0, i1 + 2):
            hi = max(hi, wsc[j, i, c])
        for i in range(i0, i1 + 1):
            slope = max(slope, abs(wsc[j, i + 1, c] - wsc[j, i, c]) / (smw[j, i + 1, 0] - smw[j, i, 0]))
        rect[c] = kappa * hi
        rate2 += (kappa * slope) ** 2
    return math.sqrt(rate2)


@njit(cache=True, nogil=True)
def _grow_by_rect(
    poly: NDArrayFloat, n: int, rect: NDArrayFloat, tmp: NDArrayFloat
) -> int:  # pragma: no cover
    """``poly ⊕ rect`` in place (no-op for a zero rectangle); returns the vertex count."""
    if rect[0] == 0.0 and rect[1] == 0.0:
        return n
    m = minkowski_rect(poly, n, rect[0], rect[1], rect[2], rect[3], tmp)
    for i in range(m):
        poly[i, 0] = tmp[i, 0]
        poly[i, 1] = tmp[i, 1]
    return m


@njit(cache=True, nogil=True)
def pose_clearance(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene,
    p: int,
    j: int,
    ep: NDArrayFloat,
    sp: NDArrayFloat,
    ok: bool,
    rect: NDArrayFloat,
    margin: float,
    exact: bool,
    buf,
) -> float:
    """Clearance of plan p at pose ``ep`` and slot j at pose ``sp`` (both ``(x, y, cos, sin)``; ``ok`` False
    when the slot's heading is undefined: its circumscribed disc is used), with the confidence rectangle
    ``rect``: the distance between the shapes grown by ``margin``, <= 0 on contact.

    With ``exact=False`` a positive value may be a lower bound (the separating-axis gap) when the shapes
    are apart by more than the threshold; a contact (value <= 0) is always decided exactly.
    """
    ecore = scene[4]
    act = scene[12][j]
    abox = scene[31]
    if ok and abox[act, 0] > 0.0 and rect[0] == 0.0 and rect[1] == 0.0:
        # fast path: two rectangles; the separating-axis gap is exact for overlap
        off = 0.5 * (ecore[p, 0, 0] + ecore[p, 1, 0])
        gap, _, _ = box_gap(
            ep[0] + ep[2] * off,
            ep[1] + ep[3] * off,
            ep[2],
            ep[3],
            0.5 * (ecore[p, 0, 0] - ecore[p, 1, 0]),
            ecore[p, 0, 1],
            sp[0],
            sp[1],
            sp[2],
            sp[3],
            abox[act, 0],
            abox[act, 1],
        )
        threshold = 2.0 * margin
        if gap > threshold and not exact:
            return gap - threshold
        if gap <= 0.0:
            return gap - threshold if threshold > 0.0 else 0.0
        if threshold == 0.0 and not exact:
            return gap
        return (
            box_distance(
                ep[0] + ep[2] * off,
                ep[1] + ep[3] * off,
                ep[2],
                ep[3],
                0.5 * (ecore[p, 0, 0] - ecore[p, 1, 0]),
                ecore[p, 0, 1],
                sp[0],
                sp[1],
                sp[2],
                sp[3],
                abox[act, 0],
                abox[act, 1],
            )
            - threshold
        )
    pstart, vstart, prad, verts, arho = scene[16], scene[17], scene[18], scene[19], scene[20]
    poly_e, poly_s, poly_t = buf[5], buf[6], buf[7]
    place(ecore[p], 4, ep[0], ep[1], ep[2], ep[3], poly_e)
    if not ok:
        poly_s[0, 0] = sp[0]
        poly_s[0, 1] = sp[1]
        n = _grow_by_rect(poly_s, 1, rect, poly_t)
        return polygon_distance(poly_e, 4, poly_s, n) - arho[act] - 2.0 * margin
    best = INF
    for q in range(pstart[act], pstart[act + 1]):
        n = vstart[q + 1] - vstart[q]
        place(verts[vstart[q] :], n, sp[0], sp[1], sp[2], sp[3], poly_s)
        n = _grow_by_rect(poly_s, n, rect, poly_t)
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
        best = min(best, value)
    return best


@njit(cache=True, nogil=True)
def clearance_at(
    scene, p: int, j: int, t: float, margin: float, exact: bool, buf
) -> tuple[float, bool, bool]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """:func:`pose_clearance` at time t: ``(value, contact, heading undefined)``."""
    ep, sp, rect = buf[4], buf[11], buf[3]
    mover_pose(scene[0], scene[1], scene[2], scene[3], p, t, ep)
    ok = mover_pose(scene[8], scene[9], scene[10], scene[11], j, t, sp)
    if scene[24] > 0.0:
        conf_rect(scene, j, t, rect)
    else:
        rect[0] = 0.0
        rect[1] = 0.0
    value = pose_clearance(scene, p, j, ep, sp, ok, rect, margin, exact, buf)
    return value, value <= 0.0, not ok


@njit(cache=True, nogil=True)
def interval_gap(scene, p: int, j: int, a: float, b: float, margin: float, buf) -> tuple[float, bool, float]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Separation of the regions plan p and slot j sweep over [a, b] minus ``2 margin`` (> 0: no contact
    anywhere in the interval), whether the slot's heading was undefined somewhere, and a bound (m/s) on
    how fast the clearance can shrink over [a, b] (:func:`pair_speed` of the interval's own bounds)."""
    work, be, bs, rect = buf[0], buf[1], buf[2], buf[3]
    mover_bound(scene[0], scene[1], scene[2], scene[3], p, a, b, work, be, buf[12], -1)
    defined = mover_bound(scene[8], scene[9], scene[10], scene[11], j, a, b, work, bs, buf[12], -1)
    rate = conf_bound(scene, j, a, b, work, rect)
    act = scene[12][j]
    speed = pair_speed(be, bs, scene[5][p], scene[30][act], rate)
    gap = bound_gap(
        be,
        scene[4][p],
        4,
        0.0,
        scene[5][p],
        buf[10],
        bs,
        scene[21][act],
        scene[22][act],
        scene[23][act],
        scene[30][act],
        rect,
    )
    return gap - 2.0 * margin, not defined, speed


@njit(cache=True, nogil=True, inline="always")
def pair_speed(be: NDArrayFloat, bs: NDArrayFloat, rho_e: float, rho_s: float, rate: float) -> float:
    """Bound (m/s) on how fast any point of the ego (within ``rho_e`` of its reference point) and of the
    slot's shape (core within ``rho_s``) approach each other under the bounds ``be``/``bs``, plus the
    confidence growth ``rate``: the clearance cannot shrink faster. inf if a heading rate is unbounded
    (only where that shape's core has extent: rotation does not move a disc)."""
    return relative_speed_bound(be, bs) + spin_speed(be[12], rho_e) + spin_speed(bs[12], rho_s) + rate


@njit(cache=True, nogil=True)
def _subdivide(
    scene, p: int, j: int, a: float, b: float, margin: float, tol: float, tol_min: float, speed: float, buf
) -> tuple[float, int]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Earliest contact in [a, b] by bisection: ``(time or inf, degenerate intervals)``.

    An interval is free when the regions the two shapes sweep over it are separated, or when the exact
    clearance c at its middle exceeds ``V * width / 2``, V bounding how fast the clearance can shrink
    (the smaller of ``speed``, valid over [a, b], and the interval's own bound, which tightens as it
    shrinks; this settles rounded shapes near corners and polygons whose edge normals the swept boxes'
    axes do not include). A leaf no longer than ``tol`` is tested exactly at its start, middle and end;
    contact there reports the leaf start (everything before it is certified free, and a contact lies
    within ``tol`` after it). A leaf without such contact is split further, down to ``tol_min``, and
    reported as a near miss: its clearance is then at most ``V * tol_min / 2`` with the leaf's own V (a
    leaf is reported without that bound only where V is unbounded, which the check's heading floor
    excludes). A stack overflow (never at the depths ``tol_min`` allows) reports the interval start: a
    contact is never missed.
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
        gap, degen, local = interval_gap(scene, p, j, lo, hi, margin, buf)
        if degen:
            degenerate += 1
        if gap > 0.0:
            continue
        width = hi - lo
        v = min(speed, local)
        if v < INF:
            value, contact, _ = clearance_at(scene, p, j, 0.5 * (lo + hi), margin, True, buf)
            if value - v * 0.5 * width > 0.0:
                continue
        if width <= tol:
            for k in range(3):
                t = lo if k == 0 else (0.5 * (lo + hi) if k == 1 else hi)
                _, contact, _ = clearance_at(scene, p, j, t, margin, False, buf)
                if contact:
                    return lo, degenerate
            if width <= tol_min or top + 2 >= lo_stack.shape[0]:
                return lo, degenerate
        elif top + 2 >= lo_stack.shape[0]:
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
def _advance(
    scene, p: int, j: int, t: float, margin: float, be: NDArrayFloat, bs: NDArrayFloat, rate: float, buf
) -> tuple[float, bool, bool]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """One conservative-advancement step at t: ``(safe step in s, contact at t, heading undefined)``.

    Per piece, the best separating axis e at t (fixed in the world from then on) gives a gap g that
    lower-bounds the distance; it can shrink no faster than the largest closing velocity along e allowed
    by the velocity boxes of ``be`` / ``bs``, plus each shape's heading-rate bound times its core radius
    (0 for a disc, whatever the rate), plus the confidence growth ``rate``. So no contact happens within
    ``(g - threshold) / V_e``. Where the slot's heading is undefined at t, or its heading rate unbounded
    over the slab, the slot is bounded by its circumscribed disc (which no rotation moves) for the step;
    contact is still decided on the true shape where the heading is defined. A step of 0 means no
    progress could be certified (the caller refines).
    """
    ecore, erho = scene[4], scene[5]
    ep, sp, rect = buf[11], buf[4], buf[3]
    mover_pose(scene[0], scene[1], scene[2], scene[3], p, t, ep)
    ok = mover_pose(scene[8], scene[9], scene[10], scene[11], j, t, sp)
    if scene[24] > 0.0:
        conf_rect(scene, j, t, rect)
    else:
        rect[0] = 0.0
        rect[1] = 0.0
    act = scene[12][j]
    spin_e = spin_speed(be[12], erho[p])
    spin_s = spin_speed(bs[12], scene[30][act])
    spin = spin_e + spin_s + rate
    abox = scene[31]
    if ok and spin < INF and abox[act, 0] > 0.0 and rect[0] == 0.0 and rect[1] == 0.0 and margin == 0.0:
        off = 0.5 * (ecore[p, 0, 0] + ecore[p, 1, 0])
        gap, ex, ey = box_gap(
            ep[0] + ep[2] * off,
            ep[1] + ep[3] * off,
            ep[2],
            ep[3],
            0.5 * (ecore[p, 0, 0] - ecore[p, 1, 0]),
            ecore[p, 0, 1],
            sp[0],
            sp[1],
            sp[2],
            sp[3],
            abox[act, 0],
            abox[act, 1],
        )
        if gap <= 0.0:
            return 0.0, True, False
        closing = max((be[8] - bs[9]) * ex, (be[9] - bs[8]) * ex) + max(
            (be[10] - bs[11]) * ey, (be[11] - bs[10]) * ey
        )
        return safe_step(gap, max(closing, 0.0) + spin), False, False
    pstart, vstart, prad, verts, arho = scene[16], scene[17], scene[18], scene[19], scene[20]
    poly_e, poly_s, poly_t = buf[5], buf[6], buf[7]
    place(ecore[p], 4, ep[0], ep[1], ep[2], ep[3], poly_e)
    if ok and spin_s < INF:
        step = INF
        for q in range(pstart[act], pstart[act + 1]):
            n = vstart[q + 1] - vstart[q]
            place(verts[vstart[q] :], n, sp[0], sp[1], sp[2], sp[3], poly_s)
            n = _grow_by_rect(poly_s, n, rect, poly_t)
            threshold = prad[q] + 2.0 * margin
            gap, ex, ey = sat_best_axis(poly_e, 4, poly_s, n)
            if gap <= threshold:
                if threshold == 0.0 and n >= 3:
                    return 0.0, True, False
                d = polygon_distance(poly_e, 4, poly_s, n)
                if d <= threshold:
                    return 0.0, True, False
                # apart, but the axis gap is no use: advance isotropically on the true distance
                step = min(step, safe_step(d - threshold, relative_speed_bound(be, bs) + spin))
                continue
            closing = max((be[8] - bs[9]) * ex, (be[9] - bs[8]) * ex) + max(
                (be[10] - bs[11]) * ey, (be[11] - bs[10]) * ey
            )
            step = min(step, safe_step(gap - threshold, max(closing, 0.0) + spin))
        return step, False, False
    if ok:  # the heading rate is unbounded: contact on the true shape, the step on the disc
        for q in range(pstart[act], pstart[act + 1]):
            n = vstart[q + 1] - vstart[q]
            place(verts[vstart[q] :], n, sp[0], sp[1], sp[2], sp[3], poly_s)
            n = _grow_by_rect(poly_s, n, rect, poly_t)
            if polygon_distance(poly_e, 4, poly_s, n) <= prad[q] + 2.0 * margin:
                return 0.0, True, False
    # the circumscribed disc: no rotation of the slot moves it
    poly_s[0, 0] = sp[0]
    poly_s[0, 1] = sp[1]
    n = _grow_by_rect(poly_s, 1, rect, poly_t)
    d = polygon_distance(poly_e, 4, poly_s, n) - arho[act] - 2.0 * margin
    if d <= 0.0:  # contact under the disc semantics where the heading is undefined; else no progress
        return 0.0, not ok, not ok
    return safe_step(d, relative_speed_bound(be, bs) + spin_e + rate), False, not ok


@njit(cache=True, nogil=True, inline="always")
def _advance_box(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    emi,
    emf,
    emc,
    emw,
    ecore,
    erho,
    smi,
    smf,
    smc,
    smw,
    acrho,
    abox,
    act: int,
    p: int,
    j: int,
    t: float,
    be: NDArrayFloat,
    bs: NDArrayFloat,
    ep: NDArrayFloat,
    sp: NDArrayFloat,
) -> tuple[float, bool, bool]:
    """:func:`_advance` for the common case (a plain box actor, no margin, no confidence region), with the
    arrays passed one by one: ``(step, contact, fell back)``; ``fell back`` means the slot's heading is
    undefined at t and the caller must use the general step."""
    mover_pose(emi, emf, emc, emw, p, t, ep)
    if not mover_pose(smi, smf, smc, smw, j, t, sp):
        return 0.0, False, True
    off = 0.5 * (ecore[p, 0, 0] + ecore[p, 1, 0])
    gap, ex, ey = box_gap(
        ep[0] + ep[2] * off,
        ep[1] + ep[3] * off,
        ep[2],
        ep[3],
        0.5 * (ecore[p, 0, 0] - ecore[p, 1, 0]),
        ecore[p, 0, 1],
        sp[0],
        sp[1],
        sp[2],
        sp[3],
        abox[act, 0],
        abox[act, 1],
    )
    if gap <= 0.0:
        return 0.0, True, False
    closing = max((be[8] - bs[9]) * ex, (be[9] - bs[8]) * ex) + max(
        (be[10] - bs[11]) * ey, (be[11] - bs[10]) * ey
    )
    speed = max(closing, 0.0) + spin_speed(be[12], erho[p]) + spin_speed(bs[12], acrho[act])
    return safe_step(gap, speed), False, False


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
def _first_contact_box(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    emi,
    emf,
    emc,
    emw,
    ecore,
    erho,
    smi,
    smf,
    smc,
    smw,
    acrho,
    abox,
    act: int,
    p: int,
    j: int,
    a: float,
    b: float,
    be: NDArrayFloat,
    bs: NDArrayFloat,
    tol: float,
    ep: NDArrayFloat,
    sp: NDArrayFloat,
) -> tuple[float, float, bool]:
    """The fast path of :func:`_first_contact` (plain box actor, no margin, no confidence region):
    ``(contact time or inf, where it stopped, settled)``; not settled (a graze, or an undefined heading)
    means the caller continues from the returned time with the general search."""
    t = a
    for _ in range(200):
        step, contact, fell_back = _advance_box(
            emi, emf, emc, emw, ecore, erho, smi, smf, smc, smw, acrho, abox, act, p, j, t, be, bs, ep, sp
        )
        if fell_back:
            return INF, t, False
        if contact:
            return t, t, True
        if not step < INF:
            return INF, t, True
        if step < 0.125 * tol:
            probe = min(t + tol, b)
            _, contact, fell_back = _advance_box(
                emi,
                emf,
                emc,
                emw,
                ecore,
                erho,
                smi,
                smf,
                smc,
                smw,
                acrho,
                abox,
                act,
                p,
                j,
                probe,
                be,
                bs,
                ep,
                sp,
            )
            if contact:
                return t, t, True
            return INF, t, False
        t += step
        if t > b:
            return INF, t, True
    return INF, t, False


@njit(cache=True, nogil=True)
def _first_contact(
    scene,
    p: int,
    j: int,
    a: float,
    b: float,
    be: NDArrayFloat,
    bs: NDArrayFloat,
    rate: float,
    margin: float,
    tol: float,
    tol_min: float,
    buf,
) -> tuple[float, int]:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Earliest contact of plan p and slot j in [a, b]: ``(time or inf, undefined-heading intervals)``.

    Conservative advancement (:func:`_advance`, with the slab's velocity and heading-rate bounds ``be``,
    ``bs``) certifies ``[a, t)`` free step by step. When a step falls below ``tol / 8`` a contact at
    ``t + tol`` settles it (``t* in [t, t + tol]``); otherwise (a graze) the rest of the interval goes to
    :func:`_subdivide`.
    """
    if a == b:
        _, contact, degen = clearance_at(scene, p, j, a, margin, False, buf)
        return (a if contact else INF), (1 if degen else 0)
    emi, emf, emc, emw, ecore, erho = scene[0], scene[1], scene[2], scene[3], scene[4], scene[5]
    smi, smf, smc, smw, acrho, abox = scene[8], scene[9], scene[10], scene[11], scene[30], scene[31]
    act = scene[12][j]
    fast = abox[act, 0] > 0.0 and margin == 0.0 and (scene[24] == 0.0 or not scene[28][j])
    ep, sp = buf[11], buf[4]
    t = a
    degenerate = 0
    for _ in range(200):
        fell_back = True
        if fast:
            step, contact, fell_back = _advance_box(
                emi, emf, emc, emw, ecore, erho, smi, smf, smc, smw, acrho, abox, act, p, j, t, be, bs, ep, sp
            )
        if fell_back:
            step, contact, degen = _advance(scene, p, j, t, margin, be, bs, rate, buf)
            if degen:
                degenerate += 1
        if contact:
            return t, degenerate
        if not step < INF:
            return INF, degenerate
        if step < 0.125 * tol:
            _, contact, _ = clearance_at(scene, p, j, min(t + tol, b), margin, False, buf)
            if contact:
                return t, degenerate
            break
        t += step
        if t > b:
            return INF, degenerate
    # the isotropic bound on how fast the clearance can shrink over the slab (inf if unbounded)
    speed = pair_speed(be, bs, scene[5][p], scene[30][scene[12][j]], rate)
    if not speed < INF:
        speed = INF
    hit, degen_sub = _subdivide(scene, p, j, t, b, margin, tol, tol_min, speed, buf)
    return hit, degenerate + degen_sub


@njit(cache=True, nogil=True)
def _plan_slab_bounds(
    scene, p0: int, p1: int, edges: NDArrayFloat, margin: float, ebound, eaabb, evalid
) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Bound and swept AABB (grown by ``margin``) of plans p0..p1-1 over every slab."""
    emi, emf, emc, emw = scene[0], scene[1], scene[2], scene[3]
    ecore, erho, estart, eend = scene[4], scene[5], scene[6], scene[7]
    work = np.zeros((8, _width(scene)))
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
    smi, smf, smc, smw = scene[8], scene[9], scene[10], scene[11]
    sact, sstart, send, sactive = scene[12], scene[13], scene[14], scene[15]
    ahull, ahull_n, ahull_r, acrho, aframe = scene[21], scene[22], scene[23], scene[30], scene[29]
    confident = scene[24] > 0.0
    work = np.zeros((8, _width(scene)))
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
        scene[0],
        scene[1],
        scene[2],
        scene[3],
        scene[5],
        scene[6],
        scene[7],
    )
    work = np.zeros((8, _width(scene)))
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
    smi, smf, smc, smw = scene[8], scene[9], scene[10], scene[11]
    sact, sstart, send, sactive, arho, aframe = (
        scene[12],
        scene[13],
        scene[14],
        scene[15],
        scene[20],
        scene[29],
    )
    confident = scene[24] > 0.0
    work = np.zeros((8, _width(scene)))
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
def _group_box(eaabb, evalid, order, g0: int, g1: int, k: int, first, pairs: bool, edge: float, gbox) -> bool:  # type: ignore[no-untyped-def]  # pragma: no cover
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
def _group_slots(eaabb, evalid, order, g0: int, g1: int, swhole, out) -> int:  # type: ignore[no-untyped-def]  # pragma: no cover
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
    n_near = _group_slots(eaabb, evalid, order, groups[g], groups[g + 1], swhole, near)
    for k in range(edges.shape[0] - 1):
        if not _group_box(eaabb, evalid, order, groups[g], groups[g + 1], k, no_first, True, 0.0, gbox):
            continue
        for i in range(n_near):
            j = near[i]
            if svalid[j, k] and _aabb_overlap(gbox, saabb[j, k]):
                needed[j, k] = True


@njit(cache=True, nogil=True)
def _needed_slot_bounds(scene, j0: int, j1: int, edges, mats, horizon: float, needed, sbound) -> int:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Full bounds of the needed slot-slabs of slots j0..j1-1; returns how many have an undefined heading."""
    smi, smf, smc, smw, sstart, send = scene[8], scene[9], scene[10], scene[11], scene[13], scene[14]
    work = np.zeros((8, _width(scene)))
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


@njit(cache=True, nogil=True, inline="always")
def _aabb_overlap(a: NDArrayFloat, b: NDArrayFloat) -> bool:
    return a[0] <= b[1] and b[0] <= a[1] and a[2] <= b[3] and b[2] <= a[3]


@njit(cache=True, nogil=True)
def _contact_group(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene,
    g,
    edges,
    groups,
    order,
    n_modes,
    margin,
    tol,
    tol_min,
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
    swhole,
):
    """Earliest contacts of the plans of group g (slab by slab, earliest first).

    ``eaabb``/``saabb`` may be the cheap boxes; ``sbound`` must hold the full bound of every slot-slab
    that reaches the group's box; plan bounds are computed here on first use (``edone``)."""
    emi, emf, emc, emw, ecore, erho, estart, eend = (
        scene[0],
        scene[1],
        scene[2],
        scene[3],
        scene[4],
        scene[5],
        scene[6],
        scene[7],
    )
    smi, smf, smc, smw, sact, sstart, send = (
        scene[8],
        scene[9],
        scene[10],
        scene[11],
        scene[12],
        scene[13],
        scene[14],
    )
    ahull, ahull_n, ahull_r, acrho, abox = scene[21], scene[22], scene[23], scene[30], scene[31]
    plain = scene[24] == 0.0 and margin == 0.0
    n_slabs = edges.shape[0] - 1
    n_slots = sact.shape[0]
    buf = _buffers(_width(scene))
    ep, sp = buf[11], buf[4]
    cand = np.empty(n_slots, dtype=np.int64)
    gbox = np.empty(4)
    g0 = groups[g]
    g1 = groups[g + 1]
    best_slot = np.full(g1 - g0, -1, dtype=np.int64)
    work = buf[0]
    near = np.empty(n_slots, dtype=np.int64)
    n_near = _group_slots(eaabb, evalid, order, g0, g1, swhole, near)
    for k in range(n_slabs):
        # the group's box in this slab, then the slots that reach it
        if not _group_box(eaabb, evalid, order, g0, g1, k, first, pairs, edges[k], gbox):
            continue
        n_cand = 0
        for i in range(n_near):
            j = near[i]
            if svalid[j, k] and _aabb_overlap(gbox, saabb[j, k]):
                cand[n_cand] = j
                n_cand += 1
        if n_cand == 0:
            continue
        for gi in range(g0, g1):
            p = order[gi]
            if not evalid[p, k]:
                continue
            if not pairs and first[p] < edges[k]:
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
                if not edone[p, k]:  # the plan's full bound, on first use (this thread owns the plan)
                    pa = max(edges[k], estart[p])
                    pb = min(edges[k + 1], eend[p])
                    mover_bound(emi, emf, emc, emw, p, pa, pb, work, ebound[p, k], buf[12], -1)
                    edone[p, k] = True
                gap = (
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
                if gap > 0.0:
                    continue
                end = min(b, cutoff)
                settled = False
                if plain and abox[act, 0] > 0.0 and a < end:
                    hit, a, settled = _first_contact_box(
                        emi,
                        emf,
                        emc,
                        emw,
                        ecore,
                        erho,
                        smi,
                        smf,
                        smc,
                        smw,
                        acrho,
                        abox,
                        act,
                        p,
                        j,
                        a,
                        end,
                        ebound[p, k],
                        sbound[j, k],
                        tol,
                        ep,
                        sp,
                    )
                if not settled:
                    hit, degen = _first_contact(
                        scene,
                        p,
                        j,
                        a,
                        end,
                        ebound[p, k],
                        sbound[j, k],
                        srate[j, k],
                        margin,
                        tol,
                        tol_min,
                        buf,
                    )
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
    scene,
    g,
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
):
    """Minimum clearance over the checked interval per plan of group g, to 1 cm, below ``cap``.

    Branch and bound over time per (plan, slot): an interval's lower bound is the larger of the
    swept-region separation and ``c(mid) - V w / 2`` (clearance cannot shrink faster than the relative
    speed bound V); the upper bound is the best exact clearance found so far. Plans with a contact get 0.
    """
    emi, emf, emc, emw, ecore, erho, estart, eend = (
        scene[0],
        scene[1],
        scene[2],
        scene[3],
        scene[4],
        scene[5],
        scene[6],
        scene[7],
    )
    smi, smf, smc, smw, sact, sstart, send = (
        scene[8],
        scene[9],
        scene[10],
        scene[11],
        scene[12],
        scene[13],
        scene[14],
    )
    ahull, ahull_n, ahull_r, acrho, abox = scene[21], scene[22], scene[23], scene[30], scene[31]
    plain = scene[24] == 0.0 and margin == 0.0
    n_slabs = edges.shape[0] - 1
    n_slots = sact.shape[0]
    buf = _buffers(_width(scene))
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


# -- entry points: serial (nogil, for callers with their own threads) and parallel over plan groups ------
BOUND_CHUNK = 32


@njit(cache=True, nogil=True)
def _spread(n: int):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Chunks 0..n-1 in a well-mixed order: iteration q of a ``prange`` works on chunk ``_spread(n)[q]``.

    ``prange`` hands each thread one contiguous block of iterations; the plan chunks come first and cost
    several times less than the slot chunks, so in their natural order one thread got nearly all of the
    slots. A golden-ratio stride (coprime to n) puts an even mix of both into every block, whatever the
    number of threads (which a cached kernel cannot read).
    """
    perm = np.empty(n, dtype=np.int64)
    if n == 0:
        return perm
    stride = max(1, int(n * 0.6180339887498949))
    while math.gcd(stride, n) != 1:
        stride += 1
    for q in range(n):
        perm[q] = (q * stride) % n
    return perm


@njit(cache=True, nogil=True)
def slab_bounds_serial(
    scene, edges, margin, mats, horizon, ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid
):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Per mover and slab: bounds, swept AABBs, confidence rectangles; returns undefined-heading count."""
    _plan_slab_bounds(scene, 0, scene[4].shape[0], edges, margin, ebound, eaabb, evalid)
    return _slot_slab_bounds(
        scene, 0, scene[12].shape[0], edges, margin, mats, horizon, sbound, saabb, srect, srate, svalid
    )


@njit(cache=True, nogil=True, parallel=True)
def slab_bounds_parallel(
    scene, edges, margin, mats, horizon, ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid
):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Parallel twin of :func:`slab_bounds_serial` (prange over chunks of movers)."""
    # numba cannot pass tuples into a parallel loop body: unpack here, rebuild inside
    (
        a0,
        a1,
        a2,
        a3,
        a4,
        a5,
        a6,
        a7,
        a8,
        a9,
        a10,
        a11,
        a12,
        a13,
        a14,
        a15,
        a16,
        a17,
        a18,
        a19,
        a20,
        a21,
        a22,
        a23,
        a24,
        a25,
        a26,
        a27,
        a28,
        a29,
        a30,
        a31,
    ) = scene
    n_plans = a4.shape[0]
    n_slots = a12.shape[0]
    n_pc = (n_plans + BOUND_CHUNK - 1) // BOUND_CHUNK
    n_sc = (n_slots + BOUND_CHUNK - 1) // BOUND_CHUNK
    counts = np.zeros(n_pc + n_sc, dtype=np.int64)
    spread = _spread(n_pc + n_sc)
    for q in prange(n_pc + n_sc):
        c = spread[q]
        sc1 = (
            a0,
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
            a7,
            a8,
            a9,
            a10,
            a11,
            a12,
            a13,
            a14,
            a15,
            a16,
            a17,
            a18,
            a19,
            a20,
            a21,
            a22,
            a23,
            a24,
            a25,
            a26,
            a27,
            a28,
            a29,
            a30,
            a31,
        )
        if c < n_pc:
            _plan_slab_bounds(
                sc1,
                c * BOUND_CHUNK,
                min(n_plans, (c + 1) * BOUND_CHUNK),
                edges,
                margin,
                ebound,
                eaabb,
                evalid,
            )
        else:
            i = c - n_pc
            counts[c] = _slot_slab_bounds(
                sc1,
                i * BOUND_CHUNK,
                min(n_slots, (i + 1) * BOUND_CHUNK),
                edges,
                margin,
                mats,
                horizon,
                sbound,
                saabb,
                srect,
                srate,
                svalid,
            )
    return counts.sum()


@njit(cache=True, nogil=True)
def lazy_bounds_serial(
    scene,
    edges,
    margin,
    mats,
    horizon,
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
):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Cheap swept boxes of every mover, then full bounds of the slot-slabs some plan group reaches;
    returns the undefined-heading count. Plan bounds are left to the contact search."""
    _cheap_plan_boxes(scene, 0, scene[4].shape[0], edges, margin, eaabb, evalid)
    _cheap_slot_boxes(scene, 0, scene[12].shape[0], edges, margin, mats, horizon, saabb, srect, srate, svalid)
    swhole = np.empty((saabb.shape[0], 4))
    slot_whole_boxes(saabb, svalid, swhole)
    for g in range(groups.shape[0] - 1):
        _mark_group(groups, order, g, edges, eaabb, evalid, saabb, svalid, swhole, needed)
    return _needed_slot_bounds(scene, 0, scene[12].shape[0], edges, mats, horizon, needed, sbound)


@njit(cache=True, nogil=True, parallel=True)
def lazy_bounds_parallel(
    scene,
    edges,
    margin,
    mats,
    horizon,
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
):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Parallel twin of :func:`lazy_bounds_serial`."""
    (
        a0,
        a1,
        a2,
        a3,
        a4,
        a5,
        a6,
        a7,
        a8,
        a9,
        a10,
        a11,
        a12,
        a13,
        a14,
        a15,
        a16,
        a17,
        a18,
        a19,
        a20,
        a21,
        a22,
        a23,
        a24,
        a25,
        a26,
        a27,
        a28,
        a29,
        a30,
        a31,
    ) = scene
    n_plans = a4.shape[0]
    n_slots = a12.shape[0]
    n_pc = (n_plans + BOUND_CHUNK - 1) // BOUND_CHUNK
    n_sc = (n_slots + BOUND_CHUNK - 1) // BOUND_CHUNK
    spread = _spread(n_pc + n_sc)
    for q in prange(n_pc + n_sc):
        c = spread[q]
        sc1 = (
            a0,
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
            a7,
            a8,
            a9,
            a10,
            a11,
            a12,
            a13,
            a14,
            a15,
            a16,
            a17,
            a18,
            a19,
            a20,
            a21,
            a22,
            a23,
            a24,
            a25,
            a26,
            a27,
            a28,
            a29,
            a30,
            a31,
        )
        if c < n_pc:
            _cheap_plan_boxes(
                sc1, c * BOUND_CHUNK, min(n_plans, (c + 1) * BOUND_CHUNK), edges, margin, eaabb, evalid
            )
        else:
            i = c - n_pc
            _cheap_slot_boxes(
                sc1,
                i * BOUND_CHUNK,
                min(n_slots, (i + 1) * BOUND_CHUNK),
                edges,
                margin,
                mats,
                horizon,
                saabb,
                srect,
                srate,
                svalid,
            )
    # marking writes only True: concurrent groups cannot conflict
    swhole = np.empty((saabb.shape[0], 4))
    slot_whole_boxes(saabb, svalid, swhole)
    for g in prange(groups.shape[0] - 1):
        _mark_group(groups, order, g, edges, eaabb, evalid, saabb, svalid, swhole, needed)
    counts = np.zeros(n_sc, dtype=np.int64)
    spread_slots = _spread(n_sc)
    for q in prange(n_sc):
        c = spread_slots[q]
        sc2 = (
            a0,
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
            a7,
            a8,
            a9,
            a10,
            a11,
            a12,
            a13,
            a14,
            a15,
            a16,
            a17,
            a18,
            a19,
            a20,
            a21,
            a22,
            a23,
            a24,
            a25,
            a26,
            a27,
            a28,
            a29,
            a30,
            a31,
        )
        counts[c] = _needed_slot_bounds(
            sc2, c * BOUND_CHUNK, min(n_slots, (c + 1) * BOUND_CHUNK), edges, mats, horizon, needed, sbound
        )
    return counts.sum()


@njit(cache=True, nogil=True)
def contact_serial(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene,
    edges,
    groups,
    order,
    n_modes,
    margin,
    tol,
    tol_min,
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
):
    """Certified continuous contact search (see :func:`polycheck.checking.check`), serial."""
    swhole = np.empty((saabb.shape[0], 4))
    slot_whole_boxes(saabb, svalid, swhole)
    for g in range(groups.shape[0] - 1):
        if stop[0] != 0:  # the deadline passed or the work was cancelled
            break
        _contact_group(
            scene,
            g,
            edges,
            groups,
            order,
            n_modes,
            margin,
            tol,
            tol_min,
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
            swhole,
        )


@njit(cache=True, nogil=True, parallel=True)
def contact_parallel(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene,
    edges,
    groups,
    order,
    n_modes,
    margin,
    tol,
    tol_min,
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
):
    """Parallel twin of :func:`contact_serial` (prange over plan groups)."""
    swhole = np.empty((saabb.shape[0], 4))
    slot_whole_boxes(saabb, svalid, swhole)
    (
        a0,
        a1,
        a2,
        a3,
        a4,
        a5,
        a6,
        a7,
        a8,
        a9,
        a10,
        a11,
        a12,
        a13,
        a14,
        a15,
        a16,
        a17,
        a18,
        a19,
        a20,
        a21,
        a22,
        a23,
        a24,
        a25,
        a26,
        a27,
        a28,
        a29,
        a30,
        a31,
    ) = scene
    for g in prange(groups.shape[0] - 1):
        if stop[0] != 0:  # the deadline passed or the work was cancelled
            continue
        sc1 = (
            a0,
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
            a7,
            a8,
            a9,
            a10,
            a11,
            a12,
            a13,
            a14,
            a15,
            a16,
            a17,
            a18,
            a19,
            a20,
            a21,
            a22,
            a23,
            a24,
            a25,
            a26,
            a27,
            a28,
            a29,
            a30,
            a31,
        )
        _contact_group(
            sc1,
            g,
            edges,
            groups,
            order,
            n_modes,
            margin,
            tol,
            tol_min,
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
            swhole,
        )


@njit(cache=True, nogil=True)
def clearance_serial(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene,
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
):
    """Continuous clearance per plan, serial."""
    for g in range(groups.shape[0] - 1):
        if stop[0] != 0:  # the deadline passed or the work was cancelled
            break
        _clearance_group(
            scene,
            g,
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
        )


@njit(cache=True, nogil=True, parallel=True)
def clearance_parallel(  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    scene,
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
):
    """Parallel twin of :func:`clearance_serial`."""
    (
        a0,
        a1,
        a2,
        a3,
        a4,
        a5,
        a6,
        a7,
        a8,
        a9,
        a10,
        a11,
        a12,
        a13,
        a14,
        a15,
        a16,
        a17,
        a18,
        a19,
        a20,
        a21,
        a22,
        a23,
        a24,
        a25,
        a26,
        a27,
        a28,
        a29,
        a30,
        a31,
    ) = scene
    for g in prange(groups.shape[0] - 1):
        if stop[0] != 0:  # the deadline passed or the work was cancelled
            continue
        sc1 = (
            a0,
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
            a7,
            a8,
            a9,
            a10,
            a11,
            a12,
            a13,
            a14,
            a15,
            a16,
            a17,
            a18,
            a19,
            a20,
            a21,
            a22,
            a23,
            a24,
            a25,
            a26,
            a27,
            a28,
            a29,
            a30,
            a31,
        )
        _clearance_group(
            sc1,
            g,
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
        )
