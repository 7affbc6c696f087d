"""The scenes of ``bench_kernel.py``: S1 and S2 from ``data/scenes``, S2×5 (tiled S2 fan) and S3 (NGSIM).

Each builder returns a :class:`BenchScene`: polycheck's inputs (``Predictions``, ``EgoPlans``), the
discrete instants, the numpy arrays from which :func:`peers.peer_input` evaluates the peers' poses, and the
reference verdicts where there are some.
"""

from __future__ import annotations

import collections
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import peers

from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "data" / "scenes"  # copies of ../shared/scenes, so the benchmark runs on a fresh clone
NGSIM = REPO / "data" / "sample" / "ngsim_tracks.csv.gz"

#: Discrete instants of S1/S2/S3: t = 0.1, 0.2, ... 8.0 s (k / 10 is the double nearest to k·0.1).
TIMES_10HZ = np.arange(1, 81) / 10.0

#: S2×5: copy k of the S2 fan is shifted rigidly by (dx, dy) metres (copy 0 is S2 itself).
#: Shifts (m) of the tiled copies of S2's fan: S2x5 takes the first 5, S2x10 all 10.
TILE_SHIFTS = (
    (0.0, 0.0),
    (0.5, 0.15),
    (-0.5, -0.15),
    (1.0, -0.3),
    (-1.0, 0.3),
    (0.25, -0.45),
    (-0.25, 0.45),
    (1.5, 0.1),
    (-1.5, -0.1),
    (0.75, 0.6),
)


@dataclass
class BenchScene:
    """One benchmark scene.

    Attributes:
        name: "S1", "S2", "S2x5", "S3".
        pred, plans: polycheck's inputs.
        times: (n,) discrete instants (s).
        arrays: keyword arguments of :func:`peers.peer_input` (poses of plans and actors as numpy arrays).
        ref_first_10hz, ref_first_1khz: (P,) first collision time per plan (NaN = none), or None.
        ref_pairs_10hz, ref_pairs_1khz: number of colliding (plan, actor) pairs, or None.
        info: how the scene was made (goes into the JSON).
        build: makes ``(pred, plans)`` afresh from the scene's numpy arrays, as a planner does every
            cycle (the timed rows call it; ``pred`` / ``plans`` above are the cached objects).
    """

    name: str
    pred: Predictions
    plans: EgoPlans
    times: np.ndarray
    arrays: dict[str, Any]
    ref_first_10hz: np.ndarray | None = None
    ref_first_1khz: np.ndarray | None = None
    ref_pairs_10hz: int | None = None
    ref_pairs_1khz: int | None = None
    info: dict[str, Any] = field(default_factory=dict)
    build: Callable[[], tuple[Predictions, EgoPlans]] | None = None

    @property
    def n_plans(self) -> int:
        return self.plans.n_plans

    @property
    def actor_modes(self) -> int:
        return int((self.pred.prob > 0).sum())

    def peer_input(self) -> peers.PeerInput:
        return peers.peer_input(self.times, **self.arrays)


def _times(values: list[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values])


def _npz_scene(name: str, file: str, reference: str) -> BenchScene:
    data = np.load(SCENES / file)
    ref = json.loads((SCENES / reference).read_text())
    kwargs: dict[str, Any] = {}
    if "log_scale" in data.files:
        kwargs = {"log_scale": data["log_scale"], "scale_frame": data["scale_frame"]}
    horizon = float(data["horizon"])
    mean, prob, extent = data["mean"], data["prob"], data["extent"]
    ego = (data["ego_times"], data["ego_poses"], data["ego_extent"], float(data["ref_offset"]))

    def build() -> tuple[Predictions, EgoPlans]:
        return Predictions(mean, prob, extent, horizon, **kwargs), EgoPlans.from_waypoints(*ego)

    pred, plans = build()
    arrays = {
        "ego_times": data["ego_times"],
        "ego_poses": data["ego_poses"],
        "ego_extent": data["ego_extent"],
        "ref_offset": float(data["ref_offset"]),
        "extent": data["extent"],
        "prob": data["prob"],
        "mean": data["mean"],
        "horizon": horizon,
    }
    return BenchScene(
        name,
        pred,
        plans,
        TIMES_10HZ,
        arrays,
        ref_first_10hz=_times(ref["first_time_10hz"]),
        ref_first_1khz=_times(ref["first_time_1khz"]),
        ref_pairs_10hz=ref.get("pairs_10hz"),
        ref_pairs_1khz=ref.get("pairs_1khz"),
        info={"source": str(SCENES / file), "reference": str(SCENES / reference)},
        build=build,
    )


def scene_s1() -> BenchScene:
    """S1: 200 plans × 50 actors × 1 mode. Pair counts (291 at 10 Hz, 311 at 1 kHz): the scenes' README."""
    scene = _npz_scene("S1", "s1.npz", "s1_reference.json")
    scene.ref_pairs_10hz = scene.ref_pairs_10hz or 291
    scene.ref_pairs_1khz = scene.ref_pairs_1khz or 311
    return scene


def scene_s2() -> BenchScene:
    """S2: 1000 plans × 100 actors × 6 modes with log-scales and scale frames."""
    return _npz_scene("S2", "s2.npz", "s2_reference.json")


def scene_s2_tiled(s2: BenchScene, copies: int) -> BenchScene:
    """S2x5 / S2x10: the S2 actors against ``copies`` × 1000 plans, the S2 fan tiled, copy k rigidly
    shifted by ``TILE_SHIFTS[k]`` (m). Reference: copy 0 is S2 (its verdicts must equal S2's)."""
    shifts = TILE_SHIFTS[:copies]
    poses = s2.arrays["ego_poses"]
    tiles = []
    for dx, dy in shifts:
        tile = poses.copy()
        tile[..., 0] += dx
        tile[..., 1] += dy
        tiles.append(tile)
    tiled = np.concatenate(tiles)
    arrays = dict(s2.arrays, ego_poses=tiled)
    ego = (arrays["ego_times"], tiled, arrays["ego_extent"], arrays["ref_offset"])
    plans = EgoPlans.from_waypoints(*ego)
    n = poses.shape[0]
    assert s2.build is not None

    def build() -> tuple[Predictions, EgoPlans]:
        return s2.build()[0], EgoPlans.from_waypoints(*ego)  # type: ignore[misc]

    return BenchScene(
        f"S2x{copies}",
        s2.pred,
        plans,
        s2.times,
        arrays,
        info={
            "tiling": f"S2's {n} plans × {copies} copies shifted by (dx, dy) = {shifts} m; "
            f"plans [0, {n}) are S2 itself",
            "copy0_plans": n,
        },
        build=build,
    )


def _arc_positions(xy: np.ndarray, yaw: np.ndarray, s_query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and headings at arc lengths ``s_query`` along the polyline ``xy`` (extrapolated straight
    along the last heading beyond its end)."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 1e-6])  # drop standing samples (np.interp needs increasing s)
    s_k, xy_k, yaw_k = s[keep], xy[keep], yaw[keep]
    if s_k.shape[0] < 2:
        return np.repeat(xy[:1], len(s_query), axis=0), np.full(len(s_query), yaw[0])
    x = np.interp(s_query, s_k, xy_k[:, 0])
    y = np.interp(s_query, s_k, xy_k[:, 1])
    heading = np.interp(s_query, s_k, yaw_k)
    beyond = s_query > s_k[-1]
    x[beyond] += (s_query[beyond] - s_k[-1]) * np.cos(yaw_k[-1])
    y[beyond] += (s_query[beyond] - s_k[-1]) * np.sin(yaw_k[-1])
    return np.stack([x, y], axis=1), heading


def scene_s3(n_lateral: int = 20, n_speed: int = 15, horizon: float = 8.0) -> BenchScene:
    """S3: the densest NGSIM scene of the sample that has ``horizon`` seconds of recording.

    Density = most simultaneous tracks at one 0.1 s instant. Predictions = the recorded futures of every
    track that covers [t0, t0 + horizon] (one waypoint mode at 10 Hz, relative time 0..horizon), t0 the
    instant on the 0.1 s grid covered by most tracks. Ego = the covering vehicle with the most covering
    neighbours within 25 m at t0 among those that move >= 20 m; plans = its recorded path, re-timed by
    ``n_speed`` speed scalings in [0.5, 1.5] (arc length s(t) → f·s(t)) and shifted by ``n_lateral`` lateral
    offsets in [-3, 3] m along the path's normal; box = the car's, ref_offset 0 (track poses are centres).
    """
    from polycheck.io import load_tracks

    table = load_tracks(NGSIM)
    by_scene: dict[str, list[Any]] = collections.defaultdict(list)
    for track in table.iter_tracks():
        by_scene[track.scene_id].append(track)
    density = []
    for scene_id, tracks in by_scene.items():
        ticks = np.concatenate([np.unique(np.round(tr.t * 10).astype(np.int64)) for tr in tracks])
        _, counts = np.unique(ticks, return_counts=True)
        span = max(tr.t[-1] for tr in tracks) - min(tr.t[0] for tr in tracks)
        density.append((int(counts.max()), scene_id, float(span)))
    density.sort(key=lambda d: (-d[0], d[1]))
    eligible = [d for d in density if d[2] >= horizon - 1e-9]
    skipped = [d for d in density[: density.index(eligible[0])]]
    peak, scene_id, _ = eligible[0]
    tracks = by_scene[scene_id]
    lo = min(tr.t[0] for tr in tracks)
    hi = max(tr.t[-1] for tr in tracks)
    candidates = np.round(np.arange(lo, hi - horizon + 1e-9, 0.1), 6)
    cover = [sum(tr.covers(t0, horizon) for tr in tracks) for t0 in candidates]
    t0 = float(candidates[int(np.argmax(cover))])
    rel = np.round(np.arange(0, round(horizon * 10) + 1) * 0.1, 10)
    covering = [tr for tr in tracks if tr.covers(t0, horizon)]
    futures = [tr.resample(t0 + rel) for tr in covering]
    xy0 = np.array([f.poses[0, :2] for f in futures])
    moved = np.array([np.linalg.norm(np.diff(f.poses[:, :2], axis=0), axis=1).sum() for f in futures])
    neighbours = (np.linalg.norm(xy0[:, None] - xy0[None], axis=-1) < 25.0).sum(axis=1) - 1
    score = np.where((moved >= 20.0) & np.array([f.agent_type == "vehicle" for f in futures]), neighbours, -1)
    ego_i = int(np.argmax(score))
    ego = futures[ego_i]
    actors = [f for i, f in enumerate(futures) if i != ego_i]
    # predictions: recorded futures, one mode
    poses = np.stack([f.poses for f in actors])[:, None]  # (A, 1, K, 3)
    extent = np.array([[f.length, f.width] for f in actors])
    prob = np.ones((len(actors), 1))
    ids = [f.track_id for f in actors]
    pred = Predictions.from_waypoints(rel, poses, prob, extent, ids=ids)
    # ego plans: speed scalings × lateral offsets of the ego's recorded path
    xy, yaw = ego.poses[:, :2], np.unwrap(ego.poses[:, 2])
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s_rec = np.concatenate([[0.0], np.cumsum(seg)])
    speeds = np.linspace(0.5, 1.5, n_speed)
    laterals = np.linspace(-3.0, 3.0, n_lateral)
    plan_poses = np.empty((n_speed * n_lateral, rel.shape[0], 3))
    i = 0
    for f in speeds:
        pos, head = _arc_positions(xy, yaw, f * s_rec)
        normal = np.stack([-np.sin(head), np.cos(head)], axis=1)
        for d in laterals:
            plan_poses[i, :, :2] = pos + d * normal
            plan_poses[i, :, 2] = head
            i += 1
    ego_extent = np.array([ego.length, ego.width])
    plans = EgoPlans.from_waypoints(rel, plan_poses, ego_extent, 0.0)

    def build() -> tuple[Predictions, EgoPlans]:
        return (
            Predictions.from_waypoints(rel, poses, prob, extent, ids=ids),
            EgoPlans.from_waypoints(rel, plan_poses, ego_extent, 0.0),
        )

    arrays = {
        "ego_times": rel,
        "ego_poses": plan_poses,
        "ego_extent": ego_extent,
        "ref_offset": 0.0,
        "extent": extent,
        "prob": prob,
        "wp_times": rel,
        "wp_poses": poses,
    }
    info = {
        "source": str(NGSIM),
        "scene_id": scene_id,
        "peak_simultaneous_tracks": peak,
        "denser_scenes_too_short": [{"scene_id": d[1], "peak": d[0], "span_s": d[2]} for d in skipped],
        "t0_s": t0,
        "tracks_covering_window": len(covering),
        "actors": len(actors),
        "ego_track_id": ego.track_id,
        "ego_extent_m": ego_extent.tolist(),
        "ego_path_length_m": float(s_rec[-1]),
        "ego_neighbours_25m": int(neighbours[ego_i]),
        "plans": f"{n_speed} speed scalings in [0.5, 1.5] × {n_lateral} lateral offsets in [-3, 3] m",
    }
    return BenchScene("S3", pred, plans, TIMES_10HZ, arrays, info=info, build=build)


def dense_reference(scene: BenchScene, hz: float = 1000.0, chunk_elements: int = 4_000_000) -> np.ndarray:
    """(P,) first overlap time per plan sampled at ``hz`` on the linearly interpolated plans (brute-force
    SAT; NaN = none). Pairs whose centres stay farther apart than their circumscribed radii plus the largest
    10 Hz step displacement of both are skipped (they cannot touch between the 10 Hz samples either)."""
    horizon = float(scene.times[-1])
    n = round(horizon * hz)
    dense = np.arange(1, n + 1) / hz
    coarse = scene.peer_input()
    full = peers.peer_input(dense, **scene.arrays)
    rad_e = np.linalg.norm(coarse.ego_half, axis=1)
    rad_s = np.linalg.norm(coarse.slot_half, axis=1)
    step_e = np.nanmax(np.linalg.norm(np.diff(full.ego[:, :: int(hz // 10), :2], axis=1), axis=-1), axis=1)
    step_s = np.nanmax(np.linalg.norm(np.diff(full.slots[:, :: int(hz // 10), :2], axis=1), axis=-1), axis=1)
    centre = np.linalg.norm(coarse.ego[:, None, :, :2] - coarse.slots[None, :, :, :2], axis=-1)
    near = np.nanmin(centre, axis=2) <= rad_e[:, None] + rad_s[None] + step_e[:, None] + step_s[None] + 1.0
    first = np.full(coarse.n_plans, np.inf)
    plan_idx, slot_idx = np.nonzero(near)
    per = max(1, chunk_elements // n)
    for c0 in range(0, plan_idx.size, per):
        p, s = plan_idx[c0 : c0 + per], slot_idx[c0 : c0 + per]
        hit = peers.sat_overlap(full.ego[p], full.ego_half[p, None], full.slots[s], full.slot_half[s, None])
        any_hit = hit.any(axis=1)
        t_hit = np.where(any_hit, dense[hit.argmax(axis=1)], np.inf)
        np.minimum.at(first, p, t_hit)
    return np.where(np.isfinite(first), first, np.nan)


def pair_arrays(scene: BenchScene, plan: int, actor: int) -> dict[str, Any]:
    """``scene.arrays`` restricted to one plan and one actor (all its modes)."""
    arrays = dict(scene.arrays)
    arrays["ego_poses"] = scene.arrays["ego_poses"][plan : plan + 1]
    for key in ("extent", "prob", "mean", "wp_poses"):
        if key in arrays:
            arrays[key] = scene.arrays[key][actor : actor + 1]
    return arrays


def fine_contact(
    scene: BenchScene, plan: int, actor: int, t_lo: float, t_hi: float, step: float = 2e-7
) -> dict[str, Any]:
    """Brute-force look at one (plan, actor) pair on [t_lo, t_hi] sampled every ``step`` s (numpy SAT; shapely
    distance when nothing overlaps): ``{"contact", "first_s", "min_distance_m"}``."""
    import shapely

    n = max(2, int(np.ceil((t_hi - t_lo) / step)) + 1)
    ts = np.linspace(t_lo, t_hi, n)
    inp = peers.peer_input(ts, **pair_arrays(scene, plan, actor))
    hit = peers.sat_overlap(inp.ego[0][None], inp.ego_half[0][None, None], inp.slots, inp.slot_half[:, None])
    if hit.any():
        k = int(np.flatnonzero(hit.any(axis=0))[0])
        return {"contact": True, "first_s": float(ts[k]), "min_distance_m": 0.0}
    ego = shapely.polygons(
        np.concatenate([c := peers.box_corners(inp.ego, inp.ego_half), c[..., :1, :]], axis=-2)[0]
    )
    best = np.inf
    for s in range(inp.n_slots):
        c = peers.box_corners(inp.slots[s : s + 1], inp.slot_half[s : s + 1])
        slot = shapely.polygons(np.concatenate([c, c[..., :1, :]], axis=-2)[0])
        best = min(best, float(np.nanmin(shapely.distance(ego, slot))))
    return {"contact": False, "first_s": None, "min_distance_m": best}
