"""Planners' own message formats on ``POST /v1/check/autoware``, ``/apollo``, ``/nuplan`` and
``/commonroad``: converted by ``polycheck.io`` into the library's objects, then checked like any
``/v1/check`` body (same options, answer and 4xx semantics).

A converter's :class:`polycheck.io.messages.MessageError` names the message field it refuses (its
``where``, e.g. ``objects[0].kinematics.predicted_paths[1].path``); it becomes a 422 whose ``loc`` is that
path under the body field that carried the message (``["body", "predicted_objects", "objects", 0, ...]``).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from typing import TypeVar

import numpy as np

from polycheck.io.apollo import adc_trajectory_plans, prediction_obstacles
from polycheck.io.autoware import predicted_objects, trajectory_plans
from polycheck.io.commonroad_predictions import scenario_predictions
from polycheck.io.messages import MessageError
from polycheck.io.nuplan import nuplan_agents
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions

from . import convert, cost, schema
from .convert import CheckInputs, InputError, Loc, ResponseKeys
from .settings import Settings

_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")
T = TypeVar("T")


def where_loc(where: str) -> Loc:
    """``"objects[0].shape.type"`` -> ``("objects", 0, "shape", "type")``."""
    return tuple(int(index) if index else name for name, index in _PART.findall(where))


def _message_error(exc: MessageError, field: str) -> InputError:
    if field == "scenario_xml":  # an XML path, told in the message: the body field is the text
        return InputError((field,), str(exc))
    loc = where_loc(exc.where)
    if loc[:1] == (field,):  # the converter's paths of a list start with its name
        loc = loc[1:]
    return InputError((field, *loc), str(exc).removeprefix(f"{exc.where}: "))


def _converted(field: str, convert_message: Callable[[], T]) -> T:
    """``convert_message()``, its refusal as an :class:`InputError` at ``field`` + the message path."""
    try:
        return convert_message()
    except MessageError as exc:
        raise _message_error(exc, field) from exc
    except (ValueError, TypeError) as exc:
        raise InputError((field,), str(exc)) from exc


def autoware_inputs(
    request: schema.AutowareCheckRequest, settings: Settings
) -> tuple[CheckInputs, ResponseKeys]:
    """What ``polycheck.check`` is called with for an Autoware request, and the keys of its answer.

    Raises:
        InputError: a message field the converter refuses, or what ``/v1/check`` refuses.
        ApiError: 413, a cost-model term over its budget (counted on the converted objects).
    """
    objects = _converted(
        "predicted_objects",
        lambda: predicted_objects(request.predicted_objects, initial_scales=request.initial_scales),
    )
    ego = request.ego
    plans, stamps = _converted(
        "trajectories",
        lambda: trajectory_plans(request.trajectories, [ego.length, ego.width], ego.ref_offset),
    )
    return _inputs(objects.predictions, objects.stamp, plans, stamps, request.options, settings)


def apollo_inputs(request: schema.ApolloCheckRequest, settings: Settings) -> tuple[CheckInputs, ResponseKeys]:
    """:func:`autoware_inputs` for an Apollo request (``PredictionObstacles`` and ``ADCTrajectory`` s)."""
    obstacles = _converted("prediction_obstacles", lambda: prediction_obstacles(request.prediction_obstacles))
    ego = request.ego
    plans, stamps = _converted(
        "trajectories",
        lambda: adc_trajectory_plans(request.trajectories, [ego.length, ego.width], ego.ref_offset),
    )
    inputs, keys = _inputs(obstacles.predictions, obstacles.stamp, plans, stamps, request.options, settings)
    if obstacles.skipped:
        inputs.warnings.append(
            f"obstacles without trajectories were not checked: {', '.join(obstacles.skipped)}"
        )
    return inputs, keys


def nuplan_inputs(request: schema.NuplanCheckRequest, settings: Settings) -> tuple[CheckInputs, ResponseKeys]:
    """:func:`autoware_inputs` for nuPlan agents (their predictions) and ``/v1/check`` plans."""
    agents = _converted("agents", lambda: nuplan_agents(request.agents, request.reference_time_us))
    plans = convert.plans_of(request.ego, request.plans)
    inputs, keys = _inputs(agents.predictions, None, plans, [None], request.options, settings)
    convert.unique_ids(request.plans, "plans")
    keys = dataclasses.replace(keys, plan_ids=[plan.id for plan in request.plans])
    if agents.skipped:
        inputs.warnings.append(f"agents without predictions were not checked: {', '.join(agents.skipped)}")
    return inputs, keys


def commonroad_inputs(
    request: schema.CommonRoadCheckRequest, settings: Settings
) -> tuple[CheckInputs, ResponseKeys]:
    """:func:`autoware_inputs` for a CommonRoad scenario's predictions and ``/v1/check`` plans."""
    scenario = _converted(
        "scenario_xml", lambda: scenario_predictions(request.scenario_xml, request.t0_step, "scenario_xml")
    )
    plans = convert.plans_of(request.ego, request.plans)
    inputs, keys = _inputs(scenario.predictions, None, plans, [None], request.options, settings)
    convert.unique_ids(request.plans, "plans")
    keys = dataclasses.replace(keys, plan_ids=[plan.id for plan in request.plans])
    if scenario.skipped:
        inputs.warnings.append(f"obstacles with nothing from t0_step on: {', '.join(scenario.skipped)}")
    return inputs, keys


def _inputs(
    pred: Predictions,
    stamp: float | None,
    plans: EgoPlans,
    stamps: list[float | None],
    options: schema.CheckOptions,
    settings: Settings,
) -> tuple[CheckInputs, ResponseKeys]:
    if options.fit_degree is not None:
        raise InputError(
            ("options", "fit_degree"), "not taken here: the messages' paths are checked as waypoints"
        )
    offsets = {0.0 if s is None or stamp is None else s - stamp for s in stamps}
    if len(offsets) > 1:  # one plan clock per check: a planner's candidates share their start
        raise InputError(
            ("trajectories",),
            f"the trajectories' header stamps differ ({sorted(offsets)} s after the prediction): send "
            "candidates of one planning cycle",
        )
    offset = offsets.pop()
    n_modes = int((pred.prob > 0).sum())
    horizon = max(pred.horizon, float(np.nanmax(np.asarray(plans.end_time))) + offset)
    times = options.times
    cost.over_budget(
        cost.terms(settings, plans.n_plans, n_modes, [], horizon, 0 if times is None else len(times), 0, 0)
    )
    n_actors = pred.n_actors
    inputs = convert.finish_inputs(
        convert.carry_horizon(pred, horizon), plans, offset, options, None, n_actors, []
    )
    modes = [pred.n_modes] * n_actors  # padding modes never hit
    keys = ResponseKeys([str(p) for p in range(plans.n_plans)], [], modes, options.detail)
    return inputs, keys


__all__ = ["apollo_inputs", "autoware_inputs", "commonroad_inputs", "nuplan_inputs", "where_loc"]
