"""Track tables: the one on-disk format for real trajectories, and its value objects.

Every importer (:mod:`polycheck.io.commonroad`, :mod:`polycheck.io.sind`) produces a :class:`TrackTable`;
every study reads one. This docstring is the format's documentation.

The format
----------
A track table is a table with exactly these nine columns, one row per sample of one agent:

=============  ======  =====================================================================================
column         type    meaning
=============  ======  =====================================================================================
``scene_id``   string  ``"<location>/<scene name>"``, e.g. ``"US101/USA_US101-10_1"``,
                       ``"Lankershim/USA_Lanker-1_13"``, ``"SinD-Tianjin/8_3_1"``,
                       ``"SinD-Changchun/changchun_pudong_507_009"``. The location is the part before the
                       first ``/`` (a road site: data from one location share a map); the scene is a span of
                       one recording whose tracks share a clock. Splits are made by scene, never by file.
``track_id``   string  the agent's id, unique within its scene (e.g. ``"500"``, ``"500#2"``, ``"P12"``).
``agent_type`` string  ``vehicle``, ``bicyclist``, ``pedestrian`` or ``other``; see :func:`agent_type_of`.
``t``          float   time in seconds on the scene's clock; strictly increasing within a track.
                       Steps need not be uniform (SinD steps 100.1 ms).
``x``, ``y``   float   centre of the agent's box in metres, in the scene's map frame; finite.
``yaw``        float   heading of the box in radians, counter-clockwise from +x; finite, or NaN for every
                       sample of a track whose heading is unknown (pedestrians).
``length``     float   box length along the heading, metres, > 0; constant within a track.
``width``      float   box width, metres, > 0; constant within a track. Pedestrians are 0.7 x 0.7 m
                       (:data:`PEDESTRIAN_EXTENT`: SinD's pedestrian circle of radius 0.35 m).
=============  ======  =====================================================================================

The rows of one track (one ``(scene_id, track_id)`` pair) are contiguous and ordered by ``t``. Tables
built here are in canonical order: by ``scene_id``, then ``track_id`` (string order), then ``t``.

Files
-----
- CSV (``.csv``, or gzip-compressed ``.csv.gz``): UTF-8, a header row naming the nine columns (in any
  order; the writer uses the order above), one record per row. Floats are written with Python's
  ``repr``, so reading a written file gives back exactly the same float64 values; NaN is written ``nan``
  (an empty ``yaw`` field also reads as NaN). The writer's gzip stream has no timestamp or file name, so
  the same table gives the same bytes.
- Parquet (``.parquet``): the same columns, strings as ``string`` and floats as ``double``; needs pyarrow
  (``pip install 'polycheck[parquet]'``).

Reading errors are :class:`polycheck.errors.DataError` naming the file, the record (``"row N"``, counting
data rows from 1, the header excluded) or the column (``"column X"``), and the reason.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
import numpy.typing as npt

from polycheck._typing import ArrayLike, NDArrayFloat
from polycheck._validation import as_float_array, as_positive_float, as_scalar, readonly
from polycheck.errors import DataError

__all__ = [
    "AGENT_TYPES",
    "COLUMNS",
    "PEDESTRIAN_EXTENT",
    "Track",
    "TrackTable",
    "agent_type_of",
    "read_tracks",
    "write_tracks",
]

NDArrayStr = npt.NDArray[np.str_]

COLUMNS: Final = ("scene_id", "track_id", "agent_type", "t", "x", "y", "yaw", "length", "width")
"""The track-table columns, in the order the writers use."""

AGENT_TYPES: Final = ("vehicle", "bicyclist", "pedestrian", "other")
"""The agent types of a track table."""

PEDESTRIAN_EXTENT: Final = (0.7, 0.7)
"""(length, width) of a pedestrian's box in metres: the square around SinD's circle of radius 0.35 m."""

_STRING_COLUMNS: Final = ("scene_id", "track_id", "agent_type")
_FLOAT_COLUMNS: Final = ("t", "x", "y", "yaw", "length", "width")

_RAW_TYPES: Final[Mapping[str, str]] = {
    # four-wheeled motor vehicles (CommonRoad's car/truck/bus/taxi/priorityVehicle/parkedVehicle, SinD's
    # car/truck/bus and their plurals in SinD's meta files)
    **dict.fromkeys(
        ("car", "truck", "bus", "van", "taxi", "priorityvehicle", "parkedvehicle", "vehicle"), "vehicle"
    ),
    # two-wheelers, pedalled or motorised
    **dict.fromkeys(("bicycle", "motorcycle", "bicyclist", "cyclist", "motorcyclist", "bike"), "bicyclist"),
    # "pedestrain" is SinD's spelling in Ped_tracks_meta.csv
    **dict.fromkeys(("pedestrian", "pedestrain", "person"), "pedestrian"),
}
_PLURALS: Final[Mapping[str, str]] = {"buses": "bus", "busses": "bus", "people": "person"}


def agent_type_of(raw: str) -> str:
    """Map a dataset's raw agent type to one of :data:`AGENT_TYPES`.

    Case, surrounding blanks, ``_``/``-``/space separators and a plural ``s`` are ignored, so
    ``"car"``, ``"Cars"`` and ``"buses"`` all work.

    - ``vehicle``: car, truck, bus, van, taxi, and CommonRoad's priorityVehicle and parkedVehicle.
    - ``bicyclist``: bicycle and motorcycle (a rider on two wheels), bicyclist, cyclist, motorcyclist, bike.
    - ``pedestrian``: pedestrian (also SinD's misspelling "pedestrain"), person.
    - ``other``: everything else, including SinD's *tricycle* (a three-wheeler has neither a two-wheeler's
      footprint nor a car's). Note that CommonRoad has no tricycle type and the CommonRoad SinD converter
      relabels tricycles as motorcycles, so in CommonRoad files they arrive as bicyclists.

    Args:
        raw: the type as written in the source file.

    Returns:
        One of ``"vehicle"``, ``"bicyclist"``, ``"pedestrian"``, ``"other"``.

    Raises:
        TypeError: ``raw`` is not a string.
    """
    if not isinstance(raw, str):
        raise TypeError(f"raw agent type: expected a string, got {type(raw).__name__}")
    key = raw.strip().lower().replace("_", "").replace("-", "").replace(" ", "")
    key = _PLURALS.get(key, key)
    if key in _RAW_TYPES:
        return _RAW_TYPES[key]
    if key.endswith("s") and key[:-1] in _RAW_TYPES:
        return _RAW_TYPES[key[:-1]]
    return "other"


def _check_scene_id(scene_id: object, where: str) -> str:
    if not isinstance(scene_id, str):
        raise TypeError(f"{where}: expected a string, got {type(scene_id).__name__}")
    location, sep, name = scene_id.partition("/")
    if not sep or not location or not name:
        raise ValueError(f"{where} = {scene_id!r}: expected '<location>/<scene name>'")
    return scene_id


def _check_label(value: object, where: str) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{where}: expected a string, got {type(value).__name__}")
    if not value:
        raise ValueError(f"{where}: expected a non-empty string")
    return value


def _check_agent_type(value: object, where: str) -> str:
    value = _check_label(value, where)
    if value not in AGENT_TYPES:
        raise ValueError(f"{where} = {value!r}: expected one of {', '.join(AGENT_TYPES)}")
    return value


def _default_tol(t: NDArrayFloat) -> float:
    if t.size < 2:
        return 1e-9
    return 0.25 * float(np.min(np.diff(t)))


@dataclass(frozen=True, eq=False)
class Track:
    """One agent's box trajectory: samples at times ``t`` of a box of fixed size.

    Attributes:
        scene_id: ``"<location>/<scene name>"``.
        track_id: id of the agent, unique within the scene.
        agent_type: one of :data:`AGENT_TYPES`.
        t: (K,) sample times in seconds on the scene's clock, strictly increasing, K >= 1.
        poses: (K, 3) [x, y, yaw]: box centre in metres, heading in radians CCW from +x. x and y are finite;
            yaw is finite for every sample, or NaN for every sample (heading unknown).
        length: box length in metres (> 0).
        width: box width in metres (> 0).
    """

    scene_id: str
    track_id: str
    agent_type: str
    t: NDArrayFloat
    poses: NDArrayFloat
    length: float
    width: float

    def __post_init__(self) -> None:
        _check_scene_id(self.scene_id, "scene_id")
        _check_label(self.track_id, "track_id")
        _check_agent_type(self.agent_type, "agent_type")
        t = as_float_array("t", self.t, shape=(None,), copy=True)
        if t.size == 0:
            raise ValueError("t: expected at least one sample, got shape (0,)")
        steps = np.diff(t)
        if steps.size and not np.all(steps > 0.0):
            k = int(np.flatnonzero(~(steps > 0.0))[0]) + 1
            raise ValueError(
                f"t[{k}] = {t[k].item()!r}: expected strictly increasing times "
                f"(t[{k - 1}] = {t[k - 1].item()!r})"
            )
        poses = as_float_array("poses", self.poses, shape=(t.size, 3), allow_nan=True, copy=True)
        bad_xy = ~np.isfinite(poses[:, :2])
        if bad_xy.any():
            k, j = (int(i) for i in np.argwhere(bad_xy)[0])
            raise ValueError(f"poses[{k}, {j}] = {poses[k, j].item()!r}: expected a finite x and y")
        yaw_nan = np.isnan(poses[:, 2])
        if yaw_nan.any() and not yaw_nan.all():
            k = int(np.flatnonzero(yaw_nan != yaw_nan[0])[0])
            raise ValueError(
                f"poses[{k}, 2] = {poses[k, 2].item()!r}: yaw must be finite for every sample or NaN for all"
            )
        object.__setattr__(self, "t", readonly(t))
        object.__setattr__(self, "poses", readonly(poses))
        object.__setattr__(self, "length", as_positive_float("length", self.length))
        object.__setattr__(self, "width", as_positive_float("width", self.width))

    def __len__(self) -> int:
        """Return the number of samples K."""
        return int(self.t.size)

    def __eq__(self, other: object) -> bool:
        """Exact equality of every field (NaN yaw equals NaN yaw)."""
        if not isinstance(other, Track):
            return NotImplemented
        return (
            (self.scene_id, self.track_id, self.agent_type, self.length, self.width)
            == (other.scene_id, other.track_id, other.agent_type, other.length, other.width)
            and np.array_equal(self.t, other.t)
            and np.array_equal(self.poses, other.poses, equal_nan=True)
        )

    def __repr__(self) -> str:
        return (
            f"Track({self.scene_id!r}, {self.track_id!r}, {self.agent_type!r}, K={len(self)}, "
            f"t=[{self.t[0]:.3f}, {self.t[-1]:.3f}] s, {self.length:.3f} x {self.width:.3f} m)"
        )

    @property
    def location(self) -> str:
        """The location: the part of ``scene_id`` before the first ``/``."""
        return self.scene_id.partition("/")[0]

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` in seconds (0 for a single sample)."""
        return float(self.t[-1] - self.t[0])

    @property
    def extent(self) -> NDArrayFloat:
        """(2,) [length, width] of the box in metres."""
        return readonly(np.array([self.length, self.width], dtype=np.float64))

    @property
    def xy(self) -> NDArrayFloat:
        """(K, 2) box centres in metres (a read-only view of ``poses``)."""
        return self.poses[:, :2]

    @property
    def yaw(self) -> NDArrayFloat:
        """(K,) headings in radians (NaN when unknown)."""
        return self.poses[:, 2]

    @property
    def has_yaw(self) -> bool:
        """Whether the heading is known (yaw is finite)."""
        return bool(np.isfinite(self.poses[0, 2]))

    def window(self, t_start: float, duration: float, tol: float | None = None) -> Track:
        """Return the samples whose times fall in ``[t_start, t_start + duration]``, selected by time.

        Timestamps need not be uniform: from a sample of a 10 Hz track with 100.1 ms steps (SinD), a window
        of up to 25 s holds ``round(duration / 0.1) + 1`` samples although its last sample lies 0.1 % past
        the window's end, because the ends are widened by ``tol``.

        Args:
            t_start: window start in seconds.
            duration: window length in seconds (>= 0).
            tol: how far (seconds) a sample may lie outside the window and still count; default a quarter of
                the track's smallest time step (1e-9 s for a single sample).

        Returns:
            A track with the selected samples (same ids, type and box).

        Raises:
            ValueError: a bad argument, or no sample falls in the window.
        """
        t0 = as_scalar("t_start", t_start)
        length = as_scalar("duration", duration)
        if length < 0.0:
            raise ValueError(f"duration = {length!r}: expected a number >= 0")
        margin = _default_tol(self.t) if tol is None else as_scalar("tol", tol)
        if margin < 0.0:
            raise ValueError(f"tol = {margin!r}: expected a number >= 0")
        lo = int(np.searchsorted(self.t, t0 - margin, side="left"))
        hi = int(np.searchsorted(self.t, t0 + length + margin, side="right"))
        if hi <= lo:
            raise ValueError(
                f"window [{t0!r}, {t0 + length!r}] s holds no sample of track "
                f"{self.scene_id}/{self.track_id} (t in [{self.t[0].item()!r}, {self.t[-1].item()!r}])"
            )
        return self._with(self.t[lo:hi], self.poses[lo:hi])

    def covers(self, t_start: float, duration: float, tol: float | None = None) -> bool:
        """Tell whether the track has samples at (within ``tol``) ``t_start`` and ``t_start + duration``."""
        margin = _default_tol(self.t) if tol is None else as_scalar("tol", tol)
        t0 = as_scalar("t_start", t_start)
        t1 = t0 + as_scalar("duration", duration)
        return bool(self.t[0] <= t0 + margin and self.t[-1] >= t1 - margin)

    def resample(self, times: ArrayLike) -> Track:
        """Interpolate x, y and the unwrapped yaw linearly at ``times``.

        The returned yaw is continuous (unwrapped from the first sample's value), not wrapped into
        [-pi, pi); NaN yaw stays NaN.

        Args:
            times: (M,) strictly increasing times in seconds within ``[t[0], t[-1]]`` (1e-9 s slack).

        Returns:
            A track sampled at ``times``.

        Raises:
            ValueError: ``times`` is not strictly increasing, or falls outside the track.
        """
        new_t = as_float_array("times", times, shape=(None,))
        if new_t.size == 0:
            raise ValueError("times: expected at least one time, got shape (0,)")
        if new_t.size > 1 and not np.all(np.diff(new_t) > 0.0):
            raise ValueError("times: expected strictly increasing times")
        slack = 1e-9
        if new_t[0] < self.t[0] - slack or new_t[-1] > self.t[-1] + slack:
            raise ValueError(
                f"times span [{new_t[0].item()!r}, {new_t[-1].item()!r}] s, outside track "
                f"{self.scene_id}/{self.track_id} (t in [{self.t[0].item()!r}, {self.t[-1].item()!r}])"
            )
        clipped = np.clip(new_t, self.t[0], self.t[-1])
        poses = np.empty((new_t.size, 3), dtype=np.float64)
        poses[:, 0] = np.interp(clipped, self.t, self.poses[:, 0])
        poses[:, 1] = np.interp(clipped, self.t, self.poses[:, 1])
        if self.has_yaw:
            poses[:, 2] = np.interp(clipped, self.t, np.unwrap(self.poses[:, 2]))
        else:
            poses[:, 2] = np.nan
        return self._with(new_t, poses)

    def _with(self, t: NDArrayFloat, poses: NDArrayFloat) -> Track:
        return Track(self.scene_id, self.track_id, self.agent_type, t, poses, self.length, self.width)


class _RowError(ValueError):
    """A bad table cell: names the column and the 0-based row (converted to a DataError by the readers)."""

    def __init__(self, column: str, row: int, reason: str) -> None:
        self.column = column
        self.row = row
        self.reason = reason
        super().__init__(f"column {column!r}, row {row}: {reason}")


def _string_column(name: str, values: Any, n: int | None) -> NDArrayStr:
    if isinstance(values, np.ndarray) and values.dtype.kind == "U":
        array = values
    else:
        items = list(values)
        for i, item in enumerate(items):
            if not isinstance(item, (str, np.str_)):
                raise TypeError(f"column {name!r}, row {i}: expected a string, got {type(item).__name__}")
        array = np.array(items, dtype=np.str_) if items else np.array([], dtype="<U1")
    if array.ndim != 1:
        raise ValueError(f"column {name!r}: expected a 1-D column, got shape {array.shape}")
    if n is not None and array.size != n:
        raise ValueError(f"column {name!r}: has {array.size} rows, column 'scene_id' has {n}")
    empty = array == ""
    if empty.any():
        raise _RowError(name, int(np.flatnonzero(empty)[0]), "empty string")
    return np.array(array, order="C", copy=True)


def _float_column(name: str, values: Any, n: int, allow_nan: bool) -> NDArrayFloat:
    try:
        raw = np.asarray(values)
    except (ValueError, TypeError) as exc:
        raise TypeError(f"column {name!r}: cannot be converted to an array ({exc})") from exc
    if raw.dtype == np.bool_ or not (
        np.issubdtype(raw.dtype, np.integer) or np.issubdtype(raw.dtype, np.floating)
    ):
        raise TypeError(f"column {name!r}: expected real numbers, got dtype {raw.dtype}")
    array = np.array(raw, dtype=np.float64, order="C", copy=True)
    if array.ndim != 1:
        raise ValueError(f"column {name!r}: expected a 1-D column, got shape {array.shape}")
    if array.size != n:
        raise ValueError(f"column {name!r}: has {array.size} rows, column 'scene_id' has {n}")
    bad = np.isinf(array) if allow_nan else ~np.isfinite(array)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        allowed = "a finite number or NaN" if allow_nan else "a finite number"
        raise _RowError(name, i, f"{array[i].item()!r}: expected {allowed}")
    return array


@dataclass(frozen=True, eq=False)
class TrackTable:
    """A columnar track table (see the module docstring for the format), validated and in canonical order.

    Construct it from columns (any sequence or array; each of length N) or with :meth:`from_tracks`. The
    rows of one track must be contiguous and strictly increasing in ``t``; the table is then reordered by
    ``scene_id``, ``track_id`` (rows within a track keep their order). Columns are read-only arrays.

    Attributes:
        scene_id: (N,) str.
        track_id: (N,) str.
        agent_type: (N,) str, one of :data:`AGENT_TYPES`.
        t: (N,) seconds.
        x: (N,) metres.
        y: (N,) metres.
        yaw: (N,) radians, NaN for a track without heading.
        length: (N,) metres, constant within a track.
        width: (N,) metres, constant within a track.

    Raises:
        TypeError: a column of the wrong kind (strings where numbers belong, or the reverse).
        ValueError: columns of different lengths, or a bad cell; the message names the column and the
            0-based row in the order given.
    """

    scene_id: NDArrayStr
    track_id: NDArrayStr
    agent_type: NDArrayStr
    t: NDArrayFloat
    x: NDArrayFloat
    y: NDArrayFloat
    yaw: NDArrayFloat
    length: NDArrayFloat
    width: NDArrayFloat

    def __post_init__(self) -> None:
        scene = _string_column("scene_id", self.scene_id, None)
        n = int(scene.size)
        track = _string_column("track_id", self.track_id, n)
        kind = _string_column("agent_type", self.agent_type, n)
        floats = {
            name: _float_column(name, getattr(self, name), n, allow_nan=(name == "yaw"))
            for name in _FLOAT_COLUMNS
        }
        bad_scenes: list[tuple[int, str]] = []
        for value in np.unique(scene):
            try:
                _check_scene_id(str(value), "scene_id")
            except ValueError as exc:
                bad_scenes.append((int(np.flatnonzero(scene == value)[0]), str(exc)))
        if bad_scenes:
            raise _RowError("scene_id", *min(bad_scenes))
        unknown = ~np.isin(kind, AGENT_TYPES)
        if unknown.any():
            i = int(np.flatnonzero(unknown)[0])
            raise _RowError("agent_type", i, f"{kind[i].item()!r}: expected one of {', '.join(AGENT_TYPES)}")
        for name in ("length", "width"):
            bad = ~(floats[name] > 0.0)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise _RowError(name, i, f"{floats[name][i].item()!r}: expected a number > 0")
        order = self._canonical_order(scene, track, kind, floats)
        columns: dict[str, np.ndarray] = {"scene_id": scene, "track_id": track, "agent_type": kind, **floats}
        for name, column in columns.items():
            if order is not None:
                column = np.ascontiguousarray(column[order])
            column = column.view()
            column.flags.writeable = False
            object.__setattr__(self, name, column)

    @staticmethod
    def _canonical_order(
        scene: NDArrayStr, track: NDArrayStr, kind: NDArrayStr, floats: Mapping[str, NDArrayFloat]
    ) -> npt.NDArray[np.intp] | None:
        """Check the per-track invariants; return the row permutation to canonical order (None: identity)."""
        n = scene.size
        if n == 0:
            return None
        new_block = np.ones(n, dtype=np.bool_)
        new_block[1:] = (scene[1:] != scene[:-1]) | (track[1:] != track[:-1])
        starts = np.flatnonzero(new_block)
        keys = list(zip(scene[starts].tolist(), track[starts].tolist(), strict=True))
        if len(set(keys)) != len(keys):
            seen: dict[tuple[str, str], int] = {}
            for start, key in zip(starts.tolist(), keys, strict=True):
                if key in seen:
                    raise _RowError(
                        "track_id",
                        int(start),
                        f"track {key[0]}/{key[1]} continues here after other rows (its rows start at row "
                        f"{seen[key]}); the rows of one track must be contiguous",
                    )
                seen[key] = int(start)
        t = floats["t"]
        same = ~new_block[1:]
        bad_t = same & ~(t[1:] > t[:-1])
        if bad_t.any():
            i = int(np.flatnonzero(bad_t)[0]) + 1
            what = "duplicate time" if t[i] == t[i - 1] else "time goes backwards"
            raise _RowError(
                "t",
                i,
                f"{what}: t = {t[i].item()!r} after t = {t[i - 1].item()!r} in track {scene[i]}/{track[i]}; "
                "times must be strictly increasing within a track",
            )
        for name, column in (("agent_type", kind), ("length", floats["length"]), ("width", floats["width"])):
            changed = same & (column[1:] != column[:-1])
            if changed.any():
                i = int(np.flatnonzero(changed)[0]) + 1
                raise _RowError(
                    name,
                    i,
                    f"{column[i].item()!r} differs from {column[i - 1].item()!r} earlier in track "
                    f"{scene[i]}/{track[i]}; it must be constant within a track",
                )
        yaw_nan = np.isnan(floats["yaw"])
        mixed = same & (yaw_nan[1:] != yaw_nan[:-1])
        if mixed.any():
            i = int(np.flatnonzero(mixed)[0]) + 1
            raise _RowError(
                "yaw",
                i,
                f"{floats['yaw'][i].item()!r} in track {scene[i]}/{track[i]}: yaw must be finite for every "
                "row of a track or NaN for every row",
            )
        block_order = sorted(range(len(keys)), key=keys.__getitem__)
        if block_order == list(range(len(keys))):
            return None
        ends = np.append(starts[1:], n)
        return np.concatenate([np.arange(starts[b], ends[b]) for b in block_order])

    # ----------------------------------------------------------------------------------------- construction

    @classmethod
    def empty(cls) -> TrackTable:
        """Return a table with no rows."""
        no_str = np.array([], dtype=np.str_)
        no_float = np.zeros(0)
        return cls(no_str, no_str, no_str, no_float, no_float, no_float, no_float, no_float, no_float)

    @classmethod
    def from_columns(cls, columns: Mapping[str, Any]) -> TrackTable:
        """Build a table from a mapping with exactly the keys :data:`COLUMNS`."""
        missing = [c for c in COLUMNS if c not in columns]
        extra = [c for c in columns if c not in COLUMNS]
        if missing or extra:
            raise ValueError(f"columns: missing {missing}, unknown {extra}; expected exactly {list(COLUMNS)}")
        return cls(**{name: columns[name] for name in COLUMNS})

    @classmethod
    def from_tracks(cls, tracks: Iterable[Track]) -> TrackTable:
        """Concatenate tracks into a table (in canonical order).

        Raises:
            ValueError: two tracks share ``(scene_id, track_id)``.
        """
        items = list(tracks)
        if not items:
            return cls.empty()
        for i, track in enumerate(items):
            if not isinstance(track, Track):
                raise TypeError(f"tracks[{i}]: expected a Track, got {type(track).__name__}")
        keys = [(tr.scene_id, tr.track_id) for tr in items]
        if len(set(keys)) != len(keys):
            seen: set[tuple[str, str]] = set()
            for key in keys:
                if key in seen:
                    raise ValueError(f"tracks: two tracks have the same scene_id/track_id {key[0]}/{key[1]}")
                seen.add(key)
        items = [items[i] for i in sorted(range(len(items)), key=keys.__getitem__)]
        sizes = [len(tr) for tr in items]
        return cls(
            scene_id=np.repeat(np.array([tr.scene_id for tr in items], dtype=np.str_), sizes),
            track_id=np.repeat(np.array([tr.track_id for tr in items], dtype=np.str_), sizes),
            agent_type=np.repeat(np.array([tr.agent_type for tr in items], dtype=np.str_), sizes),
            t=np.concatenate([tr.t for tr in items]),
            x=np.concatenate([tr.poses[:, 0] for tr in items]),
            y=np.concatenate([tr.poses[:, 1] for tr in items]),
            yaw=np.concatenate([tr.poses[:, 2] for tr in items]),
            length=np.repeat([tr.length for tr in items], sizes),
            width=np.repeat([tr.width for tr in items], sizes),
        )

    @classmethod
    def concat(cls, tables: Iterable[TrackTable]) -> TrackTable:
        """Concatenate tables (their tracks must have distinct ``(scene_id, track_id)``).

        Raises:
            ValueError: a track is in two of the tables.
        """
        parts = list(tables)
        if not parts:
            return cls.empty()
        seen: dict[tuple[str, str], int] = {}
        for i, part in enumerate(parts):
            starts = part._block_starts()
            for key in zip(part.scene_id[starts].tolist(), part.track_id[starts].tolist(), strict=True):
                if seen.setdefault(key, i) != i:
                    raise ValueError(f"tables: track {key[0]}/{key[1]} is in tables {seen[key]} and {i}")
        merged = {name: np.concatenate([getattr(p, name) for p in parts]) for name in COLUMNS}
        return cls.from_columns(merged)

    # ---------------------------------------------------------------------------------------------- access

    def __len__(self) -> int:
        """Return the number of rows N."""
        return int(self.scene_id.size)

    def __eq__(self, other: object) -> bool:
        """Exact equality of every column (NaN equals NaN)."""
        if not isinstance(other, TrackTable):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, name), getattr(other, name), equal_nan=name in _FLOAT_COLUMNS)
            for name in COLUMNS
        )

    def __repr__(self) -> str:
        return f"TrackTable({len(self)} rows, {self.n_tracks} tracks, {len(self.scene_ids)} scenes)"

    def columns(self) -> dict[str, np.ndarray]:
        """Return the columns by name, in :data:`COLUMNS` order (read-only arrays)."""
        return {name: getattr(self, name) for name in COLUMNS}

    def _block_starts(self) -> npt.NDArray[np.intp]:
        n = len(self)
        if n == 0:
            return np.zeros(0, dtype=np.intp)
        new_block = np.ones(n, dtype=np.bool_)
        new_block[1:] = (self.scene_id[1:] != self.scene_id[:-1]) | (self.track_id[1:] != self.track_id[:-1])
        return np.flatnonzero(new_block)

    @property
    def n_tracks(self) -> int:
        """Number of tracks."""
        return int(self._block_starts().size)

    @property
    def scene_ids(self) -> tuple[str, ...]:
        """The distinct scene ids, sorted."""
        return tuple(str(s) for s in np.unique(self.scene_id))

    @property
    def locations(self) -> tuple[str, ...]:
        """The distinct locations, sorted."""
        return tuple(sorted({s.partition("/")[0] for s in self.scene_ids}))

    def row_locations(self) -> NDArrayStr:
        """(N,) the location of every row."""
        scenes, inverse = np.unique(self.scene_id, return_inverse=True)
        locs = np.array([str(s).partition("/")[0] for s in scenes], dtype=np.str_)
        return locs[inverse.ravel()] if scenes.size else np.array([], dtype="<U1")

    def iter_tracks(self) -> Iterator[Track]:
        """Yield the tracks one by one, in canonical order."""
        if len(self) == 0:
            return
        starts = self._block_starts()
        ends = np.append(starts[1:], len(self))
        for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
            yield Track(
                scene_id=str(self.scene_id[a]),
                track_id=str(self.track_id[a]),
                agent_type=str(self.agent_type[a]),
                t=self.t[a:b],
                poses=np.stack([self.x[a:b], self.y[a:b], self.yaw[a:b]], axis=1),
                length=float(self.length[a]),
                width=float(self.width[a]),
            )

    def tracks(self) -> list[Track]:
        """Return all tracks, ordered by ``scene_id`` then ``track_id``; samples ordered by ``t``."""
        return list(self.iter_tracks())

    def select(
        self,
        agent_type: str | Iterable[str] | None = None,
        scene_ids: Iterable[str] | None = None,
        locations: Iterable[str] | None = None,
    ) -> TrackTable:
        """Return the rows matching every given filter.

        Args:
            agent_type: one type or several (each one of :data:`AGENT_TYPES`).
            scene_ids: keep these scenes (unknown ids select nothing).
            locations: keep these locations.

        Raises:
            ValueError: an unknown agent type.
        """
        mask = np.ones(len(self), dtype=np.bool_)
        if agent_type is not None:
            kinds = [agent_type] if isinstance(agent_type, str) else list(agent_type)
            for k in kinds:
                _check_agent_type(k, "agent_type")
            mask &= np.isin(self.agent_type, kinds)
        if scene_ids is not None:
            wanted = [scene_ids] if isinstance(scene_ids, str) else list(scene_ids)
            mask &= np.isin(self.scene_id, np.array(wanted, dtype=np.str_))
        if locations is not None:
            wanted = [locations] if isinstance(locations, str) else list(locations)
            mask &= np.isin(self.row_locations(), np.array(wanted, dtype=np.str_))
        return self.take(mask)

    def take(self, rows: npt.NDArray[np.bool_] | npt.NDArray[np.intp]) -> TrackTable:
        """Return the rows selected by a boolean mask or by sorted indices (whole tracks or parts)."""
        return TrackTable.from_columns({name: getattr(self, name)[rows] for name in COLUMNS})

    def rounded(self, xy_decimals: int | None = None, yaw_decimals: int | None = None) -> TrackTable:
        """Return a copy with x, y rounded to ``xy_decimals`` and yaw to ``yaw_decimals`` decimals.

        ``None`` leaves a column unchanged.

        E.g. ``rounded(4, 5)`` keeps 0.1 mm and 1e-5 rad, as much as the NGSIM CommonRoad files carry.
        """
        columns = dict(self.columns())
        if xy_decimals is not None:
            columns["x"] = np.round(self.x, int(xy_decimals))
            columns["y"] = np.round(self.y, int(xy_decimals))
        if yaw_decimals is not None:
            columns["yaw"] = np.round(self.yaw, int(yaw_decimals))
        return TrackTable.from_columns(columns)

    def summary(self) -> dict[str, dict[str, int]]:
        """Count the tracks per location and agent type: ``{location: {agent_type: n_tracks}}`` (sorted)."""
        starts = self._block_starts()
        result: dict[str, dict[str, int]] = {}
        for scene, kind in zip(self.scene_id[starts].tolist(), self.agent_type[starts].tolist(), strict=True):
            per_type = result.setdefault(scene.partition("/")[0], {})
            per_type[kind] = per_type.get(kind, 0) + 1
        return {loc: dict(sorted(result[loc].items())) for loc in sorted(result)}

    def describe(self, durations: Sequence[float] = (4.0, 8.0)) -> str:
        """Render a printable table of the contents.

        One line per location and agent type, and a total: scenes, tracks, rows, hours of track, and the
        number of tracks whose duration reaches each of ``durations`` (seconds).
        """
        starts = self._block_starts()
        ends = np.append(starts[1:], len(self))
        span = self.t[ends - 1] - self.t[starts] if starts.size else np.zeros(0)
        locs = np.array([s.partition("/")[0] for s in self.scene_id[starts].tolist()], dtype=np.str_)
        kinds = self.agent_type[starts]
        header = ["location", "agent_type", "scenes", "tracks", "rows", "hours"] + [
            f">={d:g}s" for d in durations
        ]
        lines = [header]
        groups = sorted(set(zip(locs.tolist(), kinds.tolist(), strict=True)))
        for loc, kind in [*groups, ("all", "all")]:
            sel = np.ones(starts.size, dtype=np.bool_) if loc == "all" else (locs == loc) & (kinds == kind)
            scenes = len(set(self.scene_id[starts][sel].tolist()))
            rows = int(np.sum(ends[sel] - starts[sel]))
            hours = float(np.sum(span[sel])) / 3600.0
            reach = [str(int(np.sum(span[sel] >= d - 1e-6))) for d in durations]
            lines.append([loc, kind, str(scenes), str(int(sel.sum())), str(rows), f"{hours:.2f}", *reach])
        widths = [max(len(row[j]) for row in lines) for j in range(len(header))]
        return "\n".join(
            "  ".join(
                cell.ljust(w) if j < 2 else cell.rjust(w)
                for j, (cell, w) in enumerate(zip(row, widths, strict=True))
            )
            for row in lines
        )


# ------------------------------------------------------------------------------------------------ files


def _kind_of_path(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".csv.gz"):
        return "csv.gz"
    if name.endswith(".csv"):
        return "csv"
    if name.endswith(".parquet"):
        return "parquet"
    raise ValueError(f"{path}: unknown track-table file type (expected .csv, .csv.gz or .parquet)")


def _import_pyarrow() -> Any:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ImportError(
            f"Parquet track tables need pyarrow: pip install 'polycheck[parquet]' ({exc})"
        ) from exc
    return pa, pq


def write_tracks(table: TrackTable, path: str | Path) -> None:
    """Write a track table to ``.csv``, ``.csv.gz`` or ``.parquet`` (chosen by the file name).

    Args:
        table: the table.
        path: output file; its parent folder must exist.

    Raises:
        ValueError: unknown file type.
        ImportError: Parquet without pyarrow.
    """
    if not isinstance(table, TrackTable):
        raise TypeError(f"table: expected a TrackTable, got {type(table).__name__}")
    target = Path(path)
    kind = _kind_of_path(target)
    if kind == "parquet":
        pa, pq = _import_pyarrow()
        arrays = {
            name: pa.array(
                getattr(table, name).tolist(), type=pa.string() if name in _STRING_COLUMNS else pa.float64()
            )
            for name in COLUMNS
        }
        pq.write_table(pa.table(arrays), str(target))
        return
    if kind == "csv":
        with open(target, "w", encoding="utf-8", newline="") as handle:
            _write_csv(table, handle)
        return
    with open(target, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as zipped:
        text = io.TextIOWrapper(zipped, encoding="utf-8", newline="")
        _write_csv(table, text)
        text.flush()
        text.detach()


def _write_csv(table: TrackTable, handle: IO[str]) -> None:
    # CRLF records (RFC 4180): the writer then quotes any field holding \r or \n, so ids round-trip
    writer = csv.writer(handle, lineterminator="\r\n")
    writer.writerow(COLUMNS)
    floats = [[repr(v) for v in getattr(table, name).tolist()] for name in _FLOAT_COLUMNS]
    strings = [getattr(table, name).tolist() for name in _STRING_COLUMNS]
    writer.writerows(zip(*strings, *floats, strict=True))


def read_tracks(path: str | Path) -> TrackTable:
    """Read a track table written by :func:`write_tracks` (or by hand, following the module docstring).

    Args:
        path: a ``.csv``, ``.csv.gz`` or ``.parquet`` file.

    Returns:
        The validated table, in canonical order.

    Raises:
        DataError: the file cannot be read: a missing, unknown or duplicate column (``"column X"``), a
            record with the wrong number of fields, a non-numeric or non-finite number, an unknown agent
            type, a duplicate or decreasing time within a track, ... (``"row N"``, N counting data rows
            from 1).
        ValueError: unknown file type.
        ImportError: Parquet without pyarrow.
        FileNotFoundError: no such file.
    """
    source = Path(path)
    kind = _kind_of_path(source)
    if kind == "parquet":
        columns = _read_parquet_columns(source)
    else:
        try:
            if kind == "csv":
                with open(source, encoding="utf-8", newline="") as handle:
                    columns = _read_csv_columns(source, handle)
            else:
                with gzip.open(source, "rt", encoding="utf-8", newline="") as handle:
                    columns = _read_csv_columns(source, handle)
        except (OSError, EOFError, UnicodeDecodeError, csv.Error) as exc:
            if isinstance(exc, FileNotFoundError):
                raise
            raise DataError(str(source), "file", f"cannot read: {exc}") from exc
    try:
        return TrackTable.from_columns(columns)
    except _RowError as exc:
        raise DataError(str(source), f"row {exc.row + 1}", f"column {exc.column!r}: {exc.reason}") from exc


def _check_header(source: Path, names: Sequence[str]) -> dict[str, int]:
    seen: dict[str, int] = {}
    for j, name in enumerate(names):
        if name in seen:
            raise DataError(str(source), f"column {name}", "appears twice in the header")
        seen[name] = j
    unknown = [n for n in names if n not in COLUMNS]
    if unknown:
        raise DataError(
            str(source),
            f"column {unknown[0]}",
            f"unknown column; the header must name exactly {', '.join(COLUMNS)}",
        )
    missing = [c for c in COLUMNS if c not in seen]
    if missing:
        raise DataError(
            str(source),
            f"column {missing[0]}",
            f"missing from the header; expected exactly {', '.join(COLUMNS)}",
        )
    return seen


def _parse_float(text: str, allow_nan: bool) -> float:
    """float(text), raising ValueError with a reason for non-numbers and non-finite numbers."""
    stripped = text.strip()
    if allow_nan and stripped == "":
        return math.nan
    try:
        value = float(stripped)
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None
    if math.isinf(value) or (math.isnan(value) and not allow_nan):
        raise ValueError(f"{text!r}: expected a finite number")
    return value


def _read_csv_columns(source: Path, handle: IO[str]) -> dict[str, Any]:
    reader = csv.reader(handle)
    header = next(reader, None)
    if header is None:
        raise DataError(str(source), "row 0", "empty file: a header row is required")
    index = _check_header(source, [h.strip() for h in header])
    strings: dict[str, list[str]] = {name: [] for name in _STRING_COLUMNS}
    floats: dict[str, list[float]] = {name: [] for name in _FLOAT_COLUMNS}
    string_pos = [(strings[name], index[name]) for name in _STRING_COLUMNS]
    float_pos = [(name, floats[name], index[name], name == "yaw") for name in _FLOAT_COLUMNS]
    width = len(COLUMNS)
    for row_number, record in enumerate(reader, start=1):
        if len(record) != width:
            if not record:
                raise DataError(str(source), f"row {row_number}", "empty record")
            raise DataError(str(source), f"row {row_number}", f"has {len(record)} fields, expected {width}")
        for target, j in string_pos:
            target.append(record[j])
        for name, target_f, j, allow_nan in float_pos:
            try:
                target_f.append(_parse_float(record[j], allow_nan))
            except ValueError as exc:
                raise DataError(str(source), f"row {row_number}", f"column {name!r}: {exc}") from None
    return {**strings, **{name: np.array(values, dtype=np.float64) for name, values in floats.items()}}


def _read_parquet_columns(source: Path) -> dict[str, Any]:
    pa, pq = _import_pyarrow()
    try:
        table = pq.read_table(str(source))
    except FileNotFoundError:
        raise
    except (OSError, pa.ArrowException) as exc:
        raise DataError(str(source), "file", f"cannot read Parquet: {exc}") from exc
    _check_header(source, list(table.column_names))
    columns: dict[str, Any] = {}
    for name in COLUMNS:
        column = table.column(name)
        want_string = name in _STRING_COLUMNS
        typ = column.type
        ok = (
            (pa.types.is_string(typ) or pa.types.is_large_string(typ))
            if want_string
            else (pa.types.is_floating(typ) or pa.types.is_integer(typ))
        )
        if not ok:
            expected = "string" if want_string else "double"
            raise DataError(str(source), f"column {name}", f"has type {typ}, expected {expected}")
        if column.null_count:
            row = next(i for i, v in enumerate(column.is_null().to_pylist()) if v)
            raise DataError(str(source), f"row {row + 1}", f"column {name!r}: null value")
        if want_string:
            columns[name] = np.array(column.to_pylist(), dtype=np.str_) if len(column) else []
        else:
            values = column.to_numpy().astype(np.float64)
            if name == "yaw":
                bad = np.isinf(values)
            else:
                bad = ~np.isfinite(values)
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise DataError(
                    str(source),
                    f"row {row + 1}",
                    f"column {name!r}: {values[row].item()!r}: expected a finite number",
                )
            columns[name] = values
    return columns
