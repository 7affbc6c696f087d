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
from polycheck._typing import ArrayLike, NDArrayFloat, NDArrayInt
from polycheck._validation import as_float_array, as_positive_float, first_true_index, format_index
from polycheck.deadline import Deadline
from polycheck.trajectory import CORNER_SIGNS, PolyTrajectory


@dataclass(frozen=True)
class FitInfo:
    """Diagnostics of one :func:`fit` call; arrays have the batch shape ``(...)`` of the poses.

    Attributes:
        centroid_sse: ``(...)`` m^2, ``sum_t w_t |delta c_t|^2`` at the optimum (shared by both rows below).
        heading_linear: ``(...)`` ``sum_t w_t sin^2(delta theta_t / 2)`` of the linear start.
        heading_refined: ``(...)`` the same after refinement (never larger than ``heading_linear``).
        iterations: ``(...)`` accepted refinement steps of the start kept.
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


#: The refinement keeps |(s, c)| above this (with mean(s^2 + c^2) = 1 over the samples) at the samples and
#: three points between each pair: a fit whose (s, c) passes through the origin has an undefined heading.
HEADING_NORM_FLOOR = 1e-2

# The trial steps of one refinement iteration (see _refine_headings). Gauss–Newton steps at these dampings,
# relative to the largest eigenvalue, a decade apart (0: the pseudo-inverse, eigenvalues below _TRUNCATION
# of the largest left out): together they follow the Levenberg–Marquardt path closely enough that one
# iteration finds about the best step along it. With dampings 1e4 apart the refinement crawled for hundreds
# of iterations wherever the objective is ill-conditioned (a near-zero of (s, c) deepening).
_DAMPINGS = (0.0, *(10.0**k for k in range(-8, 1)))
_TRUNCATION = 1e-12
# Multiples of the last accepted move: where the steps shrink along a curved valley, a longer one often helps.
_EXTRAPOLATIONS = (2.0, 8.0)
# Steps along the floor, tried when the lowest |(s, c)| is below _FLOOR_MARGIN x the floor: the optimum
# often sits on it, where every free step runs into it.
_FLOOR_DAMPINGS = _DAMPINGS
_FLOOR_MARGIN = 1.5
# the floor steps aim this fraction above the floor, so that rounding cannot put them below it
_FLOOR_AIM = 1.0 + 1e-9
# a refinement stops when an accepted step lowers the objective by no more than this fraction
_CONVERGED = 1e-10
# At most this many points (or samples) go into one BLAS call: OpenBLAS runs larger products on several
# threads, which on a shared machine made a 10,000-sample fit ten times slower than on one.
_BLOCK = 512
# Series are refined in chunks of at most this many samples x starts (about 1 KB each, in the trial
# arrays), so that large batches and long series stay within tens of MB.
_CHUNK_SAMPLES = 2**15


def _values(params: NDArrayFloat, basis_t: NDArrayFloat) -> tuple[NDArrayFloat, NDArrayFloat]:
    """``s`` and ``c`` of ``params (A, G, 2D)`` at the points of ``basis_t (D, N)``: two ``(A, G, N)``.

    A stacked product, one BLAS call per leading index: a single matrix product rounds a row differently
    with the number of rows, and a series' fit must not depend on its batch. Long grids go in blocks.
    """
    size, n_points = basis_t.shape
    if n_points <= _BLOCK:
        return np.matmul(params[..., :size], basis_t), np.matmul(params[..., size:], basis_t)
    s = np.empty((*params.shape[:-1], n_points))
    c = np.empty((*params.shape[:-1], n_points))
    for lo in range(0, n_points, _BLOCK):
        block = basis_t[:, lo : lo + _BLOCK]
        s[..., lo : lo + _BLOCK] = np.matmul(params[..., :size], block)
        c[..., lo : lo + _BLOCK] = np.matmul(params[..., size:], block)
    return s, c


def _contract(weights: NDArrayFloat, basis_rows: NDArrayFloat) -> NDArrayFloat:
    """``(A, R, M)`` sums ``sum_t weights[a, r, t] basis_rows[t, m]``, stacked, blocked as in ``_values``."""
    total = np.matmul(weights[..., :_BLOCK], basis_rows[:_BLOCK])
    for lo in range(_BLOCK, basis_rows.shape[0], _BLOCK):
        total += np.matmul(weights[..., lo : lo + _BLOCK], basis_rows[lo : lo + _BLOCK])
    return np.asarray(total)


def _heading_costs(
    s: NDArrayFloat, c: NDArrayFloat, sin_t: NDArrayFloat, cos_t: NDArrayFloat, w: NDArrayFloat
) -> NDArrayFloat:
    """``sum_t w_t sin^2(delta theta_t / 2)`` along the last axis, between ``atan2(s, c)`` and ``theta``.

    ``sin^2(delta / 2) = (1 - cos delta) / 2 = |(s, c) / |(s, c)| - (sin theta, cos theta)|^2 / 4``: a
    difference of unit vectors, which keeps small errors accurate (no cancellation, no arctan). A point
    with ``(s, c) = 0`` gives NaN (see ``_start_costs``; a trial with one is below the floor anyway).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / np.sqrt(s * s + c * c)
    ds = s * inverse - sin_t
    dc = c * inverse - cos_t
    return np.asarray(np.sum(w * (ds * ds + dc * dc), axis=-1) * 0.25)


def _start_costs(
    params: NDArrayFloat, q_t: NDArrayFloat, sin_t: NDArrayFloat, cos_t: NDArrayFloat, w: NDArrayFloat
) -> NDArrayFloat:
    """``(P,)`` objectives of ``params (P, 2D)``; ``(s, c) = 0`` counts as heading 0, as ``atan2(0, 0)``."""
    s, c = (v[:, 0] for v in _values(params[:, None, :], q_t))
    return _heading_costs(s, np.where((s == 0) & (c == 0), 1.0, c), sin_t, cos_t, w)


def _normalise_gauge(params: NDArrayFloat, count: int) -> NDArrayFloat:
    """Scale ``(s, c)`` to ``mean_t(s^2 + c^2) = 1`` over ``count`` samples (the objective ignores the scale).

    In an orthonormal basis of the samples that is ``|params|^2 = count``.
    """
    norm = np.sqrt(np.sum(params * params, axis=-1, keepdims=True))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(norm > 0, params * (np.sqrt(count) / norm), params)


def _cross_product_starts(
    q: NDArrayFloat, sin_t: NDArrayFloat, cos_t: NDArrayFloat, w: NDArrayFloat
) -> NDArrayFloat:
    """``(B, 2D)`` starts: unit-norm ``(s, c)`` least in ``sum_t w_t (s_t cos theta_t - c_t sin theta_t)^2``.

    The residual is ``|(s, c)| sin(delta theta)``, linear in the coefficients, and zero for data sampled
    from a polynomial trajectory, which it recovers exactly even where ``(s, c)`` passes near the origin
    and the plain start (fitting unit-norm ``sin, cos``) is poor. When the data need a lower degree, the
    null space holds every ``q(tau) (s, c)``; the member most aligned with the recorded headings is taken.
    The singular vectors come from the ``2D x 2D`` R of a QR of each ``(n, 2D)`` system: O(n D^2) time and
    memory, where a full SVD of the system would build an ``n x n`` U (800 MB for 10,000 samples).
    """
    count, size = q.shape
    system = np.concatenate([cos_t[..., None] * q, -sin_t[..., None] * q], axis=-1) * np.sqrt(w)[:, None]
    _, sigma, vt = np.linalg.svd(np.linalg.qr(system, mode="r"), full_matrices=True)
    sigma = np.concatenate([sigma, np.zeros((len(sigma), 2 * size - sigma.shape[1]))], axis=1)
    null = sigma <= np.maximum(sigma[:, :1] * 1e-10, sigma[:, -1:])  # (B, 2D): rows of vt, one at least
    align = _contract(np.stack([w * sin_t, w * cos_t], axis=1), q).reshape(-1, 2 * size)
    coef = np.where(null, np.matmul(vt, align[:, :, None])[:, :, 0], 0.0)
    direction = np.matmul(coef[:, None, :], vt)[:, 0]  # the projection of align onto the null space
    norm = np.sqrt(np.sum(direction * direction, axis=1, keepdims=True))
    first = vt[np.arange(len(vt)), np.argmax(null, axis=1)]
    with np.errstate(divide="ignore", invalid="ignore"):
        params = np.where(norm > 0, direction / norm, first)
    s, c = (v[:, 0] for v in _values(params[:, None, :], np.ascontiguousarray(q.T)))
    agree = np.sum(w * (sin_t * s + cos_t * c), axis=1)
    return _normalise_gauge(np.where(agree[:, None] < 0, -params, params), count)


def _refine_headings(
    params: NDArrayFloat,
    q: NDArrayFloat,
    dense: NDArrayFloat,
    sin_t: NDArrayFloat,
    cos_t: NDArrayFloat,
    w: NDArrayFloat,
    max_iterations: int,
    deadline: Deadline | None = None,
) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat]:
    """Refine the starts ``params (P, 2D)``, all at once, to lower ``sum_t w_t sin^2(delta theta_t / 2)``.

    The starts share ``q (n, D)``, an orthonormal basis of the samples (the Q of a QR of the power basis:
    in the power basis itself the Jacobian's condition number reaches 1e11 at degree 8), the weights
    ``w (n,)`` and ``dense (F, D)``, that basis at the points where the floor is kept; ``sin_t, cos_t (P, n)``
    are each start's recorded headings. Returns the refined ``params``, their objectives and the number of
    accepted steps, ``(P,)`` each.

    The objective is invariant to multiplying ``(s, c)`` by any positive function, so the scale is fixed
    (``|params|^2 = n``, i.e. ``mean(s^2 + c^2) = 1``) and steps are taken in the tangent space of that
    sphere. Each iteration tries, for every start still running, a set of steps and keeps the best:

    - Gauss–Newton steps on ``r_t = sqrt(w_t) sin(delta theta_t / 2)`` at ``_DAMPINGS``, from one
      eigendecomposition of the projected Gauss–Newton matrix. An undamped step can run far along
      near-null directions (the multipliers ``1 + a tau`` when the data need a lower degree) and flip the
      heading; a large damping crawls in directions that do matter; the best of the grid does neither.
    - ``_EXTRAPOLATIONS`` times the last accepted move.
    - Near the floor, the same along it: the lowest ``|(s, c)|`` on the dense grid is held on the floor
      to first order, with the floor's curvature in the Lagrangian, then put back on it exactly.

    A step is accepted only when it lowers the objective, so the result never exceeds the start, and only
    when ``|(s, c)|`` stays above ``HEADING_NORM_FLOOR`` on the dense grid (the floor is relaxed to half the
    start's minimum if the start is already below). Without that, a stop-and-go window can pull (s, c)
    through the origin to fake a heading jump. A start stops when a step gains no more than
    ``_CONVERGED`` of its objective, when no step helps, or after ``max_iterations`` iterations.
    """
    count, size = q.shape
    dim = 2 * size
    q_t = np.ascontiguousarray(q.T)
    dense_t = np.ascontiguousarray(dense.T)
    products = (q[:, :, None] * q[:, None, :]).reshape(count, size * size)  # q_t q_t^T, for the GN matrix
    identity = np.eye(dim)
    params = params.copy()
    previous = params.copy()
    cost = _start_costs(params, q_t, sin_t, cos_t, w)
    ds, dc = (v[:, 0] for v in _values(params[:, None, :], dense_t))
    norms2 = ds * ds + dc * dc
    lowest_at = np.argmin(norms2, axis=1)  # where |(s, c)| is lowest on the dense grid, and its value
    lowest = np.sqrt(norms2[np.arange(len(params)), lowest_at])
    floor = np.minimum(HEADING_NORM_FLOOR, 0.5 * lowest)
    accepted = np.zeros(len(params))
    active = np.flatnonzero(cost > 1e-30)
    for _ in range(max_iterations):
        if active.size == 0:
            break
        if deadline is not None:
            deadline.check("the fit")
        n_active = active.size
        p, st, ct, fl = params[active], sin_t[active], cos_t[active], floor[active]
        s, c = (v[:, 0] for v in _values(p[:, None, :], q_t))
        n2 = s * s + c * c
        r = np.sqrt(n2)
        x = s * ct - c * st  # r sin(delta)
        k1 = w * 0.5 * x / (r * n2)  # d/d phi of sin^2(delta / 2) over |(s, c)|^2
        grad = _contract(np.stack([k1 * c, -k1 * s], axis=1), q).reshape(n_active, dim)
        kg = w * 0.25 * (1.0 + (s * st + c * ct) / r) / (n2 * n2)  # w cos^2(delta / 2) / (2 |(s, c)|^4)
        blocks = _contract(np.stack([kg * c * c, -kg * s * c, kg * s * s], axis=1), products)
        blocks = blocks.reshape(n_active, 3, size, size)
        gauss_newton = np.empty((n_active, dim, dim))
        gauss_newton[:, :size, :size] = blocks[:, 0]
        gauss_newton[:, :size, size:] = blocks[:, 1]
        gauss_newton[:, size:, :size] = blocks[:, 1].transpose(0, 2, 1)
        gauss_newton[:, size:, size:] = blocks[:, 2]
        u = p / np.sqrt(np.sum(p * p, axis=1, keepdims=True))
        tangent = identity - u[:, :, None] * u[:, None, :]
        moves = (p - previous[active])[:, None, :] * np.array(_EXTRAPOLATIONS)[:, None]
        steps = np.concatenate([_damped_steps(gauss_newton, grad, tangent, _DAMPINGS), moves], axis=1)
        trials = _normalise_gauge(p[:, None, :] + steps, count)
        costs = _trial_costs(trials, q_t, st, ct, w)
        near = np.flatnonzero(lowest[active] < _FLOOR_MARGIN * fl)
        if near.size:  # their floor steps join the trials; the other rows get padding that never wins
            e = dense[lowest_at[active[near]]]
            along = _floor_steps(p[near], gauss_newton[near], grad[near], tangent[near], e, fl[near], count)
            extra = np.zeros((n_active, *along.shape[1:]))
            extra[near] = _normalise_gauge(p[near, None, :] + along, count)
            extra_costs = np.full((n_active, along.shape[1]), np.inf)
            extra_costs[near] = _trial_costs(extra[near], q_t, st[near], ct[near], w)
            trials = np.concatenate([trials, extra], axis=1)
            costs = np.concatenate([costs, extra_costs], axis=1)
        pick, low, at = _best_feasible(trials, costs, cost[active], dense_t, dense[lowest_at[active]], fl)
        rows = np.flatnonzero(pick >= 0)
        idx, chosen = active[rows], pick[rows]
        best = costs[rows, chosen]
        converged = cost[idx] - best <= _CONVERGED * cost[idx]
        previous[idx] = params[idx]
        params[idx] = trials[rows, chosen]
        cost[idx] = best
        lowest[idx], lowest_at[idx] = low[rows], at[rows]
        accepted[idx] += 1
        active = idx[~converged & (best > 1e-30)]
    return params, cost, accepted


def _damped_steps(
    matrix: NDArrayFloat, grad: NDArrayFloat, projection: NDArrayFloat, dampings: tuple[float, ...]
) -> NDArrayFloat:
    """``(A, G, 2D)`` steps ``-(P M P + m lambda_max)^+ P g`` for each damping ``m``, ``P = projection``.

    ``M (A, 2D, 2D)`` is positive semi-definite; ``m = 0`` is the pseudo-inverse without the eigenvalues
    below ``_TRUNCATION x lambda_max`` (the projected-out directions among them).
    """
    lam, vec = np.linalg.eigh(np.matmul(np.matmul(projection, matrix), projection))
    lam = np.maximum(lam, 0.0)[:, None, :]
    gamma = np.matmul(np.matmul(projection, grad[:, :, None])[:, None, :, 0], vec)  # in the eigenbasis
    top = lam[:, :, -1:]
    m = np.array(dampings)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        shifted = lam + m * top
        gains = np.where(((m > 0) | (lam > _TRUNCATION * top)) & (shifted > 0), 1.0 / shifted, 0.0)
    steps = -np.matmul(gains * gamma, vec.transpose(0, 2, 1))
    return np.asarray(np.matmul(steps, projection))  # projection is symmetric


def _floor_steps(
    p: NDArrayFloat,
    gauss_newton: NDArrayFloat,
    grad: NDArrayFloat,
    tangent: NDArrayFloat,
    e: NDArrayFloat,
    floor: NDArrayFloat,
    count: int,
) -> NDArrayFloat:
    """``(A, G, 2D)`` Gauss–Newton steps from ``p (A, 2D)`` keeping ``|(s, c)|`` at ``e (A, D)`` on the floor.

    ``e`` is the basis at the lowest point. The constraint ``g(p) = |(e . p_s, e . p_c)|^2 - floor^2
    |p|^2 / n`` (zero on the gauge sphere exactly at the floor) is held to first order: steps are taken in
    the tangent space of both, at ``_FLOOR_DAMPINGS``, with the constraint's curvature, weighted by its
    least-squares multiplier, in the Lagrangian. Each step is then moved along the constraint's gradient
    until ``g`` is zero again (``g`` is quadratic in ``p``, so that is a root of a quadratic).
    """
    size = e.shape[1]
    aim2 = (floor * _FLOOR_AIM) ** 2 / count
    es, ec = np.sum(e * p[:, :size], axis=1), np.sum(e * p[:, size:], axis=1)
    normal = 2.0 * np.concatenate([e * es[:, None], e * ec[:, None]], axis=1) - 2.0 * aim2[:, None] * p
    normal = np.matmul(tangent, normal[:, :, None])[:, :, 0]
    length = np.sqrt(np.sum(normal * normal, axis=1, keepdims=True))
    with np.errstate(divide="ignore", invalid="ignore"):
        unit = np.where(length > 0, normal / length, 0.0)
        multiplier = np.sum(grad * normal, axis=1) / length[:, 0] ** 2
    multiplier = np.where(np.isfinite(multiplier), np.maximum(multiplier, 0.0), 0.0)
    outer = e[:, :, None] * e[:, None, :]
    curvature = np.zeros_like(gauss_newton)
    curvature[:, :size, :size] = outer
    curvature[:, size:, size:] = outer
    curvature = 2.0 * curvature - 2.0 * aim2[:, None, None] * np.eye(2 * size)
    lagrangian = gauss_newton - multiplier[:, None, None] * curvature
    along = tangent - unit[:, :, None] * unit[:, None, :]
    steps = _damped_steps(lagrangian, grad, along, _FLOOR_DAMPINGS)
    # back onto the floor: g(p + step + delta unit) = qa delta^2 + qb delta + qc = 0, the root nearer 0
    moved = p[:, None, :] + steps
    ms = np.sum(moved[..., :size] * e[:, None, :], axis=2)
    mc = np.sum(moved[..., size:] * e[:, None, :], axis=2)
    us = np.sum(unit[:, :size] * e, axis=1)[:, None]
    uc = np.sum(unit[:, size:] * e, axis=1)[:, None]
    k = aim2[:, None]
    qa = us * us + uc * uc - k * np.sum(unit * unit, axis=1)[:, None]
    qb = 2.0 * (ms * us + mc * uc - k * np.sum(moved * unit[:, None, :], axis=2))
    qc = ms * ms + mc * mc - k * np.sum(moved * moved, axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = qb * qb - 4.0 * qa * qc
        root = np.sqrt(np.maximum(disc, 0.0))
        stable = -0.5 * (qb + np.where(qb >= 0, root, -root))  # the two roots without cancellation
        first, second = stable / qa, qc / stable
        delta = np.where(np.abs(first) < np.abs(second), first, second)
    delta = np.where((disc >= 0) & np.isfinite(delta), delta, 0.0)  # no root: leave it to the floor check
    return np.asarray(steps + delta[:, :, None] * unit[:, None, :])


def _trial_costs(
    trials: NDArrayFloat, q_t: NDArrayFloat, sin_t: NDArrayFloat, cos_t: NDArrayFloat, w: NDArrayFloat
) -> NDArrayFloat:
    """``(A, G)`` objectives of ``trials (A, G, 2D)`` for the headings ``sin_t, cos_t (A, n)``."""
    s, c = _values(trials, q_t)
    return _heading_costs(s, c, sin_t[:, None, :], cos_t[:, None, :], w)


def _best_feasible(
    trials: NDArrayFloat,
    costs: NDArrayFloat,
    current: NDArrayFloat,
    dense_t: NDArrayFloat,
    e: NDArrayFloat,
    floor: NDArrayFloat,
) -> tuple[NDArrayInt, NDArrayFloat, NDArrayInt]:
    """For each row of ``trials (A, G, 2D)``, the cheapest trial below ``current`` that keeps the floor.

    Returns its index (-1: none), its lowest ``|(s, c)|`` on the dense grid and where that is, ``(A,)``
    each. Trials are checked on the grid (four points per sample) in order of cost, stopping at the first
    that passes; those already below the floor at the current lowest point ``e (A, D)``, where most
    failures happen, are set aside first, at the cost of one point.
    """
    n_rows = len(trials)
    size = e.shape[1]
    es = np.sum(trials[..., :size] * e[:, None, :], axis=2)
    ec = np.sum(trials[..., size:] * e[:, None, :], axis=2)
    costs = np.where(es * es + ec * ec >= floor[:, None] ** 2, costs, np.inf)
    order = np.argsort(costs, axis=1, kind="stable")  # ties: the earlier trial
    pick = np.full(n_rows, -1)
    low = np.zeros(n_rows)
    at = np.zeros(n_rows, dtype=np.int64)
    open_rows = np.arange(n_rows)
    for k in range(costs.shape[1]):
        cand = order[open_rows, k]
        hopeful = costs[open_rows, cand] < current[open_rows]  # also drops NaN and inf
        open_rows, cand = open_rows[hopeful], cand[hopeful]
        if open_rows.size == 0:
            break
        s, c = (v[:, 0] for v in _values(trials[open_rows, cand][:, None, :], dense_t))
        norms2 = s * s + c * c
        where = np.argmin(norms2, axis=1)
        lowest = np.sqrt(norms2[np.arange(len(where)), where])
        ok = lowest >= floor[open_rows]
        pick[open_rows[ok]], low[open_rows[ok]], at[open_rows[ok]] = cand[ok], lowest[ok], where[ok]
        open_rows = open_rows[~ok]
    return pick, low, at


def _fit_headings(
    tau: NDArrayFloat,
    yaw: NDArrayFloat,
    w: NDArrayFloat,
    degree: int,
    batch_shape: tuple[int, ...],
    refine: bool,
    max_iterations: int,
    deadline: Deadline | None = None,
) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat, NDArrayFloat, NDArrayFloat]:
    """The heading part of :func:`fit` for ``yaw (B, K)`` (NaN: unknown) at normalised times ``tau (K,)``.

    Returns the power coefficients ``(B, 2, D)`` of ``s, c`` after refinement and of the linear start,
    then ``(B,)`` the objectives of both and the accepted steps. Series are grouped by which samples have a
    yaw (a group shares its orthonormal basis and dense grid) and refined in chunks, all starts of a chunk
    together.
    """
    batch = yaw.shape[0]
    size = degree + 1
    design = basis.vandermonde(tau, degree)
    known = np.isfinite(yaw)
    weighted = np.count_nonzero(known & (w > 0), axis=1)
    short = np.flatnonzero((weighted > 0) & (weighted < size))
    if short.size:
        b = int(short[0])
        raise ValueError(
            f"poses: series {format_index(np.unravel_index(b, batch_shape))} has a known yaw at only "
            f"{weighted[b]} weighted samples; degree {degree} needs {size} (or none at all)"
        )
    refined = np.zeros((batch, 2, size))
    refined[:, 1, 0] = 1.0  # no heading information: constant heading 0
    linear = refined.copy()
    heading_linear, heading_refined, iterations = np.zeros(batch), np.zeros(batch), np.zeros(batch)
    fitted = np.flatnonzero(weighted > 0)
    if fitted.size == 0:
        return refined, linear, heading_linear, heading_refined, iterations
    masks, group = np.unique(known[fitted], axis=0, return_inverse=True)
    for g, mask in enumerate(masks):
        members = fitted[group.reshape(-1) == g]
        count = int(np.count_nonzero(mask))
        # Work in an orthonormal basis of the samples (Q of the power basis): well conditioned at any
        # degree; the power coefficients are recovered with R at the end.
        q, r = np.linalg.qr(design[mask])
        q_t = np.ascontiguousarray(q.T)
        wk = w[mask]
        # the samples and three points inside every gap between them
        tau_k = tau[mask]
        fine = np.concatenate(
            [tau_k, (tau_k[:-1, None] + np.diff(tau_k)[:, None] * np.array([0.25, 0.5, 0.75])).ravel()]
        )
        dense = np.linalg.solve(r.T, basis.vandermonde(fine, degree).T).T  # s, c on the fine grid
        dense_t = np.ascontiguousarray(dense.T)
        # the linear start's weighted least squares (as lstsq solves it), one pseudo-inverse per group
        root = np.sqrt(wk)
        u, sv, vt = np.linalg.svd(q * root[:, None], full_matrices=False)
        keep = sv > np.finfo(np.float64).eps * max(count, size) * sv[0]
        inverse = np.where(keep, 1.0 / np.where(keep, sv, 1.0), 0.0)
        pinv_t = np.ascontiguousarray(((vt.T * inverse) @ u.T * root).T)  # (n, D)
        ones = q.sum(axis=0)  # the constant 1 in the basis
        per_chunk = max(1, _CHUNK_SAMPLES // (3 * count))
        for lo in range(0, len(members), per_chunk):
            chunk = members[lo : lo + per_chunk]
            n_chunk = len(chunk)
            theta = np.unwrap(yaw[np.ix_(chunk, np.flatnonzero(mask))], axis=1)  # across gaps in the yaw
            sin_t, cos_t = np.sin(theta), np.cos(theta)
            params = _contract(np.stack([sin_t, cos_t], axis=1), pinv_t).reshape(n_chunk, 2 * size)
            params = _normalise_gauge(params, count)
            heading_linear[chunk] = _start_costs(params, q_t, sin_t, cos_t, wk)
            linear[chunk] = _power_coefficients(r, params)
            if refine:
                # starts: the linear one, the cross-product one and the constant mean heading; only those
                # whose heading is defined on the fine grid are refined (the constant one always is)
                mean_dir = np.arctan2(np.sum(wk * sin_t, axis=1), np.sum(wk * cos_t, axis=1))
                constant = np.concatenate(
                    [np.sin(mean_dir)[:, None] * ones, np.cos(mean_dir)[:, None] * ones], 1
                )
                starts = np.stack(
                    [params, _cross_product_starts(q, sin_t, cos_t, wk), _normalise_gauge(constant, count)], 1
                ).reshape(3 * n_chunk, 2 * size)
                s, c = (v[:, 0] for v in _values(starts[:, None, :], dense_t))
                usable = np.sqrt(np.min(s * s + c * c, axis=1)) >= HEADING_NORM_FLOOR
                costs, steps = np.full(3 * n_chunk, np.inf), np.zeros(3 * n_chunk)
                starts[usable], costs[usable], steps[usable] = _refine_headings(
                    starts[usable],
                    q,
                    dense,
                    np.repeat(sin_t, 3, axis=0)[usable],
                    np.repeat(cos_t, 3, axis=0)[usable],
                    wk,
                    max_iterations,
                    deadline,
                )
                best = np.arange(n_chunk) * 3 + np.argmin(costs.reshape(n_chunk, 3), axis=1)  # ties: first
                params = starts[best]
                heading_refined[chunk] = costs[best]
                iterations[chunk] = steps[best]
            else:
                heading_refined[chunk] = heading_linear[chunk]
            refined[chunk] = _power_coefficients(r, params)
    return refined, linear, heading_linear, heading_refined, iterations


def _power_coefficients(r: NDArrayFloat, params: NDArrayFloat) -> NDArrayFloat:
    """``(B, 2, D)`` power-basis coefficients of ``s, c`` from ``params (B, 2D)`` in the Q of ``Q R``."""
    n, size = len(params), r.shape[0]
    sol = np.linalg.solve(np.broadcast_to(r, (n, size, size)), params.reshape(n, 2, size).transpose(0, 2, 1))
    return np.asarray(sol.transpose(0, 2, 1))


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
    deadline: Deadline | None = ...,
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
    deadline: Deadline | None = ...,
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
    deadline: Deadline | None = None,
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
    squares (the paper's plain method); damped Gauss–Newton (Levenberg–Marquardt) then refines it with the
    scale gauge fixed (``mean_t(s^2 + c^2) = 1``), accepting only steps that lower the objective, so the
    refined objective never exceeds the linear start's. Each iteration tries the Gauss–Newton step at
    dampings a decade apart, longer repeats of the last move and, where ``(s, c)`` is near the floor
    below, steps along the floor, and keeps the best (see ``_refine_headings``). A second start (the
    unit-norm ``(s, c)`` whose cross product with the recorded heading vectors is least, exact for
    polynomial data) and a third (the constant mean heading) are refined too, and the best kept. Every
    accepted point keeps ``|(s, c)| >= 1e-2`` (with ``mean(s^2 + c^2) = 1``) at the samples and three
    points between each pair: left alone, the normalised objective can pull (s, c) through the origin to
    fake a heading jump (stop-and-go, reversing), and the fit would have an undefined heading there. A
    start that violates the floor is skipped — so when the linear start itself passes (near) the origin,
    the result may exceed its objective: the only exception. Headings are unwrapped first. Samples whose
    yaw is NaN (pedestrians) do not enter the heading term; with no yaw at all the heading is the
    constant 0.

    The refinement is local. Where the data need more than the degree gives (noise, a turn the degree
    cannot follow), the objective has many local minima, most with ``(s, c)`` bent close to the floor
    somewhere to sharpen a heading change, and slow valleys between them: a refinement may stop at the
    ``max_iterations`` cap before it settles, and which minimum it reaches depends on its path. Where the
    data are consistent with the degree and keep clear of the floor, it finds the optimum.

    All series of a batch, and all their starts, are refined together with stacked linear algebra, in
    chunks of bounded size; the work is linear in samples x series x iterations. Every step is computed per
    series, so a series' fit does not depend on the batch it is in.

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
        refine: run the refinement (False keeps the linear start).
        max_iterations: cap on refinement iterations per trajectory (each tries 12 to 22 steps).
        return_info: also return a :class:`FitInfo`.
        deadline: optional :class:`polycheck.deadline.Deadline`, checked every refinement iteration
            (raises :class:`~polycheck.errors.DeadlineExceeded` / ``Cancelled``).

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
    linear_mean = mean.copy()
    headings = _fit_headings(t / T, flat[:, :, 2], w, degree, batch_shape, refine, max_iterations, deadline)
    mean[:, 2:], linear_mean[:, 2:], heading_linear, heading_refined, iterations = headings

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
