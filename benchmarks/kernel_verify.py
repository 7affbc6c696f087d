"""The verdict checks of ``bench_kernel.py``: every row against the scene references (S1/S2 at 10 Hz and
1 kHz, S3 against brute force, S2x5 copy 0 against S2).
"""

from __future__ import annotations

from typing import Any

import kernel_scenes as ks
import numpy as np
import peers
from kernel_rows import Row, Section

CONTINUOUS_TOL = 1e-3  # check()'s default tol (s)


DENSE_STEP = 1e-3  # the 1 kHz reference's step (s)


_LOOKS: dict[tuple[str, int, int, float], dict[str, Any]] = {}  # brute-force looks, shared by the rows


def to_steps(first_time: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(P,) index of each time in ``times`` (-1 for NaN)."""
    ft = np.asarray(first_time, dtype=np.float64)
    idx = np.clip(np.searchsorted(times, ft - 1e-7), 0, len(times) - 1)
    ok = np.isfinite(ft)
    if ok.any() and np.abs(times[idx[ok]] - ft[ok]).max() > 1e-6:
        raise AssertionError("a discrete first_time is not one of the instants")
    return np.where(ok, idx, -1)


def discrete_verdict(row: Row, times: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    v = row.verdict
    if isinstance(v, peers.PeerResult):
        return v.first_step, v.pair_first_step
    if row.kind == "polycheck":
        pair = None
        if row.config["pairs"]:
            pair = np.where(np.isfinite(v.pair_first_time), 0, -1)
        return to_steps(v.first_time, times), pair
    if hasattr(v, "pair_first_time"):  # reference.DenseResult
        return to_steps(v.first_time, times), np.where(np.isfinite(v.pair_first_time), 0, -1)
    raise TypeError(type(v))


def check_discrete(
    row: Row, times: np.ndarray, ref_steps: np.ndarray, ref_pairs: int | None, ref_name: str
) -> dict[str, Any]:
    first, pair = discrete_verdict(row, times)
    mism = np.flatnonzero(first != ref_steps)
    out: dict[str, Any] = {
        "against": ref_name,
        "plans": int((first >= 0).sum()),
        "reference_plans": int((ref_steps >= 0).sum()),
        "mismatch_plans": mism.tolist(),
    }
    ok = mism.size == 0
    if pair is not None:
        out["pairs"] = int((pair >= 0).sum())
        if ref_pairs is not None:
            out["reference_pairs"] = ref_pairs
            ok = ok and out["pairs"] == ref_pairs
    amb = getattr(row.verdict, "plan_ambiguous", None)
    if amb is not None:
        out["ambiguous_plans"] = np.flatnonzero(amb).tolist()
    out["ok"] = bool(ok)
    return out


def check_continuous(
    res: Any,
    ref_first: np.ndarray,
    ref_pairs: int | None,
    pairs: bool,
    between: np.ndarray | None,
    ref_name: str,
    scene: ks.BenchScene,
) -> dict[str, Any]:
    """Continuous verdicts against a dense (1 kHz) reference: the same colliding plans; for a true first
    contact t* in (t_ref - 1 ms, t_ref], first_time must lie in [t* - tol, t*], i.e. in
    (t_ref - 1 ms - tol, t_ref]. A plan reported earlier than that window, or not at all by the reference,
    is looked at by brute force on [first_time, first_time + tol] every 0.2 µs (numpy SAT): a confirmed
    overlap is a contact the 1 kHz sampling missed (fine), otherwise a near miss (fine below 10 cm, the
    contract's bound; its true distance is listed)."""
    got = np.isfinite(res.first_time)
    ref = np.isfinite(ref_first)
    missed = np.flatnonzero(ref & ~got)
    extra = np.flatnonzero(got & ~ref)
    both = ref & got
    early = np.flatnonzero(both & (res.first_time < ref_first - DENSE_STEP - CONTINUOUS_TOL - 1e-9))
    late = np.flatnonzero(both & (res.first_time > ref_first + 1e-9))
    regular = both.copy()
    regular[early] = False  # looked at below
    looked: dict[str, Any] = {}
    bad_looks = []
    for p in np.concatenate([extra, early]):
        p = int(p)
        ft = float(res.first_time[p])
        cache_key = (scene.name, p, int(res.actor[p]), ft)
        if cache_key not in _LOOKS:
            _LOOKS[cache_key] = ks.fine_contact(
                scene, p, int(res.actor[p]), ft - 1e-9, ft + CONTINUOUS_TOL + 1e-6
            )
        look = dict(_LOOKS[cache_key])
        look["first_time"] = ft
        look["actor"] = int(res.actor[p])
        looked[str(p)] = look
        if not look["contact"] and not look["min_distance_m"] < 0.1:
            bad_looks.append(p)
    out: dict[str, Any] = {
        "against": ref_name,
        "plans": int(got.sum()),
        "reference_plans": int(ref.sum()),
        "missed_plans": missed.tolist(),
        "extra_plans": extra.tolist(),
        "earlier_than_reference_plans": early.tolist(),
        "too_late_plans": late.tolist(),
        "brute_force_looks": looked,
        "unconfirmed_plans": bad_looks,
        "max_abs_dt_s": float(np.max(np.abs(res.first_time[regular] - ref_first[regular])))
        if regular.any()
        else 0.0,
    }
    ok = not (missed.size or late.size or bad_looks)
    if pairs:
        out["pairs"] = int(np.isfinite(res.pair_first_time).sum())
        if ref_pairs is not None:
            out["reference_pairs"] = ref_pairs
            ok = ok and (out["pairs"] == ref_pairs or extra.size > 0)
    if between is not None:
        found = [int(p) for p in between if got[p]]
        out["between_samples_plans"] = between.tolist()
        out["between_samples_found"] = found
        ok = ok and len(found) == len(between)
    out["ok"] = bool(ok)
    return out


def check_superset(res: Any, steps: np.ndarray, times: np.ndarray) -> dict[str, Any]:
    """Every plan colliding at an instant collides continuously, no later than that instant."""
    got = np.isfinite(res.first_time)
    disc = steps >= 0
    missed = np.flatnonzero(disc & ~got)
    later = np.flatnonzero(
        disc & got & (res.first_time > np.where(disc, times[np.maximum(steps, 0)], 0) + 1e-9)
    )
    return {
        "against": "discrete verdicts (continuous ⊇ discrete)",
        "missed_plans": missed.tolist(),
        "later_than_discrete_plans": later.tolist(),
        "plans": int(got.sum()),
        "discrete_plans": int(disc.sum()),
        "ok": not (missed.size or later.size),
    }


def ref_steps_of(first_time: np.ndarray, times: np.ndarray) -> np.ndarray:
    return to_steps(first_time, times)


def verify(section: Section, scene: ks.BenchScene, extra_ref: dict[str, Any]) -> None:
    times = scene.times
    ref10 = extra_ref.get("steps_10hz")
    ref10_pairs = extra_ref.get("pairs_10hz")
    ref1k = extra_ref.get("first_1khz")
    between = None
    if scene.ref_first_10hz is not None and scene.ref_first_1khz is not None:
        between = np.flatnonzero(~np.isfinite(scene.ref_first_10hz) & np.isfinite(scene.ref_first_1khz))
    for row in section.rows:
        if row.error or row.verdict is None or row.kind == "poses":
            continue
        if row.method == "CommonRoad box2d, OBB-sum swept":
            got = row.verdict.first_step >= 0
            ref = np.isfinite(scene.ref_first_1khz) if scene.ref_first_1khz is not None else None
            if ref is not None:
                row.check = {
                    "against": "1 kHz reference (context: not certified, not asserted)",
                    "plans": int(got.sum()),
                    "reference_plans": int(ref.sum()),
                    "missed_plans": np.flatnonzero(ref & ~got).tolist(),
                    "extra_plans": np.flatnonzero(got & ~ref).tolist(),
                    "ok": None,
                }
            continue
        if row.mode == "continuous" and row.kind == "polycheck":
            if ref1k is not None:
                row.check = check_continuous(
                    row.verdict,
                    ref1k,
                    extra_ref.get("pairs_1khz"),
                    row.config["pairs"],
                    between,
                    extra_ref["name_1khz"],
                    scene,
                )
            if ref10 is not None:
                row.check["superset_of_discrete"] = check_superset(row.verdict, ref10, times)
                if ref1k is None:
                    row.check.update({k: v for k, v in row.check["superset_of_discrete"].items()})
                row.check["ok"] = bool(row.check.get("ok", True) and row.check["superset_of_discrete"]["ok"])
            if "copy0" in extra_ref:
                n0, ref0 = extra_ref["copy0"]
                sub = type("Sub", (), {})()
                sub.first_time = row.verdict.first_time[:n0]
                sub.pair_first_time = row.verdict.pair_first_time[:n0]
                sub.actor = row.verdict.actor[:n0]
                c0 = check_continuous(
                    sub,
                    ref0,
                    extra_ref.get("copy0_pairs"),
                    row.config["pairs"],
                    None,
                    "copy 0 against S2's 1 kHz reference",
                    scene,
                )
                row.check["copy0"] = c0
                row.check["ok"] = bool(row.check.get("ok", True) and c0["ok"])
            continue
        if ref10 is not None:
            row.check = check_discrete(row, times, ref10, ref10_pairs, extra_ref["name_10hz"])
