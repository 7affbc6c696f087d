"""Every benchmark and experiment of the project, in one run, and the results page that collects them.

Usage::

    python benchmarks/run_all.py --quick                  # about 5 minutes: every script on a small setting
    python benchmarks/run_all.py                          # the full run (about 2.5 h on 2 cores, see below)
    python benchmarks/run_all.py --out benchmarks/results --page benchmarks/README.md   # the committed

Each step runs the script that owns its table (its exact command is printed and written on the page) into
``--out`` (default ``out/benchmarks``), then the page is written from the files there: ``--page`` (default
``OUT/README.md``). ``--page-only`` rebuilds the page from the files already in ``--out``. ``--only`` picks
steps. Full-run durations measured on the 2-core VM: kernel 6 min, certificate 28 min (3,000 cases per
family), cycle 1 min, safety 8 min, service 4 min, hostile corpus 2 min, model inference 1 min, fit study
5 min, experiments 33 min.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
JSON_TABLES = ("server", "model")  # steps whose script writes JSON only; the page renders their table


@dataclass(frozen=True)
class Step:
    """One benchmark: its commands (full and quick, with ``{out}``), the file(s) it writes, what it shows."""

    key: str
    title: str
    full: tuple[str, ...]
    quick: tuple[str, ...]
    table: str  # a markdown file (relative to --out) whose text goes on the page
    about: str
    committed: str = ""  # where the committed copy lives when not in benchmarks/results (repo-relative)


STEPS = (
    Step(
        "kernel",
        "Collision kernel against its peers (S1, S2, S2x5, S2x10, S3)",
        ("python benchmarks/bench_kernel.py --out {out}",),
        ("python benchmarks/bench_kernel.py --quick --only S1,S1c,S2 --out {out}",),
        "kernel.md",
        "polycheck's `check` side by side with python-fcl, shapely STRtree, numpy SAT and CommonRoad's "
        "checker, in one run, rows interleaved; verdicts compared with the scene references.",
    ),
    Step(
        "certificate",
        "The continuous certificate on adversarial families (independent oracle)",
        ("python benchmarks/certificate_audit.py --cases 3000 --fcl-every 10 --out {out}",),
        ("python benchmarks/certificate_audit.py --cases 60 --fcl-every 10 --out {out}",),
        "certificate.md",
        "Missed, late and early contacts, wrong actor/mode, thread mismatches and clearance errors of the "
        "numba kernels and the python-fcl backend, against dense numpy/shapely sampling.",
    ),
    Step(
        "cycle",
        "One planning cycle of the demo, by stage",
        ("python benchmarks/bench_cycle.py --cycles 40 --out {out}",),
        ("python benchmarks/bench_cycle.py --cycles 5 --out {out}",),
        "cycle.md",
        "Predict, sample, check (certified continuous, with and without the probability bound), choose; "
        "fresh objects every cycle.",
    ),
    Step(
        "safety",
        "Safety evaluation: does the check catch what really happens?",
        ("polycheck safety-eval --every 1 --out {out}/safety_eval",),
        ("polycheck safety-eval --quick --out {out}/safety_eval",),
        "safety_eval/safety_eval.md",
        "Recall and false alarms of plans checked against predictions, the truth being the recorded futures.",
        "results/safety_eval/safety_eval.md",
    ),
    Step(
        "server",
        "HTTP service under load",
        (
            "python benchmarks/make_payloads.py",
            "python benchmarks/bench_server.py --out {out}/server.json",
        ),
        (
            "python benchmarks/make_payloads.py",
            "python benchmarks/bench_server.py --quick --out {out}/server.json",
        ),
        "server.md",
        "Loopback, S1 payload, 1 and 8 clients, JSON, msgpack and the array-native body, a soak.",
    ),
    Step(
        "hostile",
        "Bounded work: the hostile-but-valid corpus against a one-core server",
        ("python benchmarks/bench_hostile.py --out {out}",),
        ("python benchmarks/bench_hostile.py --quick --out {out}",),
        "hostile.md",
        "Every request that used to stall the service (huge polygons, tiny scales, long fits, heavy shapes, "
        "over-budget bodies, slow bodies), its answer and time; a valid check's latency while they run; "
        "how soon a disconnect frees its slot.",
    ),
    Step(
        "batch",
        "Batch checking: local engine and Ray (polycheck batch)",
        (".venv-ray/bin/python benchmarks/bench_batch.py --out {out}",),
        (".venv-ray/bin/python benchmarks/bench_batch.py --requests 32 --reps 1 --out {out}",),
        "batch.md",
        "Logged S1 cycles through `polycheck batch`: this process against Ray with 1 and 2 workers, start-up "
        "apart, and the cluster size for a million cycles an hour. Runs in the Ray environment "
        "(`.venv-ray`, built by tests/test_batch_ray.py).",
    ),
    Step(
        "model",
        "Predictor inference",
        ("python benchmarks/bench_model.py --out {out}/model.json",),
        ("python benchmarks/bench_model.py --quick --out {out}/model.json",),
        "model.md",
        "100 actors × 6 modes, torch threads 1 and 2: the forward pass and the whole predict call.",
    ),
    Step(
        "fit",
        "The label-fitting study (paper Fig. 1)",
        ("polycheck fit-study --data ../shared/data/ngsim ../shared/data/sind --out {out}/fit_study",),
        ("polycheck fit-study --max-tracks 300 --no-plots --out {out}/fit_study",),
        "fit_study/fit_study.md",
        "How well polynomials of degree 2-4 fit recorded boxes.",
        "results/fit_study/fit_study.md",
    ),
    Step(
        "experiments",
        "The predictor's experiments (paper Tables I-IV, Figs. 5-6)",
        (
            "polycheck experiments --out {out}/model_experiments "
            "--pedestrians ../shared/data/sind/sotif_sind --jobs 2",
        ),
        ("polycheck experiments --quick --only table1 --out {out}/model_experiments --jobs 2",),
        "model_experiments/tables.md",
        "Polynomial heads against waypoints and constant velocity on NGSIM, SinD and ETH/UCY.",
        "results/model/tables.md",
    ),
)


def _json_table(out: Path, name: str) -> None:
    """Markdown for the two JSON-only results (server, model inference), written next to them."""
    path = out / f"{name}.json"
    if not path.is_file():
        return
    data = json.loads(path.read_text())
    if name == "server":
        text = data.get("table") or ""
        if isinstance(text, list):
            text = "\n".join(text)
    else:
        rows = data.get("results", [])
        machine = data.get("machine", {})
        versions = ", ".join(f"{k} {v}" for k, v in data.get("versions", {}).items())
        lines = [
            f"{data.get('benchmark', '')}; target {data.get('target', '-')}; "
            f"{machine.get('cpu', '?')}, {machine.get('cores', '?')} cores; {versions}.",
            "",
            "| torch threads | stage | median ms | p90 ms | min ms | repeats |",
            "|---|---|---|---|---|---|",
        ]
        for row in rows if isinstance(rows, list) else []:
            lines.append(
                f"| {row.get('threads')} | {row.get('stage')} | {row.get('median_ms', float('nan')):.2f} | "
                f"{row.get('p90_ms', float('nan')):.2f} | {row.get('min_ms', float('nan')):.2f} | "
                f"{row.get('repeats')} |"
            )
        text = "\n".join(lines)
    (out / f"{name}.md").write_text(str(text) + "\n")


def _machine() -> str:
    """The machine and the versions that matter to the figures, as one line."""
    import os
    from importlib import metadata

    versions = []
    for name in ("numpy", "numba", "python-fcl", "shapely", "torch", "fastapi", "uvicorn", "pydantic"):
        try:
            versions.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            continue
    cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, " + ", ".join(versions)


def _written(path: Path) -> str:
    """When ``path`` was written: its last commit's date when committed unchanged, else its mtime."""
    if not path.exists():
        return "not run"
    status = subprocess.run(
        ["git", "status", "--porcelain", "--", str(path)], cwd=REPO, capture_output=True, text=True
    )
    if status.returncode == 0 and not status.stdout.strip():
        log = subprocess.run(
            ["git", "log", "-1", "--format=%cs", "--", str(path)], cwd=REPO, capture_output=True, text=True
        )
        if log.returncode == 0 and log.stdout.strip():
            return log.stdout.strip() + " (its last commit)"
    return time.strftime("%Y-%m-%d", time.gmtime(path.stat().st_mtime))


def _relative(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def page(out: Path, steps: tuple[Step, ...], ran: dict[str, dict[str, object]]) -> str:
    """The results page: one section per step with its command, when and where it ran, and its table."""
    lines = [
        "# Results: every benchmark and experiment of the project",
        "",
        "Regenerated by `python benchmarks/run_all.py` (`--quick` for a 5-minute subset: not the published "
        "figures). Each section names the exact command that made its table, on which machine and when. The "
        "machine is a shared 2-core VM (timings vary by about ±30 % between runs; compare ratios within one "
        "run). Numbers quoted in the README come from these files.",
        "",
        f"Page built {time.strftime('%Y-%m-%d')} on {_machine()}.",
        "",
    ]
    for step in steps:
        info = ran.get(step.key, {})
        table_path = out / step.table
        if not table_path.is_file() and step.committed and not info:
            table_path = REPO / step.committed  # the committed figures live with their figures
        lines += [f"## {step.title}", "", step.about, ""]
        if info:
            commands = info["commands"]
            lines.append("Command: " + "; ".join(f"`{c}`" for c in commands))  # type: ignore[union-attr]
            lines.append(
                f"Ran: {info.get('date')}; {info.get('seconds', '?')} s"
                + (" (--quick: not the published figures)" if info.get("quick") else "")
                + f"; {_machine()}."
            )
        else:  # a committed table: it was made before this page; its own header says how, where possible
            lines.append("Command of the full run: " + "; ".join(f"`{c.format(out=out)}`" for c in step.full))
            source = table_path.with_suffix(".json")
            from_json = step.key in JSON_TABLES and source.is_file()  # the page made the table: date the JSON
            when = _written(source if from_json else table_path)
            lines.append(
                f"Table file: `{_relative(table_path)}`"
                + (f" (from `{source.name}`)" if from_json else "")
                + f", written {when}; the command, machine and versions "
                "of that run are in the table's own header where the script records them."
            )
        lines.append("")
        if table_path.is_file():
            # the table's own headings go under this section's
            lines += [
                "##" + line if line.startswith("#") else line
                for line in table_path.read_text().strip().splitlines()
            ]
        else:
            lines.append(f"(no `{step.table}` in `{out}`: run the step)")
        lines.append("")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--quick", action="store_true", help="every step on a small setting (about 5 minutes)"
    )
    parser.add_argument("--only", default="", help="comma-separated steps: " + ",".join(s.key for s in STEPS))
    parser.add_argument("--out", type=Path, default=Path("out/benchmarks"))
    parser.add_argument("--page", type=Path, default=None, help="the page to write (default OUT/README.md)")
    parser.add_argument("--page-only", action="store_true", help="only rebuild the page from OUT")
    args = parser.parse_args(argv)
    wanted = {k.strip() for k in args.only.split(",") if k.strip()}
    unknown = wanted - {s.key for s in STEPS}
    if unknown:
        parser.error(f"--only: unknown steps {sorted(unknown)}")
    steps = tuple(s for s in STEPS if not wanted or s.key in wanted)
    args.out.mkdir(parents=True, exist_ok=True)
    log_path = args.out / "run_all.json"
    ran: dict[str, dict[str, object]] = json.loads(log_path.read_text()) if log_path.is_file() else {}
    failed = []
    if not args.page_only:
        for step in steps:
            commands = [c.format(out=args.out) for c in (step.quick if args.quick else step.full)]
            started = time.perf_counter()
            ok = True
            for command in commands:
                print(f"== {step.key}: {command}", flush=True)
                if subprocess.run(command, shell=True, cwd=REPO).returncode != 0:
                    ok = False
                    failed.append(step.key)
                    break
            ran[step.key] = {
                "commands": commands,
                "seconds": round(time.perf_counter() - started),
                "date": time.strftime("%Y-%m-%d"),
                "quick": args.quick,
                "ok": ok,
            }
            log_path.write_text(json.dumps(ran, indent=1) + "\n")
    for name in JSON_TABLES:
        _json_table(args.out, name)
    target = args.page or args.out / "README.md"
    target.write_text(page(args.out, tuple(STEPS), ran))
    print(f"wrote {target}" + (f"; failed: {failed}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
