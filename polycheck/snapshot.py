"""Snapshots: the state of a recorded scene at an instant ``t0``, as a planning cycle sees it.

:func:`take_snapshot` cuts a :class:`polycheck.tracks.TrackTable` at ``t0`` (seconds on the scene's clock):
every actor present at ``t0`` with its history over the last ``history_s`` seconds (resampled to ``step``
on the grid ``-history_s, ..., 0``, times relative to ``t0``; shorter where the track starts later), and
its recorded future over ``[0, horizon_s]`` (resampled the same way; shorter where the track ends) as a
waypoint actor of :class:`polycheck.Predictions` — the truth a check is evaluated against. One actor can be
named the ego: it is left out of the others, and its state and recorded future are kept apart.

Shapes: vehicles and bicyclists are their boxes; pedestrians (no body heading in the data) are discs of
the box's half width, whose heading never matters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from polycheck._typing import NDArrayFloat
from polycheck.planning import EgoState
from polycheck.predictions import Actor, Predictions, WaypointMode
from polycheck.shapes import Box, Circle, Shape
from polycheck.tracks import Track, TrackTable

#: Samples of a track within this many seconds of ``t0`` count as "at t0" (rounding of recorded clocks).
T0_SLACK_S: Final = 1e-6
#: A track whose history moved less than this (m) keeps a heading from its yaw, or none.
MOVE_MIN_M: Final = 0.2


@dataclass(frozen=True)
class ActorState:
    """One actor of a snapshot.

    Attributes:
        id: track id.
        agent_type: "vehicle", "bicyclist", "pedestrian" or "other".
        extent: ``(2,)`` [length, width] m.
        times: ``(H,)`` history instants (s, relative to t0, ending at 0).
        poses: ``(H, 3)`` [x, y, yaw] (yaw NaN where the track has none).
        future_times: ``(F,)`` recorded future instants (s, from 0).
        future: ``(F, 3)`` recorded future poses (yaw filled from the direction of motion where the track
            has none).
    """

    id: str
    agent_type: str
    extent: NDArrayFloat
    times: NDArrayFloat
    poses: NDArrayFloat
    future_times: NDArrayFloat
    future: NDArrayFloat

    @property
    def shape(self) -> Shape:
        """Its shape for the check: a box, or a disc for pedestrians."""
        if self.agent_type == "pedestrian":
            return Circle(0.5 * float(min(self.extent)))
        return Box(float(self.extent[0]), float(self.extent[1]))

    def velocity(self) -> NDArrayFloat:
        """``(2,)`` m/s over the last history step (0 with a single sample)."""
        if self.times.shape[0] < 2:
            return np.zeros(2)
        return np.asarray((self.poses[-1, :2] - self.poses[-2, :2]) / (self.times[-1] - self.times[-2]))


@dataclass(frozen=True)
class Snapshot:
    """A scene at ``t0`` (see the module docstring).

    Attributes:
        scene_id: the scene.
        t0: the instant (s, scene clock).
        history_s, horizon_s, step: what was cut and how it was resampled (s).
        actors: everyone present at t0 but the ego.
        ego: the ego's state (None without an ego).
    """

    scene_id: str
    t0: float
    history_s: float
    horizon_s: float
    step: float
    actors: tuple[ActorState, ...]
    ego: ActorState | None = None

    def futures(self, actors: Sequence[int] | None = None) -> Predictions:
        """The recorded futures of ``actors`` (indices; default all) as single-mode waypoint actors over
        ``[0, horizon_s]`` (probability 1; an actor whose track ends earlier is valid until then)."""
        chosen = range(len(self.actors)) if actors is None else actors
        entries = [
            Actor(
                a.id,
                a.shape,
                [WaypointMode(a.future_times, a.future, 1.0)],
            )
            for a in (self.actors[i] for i in chosen)
        ]
        if not entries:
            raise ValueError("futures: the snapshot has no actors")
        return Predictions.from_actors(entries, horizon=self.horizon_s)

    def ego_state(self, accel: float | None = None) -> EgoState:
        """The ego's :class:`polycheck.planning.EgoState` at t0 (speed from the last history step, the
        acceleration from the last two unless given)."""
        if self.ego is None:
            raise ValueError("ego_state: the snapshot has no ego")
        e = self.ego
        v = e.velocity()
        speed = float(np.hypot(*v))
        if accel is None:
            accel = 0.0
            if e.times.shape[0] >= 3:
                v_prev = (e.poses[-2, :2] - e.poses[-3, :2]) / (e.times[-2] - e.times[-3])
                v_along = float(np.hypot(*v_prev))
                accel = (speed - v_along) / float(e.times[-1] - e.times[-2])
        yaw = float(e.poses[-1, 2]) if math.isfinite(float(e.poses[-1, 2])) else float(math.atan2(v[1], v[0]))
        return EgoState(
            float(e.poses[-1, 0]),
            float(e.poses[-1, 1]),
            yaw,
            speed,
            float(accel),
            float(e.extent[0]),
            float(e.extent[1]),
        )


def _grid(start: float, end: float, step: float) -> NDArrayFloat:
    """Instants ``start, start + step, ...`` up to ``end`` (inclusive within rounding)."""
    n = math.floor((end - start) / step + 1e-9)
    return np.asarray(start + step * np.arange(n + 1), dtype=np.float64)


def _headings(t: NDArrayFloat, xy: NDArrayFloat, yaw: NDArrayFloat) -> NDArrayFloat:
    """Yaw where recorded, else the direction of motion (held while at rest; 0 if it never moves)."""
    if np.isfinite(yaw).all():
        return yaw
    d = np.gradient(xy, t, axis=0) if t.shape[0] > 1 else np.zeros_like(xy)
    moving = np.hypot(d[:, 0], d[:, 1]) > 0.1
    out = np.where(moving, np.arctan2(d[:, 1], d[:, 0]), np.nan)
    if np.isnan(out).all():
        return np.zeros_like(yaw)
    first = int(np.flatnonzero(~np.isnan(out))[0])
    out[:first] = out[first]
    for k in range(first + 1, out.shape[0]):
        if np.isnan(out[k]):
            out[k] = out[k - 1]
    return np.asarray(np.unwrap(out))


def _cut(track: Track, t0: float, history_s: float, horizon_s: float, step: float) -> ActorState | None:
    t = track.t
    if not (t[0] <= t0 + T0_SLACK_S and t[-1] >= t0 - T0_SLACK_S):
        return None
    start = max(-history_s, float(t[0]) - t0)
    hist = _grid(0.0, -start, step)[::-1] * -1.0  # ..., -2 step, -step, 0
    hist = hist[hist >= start - 1e-9]
    end = min(horizon_s, float(t[-1]) - t0)
    fut = _grid(0.0, max(end, 0.0), step)
    both = np.concatenate([hist, fut[1:]]) + t0
    both = np.clip(both, t[0], t[-1])
    xy = np.stack([np.interp(both, t, track.xy[:, 0]), np.interp(both, t, track.xy[:, 1])], axis=-1)
    if track.has_yaw:
        yaw = np.interp(both, t, np.unwrap(track.yaw))
    else:
        yaw = np.full(both.shape[0], np.nan)
    h = hist.shape[0]
    hist_poses = np.concatenate([xy[:h], yaw[:h, None]], axis=1)
    fut_xy = xy[h - 1 :]
    fut_yaw = _headings(fut, fut_xy, yaw[h - 1 :]) if not track.has_yaw else yaw[h - 1 :]
    if not track.has_yaw and fut.shape[0] > 0:
        # no recorded heading: where the future does not move, take the history's direction of motion
        past = _headings(hist, xy[:h], yaw[:h]) if h > 1 else np.zeros(1)
        if np.hypot(*(fut_xy[-1] - fut_xy[0])) < MOVE_MIN_M:
            fut_yaw = np.full(fut.shape[0], float(past[-1]))
    future = np.concatenate([fut_xy, fut_yaw[:, None]], axis=1)
    if fut.shape[0] == 1:  # present at t0 only: one waypoint
        future = future[:1]
    return ActorState(
        track.track_id,
        track.agent_type,
        np.asarray(track.extent, dtype=np.float64),
        hist,
        hist_poses,
        fut,
        future,
    )


def take_snapshot(
    table: TrackTable,
    scene_id: str,
    t0: float,
    *,
    ego: str | None = None,
    history_s: float = 1.0,
    horizon_s: float = 8.0,
    step: float = 0.1,
) -> Snapshot:
    """Cut ``table``'s scene ``scene_id`` at ``t0`` (see the module docstring).

    Args:
        table: the track table.
        scene_id: the scene.
        t0: instant (s, the scene's clock).
        ego: a track id to treat as the ego (it must be present at ``t0``), or None.
        history_s, horizon_s, step: seconds of history, of future, and the resampling step.

    Raises:
        ValueError: an unknown scene, ``t0`` outside the scene's recording, an ego id that is not in the
            scene or not present at ``t0``, non-positive durations.
    """
    for name, value in (("history_s", history_s), ("horizon_s", horizon_s), ("step", step)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} = {value!r}: expected a positive number of seconds")
    if not math.isfinite(t0):
        raise ValueError(f"t0 = {t0!r}: expected a finite time")
    if scene_id not in table.scene_ids:
        known = ", ".join(table.scene_ids[:5]) + (", ..." if len(table.scene_ids) > 5 else "")
        raise ValueError(f"scene {scene_id!r} is not in the table (scenes: {known})")
    tracks = [tr for tr in table.tracks() if tr.scene_id == scene_id]
    lo = min(float(tr.t[0]) for tr in tracks)
    hi = max(float(tr.t[-1]) for tr in tracks)
    if not lo - T0_SLACK_S <= t0 <= hi + T0_SLACK_S:
        raise ValueError(f"t0 = {t0!r} s is outside scene {scene_id!r}'s recording [{lo:g}, {hi:g}] s")
    if ego is not None and ego not in {tr.track_id for tr in tracks}:
        raise ValueError(f"ego {ego!r} is not a track of scene {scene_id!r}")
    others: list[ActorState] = []
    ego_state = None
    for tr in tracks:
        cut = _cut(tr, t0, history_s, horizon_s, step)
        if tr.track_id == ego:
            if cut is None:
                raise ValueError(
                    f"ego {ego!r} is not present at t0 = {t0!r} s (its track spans "
                    f"[{float(tr.t[0]):g}, {float(tr.t[-1]):g}] s)"
                )
            ego_state = cut
        elif cut is not None:
            others.append(cut)
    return Snapshot(
        scene_id, float(t0), float(history_s), float(horizon_s), float(step), tuple(others), ego_state
    )
