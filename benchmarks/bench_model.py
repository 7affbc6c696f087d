"""Inference benchmark of the predictor: 100 actors x 6 modes, CPU, medians.

Two timings per thread count:

- ``forward``: the network alone (encoder + polynomial head coefficients) on a prepared batch;
- ``predict``: end to end, what ``/v1/predict`` pays per request after parsing: resampling the 100
  histories to 10 Hz, building every actor's frame and nearest neighbours, the lane features (for a model
  with a lane encoder: the 10 lane centre lines of the scene, a point every 2 m), the forward pass, and
  the world-frame ``polycheck.Predictions`` (validated). The lane map is the same every call, as in a
  planning loop, so its index is built once (``Predictor.lane_index``);
- ``predict, new map``: the same with the lane index rebuilt every call (a new map per request).

The scene is synthetic (10 lanes x 10 vehicles, 1 s of 10 Hz history each, 5-15 m/s, slight curvature;
the lanes are the 10 straight centre lines): the cost does not depend on the values. Prints a table and
writes ``benchmarks/results/model.json`` with
the machine, versions and thread counts. The target: ``predict`` <= 10 ms for 100 actors x 6 modes.

    python benchmarks/bench_model.py [--quick] [--checkpoint model/checkpoints/default.pt]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from polycheck_model.checkpoint import load_checkpoint
from polycheck_model.inference import (
    DEFAULT_CHECKPOINT,
    ActorHistory,
    Predictor,
    build_batch,
    resample_histories,
)
from polycheck_model.lanes import LaneIndex, lane_arrays
from polycheck_model.network import Batch, ModelConfig, PredictorNetwork, parameter_count

HERE = Path(__file__).resolve().parent


def scene(n_actors: int = 100, seed: int = 0) -> list[ActorHistory]:
    """``n_actors`` vehicles in lanes 3.5 m apart, 15 m gaps, 1 s of history at 10 Hz."""
    rng = np.random.default_rng(seed)
    t = np.round(0.1 * np.arange(-10, 1), 6)
    actors = []
    for i in range(n_actors):
        lane, slot = divmod(i, 10)
        speed = rng.uniform(5.0, 15.0)
        rate = rng.uniform(-0.05, 0.05)
        yaw = rate * t
        x = 15.0 * slot + speed * t
        y = 3.5 * lane + 0.5 * speed * rate * t**2
        actors.append(ActorHistory(str(i), t, np.stack([x, y, yaw], axis=1), np.array([4.5, 1.9]), "vehicle"))
    return actors


def scene_lanes() -> list[np.ndarray]:
    """The 10 lane centre lines of :func:`scene` (x from -100 to 300 m, a point every 2 m)."""
    x = np.arange(-100.0, 300.0 + 1e-9, 2.0)
    return [np.column_stack([x, np.full_like(x, 3.5 * lane)]) for lane in range(10)]


def timed(fn: object, repeats: int) -> dict[str, float]:
    """Median / p90 / min in milliseconds over ``repeats`` calls (after 5 warm-up calls)."""
    call = fn  # type: ignore[assignment]
    for _ in range(5):
        call()  # type: ignore[operator]
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()  # type: ignore[operator]
        samples.append(1e3 * (time.perf_counter() - t0))
    samples.sort()
    return {
        "median_ms": statistics.median(samples),
        "p90_ms": samples[int(0.9 * (len(samples) - 1))],
        "min_ms": samples[0],
        "repeats": repeats,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument("--actors", type=int, default=100)
    parser.add_argument("--quick", action="store_true", help="30 repeats instead of 300")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out/benchmarks/model.json"),
        help="result file (default out/benchmarks/model.json; the committed one is in benchmarks/results/)",
    )
    args = parser.parse_args()
    repeats = 30 if args.quick else 300
    if args.checkpoint.is_file():
        network, meta = load_checkpoint(args.checkpoint)
        source = str(args.checkpoint)
        size = args.checkpoint.stat().st_size
    else:  # same cost: an untrained network of the default configuration
        network, meta, source, size = (
            PredictorNetwork(ModelConfig()).eval(),
            {},
            "untrained default config",
            0,
        )
    actors = scene(args.actors)
    lanes = scene_lanes() if network.config.lanes > 0 else None
    rows = []
    load_before = os.getloadavg()
    for threads in (1, 2):
        predictor = Predictor(network, meta, threads=threads)
        grid = resample_histories(actors, predictor.history_s)
        extents = np.array([a.extent for a in actors])
        batch, origin = build_batch(grid, extents, [a.agent_type for a in actors], network.config.neighbours)
        if lanes is not None:
            feats, masks = lane_arrays(
                LaneIndex(lanes), origin, network.config.lanes, network.config.lane_points
            )
            batch.lanes = torch.from_numpy(feats)
            batch.lane_mask = torch.from_numpy(masks.astype(np.float32))
        torch.set_num_threads(threads)

        def forward(batch: Batch = batch) -> None:
            with torch.inference_mode():
                embedding = network.encoder(batch)
                network.head.coefficients(embedding, batch.speed0)  # type: ignore[operator]
                network.head.mode_logits(embedding)

        rows.append({"threads": threads, "stage": "forward", **timed(forward, repeats)})
        rows.append(
            {
                "threads": threads,
                "stage": "predict",
                **timed(lambda p=predictor: p.predict(actors, lanes=lanes), repeats),
            }
        )
        if lanes is not None:

            def new_map(p: Predictor = predictor) -> None:
                p._lane_index = None  # as if every call brought another map: the index is rebuilt
                p.predict(actors, lanes=lanes)

            rows.append({"threads": threads, "stage": "predict, new map", **timed(new_map, repeats)})
    config = network.config
    result = {
        "benchmark": f"{args.actors} actors x {config.modes} modes, {config.label} head, "
        f"{config.encoder} encoder"
        + (f", {config.lanes} lane slots x {config.lane_points} points" if lanes else ""),
        "checkpoint": source,
        "checkpoint_bytes": size,
        "parameters": parameter_count(network),
        "target": "predict <= 10 ms",
        "results": rows,
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "load_average_before": load_before,
            "load_average_after": os.getloadavg(),
        },
        "versions": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "numpy": np.__version__,
        },
        "note": "the 2 cores are shared with other work; medians of repeated calls; torch threads as listed",
    }
    print(f"{result['benchmark']} ({source}, {size / 1e6:.2f} MB, {result['parameters']} parameters)")
    print(f"{'threads':>7} {'stage':>16} {'median ms':>10} {'p90 ms':>8} {'min ms':>8}")
    for r in rows:
        print(
            f"{r['threads']:>7} {r['stage']:>16} {r['median_ms']:>10.2f} "
            f"{r['p90_ms']:>8.2f} {r['min_ms']:>8.2f}"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
