"""Inputs split into shards, and one shard run and written: the unit an engine schedules and a rerun skips.

A shard is either up to ``shard_size`` request files (``.json``, ``.msgpack``, ``.arrays``: one
``POST /v1/check`` body each, in sorted order) or one file of many requests (``.jsonl``: one JSON body per
line; ``.parquet``: a ``body`` column, binary or string, with optional ``request_id`` and ``media``
columns). Its outputs, under the run's directory:

- ``results/<shard>.parquet`` (or ``.jsonl``): one row per plan verdict
  (:data:`polycheck_batch.core.ROW_FIELDS`);
- ``errors/<shard>.jsonl``: one record per request that has no rows, with the reason;
- ``done/<shard>.json``: the shard's counts, written last: a shard is finished exactly when it exists.

Each file is written to a temporary name and renamed (atomic on one filesystem), so a worker killed
mid-shard leaves no partial file that a rerun could take for a result. Every attempt also leaves a file in
``attempts/`` (the retries of a run are counted from them).
"""

from __future__ import annotations

import glob
import json
import os
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .core import SUFFIX_MEDIA, Outcome, Request, check_requests, error_record

#: Suffixes of files that hold many requests (each such file is one shard).
MANY_SUFFIXES = (".jsonl", ".parquet")
#: Every suffix an input file may have.
INPUT_SUFFIXES = (*SUFFIX_MEDIA, *MANY_SUFFIXES)
#: The output formats of the result rows.
FORMATS = ("parquet", "jsonl")


class UsageError(Exception):
    """A bad invocation (no inputs, an output directory of another run): exit status 2."""


@dataclass(frozen=True)
class Shard:
    """One unit of work: ``paths`` (absolute) are read in order; ``names`` are their ids in the run (paths
    relative to the input's root), which prefix the request ids."""

    shard_id: str
    kind: str  # "files", "jsonl" or "parquet"
    paths: tuple[str, ...]
    names: tuple[str, ...]


@dataclass(frozen=True)
class Inputs:
    """What ``--input`` named: the shards, and the files skipped for their suffix (named in the summary)."""

    shards: list[Shard]
    ignored: list[str]


def discover(spec: str, shard_size: int = 32) -> Inputs:
    """The shards of ``spec``: a directory (searched recursively), a glob (``**`` allowed) or one file.

    Raises:
        UsageError: nothing matches ``spec``, or ``shard_size`` < 1.
    """
    if shard_size < 1:
        raise UsageError(f"--shard-size {shard_size}: expected at least 1")
    path = Path(spec)
    if path.is_dir():
        root = path
        files = [p for p in path.rglob("*") if p.is_file()]
    elif path.is_file():
        root = path.parent
        files = [path]
    else:
        files = [Path(p) for p in glob.glob(spec, recursive=True) if Path(p).is_file()]
        if not files:
            raise UsageError(f"--input {spec}: no such file or directory, and no file matches it as a glob")
        root = Path(os.path.commonpath([str(p.resolve().parent) for p in files]))
    files = sorted(files, key=lambda p: _relative(p, root))
    ignored = [_relative(p, root) for p in files if p.suffix.lower() not in INPUT_SUFFIXES]
    singles = [p for p in files if p.suffix.lower() in SUFFIX_MEDIA]
    many = [p for p in files if p.suffix.lower() in MANY_SUFFIXES]
    if not singles and not many:
        raise UsageError(
            f"--input {spec}: no request files ({', '.join(INPUT_SUFFIXES)}) among {len(files)} file(s)"
        )
    shards = []
    for i in range(0, len(singles), shard_size):
        chunk = singles[i : i + shard_size]
        shards.append(
            Shard(
                f"files-{i // shard_size:05d}",
                "files",
                tuple(str(p.resolve()) for p in chunk),
                tuple(_relative(p, root) for p in chunk),
            )
        )
    for i, p in enumerate(many):
        kind = p.suffix.lower().lstrip(".")
        shards.append(Shard(f"{kind}-{i:05d}", kind, (str(p.resolve()),), (_relative(p, root),)))
    return Inputs(shards, ignored)


def _relative(path: Path, root: Path) -> str:
    try:
        return path.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return path.resolve().as_posix()


def read_requests(shard: Shard) -> tuple[list[Request], list[dict[str, Any]]]:
    """The requests of ``shard`` and an error record for each input that could not be read (a file that
    cannot be opened or parsed counts as one input)."""
    requests: list[Request] = []
    errors: list[dict[str, Any]] = []
    for path, name in zip(shard.paths, shard.names, strict=True):
        try:
            if shard.kind == "files":
                requests.append(
                    Request(name, Path(path).read_bytes(), SUFFIX_MEDIA[Path(path).suffix.lower()])
                )
            elif shard.kind == "jsonl":
                with open(path, "rb") as f:
                    for lineno, line in enumerate(f, start=1):
                        if line.strip():
                            requests.append(Request(f"{name}:{lineno}", line, "application/json"))
            else:
                requests.extend(_parquet_requests(path, name))
        except OSError as exc:
            errors.append(error_record(name, 0, "unreadable_input", f"{name}: {exc.strerror or exc}"))
        except ValueError as exc:  # a Parquet file that is not one, or lacks the body column
            errors.append(error_record(name, 0, "unreadable_input", f"{name}: {exc}"))
    return requests, errors


def _parquet_requests(path: str, name: str) -> list[Request]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except pa.ArrowException as exc:
        raise ValueError(f"not a readable Parquet file ({exc})") from None
    if "body" not in table.column_names:
        raise ValueError(f"no 'body' column (columns: {', '.join(table.column_names) or 'none'})")
    bodies = table.column("body").to_pylist()
    ids = table.column("request_id").to_pylist() if "request_id" in table.column_names else None
    media = table.column("media").to_pylist() if "media" in table.column_names else None
    out = []
    for row, body in enumerate(bodies):
        rid = str(ids[row]) if ids is not None and ids[row] is not None else f"{name}:{row}"
        data = body.encode() if isinstance(body, str) else (body or b"")
        out.append(
            Request(rid, data, (media[row] if media is not None and media[row] else "application/json"))
        )
    return out


def run_shard(
    shard: Shard, out_dir: str, fmt: str = "parquet", run_id: str = "", kernel_threads: int = 1
) -> dict[str, Any]:
    """Check every request of ``shard`` and write its results, errors and ``done`` record (in that order).

    The engine-agnostic task: the local engine calls it in process, the Ray engine as a remote task (a
    retried attempt simply writes the same files again). Returns the ``done`` record: shard_id, inputs,
    answered, errors, rows, stages_s (read / parse / convert / check / respond / write seconds), seconds.
    """
    started = time.perf_counter()
    out = Path(out_dir)
    touch_attempt(out, shard.shard_id, run_id)
    requests, read_errors = read_requests(shard)
    t_read = time.perf_counter() - started
    outcome = check_requests(requests, kernel_threads=kernel_threads)
    outcome.errors[:0] = read_errors
    outcome.add_stage("read", t_read)
    t0 = time.perf_counter()
    write_errors(out / "errors" / f"{shard.shard_id}.jsonl", outcome.errors)
    write_rows(out / "results" / f"{shard.shard_id}.{fmt}", outcome.rows, fmt)
    outcome.add_stage("write", time.perf_counter() - t0)
    record = _done_record(shard, outcome, len(requests) + len(read_errors), time.perf_counter() - started)
    write_atomic(out / "done" / f"{shard.shard_id}.json", json.dumps(record).encode())
    return record


def _done_record(shard: Shard, outcome: Outcome, inputs: int, seconds: float) -> dict[str, Any]:
    return {
        "shard_id": shard.shard_id,
        "inputs": inputs,
        "answered": outcome.answered,
        "errors": len(outcome.errors),
        "rows": len(outcome.rows),
        "stages_s": outcome.stages_s,
        "seconds": seconds,
    }


def touch_attempt(out: Path, shard_id: str, run_id: str) -> None:
    """Leave ``attempts/<run>.<shard>.<pid>.<random>`` for this attempt at the shard: the run's retries are
    counted from them (an attempt whose worker dies before this line is retried by Ray but not counted)."""
    folder = out / "attempts"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{run_id}.{shard_id}.{os.getpid()}.{uuid.uuid4().hex[:8]}").touch()


def count_attempts(out_dir: str, run_id: str) -> int:
    """How many shard attempts run ``run_id`` started (a retried shard counts every attempt)."""
    folder = Path(out_dir) / "attempts"
    return sum(1 for _ in folder.glob(f"{run_id}.*")) if folder.is_dir() else 0


def finished(out_dir: str, shard_id: str) -> dict[str, Any] | None:
    """The ``done`` record of a finished shard, None when it is not finished."""
    path = Path(out_dir) / "done" / f"{shard_id}.json"
    try:
        record: dict[str, Any] = json.loads(path.read_bytes())
    except (OSError, ValueError):
        return None
    return record


def write_errors(path: Path, errors: list[dict[str, Any]]) -> None:
    """The errors file: one JSON record per line."""
    write_atomic(path, "".join(json.dumps(e) + "\n" for e in errors).encode())


def write_rows(path: Path, rows: list[dict[str, Any]], fmt: str) -> None:
    """The result rows as Parquet (one typed column per field, empty shards included) or JSON lines."""
    if fmt == "jsonl":
        write_atomic(path, "".join(json.dumps(r) + "\n" for r in rows).encode())
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows, schema=row_schema()) if rows else row_schema().empty_table()
    tmp = _tmp_name(path)
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def row_schema() -> Any:
    """The Parquet schema of the result rows (:data:`polycheck_batch.core.ROW_FIELDS`, typed)."""
    import pyarrow as pa

    return pa.schema(
        [
            ("request_id", pa.string()),
            ("plan_id", pa.string()),
            ("collides", pa.bool_()),
            ("first_time", pa.float64()),
            ("actor_id", pa.string()),
            ("mode", pa.int64()),
            ("static_id", pa.string()),
            ("probability", pa.float64()),
            ("clearance", pa.float64()),
        ]
    )


def _tmp_name(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex[:8]}")


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary name beside ``path``, flush it to disk, rename it to ``path``."""
    tmp = _tmp_name(path)
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def remove_leftovers(out_dir: str) -> int:
    """Delete the temporary files of attempts that were killed mid-write; returns how many."""
    n = 0
    for folder in ("results", "errors", "done"):
        for tmp in (Path(out_dir) / folder).glob(".*.tmp-*"):
            tmp.unlink(missing_ok=True)
            n += 1
    return n


__all__ = [
    "FORMATS",
    "INPUT_SUFFIXES",
    "MANY_SUFFIXES",
    "Inputs",
    "Shard",
    "UsageError",
    "count_attempts",
    "discover",
    "finished",
    "read_requests",
    "remove_leftovers",
    "row_schema",
    "run_shard",
    "touch_attempt",
    "write_atomic",
    "write_errors",
    "write_rows",
]
