"""Before/after: the kernel benchmark's polycheck rows, two versions of the library, in one run.

Usage::

    git worktree add /tmp/base <commit>          # the version to compare against
    python benchmarks/ab_kernel.py --base /tmp/base [--fresh] [--rounds 15] [--reps 5] [--threads 1,2]

Two worker processes (spawned, one importing ``polycheck`` from ``--base``, one from this checkout; each on
its own numba cache) load S1 and S2 from this checkout's ``data/scenes`` and run the same rows. Rounds
alternate between the workers (and the row order is shuffled each round), so both see the same machine
load; each row keeps the median of its calls. Verdicts (collides, first contacts, actors) are compared
between the two versions row by row. Prints a table of medians and their ratio (after / before) and
writes ``ab_kernel.json`` to ``--out``. ``--fresh``: every timed call first builds ``Predictions`` /
``EgoPlans`` from the scene's numpy arrays (a planner's cycle; ``BenchScene.build``), else the same cached
objects are re-checked.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

ROWS: dict[str, tuple[str, dict[str, Any]]] = {
    "S1 discrete, first contact": ("S1", {"times": "10hz", "pairs": False, "clearance": False}),
    "S1 discrete, pair matrix": ("S1", {"times": "10hz", "clearance": False}),
    "S1c continuous, first contact": ("S1", {"pairs": False, "clearance": False}),
    "S1c continuous, pair matrix": ("S1", {"clearance": False}),
    "S2 continuous, first contact": ("S2", {"pairs": False, "clearance": False}),
    "S2 continuous, pair matrix": ("S2", {"clearance": False}),
    "S2 + clearance": ("S2", {"clearance": True}),
    "S2 + probability": ("S2", {"clearance": False, "probability": True}),
    "S2 discrete, pair matrix": ("S2", {"times": "10hz", "clearance": False}),
}

WORKER = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, {bench!r})
import kernel_scenes as ks
from polycheck.checking import check
scenes = {{"S1": ks.scene_s1(), "S2": ks.scene_s2()}}
rows = json.loads({rows!r})
fresh = {fresh!r}
def call(name, threads):
    scene, opts = rows[name]
    opts = dict(opts)
    if opts.get("times") == "10hz":
        opts["times"] = ks.TIMES_10HZ
    s = scenes[scene]
    pred, plans = s.build() if fresh else (s.pred, s.plans)
    return check(pred, plans, threads=threads, **opts)
for line in sys.stdin:
    name, threads, reps = json.loads(line)
    res = call(name, threads)  # warm
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        res = call(name, threads)
        times.append(1e3 * (time.perf_counter() - t))
    verdict = {{
        "collides": int(res.collides.sum()),
        "pairs": int(np.isfinite(res.pair_first_time).sum()),
        "first_time": [None if not np.isfinite(v) else float(v) for v in res.first_time],
        "actor": [int(v) for v in res.actor],
    }}
    print(json.dumps({{"ms": times, "verdict": verdict}}), flush=True)
"""


def _worker(root: Path, cache: Path, fresh: bool) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(cache))
    code = WORKER.format(bench=str(HERE), rows=json.dumps(ROWS), fresh=fresh)
    return subprocess.Popen(
        [sys.executable, "-c", code],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=root,
    )


def _ask(proc: subprocess.Popen[str], name: str, threads: int, reps: int) -> dict[str, Any]:
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(json.dumps([name, threads, reps]) + "\n")
    proc.stdin.flush()
    line = proc.stdout.readline()
    if not line:
        raise RuntimeError(f"worker died on {name!r}")
    out: dict[str, Any] = json.loads(line)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--base", required=True, help="checkout of the version to compare against")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--reps", type=int, default=5, help="calls per row per round")
    parser.add_argument("--threads", default="1,2")
    parser.add_argument("--rows", default=";".join(ROWS), help="semicolon-separated subset of the row names")
    parser.add_argument("--out", default="out/benchmarks")
    parser.add_argument("--fresh", action="store_true", help="build the inputs from arrays in every call")
    parser.add_argument("--tag", default="", help="suffix of the output name (ab_kernel<tag>.json)")
    args = parser.parse_args(argv)
    from polycheck.runtime import quiet_idle_threads

    quiet_idle_threads()  # what the CLI and the service do: the published figures are taken so
    base = Path(args.base).resolve()
    if not (base / "polycheck" / "__init__.py").is_file():
        parser.error(f"--base {base}: no polycheck/ there")
    threads = [int(t) for t in args.threads.split(",")]
    names = [n.strip() for n in args.rows.split(";") if n.strip()]
    workers = {
        "before": _worker(base, base / ".numba_cache", args.fresh),
        "after": _worker(REPO, REPO / ".numba_cache", args.fresh),
    }
    samples: dict[tuple[str, int, str], list[float]] = {}
    verdicts: dict[tuple[str, int, str], Any] = {}
    jobs = [(n, t) for n in names for t in threads]
    started = time.perf_counter()
    for r in range(args.rounds):
        random.shuffle(jobs)
        order = ["before", "after"] if r % 2 == 0 else ["after", "before"]
        for name, t in jobs:
            for side in order:
                got = _ask(workers[side], name, t, args.reps)
                samples.setdefault((name, t, side), []).extend(got["ms"])
                verdicts[(name, t, side)] = got["verdict"]
        print(
            f"round {r + 1}/{args.rounds} ({time.perf_counter() - started:.0f} s)",
            file=sys.stderr,
            flush=True,
        )
    for proc in workers.values():
        assert proc.stdin is not None
        proc.stdin.close()
        proc.wait()
    rows = []
    print("| row | threads | before ms | after ms | after / before | verdicts |")
    print("|---|---|---|---|---|---|")
    for name in names:
        for t in threads:
            b = statistics.median(samples[(name, t, "before")])
            a = statistics.median(samples[(name, t, "after")])
            vb, va = verdicts[(name, t, "before")], verdicts[(name, t, "after")]
            same = (
                vb["collides"] == va["collides"] and vb["pairs"] == va["pairs"] and vb["actor"] == va["actor"]
            )
            rows.append({"row": name, "threads": t, "before_ms": b, "after_ms": a, "same_verdicts": same})
            flag = (
                "same"
                if same
                else f"DIFFER ({vb['collides']}/{vb['pairs']} vs {va['collides']}/{va['pairs']})"
            )
            print(f"| {name} | {t} | {b:.2f} | {a:.2f} | {a / b:.2f} | {flag} |")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"base": str(base), "fresh": args.fresh, "command": " ".join(sys.argv), "rows": rows}
    (out / f"ab_kernel{args.tag}.json").write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
