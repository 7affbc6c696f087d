"""Request sets for the ``polycheck batch`` tests, and their references computed by in-process ``check``.

The requests are slices of the S1 benchmark scene (real NGSIM traffic, ``data/scenes/s1.npz``): plan
subsets with varied options, written in every input format; the reference of each is
``polycheck.checking.check`` on the same library objects (not the service's conversion of the body).
Shared by tests/test_batch.py (this environment) and tests/ray_env/ (the Ray environment).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from polycheck import wire
from polycheck.checking import check
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "data" / "scenes"

#: Options of the requests, cycled: continuous, a margin with clearance, 10 Hz instants, pairs off.
OPTIONS: tuple[dict[str, Any], ...] = (
    {},
    {"margin": 0.2, "clearance": True},
    {"times": np.round(np.arange(0.0, 8.0 + 1e-9, 0.1), 10)},
    {"margin": 0.5},
)


def load_s1() -> tuple[Predictions, EgoPlans]:
    """S1: 50 actors, 200 plans."""
    z = np.load(SCENES / "s1.npz")
    pred = Predictions(z["mean"], z["prob"], z["extent"], float(z["horizon"]))
    plans = EgoPlans.from_waypoints(z["ego_times"], z["ego_poses"], z["ego_extent"], float(z["ref_offset"]))
    return pred, plans


def reference_rows(
    request_id: str, pred: Predictions, plans: EgoPlans, ids: list[str], **options: Any
) -> list[dict[str, Any]]:
    """The rows ``polycheck batch`` must write for this request: in-process ``check``, plan by plan."""
    res = check(pred, plans, **options)
    rows = []
    for p, plan_id in enumerate(ids):
        hit = bool(res.collides[p])
        rows.append(
            {
                "request_id": request_id,
                "plan_id": plan_id,
                "collides": hit,
                "first_time": float(res.first_time[p]) if hit else None,
                "actor_id": pred.ids[int(res.actor[p])] if hit else None,
                "mode": int(res.mode[p]) if hit else None,
                "clearance": None if not math.isfinite(res.clearance[p]) else float(res.clearance[p]),
            }
        )
    return rows


def write_requests(
    folder: Path, n: int, *, formats: tuple[str, ...] = ("json", "msgpack", "arrays")
) -> dict[str, list[dict[str, Any]]]:
    """``n`` request files in ``folder`` (formats cycled), each 1/n of S1's plans; request id → rows."""
    pred, plans = load_s1()
    folder.mkdir(parents=True, exist_ok=True)
    expected: dict[str, list[dict[str, Any]]] = {}
    for i in range(n):
        idx = np.arange(i, plans.n_plans, n)
        sub = plans.select(idx)
        ids = [f"plan{j}" for j in idx]
        options = OPTIONS[i % len(OPTIONS)]
        fmt = formats[i % len(formats)]
        name = f"cycle{i:03d}.{fmt}"
        if fmt == "arrays":
            data = msgpack.packb(
                wire.arrays_check_request(pred, sub, plan_ids=ids, **options), use_bin_type=True
            )
        else:
            body = wire.check_request(pred, sub, plan_ids=ids, **options)
            data = json.dumps(body).encode() if fmt == "json" else msgpack.packb(body, use_bin_type=True)
        (folder / name).write_bytes(data)
        expected[name] = reference_rows(name, pred, sub, ids, **options)
    return expected


def json_lines(path: Path, n: int, offset: int = 0) -> dict[str, list[dict[str, Any]]]:
    """A JSON-lines shard of ``n`` requests (one body per line); returns request id → rows."""
    pred, plans = load_s1()
    expected = {}
    lines = []
    for i in range(n):
        idx = np.arange(offset + i, plans.n_plans, 25)
        sub = plans.select(idx)
        ids = [f"plan{j}" for j in idx]
        lines.append(json.dumps(wire.check_request(pred, sub, plan_ids=ids)))
        expected[f"{path.name}:{i + 1}"] = reference_rows(f"{path.name}:{i + 1}", pred, sub, ids)
    path.write_text("\n".join(lines) + "\n")
    return expected


def request_set(folder: Path, n_files: int, n_lines: int) -> dict[str, list[dict[str, Any]]]:
    """``n_files`` request files and a JSON-lines shard of ``n_lines`` in ``folder``; request id → rows."""
    expected = write_requests(folder, n_files)
    expected |= json_lines(folder / "more.jsonl", n_lines)
    return expected


def summary(out: Path) -> dict[str, Any]:
    """The run's ``summary.json``."""
    data: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return data


def read_rows(out: Path) -> list[dict[str, Any]]:
    """Every result row of a run (Parquet or JSON lines), in no particular order."""
    import pyarrow.parquet as pq

    rows: list[dict[str, Any]] = []
    for path in sorted((out / "results").iterdir()):
        if path.suffix == ".parquet":
            rows.extend(pq.read_table(path).to_pylist())
        elif path.suffix == ".jsonl":
            rows.extend(json.loads(line) for line in path.read_text().splitlines() if line)
    return rows


def read_errors(out: Path) -> list[dict[str, Any]]:
    """Every error record of a run."""
    return [
        json.loads(line)
        for path in sorted((out / "errors").glob("*.jsonl"))
        for line in path.read_text().splitlines()
        if line
    ]


def assert_rows_match(rows: list[dict[str, Any]], expected: dict[str, list[dict[str, Any]]]) -> None:
    """Each expected row once, with the same verdict (times to 1e-9 s, clearance to 1e-9 m)."""
    got = {(r["request_id"], r["plan_id"]): r for r in rows}
    assert len(got) == len(rows), "a (request, plan) row was written twice"
    want = {(r["request_id"], r["plan_id"]): r for rs in expected.values() for r in rs}
    assert set(got) == set(want)
    for key, w in want.items():
        g = got[key]
        assert g["collides"] == w["collides"], key
        assert g["actor_id"] == w["actor_id"], key
        assert g["mode"] == w["mode"], key
        for name in ("first_time", "clearance"):
            if w[name] is None:
                assert g[name] is None, (key, name, g[name])
            else:
                assert g[name] is not None and abs(g[name] - w[name]) <= 1e-9, (key, name, g[name], w[name])
