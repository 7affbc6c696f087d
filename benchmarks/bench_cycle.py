"""The demo's planning cycle, timed by stage: predict, sample, check (certified continuous), choose.

Usage::

    python benchmarks/bench_cycle.py [--cycles 40] [--plans 500] [--threads 1,2] [--out DIR]

The cycle of ``polycheck demo`` (:func:`polycheck_model.cycle.plan_cycle`) on the shipped US-101 scene at
t0 = 2 s (ego 682, every other actor predicted by the shipped checkpoint, 6 modes each), from fresh objects
every cycle as a planner has them (new predictions, new plans). Each setting (probability off / on, numba
threads) is warmed up once, then run ``--cycles`` times, settings interleaved round by round; the table
gives p50 and p99 per stage. Writes ``cycle.json`` and ``cycle.md`` to ``--out`` (default
``out/benchmarks``; the committed figures are in ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

STAGES = ("predict", "sample", "check", "choose", "total")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cycles", type=int, default=40)
    parser.add_argument("--plans", type=int, default=500)
    parser.add_argument("--threads", default="1,2", help="numba threads of the check, e.g. 1,2")
    parser.add_argument("--out", default="out/benchmarks")
    args = parser.parse_args(argv)
    from polycheck.runtime import quiet_idle_threads

    quiet_idle_threads()  # what the CLI and the service do: the published figures are taken so
    import numba

    threads = [t for t in (int(v) for v in args.threads.split(",")) if t <= numba.config.NUMBA_NUM_THREADS]
    if not threads or args.cycles < 1:
        parser.error("--threads names no usable thread count, or --cycles < 1")
    from polycheck_model import cycle as cyc
    from polycheck_model.demo import DEFAULT_EGO, DEFAULT_SCENE, DEFAULT_T0
    from polycheck_model.inference import Predictor

    from polycheck.io.commonroad import load_commonroad
    from polycheck.lanes import LaneMap
    from polycheck.snapshot import take_snapshot

    table = load_commonroad(DEFAULT_SCENE)
    lanes = LaneMap.from_commonroad(DEFAULT_SCENE)
    predictor = Predictor.from_checkpoint()
    snapshot = take_snapshot(
        table, table.scene_ids[0], DEFAULT_T0, ego=DEFAULT_EGO, horizon_s=predictor.horizon_s
    )
    settings = [(extra, t) for extra in ("none", "clearance", "probability") for t in threads]
    samples: dict[tuple[str, int], list[dict[str, float]]] = {s: [] for s in settings}

    def run(setting: tuple[str, int]) -> dict[str, float]:
        extra, t = setting
        return cyc.plan_cycle(
            snapshot,
            lanes,
            predictor,
            n_plans=args.plans,
            probability=extra == "probability",
            clearance=extra != "none",
            threads=t,
        ).timing_ms

    info: dict[str, int] = {}
    for s in settings:  # warm-up (compile or load the kernels)
        run(s)
    first = cyc.plan_cycle(snapshot, lanes, predictor, n_plans=args.plans, probability=False, clearance=False)
    info = {
        "actors": first.predictions.n_actors,
        "modes": first.predictions.n_modes,
        "plans": len(first.plans),
    }
    started = time.perf_counter()
    for _ in range(args.cycles):
        for s in settings:
            samples[s].append(run(s))
    seconds = time.perf_counter() - started
    lines = [
        f"The demo's cycle (US-101, t0 = {DEFAULT_T0:g} s, ego {DEFAULT_EGO}: {info['actors']} actors × "
        f"{info['modes']} modes, {info['plans']} plans, fresh objects every cycle); {args.cycles} cycles per "
        f"row, rows interleaved; `python benchmarks/bench_cycle.py --cycles {args.cycles} "
        f"--plans {args.plans}`.",
        "",
        "| check computes | check threads | " + " | ".join(f"{s} p50 / p99 ms" for s in STAGES) + " |",
        "|---|---|" + "---|" * len(STAGES),
    ]
    rows = []
    label = {
        "none": "first contacts only",
        "clearance": "+ clearance (the demo's cost)",
        "probability": "+ probability",
    }
    for extra, t in settings:
        cells = []
        row: dict[str, object] = {"check": extra, "threads": t}
        for stage in STAGES:
            values = sorted(x[stage] for x in samples[(extra, t)])
            p50 = statistics.median(values)
            p99 = values[min(len(values) - 1, int(0.99 * len(values)))]
            row[stage] = {"p50": p50, "p99": p99}
            cells.append(f"{p50:.1f} / {p99:.1f}")
        rows.append(row)
        lines.append(f"| {label[extra]} | {t} | " + " | ".join(cells) + " |")
    md = "\n".join(lines) + "\n"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "machine": platform.machine(),
        "python": platform.python_version(),
        "date": time.strftime("%Y-%m-%d"),
        "seconds": seconds,
        **info,
    }
    (out / "cycle.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    (out / "cycle.md").write_text(md)
    print(md)
    print(f"wrote {out / 'cycle.json'} and {out / 'cycle.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
