"""Import CommonRoad XML scenarios (``.xml``, ``.xml.gz``; versions 2018b and 2020a) into track tables.

Only the standard library is used (``xml.etree.ElementTree.iterparse``; the map is skipped element by
element). From every dynamic obstacle we read its ``type``, its ``shape`` (rectangle length/width; a circle
of radius r becomes a 2r x 2r box: SinD's pedestrians, r = 0.35 m, become 0.7 x 0.7 m) and its states: the
``initialState`` followed by the ``trajectory`` states, each with ``time/exact`` (an integer time step),
``position/point/x|y``, ``orientation/exact`` and, when present, ``velocity/exact``. A state's time is its
time step times the root's ``timeStepSize``.

Obstacles that carry an ``occupancySet`` (set-based predictions, as in the NGSIM ``*_S-1`` files) instead
of a trajectory are skipped, and so is a file that has nothing else; :class:`CommonRoadImport` lists them.

Scenes and de-duplication (ordinary scenario files)
----------------------------------------------------
CommonRoad ships several configurations of one recording (``USA_US101-2_1``/``2_2``/``2_3``;
``USA_Lanker-1_13`` and ``USA_Lanker-1_18`` are the same traffic); they repeat the same obstacles. A *scene*
is a connected group of files: two files belong to one scene when they share an identical obstacle state
sequence (same type, shape, time steps, positions and orientations, compared as float64 values, so "-2" and
"-2.0" are equal; velocities are not compared). Within a scene every distinct sequence becomes one track,
kept under the obstacle id it has in the first file (files in name order, obstacles in file order) where
it occurs. When two different sequences of one scene carry the same obstacle id, the first keeps the plain
id and the later ones become ``"<id>#2"``, ``"<id>#3"``, ... The scene id is
``"<location>/<name>"``: the location is the file's folder name (``US101``, ``Lankershim``, ``Peachtree``)
and the name is the scene's lexicographically first file name without its extension and without a
trailing configuration suffix such as ``_T-1`` or ``_S-1`` (``"US101/USA_US101-2_1"``). Splits must be by
scene (:mod:`polycheck.splits`), never by file.

SinD windows (``CHN_SIND-<recording>_<start>_T-<end>``)
--------------------------------------------------------
The CommonRoad SinD files are consecutive windows of one recording whose obstacle ids persist across
windows; they are stitched into one scene per recording, ``"SinD-Tianjin/8_3_1"`` (the CommonRoad SinD
converter only has SinD's Tianjin map, and Tianjin recordings are the ones named ``<month>_<day>_<n>``). What
the files show (recording 8_3_1, 15 windows):

- Each window has local time steps 0..75, but one step is **five** SinD frames, not the declared
  ``timeStepSize`` of 0.1 s: positions advance by 5.0 times ``velocity x 0.1 s`` for every agent type (median
  over moving states; pedestrians then walk at 1.2 m/s, not 6 m/s). The converter downsampled the 10 Hz
  recording by 5 (:data:`SIND_DOWNSAMPLE`) and kept the 10 Hz time step in the header. We therefore time a
  step at ``SIND_DOWNSAMPLE x timeStepSize`` = 0.5 s; :attr:`CommonRoadImport.speed_ratio` reports the check.
- Windows do not overlap: although ``..._1_T-75`` and ``..._75_T-150`` suggest a shared step, the first
  state of a window lies one frame (0.1 s) after the last state of the previous one. (For the 62 moving
  agents that cross a boundary, extrapolating the last state by one frame misses the next window's first
  state by 2 cm median, 6 cm at the 90th percentile; taking the two states as simultaneous misses by 31 cm
  median. Only standing agents have equal states there.) Window k thus starts at frame
  ``k x (75 x 5 + 1) = 376 k``, and ``<start>`` in the benchmark id is ``floor(376 k / 5)`` (1 for k = 0).
  A state at local step j of window k is at frame ``376 k + 5 j``, time ``frame x timeStepSize``, so a
  stitched track steps 0.5 s, with one 0.1 s step at each window boundary. Should two windows give an
  obstacle the same frame, the states must agree and are kept once.
- An obstacle missing from a window in between (a parked car absent from three windows, a car absent from
  one) is split at the gap: the pieces after the first are ``"<id>#2"``, ... (so nothing is interpolated
  across a hole).
- Pedestrians' ``orientation`` is the direction of their velocity, written 0.0 whenever the pedestrian
  stands still (39 % of their states in 8_3_1): it is not a body heading, so pedestrians get yaw NaN, as in
  the rest of the track format, unless ``keep_pedestrian_orientation=True``.

Errors are :class:`polycheck.errors.DataError` with the file, an element path relative to the root such
as ``"dynamicObstacle[id=500]/trajectory/state[3]/position"`` (state indices count from 1 within
``<trajectory>``, as in XPath), and the reason: a missing element or attribute, text that is not a number,
a non-finite number, a time step that does not increase, an unsupported shape, malformed or truncated XML.
"""

from __future__ import annotations

import gzip
import itertools
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from io import BufferedReader
from pathlib import Path
from typing import Final

import numpy as np

from polycheck._typing import NDArrayFloat, NDArrayInt
from polycheck._validation import readonly
from polycheck.errors import DataError
from polycheck.tracks import Track, TrackTable, agent_type_of

__all__ = [
    "SIND_CITY",
    "SIND_DOWNSAMPLE",
    "CommonRoadFile",
    "CommonRoadImport",
    "RawObstacle",
    "find_commonroad_files",
    "import_commonroad",
    "load_commonroad",
    "read_commonroad_file",
    "scene_name_of",
]

SIND_DOWNSAMPLE: Final = 5
"""SinD frames per time step in the CommonRoad SinD windows (see the module docstring)."""

SIND_CITY: Final = "Tianjin"
"""The city of the CommonRoad SinD recordings (the converter ships SinD's Tianjin map only)."""

_SIND_BENCHMARK: Final = re.compile(r"^CHN_SIND-(\d+)_(\d+)_T-(\d+)$")
_CONFIG_SUFFIX: Final = re.compile(r"_[A-Z]-\d+$")
_OBSTACLE_TAGS: Final = ("dynamicObstacle", "obstacle")


@dataclass(frozen=True, eq=False)
class RawObstacle:
    """One dynamic obstacle as written in a CommonRoad file.

    Attributes:
        obstacle_id: the ``id`` attribute.
        raw_type: the ``type`` text (e.g. ``"car"``, ``"pedestrian"``).
        shape: ``"rectangle"`` or ``"circle"``.
        length: box length in metres (a circle's diameter).
        width: box width in metres (a circle's diameter).
        time_steps: (K,) integer time steps, strictly increasing (initial state first).
        poses: (K, 3) [x, y, orientation] in metres and radians, as written.
        velocity: (K,) speed in m/s as written (NaN where a state has none).
    """

    obstacle_id: str
    raw_type: str
    shape: str
    length: float
    width: float
    time_steps: NDArrayInt
    poses: NDArrayFloat
    velocity: NDArrayFloat

    def identity(self, time_step_size: float) -> tuple[object, ...]:
        """Return the key deciding "same obstacle sequence": type, shape, times, positions, orientations."""
        return (
            self.raw_type,
            self.shape,
            self.length,
            self.width,
            time_step_size,
            self.time_steps.tobytes(),
            (self.poses + 0.0).tobytes(),  # + 0.0 turns -0.0 into 0.0
        )


@dataclass(frozen=True)
class CommonRoadFile:
    """The dynamic obstacles of one CommonRoad file.

    Attributes:
        path: the file.
        benchmark_id: the root's ``benchmarkID`` (the file name without extension when absent).
        version: the root's ``commonRoadVersion`` ("" when absent).
        time_step_size: seconds per time step, from the root's ``timeStepSize``.
        obstacles: the obstacles with a trajectory (or only an initial state), in file order.
        skipped: ``(obstacle id, reason)`` of the obstacles left out (occupancy sets).
    """

    path: str
    benchmark_id: str
    version: str
    time_step_size: float
    obstacles: tuple[RawObstacle, ...]
    skipped: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class CommonRoadImport:
    """The result of :func:`import_commonroad`: the track table and what was done to get it.

    Attributes:
        table: the tracks.
        scenes: scene id -> names of the files it was built from.
        skipped_files: ``(file, reason)`` of files that gave no track (e.g. occupancy-set files).
        obstacles_read: obstacles with states read from all files (with repeats across files).
        duplicates_removed: obstacle sequences dropped because another file of the scene had them.
        renamed: ``(scene id, obstacle id, track id)`` where an id was made unique with ``#n``.
        skipped_obstacles: obstacles left out because they carry an occupancy set.
        speed_ratio: scene id -> median over moving states (speed > 0.5 m/s) of displacement per step over
            ``velocity x step``; about 1 when the time base is right.
    """

    table: TrackTable
    scenes: dict[str, tuple[str, ...]]
    skipped_files: tuple[tuple[str, str], ...]
    obstacles_read: int
    duplicates_removed: int
    renamed: tuple[tuple[str, str, str], ...]
    skipped_obstacles: int
    speed_ratio: dict[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        """Render a short printable report."""
        n_files = sum(len(files) for files in self.scenes.values())
        lines = [
            f"CommonRoad: {n_files} files -> {len(self.scenes)} scenes, {self.table.n_tracks} tracks "
            f"({self.obstacles_read} obstacle sequences read, {self.duplicates_removed} duplicates removed, "
            f"{len(self.renamed)} ids made unique)",
        ]
        for path, reason in self.skipped_files:
            lines.append(f"  skipped {Path(path).name}: {reason}")
        odd = {s: r for s, r in self.speed_ratio.items() if not 0.8 <= r <= 1.25}
        for scene, ratio in sorted(odd.items()):
            lines.append(f"  warning: {scene}: displacement / (velocity x step) = {ratio:.2f}, expected ~1")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------- reading


def _open(path: Path) -> gzip.GzipFile | BufferedReader:
    if path.name.lower().endswith(".gz"):
        return gzip.GzipFile(path, "rb")
    return open(path, "rb")


def _label(tag: str, elem: ET.Element, index: int | None) -> str:
    if tag in _OBSTACLE_TAGS:
        oid = elem.get("id")
        return f"{tag}[id={oid}]" if oid is not None else f"{tag}[{index}]"
    if tag == "state" and index is not None:
        return f"state[{index}]"
    return tag


def read_commonroad_file(path: str | Path) -> CommonRoadFile:
    """Read the dynamic obstacles of one CommonRoad file (``.xml`` or ``.xml.gz``).

    Args:
        path: the file.

    Returns:
        Its obstacles with their raw states, and the obstacles skipped.

    Raises:
        DataError: the file is malformed (see the module docstring).
        FileNotFoundError: no such file.
    """
    source = Path(path)
    name = str(source)
    stack: list[str] = []
    counts: list[dict[str, int]] = [{}]
    obstacles: list[RawObstacle] = []
    skipped: list[tuple[str, str]] = []
    root: ET.Element | None = None
    time_step_size = math.nan
    try:
        with _open(source) as handle:
            for event, elem in ET.iterparse(handle, events=("start", "end")):
                tag = elem.tag
                if event == "start":
                    index = counts[-1].get(tag, 0) + 1
                    counts[-1][tag] = index
                    depth = len(stack)
                    if depth == 0:
                        root = elem
                        if tag != "commonRoad":
                            raise DataError(name, tag, "root element is not <commonRoad>")
                        time_step_size = _time_step_size(name, elem)
                    stack.append(
                        _label(tag, elem, index if tag in _OBSTACLE_TAGS or tag == "state" else None)
                    )
                    counts.append({})
                    continue
                counts.pop()
                stack.pop()
                if len(stack) == 1:  # a child of the root is complete
                    if tag in _OBSTACLE_TAGS:
                        label = _label(tag, elem, counts[-1][tag])
                        parsed = _obstacle(name, label, elem)
                        if isinstance(parsed, RawObstacle):
                            obstacles.append(parsed)
                        elif parsed is not None:
                            skipped.append(parsed)
                    elem.clear()
    except ET.ParseError as exc:
        where = "/".join(stack[1:]) or "commonRoad"
        raise DataError(name, where, f"malformed or truncated XML: {exc}") from None
    except (EOFError, gzip.BadGzipFile, OSError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        where = "/".join(stack[1:]) or "commonRoad"
        raise DataError(name, where, f"cannot read the file (truncated or corrupt?): {exc}") from None
    if root is None:
        raise DataError(name, "commonRoad", "no root element")
    benchmark = root.get("benchmarkID") or _strip_extension(source.name)
    return CommonRoadFile(
        path=name,
        benchmark_id=benchmark,
        version=root.get("commonRoadVersion", ""),
        time_step_size=time_step_size,
        obstacles=tuple(obstacles),
        skipped=tuple(skipped),
    )


def _time_step_size(name: str, root: ET.Element) -> float:
    text = root.get("timeStepSize")
    if text is None:
        raise DataError(name, "commonRoad@timeStepSize", "missing attribute")
    value = _to_float(name, "commonRoad@timeStepSize", text)
    if not value > 0.0:
        raise DataError(name, "commonRoad@timeStepSize", f"{text!r}: expected a number > 0")
    return value


def _to_float(name: str, where: str, text: str | None) -> float:
    if text is None or not text.strip():
        raise DataError(name, where, "empty: expected a number")
    try:
        value = float(text)
    except ValueError:
        raise DataError(name, where, f"{text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise DataError(name, where, f"{text.strip()!r}: expected a finite number")
    return value


def _child(name: str, where: str, parent: ET.Element, tag: str) -> ET.Element:
    found = parent.find(tag)
    if found is None:
        raise DataError(name, f"{where}/{tag}" if where else tag, "missing element")
    return found


def _number(name: str, where: str, parent: ET.Element, path: str) -> float:
    node = parent
    walked = where
    for part in path.split("/"):
        node = _child(name, walked, node, part)
        walked = f"{walked}/{part}"
    return _to_float(name, walked, node.text)


def _obstacle(name: str, label: str, elem: ET.Element) -> RawObstacle | tuple[str, str] | None:
    if elem.tag == "obstacle":  # 2018b: <obstacle><role>dynamic|static</role>...
        role = (elem.findtext("role") or "").strip()
        if role != "dynamic":
            return None
    oid = elem.get("id")
    if oid is None or not oid.strip():
        raise DataError(name, label, "missing attribute 'id'")
    raw_type = (_child(name, label, elem, "type").text or "").strip()
    if not raw_type:
        raise DataError(name, f"{label}/type", "empty obstacle type")
    shape_kind, length, width = _shape(name, label, _child(name, label, elem, "shape"))
    initial = _child(name, label, elem, "initialState")
    trajectory = elem.find("trajectory")
    if trajectory is None and elem.find("occupancySet") is not None:
        return (oid, "occupancySet instead of a trajectory (set-based prediction)")
    states: list[tuple[str, ET.Element]] = [(f"{label}/initialState", initial)]
    if trajectory is not None:
        states += [
            (f"{label}/trajectory/state[{i}]", s) for i, s in enumerate(trajectory.findall("state"), 1)
        ]
    k = len(states)
    steps = np.empty(k, dtype=np.int64)
    poses = np.empty((k, 3), dtype=np.float64)
    velocity = np.full(k, np.nan, dtype=np.float64)
    for i, (where, state) in enumerate(states):
        step = _number(name, where, state, "time/exact")
        if step != int(step):
            raise DataError(name, f"{where}/time/exact", f"{step!r}: expected an integer time step")
        steps[i] = int(step)
        if i and steps[i] <= steps[i - 1]:
            raise DataError(
                name,
                f"{where}/time",
                f"time step {steps[i]} does not increase (previous state: {steps[i - 1]})",
            )
        point = _child(name, f"{where}/position", _child(name, where, state, "position"), "point")
        poses[i, 0] = _number(name, f"{where}/position/point", point, "x")
        poses[i, 1] = _number(name, f"{where}/position/point", point, "y")
        poses[i, 2] = _number(name, where, state, "orientation/exact")
        speed = state.find("velocity/exact")
        if speed is not None:
            velocity[i] = _to_float(name, f"{where}/velocity/exact", speed.text)
    return RawObstacle(
        obstacle_id=oid.strip(),
        raw_type=raw_type,
        shape=shape_kind,
        length=length,
        width=width,
        time_steps=_readonly_int(steps),
        poses=readonly(poses),
        velocity=readonly(velocity),
    )


def _readonly_int(array: NDArrayInt) -> NDArrayInt:
    view: NDArrayInt = array.view()
    view.flags.writeable = False
    return view


def _shape(name: str, label: str, shape: ET.Element) -> tuple[str, float, float]:
    where = f"{label}/shape"
    children = list(shape)
    if not children:
        raise DataError(name, where, "empty shape")
    first = children[0]
    if first.tag == "rectangle":
        length = _number(name, f"{where}/rectangle", first, "length")
        width = _number(name, f"{where}/rectangle", first, "width")
        if not (length > 0.0 and width > 0.0):
            raise DataError(name, f"{where}/rectangle", f"length {length!r}, width {width!r}: expected > 0")
        return "rectangle", length, width
    if first.tag == "circle":
        radius = _number(name, f"{where}/circle", first, "radius")
        if not radius > 0.0:
            raise DataError(name, f"{where}/circle/radius", f"{radius!r}: expected > 0")
        return "circle", 2.0 * radius, 2.0 * radius
    raise DataError(name, f"{where}/{first.tag}", "unsupported shape (expected a rectangle or a circle)")


# ------------------------------------------------------------------------------------------- importing


def _strip_extension(file_name: str) -> str:
    for suffix in (".xml.gz", ".xml"):
        if file_name.lower().endswith(suffix):
            file_name = file_name[: -len(suffix)]
            break
    if file_name.endswith(".cr"):
        file_name = file_name[:-3]
    return file_name


def scene_name_of(file_name: str) -> str:
    """Return the scene name a file gives: no extension, no configuration suffix.

    ``USA_US101-2_1_T-1.xml.gz`` -> ``USA_US101-2_1``.
    """
    return _CONFIG_SUFFIX.sub("", _strip_extension(Path(file_name).name))


def find_commonroad_files(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """List the CommonRoad files among ``paths``, sorted, without repeats.

    Files are taken as given; folders are searched recursively for ``*.xml`` and ``*.xml.gz``.

    Raises:
        FileNotFoundError: a path does not exist.
    """
    items = [paths] if isinstance(paths, (str, Path)) else list(paths)
    found: set[Path] = set()
    for item in items:
        p = Path(item)
        if p.is_dir():
            found.update(
                q for q in p.rglob("*") if q.is_file() and q.name.lower().endswith((".xml", ".xml.gz"))
            )
        elif p.is_file():
            found.add(p)
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    return sorted(found)


def _times(steps: NDArrayInt, step_seconds: float) -> NDArrayFloat:
    return np.round(steps.astype(np.float64) * step_seconds, 9)


def _yaw(raw: RawObstacle, agent_type: str, keep_pedestrian_orientation: bool) -> NDArrayFloat:
    if agent_type == "pedestrian" and not keep_pedestrian_orientation:
        return np.full(raw.poses.shape[0], np.nan)
    return raw.poses[:, 2]


def _speed_ratio(pieces: Sequence[tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat]]) -> float:
    """Median of |displacement| / (speed x dt) over moving steps; pieces are (t, xy, speed)."""
    ratios: list[NDArrayFloat] = []
    for t, xy, speed in pieces:
        if t.size < 2:
            continue
        dt = np.diff(t)
        disp = np.hypot(*np.diff(xy, axis=0).T)
        v = speed[1:]
        moving = np.isfinite(v) & (v > 0.5)
        if moving.any():
            ratios.append(disp[moving] / (v[moving] * dt[moving]))
    if not ratios:
        return math.nan
    return float(np.median(np.concatenate(ratios)))


class _Disjoint:
    def __init__(self, items: Iterable[str]) -> None:
        self.parent = {item: item for item in items}

    def find(self, item: str) -> str:
        root = item
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[item] != root:
            self.parent[item], item = root, self.parent[item]
        return root

    def union(self, a: str, b: str) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb)] = min(ra, rb)


def _unique_id(oid: str, used: set[str]) -> str:
    if oid not in used:
        return oid
    n = 2
    while f"{oid}#{n}" in used:
        n += 1
    return f"{oid}#{n}"


def _scenario_tracks(
    files: Sequence[CommonRoadFile], keep_pedestrian_orientation: bool
) -> tuple[list[Track], dict[str, tuple[str, ...]], int, list[tuple[str, str, str]], dict[str, float]]:
    by_name = {f.path: f for f in files}
    disjoint = _Disjoint(by_name)
    first_file: dict[tuple[object, ...], str] = {}
    for f in files:
        for raw in f.obstacles:
            key = raw.identity(f.time_step_size)
            if key in first_file:
                disjoint.union(first_file[key], f.path)
            else:
                first_file[key] = f.path
    groups: dict[str, list[CommonRoadFile]] = {}
    for f in files:
        groups.setdefault(disjoint.find(f.path), []).append(f)
    tracks: list[Track] = []
    scenes: dict[str, tuple[str, ...]] = {}
    renamed: list[tuple[str, str, str]] = []
    speed_ratio: dict[str, float] = {}
    duplicates = 0
    for members in groups.values():
        members.sort(key=lambda f: Path(f.path).name)
        first = Path(members[0].path)
        scene_id = f"{first.parent.name or 'unknown'}/{scene_name_of(first.name)}"
        if scene_id in scenes:
            raise DataError(members[0].path, "", f"two different scenes would both be named {scene_id!r}")
        scenes[scene_id] = tuple(Path(f.path).name for f in members)
        seen: set[tuple[object, ...]] = set()
        used: set[str] = set()
        pieces = []
        for f in members:
            for raw in f.obstacles:
                key = raw.identity(f.time_step_size)
                if key in seen:
                    duplicates += 1
                    continue
                seen.add(key)
                track_id = _unique_id(raw.obstacle_id, used)
                used.add(track_id)
                if track_id != raw.obstacle_id:
                    renamed.append((scene_id, raw.obstacle_id, track_id))
                agent_type = agent_type_of(raw.raw_type)
                t = _times(raw.time_steps, f.time_step_size)
                poses = np.column_stack(
                    [raw.poses[:, :2], _yaw(raw, agent_type, keep_pedestrian_orientation)]
                )
                tracks.append(Track(scene_id, track_id, agent_type, t, poses, raw.length, raw.width))
                pieces.append((t, raw.poses[:, :2], raw.velocity))
        speed_ratio[scene_id] = _speed_ratio(pieces)
    return tracks, scenes, duplicates, renamed, speed_ratio


def _sind_recording_name(digits: str) -> str:
    return "_".join(digits) if len(digits) == 3 else digits


def _sind_tracks(
    files: Sequence[CommonRoadFile], keep_pedestrian_orientation: bool, downsample: int
) -> tuple[list[Track], dict[str, tuple[str, ...]], list[tuple[str, str, str]], dict[str, float]]:
    recordings: dict[str, list[tuple[int, CommonRoadFile]]] = {}
    for f in files:
        match = _SIND_BENCHMARK.match(f.benchmark_id)
        assert match is not None
        recordings.setdefault(match.group(1), []).append((int(match.group(2)), f))
    tracks: list[Track] = []
    scenes: dict[str, tuple[str, ...]] = {}
    renamed: list[tuple[str, str, str]] = []
    speed_ratio: dict[str, float] = {}
    for digits, windows in sorted(recordings.items()):
        windows.sort(key=lambda item: item[0])
        scene_id = f"SinD-{SIND_CITY}/{_sind_recording_name(digits)}"
        scenes[scene_id] = tuple(Path(f.path).name for _, f in windows)
        steps_per_window = max(
            (int(raw.time_steps[-1]) for _, f in windows for raw in f.obstacles), default=0
        )
        frames_per_window = steps_per_window * downsample + 1
        # obstacle id -> list of (frame, pose, velocity, shape key, raw type, file)
        states: dict[str, list[tuple[int, NDArrayFloat, float, tuple[str, float, float], str, str]]] = {}
        window_of: dict[int, str] = {}
        dt = windows[0][1].time_step_size
        for start, f in windows:
            k = round(start * downsample / frames_per_window)
            expected = 1 if k == 0 else (k * frames_per_window) // downsample
            if start != expected and not (k == 0 and start == 0):
                raise DataError(
                    f.path,
                    "commonRoad@benchmarkID",
                    f"window start {start} is not on the grid of {frames_per_window}-frame windows "
                    f"(expected {expected} for window {k})",
                )
            if k in window_of:
                raise DataError(f.path, "commonRoad@benchmarkID", f"same window as {window_of[k]}")
            if f.time_step_size != dt:
                raise DataError(f.path, "commonRoad@timeStepSize", f"{f.time_step_size} differs from {dt}")
            window_of[k] = f.path
            for raw in f.obstacles:
                if raw.time_steps[0] < 0:
                    raise DataError(f.path, f"dynamicObstacle[id={raw.obstacle_id}]", "negative time step")
                shape = (raw.shape, raw.length, raw.width)
                frames = k * frames_per_window + downsample * raw.time_steps
                bucket = states.setdefault(raw.obstacle_id, [])
                for i in range(raw.time_steps.size):
                    bucket.append(
                        (int(frames[i]), raw.poses[i], float(raw.velocity[i]), shape, raw.raw_type, f.path)
                    )
        pieces_for_ratio = []
        for oid in sorted(states):
            rows = sorted(states[oid], key=lambda r: r[0])
            merged: list[tuple[int, NDArrayFloat, float, tuple[str, float, float], str, str]] = []
            for row in rows:
                if merged and merged[-1][0] == row[0]:
                    prev = merged[-1]
                    if not (np.array_equal(prev[1], row[1]) and prev[3] == row[3] and prev[4] == row[4]):
                        raise DataError(
                            row[5],
                            f"dynamicObstacle[id={oid}]",
                            f"overlaps {Path(prev[5]).name} at frame {row[0]} with a different state",
                        )
                    continue
                merged.append(row)
            # split at gaps (a missing window or step) and where the type or shape changes
            cuts = [0]
            for i in range(1, len(merged)):
                gap = merged[i][0] - merged[i - 1][0] > downsample
                if gap or merged[i][3] != merged[i - 1][3] or merged[i][4] != merged[i - 1][4]:
                    cuts.append(i)
            cuts.append(len(merged))
            used: set[str] = set()
            for a, b in itertools.pairwise(cuts):
                part = merged[a:b]
                track_id = _unique_id(oid, used)
                used.add(track_id)
                if track_id != oid:
                    renamed.append((scene_id, oid, track_id))
                _, length, width = part[0][3]
                agent_type = agent_type_of(part[0][4])
                frames = np.array([r[0] for r in part], dtype=np.int64)
                poses = np.array([r[1] for r in part], dtype=np.float64)
                if agent_type == "pedestrian" and not keep_pedestrian_orientation:
                    poses[:, 2] = np.nan
                t = _times(frames, dt)
                tracks.append(Track(scene_id, track_id, agent_type, t, poses, length, width))
                pieces_for_ratio.append((t, poses[:, :2], np.array([r[2] for r in part])))
        speed_ratio[scene_id] = _speed_ratio(pieces_for_ratio)
    return tracks, scenes, renamed, speed_ratio


def import_commonroad(
    paths: str | Path | Iterable[str | Path],
    *,
    keep_pedestrian_orientation: bool = False,
    sind_downsample: int = SIND_DOWNSAMPLE,
) -> CommonRoadImport:
    """Read CommonRoad files, group them into scenes, de-duplicate, stitch SinD windows.

    Args:
        paths: files and folders (searched recursively for ``*.xml`` and ``*.xml.gz``).
        keep_pedestrian_orientation: keep the files' pedestrian orientation instead of NaN.
        sind_downsample: SinD frames per time step of the SinD window files.

    Returns:
        The track table and a report (scenes, skipped files, duplicates, renamed ids, speed check).

    Raises:
        DataError: a malformed file or inconsistent SinD windows.
        FileNotFoundError: a path does not exist.
        ValueError: no CommonRoad file was found.
    """
    if isinstance(sind_downsample, bool) or not isinstance(sind_downsample, int) or sind_downsample < 1:
        raise ValueError(f"sind_downsample = {sind_downsample!r}: expected an integer >= 1")
    file_paths = find_commonroad_files(paths)
    if not file_paths:
        raise ValueError(f"no CommonRoad file (*.xml, *.xml.gz) in {paths!r}")
    ordinary: list[CommonRoadFile] = []
    sind: list[CommonRoadFile] = []
    skipped_files: list[tuple[str, str]] = []
    obstacles_read = 0
    skipped_obstacles = 0
    for p in file_paths:
        f = read_commonroad_file(p)
        skipped_obstacles += len(f.skipped)
        obstacles_read += len(f.obstacles)
        if not f.obstacles:
            reason = (
                f"all {len(f.skipped)} dynamic obstacles carry an occupancySet instead of a trajectory"
                if f.skipped
                else "no dynamic obstacle"
            )
            skipped_files.append((f.path, reason))
            continue
        (sind if _SIND_BENCHMARK.match(f.benchmark_id) else ordinary).append(f)
    tracks, scenes, duplicates, renamed, ratios = _scenario_tracks(ordinary, keep_pedestrian_orientation)
    s_tracks, s_scenes, s_renamed, s_ratios = _sind_tracks(sind, keep_pedestrian_orientation, sind_downsample)
    clash = set(scenes) & set(s_scenes)
    if clash:
        raise ValueError(f"scene ids from ordinary files and SinD windows clash: {sorted(clash)}")
    return CommonRoadImport(
        table=TrackTable.from_tracks([*tracks, *s_tracks]),
        scenes=dict(sorted({**scenes, **s_scenes}.items())),
        skipped_files=tuple(skipped_files),
        obstacles_read=obstacles_read,
        duplicates_removed=duplicates,
        renamed=tuple(renamed + s_renamed),
        skipped_obstacles=skipped_obstacles,
        speed_ratio=dict(sorted({**ratios, **s_ratios}.items())),
    )


def load_commonroad(
    paths: str | Path | Iterable[str | Path],
    *,
    keep_pedestrian_orientation: bool = False,
    sind_downsample: int = SIND_DOWNSAMPLE,
) -> TrackTable:
    """Read, group into scenes, de-duplicate and stitch like :func:`import_commonroad`; return the table."""
    return import_commonroad(
        paths, keep_pedestrian_orientation=keep_pedestrian_orientation, sind_downsample=sind_downsample
    ).table
