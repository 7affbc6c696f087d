"""Training windows: recorded tracks cut into (history, future) pairs in each target actor's frame.

A *window* is one target actor at one reference instant ``t0`` of its scene:

- ``history``: ``(H, 4)`` the target's last ``history_s`` seconds at 10 Hz (``H = history_s / 0.1 + 1``,
  the last row is t0) as ``[x, y, sin, cos]`` in the **actor frame** (origin at the target's centroid at
  t0, x axis along its heading at t0; metres, unitless sin/cos of the heading relative to that axis);
- ``future``: ``(F, 4)`` the same at ``t = 0, 0.1, ..., T`` (``F = T / 0.1 + 1``; row 0 is the current
  pose, ``(0, 0, 0, 1)`` for a vehicle);
- ``neighbours``: ``(K, H, 4)`` the histories of the ``K`` nearest other actors of the scene (by distance
  at t0, within ``neighbour_radius_m``), in the target's actor frame, with a ``(K, H)`` validity mask
  (zeros where a neighbour has no sample or there is no neighbour);
- ``origin``: ``(3,)`` [x0, y0, yaw0], the actor frame's pose in the scene's map frame (m, rad), so a
  prediction made in the actor frame maps back with ``PolyTrajectory.transformed(x0, y0, yaw0)``.

Headings: vehicles carry their recorded yaw. Tracks without yaw (pedestrians) get the direction of their
displacement over the last 0.5 s as the frame's axis when they moved more than 0.1 m, else the map's x
axis; their sin/cos columns are ``(0, 1)`` and are never supervised (``has_heading`` is False).

Tracks are resampled to a 10 Hz grid on the scene's clock (linear interpolation, exact for NGSIM's 0.1 s
samples; SinD's 100.1 ms steps are interpolated). A track yields windows at every ``stride_s`` seconds
where it covers both the whole history and the whole horizon.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Final

import numpy as np
import numpy.typing as npt

from polycheck.splits import SPLIT_NAMES, Splits, make_splits, read_splits, write_splits
from polycheck.tracks import AGENT_TYPES, Track, TrackTable

NDArrayF32 = npt.NDArray[np.float32]
NDArrayF64 = npt.NDArray[np.float64]
NDArrayI64 = npt.NDArray[np.int64]
NDArrayBool = npt.NDArray[np.bool_]

STEP_S: Final = 0.1
"""The model's time step (s): histories and dense supervision are on this grid."""
MOVE_MIN_M: Final = 0.1
"""A headingless actor whose last 0.5 s displacement is below this (m) keeps the map's x axis."""
SPLITS_DIR: Final = Path(__file__).resolve().parent / "splits"
"""The committed split lists (``model/splits/<name>.json``)."""


@dataclass(frozen=True)
class WindowConfig:
    """How windows are cut.

    Attributes:
        history_s: seconds of history (multiple of 0.1).
        horizon_s: prediction horizon T in seconds (multiple of 0.1).
        stride_s: seconds between consecutive reference instants of one track.
        neighbours: K, the number of neighbour slots.
        neighbour_radius_m: neighbours farther than this at t0 are ignored (m).
    """

    history_s: float = 1.0
    horizon_s: float = 4.0
    stride_s: float = 0.5
    neighbours: int = 8
    neighbour_radius_m: float = 40.0

    def __post_init__(self) -> None:
        for name in ("history_s", "horizon_s", "stride_s"):
            value = float(getattr(self, name))
            steps = value / STEP_S
            if not (math.isfinite(value) and value > 0 and abs(steps - round(steps)) < 1e-6):
                raise ValueError(f"{name} = {value!r}: expected a positive multiple of {STEP_S} s")
        if int(self.neighbours) < 0:
            raise ValueError(f"neighbours = {self.neighbours!r}: expected >= 0")

    @property
    def history_steps(self) -> int:
        """H: history samples including t0."""
        return round(self.history_s / STEP_S) + 1

    @property
    def future_steps(self) -> int:
        """F: future samples including t = 0."""
        return round(self.horizon_s / STEP_S) + 1


@dataclass(frozen=True, eq=False)
class Windows:
    """A set of N windows (see the module docstring); every array's first axis is N.

    Attributes:
        history: ``(N, H, 4)`` float32 [x, y, sin, cos], actor frame.
        future: ``(N, F, 4)`` float32, actor frame, row 0 at t = 0.
        neighbours: ``(N, K, H, 4)`` float32, target's actor frame.
        neighbour_mask: ``(N, K, H)`` bool.
        neighbour_extent: ``(N, K, 2)`` float32 [length, width] m (0 for empty slots).
        extent: ``(N, 2)`` float32 [length, width] m.
        agent_type: ``(N,)`` int64 index into :data:`polycheck.tracks.AGENT_TYPES`.
        has_heading: ``(N,)`` bool, whether sin/cos are recorded (False for pedestrians).
        origin: ``(N, 3)`` float64 [x0, y0, yaw0] in the map frame.
        t0: ``(N,)`` float64 reference instant on the scene clock (s).
        track: ``(N,)`` int64 index into ``keys`` (the bootstrap resamples these clusters).
        keys: the distinct ``(scene_id, track_id)`` pairs.
        config: the window configuration.
        lanes: ``(N, L, P, 2)`` float32 lane centre lines near the target, actor frame (m), or None
            (:func:`polycheck_model.lanes.attach_lanes`).
        lane_mask: ``(N, L)`` bool, which lane slots hold a line, or None.
    """

    history: NDArrayF32
    future: NDArrayF32
    neighbours: NDArrayF32
    neighbour_mask: NDArrayBool
    neighbour_extent: NDArrayF32
    extent: NDArrayF32
    agent_type: NDArrayI64
    has_heading: NDArrayBool
    origin: NDArrayF64
    t0: NDArrayF64
    track: NDArrayI64
    keys: tuple[tuple[str, str], ...]
    config: WindowConfig
    lanes: NDArrayF32 | None = None
    lane_mask: NDArrayBool | None = None

    def __post_init__(self) -> None:
        n = self.history.shape[0]
        cfg = self.config
        expected = {
            "history": (n, cfg.history_steps, 4),
            "future": (n, cfg.future_steps, 4),
            "neighbours": (n, cfg.neighbours, cfg.history_steps, 4),
            "neighbour_mask": (n, cfg.neighbours, cfg.history_steps),
            "neighbour_extent": (n, cfg.neighbours, 2),
            "extent": (n, 2),
            "agent_type": (n,),
            "has_heading": (n,),
            "origin": (n, 3),
            "t0": (n,),
            "track": (n,),
        }
        for name, shape in expected.items():
            arr = getattr(self, name)
            if tuple(arr.shape) != shape:
                raise ValueError(f"Windows.{name}: expected shape {shape}, got {tuple(arr.shape)}")
        for name in ("history", "future", "neighbours", "extent", "origin"):
            arr = getattr(self, name)
            if not np.isfinite(arr).all():
                index = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
                raise ValueError(f"Windows.{name}{list(index)}: expected finite values")
        if n and (self.track.min() < 0 or self.track.max() >= len(self.keys)):
            raise ValueError("Windows.track: expected indices into keys")
        if (self.lanes is None) != (self.lane_mask is None):
            raise ValueError("Windows.lanes / lane_mask: expected both or neither")
        if self.lanes is not None and self.lane_mask is not None:
            if self.lanes.ndim != 4 or self.lanes.shape[0] != n or self.lanes.shape[3] != 2:
                raise ValueError(f"Windows.lanes: expected shape ({n}, L, P, 2), got {self.lanes.shape}")
            if self.lane_mask.shape != self.lanes.shape[:2]:
                raise ValueError(
                    f"Windows.lane_mask: expected shape {self.lanes.shape[:2]}, got {self.lane_mask.shape}"
                )
            if not np.isfinite(self.lanes).all():
                raise ValueError("Windows.lanes: expected finite values")

    def __len__(self) -> int:
        return int(self.history.shape[0])

    @property
    def n_tracks(self) -> int:
        """Number of distinct tracks that have at least one window."""
        return int(np.unique(self.track).size)

    def subset(self, rows: NDArrayI64 | NDArrayBool) -> Windows:
        """Select windows by indices or a boolean mask (``keys`` unchanged)."""
        return Windows(
            self.history[rows],
            self.future[rows],
            self.neighbours[rows],
            self.neighbour_mask[rows],
            self.neighbour_extent[rows],
            self.extent[rows],
            self.agent_type[rows],
            self.has_heading[rows],
            self.origin[rows],
            self.t0[rows],
            self.track[rows],
            self.keys,
            self.config,
            None if self.lanes is None else self.lanes[rows],
            None if self.lane_mask is None else self.lane_mask[rows],
        )

    @staticmethod
    def concat(parts: Sequence[Windows]) -> Windows:
        """The windows of every part, in order (keys joined; the first part's config; lanes dropped
        unless every part has them with one shape).

        Raises:
            ValueError: no parts, or parts whose history / future / neighbour slots differ.
        """
        if not parts:
            raise ValueError("parts: expected at least one Windows")
        first = parts[0]
        for i, w in enumerate(parts):
            cfg = w.config
            if (cfg.history_steps, cfg.future_steps, cfg.neighbours) != (
                first.config.history_steps,
                first.config.future_steps,
                first.config.neighbours,
            ):
                raise ValueError(f"parts[{i}]: history / horizon / neighbour slots differ from parts[0]'s")
        # every per-window array field; the track index, the keys, the config and the lanes are joined apart
        names = [
            f.name for f in fields(Windows) if f.name not in ("track", "keys", "config", "lanes", "lane_mask")
        ]
        arrays = {n: np.concatenate([getattr(w, n) for w in parts]) for n in names}
        offsets = np.cumsum([0] + [len(w.keys) for w in parts[:-1]])
        track = np.concatenate([w.track + o for w, o in zip(parts, offsets, strict=True)])
        keys = tuple(k for w in parts for k in w.keys)
        lanes = lane_mask = None
        if all(w.lanes is not None for w in parts) and len({w.lanes.shape[1:] for w in parts}) == 1:  # type: ignore[union-attr]
            lanes = np.concatenate([w.lanes for w in parts])  # type: ignore[misc]
            lane_mask = np.concatenate([w.lane_mask for w in parts])  # type: ignore[misc]
        return Windows(
            **arrays, track=track, keys=keys, config=first.config, lanes=lanes, lane_mask=lane_mask
        )

    def with_lanes(self, lanes: NDArrayF32, lane_mask: NDArrayBool) -> Windows:
        """The same windows with lane features ``(N, L, P, 2)`` and mask ``(N, L)``."""
        return replace(
            self, lanes=np.ascontiguousarray(lanes, np.float32), lane_mask=np.asarray(lane_mask, bool)
        )

    def speed0(self) -> NDArrayF64:
        """``(N,)`` m/s: speed at t0 from the last 0.2 s of history (finite difference)."""
        h = self.history.astype(np.float64)
        return np.asarray(np.hypot(*(h[:, -1, :2] - h[:, -3, :2]).T) / (2 * STEP_S))


def _wrap(angle: NDArrayF64) -> NDArrayF64:
    return np.asarray((angle + np.pi) % (2.0 * np.pi) - np.pi)


def to_frame(poses: NDArrayF64, frame: tuple[float, float, float], with_yaw: bool) -> NDArrayF64:
    """Express ``(..., 3)`` map-frame poses [x, y, yaw] in an actor frame ``(x0, y0, yaw0)``.

    Returns:
        ``(..., 4)`` [x, y, sin, cos] (m, unitless); ``(0, 1)`` for sin/cos when ``with_yaw`` is False.
    """
    x0, y0, yaw0 = frame
    cos0, sin0 = math.cos(yaw0), math.sin(yaw0)
    dx, dy = poses[..., 0] - x0, poses[..., 1] - y0
    out = np.empty((*poses.shape[:-1], 4))
    out[..., 0] = cos0 * dx + sin0 * dy
    out[..., 1] = -sin0 * dx + cos0 * dy
    if with_yaw:
        rel = poses[..., 2] - yaw0
        out[..., 2] = np.sin(rel)
        out[..., 3] = np.cos(rel)
    else:
        out[..., 2] = 0.0
        out[..., 3] = 1.0
    return out


def _scene_grid(tracks: Sequence[Track]) -> tuple[float, int]:
    """Start (s) and number of steps of a 10 Hz grid covering every track of a scene."""
    t_min = min(float(tr.t[0]) for tr in tracks)
    t_max = max(float(tr.t[-1]) for tr in tracks)
    start = math.floor(t_min / STEP_S + 1e-6) * STEP_S
    return start, math.floor((t_max - start) / STEP_S + 1e-6) + 1


def _resample_on_grid(t: NDArrayF64, poses: NDArrayF64, grid: NDArrayF64) -> NDArrayF64:
    """``(G, 3)`` poses on ``grid`` (NaN outside the track, 2 ms slack at the ends); yaw unwrapped."""
    out = np.full((grid.size, 3), np.nan)
    slack = 2e-3
    inside = (grid >= t[0] - slack) & (grid <= t[-1] + slack)
    if not inside.any():
        return out
    g = np.clip(grid[inside], t[0], t[-1])
    out[inside, 0] = np.interp(g, t, poses[:, 0])
    out[inside, 1] = np.interp(g, t, poses[:, 1])
    if np.isfinite(poses[0, 2]):
        out[inside, 2] = np.interp(g, t, np.unwrap(poses[:, 2]))
    return out


def make_windows(table: TrackTable, config: WindowConfig, agent_type: str | None = None) -> Windows:
    """Cut every track of ``table`` (of ``agent_type``, if given) into windows.

    Neighbours are taken from all tracks of the same scene, whatever their type.

    Args:
        table: the tracks.
        config: window lengths and neighbour count.
        agent_type: only tracks of this type become targets (one of AGENT_TYPES), or None for all.

    Returns:
        The windows, ordered by scene, track, t0.

    Raises:
        ValueError: an unknown agent type.
    """
    if agent_type is not None and agent_type not in AGENT_TYPES:
        raise ValueError(f"agent_type = {agent_type!r}: expected one of {', '.join(AGENT_TYPES)}")
    H, F, K = config.history_steps, config.future_steps, config.neighbours
    stride = round(config.stride_s / STEP_S)
    by_scene: dict[str, list[Track]] = {}
    for track in table.iter_tracks():
        by_scene.setdefault(track.scene_id, []).append(track)
    parts: dict[str, list[np.ndarray]] = {
        k: []
        for k in (
            "history",
            "future",
            "neighbours",
            "nmask",
            "next",
            "extent",
            "type",
            "heading",
            "origin",
            "t0",
            "track",
        )
    }
    keys: list[tuple[str, str]] = []
    for scene in sorted(by_scene):
        tracks = by_scene[scene]
        start, size = _scene_grid(tracks)
        grid = np.asarray(start + STEP_S * np.arange(size), dtype=np.float64)
        poses = np.stack(
            [_resample_on_grid(np.asarray(tr.t), np.asarray(tr.poses), grid) for tr in tracks]
        )  # (S, G, 3)
        present = np.isfinite(poses[:, :, 0])
        extents = np.array([[tr.length, tr.width] for tr in tracks], dtype=np.float64)
        types = np.array([AGENT_TYPES.index(tr.agent_type) for tr in tracks])
        has_yaw = np.array([bool(tr.has_yaw) for tr in tracks])
        for s, tr in enumerate(tracks):
            if agent_type is not None and tr.agent_type != agent_type:
                continue
            idx = np.flatnonzero(present[s])
            if idx.size == 0:
                continue
            first, last = int(idx[0]), int(idx[-1])
            anchors = np.arange(first + H - 1, last - (F - 1) + 1, stride)
            if anchors.size == 0:
                continue
            track_index = len(keys)
            keys.append((tr.scene_id, tr.track_id))
            for g0 in anchors.tolist():
                x0, y0 = poses[s, g0, 0], poses[s, g0, 1]
                if has_yaw[s]:
                    yaw0 = float(poses[s, g0, 2])
                else:
                    back = max(first, g0 - 5)
                    d = poses[s, g0, :2] - poses[s, back, :2]
                    yaw0 = float(math.atan2(d[1], d[0])) if math.hypot(*d) > MOVE_MIN_M else 0.0

                frame = (x0, y0, yaw0)
                hist = to_frame(poses[s, g0 - H + 1 : g0 + 1], frame, bool(has_yaw[s]))
                fut = to_frame(poses[s, g0 : g0 + F], frame, bool(has_yaw[s]))
                nb = np.zeros((K, H, 4))
                nbm = np.zeros((K, H), dtype=bool)
                nbe = np.zeros((K, 2))
                if K:
                    others = np.flatnonzero(present[:, g0])
                    others = others[others != s]
                    if others.size:
                        dist = np.hypot(poses[others, g0, 0] - x0, poses[others, g0, 1] - y0)
                        order = np.argsort(dist, kind="stable")
                        chosen = [int(others[i]) for i in order[:K] if dist[i] <= config.neighbour_radius_m]
                        for k, o in enumerate(chosen):
                            seg = poses[o, g0 - H + 1 : g0 + 1]
                            valid = np.isfinite(seg[:, 0])
                            rel = to_frame(np.nan_to_num(seg, nan=0.0), frame, bool(has_yaw[o]))
                            nb[k] = np.where(valid[:, None], rel, 0.0)
                            nbm[k] = valid
                            nbe[k] = extents[o]
                parts["history"].append(hist)
                parts["future"].append(fut)
                parts["neighbours"].append(nb)
                parts["nmask"].append(nbm)
                parts["next"].append(nbe)
                parts["extent"].append(extents[s])
                parts["type"].append(np.array(types[s]))
                parts["heading"].append(np.array(has_yaw[s]))
                parts["origin"].append(np.array([x0, y0, yaw0]))
                parts["t0"].append(np.array(grid[g0]))
                parts["track"].append(np.array(track_index))

    def stack(name: str, shape: tuple[int, ...], dtype: type) -> np.ndarray:
        if not parts[name]:
            return np.zeros((0, *shape), dtype=dtype)
        return np.ascontiguousarray(np.stack(parts[name]), dtype=dtype)

    return Windows(
        history=stack("history", (H, 4), np.float32),
        future=stack("future", (F, 4), np.float32),
        neighbours=stack("neighbours", (K, H, 4), np.float32),
        neighbour_mask=stack("nmask", (K, H), np.bool_),
        neighbour_extent=stack("next", (K, 2), np.float32),
        extent=stack("extent", (2,), np.float32),
        agent_type=stack("type", (), np.int64),
        has_heading=stack("heading", (), np.bool_),
        origin=stack("origin", (3,), np.float64),
        t0=stack("t0", (), np.float64),
        track=stack("track", (), np.int64),
        keys=tuple(keys),
        config=config,
    )


# ------------------------------------------------------------------------------------------------ splits


@dataclass(frozen=True)
class SplitSpec:
    """One committed split list: which data it splits and how.

    Attributes:
        name: file stem under ``model/splits/``.
        description: what the data is.
    """

    name: str
    description: str


SPLIT_SPECS: Final = {
    "vehicle": SplitSpec("ngsim_vehicles", "NGSIM (data/sample/ngsim_tracks.csv.gz, the full set): by scene"),
    "pedestrian": SplitSpec("sind_pedestrians", "SinD pedestrian CSVs: one recording per city, time blocks"),
}


def splits_path(agent_type: str) -> Path:
    """Return the committed split file for an agent type's experiments."""
    if agent_type not in SPLIT_SPECS:
        raise ValueError(f"agent_type = {agent_type!r}: no committed split (have {', '.join(SPLIT_SPECS)})")
    return SPLITS_DIR / f"{SPLIT_SPECS[agent_type].name}.json"


def load_or_make_splits(table: TrackTable, path: Path | None, agent_type: str) -> Splits:
    """Return the split for ``table``: ``path`` (default: the committed list of ``agent_type``), or a new one.

    A table whose scenes are not in the file (e.g. test data of other origin) gets a fresh 70/15/15
    split by :func:`polycheck.splits.make_splits` with seed 0.

    Raises:
        ValueError: the file exists but is not a split file.
    """
    target = splits_path(agent_type) if path is None else Path(path)
    if target.is_file():
        splits = read_splits(target)
        known = set(splits.scenes) | set(splits.time_cuts)
        if set(table.scene_ids) <= known:
            return splits
    return make_splits(table, (0.7, 0.15, 0.15), seed=0)


def split_table(table: TrackTable, splits: Splits) -> dict[str, TrackTable]:
    """Whole tracks per split (``splits.partition``), so neighbours never cross a split boundary."""
    return splits.partition(table)


def write_split_lists(tables: dict[str, TrackTable], directory: Path = SPLITS_DIR) -> dict[str, Path]:
    """Make and write the committed split lists (70/15/15, seed 0) for ``{agent_type: table}``.

    Returns:
        ``{agent_type: path}``.
    """
    directory.mkdir(parents=True, exist_ok=True)
    out = {}
    for kind, table in tables.items():
        path = directory / f"{SPLIT_SPECS[kind].name}.json"
        write_splits(make_splits(table, (0.7, 0.15, 0.15), seed=0), path)
        out[kind] = path
    return out


def drop_copies(windows: Windows, groups: dict[str, str]) -> Windows:
    """Drop the windows that repeat, in another scene of the same group, a window already seen.

    Shifted copies of one recording (:func:`polycheck.splits.scene_groups`) give the same target the same
    motion under another map origin; in the actor frame their windows are equal. A window is a copy when
    an earlier scene (in scene order) of its group has a window of the same track id whose history and
    future agree to 1 cm / 0.01 in sin, cos. Windows of one scene are never compared with each other (a
    car standing at a light gives equal windows that are not copies).

    Args:
        windows: the windows.
        groups: ``{scene_id: group}`` (scenes absent from it are their own group).
    """
    if len(windows) == 0:
        return windows
    seen: dict[tuple[str, str, bytes], str] = {}
    keep = np.ones(len(windows), dtype=bool)
    content = np.round(
        np.concatenate(
            [windows.history.reshape(len(windows), -1), windows.future.reshape(len(windows), -1)], 1
        ),
        2,
    ).astype(np.float32) + np.float32(0.0)  # + 0.0 turns -0.0 into 0.0 so equal values hash equal
    for i in range(len(windows)):
        scene, track_id = windows.keys[int(windows.track[i])]
        key = (groups.get(scene, scene), track_id.split("#")[0], content[i].tobytes())
        first = seen.setdefault(key, scene)
        if first != scene:
            keep[i] = False
    return windows if keep.all() else windows.subset(np.flatnonzero(keep))


def window_counts(windows: dict[str, Windows]) -> dict[str, dict[str, int]]:
    """``{split: {"windows": n, "tracks": n}}`` for reporting how thin a set is."""
    return {name: {"windows": len(w), "tracks": w.n_tracks} for name, w in windows.items()}


def load_table(paths: Iterable[str | Path] | str | Path, agent_type: str) -> TrackTable:
    """Load tracks (any format :func:`polycheck.io.load_tracks` reads), checking ``agent_type`` is there.

    Raises:
        ValueError: no track of that type.
    """
    from polycheck.io import load_tracks

    table = load_tracks(paths)
    kinds = set(table.agent_type.tolist())
    if agent_type not in kinds:
        raise ValueError(f"{paths}: no {agent_type} tracks (found {', '.join(sorted(kinds)) or 'none'})")
    return table


__all__ = [
    "SPLITS_DIR",
    "SPLIT_NAMES",
    "STEP_S",
    "WindowConfig",
    "Windows",
    "drop_copies",
    "load_or_make_splits",
    "load_table",
    "make_windows",
    "split_table",
    "splits_path",
    "write_split_lists",
]
