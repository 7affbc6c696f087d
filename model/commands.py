"""The ``polycheck train``, ``polycheck evaluate`` and ``polycheck experiments`` subcommands.

This module is imported for every ``polycheck <command> --help``: it imports neither torch nor
matplotlib at module level (``run`` does).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from polycheck.cli import Command


def _times(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated seconds, e.g. 0,2,4") from None


def _lane_file_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--lane-file",
        type=Path,
        default=None,
        help="lane centre lines per scene, for a model with a lane encoder "
        "(default: the shipped data/sample/ngsim_lanes.npz)",
    )


def _train_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data",
        nargs="+",
        required=True,
        type=Path,
        help="track tables, CommonRoad XML, SinD CSVs or folders (polycheck.io.load_tracks)",
    )
    parser.add_argument("--out", type=Path, required=True, help="checkpoint file to write (.pt)")
    parser.add_argument("--agent-type", default="vehicle", choices=("vehicle", "pedestrian"))
    parser.add_argument(
        "--splits",
        type=Path,
        default=None,
        help="split file (default: the committed list for the agent type, else a fresh 70/15/15)",
    )
    parser.add_argument("--head", default="poly", choices=("wp", "poly", "km"))
    parser.add_argument("--degree", type=int, default=2, help="mean degree d of the poly head (1..8)")
    parser.add_argument(
        "--scale-degree", type=int, default=1, help="log-scale degree k of the poly head (0..8)"
    )
    parser.add_argument("--modes", type=int, default=6)
    parser.add_argument("--horizon", type=float, default=4.0, help="seconds")
    parser.add_argument("--history", type=float, default=1.0, help="seconds")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--supervision-step", type=float, default=None, help="seconds (default 0.1)")
    group.add_argument("--supervision-times", type=_times, default=None, help="e.g. 0,2,4 (seconds)")
    parser.add_argument(
        "--loss",
        default="wta_l1",
        choices=("wta_l1", "nll", "smooth_l1"),
        help="wta_l1 (v2, default): L1 winner mean + detached-mean NLL scales + soft-target classifier; "
        "nll: v1",
    )
    parser.add_argument(
        "--anchors", default="kmeans", choices=("kmeans", "cv"), help="mode anchors (poly and wp heads)"
    )
    parser.add_argument(
        "--classifier-hidden", type=int, default=128, help="mode classifier hidden width (0: linear)"
    )
    parser.add_argument(
        "--soft-temperature", type=float, default=1.0, help="soft-target temperature of wta_l1 (m)"
    )
    parser.add_argument(
        "--no-scale-lift", action="store_true", help="do not lift log-scales to the floor (v1)"
    )
    parser.add_argument(
        "--stride", type=float, default=0.1, help="seconds between training windows of a track (default 0.1)"
    )
    parser.add_argument("--mirror", action="store_true", help="left/right mirror augmentation")
    parser.add_argument("--ema", type=float, default=0.999, help="weight moving-average decay (0: off)")
    parser.add_argument(
        "--lane-dropout",
        type=float,
        default=0.2,
        help="fraction of training windows shown without lanes (a lane model must work without them)",
    )
    parser.add_argument(
        "--lanes",
        type=int,
        default=None,
        help="lane slots of the lane encoder (default 8 for vehicles, 0 for pedestrians; 0: no lanes)",
    )
    parser.add_argument("--lane-points", type=int, default=10, help="points per lane slot")
    _lane_file_argument(parser)
    parser.add_argument(
        "--select", default="de", choices=("de", "loss"), help="keep the epoch with the lowest val DE or loss"
    )
    parser.add_argument("--encoder", default="mlp", choices=("mlp", "gru", "attention"))
    parser.add_argument("--hidden", type=int, default=128)
    parser.add_argument("--epochs", type=int, default=60)
    parser.add_argument(
        "--patience", type=int, default=12, help="early stopping on the --select criterion (epochs)"
    )
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--lr", type=float, default=2e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (<= 2)")
    parser.add_argument("--max-windows", type=int, default=None, help="cap on training windows (tiny runs)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _splits_hash(path: Path | None, agent_type: str) -> str | None:
    """SHA-256 of the split file used (the committed list by default), or None when a fresh split was made."""
    import hashlib

    from polycheck_model.data import splits_path

    target = splits_path(agent_type) if path is None else Path(path)
    return hashlib.sha256(target.read_bytes()).hexdigest() if target.is_file() else None


def _train(args: argparse.Namespace) -> int:
    import numpy as np
    from polycheck_model.checkpoint import save_checkpoint
    from polycheck_model.data import (
        WindowConfig,
        drop_copies,
        load_or_make_splits,
        load_table,
        make_windows,
        split_table,
    )
    from polycheck_model.evaluation import evaluate_network
    from polycheck_model.network import ModelConfig
    from polycheck_model.training import TrainConfig, train

    from polycheck.splits import scene_groups

    if not 1 <= args.degree <= 8 or not 0 <= args.scale_degree <= 8:
        print(
            f"polycheck train: --degree {args.degree} / --scale-degree {args.scale_degree}: "
            "expected 1..8 / 0..8",
            file=sys.stderr,
        )
        return 2
    missing = [p for p in args.data if not Path(p).exists()]
    if missing:
        print(f"polycheck train: --data {missing[0]}: no such file or folder", file=sys.stderr)
        return 2
    try:
        step = args.supervision_step if args.supervision_times is None else None
        if step is None and args.supervision_times is None:
            step = 0.1
        config = ModelConfig(
            agent_type=args.agent_type,
            head=args.head,
            degree=args.degree,
            scale_degree=args.scale_degree,
            modes=args.modes,
            horizon_s=args.horizon,
            history_s=args.history,
            supervision_step_s=step,
            supervision_times=args.supervision_times,
            loss=args.loss,
            encoder=args.encoder,
            hidden=args.hidden,
            heading=args.agent_type != "pedestrian",
            anchors="cv" if args.head == "km" else args.anchors,
            classifier_hidden=args.classifier_hidden,
            scale_lift=not args.no_scale_lift,
            soft_temperature_m=args.soft_temperature,
            lanes=(8 if args.agent_type == "vehicle" else 0) if args.lanes is None else args.lanes,
            lane_points=args.lane_points,
        )
        settings = TrainConfig(
            epochs=args.epochs,
            batch_size=args.batch_size,
            lr=args.lr,
            patience=args.patience,
            seed=args.seed,
            threads=args.threads,
            select=args.select,
            mirror=args.mirror,
            ema=args.ema,
            lane_dropout=args.lane_dropout,
            max_minutes=60.0,
        )
        table = load_table(args.data, args.agent_type)
        parts = split_table(table, load_or_make_splits(table, args.splits, args.agent_type))
        groups = scene_groups(table)
        sets = {
            k: drop_copies(
                make_windows(
                    v,
                    WindowConfig(
                        history_s=args.history,
                        horizon_s=args.horizon,
                        stride_s=args.stride if k == "train" else 0.5,
                    ),
                    args.agent_type,
                ),
                groups,
            )
            for k, v in parts.items()
        }
        if config.lanes > 0:
            from polycheck_model.lanes import attach_lanes, read_scene_lanes

            source, lines, missing_maps = read_scene_lanes(args.lane_file, table.scene_ids)
            if missing_maps:
                raise ValueError(
                    f"--lane-file {source}: no lanes for {len(missing_maps)} scene(s), "
                    f"e.g. {missing_maps[0]!r} (use --lanes 0 to train without lanes)"
                )
            sets = {k: attach_lanes(w, lines, config.lanes, config.lane_points) for k, w in sets.items()}
    except (ValueError, FileNotFoundError) as exc:
        print(f"polycheck train: {exc}", file=sys.stderr)
        return 2
    train_w = sets["train"]
    if args.max_windows is not None and len(train_w) > args.max_windows:
        train_w = train_w.subset(
            np.sort(np.random.default_rng(args.seed).choice(len(train_w), args.max_windows, replace=False))
        )
    print(
        f"windows: train {len(train_w)} (stride {args.stride:g} s), val {len(sets['val'])} (stride 0.5 s; "
        "test not read)"
    )
    try:
        result = train(config, train_w, sets["val"], settings, progress=not args.quiet)
    except ValueError as exc:
        print(f"polycheck train: {exc}", file=sys.stderr)
        return 2
    val = evaluate_network(result.network, sets["val"])
    val_de = float(val.at("de", config.horizon_s).mean())
    save_checkpoint(
        args.out,
        result.network,
        {
            "train": settings.to_dict(),
            "windows": {"history_s": args.history, "horizon_s": args.horizon, "stride_s": args.stride},
            "best_epoch": result.best_epoch,
            "epochs_run": len(result.history),
            "val_loss": result.best_val_loss,
            f"val_de_{args.horizon:g}s": val_de,
            f"val_min_fde_{args.horizon:g}s": float(val.min_fde.mean()),
            "train_windows": len(train_w),
            "data": [str(p) for p in args.data],
            "splits_sha256": _splits_hash(args.splits, args.agent_type),
            "history": result.history,
        },
    )
    print(
        f"{config.label}: best epoch {result.best_epoch}, val loss {result.best_val_loss:.3f}, "
        f"val DE@{args.horizon:g}s {val_de:.3f} m, {result.seconds:.0f} s -> {args.out}"
    )
    return 0


def _evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--data", nargs="+", required=True, type=Path)
    parser.add_argument("--out", type=Path, required=True, help="folder for metrics.json and plots")
    parser.add_argument("--split", default="test", choices=("train", "val", "test", "all"))
    parser.add_argument("--splits", type=Path, default=None, help="split file (default: the committed list)")
    parser.add_argument("--bootstrap", type=int, default=1000, help="bootstrap replicates")
    _lane_file_argument(parser)
    parser.add_argument(
        "--no-lanes", action="store_true", help="evaluate a lane model without lanes (every slot empty)"
    )


SPEED_BANDS = ((0.0, 2.0), (2.0, 8.0), (8.0, 15.0), (15.0, float("inf")))
"""Speed bands at t0 (m/s) of ``polycheck evaluate``'s ``by_speed`` section."""
MOVING_SPEED = 2.0
"""Actors at least this fast at t0 (m/s) form ``polycheck evaluate``'s ``moving`` section."""


def _rows(metrics: Any, rows: Any) -> Any:
    from polycheck_model.metrics import WindowMetrics

    arrays = metrics.to_arrays()
    return WindowMetrics.from_arrays({k: (v if k == "times" else v[rows]) for k, v in arrays.items()})


def _evaluate(args: argparse.Namespace) -> int:
    import numpy as np
    from polycheck_model.checkpoint import CheckpointError, load_checkpoint
    from polycheck_model.data import (
        WindowConfig,
        drop_copies,
        load_or_make_splits,
        load_table,
        make_windows,
        split_table,
    )
    from polycheck_model.evaluation import evaluate_baseline, evaluate_network, plot_metrics, summarise

    from polycheck.splits import scene_groups

    try:
        network, meta = load_checkpoint(args.checkpoint)
        config = network.config
        table = load_table(args.data, config.agent_type)
        groups = scene_groups(table)
        if args.split != "all":
            table = split_table(table, load_or_make_splits(table, args.splits, config.agent_type))[args.split]
        windows = drop_copies(
            make_windows(
                table, WindowConfig(history_s=config.history_s, horizon_s=config.horizon_s), config.agent_type
            ),
            groups,
        )
        if config.lanes > 0 and not args.no_lanes:
            from polycheck_model.lanes import attach_lanes, read_scene_lanes

            scenes = sorted({windows.keys[int(t)][0] for t in windows.track})
            source, lines, missing_maps = read_scene_lanes(args.lane_file, scenes)
            if scenes and len(missing_maps) == len(scenes):
                raise ValueError(f"--lane-file {source}: no lanes for these scenes")
            windows = attach_lanes(windows, lines, config.lanes, config.lane_points)
    except (CheckpointError, ValueError, FileNotFoundError) as exc:
        print(f"polycheck evaluate: {exc}", file=sys.stderr)
        return 2
    if len(windows) == 0:
        print(
            f"polycheck evaluate: no {config.horizon_s:g} s windows in the {args.split} split",
            file=sys.stderr,
        )
        return 2
    metrics = evaluate_network(network, windows)
    cv = evaluate_baseline("CV", windows, config.horizon_s, config.heading)
    summary = {
        "checkpoint": str(args.checkpoint),
        "model": config.to_dict(),
        "split": args.split,
        "lanes": bool(config.lanes > 0 and not args.no_lanes),
        "metrics": summarise(metrics, windows.track.astype(float), n_boot=args.bootstrap),
        "constant_velocity": summarise(cv, windows.track.astype(float), n_boot=args.bootstrap),
        "checkpoint_meta": meta,
    }
    from polycheck_model.metrics import bootstrap_interval

    horizon_key = f"de_{config.horizon_s:g}s"
    summary["gain_over_cv"] = {
        horizon_key: bootstrap_interval(
            cv.at("de", config.horizon_s) - metrics.at("de", config.horizon_s),
            windows.track.astype(np.int64),
            n_boot=args.bootstrap,
        ),
        "note": "per-window paired difference CV - model (m), 95 % bootstrap over tracks",
    }
    speed = windows.speed0()
    track = windows.track.astype(float)
    summary["by_speed"] = {}
    for low, high in SPEED_BANDS:
        rows = (speed >= low) & (speed < high)
        if rows.sum() >= 10:
            band = f"{low:g}-{high:g} m/s" if np.isfinite(high) else f">= {low:g} m/s"
            summary["by_speed"][band] = {
                "model": summarise(_rows(metrics, rows), track[rows], n_boot=args.bootstrap),
                "constant_velocity": summarise(_rows(cv, rows), track[rows], n_boot=args.bootstrap),
            }
    moving = speed >= MOVING_SPEED
    if moving.sum() >= 10:
        # standing vehicles sit on the 0.05 m scale floor (their recorded positions move millimetres),
        # so the calibration of the moving ones is reported apart
        summary["moving"] = {
            "rule": f"speed at t0 >= {MOVING_SPEED:g} m/s",
            "model": summarise(_rows(metrics, moving), track[moving], n_boot=args.bootstrap),
        }
    scene_of = np.array([windows.keys[int(t)][0] for t in windows.track])
    summary["by_scene"] = {}
    for scene in sorted(set(scene_of.tolist())):
        rows = scene_of == scene
        diff = cv.at("de", config.horizon_s)[rows] - metrics.at("de", config.horizon_s)[rows]
        summary["by_scene"][scene] = {
            "windows": int(rows.sum()),
            "tracks": int(np.unique(track[rows]).size),
            horizon_key: float(metrics.at("de", config.horizon_s)[rows].mean()),
            f"cv_{horizon_key}": float(cv.at("de", config.horizon_s)[rows].mean()),
            "gain_over_cv": bootstrap_interval(diff, track[rows].astype(np.int64), n_boot=args.bootstrap),
        }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics.json").write_text(json.dumps(summary, indent=1, default=float) + "\n")
    plot_metrics(
        metrics, None, args.out / "metrics.png", f"{config.label} on {args.split} ({len(windows)} windows)"
    )
    m = summary["metrics"]
    key = f"de_{config.horizon_s:g}s"
    print(
        f"{config.label}: {m['windows']} windows / {m['tracks']} tracks, DE@{config.horizon_s:g}s "
        f"{m[key][0]:.3f} m [{m[key][1]:.3f}, {m[key][2]:.3f}] "
        f"(CV {summary['constant_velocity'][key][0]:.3f}; paired gain "
        f"{summary['gain_over_cv'][key][0]:.3f} [{summary['gain_over_cv'][key][1]:.3f}, "
        f"{summary['gain_over_cv'][key][2]:.3f}]) "
        f"-> {args.out / 'metrics.json'}"
    )
    return 0


def _experiments_arguments(parser: argparse.ArgumentParser) -> None:
    from_repo = "the repo's data/sample/ngsim_tracks.csv.gz"
    parser.add_argument("--out", type=Path, required=True, help="folder for tables, figures and runs")
    parser.add_argument(
        "--only",
        nargs="+",
        default=None,
        help="table1 table2 table3 table4 figure5 figure6 ethucy (default: all)",
    )
    parser.add_argument(
        "--ethucy",
        type=Path,
        default=None,
        help="the ETH/UCY track table (default ../shared/data/ethucy/ethucy_tracks.csv.gz beside the repo; "
        "the experiment is skipped when it is missing)",
    )
    parser.add_argument("--resume", action="store_true", help="reuse finished runs under OUT/runs")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per row (default 3)")
    parser.add_argument("--vehicles", type=Path, default=None, help=f"vehicle tracks (default {from_repo})")
    parser.add_argument(
        "--pedestrians",
        type=Path,
        default=None,
        help="SinD pedestrian CSV folder (default: the repo's data/sample/sind)",
    )
    parser.add_argument(
        "--runs",
        type=Path,
        default=None,
        help="folder for the per-run checkpoints and test arrays (default OUT; e.g. results/tmp/model)",
    )
    parser.add_argument(
        "--jobs", type=int, default=2, help="runs trained at once (processes, 1 thread each; <= 2)"
    )
    parser.add_argument(
        "--quick", action="store_true", help="tiny budget (2 epochs, 256 windows, 1 seed): smoke test"
    )


def _experiments(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from polycheck_model.experiments import (
        DEFAULT_ETHUCY,
        DEFAULT_PEDESTRIANS,
        DEFAULT_VEHICLES,
        QUICK,
        Budget,
        run_experiments,
    )

    budget = QUICK if args.quick else Budget()
    if args.seeds is not None:
        budget = replace(budget, seeds=args.seeds)
    try:
        results = run_experiments(
            args.out,
            args.only,
            args.resume,
            budget,
            vehicles=args.vehicles or DEFAULT_VEHICLES,
            pedestrians=args.pedestrians or DEFAULT_PEDESTRIANS,
            jobs=max(1, min(int(args.jobs), 2)),
            runs=args.runs,
            ethucy=args.ethucy or DEFAULT_ETHUCY,
        )
    except (ValueError, FileNotFoundError) as exc:
        print(f"polycheck experiments: {exc}", file=sys.stderr)
        return 2
    print(f"done in {results['seconds'] / 60:.1f} min -> {args.out / 'tables.md'}")
    return 0


TRAIN = Command(
    help="train a trajectory predictor (WP / P_d / KM heads) on track data",
    add_arguments=_train_arguments,
    run=_train,
    extra="model",
)
EVALUATE = Command(
    help="evaluate a checkpoint on track data: metrics.json and plots",
    add_arguments=_evaluate_arguments,
    run=_evaluate,
    extra="model",
)
EXPERIMENTS = Command(
    help="regenerate every model table and figure (paper Tables I-IV, Figs. 2-3)",
    add_arguments=_experiments_arguments,
    run=_experiments,
    extra="model",
)
