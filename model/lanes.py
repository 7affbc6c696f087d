"""Lane context for the predictor: lane centre lines near each actor, in its actor frame.

The same featuriser serves training (centre lines of the scene's CommonRoad lanelets,
:class:`polycheck.lanes.LaneMap`) and ``/v1/predict`` (the request's ``lanes`` polylines, map frame), so
what the network saw in training is what it sees in service.

Per actor (origin ``(x0, y0, yaw0)``): every polyline whose nearest point is within
:data:`LANE_RADIUS_M` is a candidate; the ``L`` nearest are kept (nearest first). Each is cut to the arc
length ``[s* - LANE_BACK_M, s* + LANE_AHEAD_M]`` around its point nearest to the actor (clipped to the
polyline) and resampled to ``P`` points evenly spaced along it, in the polyline's own direction (a lane's
direction of travel for CommonRoad centre lines), then expressed in the actor frame. Missing slots are
zeros with mask False.

The shipped lane file (:data:`LANE_FILE`, ``data/sample/ngsim_lanes.npz``) holds the centre lines of every
scene of ``data/sample/ngsim_tracks.csv.gz``, read from the first CommonRoad file of the scene (the file
that names it; its map frame is the scene's), by :func:`write_lane_file`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Final

import numpy as np
from polycheck_model.data import NDArrayF32, NDArrayF64, Windows

REPO_ROOT: Final = Path(__file__).resolve().parent.parent
LANE_FILE: Final = REPO_ROOT / "data" / "sample" / "ngsim_lanes.npz"
LANE_RADIUS_M: Final = 50.0
"""Polylines whose nearest point is farther than this from the actor are ignored (m)."""
LANE_BACK_M: Final = 20.0
"""Arc length kept behind the polyline's point nearest to the actor (m)."""
LANE_AHEAD_M: Final = 80.0
"""Arc length kept ahead of it (m): 4 s at 20 m/s."""
_FORMAT: Final = "polycheck-lanes/1"
PAIR_BUDGET: Final = 1 << 20
"""(actor, segment) pairs :meth:`LaneIndex.features_many` evaluates at once (about 60 MB of temporaries)."""
SIMPLIFY_TOLERANCE_M: Final = 0.02
"""Lines are simplified (Ramer-Douglas-Peucker) to within this (m): a map that sends a straight lane as a
point every metre costs its two ends, not hundreds of segments per actor."""


def simplify(points: NDArrayF64, tolerance: float) -> NDArrayF64:
    """The vertices of ``points (k, 2)`` that keep the polyline within ``tolerance`` m (RDP; ends kept)."""
    keep = np.zeros(points.shape[0], dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, points.shape[0] - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = points[i], points[j]
        d = b - a
        length = math.hypot(d[0], d[1])
        rel = points[i + 1 : j] - a
        if length < 1e-12:
            dist = np.hypot(rel[:, 0], rel[:, 1])
        else:
            dist = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / length
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return np.asarray(points[keep])


class LaneIndex:
    """The polylines of one scene (or one request), flattened for nearest-point queries.

    Args:
        polylines: ``[(k_i, 2)]`` map-frame points (m); lines with fewer than 2 distinct points are
            ignored.

    Raises:
        ValueError: a line that is not ``(k, 2)`` or holds a non-finite value (named by its index).
    """

    def __init__(self, polylines: Sequence[NDArrayF64]) -> None:
        lines = []
        for i, line in enumerate(polylines):
            p = np.asarray(line, dtype=np.float64)
            if p.ndim != 2 or p.shape[1] != 2:
                raise ValueError(f"lanes[{i}]: expected shape (k, 2) [x, y] in metres, got {p.shape}")
            if not np.isfinite(p).all():
                raise ValueError(f"lanes[{i}]: expected finite coordinates")
            keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 1e-6]) if len(p) else p[:, 0] > 0
            p = p[keep]
            if p.shape[0] >= 2:
                lines.append(simplify(p, SIMPLIFY_TOLERANCE_M))
        self.lines = lines
        self.arc = [np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))]) for p in lines]
        # segments of every line, for the distance to the polyline (not to its vertices: a request may
        # send a straight lane as two points 500 m apart)
        if lines:
            self.seg_start = np.concatenate([p[:-1] for p in lines])
            self.seg_step = np.concatenate([np.diff(p, axis=0) for p in lines])
            self.seg_line = np.concatenate([np.full(len(p) - 1, i) for i, p in enumerate(lines)])
            self.seg_arc = np.concatenate([a[:-1] for a in self.arc])
        else:
            self.seg_start = self.seg_step = np.zeros((0, 2))
            self.seg_line = np.zeros(0, dtype=np.int64)
            self.seg_arc = np.zeros(0)
        self.seg_len2 = (self.seg_step**2).sum(axis=1)
        # the lines laid end to end on one arc axis (1 m apart), so one np.interp serves every line
        lengths = np.array([a[-1] for a in self.arc])
        self.line_arc0 = np.concatenate([[0.0], np.cumsum(lengths + 1.0)[:-1]]) if lines else np.zeros(0)
        self.line_length = lengths if lines else np.zeros(0)
        self.global_arc = (
            np.concatenate([a + a0 for a, a0 in zip(self.arc, self.line_arc0, strict=True)])
            if lines
            else np.zeros(0)
        )
        self.global_xy = np.concatenate(lines) if lines else np.zeros((0, 2))
        self.seg_offsets = np.concatenate([[0], np.cumsum([len(p) - 1 for p in lines])]).astype(np.int64)

    def __len__(self) -> int:
        return len(self.lines)

    def features_many(
        self, origins: NDArrayF64, lanes: int, points: int, chunk: int = 256
    ) -> tuple[NDArrayF32, np.ndarray]:
        """``(N, lanes, points, 2)`` and ``(N, lanes)``: :meth:`features` for ``origins (N, 3)``, vectorised
        (the same values: the tests hold the two together).

        Actors are taken in spatially sorted chunks, and each chunk only meets the segments within
        :data:`LANE_RADIUS_M` of its bounding box (a line farther than that from an actor is never its lane),
        at most :data:`PAIR_BUDGET` (actor, segment) pairs at a time: time and memory follow the segments
        near the actors, not actors x every segment of the map.
        """
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        out = np.zeros((o.shape[0], lanes, points, 2), dtype=np.float32)
        mask = np.zeros((o.shape[0], lanes), dtype=bool)
        if not len(self.lines) or lanes == 0 or o.shape[0] == 0:
            return out, mask
        seg_lo = np.minimum(self.seg_start, self.seg_start + self.seg_step)
        seg_hi = np.maximum(self.seg_start, self.seg_start + self.seg_step)
        cell = np.floor(o[:, :2] / (2.0 * LANE_RADIUS_M))
        by_cell = np.lexsort((cell[:, 1], cell[:, 0]))
        todo = [by_cell[a : a + chunk] for a in range(0, by_cell.size, chunk)]
        while todo:
            idx = todo.pop()
            oc = o[idx]
            box_lo = oc[:, :2].min(axis=0) - LANE_RADIUS_M
            box_hi = oc[:, :2].max(axis=0) + LANE_RADIUS_M
            sel = np.flatnonzero(((seg_hi >= box_lo) & (seg_lo <= box_hi)).all(axis=1))
            if sel.size == 0:
                continue
            if idx.size > 1 and idx.size * sel.size > PAIR_BUDGET:
                todo += [idx[: idx.size // 2], idx[idx.size // 2 :]]
                continue
            line_of = self.seg_line[sel]
            starts = np.concatenate([[0], np.flatnonzero(np.diff(line_of)) + 1])
            present = line_of[starts]  # the lines met, in increasing order
            column_group = np.repeat(np.arange(starts.size), np.diff(np.append(starts, sel.size)))
            rel = oc[:, None, :2] - self.seg_start[sel][None]  # (n, S', 2)
            step = self.seg_step[sel][None]
            u = np.clip((rel * step).sum(axis=2) / self.seg_len2[sel][None], 0.0, 1.0)
            gap = rel - u[..., None] * step
            d2 = (gap**2).sum(axis=2)  # (n, S')
            best = np.minimum.reduceat(d2, starts, axis=1)  # (n, lines met)
            first = np.where(d2 == best[:, column_group], np.arange(sel.size)[None], sel.size)
            k_local = np.minimum.reduceat(first, starts, axis=1)  # (n, lines met) segment column
            order = np.argsort(best, axis=1, kind="stable")[:, :lanes]  # nearest lines first, ties by id
            take = order.shape[1]
            rows = np.arange(oc.shape[0])[:, None]
            ok = best[rows, order] <= LANE_RADIUS_M**2
            line = present[order]
            kl = k_local[rows, order]
            k = sel[kl]
            s_near = self.seg_arc[k] + u[rows, kl] * np.sqrt(self.seg_len2[k])
            lo = np.maximum(0.0, s_near - LANE_BACK_M)
            hi = np.minimum(self.line_length[line], s_near + LANE_AHEAD_M)
            frac = np.linspace(0.0, 1.0, points)
            grid = lo[..., None] + (hi - lo)[..., None] * frac  # (n, L', P)
            g = grid + self.line_arc0[line][..., None]
            px = np.interp(g, self.global_arc, self.global_xy[:, 0]) - oc[:, 0, None, None]
            py = np.interp(g, self.global_arc, self.global_xy[:, 1]) - oc[:, 1, None, None]
            c = np.cos(oc[:, 2])[:, None, None]
            sn = np.sin(oc[:, 2])[:, None, None]
            out[idx, :take, :, 0] = np.where(ok[..., None], c * px + sn * py, 0.0)
            out[idx, :take, :, 1] = np.where(ok[..., None], -sn * px + c * py, 0.0)
            mask[idx, :take] = ok
        return out, mask

    def features(self, origin: NDArrayF64, lanes: int, points: int) -> tuple[NDArrayF32, np.ndarray]:
        """``(lanes, points, 2)`` actor-frame points and a ``(lanes,)`` mask around ``origin`` [x, y, yaw].

        The obvious one-actor version (the reference of :meth:`features_many`)."""
        out = np.zeros((lanes, points, 2), dtype=np.float32)
        mask = np.zeros(lanes, dtype=bool)
        if not len(self.lines) or lanes == 0:
            return out, mask
        x0, y0, yaw0 = (float(v) for v in origin)
        rel = np.array([x0, y0]) - self.seg_start
        u = np.clip((rel * self.seg_step).sum(axis=1) / self.seg_len2, 0.0, 1.0)
        gap = rel - u[:, None] * self.seg_step
        d2 = (gap**2).sum(axis=1)
        best = np.full(len(self.lines), np.inf)
        np.minimum.at(best, self.seg_line, d2)
        near = np.flatnonzero(best <= LANE_RADIUS_M**2)
        near = near[np.argsort(best[near], kind="stable")][:lanes]
        c, s = np.cos(yaw0), np.sin(yaw0)
        for slot, i in enumerate(near.tolist()):
            segs = np.flatnonzero(self.seg_line == i)
            k = segs[int(np.argmin(d2[segs]))]
            arc = self.arc[i]
            s_near = self.seg_arc[k] + u[k] * math.sqrt(self.seg_len2[k])
            grid = np.linspace(max(0.0, s_near - LANE_BACK_M), min(arc[-1], s_near + LANE_AHEAD_M), points)
            px = np.interp(grid, arc, self.lines[i][:, 0]) - x0
            py = np.interp(grid, arc, self.lines[i][:, 1]) - y0
            out[slot, :, 0] = c * px + s * py
            out[slot, :, 1] = -s * px + c * py
            mask[slot] = True
        return out, mask


def lane_arrays(
    index: LaneIndex, origins: NDArrayF64, lanes: int, points: int
) -> tuple[NDArrayF32, np.ndarray]:
    """``(N, lanes, points, 2)`` features and ``(N, lanes)`` masks for ``origins (N, 3)``."""
    return index.features_many(np.asarray(origins, dtype=np.float64), lanes, points)


def attach_lanes(
    windows: Windows, scene_lines: Mapping[str, Sequence[NDArrayF64]], lanes: int, points: int
) -> Windows:
    """``windows`` with ``lanes`` / ``lane_mask`` filled from each window's scene (no map: all masked)."""
    feats = np.zeros((len(windows), lanes, points, 2), dtype=np.float32)
    masks = np.zeros((len(windows), lanes), dtype=bool)
    scene_of = (
        np.array([windows.keys[int(t)][0] for t in windows.track]) if len(windows) else np.zeros(0, str)
    )
    for scene in np.unique(scene_of).tolist():
        if scene not in scene_lines:
            continue
        rows = np.flatnonzero(scene_of == scene)
        feats[rows], masks[rows] = lane_arrays(
            LaneIndex(scene_lines[scene]), windows.origin[rows], lanes, points
        )
    return windows.with_lanes(feats, masks)


def write_lane_file(scene_lines: Mapping[str, Sequence[NDArrayF64]], path: Path = LANE_FILE) -> Path:
    """Store ``{scene_id: [(k, 2) centre lines]}`` as one compressed ``.npz`` (float32 metres)."""
    names = sorted(scene_lines)
    lines = [np.asarray(line, dtype=np.float32).reshape(-1, 2) for n in names for line in scene_lines[n]]
    per_scene = np.array([len(scene_lines[n]) for n in names], dtype=np.int64)
    lengths = np.array([len(line) for line in lines], dtype=np.int64)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path,
        format=np.array(_FORMAT),
        scenes=np.array(names),
        lines_per_scene=per_scene,
        points_per_line=lengths,
        points=np.concatenate(lines) if lines else np.zeros((0, 2), np.float32),
    )
    return path


def read_lane_file(path: Path = LANE_FILE) -> dict[str, list[NDArrayF64]]:
    """Inverse of :func:`write_lane_file`.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a lane file, or inconsistent counts (the file and the field are named).
    """
    with np.load(path, allow_pickle=False) as data:
        if "format" not in data or str(data["format"]) != _FORMAT:
            raise ValueError(f"{path}: not a polycheck lane file (expected format {_FORMAT!r})")
        names = [str(n) for n in data["scenes"]]
        per_scene, lengths, points = data["lines_per_scene"], data["points_per_line"], data["points"]
    if per_scene.sum() != len(lengths) or lengths.sum() != len(points) or len(per_scene) != len(names):
        raise ValueError(f"{path}: lines_per_scene / points_per_line do not add up to the points stored")
    if not np.isfinite(points).all():
        raise ValueError(f"{path}: points: expected finite values")
    out: dict[str, list[NDArrayF64]] = {}
    ends = np.cumsum(lengths)
    starts = ends - lengths
    line = 0
    for name, count in zip(names, per_scene.tolist(), strict=True):
        out[name] = [points[starts[j] : ends[j]].astype(np.float64) for j in range(line, line + count)]
        line += count
    return out


def read_scene_lanes(
    path: Path | None, scenes: Sequence[str]
) -> tuple[Path, dict[str, list[NDArrayF64]], list[str]]:
    """The lane file ``path`` (default :data:`LANE_FILE`), its lines and the ``scenes`` it has none for.

    Raises:
        FileNotFoundError, ValueError: see :func:`read_lane_file`.
    """
    source = LANE_FILE if path is None else Path(path)
    lines = read_lane_file(source)
    return source, lines, sorted(set(scenes) - set(lines))


def scene_centerlines(scenario_dirs: Sequence[Path], scenes: Sequence[str]) -> dict[str, list[NDArrayF64]]:
    """Centre lines of each scene id (``"<location>/<name>"``) from ``<dir>/**/<name>_*.xml.gz`` (first file).

    Raises:
        FileNotFoundError: a scene without a CommonRoad file in the folders.
    """
    from polycheck.io.commonroad import find_commonroad_files, scene_name_of
    from polycheck.lanes import LaneMap

    files: dict[str, Path] = {}
    for f in find_commonroad_files(list(scenario_dirs)):
        key = f"{f.parent.name}/{scene_name_of(f.name)}"
        if key not in files or f.name < files[key].name:
            files[key] = f
    out = {}
    for scene in scenes:
        if scene not in files:
            raise FileNotFoundError(
                f"scene {scene!r}: no CommonRoad file in {[str(d) for d in scenario_dirs]}"
            )
        out[scene] = [np.asarray(ll.centre, dtype=np.float64) for ll in LaneMap.from_commonroad(files[scene])]
    return out


__all__ = [
    "LANE_FILE",
    "LaneIndex",
    "attach_lanes",
    "lane_arrays",
    "read_lane_file",
    "read_scene_lanes",
    "scene_centerlines",
    "write_lane_file",
]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m polycheck_model.lanes``: rebuild the lane file from CommonRoad scenarios."""
    import argparse

    from polycheck.tracks import read_tracks

    parser = argparse.ArgumentParser(description="write the centre lines of every scene of a track table")
    parser.add_argument("--scenarios", nargs="+", type=Path, required=True, help="CommonRoad folders")
    parser.add_argument("--table", type=Path, default=REPO_ROOT / "data" / "sample" / "ngsim_tracks.csv.gz")
    parser.add_argument("--out", type=Path, default=LANE_FILE)
    args = parser.parse_args(argv)
    scenes = read_tracks(args.table).scene_ids
    lines = scene_centerlines(args.scenarios, scenes)
    path = write_lane_file(lines, args.out)
    count = sum(len(v) for v in lines.values())
    print(f"{len(lines)} scenes, {count} centre lines -> {path} ({path.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
