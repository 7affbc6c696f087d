"""What the continuous kernels share: per-thread scratch, the confidence rectangle, and the clearance of
one (plan, slot) pair at an instant or over an interval.

The scene is one flat tuple built by :func:`polycheck.scene.build_scene`, indexed by the names of
:mod:`polycheck.kernels._layout`. Contact means the shapes, grown by ``margin`` each, overlap:
``dist - radii - 2 margin <= 0`` (touching counts). All times are seconds on the prediction clock.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from polycheck._typing import NDArrayFloat
from polycheck.kernels._layout import (
    ABOX,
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
    HASCONF,
    KAPPA,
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
from polycheck.kernels.geometry import (
    box_distance,
    box_gap,
    minkowski_rect,
    place,
    polygon_distance,
    sat_gap,
)
from polycheck.kernels.motion import (
    BOUND_SIZE,
    bound_gap,
    mover_bound,
    mover_pose,
    relative_speed_bound,
    spin_speed,
    to_bernstein,
    waypoint_segment,
)

INF = math.inf


MAX_POLY = 64  # vertices of a placed piece, incl. a confidence rectangle


STACK = 256


@njit(cache=True, nogil=True)
def buffers(width: int):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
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
def width(scene) -> int:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Columns the ``work`` scratch needs (Bernstein points of degree <= 2 D and of the log-scales)."""
    return max(scene[EMC].shape[1] // 5 + 2, scene[SMC].shape[1] // 5 + 2, scene[LSC].shape[1] // 4 + 2)


@njit(cache=True, nogil=True)
def conf_rect(scene, j: int, t: float, rect: NDArrayFloat) -> None:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Confidence rectangle of slot j at t: ``(qx, qy, cos, sin)`` with ``q = kappa b(t)``; zeros if off."""
    kappa, hasconf, aframe = scene[KAPPA], scene[HASCONF], scene[AFRAME]
    a = scene[SACT][j]
    rect[2] = aframe[a, 0]
    rect[3] = aframe[a, 1]
    if kappa == 0.0 or not hasconf[j]:
        rect[0] = 0.0
        rect[1] = 0.0
        return
    smi, smf, smw = scene[SMI], scene[SMF], scene[SMW]
    lsc, lsdeg, wsc = scene[LSC], scene[LSDEG], scene[WSC]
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
    kappa, hasconf, aframe = scene[KAPPA], scene[HASCONF], scene[AFRAME]
    act = scene[SACT][j]
    rect[2] = aframe[act, 0]
    rect[3] = aframe[act, 1]
    if kappa == 0.0 or not hasconf[j]:
        rect[0] = 0.0
        rect[1] = 0.0
        return 0.0
    smi, smf, smw = scene[SMI], scene[SMF], scene[SMW]
    lsc, lsdeg, wsc = scene[LSC], scene[LSDEG], scene[WSC]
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
def grow_by_rect(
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
    ecore = scene[ECORE]
    act = scene[SACT][j]
    abox = scene[ABOX]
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
    pstart, vstart, prad, verts, arho = scene[PSTART], scene[VSTART], scene[PRAD], scene[VERTS], scene[ARHO]
    poly_e, poly_s, poly_t = buf[5], buf[6], buf[7]
    place(ecore[p], 4, ep[0], ep[1], ep[2], ep[3], poly_e)
    if not ok:
        poly_s[0, 0] = sp[0]
        poly_s[0, 1] = sp[1]
        n = grow_by_rect(poly_s, 1, rect, poly_t)
        return polygon_distance(poly_e, 4, poly_s, n) - arho[act] - 2.0 * margin
    best = INF
    for q in range(pstart[act], pstart[act + 1]):
        n = vstart[q + 1] - vstart[q]
        place(verts[vstart[q] :], n, sp[0], sp[1], sp[2], sp[3], poly_s)
        n = grow_by_rect(poly_s, n, rect, poly_t)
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
    mover_pose(scene[EMI], scene[EMF], scene[EMC], scene[EMW], p, t, ep)
    ok = mover_pose(scene[SMI], scene[SMF], scene[SMC], scene[SMW], j, t, sp)
    if scene[KAPPA] > 0.0:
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
    mover_bound(scene[EMI], scene[EMF], scene[EMC], scene[EMW], p, a, b, work, be, buf[12], -1)
    defined = mover_bound(scene[SMI], scene[SMF], scene[SMC], scene[SMW], j, a, b, work, bs, buf[12], -1)
    rate = conf_bound(scene, j, a, b, work, rect)
    act = scene[SACT][j]
    speed = pair_speed(be, bs, scene[ERHO][p], scene[ACRHO][act], rate)
    gap = bound_gap(
        be,
        scene[ECORE][p],
        4,
        0.0,
        scene[ERHO][p],
        buf[10],
        bs,
        scene[AHULL][act],
        scene[AHULL_N][act],
        scene[AHULL_R][act],
        scene[ACRHO][act],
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


@njit(cache=True, nogil=True, inline="always")
def aabb_overlap(a: NDArrayFloat, b: NDArrayFloat) -> bool:
    return a[0] <= b[1] and b[0] <= a[1] and a[2] <= b[3] and b[2] <= a[3]


@njit(cache=True, nogil=True, inline="always")
def plan_arrays(scene):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The plans' entries of the scene: ``(mi, mf, mc, mw, core, rho, start, end)`` (see ``_layout``)."""
    return (
        scene[EMI],
        scene[EMF],
        scene[EMC],
        scene[EMW],
        scene[ECORE],
        scene[ERHO],
        scene[ESTART],
        scene[EEND],
    )


@njit(cache=True, nogil=True, inline="always")
def slot_arrays(scene):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The actor slots' entries: ``(mi, mf, mc, mw, act, start, end)``."""
    return scene[SMI], scene[SMF], scene[SMC], scene[SMW], scene[SACT], scene[SSTART], scene[SEND]


@njit(cache=True, nogil=True, inline="always")
def hull_arrays(scene):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The actors' shape entries: ``(hull, hull_n, hull_r, crho, box)``."""
    return scene[AHULL], scene[AHULL_N], scene[AHULL_R], scene[ACRHO], scene[ABOX]


@njit(cache=True, nogil=True)
def spread_order(n: int):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Chunks 0..n-1 in a well-mixed order: iteration q of a ``prange`` works on chunk ``spread_order(n)[q]``.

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
