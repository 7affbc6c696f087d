"""Errors carry the field they are about (``ArgumentError`` / ``ArgumentTypeError``): no caller parses
messages to find the bad input."""

from __future__ import annotations

import math
import pickle
from typing import Any

import numpy as np
import pytest

from polycheck import EgoPlans, Predictions, check
from polycheck.errors import ArgumentError, ArgumentTypeError, located
from polycheck.predictions import Actor, PolyMode, WaypointMode
from polycheck.shapes import Box


def scene() -> tuple[Predictions, EgoPlans]:
    mean = np.zeros((2, 1, 4, 2))
    mean[..., 0, 0] = [[20.0], [-20.0]]
    mean[..., 3, 0] = 1.0
    pred = Predictions(mean, np.ones((2, 1)), [[4.0, 2.0], [4.0, 2.0]], 4.0)
    plans = EgoPlans.from_waypoints([0.0, 4.0], [[[0.0, 0.0, 0.0], [8.0, 0.0, 0.0]]], [4.0, 2.0])
    return pred, plans


@pytest.mark.parametrize(
    ("kwargs", "field", "kind"),
    [
        ({"margin": -1.0}, "margin", ArgumentError),
        ({"margin": math.nan}, "margin", ArgumentError),
        ({"margin": "1"}, "margin", ArgumentTypeError),
        ({"confidence": 1.0}, "confidence", ArgumentError),
        ({"confidence": True}, "confidence", ArgumentTypeError),
        ({"confidence": 0.9}, "confidence", ArgumentError),  # no mode has scales
        ({"probability": True}, "probability", ArgumentError),
        ({"min_probability": 1.5}, "min_probability", ArgumentError),
        ({"tol": 0.0}, "tol", ArgumentError),
        ({"tol": 10**400}, "tol", ArgumentError),
        ({"clearance_cap": -2.0}, "clearance_cap", ArgumentError),
        ({"clearance_cap": math.nan}, "clearance_cap", ArgumentError),  # NaN is not "no cap"
        ({"clearance_cap": -math.inf}, "clearance_cap", ArgumentError),
        ({"clearance_cap": "big"}, "clearance_cap", ArgumentTypeError),
        ({"times": [0.5, 0.2]}, "times", ArgumentError),
        ({"times": [[0.1, 0.2]]}, "times", ArgumentError),
        ({"times": [0.1, math.inf]}, "times", ArgumentError),
        ({"plan_time_offset": math.inf}, "plan_time_offset", ArgumentError),
        ({"plan_time_offset": 9.0}, "plans", ArgumentError),  # the plan starts after the horizon
        ({"threads": 0}, "threads", ArgumentError),
        ({"backend": "gpu"}, "backend", ArgumentError),
        ({"dt": -0.1, "probability": True}, "dt", ArgumentError),
    ],
)
def test_check_errors_carry_their_field(kwargs: dict[str, Any], field: str, kind: type[Exception]) -> None:
    pred, plans = scene()
    if kwargs.get("probability") and "dt" in kwargs:
        pred = Predictions(pred.mean, pred.prob, pred.extent, pred.horizon, log_scale=np.zeros((2, 1, 2, 1)))
    with pytest.raises(kind) as info:
        check(pred, plans, **kwargs)
    assert info.value.field == field, info.value  # type: ignore[attr-defined]
    assert str(info.value).split(" ")[0].rstrip(":[0123456789],").startswith(field), info.value
    copy = pickle.loads(pickle.dumps(info.value))  # crosses process pools whole
    assert (type(copy), str(copy), copy.field, copy.path) == (  # type: ignore[attr-defined]
        type(info.value),
        str(info.value),
        info.value.field,  # type: ignore[attr-defined]
        info.value.path,  # type: ignore[attr-defined]
    )


def test_unbounded_clearance_cap_is_accepted() -> None:
    pred, plans = scene()
    assert check(pred, plans, clearance_cap=math.inf).clearance[0] > 0


def test_library_errors_keep_their_python_types() -> None:
    assert issubclass(ArgumentError, ValueError) and issubclass(ArgumentTypeError, TypeError)
    _, plans = scene()
    with pytest.raises(TypeError, match=r"pred: expected polycheck\.Predictions"):
        check("pred", plans)  # type: ignore[arg-type]


def test_indexed_errors_name_the_position() -> None:
    pred, plans = scene()
    with pytest.raises(ArgumentError) as info:
        check(pred, plans, times=[0.1, 0.3, 0.3])
    assert (info.value.field, info.value.index, info.value.path) == ("times", (2,), ("times", 2))
    with pytest.raises(ArgumentError) as info:
        check(pred, plans, plan_time_offset=5.0)
    assert info.value.path == ("plans", 0)


def box_actor(modes: list[Any], actor_id: str = "a") -> Actor:
    return Actor(actor_id, Box(4.0, 2.0), modes)


GOOD = PolyMode(np.array([[0.0, 1.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]), 0.5)


@pytest.mark.parametrize(
    ("actors", "path"),
    [
        (
            [box_actor([GOOD]), box_actor([GOOD, PolyMode(np.zeros((3, 2)), 0.5)], "b")],
            ("actors", 1, "modes", 1, "mean"),
        ),
        (
            [box_actor([PolyMode(GOOD.mean, 0.5, np.full((2, 1), math.nan))])],
            ("actors", 0, "modes", 0, "log_scale"),
        ),
        (
            [box_actor([WaypointMode([0.0, 1.0, 1.0], np.zeros((3, 3)), 0.5)])],
            ("actors", 0, "modes", 0, "times"),
        ),
        ([box_actor([WaypointMode([0.0, 1.0], np.zeros((3, 3)), 0.5)])], ("actors", 0, "modes", 0, "poses")),
        (
            [box_actor([WaypointMode([0.0, 1.0], np.zeros((2, 3)), 0.5, np.full((2, 2), -1.0))])],
            ("actors", 0, "modes", 0, "scales"),
        ),
        (
            [box_actor([GOOD]), box_actor([PolyMode(GOOD.mean, 1.5)], "b")],
            ("actors", 1, "modes", 0, "probability"),
        ),
        ([box_actor([]), box_actor([GOOD], "b")], ("actors", 0, "modes")),
        ([box_actor([GOOD, PolyMode(GOOD.mean, 0.6)])], ("actors", 0, "modes")),  # sum above 1
        ([box_actor([GOOD]), box_actor([GOOD])], ("actors",)),  # duplicate ids: the actor list as a whole
    ],
)
def test_from_actors_errors_carry_the_request_path(actors: list[Actor], path: tuple[Any, ...]) -> None:
    with pytest.raises((ArgumentError, ArgumentTypeError)) as info:
        Predictions.from_actors(actors, horizon=2.0)
    assert info.value.path == path, info.value  # type: ignore[union-attr]


def test_located_leaves_located_errors_alone() -> None:
    with pytest.raises(ArgumentError) as info:
        with located("outer"):
            with located("inner", (3,)):
                raise ValueError("inner[3]: bad")
    assert info.value.path == ("inner", 3)
    with pytest.raises(ArgumentTypeError) as typed:
        with located("x"):
            raise TypeError("x: expected a number")
    assert typed.value.field == "x" and isinstance(typed.value.__cause__, TypeError)
