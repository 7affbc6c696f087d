"""Regenerate ``data/sample/`` from the shared data folder (see DATA.md).

Usage, from the repository root::

    python data/make_sample.py --shared ../shared

Writes:

- ``data/sample/ngsim_tracks.csv.gz``: every NGSIM track of ``<shared>/data/ngsim`` after scene grouping and
  de-duplication (:func:`polycheck.io.commonroad.import_commonroad`), values exactly as in the XML files.
  They are written with about five significant digits, so rounding x/y to 1e-4 m and yaw to 1e-5 rad would
  not make the file smaller (Python's shortest float repr already gives the source text); it would only
  change 15 positions (<= 5e-5 m) and 107 headings (<= 5e-6 rad). The script prints that check.
- ``data/sample/commonroad/ngsim/<location>/``: raw CommonRoad files copied byte for byte: the three
  configurations of US101-14 (they share their obstacles; the third lacks one), US101-11_1 (the demo's scene:
  a test-split recording with its lanelet map) and one occupancy-set file.
- ``data/sample/commonroad/sind/``: the first two SinD CommonRoad windows of recording 8_3_1, byte for byte,
  with the drivability checker's licence and the SinD notice.
- ``data/sample/sind/Xian/Xian_412_m1/Ped_smoothed_tracks.csv``: the header and all rows of five whole
  pedestrian tracks of the Xi'an recording, lines unchanged, with SinD's licence and notice.

The script is deterministic: the same shared data give the same bytes.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
SAMPLE = REPO_ROOT / "data" / "sample"

NGSIM_RAW = {
    "US101": [
        "USA_US101-14_1_T-1.xml.gz",
        "USA_US101-14_5_T-1.xml.gz",
        "USA_US101-14_6_T-1.xml.gz",
        "USA_US101-11_1_T-1.xml.gz",
        "USA_US101-1_1_S-1.xml.gz",
    ],
}
SIND_WINDOWS = ["CHN_SIND-831_1_T-75.cr.xml.gz", "CHN_SIND-831_75_T-150.cr.xml.gz"]
SIND_PED_RECORDING = ("Xian", "Xian_412_m1")
SIND_PED_TRACKS = ("P0", "P4", "P10", "P14", "P15")
MAX_SAMPLE_BYTES = 3 * 1024 * 1024

SIND_NOTICE = """\
SinD material: NOT FOR COMMERCIAL USE.

The trajectories in this folder come from SinD, "A Drone Dataset at Signalized Intersection in China"
(Xu, Shao, Li, Yang, Wang, Huang, Lv, Wang; IEEE ITSC 2022, doi:10.1109/ITSC55140.2022.9921959),
https://github.com/SOTIF-AVLab/SinD. Its LICENSE file (copied here as LICENSE_SinD.txt) is the CC0 1.0 text
with the inserted statement "This dataset is not Permitted for commercial purposes." Cite the paper above
when you use these data. See DATA.md at the repository root for the exact origin of each file.
"""


def _copy(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source, target)


def _ngsim_table(shared: Path, out: Path) -> None:
    from polycheck.io.commonroad import import_commonroad
    from polycheck.tracks import write_tracks

    report = import_commonroad(shared / "data" / "ngsim")
    print(report.describe())
    table = report.table
    rounded = table.rounded(4, 5)
    for name in ("x", "y", "yaw"):
        change = np.abs(getattr(rounded, name) - getattr(table, name))
        print(
            f"rounding {name} would change {int(np.sum(change > 1e-12))} values, by up to {change.max():.2g}"
        )
    write_tracks(table, out)
    print(table.describe())


def _sind_pedestrian_excerpt(shared: Path, out: Path) -> None:
    city, recording = SIND_PED_RECORDING
    source = shared / "data" / "sind" / "sotif_sind" / "Data" / city / recording / "Ped_smoothed_tracks.csv"
    lines = source.read_text(encoding="utf-8").splitlines(keepends=True)
    kept = [lines[0]] + [line for line in lines[1:] if line.split(",", 1)[0] in SIND_PED_TRACKS]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("".join(kept), encoding="utf-8", newline="")
    print(f"{out.relative_to(REPO_ROOT)}: {len(kept) - 1} rows of tracks {', '.join(SIND_PED_TRACKS)}")


def main(argv: list[str] | None = None) -> int:
    """Regenerate data/sample; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shared", default="../shared", help="the shared folder (default: ../shared)")
    args = parser.parse_args(argv)
    shared = Path(args.shared)
    if not shared.is_absolute():
        shared = (REPO_ROOT / shared).resolve()
    if not (shared / "data").is_dir():
        print(f"{shared / 'data'}: not found", file=sys.stderr)
        return 1
    if SAMPLE.exists():
        shutil.rmtree(SAMPLE)
    SAMPLE.mkdir(parents=True)

    _ngsim_table(shared, SAMPLE / "ngsim_tracks.csv.gz")

    for location, names in NGSIM_RAW.items():
        for name in names:
            source = shared / "data" / "ngsim" / "scenarios" / "NGSIM" / location / name
            _copy(source, SAMPLE / "commonroad" / "ngsim" / location / name)

    sind_cr = shared / "data" / "sind" / "commonroad_sind"
    for name in [*SIND_WINDOWS, "LICENSE_commonroad-drivability-checker.txt"]:
        _copy(sind_cr / name, SAMPLE / "commonroad" / "sind" / name)
    sotif = shared / "data" / "sind" / "sotif_sind"
    for folder in (SAMPLE / "commonroad" / "sind", SAMPLE / "sind"):
        _copy(sotif / "LICENSE", folder / "LICENSE_SinD.txt")
        (folder / "NOTICE.txt").write_text(SIND_NOTICE, encoding="utf-8")

    city, recording = SIND_PED_RECORDING
    _sind_pedestrian_excerpt(shared, SAMPLE / "sind" / city / recording / "Ped_smoothed_tracks.csv")

    files = sorted(p for p in SAMPLE.rglob("*") if p.is_file())
    total = sum(p.stat().st_size for p in files)
    for p in files:
        print(f"{p.stat().st_size:>10,d}  {p.relative_to(REPO_ROOT)}")
    print(f"{total:>10,d}  total")
    if total > MAX_SAMPLE_BYTES:
        print(f"error: the sample exceeds {MAX_SAMPLE_BYTES:,d} bytes", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
