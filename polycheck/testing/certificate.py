"""The continuous-time certificate of :func:`polycheck.check`, audited against an independent oracle.

``check(times=None)`` promises, for every participating (plan, actor mode) pair (inputs finite, every
polynomial heading above :data:`polycheck.checking.HEADING_FLOOR`):

- **no missed contact**: a true contact is always reported;
- **never late**: for a true first contact ``t*``, ``first_time <= t*``;
- **never early beyond tol**: ``first_time >= t* - tol``; a report with no contact in
  ``[first_time, first_time + tol]`` is allowed only as a graze, whose true distance there is below
  ``V · tol · 2^-20`` (``V`` the pair's largest relative point speed).

The oracle shares no code with the kernels: poses from the public evaluators
(:meth:`polycheck.Predictions.trajectory`, :meth:`polycheck.EgoPlans.box_pose`), geometry from numpy
separating axes and shapely (:mod:`polycheck.testing.reference`), contacts by dense sampling and bisection.

:data:`FAMILIES` are adversarial scene generators aimed at the cases that broke the certificate: (s, c)
means passing close to the origin inside a slab (a pedestrian turning round, a vehicle whose predicted
heading swings), flips on slab edges, thin polygons, compounds, waypoint actors that turn by nearly pi
between two waypoints, polynomial ego plans that do the same, and very fast or very slow egos. Each case
also draws the check's options (``margin``, ``confidence``, ``pairs``, ``detail``, ``tol``,
``plan_time_offset``, ``threads``). :func:`run_case` checks one case (numba with 1 and 2 threads, and
optionally python-fcl) and counts outcomes; :func:`audit_family` runs many.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from polycheck._typing import NDArrayFloat
from polycheck.checking import HEADING_FLOOR, CheckResult, check
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import Box, Circle, Compound, Polygon, Shape, bounding_radius
from polycheck.testing import reference as R

NDArrayComplex = np.ndarray[Any, np.dtype[np.complex128]]

#: Family name -> what its cases stress.
FAMILIES: Final[dict[str, str]] = {
    "circle reversal": "pedestrian discs whose (s, c) reverses through (or near) the origin inside a slab",
    "box swing": "boxes whose (s, c) passes within 1.5 heading floors..0.2 of the origin",
    "thin polygon swing": "thin convex polygons (aspect 5..30) with near-degenerate headings",
    "compound swing": "box + nose + disc compounds with near-degenerate headings",
    "waypoint flips": "waypoint actors turning by 2.5..3.1 rad between two waypoints",
    "slab-edge flips": "near-degenerate headings whose closest approach is exactly on a 0.5 s slab edge",
    "fast ego": "egos at 30..60 m/s against turning actors",
    "slow ego": "egos at 0..1 m/s (and at rest) against turning actors",
    "ego swing": "polynomial ego plans whose own (s, c) passes near the origin",
}
#: Slab length of the kernels' broad phase (s); the slab-edge family puts its flips on these edges.
SLAB_SECONDS: Final = 0.5
#: Contacts whose deepest overlap stays above -this (m) only touch: counted, not asserted.
TOUCH_M: Final = 1e-9
#: Bisection slack (s) of the oracle's first-contact times.
TIME_SLACK: Final = 2e-7


@dataclass(frozen=True)
class Case:
    """One adversarial scene and the options it is checked with."""

    family: str
    seed: int
    pred: Predictions
    plans: EgoPlans
    margin: float = 0.0
    confidence: float | None = None
    pairs: bool = True
    detail: bool = True
    tol: float = 1e-3
    offset: float = 0.0
    threads: int = 1
    clearance: bool = False
    fcl: bool = False

    def options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`polycheck.check` for this case (clearance per ``clearance``)."""
        return {
            "margin": self.margin,
            "confidence": self.confidence,
            "pairs": self.pairs,
            "detail": self.detail,
            "tol": self.tol,
            "plan_time_offset": self.offset,
            "clearance": self.clearance,
        }

    def label(self) -> str:
        """``family#seed`` plus the options that are not the defaults."""
        bits = [f"{self.family}#{self.seed}"]
        for name, default in (("margin", 0.0), ("confidence", None), ("pairs", True), ("detail", True)):
            if getattr(self, name) != default:
                bits.append(f"{name}={getattr(self, name)}")
        if self.tol != 1e-3:
            bits.append(f"tol={self.tol}")
        if self.offset:
            bits.append(f"offset={self.offset}")
        if self.threads != 1:
            bits.append(f"threads={self.threads}")
        return " ".join(bits)


# -- scene construction ------------------------------------------------------------------------------------
def _compose(coef: NDArrayFloat | NDArrayComplex, shift: float) -> Any:
    """Power coefficients in tau of ``sum_n coef[n] (tau - shift)^n`` (complex or real)."""
    out = np.zeros(coef.shape[0], dtype=coef.dtype)
    for n, c in enumerate(coef):
        for k in range(n + 1):
            out[k] += c * math.comb(n, k) * (-shift) ** (n - k)
    return out


def _swing(rng: np.random.Generator, tau_f: float, eps: float, degree: int) -> NDArrayFloat:
    """``(2, degree + 1)`` [s, c] coefficients over tau of
    ``z = e^{i theta0} (i eps + (1 + i beta) w + g w^2)``, ``w = tau - tau_f``: ``|z|`` comes within about
    ``eps`` of the origin at ``tau_f`` and the heading turns by nearly pi around it, at up to about
    ``1 / (eps T)`` rad/s."""
    theta0 = rng.uniform(-np.pi, np.pi)
    beta = rng.uniform(-1.0, 1.0)
    g = complex(rng.normal(scale=0.4), rng.normal(scale=0.4)) if degree >= 2 else 0j
    w = np.zeros(max(degree, 1) + 1, dtype=np.complex128)
    w[0] = 1j * eps
    w[1] = 1 + 1j * beta
    if degree >= 2:
        w[2] = g
    z = complex(math.cos(theta0), math.sin(theta0)) * _compose(w, tau_f)
    return np.stack([z.imag, z.real])


def _min_norm(sc: NDArrayFloat) -> float:
    """Sampled ``min |(s, c)|`` over tau in [0, 1] of ``(2, d + 1)`` coefficients."""
    tau = np.linspace(0.0, 1.0, 4001)
    s = np.polynomial.polynomial.polyval(tau, sc[0])
    c = np.polynomial.polynomial.polyval(tau, sc[1])
    return float(np.hypot(s, c).min())


def _closest(rng: np.random.Generator, allow_zero: bool) -> float:
    """How close to the origin (s, c) comes: log-uniform from 1.5 heading floors to 0.2 (or 0 for discs)."""
    if allow_zero and rng.random() < 0.25:
        return 0.0
    return float(math.exp(rng.uniform(math.log(1.5 * HEADING_FLOOR), math.log(0.2))))


def _thin_polygon(rng: np.random.Generator) -> Polygon:
    length = rng.uniform(1.5, 6.0)
    width = length / rng.uniform(5.0, 30.0)
    n = int(rng.integers(4, 13))
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
    angles = angles[np.diff(angles, append=angles[0] + 2 * np.pi) > 1e-3]
    if angles.shape[0] < 3:
        angles = np.array([0.0, 2.1, 4.2])
    pts = np.stack([0.5 * length * np.cos(angles), 0.5 * width * np.sin(angles)], axis=-1)
    return Polygon(pts)


def _compound(rng: np.random.Generator) -> Compound:
    length, width = rng.uniform(2.0, 5.0), rng.uniform(0.8, 2.0)
    nose = Polygon(np.array([[0.5 * length, -0.5 * width], [0.8 * length, 0.0], [0.5 * length, 0.5 * width]]))
    return Compound([Box(length, width), nose, Circle(0.3 * width)])


def _shape(rng: np.random.Generator, family: str) -> Shape:
    if family == "circle reversal":
        return Circle(rng.uniform(0.2, 0.6))
    if family == "thin polygon swing":
        return _thin_polygon(rng)
    if family == "compound swing":
        return _compound(rng)
    if family == "box swing" or family == "ego swing":
        return Box(rng.uniform(3.5, 5.0), rng.uniform(1.6, 2.0))
    kind = rng.choice(["circle", "box", "polygon", "compound"])
    if kind == "circle":
        return Circle(rng.uniform(0.2, 0.6))
    if kind == "polygon":
        return _thin_polygon(rng)
    if kind == "compound":
        return _compound(rng)
    return Box(rng.uniform(3.5, 5.0), rng.uniform(1.6, 2.0))


def _ego_speed(rng: np.random.Generator, family: str) -> float:
    if family == "fast ego":
        return float(rng.uniform(30.0, 60.0))
    if family == "slow ego":
        return 0.0 if rng.random() < 0.2 else float(rng.uniform(0.0, 1.0))
    return float(rng.uniform(3.0, 15.0))


def _plans(rng: np.random.Generator, family: str, T: float, n_plans: int) -> EgoPlans:
    """Ego plans from the origin region, roughly along +x: waypoints at 10 Hz (or polynomials)."""
    batches = []
    swing = family == "ego swing"
    for p in range(n_plans):
        v = _ego_speed(rng, family)
        psi = rng.normal(scale=0.3)
        kappa = rng.uniform(-0.03, 0.03)
        extent = [rng.uniform(3.8, 5.2), rng.uniform(1.6, 2.1)]
        offset = rng.uniform(0.0, 1.5)
        if (swing and p == 0) or rng.random() < 0.25:
            mean = np.zeros((1, 4, 3))
            mean[0, 0] = [0.0, v * T * math.cos(psi), 0.5 * rng.normal() * T * T]
            mean[0, 1] = [rng.normal(scale=1.0), v * T * math.sin(psi), 0.5 * rng.normal() * T * T]
            if swing and p == 0:
                sc = _swing(rng, rng.uniform(0.1, 0.9), _closest(rng, False), 2)
                while _min_norm(sc) < 1.2 * HEADING_FLOOR:
                    sc = _swing(rng, rng.uniform(0.1, 0.9), _closest(rng, False), 2)
            else:
                omega = kappa * v * T
                sc = np.array(
                    [
                        [math.sin(psi), math.cos(psi) * omega, 0.0],
                        [math.cos(psi), -math.sin(psi) * omega, 0.0],
                    ]
                )
            mean[0, 2:4] = sc
            batches.append(EgoPlans.from_polynomials(mean, T, [extent], offset))
            continue
        times = np.arange(0.0, T + 1e-9, 0.1)
        heading = psi + kappa * v * times
        dt = np.diff(times, prepend=0.0)
        x = np.cumsum(dt * v * np.cos(heading))
        y = np.cumsum(dt * v * np.sin(heading)) + rng.normal(scale=1.0)
        poses = np.stack([x, y, heading], axis=-1)[None]
        batches.append(EgoPlans.from_waypoints(times, poses, [extent], offset))
    return EgoPlans.concat(*batches)


def _actor_modes(
    rng: np.random.Generator, family: str, T: float, plans: EgoPlans, n_modes: int, target: bool
) -> tuple[Shape, list[tuple[str, Any]]]:
    """One actor: its shape and its modes as ``("poly", (4, d + 1) coef)`` or ``("wp", (times, poses))``."""
    shape = _shape(rng, family)
    reach = bounding_radius(shape)
    modes: list[tuple[str, Any]] = []
    # waypoint actors: one set of instants for every mode (fine ones too, so flips fall inside slabs)
    wp_times = np.unique(
        np.concatenate([np.linspace(0.0, T, int(rng.integers(3, 15))), rng.uniform(0.0, T, 3)])
    )
    for _ in range(n_modes):
        p = int(rng.integers(0, plans.n_plans)) if not target else 0
        t_c = float(rng.uniform(0.3, T - 0.3))
        ego = plans.box_pose(p, np.array([t_c]))[0]
        normal = np.array([-math.sin(ego[2]), math.cos(ego[2])])
        tangent = np.array([math.cos(ego[2]), math.sin(ego[2])])
        depth = rng.uniform(-0.4, 0.8) if target else rng.uniform(-3.0, 3.0)
        side = 1.0 if rng.random() < 0.5 else -1.0
        lateral = side * (0.5 * float(plans.extent[p][1]) + reach * rng.uniform(0.3, 1.0) - depth)
        centre = ego[:2] + lateral * normal + rng.uniform(-0.6, 0.6) * float(plans.extent[p][0]) * tangent
        slow = isinstance(shape, Circle) or family == "slow ego"
        speed = rng.uniform(0.0, 2.5) if slow else rng.uniform(0.0, 12.0)
        direction = rng.uniform(-np.pi, np.pi)
        velocity = speed * np.array([math.cos(direction), math.sin(direction)])
        accel = rng.normal(scale=0.8, size=2)
        if family == "slab-edge flips":
            t_f = SLAB_SECONDS * max(1, min(round(t_c / SLAB_SECONDS), int(T / SLAB_SECONDS) - 1))
        elif rng.random() < 0.15:
            t_f = SLAB_SECONDS * max(1, min(round(t_c / SLAB_SECONDS), int(T / SLAB_SECONDS) - 1))
        else:
            t_f = float(np.clip(t_c + rng.uniform(-0.3, 0.3), 0.05, T - 0.05))
        if family == "waypoint flips":
            times = wp_times
            rel = times - t_c
            pos = centre + rel[:, None] * velocity + 0.5 * rel[:, None] ** 2 * accel
            yaw = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.normal(scale=0.2, size=times.shape[0]))
            i = int(np.clip(np.searchsorted(times, t_f), 1, times.shape[0] - 1))
            turn = rng.uniform(2.5, 3.1) * (1.0 if rng.random() < 0.5 else -1.0)
            yaw[i:] += turn
            modes.append(("wp", (times, np.concatenate([pos, yaw[:, None]], axis=1))))
            continue
        degree = int(rng.integers(1, 4))
        coef = np.zeros((4, max(degree, 2) + 1))
        tau_c = t_c / T
        for c in range(2):
            coef[c, :3] = _compose(np.array([centre[c], velocity[c] * T, 0.5 * accel[c] * T * T]), tau_c)
        allow_zero = isinstance(shape, Circle)
        sc = _swing(rng, t_f / T, _closest(rng, allow_zero), degree)
        if not allow_zero:
            for _ in range(8):  # the check refuses headings below its floor: stay above it
                if _min_norm(sc) >= 1.2 * HEADING_FLOOR:
                    break
                sc = _swing(rng, t_f / T, _closest(rng, False), degree)
            else:
                sc = _swing(rng, t_f / T, 0.2, degree)
        coef[2:4, : sc.shape[1]] = sc
        modes.append(("poly", coef))
    return shape, modes


def make_case(family: str, seed: int) -> Case:
    """The scene and options of case ``seed`` of ``family`` (deterministic)."""
    if family not in FAMILIES:
        raise ValueError(f"family = {family!r}: expected one of {sorted(FAMILIES)}")
    rng = np.random.default_rng([seed, sorted(FAMILIES).index(family)])
    T = float(rng.choice([3.0, 4.0, 5.0, 6.0, 8.0]))
    plans = _plans(rng, family, T, int(rng.integers(2, 4)))
    n_actors = int(rng.integers(1, 4))
    n_modes = int(rng.integers(1, 3))
    shapes: list[Shape] = []
    actors: list[list[tuple[str, Any]]] = []
    for a in range(n_actors):
        shape, modes = _actor_modes(rng, family, T, plans, n_modes, target=a == 0)
        shapes.append(shape)
        actors.append(modes)
    confidence = 0.9 if rng.random() < 0.25 else None
    scales = confidence is not None
    pred = _predictions(rng, actors, shapes, T, n_modes, scales)
    margin = 0.15 if rng.random() < 0.25 else 0.0
    pairs = rng.random() >= 0.2
    detail = rng.random() >= 0.3
    tol = 1e-2 if rng.random() < 0.15 else 1e-3
    offset = float(rng.choice([0.0, 0.0, 0.0, -0.3, 0.4]))
    if float(plans.start_time.max()) + offset > T:
        offset = 0.0
    threads = 2 if rng.random() < 0.3 else 1
    clearance = rng.random() < 0.25
    return Case(
        family, seed, pred, plans, margin, confidence, pairs, detail, tol, offset, threads, clearance, False
    )


def _predictions(
    rng: np.random.Generator,
    actors: list[list[tuple[str, Any]]],
    shapes: list[Shape],
    T: float,
    n_modes: int,
    scales: bool,
) -> Predictions:
    """Predictions of polynomial actors, waypoint actors, or both (a concatenation), with probabilities."""
    sets = []
    poly = [a for a, modes in enumerate(actors) if modes[0][0] == "poly"]
    wp = [a for a, modes in enumerate(actors) if modes[0][0] == "wp"]
    frame = rng.uniform(-np.pi, np.pi, len(actors))
    prob = rng.dirichlet(np.ones(n_modes), size=len(actors)) * rng.uniform(0.7, 1.0)
    if poly:
        size = max(actors[a][m][1].shape[1] for a in poly for m in range(n_modes))
        mean = np.zeros((len(poly), n_modes, 4, size))
        for i, a in enumerate(poly):
            for m in range(n_modes):
                coef = actors[a][m][1]
                mean[i, m, :, : coef.shape[1]] = coef
        log_scale = None
        if scales:
            log_scale = np.zeros((len(poly), n_modes, 2, 2))
            log_scale[..., 0] = np.log(rng.uniform(0.05, 0.4, size=(len(poly), n_modes, 2)))
            log_scale[..., 1] = rng.uniform(0.0, 1.0, size=(len(poly), n_modes, 2))
        sets.append(
            Predictions(
                mean,
                prob[poly],
                np.ones((len(poly), 2)),
                T,
                log_scale=log_scale,
                scale_frame=frame[poly],
                ids=[f"a{a}" for a in poly],
                shapes=[shapes[a] for a in poly],
            )
        )
    for a in wp:  # waypoint actors one by one: their modes have their own instants
        times = actors[a][0][1][0]
        poses = np.stack([actors[a][m][1][1] for m in range(n_modes)])
        k = poses.shape[0]
        sc = rng.uniform(0.05, 0.6, size=(1, k, times.shape[0], 2)) if scales else None
        p = prob[a : a + 1, :k] / max(1.0, float(prob[a, :k].sum()))
        sets.append(
            Predictions.from_waypoints(
                times,
                poses[None],
                p,
                np.ones((1, 2)),
                scales=sc,
                scale_frame=frame[a : a + 1],
                ids=[f"a{a}"],
                shapes=[shapes[a]],
            )
        )
    return sets[0] if len(sets) == 1 else Predictions.concat(*sets)


# -- the audit ---------------------------------------------------------------------------------------------
@dataclass
class Outcome:
    """Counts of one or many audited cases, and a line per contract violation (empty: none)."""

    counts: Counter[str] = field(default_factory=Counter)
    problems: list[str] = field(default_factory=list)

    def add(self, other: Outcome) -> None:
        """Merge ``other`` into this outcome."""
        self.counts.update(other.counts)
        self.problems.extend(other.problems)

    @property
    def violations(self) -> int:
        """Missed, late, early, wrong actor/mode, thread mismatches and clearance errors, summed."""
        keys = [k for k in self.counts if k.split(": ")[-1] in VIOLATIONS]
        return sum(self.counts[k] for k in keys)


#: The outcomes that break the contract.
VIOLATIONS: Final = ("missed", "late", "early", "wrong actor/mode", "threads differ", "clearance off")


class _Oracle:
    """Ground truth of one case, pair by pair, cached."""

    def __init__(self, case: Case, rate_hz: float) -> None:
        self.case = case
        self.rate = rate_hz
        self.cache: dict[tuple[int, int, int], tuple[float, bool]] = {}
        self.kw: dict[str, Any] = {
            "margin": case.margin,
            "plan_time_offset": case.offset,
            "confidence": case.confidence,
        }

    def first(self, p: int, a: int, m: int) -> tuple[float, bool]:
        """``(t*, touch only)``: the sampled first contact (NaN if none) and whether it merely touches."""
        key = (p, a, m)
        if key not in self.cache:
            c = self.case
            ts = R.true_first_contact(c.pred, c.plans, p, a, m, rate_hz=self.rate, **self.kw)
            touch = False
            if not math.isnan(ts):  # deeper than TOUCH_M within 2 ms of t*? (samples, then a zoom)
                end = min(ts + 2e-3, R.pair_interval(c.pred, c.plans, p, a, m, c.offset)[1])  # type: ignore[index]
                grid = np.linspace(ts, end, 41) if end > ts else np.array([ts])
                sep = R.separation(c.pred, c.plans, p, grid, a, m, **self.kw)
                touch = float(sep.min()) > -TOUCH_M
                if touch:
                    deepest, _ = R.true_min_distance(
                        c.pred, c.plans, p, a, m, t_from=ts, t_to=end, rate_hz=self.rate, **self.kw
                    )
                    touch = deepest > -TOUCH_M
            self.cache[key] = (ts, touch)
        return self.cache[key]

    def local_contact(self, p: int, a: int, m: int, t0: float, t1: float) -> float:
        """First contact in ``[t0, t1]`` at 200 samples per ``tol`` (NaN if none)."""
        c = self.case
        return R.true_first_contact(
            c.pred, c.plans, p, a, m, t_from=t0, t_to=t1, rate_hz=200.0 / c.tol, **self.kw
        )

    def graze(self, p: int, a: int, m: int, t0: float, t1: float, fcl: bool = False) -> tuple[float, float]:
        """``(true minimum distance over [t0, t1], the graze bound there)``: ``V tol 2^-20`` for the numba
        kernels, python-fcl's GJK margin for ``fcl``."""
        c = self.case
        dmin, _ = R.true_min_distance(c.pred, c.plans, p, a, m, t_from=t0, t_to=t1, **self.kw)
        lo, hi = t0 - c.tol, t1 + c.tol
        speed = R.relative_speed(c.pred, c.plans, p, a, m, t_from=lo, t_to=hi, plan_time_offset=c.offset)
        if c.confidence is not None:  # the confidence region grows too
            grid = np.linspace(max(lo, 0.0), min(hi, c.pred.horizon), 64)
            rect = R.confidence_rect(c.pred, a, m, grid, c.confidence)
            if rect is not None and grid.shape[0] > 1:
                growth = np.hypot(np.diff(rect[:, 0]), np.diff(rect[:, 1])) / np.diff(grid)
                speed += float(growth.max())
        bound = speed * c.tol * 2.0**-20 + 1e-9 * (1.0 + _coordinate_scale(c))
        if fcl:
            from polycheck.checking.fcl import GJK_MARGIN

            bound = max(bound, GJK_MARGIN)
        return dmin, bound


def _coordinate_scale(case: Case) -> float:
    return float(np.abs(case.pred.mean[..., :2, 0]).max(initial=0.0))


def _participants(case: Case) -> list[tuple[int, int]]:
    part = np.asarray(case.pred.participating())
    return [(int(a), int(m)) for a, m in np.argwhere(part)]


def _judge(
    oracle: _Oracle,
    p: int,
    slots: list[tuple[int, int]],
    ft: float,
    label: str,
    out: Outcome,
    prefix: str,
) -> None:
    """Classify one reported first contact ``ft`` (NaN: none) against the truth over ``slots``."""
    case = oracle.case
    truths = [(oracle.first(p, a, m), (a, m)) for a, m in slots]
    real = [t for (t, touch), _ in truths if not math.isnan(t) and not touch]
    touching = [t for (t, touch), _ in truths if not math.isnan(t) and touch]
    ts = min(real) if real else math.nan
    out.counts[prefix + "checked"] += 1
    if touching and not real:
        out.counts[prefix + "touch only"] += 1
        return
    if real:
        out.counts[prefix + "contacts"] += 1
        if math.isnan(ft):
            out.counts[prefix + "missed"] += 1
            out.problems.append(f"{label}: missed the contact at t* = {ts!r}")
            return
        if ft > ts + TIME_SLACK:
            out.counts[prefix + "late"] += 1
            out.problems.append(f"{label}: first_time {ft!r} after the true first contact {ts!r}")
            return
        if ft >= ts - case.tol - TIME_SLACK:
            return
    elif math.isnan(ft):
        return
    # reported earlier than t* - tol, or with no sampled contact at all: a contact the sampling missed
    # right after ft, or a graze, or an early report
    for a, m in slots:
        local = oracle.local_contact(p, a, m, ft - case.tol, ft + case.tol)
        if not math.isnan(local) and local < ft - TIME_SLACK:
            out.counts[prefix + "late"] += 1
            out.problems.append(f"{label}: a contact at {local!r} before the reported {ft!r}")
            return
        if not math.isnan(local) and local <= ft + case.tol + TIME_SLACK:
            out.counts[prefix + "found by local search"] += 1
            return
    best = math.inf
    for a, m in slots:
        dmin, bound = oracle.graze(p, a, m, ft, ft + case.tol, fcl=bool(prefix))
        if dmin <= bound:
            out.counts[prefix + "grazes"] += 1
            return
        best = min(best, dmin)
    out.counts[prefix + "early"] += 1
    out.problems.append(
        f"{label}: reported at {ft!r} but the shapes stay {best!r} m apart over [ft, ft + tol]; "
        f"true first contact {ts!r}"
    )


def audit_result(case: Case, res: CheckResult, oracle: _Oracle, prefix: str = "") -> Outcome:
    """Judge a :class:`CheckResult` of ``case`` at every level it reports (mode, actor, plan)."""
    out = Outcome()
    slots = _participants(case)
    for p in range(case.plans.n_plans):
        if (
            R.plan_interval(case.pred, case.plans, p, case.offset)[0]
            > R.plan_interval(case.pred, case.plans, p, case.offset)[1]
        ):
            continue
        live = [(a, m) for a, m in slots if R.pair_interval(case.pred, case.plans, p, a, m, case.offset)]
        base = f"{case.label()} plan {p}"
        if case.pairs and case.detail and res.pair_mode_first_time is not None:
            for a, m in live:
                ft = float(res.pair_mode_first_time[p, a, m])
                _judge(oracle, p, [(a, m)], ft, f"{base} actor {a} mode {m}", out, prefix)
        elif case.pairs:
            for a in sorted({a for a, _ in live}):
                ft = float(res.pair_first_time[p, a])
                _judge(oracle, p, [(b, m) for b, m in live if b == a], ft, f"{base} actor {a}", out, prefix)
        ft = float(res.first_time[p])
        _judge(oracle, p, live, ft, f"{base} (plan)", out, prefix)
        if math.isnan(ft):
            continue
        a, m = int(res.actor[p]), int(res.mode[p])
        if (a, m) not in live:
            out.counts[prefix + "wrong actor/mode"] += 1
            out.problems.append(f"{base}: reported actor {a} mode {m}, which does not take part")
            continue
        t_am, _ = oracle.first(p, a, m)
        if math.isnan(t_am) or t_am > ft + case.tol + TIME_SLACK:
            local = oracle.local_contact(p, a, m, ft, ft + case.tol)
            dmin, bound = oracle.graze(p, a, m, ft, ft + case.tol, fcl=bool(prefix))
            if math.isnan(local) and dmin > bound:
                out.counts[prefix + "wrong actor/mode"] += 1
                out.problems.append(
                    f"{base}: first_time {ft!r} attributed to actor {a} mode {m}, "
                    f"whose first contact is {t_am!r}"
                )
    return out


def _clearance_audit(case: Case, res: CheckResult, rate_hz: float) -> Outcome:
    """Continuous clearance within 1 cm of the oracle's minimum distance, plan by plan (below the cap)."""
    out = Outcome()
    slots = _participants(case)
    for p in range(case.plans.n_plans):
        if res.collides[p] or math.isnan(float(res.clearance[p])):
            continue
        truth = math.inf
        for a, m in slots:
            interval = R.pair_interval(case.pred, case.plans, p, a, m, case.offset)
            if interval is None:
                continue
            dmin, _ = R.true_min_distance(
                case.pred,
                case.plans,
                p,
                a,
                m,
                t_from=interval[0],
                t_to=interval[1],
                margin=case.margin,
                plan_time_offset=case.offset,
                confidence=case.confidence,
                rate_hz=rate_hz,
            )
            truth = min(truth, dmin)
        if truth >= 10.0 - 0.02 or truth <= TOUCH_M:
            continue
        out.counts["clearance checked"] += 1
        got = float(res.clearance[p])
        if not abs(got - truth) <= 0.01 + 1e-6:
            out.counts["clearance off"] += 1
            out.problems.append(
                f"{case.label()} plan {p}: clearance {got!r}, true minimum distance {truth!r}"
            )
    return out


def _same(a: CheckResult, b: CheckResult) -> bool:
    names = ("collides", "first_time", "actor", "mode", "pair_first_time", "clearance")
    for name in names:
        if not np.array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), equal_nan=True):
            return False
    if a.pair_mode_first_time is not None and b.pair_mode_first_time is not None:
        return bool(np.array_equal(a.pair_mode_first_time, b.pair_mode_first_time, equal_nan=True))
    return True


def run_case(case: Case, *, rate_hz: float = 1000.0, fcl: bool = False) -> Outcome:
    """Check ``case`` (numba; with ``threads=2`` also against 1 thread, bit for bit; python-fcl if ``fcl``)
    and audit the results against the oracle."""
    from polycheck.checking import numba_run

    out = Outcome()
    out.counts["cases"] += 1
    res = check(case.pred, case.plans, threads=1, **case.options())
    if case.threads > 1:
        saved = numba_run.PARALLEL_MIN_PAIRS
        numba_run.PARALLEL_MIN_PAIRS = 0
        try:
            res2 = check(case.pred, case.plans, threads=case.threads, **case.options())
        finally:
            numba_run.PARALLEL_MIN_PAIRS = saved
        if not _same(res, res2):
            out.counts["threads differ"] += 1
            out.problems.append(f"{case.label()}: threads=1 and threads={case.threads} differ")
    oracle = _Oracle(case, rate_hz)
    out.add(audit_result(case, res, oracle))
    if case.clearance:
        out.add(_clearance_audit(case, res, rate_hz))
    if fcl:
        res_f = check(case.pred, case.plans, backend="fcl", **{**case.options(), "clearance": False})
        out.add(audit_result(case, res_f, oracle, prefix="fcl: "))
    return out


def audit_family(
    family: str, seeds: range | list[int], *, rate_hz: float = 1000.0, fcl_every: int = 0
) -> Outcome:
    """Run and audit cases ``seeds`` of ``family`` (python-fcl on every ``fcl_every``-th case; 0: never)."""
    out = Outcome()
    for i, seed in enumerate(seeds):
        case = make_case(family, seed)
        out.add(run_case(case, rate_hz=rate_hz, fcl=bool(fcl_every) and i % fcl_every == 0))
    return out


def _audit_chunk(task: tuple[str, list[int], float, int]) -> tuple[str, Outcome, float]:
    """Worker: audit seeds of one family; ``(family, outcome, seconds)``."""
    import time

    family, seeds, rate_hz, fcl_every = task
    started = time.perf_counter()
    out = Outcome()
    for seed in seeds:
        case = make_case(family, seed)
        out.add(run_case(case, rate_hz=rate_hz, fcl=bool(fcl_every) and seed % fcl_every == 0))
    return family, out, time.perf_counter() - started


def audit_families(
    families: list[str],
    seeds: range,
    *,
    workers: int = 1,
    rate_hz: float = 1000.0,
    fcl_every: int = 0,
    chunk: int = 50,
    progress: Any = None,
) -> dict[str, Outcome]:
    """:func:`audit_family` for several families, in ``workers`` spawned processes (numba's OpenMP layer is
    not fork-safe); ``progress(family, n_done)`` is called after each chunk of seeds."""
    tasks = [
        (f, list(seeds[i : i + chunk]), rate_hz, fcl_every)
        for f in families
        for i in range(0, len(seeds), chunk)
    ]
    results: dict[str, Outcome] = {f: Outcome() for f in families}
    if workers <= 1:
        done = map(_audit_chunk, tasks)
        for family, out, _ in done:
            results[family].add(out)
            if progress is not None:
                progress(family, out.counts["cases"])
        return results
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        for family, out, _ in pool.map(_audit_chunk, tasks):
            results[family].add(out)
            if progress is not None:
                progress(family, out.counts["cases"])
    return results
