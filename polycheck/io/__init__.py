"""Importers from public datasets into track tables (:mod:`polycheck.tracks`).

- :mod:`polycheck.io.commonroad`: CommonRoad XML scenarios (NGSIM US101 / Lankershim / Peachtree, SinD
  windows), grouped into scenes and de-duplicated.
- :mod:`polycheck.io.sind`: SinD's ``Ped_smoothed_tracks.csv`` pedestrian files.
- :mod:`polycheck.io.convert`: the ``polycheck convert`` command.
- :func:`load_tracks`: any mix of the above and of track-table files, in one call.

Only the standard library and numpy are needed. The importers are loaded on first use, so that importing
:mod:`polycheck.io.convert` (the command) stays cheap.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names the lazy __getattr__ below provides
    from polycheck.io.commonroad import (
        CommonRoadFile,
        CommonRoadImport,
        RawObstacle,
        import_commonroad,
        load_commonroad,
        read_commonroad_file,
    )
    from polycheck.io.sind import load_sind_pedestrians, read_sind_pedestrian_file
    from polycheck.tracks import TrackTable

_EXPORTS = {
    "CommonRoadFile": "polycheck.io.commonroad",
    "CommonRoadImport": "polycheck.io.commonroad",
    "RawObstacle": "polycheck.io.commonroad",
    "import_commonroad": "polycheck.io.commonroad",
    "load_commonroad": "polycheck.io.commonroad",
    "read_commonroad_file": "polycheck.io.commonroad",
    "load_sind_pedestrians": "polycheck.io.sind",
    "read_sind_pedestrian_file": "polycheck.io.sind",
}

__all__ = [
    "CommonRoadFile",
    "CommonRoadImport",
    "RawObstacle",
    "import_commonroad",
    "load_commonroad",
    "load_sind_pedestrians",
    "load_tracks",
    "read_commonroad_file",
    "read_sind_pedestrian_file",
]


def __getattr__(name: str) -> Any:
    """Import an exported name from its module on first use."""
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _is_track_table(path: Path) -> bool:
    """Tell whether a ``.csv``/``.csv.gz`` file starts with the track-table header (Parquet: always)."""
    import gzip

    from polycheck.tracks import COLUMNS

    name = path.name.lower()
    if name.endswith(".parquet"):
        return True
    try:
        if name.endswith(".csv.gz"):
            with gzip.open(path, "rt", encoding="utf-8") as handle:
                first = handle.readline()
        else:
            with open(path, encoding="utf-8") as handle:
                first = handle.readline()
    except (OSError, EOFError, UnicodeDecodeError):
        return False
    return {h.strip() for h in first.strip().split(",")} == set(COLUMNS)


def load_tracks(paths: str | Path | Iterable[str | Path]) -> TrackTable:
    """Load tracks from any mix of track tables, CommonRoad files, SinD pedestrian files and folders.

    - ``*.xml``, ``*.xml.gz``: CommonRoad, all read together by
      :func:`polycheck.io.commonroad.import_commonroad` (so configurations of one map are de-duplicated
      across the inputs and SinD windows are stitched);
    - ``Ped_smoothed_tracks.csv``: SinD pedestrians (:func:`polycheck.io.sind.load_sind_pedestrians`);
    - ``*.csv``, ``*.csv.gz``, ``*.parquet``: track tables (:func:`polycheck.tracks.read_tracks`);
    - folders: searched recursively for all of these; a CSV inside a folder counts as a track table only
      when its header is the track-table header (so SinD's traffic-light files are ignored).

    Args:
        paths: files and folders.

    Returns:
        One table with every track (their ``(scene_id, track_id)`` must not repeat across inputs).

    Raises:
        DataError: a file cannot be read.
        FileNotFoundError: a path does not exist.
        ValueError: no input, an unknown file type, or the same track from two inputs.
    """
    from polycheck.io.commonroad import import_commonroad
    from polycheck.io.sind import PEDESTRIAN_FILE_NAME, load_sind_pedestrians
    from polycheck.tracks import TrackTable, read_tracks

    items = [paths] if isinstance(paths, (str, Path)) else list(paths)
    commonroad: set[Path] = set()
    pedestrians: set[Path] = set()
    tables: set[Path] = set()

    def classify(p: Path, from_folder: bool) -> None:
        name = p.name.lower()
        if name.endswith((".xml", ".xml.gz")):
            commonroad.add(p)
        elif p.name == PEDESTRIAN_FILE_NAME:
            pedestrians.add(p)
        elif name.endswith((".csv", ".csv.gz", ".parquet")):
            if not from_folder or _is_track_table(p):
                tables.add(p)
        elif not from_folder:
            raise ValueError(f"{p}: unknown input type (expected a track table, CommonRoad XML or SinD CSV)")

    for item in items:
        p = Path(item)
        if p.is_dir():
            for q in sorted(p.rglob("*")):
                if q.is_file():
                    classify(q, from_folder=True)
        elif p.is_file():
            classify(p, from_folder=False)
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    parts: list[TrackTable] = [read_tracks(p) for p in sorted(tables)]
    if commonroad:
        parts.append(import_commonroad(sorted(commonroad)).table)
    if pedestrians:
        parts.append(load_sind_pedestrians(sorted(pedestrians)))
    if not parts:
        raise ValueError(f"no tracks found in {paths!r}")
    return TrackTable.concat(parts)
