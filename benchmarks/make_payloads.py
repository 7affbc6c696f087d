"""Make the benchmark payloads of the HTTP service from the benchmark scene S1 (``data/scenes/s1.npz``).

    python benchmarks/make_payloads.py [--scene data/scenes/s1.npz] [--out benchmarks/payloads]

writes ``s1.json`` (a ``POST /v1/check`` body: 50 cubic actors, 200 waypoint plans of 81 poses; positions
rounded to 1e-4 m, angles and the unitless s, c coefficients to 1e-5, about 460 KB), ``s1.msgpack``
(the same object in msgpack, float64) and ``s1.arrays`` (the same request as the array-native body,
``application/vnd.polycheck.arrays+msgpack``, made from the library objects the service builds of
``s1.json``). Deterministic: same scene, same bytes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import msgpack
import numpy as np

REPO = Path(__file__).resolve().parent.parent
#: The scene's "prediction time" on a UNIX clock (any value works: only differences matter).
PREDICTION_TIME = 1765533600.0


def _round(values: np.ndarray, digits: int) -> list:
    return np.round(values, digits).tolist()


def s1_request(scene: Path) -> dict:
    """The ``/v1/check`` body of S1 (continuous check with clearance, the service defaults)."""
    d = np.load(scene, allow_pickle=False)
    mean, prob, extent = d["mean"], d["prob"], d["extent"]
    times, poses = d["ego_times"], d["ego_poses"]
    step = float(np.round(times[1] - times[0], 9))
    assert np.allclose(times, np.arange(times.size) * step, atol=1e-12), "ego_times are not k * step"
    actors = []
    for a in range(mean.shape[0]):
        modes = []
        for m in range(mean.shape[1]):
            coefficients = [
                _round(mean[a, m, 0], 4),
                _round(mean[a, m, 1], 4),
                _round(mean[a, m, 2], 5),
                _round(mean[a, m, 3], 5),
            ]
            modes.append({"probability": float(prob[a, m]), "mean": coefficients})
        actors.append(
            {
                "id": f"a{a}",
                "type": "vehicle",
                "shape": {"type": "box", "length": float(extent[a, 0]), "width": float(extent[a, 1])},
                "modes": modes,
            }
        )
    plans = []
    for p in range(poses.shape[0]):
        rounded = np.concatenate([np.round(poses[p, :, :2], 4), np.round(poses[p, :, 2:], 5)], axis=1)
        plans.append({"id": f"p{p}", "time_step": step, "poses": rounded.tolist()})
    return {
        "prediction_time": PREDICTION_TIME,
        "plan_start_time": PREDICTION_TIME,
        "horizon": float(d["horizon"]),
        "actors": actors,
        "ego": {
            "length": float(d["ego_extent"][0]),
            "width": float(d["ego_extent"][1]),
            "ref_offset": float(d["ref_offset"]),
        },
        "plans": plans,
    }


def arrays_request(body: dict) -> dict:
    """The array-native body of the same request (``polycheck.wire.arrays_check_request``)."""
    from polycheck_server import convert, schema

    from polycheck import wire

    request = schema.CheckRequest.model_validate(body)
    inputs = convert.check_inputs(request)
    options = {k: v for k, v in inputs.options.items() if k != "plan_time_offset"}
    return wire.arrays_check_request(
        inputs.predictions,
        inputs.plans,
        prediction_time=request.prediction_time,
        plan_time_offset=request.plan_time_offset,
        plan_ids=[plan.id for plan in request.plans],
        actor_types=[actor.type for actor in request.actors],
        **options,
    )


def main() -> None:
    """Write the payloads."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", type=Path, default=REPO / "data" / "scenes" / "s1.npz")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "payloads")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    body = s1_request(args.scene)
    text = json.dumps(body, separators=(",", ":"), allow_nan=False)
    (args.out / "s1.json").write_text(text + "\n")
    (args.out / "s1.msgpack").write_bytes(msgpack.packb(body, use_bin_type=True))
    (args.out / "s1.arrays").write_bytes(msgpack.packb(arrays_request(body), use_bin_type=True))
    for name in ("s1.json", "s1.msgpack", "s1.arrays"):
        print(f"{args.out / name}: {(args.out / name).stat().st_size / 1e3:.1f} kB")


if __name__ == "__main__":
    main()
