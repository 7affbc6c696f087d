"""Fitting ``PolyTrajectory`` to recorded box trajectories (the paper's label fitting, Fig. 1).

The paper's objective is the total squared distance between recorded and fitted box corners over all four
corners and all samples, with the fitted rotation built from the *normalised* ``(s, c)`` pair. Because the
box is centred on its centroid, that objective splits exactly into a centroid term and a heading term; see
:func:`fit` for the derivation and what it buys.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

from polycheck import basis
from polycheck._typing import ArrayLike, NDArrayFloat
from polycheck._validation import as_float_array, as_positive_float, first_true_index, format_index
from polycheck.trajectory import CORNER_SIGNS, PolyTrajectory


@dataclass(frozen=True)
class FitInfo:
    """Diagnostics of one :func:`fit` call; arrays have the batch shape ``(...)`` of the poses.

    Attributes:
        centroid_sse: ``(...)`` m^2, ``sum_t w_t |delta c_t|^2`` at the optimum (shared by both rows below).
        heading_linear: ``(...)`` ``sum_t w_t sin^2(delta theta_t / 2)`` of the linear start.
        heading_refined: ``(...)`` the same after refinement (never larger than ``heading_linear``).
        iterations: ``(...)`` accepted Gauss–Newton steps.
        linear: the trajectory of the linear start (unnormalised ``sin, cos`` fitted by least squares).
    """

    centroid_sse: NDArrayFloat
    heading_linear: NDArrayFloat
    heading_refined: NDArrayFloat
    iterations: NDArrayFloat
    linear: PolyTrajectory

    def objective(self, extent: ArrayLike, refined: bool = True) -> NDArrayFloat:
        """``(...)`` m^2: the paper's corner objective ``4 SSE_c + 4 (L^2 + W^2) H`` for boxes ``extent``."""
        ext = np.asarray(extent, dtype=np.float64)
        heading = self.heading_refined if refined else self.heading_linear
        return 4.0 * self.centroid_sse + 4.0 * (ext[..., 0] ** 2 + ext[..., 1] ** 2) * heading


def _check_times(times: ArrayLike) -> NDArrayFloat:
    t = as_float_array("times", times)
    if t.ndim != 1:
        raise ValueError(f"times: expected shape (K,), got {t.shape}")
    if t.size and t[0] < 0:
        raise ValueError(f"times[0] = {float(t[0])!r} s: expected >= 0 (t = 0 is the reference time)")
    steps = np.diff(t)
    if (steps <= 0).any():
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise ValueError(f"times[{i}] = {float(t[i])!r} s: expected strictly increasing times")
    return t


def _weighted_lstsq(design: NDArrayFloat, target: NDArrayFloat, weights: NDArrayFloat) -> NDArrayFloat:
    """``argmin_a sum_t w_t (design a - target)^2`` for ``target (K, R)``: ``(D, R)``, via SVD-based lstsq."""
    root = np.sqrt(weights)[:, None]
    solution, *_ = np.linalg.lstsq(design * root, target * root, rcond=None)
    return np.asarray(solution)


def _wrap(angle: NDArrayFloat) -> NDArrayFloat:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _heading_cost(params: NDArrayFloat, design: NDArrayFloat, theta: NDArrayFloat, w: NDArrayFloat) -> float:
    size = design.shape[1]
    s = design @ params[:size]
    c = design @ params[size:]
    half = 0.5 * _wrap(np.arctan2(s, c) - theta)
    return float(np.sum(w * np.sin(half) ** 2))


def _normalise_gauge(params: NDArrayFloat, design: NDArrayFloat) -> NDArrayFloat:
    """Scale ``(s, c)`` so that ``mean_t(s^2 + c^2) = 1`` (the objective ignores this scale)."""
    size = design.shape[1]
    norm2 = np.mean((design @ params[:size]) ** 2 + (design @ params[size:]) ** 2)
    return params / np.sqrt(norm2) if norm2 > 0 else params


def _cross_product_start(design: NDArrayFloat, theta: NDArrayFloat, w: NDArrayFloat) -> NDArrayFloat:
    """A second start: ``(s, c)`` minimising ``sum_t w_t (s_t cos theta_t - c_t sin theta_t)^2`` at unit norm.

    The residual is ``|(s, c)| sin(delta theta)``, linear in the coefficients, and zero for data sampled
    from a polynomial trajectory, which it recovers exactly even where ``(s, c)`` passes near the origin
    and the plain start (fitting unit-norm ``sin, cos``) is poor. When the data need a lower degree, the
    null space holds every ``q(tau) (s, c)``; the member most aligned with the recorded headings is taken.
    """
    root = np.sqrt(w)[:, None]
    system = (
        np.concatenate([np.cos(theta)[:, None] * design, -np.sin(theta)[:, None] * design], axis=1) * root
    )
    _, sigma, vt = np.linalg.svd(system, full_matrices=True)
    sigma = np.concatenate([sigma, np.zeros(vt.shape[0] - sigma.shape[0])])
    null = vt[sigma <= max(sigma[0] * 1e-10, sigma[-1])].T  # (2D, m), m >= 1
    size = design.shape[1]
    align = np.concatenate([(w * np.sin(theta)) @ design, (w * np.cos(theta)) @ design])
    direction = null @ (null.T @ align)
    norm = np.linalg.norm(direction)
    params = direction / norm if norm > 0 else null[:, 0]
    if np.sum(w * (np.sin(theta) * (design @ params[:size]) + np.cos(theta) * (design @ params[size:]))) < 0:
        params = -params
    return _normalise_gauge(params, design)


#: The refinement keeps |(s, c)| above this (with mean(s^2 + c^2) = 1 over the samples) at the samples and
#: three points between each pair: a fit whose (s, c) passes through the origin has an undefined heading.
HEADING_NORM_FLOOR = 1e-2


def _min_norm(params: NDArrayFloat, dense: NDArrayFloat) -> float:
    size = dense.shape[1]
    return float(np.min(np.hypot(dense @ params[:size], dense @ params[size:])))


def _refine_heading(
    params: NDArrayFloat,
    design: NDArrayFloat,
    theta: NDArrayFloat,
    w: NDArrayFloat,
    max_iterations: int,
    dense: NDArrayFloat,
) -> tuple[NDArrayFloat, float, int]:
    """Damped Gauss–Newton (Levenberg–Marquardt) on ``r_t = sqrt(w_t) sin(delta theta_t / 2)``.

    The objective is invariant to multiplying ``(s, c)`` by any positive function, so the Jacobian has a
    null direction (the common scale; a gauge residual ``mean(s^2 + c^2) - 1`` fixes it, and the accepted
    point is renormalised) and, when the data need a lower degree than fitted, near-null ones (multipliers
    ``1 + a tau``). An undamped step can run far along those and flip the heading; a damping floor stalls
    convergence in directions that do matter. So ``design`` must have orthonormal columns (the Q of a QR
    of the power basis: in the power basis itself the Jacobian's condition number reaches 1e11 at degree
    8), and each iteration takes one SVD of the Jacobian and tries truncated and damped steps, keeping the
    best. A step is accepted only when it lowers the objective, so the result never exceeds the start,
    and only when ``|(s, c)|`` stays above ``HEADING_NORM_FLOOR`` on the ``dense`` grid (``dense @ params``
    gives s and c there; the floor is relaxed to half the start's minimum if the start is already below).
    Without that, a stop-and-go window can pull (s, c) through the origin to fake a heading jump.
    """
    floor = min(HEADING_NORM_FLOOR, 0.5 * _min_norm(params, dense))
    size = design.shape[1]
    root = np.sqrt(w)
    cost = _heading_cost(params, design, theta, w)
    # (truncation of the pseudo-inverse, relative to sigma_max) and (damping mu / sigma_max^2)
    truncations = (1e-14, 1e-10)
    dampings = (1e-16, 1e-12, 1e-8, 1e-4, 1e-2, 1.0, 1e2)
    accepted = 0
    for _ in range(max_iterations):
        if cost <= 1e-30:
            break
        s = design @ params[:size]
        c = design @ params[size:]
        norm2 = s * s + c * c
        half = 0.5 * _wrap(np.arctan2(s, c) - theta)
        dtheta = np.concatenate([(c / norm2)[:, None] * design, (-s / norm2)[:, None] * design], axis=1)
        jac = np.vstack(
            [
                (root * 0.5 * np.cos(half))[:, None] * dtheta,
                (2.0 / len(s)) * np.concatenate([s @ design, c @ design])[None, :],
            ]
        )
        residual = np.concatenate([root * np.sin(half), [np.mean(norm2) - 1.0]])
        u, sigma, vt = np.linalg.svd(jac, full_matrices=False)
        projected = u.T @ residual
        safe = np.where(sigma > 0, sigma, 1.0)
        gains = [np.where(sigma > sigma[0] * k, 1.0 / safe, 0.0) for k in truncations]
        gains += [sigma / (sigma**2 + mu * sigma[0] ** 2) for mu in dampings]
        # all trial steps at once: (G, 2D) parameters, their gauge, cost and smallest |(s, c)|
        trials = params[None, :] - (np.array(gains) * projected[None, :]) @ vt
        ts, tc = trials[:, :size] @ design.T, trials[:, size:] @ design.T
        scale = np.sqrt(np.mean(ts**2 + tc**2, axis=1))[:, None]
        trials, ts, tc = trials / scale, ts / scale, tc / scale
        half_t = 0.5 * _wrap(np.arctan2(ts, tc) - theta[None, :])
        costs = (np.sin(half_t) ** 2) @ w
        norms = np.min(np.hypot(trials[:, :size] @ dense.T, trials[:, size:] @ dense.T), axis=1)
        costs = np.where(norms >= floor, costs, np.inf)
        pick = int(np.argmin(costs))
        best_cost = float(costs[pick])
        if not best_cost < cost:
            break
        converged = cost - best_cost <= 1e-10 * cost
        params, cost = trials[pick], best_cost
        accepted += 1
        if converged:
            break
    return params, cost, accepted


@overload
def fit(
    times: ArrayLike,
    poses: ArrayLike,
    degree: int,
    extent: ArrayLike | None = ...,
    weights: ArrayLike | None = ...,
    scales: ArrayLike | None = ...,
    *,
    horizon: float | None = ...,
    scale_degree: int = ...,
    refine: bool = ...,
    max_iterations: int = ...,
    return_info: Literal[False] = ...,
) -> PolyTrajectory: ...


@overload
def fit(
    times: ArrayLike,
    poses: ArrayLike,
    degree: int,
    extent: ArrayLike | None = ...,
    weights: ArrayLike | None = ...,
    scales: ArrayLike | None = ...,
    *,
    horizon: float | None = ...,
    scale_degree: int = ...,
    refine: bool = ...,
    max_iterations: int = ...,
    return_info: Literal[True],
) -> tuple[PolyTrajectory, FitInfo]: ...


def fit(
    times: ArrayLike,
    poses: ArrayLike,
    degree: int,
    extent: ArrayLike | None = None,
    weights: ArrayLike | None = None,
    scales: ArrayLike | None = None,
    *,
    horizon: float | None = None,
    scale_degree: int = 1,
    refine: bool = True,
    max_iterations: int = 100,
    return_info: bool = False,
) -> PolyTrajectory | tuple[PolyTrajectory, FitInfo]:
    r"""Fit polynomial trajectories to recorded box poses by the paper's corner objective.

    **The objective splits.** For a box of length L and width W centred on its centroid, with body-frame
    corners ``p_k`` (``sum_k p_k = 0``, ``sum_k |p_k|^2 = L^2 + W^2``), recorded pose ``(c, R)`` and fitted
    pose ``(c^, R^)`` (R^ from the normalised ``(s, c)``), the corner error summed over the four corners is

        sum_k |dc + (R^ - R) p_k|^2 = 4 |dc|^2 + 2 dc . (R^ - R) sum_k p_k + sum_k |(R(dtheta) - I) p_k|^2
                                    = 4 |dc|^2 + 4 (L^2 + W^2) sin^2(dtheta / 2),

    since ``|(R(a) - I) p|^2 = 2 |p|^2 (1 - cos a) = 4 |p|^2 sin^2(a / 2)``. Summed over samples with
    weights ``w_t``, the centroid coefficients appear only in the first term and the heading coefficients
    only in the second, and the box size only scales the second term by a positive constant.

    **The centroid is optimal.** ``c_x`` and ``c_y`` are linear in their coefficients, so minimising
    ``sum_t w_t |dc_t|^2`` is a weighted linear least-squares problem, solved exactly (SVD-based lstsq in
    float64 on the power basis over ``tau in [0, 1]``, the positions centred first; never the normal
    equations). Its minimiser is the global minimiser of the first term, and since the second term does not
    depend on these coefficients, it is the centroid part of the global minimiser of the whole objective —
    for any box size, which therefore does not change the fit.

    **The heading** minimises ``sum_t w_t sin^2(dtheta_t / 2)``, nonlinear because the rotation is
    normalised. The linear start fits ``s`` to ``sin theta_t`` and ``c`` to ``cos theta_t`` by least
    squares (the paper's plain method); damped Gauss–Newton then refines it with the scale gauge fixed
    (``mean_t(s^2 + c^2) = 1``), accepting only steps that lower the objective, so the refined objective
    never exceeds the linear start's. A second start (the unit-norm ``(s, c)`` whose cross product with
    the recorded heading vectors is least, exact for polynomial data) and a third (the constant mean
    heading) are refined too, and the best kept. Every accepted point keeps ``|(s, c)| >= 1e-2`` (with
    ``mean(s^2 + c^2) = 1``) at the samples and three points between each pair: left alone, the normalised
    objective can pull (s, c) through the origin to fake a heading jump (stop-and-go, reversing), and the
    fit would have an undefined heading there. A start that violates the floor is skipped — so when the
    linear start itself passes (near) the origin, the result may exceed its objective: the only exception.
    Headings are unwrapped first. Samples whose yaw is NaN (pedestrians) do not enter the heading term;
    with no yaw at all the heading is the constant 0.

    Data sampled from a trajectory of degree <= ``degree`` is reproduced (to about 1e-9 m at the corners).

    Args:
        times: ``(K,)`` seconds, strictly increasing, ``>= 0`` (t = 0 is the reference time).
        poses: ``(..., K, 3)`` [x, y, yaw]: metres, radians CCW from +x; yaw may be NaN.
        degree: mean degree d in 0..8; needs ``K >= d + 1`` samples.
        extent: optional ``(2,)`` or ``(..., 2)`` [length, width] m; it does not change the minimiser (see
            above) and only enters ``FitInfo.objective``; validated when given.
        weights: optional ``(K,)`` non-negative per-sample weights (default 1).
        scales: optional ``(..., K, C)`` per-sample Laplace scales b > 0 (C = 2 or 4), fitted as
            ``log b`` by least squares with degree ``scale_degree``.
        horizon: T in seconds (default ``times[-1]``); every time must be ``<= T``.
        scale_degree: degree k of the log-scale polynomials.
        refine: run the Gauss–Newton refinement (False keeps the linear start).
        max_iterations: cap on Gauss–Newton iterations per trajectory.
        return_info: also return a :class:`FitInfo`.

    Returns:
        A ``PolyTrajectory`` with batch shape ``(...)`` (and its ``FitInfo`` if asked).

    Raises:
        ValueError: shapes, NaN/inf (yaw NaN excepted), too few samples, non-increasing times, bad weights
            or scales; the message names the argument and index.
    """
    t = _check_times(times)
    pose_arr = as_float_array("poses", poses, min_ndim=2, trailing=(t.shape[0], 3), finite=False)
    if not np.isfinite(pose_arr[..., :2]).all():
        index = first_true_index(~np.isfinite(pose_arr[..., :2]))
        raise ValueError(f"poses{format_index(index)} = {float(pose_arr[index])!r}: expected a finite x, y")
    if np.isinf(pose_arr[..., 2]).any():
        index = first_true_index(np.isinf(pose_arr[..., 2]))
        raise ValueError(f"poses{format_index((*index, 2))}: yaw must be finite or NaN")
    if not isinstance(degree, (int, np.integer)) or isinstance(degree, bool):
        raise TypeError(f"degree: expected an int, got {type(degree).__name__}")
    if not 0 <= degree <= basis.MAX_DEGREE:
        raise ValueError(f"degree = {degree}: expected 0..{basis.MAX_DEGREE}")
    n_samples = t.shape[0]
    if n_samples < degree + 1:
        raise ValueError(f"times: degree {degree} needs at least {degree + 1} samples, got {n_samples}")
    T = float(t[-1]) if horizon is None else as_positive_float("horizon", horizon)
    if not T > 0:
        raise ValueError("times: with a single sample at t = 0, pass horizon= explicitly")
    if t[-1] > T * (1 + 1e-12):
        raise ValueError(f"times[-1] = {float(t[-1])!r} s: expected <= horizon = {T} s")
    w = np.ones(n_samples) if weights is None else as_float_array("weights", weights, shape=(n_samples,))
    if (w < 0).any():
        i = int(np.flatnonzero(w < 0)[0])
        raise ValueError(f"weights[{i}] = {float(w[i])!r}: expected >= 0")
    if np.count_nonzero(w) < degree + 1:
        raise ValueError(f"weights: degree {degree} needs at least {degree + 1} samples with weight > 0")
    batch_shape = pose_arr.shape[:-2]
    if extent is not None:
        ext = as_float_array("extent", extent, trailing=(2,))
        if (ext <= 0).any():
            index = first_true_index(ext <= 0)
            raise ValueError(f"extent{format_index(index)} = {float(ext[index])!r}: expected > 0 (metres)")
        try:
            np.broadcast_to(ext, (*batch_shape, 2))
        except ValueError as exc:
            raise ValueError(f"extent: expected shape (2,) or {(*batch_shape, 2)}, got {ext.shape}") from exc

    design = basis.vandermonde(t / T, degree)
    flat = pose_arr.reshape(-1, n_samples, 3)
    batch = flat.shape[0]

    # Centroid: one weighted lstsq for every series at once; centring keeps the coefficients small.
    origin = flat[:, :, :2].mean(axis=1)  # (B, 2)
    targets = (flat[:, :, :2] - origin[:, None, :]).transpose(1, 0, 2).reshape(n_samples, 2 * batch)
    centroid = _weighted_lstsq(design, targets, w).reshape(degree + 1, batch, 2).transpose(1, 2, 0)
    centroid[:, :, 0] += origin
    residual = design @ centroid.transpose(2, 0, 1).reshape(degree + 1, 2 * batch)
    residual = residual.reshape(n_samples, batch, 2).transpose(1, 0, 2) - flat[:, :, :2]
    centroid_sse = np.einsum("t,btk->b", w, residual**2)

    mean = np.zeros((batch, 4, degree + 1))
    mean[:, :2] = centroid
    heading_linear = np.zeros(batch)
    heading_refined = np.zeros(batch)
    iterations = np.zeros(batch)
    linear_mean = mean.copy()
    for b in range(batch):
        yaw = flat[b, :, 2]
        known = np.isfinite(yaw)
        wb = np.where(known, w, 0.0)
        if np.count_nonzero(wb) == 0:
            mean[b, 3, 0] = linear_mean[b, 3, 0] = 1.0  # no heading information: constant heading 0
            continue
        if known.all():
            theta = np.unwrap(yaw)
        else:  # unwrap across the gaps left by missing yaw
            theta = np.zeros(n_samples)
            theta[known] = np.unwrap(yaw[known])
        if np.count_nonzero(wb) < degree + 1:
            raise ValueError(
                f"poses: series {format_index(np.unravel_index(b, batch_shape))} has a known yaw at only "
                f"{np.count_nonzero(wb)} weighted samples; degree {degree} needs {degree + 1} "
                "(or none at all)"
            )
        # Work in an orthonormal basis of the samples (Q of the power basis): well conditioned at any
        # degree; the power coefficients are recovered with R at the end.
        q, r = np.linalg.qr(design[known])
        th, wk = theta[known], wb[known]
        # the samples and three points inside every gap between them
        tau_k = t[known] / T
        fine = np.concatenate(
            [tau_k, (tau_k[:-1, None] + np.diff(tau_k)[:, None] * np.array([0.25, 0.5, 0.75])).ravel()]
        )
        dense = np.linalg.solve(r.T, basis.vandermonde(fine, degree).T).T  # s, c on the fine grid
        sol = _weighted_lstsq(q, np.stack([np.sin(th), np.cos(th)], axis=1), wk)
        params = _normalise_gauge(np.concatenate([sol[:, 0], sol[:, 1]]), q)
        heading_linear[b] = _heading_cost(params, q, th, wk)
        linear_mean[b, 2] = np.linalg.solve(r, params[: degree + 1])
        linear_mean[b, 3] = np.linalg.solve(r, params[degree + 1 :])
        if refine:
            # starts: the linear one, the cross-product one and the constant mean heading; only those
            # whose heading is defined on the fine grid are refined (the constant one always is)
            mean_dir = np.arctan2(np.sum(wk * np.sin(th)), np.sum(wk * np.cos(th)))
            ones = q.T @ np.ones(q.shape[0])
            starts = [
                params,
                _cross_product_start(q, th, wk),
                _normalise_gauge(np.concatenate([np.sin(mean_dir) * ones, np.cos(mean_dir) * ones]), q),
            ]
            best_cost = np.inf
            for start in starts:
                if _min_norm(start, dense) < HEADING_NORM_FLOOR:
                    continue
                cand, cand_cost, cand_steps = _refine_heading(start, q, th, wk, max_iterations, dense)
                if cand_cost < best_cost:
                    best, best_cost, steps = cand, cand_cost, cand_steps
            params = best
            heading_refined[b] = best_cost
            iterations[b] = steps
        else:
            heading_refined[b] = heading_linear[b]
        mean[b, 2] = np.linalg.solve(r, params[: degree + 1])
        mean[b, 3] = np.linalg.solve(r, params[degree + 1 :])

    log_scale = None
    if scales is not None:
        sc = as_float_array("scales", scales, trailing=(n_samples, None))
        if sc.shape[:-2] != batch_shape or sc.shape[-1] not in (2, 4):
            raise ValueError(
                f"scales: expected shape {(*batch_shape, n_samples, 'C')} with C in (2, 4), got {sc.shape}"
            )
        if (sc <= 0).any():
            index = first_true_index(sc <= 0)
            raise ValueError(f"scales{format_index(index)} = {float(sc[index])!r}: expected > 0")
        if not 0 <= scale_degree <= basis.MAX_DEGREE or n_samples < scale_degree + 1:
            raise ValueError(
                f"scale_degree = {scale_degree}: expected 0..{min(basis.MAX_DEGREE, n_samples - 1)}"
            )
        n_comp = sc.shape[-1]
        flat_sc = np.log(sc.reshape(batch, n_samples, n_comp)).transpose(1, 0, 2).reshape(n_samples, -1)
        ls = _weighted_lstsq(basis.vandermonde(t / T, scale_degree), flat_sc, w)
        log_scale = (
            ls.reshape(scale_degree + 1, batch, n_comp)
            .transpose(1, 2, 0)
            .reshape(*batch_shape, n_comp, scale_degree + 1)
        )

    traj = PolyTrajectory(mean.reshape(*batch_shape, 4, degree + 1), T, log_scale)
    if not return_info:
        return traj
    info = FitInfo(
        centroid_sse=centroid_sse.reshape(batch_shape),
        heading_linear=heading_linear.reshape(batch_shape),
        heading_refined=heading_refined.reshape(batch_shape),
        iterations=iterations.reshape(batch_shape),
        linear=PolyTrajectory(linear_mean.reshape(*batch_shape, 4, degree + 1), T, log_scale),
    )
    return traj, info


def _recorded_corners(poses: NDArrayFloat, extent: NDArrayFloat) -> NDArrayFloat:
    """``(..., K, 4, 2)`` corners of recorded poses ``(..., K, 3)``; NaN yaw → the centroid itself."""
    half = np.broadcast_to(extent, (*poses.shape[:-2], 2)) / 2.0
    body = CORNER_SIGNS * half[..., None, None, :]
    yaw = poses[..., 2]
    known = np.isfinite(yaw)
    cos, sin = np.cos(np.where(known, yaw, 0.0)), np.sin(np.where(known, yaw, 0.0))
    bx, by = body[..., 0], body[..., 1]
    x = poses[..., 0, None] + cos[..., None] * bx - sin[..., None] * by
    y = poses[..., 1, None] + sin[..., None] * bx + cos[..., None] * by
    return np.stack([x, y], axis=-1)


def corner_errors(
    traj: PolyTrajectory, times: ArrayLike, poses: ArrayLike, extent: ArrayLike
) -> NDArrayFloat:
    """``(..., K, 4)`` metres: distance between each fitted and recorded corner.

    Samples whose recorded yaw is NaN (heading not observed) count the centroid distance instead.

    Args:
        traj: batch shape ``(...)``.
        times: ``(K,)`` seconds.
        poses: ``(..., K, 3)`` recorded [x, y, yaw].
        extent: ``(2,)`` or ``(..., 2)`` [length, width] m.
    """
    t = _check_times(times)
    pose_arr = as_float_array("poses", poses, trailing=(t.shape[0], 3), finite=False)
    if not np.isfinite(pose_arr[..., :2]).all():
        index = first_true_index(~np.isfinite(pose_arr[..., :2]))
        raise ValueError(f"poses{format_index(index)}: expected a finite x, y")
    ext = as_float_array("extent", extent, trailing=(2,))
    fitted = traj.corners(t, ext)
    recorded = _recorded_corners(pose_arr, ext)
    err = np.linalg.norm(fitted - recorded, axis=-1)
    centre = np.linalg.norm(traj.values(t)[..., :2] - pose_arr[..., :2], axis=-1)
    return np.asarray(
        np.where(np.isfinite(pose_arr[..., 2])[..., None], err, centre[..., None]), dtype=np.float64
    )


def max_corner_error(
    traj: PolyTrajectory, times: ArrayLike, poses: ArrayLike, extent: ArrayLike
) -> NDArrayFloat:
    """``(...)`` metres: the paper's metric, the largest corner distance over all corners and samples.

    It bounds how far any point of the fitted box strays from the recorded box, hence what a collision
    check on the fit can be wrong by. Arguments as in :func:`corner_errors`.
    """
    return np.asarray(corner_errors(traj, times, poses, extent).max(axis=(-1, -2)))
