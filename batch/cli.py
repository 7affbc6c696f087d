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


def _manifest(out: Path, shards: list[Any], fmt: str) -> None:
    """Record the run's shards; a rerun must name the same inputs (else its skips would be wrong)."""
    manifest = {"format": fmt, "shards": {s.shard_id: list(s.names) for s in shards}}
    path = out / "manifest.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except ValueError:
            old = None
        if old != manifest:
            from .shards import UsageError

            raise UsageError(
                f"--out {out}: holds a run of other inputs, shard size or format (manifest.json); "
                "resume with the same --input, --shard-size and --format, or choose another --out"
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
    from . import engines
    from .shards import UsageError, count_attempts, discover, finished, remove_leftovers

    started = time.perf_counter()
    if args.threads < 1 or args.max_retries < 0 or (args.workers is not None and args.workers < 1):
        raise UsageError("--threads and --workers take at least 1, --max-retries at least 0")
    inputs = discover(args.input, args.shard_size)
    out = Path(args.out)
    _manifest(out, inputs.shards, args.format)
    before = {s.shard_id: finished(str(out), s.shard_id) for s in inputs.shards}
    todo = [s for s in inputs.shards if before[s.shard_id] is None]
    run_id = uuid.uuid4().hex[:12]
    bar = _progress_bar(len(todo), args.no_progress)

    def progress(record: dict[str, Any]) -> None:
        if bar is not None:
            bar.update(record["inputs"])

    if args.engine == "ray":
        run = engines.run_ray(
            todo,
            str(out),
            args.format,
            run_id,
            progress,
            address=args.address,
            workers=args.workers,
            max_retries=args.max_retries,
        )
    else:
        run = engines.run_local(todo, str(out), args.format, run_id, args.threads, progress)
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
        "inputs": sum(r["inputs"] for r in records) + failed_errors,
        "results": sum(r["answered"] for r in records),
        "errors": sum(r["errors"] for r in records) + failed_errors,
        "rows": sum(r["rows"] for r in records),
        "shards": len(inputs.shards),
        "shards_run": len(run.records),
        "shards_skipped": len(inputs.shards) - len(todo),
        "shards_failed": len(run.failed),
        "retries": max(0, count_attempts(str(out), run_id) - len(todo)),
        "ignored_files": inputs.ignored,
        "engine": args.engine,
        "workers": run.workers,
        "wall_s": wall,
        "startup_s": run.startup_s,
        "requests_per_s": done_now / wall if wall > 0 else 0.0,
        "stages_s": stages,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(
        f"polycheck batch: {summary['inputs']} requests: {summary['results']} with results, "
        f"{summary['errors']} in errors/ ({summary['rows']} plan rows; {summary['shards_run']} shards run, "
        f"{summary['shards_skipped']} already done, {summary['retries']} retries) in {wall:.1f} s -> "
        f"{out / 'summary.json'}"
    )
    return 0 if summary["errors"] == 0 else 1


def _progress_bar(total: int, off: bool) -> Any:
    if off or total == 0:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=None, unit="req", desc="polycheck batch", file=sys.stderr, dynamic_ncols=True)


COMMAND = Command(
    help="Check many saved requests (files, JSON-lines or Parquet shards) locally or on Ray; "
    "Parquet verdicts, errors file, resumable.",
    add_arguments=_arguments,
    run=_run,
    extra="batch",
)
