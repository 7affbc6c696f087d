"""Who runs the shards: this process (``local``) or Ray tasks (``ray``), both calling
a shard task (:func:`polycheck_batch.shards.run_shard`, :func:`polycheck_batch.safety.run_safety_shard`).

Ray runs one task per shard (many requests each: a Ray task costs about a millisecond to schedule, a
shard of 32 S1-sized requests about half a second to check) with ``num_cpus=1`` and numba on one thread;
a task whose worker dies is retried by Ray (``max_retries``), and its files are simply written again.
Ray reuses its worker processes, so the imports and the numba kernels (loaded from the on-disk cache) are
paid once per worker, not per task. Measured against Ray Data ``map_batches`` with a stateful callable
class (``benchmarks/bench_batch.py``): that starts an actor pool every run (4.9 s here) and then checked
32 S1 requests/s against the tasks' 60.5 on 2 workers. The workers read
the inputs and write the outputs themselves, so on a multi-node cluster ``--input`` and ``--out`` must be
on storage every node sees.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .core import error_record
from .shards import Shard, UsageError, write_errors

#: The engines ``--engine`` takes.
ENGINES = ("local", "ray")

Progress = Callable[[dict[str, Any]], None]
#: A shard's work: runs it, writes its files, returns its ``done`` record (a picklable callable for Ray,
#: e.g. a ``functools.partial`` of :func:`polycheck_batch.shards.run_shard`).
Task = Callable[[Shard], dict[str, Any]]


def shard_task(task: Task, shard: Shard) -> dict[str, Any]:
    """What a Ray worker runs (Ray titles a busy worker ``ray::shard_task``)."""
    return task(shard)


@dataclass
class EngineRun:
    """The ``done`` records of the shards that finished, the shards that failed for good (with why) and
    the engine's start-up seconds (Ray: connecting or starting the cluster)."""

    records: list[dict[str, Any]] = field(default_factory=list)
    failed: list[tuple[Shard, str]] = field(default_factory=list)
    startup_s: float = 0.0
    workers: int = 1


def run_local(shards: list[Shard], task: Task, progress: Progress) -> EngineRun:
    """Every shard in this process, one after another; a shard that raises is recorded as failed (its
    inputs land in the errors file) and the others still run."""
    run = EngineRun(workers=1)
    for shard in shards:
        try:
            record = task(shard)
        except Exception as exc:  # a bug or an unexpected input: the run goes on, the shard is retried later
            run.failed.append((shard, _reason(exc)))
            continue
        run.records.append(record)
        progress(record)
    return run


def _reason(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text}"


def run_ray(
    shards: list[Shard],
    task: Task,
    progress: Progress,
    *,
    address: str | None = None,
    workers: int | None = None,
    max_retries: int = 3,
) -> EngineRun:
    """Every shard as a Ray task on the cluster at ``address`` (None: a local cluster of ``workers`` CPUs,
    default all; ``"auto"``: the cluster this machine belongs to; ``ray://host:port``: Ray Client).

    Raises:
        UsageError: Ray is not installed (the message says how to install it).
    """
    try:
        import ray
    except ImportError:
        raise UsageError(
            "--engine ray needs Ray: pip install 'polycheck[ray]' (in an environment without the "
            "CommonRoad benchmark peers, whose protobuf pin Ray cannot share)"
        ) from None
    t0 = time.perf_counter()
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = workers
        ray.init(address=address, **kwargs)
    remote = ray.remote(num_cpus=1, max_retries=max_retries)(shard_task)
    task_ref = ray.put(task)
    refs = {remote.remote(task_ref, s): s for s in shards}
    run = EngineRun(workers=int(ray.cluster_resources().get("CPU", 1)))
    run.startup_s = time.perf_counter() - t0  # submitting returns at once; the rest is the cluster's start
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            try:
                record = ray.get(ref)
            except Exception as exc:  # retries exhausted (a worker died every time) or a bug in a shard
                shard = refs[ref]
                run.failed.append((shard, _reason(exc)))
                continue
            run.records.append(record)
            progress(record)
    return run


def record_failures(out_dir: str, failed: list[tuple[Shard, str]]) -> int:
    """Write an errors file for each shard that failed for good (every input it names, with the reason);
    no ``done`` record, so a rerun tries the shard again. Returns the error records written."""
    from pathlib import Path

    n = 0
    for shard, reason in failed:
        records = [error_record(name, 0, "shard_failed", reason) for name in shard.names]
        write_errors(Path(out_dir) / "errors" / f"{shard.shard_id}.jsonl", records)
        n += len(records)
    return n


__all__ = ["ENGINES", "EngineRun", "Task", "record_failures", "run_local", "run_ray", "shard_task"]
