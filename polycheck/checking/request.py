"""Validation of the arguments of :func:`polycheck.checking.check`, shared by every engine.

Every engine entry point (the numba run, python-fcl, the merge of both) takes arguments that went through
:func:`validate` once; the heading floor (:data:`HEADING_FLOOR`) is checked here too.
"""

from __future__ import annotations

import math
from typing import Any, Final

import numpy as np

from polycheck._typing import ArrayLike, NDArrayFloat
from polycheck._validation import as_float_array, as_scalar
from polycheck.errors import ArgumentError, ArgumentTypeError, located
from polycheck.movers import POLY
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions

#: Every polynomial mode's (and polynomial plan's) ``|(s, c)|`` must stay at or above this over its checked
#: interval, unless its shape is a centred disc (whose heading never matters): below it the heading is
#: (nearly) undefined, and the check refuses the input rather than answer outside its guarantee. Half the
#: floor :func:`polycheck.fit` keeps on its samples (``(s, c)`` about unit length, as sin and cos).
HEADING_FLOOR = 5e-3


#: The keyword arguments of :func:`polycheck.checking.check` after ``pred`` and ``plans``, with its
#: defaults (``tests/test_import_cycles.py::test_check_defaults_are_its_signature`` holds the two equal).
CHECK_DEFAULTS: Final[dict[str, Any]] = {
    "times": None,
    "plan_time_offset": 0.0,
    "margin": 0.0,
    "confidence": None,
    "min_probability": 0.0,
    "probability": False,
    "clearance": True,
    "pairs": True,
    "detail": False,
    "static": None,
    "tol": 1e-3,
    "clearance_cap": 10.0,
    "dt": 0.1,
    "threads": None,
    "backend": "numba",
    "deadline": None,
}


def options(pred: Any, plans: Any, **kwargs: Any) -> dict[str, Any]:
    """``check``'s keyword arguments with its defaults filled in, the scalars and ``times`` validated.

    Raises:
        TypeError: an argument ``check`` does not take.
        ValueError / TypeError: as :func:`validate`.
    """
    unknown = sorted(set(kwargs) - set(CHECK_DEFAULTS))
    if unknown:
        raise ArgumentTypeError(f"{unknown[0]}: not an argument of polycheck.check", unknown[0])
    out = {**CHECK_DEFAULTS, **kwargs}
    instants, offset, m, conf, minp, tolerance, cap = validate(
        pred,
        plans,
        out["times"],
        out["plan_time_offset"],
        out["margin"],
        out["confidence"],
        out["min_probability"],
        out["tol"],
        out["clearance_cap"],
    )
    out.update(
        times=instants,
        plan_time_offset=offset,
        margin=m,
        confidence=conf,
        min_probability=minp,
        tol=tolerance,
        clearance_cap=cap,
    )
    return out


def require_scales(pred: Predictions, min_probability: float, confidence: bool, probability: bool) -> None:
    """``confidence`` margins and ``probability`` need Laplace scales on every participating mode.

    Raises:
        ValueError: the first participating (actor, mode) without scales, named, for the option asked.
    """
    missing = np.asarray(pred.participating(min_probability), dtype=bool) & ~pred.has_scale
    for flag, name in ((confidence, "confidence"), (probability, "probability")):
        if flag and missing.any():
            a, mode = (int(i) for i in np.argwhere(missing)[0])
            raise ArgumentError(
                f"{name}: actor {a} ({pred.ids[a]!r}) mode {mode} has no scales (log_scale/scales)",
                name,
                (a, mode),
            )


def threads_of(threads: int | None) -> int:
    """The numba threads a check may use: ``threads`` capped at the cores (None: the cores).

    Raises:
        ValueError: not a positive int or None.
    """
    import numba

    cores = int(getattr(numba.config, "NUMBA_NUM_THREADS"))  # noqa: B009  (no stubs; reading it starts no threads)
    if threads is None:  # numba's default: the cores
        return cores
    if not isinstance(threads, int) or threads < 1:
        raise ArgumentError(f"threads = {threads!r}: expected a positive int or None", "threads")
    return min(threads, cores)


def located_scalar(name: str, value: object) -> float:
    """:func:`~polycheck._validation.as_scalar` whose errors carry ``name`` as their field."""
    try:
        return as_scalar(name, value)
    except ValueError as exc:
        raise ArgumentError(str(exc), name) from exc
    except TypeError as exc:
        raise ArgumentTypeError(str(exc), name) from exc


def validate(
    pred: Any,
    plans: Any,
    times: ArrayLike | None,
    plan_time_offset: float,
    margin: float,
    confidence: float | None,
    min_probability: float,
    tol: float,
    clearance_cap: float,
) -> tuple[NDArrayFloat | None, float, float, float | None, float, float, float]:
    """Every scalar and array argument of ``check`` checked once (and the heading floor of both sets).

    Returns:
        ``(times (n,) or None, plan_time_offset, margin, confidence, min_probability, tol,
        clearance_cap)`` as floats (``clearance_cap`` may be inf).

    Raises:
        TypeError: ``pred`` / ``plans`` of the wrong type, a non-number.
        ValueError / polycheck.errors.ArgumentError: a value out of range (named), a plan starting after
            the horizon, a polynomial heading below :data:`HEADING_FLOOR`.
    """
    if not isinstance(pred, Predictions):
        raise ArgumentTypeError(f"pred: expected polycheck.Predictions, got {type(pred).__name__}", "pred")
    if not isinstance(plans, EgoPlans):
        raise ArgumentTypeError(f"plans: expected polycheck.EgoPlans, got {type(plans).__name__}", "plans")
    offset = located_scalar("plan_time_offset", plan_time_offset)
    m = located_scalar("margin", margin)
    if m < 0:
        raise ArgumentError(f"margin = {m!r}: expected >= 0 (metres)", "margin")
    conf = None
    if confidence is not None:
        conf = located_scalar("confidence", confidence)
        if not 0.0 < conf < 1.0:
            raise ArgumentError(f"confidence = {conf!r}: expected 0 < alpha < 1", "confidence")
    minp = located_scalar("min_probability", min_probability)
    if not 0.0 <= minp <= 1.0:
        raise ArgumentError(
            f"min_probability = {minp!r}: expected a probability in [0, 1]", "min_probability"
        )
    tolerance = located_scalar("tol", tol)
    if not tolerance > 0:
        raise ArgumentError(f"tol = {tolerance!r}: expected > 0 seconds", "tol")
    unbounded = isinstance(clearance_cap, (float, np.floating)) and clearance_cap == math.inf
    cap = math.inf if unbounded else located_scalar("clearance_cap", clearance_cap)  # NaN, -inf: rejected
    if not cap > 0:
        raise ArgumentError(f"clearance_cap = {cap!r}: expected > 0 metres", "clearance_cap")
    instants = None
    if times is not None:
        with located("times"):
            instants = np.atleast_1d(as_float_array("times", times))
            if instants.ndim != 1 or instants.shape[0] == 0:
                raise ValueError(f"times: expected a non-empty shape (n,), got {instants.shape}")
            steps = np.diff(instants)
            if (steps <= 0).any():
                i = int(np.flatnonzero(steps <= 0)[0]) + 1
                raise ArgumentError(
                    f"times[{i}] = {float(instants[i])!r}: expected strictly increasing instants",
                    "times",
                    (i,),
                )
    _check_heading_floor(pred, plans)
    starts = plans.movers.start + offset
    late = starts > pred.horizon + 1e-9
    if late.any():
        p = int(np.flatnonzero(late)[0])
        raise ArgumentError(
            f"plans: plan {p} starts at {float(starts[p])!r} s on the prediction clock, after the horizon "
            f"{pred.horizon} s (plan_time_offset = {offset})",
            "plans",
            (p,),
            ("plans", p),
        )
    return instants, offset, m, conf, minp, tolerance, cap


def _floor_witness(
    coef: NDArrayFloat, lo: NDArrayFloat, hi: NDArrayFloat
) -> tuple[NDArrayFloat, NDArrayFloat]:
    from polycheck.kernels.motion import heading_floor_witness

    n = coef.shape[0]
    tau, ratio = np.full(n, np.nan), np.full(n, np.nan)
    if n:
        heading_floor_witness(
            np.ascontiguousarray(coef, dtype=np.float64),
            np.ascontiguousarray(lo, dtype=np.float64),
            np.ascontiguousarray(hi, dtype=np.float64),
            HEADING_FLOOR,
            tau,
            ratio,
        )
    return tau, ratio


def _check_heading_floor(pred: Predictions, plans: EgoPlans) -> None:
    """Refuse polynomial modes and plans whose heading is (nearly) undefined (:data:`HEADING_FLOOR`).

    Checked once per object (both are immutable): over each mode's validity inside ``[0, T]`` (discs
    excepted) and each polynomial plan's whole horizon.
    """
    from polycheck.shapes import is_rotation_invariant

    if not pred.derived.heading_floor_ok:
        turning = (
            np.ones(pred.n_actors, dtype=bool)  # a box always turns
            if pred.boxes_only
            else np.array([not is_rotation_invariant(s) for s in pred.shapes], dtype=bool)
        )
        mv = pred.movers
        rows = np.argwhere((mv.kind == POLY) & (pred.prob > 0) & turning[:, None])
        if rows.size:
            a, m = rows[:, 0], rows[:, 1]
            T = mv.poly_horizon[a, m]
            lo = np.maximum(mv.start[a, m], 0.0) / T
            hi = np.minimum(mv.end[a, m], pred.horizon) / T
            tau, norm = _floor_witness(mv.mean[a, m], lo, np.maximum(hi, lo))
            bad = np.flatnonzero(np.isfinite(tau))
            if bad.size:
                i = int(bad[0])
                raise ArgumentError(
                    f"pred: actor {int(a[i])} ({pred.ids[int(a[i])]!r}) mode {int(m[i])}: |(s, c)| = "
                    f"{float(norm[i]):.3g} at t = {float(tau[i] * T[i]):.6g} s, below the heading floor "
                    f"{HEADING_FLOOR:g} (the heading is undefined there; a disc shape needs none)",
                    "pred",
                    (int(a[i]), int(m[i])),
                )
        pred.derived.heading_floor_ok = True
    if not plans.derived.heading_floor_ok:
        pm = plans.movers
        rows_p = np.flatnonzero(pm.kind == POLY)
        if rows_p.size:
            zeros, ones = np.zeros(rows_p.size), np.ones(rows_p.size)
            tau, norm = _floor_witness(pm.mean[rows_p], zeros, ones)
            bad = np.flatnonzero(np.isfinite(tau))
            if bad.size:
                i = int(bad[0])
                p = int(rows_p[i])
                raise ArgumentError(
                    f"plans: plan {p}: |(s, c)| = {float(norm[i]):.3g} at t = "
                    f"{float(tau[i] * pm.poly_horizon[p]):.6g} s (plan clock), below the heading floor "
                    f"{HEADING_FLOOR:g} (the heading is undefined there)",
                    "plans",
                    (p,),
                    ("plans", p, "mean"),
                )
        plans.derived.heading_floor_ok = True


__all__ = [
    "CHECK_DEFAULTS",
    "HEADING_FLOOR",
    "located_scalar",
    "options",
    "require_scales",
    "threads_of",
    "validate",
]
