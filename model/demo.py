"""``polycheck demo``: one planning cycle on a real recorded scene, end to end, with pictures.

The defaults need nothing but the repository: the NGSIM US-101 recording shipped in ``data/sample`` (its
CommonRoad file carries the lanelet map), a busy instant, and a real recorded car as the ego. The cycle
(:mod:`polycheck_model.cycle`): the other actors are predicted with the shipped checkpoint, about 600
candidate plans are sampled on the lane map, every plan is checked against every predicted mode in certified
continuous time with the collision-probability lower bound, and the cheapest passing plan is chosen.

Writes to ``--out``: ``summary.json`` (per plan: id, label, collides, first_time, actor, mode, probability,
clearance, cost; the chosen plan; timings per stage; with ``--cycles`` the per-cycle latency),
``request.json`` (the exact ``POST /v1/check`` body of the first cycle: replay it against the service),
``scene.png`` and ``scene.gif`` (see :mod:`polycheck_model.figures`).

``--cycles K`` replans at 10 Hz: the ego moves along its chosen plan, the others follow their recording;
reported: latency p50/p99 per stage. ``--url`` checks by ``POST /v1/check`` to a running service instead of
in process (same verdicts).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from polycheck.cli import Command

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SCENE = REPO / "data" / "sample" / "commonroad" / "ngsim" / "US101" / "USA_US101-11_1_T-1.xml.gz"
DEFAULT_T0 = 1.0
DEFAULT_EGO = "128"
STEP_S = 0.1


class DemoError(Exception):
    """A bad input of the demo: one line, exit status 2."""


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scene",
        type=Path,
        default=DEFAULT_SCENE,
        help="a CommonRoad XML file (tracks and lanes), or a track table (CSV/Parquet; --lanes for a map) "
        f"(default: the shipped {DEFAULT_SCENE.name})",
    )
    parser.add_argument(
        "--lanes", type=Path, default=None, help="CommonRoad XML whose lanelets to use (default: --scene's)"
    )
    parser.add_argument(
        "--scene-id", default=None, help="scene of the table (default: its only or first scene)"
    )
    parser.add_argument(
        "--t0",
        type=float,
        default=None,
        help=f"planning instant, s on the scene's clock (default {DEFAULT_T0})",
    )
    parser.add_argument(
        "--ego",
        default=None,
        help=f"track id of the ego (default {DEFAULT_EGO} on the default scene, else the busiest car)",
    )
    parser.add_argument("--plans", type=int, default=600, help="candidate plans to keep (default 600)")
    parser.add_argument("--cycles", type=int, default=1, help="planning cycles at 10 Hz (default 1)")
    parser.add_argument("--no-probability", action="store_true", help="skip the collision-probability bound")
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="numba threads of the in-process check (default: every core)",
    )
    parser.add_argument(
        "--max-probability",
        type=float,
        default=None,
        help="choose among plans with P <= this (default: no certified contact)",
    )
    parser.add_argument(
        "--url", default=None, help="check by POST /v1/check to this service (e.g. http://127.0.0.1:8000)"
    )
    parser.add_argument("--token", default=None, help="bearer token for --url")
    parser.add_argument(
        "--format",
        choices=("binary", "msgpack", "json"),
        default="binary",
        help="body format of --url (polycheck.client; binary: the array-native body)",
    )
    parser.add_argument(
        "--checkpoint", type=Path, default=None, help="predictor checkpoint (default: the shipped one)"
    )
    parser.add_argument("--no-pictures", action="store_true", help="skip scene.png and scene.gif")
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default out/demo)")


def _load(args: argparse.Namespace) -> tuple[Any, Any, str]:
    from polycheck.io import load_tracks
    from polycheck.lanes import LaneMap

    scene: Path = args.scene
    if not scene.exists():
        raise DemoError(f"--scene {scene}: no such file")
    try:
        table = load_tracks(scene)
    except (ValueError, OSError) as exc:
        raise DemoError(f"--scene {scene}: {exc}") from None
    lanes_file = args.lanes
    if lanes_file is None and scene.name.lower().endswith((".xml", ".xml.gz")):
        lanes_file = scene
    lanes = None
    if lanes_file is not None:
        if not Path(lanes_file).exists():
            raise DemoError(f"--lanes {lanes_file}: no such file")
        try:
            lanes = LaneMap.from_commonroad(lanes_file)
        except (ValueError, OSError) as exc:
            raise DemoError(f"--lanes {lanes_file}: {exc}") from None
    ids = table.scene_ids
    scene_id = args.scene_id or ids[0]
    if scene_id not in ids:
        raise DemoError(f"--scene-id {scene_id!r}: not in {scene} (scenes: {', '.join(ids[:5])})")
    return table, lanes, scene_id


def _busiest_ego(table: Any, scene_id: str, t0: float, history: float, horizon: float) -> str:
    """The car present from t0 - history to t0 + horizon with the most actors within 30 m at t0."""
    import numpy as np

    tracks = [tr for tr in table.tracks() if tr.scene_id == scene_id]
    here = [tr for tr in tracks if tr.t[0] <= t0 + 1e-6 and tr.t[-1] >= t0 - 1e-6]
    candidates = [
        tr
        for tr in here
        if tr.agent_type == "vehicle" and tr.t[0] <= t0 - history + 1e-6 and tr.t[-1] >= t0 + horizon - 1e-6
    ]
    if not candidates:
        raise DemoError(
            f"--t0 {t0:g}: no car of {scene_id} is recorded from {t0 - history:g} s to {t0 + horizon:g} s"
        )

    def position(tr: Any) -> Any:
        return np.array([np.interp(t0, tr.t, tr.xy[:, 0]), np.interp(t0, tr.t, tr.xy[:, 1])])

    def crowd(tr: Any) -> int:
        p = position(tr)
        return sum(1 for o in here if o is not tr and float(np.hypot(*(position(o) - p))) < 30.0)

    return str(max(candidates, key=lambda tr: (crowd(tr), tr.track_id)).track_id)


def _advance(snapshot: Any, cycle: Any, table: Any, scene_id: str, step: float) -> tuple[Any, Any]:
    """The next cycle's snapshot (others from the recording at t0 + step) and the ego's state after moving
    ``step`` along its chosen plan; the ego's history becomes what it drove."""
    from dataclasses import replace

    import numpy as np

    from polycheck.planning import EgoState
    from polycheck.snapshot import take_snapshot

    plans, k = cycle.plans, cycle.choice.index
    j = round(step / float(plans.times[1] - plans.times[0]))
    x, y, yaw = plans.poses[k, j]
    state = EgoState(
        float(x),
        float(y),
        float(yaw),
        float(plans.speed[k, j]),
        float(plans.accel[k, j]),
        cycle.state.length,
        cycle.state.width,
    )
    t0 = snapshot.t0 + step
    nxt = take_snapshot(
        table,
        scene_id,
        t0,
        ego=None,
        history_s=snapshot.history_s,
        horizon_s=snapshot.horizon_s,
        step=snapshot.step,
    )
    others = tuple(a for a in nxt.actors if a.id != snapshot.ego.id)
    ego = snapshot.ego
    hist_t = np.concatenate([ego.times - step, [0.0]])
    hist_p = np.concatenate([ego.poses, [[x, y, yaw]]])
    keep = hist_t >= -snapshot.history_s - 1e-9
    moved = replace(ego, times=hist_t[keep], poses=hist_p[keep])
    return replace(nxt, actors=others, ego=moved), state


def _summary(
    cycle: Any, cycles: list[dict[str, float]], args: argparse.Namespace, wrote: list[str]
) -> dict[str, Any]:
    from polycheck.planning import plan_costs

    res, plans = cycle.result, cycle.plans
    costs = plan_costs(res, plans)

    def num(v: float) -> float | None:
        return None if not math.isfinite(float(v)) else float(v)

    rows = []
    for i in range(len(plans)):
        a = int(res.actor[i])
        rows.append(
            {
                "id": f"p{i}",
                "label": plans.label(i),
                "collides": bool(res.collides[i]),
                "first_time": num(res.first_time[i]),
                "actor": cycle.predictions.ids[a] if a >= 0 else None,
                "mode": int(res.mode[i]) if a >= 0 else None,
                "probability": num(res.probability[i]),
                "clearance": num(res.clearance[i]),
                "cost": float(costs["total"][i]),
            }
        )
    stages = ("predict", "sample", "check", "choose", "total")
    latency = {
        s: {
            "p50": statistics.median(c[s] for c in cycles),
            "p99": sorted(c[s] for c in cycles)[min(len(cycles) - 1, math.ceil(0.99 * len(cycles)) - 1)],
        }
        for s in stages
    }
    return {
        "scene": str(args.scene),
        "scene_id": cycle.snapshot.scene_id,
        "t0": cycle.snapshot.t0,
        "ego": cycle.snapshot.ego.id,
        "ego_state": vars(cycle.state),
        "actors": cycle.predictions.n_actors,
        "modes": cycle.predictions.n_modes,
        "models": cycle.models,
        "plans": rows,
        "sampled": {"candidates": plans.candidates, "kept": len(plans), "dropped": plans.dropped},
        "chosen": {
            "index": cycle.choice.index,
            "id": f"p{cycle.choice.index}",
            "label": plans.label(cycle.choice.index),
            "passes": cycle.choice.passes,
            "reason": cycle.choice.reason,
            "cost": cycle.choice.cost,
        },
        "collision_free": int((~res.collides).sum()),
        "timing_ms": cycle.timing_ms,
        "cycles": len(cycles),
        "latency_ms": latency,
        "checked_by": args.url or "in process",
        "check_threads": None if args.url else (args.threads or _cores()),
        "files": wrote,
    }


def _print_table(cycle: Any, summary: dict[str, Any]) -> None:
    import numpy as np

    res, plans = cycle.result, cycle.plans
    costs = np.array([r["cost"] for r in summary["plans"]])
    order = list(np.argsort(costs, kind="stable"))
    k = cycle.choice.index
    show = [k, *[i for i in order if i != k][:7]]
    print(
        f"\n{'plan':>5}  {'collides':>8}  {'first s':>7}  {'P >=':>7}  {'clear m':>7}  {'cost':>7}  manoeuvre"
    )
    for i in show:
        p = res.probability[i]
        print(
            f"{'p' + str(i):>5}  {('yes' if res.collides[i] else 'no'):>8}  "
            f"{(f'{res.first_time[i]:.2f}' if np.isfinite(res.first_time[i]) else '-'):>7}  "
            f"{(f'{p:.4f}' if np.isfinite(p) else '-'):>7}  "
            f"{(f'{res.clearance[i]:.2f}' if np.isfinite(res.clearance[i]) else '>cap'):>7}  "
            f"{costs[i]:7.2f}  "
            f"{plans.label(i)}{'   <- chosen' if i == k else ''}"
        )


def _cores() -> int:
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def _kernels_cached() -> bool:
    """Whether numba's on-disk cache already holds the contact kernel (reads numba's cache locator; on
    any surprise from numba's internals the answer is False, which only costs a notice)."""
    try:
        from polycheck.kernels.contact import contact_parallel, contact_serial

        return all(
            Path(k._cache._cache_file._index_path).exists() for k in (contact_serial, contact_parallel)
        )
    except Exception:
        return False


def run(args: argparse.Namespace) -> int:
    """Run the demo; 0 on success, 2 on a bad input (one line on stderr)."""
    try:
        return _run(args)
    except DemoError as exc:
        print(f"polycheck demo: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    import numba
    from tqdm import tqdm

    if args.plans < 1 or args.cycles < 1:
        raise DemoError("--plans and --cycles must be >= 1")
    if args.threads is not None and not 1 <= args.threads <= numba.config.NUMBA_NUM_THREADS:
        raise DemoError(
            f"--threads {args.threads}: expected 1..{numba.config.NUMBA_NUM_THREADS} (this machine)"
        )
    if args.max_probability is not None and not 0.0 <= args.max_probability <= 1.0:
        raise DemoError(f"--max-probability {args.max_probability}: expected a probability in [0, 1]")
    if args.checkpoint is not None and not args.checkpoint.exists():
        raise DemoError(f"--checkpoint {args.checkpoint}: no such file")
    started = time.perf_counter()
    table, lanes, scene_id = _load(args)
    from polycheck_model.cycle import plan_cycle
    from polycheck_model.inference import DEFAULT_CHECKPOINT, Predictor

    from polycheck.snapshot import take_snapshot

    predictor = Predictor.from_checkpoint(args.checkpoint or DEFAULT_CHECKPOINT)
    t0 = DEFAULT_T0 if args.t0 is None else float(args.t0)
    ego = args.ego
    if ego is None:
        default = args.scene.resolve() == DEFAULT_SCENE.resolve()
        ego = (
            DEFAULT_EGO
            if default
            else _busiest_ego(table, scene_id, t0, predictor.history_s, predictor.horizon_s)
        )
    try:
        snapshot = take_snapshot(
            table, scene_id, t0, ego=ego, history_s=predictor.history_s, horizon_s=predictor.horizon_s
        )
    except ValueError as exc:
        raise DemoError(str(exc)) from None
    assert snapshot.ego is not None
    if snapshot.ego.times[0] > -predictor.history_s + 1e-6 and snapshot.ego.times.shape[0] < 2:
        raise DemoError(f"--ego {ego}: seen at t0 only, its speed is unknown")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    print(
        f"polycheck demo: {scene_id} at t0 = {t0:g} s, ego {ego}, {len(snapshot.actors)} other actors; "
        f"writing to {out}/"
    )
    if not _kernels_cached():
        print(
            "compiling the collision kernels: about 2.5 min on 2 cores, once per install "
            "(numba caches them for later runs)"
        )
    state = None
    records: list[dict[str, float]] = []
    first = None
    bar = tqdm(total=args.cycles, desc="planning cycles", unit="cycle", disable=args.cycles < 5)
    client = None
    service_errors: tuple[type[Exception], ...] = ()  # nothing to catch in process
    if args.url:
        from polycheck.client import Client, ServiceError

        client = Client(args.url, token=args.token, format=args.format)
        service_errors = (ServiceError,)
    try:
        for c in range(args.cycles):
            cycle = plan_cycle(
                snapshot,
                lanes,
                predictor,
                state=state,
                n_plans=args.plans,
                probability=not args.no_probability,
                max_probability=args.max_probability,
                client=client,
                keep_request=c == 0,
                threads=args.threads,
            )
            if first is None:
                first = cycle
            records.append(cycle.timing_ms)
            bar.update(1)
            if c + 1 < args.cycles:
                end = max(tr.t[-1] for tr in table.tracks() if tr.scene_id == scene_id)
                if snapshot.t0 + STEP_S > end - 1e-6:
                    print(f"the recording ends at {end:g} s: stopped after {c + 1} cycles")
                    break
                snapshot, state = _advance(snapshot, cycle, table, scene_id, STEP_S)
    except service_errors as exc:
        raise DemoError(str(exc)) from None
    finally:
        if client is not None:
            client.close()
    bar.close()
    assert first is not None
    wrote = []
    (out / "request.json").write_text(json.dumps(first.request) + "\n")
    wrote.append(str(out / "request.json"))
    if not args.no_pictures:
        from polycheck_model.figures import scene_gif, scene_png

        scene_png(first, lanes, out / "scene.png")
        scene_gif(first, lanes, out / "scene.gif")
        wrote += [str(out / "scene.png"), str(out / "scene.gif")]
    summary = _summary(first, records, args, [*wrote, str(out / "summary.json")])
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    _print_table(first, summary)
    timing = first.timing_ms
    print(
        f"\nfirst cycle: predict {timing['predict']:.1f} ms, sample {timing['sample']:.1f} ms, "
        f"check {timing['check']:.1f} ms, choose {timing['choose']:.1f} ms ({summary['checked_by']}"
        + ("" if args.url else f", {summary['check_threads']} threads")
        + "); "
        f"{summary['collision_free']} of {len(first.plans)} plans collision-free; "
        f"chosen {summary['chosen']['id']}: "
        f"{summary['chosen']['reason']}"
    )
    if len(records) > 1:
        lat = summary["latency_ms"]
        print(
            f"{len(records)} cycles, p50 / p99 ms: "
            + ", ".join(
                f"{s} {lat[s]['p50']:.1f} / {lat[s]['p99']:.1f}"
                for s in ("predict", "sample", "check", "choose", "total")
            )
        )
    print(f"wrote {', '.join(summary['files'])} in {time.perf_counter() - started:.1f} s")
    return 0


COMMAND = Command(
    help="the main job: one planning cycle on a real recorded scene (predict, sample, certified check, "
    "choose) with pictures",
    add_arguments=_arguments,
    run=run,
    extra="model",
)
