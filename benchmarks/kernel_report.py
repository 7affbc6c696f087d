"""The targets and the report of ``bench_kernel.py``: which row meets which target, the markdown table, the
console table and the JSON rows.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from kernel_rows import PEER_SETUP, Row, Section, pc_key


def evaluate_targets(rows: dict[str, Row], targets: list[dict[str, Any]]) -> None:
    """Fill ``measured`` / ``met``: kind "max_ms" (the row's median <= value), "speedup" (the peer row
    ``compare`` is slower than the polycheck row by >= value), "max_ratio" (row / ``compare`` <= value). A
    polycheck row that is not available is replaced by its ``fallback`` (noted)."""
    for t in targets:
        if "measured" in t:
            continue
        row = rows.get(t["row"])
        fallback = rows.get(t.get("fallback", ""))
        if (row is None or row.median() is None) and fallback is not None and fallback.median() is not None:
            why = row.error if row is not None and row.error else "not run"
            t["note"] = f"{t['row'].split('/', 1)[1]}: {why}; compared with {fallback.key} instead"
            t["row"], row = fallback.key, fallback
        m = None if row is None else row.median()
        if m is None:
            t["measured"], t["met"] = None, None
            t.setdefault("note", row.error if row is not None and row.error else "not run")
            continue
        if t["kind"] == "max_ms":
            t["measured"], t["met"] = m, m <= t["value"]
            continue
        other = rows.get(t["compare"])
        om = None if other is None else other.median()
        if om is None:
            t["measured"], t["met"] = None, None
            t.setdefault(
                "note", other.error if other is not None and other.error else "comparison row not run"
            )
        elif t["kind"] == "speedup":
            t["measured"] = om / m
            t["met"] = t["measured"] >= t["value"]
        else:
            t["measured"] = m / om
            t["met"] = t["measured"] <= t["value"]


def _continuous_twin(key: str) -> str:
    """The continuous S1c row with the same flags as a discrete S1 row (fallback while discrete is
    missing)."""
    return key.replace("S1/", "S1c/", 1).replace("/discrete/", "/continuous/")


def build_targets(parts: set[str], threads: list[int]) -> list[dict[str, Any]]:
    top = 2 if 2 in threads else max(threads)
    out: list[dict[str, Any]] = []
    if "S1" in parts:
        for t in threads:
            for pairs, clearance, peer, value, what in (
                (False, False, "S1/CommonRoad box2d", 20.0, "same outputs: first step per plan"),
                (
                    True,
                    True,
                    "S1/CommonRoad box2d",
                    20.0,
                    "polycheck's default outputs: pair matrix + clearance",
                ),
                (True, False, "S1/python-fcl per pair", 500.0, "same outputs: pair matrix"),
            ):
                row = pc_key("S1", "discrete", pairs, clearance, t)
                name = peer.split("/", 1)[1]
                out.append(
                    {
                        "scene": "S1",
                        "kind": "speedup",
                        "value": value,
                        "row": row,
                        "compare": peer,
                        "fallback": _continuous_twin(row),
                        "label": f"≥ {value:g}× faster than {name} (build+query), {t} thr, {what} "
                        f"(polycheck discrete pairs={pairs}, clearance={clearance})",
                        "short": f"≥ {value:g}× ({t} thr, pairs={pairs}, clearance={clearance})",
                    }
                )
    if "S1c" in parts:
        for t in threads:
            for pairs in (True, False):
                out.append(
                    {
                        "scene": "S1c",
                        "kind": "max_ratio",
                        "value": 1.5,
                        "row": pc_key("S1c", "continuous", pairs, False, t),
                        "compare": pc_key("S1", "discrete", pairs, False, t),
                        "label": f"continuous ≤ 1.5× polycheck's discrete ({t} thr, pairs={pairs}, "
                        "clearance=False)",
                        "short": "≤ 1.5× discrete",
                    }
                )
    if "S2" in parts:
        for pairs, value in ((True, 5.0), (False, 3.0)):
            out.append(
                {
                    "scene": "S2",
                    "kind": "max_ms",
                    "value": value,
                    "row": pc_key("S2", "continuous", pairs, False, top),
                    "label": f"continuous, pairs={pairs}, clearance=False, {top} thr ≤ {value:g} ms",
                    "short": f"≤ {value:g} ms",
                }
            )
        out.append(
            {
                "scene": "S2",
                "kind": "max_ratio",
                "value": 5.0,
                "row": pc_key("S2", "continuous", True, False, top, probability=True),
                "compare": pc_key("S2", "continuous", True, False, top),
                "label": f"probability=True ≤ 5× the continuous check ({top} thr)",
                "short": "≤ 5× continuous",
            }
        )
        out.append(
            {
                "scene": "S2",
                "kind": "max_ratio",
                "value": 3.0,
                "row": pc_key("S2", "continuous", True, True, top),
                "compare": pc_key("S2", "continuous", True, False, top),
                "label": f"clearance=True ≤ 3× the continuous check ({top} thr, pairs=True)",
                "short": "≤ 3× continuous",
            }
        )
        for pairs in (True, False):  # a planner's cycle from fresh arrays against a cached re-check
            key = pc_key("S2", "continuous", pairs, False, top)
            out.append(
                {
                    "scene": "S2",
                    "kind": "max_ratio",
                    "value": 1.3,
                    "row": key,
                    "compare": key + "/cached",
                    "label": f"fresh arrays ≤ 1.3× the cached re-check ({top} thr, pairs={pairs})",
                    "short": "≤ 1.3× re-check",
                }
            )
    if "S1" in parts:
        for t in threads:
            key = pc_key("S1", "discrete", False, False, t)
            out.append(
                {
                    "scene": "S1",
                    "kind": "max_ratio",
                    "value": 1.3,
                    "row": key,
                    "compare": key + "/cached",
                    "label": f"fresh arrays ≤ 1.3× the cached re-check ({t} thr, pairs=False)",
                    "short": "≤ 1.3× re-check",
                }
            )
    for scene, limits in (("S2x5", ((True, 15.0), (False, 10.0))), ("S2x10", ((False, 20.0),))):
        if scene not in parts:
            continue
        for pairs, value in limits:
            out.append(
                {
                    "scene": scene,
                    "kind": "max_ms",
                    "value": value,
                    "row": pc_key(scene, "continuous", pairs, False, top),
                    "label": f"continuous, pairs={pairs}, clearance=False, {top} thr ≤ {value:g} ms",
                    "short": f"≤ {value:g} ms",
                }
            )
    return out


def fmt_ms(stat: dict[str, float] | None) -> str:
    if stat is None:
        return "—"
    m = stat["median"]
    digits = 2 if m < 10 else (1 if m < 100 else 0)
    return f"{m:.{digits}f} ({stat['p25']:.{digits}f}–{stat['p75']:.{digits}f}, n={stat['n']})"


def ratio_text(row: Row, rows: dict[str, Row]) -> str:
    m = row.median()
    if m is None or not row.compare:
        return ""
    parts = []
    for t, key in sorted(row.compare.items(), reverse=True):
        other = rows.get(key)
        om = None if other is None else other.median()
        if om is None:
            alt = key.replace("/discrete/", "/continuous/").replace("S1/", "S1c/")
            other = rows.get(alt)
            om = None if other is None else other.median()
            if om is None:
                continue
            parts.append(f"{m / om:.3g}× vs {t} thr (continuous)")
            continue
        parts.append(f"{m / om:.3g}× vs {t} thr")
    return "; ".join(parts)


def fmt_value(target: dict[str, Any]) -> str:
    """A target's measured value with its unit."""
    v = target.get("measured")
    if v is None:
        return "—"
    kind = target["kind"]
    if kind == "max_ms":
        return f"{v:.1f} ms" if v < 100 else f"{v:.0f} ms"
    if kind == "max_mb":
        return f"{v:.1f} MB"
    return f"{v:.3g}×"


def row_targets(row: Row, targets: list[dict[str, Any]]) -> tuple[str, str]:
    """Targets shown on a table row: speed-ups on the peer's row, the others on polycheck's."""
    mine = [
        t
        for t in targets
        if (t["kind"] == "speedup" and t.get("compare") == row.key)
        or (t["kind"] in ("max_ms", "max_ratio") and t["row"] == row.key)
    ]
    labels, mets = [], []
    for t in mine:
        labels.append(t["short"])
        mets.append("n/a" if t.get("met") is None else f"{'yes' if t['met'] else 'NO'} ({fmt_value(t)})")
    return "; ".join(labels), "; ".join(mets)


def write_markdown(
    path: Path,
    result: dict[str, Any],
    sections: list[Section],
    rows: dict[str, Row],
    targets: list[dict[str, Any]],
    command: str,
) -> None:
    env = result["environment"]
    lines = [
        "# Kernel benchmark (issue 3)",
        "",
        f"`{command}` — {result['finished']}. Machine: {env['cpu']}, {env['cores']} cores "
        f"(affinity {env['affinity']}), Python {env['python']}; numba {env['numba']} (threading layer "
        f"{env.get('numba_threading_layer', '?')}, NUMBA_NUM_THREADS={env['numba_num_threads']}), llvmlite "
        f"{env['llvmlite']}, numpy {env['numpy']}, python-fcl {env['python-fcl']}, shapely {env['shapely']}, "
        f"commonroad-drivability-checker {env['commonroad-drivability-checker']} (commonroad-io "
        f"{env['commonroad-io']}); polycheck at {env['git_head']} with modified files "
        f"{', '.join(env['polycheck_modified_files']) or 'none'} "
        f"(source sha256 {env['polycheck_source_sha256']}). "
        f"Load average at start {env['loadavg_start']}, at end {env.get('loadavg_end')}: "
        "the 2 cores are shared, "
        "rows are interleaved; times are medians with the p25–p75 spread. One parallel region of a trivial "
        f"numba kernel took {env.get('parallel_region_ms_start')} ms at the start and "
        f"{env.get('parallel_region_ms_end')} ms at the end (threading-layer fork/join cost on this machine "
        f"now); environment {env.get('env')}.",
        "",
        "Peers are single-threaded; they start from numpy box poses (the 'numpy poses' row, not charged to "
        "them). polycheck's time is the whole `check` call, poses evaluated from the coefficients inside. "
        "'ratio' = this row's median / the named polycheck row's median (for a peer: how many times faster "
        "polycheck is; for a continuous row: continuous / discrete).",
        "",
        "| scene | method | outputs computed | threads | median ms (p25–p75, n) | ratio to polycheck "
        "| target | met? |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for sec in sections:
        for row in sec.rows:
            if row.error:
                lines.append(
                    f"| {row.scene} | {row.method} | {row.outputs} | {row.threads} | not available: "
                    f"{row.error} | | {row_targets(row, targets)[0]} | n/a |"
                )
                continue
            tgt, met = row_targets(row, targets)
            lines.append(
                f"| {row.scene} | {row.method} | {row.outputs} | {row.threads} | {fmt_ms(row.stat())} | "
                f"{ratio_text(row, rows)} | {tgt} | {met} |"
            )
            if row.kind == "peer" and row.stat("build") is not None:
                lines.append(
                    f"| {row.scene} | {row.method} — build (objects from numpy poses) | | 1 | "
                    f"{fmt_ms(row.stat('build'))} | | | |"
                )
                lines.append(
                    f"| {row.scene} | {row.method} — query | | 1 | {fmt_ms(row.stat('query'))} | | | |"
                )
    lines += ["", "## How the peers are set up", ""] + [f"- {line}" for line in PEER_SETUP]
    lines += ["", "## Targets", "", "| scene | target | measured | met? | note |", "|---|---|---|---|---|"]
    for t in targets:
        lines.append(
            f"| {t['scene']} | {t['label']} | {fmt_value(t)} | "
            f"{'n/a' if t.get('met') is None else ('yes' if t['met'] else 'NO')} | {t.get('note', '')} |"
        )
    lines += [
        "",
        "## Verdicts",
        "",
        "| scene | method | threads | against | plans (ref) | pairs (ref) | ok | mismatches / notes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for sec in sections:
        for row in sec.rows:
            c = row.check
            if not c:
                continue
            notes = []
            for k in (
                "mismatch_plans",
                "missed_plans",
                "extra_plans",
                "earlier_than_reference_plans",
                "unconfirmed_plans",
                "too_late_plans",
                "later_than_discrete_plans",
                "ambiguous_plans",
            ):
                if c.get(k):
                    notes.append(f"{k}: {c[k]}")
            if "between_samples_plans" in c:
                notes.append(
                    f"between 10 Hz samples: {c['between_samples_plans']} → found "
                    f"{c['between_samples_found']}"
                )
            for p, look in c.get("brute_force_looks", {}).items():
                if look["contact"]:
                    notes.append(
                        f"plan {p}: overlap with actor {look['actor']} confirmed at {look['first_s']:.6f} s "
                        f"(first_time {look['first_time']:.6f} s) — a contact the 1 kHz sampling missed"
                    )
                else:
                    notes.append(
                        f"plan {p}: near miss with actor {look['actor']} at {look['first_time']:.6f} s, "
                        f"true distance {look['min_distance_m']:.2e} m"
                    )
            if "max_abs_dt_s" in c:
                notes.append(f"max |first_time − t_1kHz| (other plans) = {c['max_abs_dt_s'] * 1e3:.3f} ms")
            if "copy0" in c:
                notes.append(
                    f"copy 0 vs S2 1 kHz: ok={c['copy0']['ok']}, plans {c['copy0']['plans']}"
                    f"/{c['copy0']['reference_plans']}"
                )
            if "superset_of_discrete" in c and not c["superset_of_discrete"]["ok"]:
                notes.append(f"NOT a superset of the discrete verdicts: {c['superset_of_discrete']}")
            pairs = f"{c.get('pairs', '—')} ({c.get('reference_pairs', '—')})"
            ok = "context" if c.get("ok") is None else ("yes" if c["ok"] else "**NO**")
            lines.append(
                f"| {row.scene} | {row.method} | {row.threads} | {c['against']} | {c['plans']} "
                f"({c.get('reference_plans', '—')}) | {pairs} | {ok} | {'; '.join(notes)} |"
            )
    probes = result.get("probes")
    if probes:
        lines += [
            "",
            "## S2 in fresh processes",
            "",
            f"- import (`polycheck.checking`, `.predictions`, `.plans`, numba included): "
            f"{probes['import_ms']:.0f} ms (median of {len(probes['runs'])})",
            f"- first `check` after import (cached JIT; continuous, pairs=True, clearance=False, "
            f"{probes['threads']} threads): {probes['first_call_ms']:.0f} ms; second call "
            f"{probes['second_call_ms']:.1f} ms; RSS growth over the first call (JIT code included) "
            f"{probes['first_call_growth_mib']:.1f} MiB",
            "- the first call's `timing_ms` (medians): "
            + ", ".join(
                f"{k} {np.median([r['first_call_timing_ms'].get(k, 0.0) for r in probes['runs']]):.0f} ms"
                for k in probes["runs"][0]["first_call_timing_ms"]
            )
            + (
                " — over 5 s: the numba cache was stale (recompiled), not a cached-JIT figure"
                if probes["first_call_ms"] > 5000
                else ""
            ),
        ]
        for name, r in probes["rss"].items():
            if "error" in r:
                lines.append(f"- peak RSS growth, {name}: not available ({r['error']})")
            else:
                lines.append(
                    f"- peak RSS growth of one S2 call, {name} (JIT code loaded beforehand): "
                    f"{r['growth_kib'] / 1024:.1f} MiB (call {r['call_ms']:.0f} ms)"
                )
    prob_row = rows.get(pc_key("S2", "continuous", True, False, max(result["threads"]), probability=True))
    if prob_row is not None and prob_row.verdict is not None and not prob_row.error:
        lines.append(f"- probability=True: {prob_row.verdict.integrals} integrals")
    lines += [
        "",
        "## Where polycheck's time goes (median `timing_ms` per phase)",
        "",
        "'other' = `timing_ms.total` minus the named phases (plan grouping, allocations, result assembly).",
        "",
        "| scene | row | threads | wall | prepare | bounds | kernel | clearance | probability | other |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sec in sections:
        for row in sec.rows:
            if row.kind != "polycheck" or row.error or not row.samples:
                continue
            cells = [
                fmt_short(row.median(p))
                for p in (
                    "total",
                    "timing_ms.prepare",
                    "timing_ms.bounds",
                    "timing_ms.kernel",
                    "timing_ms.clearance",
                    "timing_ms.probability",
                )
            ]
            named = ("prepare", "bounds", "kernel", "clearance", "probability")
            other = [
                sample["timing_ms.total"] - sum(sample.get(f"timing_ms.{k}", 0.0) for k in named)
                for sample in row.samples
                if "timing_ms.total" in sample
            ]
            cells.append(fmt_short(float(np.median(other))) if other else "—")
            lines.append(f"| {row.scene} | {row.method} | {row.threads} | " + " | ".join(cells) + " |")
    for sec in sections:
        if sec.info:
            lines += [
                "",
                f"## Scene {sec.name}",
                "",
                "```",
                json.dumps(sec.info, indent=1, default=str),
                "```",
            ]
    if result.get("scaling"):
        lines += [
            "",
            "## Scaling (`scaling.png`)",
            "",
            "| method | threads | plans | actor-modes | median ms | n |",
            "|---|---|---|---|---|---|",
        ]
        for p in result["scaling"]:
            lines.append(
                f"| {p['method']} | {p['threads']} | {p['plans']} | {p['actor_modes']} | "
                f"{p['median_ms']:.3g} | {p['n']} |"
            )
    path.write_text("\n".join(lines) + "\n")


def fmt_short(v: float | None) -> str:
    if v is None:
        return "—"
    return f"{v:.0f}" if abs(v) >= 1000 else f"{v:.3g}"


def print_table(sections: list[Section], rows: dict[str, Row]) -> None:
    print()
    print(f"{'scene':6} {'method':58} {'thr':>3} {'median ms':>10} {'p25':>9} {'p75':>9} {'n':>3}  ratio")
    for sec in sections:
        for row in sec.rows:
            s = row.stat()
            if s is None:
                print(f"{row.scene:6} {row.method[:58]:58} {row.threads:>3} {'n/a':>10}  {row.error or ''}")
                continue
            print(
                f"{row.scene:6} {row.method[:58]:58} {row.threads:>3} {s['median']:10.3f} {s['p25']:9.3f} "
                f"{s['p75']:9.3f} {s['n']:3d}  {ratio_text(row, rows)}"
            )
            if row.kind == "peer" and row.stat("build") is not None:
                for ph in ("build", "query"):
                    p = row.stat(ph)
                    assert p is not None
                    print(
                        f"{'':6} {'  — ' + ph:58} {1:>3} {p['median']:10.3f} {p['p25']:9.3f} {p['p75']:9.3f}"
                    )


def row_json(row: Row) -> dict[str, Any]:
    phases = sorted({k for s in row.samples for k in s})
    extra: dict[str, Any] = {}
    if row.kind == "polycheck" and row.verdict is not None and not row.error:
        v = row.verdict
        extra = {
            "plans_colliding": int(v.collides.sum()),
            "pairs_colliding": int(np.isfinite(v.pair_first_time).sum()),
            "degenerate_heading_intervals": int(v.degenerate_heading_intervals),
            "integrals": int(v.integrals),
            "plans_with_probability": int((np.nan_to_num(v.probability) > 0).sum()),
            "probability_max": float(np.nanmax(v.probability)) if np.isfinite(v.probability).any() else None,
        }
    return {
        "key": row.key,
        "scene": row.scene,
        "method": row.method,
        "outputs": row.outputs,
        "threads": row.threads,
        "kind": row.kind,
        "mode": row.mode,
        "config": row.config,
        "error": row.error,
        "stats": {p: row.stat(p) for p in phases},
        "samples_ms": [s.get("total") for s in row.samples],
        "check": row.check,
        "compare": row.compare,
        **extra,
    }
