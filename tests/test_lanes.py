"""Lane maps from CommonRoad lanelets: the importer against commonroad-io, Frenet queries, errors."""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

from polycheck.errors import DataError
from polycheck.lanes import CentreLine, LaneMap, make_lanelet, read_lanelets

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "sample" / "commonroad"
FILES = [
    SAMPLE / "ngsim" / "US101" / "USA_US101-11_1_T-1.xml.gz",
    SAMPLE / "ngsim" / "US101" / "USA_US101-14_1_T-1.xml.gz",
    SAMPLE / "sind" / "CHN_SIND-831_1_T-75.cr.xml.gz",
]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_lanelets_match_commonroad_io(path: Path, tmp_path: Path) -> None:
    """Every lanelet's bounds, centre line, links, adjacency and type, and the lanelet a point is on,
    agree with commonroad-io's reader and ``find_lanelet_by_position``."""
    reader = pytest.importorskip("commonroad.common.file_reader")
    plain = tmp_path / "scenario.xml"
    with gzip.open(path) as src, plain.open("wb") as dst:
        shutil.copyfileobj(src, dst)
    scenario, _ = reader.CommonRoadFileReader(str(plain)).open()
    network = scenario.lanelet_network
    lanes = LaneMap.from_commonroad(path)
    assert sorted(lanes.ids) == sorted(ll.lanelet_id for ll in network.lanelets)
    for theirs in network.lanelets:
        ours = lanes[theirs.lanelet_id]
        np.testing.assert_allclose(ours.left, theirs.left_vertices, atol=1e-12)
        np.testing.assert_allclose(ours.right, theirs.right_vertices, atol=1e-12)
        np.testing.assert_allclose(ours.centre, theirs.center_vertices, atol=1e-9)
        assert list(ours.predecessors) == list(theirs.predecessor)
        assert list(ours.successors) == list(theirs.successor)
        assert ours.adjacent_left == theirs.adj_left and ours.adjacent_right == theirs.adj_right
        if theirs.adj_left is not None:
            assert ours.left_same_direction == theirs.adj_left_same_direction
        if theirs.adj_right is not None:
            assert ours.right_same_direction == theirs.adj_right_same_direction
        assert set(ours.types) == {t.value for t in theirs.lanelet_type}
    rng = np.random.default_rng(7)
    x0, x1, y0, y1 = lanes.bounds()
    points = np.stack([rng.uniform(x0, x1, 200), rng.uniform(y0, y1, 200)], axis=-1)
    found = network.find_lanelet_by_position(list(points))
    for point, ours, theirs in zip(points, lanes.project(points), found, strict=True):
        assert ours is not None
        if ours.inside:
            assert ours.lanelet in theirs, (point, ours, theirs)
        else:
            assert not theirs, (point, ours, theirs)


def test_nearest_gives_frenet_coordinates_and_prefers_the_heading() -> None:
    straight = make_lanelet(
        1,
        [[0, 2], [100, 2]],
        [[0, -2], [100, -2]],
        successors=[2],
        adjacent_left=3,
        left_same_direction=False,
    )
    onward = make_lanelet(2, [[100, 2], [200, 2]], [[100, -2], [200, -2]], predecessors=[1])
    opposite = make_lanelet(3, [[100, 2], [0, 2]], [[100, 6], [0, 6]])  # runs the other way, left of 1
    crossing = make_lanelet(4, [[48, -50], [48, 50]], [[52, -50], [52, 50]])  # overlaps 1 around x = 50
    lanes = LaneMap([straight, onward, opposite, crossing])
    here = lanes.nearest(30.0, 0.5)
    assert here is not None and here.lanelet == 1 and here.inside
    assert (
        here.s == pytest.approx(30.0) and here.d == pytest.approx(0.5) and here.heading == pytest.approx(0.0)
    )
    assert lanes.nearest(30.0, 4.0).lanelet == 3  # type: ignore[union-attr]
    assert lanes.nearest(30.0, 4.0).d == pytest.approx(0.0)  # type: ignore[union-attr]
    # overlapping lanelets: the heading decides
    assert lanes.nearest(50.0, 0.0, yaw=0.0).lanelet == 1  # type: ignore[union-attr]
    assert lanes.nearest(50.0, 0.0, yaw=np.pi / 2).lanelet == 4  # type: ignore[union-attr]
    outside = lanes.nearest(300.0, 30.0)
    assert outside is not None and not outside.inside and outside.lanelet == 2
    path, start = lanes.route(1, 150.0)
    assert start == 0.0 and path.length == pytest.approx(200.0)
    s, d, _ = path.project([[150.0, -1.0]])
    assert s[0] == pytest.approx(150.0) and d[0] == pytest.approx(-1.0)
    pieces = lanes.centerlines(50.0, 0.0, 10.0)
    by_id = dict(pieces)
    np.testing.assert_allclose(by_id[1][[0, -1]], [[40.0, 0.0], [60.0, 0.0]])
    assert 2 not in by_id and 4 in by_id


def test_centre_line_is_smooth_and_stays_on_its_polyline() -> None:
    """A polyline with kinks: the reference path stays within centimetres of it, turns gradually (bounded
    curvature, consistent with its heading), and maps Frenet coordinates both ways."""
    pts = np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 20.0], [150.0, 20.0], [150.02, 20.01], [200.0, 20.0]])
    path = CentreLine(pts)
    s, d, _ = path.project(pts)
    assert np.abs(d).max() < 0.35  # the 0.38 rad kinks are cut by the 6 m average
    straight = path.project([[25.0, 0.0], [125.0, 20.0]])[1]
    assert np.abs(straight).max() < 1e-9
    curvature = path.curvature(path.s)
    assert np.abs(curvature).max() < 0.08  # 0.38 rad over the 6 m window, not a jump
    heading = np.unwrap(path.heading_at_points)
    np.testing.assert_allclose(
        np.cumsum(curvature[:-1] * np.diff(path.s)), heading[1:] - heading[0], atol=0.02
    )
    x, y, _ = path.to_world(s, np.full(s.shape, 1.5))
    _, back_d, _ = path.project(np.stack([x, y], axis=-1))
    np.testing.assert_allclose(back_d, 1.5, atol=0.05)


def test_bad_lanelet_files_name_the_element(tmp_path: Path) -> None:
    good = (
        '<commonRoad><lanelet id="5"><leftBound><point><x>0</x><y>1</y></point>'
        "<point><x>9</x><y>1</y></point>"
        "</leftBound><rightBound><point><x>0</x><y>-1</y></point><point><x>9</x><y>{y}</y></point></rightBound>"
        "{extra}</lanelet></commonRoad>"
    )
    cases = {
        "nan": (
            good.format(y="nan", extra=""),
            r"lanelet\[id=5\]/rightBound/point\[2\]/y: 'nan' is not finite",
        ),
        "text": (
            good.format(y="abc", extra=""),
            r"lanelet\[id=5\]/rightBound/point\[2\]/y: 'abc' is not a number",
        ),
        "direction": (
            good.format(y="-1", extra='<adjacentLeft ref="3" drivingDir="sideways"/>'),
            r"adjacentLeft: drivingDir='sideways'",
        ),
        "truncated": (good.format(y="-1", extra="")[:-30], "malformed or truncated XML"),
    }
    for name, (text, pattern) in cases.items():
        path = tmp_path / f"{name}.xml"
        path.write_text(text)
        with pytest.raises(DataError, match=pattern) as info:
            read_lanelets(path)
        assert info.value.file == str(path)
    ok = tmp_path / "ok.xml"
    ok.write_text(good.format(y="-1", extra='<successor ref="6"/><laneletType>urban</laneletType>'))
    (lanelet,) = read_lanelets(ok)
    assert lanelet.id == 5 and lanelet.successors == (6,) and lanelet.types == ("urban",)
    with pytest.raises(FileNotFoundError):
        read_lanelets(tmp_path / "missing.xml")
    with pytest.raises(ValueError, match="id 5 appears more than once"):
        LaneMap([lanelet, lanelet])


def test_goal_lanelet_references_are_not_lanelets(tmp_path: Path) -> None:
    """NGSIM's Lankershim files name goal lanelets as ``<lanelet ref=.../>`` inside planning problems."""
    text = (
        '<commonRoad><lanelet id="5"><leftBound><point><x>0</x><y>1</y></point>'
        "<point><x>9</x><y>1</y></point></leftBound><rightBound><point><x>0</x><y>-1</y></point>"
        "<point><x>9</x><y>-1</y></point></rightBound></lanelet>"
        '<planningProblem id="9"><goalState><position><lanelet ref="5"/></position></goalState>'
        "</planningProblem></commonRoad>"
    )
    path = tmp_path / "goal.xml"
    path.write_text(text)
    assert [ll.id for ll in read_lanelets(path)] == [5]
    missing_id = tmp_path / "no_id.xml"
    missing_id.write_text(text.replace('lanelet id="5"', "lanelet"))
    with pytest.raises(DataError, match=r"lanelet\[id=None\]"):
        read_lanelets(missing_id)
