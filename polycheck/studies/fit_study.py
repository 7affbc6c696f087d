"""The label-fitting study (paper Fig. 1): how well P2/P3/P4 polynomials fit recorded boxes.

For every track long enough, one window per track (its first ``horizon`` seconds, taken by time, so
non-uniform timestamps are fine) is fitted by :func:`polycheck.fit` at each degree, and the paper's metric,
the max corner error over the window, is recorded for three rows:

- ``refined``: the paper's objective (normalised rotation), i.e. :func:`polycheck.fit`;
- ``linear``: the linear start alone (least squares on the unnormalised sin/cos);
- ``centroid``: the centroid error alone (the max over the window of ``|delta c|``), a floor for both.

The study reports the cumulative fraction of windows against the max corner error, per agent type and
horizon, the fractions below the paper's 1.3 m beside the paper's 96.0 % / 99.5 % (P2 / P3, 8 s vehicles),
the window counts, where fits fail most (stop-and-go, jerk) and a picture of the worst window.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from polycheck._typing import NDArrayFloat
from polycheck.cli import Command
from polycheck.fitting import FitInfo, corner_errors, fit

#: The paper's reference: fraction of 8 s vehicle windows with max corner error below 1.3 m.
PAPER_BELOW_1_3M_8S_VEHICLES: dict[str, float] = {"P2": 0.960, "P3": 0.995}
#: Our earlier measurement on NGSIM with the linear fit (PAPER.md), for the side-by-side table.
PAPER_MD_NGSIM_LINEAR: dict[str, dict[str, float]] = {
    "8.0": {"P2": 0.791, "P3": 0.967, "P4": 0.984},
    "4.0": {"P2": 0.990, "P3": 0.996, "P4": 0.998},
}
THRESHOLD_M = 1.3
NGSIM_LOCATIONS = ("US101", "Lankershim", "Peachtree")
REFERENCE_GROUP = "NGSIM vehicle"
REPORT_THRESHOLDS_M = (0.1, 0.25, 0.5, 1.0, 1.3, 2.0)
ROWS = ("refined", "linear", "centroid")
#: A window "stops and goes" when its speed falls below the first and exceeds the second value (m/s).
STOP_SPEED, GO_SPEED = 0.5, 3.0


@dataclass
class WindowSet:
    """The windows of one agent type and horizon: recorded samples and per-window results."""

    agent_type: str
    horizon: float
    keys: list[tuple[str, str]] = field(default_factory=list)  # (scene_id, track_id)
    times: list[NDArrayFloat] = field(default_factory=list)  # (K,) s from the window start
    poses: list[NDArrayFloat] = field(default_factory=list)  # (K, 3)
    extents: list[NDArrayFloat] = field(default_factory=list)  # (2,)
    errors: dict[str, dict[str, list[float]]] = field(default_factory=dict)  # degree -> row -> (N,)
    features: dict[str, list[float]] = field(default_factory=dict)


def window_of(
    t: NDArrayFloat, poses: NDArrayFloat, horizon: float
) -> tuple[NDArrayFloat, NDArrayFloat] | None:
    """The first ``horizon`` seconds of a track, by time: ``(K,)`` times from 0 and ``(K, 3)`` poses.

    None when the track is shorter than ``horizon``. A tolerance of a quarter of the smallest step absorbs
    timestamps that are not exactly uniform (SinD's 100.1 ms steps; the SinD CommonRoad files' 0.5 s steps
    with a 0.1 s step at each window boundary): the window runs through the first sample at or after
    ``horizon - tol``, so on sparse tracks it may end slightly after ``horizon``; the fit then uses that
    last time as its horizon.
    """
    if t.shape[0] < 2:
        return None
    tol = 0.25 * float(np.min(np.diff(t)))
    rel = t - t[0]
    reach = np.flatnonzero(rel >= horizon - tol)
    if reach.size == 0:
        return None
    end = int(reach[0]) + 1  # through the first sample that reaches the horizon (sparse tracks overshoot)
    return rel[:end], poses[:end]


def window_features(times: NDArrayFloat, poses: NDArrayFloat) -> dict[str, float]:
    """Per-window descriptors from finite differences of the recorded centroid (for the failure analysis)."""
    dt = np.diff(times)
    vel = np.diff(poses[:, :2], axis=0) / dt[:, None]
    speed = np.hypot(vel[:, 0], vel[:, 1])
    acc = np.diff(vel, axis=0) / dt[1:, None] if len(dt) > 1 else np.zeros((0, 2))
    jerk = np.diff(acc, axis=0) / dt[2:, None] if len(dt) > 2 else np.zeros((0, 2))
    stop_go = bool(speed.min(initial=np.inf) < STOP_SPEED and speed.max(initial=0.0) > GO_SPEED)
    yaw = poses[:, 2]
    turn = float(np.ptp(np.unwrap(yaw))) if np.isfinite(yaw).all() else float("nan")
    return {
        "min_speed": float(speed.min(initial=np.inf)),
        "max_speed": float(speed.max(initial=0.0)),
        "stop_and_go": float(stop_go),
        "max_jerk": float(np.hypot(jerk[:, 0], jerk[:, 1]).max(initial=0.0)),
        "heading_change": turn,
    }


def group_of(scene_id: str, agent_type: str) -> str:
    """The study's group: data set and agent type, e.g. ``"NGSIM vehicle"``, ``"SinD pedestrian"``.

    Data sets differ in sampling (NGSIM 10 Hz; the SinD CommonRoad files 0.5 s) and noise, so they are
    reported apart; the paper's and our earlier reference figures are for NGSIM vehicles.
    """
    location = scene_id.split("/", 1)[0]
    dataset = (
        "SinD" if location.startswith("SinD") else ("NGSIM" if location in NGSIM_LOCATIONS else location)
    )
    return f"{dataset} {agent_type}"


def collect_windows(tracks: Sequence[Any], horizons: Sequence[float]) -> dict[tuple[str, float], WindowSet]:
    """Group one window per track by (data set and agent type, horizon).

    ``tracks``: objects with ``t``, ``poses``, ``length``, ``width``, ``agent_type``, ``scene_id``,
    ``track_id`` (:class:`polycheck.tracks.Track`)."""
    sets: dict[tuple[str, float], WindowSet] = {}
    for track in tracks:
        for horizon in horizons:
            window = window_of(np.asarray(track.t), np.asarray(track.poses), horizon)
            if window is None:
                continue
            key = (group_of(str(track.scene_id), str(track.agent_type)), float(horizon))
            ws = sets.setdefault(key, WindowSet(agent_type=key[0], horizon=key[1]))
            ws.keys.append((str(track.scene_id), str(track.track_id)))
            ws.times.append(window[0])
            ws.poses.append(window[1])
            ws.extents.append(np.array([track.length, track.width], dtype=np.float64))
    return sets


def _fit_rows(
    job: tuple[list[NDArrayFloat], list[NDArrayFloat], list[NDArrayFloat], int],
) -> dict[str, list[float]]:
    """Max corner errors of the three rows for a batch of windows at one degree (runs in a worker)."""
    times_list, poses_list, extents, degree = job
    rows: dict[str, list[float]] = {row: [] for row in ROWS}
    for times, poses, extent in zip(times_list, poses_list, extents, strict=True):
        traj, info = fit(times, poses, degree, extent=extent, return_info=True)
        assert isinstance(info, FitInfo)
        rows["refined"].append(float(corner_errors(traj, times, poses, extent).max()))
        try:
            rows["linear"].append(float(corner_errors(info.linear, times, poses, extent).max()))
        except ValueError:  # the plain linear fit's (s, c) passes through the origin: heading undefined
            rows["linear"].append(float("inf"))
        centre = np.linalg.norm(traj.values(times)[:, :2] - poses[:, :2], axis=-1)
        rows["centroid"].append(float(centre.max()))
    return rows


def fit_window_set(ws: WindowSet, degrees: Sequence[int], workers: int = 1, progress: Any = None) -> None:
    """Fit every window at every degree and store the three rows' max corner errors in ``ws.errors``.

    ``workers > 1`` spreads batches of windows over processes (spawned: no fork after numba starts);
    ``progress(n)`` is called after each batch of ``n`` fits.
    """
    chunk = 64
    jobs = [
        (ws.times[i : i + chunk], ws.poses[i : i + chunk], ws.extents[i : i + chunk], d)
        for d in degrees
        for i in range(0, len(ws.times), chunk)
    ]
    if workers > 1 and len(jobs) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        results = []
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for job, rows in zip(jobs, pool.map(_fit_rows, jobs), strict=True):
                results.append(rows)
                if progress is not None:
                    progress(len(job[0]))
    else:
        results = []
        for job in jobs:
            results.append(_fit_rows(job))
            if progress is not None:
                progress(len(job[0]))
    for d in degrees:
        ws.errors[f"P{d}"] = {row: [] for row in ROWS}
    for job, rows in zip(jobs, results, strict=True):
        for row, values in rows.items():
            ws.errors[f"P{job[3]}"][row].extend(values)
    for times, poses in zip(ws.times, ws.poses, strict=True):
        for name, value in window_features(times, poses).items():
            ws.features.setdefault(name, []).append(value)


def summarise(ws: WindowSet) -> dict[str, Any]:
    """JSON-ready summary of one window set: counts, fractions below thresholds, quantiles, failures."""
    out: dict[str, Any] = {"windows": len(ws.keys), "tracks_scenes": len({k[0] for k in ws.keys})}
    for degree, rows in ws.errors.items():
        entry: dict[str, Any] = {}
        for row, values in rows.items():
            err = np.asarray(values)
            entry[row] = {
                "below": {f"{thr:g}": float(np.mean(err < thr)) for thr in REPORT_THRESHOLDS_M},
                "median_m": float(np.median(err)),
                "p95_m": float(np.quantile(err, 0.95)),
                "max_m": float(err.max()),
            }
        out[degree] = entry
    # where fits fail most: error above the threshold, split by stop-and-go and by jerk
    if ws.errors and len(ws.keys) > 0:
        degree = "P2" if "P2" in ws.errors else next(iter(ws.errors))
        err = np.asarray(ws.errors[degree]["refined"])
        fail = err >= THRESHOLD_M
        stop_go = np.asarray(ws.features["stop_and_go"]) > 0
        jerk = np.asarray(ws.features["max_jerk"])
        top_jerk = jerk >= np.quantile(jerk, 0.9)
        out["failures"] = {
            "degree": degree,
            "threshold_m": THRESHOLD_M,
            "failing": int(fail.sum()),
            "stop_and_go_windows": int(stop_go.sum()),
            "fail_rate_stop_and_go": float(fail[stop_go].mean()) if stop_go.any() else None,
            "fail_rate_other": float(fail[~stop_go].mean()) if (~stop_go).any() else None,
            "fail_rate_top_decile_jerk": float(fail[top_jerk].mean()) if top_jerk.any() else None,
            "fail_rate_rest_jerk": float(fail[~top_jerk].mean()) if (~top_jerk).any() else None,
            "worst": [
                {
                    "scene_id": ws.keys[i][0],
                    "track_id": ws.keys[i][1],
                    "error_m": float(err[i]),
                    **{k: float(v[i]) for k, v in ws.features.items()},
                }
                for i in np.argsort(-err)[:5]
            ],
        }
    return out


def markdown_table(summary: dict[str, Any]) -> str:
    """The README table: fraction below 1.3 m per type, horizon, degree and row, paper beside it."""
    lines = [
        "| data, agent type | horizon | windows | degree | refined < 1.3 m | linear < 1.3 m "
        "| centroid < 1.3 m | paper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for agent_type, by_horizon in summary["results"].items():
        for horizon, entry in by_horizon.items():
            for degree in (k for k in entry if k.startswith("P")):
                cells = [f"{100 * entry[degree][row]['below']['1.3']:.1f} %" for row in ROWS]
                paper = ""
                if (
                    agent_type == REFERENCE_GROUP
                    and horizon == "8.0"
                    and degree in PAPER_BELOW_1_3M_8S_VEHICLES
                ):
                    paper = f"{100 * PAPER_BELOW_1_3M_8S_VEHICLES[degree]:.1f} %"
                lines.append(
                    f"| {agent_type} | {float(horizon):g} s | {entry['windows']} | {degree} | "
                    + " | ".join(cells)
                    + f" | {paper} |"
                )
    return "\n".join(lines) + "\n"


def plot_cdfs(sets: dict[tuple[str, float], WindowSet], out_dir: Path) -> list[Path]:
    """One PNG per agent type: cumulative fraction of windows vs max corner error, per horizon."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    styles = {"refined": "-", "linear": "--", "centroid": ":"}
    for agent_type in sorted({k[0] for k in sets}):
        horizons = sorted(h for (a, h) in sets if a == agent_type)
        fig, axes = plt.subplots(1, len(horizons), figsize=(5.5 * len(horizons), 4.2), squeeze=False)
        for ax, horizon in zip(axes[0], horizons, strict=True):
            ws = sets[(agent_type, horizon)]
            for i, (degree, rows) in enumerate(ws.errors.items()):
                for row, values in rows.items():
                    err = np.sort(np.asarray(values))
                    frac = np.arange(1, len(err) + 1) / len(err)
                    ax.step(
                        err,
                        frac,
                        where="post",
                        color=f"C{i}",
                        ls=styles[row],
                        label=f"{degree} {row}" if row != "centroid" or i == 0 else None,
                    )
            ax.axvline(THRESHOLD_M, color="grey", lw=0.8)
            if agent_type == REFERENCE_GROUP and horizon == 8.0:
                for degree, paper in PAPER_BELOW_1_3M_8S_VEHICLES.items():
                    ax.plot(
                        [THRESHOLD_M],
                        [paper],
                        "k^" if degree == "P2" else "kv",
                        ms=6,
                        label=f"paper {degree}",
                    )
            ax.set_xscale("log")
            ax.set_xlim(1e-2, 10)
            ax.set_ylim(0, 1.01)
            ax.set_xlabel("max corner error [m]")
            ax.set_ylabel("cumulative fraction of windows")
            ax.set_title(f"{agent_type}, {horizon:g} s windows (n = {len(ws.keys)})")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="lower right")
        fig.tight_layout()
        path = out_dir / f"cdf_{agent_type.replace(' ', '_')}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def plot_worst(ws: WindowSet, out_dir: Path, degree: int = 2) -> Path:
    """Recorded vs fitted boxes of the window with the largest error at ``degree`` (refined)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    errors = np.asarray(ws.errors[f"P{degree}"]["refined"])
    i = int(np.argmax(errors))
    times, poses, extent = ws.times[i], ws.poses[i], ws.extents[i]
    traj = fit(times, poses, degree)
    fitted = traj.corners(times, extent)
    from polycheck.fitting import _recorded_corners

    recorded = _recorded_corners(poses, extent)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    for k in range(0, len(times), 5):
        ax.fill(*recorded[k].T, fc="none", ec="k", lw=0.6)
        ax.fill(*fitted[k].T, fc="none", ec="C3", lw=0.6)
    ax.plot(poses[:, 0], poses[:, 1], "k.", ms=2, label="recorded (every 0.5 s)")
    dense = np.linspace(0, float(times[-1]), 400)
    ax.plot(*traj.values(dense)[:, :2].T, "C3-", lw=1, label=f"P{degree} fit")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title(f"worst {ws.agent_type} {ws.horizon:g} s window: {ws.keys[i][0]} track {ws.keys[i][1]}")
    speed = np.hypot(*(np.diff(poses[:, :2], axis=0) / np.diff(times)[:, None]).T)
    ax2.plot(times[1:], speed, "k-", label="recorded speed (finite diff.)")
    ax2.plot(dense, traj.speed(dense), "C3-", label=f"P{degree} speed")
    err = corner_errors(traj, times, poses, extent).max(axis=-1)
    ax2b = ax2.twinx()
    ax2b.plot(times, err, "C0--", label="corner error")
    ax2b.set_ylabel("max corner error [m]", color="C0")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("speed [m/s]")
    ax2.legend(fontsize=8, loc="upper left")
    ax2.set_title(f"max corner error {errors[i]:.2f} m")
    fig.tight_layout()
    path = out_dir / f"worst_{ws.agent_type.replace(' ', '_')}_{ws.horizon:g}s_P{degree}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_study(
    tracks: Sequence[Any],
    out_dir: Path,
    horizons: Sequence[float] = (4.0, 8.0),
    degrees: Sequence[int] = (2, 3, 4),
    plots: bool = True,
    source: str = "",
    workers: int = 1,
) -> dict[str, Any]:
    """Run the study on ``tracks`` and write ``fit_study.json``, ``fit_study.md`` and PNGs to ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    sets = collect_windows(tracks, horizons)
    try:
        from tqdm import tqdm
    except ImportError:  # the plot extra has no tqdm: no bar then
        tqdm = None
    total = sum(len(ws.times) for ws in sets.values()) * len(degrees)
    bar = tqdm(total=total, unit="fit", desc="fit study") if tqdm is not None else None
    for ws in sets.values():
        fit_window_set(ws, degrees, workers, None if bar is None else bar.update)
    if bar is not None:
        bar.close()
    results: dict[str, dict[str, Any]] = {}
    for (agent_type, horizon), ws in sorted(sets.items()):
        results.setdefault(agent_type, {})[f"{horizon:.1f}"] = summarise(ws)
    summary: dict[str, Any] = {
        "source": source,
        "tracks": len(tracks),
        "horizons_s": list(horizons),
        "degrees": [f"P{d}" for d in degrees],
        "windowing": "one window per track: its first `horizon` seconds, taken by time",
        "threshold_m": THRESHOLD_M,
        "results": results,
        "paper": {
            "vehicle_8s_below_1.3m": PAPER_BELOW_1_3M_8S_VEHICLES,
            "paper_md_ngsim_linear_below_1.3m": PAPER_MD_NGSIM_LINEAR,
        },
        "seconds": round(time.perf_counter() - started, 2),
    }
    (out_dir / "fit_study.md").write_text(markdown_table(summary))
    if plots:
        written = plot_cdfs(sets, out_dir)
        for ws in sets.values():
            if ws.keys and "P2" in ws.errors:
                written.append(plot_worst(ws, out_dir))
        summary["figures"] = [p.name for p in written]
    (out_dir / "fit_study.json").write_text(json.dumps(summary, indent=2))
    return summary


def _positive_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated seconds, e.g. 4,8") from None
    if not values or not all(v > 0 and np.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: expected positive seconds, e.g. 4,8")
    return values


def _degree_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated degrees, e.g. 2,3,4") from None
    if not values or not all(0 <= v <= 8 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: degrees must be in 0..8")
    return values


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data",
        nargs="+",
        default=["data/sample/ngsim_tracks.csv.gz"],
        help="track tables, CommonRoad XML files, SinD CSVs or directories of them",
    )
    parser.add_argument("--out", default="out/fit-study", help="output directory")
    parser.add_argument(
        "--horizons",
        type=_positive_list,
        default=[4.0, 8.0],
        help="window lengths in seconds, comma separated",
    )
    parser.add_argument(
        "--degrees", type=_degree_list, default=[2, 3, 4], help="polynomial degrees (0..8), comma separated"
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNGs (no matplotlib needed)")
    parser.add_argument(
        "--workers", type=int, default=None, help="processes for the fits (default: CPU count)"
    )
    parser.add_argument(
        "--max-tracks", type=int, default=None, help="use N tracks spread over the data (smoke runs)"
    )


def _run(args: argparse.Namespace) -> int:
    import sys

    from polycheck.io import load_tracks

    missing = [p for p in args.data if not Path(p).exists()]
    if missing:
        print(f"polycheck fit-study: --data {missing[0]}: no such file or folder", file=sys.stderr)
        return 2
    if (args.workers is not None and args.workers < 1) or (
        args.max_tracks is not None and args.max_tracks < 1
    ):
        print("polycheck fit-study: --workers and --max-tracks must be >= 1", file=sys.stderr)
        return 2
    try:
        table = load_tracks(args.data)
    except ValueError as exc:
        print(f"polycheck fit-study: --data: {exc}", file=sys.stderr)
        return 2
    tracks = table.tracks()
    if args.max_tracks is not None and args.max_tracks < len(tracks):
        # an even spread over the table (it is sorted by scene), not just the first scene
        tracks = [tracks[i] for i in np.linspace(0, len(tracks) - 1, args.max_tracks).astype(int)]
    summary = run_study(
        tracks,
        Path(args.out),
        horizons=args.horizons,
        degrees=args.degrees,
        plots=not args.no_plots,
        source=" ".join(args.data),
        workers=args.workers if args.workers is not None else (os.cpu_count() or 1),
    )
    print(markdown_table(summary))
    print(f"{summary['tracks']} tracks, {summary['seconds']} s; wrote {args.out}/fit_study.json")
    return 0


COMMAND = Command(
    help="Label-fitting study (paper Fig. 1): max corner error of P2/P3/P4 fits to recorded tracks.",
    add_arguments=_add_arguments,
    run=_run,
    extra="plot",
)
