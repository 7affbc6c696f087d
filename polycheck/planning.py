"""A planner's toolkit around :func:`polycheck.check`: sample candidate plans, cost them, choose one.

This is an example a planner author adapts, not a planner framework.

**Sampling** (:func:`sample_plans`). From the ego's state (position, heading, speed, acceleration) and a
:class:`polycheck.lanes.LaneMap` (or none: straight lanes in the ego frame), candidates are built in Frenet
coordinates along a reference path (the ego's lane followed along its successors): lateral targets (offsets
around the centre of the ego's lane and of its same-direction neighbours) reached by quintic profiles
``d(t)`` over a few manoeuvre times, times longitudinal profiles ``s(t)``: quartic transitions to target
speeds, jerk-limited constant decelerations to a stop, and quintic stops. Each pair is mapped onto the
reference path, sampled at ``dt`` and becomes a waypoint plan. Plans that break the kinematic
:class:`Limits` (acceleration, braking, lateral acceleration, curvature, jerk; reversing) are dropped and
counted by reason.

**Choosing** (:func:`plan_costs`, :func:`choose`). The :class:`Cost` of a plan is a weighted sum of

- *progress*: metres of arc length short of the farthest candidate at the horizon;
- *comfort*: mean squared longitudinal jerk (m²/s⁶) and mean squared lateral acceleration (m²/s⁴);
- *lane offset*: the final lateral distance (m) from the nearest lane centre, plus a fixed price per lane
  change;
- *collision probability*: the check's lower bound on it (when computed);
- *clearance*: metres of clearance below a comfortable distance.

:func:`choose` takes the cheapest plan that passes: no certified contact (or, with ``max_probability``, a
collision probability at most that); if none passes, the one whose first contact is latest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from polycheck._typing import NDArrayBool, NDArrayFloat, NDArrayInt
from polycheck.checking import CheckResult
from polycheck.lanes import CentreLine, LaneMap
from polycheck.plans import EgoPlans

#: Lateral offset (m) of the neighbouring lanes when there is no lane map.
DEFAULT_LANE_WIDTH: Final = 3.6


@dataclass(frozen=True)
class EgoState:
    """The ego's state at the planning instant (t = 0).

    Attributes:
        x, y: reference point (m, map frame).
        yaw: heading (rad, CCW from +x).
        speed: m/s (>= 0).
        accel: longitudinal acceleration (m/s²).
        length, width: the ego's box (m).
        ref_offset: m from the reference point forward to the box centre.
    """

    x: float
    y: float
    yaw: float
    speed: float
    accel: float = 0.0
    length: float = 4.8
    width: float = 1.9
    ref_offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw", "speed", "accel", "length", "width", "ref_offset"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(float(value)):
                raise ValueError(f"EgoState.{name} = {value!r}: expected a finite number")
        if self.speed < 0:
            raise ValueError(f"EgoState.speed = {self.speed!r}: expected >= 0 m/s")
        if not (self.length > 0 and self.width > 0):
            raise ValueError(f"EgoState: length and width must be > 0, got {self.length!r}, {self.width!r}")


@dataclass(frozen=True)
class Limits:
    """Kinematic limits; plans that break one are dropped (``None`` disables a limit).

    Attributes:
        max_accel: forward acceleration (m/s²).
        max_decel: braking (m/s², positive).
        max_lateral_accel: m/s².
        max_curvature: 1/m (checked where the speed exceeds ``curvature_min_speed``).
        max_jerk: longitudinal jerk (m/s³).
        curvature_min_speed: m/s.
    """

    max_accel: float | None = 3.0
    max_decel: float | None = 8.0
    max_lateral_accel: float | None = 4.0
    max_curvature: float | None = 0.3
    max_jerk: float | None = 12.0
    curvature_min_speed: float = 1.0


@dataclass(frozen=True)
class Sampling:
    """The candidate grid (its size is the product of the lateral and longitudinal choices).

    Attributes:
        horizon, dt: plan length and waypoint step (s).
        offsets: lateral offsets (m) around each target lane's centre.
        lanes: which lanes to target: "current", "left", "right" (same-direction neighbours only).
        lateral_times: durations (s) of the lateral manoeuvre.
        speed_changes: target speeds relative to the current one (m/s), reached by quartic profiles...
        speed_times: ... over these durations (s).
        decelerations: constant decelerations to a stop (m/s², jerk-limited at both ends).
        stop_times: durations (s) of quintic stops (average speed half the current one).
    """

    horizon: float = 8.0
    dt: float = 0.1
    offsets: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)
    lanes: tuple[str, ...] = ("current", "left", "right")
    lateral_times: tuple[float, ...] = (2.5, 4.0, 6.0)
    speed_changes: tuple[float, ...] = (-8.0, -4.0, -2.0, 0.0, 2.0, 4.0)
    speed_times: tuple[float, ...] = (2.0, 4.0)
    decelerations: tuple[float, ...] = (1.5, 3.0, 5.0, 7.0)
    stop_times: tuple[float, ...] = (3.0, 5.0, 7.0)


@dataclass(frozen=True)
class PlanSet:
    """Sampled plans and what they are made of. Arrays are ``(N, K)`` over ``times (K,)`` unless noted.

    Attributes:
        plans: the :class:`EgoPlans` (waypoints at ``times``; ``N`` plans).
        times: ``(K,)`` seconds (plan clock, 0 = the planning instant).
        poses: ``(N, K, 3)`` [x, y, yaw] (m, rad).
        s, d: Frenet arc length from the ego (m) and lateral offset (m, left positive) on ``reference``.
        speed, accel, jerk, lateral_accel, curvature: m/s, m/s², m/s³, m/s², 1/m.
        lane: ``(N,)`` "current", "left" or "right"; lane_offset ``(N,)`` m: the targeted offset of the
            lane's centre from the reference path; offset ``(N,)`` m: the offset around it.
        lateral_time: ``(N,)`` s; profile: ``(N,)`` labels ("speed +2 in 4 s", "decel 3", "stop in 5 s").
        reference: the reference path; lane_centres: ``{lane: offset m}`` targeted.
        dropped: reason -> number of candidates dropped; candidates: how many were built.
    """

    plans: EgoPlans
    times: NDArrayFloat
    poses: NDArrayFloat
    s: NDArrayFloat
    d: NDArrayFloat
    speed: NDArrayFloat
    accel: NDArrayFloat
    jerk: NDArrayFloat
    lateral_accel: NDArrayFloat
    curvature: NDArrayFloat
    lane: tuple[str, ...]
    lane_offset: NDArrayFloat
    offset: NDArrayFloat
    lateral_time: NDArrayFloat
    profile: tuple[str, ...]
    reference: CentreLine
    lane_centres: dict[str, float]
    dropped: dict[str, int] = field(default_factory=dict)
    candidates: int = 0

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def label(self, i: int) -> str:
        """A short description of plan ``i``."""
        off = "" if abs(self.offset[i]) < 0.05 else f" {self.offset[i]:+.1f} m"
        return f"to {self.lane[i]} lane centre{off} in {self.lateral_time[i]:g} s, {self.profile[i]}"


# -- profiles ---------------------------------------------------------------------------------------------
def _quintics(
    x0: float, v0: float, a0: float, x1: NDArrayFloat, v1: NDArrayFloat, a1: NDArrayFloat, T: NDArrayFloat
) -> NDArrayFloat:
    """``(P, 6)`` power coefficients (lowest first) of the quintics from ``(x0, v0, a0)`` at 0 to
    ``(x1, v1, a1)`` at ``T`` (arrays ``(P,)``; closed form of the minimum-jerk boundary problem)."""
    dx = x1 - x0
    c = np.zeros((T.shape[0], 6))
    c[:, 0], c[:, 1], c[:, 2] = x0, v0, 0.5 * a0
    c[:, 3] = (20 * dx - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    c[:, 4] = (-30 * dx + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    c[:, 5] = (12 * dx - 6 * (v1 + v0) * T - (a0 - a1) * T**2) / (2 * T**5)
    return c


def _quartics(v0: float, a0: float, v1: NDArrayFloat, T: NDArrayFloat) -> NDArrayFloat:
    """``(P, 6)`` coefficients of the quartics from ``(0, v0, a0)`` at 0 to speed ``v1`` with no
    acceleration at ``T`` (the end position is free)."""
    c = np.zeros((T.shape[0], 6))
    c[:, 1], c[:, 2] = v0, 0.5 * a0
    c[:, 4] = (v0 - v1 + 0.5 * a0 * T) / (2 * T**3)
    c[:, 3] = (-a0 - 12 * c[:, 4] * T**2) / (6 * T)
    return c


def _evaluate(coef: NDArrayFloat, T: NDArrayFloat, t: NDArrayFloat) -> tuple[NDArrayFloat, ...]:
    """``(x, v, a, jerk)``, each ``(P, K)``, of polynomials ``coef (P, 6)`` on ``[0, T (P,)]`` at ``t (K,)``,
    continued at constant velocity after ``T``."""
    tt = np.minimum(t[None, :], T[:, None])
    powers = tt[..., None] ** np.arange(6)  # (P, K, 6)
    n = np.arange(6)
    x = np.einsum("pkn,pn->pk", powers, coef)
    v = np.einsum("pkn,pn->pk", powers[..., :5], coef[:, 1:] * n[1:])
    a = np.einsum("pkn,pn->pk", powers[..., :4], coef[:, 2:] * (n[2:] * (n[2:] - 1)))
    j = np.einsum("pkn,pn->pk", powers[..., :3], coef[:, 3:] * (n[3:] * (n[3:] - 1) * (n[3:] - 2)))
    after = t[None, :] > T[:, None]
    x = np.where(after, x + v * (t[None, :] - T[:, None]), x)
    return x, v, np.where(after, 0.0, a), np.where(after, 0.0, j)


def _deceleration(
    v0: float, a0: float, b: float, jerk: float, t: NDArrayFloat
) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat, NDArrayFloat]:
    """A jerk-limited stop at constant deceleration ``b`` (no step in acceleration anywhere):
    ``(s, v, a, jerk)`` at ``t`` (:func:`polycheck.kernels.profiles.deceleration_profile`)."""
    from polycheck.kernels.profiles import deceleration_profile

    out = deceleration_profile(float(v0), float(a0), float(b), float(jerk), np.ascontiguousarray(t), 1e-3)
    return out[0], out[1], out[2], out[3]


def _longitudinal(
    state: EgoState, config: Sampling, limits: Limits, t: NDArrayFloat
) -> tuple[list[str], NDArrayFloat, tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat, NDArrayFloat]]:
    """``(labels, target speeds (L,), (s, v, a, jerk) each (L, K))`` of every longitudinal choice."""
    v0, a0 = float(state.speed), float(state.accel)
    labels: list[str] = []
    targets: list[float] = []
    coefs, ends = [], []
    for dv in config.speed_changes:
        v1 = max(0.0, v0 + dv)
        for T in config.speed_times:
            labels.append(f"speed {v1:.1f} m/s in {T:g} s")
            targets.append(v1)
            coefs.append(_quartics(v0, a0, np.array([v1]), np.array([T]))[0])
            ends.append(T)
    for T in config.stop_times:
        labels.append(f"stop in {T:g} s")
        targets.append(0.0)
        coefs.append(
            _quintics(0.0, v0, a0, np.array([0.5 * v0 * T]), np.zeros(1), np.zeros(1), np.array([T]))[0]
        )
        ends.append(T)
    parts = list(_evaluate(np.array(coefs).reshape(-1, 6), np.array(ends, dtype=np.float64), t))
    jerk = 0.8 * (limits.max_jerk if limits.max_jerk is not None else 10.0)
    for b in config.decelerations:
        labels.append(f"decel {b:g} m/s²")
        targets.append(0.0)
        prof = _deceleration(v0, a0, b, jerk, t)
        for k in range(4):
            parts[k] = np.vstack([parts[k], prof[k][None]])
    return labels, np.array(targets), (parts[0], parts[1], parts[2], parts[3])


# -- the sampler ------------------------------------------------------------------------------------------
def _reference(
    state: EgoState, lanes: LaneMap | None, length: float
) -> tuple[CentreLine, dict[str, float], float]:
    """The reference path (ego lane along successors, or a straight line), the lateral offsets of the
    target lanes' centres from it, and the ego's arc length on it."""
    if lanes is not None and len(lanes):
        here = lanes.nearest(state.x, state.y, state.yaw)
        assert here is not None
        # lane centre lines digitised from maps wiggle by centimetres; at speed that is lateral
        # acceleration: smooth over about a second of travel (6 to 30 m)
        window = float(np.clip(state.speed * 1.0, 6.0, 30.0))
        path, _ = lanes.route(here.lanelet, here.s + length + 20.0, backward=20.0, window=window)
        s_ego, _, _ = path.project([[state.x, state.y]])
        ll = lanes[here.lanelet]
        centres = {"current": 0.0}
        for side, nid, same in (
            ("left", ll.adjacent_left, ll.left_same_direction),
            ("right", ll.adjacent_right, ll.right_same_direction),
        ):
            if nid is None or not same or nid not in lanes:
                continue
            neighbour = lanes[nid].centre
            # the neighbour's offset near the ego: from its centre-line points closest to the ego
            near = np.argsort(np.hypot(neighbour[:, 0] - state.x, neighbour[:, 1] - state.y))[:3]
            _, d_n, _ = path.project(neighbour[near])
            centres[side] = float(np.mean(d_n))
        return path, centres, float(s_ego[0])
    c, s_ = math.cos(state.yaw), math.sin(state.yaw)
    back, ahead = 20.0, length + 20.0
    path = CentreLine(
        [[state.x - back * c, state.y - back * s_], [state.x + ahead * c, state.y + ahead * s_]]
    )
    return path, {"current": 0.0, "left": DEFAULT_LANE_WIDTH, "right": -DEFAULT_LANE_WIDTH}, back


def _kinematics(
    heading: NDArrayFloat,
    k: NDArrayFloat,
    v: NDArrayFloat,
    a: NDArrayFloat,
    d: NDArrayFloat,
    dv: NDArrayFloat,
    da: NDArrayFloat,
) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat, NDArrayFloat]:
    """``(yaw, curvature, speed, lateral acceleration)`` of Frenet motions (arrays broadcast to
    ``(N, K)``): the path's ``heading`` and curvature ``k`` at the arc length reached, its rates ``v``, ``a``,
    and the offset ``d`` with its rates ``dv``, ``da``.

    In the path frame the velocity is ``(v (1 - k d), dv)``, so the heading is the path's plus
    ``atan2(dv, v (1 - k d))`` and turns at ``k v + (v_t da - dv dv_t) / |vel|^2`` with
    ``dv_t = a (1 - k d) - v k dv`` (the path's curvature taken as locally constant); the curvature is that
    rate over the speed and the lateral acceleration that rate times the speed.
    """
    vt = v * (1.0 - k * d)
    speed = np.hypot(vt, dv)
    yaw = heading + np.arctan2(dv, vt)  # within pi of the path's heading: no unwrapping needed
    dvt = a * (1.0 - k * d) - v * k * dv
    safe = np.maximum(speed, 1e-6)
    turn = k * v + np.where(speed > 1e-6, (vt * da - dv * dvt) / safe**2, 0.0)
    curvature = np.where(speed > 1e-6, turn / safe, 0.0)
    return yaw, curvature, speed, turn * speed


def sample_plans(
    state: EgoState,
    lanes: LaneMap | None = None,
    *,
    sampling: Sampling | None = None,
    limits: Limits | None = None,
    max_plans: int | None = None,
) -> PlanSet:
    """Candidate plans from ``state`` (see the module docstring).

    Args:
        state: the ego at t = 0 (its reference point, heading, speed, acceleration, box).
        lanes: the lane map (None: lanes are straight lines in the ego frame, ``DEFAULT_LANE_WIDTH`` apart).
        sampling: the candidate grid (default :class:`Sampling`).
        limits: the kinematic limits (default :class:`Limits`).
        max_plans: keep at most this many of the valid candidates (evenly spread over the grid).

    Returns:
        The plans (waypoints at ``sampling.dt``) with their Frenet profiles and what was dropped.

    Raises:
        ValueError: bad sampling settings, or no candidate within the limits.
    """
    cfg = sampling or Sampling()
    lim = limits or Limits()
    if not (cfg.horizon > 0 and cfg.dt > 0 and cfg.dt <= cfg.horizon):
        raise ValueError(
            f"sampling: expected 0 < dt <= horizon, got dt = {cfg.dt!r}, horizon = {cfg.horizon!r}"
        )
    unknown = [lane for lane in cfg.lanes if lane not in ("current", "left", "right")]
    if unknown:
        raise ValueError(f"sampling.lanes: {unknown}: expected 'current', 'left' or 'right'")
    t = np.arange(0.0, cfg.horizon + 1e-9, cfg.dt)
    lon_labels, _, (S, V, A, J) = _longitudinal(state, cfg, lim, t)
    reach = float(S[:, -1].max())
    path, centres, _ = _reference(state, lanes, reach)
    (s0,), (d0,), _ = path.project([[state.x, state.y]])
    _, _, h0 = path.frame([s0])
    dd0 = state.speed * math.sin(state.yaw - float(h0[0]))
    lateral = [
        (lane, centres[lane], off, T)
        for lane in cfg.lanes
        if lane in centres
        for off in cfg.offsets
        for T in cfg.lateral_times
    ]
    n_lat, n_lon = len(lateral), len(lon_labels)
    total = n_lat * n_lon
    if total == 0:
        raise ValueError("sampling: the grid is empty (no lanes, offsets or profiles)")
    targets = np.array([lat[1] + lat[2] for lat in lateral])
    T_lat = np.array([lat[3] for lat in lateral], dtype=np.float64)
    zeros = np.zeros(n_lat)
    D, Dv, Da, _ = _evaluate(_quintics(d0, dd0, 0.0, targets, zeros, zeros, T_lat), T_lat, t)  # (n_lat, K)

    # the path is looked up once per longitudinal profile; every (lateral, longitudinal) pair is then
    # mapped and checked in one compiled pass
    xr, yr, hr = path.frame(s0 + S)
    kr = path.curvature(s0 + S)
    # the Frenet round trip of the ego's own position is off by millimetres (projection on segments,
    # mapping with interpolated headings): shift every plan so that it starts exactly at the ego
    (x_start,), (y_start,), _ = path.to_world([s0], [d0])
    inf = math.inf
    limit_values = np.array(
        [
            inf if lim.max_accel is None else lim.max_accel,
            inf if lim.max_decel is None else lim.max_decel,
            inf if lim.max_jerk is None else lim.max_jerk,
            inf if lim.max_curvature is None else lim.max_curvature,
            inf if lim.max_lateral_accel is None else lim.max_lateral_accel,
            lim.curvature_min_speed,
        ]
    )
    from polycheck.kernels.profiles import frenet_candidates

    out = np.empty((total, 6, t.shape[0]))
    reason = np.empty(total)
    xr, yr, hr, kr, V, A, J, D, Dv, Da = (
        np.ascontiguousarray(q, dtype=np.float64) for q in (xr, yr, hr, kr, V, A, J, D, Dv, Da)
    )
    frenet_candidates(
        xr,
        yr,
        hr,
        kr,
        V,
        A,
        J,
        D,
        Dv,
        Da,
        limit_values,
        state.x - float(x_start),
        state.y - float(y_start),
        out,
        reason,
    )
    names = {
        1: "reverses",
        2: f"acceleration > {lim.max_accel:g} m/s²" if lim.max_accel is not None else "",
        3: f"braking > {lim.max_decel:g} m/s²" if lim.max_decel is not None else "",
        4: f"|jerk| > {lim.max_jerk:g} m/s³" if lim.max_jerk is not None else "",
        5: f"|curvature| > {lim.max_curvature:g} 1/m" if lim.max_curvature is not None else "",
        6: f"|lateral acceleration| > {lim.max_lateral_accel:g} m/s²"
        if lim.max_lateral_accel is not None
        else "",
    }
    codes, counts = np.unique(reason[reason > 0], return_counts=True)
    dropped: dict[str, int] = {names[int(c)]: int(n) for c, n in zip(codes, counts, strict=True)}
    rows = np.flatnonzero(reason == 0)
    if rows.size == 0:
        raise ValueError(f"sample_plans: every one of the {total} candidates breaks a limit: {dropped}")
    if max_plans is not None and rows.size > max_plans:
        if max_plans < 1:
            raise ValueError(f"max_plans = {max_plans!r}: expected >= 1")
        pick = np.unique(np.round(np.linspace(0, rows.size - 1, max_plans)).astype(np.int64))
        dropped["over max_plans"] = int(rows.size - pick.size)
        rows = rows[pick]
    lat_index = rows // n_lon
    lon_index = rows % n_lon
    kept = out[rows]
    poses = np.ascontiguousarray(np.stack([kept[:, 0], kept[:, 1], kept[:, 2]], axis=-1))
    plans = EgoPlans.from_waypoints(t, poses, [state.length, state.width], state.ref_offset)
    return PlanSet(
        plans=plans,
        times=t,
        poses=poses,
        s=S[lon_index],
        d=D[lat_index],
        speed=kept[:, 3],
        accel=A[lon_index],
        jerk=J[lon_index],
        lateral_accel=kept[:, 5],
        curvature=kept[:, 4],
        lane=tuple(lateral[i][0] for i in lat_index),
        lane_offset=np.array([lateral[i][1] for i in lat_index]),
        offset=np.array([lateral[i][2] for i in lat_index]),
        lateral_time=np.array([lateral[i][3] for i in lat_index]),
        profile=tuple(lon_labels[i] for i in lon_index),
        reference=path,
        lane_centres=centres,
        dropped=dropped,
        candidates=total,
    )


# -- costs and the choice ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Cost:
    """Weights of the plan cost (see the module docstring); units are per metre, per m²/s⁶, ...

    Attributes:
        progress: per metre short of the farthest plan at the horizon.
        jerk: per m²/s⁶ of mean squared longitudinal jerk.
        lateral: per m²/s⁴ of mean squared lateral acceleration.
        lane_offset: per metre of final distance from the targeted lane's centre.
        lane_change: per lane change.
        probability: per unit of collision probability (its lower bound).
        clearance: per metre of clearance below ``comfortable_clearance``.
        comfortable_clearance: m.
    """

    progress: float = 1.0
    jerk: float = 0.5
    lateral: float = 2.0
    lane_offset: float = 4.0
    lane_change: float = 3.0
    probability: float = 300.0
    clearance: float = 10.0
    comfortable_clearance: float = 1.5


def plan_costs(result: CheckResult, plans: PlanSet, cost: Cost | None = None) -> dict[str, NDArrayFloat]:
    """Each term of the cost, weighted, ``{term: (N,)}``, and their sum under ``"total"``."""
    w = cost or Cost()
    n = len(plans)
    if result.collides.shape[0] != n:
        raise ValueError(f"result: {result.collides.shape[0]} plans, plans: {n}")
    final = plans.s[:, -1]
    terms = {
        "progress": w.progress * (float(final.max()) - final),
        "jerk": w.jerk * np.mean(plans.jerk**2, axis=1),
        "lateral": w.lateral * np.mean(plans.lateral_accel**2, axis=1),
        "lane offset": w.lane_offset * np.abs(plans.offset),
        "lane change": w.lane_change * np.array([lane != "current" for lane in plans.lane], dtype=np.float64),
    }
    prob = np.nan_to_num(np.asarray(result.probability, dtype=np.float64), nan=0.0)
    terms["probability"] = w.probability * prob
    clear = np.asarray(result.clearance, dtype=np.float64)
    short = np.where(
        np.isnan(clear), 0.0, np.maximum(0.0, w.comfortable_clearance - np.nan_to_num(clear, posinf=1e9))
    )
    terms["clearance"] = w.clearance * short
    terms["total"] = np.sum(np.stack(list(terms.values())), axis=0)
    return terms


@dataclass(frozen=True)
class Choice:
    """The chosen plan: its index, cost, whether it passes, why, and every plan's cost."""

    index: int
    cost: float
    passes: bool
    reason: str
    costs: NDArrayFloat
    passing: NDArrayBool


def choose(
    result: CheckResult, plans: PlanSet, cost: Cost | None = None, max_probability: float | None = None
) -> Choice:
    """The cheapest plan that passes (no certified contact; with ``max_probability``, a collision
    probability of at most that instead); if none passes, the plan whose first contact is latest."""
    terms = plan_costs(result, plans, cost)
    total = terms["total"]
    if max_probability is None:
        passing = ~np.asarray(result.collides, dtype=bool)
        rule = "no certified contact"
    else:
        prob = np.asarray(result.probability, dtype=np.float64)
        if np.isnan(prob).all():
            raise ValueError(
                "max_probability: the result has no probabilities (check(..., probability=True))"
            )
        passing = np.nan_to_num(prob, nan=1.0) <= max_probability
        rule = f"collision probability <= {max_probability:g}"
    if passing.any():
        idx = int(np.flatnonzero(passing)[np.argmin(total[passing])])
        return Choice(
            idx,
            float(total[idx]),
            True,
            f"cheapest of {int(passing.sum())} plans with {rule}",
            total,
            passing,
        )
    first = np.nan_to_num(np.asarray(result.first_time, dtype=np.float64), nan=np.inf)
    latest = np.flatnonzero(first == first.max())
    idx = int(latest[np.argmin(total[latest])])
    return Choice(
        idx, float(total[idx]), False, f"no plan has {rule}: the latest first contact", total, passing
    )


def frenet_index(plans: PlanSet) -> NDArrayInt:
    """``(N,)`` plan indices sorted by their final lateral offset (for drawing)."""
    return np.argsort(plans.d[:, -1], kind="stable")
