"""``polycheck batch`` with the local engine: in-process ``check``'s verdicts, nothing lost, resumable.

The Ray engine's tests run in their own environment (tests/test_batch_ray.py).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from batch_support import assert_rows_match, read_errors, read_rows, request_set, summary
from polycheck_batch import core, shards

from polycheck.cli import main

TIMEOUT = 300


def run_cli(*args: str) -> int:
    return main(["batch", "--no-progress", *args])


@pytest.fixture(scope="module")
def request_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list[dict[str, Any]]]]:
    folder = tmp_path_factory.mktemp("requests")
    return folder, request_set(folder, 9, 3)


def test_rows_equal_in_process_check(request_dir: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    folder, expected = request_dir
    out = tmp_path / "run"
    assert run_cli("--input", str(folder), "--out", str(out), "--shard-size", "4") == 0
    assert_rows_match(read_rows(out), expected)
    s = summary(out)
    assert (s["inputs"], s["results"], s["errors"]) == (12, 12, 0)
    assert s["rows"] == sum(len(r) for r in expected.values())
    assert s["shards"] == 4 and s["shards_run"] == 4 and s["retries"] == 0
    assert set(s["stages_s"]) == {"read", "parse", "convert", "check", "respond", "write"}
    assert not read_errors(out)
    # the Parquet columns are typed as documented, and the order of ROW_FIELDS
    table = pq.read_table(next((out / "results").glob("*.parquet")))
    assert tuple(table.schema.names) == core.ROW_FIELDS
    assert table.schema.field("first_time").type == pa.float64()


def test_glob_and_json_lines_output(request_dir: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    folder, expected = request_dir
    out = tmp_path / "run"
    assert run_cli("--input", str(folder / "*.msgpack"), "--out", str(out), "--format", "jsonl") == 0
    want = {k: v for k, v in expected.items() if k.endswith(".msgpack")}
    assert_rows_match(read_rows(out), want)
    assert summary(out)["inputs"] == len(want) == 3


def test_parquet_input_shard(request_dir: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    folder, expected = request_dir
    names = sorted(k for k in expected if k.endswith(".json"))
    table = pa.table(
        {
            "request_id": names,
            "body": [(folder / n).read_bytes() for n in names],
            "media": ["application/json"] * len(names),
        }
    )
    src = tmp_path / "in"
    src.mkdir()
    pq.write_table(table, src / "cycles.parquet")
    out = tmp_path / "run"
    assert run_cli("--input", str(src), "--out", str(out)) == 0
    assert_rows_match(read_rows(out), {n: expected[n] for n in names})


def test_malformed_requests_land_in_the_errors_file(
    request_dir: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    folder, expected = request_dir
    src = tmp_path / "in"
    src.mkdir()
    good = sorted(k for k in expected if k.endswith(".json"))[0]
    (src / good).write_bytes((folder / good).read_bytes())
    body = json.loads((folder / good).read_bytes())
    (src / "truncated.json").write_bytes((folder / good).read_bytes()[:1000])
    (src / "nan.json").write_text(json.dumps(body).replace('"horizon": 8.0', '"horizon": NaN', 1))
    (src / "noplans.json").write_text(json.dumps({**body, "plans": []}))
    (src / "garbage.msgpack").write_bytes(b"\xc1\xc1\xc1")
    (src / "broken.parquet").write_bytes(b"PAR1 not really")
    pq.write_table(pa.table({"payload": [b"{}"]}), src / "nobody.parquet")
    (src / "mixed.jsonl").write_text("[1, 2]\n\n" + json.dumps(body) + "\n{\n")
    (src / "README.txt").write_text("not a request")
    out = tmp_path / "run"
    assert run_cli("--input", str(src), "--out", str(out)) == 1
    s = summary(out)
    errors = {e["request_id"]: e for e in read_errors(out)}
    assert set(errors) == {
        "truncated.json",
        "nan.json",
        "noplans.json",
        "garbage.msgpack",
        "broken.parquet",
        "nobody.parquet",
        "mixed.jsonl:1",
        "mixed.jsonl:4",
    }
    assert errors["noplans.json"]["status"] == 422 and ["body", "plans"] in errors["noplans.json"]["locs"]
    assert errors["nan.json"]["status"] in (400, 422)
    assert "no 'body' column" in errors["nobody.parquet"]["message"]
    assert errors["truncated.json"]["status"] == 400
    assert s["inputs"] == s["results"] + s["errors"] == 10
    assert s["results"] == 2  # the good file and the good line of mixed.jsonl
    assert s["ignored_files"] == ["README.txt"]
    ids = {r["request_id"] for r in read_rows(out)}
    assert ids == {good, "mixed.jsonl:3"}


def test_rerun_skips_finished_shards(request_dir: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    folder, expected = request_dir
    out = tmp_path / "run"
    assert run_cli("--input", str(folder), "--out", str(out), "--shard-size", "3") == 0
    first = {p.name: p.stat().st_mtime_ns for p in (out / "results").iterdir()}
    (out / "done" / "files-00001.json").unlink()  # as if the worker died before its last write
    assert run_cli("--input", str(folder), "--out", str(out), "--shard-size", "3") == 0
    s = summary(out)
    assert (s["shards_run"], s["shards_skipped"]) == (1, s["shards"] - 1)
    second = {p.name: p.stat().st_mtime_ns for p in (out / "results").iterdir()}
    assert [n for n in first if first[n] != second[n]] == ["files-00001.parquet"]
    assert s["inputs"] == s["results"] == 12
    assert_rows_match(read_rows(out), expected)
    # a rerun over other inputs is refused: its skips would be wrong
    assert run_cli("--input", str(folder), "--out", str(out), "--shard-size", "4") == 2


def test_killed_run_resumes_with_every_request_accounted_for(
    request_dir: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    folder, expected = request_dir
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "polycheck", "batch", "--no-progress", "--input", str(folder)]
    cmd += ["--out", str(out), "--shard-size", "1"]
    log = tmp_path / "first.log"
    with open(log, "wb") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
    deadline = time.monotonic() + TIMEOUT

    def n_done() -> int:
        return len(list((out / "done").glob("*.json"))) if (out / "done").is_dir() else 0

    while n_done() == 0:
        assert proc.poll() is None, log.read_text()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    done_before = n_done()
    n_shards = len(shards.discover(str(folder), 1).shards)  # 9 files and the JSON-lines file
    assert 1 <= done_before < n_shards == 10
    assert not (out / "summary.json").exists()
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT)
    assert result.returncode == 0, result.stderr
    s = summary(out)
    assert s["shards_skipped"] == done_before and s["shards_run"] == n_shards - done_before
    assert s["inputs"] == s["results"] == 12
    assert_rows_match(read_rows(out), expected)
    assert not [p for p in out.rglob(".*.tmp-*")]


def test_usage_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli("--input", str(tmp_path / "missing*.json"), "--out", str(tmp_path / "o")) == 2
    assert "no file matches" in capsys.readouterr().err
    (tmp_path / "notes.txt").write_text("x")
    assert run_cli("--input", str(tmp_path), "--out", str(tmp_path / "o")) == 2
    assert "no request files" in capsys.readouterr().err
    assert run_cli("--input", str(tmp_path), "--out", str(tmp_path / "o"), "--shard-size", "0") == 2


def test_ray_engine_without_ray_says_how_to_install(
    request_dir: tuple[Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("pyarrow")
    try:
        import ray  # noqa: F401
    except ImportError:
        pass
    else:  # pragma: no cover - this environment has no Ray (see pyproject's ray extra)
        pytest.fail("Ray is installed in the dev environment: its protobuf breaks the CommonRoad peers")
    folder, _ = request_dir
    assert run_cli("--input", str(folder), "--out", str(tmp_path / "o"), "--engine", "ray") == 2
    assert "pip install 'polycheck[ray]'" in capsys.readouterr().err


def test_discover_names_shards_deterministically(request_dir: tuple[Path, dict[str, Any]]) -> None:
    folder, _ = request_dir
    a = shards.discover(str(folder), 4)
    b = shards.discover(str(folder) + "/", 4)
    assert [s.shard_id for s in a.shards] == ["files-00000", "files-00001", "files-00002", "jsonl-00000"]
    assert a == b
    assert a.shards[0].names == ("cycle000.json", "cycle001.msgpack", "cycle002.arrays", "cycle003.json")


def test_safety_eval_mode_gives_the_safety_eval_report(tmp_path: Path) -> None:
    """One shard per scene (the three US101-14 configurations are one scene, as the loader groups them);
    the merged report equals ``polycheck safety-eval``'s on the same files, but for timings."""
    sample = Path(__file__).resolve().parents[1] / "data" / "sample" / "commonroad" / "ngsim" / "US101"
    opts = ["--every", "2", "--egos", "1", "--plans", "60", "--truth-as-prediction"]
    assert main(["safety-eval", "--data", str(sample), *opts, "--out", str(tmp_path / "direct")]) == 0
    assert run_cli("--safety-eval", "--input", str(sample), *opts, "--out", str(tmp_path / "batch")) == 0
    direct = json.loads((tmp_path / "direct" / "safety_eval.json").read_text())
    batch = json.loads((tmp_path / "batch" / "safety_eval.json").read_text())
    for key in ("cycles", "scenes", "left_out_train_scenes", "sampling_misses", "skipped_overlapping_at_t0"):
        assert batch[key] == direct[key], key
    assert direct["cycles"] >= 2
    assert list(batch["methods"]) == list(direct["methods"])
    for name, row in direct["methods"].items():
        assert {k: v for k, v in batch["methods"][name].items() if k != "plans_per_s"} == {
            k: v for k, v in row.items() if k != "plans_per_s"
        }, name
    s = summary(tmp_path / "batch")
    assert s["mode"] == "safety-eval" and s["inputs"] == s["results"] == 2 and s["errors"] == 0
    assert (tmp_path / "batch" / "safety_eval.png").is_file()


def test_a_shard_that_raises_is_recorded_and_the_rest_still_run(
    request_dir: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    """Fault injection into the local engine: the real shard task, but one shard raises (as a bug would)."""
    from polycheck_batch import engines

    folder, expected = request_dir
    out = tmp_path / "run"
    found = shards.discover(str(folder), 4).shards

    def task(shard: shards.Shard) -> dict[str, Any]:
        if shard.shard_id == "files-00001":
            raise RuntimeError("injected\nsecond line")
        return shards.run_shard(shard, str(out))

    run = engines.run_local(found, task, lambda record: None)
    assert [s.shard_id for s, _ in run.failed] == ["files-00001"]
    assert run.failed[0][1] == "RuntimeError: injected"
    assert engines.record_failures(str(out), run.failed) == 4
    errors = read_errors(out)
    assert sorted(e["request_id"] for e in errors) == list(found[1].names)
    assert {e["error"] for e in errors} == {"shard_failed"}
    assert shards.finished(str(out), "files-00001") is None  # a rerun tries it again
    failed = set(found[1].names)
    want = {k: v for k, v in expected.items() if k.split(":")[0] not in failed}
    assert_rows_match(read_rows(out), want)
