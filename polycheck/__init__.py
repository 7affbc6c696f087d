"""polycheck: collision checking on continuous-time polynomial trajectory predictions.

The public API::

    PolyTrajectory              the batched polynomial trajectory (mean, Laplace scales, scale frame)
    fit, max_corner_error       fitting recorded box trajectories (the paper's corner objective)
    Predictions, EgoPlans       predicted actors (polynomial or waypoint modes) and candidate ego plans
    check, CheckResult          per plan: collides, first time, with whom, how likely, how close
    Box, Circle, Polygon, Compound, StaticObstacles
    DataError                   a data file could not be read (file, element, reason)

Units: SI (metres, seconds), radians counter-clockwise from +x; t = 0 is the prediction's reference time
(the last observed instant).
"""

from __future__ import annotations

__version__ = "0.1.0"

from polycheck.checking import CheckResult, check
from polycheck.deadline import Deadline
from polycheck.errors import Cancelled, DataError, DeadlineExceeded
from polycheck.fitting import FitInfo, fit, max_corner_error
from polycheck.plans import EgoPlans
from polycheck.predictions import Actor, PolyMode, Predictions, WaypointMode
from polycheck.shapes import Box, Circle, Compound, Polygon
from polycheck.static import StaticObstacles
from polycheck.trajectory import PolyTrajectory

__all__ = [
    "Actor",
    "Box",
    "Cancelled",
    "CheckResult",
    "Circle",
    "Compound",
    "DataError",
    "Deadline",
    "DeadlineExceeded",
    "EgoPlans",
    "FitInfo",
    "PolyMode",
    "PolyTrajectory",
    "Polygon",
    "Predictions",
    "StaticObstacles",
    "WaypointMode",
    "__version__",
    "check",
    "fit",
    "max_corner_error",
]
