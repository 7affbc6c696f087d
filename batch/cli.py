"""``polycheck batch``: check a set of saved requests, locally or on Ray, resumably.

Light at import (the command list loads it): pyarrow, tqdm, Ray and the service load when it runs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import uuid
from pathlib import Path
from typing import Any

from polycheck.cli import Command


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--input",
        required=True,
        help="a directory, a glob ('runs/**/*.json') or a file: request bodies (.json, .msgpack, .arrays: "
        "one per file) or shards of them (.jsonl: one JSON body per line; .parquet: a 'body' column)",
    )
    parser.add_argument("--out", required=True, help="the run's directory (created; a rerun resumes it)")
    parser.add_argument("--engine", choices=("local", "ray"), default="local")
    parser.add_argument(
        "--address",
        default=None,
        help="Ray: the cluster ('auto', 'ray://host:10001'); default: start a local one",
    )
    parser.add_argument("--workers", type=int, default=None, help="Ray local cluster: CPUs (default: all)")
    parser.add_argument("--shard-size", type=int, default=32, help="request files per shard (default 32)")
    parser.add_argument("--format", choices=("parquet", "jsonl"), default="parquet", help="result rows")
    parser.add_argument("--threads", type=int, default=1, help="local engine: numba threads per check")
    parser.add_argument("--max-retries", type=int, default=3, help="Ray: attempts after a worker dies")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    safety = parser.add_argument_group(
        "safety evaluation",
        "--safety-eval: --input names scene data (CommonRoad .xml/.xml.gz, track tables), a shard a scene; "
        "writes polycheck safety-eval's report (safety_eval.json, .md, .png) to --out",
    )
    safety.add_argument("--safety-eval", action="store_true", help="run the safety evaluation's scenes")
    safety.add_argument("--every", type=float, default=2.0, help="seconds between planning instants")
    safety.add_argument("--egos", type=int, default=2, help="egos per instant")
    safety.add_argument("--plans", type=int, default=300, help="plans per instant")
    safety.add_argument("--include-train", action="store_true", help="also the model's training scenes")
    safety.add_argument(
        "--truth-as-prediction", action="store_true", help="predict with the recorded futures (sanity check)"
    )


def _manifest(out: Path, shards: list[Any], settings: dict[str, Any]) -> None:
    """Record the run's shards; a rerun must name the same inputs (else its skips would be wrong)."""
    manifest = {**settings, "shards": {s.shard_id: list(s.names) for s in shards}}
    path = out / "manifest.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except ValueError:
            old = None
        if old != manifest:
            from .shards import UsageError

            raise UsageError(
                f"--out {out}: holds a run of other inputs or settings (manifest.json); resume with the "
                "same --input, --shard-size, --format and safety-eval options, or choose another --out"
            )
        return
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(manifest, indent=1))


def _run(args: argparse.Namespace) -> int:
    from .shards import UsageError

    try:
        return _batch(args)
    except UsageError as exc:
        print(f"polycheck batch: {exc}", file=sys.stderr)
        return 2


def _batch(args: argparse.Namespace) -> int:
    import functools

    from . import engines
    from .shards import UsageError, count_attempts, discover, finished, remove_leftovers, run_shard

    started = time.perf_counter()
    if args.threads < 1 or args.max_retries < 0 or (args.workers is not None and args.workers < 1):
        raise UsageError("--threads and --workers take at least 1, --max-retries at least 0")
    out = Path(args.out)
    run_id = uuid.uuid4().hex[:12]
    ray_engine = args.engine == "ray"
    ignored: list[str] = []
    if args.safety_eval:
        from .safety import discover_data, run_safety_shard

        if args.every <= 0 or args.egos < 1 or args.plans < 1:
            raise UsageError("--every must be > 0 and --egos, --plans at least 1")
        options = {
            "every": args.every,
            "egos": args.egos,
            "plans": args.plans,
            "include_train": args.include_train,
            "truth_as_prediction": args.truth_as_prediction,
        }
        shards = discover_data(args.input)
        settings: dict[str, Any] = {"mode": "safety-eval", **options}
        task: engines.Task = functools.partial(
            run_safety_shard, out_dir=str(out), options=options, run_id=run_id
        )
    else:
        inputs = discover(args.input, args.shard_size)
        shards, ignored = inputs.shards, inputs.ignored
        settings = {"mode": "check", "format": args.format}
        threads = 1 if ray_engine else args.threads  # Ray: one task per CPU
        task = functools.partial(
            run_shard, out_dir=str(out), fmt=args.format, run_id=run_id, kernel_threads=threads
        )
    _manifest(out, shards, settings)
    before = {s.shard_id: finished(str(out), s.shard_id) for s in shards}
    todo = [s for s in shards if before[s.shard_id] is None]
    bar = _progress_bar(len(todo), args.no_progress, "scene" if args.safety_eval else "req")

    def progress(record: dict[str, Any]) -> None:
        if bar is not None:
            bar.update(record["inputs"])

    if ray_engine:
        run = engines.run_ray(
            todo, task, progress, address=args.address, workers=args.workers, max_retries=args.max_retries
        )
    else:
        run = engines.run_local(todo, task, progress)
    if bar is not None:
        bar.close()
    failed_errors = engines.record_failures(str(out), run.failed)
    remove_leftovers(str(out))
    wall = time.perf_counter() - started
    records = [r for r in before.values() if r is not None] + run.records
    stages: dict[str, float] = {}
    for r in run.records:
        for name, seconds in r["stages_s"].items():
            stages[name] = stages.get(name, 0.0) + seconds
    done_now = sum(r["inputs"] for r in run.records)
    summary = {
        "mode": settings["mode"],
        "inputs": sum(r["inputs"] for r in records) + failed_errors,
        "results": sum(r["answered"] for r in records),
        "errors": sum(r["errors"] for r in records) + failed_errors,
        "rows": sum(r["rows"] for r in records),
        "shards": len(shards),
        "shards_run": len(run.records),
        "shards_skipped": len(shards) - len(todo),
        "shards_failed": len(run.failed),
        "retries": max(0, count_attempts(str(out), run_id) - len(todo)),
        "ignored_files": ignored,
        "engine": args.engine,
        "workers": run.workers,
        "wall_s": wall,
        "startup_s": run.startup_s,
        "requests_per_s": done_now / wall if wall > 0 else 0.0,
        "stages_s": stages,
    }
    if args.safety_eval:
        from polycheck_model.safety_eval import write_report

        from .safety import merged_report

        write_report(merged_report(shards, str(out), options, wall), out)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    what = "scenes" if args.safety_eval else "requests"
    rows = "planning instants" if args.safety_eval else "plan rows"
    print(
        f"polycheck batch: {summary['inputs']} {what}: {summary['results']} with results, "
        f"{summary['errors']} in errors/ ({summary['rows']} {rows}; {summary['shards_run']} shards run, "
        f"{summary['shards_skipped']} already done, {summary['retries']} retries) in {wall:.1f} s -> "
        f"{out / 'summary.json'}"
    )
    return 0 if summary["errors"] == 0 else 1


def _progress_bar(total: int, off: bool, unit: str) -> Any:
    if off or total == 0:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=None, unit=unit, desc="polycheck batch", file=sys.stderr, dynamic_ncols=True)


COMMAND = Command(
    help="Check many saved requests (files, JSON-lines or Parquet shards) or run the safety evaluation's "
    "scenes, locally or on Ray; Parquet verdicts, errors file, resumable.",
    add_arguments=_arguments,
    run=_run,
    extra="batch",
)
