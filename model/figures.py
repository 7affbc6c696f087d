"""Pictures of a planning cycle: ``scene.png`` (the decision at t0) and ``scene.gif`` (the horizon unrolled).

What ``scene.png`` shows, in the map frame around the ego:

- lanes: lanelet bounds (grey) and centre lines (dotted);
- every actor's box at t0, its recorded future (thin black dashes) and each predicted mode's mean path
  (coloured per actor, line width by mode probability) with the 90 % Laplace region of its centre at 1 s
  steps (per axis ``q = -b ln(0.1)`` along the actor's scale frame: a rectangle, jointly 81 %);
- the candidate plans: colliding ones in red, collision-free ones coloured by their collision probability
  (or grey without it), the chosen plan bold blue, first contacts of colliding plans as small crosses;
- the ego's box at t0 and along the chosen plan (outlines at 1 s steps).

``scene.gif`` steps through the horizon: recorded actors (boxes), each actor's most probable predicted
mode (outline), and the ego on its chosen plan.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from polycheck_model.cycle import Cycle

from polycheck.lanes import LaneMap
from polycheck.predictions import WAYPOINTS


def _box(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]]) * [length, width]
    return np.stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]], axis=-1)


class _Frame:
    """The ego frame at t0: x along the ego's heading, y to its left (m); pictures are drawn in it so the
    road runs left to right."""

    def __init__(self, x: float, y: float, yaw: float) -> None:
        self.x, self.y, self.yaw = x, y, yaw
        self.c, self.s = math.cos(yaw), math.sin(yaw)

    def xy(self, pts: np.ndarray) -> np.ndarray:
        """``(..., 2)`` map-frame points in the ego frame."""
        dx, dy = pts[..., 0] - self.x, pts[..., 1] - self.y
        return np.stack([self.c * dx + self.s * dy, -self.s * dx + self.c * dy], axis=-1)

    def angle(self, yaw: float) -> float:
        """A map-frame heading in the ego frame."""
        return yaw - self.yaw


VIEW = (-25.0, 85.0, -13.0, 13.0)  # ego frame: behind, ahead, right, left (m)


def _visible(p: np.ndarray, margin: float = 8.0) -> bool:
    return bool(VIEW[0] - margin <= p[0] <= VIEW[1] + margin and VIEW[2] - margin <= p[1] <= VIEW[3] + margin)


def _draw_lanes(ax: Any, lanes: LaneMap | None, frame: _Frame) -> None:
    if lanes is None:
        return
    for ll in lanes:
        for bound in (ll.left, ll.right):
            b = frame.xy(bound)
            ax.plot(b[:, 0], b[:, 1], color="0.6", lw=0.8, zorder=1)
        c = frame.xy(ll.centre)
        ax.plot(c[:, 0], c[:, 1], color="0.82", lw=0.6, ls=":", zorder=1)


def scene_png(cycle: Cycle, lanes: LaneMap | None, path: Path, title: str = "") -> None:
    """Write the decision at t0 (see the module docstring) to ``path`` (PNG, about 2100 x 900 px)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon as Patch

    st = cycle.state
    frame = _Frame(st.x, st.y, st.yaw)
    fig, ax = plt.subplots(figsize=(14, 4.6), dpi=150)
    _draw_lanes(ax, lanes, frame)
    res, plans, pred = cycle.result, cycle.plans, cycle.predictions
    prob = np.asarray(res.probability, dtype=np.float64)
    has_prob = bool(np.isfinite(prob).any())
    free = ~np.asarray(res.collides)
    paths = frame.xy(plans.poses[..., :2])
    ax.add_collection(
        LineCollection(list(paths[~free]), colors=[(0.85, 0.15, 0.1, 0.12)], linewidths=0.6, zorder=2)
    )
    free_idx = np.flatnonzero(free)
    cmap = plt.get_cmap("viridis_r")
    p_top = float(np.nanmax(prob[free_idx])) if has_prob and free_idx.size else 1.0
    norm = plt.Normalize(0.0, max(p_top, 1e-6))
    if free_idx.size:
        colours = cmap(norm(np.nan_to_num(prob[free_idx]))) if has_prob else "0.35"
        ax.add_collection(
            LineCollection(list(paths[free_idx]), colors=colours, linewidths=1.0, alpha=0.9, zorder=3)
        )
    first = np.asarray(res.first_time, dtype=np.float64)
    hits = np.flatnonzero(np.isfinite(first))
    if hits.size:
        pts = frame.xy(np.array([plans.plans.pose(int(i), [float(first[i])])[0, :2] for i in hits]))
        ax.plot(pts[:, 0], pts[:, 1], "x", color=(0.6, 0.0, 0.0), ms=3.0, mew=0.7, alpha=0.5, zorder=4)
    colours_a = plt.get_cmap("tab10")
    kappa = -math.log(0.1)
    truth = {a.id: a for a in cycle.snapshot.actors}
    drawn = 0
    for a in range(pred.n_actors):
        actor = truth.get(pred.ids[a])
        if actor is None:
            continue
        p0 = frame.xy(actor.poses[-1, :2])
        if not _visible(p0):
            continue
        col = colours_a(drawn % 10)
        drawn += 1
        yaw0 = float(actor.poses[-1, 2]) if np.isfinite(actor.poses[-1, 2]) else float(actor.future[0, 2])
        box = frame.xy(_box(*actor.poses[-1, :2], yaw0, *actor.extent))
        ax.add_patch(Patch(box, closed=True, fc=col, ec="k", lw=0.6, alpha=0.9, zorder=7))
        fut = frame.xy(actor.future[:, :2])
        ax.plot(fut[:, 0], fut[:, 1], color="k", lw=0.8, ls=(0, (3, 2)), zorder=8)
        t = np.linspace(0.0, pred.horizon, 41)
        steps = np.arange(1.0, pred.horizon + 1e-9, 1.0)
        for m in range(pred.n_modes):
            pm = float(pred.prob[a, m])
            if pm <= 0 or pred.kind[a, m] == WAYPOINTS:
                continue
            traj = pred.trajectory(a, m)
            xy = frame.xy(traj.values(t)[:, :2])
            ax.plot(xy[:, 0], xy[:, 1], color=col, lw=0.4 + 2.5 * pm, alpha=0.95, zorder=6)
            if traj.log_scale is None:
                continue
            centres = traj.values(steps)[:, :2]
            b = traj.scale(steps)[:, :2]
            phi = float(pred.scale_frame[a])
            for (cx, cy), (bx, by) in zip(centres, b, strict=True):
                rect = frame.xy(_box(cx, cy, phi, 2 * kappa * bx, 2 * kappa * by))
                ax.add_patch(Patch(rect, closed=True, fc=col, ec="none", alpha=0.03 + 0.10 * pm, zorder=5))
    k = cycle.choice.index
    chosen = paths[k]
    ax.plot(chosen[:, 0], chosen[:, 1], color=(0.05, 0.2, 0.9), lw=2.8, zorder=10)
    every = max(1, round(1.0 / float(plans.times[1] - plans.times[0])))
    for j in range(every, plans.poses.shape[1], every):
        px, py, pyaw = plans.poses[k, j]
        outline = frame.xy(_box(px, py, pyaw, st.length, st.width))
        ax.add_patch(Patch(outline, closed=True, fill=False, ec=(0.05, 0.2, 0.9), lw=0.9, zorder=10))
    ego = frame.xy(_box(st.x, st.y, st.yaw, st.length, st.width))
    ax.add_patch(Patch(ego, closed=True, fc=(0.05, 0.2, 0.9), ec="k", lw=0.9, zorder=11))
    ax.set_xlim(VIEW[0], VIEW[1])
    ax.set_ylim(VIEW[2], VIEW[3])
    ax.set_aspect("equal")
    ax.set_xlabel("metres along the ego's heading at t0")
    ax.set_ylabel("metres to its left")
    n_free = int(free.sum())
    ax.set_title(
        title
        or f"{cycle.snapshot.scene_id}, t0 = {cycle.snapshot.t0:g} s, "
        f"ego {cycle.snapshot.ego.id if cycle.snapshot.ego else ''}: "
        f"{len(plans)} plans, {n_free} without a certified contact; chosen: {plans.label(k)}",
        fontsize=10,
    )
    handles = [
        Line2D([], [], color=(0.05, 0.2, 0.9), lw=2.8, label="chosen plan (ego outline every 1 s)"),
        Line2D(
            [],
            [],
            color=cmap(0.2) if has_prob else "0.35",
            lw=1.2,
            label="plans without contact" + (" (colour: P(collision))" if has_prob else ""),
        ),
        Line2D(
            [],
            [],
            color=(0.85, 0.15, 0.1),
            lw=1.2,
            alpha=0.6,
            label="plans with a certified contact (x: first contact)",
        ),
        Line2D([], [], color="k", lw=0.8, ls=(0, (3, 2)), label="recorded future of each actor"),
        Line2D(
            [],
            [],
            color=colours_a(0),
            lw=2.0,
            label="predicted modes (width: probability), 90 % regions at 1 s steps",
        ),
    ]
    ax.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=8, frameon=False, ncol=3
    )
    if has_prob:
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=norm)
        bar = fig.colorbar(sm, ax=ax, fraction=0.02, pad=0.01, shrink=0.9)
        bar.set_label("P(collision) lower bound\n(plans without contact)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def scene_gif(cycle: Cycle, lanes: LaneMap | None, path: Path, step: float = 0.2) -> None:
    """Write the horizon unrolled (see the module docstring) to ``path`` (animated GIF, ego frame at t0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Polygon as Patch

    st = cycle.state
    frame = _Frame(st.x, st.y, st.yaw)
    # the view is about 125 m x 26 m: a figure of that shape, margins only for the title and labels
    fig, ax = plt.subplots(figsize=(12, 3.3), dpi=90)
    fig.subplots_adjust(left=0.06, right=0.99, top=0.88, bottom=0.17)
    pred, plans = cycle.predictions, cycle.plans
    k = cycle.choice.index
    times = np.arange(0.0, pred.horizon + 1e-9, step)
    truth = {a.id: a for a in cycle.snapshot.actors}
    best_mode = np.argmax(np.asarray(pred.prob), axis=1)
    chosen = frame.xy(plans.poses[k, :, :2])

    def draw(i: int) -> None:
        ax.clear()
        _draw_lanes(ax, lanes, frame)
        t = float(times[i])
        for a in range(pred.n_actors):
            actor = truth.get(pred.ids[a])
            if actor is None or not _visible(frame.xy(actor.poses[-1, :2]), 30.0):
                continue
            if t <= float(actor.future_times[-1]) + 1e-9:
                j = min(round(t / float(cycle.snapshot.step)), actor.future.shape[0] - 1)
                x, y, yaw = actor.future[j]
                box = frame.xy(_box(x, y, yaw, *actor.extent))
                ax.add_patch(Patch(box, closed=True, fc="0.4", ec="k", lw=0.5, alpha=0.85))
            px, py, pyaw = pred.pose(a, int(best_mode[a]), [t])[0]
            ax.add_patch(
                Patch(
                    frame.xy(_box(px, py, pyaw, *actor.extent)),
                    closed=True,
                    fill=False,
                    ec="tab:orange",
                    lw=1.1,
                )
            )
        ex, ey, eyaw = plans.plans.pose(k, [t])[0]
        ax.add_patch(
            Patch(
                frame.xy(_box(ex, ey, eyaw, st.length, st.width)),
                closed=True,
                fc=(0.05, 0.2, 0.9),
                ec="k",
                lw=0.7,
            )
        )
        ax.plot(chosen[:, 0], chosen[:, 1], color=(0.05, 0.2, 0.9), lw=1.2, alpha=0.5)
        ax.set_xlim(VIEW[0], VIEW[1] + 15)
        ax.set_ylim(VIEW[2], VIEW[3])
        ax.set_aspect("equal")
        ax.set_xlabel("metres along the ego's heading at t0", fontsize=9)
        ax.set_ylabel("metres to its left", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.set_title(
            f"t = {t:.1f} s    recorded (grey), most probable predicted mode (orange outline), "
            "ego on its chosen plan (blue)",
            fontsize=10,
        )

    anim = FuncAnimation(fig, draw, frames=len(times))
    anim.save(path, writer=PillowWriter(fps=5))
    plt.close(fig)
