"""The arrays one check hands the kernels, in named bundles: what each kernel reads and writes, said once.

numba reads a ``NamedTuple`` as a typed tuple (``work.ebound`` compiles to a constant index), so an entry
point takes the scene, the plan grouping, these bundles and the stop flag instead of some 26 positional
arrays, and its serial and parallel twins and its group function share one short signature. A group
function unpacks a bundle once per plan group (one reference count per array, nothing in the hot loops).

Shapes: P plans, N actor slots (actors and static pieces times modes), K slabs, T instants, C chunks of
:data:`polycheck.kernels.discrete.CHUNK` instants; times on the prediction clock (s), lengths in metres.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from polycheck._typing import NDArrayBool, NDArrayFloat, NDArrayInt


class Options(NamedTuple):
    """The scalars of a check (cast here: numba compiles once per set of field types)."""

    n_modes: int
    margin: float  # metres added around every shape
    tol: float  # seconds: a contact is reported at most this long before it happens
    tol_min: float  # seconds: the shortest interval the contact search splits
    pairs: bool  # every (plan, actor) pair's earliest contact, not only the plan's
    detail: bool  # every (plan, actor, mode)'s too
    clearance: bool
    cap: float  # metres: clearances above it are reported as inf
    floor: float  # a collision probability provably below it counts as 0

    @classmethod
    def of(
        cls,
        n_modes: int,
        margin: float,
        *,
        tol: float = 0.0,
        pairs: bool = False,
        detail: bool = False,
        clearance: bool = False,
        cap: float = np.inf,
        floor: float = 0.0,
    ) -> Options:
        """The options with numba's field types; ``tol_min`` is ``tol * 2**-20``."""
        return cls(
            int(n_modes),
            float(margin),
            float(tol),
            float(tol) * 2.0**-20,
            bool(pairs),
            bool(detail),
            bool(clearance),
            float(cap),
            float(floor),
        )


class Slabs(NamedTuple):
    """The broad phase's tables over slabs ``[edges[k], edges[k + 1]]`` (:mod:`polycheck.kernels.bounds`)."""

    edges: NDArrayFloat  # (K + 1,) s
    ebound: NDArrayFloat  # (P, K, BOUND_SIZE) motion bound of each plan
    eaabb: NDArrayFloat  # (P, K, 4) swept box [x0, x1, y0, y1] of each plan
    sbound: NDArrayFloat  # (N, K, BOUND_SIZE) motion bound of each slot
    saabb: NDArrayFloat  # (N, K, 4) swept box of each slot
    srect: NDArrayFloat  # (N, K, 4) confidence rectangle of each slot
    srate: NDArrayFloat  # (N, K) bound on the slot's speed of approach
    svalid: NDArrayBool  # (N, K) the slot exists in the slab
    evalid: NDArrayBool  # (P, K) the plan exists in the slab
    edone: NDArrayBool  # (P, K) ebound holds the full bound (the contact search fills it on first use)

    @classmethod
    def zeros(cls, edges: NDArrayFloat, n_plans: int, n_slots: int) -> Slabs:
        """Zeroed tables for ``n_plans`` plans and ``n_slots`` slots."""
        from polycheck.kernels.motion import BOUND_SIZE

        k = edges.shape[0] - 1
        return cls(
            edges,
            np.zeros((n_plans, k, BOUND_SIZE)),
            np.zeros((n_plans, k, 4)),
            np.zeros((n_slots, k, BOUND_SIZE)),
            np.zeros((n_slots, k, 4)),
            np.zeros((n_slots, k, 4)),
            np.zeros((n_slots, k)),
            np.zeros((n_slots, k), dtype=np.bool_),
            np.zeros((n_plans, k), dtype=np.bool_),
            np.zeros((n_plans, k), dtype=np.bool_),
        )


class Verdicts(NamedTuple):
    """What the contact, discrete and clearance kernels write (A' = actors + static pieces, M modes)."""

    first: NDArrayFloat  # (P,) earliest contact (s), inf: none
    first_actor: NDArrayInt  # (P,) its actor, -1: none
    first_mode: NDArrayInt  # (P,) its mode, -1: none
    pair_first: NDArrayFloat  # (P, A') earliest contact per pair (with ``pairs``)
    mode_first: NDArrayFloat  # (P, A', M) per pair and mode (with ``detail``, else (1, 1, 1))
    degenerate: NDArrayInt  # (P,) intervals with an undefined heading
    clear: NDArrayFloat  # (P,) minimum clearance (m) (with ``clearance``)

    @classmethod
    def empty(cls, n_plans: int, n_all: int, n_modes: int, detail: bool) -> Verdicts:
        """No contact yet for ``n_plans`` plans against ``n_all`` actors of ``n_modes`` modes."""
        return cls(
            np.full(n_plans, np.inf),
            np.full(n_plans, -1, dtype=np.int64),
            np.full(n_plans, -1, dtype=np.int64),
            np.full((n_plans, max(n_all, 0)), np.inf),
            np.full((n_plans, n_all, n_modes) if detail else (1, 1, 1), np.inf),
            np.zeros(n_plans, dtype=np.int64),
            np.full(n_plans, np.nan),
        )


class Instants(NamedTuple):
    """The discrete check's poses at the instants and its per-chunk boxes (each filled by the kernel)."""

    times: NDArrayFloat  # (T,) s
    epose: NDArrayFloat  # (P, T, 4) [x, y, cos, sin] of each plan
    eok: NDArrayBool  # (P, T) the plan exists at the instant
    eaabb: NDArrayFloat  # (P, C, 4) box of each plan over each chunk
    spose: NDArrayFloat  # (N, T, 4) of each slot
    sok: NDArrayBool  # (N, T) the slot takes part at the instant
    sdefined: NDArrayBool  # (N, T) its heading is defined
    srect: NDArrayFloat  # (N, T, 2) half sides of its confidence rectangle (zero unless confident)
    saabb: NDArrayFloat  # (N, C, 4) box of each slot over each chunk

    @classmethod
    def empty(cls, times: NDArrayFloat, n_plans: int, n_slots: int, chunk: int) -> Instants:
        """Tables for ``times``; the kernel writes every entry it reads except ``srect``'s zeros."""
        n_t = times.shape[0]
        n_chunks = max(1, -(-n_t // chunk))
        return cls(
            np.ascontiguousarray(times, dtype=np.float64),
            np.empty((n_plans, n_t, 4)),
            np.empty((n_plans, n_t), dtype=np.bool_),
            np.empty((n_plans, n_chunks, 4)),
            np.empty((n_slots, n_t, 4)),
            np.empty((n_slots, n_t), dtype=np.bool_),
            np.empty((n_slots, n_t), dtype=np.bool_),
            np.zeros((n_slots, n_t, 2)),
            np.empty((n_slots, n_chunks, 4)),
        )


class Probability(NamedTuple):
    """The probability kernel's grid, inputs and outputs."""

    grid: NDArrayFloat  # (G,) instants the probability is maximised over (s)
    grid_lo: NDArrayInt  # (K,) first grid instant in slab k
    grid_hi: NDArrayInt  # (K,) one past its last
    contact: NDArrayFloat  # (P, A') contact instants added per pair (inf: none)
    smax: NDArrayFloat  # (N, K) largest scale of the slot in the slab (filled by the kernel)
    slot_prob: NDArrayFloat  # (P, N) maximum probability per plan and slot (written)
    integrals: NDArrayInt  # (P,) exact integrals evaluated (written)


__all__ = ["Instants", "Options", "Probability", "Slabs", "Verdicts"]
