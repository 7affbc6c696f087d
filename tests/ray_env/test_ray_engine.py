"""``polycheck batch --engine ray`` on a local 2-CPU cluster: the local engine's and in-process ``check``'s
verdicts; a worker killed mid-run is retried by Ray and every request is still accounted for."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from batch_support import assert_rows_match, read_errors, read_rows, request_set, summary

from polycheck.cli import main

pytestmark = pytest.mark.usefixtures("ray_cluster")


@pytest.fixture(scope="module")
def request_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list[dict[str, Any]]]]:
    folder = tmp_path_factory.mktemp("requests")
    return folder, request_set(folder, 12, 4)


def test_ray_rows_equal_local_and_in_process(
    request_dir: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    folder, expected = request_dir
    ray_out, local_out = tmp_path / "ray", tmp_path / "local"
    args = ["batch", "--no-progress", "--input", str(folder), "--shard-size", "3"]
    assert main([*args, "--out", str(ray_out), "--engine", "ray"]) == 0
    assert main([*args, "--out", str(local_out)]) == 0
    assert_rows_match(read_rows(ray_out), expected)
    key = lambda r: (r["request_id"], r["plan_id"])  # noqa: E731
    assert sorted(read_rows(ray_out), key=key) == sorted(read_rows(local_out), key=key)
    s = summary(ray_out)
    assert (s["inputs"], s["results"], s["errors"], s["workers"]) == (16, 16, 0, 2)
    assert s["engine"] == "ray" and s["shards_run"] == 5
    # resumed: nothing to do
    assert main([*args, "--out", str(ray_out), "--engine", "ray"]) == 0
    assert summary(ray_out)["shards_skipped"] == 5 and summary(ray_out)["shards_run"] == 0


def _busy_shard_worker(out: Path) -> int | None:
    """The PID of a worker inside a shard now: its attempt file (``<run>.<shard>.<pid>.<random>``) is
    there and the shard has no done record yet."""
    folder = out / "attempts"
    if not folder.is_dir():
        return None
    for path in folder.iterdir():
        _, shard_id, pid, _ = path.name.split(".")
        if not (out / "done" / f"{shard_id}.json").exists() and Path(f"/proc/{pid}").exists():
            return int(pid)
    return None


def test_killed_worker_is_retried_and_nothing_is_lost(
    request_dir: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    folder, expected = request_dir
    out = tmp_path / "run"
    killed: list[int] = []

    def kill_one() -> None:  # the first worker seen inside a shard, once: that attempt must be retried
        deadline = time.monotonic() + 120
        while not killed and time.monotonic() < deadline:
            pid = _busy_shard_worker(out)
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
            time.sleep(0.002)

    killer = threading.Thread(target=kill_one)
    killer.start()
    args = ["batch", "--no-progress", "--input", str(folder), "--shard-size", "2", "--out", str(out)]
    rc = main([*args, "--engine", "ray", "--max-retries", "3"])
    killer.join()
    assert killed, "no worker was seen inside a shard"
    assert rc == 0
    s = summary(out)
    assert s["retries"] >= 1
    assert s["inputs"] == s["results"] == 16 and s["errors"] == 0
    assert not read_errors(out)
    assert_rows_match(read_rows(out), expected)
    assert not list(out.rglob(".*.tmp-*"))
