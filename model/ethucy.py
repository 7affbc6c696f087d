"""The ETH/UCY pedestrian benchmark under the literature's protocol, beside constant velocity.

Protocol (Social-LSTM / Social-GAN and every paper since): positions every 0.4 s, 8 observed steps (3.2 s,
i.e. t = -2.8 .. 0 s) and 12 predicted (0.4 .. 4.8 s); leave one scene group out (:data:`FOLDS`: train on
every other file, test on the group); ADE = mean L2 error over the 12 predicted steps, FDE = the error at
4.8 s, in metres; the average is the unweighted mean of the five folds. Both are given for the most
probable mode ("ML", comparable with deterministic predictors) and as the best of :data:`MODES` modes
per pedestrian (``minADE`` / ``minFDE``, comparable with "best of 20" rows).

Our windows are cut from the track table at every 0.4 s of every track long enough (7.6 s), the history
linearly resampled to 10 Hz as the network expects (the 0.4 s samples are kept exactly, so no information
is added), and the errors read at the 12 recorded instants only. Validation (early stopping, selection
on the most probable mode's FDE) is the last 15 % of each training file's tracks by start time; the test
group is never read before the one evaluation of the trained network.

The data are not shipped (no commercial grant): the command takes the path of the table
``../shared/data/ethucy/ethucy_tracks.csv.gz`` (its SOURCE.txt says where it came from).
"""

from __future__ import annotations

import csv
import gzip
import json
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Final

import numpy as np
from polycheck_model.data import STEP_S, NDArrayF64, WindowConfig, Windows, make_windows, split_table
from polycheck_model.metrics import bootstrap_interval
from polycheck_model.network import ModelConfig
from polycheck_model.training import TrainConfig

from polycheck.errors import DataError
from polycheck.splits import make_splits
from polycheck.tracks import COLUMNS, TrackTable

#: Test groups of the leave-one-out protocol (file stems of the Social-GAN files).
FOLDS: Final[dict[str, tuple[str, ...]]] = {
    "eth": ("biwi_eth",),
    "hotel": ("biwi_hotel",),
    "univ": ("students001", "students003"),
    "zara1": ("crowds_zara01",),
    "zara2": ("crowds_zara02",),
}
OBSERVED_STEPS: Final = 8
PREDICTED_STEPS: Final = 12
FRAME_S: Final = 0.4
HISTORY_S: Final = FRAME_S * (OBSERVED_STEPS - 1)
HORIZON_S: Final = FRAME_S * PREDICTED_STEPS
#: Modes of the trained model: 20 so that minADE / minFDE sit beside the literature's best-of-20 rows.
MODES: Final = 20
EPOCHS: Final = 40
PATIENCE: Final = 8

#: Published results on the same files and protocol, (ADE, FDE) per fold in metres.
PUBLISHED: Final[dict[str, dict[str, Any]]] = {
    "Linear (Gupta et al. 2018, Table 1)": {
        "kind": "deterministic",
        "folds": {
            "eth": (1.33, 2.94),
            "hotel": (0.39, 0.72),
            "univ": (0.82, 1.59),
            "zara1": (0.62, 1.21),
            "zara2": (0.77, 1.48),
        },
    },
    "S-LSTM (Gupta et al. 2018, Table 1)": {
        "kind": "deterministic",
        "folds": {
            "eth": (1.09, 2.35),
            "hotel": (0.79, 1.76),
            "univ": (0.67, 1.40),
            "zara1": (0.47, 1.00),
            "zara2": (0.56, 1.17),
        },
    },
    "SGAN-20V-20 (Gupta et al. 2018, Table 1)": {
        "kind": "best of 20",
        "folds": {
            "eth": (0.81, 1.52),
            "hotel": (0.72, 1.61),
            "univ": (0.60, 1.26),
            "zara1": (0.34, 0.69),
            "zara2": (0.42, 0.84),
        },
    },
    "Trajectron++ (Salzmann et al. 2020)": {
        "kind": "best of 20",
        "folds": {
            "eth": (0.39, 0.83),
            "hotel": (0.12, 0.21),
            "univ": (0.20, 0.44),
            "zara1": (0.15, 0.33),
            "zara2": (0.11, 0.25),
        },
        "note": "its released preprocessing computed velocity and acceleration features with future "
        "positions (np.gradient, central differences: StanfordASL/Trajectron-plus-plus issues #26 and #40), "
        "so these figures are optimistic; the next row is its rerun with the fixed derivatives",
    },
    "Trajectron++, derivatives fixed (rerun in its issue #53, acknowledged by the authors)": {
        "kind": "best of 20",
        "folds": {
            "eth": (0.67, 1.18),
            "hotel": (0.18, 0.28),
            "univ": (0.30, 0.54),
            "zara1": (0.25, 0.41),
            "zara2": (0.18, 0.32),
        },
    },
}
#: Schöller et al., RA-L 2020 (constant velocity), corrected figures from their repository's README: the
#: five-fold average only.
PUBLISHED_CV_AVERAGE: Final = {"CVM (Schöller et al. 2020)": (0.39, 0.83), "CVM-S, best of 20": (0.28, 0.56)}


def read_ethucy(path: Path) -> TrackTable:
    """The ETH/UCY track table, one location per file (``"<stem>/<stem>"``) so validation is a time cut.

    Raises:
        FileNotFoundError: no such file.
        DataError: a malformed record (file and row named).
    """
    source = Path(path)
    if not source.is_file():
        raise FileNotFoundError(f"{source}: ETH/UCY table not found (see ../shared/data/ethucy/SOURCE.txt)")
    opener = gzip.open if source.suffix == ".gz" else open
    with opener(source, "rt", encoding="utf-8", newline="") as handle:  # type: ignore[operator]
        rows = list(csv.DictReader(handle))
    if not rows or set(COLUMNS) - set(rows[0]):
        raise DataError(str(source), "header", f"expected the columns {', '.join(COLUMNS)}")
    columns: dict[str, Any] = {}
    try:
        for name in COLUMNS:
            values = [r[name] for r in rows]
            if name == "scene_id":
                columns[name] = np.array([f"{v}/{v}" for v in values], dtype=np.str_)
            elif name in ("track_id", "agent_type"):
                columns[name] = np.array(values, dtype=np.str_)
            else:
                columns[name] = np.array(values, dtype=np.float64)
    except ValueError as exc:
        raise DataError(str(source), "a data row", str(exc)) from exc
    return TrackTable.from_columns(columns)


def fold_windows(table: TrackTable, fold: str) -> dict[str, Windows]:
    """``{"train", "val", "test"}`` windows of ``fold`` (test: the group's files; val: a time cut of others).

    Raises:
        ValueError: an unknown fold.
    """
    if fold not in FOLDS:
        raise ValueError(f"fold {fold!r}: expected one of {', '.join(FOLDS)}")
    test_scenes = [f"{stem}/{stem}" for stem in FOLDS[fold]]
    rest = [s for s in table.scene_ids if s not in test_scenes]
    others = table.select(scene_ids=rest)
    parts = split_table(others, make_splits(others, (0.85, 0.15, 0.0), seed=0))
    config = WindowConfig(history_s=HISTORY_S, horizon_s=HORIZON_S, stride_s=FRAME_S)
    return {
        "train": make_windows(parts["train"], config, "pedestrian"),
        "val": make_windows(parts["val"], config, "pedestrian"),
        "test": make_windows(table.select(scene_ids=test_scenes), config, "pedestrian"),
    }


def frame_times() -> NDArrayF64:
    """``(12,)`` the predicted instants 0.4 .. 4.8 s."""
    return np.asarray(FRAME_S * np.arange(1, PREDICTED_STEPS + 1))


def _truth(windows: Windows) -> NDArrayF64:
    idx = np.rint(frame_times() / STEP_S).astype(np.int64)
    return np.asarray(windows.future[:, idx, :2], dtype=np.float64)


def displacement_errors(mean: NDArrayF64, prob: NDArrayF64, truth: NDArrayF64) -> dict[str, NDArrayF64]:
    """Per-pedestrian ADE / FDE of the most probable mode and the best mode.

    Args:
        mean: ``(N, M, 12, >=2)`` predicted positions at :func:`frame_times` (m, actor frame).
        prob: ``(N, M)`` mode probabilities.
        truth: ``(N, 12, 2)`` recorded positions (m, same frame).

    Returns:
        ``{"ade", "fde", "min_ade", "min_fde"}``, each ``(N,)`` metres.
    """
    err = np.linalg.norm(mean[..., :2] - truth[:, None], axis=-1)  # (N, M, 12)
    top = np.argmax(prob, axis=1)
    rows = np.arange(err.shape[0])
    ade, fde = err.mean(axis=2), err[:, :, -1]
    return {
        "ade": ade[rows, top],
        "fde": fde[rows, top],
        "min_ade": ade.min(axis=1),
        "min_fde": fde.min(axis=1),
    }


def model_config() -> ModelConfig:
    """P2 means, P1(b) log-scales, :data:`MODES` modes, 2.8 s of history, 4.8 s horizon, no heading."""
    return ModelConfig(
        agent_type="pedestrian",
        heading=False,
        head="poly",
        degree=2,
        modes=MODES,
        history_s=HISTORY_S,
        horizon_s=HORIZON_S,
    )


def run_fold(table_path: Path, fold: str, seed: int, out: Path, epochs: int, patience: int) -> dict[str, Any]:
    """Train on the fold's other files, select on validation, evaluate once on the group (one process)."""
    import torch
    from polycheck_model.baselines import baseline
    from polycheck_model.checkpoint import save_checkpoint
    from polycheck_model.evaluation import predict_arrays
    from polycheck_model.training import train

    torch.set_num_threads(1)
    sets = fold_windows(read_ethucy(table_path), fold)
    settings = TrainConfig(epochs=epochs, patience=patience, seed=seed, ema=0.999, max_minutes=30.0)
    result = train(model_config(), sets["train"], sets["val"], settings, progress=False, description=fold)
    times = frame_times()
    test = sets["test"]
    mean, _, prob = predict_arrays(result.network, test, times)  # the one read of the test group
    truth = _truth(test)
    model = displacement_errors(mean, prob, truth)
    cv = displacement_errors(baseline("CV", test, times)[..., :2], np.ones((len(test), 1)), truth)
    folder = out / f"{fold}_seed{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    save_checkpoint(folder / "checkpoint.pt", result.network, {"fold": fold, "seed": seed})
    arrays = {f"model_{k}": v for k, v in model.items()} | {f"cv_{k}": v for k, v in cv.items()}
    np.savez_compressed(folder / "test.npz", track=test.track.astype(np.float64), **arrays)
    log = {
        "fold": fold,
        "seed": seed,
        "seconds": result.seconds,
        "epochs_run": len(result.history),
        "best_epoch": result.best_epoch,
        "windows": {k: len(w) for k, w in sets.items()},
        "tracks": {k: w.n_tracks for k, w in sets.items()},
    }
    (folder / "log.json").write_text(json.dumps(log, indent=1) + "\n")
    return log


def _summary(folder: Path, n_boot: int) -> dict[str, Any]:
    with np.load(folder / "test.npz") as f:
        arrays = {k: f[k] for k in f.files}
    track = arrays.pop("track").astype(np.int64)
    out: dict[str, Any] = {"windows": int(track.size), "tracks": int(np.unique(track).size)}
    for key, values in arrays.items():
        out[key] = bootstrap_interval(values, track, n_boot=n_boot)
    diff = arrays["cv_fde"] - arrays["model_fde"]
    out["fde_gain_over_cv"] = bootstrap_interval(diff, track, n_boot=n_boot)
    return out


def run_ethucy(
    table_path: Path,
    out: Path,
    seed: int = 0,
    jobs: int = 2,
    epochs: int = EPOCHS,
    patience: int = PATIENCE,
    resume: bool = False,
    n_boot: int = 1000,
    log: Callable[[str], None] = print,
    runs: Path | None = None,
) -> dict[str, Any]:
    """Every fold trained (``jobs`` processes, one torch thread each), tabulated into ``out``.

    Writes ``out/results.json``, ``out/tables.md`` and ``<runs>/<fold>_seed<k>/`` (default
    ``out/runs``).
    """
    started = time.perf_counter()
    runs = out / "runs" if runs is None else Path(runs)
    runs.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    read_ethucy(table_path)  # fail here, not in a worker
    todo = [f for f in FOLDS if not (resume and (runs / f"{f}_seed{seed}" / "test.npz").is_file())]
    reused = len(FOLDS) - len(todo)
    logs: dict[str, dict[str, Any]] = {}
    if jobs <= 1:
        for fold in todo:
            logs[fold] = run_fold(table_path, fold, seed, runs, epochs, patience)
            log(f"{fold}: {logs[fold]['epochs_run']} epochs, {logs[fold]['seconds']:.0f} s")
    else:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            futures = {f: pool.submit(run_fold, table_path, f, seed, runs, epochs, patience) for f in todo}
            for fold, future in futures.items():
                logs[fold] = future.result()
                log(f"{fold}: {logs[fold]['epochs_run']} epochs, {logs[fold]['seconds']:.0f} s")
    for fold in FOLDS:
        logs.setdefault(fold, json.loads((runs / f"{fold}_seed{seed}" / "log.json").read_text()))
    folds = {fold: _summary(runs / f"{fold}_seed{seed}", n_boot) | {"log": logs[fold]} for fold in FOLDS}
    results: dict[str, Any] = {
        "protocol": {
            "observed_steps": OBSERVED_STEPS,
            "predicted_steps": PREDICTED_STEPS,
            "frame_s": FRAME_S,
            "folds": {k: list(v) for k, v in FOLDS.items()},
            "modes": MODES,
            "seed": seed,
            "epochs": epochs,
            "patience": patience,
        },
        "folds": folds,
        "average": {
            key: float(np.mean([folds[f][key][0] for f in FOLDS]))
            for key in folds["eth"]
            if isinstance(folds["eth"][key], tuple) or isinstance(folds["eth"][key], list)
        },
        "published": {
            k: {**v, "folds": {f: list(x) for f, x in v["folds"].items()}} for k, v in PUBLISHED.items()
        },
        "published_cv_average": {k: list(v) for k, v in PUBLISHED_CV_AVERAGE.items()},
        "seconds": time.perf_counter() - started,
        "reused_folds": reused,
        "training_cpu_minutes": sum(v["seconds"] for v in logs.values()) / 60.0,
    }
    (out / "results.json").write_text(json.dumps(results, indent=1, default=float) + "\n")
    (out / "tables.md").write_text(markdown(results))
    return results


def _pair(ade: float, fde: float) -> str:
    return f"{ade:.2f} / {fde:.2f}"


def _interval(c: dict[str, Any], key: str) -> str:
    value, low, high = c[key]
    return f"{value:.3f} [{low:.3f}, {high:.3f}]"


def markdown(results: dict[str, Any]) -> str:
    """The section: ours and CV per fold with intervals, then the published rows."""
    folds = results["folds"]
    names = list(FOLDS)
    header = "| | " + " | ".join(names) + " | AVG |\n|---|" + "---|" * (len(names) + 1) + "\n"

    def row(label: str, ade: str, fde: str) -> str:
        cells = [_pair(folds[f][ade][0], folds[f][fde][0]) for f in names]
        avg = _pair(results["average"][ade], results["average"][fde])
        return f"| {label} | " + " | ".join(cells) + f" | **{avg}** |\n"

    ours = (
        header
        + row("constant velocity (ours, same windows)", "cv_ade", "cv_fde")
        + row("P2, most probable mode", "model_ade", "model_fde")
        + row(f"P2, best of {MODES} modes", "model_min_ade", "model_min_fde")
    )
    lines = [
        "| fold | windows / tracks | FDE CV | FDE P2 (most probable) | FDE gain over CV |",
        "|---|---|---|---|---|",
    ]
    for f in names:
        c = folds[f]
        cells = [_interval(c, k) for k in ("cv_fde", "model_fde", "fde_gain_over_cv")]
        lines.append(f"| {f} | {c['windows']} / {c['tracks']} | " + " | ".join(cells) + " |")
    intervals = "\n".join(lines) + "\n"
    published = header
    for label, entry in PUBLISHED.items():
        cells = [_pair(*entry["folds"][f]) for f in names]
        avg = _pair(*np.mean([entry["folds"][f] for f in names], axis=0))
        published += f"| {label}, {entry['kind']} | " + " | ".join(cells) + f" | {avg} |\n"
    cv_avg = "; ".join(f"{k}: {_pair(*v)}" for k, v in PUBLISHED_CV_AVERAGE.items())
    p = results["protocol"]
    note = PUBLISHED["Trajectron++ (Salzmann et al. 2020)"]["note"]
    return (
        "### ETH/UCY pedestrians — the literature's protocol (leave one scene group out)\n\n"
        f"ADE / FDE in metres, {p['observed_steps']} observed steps and {p['predicted_steps']} predicted "
        f"at {p['frame_s']} s, one seed ({p['seed']}), at most {p['epochs']} epochs with patience "
        f"{p['patience']}; {results['seconds'] / 60:.1f} min"
        + (
            f" ({results['reused_folds']} folds reused from an earlier run)"
            if results.get("reused_folds")
            else ""
        )
        + ", training "
        f"{results['training_cpu_minutes']:.0f} CPU-minutes (one thread per fold).\n\n"
        f"{ours}\n"
        "Per fold, FDE with a 95 % bootstrap interval over the test group's pedestrians (the gain is "
        "paired per window, CV minus P2):\n\n"
        f"{intervals}\n"
        "Published, same files and protocol (their windows and code; not paired with ours):\n\n"
        f"{published}\n"
        f"Five-fold averages only: {cv_avg} (Schöller et al., RA-L 2020, corrected figures in their "
        f"repository's README). Trajectron++: {note}.\n"
    )


__all__ = [
    "FOLDS",
    "MODES",
    "displacement_errors",
    "fold_windows",
    "markdown",
    "model_config",
    "read_ethucy",
    "run_ethucy",
    "run_fold",
]
