"""The certified first-contact search: per plan group, the pairs the broad phase keeps advance
conservatively and bisect where the steps stall, down to leaves of ``tol`` seconds tested exactly.

See :func:`polycheck.checking.check` for the guarantee.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from polycheck._typing import NDArrayFloat
from polycheck.kernels._common import (
    INF,
    aabb_overlap,
    buffers,
    clearance_at,
    conf_rect,
    grow_by_rect,
    hull_arrays,
    interval_gap,
    pair_speed,
    plan_arrays,
    slot_arrays,
    width,
)
from polycheck.kernels._layout import (
    ABOX,
    ACRHO,
    ARHO,
    ECORE,
    EMC,
    EMF,
    EMI,
    EMW,
    ERHO,
    HASCONF,
    KAPPA,
    PRAD,
    PSTART,
    SACT,
    SMC,
    SMF,
    SMI,
    SMW,
    VERTS,
    VSTART,
)
from polycheck.kernels.bounds import (
    group_box,
    group_slots,
    slot_whole_boxes,
)
from polycheck.kernels.geometry import (
    box_gap,
    place,
    polygon_distance,
    sat_best_axis,
)
from polycheck.kernels.motion import (
    bound_gap,
    mover_bound,
    mover_pose,
    relative_speed_bound,
    safe_step,
    spin_speed,
)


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
    ecore, erho = scene[ECORE], scene[ERHO]
    ep, sp, rect = buf[11], buf[4], buf[3]
    mover_pose(scene[EMI], scene[EMF], scene[EMC], scene[EMW], p, t, ep)
    ok = mover_pose(scene[SMI], scene[SMF], scene[SMC], scene[SMW], j, t, sp)
    if scene[KAPPA] > 0.0:
        conf_rect(scene, j, t, rect)
    else:
        rect[0] = 0.0
        rect[1] = 0.0
    act = scene[SACT][j]
    spin_e = spin_speed(be[12], erho[p])
    spin_s = spin_speed(bs[12], scene[ACRHO][act])
    spin = spin_e + spin_s + rate
    abox = scene[ABOX]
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
    pstart, vstart, prad, verts, arho = scene[PSTART], scene[VSTART], scene[PRAD], scene[VERTS], scene[ARHO]
    poly_e, poly_s, poly_t = buf[5], buf[6], buf[7]
    place(ecore[p], 4, ep[0], ep[1], ep[2], ep[3], poly_e)
    if ok and spin_s < INF:
        step = INF
        for q in range(pstart[act], pstart[act + 1]):
            n = vstart[q + 1] - vstart[q]
            place(verts[vstart[q] :], n, sp[0], sp[1], sp[2], sp[3], poly_s)
            n = grow_by_rect(poly_s, n, rect, poly_t)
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
            n = grow_by_rect(poly_s, n, rect, poly_t)
            if polygon_distance(poly_e, 4, poly_s, n) <= prad[q] + 2.0 * margin:
                return 0.0, True, False
    # the circumscribed disc: no rotation of the slot moves it
    poly_s[0, 0] = sp[0]
    poly_s[0, 1] = sp[1]
    n = grow_by_rect(poly_s, 1, rect, poly_t)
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
    emi, emf, emc, emw, ecore, erho = (
        scene[EMI],
        scene[EMF],
        scene[EMC],
        scene[EMW],
        scene[ECORE],
        scene[ERHO],
    )
    smi, smf, smc, smw, acrho, abox = (
        scene[SMI],
        scene[SMF],
        scene[SMC],
        scene[SMW],
        scene[ACRHO],
        scene[ABOX],
    )
    act = scene[SACT][j]
    fast = abox[act, 0] > 0.0 and margin == 0.0 and (scene[KAPPA] == 0.0 or not scene[HASCONF][j])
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
    speed = pair_speed(be, bs, scene[ERHO][p], scene[ACRHO][scene[SACT][j]], rate)
    if not speed < INF:
        speed = INF
    hit, degen_sub = _subdivide(scene, p, j, t, b, margin, tol, tol_min, speed, buf)
    return hit, degenerate + degen_sub


@njit(cache=True, nogil=True)
def _contact_group(scene, g, groups, order, opts, slabs, out, swhole):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Earliest contacts of the plans of group g (slab by slab, earliest first).

    ``eaabb``/``saabb`` may be the cheap boxes; ``sbound`` must hold the full bound of every slot-slab
    that reaches the group's box; plan bounds are computed here on first use (``edone``)."""
    n_modes, margin, tol, tol_min, pairs, detail = (
        opts.n_modes,
        opts.margin,
        opts.tol,
        opts.tol_min,
        opts.pairs,
        opts.detail,
    )
    edges, ebound, eaabb, sbound, saabb, srect, srate, svalid, evalid, edone = slabs
    first, first_actor, first_mode, pair_first, mode_first, degenerate, _ = out
    emi, emf, emc, emw, ecore, erho, estart, eend = plan_arrays(scene)
    smi, smf, smc, smw, sact, sstart, send = slot_arrays(scene)
    ahull, ahull_n, ahull_r, acrho, abox = hull_arrays(scene)
    plain = scene[KAPPA] == 0.0 and margin == 0.0
    n_slabs = edges.shape[0] - 1
    n_slots = sact.shape[0]
    buf = buffers(width(scene))
    ep, sp = buf[11], buf[4]
    cand = np.empty(n_slots, dtype=np.int64)
    gbox = np.empty(4)
    g0 = groups[g]
    g1 = groups[g + 1]
    best_slot = np.full(g1 - g0, -1, dtype=np.int64)
    work = buf[0]
    near = np.empty(n_slots, dtype=np.int64)
    n_near = group_slots(eaabb, evalid, order, g0, g1, swhole, near)
    for k in range(n_slabs):
        # the group's box in this slab, then the slots that reach it
        if not group_box(eaabb, evalid, order, g0, g1, k, first, pairs, edges[k], gbox):
            continue
        n_cand = 0
        for i in range(n_near):
            j = near[i]
            if svalid[j, k] and aabb_overlap(gbox, saabb[j, k]):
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
                if not aabb_overlap(eaabb[p, k], saabb[j, k]):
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
def contact_serial(scene, groups, order, opts, slabs, out, stop):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Certified continuous contact search (see :func:`polycheck.checking.check`), serial.

    ``groups``/``order``: plan groups (:func:`polycheck.scene.plan_groups`); ``opts``, ``slabs``, ``out``:
    :class:`polycheck.kernels.work.Options`, ``Slabs``, ``Verdicts`` (written); ``stop``: ``(1,)`` int64,
    non-zero stops the search between groups."""
    swhole = np.empty((slabs.saabb.shape[0], 4))
    slot_whole_boxes(slabs.saabb, slabs.svalid, swhole)
    for g in range(groups.shape[0] - 1):
        if stop[0] == 0:  # else the deadline passed or the work was cancelled
            _contact_group(scene, g, groups, order, opts, slabs, out, swhole)


@njit(cache=True, nogil=True, parallel=True)
def contact_parallel(scene, groups, order, opts, slabs, out, stop):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Parallel twin of :func:`contact_serial` (prange over plan groups)."""
    swhole = np.empty((slabs.saabb.shape[0], 4))
    slot_whole_boxes(slabs.saabb, slabs.svalid, swhole)
    for g in prange(groups.shape[0] - 1):
        if stop[0] == 0:
            _contact_group(scene, g, groups, order, opts, slabs, out, swhole)
