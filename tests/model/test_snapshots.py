"""Predictions from recorded traffic: ``predict_table`` / ``predict_snapshots`` / ``Predictor.predict_many``
(one forward pass for many instants) against one ``predict`` call per instant, with the shipped model."""

from __future__ import annotations

import numpy as np
import pytest
from polycheck_model.inference import ActorHistory, Predictor, SceneError
from polycheck_model.lanes import read_scene_lanes
from polycheck_model.snapshots import predict_snapshot, predict_table

from polycheck.snapshot import take_snapshot
from polycheck.tracks import TrackTable

SCENE = "US101/USA_US101-16_1"


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint()


@pytest.fixture(scope="module")
def scene_table(sample_table: TrackTable) -> TrackTable:
    return sample_table.select(scene_ids=[SCENE])


def _close(a: object, b: object) -> None:
    for name in ("mean", "prob", "log_scale", "extent", "scale_frame"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-5, atol=1e-5, err_msg=name)
    assert a.ids == b.ids  # type: ignore[attr-defined]


def test_predict_table_equals_one_snapshot_at_a_time(predictor: Predictor, scene_table: TrackTable) -> None:
    _, lines, _ = read_scene_lanes(None, [SCENE])
    t = scene_table.t
    t0s = [float(t.min()) + 3.0, float(t.min()) + 7.5, float(np.median(t))]
    batched = predict_table(scene_table, SCENE, t0s, predictor, lanes=lines[SCENE])
    assert len(batched) == len(t0s)
    for t0, (pred, models) in zip(t0s, batched, strict=True):
        snap = take_snapshot(scene_table, SCENE, t0, history_s=1.0, horizon_s=4.0)
        one, one_models = predict_snapshot(snap, predictor, lanes=lines[SCENE])
        _close(pred, one)
        assert models == one_models
        assert set(pred.ids) == {a.id for a in snap.actors}
        assert any(m.startswith("P2") for m in models.values())


def test_predict_many_equals_predict_with_targets_and_missing_lanes(predictor: Predictor) -> None:
    rng = np.random.default_rng(3)
    t = np.round(0.1 * np.arange(-10, 1), 6)

    def scene(n: int) -> list[ActorHistory]:
        out = []
        for i in range(n):
            v, y = rng.uniform(0, 15), 3.5 * rng.integers(0, 4)
            poses = np.column_stack([20.0 * i + v * t, np.full(t.size, y), np.zeros(t.size)])
            out.append(ActorHistory(f"a{i}", t, poses, np.array([4.5, 1.9]), "vehicle"))
        return out

    lanes = [np.column_stack([np.arange(-50.0, 300.0, 5.0), np.full(70, 3.5 * k)]) for k in range(4)]
    scenes = [scene(5), scene(1), scene(12)]
    targets = [None, [0], [3, 0, 7]]
    per_scene_lanes = [lanes, None, lanes]
    many = predictor.predict_many(scenes, targets=targets, lanes=per_scene_lanes)
    for k in range(3):
        _close(many[k], predictor.predict(scenes[k], targets=targets[k], lanes=per_scene_lanes[k]))
    assert many[2].ids == ("a3", "a0", "a7")
    assert predictor.predict_many([]) == []


def test_errors_name_the_instant_and_the_scene(predictor: Predictor, scene_table: TrackTable) -> None:
    t_end = float(scene_table.t.max())
    with pytest.raises(ValueError, match=r"t0s\[1\]: t0 = .* is outside scene"):
        predict_table(scene_table, SCENE, [t_end - 5.0, t_end + 60.0], predictor)
    good = [ActorHistory("a", np.array([-1.0, 0.0]), np.zeros((2, 3)), np.array([4.0, 2.0]), "vehicle")]
    bad = [ActorHistory("b", np.array([0.0, -1.0]), np.zeros((2, 3)), np.array([4.0, 2.0]), "vehicle")]
    with pytest.raises(SceneError, match=r"scenes\[1\]\.actors\[0\]\.times") as info:
        predictor.predict_many([good, bad])
    assert info.value.scene == 1
    with pytest.raises(ValueError, match="lanes: expected one entry per scene"):
        predictor.predict_many([good], lanes=[None, None])
