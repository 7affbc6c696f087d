"""``polycheck convert``: import CommonRoad scenarios and SinD pedestrian files into one track table.

Example::

    polycheck convert --commonroad ../shared/data/ngsim --out tracks.csv.gz --xy-decimals 4 --yaw-decimals 5
    polycheck convert --sind ../shared/data/sind/sotif_sind/Data --out pedestrians.csv.gz

prints what was read (scenes, duplicates removed, skipped files) and a summary per location and agent
type. The output type follows the file name (``.csv``, ``.csv.gz``, ``.parquet``); see
:mod:`polycheck.tracks` for the format. Importing this module is cheap: the importers load in ``run``.
"""

from __future__ import annotations

import argparse
import sys

from polycheck.cli import Command

__all__ = ["COMMAND"]


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--commonroad",
        nargs="+",
        default=[],
        metavar="DIR_OR_FILE",
        help="CommonRoad .xml/.xml.gz files or folders (searched recursively); SinD windows are stitched",
    )
    parser.add_argument(
        "--sind",
        nargs="+",
        default=[],
        metavar="DIR_OR_FILE",
        help="SinD Ped_smoothed_tracks.csv files or folders (searched recursively)",
    )
    parser.add_argument("--out", required=True, help="output track table (.csv, .csv.gz or .parquet)")
    parser.add_argument("--xy-decimals", type=int, default=None, help="round x and y to this many decimals")
    parser.add_argument("--yaw-decimals", type=int, default=None, help="round yaw to this many decimals")
    parser.add_argument(
        "--keep-pedestrian-orientation",
        action="store_true",
        help="keep CommonRoad pedestrians' orientation (default NaN: it is the walking direction, 0 at rest)",
    )


def _run(args: argparse.Namespace) -> int:
    from polycheck.errors import DataError
    from polycheck.io.commonroad import import_commonroad
    from polycheck.io.sind import load_sind_pedestrians
    from polycheck.tracks import TrackTable, write_tracks

    if not args.commonroad and not args.sind:
        print("polycheck convert: give --commonroad and/or --sind inputs", file=sys.stderr)
        return 2
    try:
        parts: list[TrackTable] = []
        if args.commonroad:
            report = import_commonroad(
                args.commonroad, keep_pedestrian_orientation=args.keep_pedestrian_orientation
            )
            print(report.describe())
            parts.append(report.table)
        if args.sind:
            pedestrians = load_sind_pedestrians(args.sind)
            print(f"SinD pedestrians: {pedestrians.n_tracks} tracks in {len(pedestrians.scene_ids)} scenes")
            parts.append(pedestrians)
        table = TrackTable.concat(parts)
        if args.xy_decimals is not None or args.yaw_decimals is not None:
            table = table.rounded(args.xy_decimals, args.yaw_decimals)
        write_tracks(table, args.out)
    except (DataError, FileNotFoundError, ValueError) as exc:
        print(f"polycheck convert: {exc}", file=sys.stderr)
        return 1
    print()
    print(table.describe())
    print(f"\nwrote {len(table)} rows, {table.n_tracks} tracks to {args.out}")
    return 0


COMMAND = Command(
    help="Import CommonRoad scenarios and SinD pedestrian tracks into a track table (CSV or Parquet).",
    add_arguments=_add_arguments,
    run=_run,
    extra=None,
)
