"""The rows of ``bench_kernel.py``: what each times (polycheck from fresh arrays or a cached re-check, the
peers from numpy poses), the interleaved timing rounds, and the rows of each scene section.

Adding a row: a builder call in its ``section_*`` (and, for a target, an entry in
``kernel_report.build_targets``).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import kernel_scenes as ks
import numpy as np
import peers

from polycheck.checking import check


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


def section_tiled(scene: ks.BenchScene, threads: list[int], quick: bool) -> Section:
    """S2x5 / S2x10 (``scene.name``): continuous and discrete polycheck, the numpy poses, CommonRoad."""
    name = scene.name
    fast = 3 if quick else 15
    top = max(threads)
    rows: list[Row] = []
    for t in threads:
        for pairs in (True, False):
            rows.append(polycheck_row(scene, name, True, pairs, False, t, fast))
    if not quick and name == "S2x5":
        rows.append(polycheck_row(scene, name, True, True, True, top, 5))
    for pairs in (True, False):
        rows.append(polycheck_row(scene, name, False, pairs, False, top, fast))
    inp = scene.peer_input()
    rows.append(poses_row(name, scene, 2 if quick else 5))
    rows.append(
        peer_row(name, "CommonRoad box2d", lambda: peers.run_commonroad(inp), 2 if quick else 7, False, [top])
    )
    return Section(name, rows, info=scene.info)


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
