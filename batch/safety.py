"""``polycheck batch --safety-eval``: the safety evaluation (:mod:`polycheck_model.safety_eval`), one shard
per scene, on either engine; the merged report is ``polycheck safety-eval``'s on the same files.

A shard evaluates every planning instant of its scene (those the shipped model trained on left out
unless ``--include-train``) and writes its tallies as its ``done`` record; the driver merges them in shard
order into ``safety_eval.json``, ``.md`` and ``.png``. Each worker loads the models once (module cache) and
keeps them for all its shards. A shard that fails (a file that cannot be read) is recorded in the errors
file with the reason.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from .core import error_record
from .shards import Shard, UsageError, finished, write_atomic, write_errors

#: Suffixes of the data files a shard may hold (CommonRoad scenarios, track tables).
DATA_SUFFIXES = (".xml", ".xml.gz", ".csv", ".parquet")

_EVALUATORS: dict[tuple[bool, int], Any] = {}


def discover_data(spec: str) -> list[Shard]:
    """One shard per scene of ``spec`` (a directory, searched recursively, a glob or a file).

    CommonRoad files are grouped into scenes as :func:`polycheck.io.load_tracks` groups them (files that
    share obstacles are one scene, SinD windows of one recording are stitched), which needs every file
    read once here; a track table (``.csv``, ``.parquet``) is one shard.
    """
    import glob

    from polycheck.io.commonroad import import_commonroad

    path = Path(spec)
    if path.is_dir():
        files = [p for p in path.rglob("*") if p.is_file()]
    elif path.is_file():
        files = [path]
    else:
        files = [Path(p) for p in glob.glob(spec, recursive=True) if Path(p).is_file()]
    files = sorted(p.resolve() for p in files if p.name.lower().endswith(DATA_SUFFIXES))
    if not files:
        raise UsageError(f"--input {spec}: no data files ({', '.join(DATA_SUFFIXES)})")
    scenario_files = [p for p in files if p.name.lower().endswith((".xml", ".xml.gz"))]
    shards: list[Shard] = []
    if scenario_files:
        try:
            report = import_commonroad(scenario_files)
        except (ValueError, OSError) as exc:
            raise UsageError(f"--input {spec}: {exc}") from None
        by_name: dict[str, list[Path]] = {}
        for p in scenario_files:
            by_name.setdefault(p.name, []).append(p)
        for scene_id, names in sorted(report.scenes.items()):
            folder = scene_id.split("/")[0]
            paths = []
            for name in names:
                candidates = by_name[name]
                same = [p for p in candidates if p.parent.name == folder]
                paths.append(str((same or candidates)[0]))
            shards.append(Shard(f"scenes-{len(shards):05d}", "scenes", tuple(paths), (scene_id,)))
    for p in files:
        if not p.name.lower().endswith((".xml", ".xml.gz")):
            shards.append(Shard(f"tables-{len(shards):05d}", "tables", (str(p),), (p.name,)))
    if not shards:
        raise UsageError(f"--input {spec}: no scene with tracks in {len(files)} data file(s)")
    return shards


def run_safety_shard(shard: Shard, out_dir: str, options: dict[str, Any], run_id: str = "") -> dict[str, Any]:
    """Evaluate the planning instants of one data file; write its record (tallies included) last."""
    from polycheck_model.safety_eval import Evaluator, Summary, _lane_maps, evaluated_scenes

    from polycheck.io import load_tracks

    from .shards import touch_attempt

    started = time.perf_counter()
    out = Path(out_dir)
    touch_attempt(out, shard.shard_id, run_id)
    key = (bool(options["truth_as_prediction"]), int(options["plans"]))
    evaluator = _EVALUATORS.get(key)
    if evaluator is None:
        evaluator = _EVALUATORS[key] = Evaluator.load(*key)
    paths = [Path(p) for p in shard.paths]
    errors = []
    summary = Summary()
    cycles = 0
    left_out: list[str] = []
    try:
        table = load_tracks(paths)
    except (ValueError, OSError) as exc:
        errors.append(error_record(shard.names[0], 0, "unreadable_input", f"{shard.names[0]}: {exc}"))
    else:
        maps = _lane_maps(paths)
        scenes, trained = evaluated_scenes(table, options["include_train"] or options["truth_as_prediction"])
        left_out = sorted(s for s in trained if s in set(table.scene_ids))
        for scene in scenes:
            for t0, ego in evaluator.instants(table, scene, options["every"], options["egos"]):
                summary.add(scene, evaluator.cycle(table, maps.get(scene), scene, t0, ego))
                cycles += 1
    write_errors(out / "errors" / f"{shard.shard_id}.jsonl", errors)
    record = {
        "shard_id": shard.shard_id,
        "inputs": 1,
        "answered": 0 if errors else 1,
        "errors": len(errors),
        "rows": cycles,
        "stages_s": {"evaluate": time.perf_counter() - started},
        "seconds": time.perf_counter() - started,
        "horizon_s": evaluator.horizon,
        "left_out": left_out,
        "summary": summary.to_json(),
    }
    write_atomic(out / "done" / f"{shard.shard_id}.json", json.dumps(record).encode())
    return record


def merged_report(
    shards: list[Shard], out_dir: str, options: dict[str, Any], seconds: float
) -> dict[str, Any]:
    """``polycheck safety-eval``'s report of every finished shard, merged in shard order."""
    from polycheck_model.safety_eval import Summary

    total = Summary()
    horizon = 0.0
    left_out: set[str] = set()
    for shard in shards:
        record = finished(out_dir, shard.shard_id)
        if record is not None and "summary" in record:
            total.merge(Summary.from_json(record["summary"]))
            horizon = record["horizon_s"]
            left_out.update(record["left_out"])
    report: dict[str, Any] = total.report(
        command="polycheck batch --safety-eval",
        data=[p for s in shards for p in s.paths],
        left_out=sorted(left_out),
        horizon_s=horizon,
        plans=int(options["plans"]),
        seconds=seconds,
    )
    return report


__all__ = ["DATA_SUFFIXES", "discover_data", "merged_report", "run_safety_shard"]
