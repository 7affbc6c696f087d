"""Discrete-time kernels: exact separating-axis tests at given instants (what the peers do).

Poses of every plan and actor slot are evaluated once per instant (per mover, never per pair); instants
are chunked into slabs of ``CHUNK`` whose exact world AABBs drive a broad phase per plan group, per plan,
per slot, as in the continuous kernel. Scene layout: :mod:`polycheck.kernels._layout`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from polycheck.kernels._common import INF, aabb_overlap, buffers, conf_rect, pose_clearance, width
from polycheck.kernels._layout import (
    ABOX,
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
from polycheck.kernels.geometry import box_gap
from polycheck.kernels.motion import mover_pose, waypoint_pose

CHUNK = 8


@njit(cache=True, nogil=True)
def _plan_poses(scene, p, times, epose, eok, eaabb, margin):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Poses of plan p at every instant and the AABB (grown by ``margin``) of its box per chunk."""
    emi, emf, emc, emw = scene[EMI], scene[EMF], scene[EMC], scene[EMW]
    ecore, estart, eend = scene[ECORE], scene[ESTART], scene[EEND]
    n_t = times.shape[0]
    seg = 0
    count = emi[p, 3]
    walk = emi[p, 0] == 1 and count > 1
    for i in range(n_t):
        t = times[i]
        eok[p, i] = estart[p] <= t <= eend[p]
        if not eok[p, i]:
            continue
        if walk:  # waypoints: the instants increase, so walk the segments
            tq = t - emf[p, 1]  # on the plan's clock
            while seg < count - 2 and emw[p, seg + 1, 0] <= tq:
                seg += 1
            f = (tq - emw[p, seg, 0]) / (emw[p, seg + 1, 0] - emw[p, seg, 0])
            if f <= 0.0 or f >= 1.0:  # on a waypoint: its stored cos / sin
                w = seg if f <= 0.0 else seg + 1
                epose[p, i, 0] = emw[p, w, 1]
                epose[p, i, 1] = emw[p, w, 2]
                epose[p, i, 2] = emw[p, w, 4]
                epose[p, i, 3] = emw[p, w, 5]
            else:
                epose[p, i, 0] = emw[p, seg, 1] + f * (emw[p, seg + 1, 1] - emw[p, seg, 1])
                epose[p, i, 1] = emw[p, seg, 2] + f * (emw[p, seg + 1, 2] - emw[p, seg, 2])
                theta = emw[p, seg, 3] + f * (emw[p, seg + 1, 3] - emw[p, seg, 3])
                epose[p, i, 2] = math.cos(theta)
                epose[p, i, 3] = math.sin(theta)
        else:
            mover_pose(emi, emf, emc, emw, p, t, epose[p, i])
    # the box: centre ref_offset ahead of the reference point, half sizes (h, w)
    off = 0.5 * (ecore[p, 0, 0] + ecore[p, 1, 0])
    h = 0.5 * (ecore[p, 0, 0] - ecore[p, 1, 0])
    w = ecore[p, 0, 1]
    for k in range(eaabb.shape[1]):
        x0 = INF
        x1 = -INF
        y0 = INF
        y1 = -INF
        for i in range(k * CHUNK, min(n_t, (k + 1) * CHUNK)):
            if not eok[p, i]:
                continue
            c = epose[p, i, 2]
            s_ = epose[p, i, 3]
            cx = epose[p, i, 0] + c * off
            cy = epose[p, i, 1] + s_ * off
            ex = h * abs(c) + w * abs(s_)
            ey = h * abs(s_) + w * abs(c)
            x0 = min(x0, cx - ex)
            x1 = max(x1, cx + ex)
            y0 = min(y0, cy - ey)
            y1 = max(y1, cy + ey)
        eaabb[p, k, 0] = x0 - margin
        eaabb[p, k, 1] = x1 + margin
        eaabb[p, k, 2] = y0 - margin
        eaabb[p, k, 3] = y1 + margin


@njit(cache=True, nogil=True)
def _slot_poses(scene, j, times, spose, sok, sdefined, srect, saabb, margin):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Poses, heading flags and confidence rectangles of slot j per instant, and its AABB per chunk."""
    smi, smf, smc, smw = scene[SMI], scene[SMF], scene[SMC], scene[SMW]
    sact, sstart, send, sactive = scene[SACT], scene[SSTART], scene[SEND], scene[SACTIVE]
    arho = scene[ARHO]
    n_t = times.shape[0]
    act = sact[j]
    rect = np.zeros(4)
    confident = scene[KAPPA] > 0.0 and scene[HASCONF][j]
    seg = 0
    count = smi[j, 3]
    poly = smi[j, 0] == 0
    size = smc.shape[1] // 10
    d = smi[j, 1]
    for i in range(n_t):
        t = times[i]
        sok[j, i] = sactive[j] and sstart[j] <= t <= send[j]
        if not sok[j, i]:
            continue
        if poly:  # Horner on the four components, written in place
            tau = (t - smf[j, 1]) / smf[j, 0]
            x = smc[j, d]
            y = smc[j, size + d]
            sv = smc[j, 2 * size + d]
            cv = smc[j, 3 * size + d]
            for n in range(d - 1, -1, -1):
                x = x * tau + smc[j, n]
                y = y * tau + smc[j, size + n]
                sv = sv * tau + smc[j, 2 * size + n]
                cv = cv * tau + smc[j, 3 * size + n]
            norm = math.sqrt(sv * sv + cv * cv)
            spose[j, i, 0] = x
            spose[j, i, 1] = y
            if norm < 1e-9:
                spose[j, i, 2] = 1.0
                spose[j, i, 3] = 0.0
                sdefined[j, i] = False
            else:
                spose[j, i, 2] = cv / norm
                spose[j, i, 3] = sv / norm
                sdefined[j, i] = True
        elif count > 1:
            while seg < count - 2 and smw[j, seg + 1, 0] <= t:
                seg += 1
            sdefined[j, i] = waypoint_pose(smw, j, seg, t, spose[j, i])
        else:
            sdefined[j, i] = mover_pose(smi, smf, smc, smw, j, t, spose[j, i])
        if confident:
            conf_rect(scene, j, t, rect)
            srect[j, i, 0] = rect[0]
            srect[j, i, 1] = rect[1]
    ext = arho[act] + margin
    for k in range(saabb.shape[1]):
        x0 = INF
        x1 = -INF
        y0 = INF
        y1 = -INF
        for i in range(k * CHUNK, min(n_t, (k + 1) * CHUNK)):
            if not sok[j, i]:
                continue
            # circumscribed disc plus the confidence rectangle: cheap and enough for a broad phase
            grow = ext
            if confident:
                grow += math.hypot(srect[j, i, 0], srect[j, i, 1])
            x0 = min(x0, spose[j, i, 0] - grow)
            x1 = max(x1, spose[j, i, 0] + grow)
            y0 = min(y0, spose[j, i, 1] - grow)
            y1 = max(y1, spose[j, i, 1] + grow)
        saabb[j, k, 0] = x0
        saabb[j, k, 1] = x1
        saabb[j, k, 2] = y0
        saabb[j, k, 3] = y1


@njit(cache=True, nogil=True)
def _discrete_group(scene, g, groups, order, opts, inst, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Earliest contact (and clearance over the instants) of the plans of group g."""
    n_modes, margin, pairs, detail, clearance, cap = (
        opts.n_modes,
        opts.margin,
        opts.pairs,
        opts.detail,
        opts.clearance,
        opts.cap,
    )
    times, epose, eok, eaabb, spose, sok, sdefined, srect, saabb = inst
    first, first_actor, first_mode, pair_first, mode_first, degenerate, clear = out
    sact = scene[SACT]
    aframe = scene[AFRAME]
    ecore = scene[ECORE]
    abox = scene[ABOX]
    n_t = times.shape[0]
    n_chunks = eaabb.shape[1]
    n_slots = sact.shape[0]
    buf = buffers(width(scene))
    rect = np.zeros(4)
    cand = np.empty(n_slots, dtype=np.int64)
    gbox = np.empty(4)
    g0 = groups[g]
    g1 = groups[g + 1]
    best_slot = np.full(g1 - g0, -1, dtype=np.int64)
    best_clear = np.full(g1 - g0, cap)
    for k in range(n_chunks):
        gbox[0] = INF
        gbox[1] = -INF
        gbox[2] = INF
        gbox[3] = -INF
        live = False
        for gi in range(g0, g1):
            p = order[gi]
            if eaabb[p, k, 0] > eaabb[p, k, 1]:
                continue
            if not pairs and first[p] < times[k * CHUNK]:
                continue
            live = True
            gbox[0] = min(gbox[0], eaabb[p, k, 0])
            gbox[1] = max(gbox[1], eaabb[p, k, 1])
            gbox[2] = min(gbox[2], eaabb[p, k, 2])
            gbox[3] = max(gbox[3], eaabb[p, k, 3])
        if not live:
            continue
        if clearance:  # candidates within the best clearance of the group, not just overlapping
            reach = 0.0
            for gi in range(g0, g1):
                reach = max(reach, best_clear[gi - g0])
            gbox[0] -= reach
            gbox[1] += reach
            gbox[2] -= reach
            gbox[3] += reach
        n_cand = 0
        for j in range(n_slots):
            if saabb[j, k, 0] <= saabb[j, k, 1] and aabb_overlap(gbox, saabb[j, k]):
                cand[n_cand] = j
                n_cand += 1
        for gi in range(g0, g1):
            p = order[gi]
            if eaabb[p, k, 0] > eaabb[p, k, 1]:
                continue
            if not pairs and first[p] < times[k * CHUNK]:
                continue
            for c in range(n_cand):
                j = cand[c]
                act = sact[j]
                mode = j - act * n_modes
                # AABB distance lower-bounds the clearance over the chunk
                dx = max(0.0, max(saabb[j, k, 0] - eaabb[p, k, 1], eaabb[p, k, 0] - saabb[j, k, 1]))
                dy = max(0.0, max(saabb[j, k, 2] - eaabb[p, k, 3], eaabb[p, k, 2] - saabb[j, k, 3]))
                overlap = dx == 0.0 and dy == 0.0
                need_clear = clearance and first[p] == INF and dx * dx + dy * dy < best_clear[gi - g0] ** 2
                if not overlap and not need_clear:
                    continue
                for i in range(k * CHUNK, min(n_t, (k + 1) * CHUNK)):
                    if not (eok[p, i] and sok[j, i]):
                        continue
                    t = times[i]
                    if not pairs:
                        cutoff = first[p]
                    elif detail:
                        cutoff = mode_first[p, act, mode]
                    else:
                        cutoff = pair_first[p, act]
                    if t > cutoff and not need_clear:
                        break
                    ok = sdefined[j, i]
                    if not ok:
                        degenerate[p] += 1
                    if (
                        ok
                        and abox[act, 0] > 0.0
                        and margin == 0.0
                        and not need_clear
                        and srect[j, i, 0] == 0.0
                        and srect[j, i, 1] == 0.0
                    ):
                        # fast path: rectangle against rectangle, exact separating axes
                        ex, ey, ec, es = epose[p, i, 0], epose[p, i, 1], epose[p, i, 2], epose[p, i, 3]
                        off = 0.5 * (ecore[p, 0, 0] + ecore[p, 1, 0])
                        value, _, _ = box_gap(
                            ex + ec * off,
                            ey + es * off,
                            ec,
                            es,
                            0.5 * (ecore[p, 0, 0] - ecore[p, 1, 0]),
                            ecore[p, 0, 1],
                            spose[j, i, 0],
                            spose[j, i, 1],
                            spose[j, i, 2],
                            spose[j, i, 3],
                            abox[act, 0],
                            abox[act, 1],
                        )
                    else:
                        rect[0] = srect[j, i, 0]
                        rect[1] = srect[j, i, 1]
                        rect[2] = aframe[act, 0]
                        rect[3] = aframe[act, 1]
                        value = pose_clearance(
                            scene, p, j, epose[p, i], spose[j, i], ok, rect, margin, need_clear, buf
                        )
                    if value <= 0.0:
                        best_clear[gi - g0] = 0.0
                        if t <= cutoff:
                            if detail and t < mode_first[p, act, mode]:
                                mode_first[p, act, mode] = t
                            if t < pair_first[p, act]:
                                pair_first[p, act] = t
                            if t < first[p] or (t == first[p] and j < best_slot[gi - g0]):
                                first[p] = t
                                best_slot[gi - g0] = j
                        break
                    elif need_clear and value < best_clear[gi - g0]:
                        best_clear[gi - g0] = value
    for gi in range(g0, g1):
        p = order[gi]
        j = best_slot[gi - g0]
        if j >= 0:
            first_actor[p] = sact[j]
            first_mode[p] = j - sact[j] * n_modes
        if clearance:
            value = 0.0 if first[p] < INF else best_clear[gi - g0]
            clear[p] = value if value < cap else INF


@njit(cache=True, nogil=True)
def discrete_serial(scene, groups, order, opts, inst, out, stop):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Discrete check at ``inst.times`` (prediction clock), serial (``nogil``: bring your own threads).

    ``opts``, ``inst``, ``out``: :class:`polycheck.kernels.work.Options`, ``Instants`` (filled here),
    ``Verdicts`` (written); ``groups``, ``order``, ``stop`` as
    :func:`polycheck.kernels.contact.contact_serial` takes them."""
    for p in range(scene[ECORE].shape[0]):
        _plan_poses(scene, p, inst.times, inst.epose, inst.eok, inst.eaabb, opts.margin)
    for j in range(scene[SACT].shape[0]):
        _slot_poses(
            scene, j, inst.times, inst.spose, inst.sok, inst.sdefined, inst.srect, inst.saabb, opts.margin
        )
    for g in range(groups.shape[0] - 1):
        if stop[0] == 0:  # else the deadline passed or the work was cancelled
            _discrete_group(scene, g, groups, order, opts, inst, out)


@njit(cache=True, nogil=True, parallel=True)
def discrete_parallel(scene, groups, order, opts, inst, out, stop):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Parallel twin of :func:`discrete_serial` (prange over movers, then over plan groups)."""
    for p in prange(scene[ECORE].shape[0]):
        _plan_poses(scene, p, inst.times, inst.epose, inst.eok, inst.eaabb, opts.margin)
    for j in prange(scene[SACT].shape[0]):
        _slot_poses(
            scene, j, inst.times, inst.spose, inst.sok, inst.sdefined, inst.srect, inst.saabb, opts.margin
        )
    for g in prange(groups.shape[0] - 1):
        if stop[0] == 0:
            _discrete_group(scene, g, groups, order, opts, inst, out)
