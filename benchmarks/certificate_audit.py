"""The continuous certificate's long audit: many cases of every adversarial family, counted.

Usage::

    python benchmarks/certificate_audit.py [--cases 5000] [--workers 2] [--fcl-every 10] [--out DIR]

Each case of :mod:`polycheck.testing.certificate` (one scene, its check options drawn from the seed) is
checked by the numba kernels (and, when it asks for 2 threads, again with 2 threads, bit for bit), every
``--fcl-every``-th by python-fcl too, and every reported and unreported first contact is judged against
the independent oracle (dense sampling of numpy/shapely geometry from the coefficients, bisected):
missed, late, early beyond ``tol`` (a graze within ``V tol 2^-20`` excepted), wrong actor/mode, thread
mismatches, clearance off by more than 1 cm. Writes ``certificate.json`` and ``certificate.md`` to ``--out``
(default ``out/benchmarks``; the committed figures are in ``benchmarks/results``) and exits 1 when any
violation was counted. The test suite runs the same audit on fewer cases (``tests/test_certificate.py``).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

from polycheck.testing import certificate as C

HERE = Path(__file__).resolve().parent
COLUMNS = (
    ("cases", "cases"),
    ("checked", "verdicts judged"),
    ("contacts", "true contacts"),
    ("missed", "missed"),
    ("late", "late"),
    ("early", "early"),
    ("wrong actor/mode", "wrong actor/mode"),
    ("grazes", "grazes"),
    ("threads differ", "threads differ"),
    ("clearance checked", "clearances judged"),
    ("clearance off", "clearance off > 1 cm"),
    ("fcl: checked", "fcl verdicts judged"),
    ("fcl: missed", "fcl missed"),
    ("fcl: late", "fcl late"),
    ("fcl: early", "fcl early"),
)


def table(results: dict[str, dict[str, int]]) -> str:
    """Markdown table of the counts, one row per family and a total."""
    head = "| family | " + " | ".join(name for _, name in COLUMNS) + " |"
    rule = "|---|" + "---|" * len(COLUMNS)
    rows = [head, rule]
    total: dict[str, int] = {}
    for family, counts in results.items():
        rows.append(f"| {family} | " + " | ".join(f"{counts.get(k, 0):,}" for k, _ in COLUMNS) + " |")
        for k, _ in COLUMNS:
            total[k] = total.get(k, 0) + counts.get(k, 0)
    rows.append("| **all** | " + " | ".join(f"**{total[k]:,}**" for k, _ in COLUMNS) + " |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=5000, help="cases per family")
    parser.add_argument("--start", type=int, default=100_000, help="first seed")
    parser.add_argument("--workers", type=int, default=2, help="spawned processes")
    parser.add_argument("--fcl-every", type=int, default=10, help="python-fcl on every n-th case (0: never)")
    parser.add_argument("--families", default=",".join(C.FAMILIES), help="comma-separated subset")
    parser.add_argument("--out", default="out/benchmarks", help="output folder")
    args = parser.parse_args(argv)
    from polycheck.runtime import quiet_idle_threads

    quiet_idle_threads()  # what the CLI and the service do: the published figures are taken so
    families = [f.strip() for f in args.families.split(",") if f.strip()]
    unknown = [f for f in families if f not in C.FAMILIES]
    if unknown or args.cases < 1 or args.workers < 1:
        parser.error(f"unknown families {unknown}" if unknown else "--cases and --workers must be >= 1")
    from tqdm import tqdm

    started = time.perf_counter()
    bar = tqdm(total=args.cases * len(families), unit="case", desc="certificate audit")
    results = C.audit_families(
        families,
        range(args.start, args.start + args.cases),
        workers=args.workers,
        fcl_every=args.fcl_every,
        progress=lambda _family, n: bar.update(n),
    )
    bar.close()
    seconds = time.perf_counter() - started
    counts = {family: dict(out.counts) for family, out in results.items()}
    problems = [line for out in results.values() for line in out.problems]
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {
        "command": "python benchmarks/certificate_audit.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "cases_per_family": args.cases,
        "seeds": [args.start, args.start + args.cases],
        "fcl_every": args.fcl_every,
        "seconds": round(seconds, 1),
        "machine": f"{platform.machine()}, {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d"),
    }
    (out_dir / "certificate.json").write_text(
        json.dumps({"meta": meta, "counts": counts, "problems": problems[:200]}, indent=1) + "\n"
    )
    md = (
        f"Made by `{meta['command']}` on {meta['date']} "
        f"({meta['seconds']:.0f} s, {args.workers} processes):\n\n" + table(counts) + "\n"
    )
    (out_dir / "certificate.md").write_text(md)
    print(md)
    for line in problems[:20]:
        print("  ", line)
    print(f"wrote {out_dir / 'certificate.json'} and {out_dir / 'certificate.md'}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
