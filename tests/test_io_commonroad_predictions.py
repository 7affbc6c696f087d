"""CommonRoad TrajectoryPrediction and SetBasedPrediction in (``polycheck.io.commonroad_predictions``), on
the repository's sample files (NGSIM US-101 in CommonRoad XML: ``*_T-1`` with trajectories, ``*_S-1`` with
SPOT's set-based occupancies)."""

from __future__ import annotations

import gzip
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import shapely

from polycheck import EgoPlans, check
from polycheck.io.commonroad_predictions import commonroad_predictions
from polycheck.io.messages import MessageError

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "sample" / "commonroad" / "ngsim" / "US101"
SET_BASED = SAMPLE / "USA_US101-1_1_S-1.xml.gz"
TRAJECTORIES = SAMPLE / "USA_US101-14_6_T-1.xml.gz"


def occupancy_regions(path: Path) -> list[tuple[shapely.Geometry, int]]:
    """(world-frame union of the polygons, exact time step) of every occupancy, read directly."""
    root = ET.parse(gzip.open(path)).getroot()
    out = []
    for occupancy in root.iter("occupancy"):
        polygons = [
            shapely.Polygon(
                [(float(p.find("x").text), float(p.find("y").text)) for p in poly.findall("point")]
            ).buffer(0)
            for poly in occupancy.find("shape").findall("polygon")
        ]
        out.append((shapely.union_all(polygons), int(occupancy.find("time/exact").text)))
    return out


def test_set_based_occupancies_stand_still_over_their_steps_and_check_like_shapely() -> None:
    converted = commonroad_predictions(SET_BASED)
    regions = occupancy_regions(SET_BASED)
    pred = converted.predictions
    assert pred.n_actors == len(regions) == 20 and set(converted.kinds) == {"occupancy"}
    assert converted.obstacle_ids[0] == "484" and pred.ids[0] == "484@0"
    steps = np.array([k for _, k in regions])
    np.testing.assert_allclose(pred.start_time[:, 0], np.maximum(steps - 1, 0) * 0.1)
    np.testing.assert_allclose(pred.end_time[:, 0], (steps + 1) * 0.1)
    for a, (region, _) in enumerate(regions):  # the shape at its pose covers the region exactly
        parts = pred.shapes[a].parts if hasattr(pred.shapes[a], "parts") else [pred.shapes[a]]
        x, y, _ = pred.pose(a, 0, [pred.start_time[a, 0]])[0]
        rebuilt = shapely.union_all([shapely.Polygon(np.asarray(p.points) + np.array([x, y])) for p in parts])
        assert rebuilt.symmetric_difference(region).area < 1e-6 * region.area
    # plans along the road past the first obstacle's occupancies, and beside them
    t = np.linspace(0.0, 1.2, 13)
    x0, y0 = regions[0][0].centroid.x, regions[0][0].centroid.y
    poses = np.zeros((5, t.size, 3))
    for p, (dx, dy, v) in enumerate(
        [(-20.0, 0.0, 16.0), (-20.0, 0.0, 2.0), (-20.0, 6.0, 16.0), (0.0, 0.0, 0.0), (-20.0, -2.5, 16.0)]
    ):
        poses[p, :, 0] = x0 + dx + v * t
        poses[p, :, 1] = y0 + dy
    plans = EgoPlans.from_waypoints(t, poses, [4.5, 1.8])
    result = check(pred, plans)
    # reference: shapely, ego boxes every 5 ms inside each occupancy's interval
    for p in range(plans.n_plans):
        for a, (region, step) in enumerate(regions):
            lo, hi = max(step - 1, 0) * 0.1, (step + 1) * 0.1
            times = np.linspace(lo, min(hi, 1.2), max(2, int((min(hi, 1.2) - lo) / 0.005) + 1))
            boxes = [shapely.Polygon(c) for c in _ego_corners(plans, p, times)]
            distance = min(region.distance(b) for b in boxes)
            hit = np.isfinite(result.pair_first_time[p, a])
            if distance > 1e-3:
                assert not hit, (p, a, distance)
            elif distance == 0.0:
                assert hit, (p, a)
    assert result.collides.any() and not result.collides.all()


def _ego_corners(plans: EgoPlans, p: int, times: np.ndarray) -> list[np.ndarray]:
    out = []
    for x, y, yaw in plans.box_pose(p, times):
        c, s = math.cos(yaw), math.sin(yaw)
        local = np.array([[2.25, 0.9], [-2.25, 0.9], [-2.25, -0.9], [2.25, -0.9]])
        out.append(local @ np.array([[c, s], [-s, c]]) + [x, y])
    return out


def test_trajectories_are_the_files_states() -> None:
    converted = commonroad_predictions(TRAJECTORIES)
    root = ET.parse(gzip.open(TRAJECTORIES)).getroot()
    first = next(root.iter("dynamicObstacle"))
    states = [first.find("initialState"), *first.find("trajectory").findall("state")]
    xyz = np.array(
        [
            [
                float(s.find("position/point/x").text),
                float(s.find("position/point/y").text),
                float(s.find("orientation/exact").text),
            ]
            for s in states
        ]
    )
    steps = np.array([int(s.find("time/exact").text) for s in states])
    a = converted.predictions.ids.index(first.get("id"))
    np.testing.assert_allclose(converted.predictions.pose(a, 0, steps * 0.1), xyz, atol=1e-12)
    later = commonroad_predictions(TRAJECTORIES, t0_step=int(steps[-1]))  # one state left: skipped
    assert first.get("id") in later.skipped


def test_bad_files_name_the_element(tmp_path: Path) -> None:
    tree = ET.parse(gzip.open(SET_BASED))
    polygon = next(tree.getroot().iter("occupancy")).find("shape/polygon")
    for point in polygon.findall("point")[2:]:
        polygon.remove(point)
    broken = tmp_path / "two_points.xml"
    tree.write(broken)
    with pytest.raises(MessageError, match=r"occupancy\[0\]\.shape\.polygon\[0\]: 2 points"):
        commonroad_predictions(broken)
    tree = ET.parse(gzip.open(SET_BASED))
    next(tree.getroot().iter("occupancy")).find("shape/polygon/point/x").text = "nan"
    nan = tmp_path / "nan.xml"
    tree.write(nan)
    with pytest.raises(MessageError, match=r"point\[0\]\.x: nan: expected a finite number"):
        commonroad_predictions(nan)
