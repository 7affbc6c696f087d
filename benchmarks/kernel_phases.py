"""Where the time of a check goes: the phases of ``CheckResult.timing_ms`` on the benchmark's target rows.

    python benchmarks/kernel_phases.py [--repeats 15] [--out benchmarks/results]

For each row (the scenes and options of ``bench_kernel.py``'s targets), a planner's cycle from fresh arrays
(``BenchScene.build`` then ``check``) and a re-check of the cached objects, rounds interleaved; the medians
of the build time and of each phase ``check`` reports: ``prepare`` (validating the arguments and making
the kernel tables; both cached on the objects), ``bounds`` (broad phase), ``kernel`` (first
contacts / pair matrix), ``clearance``, ``probability``, ``total``. Writes ``kernel_phases.json`` and
``kernel_phases.md``; the README's explanation of the missed targets quotes them. ``rest`` is the check's
total minus its phases (threads, buffers, the result).
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import kernel_scenes as ks

from polycheck.checking import check
from polycheck.runtime import quiet_idle_threads

#: (label, scene, threads, options)
ROWS: list[tuple[str, str, int, dict[str, Any]]] = [
    ("S1 discrete, first contact", "S1", 1, {"times": ks.TIMES_10HZ, "pairs": False, "clearance": False}),
    ("S1c continuous, first contact", "S1", 1, {"pairs": False, "clearance": False}),
    ("S1c continuous, pair matrix", "S1", 1, {"pairs": True, "clearance": False}),
    ("S2 continuous, first contact", "S2", 2, {"pairs": False, "clearance": False}),
    ("S2 continuous, pair matrix", "S2", 2, {"pairs": True, "clearance": False}),
    ("S2 + clearance", "S2", 2, {"pairs": True, "clearance": True}),
    ("S2 + probability", "S2", 2, {"pairs": True, "clearance": False, "probability": True}),
    ("S2x10 continuous, first contact", "S2x10", 2, {"pairs": False, "clearance": False}),
]
PHASES = ("build", "prepare", "bounds", "kernel", "clearance", "probability")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--out", type=Path, default=Path("out/benchmarks"))
    args = parser.parse_args()
    quiet_idle_threads()
    s2 = ks.scene_s2()
    scenes = {"S1": ks.scene_s1(), "S2": s2, "S2x10": ks.scene_s2_tiled(s2, 10)}
    samples: dict[tuple[str, bool], dict[str, list[float]]] = {}

    def run(label: str, scene: str, threads: int, options: dict[str, Any], fresh: bool) -> None:
        s = scenes[scene]
        assert s.build is not None
        t0 = time.perf_counter()
        pred, plans = s.build() if fresh else (s.pred, s.plans)
        built = 1e3 * (time.perf_counter() - t0)
        result = check(pred, plans, threads=threads, **options)
        phases = samples.setdefault((label, fresh), {})
        phases.setdefault("build", []).append(built if fresh else 0.0)
        for key, value in result.timing_ms.items():
            phases.setdefault(key, []).append(float(value))

    cells = [(row, fresh) for row in ROWS for fresh in (True, False)]
    for (label, scene, threads, options), fresh in cells:  # untimed: JIT loading
        run(label, scene, threads, options, fresh)
    samples.clear()
    rng = random.Random(0)
    for _ in range(args.repeats):
        rng.shuffle(cells)
        for (label, scene, threads, options), fresh in cells:
            run(label, scene, threads, options, fresh)
    table = []
    for label, scene, threads, _ in ROWS:
        for fresh in (True, False):
            phases = samples[(label, fresh)]
            med = {k: statistics.median(v) for k, v in phases.items()}
            table.append({"row": label, "scene": scene, "threads": threads, "fresh": fresh, "median_ms": med})
    lines = [
        "| row | threads | arrays | build | prepare | bounds | kernel | clearance | probability | rest "
        "| check total | build + check |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for entry in table:
        m = entry["median_ms"]
        rest = m["total"] - sum(m.get(k, 0.0) for k in PHASES if k != "build")
        cells_md = [f"{m[k]:.2f}" if k in m else "—" for k in PHASES]
        lines.append(
            f"| {entry['row']} | {entry['threads']} | {'fresh' if entry['fresh'] else 'cached'} | "
            + " | ".join(cells_md)
            + f" | {rest:.2f} | {m['total']:.2f} | {m.get('build', 0.0) + m['total']:.2f} |"
        )
    text = "\n".join(lines)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    head = f"Medians of {args.repeats} interleaved rounds (ms); `python benchmarks/kernel_phases.py`."
    (args.out / "kernel_phases.md").write_text(f"{head}\n\n{text}\n")
    (args.out / "kernel_phases.json").write_text(
        json.dumps(
            {"command": " ".join(["python", *sys.argv]), "repeats": args.repeats, "rows": table}, indent=2
        )
        + "\n"
    )
    print(f"wrote {args.out / 'kernel_phases.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
