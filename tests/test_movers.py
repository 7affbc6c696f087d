"""The motion table shared by ``Predictions`` and ``EgoPlans`` (``polycheck.movers``).

Two kinds of test: every row keeps its motion through ``take`` / ``padded`` / ``stack`` (the operations
``select`` and ``concat`` are made of), held to the rows' own ``pose`` on random tables; and no module
reaches into the private state of ``Predictions`` / ``EgoPlans`` (they publish ``movers``, ``derived`` and
read-only properties instead).
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from polycheck.movers import POLY, WAYPOINTS, Movers
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import Circle

ROOT = Path(__file__).resolve().parents[1]


def random_movers(seed: int, batch: tuple[int, ...], size: int, n_points: int) -> Movers:
    """Rows of both kinds: random polynomials (horizon 2-8 s) and random waypoint lists (1..n_points)."""
    rng = np.random.default_rng(seed)
    mean = rng.normal(size=(*batch, 4, size))
    mean[..., 3, 0] += 3.0  # |(s, c)| away from 0
    poly = Movers.polynomials(mean, rng.uniform(2.0, 8.0, size=batch), n_points)
    count = rng.integers(1, n_points + 1, size=batch) if n_points else np.ones(batch, dtype=np.int64)
    k = max(n_points, 1)
    times = np.cumsum(rng.uniform(0.1, 1.0, size=(*batch, k)), axis=-1)
    poses = rng.normal(size=(*batch, k, 3))
    last = np.minimum(np.arange(k), (count - 1)[..., None])  # pad by repeating the last waypoint
    times = np.take_along_axis(times, last, axis=-1)
    poses = np.take_along_axis(poses, last[..., None], axis=-2)
    wp = Movers.waypoints(times, poses, count)
    if n_points == 0:
        return poly
    pick = rng.random(batch) < 0.5
    take = {}
    for name in ("kind", "poly_horizon", "wp_count", "start", "end"):
        take[name] = np.where(pick, getattr(wp, name), getattr(poly, name))
    big = wp.padded(batch, size, n_points)  # waypoint rows with `size` (zero) coefficients
    take["mean"] = np.where(pick[..., None, None], big.mean, poly.mean)
    take["wp_times"] = np.where(pick[..., None], wp.wp_times, poly.wp_times)
    take["wp_poses"] = np.where(pick[..., None, None], wp.wp_poses, poly.wp_poses)
    return Movers(**take)


def row_poses(mv: Movers, index: tuple[int, ...]) -> np.ndarray:
    """``(8, 3)`` poses of one row at 8 instants across its validity."""
    lo, hi = float(mv.start[index]), float(mv.end[index])
    return np.asarray(mv.trajectory(index).pose(np.linspace(lo, hi, 8)))


def assert_same_row(a: Movers, ia: tuple[int, ...], b: Movers, ib: tuple[int, ...]) -> None:
    assert a.kind[ia] == b.kind[ib]
    assert a.start[ia] == b.start[ib] and a.end[ia] == b.end[ib]
    if a.kind[ia] == WAYPOINTS:
        assert a.wp_count[ia] == b.wp_count[ib]
    np.testing.assert_allclose(row_poses(a, ia), row_poses(b, ib), rtol=0, atol=1e-12)


tables = st.tuples(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 3), st.integers(1, 5))


@settings(max_examples=60, deadline=None)
@given(st.lists(tables, min_size=1, max_size=3), st.integers(1, 9), st.integers(0, 7))
def test_stack_keeps_every_row(specs: list[tuple[int, int, int, int]], size_hi: int, pts: int) -> None:
    parts = [
        random_movers(seed, (rows, modes), min(size, size_hi), max(pts, 1))
        for seed, rows, modes, size in specs
    ]
    n_modes = max(p.kind.shape[1] for p in parts)
    stacked = Movers.stack(parts, (n_modes,))
    assert stacked.kind.shape == (sum(p.kind.shape[0] for p in parts), n_modes)
    row = 0
    for p in parts:
        for a in range(p.kind.shape[0]):
            for m in range(n_modes):
                if m < p.kind.shape[1]:
                    assert_same_row(p, (a, m), stacked, (row + a, m))
                else:  # a padding mode: an empty polynomial row with a valid heading
                    assert stacked.kind[row + a, m] == POLY
                    assert stacked.end[row + a, m] == 0.0 and stacked.mean[row + a, m, 3, 0] == 1.0
        row += p.kind.shape[0]


@settings(max_examples=40, deadline=None)
@given(tables)
def test_take_and_flat_keep_every_row(spec: tuple[int, int, int, int]) -> None:
    seed, rows, modes, size = spec
    mv = random_movers(seed, (rows, modes), size, 4)
    order = np.random.default_rng(seed).permutation(rows)
    taken, flat = mv.take(order), mv.flat()
    for i, a in enumerate(order):
        for m in range(modes):
            assert_same_row(mv, (int(a), m), taken, (i, m))
            assert_same_row(mv, (int(a), m), flat, (int(a) * modes + m,))


def test_select_and_concat_of_plans_and_predictions_keep_their_motion() -> None:
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 4.0, 9)
    poses = np.cumsum(rng.normal(size=(3, 9, 3)), axis=1)
    wp = EgoPlans.from_waypoints(t, poses, [4.5, 2.0], ref_offset=1.2)
    mean = rng.normal(size=(2, 4, 3))
    mean[:, 3, 0] += 3.0
    poly = EgoPlans.from_polynomials(mean, [3.0, 5.0], [4.0, 1.8])
    both = EgoPlans.concat(wp, poly).select([4, 0, 2])
    for got, (src, p) in enumerate(((poly, 1), (wp, 0), (wp, 2))):
        tt = np.linspace(float(src.start_time[p]), float(src.end_time[p]), 7)
        np.testing.assert_array_equal(both.box_pose(got, tt), src.box_pose(p, tt))
    assert both.derived.kernel_tables is None and both.derived.groups is None

    pm = rng.normal(size=(2, 2, 4, 2))
    pm[..., 3, 0] += 3.0
    a = Predictions(pm, [[0.5, 0.5], [1.0, 0.0]], [[4.0, 2.0]] * 2, 6.0)
    b = Predictions.from_waypoints(t, poses[:, None], np.ones((3, 1)), [[1.0, 1.0]] * 3, ids=["x", "y", "z"])
    joined = Predictions.concat(a, b).select([3, 1])
    np.testing.assert_array_equal(joined.pose(0, 0, t), b.pose(1, 0, t))
    np.testing.assert_array_equal(joined.pose(1, 1, [0.0, 3.0, 6.0]), a.pose(1, 1, [0.0, 3.0, 6.0]))
    assert joined.ids == ("y", "1")


# -- nobody reaches into the value objects ----------------------------------------------------------------
def _private_fields(path: Path) -> set[str]:
    """Names of the ``self._x`` attributes a module assigns."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            if isinstance(node.value, ast.Name) and node.value.id == "self" and node.attr.startswith("_"):
                names.add(node.attr)
    return names


def test_no_module_reads_the_private_state_of_predictions_or_plans() -> None:
    owners = [ROOT / "polycheck" / "predictions.py", ROOT / "polycheck" / "plans.py"]
    private = set().union(*(_private_fields(p) for p in owners))
    assert {"_extent", "_prob", "_has_scale"} <= private  # the scan sees what it should
    offenders = []
    for folder in ("polycheck", "server", "model", "benchmarks"):  # tests may look inside (laziness)
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path in owners or ".venv" in path.parts:
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                attr = None
                if isinstance(node, ast.Attribute) and node.attr in private:
                    if not (isinstance(node.value, ast.Name) and node.value.id == "self"):
                        attr = node.attr
                elif (
                    isinstance(node, ast.Call)
                    and isinstance(node.func, ast.Name)
                    and node.func.id in ("getattr", "setattr", "hasattr")
                    and len(node.args) >= 2
                    and isinstance(node.args[1], ast.Constant)
                    and isinstance(node.args[1].value, str)
                    and node.args[1].value.startswith("_")
                    and not node.args[1].value.startswith("__")
                ):
                    attr = node.args[1].value
                if attr is not None:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} {attr}")
    assert not offenders, offenders


def test_with_shapes_rederives_extents_and_starts_with_nothing_cached() -> None:
    mean = np.zeros((2, 1, 4, 1))
    mean[..., 3, 0] = 1.0
    pred = Predictions(mean, np.ones((2, 1)), [[4.0, 2.0], [1.0, 1.0]], 2.0)
    pred.derived.non_native = []
    other = pred.with_shapes([Circle(0.75), None])
    np.testing.assert_array_equal(other.extent, [[1.5, 1.5], [1.0, 1.0]])
    assert other.shapes[0] == Circle(0.75) and not other.boxes_only and pred.boxes_only
    assert other.derived.non_native is None
    np.testing.assert_array_equal(other.mean, pred.mean)
