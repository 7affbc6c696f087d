"""The scene tuple the kernels read: the one copy of its layout (:func:`polycheck.scene.build_scene`).

Flat, one tuple of 32 entries, because numba increfs every array of a nested tuple it unpacks, which
costs tens of nanoseconds per call in the hot loops. Kernels index it by the names below (module-level
ints: numba freezes them as compile-time constants, as a heterogeneous tuple's index must be).

P plans; N = (A + S) × M actor slots (static pieces appended as actors); Q pieces; V vertices.

=========  ==================================================================================
name       entry
=========  ==================================================================================
EMI..EMW   mover table of the P plans (:mod:`polycheck.kernels.motion`: ``mi, mf, mc, mw``)
ECORE      ``(P, 4, 2)`` ego box corners in the reference point's frame (ref_offset applied)
ERHO       ``(P,)`` largest distance of an ego corner from the reference point
ESTART     ``(P,)`` start of the plan's validity on the prediction clock (s); EEND its end
SMI..SMW   mover table of the N actor slots
SACT       ``(N,)`` actor of each slot
SSTART     ``(N,)`` start of the slot's validity (s); SEND its end
SACTIVE    ``(N,)`` slot takes part
PSTART     ``(A + 1,)`` actor a owns pieces ``PSTART[a]:PSTART[a + 1]``
VSTART     ``(Q + 1,)`` piece q has body-frame vertices ``VERTS[VSTART[q]:VSTART[q + 1]]``
PRAD       ``(Q,)`` piece radius (a piece is a convex polygon grown by its radius)
VERTS      ``(V, 2)`` body-frame vertices, metres
ARHO       ``(A,)`` bounding radius (vertex norm + radius)
AHULL      ``(A, H, 2)`` convex hull of all pieces; AHULL_N its vertex count; AHULL_R the largest piece
           radius
KAPPA      ``-ln(1 - alpha)`` of the confidence region (0 = off), a float
LSC        ``(N, 4 Ks)`` log-scale polynomials of c_x, c_y and their d/dtau (offsets 0, Ks, 2Ks, 3Ks)
LSDEG      ``(N,)`` their degree
WSC        ``(N, K, 2)`` waypoint Laplace scales (linear in between), metres
HASCONF    ``(N,)`` slot has scales
AFRAME     ``(A, 2)`` cos, sin of each actor's scale frame
ACRHO      ``(A,)`` largest core-vertex norm (rotation moves no shape point faster than
           ``|omega| ACRHO``: discs turn into themselves)
ABOX       ``(A, 2)`` half length and width when the actor is one centred box (fast path), else 0
=========  ==================================================================================
"""

from __future__ import annotations

EMI, EMF, EMC, EMW = 0, 1, 2, 3
ECORE = 4
ERHO = 5
ESTART, EEND = 6, 7
SMI, SMF, SMC, SMW = 8, 9, 10, 11
SACT = 12
SSTART, SEND = 13, 14
SACTIVE = 15
PSTART = 16
VSTART = 17
PRAD = 18
VERTS = 19
ARHO = 20
AHULL, AHULL_N, AHULL_R = 21, 22, 23
KAPPA = 24
LSC = 25
LSDEG = 26
WSC = 27
HASCONF = 28
AFRAME = 29
ACRHO = 30
ABOX = 31
#: Entries of the tuple.
SIZE = 32

NAMES = (
    "EMI", "EMF", "EMC", "EMW", "ECORE", "ERHO", "ESTART", "EEND",
    "SMI", "SMF", "SMC", "SMW", "SACT", "SSTART", "SEND", "SACTIVE",
    "PSTART", "VSTART", "PRAD", "VERTS", "ARHO", "AHULL", "AHULL_N", "AHULL_R",
    "KAPPA", "LSC", "LSDEG", "WSC", "HASCONF", "AFRAME", "ACRHO", "ABOX",
)  # fmt: skip
