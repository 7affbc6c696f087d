"""The paper's experiments on public data: every table and figure of ``results/model/``, from scratch.

Six experiments (paper Tables I–IV, Figs. 2–3), each a set of training runs (seeds ``0..S-1``) plus the
baselines; every run trains on the committed train split, stops early on validation, and is evaluated
**once** on the test split (``runs/<run>/seed<k>/test.npz``); the tables and figures are then computed from
those files only.

- ``table1``: 4 s, supervision every 0.1 s, 6 modes — vehicles WP / P1 / P2 / P3 / KM and CV / CA / CTR;
  pedestrians WP / P1–P3 (DE only). No bicyclist model (7 SinD tracks reach 5 s).
- ``table2``: 8 s vehicles WP / P1..P4, with the window counts. The committed test scenes hold no track of
  9 s (1 s history + 8 s), so this table has its own protocol: it is **tested on the validation scenes**
  (never seen in training or selection) and selects on a held-out 20 % of the training scene groups
  that hold such a track.
- ``table3``: single mode, smooth-L1, WP vs P2.
- ``table4``: supervision at 0, 2, 4 s only, WP (linear in between) vs P2, at 1–4 s, actors faster than
  0.2 m/s at t0.
- ``figure5``: calibration of the cross-track scale at 0, 2, 4 s for WP(b), P2 with P0(b), P1(b), P2(b).
- ``figure6``: physical realism (non-static vehicles) of labels, WP, P2, P3, KM; Wasserstein-1 to labels.

- ``ethucy``: ETH/UCY pedestrians under the literature's protocol (:mod:`polycheck_model.ethucy`), when the
  table is found (it is not shipped).

Every number comes with a 95 % bootstrap interval resampling test tracks and, where the test windows sit in
at least :data:`MIN_SCENES` scenes, one resampling test *scenes* (per-window values averaged over the
seeds), and the seed spread (standard deviation of the per-seed means). The NGSIM test windows sit in 4
scenes, too few to resample: Table I has a per-scene table instead.
- Table I also has the shipped recipe's row, ``P2 + lanes + mirror``: P2 with the lane encoder, mirror
  augmentation and lane dropout 0.2 (``polycheck train --mirror``), under this page's epoch budget.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Final

import numpy as np
from polycheck_model.data import (
    NDArrayF64,
    WindowConfig,
    Windows,
    drop_copies,
    load_or_make_splits,
    load_table,
    make_windows,
    split_table,
)
from polycheck_model.metrics import (
    CALIBRATION_TIMES,
    REALISM_NAMES,
    WindowMetrics,
    bootstrap_interval,
    reliability,
    wasserstein1,
)
from polycheck_model.network import ModelConfig
from polycheck_model.training import TrainConfig

from polycheck.splits import make_splits, scene_groups

REPO_ROOT: Final = Path(__file__).resolve().parent.parent
DEFAULT_VEHICLES: Final = REPO_ROOT / "data" / "sample" / "ngsim_tracks.csv.gz"
DEFAULT_PEDESTRIANS: Final = REPO_ROOT / "data" / "sample" / "sind"
EXPERIMENTS: Final = ("table1", "table2", "table3", "table4", "figure5", "figure6", "ethucy")
#: ETH/UCY is not shipped (no commercial grant): read from the shared data folder beside the repo.
DEFAULT_ETHUCY: Final = REPO_ROOT.parent / "shared" / "data" / "ethucy" / "ethucy_tracks.csv.gz"
#: A vehicle is non-static (Fig. 3) when its recorded centroid moves at least this far over the horizon (m).
NON_STATIC_TRAVEL_M: Final = 2.0
#: Seconds between the training windows of one track (validation and test windows: 0.5 s).
TRAIN_STRIDE_S: Final = 0.1
#: Weight moving-average decay of every run (the v2 recipe; the shipped model uses the same).
EMA: Final = 0.999
SPARSE_MIN_SPEED: Final = 0.2
#: Fewer scenes than this get no scene interval: a bootstrap over 2-4 clusters says nothing.
MIN_SCENES: Final = 5

#: The paper's numbers (PAPER.md), for the side-by-side tables.
PAPER: Final[dict[str, Any]] = {
    "table1_vehicle": {
        "WP": (0.307, 0.565, 1.47, 1.76),
        "P1": (0.328, 0.672, 1.51, 1.83),
        "P2": (0.311, 0.563, 1.45, 1.79),
        "P3": (0.311, 0.568, 1.49, 1.79),
        "KM": (0.313, 0.575, 1.64, 1.80),
    },
    "table1_pedestrian": {
        "WP": (0.378, 0.807),
        "P1": (0.380, 0.815),
        "P2": (0.379, 0.811),
        "P3": (0.380, 0.812),
    },
    "table1_bicyclist": {
        "WP": (0.27, 0.52),
        "P1": (0.27, 0.51),
        "P2": (0.28, 0.50),
        "P3": (0.28, 0.51),
        "KM": (0.30, 0.53),
    },
    "table2": {
        "WP": (0.580, 1.362),
        "P1": (0.684, 1.618),
        "P2": (0.593, 1.295),
        "P3": (0.590, 1.291),
        "P4": (0.595, 1.287),
    },
    "table3": {"WP": (0.337, 0.653), "P2": (0.339, 0.654)},
    "table4": {"WP": (0.99, 1.92, 3.43, 4.97), "P2": (0.92, 1.90, 3.21, 4.85)},
}


@dataclass(frozen=True)
class Budget:
    """Epochs and sizes of a full run (or of ``--quick``).

    Attributes:
        epochs: maximum epochs per data set key (early stopping usually ends sooner).
        patience: early-stopping patience (epochs).
        seeds: number of seeds per row.
        max_train_windows: cap on training windows (None: all).
        n_boot: bootstrap replicates.
    """

    epochs: dict[str, int] = field(
        default_factory=lambda: {"vehicle4": 30, "vehicle8": 40, "pedestrian4": 40}
    )
    patience: int = 8
    seeds: int = 3
    max_train_windows: int | None = None
    n_boot: int = 1000


QUICK: Final = Budget(
    epochs={"vehicle4": 2, "vehicle8": 2, "pedestrian4": 2},
    patience=2,
    seeds=1,
    max_train_windows=256,
    n_boot=50,
)


@dataclass(frozen=True)
class RunSpec:
    """One row of a table: a model configuration trained with several seeds.

    Attributes:
        key: unique run name (folder under ``runs/``).
        data: data set key ("vehicle4", "vehicle8", "pedestrian4").
        model: the network.
        label: the row label in the tables.
    """

    key: str
    data: str
    model: ModelConfig
    label: str
    train: dict[str, Any] = field(default_factory=dict)


def _vehicle(**kw: Any) -> ModelConfig:
    return ModelConfig(agent_type="vehicle", heading=True, **kw)


def _pedestrian(**kw: Any) -> ModelConfig:
    return ModelConfig(agent_type="pedestrian", heading=False, **kw)


def run_specs() -> dict[str, list[RunSpec]]:
    """Return the runs of each experiment (runs shared between experiments appear in each, trained once)."""
    t1v = [RunSpec("t1_vehicle_WP", "vehicle4", _vehicle(head="wp"), "WP")]
    t1v += [
        RunSpec(f"t1_vehicle_P{d}", "vehicle4", _vehicle(head="poly", degree=d), f"P{d}") for d in (1, 2, 3)
    ]
    t1v += [RunSpec("t1_vehicle_KM", "vehicle4", _vehicle(head="km"), "KM")]
    t1v += [
        RunSpec(
            "t1_vehicle_P2_lanes_mirror",
            "vehicle4+lanes",
            _vehicle(head="poly", degree=2, lanes=8, lane_points=10),
            "P2 + lanes + mirror",
            {"mirror": True, "lane_dropout": 0.2},
        )
    ]
    t1p = [RunSpec("t1_pedestrian_WP", "pedestrian4", _pedestrian(head="wp"), "WP")]
    t1p += [
        RunSpec(f"t1_pedestrian_P{d}", "pedestrian4", _pedestrian(head="poly", degree=d), f"P{d}")
        for d in (1, 2, 3)
    ]
    t1p += [
        RunSpec(
            "t1_pedestrian_P2_ethucy",
            "pedestrian4+ethucy",
            _pedestrian(head="poly", degree=2),
            "P2 + ETH/UCY",
        )
    ]
    t2 = [RunSpec("t2_vehicle_WP", "vehicle8", _vehicle(head="wp", horizon_s=8.0), "WP")]
    t2 += [
        RunSpec(f"t2_vehicle_P{d}", "vehicle8", _vehicle(head="poly", degree=d, horizon_s=8.0), f"P{d}")
        for d in (1, 2, 3, 4)
    ]
    t3 = [
        RunSpec(
            f"t3_vehicle_{h}",
            "vehicle4",
            _vehicle(head=h.lower() if h == "WP" else "poly", degree=2, modes=1, loss="smooth_l1"),
            h,
        )
        for h in ("WP", "P2")
    ]
    sparse = (0.0, 2.0, 4.0)
    t4 = [
        RunSpec(
            "t4_vehicle_WP",
            "vehicle4",
            _vehicle(head="wp", supervision_step_s=None, supervision_times=sparse),
            "WP",
        ),
        RunSpec(
            "t4_vehicle_P2",
            "vehicle4",
            _vehicle(head="poly", degree=2, supervision_step_s=None, supervision_times=sparse),
            "P2",
        ),
    ]
    f5 = [
        t1v[0],
        RunSpec("f5_vehicle_P2b0", "vehicle4", _vehicle(head="poly", degree=2, scale_degree=0), "P2, P0(b)"),
        replace(t1v[2], label="P2, P1(b)"),
        RunSpec("f5_vehicle_P2b2", "vehicle4", _vehicle(head="poly", degree=2, scale_degree=2), "P2, P2(b)"),
    ]
    f5[0] = replace(f5[0], label="WP(b)")
    f6 = [t1v[0], t1v[2], t1v[3], t1v[4]]
    return {"table1": t1v + t1p, "table2": t2, "table3": t3, "table4": t4, "figure5": f5, "figure6": f6}


# ------------------------------------------------------------------------------------------------ data


@dataclass
class DataSets:
    """Windows per data set key and split, loaded lazily."""

    vehicles: Path
    pedestrians: Path
    ethucy: Path = field(default_factory=lambda: DEFAULT_ETHUCY)
    cache: dict[str, dict[str, Windows]] = field(default_factory=dict)

    def get(self, key: str) -> dict[str, Windows]:
        """``{"train", "val", "test"}`` windows of ``key``.

        Raises:
            FileNotFoundError: the data are missing.
        """
        if key not in self.cache:
            kind = "vehicle" if key.startswith("vehicle") else "pedestrian"
            base, _, extra = key.partition("+")
            horizon = float(base.removeprefix(kind))
            if key.endswith("+ethucy"):
                # the SinD splits, with every ETH/UCY window (1 s history, 4 s, every 0.4 s) added to
                # training only: SinD's validation decides whether the extra pedestrians help
                from polycheck_model.ethucy import FRAME_S, read_ethucy

                plain = self.get(base)
                extra_windows = make_windows(
                    read_ethucy(self.ethucy), WindowConfig(horizon_s=horizon, stride_s=FRAME_S), kind
                )
                self.cache[key] = {**plain, "train": Windows.concat([plain["train"], extra_windows])}
                return self.cache[key]
            if key.endswith("+lanes"):
                from polycheck_model.lanes import attach_lanes, read_scene_lanes

                plain = self.get(base)
                _, lines, _ = read_scene_lanes(None, sorted({k[0] for w in plain.values() for k in w.keys}))
                self.cache[key] = {k: attach_lanes(w, lines, 8, 10) for k, w in plain.items()}
                return self.cache[key]
            if extra:
                raise ValueError(f"data set key {key!r}: unknown suffix {extra!r}")
            source = self.vehicles if kind == "vehicle" else self.pedestrians
            if not Path(source).exists():
                raise FileNotFoundError(f"{source}: {kind} data not found")
            table = load_table(source, kind)
            splits = load_or_make_splits(table, None, kind)
            parts = split_table(table, splits)
            if horizon > 4.0 and kind == "vehicle":
                # 8 s: the committed test scenes have no 9 s track. Test on the validation scenes and
                # select on 20 % of the training groups that have one (by group: no shifted copy crosses)
                train = parts["train"]
                need = 1.0 + horizon
                long = sorted({tr.scene_id for tr in train.iter_tracks() if tr.duration >= need - 1e-6})
                sub = train.select(scene_ids=long)
                inner = split_table(sub, make_splits(sub, (0.8, 0.2, 0.0), seed=0))
                parts = {"train": inner["train"], "val": inner["val"], "test": parts["val"]}
            groups = scene_groups(table)
            # training windows at every 0.1 s (the v2 recipe), evaluation windows every 0.5 s as before
            self.cache[key] = {
                name: drop_copies(
                    make_windows(
                        part,
                        WindowConfig(horizon_s=horizon, stride_s=TRAIN_STRIDE_S if name == "train" else 0.5),
                        kind,
                    ),
                    groups,
                )
                for name, part in parts.items()
            }
        return self.cache[key]


def _cap(windows: Windows, limit: int | None, seed: int) -> Windows:
    if limit is None or len(windows) <= limit:
        return windows
    rows = np.sort(np.random.default_rng(seed).choice(len(windows), size=limit, replace=False))
    return windows.subset(rows)


# ------------------------------------------------------------------------------------------------ runs


def run_one(
    spec: RunSpec,
    seed: int,
    data: DataSets,
    out: Path,
    budget: Budget,
    resume: bool,
    log: Callable[[str], None],
) -> Path:
    """Train one seed of a row (unless ``resume`` finds it done) and evaluate it once on test.

    Returns:
        The folder with ``checkpoint.pt``, ``log.json`` and ``test.npz``.
    """
    from polycheck_model.checkpoint import save_checkpoint
    from polycheck_model.evaluation import evaluate_network, window_extras
    from polycheck_model.training import train

    folder = out / "runs" / spec.key / f"seed{seed}"
    if resume and (folder / "test.npz").is_file():
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    sets = data.get(spec.data)
    settings = TrainConfig(
        epochs=budget.epochs[spec.data.partition("+")[0]],
        patience=budget.patience,
        seed=seed,
        ema=EMA,
        max_minutes=30.0,
        **spec.train,
    )
    train_windows = _cap(sets["train"], budget.max_train_windows, seed)
    val_windows = _cap(
        sets["val"], None if budget.max_train_windows is None else budget.max_train_windows // 2, seed
    )
    result = train(
        spec.model,
        train_windows,
        val_windows,
        settings,
        progress=sys.stderr.isatty(),
        description=f"{spec.key} s{seed}",
    )
    val_metrics = evaluate_network(result.network, val_windows)
    horizon = spec.model.horizon_s
    val_de = float(val_metrics.at("de", horizon).mean())
    save_checkpoint(
        folder / "checkpoint.pt",
        result.network,
        {
            "train": settings.to_dict(),
            "windows": {"history_s": 1.0, "horizon_s": horizon, "stride_s": 0.5},
            "best_epoch": result.best_epoch,
            "val_loss": result.best_val_loss,
            f"val_de_{horizon:g}s": val_de,
            "train_windows": len(train_windows),
            "run": spec.key,
            "seed": seed,
        },
    )
    test = sets["test"]
    metrics = evaluate_network(result.network, test)  # the one read of the test split for this run
    arrays: dict[str, Any] = {**metrics.to_arrays(), **window_extras(test, horizon, spec.model.heading)}
    np.savez_compressed(folder / "test.npz", **arrays)
    (folder / "log.json").write_text(
        json.dumps(
            {
                "run": spec.key,
                "seed": seed,
                "seconds": result.seconds,
                "epochs_run": len(result.history),
                "best_epoch": result.best_epoch,
                "val_loss": result.best_val_loss,
                f"val_de_{horizon:g}s": val_de,
                "history": result.history,
                "config": spec.model.to_dict(),
                "train": settings.to_dict(),
            },
            indent=1,
        )
        + "\n"
    )
    log(
        f"{spec.key} seed {seed}: {len(result.history)} epochs, {result.seconds:.0f} s, "
        f"val DE@{horizon:g}s {val_de:.3f} m"
    )
    return folder


_WORKER_DATA: dict[tuple[str, str, str], DataSets] = {}


def _worker(
    spec: RunSpec, seed: int, vehicles: Path, pedestrians: Path, ethucy: Path, out: Path, budget: Budget
) -> str:
    """One run in a worker process (spawned; the windows are built once per process)."""
    import torch

    torch.set_num_threads(1)
    key = (str(vehicles), str(pedestrians), str(ethucy))
    data = _WORKER_DATA.setdefault(key, DataSets(vehicles, pedestrians, ethucy))
    return str(run_one(spec, seed, data, out, budget, False, lambda m: print(m, flush=True)))


def train_all(
    tasks: list[tuple[RunSpec, int]],
    data: DataSets,
    out: Path,
    budget: Budget,
    resume: bool,
    jobs: int,
    log: Callable[[str], None],
) -> None:
    """Train and test every (row, seed) task not done yet, in ``jobs`` spawned processes (1: in-process)."""
    todo = [
        (spec, seed)
        for spec, seed in tasks
        if not (resume and (out / "runs" / spec.key / f"seed{seed}" / "test.npz").is_file())
    ]
    # the expensive runs first, so the pool drains evenly
    cost = {"vehicle4": 3.0, "vehicle4+lanes": 4.0, "pedestrian4": 1.0, "vehicle8": 1.0}
    todo.sort(key=lambda t: -(cost.get(t[0].data, 1.0) * (2.0 if t[0].model.head == "km" else 1.0)))
    log(f"{len(todo)} runs to train ({len(tasks) - len(todo)} reused), {jobs} process(es)")
    if jobs <= 1:
        for spec, seed in todo:
            run_one(spec, seed, data, out, budget, False, log)
        return
    with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
        futures = [
            pool.submit(_worker, spec, seed, data.vehicles, data.pedestrians, data.ethucy, out, budget)
            for spec, seed in todo
        ]
        for future in futures:
            future.result()


def run_baselines(data: DataSets, key: str, out: Path) -> dict[str, Path]:
    """CV / CA / CTR on the test windows of ``key`` (computed once; no training)."""
    from polycheck_model.baselines import BASELINES
    from polycheck_model.evaluation import evaluate_baseline, window_extras

    sets = data.get(key)
    horizon = float(key.removeprefix("vehicle").removeprefix("pedestrian"))
    heading = key.startswith("vehicle")
    paths = {}
    for name in BASELINES:
        folder = out / "runs" / f"baseline_{key}_{name}"
        folder.mkdir(parents=True, exist_ok=True)
        metrics = evaluate_baseline(name, sets["test"], horizon, heading)
        arrays: dict[str, Any] = {**metrics.to_arrays(), **window_extras(sets["test"], horizon, heading)}
        np.savez_compressed(folder / "test.npz", **arrays)
        paths[name] = folder
    return paths


# ------------------------------------------------------------------------------------------------ aggregation


@dataclass
class Row:
    """One table row: per-seed metrics on the same test windows."""

    label: str
    seeds: list[WindowMetrics]
    extras: dict[str, NDArrayF64]

    @property
    def track(self) -> NDArrayF64:
        """``(N,)`` cluster ids."""
        return self.extras["track"]

    @property
    def scene(self) -> NDArrayF64:
        """``(N,)`` scene ids (the coarser clusters)."""
        return self.extras["scene"]


def load_row(folders: list[Path], label: str) -> Row:
    """Read the ``test.npz`` of every seed folder."""
    seeds, extras = [], {}
    for folder in folders:
        with np.load(folder / "test.npz") as f:
            arrays = {k: f[k] for k in f.files}
        seeds.append(WindowMetrics.from_arrays(arrays))
        extras = {k: arrays[k] for k in ("track", "scene", "speed0", "label_realism", "label_travel")}
    return Row(label, seeds, extras)


def _scene_interval(values: NDArrayF64, scenes: NDArrayF64, n_boot: int) -> tuple[float, float]:
    """95 % interval resampling scenes; NaN with fewer than :data:`MIN_SCENES` (too few to resample)."""
    if np.unique(scenes).size < MIN_SCENES:
        return float("nan"), float("nan")
    _, low, high = bootstrap_interval(values, scenes.astype(np.int64), n_boot=n_boot)
    return low, high


def cell(
    row: Row,
    getter: Callable[[WindowMetrics], NDArrayF64],
    mask: np.ndarray | None = None,
    n_boot: int = 1000,
) -> dict[str, float]:
    """Estimate, 95 % bootstrap interval (seed-averaged per-window values) and seed spread of a mean."""
    per_seed = np.stack([getter(m) for m in row.seeds])  # (S, N)
    keep = np.ones(per_seed.shape[1], dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    values = per_seed[:, keep]
    estimate, low, high = bootstrap_interval(
        values.mean(axis=0), row.track[keep].astype(np.int64), n_boot=n_boot
    )
    scene_low, scene_high = _scene_interval(values.mean(axis=0), row.scene[keep], n_boot)
    seed_means = np.nanmean(values, axis=1)
    spread = float(np.std(seed_means, ddof=1)) if len(seed_means) > 1 else float("nan")
    return {
        "mean": estimate,
        "low": low,
        "high": high,
        "scene_low": scene_low,
        "scene_high": scene_high,
        "seed_sd": spread,
        "seeds": len(seed_means),
    }


def paired_gain(
    row: Row, reference: Row, getter: Callable[[WindowMetrics], NDArrayF64], n_boot: int = 1000
) -> dict[str, float]:
    """Mean of ``reference - row`` per window (positive: the row is better), with its bootstrap interval."""
    a = np.stack([getter(m) for m in row.seeds]).mean(axis=0)
    b = np.stack([getter(m) for m in reference.seeds]).mean(axis=0)
    diff = b - a
    estimate, low, high = bootstrap_interval(diff, row.track.astype(np.int64), n_boot=n_boot)
    scene_low, scene_high = _scene_interval(diff, row.scene, n_boot)
    rel = estimate / float(np.mean(b)) if np.mean(b) else float("nan")
    return {
        "gain_m": estimate,
        "low": low,
        "high": high,
        "scene_low": scene_low,
        "scene_high": scene_high,
        "relative": rel,
    }


def fmt(c: dict[str, float], digits: int = 3) -> str:
    """``1.234 [1.200, 1.270] {1.10, 1.41} ±0.010``: track interval, scene interval, seed spread."""
    if not math.isfinite(c["mean"]):
        return "n/a"
    spread = "" if not math.isfinite(c.get("seed_sd", float("nan"))) else f" ±{c['seed_sd']:.{digits}f}"
    scenes = (
        f" {{{c['scene_low']:.{digits - 1}f}, {c['scene_high']:.{digits - 1}f}}}"
        if math.isfinite(c.get("scene_low", float("nan")))
        else ""
    )
    return f"{c['mean']:.{digits}f} [{c['low']:.{digits}f}, {c['high']:.{digits}f}]{scenes}{spread}"


def _braces(low: float, high: float, digits: int) -> str:
    return f"{{{low:.{digits}f}, {high:.{digits}f}}}" if math.isfinite(low) else "{—}"


def fmt_gain(g: dict[str, float]) -> str:
    """``0.250 [0.010, 0.480] {-0.31, 0.77}``: paired gain, track interval, scene interval."""
    scenes = _braces(g["scene_low"], g["scene_high"], 2)
    return f"{g['gain_m']:.3f} [{g['low']:.3f}, {g['high']:.3f}] {scenes}"


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _de(t: float) -> Callable[[WindowMetrics], NDArrayF64]:
    return lambda m: m.at("de", t)


def _dth(t: float) -> Callable[[WindowMetrics], NDArrayF64]:
    return lambda m: m.at("dtheta", t)


def per_scene(
    rows: dict[str, Row], scene_names: list[str], t: float, n_boot: int
) -> tuple[dict[str, Any], str]:
    """DE at ``t`` of every row in each test scene, with the paired gain over CV there.

    The test windows sit in a handful of scenes (too few for a scene bootstrap): this table shows whether a
    gain holds in each of them or comes from one.
    """
    first = next(iter(rows.values()))
    res: dict[str, Any] = {}
    body = []
    for k, name in enumerate(scene_names):
        keep = first.scene == k
        if not keep.any():
            continue
        entry: dict[str, Any] = {"windows": int(keep.sum()), "tracks": int(np.unique(first.track[keep]).size)}
        line = [name, f"{entry['windows']} / {entry['tracks']}"]
        for label, row in rows.items():
            value = float(np.mean(np.stack([m.at("de", t) for m in row.seeds]).mean(axis=0)[keep]))
            entry[label] = value
            if label != "CV" and "CV" in rows:
                sub = Row(
                    label,
                    [_masked(m, keep) for m in row.seeds],
                    {k2: v[keep] for k2, v in row.extras.items()},
                )
                ref = Row(
                    "CV",
                    [_masked(m, keep) for m in rows["CV"].seeds],
                    {k2: v[keep] for k2, v in rows["CV"].extras.items()},
                )
                g = paired_gain(sub, ref, _de(t), n_boot=n_boot)
                entry[f"{label} gain"] = g
                line.append(f"{value:.3f} ({g['gain_m']:+.2f} [{g['low']:+.2f}, {g['high']:+.2f}])")
            else:
                line.append(f"{value:.3f}")
        res[name] = entry
        body.append(line)
    md = _markdown(["test scene", "windows / tracks"] + [f"{label}" for label in rows], body)
    return res, md


def table1(
    rows: dict[str, Row], ped_rows: dict[str, Row], n_boot: int, scene_names: list[str] | None = None
) -> tuple[dict[str, Any], str]:
    """Paper Table I (4 s); ``scene_names`` (index order of the rows' ``scene``) adds the per-scene table."""
    res: dict[str, Any] = {"vehicle": {}, "pedestrian": {}}
    body = []
    getters = [
        ("de_2s", _de(2.0)),
        ("de_4s", _de(4.0)),
        ("dtheta_2s", _dth(2.0)),
        ("dtheta_4s", _dth(4.0)),
        ("min_ade", lambda m: m.min_ade),
        ("min_fde", lambda m: m.min_fde),
    ]
    for label, row in rows.items():
        cells = {name: cell(row, g, n_boot=n_boot) for name, g in getters}
        res["vehicle"][label] = cells
        paper = PAPER["table1_vehicle"].get(label)
        paper_s = " / ".join(f"{v:g}" for v in paper) if paper else "—"
        body.append(
            [label] + [fmt(cells[n], 2 if n.startswith("dtheta") else 3) for n, _ in getters] + [paper_s]
        )
    vehicle_md = _markdown(
        [
            "vehicles",
            "DE 2 s (m)",
            "DE 4 s (m)",
            "Δθ 2 s (°)",
            "Δθ 4 s (°)",
            "minADE6 (m)",
            "minFDE6 (m)",
            "paper DE 2/4 s, Δθ 2/4 s",
        ],
        body,
    )
    gains = {}
    if "CV" in rows:
        for label, row in rows.items():
            if label in ("CV", "CA", "CTR"):
                continue
            gains[label] = paired_gain(row, rows["CV"], _de(4.0), n_boot=n_boot)
        res["vehicle_gain_over_cv_4s"] = gains
    gain_md = _markdown(
        ["model", "4 s DE gain over CV (m)", "95 % interval (tracks)", "95 % interval (scenes)", "relative"],
        [
            [
                k,
                f"{g['gain_m']:.3f}",
                f"[{g['low']:.3f}, {g['high']:.3f}]",
                _braces(g["scene_low"], g["scene_high"], 2),
                f"{100 * g['relative']:.1f} %",
            ]
            for k, g in gains.items()
        ],
    )
    body = []
    for label, row in ped_rows.items():
        cells = {"de_2s": cell(row, _de(2.0), n_boot=n_boot), "de_4s": cell(row, _de(4.0), n_boot=n_boot)}
        res["pedestrian"][label] = cells
        paper = PAPER["table1_pedestrian"].get(label)
        body.append(
            [
                label,
                fmt(cells["de_2s"]),
                fmt(cells["de_4s"]),
                " / ".join(f"{v:g}" for v in paper) if paper else "—",
            ]
        )
    ped_md = (
        _markdown(["pedestrians", "DE 2 s (m)", "DE 4 s (m)", "paper DE 2/4 s"], body)
        if body
        else "(no pedestrian rows: the pedestrian data were missing or too short)"
    )
    res["bicyclist"] = "not trained: only 7 SinD bicyclist tracks reach 5 s (1 s history + 4 s)"
    scene_md = ""
    if scene_names:
        chosen = {k: v for k, v in rows.items() if k in ("CV", "WP", "P2", "KM", "P2 + lanes + mirror")}
        res["vehicle_per_scene_de_4s"], table = per_scene(chosen, scene_names, 4.0, n_boot)
        scene_md = (
            "Per test scene, DE at 4 s (m) and in brackets the paired gain over CV with its interval over "
            "the scene's tracks (the test windows sit in too few scenes for a scene bootstrap):\n\n"
            f"{table}\n\n"
        )
    md = (
        f"### Table I — 4 s, supervision every 0.1 s, 6 modes (vehicles: NGSIM test split)\n\n"
        f"{vehicle_md}\n\n"
        "Gain of each model over constant velocity at 4 s (paired per window, positive = better):\n\n"
        f"{gain_md}\n\n{scene_md}{ped_md}\n\n"
        "Bicyclists: **not trained** — only 7 SinD bicyclist tracks reach 5 s "
        "(paper: WP 0.27/0.52, P2 0.28/0.50 m).\n"
    )
    return res, md


def table_de(
    rows: dict[str, Row],
    times: tuple[float, ...],
    paper: dict[str, tuple[float, ...]],
    title: str,
    n_boot: int,
    mask: np.ndarray | None = None,
    counts: str = "",
    pairs: tuple[tuple[str, str], ...] = (),
) -> tuple[dict[str, Any], str]:
    """Tabulate DE at ``times`` (Tables II–IV); ``pairs`` (row, reference): paired DE gains at every time."""
    res: dict[str, Any] = {}
    body = []
    for label, row in rows.items():
        cells = {f"de_{t:g}s": cell(row, _de(t), mask=mask, n_boot=n_boot) for t in times}
        res[label] = cells
        p = paper.get(label)
        body.append(
            [label]
            + [fmt(cells[f"de_{t:g}s"]) for t in times]
            + [" / ".join(f"{v:g}" for v in p) if p else "—"]
        )
    md = _markdown(["model"] + [f"DE {t:g} s (m)" for t in times] + ["paper"], body)
    gain_rows = []
    for label, reference in pairs:
        if label not in rows or reference not in rows:
            continue
        keep = None if mask is None else np.asarray(mask, dtype=bool)
        gains = {}
        for t in times:
            a, b = rows[label], rows[reference]
            if keep is not None:
                a = Row(
                    a.label, [_masked(m, keep) for m in a.seeds], {k: v[keep] for k, v in a.extras.items()}
                )
                b = Row(
                    b.label, [_masked(m, keep) for m in b.seeds], {k: v[keep] for k, v in b.extras.items()}
                )
            gains[f"{t:g}s"] = paired_gain(a, b, _de(t), n_boot=n_boot)
        res.setdefault("paired_gains", {})[f"{label} vs {reference}"] = gains
        gain_rows.append([f"{label} vs {reference}"] + [fmt_gain(g) for g in gains.values()])
    if gain_rows:
        md += (
            "\n\nPaired DE gain (reference minus row, per window, seeds averaged; positive = the row is "
            "better):\n\n" + _markdown(["pair"] + [f"{t:g} s (m)" for t in times], gain_rows)
        )
    return res, f"### {title}\n\n{counts}{md}\n"


def _masked(metrics: WindowMetrics, keep: np.ndarray) -> WindowMetrics:
    """Select the metrics of the windows where ``keep`` is True."""
    return WindowMetrics(
        metrics.times,
        metrics.de[keep],
        metrics.dtheta[keep],
        metrics.min_ade[keep],
        metrics.min_fde[keep],
        metrics.pit[keep],
        metrics.realism[keep],
    )


def figure5(rows: dict[str, Row], path: Path, n_boot: int) -> tuple[dict[str, Any], str]:
    """Reliability diagrams of the cross-track dimension at 0, 2, 4 s and the calibration errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res: dict[str, Any] = {}
    fig, axes = plt.subplots(1, len(CALIBRATION_TIMES), figsize=(13, 4.2))
    body = []
    levels = np.arange(0.05, 0.951, 0.05)
    for label, row in rows.items():
        res[label] = {}
        cells = []
        for j, t in enumerate(CALIBRATION_TIMES):
            pit = np.concatenate([m.pit[:, j] for m in row.seeds])
            track = np.tile(row.track, len(row.seeds)).astype(np.int64)
            p, observed, _ = reliability(pit, levels)

            def stat(u: NDArrayF64, w: NDArrayF64) -> float:
                obs = np.array([np.sum(w * (np.abs(u - 0.5) <= q / 2.0)) / np.sum(w) for q in levels])
                return float(np.mean(np.abs(obs - levels)))

            est, low, high = bootstrap_interval(pit, track, statistic=stat, n_boot=max(50, n_boot // 5))
            per_seed = [reliability(m.pit[:, j], levels)[2] for m in row.seeds]
            sd = float(np.std(per_seed, ddof=1)) if len(per_seed) > 1 else float("nan")
            res[label][f"{t:g}s"] = {
                "calibration_error": est,
                "low": low,
                "high": high,
                "seed_sd": sd,
                "observed": observed.tolist(),
                "nominal": p.tolist(),
            }
            cells.append(fmt({"mean": est, "low": low, "high": high, "seed_sd": sd}))
            axes[j].plot(p, observed, marker="o", ms=3, label=f"{label} ({est:.3f})")
        body.append([label, *cells])
    for j, t in enumerate(CALIBRATION_TIMES):
        axes[j].plot([0, 1], [0, 1], "k--", lw=0.8)
        axes[j].set_title(f"cross-track, t = {t:g} s")
        axes[j].set_xlabel("nominal coverage of the central interval")
        axes[j].set_ylabel("observed coverage")
        axes[j].grid(alpha=0.3)
        axes[j].legend(fontsize=7)
    fig.suptitle("Calibration (mixture over modes; NGSIM vehicles, test split, seeds pooled)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    md = _markdown(["model"] + [f"calibration error {t:g} s" for t in CALIBRATION_TIMES], body)
    return (
        res,
        f"### Figure 2 — calibration of the cross-track scale\n\n![reliability]({path.name})\n\n{md}\n",
    )


def fitted_label_realism(windows: Windows, horizon_s: float) -> NDArrayF64:
    """``(N, 4)`` realism statistics of the recorded futures after a P3 corner-objective fit (polycheck.fit).

    NGSIM positions carry noise that 0.1 s second differences amplify into metres per second squared; the
    paper's labels are smooth. The fitted labels are the smooth reference (the paper's label fitting).
    """
    from polycheck_model.evaluation import evaluation_times
    from polycheck_model.metrics import realism_stats

    from polycheck.fitting import fit

    times = evaluation_times(horizon_s)
    future = windows.future[:, : times.size].astype(np.float64)
    poses = np.stack([future[..., 0], future[..., 1], np.arctan2(future[..., 2], future[..., 3])], axis=-1)
    traj = fit(times, poses, 3, horizon=horizon_s)
    assert not isinstance(traj, tuple)
    return realism_stats(traj.values(times)[..., :2], traj.pose(times)[..., 2])


def figure6(
    rows: dict[str, Row], path: Path, n_boot: int, fitted_labels: NDArrayF64 | None = None
) -> tuple[dict[str, Any], str]:
    """Physical realism histograms (non-static vehicles) and Wasserstein-1 distances to the labels.

    With ``fitted_labels`` ``(N, 4)`` (same windows), the distances to the P3-fitted labels are given too.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = next(iter(rows.values()))
    moving = first.extras["label_travel"] >= NON_STATIC_TRAVEL_M
    labels = first.extras["label_realism"][moving]
    track = first.track[moving].astype(np.int64)
    res: dict[str, Any] = {"windows": int(moving.sum()), "tracks": int(np.unique(track).size), "w1": {}}
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    ranges = [(-2, 12), (-12, 2), (0, 12), (0, 4)]
    units = ["m/s²", "m/s²", "m/s²", "m/s"]
    series = {"labels": labels}
    references = {"labels": labels}
    if fitted_labels is not None:
        series["labels (P3 fit)"] = fitted_labels[moving]
        references["labels (P3 fit)"] = fitted_labels[moving]
    for label, row in rows.items():
        series[label] = np.concatenate([m.realism[moving] for m in row.seeds])
    rng = np.random.default_rng(0)
    _, inverse = np.unique(track, return_inverse=True)
    n_clusters = int(inverse.max()) + 1 if inverse.size else 0
    reps = max(50, n_boot // 5)
    for label, values in series.items():
        for k in range(4):
            v = values[:, k]
            axes[k].hist(
                v[np.isfinite(v)], bins=60, range=ranges[k], histtype="step", density=True, label=label
            )
    tables = []
    for ref_name, reference in references.items():
        body: list[list[str]] = []
        table: dict[str, dict[str, dict[str, float]]] = {}
        res["w1" if ref_name == "labels" else "w1_fitted_labels"] = table
        for label, row in rows.items():
            values = series[label]
            n_seeds = len(row.seeds)
            table[label] = {}
            cells = []
            for k, name in enumerate(REALISM_NAMES):
                model_v = values[:, k].reshape(n_seeds, -1)
                lab_v = reference[:, k]

                def w1(
                    weights: NDArrayF64, model_v: NDArrayF64 = model_v, lab_v: NDArrayF64 = lab_v
                ) -> float:
                    wm = np.tile(weights, model_v.shape[0])
                    mv, lv = model_v.ravel(), lab_v
                    okm, okl = np.isfinite(mv) & (wm > 0), np.isfinite(lv) & (weights > 0)
                    return wasserstein1(mv[okm], lv[okl], wm[okm], weights[okl])

                est = w1(np.ones(lab_v.shape[0]))
                boot = []
                for _ in range(reps):
                    counts = np.bincount(rng.integers(0, n_clusters, n_clusters), minlength=n_clusters)
                    boot.append(w1(counts[inverse].astype(np.float64)))
                low, high = np.quantile(boot, [0.025, 0.975])
                per_seed = [
                    wasserstein1(model_v[s][np.isfinite(model_v[s])], lab_v[np.isfinite(lab_v)])
                    for s in range(n_seeds)
                ]
                sd = float(np.std(per_seed, ddof=1)) if n_seeds > 1 else float("nan")
                table[label][name] = {"mean": est, "low": float(low), "high": float(high), "seed_sd": sd}
                cells.append(fmt(table[label][name], 2))
            body.append([label, *cells])
        tables.append(
            f"Distance to **{ref_name}**:\n\n"
            + _markdown(["model"] + [f"W1 {n}" for n in REALISM_NAMES], body)
        )
    res["medians"] = {
        name: {k: float(np.nanmedian(v[:, j])) for k, v in series.items()}
        for j, name in enumerate(REALISM_NAMES)
    }
    for k, name in enumerate(REALISM_NAMES):
        axes[k].set_xlabel(f"{name} ({units[k]})")
        axes[k].set_yscale("log")
        axes[k].grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(
        f"Physical realism, non-static NGSIM vehicles (test, {int(moving.sum())} windows), "
        "0.1 s finite differences"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    md = "\n\n".join(tables)
    return res, (
        f"### Figure 3 — physical realism (Wasserstein-1 to the label distribution; lower = closer)\n\n"
        f"![realism]({path.name})\n\n{md}\n"
    )


# ------------------------------------------------------------------------------------------------ driver


def _pedestrians_unusable(data: DataSets, pedestrians: Path) -> str | None:
    """Why the pedestrian rows cannot be computed from ``pedestrians`` (None: they can)."""
    if not Path(pedestrians).exists():
        return f"{pedestrians} not found"
    empty = [name for name, w in data.get("pedestrian4").items() if len(w) == 0]
    if empty:
        # the shipped SinD sample is a few tracks (for the tests); the full data set is in ../shared
        return f"{pedestrians}: no 5 s pedestrian windows in the {'/'.join(empty)} split(s)"
    return None


def run_experiments(
    out: Path,
    only: list[str] | None = None,
    resume: bool = False,
    budget: Budget | None = None,
    vehicles: Path = DEFAULT_VEHICLES,
    pedestrians: Path = DEFAULT_PEDESTRIANS,
    log: Callable[[str], None] = print,
    jobs: int = 1,
    runs: Path | None = None,
    ethucy: Path = DEFAULT_ETHUCY,
) -> dict[str, Any]:
    """Train, evaluate and tabulate the chosen experiments (all by default) into ``out``.

    ``jobs`` runs are trained at once in spawned processes (one torch thread each). ``runs`` is where the
    per-run folders go (``<runs>/runs/<row>/seed<k>``; default ``out``). ``ethucy`` is the ETH/UCY table
    (:mod:`polycheck_model.ethucy`; the experiment is skipped, with the reason, when it is missing).

    Writes ``out/results.json``, ``out/tables.md``, the figures and ``out/runs/``.

    Returns:
        The results dict (as written to ``results.json``).
    """
    budget = budget or Budget()
    chosen = list(EXPERIMENTS) if not only else only
    for name in chosen:
        if name not in EXPERIMENTS:
            raise ValueError(f"--only {name!r}: expected one of {', '.join(EXPERIMENTS)}")
    out.mkdir(parents=True, exist_ok=True)
    # every module the tables need, imported now (the run takes long; the files may change meanwhile)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot
    import polycheck_model.baselines
    import polycheck_model.checkpoint
    import polycheck_model.evaluation
    import polycheck_model.training  # noqa: F401

    figures = out
    out = Path(runs) if runs is not None else out
    out.mkdir(parents=True, exist_ok=True)
    if not resume and (out / "runs").exists():
        shutil.rmtree(out / "runs")
    data = DataSets(Path(vehicles), Path(pedestrians), Path(ethucy))
    specs = run_specs()
    started = time.perf_counter()
    timings: dict[str, float] = {}
    needs_pedestrians = any(s.data.startswith("pedestrian") for n in chosen for s in specs.get(n, []))
    skip_pedestrians = _pedestrians_unusable(data, pedestrians) if needs_pedestrians else "not needed"
    have_pedestrians = skip_pedestrians is None
    tasks: dict[tuple[str, int], tuple[RunSpec, int]] = {}
    for name in chosen:
        for spec in specs.get(name, []):
            if spec.data.startswith("pedestrian") and not have_pedestrians:
                log(f"skipping {spec.key}: {skip_pedestrians}")
                continue
            if spec.data.endswith("+ethucy") and not Path(ethucy).is_file():
                log(f"skipping {spec.key}: {ethucy} not found")
                continue
            for seed in range(budget.seeds):
                tasks.setdefault((spec.key, seed), (spec, seed))
    t_train = time.perf_counter()
    train_all(list(tasks.values()), data, out, budget, resume, jobs, log)
    timings["training_wall"] = time.perf_counter() - t_train

    def rows_for(items: list[RunSpec]) -> dict[str, Row]:
        rows = {}
        for spec in items:
            if spec.data.startswith("pedestrian") and not have_pedestrians:
                continue
            if spec.data.endswith("+ethucy") and not Path(ethucy).is_file():
                continue
            folders = [run_one(spec, s, data, out, budget, True, log) for s in range(budget.seeds)]
            timings[spec.key] = sum(json.loads((f / "log.json").read_text())["seconds"] for f in folders)
            rows[spec.label] = load_row(folders, spec.label)
        return rows

    results: dict[str, Any] = {
        "budget": {
            "epochs": budget.epochs,
            "patience": budget.patience,
            "seeds": budget.seeds,
            "max_train_windows": budget.max_train_windows,
            "n_boot": budget.n_boot,
        }
    }
    sections: list[str] = []
    counts: dict[str, Any] = {}

    def count(key: str) -> str:
        sets = data.get(key)
        counts[key] = {k: {"windows": len(w), "tracks": w.n_tracks} for k, w in sets.items()}
        return ", ".join(f"{k} {len(w)} windows / {w.n_tracks} tracks" for k, w in sets.items())

    for name in chosen:
        t0 = time.perf_counter()
        if name == "table1":
            base = run_baselines(data, "vehicle4", out)
            rows = {k: load_row([p], k) for k, p in base.items()}
            vehicle_specs = [s for s in specs["table1"] if s.data.startswith("vehicle")]
            rows.update(rows_for(vehicle_specs))
            ped_rows: dict[str, Row] = {}
            if have_pedestrians:
                pbase = run_baselines(data, "pedestrian4", out)
                ped_rows = {"CV": load_row([pbase["CV"]], "CV")}
                ped_rows.update(rows_for([s for s in specs["table1"] if s.data.startswith("pedestrian")]))
            test = data.get("vehicle4")["test"]
            names = sorted({test.keys[int(t)][0] for t in test.track})
            res, md = table1(rows, ped_rows, budget.n_boot, names)
            res["windows"] = {"vehicle4": count("vehicle4")}
            if have_pedestrians:
                res["windows"]["pedestrian4"] = count("pedestrian4")
            md += (
                f"\nWindows: vehicles {res['windows']['vehicle4']}"
                + (f"; pedestrians {res['windows']['pedestrian4']}" if have_pedestrians else "")
                + ".\n"
            )
        elif name == "table2":
            base = run_baselines(data, "vehicle8", out)
            rows = {"CV": load_row([base["CV"]], "CV")}
            rows.update(rows_for(specs["table2"]))
            c = count("vehicle8")
            res, md = table_de(
                rows,
                (4.0, 8.0),
                PAPER["table2"],
                "Table II — 8 s vehicles, tested on the validation scenes",
                budget.n_boot,
                counts="The committed test scenes hold no track of 9 s, so this table is tested on the "
                "validation scenes (unseen in training and selection) and selects on 20 % of the training "
                f"scene groups. Windows (1 s history + 8 s): {c}.\n\n",
                pairs=(("WP", "CV"), ("P1", "CV"), ("P2", "CV"), ("P3", "CV"), ("P4", "CV"), ("P2", "WP")),
            )
            res["windows"] = counts["vehicle8"]
        elif name == "table3":
            base = run_baselines(data, "vehicle4", out)
            rows = {"CV": load_row([base["CV"]], "CV")}
            rows.update(rows_for(specs["table3"]))
            res, md = table_de(
                rows,
                (2.0, 4.0),
                PAPER["table3"],
                "Table III — single mode, smooth-L1",
                budget.n_boot,
                pairs=(("WP", "CV"), ("P2", "CV"), ("P2", "WP")),
            )
        elif name == "table4":
            base = run_baselines(data, "vehicle4", out)
            rows = {"CV": load_row([base["CV"]], "CV")}
            rows.update(rows_for(specs["table4"]))
            first = next(iter(rows.values()))
            mask = first.extras["speed0"] > SPARSE_MIN_SPEED
            res, md = table_de(
                rows,
                (1.0, 2.0, 3.0, 4.0),
                PAPER["table4"],
                "Table IV — supervision at 0, 2, 4 s only (WP linearly interpolated at 1 and 3 s)",
                budget.n_boot,
                mask=mask,
                pairs=(("WP", "CV"), ("P2", "CV"), ("P2", "WP")),
                counts=f"Actors faster than {SPARSE_MIN_SPEED} m/s at t0: {int(mask.sum())} test "
                "windows.\n\n",
            )
        elif name == "ethucy":
            from polycheck_model.ethucy import run_ethucy

            if not Path(ethucy).is_file():
                log(f"skipping ethucy: {ethucy} not found")
                res, md = {"skipped": f"{ethucy} not found"}, f"### ETH/UCY\n\nSkipped: {ethucy} not found.\n"
            else:
                res = run_ethucy(
                    Path(ethucy),
                    figures / "ethucy",
                    jobs=jobs,
                    epochs=budget.epochs["pedestrian4"],
                    patience=budget.patience,
                    resume=resume,
                    n_boot=budget.n_boot,
                    log=log,
                    runs=out / "runs" / "ethucy",
                )
                md = (figures / "ethucy" / "tables.md").read_text()
        elif name == "figure5":
            rows = rows_for(specs["figure5"])
            res, md = figure5(rows, figures / "figure5_calibration.png", budget.n_boot)
        else:
            rows = rows_for(specs["figure6"])
            fitted = fitted_label_realism(data.get("vehicle4")["test"], 4.0)
            res, md = figure6(rows, figures / "figure6_realism.png", budget.n_boot, fitted)
        timings[f"experiment_{name}"] = time.perf_counter() - t0
        results[name] = res
        sections.append(md)
        log(f"{name} done in {time.perf_counter() - t0:.0f} s")
    results["seconds"] = time.perf_counter() - started
    results["resumed"] = resume
    results["training_cpu_minutes"] = (
        sum(v for k, v in timings.items() if not k.startswith("experiment_") and k != "training_wall") / 60.0
    )
    results["timings_s"] = timings
    results["window_counts"] = counts
    (figures / "results.json").write_text(json.dumps(results, indent=1, default=float, allow_nan=True) + "\n")
    header = (
        f"# polycheck model experiments (generated by `polycheck experiments`)\n\n"
        f"Cells: mean over test windows [95 % bootstrap interval over test tracks] {{95 % bootstrap interval "
        f"over test scenes; {{—}}: fewer than {MIN_SCENES} scenes}} ±seed standard deviation "
        f"({budget.seeds} seed(s)). Budget: max epochs {budget.epochs}, patience {budget.patience}. "
        f"This invocation took {results['seconds'] / 60:.1f} min"
        f"{' (resumed: finished runs reused)' if resume else ''}; the runs' own training time sums to "
        f"{results['training_cpu_minutes']:.0f} CPU-minutes (one thread each).\n\n"
    )
    (figures / "tables.md").write_text(header + "\n".join(sections))
    return results
