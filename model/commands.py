"""The ``polycheck train``, ``polycheck evaluate`` and ``polycheck experiments`` subcommands.

This module is imported for every ``polycheck <command> --help``: it imports neither torch nor
matplotlib at module level (``run`` does).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from polycheck.cli import Command


def _times(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated seconds, e.g. 0,2,4") from None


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
    parser.add_argument("--loss", default="nll", choices=("nll", "smooth_l1"))
    parser.add_argument("--encoder", default="mlp", choices=("mlp", "gru", "attention"))
    parser.add_argument("--hidden", type=int, default=128)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument(
        "--patience", type=int, default=6, help="early stopping on the validation loss (epochs)"
    )
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--lr", type=float, default=2e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (<= 2)")
    parser.add_argument("--max-windows", type=int, default=None, help="cap on training windows (tiny runs)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _train(args: argparse.Namespace) -> int:
    import numpy as np
    from polycheck_model.checkpoint import save_checkpoint
    from polycheck_model.data import WindowConfig, load_or_make_splits, load_table, make_windows, split_table
    from polycheck_model.evaluation import evaluate_network
    from polycheck_model.network import ModelConfig
    from polycheck_model.training import TrainConfig, train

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
        )
        settings = TrainConfig(
            epochs=args.epochs,
            batch_size=args.batch_size,
            lr=args.lr,
            patience=args.patience,
            seed=args.seed,
            threads=args.threads,
        )
        table = load_table(args.data, args.agent_type)
        parts = split_table(table, load_or_make_splits(table, args.splits, args.agent_type))
        windows_config = WindowConfig(history_s=args.history, horizon_s=args.horizon)
        sets = {k: make_windows(v, windows_config, args.agent_type) for k, v in parts.items()}
    except (ValueError, FileNotFoundError) as exc:
        print(f"polycheck train: {exc}", file=sys.stderr)
        return 2
    train_w = sets["train"]
    if args.max_windows is not None and len(train_w) > args.max_windows:
        train_w = train_w.subset(
            np.sort(np.random.default_rng(args.seed).choice(len(train_w), args.max_windows, replace=False))
        )
    print(f"windows: train {len(train_w)}, val {len(sets['val'])} (test not read)")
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
            "windows": {"history_s": args.history, "horizon_s": args.horizon, "stride_s": 0.5},
            "best_epoch": result.best_epoch,
            "val_loss": result.best_val_loss,
            f"val_de_{args.horizon:g}s": val_de,
            "train_windows": len(train_w),
            "data": [str(p) for p in args.data],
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


def _evaluate(args: argparse.Namespace) -> int:
    from polycheck_model.checkpoint import CheckpointError, load_checkpoint
    from polycheck_model.data import WindowConfig, load_or_make_splits, load_table, make_windows, split_table
    from polycheck_model.evaluation import evaluate_baseline, evaluate_network, plot_metrics, summarise

    try:
        network, meta = load_checkpoint(args.checkpoint)
        config = network.config
        table = load_table(args.data, config.agent_type)
        if args.split != "all":
            table = split_table(table, load_or_make_splits(table, args.splits, config.agent_type))[args.split]
        windows = make_windows(
            table, WindowConfig(history_s=config.history_s, horizon_s=config.horizon_s), config.agent_type
        )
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
        "metrics": summarise(metrics, windows.track.astype(float), n_boot=args.bootstrap),
        "constant_velocity": summarise(cv, windows.track.astype(float), n_boot=args.bootstrap),
        "checkpoint_meta": meta,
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
        f"(CV {summary['constant_velocity'][key][0]:.3f}) "
        f"-> {args.out / 'metrics.json'}"
    )
    return 0


def _experiments_arguments(parser: argparse.ArgumentParser) -> None:
    from_repo = "the repo's data/sample/ngsim_tracks.csv.gz"
    parser.add_argument("--out", type=Path, required=True, help="folder for tables, figures and runs")
    parser.add_argument(
        "--only", nargs="+", default=None, help="table1 table2 table3 table4 figure5 figure6 (default: all)"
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
