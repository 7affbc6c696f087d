"""Kernel benchmark (issue 3): polycheck's ``check`` side by side with its peers, in one run, on S1–S3.

Usage::

    python benchmarks/bench_kernel.py [--quick] [--only S1,S1c,S2,S2x5,S2x10,S3,scaling] [--threads 1,2]

Scenes (``kernel_scenes.py``): S1 (200 plans × 50 actors, discrete at t = 0.1 … 8.0 s), S1c (S1
certified continuous), S2 (1000 plans × 100 actors × 6 modes, continuous), S2x5 / S2x10 (the S2 actors
against the S2 fan tiled 5 / 10 times), S3 (the densest NGSIM scene of the sample with 8 s of recording,
recorded futures as waypoint predictions, plans around one real car), and a scaling sweep over subsets of
S2 (``scaling``).

Rows (``peers.py``): polycheck (the whole ``check`` call, poses from coefficients included; every
combination of ``pairs``, ``clearance`` and thread count), numpy SAT (vectorised, every pair-step),
python-fcl (one ``collide`` per pair-step), shapely 2 STRtree per instant, the CommonRoad Drivability Checker
(``OBBTrajectoryBatch`` + ``trajectories_collision_dynamic_obstacles(method="box2d")``, build and query
timed separately and together) and, on S1, ``polycheck.testing.reference.dense_check``. The peers start from
numpy box poses at the instants; evaluating them (the "numpy poses" row) is *not* charged to the peers.

Timing: every row is run once untimed (JIT loading, verdicts), then the rows are repeated in interleaved
rounds (each round runs every row once, in a fresh random order) because the 2 cores are shared; we report the
median and the spread (p25–p75, min–max) of each row. The verdicts of every row are compared with the
reference (S1/S2: ``data/scenes/*_reference.json``; S3: a brute-force SAT at 10 Hz and 1 kHz computed
here; S2x5, S2x10: copy 0 against S2's reference, the rest against CommonRoad); any mismatch is listed
with its plan ids and makes the script exit with status 1 (after writing the results).

Modules: ``kernel_scenes`` (the scenes), ``peers`` (the peers' calls), ``kernel_rows`` (what each row times,
the sections), ``kernel_verify`` (verdicts against the references), ``kernel_report`` (targets, tables,
JSON); this script runs them, the fresh-process probes and the scaling sweep.

Writes ``benchmarks/results/kernel.json``, ``kernel.md`` and ``scaling.png``. ``--quick`` (< 1 min with a
warm numba cache) runs fewer repeats, drops the slowest peer rows and uses a smaller scaling grid.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import kernel_scenes as ks  # noqa: E402
import peers  # noqa: E402
from kernel_report import build_targets, evaluate_targets, fmt_value, print_table, row_json, write_markdown  # noqa: E402
from kernel_rows import Row, Section, run_rows, section_s1, section_s2, section_s3, section_tiled  # noqa: E402
from kernel_verify import ref_steps_of, verify  # noqa: E402

from polycheck.checking import check  # noqa: E402

RESULTS = HERE / "results"
ALL_PARTS = ("S1", "S1c", "S2", "S2x5", "S2x10", "S3", "scaling")


def run_probes(threads: int, quick: bool) -> dict[str, Any]:
    script = HERE / "kernel_probe.py"
    scene = str(ks.SCENES / "s2.npz")
    first_calls = []
    # one untimed run first: if polycheck's source changed since this process compiled, the numba cache is
    # rebuilt here and not inside a measured "first call after import"
    subprocess.run(
        [sys.executable, str(script), "--scene", scene, "--threads", str(threads)],
        capture_output=True,
        text=True,
        check=True,
    )
    for _ in range(1 if quick else 3):
        out = subprocess.run(
            [sys.executable, str(script), "--scene", scene, "--threads", str(threads)],
            capture_output=True,
            text=True,
            check=True,
        )
        first_calls.append(json.loads(out.stdout))
    rss = {}
    from kernel_probe import CONFIGS

    for name in list(CONFIGS)[:1] if quick else CONFIGS:
        out = subprocess.run(
            [
                sys.executable,
                str(script),
                "--scene",
                scene,
                "--threads",
                str(threads),
                "--mode",
                "rss",
                "--config",
                name,
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        rss[name] = json.loads(out.stdout)

    def med(key: str) -> float:
        return float(np.median([fc[key] for fc in first_calls]))

    return {
        "threads": threads,
        "import_ms": med("import_ms"),
        "first_call_ms": med("first_call_ms"),
        "second_call_ms": med("second_call_ms"),
        "first_call_growth_mib": med("first_call_growth_kib") / 1024.0,
        "runs": first_calls,
        "rss": rss,
    }


def run_scaling(
    s2: ks.BenchScene, s2x5: ks.BenchScene, threads: list[int], quick: bool
) -> list[dict[str, Any]]:
    """Time vs plans × actor-modes on subsets of S2 (plans evenly spaced, actors evenly spaced, all 6 modes);
    5000 plans = S2x5. Peers only where affordable (python-fcl <= 1.2M pair-steps, numpy SAT <= 12M,
    shapely <= 1.2M plan-actor-mode pairs)."""
    plan_counts = (50, 1000) if quick else (25, 100, 400, 1000, 5000)
    actor_counts = (5, 100) if quick else (5, 20, 100)
    reps = 1 if quick else 5
    points: list[dict[str, Any]] = []
    full_inp = s2x5.peer_input()
    n_steps = len(s2.times)
    for n_plans in plan_counts:
        base = s2x5 if n_plans > s2.n_plans else s2
        plan_idx = np.unique(np.linspace(0, base.n_plans - 1, n_plans).round().astype(int))
        plans = base.plans.select(plan_idx)
        for n_actors in actor_counts:
            actor_idx = np.unique(np.linspace(0, s2.pred.n_actors - 1, n_actors).round().astype(int))
            pred = s2.pred.select(actor_idx)
            am = int((pred.prob > 0).sum())
            cells: list[tuple[str, int, Callable[[], Any]]] = []
            for t in threads:
                for continuous in (True, False):
                    label = "polycheck continuous" if continuous else "polycheck discrete"
                    times = None if continuous else s2.times

                    def fn(times: Any = times, t: int = t, pred: Any = pred, plans: Any = plans) -> Any:
                        return check(pred, plans, times=times, clearance=False, pairs=True, threads=t)

                    cells.append((label, t, fn))
            inp = peers.subset(full_inp, plans=plan_idx, actors=actor_idx)  # S2x5's first 1000 plans are S2
            pair_steps = len(plan_idx) * am * n_steps
            cells.append(("CommonRoad box2d (build+query)", 1, lambda inp=inp: peers.run_commonroad(inp)))
            if len(plan_idx) * am <= 1_200_000 // (4 if quick else 1):
                cells.append(("shapely STRtree", 1, lambda inp=inp: peers.run_shapely(inp)))
            if pair_steps <= 12_000_000 // (4 if quick else 1):
                cells.append(("numpy SAT", 1, lambda inp=inp: peers.run_numpy_sat(inp)))
            if pair_steps <= 1_200_000 // (4 if quick else 1):
                cells.append(("python-fcl per pair", 1, lambda inp=inp: peers.run_fcl(inp)))
            samples: dict[tuple[str, int], list[float]] = {}
            live = []
            for m, t, fn in cells:  # untimed first run (JIT loading); drops what is not available
                try:
                    fn()
                except ImportError:  # an optional peer not installed
                    continue
                samples[(m, t)] = []
                live.append((m, t, fn))
            gc.collect()
            gc.freeze()
            for r in range(reps):
                for m, t, fn in live[r % max(1, len(live)) :] + live[: r % max(1, len(live))]:
                    gc.collect()
                    t0 = time.perf_counter()
                    fn()
                    samples[(m, t)].append(1e3 * (time.perf_counter() - t0))
            for (m, t), vals in samples.items():
                if vals:
                    points.append(
                        {
                            "method": m,
                            "threads": t,
                            "plans": len(plan_idx),
                            "actor_modes": am,
                            "product": len(plan_idx) * am,
                            "median_ms": float(np.median(vals)),
                            "min_ms": float(np.min(vals)),
                            "max_ms": float(np.max(vals)),
                            "n": len(vals),
                        }
                    )
        print(f"  [scaling] {n_plans} plans done", flush=True)
    return points


def plot_scaling(points: list[dict[str, Any]], path: Path, env: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 6))
    series: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for p in points:
        series.setdefault((p["method"], p["threads"]), []).append(p)
    styles = {
        "polycheck continuous": ("tab:blue", "o"),
        "polycheck discrete": ("tab:cyan", "s"),
        "CommonRoad box2d (build+query)": ("tab:red", "^"),
        "shapely STRtree": ("tab:green", "v"),
        "numpy SAT": ("tab:purple", "D"),
        "python-fcl per pair": ("tab:brown", "x"),
    }
    for (method, threads), pts in sorted(series.items()):
        # one line per method and thread count: the median over cells with the same product
        by_x: dict[int, list[float]] = {}
        for p in pts:
            by_x.setdefault(p["product"], []).append(p["median_ms"])
        xs = sorted(by_x)
        ys = [float(np.median(by_x[x])) for x in xs]
        color, marker = styles.get(method, ("black", "."))
        dashed = method.startswith("polycheck") and threads == 1
        ax.loglog(
            xs,
            ys,
            marker=marker,
            color=color,
            linestyle="--" if dashed else "-",
            label=f"{method}"
            + (f", {threads} thread{'s' if threads > 1 else ''}" if method.startswith("polycheck") else ""),
        )
    ax.set_xlabel("plans × actor-modes (80 instants / 8 s horizon)")
    ax.set_ylabel("median wall time per check (ms)")
    ax.set_title(
        f"polycheck kernel scaling on S2 subsets — {env.get('cpu', '?')}, {env.get('cores', '?')} cores"
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def parallel_overhead(threads: list[int], calls: int = 30) -> dict[str, float]:
    """Median wall time (ms) of a trivial numba ``prange`` kernel (1000 additions) per thread count, calls
    interleaved: the cost of one parallel region (fork/join of the threading layer) on this machine now."""
    import numba
    from numba import njit, prange

    @njit(parallel=True, cache=False)
    def tiny(x: np.ndarray) -> float:  # pragma: no cover - compiled
        acc = 0.0
        for i in prange(x.shape[0]):
            acc += x[i]
        return acc

    x = np.ones(1000)
    previous = numba.get_num_threads()
    samples: dict[int, list[float]] = {t: [] for t in threads}
    try:
        for t in threads:
            numba.set_num_threads(t)
            tiny(x)
        for _ in range(calls):
            for t in threads:
                numba.set_num_threads(t)
                t0 = time.perf_counter()
                tiny(x)
                samples[t].append(1e3 * (time.perf_counter() - t0))
    finally:
        numba.set_num_threads(previous)
    return {f"{t} thr": round(float(np.median(v)), 4) for t, v in samples.items()}


def environment() -> dict[str, Any]:
    import numba

    def version(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"

    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    repo = HERE.parent
    kernel_hash = hashlib.sha256()
    for p in sorted((repo / "polycheck").rglob("*.py")):
        kernel_hash.update(p.read_bytes())

    def git(*args: str) -> str:
        try:
            return subprocess.run(
                ["git", *args], cwd=repo, capture_output=True, text=True, check=True
            ).stdout.rstrip()
        except (OSError, subprocess.CalledProcessError):
            return "?"

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "affinity": len(os.sched_getaffinity(0)),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "numba": numba.__version__,
        "llvmlite": version("llvmlite"),
        "numpy": np.__version__,
        "python-fcl": version("python-fcl"),
        "shapely": version("shapely"),
        "commonroad-drivability-checker": version("commonroad-drivability-checker"),
        "commonroad-io": version("commonroad-io"),
        "matplotlib": version("matplotlib"),
        "polycheck": version("polycheck"),
        "git_head": git("rev-parse", "--short", "HEAD"),
        "polycheck_modified_files": [ln[3:] for ln in git("status", "--porcelain", "polycheck").splitlines()],
        "polycheck_source_sha256": kernel_hash.hexdigest()[:16],
        "numba_num_threads": int(numba.config.NUMBA_NUM_THREADS),
        "numba_default_threads": numba.get_num_threads(),
        "loadavg_start": list(os.getloadavg()),
        "env": {
            k: os.environ.get(k)
            for k in (
                "OMP_WAIT_POLICY",
                "NUMBA_THREADING_LAYER",
                "OMP_NUM_THREADS",
                "NUMBA_NUM_THREADS",
                "NUMBA_CACHE_DIR",
            )
        },
    }


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="fewer repeats and rows; under a minute")
    parser.add_argument("--only", default=",".join(ALL_PARTS), help=f"comma-separated subset of {ALL_PARTS}")
    parser.add_argument("--threads", default="1,2", help="polycheck thread counts, e.g. 1,2")
    parser.add_argument(
        "--out",
        default="out/benchmarks",
        help="results folder (default out/benchmarks; benchmarks/results refreshes the committed figures)",
    )
    parser.add_argument("--tag", default="", help="suffix of the output names (kernel<tag>.json, ...)")
    args = parser.parse_args()
    from polycheck.runtime import quiet_idle_threads

    quiet_idle_threads()  # what the CLI and the service do: the published figures are taken so
    parts = {p.strip() for p in args.only.split(",") if p.strip()}
    unknown = parts - set(ALL_PARTS)
    if unknown:
        parser.error(f"--only: unknown {sorted(unknown)}; choose from {ALL_PARTS}")
    import numba

    asked = sorted({int(t) for t in args.threads.split(",") if t.strip()})
    threads = [t for t in asked if 1 <= t <= numba.config.NUMBA_NUM_THREADS]
    if not threads:
        parser.error(
            f"--threads {args.threads}: this process can use 1..{numba.config.NUMBA_NUM_THREADS} threads"
        )
    if threads != asked:
        print(
            f"--threads: {sorted(set(asked) - set(threads))} skipped "
            f"(this process has {numba.config.NUMBA_NUM_THREADS} cores)"
        )
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/bench_kernel.py " + " ".join(sys.argv[1:])
    started = time.perf_counter()
    env = environment()
    env["parallel_region_ms_start"] = parallel_overhead(threads)
    print(
        f"polycheck kernel benchmark — {env['cpu']}, {env['cores']} cores, numba {env['numba']}, "
        f"threads {threads}",
        flush=True,
    )
    import commonroad_dc.pycrcc  # noqa: F401  # imports up front, not inside a timed row
    import fcl  # noqa: F401
    import shapely  # noqa: F401

    sections: list[Section] = []
    all_rows: dict[str, Row] = {}
    extra: dict[str, Any] = {}
    s2 = s2x5 = None

    if parts & {"S1", "S1c"}:
        s1 = ks.scene_s1()
        sec = section_s1(s1, parts, threads, args.quick)
        run_rows(sec.rows, "S1")
        verify(
            sec,
            s1,
            {
                "steps_10hz": ref_steps_of(s1.ref_first_10hz, s1.times),
                "pairs_10hz": s1.ref_pairs_10hz,
                "name_10hz": "s1_reference.json first_time_10hz",
                "first_1khz": s1.ref_first_1khz,
                "pairs_1khz": s1.ref_pairs_1khz,
                "name_1khz": "s1_reference.json first_time_1khz",
            },
        )
        sections.append(sec)
    if parts & {"S2", "S2x5", "S2x10", "scaling"}:
        s2 = ks.scene_s2()
    if "S2" in parts:
        assert s2 is not None
        sec = section_s2(s2, threads, args.quick)
        run_rows(sec.rows, "S2")
        verify(
            sec,
            s2,
            {
                "steps_10hz": ref_steps_of(s2.ref_first_10hz, s2.times),
                "pairs_10hz": s2.ref_pairs_10hz,
                "name_10hz": "s2_reference.json first_time_10hz",
                "first_1khz": s2.ref_first_1khz,
                "pairs_1khz": s2.ref_pairs_1khz,
                "name_1khz": "s2_reference.json first_time_1khz",
            },
        )
        sections.append(sec)
        print("  [S2] fresh-process probes (import, first call, RSS)", flush=True)
        extra["probes"] = run_probes(2 if 2 in threads else max(threads), args.quick)
    if parts & {"S2x5", "S2x10", "scaling"}:
        assert s2 is not None
        s2x5 = ks.scene_s2_tiled(s2, 5)
    for name in ("S2x5", "S2x10"):
        if name not in parts:
            continue
        assert s2 is not None and s2x5 is not None
        tiled = s2x5 if name == "S2x5" else ks.scene_s2_tiled(s2, 10)
        sec = section_tiled(tiled, threads, args.quick)
        run_rows(sec.rows, name)
        cr = next(r for r in sec.rows if r.method == "CommonRoad box2d")
        ref = {"copy0": (s2.n_plans, s2.ref_first_1khz), "copy0_pairs": s2.ref_pairs_1khz}
        if cr.verdict is not None:
            ref.update(
                {
                    "steps_10hz": cr.verdict.first_step,
                    "pairs_10hz": None,
                    "name_10hz": "CommonRoad box2d (first step per plan)",
                }
            )
        verify(sec, tiled, ref)
        cr.check = {}
        sections.append(sec)
    if "S3" in parts:
        s3 = ks.scene_s3()
        sec = section_s3(s3, threads, args.quick)
        inp = s3.peer_input()
        ref_sat, _ = peers.run_numpy_sat(inp)
        ref = {
            "steps_10hz": ref_sat.first_step,
            "pairs_10hz": int((ref_sat.pair_first_step >= 0).sum()),
            "name_10hz": "brute-force numpy SAT at the 80 instants",
        }
        if not args.quick:
            print("  [S3] 1 kHz brute-force reference", flush=True)
            ref.update(
                {
                    "first_1khz": ks.dense_reference(s3),
                    "pairs_1khz": None,
                    "name_1khz": "brute-force SAT at 1 kHz (this script)",
                }
            )
        run_rows(sec.rows, "S3")
        verify(sec, s3, ref)
        sec.info = dict(
            s3.info,
            discrete_reference_plans=int((ref_sat.first_step >= 0).sum()),
            discrete_reference_pairs=ref["pairs_10hz"],
        )
        sections.append(sec)
    scaling: list[dict[str, Any]] = []
    if "scaling" in parts:
        assert s2 is not None and s2x5 is not None
        print("  [scaling] S2 subsets", flush=True)
        scaling = run_scaling(s2, s2x5, threads, args.quick)

    import numba

    try:
        env["numba_threading_layer"] = numba.threading_layer()
    except ValueError:
        env["numba_threading_layer"] = "not initialised"
    env["loadavg_end"] = list(os.getloadavg())
    env["parallel_region_ms_end"] = parallel_overhead(threads)
    for sec in sections:
        for row in sec.rows:
            all_rows[row.key] = row
    targets = build_targets(parts, threads)
    evaluate_targets(all_rows, targets)
    # non-timing targets
    probes = extra.get("probes")
    if probes:
        targets.append(
            {
                "scene": "S2",
                "label": "first call after import (cached JIT) < 1 s",
                "kind": "max_ms",
                "value": 1000.0,
                "row": "",
                "measured": probes["first_call_ms"],
                "met": probes["first_call_ms"] < 1000.0,
            }
        )
        r = probes["rss"].get("pairs=True, clearance=False", {})
        if "growth_kib" in r:
            targets.append(
                {
                    "scene": "S2",
                    "label": "peak RSS growth ≤ 100 MB (one call, pairs=True, clearance=False;"
                    " JIT code loaded beforehand)",
                    "kind": "max_mb",
                    "value": 100.0,
                    "row": "",
                    "measured": r["growth_kib"] / 1024.0,
                    "met": r["growth_kib"] / 1024.0 <= 100.0,
                }
            )
        targets.append(
            {
                "scene": "S2",
                "label": "RSS growth over the first call incl. loading the JIT code ≤ 100 MB",
                "kind": "max_mb",
                "value": 100.0,
                "row": "",
                "measured": probes["first_call_growth_mib"],
                "met": probes["first_call_growth_mib"] <= 100.0,
            }
        )
    verdict_failures = []
    for sec in sections:
        for row in sec.rows:
            if row.check and row.check.get("ok") is False:
                verdict_failures.append(row.key)
    verdict_labels = {
        "S1": "identical verdicts of every discrete row vs s1_reference.json (10 Hz: 152 plans / 291 pairs)",
        "S1c": "continuous rows vs s1_reference.json 1 kHz (156 plans / 311 pairs) incl. the 4 plans that "
        "collide only between the 10 Hz samples",
        "S2": "continuous rows vs s2_reference.json 1 kHz (488 plans / 1,100 pairs; 9 between the samples), "
        "discrete rows and peers vs 10 Hz (479 / 1,082)",
        "S2x5": "copy 0 vs S2's 1 kHz reference; discrete polycheck vs CommonRoad; continuous ⊇ discrete",
        "S2x10": "copy 0 vs S2's 1 kHz reference; discrete polycheck vs CommonRoad; continuous ⊇ discrete",
        "S3": "discrete rows and peers vs a brute-force SAT at the instants; continuous vs 1 kHz brute force",
    }
    for key, label in verdict_labels.items():
        checked = [
            r for r in all_rows.values() if r.scene == key and r.check and r.check.get("ok") is not None
        ]
        if checked:
            bad = [r.key for r in checked if not r.check.get("ok")]
            targets.append(
                {
                    "scene": key,
                    "label": label,
                    "kind": "verdict",
                    "value": 0,
                    "row": "",
                    "measured": None,
                    "met": not bad,
                    "note": f"{len(checked)} rows checked" + (f"; mismatches in {bad}" if bad else ""),
                }
            )
    result: dict[str, Any] = {
        "command": command,
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
        "quick": args.quick,
        "threads": threads,
        "parts": sorted(parts),
        "environment": env,
        "wall_s": time.perf_counter() - started,
        "sections": {
            sec.name: {"info": sec.info, "rows": [row_json(r) for r in sec.rows]} for sec in sections
        },
        "targets": targets,
        "verdict_failures": verdict_failures,
        "scaling": scaling,
        **extra,
    }
    json_path, md_path, png_path = (
        out_dir / f"{stem}{args.tag}{ext}"
        for stem, ext in (("kernel", ".json"), ("kernel", ".md"), ("scaling", ".png"))
    )
    json_path.write_text(json.dumps(result, indent=1, default=str))
    write_markdown(md_path, result, sections, all_rows, targets, command)
    if scaling:
        plot_scaling(scaling, png_path, env)
    print_table(sections, all_rows)
    print(
        "\nTargets"
        + (" (a --quick run: fewer repeats, not the published figures)" if args.quick else "")
        + ":"
    )
    for t in targets:
        print(
            f"  [{t['scene']}] {t['label']}: {fmt_value(t)} → "
            f"{'n/a' if t.get('met') is None else ('met' if t['met'] else 'NOT met')} {t.get('note', '')}"
        )
    print(
        f"\nwrote {json_path}, {md_path}"
        + (f", {png_path}" if scaling else "")
        + f" in {time.perf_counter() - started:.0f} s"
    )
    if verdict_failures:
        print(f"VERDICT MISMATCH in {len(verdict_failures)} rows: {verdict_failures}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
