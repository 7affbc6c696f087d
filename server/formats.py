"""Planners' own message formats on ``POST /v1/check/<format>``: converted by ``polycheck.io`` into the
library's objects, then checked like any ``/v1/check`` body (same options, answer and 4xx semantics).

A converter's :class:`polycheck.io.autoware.MessageError` names the message field it refuses (its
``where``, e.g. ``objects[0].kinematics.predicted_paths[1].path``); it becomes a 422 whose ``loc`` is that
path under the body field that carried the message (``["body", "predicted_objects", "objects", 0, ...]``).
"""

from __future__ import annotations

import re

import numpy as np

from polycheck.io.autoware import MessageError, predicted_objects, trajectory_plans

from . import convert, cost, schema
from .convert import CheckInputs, InputError, Loc, ResponseKeys
from .settings import Settings

_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def where_loc(where: str) -> Loc:
    """``"objects[0].shape.type"`` -> ``("objects", 0, "shape", "type")``."""
    return tuple(int(index) if index else name for name, index in _PART.findall(where))


def _message_error(exc: MessageError, field: str) -> InputError:
    loc = where_loc(exc.where)
    if field == "trajectories" and loc[:1] == ("trajectories",):
        loc = loc[1:]
    return InputError((field, *loc), str(exc).removeprefix(f"{exc.where}: "))


def autoware_inputs(
    request: schema.AutowareCheckRequest, settings: Settings
) -> tuple[CheckInputs, ResponseKeys]:
    """What ``polycheck.check`` is called with for an Autoware request, and the keys of its answer.

    Raises:
        InputError: a message field the converter refuses, or what ``/v1/check`` refuses.
        ApiError: 413, a cost-model term over its budget (counted on the converted objects).
    """
    if request.options.fit_degree is not None:
        raise InputError(("options", "fit_degree"), "not taken here: Autoware paths are checked as waypoints")
    try:
        objects = predicted_objects(request.predicted_objects, initial_scales=request.initial_scales)
    except MessageError as exc:
        raise _message_error(exc, "predicted_objects") from exc
    except (ValueError, TypeError) as exc:
        raise InputError(("predicted_objects",), str(exc)) from exc
    ego = request.ego
    try:
        plans, stamps = trajectory_plans(request.trajectories, [ego.length, ego.width], ego.ref_offset)
    except MessageError as exc:
        raise _message_error(exc, "trajectories") from exc
    except (ValueError, TypeError) as exc:
        raise InputError(("trajectories",), str(exc)) from exc
    base = objects.stamp
    offsets = {0.0 if s is None or base is None else s - base for s in stamps}
    if len(offsets) > 1:  # one plan clock per check: a planner's candidates share their start
        raise InputError(
            ("trajectories",),
            f"the trajectories' header stamps differ ({sorted(offsets)} s after the prediction): send "
            "candidates of one planning cycle",
        )
    offset = offsets.pop()
    pred = objects.predictions
    n_modes = int((pred.prob > 0).sum())
    steps_horizon = max(pred.horizon, float(np.nanmax(np.asarray(plans.end_time))) + offset)
    times = request.options.times
    cost.over_budget(
        cost.terms(
            settings, plans.n_plans, n_modes, [], steps_horizon, 0 if times is None else len(times), 0, 0
        )
    )
    pred = convert.carry_horizon(pred, steps_horizon)
    inputs = convert.finish_inputs(
        pred, plans, offset, request.options, None, objects.predictions.n_actors, []
    )
    modes = [objects.predictions.n_modes] * objects.predictions.n_actors  # padding modes never hit
    keys = ResponseKeys([str(p) for p in range(plans.n_plans)], [], modes, request.options.detail)
    return inputs, keys


__all__ = ["autoware_inputs", "where_loc"]
