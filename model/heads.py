"""Interchangeable output heads: waypoints (WP), polynomials (P_d / P_k(b)) and kinematic unrolls (KM).

Every head maps a ``(B, D)`` actor embedding to M modes with probabilities and, at any times in
``[0, T]``, Laplace means and scales of the components in the **actor frame**: ``[x, y, sin, cos]``
(``C = 4``, vehicles) or ``[x, y]`` (``C = 2``, no heading: pedestrians). Positions in metres, sin/cos
unitless, times in seconds.

All heads add their output to a constant-velocity *anchor* (the target's speed at t0 along the actor
frame's x axis), so an untrained head already extrapolates; the anchor is exact in each head's own
representation (a linear polynomial, waypoints on a line, the kinematic model's initial speed). The
polynomial and waypoint heads can add per-mode *offset anchors* on top (``(M, F, 2)`` positions on the
0.1 s grid, e.g. k-means centroids of the training futures' offsets from constant velocity, see
:func:`polycheck_model.anchors.kmeans_anchors`): stored as a buffer in the state dict, so mode m starts
at its own manoeuvre instead of every mode starting on constant velocity.

The polynomial head can also *lift* its log-scale polynomials (``scale_floor``): each mode's position
log-scale is shifted up until its smallest Bernstein control point on [0, 1] is ``log(floor)``, so
``b(t) >= floor`` at every instant of the horizon and the polynomial served is the one evaluated (a floor
``max(b, f)`` is not a polynomial in log space).

- :class:`PolynomialHead`: ``(d + 1)`` mean and ``(k + 1)`` log-scale coefficients per component over
  ``tau = t / T``, evaluated with :func:`polycheck.basis.vandermonde` (the library's basis: one source of
  truth), so ``polycheck.PolyTrajectory`` gives exactly the same values.
- :class:`WaypointHead`: ``(mu, log b)`` per component at each supervised time; between them, linear
  interpolation (the paper's sparse-supervision WP).
- :class:`KinematicHead`: per 0.1 s step a longitudinal acceleration and a curvature, clipped to
  ``[-8, 8]`` m/s² and ``[-0.2, 0.2]`` 1/m, unrolled by :func:`kinematic_unroll`; per supervised time a
  log-scale; its raw outputs are returned for the L2 penalty.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Final

import numpy as np
import torch
from torch import Tensor, nn

from polycheck import basis

ACCEL_LIMIT: Final = 8.0
"""|longitudinal acceleration| clip of the KM head (m/s²)."""
CURVATURE_LIMIT: Final = 0.2
"""|curvature| clip of the KM head (1/m)."""
KM_STEP_S: Final = 0.1
"""KM integration step (s)."""
POSITION_SCALE_M: Final = 5.0
"""Raw position outputs are multiplied by this (m): keeps the linear layers' outputs O(1)."""


@dataclass
class HeadOutput:
    """A head's prediction at some times.

    Attributes:
        mean: ``(B, M, n, C)`` Laplace means, actor frame.
        scale: ``(B, M, n, C)`` Laplace scales b > 0 (metres / unitless), before any floor.
        logits: ``(B, M)`` mode logits (softmax = probabilities).
        regulariser: scalar tensor added to the loss (the KM head's L2 penalty; 0 otherwise).
    """

    mean: Tensor
    scale: Tensor
    logits: Tensor
    regulariser: Tensor


class Head(nn.Module):
    """Base class: ``forward(embedding, speed0, times)`` → :class:`HeadOutput`.

    Args:
        in_dim: D, embedding width.
        modes: M.
        components: C (4 with heading, 2 without).
        horizon_s: T in seconds.
    """

    def __init__(self, in_dim: int, modes: int, components: int, horizon_s: float) -> None:
        super().__init__()
        if components not in (2, 4):
            raise ValueError(f"components = {components}: expected 2 or 4")
        if modes < 1:
            raise ValueError(f"modes = {modes}: expected >= 1")
        self.modes = modes
        self.components = components
        self.horizon_s = float(horizon_s)
        self.mode_logits: nn.Module = nn.Linear(in_dim, modes)

    def use_classifier(self, in_dim: int, hidden: int) -> None:
        """Replace the linear mode classifier by a 2-layer MLP of width ``hidden`` (v2 recipe)."""
        self.mode_logits = nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, self.modes))

    def _anchor(self, speed0: Tensor, times: Tensor) -> Tensor:
        """``(B, 1, n, C)`` constant-velocity values along x, heading (0, 1)."""
        out = torch.zeros(speed0.shape[0], 1, times.shape[0], self.components, dtype=speed0.dtype)
        out[..., 0] = speed0[:, None, None] * times[None, None, :]
        if self.components == 4:
            out[..., 3] = 1.0
        return out


class PolynomialHead(Head):
    """P_d / P_k(b): mean polynomials of degree d, log-scale polynomials of degree k, over tau = t / T.

    Args:
        in_dim, modes, components, horizon_s: see :class:`Head`.
        degree: d (0..8), the mean's degree.
        scale_degree: k (0..8), the log-scale's degree; None for no scales (smooth-L1 training).
    """

    out_scale: Tensor

    def __init__(
        self,
        in_dim: int,
        modes: int,
        components: int,
        horizon_s: float,
        degree: int,
        scale_degree: int | None = 1,
        anchors: Tensor | None = None,
        scale_floor: tuple[float, ...] | None = None,
    ) -> None:
        super().__init__(in_dim, modes, components, horizon_s)
        if not 1 <= degree <= basis.MAX_DEGREE:
            raise ValueError(f"degree = {degree}: expected 1..{basis.MAX_DEGREE}")
        if scale_degree is not None and not 0 <= scale_degree <= basis.MAX_DEGREE:
            raise ValueError(f"scale_degree = {scale_degree}: expected 0..{basis.MAX_DEGREE}")
        self.degree = degree
        self.scale_degree = scale_degree
        self.mean_layer = nn.Linear(in_dim, modes * components * (degree + 1))
        self.scale_layer = (
            None if scale_degree is None else nn.Linear(in_dim, modes * components * (scale_degree + 1))
        )
        for layer in (self.mean_layer, self.scale_layer):
            if layer is not None:
                nn.init.zeros_(layer.bias)
                layer.weight.data.mul_(0.1)
        out_scale = torch.ones(components, 1)
        out_scale[:2] = POSITION_SCALE_M
        self.register_buffer("out_scale", out_scale, persistent=False)
        self.anchor_coefficients: Tensor | None
        self.register_buffer(
            "anchor_coefficients", None if anchors is None else _anchor_polynomials(anchors, modes, degree)
        )
        self.log_floor: Tensor | None
        self.to_bernstein: Tensor | None
        lift = scale_floor is not None and scale_degree is not None
        floor = torch.log(torch.tensor(scale_floor[:components])) if lift and scale_floor else None
        self.register_buffer("log_floor", floor, persistent=False)
        self.register_buffer(
            "to_bernstein",
            _power_to_bernstein(scale_degree) if lift and scale_degree is not None else None,
            persistent=False,
        )

    def coefficients(self, embedding: Tensor, speed0: Tensor) -> tuple[Tensor, Tensor | None]:
        """Mean ``(B, M, C, d + 1)`` and log-scale ``(B, M, C, k + 1)`` (or None) coefficients over tau.

        The anchor ``x(tau) = speed0 * T * tau`` and ``cos = 1`` is included.
        """
        b = embedding.shape[0]
        mean = (
            self.mean_layer(embedding).view(b, self.modes, self.components, self.degree + 1) * self.out_scale
        )
        anchor = torch.zeros_like(mean)
        anchor[:, :, 0, 1] = speed0[:, None] * self.horizon_s
        if self.components == 4:
            anchor[:, :, 3, 0] = 1.0
        mean = mean + anchor
        if self.anchor_coefficients is not None:
            mean = torch.cat(
                [mean[:, :, :2] + self.anchor_coefficients[None].to(mean.dtype), mean[:, :, 2:]], dim=2
            )
        log_scale = None
        if self.scale_layer is not None and self.scale_degree is not None:
            log_scale = self.scale_layer(embedding).view(
                b, self.modes, self.components, self.scale_degree + 1
            )
            if self.log_floor is not None and self.to_bernstein is not None:
                lowest = torch.einsum("bmcj,kj->bmck", log_scale, self.to_bernstein.to(log_scale.dtype))
                lift = torch.relu(self.log_floor.to(log_scale.dtype) - lowest.amin(dim=-1))  # (B, M, C)
                log_scale = torch.cat([log_scale[..., :1] + lift[..., None], log_scale[..., 1:]], dim=-1)
        return mean, log_scale

    def basis_matrix(self, times: Tensor, degree: int) -> Tensor:
        """``(n, degree + 1)`` power basis at ``times / T``, from :func:`polycheck.basis.vandermonde`."""
        tau = times.detach().cpu().double().numpy() / self.horizon_s
        return torch.from_numpy(basis.vandermonde(np.asarray(tau), degree)).to(times.dtype)

    def forward(self, embedding: Tensor, speed0: Tensor, times: Tensor) -> HeadOutput:
        """Evaluate at ``times (n,)`` seconds."""
        mean_c, log_scale_c = self.coefficients(embedding, speed0)
        v_mean = self.basis_matrix(times, self.degree)
        mean = torch.einsum("bmcj,nj->bmnc", mean_c, v_mean)
        if log_scale_c is None:
            scale = torch.ones_like(mean)
        else:
            assert self.scale_degree is not None
            v_scale = self.basis_matrix(times, self.scale_degree)
            scale = torch.exp(torch.einsum("bmcj,nj->bmnc", log_scale_c, v_scale))
        return HeadOutput(mean, scale, self.mode_logits(embedding), mean.new_zeros(()))


def _anchor_polynomials(anchors: Tensor, modes: int, degree: int) -> Tensor:
    """``(M, 2, d + 1)`` least-squares power coefficients over tau of ``anchors (M, F, 2)`` (0.1 s grid)."""
    if anchors.ndim != 3 or anchors.shape[0] != modes or anchors.shape[2] != 2:
        raise ValueError(f"anchors: expected shape ({modes}, F, 2), got {tuple(anchors.shape)}")
    tau = np.linspace(0.0, 1.0, anchors.shape[1])
    v = basis.vandermonde(tau, degree)  # (F, d + 1)
    values = anchors.detach().double().numpy()  # (M, F, 2)
    coef, *_ = np.linalg.lstsq(v, values.transpose(1, 0, 2).reshape(v.shape[0], -1), rcond=None)
    out = coef.reshape(degree + 1, modes, 2).transpose(1, 2, 0)
    return torch.from_numpy(np.ascontiguousarray(out)).float()


def _power_to_bernstein(degree: int) -> Tensor:
    """``(k + 1, k + 1)`` matrix: Bernstein control points = matrix @ power coefficients (over [0, 1])."""
    m = basis.power_to_bernstein(np.eye(degree + 1)).T  # row j of eye -> column j of the matrix
    return torch.from_numpy(np.ascontiguousarray(m)).float()


def interpolate(values: Tensor, knots: Tensor, times: Tensor) -> Tensor:
    """Interpolate linearly along axis 2 of ``values (B, M, K, C)`` at ``knots (K,)``: ``(B, M, n, C)``.

    Times outside ``[knots[0], knots[-1]]`` are clamped to the ends.
    """
    if knots.shape[0] == 1:
        return values.expand(-1, -1, times.shape[0], -1)
    t = times.clamp(float(knots[0]), float(knots[-1]))
    hi = torch.searchsorted(knots, t, right=False).clamp(1, knots.shape[0] - 1)
    lo = hi - 1
    w = ((t - knots[lo]) / (knots[hi] - knots[lo])).to(values.dtype)[None, None, :, None]
    return values[:, :, lo] * (1 - w) + values[:, :, hi] * w


class WaypointHead(Head):
    """WP: ``(mu, log b)`` per component at each supervised time (``knots``), linear in between.

    Args:
        in_dim, modes, components, horizon_s: see :class:`Head`.
        knots: the supervised times (s), strictly increasing, within ``[0, T]``.
        scales: whether to regress scales (False for smooth-L1 training).
    """

    knots: Tensor
    out_scale: Tensor

    def __init__(
        self,
        in_dim: int,
        modes: int,
        components: int,
        horizon_s: float,
        knots: list[float],
        scales: bool = True,
        anchors: Tensor | None = None,
    ) -> None:
        super().__init__(in_dim, modes, components, horizon_s)
        self.register_buffer("knots", torch.tensor(knots, dtype=torch.float32), persistent=False)
        self.anchor_values: Tensor | None
        at_knots = None
        if anchors is not None:
            grid = torch.arange(anchors.shape[1], dtype=torch.float32) * 0.1
            at_knots = interpolate(anchors[None].float(), grid, self.knots)[0].contiguous()  # (M, K, 2)
        self.register_buffer("anchor_values", at_knots)
        n = len(knots)
        self.mean_layer = nn.Linear(in_dim, modes * n * components)
        self.scale_layer = nn.Linear(in_dim, modes * n * components) if scales else None
        for layer in (self.mean_layer, self.scale_layer):
            if layer is not None:
                nn.init.zeros_(layer.bias)
                layer.weight.data.mul_(0.1)
        out_scale = torch.ones(components)
        out_scale[:2] = POSITION_SCALE_M
        self.register_buffer("out_scale", out_scale, persistent=False)

    def waypoints(self, embedding: Tensor, speed0: Tensor) -> tuple[Tensor, Tensor | None]:
        """Means ``(B, M, K, C)`` (anchor included) and log-scales ``(B, M, K, C)`` (or None) at the knots."""
        b, n = embedding.shape[0], self.knots.shape[0]
        mean = self.mean_layer(embedding).view(b, self.modes, n, self.components) * self.out_scale
        mean = mean + self._anchor(speed0, self.knots)
        if self.anchor_values is not None:
            mean = torch.cat([mean[..., :2] + self.anchor_values[None].to(mean.dtype), mean[..., 2:]], dim=-1)
        log_scale = None
        if self.scale_layer is not None:
            log_scale = self.scale_layer(embedding).view(b, self.modes, n, self.components)
        return mean, log_scale

    def forward(self, embedding: Tensor, speed0: Tensor, times: Tensor) -> HeadOutput:
        """Evaluate at ``times (n,)`` seconds (linear interpolation between the knots)."""
        mean_k, log_scale_k = self.waypoints(embedding, speed0)
        mean = interpolate(mean_k, self.knots, times)
        scale = (
            torch.ones_like(mean)
            if log_scale_k is None
            else interpolate(torch.exp(log_scale_k), self.knots, times)
        )
        return HeadOutput(mean, scale, self.mode_logits(embedding), mean.new_zeros(()))


def kinematic_unroll(speed0: Tensor, accel: Tensor, curvature: Tensor, step_s: float = KM_STEP_S) -> Tensor:
    """Unroll a kinematic vehicle model from the actor frame's origin (explicit Euler).

    State ``(x, y, theta, v)`` starts at ``(0, 0, 0, speed0)``; per step ``k``::

        x += v cos(theta) dt;  y += v sin(theta) dt;  theta += v kappa_k dt;  v = max(v + a_k dt, 0)

    Args:
        speed0: ``(B,)`` m/s.
        accel: ``(B, M, S)`` m/s² per step (already clipped).
        curvature: ``(B, M, S)`` 1/m per step (already clipped).
        step_s: dt in seconds.

    Returns:
        ``(B, M, S + 1, 3)`` [x, y, theta] at ``t = 0, dt, ..., S dt`` (metres, radians).
    """
    b, m, steps = accel.shape
    x = accel.new_zeros(b, m)
    y = accel.new_zeros(b, m)
    theta = accel.new_zeros(b, m)
    v = speed0[:, None].expand(b, m).to(accel.dtype)
    out = [torch.stack([x, y, theta], dim=-1)]
    for k in range(steps):
        x = x + v * torch.cos(theta) * step_s
        y = y + v * torch.sin(theta) * step_s
        theta = theta + v * curvature[:, :, k] * step_s
        v = torch.clamp(v + accel[:, :, k] * step_s, min=0.0)
        out.append(torch.stack([x, y, theta], dim=-1))
    return torch.stack(out, dim=2)


class KinematicHead(Head):
    """KM: per-step acceleration and curvature (clipped), unrolled; a log-scale per supervised time.

    Args:
        in_dim, modes, horizon_s: see :class:`Head` (C = 4: vehicles).
        knots: the supervised times (s) at which log-scales are regressed.
        penalty: weight of the L2 penalty on the raw (pre-clip) outputs (paper: 0.1).
    """

    knots: Tensor

    def __init__(
        self, in_dim: int, modes: int, horizon_s: float, knots: list[float], penalty: float = 0.1
    ) -> None:
        super().__init__(in_dim, modes, 4, horizon_s)
        steps = round(horizon_s / KM_STEP_S)
        if abs(steps * KM_STEP_S - horizon_s) > 1e-6:
            raise ValueError(f"horizon_s = {horizon_s}: expected a multiple of {KM_STEP_S} s for KM")
        self.steps = steps
        self.penalty = float(penalty)
        self.register_buffer("knots", torch.tensor(knots, dtype=torch.float32), persistent=False)
        self.control_layer = nn.Linear(in_dim, modes * steps * 2)
        self.scale_layer = nn.Linear(in_dim, modes * len(knots) * 4)
        for layer in (self.control_layer, self.scale_layer):
            nn.init.zeros_(layer.bias)
            layer.weight.data.mul_(0.1)

    def controls(self, embedding: Tensor) -> tuple[Tensor, Tensor]:
        """Raw ``(B, M, S)`` acceleration (m/s²) and curvature (1/m), before clipping."""
        raw = self.control_layer(embedding).view(embedding.shape[0], self.modes, self.steps, 2)
        return raw[..., 0], raw[..., 1] * CURVATURE_LIMIT

    def forward(self, embedding: Tensor, speed0: Tensor, times: Tensor) -> HeadOutput:
        """Unroll at 0.1 s and interpolate at ``times (n,)`` seconds."""
        accel_raw, curvature_raw = self.controls(embedding)
        accel = accel_raw.clamp(-ACCEL_LIMIT, ACCEL_LIMIT)
        curvature = curvature_raw.clamp(-CURVATURE_LIMIT, CURVATURE_LIMIT)
        states = kinematic_unroll(speed0, accel, curvature)
        grid = torch.arange(self.steps + 1, dtype=states.dtype) * KM_STEP_S
        values = torch.cat(
            [states[..., :2], torch.sin(states[..., 2:3]), torch.cos(states[..., 2:3])], dim=-1
        )
        mean = interpolate(values, grid, times)
        b, n = embedding.shape[0], self.knots.shape[0]
        log_scale = self.scale_layer(embedding).view(b, self.modes, n, 4)
        scale = interpolate(torch.exp(log_scale), self.knots, times)
        reg = self.penalty * (accel_raw.pow(2) + curvature_raw.pow(2)).mean()
        return HeadOutput(mean, scale, self.mode_logits(embedding), reg)


def supervised_times(
    horizon_s: float, step_s: float | None = None, times: list[float] | None = None
) -> list[float]:
    """Return the supervised times (s): ``{0, step, ..., T}`` or exactly ``times`` (within [0, T]).

    Raises:
        ValueError: neither or both given, a step that does not divide T, times outside [0, T] or unsorted.
    """
    if (step_s is None) == (times is None):
        raise ValueError("supervision: give exactly one of a step or a list of times")
    if step_s is not None:
        n = horizon_s / step_s
        if step_s <= 0 or abs(n - round(n)) > 1e-6:
            raise ValueError(
                f"supervision step {step_s} s: expected a positive divisor of the horizon {horizon_s} s"
            )
        return [round(i * step_s, 6) for i in range(round(n) + 1)]
    assert times is not None
    out = [float(t) for t in times]
    if not out or any(not math.isfinite(t) for t in out):
        raise ValueError(f"supervision times {times}: expected finite times")
    if any(b <= a for a, b in itertools.pairwise(out)):
        raise ValueError(f"supervision times {times}: expected strictly increasing times")
    if out[0] < 0 or out[-1] > horizon_s + 1e-9:
        raise ValueError(f"supervision times {times}: expected times within [0, {horizon_s}] s")
    return out
