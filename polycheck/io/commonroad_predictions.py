"""CommonRoad predictions in: a scenario's ``TrajectoryPrediction`` s and ``SetBasedPrediction`` s (the
``dynamicObstacle`` s of a CommonRoad XML file, 2018b / 2020a) as :class:`~polycheck.Predictions`.

Only the standard library reads the file (as :mod:`polycheck.io.commonroad` does for track tables).

- A dynamic obstacle with a ``trajectory`` (a TrajectoryPrediction) becomes one actor with one waypoint
  mode of probability 1: its ``initialState`` and ``trajectory`` states from time step ``t0_step`` on
  (``time/exact`` × the root's ``timeStepSize``, t = 0 at ``t0_step``; ``position/point``,
  ``orientation/exact``), its ``shape`` a ``rectangle`` (``length``, ``width``) or a ``circle``.
- A dynamic obstacle with an ``occupancySet`` (a SetBasedPrediction, e.g. SPOT's in the NGSIM ``*_S-1``
  files) becomes one actor per ``occupancy``: its ``shape`` (``polygon`` s, ``rectangle`` s with
  ``center`` / ``orientation``, ``circle`` s; a non-convex polygon split into convex pieces) standing still
  over the occupancy's time: ``time/intervalStart`` .. ``intervalEnd`` as given, and an ``exact`` step k
  over [(k - 1), (k + 1)] × ``timeStepSize`` — whether an exact occupancy covers the step before or the
  step after is not fixed by the format, and a checker must not miss the other one. Actor ids are
  ``"<obstacle id>@<k>"`` (k: the occupancy's index).

Every actor is fully certain (probability 1; no scales): the occupancies are sets, not distributions.
"""

from __future__ import annotations

import gzip
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from polycheck._typing import NDArrayFloat
from polycheck.io.messages import MessageError
from polycheck.predictions import Actor, Predictions, WaypointMode
from polycheck.shapes import Box, Circle, Compound, Polygon, Shape
from polycheck.static import convex_pieces


@dataclass(frozen=True)
class CommonRoadPredictions:
    """Converted CommonRoad predictions.

    Attributes:
        predictions: the actors (see the module docstring).
        obstacle_ids: ``(A,)`` the dynamic obstacle each actor comes from.
        kinds: ``(A,)`` ``"trajectory"`` or ``"occupancy"``.
        step_seconds: the file's ``timeStepSize``.
        skipped: ids of obstacles with nothing from ``t0_step`` on (fewer than 2 states, no occupancy).
    """

    predictions: Predictions
    obstacle_ids: tuple[str, ...]
    kinds: tuple[str, ...]
    step_seconds: float
    skipped: tuple[str, ...]


def _float(elem: ET.Element | None, where: str) -> float:
    if elem is None or elem.text is None:
        raise MessageError(where, "missing")
    try:
        value = float(elem.text)
    except ValueError as exc:
        raise MessageError(where, f"{elem.text.strip()!r}: expected a number") from exc
    if not math.isfinite(value):
        raise MessageError(where, f"{value!r}: expected a finite number")
    return value


def _point(elem: ET.Element, where: str) -> tuple[float, float]:
    return _float(elem.find("x"), f"{where}.x"), _float(elem.find("y"), f"{where}.y")


def _obstacle_shape(shape: ET.Element, where: str) -> Shape:
    rect, circle = shape.find("rectangle"), shape.find("circle")
    if rect is not None:
        return Box(
            _float(rect.find("length"), f"{where}.rectangle.length"),
            _float(rect.find("width"), f"{where}.rectangle.width"),
        )
    if circle is not None:
        return Circle(_float(circle.find("radius"), f"{where}.circle.radius"))
    raise MessageError(where, "expected a rectangle or a circle")


def _region(shape: ET.Element, where: str) -> list[NDArrayFloat]:
    """World-frame outlines ``(n, 2)`` of an occupancy's shape (rectangles and circles as polygons)."""
    import shapely

    outlines: list[NDArrayFloat] = []
    for i, poly in enumerate(shape.findall("polygon")):
        points = [_point(p, f"{where}.polygon[{i}].point[{k}]") for k, p in enumerate(poly.findall("point"))]
        if len(points) >= 2 and points[0] == points[-1]:
            points = points[:-1]
        if len(points) < 3:
            raise MessageError(f"{where}.polygon[{i}]", f"{len(points)} points: a polygon needs at least 3")
        outlines.append(np.array(points))
    for i, rect in enumerate(shape.findall("rectangle")):
        at = f"{where}.rectangle[{i}]"
        length, width = _float(rect.find("length"), f"{at}.length"), _float(rect.find("width"), f"{at}.width")
        centre = rect.find("center")
        cx, cy = (0.0, 0.0) if centre is None else _point(centre, f"{at}.center")
        angle = (
            0.0 if rect.find("orientation") is None else _float(rect.find("orientation"), f"{at}.orientation")
        )
        c, s = math.cos(angle), math.sin(angle)
        corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
        outlines.append(corners @ np.array([[c, s], [-s, c]]) + [cx, cy])
    for i, circ in enumerate(shape.findall("circle")):
        at = f"{where}.circle[{i}]"
        radius = _float(circ.find("radius"), f"{at}.radius")
        centre = circ.find("center")
        cx, cy = (0.0, 0.0) if centre is None else _point(centre, f"{at}.center")
        disc = shapely.Point(cx, cy).buffer(radius / math.cos(math.pi / 32), quad_segs=8)  # 32-gon around it
        outlines.append(np.asarray(disc.exterior.coords)[:-1])
    if not outlines:
        raise MessageError(where, "expected a polygon, rectangle or circle")
    return outlines


def _occupancy_actor(outlines: list[NDArrayFloat], start: float, end: float, aid: str, where: str) -> Actor:
    import shapely

    polygons = []
    for i, xy in enumerate(outlines):
        polygon = shapely.Polygon(xy)
        if not polygon.is_valid or polygon.area <= 0:
            polygon = polygon.buffer(0)  # a self-touching outline: its area
        if polygon.is_empty or polygon.area <= 0:
            raise MessageError(f"{where}[{i}]", "a region of zero area")
        polygons.append(polygon)
    union = shapely.union_all(polygons)
    cx, cy = union.centroid.x, union.centroid.y
    parts = [Polygon(piece - [cx, cy]) for polygon in polygons for piece in convex_pieces(polygon)]
    shape: Shape = parts[0] if len(parts) == 1 else Compound(parts)
    times = np.array([start, end]) if end > start else np.array([start])
    poses = np.tile([cx, cy, 0.0], (times.size, 1))
    return Actor(aid, shape, [WaypointMode(times, poses, 1.0)])


def commonroad_predictions(path: str | Path, t0_step: int = 0) -> CommonRoadPredictions:
    """The predictions of a CommonRoad scenario file from time step ``t0_step`` on (t = 0 there).

    Raises:
        MessageError: a field that cannot be read, by its path (``dynamicObstacle[3](id=484).occupancySet
            .occupancy[2].shape.polygon[0]``: fewer than 3 points, a number that is not one, ...).
    """
    file = Path(path)
    opener = gzip.open if file.suffix == ".gz" else open
    with opener(file, "rb") as handle:
        try:
            root = ET.parse(handle).getroot()
        except ET.ParseError as exc:
            raise MessageError(file.name, f"not XML ({exc})") from exc
    return scenario_predictions(root, t0_step, file.name)


def scenario_predictions(
    scenario: ET.Element | str | bytes, t0_step: int = 0, name: str = "scenario"
) -> CommonRoadPredictions:
    """:func:`commonroad_predictions` of a parsed scenario or its XML text (``name`` heads the paths of
    the errors)."""
    if isinstance(scenario, (str, bytes)):
        try:
            root = ET.fromstring(scenario)
        except ET.ParseError as exc:
            raise MessageError(name, f"not XML ({exc})") from exc
    else:
        root = scenario
    if root.tag != "commonRoad":
        raise MessageError(name, f"the root element is <{root.tag}>, expected <commonRoad>")
    dt = _float(_text(root.get("timeStepSize")), f"{name}: timeStepSize")
    if not dt > 0:
        raise MessageError(f"{name}: timeStepSize", f"{dt!r}: expected a positive time step")
    actors: list[Actor] = []
    owners: list[str] = []
    kinds: list[str] = []
    skipped: list[str] = []
    for n, obstacle in enumerate(root.iter("dynamicObstacle")):
        oid = obstacle.get("id", str(n))
        where = f"{name}: dynamicObstacle[{n}](id={oid})"
        occupancies = obstacle.find("occupancySet")
        if occupancies is not None:
            made = 0
            for k, occupancy in enumerate(occupancies.findall("occupancy")):
                at = f"{where}.occupancySet.occupancy[{k}]"
                time = occupancy.find("time")
                if time is None:
                    raise MessageError(f"{at}.time", "missing")
                if time.find("exact") is not None:
                    step = _float(time.find("exact"), f"{at}.time.exact")
                    lo, hi = step - 1.0, step + 1.0
                else:
                    lo, hi = (
                        _float(time.find("intervalStart"), f"{at}.time.intervalStart"),
                        _float(time.find("intervalEnd"), f"{at}.time.intervalEnd"),
                    )
                lo, hi = max(lo, float(t0_step)), hi
                if hi < t0_step:
                    continue
                shape = occupancy.find("shape")
                if shape is None:
                    raise MessageError(f"{at}.shape", "missing")
                actors.append(
                    _occupancy_actor(
                        _region(shape, f"{at}.shape"),
                        (lo - t0_step) * dt,
                        (hi - t0_step) * dt,
                        f"{oid}@{k}",
                        f"{at}.shape",
                    )
                )
                owners.append(oid)
                kinds.append("occupancy")
                made += 1
            if not made:
                skipped.append(oid)
            continue
        shape_elem = obstacle.find("shape")
        if shape_elem is None:
            raise MessageError(f"{where}.shape", "missing")
        body = _obstacle_shape(shape_elem, f"{where}.shape")
        states = [("initialState", obstacle.find("initialState"))]
        trajectory = obstacle.find("trajectory")
        if trajectory is not None:
            states += [(f"trajectory.state[{k}]", s) for k, s in enumerate(trajectory.findall("state"))]
        rows = []
        for name, state in states:
            if state is None:
                continue
            at = f"{where}.{name}"
            step = _float(state.find("time/exact"), f"{at}.time.exact")
            if step < t0_step:
                continue
            point = state.find("position/point")
            if point is None:
                raise MessageError(f"{at}.position.point", "missing")
            x, y = _point(point, f"{at}.position.point")
            rows.append(
                (
                    (step - t0_step) * dt,
                    x,
                    y,
                    _float(state.find("orientation/exact"), f"{at}.orientation.exact"),
                )
            )
        if len(rows) < 2:
            skipped.append(oid)
            continue
        table = np.array(sorted(rows))
        actors.append(Actor(oid, body, [WaypointMode(table[:, 0], table[:, 1:], 1.0)]))
        owners.append(oid)
        kinds.append("trajectory")
    try:
        pred = Predictions.from_actors(actors) if actors else Predictions.from_actors([], horizon=dt)
    except ValueError as exc:  # e.g. a heading that jumps by pi between two states
        raise MessageError(name, str(exc)) from exc
    return CommonRoadPredictions(pred, tuple(owners), tuple(kinds), dt, tuple(skipped))


def _text(value: str | None) -> ET.Element:
    elem = ET.Element("value")
    elem.text = value
    return elem


__all__ = ["CommonRoadPredictions", "commonroad_predictions", "scenario_predictions"]
