"""``polycheck safety-eval``: does the check catch what really happens.

For many planning instants ``t0`` of recorded scenes, a recorded vehicle is the ego, candidate plans are
sampled from its state (on the scene's lane map where there is one, else in the ego frame), and the
**truth** is the certified continuous check of those plans against the *recorded* futures of the other
actors (waypoints). Each method then checks the same plans against a *prediction* made at ``t0``:

- ``poly continuous``: the shipped model's polynomial modes, certified continuous time;
- ``poly 10 Hz`` / ``poly 2 Hz``: the same predictions checked only at 10 Hz / 2 Hz instants (what sampled
  checkers do);
- ``WP 10 Hz``: a waypoint model's waypoints (``model/checkpoints/wp.pt``), linearly interpolated, at 10 Hz;
- ``CV continuous``: constant velocity;

each also with ``confidence`` inflation (alpha = 0.9, 0.99), and the polynomial predictions with
collision-probability thresholds (a plan is flagged when its lower bound reaches the threshold).

A plan is *flagged* when the method reports a contact (or a probability at the threshold). **Recall**: the
share of truly colliding plans flagged; **false-alarm rate**: the share of truly free plans flagged;
**first-contact error**: flagged time minus the true first contact, over truly colliding flagged plans;
**plans/s**: checking throughput. Misses of ``poly continuous`` come from the prediction; plans that
``poly continuous`` flags but ``poly 10 Hz`` misses (same predictions) come from sampling in time.

``--quick`` takes a few scenes; the default takes every scene of the data (the NGSIM and SinD CommonRoad
files of ``../shared/data`` when present, else the repository's sample) but those the shipped model trained
on (``--include-train`` keeps them), a ``t0`` every ``--every`` seconds and up to ``--egos`` egos per
``t0``. ``--data`` takes any track table (CSV/Parquet) or CommonRoad files.
Writes ``safety_eval.json``, ``safety_eval.md`` and ``safety_eval.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from polycheck.cli import Command

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
WP_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "wp.pt"
SPLITS = Path(__file__).resolve().parent / "splits" / "ngsim_vehicles.json"
THRESHOLDS = (0.01, 0.05, 0.2)
CONFIDENCES = (None, 0.9, 0.99)


class EvalError(Exception):
    """A bad input: one line, exit status 2."""


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data",
        nargs="+",
        type=Path,
        default=None,
        help="track tables or CommonRoad files/folders (default ../shared/data NGSIM + SinD, or data/sample)",
    )
    parser.add_argument("--quick", action="store_true", help="a few scenes and instants (a few minutes)")
    parser.add_argument(
        "--every", type=float, default=2.0, help="seconds between planning instants (default 2)"
    )
    parser.add_argument("--egos", type=int, default=2, help="egos per instant (default 2)")
    parser.add_argument("--plans", type=int, default=300, help="plans per instant (default 300)")
    parser.add_argument("--scenes", type=int, default=None, help="at most this many scenes")
    parser.add_argument(
        "--include-train",
        action="store_true",
        help="also the scenes the shipped model trained on (default: left out, see model/splits)",
    )
    parser.add_argument(
        "--truth-as-prediction",
        action="store_true",
        help="predict with the recorded futures (a sanity check: recall 1, false alarms 0)",
    )
    parser.add_argument("--out", type=Path, default=Path("out/safety-eval"), help="output folder")


@dataclass
class Tally:
    """Counts of one method over all plans."""

    flagged_true: int = 0
    colliding: int = 0
    flagged_free: int = 0
    free: int = 0
    time_errors: list[float] = field(default_factory=list)
    seconds: float = 0.0
    plans: int = 0

    def add(  # noqa: D102 - fold one cycle's flags into the counts
        self,
        flagged: np.ndarray,
        first: np.ndarray,
        truth: np.ndarray,
        true_first: np.ndarray,
        seconds: float,
    ) -> None:
        self.flagged_true += int((flagged & truth).sum())
        self.colliding += int(truth.sum())
        self.flagged_free += int((flagged & ~truth).sum())
        self.free += int((~truth).sum())
        both = flagged & truth & np.isfinite(first) & np.isfinite(true_first)
        self.time_errors.extend((first[both] - true_first[both]).tolist())
        self.seconds += seconds
        self.plans += int(truth.shape[0])

    def row(self) -> dict[str, Any]:  # noqa: D102 - the table row
        err = np.abs(np.array(self.time_errors)) if self.time_errors else np.array([np.nan])
        return {
            "recall": self.flagged_true / self.colliding if self.colliding else math.nan,
            "false_alarm": self.flagged_free / self.free if self.free else math.nan,
            "colliding": self.colliding,
            "free": self.free,
            "first_time_error_median_s": float(np.median(err)),
            "first_time_error_p90_s": float(np.percentile(err, 90)),
            "plans_per_s": self.plans / self.seconds if self.seconds > 0 else math.nan,
        }


def _inputs(args: argparse.Namespace) -> list[Path]:
    if args.data:
        for p in args.data:
            if not p.exists():
                raise EvalError(f"--data {p}: no such file or folder")
        return list(args.data)
    if (SHARED / "ngsim").is_dir():
        return (
            [SHARED / "ngsim", SHARED / "sind" / "commonroad_sind"]
            if (SHARED / "sind" / "commonroad_sind").is_dir()
            else [SHARED / "ngsim"]
        )
    return [REPO / "data" / "sample" / "commonroad"]


def _lane_maps(paths: list[Path]) -> dict[str, Any]:
    """Scene id -> LaneMap, from the first CommonRoad file of each scene (configurations share the map)."""
    from polycheck.io.commonroad import find_commonroad_files, scene_name_of
    from polycheck.lanes import LaneMap

    maps: dict[str, Any] = {}
    for f in find_commonroad_files(
        [p for p in paths if p.is_dir() or p.name.lower().endswith((".xml", ".xml.gz"))]
    ):
        name = scene_name_of(f.name)
        key = f"{f.parent.name}/{name}"
        if key not in maps:
            try:
                lm = LaneMap.from_commonroad(f)
            except ValueError:
                continue
            if len(lm):
                maps[key] = lm
    return maps


def _instants(
    table: Any, scene_id: str, every: float, history: float, horizon: float, egos: int
) -> list[tuple[float, str]]:
    tracks = [tr for tr in table.tracks() if tr.scene_id == scene_id and tr.agent_type == "vehicle"]
    if not tracks:
        return []
    lo = min(float(tr.t[0]) for tr in tracks) + history
    hi = max(float(tr.t[-1]) for tr in tracks) - horizon
    out = []
    for t0 in np.arange(lo, hi + 1e-9, every):
        ok = [
            tr.track_id
            for tr in tracks
            if tr.t[0] <= t0 - history + 1e-6
            and tr.t[-1] >= t0 + horizon - 1e-6
            and np.ptp(tr.xy[:, 0]) + np.ptp(tr.xy[:, 1]) > 5.0
        ]
        for k, ego in enumerate(sorted(ok)[:: max(1, len(ok) // max(egos, 1))][:egos]):
            out.append((float(round(t0, 6)), ego))
            del k
    return out


def _flags(res: Any, threshold: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    if threshold is None:
        return np.asarray(res.collides, dtype=bool), np.asarray(res.first_time, dtype=np.float64)
    prob = np.nan_to_num(np.asarray(res.probability, dtype=np.float64), nan=0.0)
    return prob >= threshold, np.asarray(res.first_time, dtype=np.float64)


def run(args: argparse.Namespace) -> int:
    """Run the evaluation; 0 on success, 2 on a bad input."""
    try:
        return _run(args)
    except EvalError as exc:
        print(f"polycheck safety-eval: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from polycheck.io import load_tracks

    if args.every <= 0 or args.egos < 1 or args.plans < 1:
        raise EvalError("--every must be > 0 and --egos, --plans >= 1")
    paths = _inputs(args)
    try:
        table = load_tracks(paths)
    except (ValueError, OSError) as exc:
        raise EvalError(f"--data: {exc}") from None
    maps = _lane_maps(paths)
    evaluator = Evaluator.load(args.truth_as_prediction, args.plans)
    scenes, trained = evaluated_scenes(table, args.include_train or args.truth_as_prediction)
    if args.quick:
        scenes = scenes[:: max(1, len(scenes) // 6)][:6]
    if args.scenes is not None:
        scenes = scenes[: args.scenes]
    every = args.every * (2 if args.quick else 1)
    egos = 1 if args.quick else args.egos
    work = [(s, t0, ego) for s in scenes for t0, ego in evaluator.instants(table, s, every, egos)]
    if not work:
        raise EvalError(
            "no planning instant: no vehicle is recorded for the model's history plus its horizon"
        )
    summary = Summary()
    started = time.perf_counter()
    for scene, t0, ego in tqdm(work, desc="safety-eval", unit="cycle"):
        summary.add(scene, evaluator.cycle(table, maps.get(scene), scene, t0, ego))
    seconds = time.perf_counter() - started
    report = summary.report(
        command="polycheck safety-eval " + " ".join(sys.argv[2:] if _from_cli() else []),
        data=[str(p) for p in paths],
        left_out=sorted(s for s in trained if s in set(table.scene_ids)),
        horizon_s=evaluator.horizon,
        plans=args.plans,
        seconds=seconds,
    )
    write_report(report, args.out)
    return 0


@dataclass
class Cycle:
    """One planning instant evaluated: ``status`` "ok", or why it was left out ("no actors", "no plans",
    "overlapping at t0"); for "ok", per method its flags, first contacts (s) and check seconds, and the
    truth (plans that truly collide, their true first contact)."""

    status: str
    methods: dict[str, tuple[np.ndarray, np.ndarray, float]] = field(default_factory=dict)
    true_hit: np.ndarray | None = None
    true_first: np.ndarray | None = None
    sampling_misses: int = 0


class Evaluator:
    """The models and settings that evaluate planning cycles: loaded once per process (a batch worker
    keeps one for all its shards)."""

    def __init__(self, predictor: Any, wp: Any, truth_as_prediction: bool, plans: int) -> None:
        self.predictor = predictor
        self.wp = wp
        self.truth_as_prediction = truth_as_prediction
        self.plans = plans
        self.history: float = predictor.history_s
        self.horizon: float = predictor.horizon_s
        self.times_10 = np.arange(1, round(self.horizon / 0.1) + 1) * 0.1
        self.times_2 = np.arange(1, round(self.horizon / 0.5) + 1) * 0.5
        self.warm = False

    @classmethod
    def load(cls, truth_as_prediction: bool = False, plans: int = 300) -> Evaluator:
        """The shipped polynomial model and, when shipped, the waypoint model (not with the truth)."""
        from polycheck_model.inference import DEFAULT_CHECKPOINT, Predictor

        predictor = Predictor.from_checkpoint(DEFAULT_CHECKPOINT)
        wp = (
            Predictor.from_checkpoint(WP_CHECKPOINT)
            if WP_CHECKPOINT.is_file() and not truth_as_prediction
            else None
        )
        return cls(predictor, wp, truth_as_prediction, plans)

    def instants(self, table: Any, scene: str, every: float, egos: int) -> list[tuple[float, str]]:
        """The planning instants ``(t0, ego id)`` of ``scene``."""
        return _instants(table, scene, every, self.history, self.horizon, egos)

    def cycle(self, table: Any, lane_map: Any, scene: str, t0: float, ego: str) -> Cycle:
        """Sample plans for ``ego`` at ``t0``, check them against the recorded futures (the truth) and
        against every method's prediction."""
        from polycheck_model.snapshots import predict_snapshot

        from polycheck.checking import check
        from polycheck.planning import Sampling, sample_plans
        from polycheck.snapshot import take_snapshot

        snap = take_snapshot(table, scene, t0, ego=ego, history_s=self.history, horizon_s=self.horizon)
        if not snap.actors:
            return Cycle("no actors")
        state = snap.ego_state()
        try:
            plans = sample_plans(
                state, lane_map, sampling=Sampling(horizon=self.horizon), max_plans=self.plans
            )
        except ValueError:
            return Cycle("no plans")
        truth_pred = snap.futures()
        truth = check(truth_pred, plans.plans, clearance=False, pairs=False)
        true_hit = np.asarray(truth.collides)
        true_first = np.asarray(truth.first_time)
        if np.all(true_first == 0.0):  # the recorded boxes already overlap at t0: no plan can avoid it
            return Cycle("overlapping at t0")
        if self.truth_as_prediction:
            poly = truth_pred
            cv = truth_pred
        else:
            centre_lines = None if lane_map is None else [ll.centre for ll in lane_map]
            poly, _ = predict_snapshot(snap, self.predictor, lanes=centre_lines)
            cv, _ = predict_snapshot(snap, None)
        methods: list[tuple[str, Any, dict[str, Any]]] = []
        for conf in CONFIDENCES:
            suffix = "" if conf is None else f", alpha {conf:g}"
            methods.append((f"poly continuous{suffix}", poly, {"confidence": conf}))
            methods.append((f"poly 10 Hz{suffix}", poly, {"confidence": conf, "times": self.times_10}))
            methods.append((f"poly 2 Hz{suffix}", poly, {"confidence": conf, "times": self.times_2}))
            if not self.truth_as_prediction:
                methods.append((f"CV continuous{suffix}", cv, {"confidence": conf}))
        if self.wp is not None:
            wpred, _ = predict_snapshot(snap, self.wp)
            for conf in CONFIDENCES:
                suffix = "" if conf is None else f", alpha {conf:g}"
                methods.append((f"WP 10 Hz{suffix}", wpred, {"confidence": conf, "times": self.times_10}))
        out = Cycle("ok", true_hit=true_hit, true_first=true_first)
        first_cycle = not self.warm
        for name, pred, opts in methods:
            t = time.perf_counter()
            try:
                res = check(pred, plans.plans, clearance=False, pairs=False, **opts)
                if first_cycle:  # compile (or load) outside the timing
                    t = time.perf_counter()
                    res = check(pred, plans.plans, clearance=False, pairs=False, **opts)
            except ValueError as exc:
                if "has no scales" in str(exc):  # the recorded futures carry no scales: no confidence rows
                    continue
                raise
            seconds = time.perf_counter() - t
            flagged, first = _flags(res)
            out.methods[name] = (flagged, first, seconds)
        if not self.truth_as_prediction:
            if first_cycle:
                check(poly, plans.plans, clearance=False, pairs=False, probability=True)
            t = time.perf_counter()
            res = check(poly, plans.plans, clearance=False, pairs=False, probability=True)
            seconds = time.perf_counter() - t
            for thr in THRESHOLDS:
                flagged, first = _flags(res, thr)
                out.methods[f"poly probability >= {thr:g}"] = (flagged, first, seconds)
        self.warm = True
        if "poly continuous" in out.methods and "poly 10 Hz" in out.methods:
            continuous, sampled = out.methods["poly continuous"][0], out.methods["poly 10 Hz"][0]
            out.sampling_misses = int((continuous & ~sampled & true_hit).sum())
        return out


def evaluated_scenes(table: Any, include_train: bool) -> tuple[list[str], set[str]]:
    """The scenes of ``table`` to evaluate (those the shipped model trained on left out unless
    ``include_train``) and the training scenes."""
    scenes = list(table.scene_ids)
    trained: set[str] = set()
    if not include_train and SPLITS.is_file():
        trained = {k for k, v in json.loads(SPLITS.read_text())["scenes"].items() if v == "train"}
        scenes = [s for s in scenes if s not in trained]
    return scenes, trained


@dataclass
class Summary:
    """The tallies of many cycles, in the order methods first appear; mergeable (batch shards)."""

    tallies: dict[str, Tally] = field(default_factory=dict)
    per_scene: dict[str, int] = field(default_factory=dict)
    sampling_misses: int = 0
    overlapping_at_t0: int = 0

    def add(self, scene: str, cycle: Cycle) -> None:
        """Fold one evaluated cycle in."""
        if cycle.status == "overlapping at t0":
            self.overlapping_at_t0 += 1
        if cycle.status != "ok":
            return
        assert cycle.true_hit is not None and cycle.true_first is not None
        self.per_scene[scene] = self.per_scene.get(scene, 0) + 1
        for name, (flagged, first, seconds) in cycle.methods.items():
            self.tallies.setdefault(name, Tally()).add(
                flagged, first, cycle.true_hit, cycle.true_first, seconds
            )
        self.sampling_misses += cycle.sampling_misses

    def merge(self, other: Summary) -> None:
        """Fold another summary in (its methods after this one's)."""
        for name, t in other.tallies.items():
            mine = self.tallies.setdefault(name, Tally())
            mine.flagged_true += t.flagged_true
            mine.colliding += t.colliding
            mine.flagged_free += t.flagged_free
            mine.free += t.free
            mine.time_errors.extend(t.time_errors)
            mine.seconds += t.seconds
            mine.plans += t.plans
        for scene, n in other.per_scene.items():
            self.per_scene[scene] = self.per_scene.get(scene, 0) + n
        self.sampling_misses += other.sampling_misses
        self.overlapping_at_t0 += other.overlapping_at_t0

    def to_json(self) -> dict[str, Any]:
        """Plain data (a batch shard's record)."""
        return {
            "tallies": {name: vars(t) for name, t in self.tallies.items()},
            "per_scene": self.per_scene,
            "sampling_misses": self.sampling_misses,
            "overlapping_at_t0": self.overlapping_at_t0,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Summary:
        """The inverse of :meth:`to_json`."""
        return cls(
            {name: Tally(**t) for name, t in data["tallies"].items()},
            dict(data["per_scene"]),
            int(data["sampling_misses"]),
            int(data["overlapping_at_t0"]),
        )

    def report(
        self,
        *,
        command: str,
        data: list[str],
        left_out: list[str],
        horizon_s: float,
        plans: int,
        seconds: float,
    ) -> dict[str, Any]:
        """The ``safety_eval.json`` report."""
        return {
            "command": command,
            "data": data,
            "cycles": sum(self.per_scene.values()),
            "scenes": len(self.per_scene),
            "left_out_train_scenes": left_out,
            "horizon_s": horizon_s,
            "plans_per_cycle": plans,
            "sampling_misses": self.sampling_misses,
            "skipped_overlapping_at_t0": self.overlapping_at_t0,
            "seconds": round(seconds, 1),
            "methods": {name: tally.row() for name, tally in self.tallies.items()},
        }


def write_report(report: dict[str, Any], out: Path) -> None:
    """``safety_eval.json``, ``.md`` and ``.png`` in ``out``; prints the table."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "safety_eval.json").write_text(json.dumps(report, indent=1) + "\n")
    md = _table(report)
    (out / "safety_eval.md").write_text(md)
    _plot(report, out / "safety_eval.png")
    print(md)
    print(
        f"wrote {out / 'safety_eval.json'}, {out / 'safety_eval.md'}, {out / 'safety_eval.png'} "
        f"({report['seconds']:.0f} s)"
    )


def _from_cli() -> bool:
    return len(sys.argv) > 1 and sys.argv[1] == "safety-eval"


def _table(report: dict[str, Any]) -> str:
    lines = [
        f"{report['cycles']} planning cycles in {report['scenes']} scenes "
        f"(the {len(report['left_out_train_scenes'])} NGSIM scenes the shipped model trained on left out), "
        f"{report['plans_per_cycle']} plans each, "
        f"horizon {report['horizon_s']:g} s; truth: certified check against the recorded futures "
        f"({report['skipped_overlapping_at_t0']} cycles left out: the ego's recorded box already overlapped "
        "another at t0).",
        "",
        "| method | recall | false-alarm rate | first-contact error median / p90 (s) | plans/s |",
        "|---|---|---|---|---|",
    ]
    for name, r in report["methods"].items():
        lines.append(
            f"| {name} | {r['recall']:.3f} ({r['colliding']:,} colliding) | "
            f"{r['false_alarm']:.3f} ({r['free']:,} free) | "
            f"{r['first_time_error_median_s']:.3f} / {r['first_time_error_p90_s']:.3f} | "
            f"{r['plans_per_s']:,.0f} |"
        )
    lines.append("")
    lines.append(
        f"Plans that the continuous check of the model's predictions flags but its 10 Hz sampling misses "
        f"(truly "
        f"colliding): {report['sampling_misses']:,}."
    )
    return "\n".join(lines) + "\n"


_FAMILY_COLOURS = {
    "poly continuous": "tab:blue",
    "poly 10 Hz": "tab:cyan",
    "poly 2 Hz": "tab:purple",
    "WP 10 Hz": "tab:green",
    "CV continuous": "tab:red",
    "poly probability": "tab:orange",
}


def _plot(report: dict[str, Any], path: Path) -> None:
    """Recall against false alarms: one colour per prediction and sampling, one marker per variant (plain,
    the two confidence inflations, probability thresholds), each family joined by a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(8.5, 5.8), dpi=130)
    families: dict[str, list[tuple[float, float, str]]] = {}
    for name, r in report["methods"].items():
        if not (math.isfinite(r["recall"]) and math.isfinite(r["false_alarm"])):
            continue
        if name.startswith("poly probability"):
            family, variant = "poly probability", name.split(">=")[-1].strip()
        else:
            family, _, variant = name.partition(", ")
        families.setdefault(family, []).append((r["false_alarm"], r["recall"], variant))
    markers = {"": "o", "alpha 0.9": "s", "alpha 0.99": "^"}
    for family, points in families.items():
        colour = _FAMILY_COLOURS.get(family, "0.3")
        points.sort()
        ax.plot([p[0] for p in points], [p[1] for p in points], "-", color=colour, lw=1.0, alpha=0.6)
        for fa, rec, variant in points:
            if family == "poly probability":
                ax.plot(fa, rec, "*", color=colour, ms=11, mec="k", mew=0.4)
                ax.annotate(
                    f"P ≥ {variant}", (fa, rec), xytext=(6, -10), textcoords="offset points", fontsize=7
                )
            else:
                ax.plot(fa, rec, markers.get(variant, "D"), color=colour, ms=8, mec="k", mew=0.4)
    handles = [Line2D([], [], color=_FAMILY_COLOURS.get(f, "0.3"), lw=2.5, label=f) for f in families]
    handles += [
        Line2D([], [], ls="", marker=m, color="0.5", mec="k", ms=7, label=v or "as predicted")
        for v, m in markers.items()
    ]
    handles.append(
        Line2D([], [], ls="", marker="*", color="0.5", mec="k", ms=10, label="probability threshold")
    )
    ax.set_xlabel("false-alarm rate (share of truly free plans flagged)")
    ax.set_ylabel("recall (share of truly colliding plans flagged)")
    ax.set_xlim(-0.02, 1)  # markers at a false-alarm rate of 0 stay whole
    low = min((r["recall"] for r in report["methods"].values() if math.isfinite(r["recall"])), default=0.0)
    ax.set_ylim(max(0.0, math.floor((low - 0.05) * 20) / 20), 1.005)
    ax.grid(alpha=0.3)
    ax.set_title(f"Safety evaluation: {report['cycles']} planning cycles, {report['scenes']} scenes")
    ax.legend(
        handles=handles,
        fontsize=8,
        loc="lower right",
        ncol=2,
        title="colour: prediction; marker: variant",
        title_fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


COMMAND = Command(
    help="does the check catch what really happens? recall and false alarms of predicted-and-checked plans "
    "against the recorded futures",
    add_arguments=_arguments,
    run=run,
    extra="model",
)
