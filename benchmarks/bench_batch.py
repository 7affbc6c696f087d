"""``polycheck batch`` throughput: the local engine, Ray with 1 and 2 workers, in one run on this machine.

Usage (in the Ray environment, which tests/test_batch_ray.py builds: ``pip install -e ".[ray]"``)::

    .venv-ray/bin/python benchmarks/bench_batch.py --out benchmarks/results [--requests 128] [--reps 3]

The workload is a planner's logged cycles: ``--requests`` copies of the S1 request (200 plans against 50
NGSIM actors, ``benchmarks/payloads/s1.json`` and ``s1.arrays``), one file per cycle. Each engine runs the
whole set ``--reps`` times into fresh output directories; a row is the median requests/s over the whole
command (discovery, reading, checking, writing Parquet, the summary). Ray rows are timed on a running
cluster whose workers have already run one shard each ("warm"); the cluster's start (``ray.init``) and the
first run on fresh workers (imports, numba kernels from the on-disk cache) are reported apart as start-up.
A row with one request per shard shows what Ray's per-task overhead costs. With ``ray[data]`` installed
(``pip install "ray[data]"`` in the Ray environment: pandas, fsspec), a row runs the same requests as Ray
Data ``map_batches`` over the file paths with a stateful callable class (2 actors, each warming the service
code and kernels once, ``--shard-size`` paths per batch, Parquet written by ``write_parquet``): the
alternative to tasks the issue asked to measure. Writes ``batch.json`` and ``batch.md`` to ``--out``, with
the estimate of the cluster size for a million cycles an hour.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
PAYLOADS = HERE / "payloads"
CYCLES_PER_HOUR = 1_000_000


def _inputs(folder: Path, n: int, suffix: str) -> Path:
    src = (PAYLOADS / f"s1{suffix}").read_bytes()
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        (folder / f"cycle{i:05d}{suffix}").write_bytes(src)
    return folder


def _run(args: list[str], out: Path) -> dict[str, Any]:
    from polycheck.cli import main

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    rc = main(["batch", "--no-progress", *args, "--out", str(out)])
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"polycheck batch {' '.join(args)} exited {rc}")
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    summary["command_s"] = wall
    return summary


class CheckPaths:
    """Ray Data's stateful callable: the same shard work (:func:`polycheck_batch.core.check_requests`) on
    a batch of request paths; constructed once per actor."""

    def __init__(self) -> None:
        from polycheck_batch.core import Request, check_requests

        self.request, self.check = Request, check_requests
        self.check([self.request("warm", (PAYLOADS / "s1.json").read_bytes())])  # imports, kernels

    def __call__(self, batch: dict[str, Any]) -> dict[str, Any]:
        """Rows of every request of the batch (``batch["path"]``), as columns."""
        from polycheck_batch.core import ROW_FIELDS, SUFFIX_MEDIA

        requests = [
            self.request(Path(p).name, Path(p).read_bytes(), SUFFIX_MEDIA[Path(p).suffix])
            for p in batch["path"]
        ]
        rows = self.check(requests).rows
        return {k: [r[k] for r in rows] for k in ROW_FIELDS}


def _ray_data(folder: Path, out: Path, batch_size: int) -> float:
    """Seconds for Ray Data to check every request file of ``folder`` and write Parquet to ``out``."""
    import ray.data

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    paths = sorted(str(p) for p in folder.iterdir())
    ds = ray.data.from_items([{"path": p} for p in paths])
    ds.map_batches(
        CheckPaths, batch_size=batch_size, compute=ray.data.ActorPoolStrategy(size=2)
    ).write_parquet(str(out))
    return time.perf_counter() - t0


def _row(name: str, summaries: list[dict[str, Any]], n: int, **extra: Any) -> dict[str, Any]:
    walls = [s["command_s"] for s in summaries]
    stages = summaries[len(summaries) // 2]["stages_s"]
    return {
        "engine": name,
        "requests": n,
        "wall_s": statistics.median(walls),
        "requests_per_s": n / statistics.median(walls),
        "runs_s": walls,
        "stages_s": stages,
        **extra,
    }


def main() -> None:
    """Run the benchmark; print and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="out/benchmarks")
    parser.add_argument("--page-only", action="store_true", help="rewrite batch.md from batch.json")
    parser.add_argument("--requests", type=int, default=128)
    parser.add_argument("--shard-size", type=int, default=16)
    parser.add_argument("--reps", type=int, default=3)
    args = parser.parse_args()
    if args.page_only:
        report = json.loads((Path(args.out) / "batch.json").read_text())
        (Path(args.out) / "batch.md").write_text(_markdown(report))
        print(_markdown(report))
        return
    import ray

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    n = args.requests
    rows: list[dict[str, Any]] = []
    try:
        for suffix, label in ((".json", "JSON"), (".arrays", "array-native")):
            folder = _inputs(work / f"in{suffix}", n, suffix)
            common = ["--input", str(folder), "--shard-size", str(args.shard_size)]
            _run(common, work / "warm")  # this process's imports and kernels, before any timed row
            local = [_run(common, work / f"local{r}") for r in range(args.reps)]
            rows.append(_row(f"local, 1 process ({label})", local, n, workers=1, body=label))
            for workers in (1, 2):
                t0 = time.perf_counter()
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
                init_s = time.perf_counter() - t0
                cold = _run([*common, "--engine", "ray"], work / "cold")
                runs = [_run([*common, "--engine", "ray"], work / f"ray{r}") for r in range(args.reps)]
                rows.append(
                    _row(
                        f"Ray, {workers} worker{'s' if workers > 1 else ''} ({label})",
                        runs,
                        n,
                        workers=workers,
                        body=label,
                        ray_init_s=init_s,
                        cold_run_s=cold["command_s"],
                    )
                )
                if workers == 2 and suffix == ".json" and _has_ray_data():
                    ray.data.DataContext.get_current().enable_progress_bars = False
                    _ray_data(folder, work / "rd-warm", args.shard_size)  # the actors' start, apart
                    walls = [_ray_data(folder, work / f"rd{r}", args.shard_size) for r in range(args.reps)]
                    # a run of 2 requests: what every run pays before its first row (the actor pool's start)
                    two = _inputs(work / "two", 2, suffix)
                    fixed = statistics.median(
                        _ray_data(two, work / f"rd2-{r}", args.shard_size) for r in range(args.reps)
                    )
                    rows.append(
                        _row(
                            "Ray Data map_batches, 2 actors (JSON)",
                            [{"command_s": w, "stages_s": {}} for w in walls],
                            n,
                            workers=2,
                            body=label,
                            per_run_s=fixed,
                            marginal_requests_per_s=(n - 2) / max(1e-9, statistics.median(walls) - fixed),
                        )
                    )
                if workers == 2 and suffix == ".json":
                    tiny = [
                        _run(["--input", str(folder), "--shard-size", "1", "--engine", "ray"], work / f"t{r}")
                        for r in range(args.reps)
                    ]
                    rows.append(
                        _row("Ray, 2 workers, 1 request per task (JSON)", tiny, n, workers=2, body=label)
                    )
                ray.shutdown()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    report = {
        "machine": {
            "cores": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        },
        "ray": ray.__version__,
        "requests": n,
        "shard_size": args.shard_size,
        "reps": args.reps,
        "rows": rows,
        "estimate": _estimate(rows),
        "command": "python benchmarks/bench_batch.py "
        + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items() if k != "page_only"),
    }
    (out / "batch.json").write_text(json.dumps(report, indent=1))
    (out / "batch.md").write_text(_markdown(report))
    print(_markdown(report))


def _has_ray_data() -> bool:
    try:
        import ray.data  # noqa: F401
    except ImportError:
        return False
    return True


def _estimate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Workers for a million cycles an hour, from the best measured per-worker cost of each body format."""
    out = {}
    for body in ("JSON", "array-native"):
        two = next(r for r in rows if r["engine"] == f"Ray, 2 workers ({body})")
        per_request_s = two["workers"] / two["requests_per_s"]  # worker-seconds per request, overheads in
        need = CYCLES_PER_HOUR / 3600.0 * per_request_s
        out[body] = {"worker_s_per_request": per_request_s, "workers": need}
    return out


def _markdown(report: dict[str, Any]) -> str:
    lines = [
        f"{report['requests']} S1 requests (200 plans × 50 actors each), {report['shard_size']} per shard, "
        f"median of {report['reps']} runs; Ray {report['ray']}, {report['machine']['cores']} cores.",
        "",
        "| engine | requests/s | wall s | Ray start: init / first run on fresh workers, s "
        "| parse / convert / check / write s (summed over workers) |",
        "|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        start = f"{r['ray_init_s']:.1f} / {r['cold_run_s']:.1f}" if "ray_init_s" in r else "—"
        if "per_run_s" in r:
            rate = r["marginal_requests_per_s"]
            start = f"{r['per_run_s']:.1f} every run (its actor pool); after it {rate:.1f} req/s"
        st = r["stages_s"]
        stages = (
            " / ".join(f"{st.get(k, 0.0):.2f}" for k in ("parse", "convert", "check", "write")) if st else "—"
        )
        lines.append(
            f"| {r['engine']} | {r['requests_per_s']:.1f} | {r['wall_s']:.2f} | {start} | {stages} |"
        )
    lines.append("")
    for body, e in report["estimate"].items():
        lines.append(
            f"- {body}: {1e3 * e['worker_s_per_request']:.1f} ms of a worker per request (Ray, 2 workers, "
            f"everything in) → {CYCLES_PER_HOUR:,} cycles an hour need {e['workers']:.1f} workers "
            f"(≈ {e['workers'] / 16:.1f} nodes of 16 cores at this per-core speed; the driver shared the "
            "2 cores here)."
        )
    lines.append("")
    lines.append(f"Command: `{report['command']}`")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
