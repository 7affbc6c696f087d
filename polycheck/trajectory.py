"""``PolyTrajectory``: the paper's continuous-time trajectory representation, batched.

An actor's future (per mode) is four polynomials of normalised time ``tau = t / T`` for the components
``[c_x, c_y, s, c]``: the centroid position in metres and an *unnormalised* sine/cosine pair whose angle is
the heading, ``theta = atan2(s, c)`` (radians CCW from +x). Optionally the Laplace scales of the
components are ``b(t) = exp(poly(tau))``. ``t = 0`` is the prediction's reference time (the last observed
instant) and ``T`` the horizon in seconds. Every derivative is analytic: ``d^k/dt^k`` of a polynomial in
``tau`` carries a factor ``1 / T^k``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from polycheck import basis
from polycheck._typing import ArrayLike, NDArrayFloat
from polycheck._validation import (
    as_float_array,
    as_positive_float,
    first_true_index,
    format_index,
    readonly,
)

#: Below this norm of ``(s, c)`` the heading is undefined (``pose`` and ``corners`` raise).
HEADING_NORM_MIN = 1e-9
#: Below this speed (m/s) the direction of motion is taken from the heading instead (see the kinematics).
SPEED_MIN = 1e-9
#: Times within this many seconds outside ``[0, T]`` are clipped instead of rejected (rounding slack).
TIME_SLACK = 1e-9

#: Body-frame corner signs, counter-clockwise from front-left: (+L/2, +W/2), (-L/2, +W/2), ...
CORNER_SIGNS: NDArrayFloat = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


class PolyTrajectory:
    """A batch of polynomial trajectories with optional Laplace scales.

    Args:
        mean: ``(..., 4, d + 1)`` power-basis coefficients over ``tau = t / horizon`` (lowest order first)
            for ``[c_x, c_y, s, c]``; metres for ``c_x, c_y``, unitless for ``s, c``. Degree 0..8.
        horizon: T in seconds (> 0).
        log_scale: optional ``(..., C, k + 1)`` coefficients of ``log b(tau)`` (b in metres for
            ``c_x, c_y``, unitless for ``s, c``); ``C = 4`` or ``C = 2`` (position only, e.g. pedestrians).
            Degree 0..8. The leading dimensions must equal ``mean``'s.
        scale_frame: ``(...)`` radians (or a scalar): the axes along which the ``c_x, c_y`` scales are
            independent (0 = world axes; "cross-track" is the y axis of this frame). Default 0.

    The leading dimensions (``batch_shape``) are free, e.g. actors × modes. Arrays are copied, validated
    and exposed read-only.

    Raises:
        ValueError: wrong shapes, a degree outside 0..8, NaN/inf coefficients, ``horizon <= 0``; the
            message names the argument and the first offending index.
    """

    __slots__ = ("_horizon", "_log_scale", "_mean", "_scale_frame")

    def __init__(
        self,
        mean: ArrayLike,
        horizon: float,
        log_scale: ArrayLike | None = None,
        scale_frame: ArrayLike | None = None,
    ) -> None:
        mean_arr = as_float_array("mean", mean, min_ndim=2, trailing=(4, None), copy=True)
        degree = mean_arr.shape[-1] - 1
        if not 0 <= degree <= basis.MAX_DEGREE:
            raise ValueError(
                f"mean: expected shape (..., 4, d + 1) with degree d in 0..{basis.MAX_DEGREE}, "
                f"got shape {mean_arr.shape}"
            )
        batch_shape = mean_arr.shape[:-2]
        self._mean = mean_arr
        self._horizon = as_positive_float("horizon", horizon)
        self._log_scale: NDArrayFloat | None = None
        if log_scale is not None:
            ls = as_float_array("log_scale", log_scale, min_ndim=2, copy=True)
            if ls.shape[:-2] != batch_shape or ls.shape[-2] not in (2, 4):
                raise ValueError(
                    f"log_scale: expected shape {(*batch_shape, 'C', 'k + 1')} with C in (2, 4), "
                    f"got {ls.shape}"
                )
            if not 1 <= ls.shape[-1] <= basis.MAX_DEGREE + 1:
                raise ValueError(
                    f"log_scale: degree k must be in 0..{basis.MAX_DEGREE}, got shape {ls.shape}"
                )
            self._log_scale = ls
        frame = as_float_array("scale_frame", 0.0 if scale_frame is None else scale_frame)
        try:
            frame = np.array(np.broadcast_to(frame, batch_shape), dtype=np.float64, copy=True)
        except ValueError as exc:
            raise ValueError(
                f"scale_frame: expected shape {batch_shape} (or broadcastable), got {frame.shape}"
            ) from exc
        self._scale_frame = frame

    # -- attributes -------------------------------------------------------------------------------------
    @property
    def mean(self) -> NDArrayFloat:
        """``(..., 4, d + 1)`` mean coefficients (read-only)."""
        return readonly(self._mean)

    @property
    def log_scale(self) -> NDArrayFloat | None:
        """``(..., C, k + 1)`` log-scale coefficients (read-only), or None."""
        return None if self._log_scale is None else readonly(self._log_scale)

    @property
    def scale_frame(self) -> NDArrayFloat:
        """``(...)`` radians: the axes of the independent ``c_x, c_y`` scales (read-only)."""
        return readonly(self._scale_frame)

    @property
    def horizon(self) -> float:
        """T in seconds."""
        return self._horizon

    @property
    def degree(self) -> int:
        """Degree d of the mean polynomials."""
        return int(self._mean.shape[-1] - 1)

    @property
    def scale_degree(self) -> int | None:
        """Degree k of the log-scale polynomials, or None without scales."""
        return None if self._log_scale is None else int(self._log_scale.shape[-1] - 1)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The leading dimensions ``(...)``."""
        return tuple(self._mean.shape[:-2])

    def __len__(self) -> int:
        if not self.batch_shape:
            raise TypeError("len() of an unbatched PolyTrajectory")
        return self.batch_shape[0]

    def __repr__(self) -> str:
        scales = (
            "" if self._log_scale is None else f", scales C={self._log_scale.shape[-2]} k={self.scale_degree}"
        )
        return (
            f"PolyTrajectory(batch_shape={self.batch_shape}, degree={self.degree}, "
            f"horizon={self._horizon}{scales})"
        )

    def __getitem__(self, index: Any) -> PolyTrajectory:
        """Index the batch dimensions only (numpy semantics); the coefficient axes are never touched."""
        positions = np.arange(int(np.prod(self.batch_shape, dtype=np.int64))).reshape(self.batch_shape)
        picked = positions[index]
        flat_mean = self._mean.reshape(-1, 4, self._mean.shape[-1])
        log_scale = None
        if self._log_scale is not None:
            flat_ls = self._log_scale.reshape(-1, *self._log_scale.shape[-2:])
            log_scale = flat_ls[picked]
        return PolyTrajectory(
            flat_mean[picked], self._horizon, log_scale, self._scale_frame.reshape(-1)[picked]
        )

    def padded(self, degree: int) -> PolyTrajectory:
        """The same trajectories, the mean raised to ``degree`` by zero high-order coefficients (exact)."""
        if not self.degree <= degree <= basis.MAX_DEGREE:
            raise ValueError(f"degree = {degree}: expected {self.degree}..{basis.MAX_DEGREE}")
        pad = [(0, 0)] * (self._mean.ndim - 1) + [(0, degree - self.degree)]
        return PolyTrajectory(np.pad(self._mean, pad), self._horizon, self._log_scale, self._scale_frame)

    # -- time handling ----------------------------------------------------------------------------------
    def _tau(self, t: ArrayLike, name: str = "t") -> NDArrayFloat:
        """Validate times in seconds (scalar or ``(n,)``) and return ``(n,)`` normalised times."""
        times = np.atleast_1d(as_float_array(name, t))
        if times.ndim != 1:
            raise ValueError(f"{name}: expected a scalar or shape (n,), got {times.shape}")
        bad = (times < -TIME_SLACK) | (times > self._horizon + TIME_SLACK)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{name}[{i}] = {float(times[i])!r} s: expected 0 <= t <= horizon = {self._horizon} s"
            )
        return np.clip(times, 0.0, self._horizon) / self._horizon

    # -- evaluation -------------------------------------------------------------------------------------
    def values(self, t: ArrayLike, derivative: int = 0) -> NDArrayFloat:
        """Raw components ``[c_x, c_y, s, c]`` (or their ``derivative``-th time derivative).

        Args:
            t: ``(n,)`` seconds in ``[0, T]`` (or a scalar).
            derivative: order k >= 0; units per second^k.

        Returns:
            ``(..., n, 4)``.
        """
        tau = self._tau(t)
        coeffs = basis.derivative(self._mean, derivative, self._horizon) if derivative else self._mean
        return np.asarray(
            np.einsum("...cj,nj->...nc", coeffs, basis.vandermonde(tau, self.degree)), dtype=np.float64
        )

    @staticmethod
    def _heading_norm(vals: NDArrayFloat, t: ArrayLike, caller: str | None) -> NDArrayFloat:
        """``(..., n)`` norm of ``(s, c)`` from ``values`` output; a tiny one raises if ``caller`` is set."""
        norm = np.hypot(vals[..., 2], vals[..., 3])
        if caller is not None:
            tiny = norm < HEADING_NORM_MIN
            if tiny.any():
                index = first_true_index(tiny)
                times = np.atleast_1d(np.asarray(t, dtype=np.float64))
                raise ValueError(
                    f"{caller}: heading undefined at batch index {format_index(index[:-1])}, "
                    f"t[{index[-1]}] = {float(times[index[-1]])!r} s: |(s, c)| = {norm[index]:.3g} "
                    f"< {HEADING_NORM_MIN:g}"
                )
        return norm

    def pose(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n, 3)`` [x, y, theta]: metres, radians in (-pi, pi] CCW from +x.

        Raises:
            ValueError: where ``|(s, c)| < 1e-9`` at a requested time (the heading is undefined).
        """
        vals = self.values(t)
        self._heading_norm(vals, t, "pose")
        theta = np.arctan2(vals[..., 2], vals[..., 3])
        return np.stack([vals[..., 0], vals[..., 1], theta], axis=-1)

    def waypoints(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n, 3)`` [x, y, theta] like :meth:`pose`, with theta unwrapped along the times.

        Use it to hand the trajectory to a waypoint-based consumer (linear interpolation between
        consecutive waypoints then takes the short way round, as the heading itself does).
        """
        out = self.pose(t)
        out[..., 2] = np.unwrap(out[..., 2], axis=-1)
        return out

    def velocity(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n, 2)`` centroid velocity in m/s (analytic)."""
        return self.values(t, 1)[..., :2]

    def acceleration(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n, 2)`` centroid acceleration in m/s^2 (analytic)."""
        return self.values(t, 2)[..., :2]

    def jerk(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n, 2)`` centroid jerk in m/s^3 (analytic)."""
        return self.values(t, 3)[..., :2]

    def speed(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n)`` |velocity| in m/s."""
        v = self.velocity(t)
        return np.hypot(v[..., 0], v[..., 1])

    def heading_rate(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n)`` d theta / dt in rad/s: ``(c s' - s c') / (s^2 + c^2)``; NaN where undefined."""
        vals = self.values(t)
        rates = self.values(t, 1)
        s, c = vals[..., 2], vals[..., 3]
        norm2 = s * s + c * c
        with np.errstate(divide="ignore", invalid="ignore"):
            out = (c * rates[..., 2] - s * rates[..., 3]) / norm2
        return np.where(np.sqrt(norm2) < HEADING_NORM_MIN, np.nan, out)

    def curvature(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n)`` curvature ``(x' y'' - y' x'') / |v|^3`` in 1/m (positive to the left); NaN at rest."""
        v = self.velocity(t)
        a = self.acceleration(t)
        speed = np.hypot(v[..., 0], v[..., 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            out = (v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]) / speed**3
        return np.where(speed < SPEED_MIN, np.nan, out)

    def _motion_direction(self, t: ArrayLike) -> tuple[NDArrayFloat, NDArrayFloat]:
        """Unit direction of motion ``(..., n, 2)`` and velocity; at rest the heading direction instead."""
        v = self.velocity(t)
        speed = np.hypot(v[..., 0], v[..., 1])
        vals = self.values(t)
        s, c = vals[..., 2], vals[..., 3]
        norm = self._heading_norm(vals, t, None)
        with np.errstate(divide="ignore", invalid="ignore"):
            moving = np.stack([v[..., 0] / speed, v[..., 1] / speed], axis=-1)
            heading = np.stack([c / norm, s / norm], axis=-1)
        heading = np.where((norm < HEADING_NORM_MIN)[..., None], np.nan, heading)
        direction = np.where((speed < SPEED_MIN)[..., None], heading, moving)
        return direction, v

    def longitudinal_acceleration(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n)`` ``a . v / |v|`` in m/s^2.

        At rest (``|v| < 1e-9`` m/s) the heading direction replaces ``v / |v|`` (the limit for a vehicle
        that moves along its axis); NaN when the heading is undefined there too.
        """
        direction, _ = self._motion_direction(t)
        a = self.acceleration(t)
        return np.asarray(np.einsum("...i,...i->...", a, direction), dtype=np.float64)

    def lateral_acceleration(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n)`` ``(v x a) / |v|`` (= curvature · |v|^2) in m/s^2, positive to the left.

        At rest the heading direction replaces ``v / |v|`` as in :meth:`longitudinal_acceleration`.
        """
        direction, _ = self._motion_direction(t)
        a = self.acceleration(t)
        return direction[..., 0] * a[..., 1] - direction[..., 1] * a[..., 0]

    def lateral_speed(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n)`` sideslip speed ``|v x h|`` m/s, ``h = (cos theta, sin theta)``; NaN if undefined."""
        v = self.velocity(t)
        vals = self.values(t)
        s, c = vals[..., 2], vals[..., 3]
        norm = self._heading_norm(vals, t, None)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.abs(v[..., 0] * s - v[..., 1] * c) / norm
        return np.where(norm < HEADING_NORM_MIN, np.nan, out)

    def scale(self, t: ArrayLike) -> NDArrayFloat:
        """``(..., n, C)`` Laplace scales ``b(t) = exp(poly(tau))`` (metres for positions).

        Raises:
            ValueError: the trajectory has no ``log_scale``.
        """
        if self._log_scale is None:
            raise ValueError("scale: this PolyTrajectory has no log_scale")
        tau = self._tau(t)
        k = self._log_scale.shape[-1] - 1
        return np.asarray(
            np.exp(np.einsum("...cj,nj->...nc", self._log_scale, basis.vandermonde(tau, k))), dtype=np.float64
        )

    def corners(self, t: ArrayLike, extent: ArrayLike) -> NDArrayFloat:
        """``(..., n, 4, 2)`` box corners in metres, counter-clockwise from front-left.

        The body-frame corners ``(+L/2, +W/2), (-L/2, +W/2), (-L/2, -W/2), (+L/2, -W/2)`` rotated by the
        normalised ``(s, c)`` and translated by the centroid.

        Args:
            t: ``(n,)`` seconds.
            extent: ``(2,)`` or ``(..., 2)`` [length, width] in metres (> 0), broadcast over the batch.

        Raises:
            ValueError: bad extent, or where the heading is undefined at a requested time.
        """
        ext = as_float_array("extent", extent, trailing=(2,))
        if (ext <= 0).any():
            index = first_true_index(ext <= 0)
            raise ValueError(f"extent{format_index(index)} = {float(ext[index])!r}: expected > 0 (metres)")
        vals = self.values(t)
        norm = self._heading_norm(vals, t, "corners")
        cos, sin = vals[..., 3] / norm, vals[..., 2] / norm
        try:
            half = np.broadcast_to(ext, (*self.batch_shape, 2)) / 2.0
        except ValueError as exc:
            raise ValueError(
                f"extent: expected shape (2,) or {(*self.batch_shape, 2)}, got {ext.shape}"
            ) from exc
        body = CORNER_SIGNS * half[..., None, None, :]  # (..., 1, 4, 2)
        bx, by = body[..., 0], body[..., 1]
        x = vals[..., 0, None] + cos[..., None] * bx - sin[..., None] * by
        y = vals[..., 1, None] + sin[..., None] * bx + cos[..., None] * by
        return np.stack([x, y], axis=-1)

    def bernstein(self, t0: float, t1: float) -> NDArrayFloat:
        """``(..., 4, d + 1)`` Bernstein control points of the mean on ``[t0, t1]`` seconds.

        On that interval each component lies in the convex hull of its control points (their min/max
        bound it); the kernel uses them to bound motion without sampling.
        """
        tau = self._tau(np.array([t0, t1], dtype=np.float64), name="(t0, t1)")
        if tau[0] > tau[1]:
            raise ValueError(f"(t0, t1) = ({t0!r}, {t1!r}): expected t0 <= t1")
        return basis.bernstein_on_interval(self._mean, float(tau[0]), float(tau[1]))

    # -- frames -----------------------------------------------------------------------------------------
    def transformed(self, dx: ArrayLike, dy: ArrayLike, dyaw: ArrayLike) -> PolyTrajectory:
        """The same trajectories expressed in another SE(2) frame, exactly.

        ``(dx, dy, dyaw)`` is the pose of the current frame in the target frame (metres, radians; scalars
        or arrays broadcast over the batch): a point ``p`` maps to ``R(dyaw) p + (dx, dy)`` and every
        heading gains ``dyaw``. The map is linear in the coefficients: ``(c_x, c_y)`` rotate and shift,
        ``(s, c)`` rotate as a pair. ``dyaw`` is added to ``scale_frame``; ``log_scale`` is unchanged
        (the scales stay attached to the rotated frame).
        """
        shape = self.batch_shape
        parts = []
        for name, value in (("dx", dx), ("dy", dy), ("dyaw", dyaw)):
            arr = as_float_array(name, value)
            try:
                parts.append(np.broadcast_to(arr, shape))
            except ValueError as exc:
                raise ValueError(
                    f"{name}: expected shape {shape} (or broadcastable), got {arr.shape}"
                ) from exc
        tx, ty, yaw = parts
        cos, sin = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
        m = self._mean
        out = np.empty_like(m)
        out[..., 0, :] = cos * m[..., 0, :] - sin * m[..., 1, :]
        out[..., 1, :] = sin * m[..., 0, :] + cos * m[..., 1, :]
        out[..., 0, 0] += tx
        out[..., 1, 0] += ty
        out[..., 2, :] = cos * m[..., 2, :] + sin * m[..., 3, :]
        out[..., 3, :] = cos * m[..., 3, :] - sin * m[..., 2, :]
        return PolyTrajectory(out, self._horizon, self._log_scale, self._scale_frame + yaw)
