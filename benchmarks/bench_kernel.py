"""Kernel benchmark (issue 3): polycheck's ``check`` side by side with its peers, in one run, on S1–S3.

Usage::

    python benchmarks/bench_kernel.py [--quick] [--only S1,S1c,S2,S2x5,S3,scaling] [--threads 1,2]

Scenes (``kernel_scenes.py``): S1 (200 plans × 50 actors, discrete at t = 0.1 … 8.0 s), S1c (S1 certified
continuous), S2 (1000 plans × 100 actors × 6 modes, continuous), S2x5 (the S2 actors against the S2 fan tiled
5 times), S3 (the densest NGSIM scene of the sample with 8 s of recording, recorded futures as waypoint
predictions, plans around one real car), and a scaling sweep over subsets of S2 (``scaling``).

Rows (``peers.py``): polycheck (the whole ``check`` call, poses from coefficients included; every
combination of ``pairs``, ``clearance`` and thread count), numpy SAT (vectorised, every pair-step),
python-fcl (one ``collide`` per pair-step), shapely 2 STRtree per instant, the CommonRoad Drivability Checker
(``OBBTrajectoryBatch`` + ``trajectories_collision_dynamic_obstacles(method="box2d")``, build and query
timed separately and together) and, on S1, ``polycheck.testing.reference.dense_check``. The peers start from
numpy box poses at the instants; evaluating them (the "numpy poses" row) is *not* charged to the peers.

Timing: every row is run once untimed (JIT loading, verdicts), then the rows are repeated in interleaved
rounds (each round runs every row once, in a fresh random order) because the 2 cores are shared; we report the
median and the spread (p25–p75, min–max) of each row. The verdicts of every row are compared with the
reference (S1/S2: ``data/scenes/*_reference.json``; S3: a brute-force SAT at 10 Hz and 1 kHz computed
here; S2x5: copy 0 against S2's reference, the rest against CommonRoad); any mismatch is listed with its plan
ids and makes the script exit with status 1 (after writing the results).

Writes ``benchmarks/results/kernel.json``, ``kernel.md`` and ``scaling.png``. ``--quick`` (< 1 min with a
warm numba cache) runs fewer repeats, drops the slowest peer rows and uses a smaller scaling grid.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import kernel_scenes as ks  # noqa: E402
import peers  # noqa: E402

from polycheck.checking import check  # noqa: E402

RESULTS = HERE / "results"
ALL_PARTS = ("S1", "S1c", "S2", "S2x5", "S3", "scaling")
CONTINUOUS_TOL = 1e-3  # check()'s default tol (s)
DENSE_STEP = 1e-3  # the 1 kHz reference's step (s)
_LOOKS: dict[tuple[str, int, int, float], dict[str, Any]] = {}  # brute-force looks, shared by the rows


# --- rows ------------------------------------------------------------------------------------------------


@dataclass
class Row:
    key: str
    scene: str
    method: str
    outputs: str
    threads: int
    fn: Callable[[], tuple[Any, dict[str, float]]]
    reps: int
    warmup: bool = True
    kind: str = "peer"  # "polycheck" | "peer" | "poses"
    mode: str = "discrete"  # "discrete" | "continuous"
    config: dict[str, Any] = field(default_factory=dict)
    compare: dict[int, str] = field(default_factory=dict)  # polycheck row per thread count for the ratio
    samples: list[dict[str, float]] = field(default_factory=list)
    verdict: Any = None
    error: str | None = None
    check: dict[str, Any] = field(default_factory=dict)

    def stat(self, phase: str = "total") -> dict[str, float] | None:
        values = [s[phase] for s in self.samples if phase in s]
        if not values:
            return None
        arr = np.array(values)
        return {
            "median": float(np.median(arr)),
            "p25": float(np.percentile(arr, 25)),
            "p75": float(np.percentile(arr, 75)),
            "min": float(arr.min()),
            "max": float(arr.max()),
            "n": len(values),
        }

    def median(self, phase: str = "total") -> float | None:
        s = self.stat(phase)
        return None if s is None else s["median"]


def run_rows(rows: list[Row], label: str) -> None:
    """Untimed first run of every row (verdicts, JIT), then interleaved timed rounds."""
    t_first = time.perf_counter()
    for row in rows:
        try:
            if row.warmup:
                verdict, _ = row.fn()
            else:
                verdict, times = row.fn()
                row.samples.append(times)
            row.verdict = verdict
        except ImportError as exc:  # an optional peer (e.g. CommonRoad without the bench extra)
            row.error = f"{type(exc).__name__}: {exc}"
            print(f"  [{label}] {row.method} ({row.threads} thr): not available — {row.error}", flush=True)
    rounds = max((r.reps for r in rows), default=0)
    rng = np.random.default_rng(0)  # a fresh random order every round: no row always follows the same one
    gc.collect()
    gc.freeze()  # numba's object graph makes a full collection cost ~0.1 s; freeze what exists now
    t_start = time.perf_counter()
    print(f"  [{label}] first runs (JIT loading, verdicts) in {t_start - t_first:.1f} s", flush=True)
    for _ in range(rounds):
        order = [rows[i] for i in rng.permutation(len(rows))]
        for row in order:
            if row.error or len(row.samples) >= row.reps:
                continue
            gc.collect()
            _, times = row.fn()
            row.samples.append(times)
    print(
        f"  [{label}] {len(rows)} rows × up to {rounds} interleaved rounds in "
        f"{time.perf_counter() - t_start:.1f} s",
        flush=True,
    )


def polycheck_outputs(
    continuous: bool,
    pairs: bool,
    clearance: bool,
    probability: bool = False,
    n_steps: int = 80,
    fresh: bool = True,
) -> str:
    out = "certified continuous" if continuous else f"discrete, {n_steps} instants"
    out += ": pair matrix (first contact per plan × actor)" if pairs else ": first contact per plan only"
    if clearance:
        out += " + clearance"
    if probability:
        out += " + probability (lower bound)"
    if not fresh:
        return out + "; re-check of the same Predictions / EgoPlans objects (their tables cached)"
    return out + "; Predictions + EgoPlans built from numpy arrays inside the timing, poses from coefficients"


def polycheck_row(
    scene: ks.BenchScene,
    label: str,
    continuous: bool,
    pairs: bool,
    clearance: bool,
    threads: int,
    reps: int,
    probability: bool = False,
    fresh: bool = True,
) -> Row:
    """A polycheck row. ``fresh``: every timed call builds ``Predictions`` / ``EgoPlans`` from the scene's
    numpy arrays first, as a planner does each cycle (the peers, too, start from numpy poses); otherwise it
    re-checks the scene's cached objects (key suffix ``/cached``)."""
    times = None if continuous else scene.times
    build = scene.build
    assert build is not None

    def fn() -> tuple[Any, dict[str, float]]:
        t0 = time.perf_counter()
        pred, plans = build() if fresh else (scene.pred, scene.plans)
        t1 = time.perf_counter()
        res = check(
            pred,
            plans,
            times=times,
            pairs=pairs,
            clearance=clearance,
            threads=threads,
            probability=probability,
        )
        t2 = time.perf_counter()
        phases = {"total": 1e3 * (t2 - t0), "build": 1e3 * (t1 - t0), "check": 1e3 * (t2 - t1)}
        return res, {**phases, **{f"timing_ms.{k}": float(v) for k, v in res.timing_ms.items()}}

    mode = "continuous" if continuous else "discrete"
    key = pc_key(label, mode, pairs, clearance, threads, probability) + ("" if fresh else "/cached")
    method = (
        f"polycheck {mode}"
        + (" probability=True" if probability else "")
        + f" (pairs={pairs}, clearance={clearance})"
        + ("" if fresh else ", re-check of cached objects")
    )
    return Row(
        key,
        label,
        method,
        polycheck_outputs(continuous, pairs, clearance, probability, len(scene.times), fresh),
        threads,
        fn,
        reps,
        kind="polycheck",
        mode=mode,
        config={"pairs": pairs, "clearance": clearance, "probability": probability, "fresh": fresh},
    )


def pc_key(
    label: str, mode: str, pairs: bool, clearance: bool, threads: int, probability: bool = False
) -> str:
    return f"{label}/polycheck/{mode}/pairs={pairs}/clearance={clearance}/prob={probability}/t{threads}"


PEER_OUTPUTS = {
    "numpy SAT": "pair matrix (first instant per plan × actor); every pair-step tested, no broad phase",
    "python-fcl per pair": "pair matrix; one fcl.collide per pair-step until the pair's first contact",
    "shapely STRtree per step": "pair matrix; every colliding pair at every instant (STRtree per instant)",
    "CommonRoad box2d": "first colliding instant per plan only",
    "CommonRoad box2d, OBB-sum swept": "first colliding interval per plan only "
    "(OBB hull of consecutive boxes)",
    "polycheck.testing.reference.dense_check": "pair × mode matrix + clearance + ambiguity flags "
    "(per-pair numpy loop)",
}


PEER_SETUP = (
    "Poses: actor slots from the power-basis coefficients (numpy `mean @ tau**k`, yaw = atan2(s, c)), "
    "plans linear between waypoints (shortest-arc heading), box centre = reference point + ref_offset along "
    "the heading; at the discrete instants (S1/S2/S3: t = 0.1 … 8.0 s).",
    "CommonRoad Drivability Checker: `pycrcc.OBBTrajectoryBatch(matrix (R, 3n) of [x, y, yaw] per step, "
    "start_step int32 (R,) = 1, half_length, half_width)` per distinct box size → `.to_tvobstacle()` for the "
    "plans and for the actor slots (build); "
    "`trajectory_queries.trajectories_collision_dynamic_obstacles(plans, actors, method='box2d')` (query) "
    "→ first colliding time step per plan (-1 = none). The swept row calls "
    "`OBBTrajectoryBatch.preprocess_()` (OBB-sum hull of consecutive boxes) on both batches (81 instants "
    "0 … 8 s).",
    "python-fcl: one `fcl.Box(length, width, 1)` per row and `fcl.CollisionObject(box, fcl.Transform(quat, "
    "[x, y, 0]))` per row and instant (build); `fcl.collide(ego, actor, request, result)` (return value = "
    "contact count) per pair and instant, each pair stopping at its first contact (query).",
    "shapely 2: `shapely.polygons` of every box at every instant (build); per instant `shapely.STRtree(actor "
    "boxes).query(plan boxes, predicate='intersects')` (query).",
    "numpy SAT: the four box axes, |d·L| <= projected half extents, vectorised over (plan, slot, instant) in "
    "chunks of 4M pair-steps; touching counts.",
    "polycheck.testing.reference.dense_check (S1, full mode): the library's own brute-force oracle (per "
    "plan and slot, bounding-disc skip, exact SAT and polygon distance, ambiguity flags).",
)


def peer_row(
    label: str,
    name: str,
    fn: Callable[[], tuple[Any, dict[str, float]]],
    reps: int,
    compare_pairs: bool,
    threads_list: list[int],
    warmup: bool = True,
) -> Row:
    """A peer; its ratio is taken against polycheck computing the same outputs (discrete, same pairs flag,
    clearance off)."""
    compare = {t: pc_key(label, "discrete", compare_pairs, False, t) for t in threads_list}
    return Row(
        f"{label}/{name}", label, name, PEER_OUTPUTS[name], 1, fn, reps, warmup=warmup, compare=compare
    )


def poses_row(label: str, scene: ks.BenchScene, reps: int, times: np.ndarray | None = None) -> Row:
    inst = scene.times if times is None else times

    def fn() -> tuple[Any, dict[str, float]]:
        t0 = time.perf_counter()
        inp = peers.peer_input(inst, **scene.arrays)
        return inp, {"total": 1e3 * (time.perf_counter() - t0)}

    return Row(
        f"{label}/poses",
        label,
        "numpy poses for the peers (not charged to them)",
        f"box poses of plans and actor slots at {len(inst)} instants",
        1,
        fn,
        reps,
        kind="poses",
    )


def reference_row(label: str, scene: ks.BenchScene, reps: int) -> Row:
    def fn() -> tuple[Any, dict[str, float]]:
        from polycheck.testing.reference import dense_check

        t0 = time.perf_counter()
        res = dense_check(scene.pred, scene.plans, scene.times)
        return res, {"total": 1e3 * (time.perf_counter() - t0)}

    return Row(
        f"{label}/reference",
        label,
        "polycheck.testing.reference.dense_check",
        PEER_OUTPUTS["polycheck.testing.reference.dense_check"],
        1,
        fn,
        reps,
        warmup=False,
    )


# --- verdicts --------------------------------------------------------------------------------------------


def to_steps(first_time: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(P,) index of each time in ``times`` (-1 for NaN)."""
    ft = np.asarray(first_time, dtype=np.float64)
    idx = np.clip(np.searchsorted(times, ft - 1e-7), 0, len(times) - 1)
    ok = np.isfinite(ft)
    if ok.any() and np.abs(times[idx[ok]] - ft[ok]).max() > 1e-6:
        raise AssertionError("a discrete first_time is not one of the instants")
    return np.where(ok, idx, -1)


def discrete_verdict(row: Row, times: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    v = row.verdict
    if isinstance(v, peers.PeerResult):
        return v.first_step, v.pair_first_step
    if row.kind == "polycheck":
        pair = None
        if row.config["pairs"]:
            pair = np.where(np.isfinite(v.pair_first_time), 0, -1)
        return to_steps(v.first_time, times), pair
    if hasattr(v, "pair_first_time"):  # reference.DenseResult
        return to_steps(v.first_time, times), np.where(np.isfinite(v.pair_first_time), 0, -1)
    raise TypeError(type(v))


def check_discrete(
    row: Row, times: np.ndarray, ref_steps: np.ndarray, ref_pairs: int | None, ref_name: str
) -> dict[str, Any]:
    first, pair = discrete_verdict(row, times)
    mism = np.flatnonzero(first != ref_steps)
    out: dict[str, Any] = {
        "against": ref_name,
        "plans": int((first >= 0).sum()),
        "reference_plans": int((ref_steps >= 0).sum()),
        "mismatch_plans": mism.tolist(),
    }
    ok = mism.size == 0
    if pair is not None:
        out["pairs"] = int((pair >= 0).sum())
        if ref_pairs is not None:
            out["reference_pairs"] = ref_pairs
            ok = ok and out["pairs"] == ref_pairs
    amb = getattr(row.verdict, "plan_ambiguous", None)
    if amb is not None:
        out["ambiguous_plans"] = np.flatnonzero(amb).tolist()
    out["ok"] = bool(ok)
    return out


def check_continuous(
    res: Any,
    ref_first: np.ndarray,
    ref_pairs: int | None,
    pairs: bool,
    between: np.ndarray | None,
    ref_name: str,
    scene: ks.BenchScene,
) -> dict[str, Any]:
    """Continuous verdicts against a dense (1 kHz) reference: the same colliding plans; for a true first
    contact t* in (t_ref - 1 ms, t_ref], first_time must lie in [t* - tol, t*], i.e. in
    (t_ref - 1 ms - tol, t_ref]. A plan reported earlier than that window, or not at all by the reference,
    is looked at by brute force on [first_time, first_time + tol] every 0.2 µs (numpy SAT): a confirmed
    overlap is a contact the 1 kHz sampling missed (fine), otherwise a near miss (fine below 10 cm, the
    contract's bound; its true distance is listed)."""
    got = np.isfinite(res.first_time)
    ref = np.isfinite(ref_first)
    missed = np.flatnonzero(ref & ~got)
    extra = np.flatnonzero(got & ~ref)
    both = ref & got
    early = np.flatnonzero(both & (res.first_time < ref_first - DENSE_STEP - CONTINUOUS_TOL - 1e-9))
    late = np.flatnonzero(both & (res.first_time > ref_first + 1e-9))
    regular = both.copy()
    regular[early] = False  # looked at below
    looked: dict[str, Any] = {}
    bad_looks = []
    for p in np.concatenate([extra, early]):
        p = int(p)
        ft = float(res.first_time[p])
        cache_key = (scene.name, p, int(res.actor[p]), ft)
        if cache_key not in _LOOKS:
            _LOOKS[cache_key] = ks.fine_contact(
                scene, p, int(res.actor[p]), ft - 1e-9, ft + CONTINUOUS_TOL + 1e-6
            )
        look = dict(_LOOKS[cache_key])
        look["first_time"] = ft
        look["actor"] = int(res.actor[p])
        looked[str(p)] = look
        if not look["contact"] and not look["min_distance_m"] < 0.1:
            bad_looks.append(p)
    out: dict[str, Any] = {
        "against": ref_name,
        "plans": int(got.sum()),
        "reference_plans": int(ref.sum()),
        "missed_plans": missed.tolist(),
        "extra_plans": extra.tolist(),
        "earlier_than_reference_plans": early.tolist(),
        "too_late_plans": late.tolist(),
        "brute_force_looks": looked,
        "unconfirmed_plans": bad_looks,
        "max_abs_dt_s": float(np.max(np.abs(res.first_time[regular] - ref_first[regular])))
        if regular.any()
        else 0.0,
    }
    ok = not (missed.size or late.size or bad_looks)
    if pairs:
        out["pairs"] = int(np.isfinite(res.pair_first_time).sum())
        if ref_pairs is not None:
            out["reference_pairs"] = ref_pairs
            ok = ok and (out["pairs"] == ref_pairs or extra.size > 0)
    if between is not None:
        found = [int(p) for p in between if got[p]]
        out["between_samples_plans"] = between.tolist()
        out["between_samples_found"] = found
        ok = ok and len(found) == len(between)
    out["ok"] = bool(ok)
    return out


def check_superset(res: Any, steps: np.ndarray, times: np.ndarray) -> dict[str, Any]:
    """Every plan colliding at an instant collides continuously, no later than that instant."""
    got = np.isfinite(res.first_time)
    disc = steps >= 0
    missed = np.flatnonzero(disc & ~got)
    later = np.flatnonzero(
        disc & got & (res.first_time > np.where(disc, times[np.maximum(steps, 0)], 0) + 1e-9)
    )
    return {
        "against": "discrete verdicts (continuous ⊇ discrete)",
        "missed_plans": missed.tolist(),
        "later_than_discrete_plans": later.tolist(),
        "plans": int(got.sum()),
        "discrete_plans": int(disc.sum()),
        "ok": not (missed.size or later.size),
    }


def ref_steps_of(first_time: np.ndarray, times: np.ndarray) -> np.ndarray:
    return to_steps(first_time, times)


# --- scenes ----------------------------------------------------------------------------------------------


@dataclass
class Section:
    name: str
    rows: list[Row]
    info: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)


def section_s1(scene: ks.BenchScene, parts: set[str], threads: list[int], quick: bool) -> Section:
    fast = 3 if quick else 15
    rows: list[Row] = []
    inp = scene.peer_input()
    want_s1 = "S1" in parts
    for t in threads:
        for pairs in (True, False):
            for clearance in (False, True):
                if want_s1 or (clearance is False):  # S1c needs the discrete rows it compares with
                    rows.append(polycheck_row(scene, "S1", False, pairs, clearance, t, fast))
    if want_s1:
        for t in threads:  # the cached re-check beside the published (fresh) row: what the caches save
            rows.append(polycheck_row(scene, "S1", False, False, False, t, fast, fresh=False))
        rows.append(poses_row("S1", scene, fast))
        rows.append(peer_row("S1", "numpy SAT", lambda: peers.run_numpy_sat(inp), fast, True, threads))
        rows.append(
            peer_row(
                "S1",
                "python-fcl per pair",
                lambda: peers.run_fcl(inp),
                1 if quick else 5,
                True,
                threads,
                warmup=False,
            )
        )
        rows.append(
            peer_row("S1", "shapely STRtree per step", lambda: peers.run_shapely(inp), fast, True, threads)
        )
        rows.append(
            peer_row("S1", "CommonRoad box2d", lambda: peers.run_commonroad(inp), fast, False, threads)
        )
        if not quick:
            rows.append(reference_row("S1", scene, 2))
    if "S1c" in parts:
        for t in threads:
            for pairs in (True, False):
                for clearance in (False, True):
                    row = polycheck_row(scene, "S1c", True, pairs, clearance, t, fast)
                    row.compare = {t: pc_key("S1", "discrete", pairs, False, t)}
                    rows.append(row)
        rows.append(polycheck_row(scene, "S1c", True, False, False, min(threads), fast, fresh=False))
        swept_times = np.arange(0, 81) / 10.0
        swept_inp = peers.peer_input(swept_times, **scene.arrays)
        swept = peer_row(
            "S1c",
            "CommonRoad box2d, OBB-sum swept",
            lambda: peers.run_commonroad(swept_inp, swept=True),
            fast,
            False,
            threads,
        )
        swept.compare = {t: pc_key("S1c", "continuous", False, False, t) for t in threads}
        rows.append(swept)
    return Section("S1", rows, info=scene.info)


def section_s2(scene: ks.BenchScene, threads: list[int], quick: bool) -> Section:
    fast = 3 if quick else 15
    slow = 2 if quick else 7
    top = max(threads)
    rows: list[Row] = []
    for t in threads:
        for pairs in (True, False):
            rows.append(polycheck_row(scene, "S2", True, pairs, False, t, fast))
            if not quick or (t == top and pairs):
                rows.append(polycheck_row(scene, "S2", True, pairs, True, t, 1 if quick else slow))
            rows.append(polycheck_row(scene, "S2", False, pairs, False, t, fast))
    rows.append(polycheck_row(scene, "S2", True, True, False, top, 1 if quick else slow, probability=True))
    for pairs in (True, False):
        rows.append(polycheck_row(scene, "S2", True, pairs, False, top, fast, fresh=False))
    inp = scene.peer_input()
    rows.append(poses_row("S2", scene, fast))
    rows.append(peer_row("S2", "CommonRoad box2d", lambda: peers.run_commonroad(inp), fast, False, threads))
    rows.append(
        peer_row(
            "S2",
            "shapely STRtree per step",
            lambda: peers.run_shapely(inp),
            1 if quick else 5,
            True,
            threads,
            warmup=False,
        )
    )
    if not quick:
        rows.append(
            peer_row("S2", "numpy SAT", lambda: peers.run_numpy_sat(inp), 2, True, threads, warmup=False)
        )
    return Section("S2", rows, info=scene.info)


def section_s2x5(scene: ks.BenchScene, threads: list[int], quick: bool) -> Section:
    fast = 3 if quick else 15
    top = max(threads)
    rows: list[Row] = []
    for t in threads:
        for pairs in (True, False):
            rows.append(polycheck_row(scene, "S2x5", True, pairs, False, t, fast))
    if not quick:
        rows.append(polycheck_row(scene, "S2x5", True, True, True, top, 5))
    for pairs in (True, False):
        rows.append(polycheck_row(scene, "S2x5", False, pairs, False, top, fast))
    inp = scene.peer_input()
    rows.append(poses_row("S2x5", scene, 2 if quick else 5))
    rows.append(
        peer_row(
            "S2x5", "CommonRoad box2d", lambda: peers.run_commonroad(inp), 2 if quick else 7, False, [top]
        )
    )
    return Section("S2x5", rows, info=scene.info)


def section_s3(scene: ks.BenchScene, threads: list[int], quick: bool) -> Section:
    fast = 3 if quick else 15
    top = max(threads)
    rows: list[Row] = []
    for t in threads:
        for pairs in (True, False):
            rows.append(polycheck_row(scene, "S3", True, pairs, False, t, fast))
            rows.append(polycheck_row(scene, "S3", False, pairs, False, t, fast))
    rows.append(polycheck_row(scene, "S3", True, True, True, top, fast))
    rows.append(polycheck_row(scene, "S3", False, True, True, top, fast))
    inp = scene.peer_input()
    rows.append(poses_row("S3", scene, fast))
    rows.append(
        peer_row("S3", "numpy SAT", lambda: peers.run_numpy_sat(inp), 3 if quick else 9, True, threads)
    )
    rows.append(
        peer_row(
            "S3", "shapely STRtree per step", lambda: peers.run_shapely(inp), 3 if quick else 9, True, threads
        )
    )
    rows.append(peer_row("S3", "CommonRoad box2d", lambda: peers.run_commonroad(inp), fast, False, threads))
    if not quick:
        rows.append(
            peer_row("S3", "python-fcl per pair", lambda: peers.run_fcl(inp), 3, True, threads, warmup=False)
        )
    return Section("S3", rows, info=scene.info)


# --- verdict checks per section --------------------------------------------------------------------------


def verify(section: Section, scene: ks.BenchScene, extra_ref: dict[str, Any]) -> None:
    times = scene.times
    ref10 = extra_ref.get("steps_10hz")
    ref10_pairs = extra_ref.get("pairs_10hz")
    ref1k = extra_ref.get("first_1khz")
    between = None
    if scene.ref_first_10hz is not None and scene.ref_first_1khz is not None:
        between = np.flatnonzero(~np.isfinite(scene.ref_first_10hz) & np.isfinite(scene.ref_first_1khz))
    for row in section.rows:
        if row.error or row.verdict is None or row.kind == "poses":
            continue
        if row.method == "CommonRoad box2d, OBB-sum swept":
            got = row.verdict.first_step >= 0
            ref = np.isfinite(scene.ref_first_1khz) if scene.ref_first_1khz is not None else None
            if ref is not None:
                row.check = {
                    "against": "1 kHz reference (context: not certified, not asserted)",
                    "plans": int(got.sum()),
                    "reference_plans": int(ref.sum()),
                    "missed_plans": np.flatnonzero(ref & ~got).tolist(),
                    "extra_plans": np.flatnonzero(got & ~ref).tolist(),
                    "ok": None,
                }
            continue
        if row.mode == "continuous" and row.kind == "polycheck":
            if ref1k is not None:
                row.check = check_continuous(
                    row.verdict,
                    ref1k,
                    extra_ref.get("pairs_1khz"),
                    row.config["pairs"],
                    between,
                    extra_ref["name_1khz"],
                    scene,
                )
            if ref10 is not None:
                row.check["superset_of_discrete"] = check_superset(row.verdict, ref10, times)
                if ref1k is None:
                    row.check.update({k: v for k, v in row.check["superset_of_discrete"].items()})
                row.check["ok"] = bool(row.check.get("ok", True) and row.check["superset_of_discrete"]["ok"])
            if "copy0" in extra_ref:
                n0, ref0 = extra_ref["copy0"]
                sub = type("Sub", (), {})()
                sub.first_time = row.verdict.first_time[:n0]
                sub.pair_first_time = row.verdict.pair_first_time[:n0]
                sub.actor = row.verdict.actor[:n0]
                c0 = check_continuous(
                    sub,
                    ref0,
                    extra_ref.get("copy0_pairs"),
                    row.config["pairs"],
                    None,
                    "copy 0 against S2's 1 kHz reference",
                    scene,
                )
                row.check["copy0"] = c0
                row.check["ok"] = bool(row.check.get("ok", True) and c0["ok"])
            continue
        if ref10 is not None:
            row.check = check_discrete(row, times, ref10, ref10_pairs, extra_ref["name_10hz"])


# --- fresh-process probes (S2) ---------------------------------------------------------------------------


def run_probes(threads: int, quick: bool) -> dict[str, Any]:
    script = HERE / "kernel_probe.py"
    scene = str(ks.SCENES / "s2.npz")
    first_calls = []
    # one untimed run first: if polycheck's source changed since this process compiled, the numba cache is
    # rebuilt here and not inside a measured "first call after import"
    subprocess.run(
        [sys.executable, str(script), "--scene", scene, "--threads", str(threads)],
        capture_output=True,
        text=True,
        check=True,
    )
    for _ in range(1 if quick else 3):
        out = subprocess.run(
            [sys.executable, str(script), "--scene", scene, "--threads", str(threads)],
            capture_output=True,
            text=True,
            check=True,
        )
        first_calls.append(json.loads(out.stdout))
    rss = {}
    from kernel_probe import CONFIGS

    for name in list(CONFIGS)[:1] if quick else CONFIGS:
        out = subprocess.run(
            [
                sys.executable,
                str(script),
                "--scene",
                scene,
                "--threads",
                str(threads),
                "--mode",
                "rss",
                "--config",
                name,
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        rss[name] = json.loads(out.stdout)

    def med(key: str) -> float:
        return float(np.median([fc[key] for fc in first_calls]))

    return {
        "threads": threads,
        "import_ms": med("import_ms"),
        "first_call_ms": med("first_call_ms"),
        "second_call_ms": med("second_call_ms"),
        "first_call_growth_mib": med("first_call_growth_kib") / 1024.0,
        "runs": first_calls,
        "rss": rss,
    }


# --- scaling ---------------------------------------------------------------------------------------------


def run_scaling(
    s2: ks.BenchScene, s2x5: ks.BenchScene, threads: list[int], quick: bool
) -> list[dict[str, Any]]:
    """Time vs plans × actor-modes on subsets of S2 (plans evenly spaced, actors evenly spaced, all 6 modes);
    5000 plans = S2x5. Peers only where affordable (python-fcl <= 1.2M pair-steps, numpy SAT <= 12M,
    shapely <= 1.2M plan-actor-mode pairs)."""
    plan_counts = (50, 1000) if quick else (25, 100, 400, 1000, 5000)
    actor_counts = (5, 100) if quick else (5, 20, 100)
    reps = 1 if quick else 5
    points: list[dict[str, Any]] = []
    full_inp = s2x5.peer_input()
    n_steps = len(s2.times)
    for n_plans in plan_counts:
        base = s2x5 if n_plans > s2.n_plans else s2
        plan_idx = np.unique(np.linspace(0, base.n_plans - 1, n_plans).round().astype(int))
        plans = base.plans.select(plan_idx)
        for n_actors in actor_counts:
            actor_idx = np.unique(np.linspace(0, s2.pred.n_actors - 1, n_actors).round().astype(int))
            pred = s2.pred.select(actor_idx)
            am = int((pred.prob > 0).sum())
            cells: list[tuple[str, int, Callable[[], Any]]] = []
            for t in threads:
                for continuous in (True, False):
                    label = "polycheck continuous" if continuous else "polycheck discrete"
                    times = None if continuous else s2.times

                    def fn(times: Any = times, t: int = t, pred: Any = pred, plans: Any = plans) -> Any:
                        return check(pred, plans, times=times, clearance=False, pairs=True, threads=t)

                    cells.append((label, t, fn))
            inp = peers.subset(full_inp, plans=plan_idx, actors=actor_idx)  # S2x5's first 1000 plans are S2
            pair_steps = len(plan_idx) * am * n_steps
            cells.append(("CommonRoad box2d (build+query)", 1, lambda inp=inp: peers.run_commonroad(inp)))
            if len(plan_idx) * am <= 1_200_000 // (4 if quick else 1):
                cells.append(("shapely STRtree", 1, lambda inp=inp: peers.run_shapely(inp)))
            if pair_steps <= 12_000_000 // (4 if quick else 1):
                cells.append(("numpy SAT", 1, lambda inp=inp: peers.run_numpy_sat(inp)))
            if pair_steps <= 1_200_000 // (4 if quick else 1):
                cells.append(("python-fcl per pair", 1, lambda inp=inp: peers.run_fcl(inp)))
            samples: dict[tuple[str, int], list[float]] = {}
            live = []
            for m, t, fn in cells:  # untimed first run (JIT loading); drops what is not available
                try:
                    fn()
                except ImportError:  # an optional peer not installed
                    continue
                samples[(m, t)] = []
                live.append((m, t, fn))
            gc.collect()
            gc.freeze()
            for r in range(reps):
                for m, t, fn in live[r % max(1, len(live)) :] + live[: r % max(1, len(live))]:
                    gc.collect()
                    t0 = time.perf_counter()
                    fn()
                    samples[(m, t)].append(1e3 * (time.perf_counter() - t0))
            for (m, t), vals in samples.items():
                if vals:
                    points.append(
                        {
                            "method": m,
                            "threads": t,
                            "plans": len(plan_idx),
                            "actor_modes": am,
                            "product": len(plan_idx) * am,
                            "median_ms": float(np.median(vals)),
                            "min_ms": float(np.min(vals)),
                            "max_ms": float(np.max(vals)),
                            "n": len(vals),
                        }
                    )
        print(f"  [scaling] {n_plans} plans done", flush=True)
    return points


def plot_scaling(points: list[dict[str, Any]], path: Path, env: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 6))
    series: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for p in points:
        series.setdefault((p["method"], p["threads"]), []).append(p)
    styles = {
        "polycheck continuous": ("tab:blue", "o"),
        "polycheck discrete": ("tab:cyan", "s"),
        "CommonRoad box2d (build+query)": ("tab:red", "^"),
        "shapely STRtree": ("tab:green", "v"),
        "numpy SAT": ("tab:purple", "D"),
        "python-fcl per pair": ("tab:brown", "x"),
    }
    for (method, threads), pts in sorted(series.items()):
        # one line per method and thread count: the median over cells with the same product
        by_x: dict[int, list[float]] = {}
        for p in pts:
            by_x.setdefault(p["product"], []).append(p["median_ms"])
        xs = sorted(by_x)
        ys = [float(np.median(by_x[x])) for x in xs]
        color, marker = styles.get(method, ("black", "."))
        dashed = method.startswith("polycheck") and threads == 1
        ax.loglog(
            xs,
            ys,
            marker=marker,
            color=color,
            linestyle="--" if dashed else "-",
            label=f"{method}"
            + (f", {threads} thread{'s' if threads > 1 else ''}" if method.startswith("polycheck") else ""),
        )
    ax.set_xlabel("plans × actor-modes (80 instants / 8 s horizon)")
    ax.set_ylabel("median wall time per check (ms)")
    ax.set_title(
        f"polycheck kernel scaling on S2 subsets — {env.get('cpu', '?')}, {env.get('cores', '?')} cores"
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- machine calibration ------------------------------------------------------------------------------


def parallel_overhead(threads: list[int], calls: int = 30) -> dict[str, float]:
    """Median wall time (ms) of a trivial numba ``prange`` kernel (1000 additions) per thread count, calls
    interleaved: the cost of one parallel region (fork/join of the threading layer) on this machine now."""
    import numba
    from numba import njit, prange

    @njit(parallel=True, cache=False)
    def tiny(x: np.ndarray) -> float:  # pragma: no cover - compiled
        acc = 0.0
        for i in prange(x.shape[0]):
            acc += x[i]
        return acc

    x = np.ones(1000)
    previous = numba.get_num_threads()
    samples: dict[int, list[float]] = {t: [] for t in threads}
    try:
        for t in threads:
            numba.set_num_threads(t)
            tiny(x)
        for _ in range(calls):
            for t in threads:
                numba.set_num_threads(t)
                t0 = time.perf_counter()
                tiny(x)
                samples[t].append(1e3 * (time.perf_counter() - t0))
    finally:
        numba.set_num_threads(previous)
    return {f"{t} thr": round(float(np.median(v)), 4) for t, v in samples.items()}


# --- environment -----------------------------------------------------------------------------------------


def environment() -> dict[str, Any]:
    import numba

    def version(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"

    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    repo = HERE.parent
    kernel_hash = hashlib.sha256()
    for p in sorted((repo / "polycheck").rglob("*.py")):
        kernel_hash.update(p.read_bytes())

    def git(*args: str) -> str:
        try:
            return subprocess.run(
                ["git", *args], cwd=repo, capture_output=True, text=True, check=True
            ).stdout.rstrip()
        except (OSError, subprocess.CalledProcessError):
            return "?"

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "affinity": len(os.sched_getaffinity(0)),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "numba": numba.__version__,
        "llvmlite": version("llvmlite"),
        "numpy": np.__version__,
        "python-fcl": version("python-fcl"),
        "shapely": version("shapely"),
        "commonroad-drivability-checker": version("commonroad-drivability-checker"),
        "commonroad-io": version("commonroad-io"),
        "matplotlib": version("matplotlib"),
        "polycheck": version("polycheck"),
        "git_head": git("rev-parse", "--short", "HEAD"),
        "polycheck_modified_files": [ln[3:] for ln in git("status", "--porcelain", "polycheck").splitlines()],
        "polycheck_source_sha256": kernel_hash.hexdigest()[:16],
        "numba_num_threads": int(numba.config.NUMBA_NUM_THREADS),
        "numba_default_threads": numba.get_num_threads(),
        "loadavg_start": list(os.getloadavg()),
        "env": {
            k: os.environ.get(k)
            for k in (
                "OMP_WAIT_POLICY",
                "NUMBA_THREADING_LAYER",
                "OMP_NUM_THREADS",
                "NUMBA_NUM_THREADS",
                "NUMBA_CACHE_DIR",
            )
        },
    }


# --- targets ---------------------------------------------------------------------------------------------


def evaluate_targets(rows: dict[str, Row], targets: list[dict[str, Any]]) -> None:
    """Fill ``measured`` / ``met``: kind "max_ms" (the row's median <= value), "speedup" (the peer row
    ``compare`` is slower than the polycheck row by >= value), "max_ratio" (row / ``compare`` <= value). A
    polycheck row that is not available is replaced by its ``fallback`` (noted)."""
    for t in targets:
        if "measured" in t:
            continue
        row = rows.get(t["row"])
        fallback = rows.get(t.get("fallback", ""))
        if (row is None or row.median() is None) and fallback is not None and fallback.median() is not None:
            why = row.error if row is not None and row.error else "not run"
            t["note"] = f"{t['row'].split('/', 1)[1]}: {why}; compared with {fallback.key} instead"
            t["row"], row = fallback.key, fallback
        m = None if row is None else row.median()
        if m is None:
            t["measured"], t["met"] = None, None
            t.setdefault("note", row.error if row is not None and row.error else "not run")
            continue
        if t["kind"] == "max_ms":
            t["measured"], t["met"] = m, m <= t["value"]
            continue
        other = rows.get(t["compare"])
        om = None if other is None else other.median()
        if om is None:
            t["measured"], t["met"] = None, None
            t.setdefault(
                "note", other.error if other is not None and other.error else "comparison row not run"
            )
        elif t["kind"] == "speedup":
            t["measured"] = om / m
            t["met"] = t["measured"] >= t["value"]
        else:
            t["measured"] = m / om
            t["met"] = t["measured"] <= t["value"]


def _continuous_twin(key: str) -> str:
    """The continuous S1c row with the same flags as a discrete S1 row (fallback while discrete is
    missing)."""
    return key.replace("S1/", "S1c/", 1).replace("/discrete/", "/continuous/")


def build_targets(parts: set[str], threads: list[int]) -> list[dict[str, Any]]:
    top = 2 if 2 in threads else max(threads)
    out: list[dict[str, Any]] = []
    if "S1" in parts:
        for t in threads:
            for pairs, clearance, peer, value, what in (
                (False, False, "S1/CommonRoad box2d", 20.0, "same outputs: first step per plan"),
                (
                    True,
                    True,
                    "S1/CommonRoad box2d",
                    20.0,
                    "polycheck's default outputs: pair matrix + clearance",
                ),
                (True, False, "S1/python-fcl per pair", 500.0, "same outputs: pair matrix"),
            ):
                row = pc_key("S1", "discrete", pairs, clearance, t)
                name = peer.split("/", 1)[1]
                out.append(
                    {
                        "scene": "S1",
                        "kind": "speedup",
                        "value": value,
                        "row": row,
                        "compare": peer,
                        "fallback": _continuous_twin(row),
                        "label": f"≥ {value:g}× faster than {name} (build+query), {t} thr, {what} "
                        f"(polycheck discrete pairs={pairs}, clearance={clearance})",
                        "short": f"≥ {value:g}× ({t} thr, pairs={pairs}, clearance={clearance})",
                    }
                )
    if "S1c" in parts:
        for t in threads:
            for pairs in (True, False):
                out.append(
                    {
                        "scene": "S1c",
                        "kind": "max_ratio",
                        "value": 1.5,
                        "row": pc_key("S1c", "continuous", pairs, False, t),
                        "compare": pc_key("S1", "discrete", pairs, False, t),
                        "label": f"continuous ≤ 1.5× polycheck's discrete ({t} thr, pairs={pairs}, "
                        "clearance=False)",
                        "short": "≤ 1.5× discrete",
                    }
                )
    if "S2" in parts:
        for pairs, value in ((True, 5.0), (False, 3.0)):
            out.append(
                {
                    "scene": "S2",
                    "kind": "max_ms",
                    "value": value,
                    "row": pc_key("S2", "continuous", pairs, False, top),
                    "label": f"continuous, pairs={pairs}, clearance=False, {top} thr ≤ {value:g} ms",
                    "short": f"≤ {value:g} ms",
                }
            )
        out.append(
            {
                "scene": "S2",
                "kind": "max_ratio",
                "value": 3.0,
                "row": pc_key("S2", "continuous", True, False, top, probability=True),
                "compare": pc_key("S2", "continuous", True, False, top),
                "label": f"probability=True ≤ 3× the continuous check ({top} thr)",
                "short": "≤ 3× continuous",
            }
        )
    if "S2x5" in parts:
        for pairs, value in ((True, 20.0), (False, 10.0)):
            out.append(
                {
                    "scene": "S2x5",
                    "kind": "max_ms",
                    "value": value,
                    "row": pc_key("S2x5", "continuous", pairs, False, top),
                    "label": f"continuous, pairs={pairs}, clearance=False, {top} thr ≤ {value:g} ms",
                    "short": f"≤ {value:g} ms",
                }
            )
    return out


# --- output ----------------------------------------------------------------------------------------------


def fmt_ms(stat: dict[str, float] | None) -> str:
    if stat is None:
        return "—"
    m = stat["median"]
    digits = 2 if m < 10 else (1 if m < 100 else 0)
    return f"{m:.{digits}f} ({stat['p25']:.{digits}f}–{stat['p75']:.{digits}f}, n={stat['n']})"


def ratio_text(row: Row, rows: dict[str, Row]) -> str:
    m = row.median()
    if m is None or not row.compare:
        return ""
    parts = []
    for t, key in sorted(row.compare.items(), reverse=True):
        other = rows.get(key)
        om = None if other is None else other.median()
        if om is None:
            alt = key.replace("/discrete/", "/continuous/").replace("S1/", "S1c/")
            other = rows.get(alt)
            om = None if other is None else other.median()
            if om is None:
                continue
            parts.append(f"{m / om:.3g}× vs {t} thr (continuous)")
            continue
        parts.append(f"{m / om:.3g}× vs {t} thr")
    return "; ".join(parts)


def fmt_value(target: dict[str, Any]) -> str:
    """A target's measured value with its unit."""
    v = target.get("measured")
    if v is None:
        return "—"
    kind = target["kind"]
    if kind == "max_ms":
        return f"{v:.1f} ms" if v < 100 else f"{v:.0f} ms"
    if kind == "max_mb":
        return f"{v:.1f} MB"
    return f"{v:.3g}×"


def row_targets(row: Row, targets: list[dict[str, Any]]) -> tuple[str, str]:
    """Targets shown on a table row: speed-ups on the peer's row, the others on polycheck's."""
    mine = [
        t
        for t in targets
        if (t["kind"] == "speedup" and t.get("compare") == row.key)
        or (t["kind"] in ("max_ms", "max_ratio") and t["row"] == row.key)
    ]
    labels, mets = [], []
    for t in mine:
        labels.append(t["short"])
        mets.append("n/a" if t.get("met") is None else f"{'yes' if t['met'] else 'NO'} ({fmt_value(t)})")
    return "; ".join(labels), "; ".join(mets)


def write_markdown(
    path: Path,
    result: dict[str, Any],
    sections: list[Section],
    rows: dict[str, Row],
    targets: list[dict[str, Any]],
    command: str,
) -> None:
    env = result["environment"]
    lines = [
        "# Kernel benchmark (issue 3)",
        "",
        f"`{command}` — {result['finished']}. Machine: {env['cpu']}, {env['cores']} cores "
        f"(affinity {env['affinity']}), Python {env['python']}; numba {env['numba']} (threading layer "
        f"{env.get('numba_threading_layer', '?')}, NUMBA_NUM_THREADS={env['numba_num_threads']}), llvmlite "
        f"{env['llvmlite']}, numpy {env['numpy']}, python-fcl {env['python-fcl']}, shapely {env['shapely']}, "
        f"commonroad-drivability-checker {env['commonroad-drivability-checker']} (commonroad-io "
        f"{env['commonroad-io']}); polycheck at {env['git_head']} with modified files "
        f"{', '.join(env['polycheck_modified_files']) or 'none'} "
        f"(source sha256 {env['polycheck_source_sha256']}). "
        f"Load average at start {env['loadavg_start']}, at end {env.get('loadavg_end')}: "
        "the 2 cores are shared, "
        "rows are interleaved; times are medians with the p25–p75 spread. One parallel region of a trivial "
        f"numba kernel took {env.get('parallel_region_ms_start')} ms at the start and "
        f"{env.get('parallel_region_ms_end')} ms at the end (threading-layer fork/join cost on this machine "
        f"now); environment {env.get('env')}.",
        "",
        "Peers are single-threaded; they start from numpy box poses (the 'numpy poses' row, not charged to "
        "them). polycheck's time is the whole `check` call, poses evaluated from the coefficients inside. "
        "'ratio' = this row's median / the named polycheck row's median (for a peer: how many times faster "
        "polycheck is; for a continuous row: continuous / discrete).",
        "",
        "| scene | method | outputs computed | threads | median ms (p25–p75, n) | ratio to polycheck "
        "| target | met? |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for sec in sections:
        for row in sec.rows:
            if row.error:
                lines.append(
                    f"| {row.scene} | {row.method} | {row.outputs} | {row.threads} | not available: "
                    f"{row.error} | | {row_targets(row, targets)[0]} | n/a |"
                )
                continue
            tgt, met = row_targets(row, targets)
            lines.append(
                f"| {row.scene} | {row.method} | {row.outputs} | {row.threads} | {fmt_ms(row.stat())} | "
                f"{ratio_text(row, rows)} | {tgt} | {met} |"
            )
            if row.kind == "peer" and row.stat("build") is not None:
                lines.append(
                    f"| {row.scene} | {row.method} — build (objects from numpy poses) | | 1 | "
                    f"{fmt_ms(row.stat('build'))} | | | |"
                )
                lines.append(
                    f"| {row.scene} | {row.method} — query | | 1 | {fmt_ms(row.stat('query'))} | | | |"
                )
    lines += ["", "## How the peers are set up", ""] + [f"- {line}" for line in PEER_SETUP]
    lines += ["", "## Targets", "", "| scene | target | measured | met? | note |", "|---|---|---|---|---|"]
    for t in targets:
        lines.append(
            f"| {t['scene']} | {t['label']} | {fmt_value(t)} | "
            f"{'n/a' if t.get('met') is None else ('yes' if t['met'] else 'NO')} | {t.get('note', '')} |"
        )
    lines += [
        "",
        "## Verdicts",
        "",
        "| scene | method | threads | against | plans (ref) | pairs (ref) | ok | mismatches / notes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for sec in sections:
        for row in sec.rows:
            c = row.check
            if not c:
                continue
            notes = []
            for k in (
                "mismatch_plans",
                "missed_plans",
                "extra_plans",
                "earlier_than_reference_plans",
                "unconfirmed_plans",
                "too_late_plans",
                "later_than_discrete_plans",
                "ambiguous_plans",
            ):
                if c.get(k):
                    notes.append(f"{k}: {c[k]}")
            if "between_samples_plans" in c:
                notes.append(
                    f"between 10 Hz samples: {c['between_samples_plans']} → found "
                    f"{c['between_samples_found']}"
                )
            for p, look in c.get("brute_force_looks", {}).items():
                if look["contact"]:
                    notes.append(
                        f"plan {p}: overlap with actor {look['actor']} confirmed at {look['first_s']:.6f} s "
                        f"(first_time {look['first_time']:.6f} s) — a contact the 1 kHz sampling missed"
                    )
                else:
                    notes.append(
                        f"plan {p}: near miss with actor {look['actor']} at {look['first_time']:.6f} s, "
                        f"true distance {look['min_distance_m']:.2e} m"
                    )
            if "max_abs_dt_s" in c:
                notes.append(f"max |first_time − t_1kHz| (other plans) = {c['max_abs_dt_s'] * 1e3:.3f} ms")
            if "copy0" in c:
                notes.append(
                    f"copy 0 vs S2 1 kHz: ok={c['copy0']['ok']}, plans {c['copy0']['plans']}"
                    f"/{c['copy0']['reference_plans']}"
                )
            if "superset_of_discrete" in c and not c["superset_of_discrete"]["ok"]:
                notes.append(f"NOT a superset of the discrete verdicts: {c['superset_of_discrete']}")
            pairs = f"{c.get('pairs', '—')} ({c.get('reference_pairs', '—')})"
            ok = "context" if c.get("ok") is None else ("yes" if c["ok"] else "**NO**")
            lines.append(
                f"| {row.scene} | {row.method} | {row.threads} | {c['against']} | {c['plans']} "
                f"({c.get('reference_plans', '—')}) | {pairs} | {ok} | {'; '.join(notes)} |"
            )
    probes = result.get("probes")
    if probes:
        lines += [
            "",
            "## S2 in fresh processes",
            "",
            f"- import (`polycheck.checking`, `.predictions`, `.plans`, numba included): "
            f"{probes['import_ms']:.0f} ms (median of {len(probes['runs'])})",
            f"- first `check` after import (cached JIT; continuous, pairs=True, clearance=False, "
            f"{probes['threads']} threads): {probes['first_call_ms']:.0f} ms; second call "
            f"{probes['second_call_ms']:.1f} ms; RSS growth over the first call (JIT code included) "
            f"{probes['first_call_growth_mib']:.1f} MiB",
            "- the first call's `timing_ms` (medians): "
            + ", ".join(
                f"{k} {np.median([r['first_call_timing_ms'].get(k, 0.0) for r in probes['runs']]):.0f} ms"
                for k in probes["runs"][0]["first_call_timing_ms"]
            )
            + (
                " — over 5 s: the numba cache was stale (recompiled), not a cached-JIT figure"
                if probes["first_call_ms"] > 5000
                else ""
            ),
        ]
        for name, r in probes["rss"].items():
            if "error" in r:
                lines.append(f"- peak RSS growth, {name}: not available ({r['error']})")
            else:
                lines.append(
                    f"- peak RSS growth of one S2 call, {name} (JIT code loaded beforehand): "
                    f"{r['growth_kib'] / 1024:.1f} MiB (call {r['call_ms']:.0f} ms)"
                )
    prob_row = rows.get(pc_key("S2", "continuous", True, False, max(result["threads"]), probability=True))
    if prob_row is not None and prob_row.verdict is not None and not prob_row.error:
        lines.append(f"- probability=True: {prob_row.verdict.integrals} integrals")
    lines += [
        "",
        "## Where polycheck's time goes (median `timing_ms` per phase)",
        "",
        "'other' = `timing_ms.total` minus the named phases (plan grouping, allocations, result assembly).",
        "",
        "| scene | row | threads | wall | prepare | bounds | kernel | clearance | probability | other |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sec in sections:
        for row in sec.rows:
            if row.kind != "polycheck" or row.error or not row.samples:
                continue
            cells = [
                fmt_short(row.median(p))
                for p in (
                    "total",
                    "timing_ms.prepare",
                    "timing_ms.bounds",
                    "timing_ms.kernel",
                    "timing_ms.clearance",
                    "timing_ms.probability",
                )
            ]
            named = ("prepare", "bounds", "kernel", "clearance", "probability")
            other = [
                sample["timing_ms.total"] - sum(sample.get(f"timing_ms.{k}", 0.0) for k in named)
                for sample in row.samples
                if "timing_ms.total" in sample
            ]
            cells.append(fmt_short(float(np.median(other))) if other else "—")
            lines.append(f"| {row.scene} | {row.method} | {row.threads} | " + " | ".join(cells) + " |")
    for sec in sections:
        if sec.info:
            lines += [
                "",
                f"## Scene {sec.name}",
                "",
                "```",
                json.dumps(sec.info, indent=1, default=str),
                "```",
            ]
    if result.get("scaling"):
        lines += [
            "",
            "## Scaling (`scaling.png`)",
            "",
            "| method | threads | plans | actor-modes | median ms | n |",
            "|---|---|---|---|---|---|",
        ]
        for p in result["scaling"]:
            lines.append(
                f"| {p['method']} | {p['threads']} | {p['plans']} | {p['actor_modes']} | "
                f"{p['median_ms']:.3g} | {p['n']} |"
            )
    path.write_text("\n".join(lines) + "\n")


def fmt_short(v: float | None) -> str:
    if v is None:
        return "—"
    return f"{v:.0f}" if abs(v) >= 1000 else f"{v:.3g}"


def print_table(sections: list[Section], rows: dict[str, Row]) -> None:
    print()
    print(f"{'scene':6} {'method':58} {'thr':>3} {'median ms':>10} {'p25':>9} {'p75':>9} {'n':>3}  ratio")
    for sec in sections:
        for row in sec.rows:
            s = row.stat()
            if s is None:
                print(f"{row.scene:6} {row.method[:58]:58} {row.threads:>3} {'n/a':>10}  {row.error or ''}")
                continue
            print(
                f"{row.scene:6} {row.method[:58]:58} {row.threads:>3} {s['median']:10.3f} {s['p25']:9.3f} "
                f"{s['p75']:9.3f} {s['n']:3d}  {ratio_text(row, rows)}"
            )
            if row.kind == "peer" and row.stat("build") is not None:
                for ph in ("build", "query"):
                    p = row.stat(ph)
                    assert p is not None
                    print(
                        f"{'':6} {'  — ' + ph:58} {1:>3} {p['median']:10.3f} {p['p25']:9.3f} {p['p75']:9.3f}"
                    )


def row_json(row: Row) -> dict[str, Any]:
    phases = sorted({k for s in row.samples for k in s})
    extra: dict[str, Any] = {}
    if row.kind == "polycheck" and row.verdict is not None and not row.error:
        v = row.verdict
        extra = {
            "plans_colliding": int(v.collides.sum()),
            "pairs_colliding": int(np.isfinite(v.pair_first_time).sum()),
            "degenerate_heading_intervals": int(v.degenerate_heading_intervals),
            "integrals": int(v.integrals),
            "plans_with_probability": int((np.nan_to_num(v.probability) > 0).sum()),
            "probability_max": float(np.nanmax(v.probability)) if np.isfinite(v.probability).any() else None,
        }
    return {
        "key": row.key,
        "scene": row.scene,
        "method": row.method,
        "outputs": row.outputs,
        "threads": row.threads,
        "kind": row.kind,
        "mode": row.mode,
        "config": row.config,
        "error": row.error,
        "stats": {p: row.stat(p) for p in phases},
        "samples_ms": [s.get("total") for s in row.samples],
        "check": row.check,
        "compare": row.compare,
        **extra,
    }


# --- main ------------------------------------------------------------------------------------------------


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="fewer repeats and rows; under a minute")
    parser.add_argument("--only", default=",".join(ALL_PARTS), help=f"comma-separated subset of {ALL_PARTS}")
    parser.add_argument("--threads", default="1,2", help="polycheck thread counts, e.g. 1,2")
    parser.add_argument(
        "--out",
        default="out/benchmarks",
        help="results folder (default out/benchmarks; benchmarks/results refreshes the committed figures)",
    )
    parser.add_argument("--tag", default="", help="suffix of the output names (kernel<tag>.json, ...)")
    args = parser.parse_args()
    from polycheck.runtime import quiet_idle_threads

    quiet_idle_threads()  # what the CLI and the service do: the published figures are taken so
    parts = {p.strip() for p in args.only.split(",") if p.strip()}
    unknown = parts - set(ALL_PARTS)
    if unknown:
        parser.error(f"--only: unknown {sorted(unknown)}; choose from {ALL_PARTS}")
    import numba

    asked = sorted({int(t) for t in args.threads.split(",") if t.strip()})
    threads = [t for t in asked if 1 <= t <= numba.config.NUMBA_NUM_THREADS]
    if not threads:
        parser.error(
            f"--threads {args.threads}: this process can use 1..{numba.config.NUMBA_NUM_THREADS} threads"
        )
    if threads != asked:
        print(
            f"--threads: {sorted(set(asked) - set(threads))} skipped "
            f"(this process has {numba.config.NUMBA_NUM_THREADS} cores)"
        )
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/bench_kernel.py " + " ".join(sys.argv[1:])
    started = time.perf_counter()
    env = environment()
    env["parallel_region_ms_start"] = parallel_overhead(threads)
    print(
        f"polycheck kernel benchmark — {env['cpu']}, {env['cores']} cores, numba {env['numba']}, "
        f"threads {threads}",
        flush=True,
    )
    import commonroad_dc.pycrcc  # noqa: F401  # imports up front, not inside a timed row
    import fcl  # noqa: F401
    import shapely  # noqa: F401

    sections: list[Section] = []
    all_rows: dict[str, Row] = {}
    extra: dict[str, Any] = {}
    s2 = s2x5 = None

    if parts & {"S1", "S1c"}:
        s1 = ks.scene_s1()
        sec = section_s1(s1, parts, threads, args.quick)
        run_rows(sec.rows, "S1")
        verify(
            sec,
            s1,
            {
                "steps_10hz": ref_steps_of(s1.ref_first_10hz, s1.times),
                "pairs_10hz": s1.ref_pairs_10hz,
                "name_10hz": "s1_reference.json first_time_10hz",
                "first_1khz": s1.ref_first_1khz,
                "pairs_1khz": s1.ref_pairs_1khz,
                "name_1khz": "s1_reference.json first_time_1khz",
            },
        )
        sections.append(sec)
    if parts & {"S2", "S2x5", "scaling"}:
        s2 = ks.scene_s2()
    if "S2" in parts:
        assert s2 is not None
        sec = section_s2(s2, threads, args.quick)
        run_rows(sec.rows, "S2")
        verify(
            sec,
            s2,
            {
                "steps_10hz": ref_steps_of(s2.ref_first_10hz, s2.times),
                "pairs_10hz": s2.ref_pairs_10hz,
                "name_10hz": "s2_reference.json first_time_10hz",
                "first_1khz": s2.ref_first_1khz,
                "pairs_1khz": s2.ref_pairs_1khz,
                "name_1khz": "s2_reference.json first_time_1khz",
            },
        )
        sections.append(sec)
        print("  [S2] fresh-process probes (import, first call, RSS)", flush=True)
        extra["probes"] = run_probes(2 if 2 in threads else max(threads), args.quick)
    if parts & {"S2x5", "scaling"}:
        assert s2 is not None
        s2x5 = ks.scene_s2x5(s2)
    if "S2x5" in parts:
        assert s2 is not None and s2x5 is not None
        sec = section_s2x5(s2x5, threads, args.quick)
        run_rows(sec.rows, "S2x5")
        cr = next(r for r in sec.rows if r.method == "CommonRoad box2d")
        ref = {"copy0": (s2.n_plans, s2.ref_first_1khz), "copy0_pairs": s2.ref_pairs_1khz}
        if cr.verdict is not None:
            ref.update(
                {
                    "steps_10hz": cr.verdict.first_step,
                    "pairs_10hz": None,
                    "name_10hz": "CommonRoad box2d (first step per plan)",
                }
            )
        verify(sec, s2x5, ref)
        cr.check = {}
        sections.append(sec)
    if "S3" in parts:
        s3 = ks.scene_s3()
        sec = section_s3(s3, threads, args.quick)
        inp = s3.peer_input()
        ref_sat, _ = peers.run_numpy_sat(inp)
        ref = {
            "steps_10hz": ref_sat.first_step,
            "pairs_10hz": int((ref_sat.pair_first_step >= 0).sum()),
            "name_10hz": "brute-force numpy SAT at the 80 instants",
        }
        if not args.quick:
            print("  [S3] 1 kHz brute-force reference", flush=True)
            ref.update(
                {
                    "first_1khz": ks.dense_reference(s3),
                    "pairs_1khz": None,
                    "name_1khz": "brute-force SAT at 1 kHz (this script)",
                }
            )
        run_rows(sec.rows, "S3")
        verify(sec, s3, ref)
        sec.info = dict(
            s3.info,
            discrete_reference_plans=int((ref_sat.first_step >= 0).sum()),
            discrete_reference_pairs=ref["pairs_10hz"],
        )
        sections.append(sec)
    scaling: list[dict[str, Any]] = []
    if "scaling" in parts:
        assert s2 is not None and s2x5 is not None
        print("  [scaling] S2 subsets", flush=True)
        scaling = run_scaling(s2, s2x5, threads, args.quick)

    import numba

    try:
        env["numba_threading_layer"] = numba.threading_layer()
    except ValueError:
        env["numba_threading_layer"] = "not initialised"
    env["loadavg_end"] = list(os.getloadavg())
    env["parallel_region_ms_end"] = parallel_overhead(threads)
    for sec in sections:
        for row in sec.rows:
            all_rows[row.key] = row
    targets = build_targets(parts, threads)
    evaluate_targets(all_rows, targets)
    # non-timing targets
    probes = extra.get("probes")
    if probes:
        targets.append(
            {
                "scene": "S2",
                "label": "first call after import (cached JIT) < 1 s",
                "kind": "max_ms",
                "value": 1000.0,
                "row": "",
                "measured": probes["first_call_ms"],
                "met": probes["first_call_ms"] < 1000.0,
            }
        )
        r = probes["rss"].get("pairs=True, clearance=False", {})
        if "growth_kib" in r:
            targets.append(
                {
                    "scene": "S2",
                    "label": "peak RSS growth ≤ 100 MB (one call, pairs=True, clearance=False;"
                    " JIT code loaded beforehand)",
                    "kind": "max_mb",
                    "value": 100.0,
                    "row": "",
                    "measured": r["growth_kib"] / 1024.0,
                    "met": r["growth_kib"] / 1024.0 <= 100.0,
                }
            )
        targets.append(
            {
                "scene": "S2",
                "label": "RSS growth over the first call incl. loading the JIT code ≤ 100 MB",
                "kind": "max_mb",
                "value": 100.0,
                "row": "",
                "measured": probes["first_call_growth_mib"],
                "met": probes["first_call_growth_mib"] <= 100.0,
            }
        )
    verdict_failures = []
    for sec in sections:
        for row in sec.rows:
            if row.check and row.check.get("ok") is False:
                verdict_failures.append(row.key)
    verdict_labels = {
        "S1": "identical verdicts of every discrete row vs s1_reference.json (10 Hz: 152 plans / 291 pairs)",
        "S1c": "continuous rows vs s1_reference.json 1 kHz (156 plans / 311 pairs) incl. the 4 plans that "
        "collide only between the 10 Hz samples",
        "S2": "continuous rows vs s2_reference.json 1 kHz (488 plans / 1,100 pairs; 9 between the samples), "
        "discrete rows and peers vs 10 Hz (479 / 1,082)",
        "S2x5": "copy 0 vs S2's 1 kHz reference; discrete polycheck vs CommonRoad; continuous ⊇ discrete",
        "S3": "discrete rows and peers vs a brute-force SAT at the instants; continuous vs 1 kHz brute force",
    }
    for key, label in verdict_labels.items():
        checked = [
            r for r in all_rows.values() if r.scene == key and r.check and r.check.get("ok") is not None
        ]
        if checked:
            bad = [r.key for r in checked if not r.check.get("ok")]
            targets.append(
                {
                    "scene": key,
                    "label": label,
                    "kind": "verdict",
                    "value": 0,
                    "row": "",
                    "measured": None,
                    "met": not bad,
                    "note": f"{len(checked)} rows checked" + (f"; mismatches in {bad}" if bad else ""),
                }
            )
    result: dict[str, Any] = {
        "command": command,
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
        "quick": args.quick,
        "threads": threads,
        "parts": sorted(parts),
        "environment": env,
        "wall_s": time.perf_counter() - started,
        "sections": {
            sec.name: {"info": sec.info, "rows": [row_json(r) for r in sec.rows]} for sec in sections
        },
        "targets": targets,
        "verdict_failures": verdict_failures,
        "scaling": scaling,
        **extra,
    }
    json_path, md_path, png_path = (
        out_dir / f"{stem}{args.tag}{ext}"
        for stem, ext in (("kernel", ".json"), ("kernel", ".md"), ("scaling", ".png"))
    )
    json_path.write_text(json.dumps(result, indent=1, default=str))
    write_markdown(md_path, result, sections, all_rows, targets, command)
    if scaling:
        plot_scaling(scaling, png_path, env)
    print_table(sections, all_rows)
    print(
        "\nTargets"
        + (" (a --quick run: fewer repeats, not the published figures)" if args.quick else "")
        + ":"
    )
    for t in targets:
        print(
            f"  [{t['scene']}] {t['label']}: {fmt_value(t)} → "
            f"{'n/a' if t.get('met') is None else ('met' if t['met'] else 'NOT met')} {t.get('note', '')}"
        )
    print(
        f"\nwrote {json_path}, {md_path}"
        + (f", {png_path}" if scaling else "")
        + f" in {time.perf_counter() - started:.0f} s"
    )
    if verdict_failures:
        print(f"VERDICT MISMATCH in {len(verdict_failures)} rows: {verdict_failures}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
