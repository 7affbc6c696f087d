"""``polycheck train`` → checkpoint → ``polycheck evaluate`` on the repo's sample; CLI error paths."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from polycheck_model.checkpoint import load_checkpoint

from polycheck.cli import main
from polycheck.tracks import TrackTable, write_tracks


@pytest.fixture(scope="module")
def tiny_csv(tmp_path_factory: pytest.TempPathFactory, tiny_table: TrackTable) -> Path:
    path = tmp_path_factory.mktemp("data") / "tiny.csv.gz"
    write_tracks(tiny_table, path)
    return path


def test_train_save_load_evaluate(tmp_path: Path, tiny_csv: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ckpt = tmp_path / "p2.pt"
    code = main(
        [
            "train",
            "--data",
            str(tiny_csv),
            "--out",
            str(ckpt),
            "--head",
            "poly",
            "--degree",
            "2",
            "--epochs",
            "2",
            "--hidden",
            "32",
            "--modes",
            "3",
            "--quiet",
            "--seed",
            "1",
        ]
    )
    assert code == 0, capsys.readouterr().err
    network, meta = load_checkpoint(ckpt)
    assert network.config.degree == 2 and network.config.modes == 3 and meta["train"]["seed"] == 1
    assert "val_de_4s" in meta
    out = tmp_path / "eval"
    code = main(
        [
            "evaluate",
            "--checkpoint",
            str(ckpt),
            "--data",
            str(tiny_csv),
            "--out",
            str(out),
            "--split",
            "test",
            "--bootstrap",
            "50",
        ]
    )
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["metrics"]["windows"] > 0
    de4, low, high = metrics["metrics"]["de_4s"]
    assert 0 < low <= de4 <= high
    assert (out / "metrics.png").stat().st_size > 1000
    assert "de_4s" in metrics["constant_velocity"]


def test_train_sparse_supervision_and_km(tmp_path: Path, tiny_csv: Path) -> None:
    assert (
        main(
            [
                "train",
                "--data",
                str(tiny_csv),
                "--out",
                str(tmp_path / "wp.pt"),
                "--head",
                "wp",
                "--supervision-times",
                "0,2,4",
                "--epochs",
                "1",
                "--hidden",
                "16",
                "--quiet",
            ]
        )
        == 0
    )
    network, _ = load_checkpoint(tmp_path / "wp.pt")
    assert network.config.knots() == [0.0, 2.0, 4.0]
    assert (
        main(
            [
                "train",
                "--data",
                str(tiny_csv),
                "--out",
                str(tmp_path / "km.pt"),
                "--head",
                "km",
                "--epochs",
                "1",
                "--hidden",
                "16",
                "--modes",
                "1",
                "--quiet",
                "--max-windows",
                "64",
            ]
        )
        == 0
    )


def test_cli_errors(tmp_path: Path, tiny_csv: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00" * 64)
    assert main(["evaluate", "--checkpoint", str(bad), "--data", str(tiny_csv), "--out", str(tmp_path)]) == 2
    assert "corrupt or not a torch file" in capsys.readouterr().err
    broken = tmp_path / "broken.csv"
    broken.write_text("scene_id,track_id\nA/b,1\n")
    assert main(["train", "--data", str(broken), "--out", str(tmp_path / "x.pt"), "--quiet"]) == 2
    assert "broken.csv" in capsys.readouterr().err
    assert (
        main(
            [
                "train",
                "--data",
                str(tiny_csv),
                "--out",
                str(tmp_path / "x.pt"),
                "--supervision-step",
                "0.3",
                "--quiet",
            ]
        )
        == 2
    )
    assert "divisor" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--data", str(tiny_csv), "--out", "x.pt", "--supervision-times", "a,b"])


def test_experiments_quick(tmp_path: Path, tiny_csv: Path) -> None:
    torch.set_num_threads(1)
    code = main(
        [
            "experiments",
            "--out",
            str(tmp_path / "res"),
            "--runs",
            str(tmp_path / "runs"),
            "--quick",
            "--jobs",
            "1",
            "--only",
            "table3",
            "table4",
            "--vehicles",
            str(tiny_csv),
            "--pedestrians",
            str(tmp_path / "none"),
        ]
    )
    assert code == 0
    tables = (tmp_path / "res" / "tables.md").read_text()
    assert "Table III" in tables and "Table IV" in tables
    results = json.loads((tmp_path / "res" / "results.json").read_text())
    assert set(results["table3"]) == {"CV", "WP", "P2", "paired_gains"}
    assert set(results["table3"]["paired_gains"]) == {"WP vs CV", "P2 vs CV", "P2 vs WP"}


def test_command_module_is_light() -> None:
    import subprocess
    import sys

    code = "import sys, polycheck_model.commands; print('torch' in sys.modules, 'matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_shipped_checkpoint_loads() -> None:
    from polycheck_model.inference import DEFAULT_CHECKPOINT, Predictor

    assert DEFAULT_CHECKPOINT.stat().st_size <= 5_000_000
    predictor = Predictor.from_checkpoint()
    assert predictor.label == "P2" and predictor.horizon_s == 4.0 and predictor.network.config.modes == 6


def test_experiments_quick_table2_protocol_and_a_missing_ethucy(tmp_path: Path) -> None:
    # Table II is tested on the validation scenes (the committed test scenes hold no 9 s track) and
    # selects on a held-out part of the training groups; ETH/UCY is skipped, with the reason, when absent
    torch.set_num_threads(1)
    code = main(
        [
            "experiments",
            "--out",
            str(tmp_path / "res"),
            "--quick",
            "--jobs",
            "1",
            "--only",
            "table2",
            "ethucy",
            "--pedestrians",
            str(tmp_path / "none"),
            "--ethucy",
            str(tmp_path / "no_ethucy.csv.gz"),
        ]
    )
    assert code == 0
    results = json.loads((tmp_path / "res" / "results.json").read_text())
    windows = results["table2"]["windows"]
    assert windows["test"]["windows"] > 0 and windows["val"]["windows"] > 0
    assert "not found" in results["ethucy"]["skipped"]
    tables = (tmp_path / "res" / "tables.md").read_text()
    assert "tested on the validation scenes" in tables and "ETH/UCY" in tables
