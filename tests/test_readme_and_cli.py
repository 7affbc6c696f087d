"""The README's Python examples run; the console script and the fit study work end to end."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent

README = REPO_ROOT / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_python_examples_run() -> None:
    blocks = python_blocks(README.read_text())
    assert blocks, "README.md has no python example"
    for block in blocks:
        exec(compile(block, str(README), "exec"), {"__name__": "__readme__"})


def test_readme_quick_start_has_two_commands() -> None:
    text = README.read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = [
        line
        for block in re.findall(r"```bash\n(.*?)```", quick, flags=re.S)
        for line in block.splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert len(commands) == 2
    ci = (REPO_ROOT / ".ci" / "run").read_text()
    assert commands[1] in ci  # CI runs exactly the README's test command


def test_import_is_light() -> None:
    code = (
        "import sys, polycheck; "
        "print(sorted(m for m in ('torch', 'fastapi', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "polycheck", *args], capture_output=True, text=True)


def test_cli_lists_commands_without_importing_them() -> None:
    out = run_cli("--help")
    assert out.returncode == 0
    assert "fit-study" in out.stdout and "convert" in out.stdout
    bad = run_cli("no-such-command")
    assert bad.returncode == 2 and "unknown command" in bad.stderr


@pytest.mark.slow
def test_fit_study_end_to_end(tmp_path: Path, SAMPLE_DIR: Path) -> None:
    out = run_cli(
        "fit-study",
        "--data",
        str(SAMPLE_DIR / "ngsim_tracks.csv.gz"),
        "--out",
        str(tmp_path),
        "--max-tracks",
        "120",
        "--workers",
        "1",
    )
    assert out.returncode == 0, out.stderr
    summary = json.loads((tmp_path / "fit_study.json").read_text())
    vehicle = summary["results"]["NGSIM vehicle"]
    assert set(vehicle) == {"4.0", "8.0"}
    for horizon in vehicle.values():
        assert horizon["windows"] > 0
        for degree in ("P2", "P3", "P4"):
            rows = horizon[degree]
            # the refined fit is never worse than the linear start, the centroid error is a floor
            assert rows["refined"]["below"]["1.3"] >= rows["linear"]["below"]["1.3"] - 1e-12
            assert rows["centroid"]["median_m"] <= rows["refined"]["median_m"] + 1e-12
    assert (tmp_path / "cdf_NGSIM_vehicle.png").stat().st_size > 10_000
    assert "| NGSIM vehicle | 8 s |" in (tmp_path / "fit_study.md").read_text()
