"""Train / validation / test splits of a track table, by scene, within each location.

Tracks of one scene share their clock and their traffic (the same cars, seen by the same sensor, often in
several CommonRoad files), so a split that put some of a scene's tracks in training and others in test
would leak. The rule here:

- **Shifted copies stay together.** CommonRoad cuts one NGSIM recording into many overlapping scenarios,
  each with its own map origin and clock (``USA_US101-20_1`` and ``USA_US101-25_1`` share 27 moving
  vehicles under the offset (8.497, -11.823) m). :func:`shifted_copies` finds such pairs (the same track id
  and box, at least :data:`COPY_MIN_SAMPLES` consecutive samples whose positions differ by one constant
  offset within :data:`COPY_TOLERANCE_M` while the vehicle travels at least :data:`COPY_MIN_TRAVEL_M`, the
  same offset for at least :data:`COPY_MIN_TRACKS` tracks) and their connected groups are the units of the
  split: a group's scenes all land in one split.
- **Split by group, within each location.** For every location (the part of ``scene_id`` before ``/``)
  the sorted groups (named by their first scene id) are shuffled by a numpy ``Generator`` seeded with
  ``[seed, crc32(location)]`` (so adding a location leaves the others' splits alone) and cut into
  train / val / test with counts proportional to ``fractions`` (largest remainders; every split with a
  non-zero fraction gets at least one group when there are enough). Fractions are fractions of *groups*,
  not of scenes, tracks or rows.
- **Locations with fewer scenes than splits** (the SinD pedestrian recordings: one recording per city,
  kept as one location each) cannot be split by scene without emptying a split. Each scene of such a
  location is split by **time blocks** instead: its tracks are ordered by their first sample time and cut
  into consecutive blocks, train first, then val, then test, with track counts proportional to
  ``fractions``. The cuts are stored as times: a track belongs to the block that contains its first sample
  time. No track is cut in two, but tracks near a cut overlap in time with tracks of the neighbouring block
  (a pedestrian who starts walking just before the cut may share the crossing with one who starts just
  after), which is a weaker separation than by scene; an evaluation should report such locations apart.

:func:`split_scenes` gives the plain ``scene_id -> split`` mapping of the scene-split locations;
:func:`make_splits` gives both parts as a :class:`Splits`, which :func:`write_splits` stores as JSON (so a
split can be committed and reused) and :meth:`Splits.partition` applies to a table.
"""

from __future__ import annotations

import json
import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

import numpy as np

from polycheck.tracks import TrackTable

__all__ = [
    "SPLIT_NAMES",
    "Splits",
    "make_splits",
    "read_splits",
    "scene_groups",
    "shifted_copies",
    "split_scenes",
    "write_splits",
]

SPLIT_NAMES: Final = ("train", "val", "test")
"""The split names, in the order of ``fractions`` (and, for time blocks, in time order)."""

_FORMAT: Final = "polycheck-splits/1"

COPY_MIN_SAMPLES: Final = 10
"""Shortest stretch of samples (of one track id) that can reveal a shifted copy."""
COPY_MIN_TRAVEL_M: Final = 5.0
"""A stretch counts only when the vehicle moves at least this far in it (m): standing cars match anything."""
COPY_TOLERANCE_M: Final = 1e-3
"""Peak-to-peak spread of the position offset over a stretch for it to be one constant offset (m)."""
COPY_MIN_TRACKS: Final = 2
"""Tracks that must show the same offset (to 1 cm) before two scenes are called copies."""


def _check_fractions(fractions: Sequence[float]) -> tuple[float, float, float]:
    values = tuple(float(f) for f in fractions)
    if len(values) != len(SPLIT_NAMES):
        raise ValueError(
            f"fractions: expected {len(SPLIT_NAMES)} values (train, val, test), got {len(values)}"
        )
    for name, value in zip(SPLIT_NAMES, values, strict=True):
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"fractions[{name}] = {value!r}: expected a finite number >= 0")
    if abs(sum(values) - 1.0) > 1e-6:
        raise ValueError(f"fractions = {values}: expected a sum of 1, got {sum(values)!r}")
    return values[0], values[1], values[2]


def _check_seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r}: expected an integer >= 0")
    return int(seed)


def _allocate(n: int, fractions: Sequence[float]) -> list[int]:
    """Split n items into counts proportional to fractions (largest remainders, at least 1 where possible)."""
    raw = [n * f for f in fractions]
    counts = [math.floor(r + 1e-9) for r in raw]
    order = sorted(range(len(raw)), key=lambda i: (-(raw[i] - counts[i]), i))
    for i in order[: n - sum(counts)]:
        counts[i] += 1
    wanted = [i for i, f in enumerate(fractions) if f > 0.0]
    if n >= len(wanted):
        for i in wanted:
            if counts[i] == 0:
                donor = max(range(len(counts)), key=lambda j: (counts[j], -j))
                counts[donor] -= 1
                counts[i] += 1
    return counts


def _location(scene_id: str) -> str:
    return scene_id.partition("/")[0]


@dataclass(frozen=True)
class Splits:
    """A split assignment: whole scenes, and time cuts for the scenes of small locations.

    Attributes:
        scenes: scene id -> split name, for the scenes split whole.
        time_cuts: scene id -> (2,) cut times in seconds for scenes split by time blocks: a track whose first
            sample time is < cut[0] is train, < cut[1] val, otherwise test (``inf`` where a block is empty
            at the end).
        fractions: (train, val, test) fractions it was made with (None: unknown).
        seed: the seed it was made with (None: unknown).
    """

    scenes: Mapping[str, str]
    time_cuts: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    fractions: tuple[float, float, float] | None = None
    seed: int | None = None

    def __post_init__(self) -> None:
        if self.fractions is not None:
            object.__setattr__(self, "fractions", _check_fractions(self.fractions))
        if self.seed is not None:
            object.__setattr__(self, "seed", _check_seed(self.seed))
        for scene, name in self.scenes.items():
            if name not in SPLIT_NAMES:
                raise ValueError(f"scenes[{scene!r}] = {name!r}: expected one of {', '.join(SPLIT_NAMES)}")
        cuts: dict[str, tuple[float, float]] = {}
        for scene, pair in self.time_cuts.items():
            if scene in self.scenes:
                raise ValueError(f"time_cuts[{scene!r}]: the scene is also split whole")
            a, b = (float(v) for v in pair)
            if math.isnan(a) or math.isnan(b) or not a <= b:
                raise ValueError(f"time_cuts[{scene!r}] = {pair!r}: expected two ordered times")
            cuts[scene] = (a, b)
        object.__setattr__(self, "scenes", dict(sorted(self.scenes.items())))
        object.__setattr__(self, "time_cuts", dict(sorted(cuts.items())))

    def split_of(self, scene_id: str, t_first: float) -> str:
        """Return the split of a track of ``scene_id`` whose first sample is at ``t_first`` seconds.

        Raises:
            KeyError: the scene is not in this split assignment.
        """
        if scene_id in self.scenes:
            return self.scenes[scene_id]
        if scene_id in self.time_cuts:
            first_cut, second_cut = self.time_cuts[scene_id]
            return (
                SPLIT_NAMES[0]
                if t_first < first_cut
                else SPLIT_NAMES[1]
                if t_first < second_cut
                else SPLIT_NAMES[2]
            )
        raise KeyError(f"scene {scene_id!r} is not in the split assignment")

    def assign(self, table: TrackTable) -> list[str]:
        """Return the split of every track of ``table``, in the order of :meth:`TrackTable.tracks`.

        Raises:
            KeyError: a scene of the table is not in this split assignment.
        """
        return [self.split_of(track.scene_id, float(track.t[0])) for track in table.iter_tracks()]

    def partition(self, table: TrackTable) -> dict[str, TrackTable]:
        """Split ``table`` into ``{"train": ..., "val": ..., "test": ...}`` (whole tracks).

        Raises:
            KeyError: a scene of the table is not in this split assignment.
        """
        tracks = table.tracks()
        names = self.assign(table)
        return {
            name: TrackTable.from_tracks([tr for tr, n in zip(tracks, names, strict=True) if n == name])
            for name in SPLIT_NAMES
        }


def _copy_offsets(a: np.ndarray, b: np.ndarray) -> list[tuple[float, float]]:
    """Offsets ``a - b`` (m, rounded to 1 cm) of every stretch where ``b`` is ``a`` shifted (any time lag)."""
    na, nb = a.shape[0], b.shape[0]
    if na < COPY_MIN_SAMPLES or nb < COPY_MIN_SAMPLES:
        return []
    # Candidate lags first: a copy's steps equal the original's, and a stretch that travels
    # COPY_MIN_TRAVEL_M has steps of at least 1 cm, so matching b's moving steps against a's
    # leaves a handful of lags to verify instead of every lag.
    da, db = np.diff(a, axis=0), np.diff(b, axis=0)
    moving = np.flatnonzero(np.abs(db).max(axis=1) > 0.01)
    if moving.size == 0:
        return []
    close = (np.abs(da[:, None, :] - db[None, moving, :]).max(axis=2) < 2 * COPY_TOLERANCE_M).nonzero()
    lags = np.unique(close[0] - moving[close[1]])
    out: list[tuple[float, float]] = []
    for lag in lags.tolist():
        i0 = max(0, lag)
        j0 = i0 - lag
        n = min(na - i0, nb - j0)
        if n < COPY_MIN_SAMPLES:
            continue
        d = a[i0 : i0 + n] - b[j0 : j0 + n]
        dev = np.abs(d - d[0]).max(axis=1) < COPY_TOLERANCE_M / 2
        # the longest run of samples on b's first offset: copies may diverge where a file clips a track
        runs = np.flatnonzero(np.diff(np.concatenate([[0], dev.astype(np.int8), [0]])))
        for start, stop in zip(runs[::2].tolist(), runs[1::2].tolist(), strict=True):
            if stop - start < COPY_MIN_SAMPLES:
                continue
            if math.hypot(*(a[i0 + stop - 1] - a[i0 + start])) < COPY_MIN_TRAVEL_M:
                continue
            seg = d[start:stop]
            if float(np.ptp(seg, axis=0).max()) < COPY_TOLERANCE_M:
                out.append((round(float(seg[0, 0]), 2), round(float(seg[0, 1]), 2)))
    return out


def shifted_copies(table: TrackTable) -> list[tuple[str, str, tuple[float, float], int]]:
    """Pairs of scenes of one location that replay the same traffic under a constant map offset.

    Two scenes are copies when at least :data:`COPY_MIN_TRACKS` tracks with the same id and box (length,
    width within 1 mm) contain a stretch of :data:`COPY_MIN_SAMPLES` samples, moving at least
    :data:`COPY_MIN_TRAVEL_M`, whose positions differ from the other scene's by the same constant offset
    (to 1 cm; any time lag: each scenario restarts its clock). Tracks without a yaw are compared the same way.

    Returns:
        ``(scene_a, scene_b, (dx, dy), tracks)`` with ``scene_a < scene_b``: the offset ``a - b`` in metres
        and how many tracks show it, sorted.
    """
    by_scene: dict[str, dict[str, tuple[float, float, np.ndarray]]] = {}
    for track in table.iter_tracks():
        by_scene.setdefault(track.scene_id, {})[track.track_id] = (
            float(track.length),
            float(track.width),
            np.asarray(track.poses, dtype=np.float64)[:, :2],
        )
    by_location: dict[str, list[str]] = {}
    for scene in sorted(by_scene):
        by_location.setdefault(_location(scene), []).append(scene)
    pairs: list[tuple[str, str, tuple[float, float], int]] = []
    for members in by_location.values():
        for i, a in enumerate(members):
            for b in members[i + 1 :]:
                votes: dict[tuple[float, float], set[str]] = {}
                for tid in sorted(set(by_scene[a]) & set(by_scene[b])):
                    la, wa, pa = by_scene[a][tid]
                    lb, wb, pb = by_scene[b][tid]
                    if abs(la - lb) > 1e-3 or abs(wa - wb) > 1e-3:
                        continue
                    for offset in _copy_offsets(pa, pb):
                        votes.setdefault(offset, set()).add(tid)
                if votes:
                    offset, tracks = max(votes.items(), key=lambda kv: (len(kv[1]), kv[0]))
                    if len(tracks) >= COPY_MIN_TRACKS:
                        pairs.append((a, b, offset, len(tracks)))
    return pairs


def scene_groups(table: TrackTable) -> dict[str, str]:
    """``{scene_id: group}``: connected groups of :func:`shifted_copies`, named by their first scene id."""
    parent = {scene: scene for scene in table.scene_ids}

    def find(x: str) -> str:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b, _, _ in shifted_copies(table):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    return {scene: find(scene) for scene in sorted(parent)}


def _first_times(table: TrackTable) -> dict[str, list[float]]:
    result: dict[str, list[float]] = {}
    for track in table.iter_tracks():
        result.setdefault(track.scene_id, []).append(float(track.t[0]))
    return result


def make_splits(table: TrackTable, fractions: Sequence[float] = (0.7, 0.15, 0.15), seed: int = 0) -> Splits:
    """Split the scenes of ``table`` (see the module docstring for the rule).

    Args:
        table: the tracks.
        fractions: (train, val, test), each >= 0, summing to 1.
        seed: seed of the shuffle (an integer >= 0).

    Returns:
        Whole-scene assignments (by groups of shifted copies, :func:`scene_groups`) for locations with at
        least as many groups as non-zero fractions; time cuts for the scenes of the other locations.

    Raises:
        ValueError: bad fractions or seed.
    """
    fracs = _check_fractions(fractions)
    seed_value = _check_seed(seed)
    n_splits = sum(1 for f in fracs if f > 0.0)
    groups = scene_groups(table)
    by_location: dict[str, dict[str, list[str]]] = {}
    for scene, group in groups.items():
        by_location.setdefault(_location(scene), {}).setdefault(group, []).append(scene)
    scenes: dict[str, str] = {}
    time_cuts: dict[str, tuple[float, float]] = {}
    first_times = _first_times(table)
    for location, location_groups in sorted(by_location.items()):
        names = sorted(location_groups)
        if len(names) >= n_splits:
            rng = np.random.default_rng([seed_value, zlib.crc32(location.encode("utf-8"))])
            order = rng.permutation(len(names))
            counts = _allocate(len(names), fracs)
            bounds = np.cumsum([0, *counts])
            for k, name in enumerate(SPLIT_NAMES):
                for i in order[bounds[k] : bounds[k + 1]]:
                    for scene in location_groups[names[int(i)]]:
                        scenes[scene] = name
            continue
        for scene in sorted(s for members in location_groups.values() for s in members):
            starts = sorted(first_times[scene])
            counts = _allocate(len(starts), fracs)
            first = counts[0]
            second = counts[0] + counts[1]
            cut_a = starts[first] if first < len(starts) else math.inf
            cut_b = starts[second] if second < len(starts) else math.inf
            time_cuts[scene] = (cut_a, cut_b)
    return Splits(scenes=scenes, time_cuts=time_cuts, fractions=fracs, seed=seed_value)


def split_scenes(
    table: TrackTable, fractions: Sequence[float] = (0.7, 0.15, 0.15), seed: int = 0
) -> dict[str, str]:
    """Assign whole scenes to "train" / "val" / "test", within each location, deterministically.

    Scenes of locations with fewer scenes than non-zero fractions are absent from the result: they are
    split by time blocks, see :func:`make_splits` and the module docstring.

    Args:
        table: the tracks.
        fractions: (train, val, test) fractions of each location's scenes, each >= 0, summing to 1.
        seed: seed of the shuffle.

    Returns:
        ``{scene_id: split name}``, sorted by scene id.
    """
    return dict(make_splits(table, fractions, seed).scenes)


def _json_time(value: float) -> float | None:
    return None if math.isinf(value) else value


def write_splits(splits: Splits | Mapping[str, str], path: str | Path) -> None:
    """Write a split assignment as JSON (sorted, one scene per line, stable for version control).

    Args:
        splits: a :class:`Splits`, or a plain ``{scene_id: split}`` mapping (from :func:`split_scenes`).
        path: the output file.
    """
    if not isinstance(splits, Splits):
        splits = Splits(scenes=dict(splits))
    document = {
        "format": _FORMAT,
        "fractions": None if splits.fractions is None else list(splits.fractions),
        "seed": splits.seed,
        "scenes": dict(splits.scenes),
        "time_cuts": {s: [_json_time(a), _json_time(b)] for s, (a, b) in splits.time_cuts.items()},
    }
    text = json.dumps(document, indent=1, sort_keys=False, allow_nan=False)
    Path(path).write_text(text + "\n", encoding="utf-8")


def read_splits(path: str | Path) -> Splits:
    """Read a split assignment written by :func:`write_splits`.

    Raises:
        ValueError: the file is not a split assignment, or holds bad values.
    """
    document = json.loads(Path(path).read_text(encoding="utf-8"))
    if not isinstance(document, dict) or document.get("format") != _FORMAT:
        raise ValueError(f"{path}: not a polycheck split file (expected format {_FORMAT!r})")
    fractions = document.get("fractions")
    cuts: dict[str, tuple[float, float]] = {}
    for scene, pair in (document.get("time_cuts") or {}).items():
        if not isinstance(pair, list) or len(pair) != 2:
            raise ValueError(f"{path}: time_cuts[{scene!r}] = {pair!r}: expected two times")
        a, b = (math.inf if v is None else float(v) for v in pair)
        cuts[scene] = (a, b)
    return Splits(
        scenes=dict(document.get("scenes") or {}),
        time_cuts=cuts,
        fractions=None if fractions is None else _check_fractions(fractions),
        seed=document.get("seed"),
    )
