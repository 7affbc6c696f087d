from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

from polycheck.errors import DataError
from polycheck.io.commonroad import (
    SIND_DOWNSAMPLE,
    import_commonroad,
    load_commonroad,
    read_commonroad_file,
    scene_name_of,
)
from polycheck.tracks import read_tracks

US101_14 = ["USA_US101-14_1_T-1.xml.gz", "USA_US101-14_5_T-1.xml.gz", "USA_US101-14_6_T-1.xml.gz"]
S1_FILE = "USA_US101-1_1_S-1.xml.gz"
SIND_WINDOWS = ["CHN_SIND-831_1_T-75.cr.xml.gz", "CHN_SIND-831_75_T-150.cr.xml.gz"]


@pytest.fixture(scope="module")
def ngsim_dir(SAMPLE_DIR: Path) -> Path:
    return SAMPLE_DIR / "commonroad" / "ngsim"


@pytest.fixture(scope="module")
def sind_dir(SAMPLE_DIR: Path) -> Path:
    return SAMPLE_DIR / "commonroad" / "sind"


# ------------------------------------------------------------------------------- synthetic XML files


def state_xml(
    step: object, x: object = 1.0, y: object = 2.0, orientation: object = 0.5, tag: str = "state"
) -> str:
    return (
        f"<{tag}><position><point><x>{x}</x><y>{y}</y></point></position>"
        f"<orientation><exact>{orientation}</exact></orientation><time><exact>{step}</exact></time>"
        f"<velocity><exact>10.0</exact></velocity></{tag}>"
    )


def obstacle_xml(
    oid: object,
    states: list[tuple[object, object, object, object]],
    obstacle_type: str = "car",
    shape: str = "<rectangle><length>4.5</length><width>2.0</width></rectangle>",
) -> str:
    first, *rest = states
    trajectory = "".join(state_xml(*s) for s in rest)
    return (
        f'<dynamicObstacle id="{oid}"><type>{obstacle_type}</type><shape>{shape}</shape>'
        f"{state_xml(*first, tag='initialState')}<trajectory>{trajectory}</trajectory></dynamicObstacle>"
    )


def scenario_xml(obstacles: list[str], benchmark: str = "TEST-1_1_T-1", dt: str = "0.1") -> str:
    return (
        f'<?xml version="1.0" ?>\n<commonRoad benchmarkID="{benchmark}" commonRoadVersion="2020a" '
        f'timeStepSize="{dt}">\n'
        '<lanelet id="1"><leftBound><point><x>0</x><y>0</y></point></leftBound></lanelet>\n'
        + "\n".join(obstacles)
        + "\n</commonRoad>\n"
    )


def straight(
    n: int, x0: float = 0.0, speed: float = 1.0, step0: int = 0
) -> list[tuple[object, object, object, object]]:
    return [(step0 + k, x0 + speed * k, 5.0, 0.0) for k in range(n)]


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.name.endswith(".gz"):
        path.write_bytes(gzip.compress(text.encode()))
    else:
        path.write_text(text, encoding="utf-8")
    return path


# ----------------------------------------------------------------------------------------- reading


def test_read_sample_file(ngsim_dir: Path) -> None:
    f = read_commonroad_file(ngsim_dir / "US101" / US101_14[0])
    assert f.benchmark_id == "USA_US101-14_1_T-1"
    assert f.version == "2020a"
    assert f.time_step_size == 0.1
    assert len(f.obstacles) == 34 and f.skipped == ()
    for raw in f.obstacles:
        assert raw.raw_type == "car" and raw.shape == "rectangle"
        assert raw.poses.shape == (raw.time_steps.size, 3)
        assert np.all(np.diff(raw.time_steps) == 1)
        assert np.isfinite(raw.poses).all() and np.isfinite(raw.velocity).all()


def test_read_occupancy_file_skips_obstacles(ngsim_dir: Path) -> None:
    f = read_commonroad_file(ngsim_dir / "US101" / S1_FILE)
    assert f.obstacles == ()
    assert len(f.skipped) == 2
    assert all("occupancySet" in reason for _, reason in f.skipped)


def test_scene_name_of() -> None:
    assert scene_name_of("USA_US101-2_1_T-1.xml.gz") == "USA_US101-2_1"
    assert scene_name_of("USA_US101-2_2_S-1.xml") == "USA_US101-2_2"
    assert scene_name_of("CHN_SIND-831_1_T-75.cr.xml.gz") == "CHN_SIND-831_1"
    assert scene_name_of("plain.xml") == "plain"


# ---------------------------------------------------------------------------- scenes and de-dup


def test_sample_configs_form_one_scene_without_duplicates(ngsim_dir: Path) -> None:
    whole = import_commonroad(ngsim_dir)  # the sample also holds the demo's recording, its own scene
    assert set(whole.scenes) == {"US101/USA_US101-14_1", "US101/USA_US101-11_1"}
    result = import_commonroad([ngsim_dir / "US101" / n for n in [*US101_14, S1_FILE]])
    assert result.scenes == {"US101/USA_US101-14_1": tuple(US101_14)}
    assert [Path(p).name for p, _ in result.skipped_files] == [S1_FILE]
    assert "occupancySet" in result.skipped_files[0][1]
    assert result.skipped_obstacles == 2
    counts = [len(read_commonroad_file(ngsim_dir / "US101" / n).obstacles) for n in US101_14]
    assert counts == [34, 34, 33]
    table = result.table
    assert table.n_tracks == 34  # the union: every shared obstacle once
    assert result.obstacles_read == 101 and result.duplicates_removed == 101 - 34
    assert result.renamed == ()
    ids = [tr.track_id for tr in table.tracks()]
    assert len(set(ids)) == len(ids)
    assert result.speed_ratio["US101/USA_US101-14_1"] == pytest.approx(1.0, abs=0.05)
    # the obstacle that 14_6 lacks is there, from the other files
    in_6 = {raw.obstacle_id for raw in read_commonroad_file(ngsim_dir / "US101" / US101_14[2]).obstacles}
    assert len(set(ids) - in_6) == 1
    assert "3 files -> 1 scenes" in result.describe()


def test_sample_raw_files_match_the_shipped_table(ngsim_dir: Path, SAMPLE_DIR: Path) -> None:
    ours = load_commonroad([ngsim_dir / "US101" / n for n in US101_14])
    shipped = read_tracks(SAMPLE_DIR / "ngsim_tracks.csv.gz").select(scene_ids=["US101/USA_US101-14_1"])
    assert ours == shipped


def test_single_file_is_its_own_scene(ngsim_dir: Path) -> None:
    result = import_commonroad(ngsim_dir / "US101" / US101_14[2])
    assert list(result.scenes) == ["US101/USA_US101-14_6"]
    assert result.table.n_tracks == 33
    track = result.table.tracks()[0]
    assert track.agent_type == "vehicle"
    np.testing.assert_allclose(np.diff(track.t), 0.1)


def test_numbers_compare_as_floats_and_ids_are_made_unique(tmp_path: Path) -> None:
    a = [obstacle_xml(1, [(0, "1", "2", "-2"), (1, "1.5", "2", "-2")]), obstacle_xml(2, straight(3))]
    b = [
        obstacle_xml(1, [(0, "1.0", "2.0", "-2.0"), (1, "1.50", "2", "-2.0")]),  # same as a's 1
        obstacle_xml(2, straight(3, x0=10.0)),  # another car with id 2
        obstacle_xml(3, straight(2, x0=-5.0)),
    ]
    c = [obstacle_xml(7, straight(4, x0=100.0))]  # shares nothing: a scene of its own
    write(tmp_path / "Site" / "M-1_2_T-1.xml", scenario_xml(b))
    write(tmp_path / "Site" / "M-1_1_T-1.xml.gz", scenario_xml(a))
    write(tmp_path / "Site" / "M-2_1_T-1.xml", scenario_xml(c))
    result = import_commonroad(tmp_path)
    assert result.scenes == {
        "Site/M-1_1": ("M-1_1_T-1.xml.gz", "M-1_2_T-1.xml"),
        "Site/M-2_1": ("M-2_1_T-1.xml",),
    }
    tracks = {(tr.scene_id, tr.track_id): tr for tr in result.table.tracks()}
    assert sorted(tracks) == [
        ("Site/M-1_1", "1"),
        ("Site/M-1_1", "2"),
        ("Site/M-1_1", "2#2"),
        ("Site/M-1_1", "3"),
        ("Site/M-2_1", "7"),
    ]
    assert result.renamed == (("Site/M-1_1", "2", "2#2"),)
    assert result.duplicates_removed == 1
    assert tracks[("Site/M-1_1", "2#2")].poses[0, 0] == 10.0


def test_circle_shape_pedestrian_and_2018b_obstacles(tmp_path: Path) -> None:
    pedestrian = obstacle_xml(5, straight(3), "pedestrian", "<circle><radius>0.35</radius></circle>")
    old_style = (
        obstacle_xml(6, straight(3))
        .replace("<dynamicObstacle", "<obstacle")
        .replace("</dynamicObstacle>", "</obstacle>")
        .replace("<type>", "<role>dynamic</role><type>")
    )
    static = '<obstacle id="9"><role>static</role><type>parkedVehicle</type></obstacle>'
    write(tmp_path / "X" / "a.xml", scenario_xml([pedestrian, old_style, static]))
    table = load_commonroad(tmp_path)
    ped, car = table.tracks()
    assert (ped.agent_type, ped.length, ped.width) == ("pedestrian", 0.7, 0.7)
    assert np.isnan(ped.poses[:, 2]).all()
    assert car.track_id == "6" and car.agent_type == "vehicle"
    kept = load_commonroad(tmp_path, keep_pedestrian_orientation=True)
    assert kept.tracks()[0].has_yaw


@pytest.mark.parametrize(
    ("states", "element", "reason"),
    [
        (
            [(0, 1, 2, 0), (1, 1, 2, 0), (2, 1, 2, 0), (3, 1, 2, 0)],
            "dynamicObstacle[id=500]/trajectory/state[3]/position",
            "missing element",
        ),
        (
            [(0, 1, 2, 0), (1, "abc", 2, 0)],
            "dynamicObstacle[id=500]/trajectory/state[1]/position/point/x",
            "not a number",
        ),
        (
            [(0, 1, 2, 0), (1, 1, "nan", 0)],
            "dynamicObstacle[id=500]/trajectory/state[1]/position/point/y",
            "finite",
        ),
        (
            [(0, 1, 2, 0), (1, 1, 2, "inf")],
            "dynamicObstacle[id=500]/trajectory/state[1]/orientation/exact",
            "finite",
        ),
        (
            [(0, 1, 2, 0), (2, 1, 2, 0), (2, 1, 2, 0)],
            "dynamicObstacle[id=500]/trajectory/state[2]/time",
            "does not increase",
        ),
        ([(0, 1, 2, 0), (1.5, 1, 2, 0)], "dynamicObstacle[id=500]/trajectory/state[1]/time/exact", "integer"),
        ([(0, 1, "", 0)], "dynamicObstacle[id=500]/initialState/position/point/y", "empty"),
    ],
)
def test_bad_states_name_the_element(
    tmp_path: Path, states: list[tuple[object, ...]], element: str, reason: str
) -> None:
    text = scenario_xml([obstacle_xml(499, straight(2)), obstacle_xml(500, states)])  # type: ignore[arg-type]
    if element.endswith("state[3]/position"):
        # drop the position of the third trajectory state
        parts = text.split("<state>")
        parts[4] = parts[4].replace(
            "<position><point><x>1</x><y>2</y></point></position>", "", 1
        )  # 499 has one
        text = "<state>".join(parts)
    path = write(tmp_path / "bad.xml.gz", text)
    with pytest.raises(DataError, match=reason) as info:
        read_commonroad_file(path)
    assert info.value.file == str(path)
    assert info.value.element == element


def test_other_malformed_files(tmp_path: Path) -> None:
    good = scenario_xml([obstacle_xml(500, straight(40))])
    cut = good[: good.index("<state>", len(good) // 2) + 60]
    path = write(tmp_path / "truncated.xml", cut)
    with pytest.raises(DataError, match="truncated") as info:
        read_commonroad_file(path)
    assert info.value.element.startswith("dynamicObstacle[id=500]/trajectory/state[")
    gz = tmp_path / "truncated.xml.gz"
    gz.write_bytes(gzip.compress(good.encode())[:-30])
    with pytest.raises(DataError, match="truncated or corrupt"):
        read_commonroad_file(gz)
    cases = {
        "no_dt.xml": (good.replace(' timeStepSize="0.1"', ""), "commonRoad@timeStepSize", "missing"),
        "bad_dt.xml": (
            good.replace('timeStepSize="0.1"', 'timeStepSize="fast"'),
            "commonRoad@timeStepSize",
            "number",
        ),
        "polygon.xml": (
            scenario_xml(
                [obstacle_xml(8, straight(2), shape="<polygon><point><x>0</x><y>0</y></point></polygon>")]
            ),
            "dynamicObstacle[id=8]/shape/polygon",
            "unsupported shape",
        ),
        "no_type.xml": (good.replace("<type>car</type>", ""), "dynamicObstacle[id=500]/type", "missing"),
        "root.xml": ("<scenario/>", "scenario", "root"),
    }
    for name, (text, element, reason) in cases.items():
        with pytest.raises(DataError, match=reason) as info:
            read_commonroad_file(write(tmp_path / name, text))
        assert info.value.element == element, name
    with pytest.raises(FileNotFoundError):
        read_commonroad_file(tmp_path / "nope.xml")
    with pytest.raises(FileNotFoundError):
        import_commonroad(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="no CommonRoad file"):
        import_commonroad(empty)


# ---------------------------------------------------------------------------------------- SinD windows


def test_sind_windows_are_stitched(sind_dir: Path) -> None:
    result = import_commonroad(sind_dir)
    assert result.scenes == {"SinD-Tianjin/8_3_1": tuple(SIND_WINDOWS)}
    table = result.table
    assert set(table.summary()["SinD-Tianjin"]) == {"bicyclist", "pedestrian", "vehicle"}
    w0, w1 = (read_commonroad_file(sind_dir / n) for n in SIND_WINDOWS)
    ids0 = {r.obstacle_id for r in w0.obstacles}
    ids1 = {r.obstacle_id for r in w1.obstacles}
    assert table.n_tracks == len(ids0 | ids1)  # one track per obstacle id
    assert result.renamed == ()
    # one step is SIND_DOWNSAMPLE frames of 0.1 s; window 1 starts one frame after window 0's last step
    assert SIND_DOWNSAMPLE == 5
    assert result.speed_ratio["SinD-Tianjin/8_3_1"] == pytest.approx(1.0, abs=0.05)
    tracks = {tr.track_id: tr for tr in table.tracks()}
    crossing = sorted(
        oid
        for oid in ids0 & ids1
        if next(r for r in w0.obstacles if r.obstacle_id == oid).time_steps[-1] == 75
    )
    assert crossing
    for oid in crossing:
        t = tracks[oid].t
        assert 37.5 in t and 37.6 in t  # step 75 = frame 375; the next window starts at frame 376
        steps = np.round(np.diff(t), 9)
        assert set(steps.tolist()) <= {0.5, 0.1}
        assert np.sum(steps == 0.1) == 1
    raw0 = next(r for r in w0.obstacles if r.obstacle_id == crossing[0])
    raw1 = next(r for r in w1.obstacles if r.obstacle_id == crossing[0])
    np.testing.assert_array_equal(
        tracks[crossing[0]].poses[:, :2], np.vstack([raw0.poses[:, :2], raw1.poses[:, :2]])
    )
    assert table.t.max() == pytest.approx(37.6 + 37.5)


def test_sind_pedestrians_orientation(sind_dir: Path) -> None:
    default = load_commonroad(sind_dir).select(agent_type="pedestrian")
    assert default.n_tracks > 0 and np.isnan(default.yaw).all()
    assert {tr.extent.tolist()[0] for tr in default.tracks()} == {0.7}
    kept = load_commonroad(sind_dir, keep_pedestrian_orientation=True).select(agent_type="pedestrian")
    assert np.isfinite(kept.yaw).all()
    # the files write 0.0 whenever a pedestrian stands still (orientation = direction of the velocity)
    raws = [
        r
        for n in SIND_WINDOWS
        for r in read_commonroad_file(sind_dir / n).obstacles
        if r.raw_type == "pedestrian"
    ]
    orientation = np.concatenate([r.poses[:, 2] for r in raws])
    speed = np.concatenate([r.velocity for r in raws])
    np.testing.assert_array_equal(orientation == 0.0, speed == 0.0)


def _sind_window(start: int, end: int, obstacles: list[str]) -> str:
    return scenario_xml(obstacles, benchmark=f"CHN_SIND-831_{start}_T-{end}")


def test_sind_gap_splits_a_track_and_bad_windows(tmp_path: Path) -> None:
    def window(k: int, present: bool) -> str:
        start = 1 if k == 0 else (376 * k) // 5
        parked = obstacle_xml(10010, [(j, 3.0, 4.0, 0.0) for j in range(76)])
        moving = obstacle_xml(20000 + k, straight(76, x0=0.0, speed=0.5))
        return _sind_window(start, start + 75, [parked, moving] if present else [moving])

    folder = tmp_path / "sind"
    for k, present in enumerate([True, False, True]):
        write(folder / f"w{k}.xml", window(k, present))
    result = import_commonroad(folder)
    parked = [tr for tr in result.table.tracks() if tr.track_id.startswith("10010")]
    assert [tr.track_id for tr in parked] == ["10010", "10010#2"]
    assert parked[0].t[-1] == 37.5 and parked[1].t[0] == pytest.approx(75.2)  # frames 375 and 752
    assert result.renamed == (("SinD-Tianjin/8_3_1", "10010", "10010#2"),)
    # a second copy of a window is an error, and so is a start off the window grid
    shutil.copyfile(folder / "w0.xml", folder / "w0_copy.xml")
    with pytest.raises(DataError, match="same window"):
        import_commonroad(folder)
    (folder / "w0_copy.xml").unlink()
    write(folder / "w9.xml", _sind_window(500, 575, [obstacle_xml(1, straight(76))]))
    with pytest.raises(DataError, match="grid") as info:
        import_commonroad(folder)
    assert info.value.element == "commonRoad@benchmarkID"


# ------------------------------------------------------------------------------ commonroad-io cross-check


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # commonroad-io's protobuf and friends
@pytest.mark.parametrize("name", [f"ngsim/US101/{US101_14[2]}", f"sind/{SIND_WINDOWS[0]}"])
def test_states_agree_with_commonroad_io(name: str, SAMPLE_DIR: Path, tmp_path: Path) -> None:
    pytest.importorskip(
        "commonroad", reason="commonroad-io is not installed (pip install 'polycheck[bench]')"
    )
    from commonroad.common.file_reader import CommonRoadFileReader

    source = SAMPLE_DIR / "commonroad" / name
    plain = tmp_path / source.name[: -len(".gz")]
    with gzip.open(source, "rb") as src, open(plain, "wb") as dst:
        shutil.copyfileobj(src, dst)
    scenario, _ = CommonRoadFileReader(str(plain)).open()
    ours = read_commonroad_file(source)
    assert scenario.dt == ours.time_step_size
    theirs = {str(o.obstacle_id): o for o in scenario.dynamic_obstacles}
    assert set(theirs) == {raw.obstacle_id for raw in ours.obstacles}
    for raw in ours.obstacles:
        other = theirs[raw.obstacle_id]
        assert other.obstacle_type.value == raw.raw_type
        states = [other.initial_state, *other.prediction.trajectory.state_list]
        np.testing.assert_array_equal(raw.time_steps, [s.time_step for s in states])
        np.testing.assert_array_equal(raw.poses[:, :2], np.array([s.position for s in states]))
        np.testing.assert_array_equal(raw.poses[:, 2], [s.orientation for s in states])
        shape = other.obstacle_shape
        if raw.shape == "circle":
            assert raw.length == 2 * shape.radius
        else:
            assert (raw.length, raw.width) == (shape.length, shape.width)


# ------------------------------------------------------------------------------- load_tracks, convert


def test_load_tracks_mixes_inputs(SAMPLE_DIR: Path, tmp_path: Path) -> None:
    from polycheck.io import load_tracks
    from polycheck.tracks import write_tracks

    table = load_tracks([SAMPLE_DIR / "commonroad", SAMPLE_DIR / "sind"])
    assert table.summary() == {
        "SinD-Tianjin": {"bicyclist": 19, "pedestrian": 4, "vehicle": 20},
        "SinD-Xian": {"pedestrian": 5},
        "US101": {"vehicle": 34 + 32},  # US101-14 and the demo's US101-11
    }
    write_tracks(table.select(locations="US101"), tmp_path / "us101.csv.gz")
    (tmp_path / "notes.csv").write_text("a,b\n1,2\n")  # not a track table: ignored inside a folder
    assert load_tracks(tmp_path) == table.select(locations="US101")
    with pytest.raises(ValueError, match="is in tables"):
        load_tracks([tmp_path / "us101.csv.gz", SAMPLE_DIR / "commonroad" / "ngsim"])
    with pytest.raises(ValueError, match="unknown input type"):
        load_tracks(SAMPLE_DIR / "sind" / "NOTICE.txt")


def test_convert_command(SAMPLE_DIR: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    from polycheck.io import load_tracks
    from polycheck.io.convert import COMMAND

    parser = argparse.ArgumentParser()
    COMMAND.add_arguments(parser)
    out = tmp_path / "tracks.csv.gz"
    args = [
        "--commonroad",
        str(SAMPLE_DIR / "commonroad"),
        "--sind",
        str(SAMPLE_DIR / "sind"),
        "--out",
        str(out),
    ]
    assert COMMAND.run(parser.parse_args(args)) == 0
    printed = capsys.readouterr().out
    assert "occupancySet" in printed and "SinD-Tianjin" in printed and "wrote" in printed
    assert read_tracks(out) == load_tracks([SAMPLE_DIR / "commonroad", SAMPLE_DIR / "sind"])
    assert COMMAND.run(parser.parse_args(["--out", str(out)])) == 2
    assert COMMAND.run(parser.parse_args(["--sind", str(tmp_path / "nope"), "--out", str(out)])) == 1
    assert "no such file" in capsys.readouterr().err
