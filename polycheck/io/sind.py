"""Import SinD pedestrian tracks (``Ped_smoothed_tracks.csv``) into track tables.

SinD (Xu et al., ITSC 2022; github.com/SOTIF-AVLab/SinD; **not for commercial use**) records signalised
intersections from a drone. A ``Ped_smoothed_tracks.csv`` file has the columns
``track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,ax,ay``: about 10 Hz (29.97 Hz video, every third
frame: steps of 100.1 ms), positions in metres in the intersection's ground frame, ``agent_type`` always
``pedestrian``. The rows of a track are contiguous and in time order.

Mapping to the track format (:mod:`polycheck.tracks`):

- ``scene_id`` = ``"SinD-<City>/<recording folder>"``, the city being the recording folder's parent
  folder (``Data/Chongqing/6_22_NR_1/Ped_smoothed_tracks.csv`` -> ``"SinD-Chongqing/6_22_NR_1"``);
  apostrophes are dropped (``Xi'an`` -> ``Xian``) so ids stay plain.
- ``track_id`` = SinD's ``track_id`` (``"P12"``); ``t`` = ``timestamp_ms / 1000`` (the recording's clock);
  ``x``, ``y`` as given; ``yaw`` = NaN (SinD gives pedestrians no heading); box
  :data:`polycheck.tracks.PEDESTRIAN_EXTENT` (0.7 x 0.7 m, SinD's circle of radius 0.35 m).
- velocities and accelerations are not kept (they are derivatives of the smoothed positions).

Errors are :class:`polycheck.errors.DataError` naming the file and ``"row N"`` (data rows counted from 1,
the header excluded) or ``"column X"``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Final

import numpy as np

from polycheck.errors import DataError
from polycheck.tracks import PEDESTRIAN_EXTENT, Track, TrackTable, agent_type_of

__all__ = [
    "PEDESTRIAN_FILE_NAME",
    "find_sind_pedestrian_files",
    "load_sind_pedestrians",
    "read_sind_pedestrian_file",
]

PEDESTRIAN_FILE_NAME: Final = "Ped_smoothed_tracks.csv"
"""The name of SinD's pedestrian track files."""

_REQUIRED: Final = ("track_id", "frame_id", "timestamp_ms", "agent_type", "x", "y")


def sind_scene_id(path: str | Path) -> str:
    """Return ``"SinD-<City>/<recording>"`` for ``.../<City>/<recording>/Ped_smoothed_tracks.csv``."""
    p = Path(path).resolve()
    recording = p.parent.name.replace("'", "")
    city = p.parent.parent.name.replace("'", "")
    if not recording or not city:
        raise ValueError(f"{path}: expected .../<City>/<recording>/{PEDESTRIAN_FILE_NAME}")
    return f"SinD-{city}/{recording}"


def find_sind_pedestrian_files(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """List the pedestrian files among ``paths``, sorted, without repeats.

    Files are taken as given; folders are searched recursively for ``Ped_smoothed_tracks.csv``.

    Raises:
        FileNotFoundError: a path does not exist.
    """
    items = [paths] if isinstance(paths, (str, Path)) else list(paths)
    found: set[Path] = set()
    for item in items:
        p = Path(item)
        if p.is_dir():
            found.update(q for q in p.rglob(PEDESTRIAN_FILE_NAME) if q.is_file())
        elif p.is_file():
            found.add(p)
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    return sorted(found)


def _number(name: str, row: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DataError(name, f"row {row}", f"column {column!r}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise DataError(name, f"row {row}", f"column {column!r}: {text!r}: expected a finite number")
    return value


def read_sind_pedestrian_file(path: str | Path, scene_id: str | None = None) -> list[Track]:
    """Read the pedestrian tracks of one ``Ped_smoothed_tracks.csv`` file, in file order.

    Args:
        path: the file.
        scene_id: override the scene id derived from the folders (see the module docstring).

    Raises:
        DataError: a missing column, a bad record (wrong number of fields, non-numeric or non-finite
            number, a type other than pedestrian, a track whose rows are not contiguous, a time that does
            not increase within a track).
        FileNotFoundError: no such file.
    """
    source = Path(path)
    name = str(source)
    scene = scene_id if scene_id is not None else sind_scene_id(source)
    tracks: list[Track] = []
    finished: set[str] = set()
    current: str | None = None
    times: list[float] = []
    xy: list[tuple[float, float]] = []

    def flush() -> None:
        if current is not None:
            poses = np.column_stack([np.array(xy, dtype=np.float64), np.full(len(xy), np.nan)])
            tracks.append(Track(scene, current, "pedestrian", np.array(times), poses, *PEDESTRIAN_EXTENT))
            finished.add(current)

    try:
        handle = open(source, encoding="utf-8", newline="")
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise DataError(name, "file", f"cannot read: {exc}") from exc
    with handle:
        reader = csv.reader(handle)
        try:
            header = next(reader, None)
            if header is None:
                raise DataError(name, "row 0", "empty file: a header row is required")
            names = [h.strip() for h in header]
            for column in _REQUIRED:
                if column not in names:
                    raise DataError(name, f"column {column}", f"missing from the header {names}")
            index = {column: names.index(column) for column in _REQUIRED}
            width = len(names)
            for row, record in enumerate(reader, start=1):
                if len(record) != width:
                    raise DataError(name, f"row {row}", f"has {len(record)} fields, expected {width}")
                track_id = record[index["track_id"]].strip()
                if not track_id:
                    raise DataError(name, f"row {row}", "column 'track_id': empty")
                raw_type = record[index["agent_type"]]
                if agent_type_of(raw_type) != "pedestrian":
                    raise DataError(
                        name, f"row {row}", f"column 'agent_type': {raw_type!r} is not a pedestrian"
                    )
                t = _number(name, row, "timestamp_ms", record[index["timestamp_ms"]]) / 1000.0
                x = _number(name, row, "x", record[index["x"]])
                y = _number(name, row, "y", record[index["y"]])
                _number(name, row, "frame_id", record[index["frame_id"]])
                if track_id != current:
                    if track_id in finished:
                        raise DataError(
                            name,
                            f"row {row}",
                            f"column 'track_id': track {track_id!r} continues after other tracks; "
                            "the rows of a track must be contiguous",
                        )
                    flush()
                    current, times, xy = track_id, [], []
                elif not t > times[-1]:
                    what = "duplicate time" if t == times[-1] else "time goes backwards"
                    raise DataError(
                        name,
                        f"row {row}",
                        f"column 'timestamp_ms': {what} in track {track_id!r} ({t * 1000.0!r} ms after "
                        f"{times[-1] * 1000.0!r} ms)",
                    )
                times.append(t)
                xy.append((x, y))
        except csv.Error as exc:
            raise DataError(name, f"row {reader.line_num}", f"malformed CSV: {exc}") from None
        except UnicodeDecodeError as exc:
            raise DataError(name, "file", f"not UTF-8 text: {exc}") from None
    flush()
    return tracks


def load_sind_pedestrians(paths: str | Path | Iterable[str | Path]) -> TrackTable:
    """Read SinD pedestrian files into one table.

    Args:
        paths: ``Ped_smoothed_tracks.csv`` files and folders (searched recursively for them).

    Raises:
        DataError: a bad file (see :func:`read_sind_pedestrian_file`).
        FileNotFoundError: a path does not exist.
        ValueError: no pedestrian file was found, or two files give the same scene id.
    """
    files = find_sind_pedestrian_files(paths)
    if not files:
        raise ValueError(f"no {PEDESTRIAN_FILE_NAME} in {paths!r}")
    scenes: dict[str, Path] = {}
    tracks: list[Track] = []
    for f in files:
        scene = sind_scene_id(f)
        if scene in scenes:
            raise ValueError(f"{f} and {scenes[scene]} both give scene {scene!r}")
        scenes[scene] = f
        tracks.extend(read_sind_pedestrian_file(f, scene))
    return TrackTable.from_tracks(tracks)
