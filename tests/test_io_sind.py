from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from polycheck.errors import DataError
from polycheck.io.sind import load_sind_pedestrians, read_sind_pedestrian_file, sind_scene_id
from polycheck.tracks import PEDESTRIAN_EXTENT

HEADER = "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,ax,ay"


@pytest.fixture(scope="module")
def sample_file(SAMPLE_DIR: Path) -> Path:
    return SAMPLE_DIR / "sind" / "Xian" / "Xian_412_m1" / "Ped_smoothed_tracks.csv"


def test_sample_excerpt(sample_file: Path, SAMPLE_DIR: Path) -> None:
    table = load_sind_pedestrians(SAMPLE_DIR / "sind")
    assert table.summary() == {"SinD-Xian": {"pedestrian": 5}}
    assert table.scene_ids == ("SinD-Xian/Xian_412_m1",)
    assert len(table) == 355
    assert np.isnan(table.yaw).all()
    assert set(table.length) == {PEDESTRIAN_EXTENT[0]} and set(table.width) == {PEDESTRIAN_EXTENT[1]}
    with open(sample_file, newline="") as handle:
        rows = list(csv.DictReader(handle))
    by_id = {tr.track_id: tr for tr in table.tracks()}
    assert set(by_id) == {"P0", "P4", "P10", "P14", "P15"}
    first = rows[0]
    track = by_id[first["track_id"]]
    assert track.t[0] == float(first["timestamp_ms"]) / 1000.0
    assert (track.poses[0, 0], track.poses[0, 1]) == (float(first["x"]), float(first["y"]))
    steps = np.concatenate([np.diff(tr.t) for tr in table.tracks()])
    np.testing.assert_allclose(steps, 0.1001001, rtol=1e-6)  # 29.97 Hz / 3


def test_windows_on_sind_time(SAMPLE_DIR: Path) -> None:
    table = load_sind_pedestrians(SAMPLE_DIR / "sind")
    track = next(tr for tr in table.tracks() if tr.track_id == "P10")  # 145 samples, 14.4 s
    assert len(track.window(float(track.t[0]), 4.0)) == 41
    assert len(track.window(float(track.t[3]), 8.0)) == 81
    assert track.location == "SinD-Xian"


def test_read_single_file_in_file_order(sample_file: Path) -> None:
    tracks = read_sind_pedestrian_file(sample_file)
    assert [tr.track_id for tr in tracks] == ["P0", "P4", "P10", "P14", "P15"]
    custom = read_sind_pedestrian_file(sample_file, scene_id="SinD-Test/rec")
    assert custom[0].scene_id == "SinD-Test/rec"


def test_scene_id_from_folders(tmp_path: Path) -> None:
    assert (
        sind_scene_id(tmp_path / "Xi'an" / "Xi'an_412_m1" / "Ped_smoothed_tracks.csv")
        == "SinD-Xian/Xian_412_m1"
    )


ROWS = [
    "P1,0,0.0,pedestrian,1.0,2.0,0.1,0.0,0.0,0.0",
    "P1,1,100.10010010010011,pedestrian,1.01,2.0,0.1,0.0,0.0,0.0",
    "P2,5,500.5005005005005,pedestrian,3.0,4.0,0.0,0.0,0.0,0.0",
]


def _recording(tmp_path: Path, lines: list[str]) -> Path:
    path = tmp_path / "Chongqing" / "6_22_NR_1" / "Ped_smoothed_tracks.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_handwritten_file(tmp_path: Path) -> None:
    path = _recording(tmp_path, [HEADER, *ROWS])
    table = load_sind_pedestrians(path)
    assert table.scene_ids == ("SinD-Chongqing/6_22_NR_1",) and table.n_tracks == 2
    # folders are searched recursively
    assert load_sind_pedestrians(tmp_path) == table


@pytest.mark.parametrize(
    ("lines", "element", "reason"),
    [
        ([HEADER.replace("timestamp_ms", "time")], "column timestamp_ms", "missing"),
        ([HEADER, ROWS[0], "P1,1,100.1,pedestrian,abc,2.0,0,0,0,0"], "row 2", "'x'.*not a number"),
        ([HEADER, ROWS[0], "P1,1,100.1,pedestrian,nan,2.0,0,0,0,0"], "row 2", "'x'.*finite"),
        ([HEADER, ROWS[0], "P1,1,100.1,pedestrian,1.0,inf,0,0,0,0"], "row 2", "'y'.*finite"),
        ([HEADER, ROWS[0], "P1,1,,pedestrian,1.0,2.0,0,0,0,0"], "row 2", "'timestamp_ms'"),
        ([HEADER, ROWS[0], "P1,1,0.0,pedestrian,1.0,2.0,0,0,0,0"], "row 2", "duplicate time"),
        ([HEADER, *ROWS[:2], "P1,2,50.0,pedestrian,1.0,2.0,0,0,0,0"], "row 3", "backwards"),
        ([HEADER, ROWS[0], "P1,1,100.1,car,1.0,2.0,0,0,0,0"], "row 2", "not a pedestrian"),
        ([HEADER, ROWS[0], "P1,1,100.1,pedestrian,1.0"], "row 2", "5 fields"),
        ([HEADER, ROWS[0], ROWS[2], "P1,9,900.9,pedestrian,1.0,2.0,0,0,0,0"], "row 3", "contiguous"),
        ([HEADER, ",1,100.1,pedestrian,1.0,2.0,0,0,0,0"], "row 1", "empty"),
        ([HEADER, ROWS[0], "P1,x,100.1,pedestrian,1.0,2.0,0,0,0,0"], "row 2", "'frame_id'"),
    ],
)
def test_bad_records_name_file_and_row(tmp_path: Path, lines: list[str], element: str, reason: str) -> None:
    path = _recording(tmp_path, lines)
    with pytest.raises(DataError, match=reason) as info:
        load_sind_pedestrians(path)
    assert info.value.file == str(path)
    assert info.value.element == element


def test_missing_inputs(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_sind_pedestrians(tmp_path / "nope")
    with pytest.raises(ValueError, match=r"no Ped_smoothed_tracks\.csv"):
        load_sind_pedestrians(tmp_path)
    empty = _recording(tmp_path, [])
    empty.write_text("", encoding="utf-8")
    with pytest.raises(DataError, match="header"):
        read_sind_pedestrian_file(empty)
