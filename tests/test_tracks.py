from __future__ import annotations

import builtins
import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polycheck.errors import DataError
from polycheck.tracks import (
    AGENT_TYPES,
    COLUMNS,
    PEDESTRIAN_EXTENT,
    Track,
    TrackTable,
    agent_type_of,
    read_tracks,
    write_tracks,
)

HEADER = ",".join(COLUMNS)


def make_track(
    scene: str = "L/s1",
    track_id: str = "1",
    n: int = 5,
    step: float = 0.1,
    agent_type: str = "vehicle",
    yaw: float | None = 0.5,
    t0: float = 0.0,
) -> Track:
    t = t0 + step * np.arange(n, dtype=np.float64)
    poses = np.column_stack(
        [np.arange(n, dtype=float), 2.0 * np.arange(n), np.full(n, np.nan if yaw is None else yaw)]
    )
    return Track(scene, track_id, agent_type, t, poses, 4.5, 2.0)


def sample_table() -> TrackTable:
    return TrackTable.from_tracks(
        [
            make_track("B/s2", "7", agent_type="bicyclist"),
            make_track("A/s1", "10", n=3),
            make_track("A/s1", "9", n=4, agent_type="pedestrian", yaw=None),
            make_track("A/s0", "1", n=2, agent_type="other"),
        ]
    )


# ---------------------------------------------------------------------------------------- agent types


@pytest.mark.parametrize(
    ("raw", "expected"),
    [
        ("car", "vehicle"),
        ("Car", "vehicle"),
        ("cars", "vehicle"),
        ("truck", "vehicle"),
        ("trucks", "vehicle"),
        ("bus", "vehicle"),
        ("buses", "vehicle"),
        (" BUS ", "vehicle"),
        ("taxi", "vehicle"),
        ("priorityVehicle", "vehicle"),
        ("bicycle", "bicyclist"),
        ("bicycles", "bicyclist"),
        ("motorcycle", "bicyclist"),
        ("Motorcycles", "bicyclist"),
        ("pedestrian", "pedestrian"),
        ("pedestrain", "pedestrian"),
        ("tricycle", "other"),
        ("tricycles", "other"),
        ("unknown", "other"),
        ("train", "other"),
        ("", "other"),
    ],
)
def test_agent_type_of(raw: str, expected: str) -> None:
    assert agent_type_of(raw) == expected


def test_agent_type_of_rejects_non_strings() -> None:
    with pytest.raises(TypeError):
        agent_type_of(3)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------- Track


def test_track_basics() -> None:
    track = make_track("US101/USA_US101-10_1", "500", n=11)
    assert track.location == "US101"
    assert len(track) == 11
    assert track.duration == pytest.approx(1.0)
    np.testing.assert_array_equal(track.extent, [4.5, 2.0])
    assert track.has_yaw
    assert not track.t.flags.writeable and not track.poses.flags.writeable
    assert track == make_track("US101/USA_US101-10_1", "500", n=11)
    assert track != make_track("US101/USA_US101-10_1", "501", n=11)


def test_track_copies_its_input() -> None:
    t = np.arange(3.0)
    poses = np.zeros((3, 3))
    track = Track("a/b", "1", "vehicle", t, poses, 1.0, 1.0)
    t[0] = 99.0
    poses[0, 0] = 99.0
    assert track.t[0] == 0.0 and track.poses[0, 0] == 0.0


def test_pedestrian_extent() -> None:
    assert PEDESTRIAN_EXTENT == (0.7, 0.7)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"t": [0.0, 0.1, 0.1]}, ValueError, r"t\[2\].*strictly increasing"),
        ({"t": [0.0, 0.2, 0.1]}, ValueError, r"t\[2\].*strictly increasing"),
        ({"t": [0.0, np.nan, 0.2]}, ValueError, r"t\[1\]"),
        ({"poses": [[0, 0, 0], [np.nan, 0, 0], [0, 0, 0]]}, ValueError, r"poses\[1, 0\]"),
        ({"poses": [[0, 0, 0], [0, 0, np.inf], [0, 0, 0]]}, ValueError, r"poses\[1, 2\]"),
        ({"poses": [[0, 0, 0], [0, 0, np.nan], [0, 0, 0]]}, ValueError, "finite for every sample"),
        ({"poses": [[0, 0, 0], [0, 0, 0]]}, ValueError, "shape"),
        ({"length": 0.0}, ValueError, "length"),
        ({"width": -1.0}, ValueError, "width"),
        ({"agent_type": "car"}, ValueError, "agent_type"),
        ({"scene_id": "no-location"}, ValueError, "scene_id"),
        ({"scene_id": "/x"}, ValueError, "scene_id"),
        ({"track_id": ""}, ValueError, "track_id"),
        ({"track_id": 5}, TypeError, "track_id"),
        ({"t": []}, ValueError, "at least one"),
    ],
)
def test_track_validation(kwargs: dict[str, object], error: type[Exception], match: str) -> None:
    args: dict[str, object] = {
        "scene_id": "a/b",
        "track_id": "1",
        "agent_type": "vehicle",
        "t": [0.0, 0.1, 0.2],
        "poses": np.zeros((3, 3)),
        "length": 4.0,
        "width": 2.0,
    }
    args.update(kwargs)
    if "t" in kwargs and kwargs["t"] == []:
        args["poses"] = np.zeros((0, 3))
    with pytest.raises(error, match=match):
        Track(**args)  # type: ignore[arg-type]


def test_window_on_sind_timestamps() -> None:
    # SinD: frame k at k * 100.1 ms; a 4 s / 8 s window from a sample holds 41 / 81 samples
    t = np.arange(300, dtype=np.float64) * 0.1001001001
    poses = np.zeros((300, 3))
    poses[:, 2] = np.nan
    track = Track("SinD-Xian/r", "P1", "pedestrian", t, poses, 0.7, 0.7)
    for start in (0, 17, 123):
        assert len(track.window(float(track.t[start]), 4.0)) == 41
        assert len(track.window(float(track.t[start]), 8.0)) == 81
        assert track.window(float(track.t[start]), 4.0).t[0] == track.t[start]


@settings(max_examples=60, deadline=None)
@given(
    jitter=st.lists(st.floats(-0.1, 0.1), min_size=200, max_size=200),
    start=st.integers(0, 100),
    seconds=st.sampled_from([1.0, 4.0, 8.0]),
)
def test_window_by_time_with_jittered_steps(jitter: list[float], start: int, seconds: float) -> None:
    # 10 Hz with up to +-10 % jitter on each timestamp: a window still holds exactly 10 * seconds + 1 samples
    t = 0.1 * np.arange(200) + 0.01 * np.array(jitter)
    track = Track("a/b", "1", "vehicle", t, np.zeros((200, 3)), 4.0, 2.0)
    window = track.window(float(t[start]), seconds, tol=0.03)
    assert len(window) == round(10 * seconds) + 1
    assert window.t[0] == t[start]


def test_window_ngsim_steps_and_errors() -> None:
    track = make_track(n=100)  # t = 0.1 * k, with float rounding
    assert len(track.window(2.0, 4.0)) == 41
    assert len(track.window(0.0, 0.0)) == 1
    assert len(track.window(9.5, 4.0)) == 5  # runs past the end: what there is
    with pytest.raises(ValueError, match="no sample"):
        track.window(20.0, 1.0)
    with pytest.raises(ValueError, match="duration"):
        track.window(0.0, -1.0)
    assert track.covers(2.0, 4.0) and not track.covers(8.0, 4.0)


def test_resample_interpolates_and_unwraps() -> None:
    t = np.array([0.0, 1.0, 2.0])
    poses = np.array([[0.0, 0.0, 3.1], [1.0, 2.0, -3.1], [3.0, 2.0, -3.0]])
    track = Track("a/b", "1", "vehicle", t, poses, 4.0, 2.0)
    out = track.resample([0.0, 0.5, 1.5, 2.0])
    np.testing.assert_allclose(out.poses[:, 0], [0.0, 0.5, 2.0, 3.0])
    np.testing.assert_allclose(out.poses[:, 1], [0.0, 1.0, 2.0, 2.0])
    # 3.1 -> -3.1 is a small left turn across +-pi, not a 6.2 rad spin
    assert out.poses[1, 2] == pytest.approx(math.pi, abs=1e-3)
    np.testing.assert_allclose(
        np.cos(out.poses[:, 2]), np.cos([3.1, math.pi, 2 * math.pi - 3.05, -3.0]), atol=1e-9
    )
    assert out.track_id == "1" and out.length == 4.0
    with pytest.raises(ValueError, match="outside"):
        track.resample([-0.1, 1.0])
    with pytest.raises(ValueError, match="outside"):
        track.resample([1.0, 2.5])
    with pytest.raises(ValueError, match="increasing"):
        track.resample([1.0, 0.5])


def test_resample_keeps_nan_yaw_and_own_times() -> None:
    pedestrian = make_track(yaw=None, agent_type="pedestrian", n=6)
    out = pedestrian.resample([0.05, 0.25])
    assert np.isnan(out.poses[:, 2]).all()
    vehicle = make_track(n=6)
    assert vehicle.resample(vehicle.t) == vehicle


# ------------------------------------------------------------------------------------------ TrackTable


def test_table_order_and_accessors() -> None:
    table = sample_table()
    assert len(table) == 5 + 3 + 4 + 2
    assert table.n_tracks == 4
    assert table.scene_ids == ("A/s0", "A/s1", "B/s2")
    assert table.locations == ("A", "B")
    keys = [(tr.scene_id, tr.track_id) for tr in table.tracks()]
    assert keys == [("A/s0", "1"), ("A/s1", "10"), ("A/s1", "9"), ("B/s2", "7")]  # string order of ids
    assert table.summary() == {"A": {"other": 1, "pedestrian": 1, "vehicle": 1}, "B": {"bicyclist": 1}}
    assert TrackTable.from_tracks(table.tracks()) == table
    assert not table.x.flags.writeable
    assert "location" in table.describe()


def test_table_select() -> None:
    table = sample_table()
    assert table.select(agent_type="vehicle").n_tracks == 1
    assert table.select(agent_type=["vehicle", "pedestrian"]).n_tracks == 2
    assert table.select(scene_ids=["A/s1"]).n_tracks == 2
    assert table.select(locations="B").summary() == {"B": {"bicyclist": 1}}
    assert len(table.select(scene_ids=["nope/x"])) == 0
    with pytest.raises(ValueError, match="agent_type"):
        table.select(agent_type="car")


def test_table_reorders_rows_into_canonical_order() -> None:
    table = sample_table()
    columns = table.columns()
    # put the last track first: rows of each track stay together and in time order
    last = table.scene_id == "B/s2"
    order = np.concatenate([np.flatnonzero(last), np.flatnonzero(~last)])
    shuffled = TrackTable.from_columns({k: v[order] for k, v in columns.items()})
    assert shuffled == table


def _columns(**changes: object) -> dict[str, object]:
    base: dict[str, object] = {
        "scene_id": ["a/b"] * 4,
        "track_id": ["1", "1", "2", "2"],
        "agent_type": ["vehicle"] * 4,
        "t": [0.0, 0.1, 0.0, 0.1],
        "x": [0.0, 1.0, 2.0, 3.0],
        "y": [0.0] * 4,
        "yaw": [0.0] * 4,
        "length": [4.0] * 4,
        "width": [2.0] * 4,
    }
    base.update(changes)
    return base


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"x": [0.0, np.nan, 2.0, 3.0]}, r"column 'x', row 1"),
        ({"y": [0.0, 0.0, np.inf, 0.0]}, r"column 'y', row 2"),
        ({"yaw": [0.0, 0.0, np.inf, 0.0]}, r"column 'yaw', row 2"),
        ({"yaw": [0.0, np.nan, 0.0, 0.0]}, r"column 'yaw', row 1"),
        ({"agent_type": ["vehicle", "vehicle", "car", "car"]}, r"column 'agent_type', row 2"),
        ({"agent_type": ["vehicle", "other", "vehicle", "vehicle"]}, r"column 'agent_type', row 1.*constant"),
        ({"t": [0.0, 0.0, 0.0, 0.1]}, r"column 't', row 1.*duplicate"),
        ({"t": [0.0, 0.1, 0.2, 0.1]}, r"column 't', row 3.*backwards"),
        ({"track_id": ["1", "2", "1", "2"]}, r"column 'track_id', row 2.*contiguous"),
        ({"track_id": ["1", "1", "", ""]}, r"column 'track_id', row 2.*empty"),
        ({"scene_id": ["a/b", "a/b", "ab", "ab"]}, r"column 'scene_id', row 2"),
        ({"length": [4.0, 4.0, 0.0, 0.0]}, r"column 'length', row 2"),
        ({"width": [2.0, 2.5, 2.0, 2.0]}, r"column 'width', row 1.*constant"),
        ({"x": [0.0, 1.0, 2.0]}, r"column 'x': has 3 rows"),
    ],
)
def test_table_validation_names_column_and_row(changes: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrackTable.from_columns(_columns(**changes))


def test_table_type_errors() -> None:
    with pytest.raises(TypeError, match="track_id"):
        TrackTable.from_columns(_columns(track_id=[1, 1, 2, 2]))
    with pytest.raises(TypeError, match="'x'"):
        TrackTable.from_columns(_columns(x=["a", "b", "c", "d"]))
    with pytest.raises(ValueError, match="missing"):
        TrackTable.from_columns({"scene_id": []})


def test_from_tracks_rejects_duplicates() -> None:
    with pytest.raises(ValueError, match="same scene_id/track_id"):
        TrackTable.from_tracks([make_track(), make_track()])


def test_empty_and_concat() -> None:
    empty = TrackTable.empty()
    assert len(empty) == 0 and empty.n_tracks == 0 and empty.summary() == {}
    table = sample_table()
    halves = [table.select(locations="A"), table.select(locations="B")]
    assert TrackTable.concat(halves) == table
    assert TrackTable.from_tracks([]) == empty


def test_rounded() -> None:
    poses = np.array([[1.234567, 2.0, 0.1234567], [1.0, 2.0, 0.0]])
    track = Track("a/b", "1", "vehicle", np.array([0.0, 0.1]), poses, 4.0, 2.0)
    table = TrackTable.from_tracks([track]).rounded(4, 5)
    assert table.x[0] == 1.2346 and table.yaw[0] == 0.12346


# ---------------------------------------------------------------------------------------------- files

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=40, deadline=None)
@given(
    xs=st.lists(finite, min_size=1, max_size=20),
    yaw=st.one_of(st.none(), finite),
    length=st.floats(min_value=1e-300, max_value=1e300),
    track_id=st.text(min_size=1, max_size=8).filter(lambda s: "\x00" not in s and s.strip() == s),
)
def test_csv_round_trip_is_exact(
    tmp_path_factory: pytest.TempPathFactory, xs: list[float], yaw: float | None, length: float, track_id: str
) -> None:
    n = len(xs)
    t = np.cumsum(np.full(n, 0.1001001001)) - 1e-3
    poses = np.column_stack([xs, np.asarray(xs)[::-1], np.full(n, np.nan if yaw is None else yaw)])
    table = TrackTable.from_tracks(
        [Track('Loc, with comma/scene "q"', track_id, "other", t, poses, length, 1e-3), make_track()]
    )
    folder = tmp_path_factory.mktemp("csv")
    for name in ("t.csv", "t.csv.gz"):
        write_tracks(table, folder / name)
        assert read_tracks(folder / name) == table


def test_csv_gz_is_deterministic(tmp_path: Path) -> None:
    table = sample_table()
    write_tracks(table, tmp_path / "a.csv.gz")
    write_tracks(table, tmp_path / "b.csv.gz")
    assert (tmp_path / "a.csv.gz").read_bytes() == (tmp_path / "b.csv.gz").read_bytes()
    text = gzip.decompress((tmp_path / "a.csv.gz").read_bytes()).decode()
    assert text.splitlines()[0] == HEADER
    assert ",nan," in text  # the pedestrian's yaw


def test_parquet_round_trip_is_exact(tmp_path: Path) -> None:
    pytest.importorskip("pyarrow", reason="Parquet needs pyarrow")
    table = sample_table()
    write_tracks(table, tmp_path / "t.parquet")
    assert read_tracks(tmp_path / "t.parquet") == table


def test_parquet_without_pyarrow(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def no_pyarrow(name: str, *args: object, **kwargs: object) -> object:
        if name == "pyarrow" or name.startswith("pyarrow."):
            raise ImportError("No module named 'pyarrow'")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    with pytest.raises(ImportError, match=r"pip install 'polycheck\[parquet\]'"):
        write_tracks(sample_table(), tmp_path / "t.parquet")
    with pytest.raises(ImportError, match=r"pip install 'polycheck\[parquet\]'"):
        read_tracks(tmp_path / "t.parquet")


def test_parquet_errors(tmp_path: Path) -> None:
    pa = pytest.importorskip("pyarrow", reason="Parquet needs pyarrow")
    import pyarrow.parquet as pq

    columns = {name: pa.array(list(values)) for name, values in sample_table().columns().items()}
    bad = dict(columns)
    bad["x"] = pa.array(["a"] * len(sample_table()))
    pq.write_table(pa.table(bad), tmp_path / "bad_type.parquet")
    with pytest.raises(DataError, match="column x") as info:
        read_tracks(tmp_path / "bad_type.parquet")
    assert info.value.file.endswith("bad_type.parquet")
    missing = {k: v for k, v in columns.items() if k != "width"}
    pq.write_table(pa.table(missing), tmp_path / "missing.parquet")
    with pytest.raises(DataError, match="column width"):
        read_tracks(tmp_path / "missing.parquet")
    nan_x = dict(columns)
    x = sample_table().x.copy()
    x[3] = np.nan
    nan_x["x"] = pa.array(x)
    pq.write_table(pa.table(nan_x), tmp_path / "nan.parquet")
    with pytest.raises(DataError, match="row 4"):
        read_tracks(tmp_path / "nan.parquet")


def test_unknown_file_type(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="file type"):
        write_tracks(sample_table(), tmp_path / "t.json")


GOOD_ROWS = [
    "L/s,1,vehicle,0.0,1.0,2.0,0.5,4.0,2.0",
    "L/s,1,vehicle,0.1,1.5,2.0,0.5,4.0,2.0",
    "L/s,2,pedestrian,0.0,1.0,2.0,nan,0.7,0.7",
    "L/s,2,pedestrian,0.1,1.0,2.1,,0.7,0.7",
]


def _write(tmp_path: Path, lines: list[str], name: str = "t.csv") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_read_handwritten_csv(tmp_path: Path) -> None:
    table = read_tracks(_write(tmp_path, [HEADER, *GOOD_ROWS]))
    assert table.n_tracks == 2
    assert np.isnan(table.yaw[2:]).all()
    # columns in another order are fine
    reordered = "width,length,yaw,y,x,t,agent_type,track_id,scene_id"
    rows = [",".join(reversed(r.split(","))) for r in GOOD_ROWS]
    assert read_tracks(_write(tmp_path, [reordered, *rows], "r.csv")) == table


@pytest.mark.parametrize(
    ("lines", "element", "reason"),
    [
        ([], "row 0", "header"),
        ([HEADER.replace("yaw", "heading"), *GOOD_ROWS], "column heading", "unknown column"),
        ([HEADER.replace(",width", ""), *GOOD_ROWS], "column width", "missing"),
        ([HEADER + ",x", *GOOD_ROWS], "column x", "twice"),
        ([HEADER, GOOD_ROWS[0], "L/s,1,vehicle,0.1,abc,2.0,0.5,4.0,2.0"], "row 2", "'x'.*not a number"),
        ([HEADER, GOOD_ROWS[0], "L/s,1,vehicle,0.1,nan,2.0,0.5,4.0,2.0"], "row 2", "'x'.*finite"),
        ([HEADER, GOOD_ROWS[0], "L/s,1,vehicle,0.1,1.0,inf,0.5,4.0,2.0"], "row 2", "'y'.*finite"),
        ([HEADER, GOOD_ROWS[0], "L/s,1,vehicle,0.1,1.0,2.0,-inf,4.0,2.0"], "row 2", "'yaw'.*finite"),
        ([HEADER, GOOD_ROWS[0], "L/s,1,car,0.1,1.0,2.0,0.5,4.0,2.0"], "row 2", "'agent_type'"),
        ([HEADER, GOOD_ROWS[0], "L/s,1,vehicle,0.0,1.0,2.0,0.5,4.0,2.0"], "row 2", "'t'.*duplicate"),
        ([HEADER, *GOOD_ROWS[:2], "L/s,1,vehicle,0.05,1.0,2.0,0.5,4.0,2.0"], "row 3", "'t'.*backwards"),
        ([HEADER, GOOD_ROWS[0], "L/s,1,vehicle,0.1,1.0,2.0"], "row 2", "6 fields"),
        ([HEADER, GOOD_ROWS[0], "L/s,,vehicle,0.1,1.0,2.0,0.5,4.0,2.0"], "row 2", "'track_id'.*empty"),
        ([HEADER, GOOD_ROWS[0], GOOD_ROWS[2], "L/s,1,vehicle,0.2,1,2,0.5,4.0,2.0"], "row 3", "contiguous"),
    ],
)
def test_read_errors_name_file_and_row(tmp_path: Path, lines: list[str], element: str, reason: str) -> None:
    path = _write(tmp_path, lines) if lines else tmp_path / "empty.csv"
    if not lines:
        path.write_text("", encoding="utf-8")
    with pytest.raises(DataError, match=reason) as info:
        read_tracks(path)
    assert info.value.file == str(path)
    assert info.value.element == element


def test_read_errors_in_gzip(tmp_path: Path) -> None:
    path = tmp_path / "t.csv.gz"
    path.write_bytes(
        gzip.compress(("\n".join([HEADER, GOOD_ROWS[0], "L/s,1,vehicle,0.0,1,2,0,4,2"]) + "\n").encode())
    )
    with pytest.raises(DataError, match="duplicate") as info:
        read_tracks(path)
    assert info.value.element == "row 2"
    path.write_bytes(gzip.compress(("\n".join([HEADER, *GOOD_ROWS]) + "\n").encode())[:-20])
    with pytest.raises(DataError, match="cannot read"):
        read_tracks(path)


def test_sample_ngsim_table(SAMPLE_DIR: Path) -> None:
    table = read_tracks(SAMPLE_DIR / "ngsim_tracks.csv.gz")
    assert table.summary() == {
        "Lankershim": {"vehicle": 1322},
        "Peachtree": {"vehicle": 86},
        "US101": {"vehicle": 961},
    }
    assert len(table.scene_ids) == 64
    assert set(np.unique(table.agent_type)) <= set(AGENT_TYPES)
    durations = np.array([tr.duration for tr in table.iter_tracks()])
    assert int(np.sum(durations >= 5.0 - 1e-9)) == 1531
    assert int(np.sum(durations >= 9.0 - 1e-9)) == 379
