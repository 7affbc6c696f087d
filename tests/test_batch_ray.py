"""The Ray engine, tested in its own environment: ``pip install -e ".[ray]"`` in ``.venv-ray``.

Ray needs protobuf >= 3.20.3 and the CommonRoad peers of the dev environment pin protobuf == 3.20.2, so the
two cannot share one environment. This test builds the Ray one (reused while pyproject.toml and
constraints.txt are unchanged; about 45 s from the local wheel cache) and runs tests/ray_env/ in it
against a local 2-CPU Ray cluster, within a time bound.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ENV = REPO / ".venv-ray"
STAMP = ENV / "polycheck-stamp"


def _stamp() -> str:
    digest = hashlib.sha256()
    for name in ("pyproject.toml", "constraints.txt"):
        digest.update((REPO / name).read_bytes())
    return digest.hexdigest()


def _ray_env() -> Path:
    python = ENV / "bin" / "python"
    if python.exists() and STAMP.exists() and STAMP.read_text() == _stamp():
        return python
    subprocess.run([sys.executable, "-m", "venv", "--clear", str(ENV)], check=True, timeout=120)
    install = [str(python), "-m", "pip", "install", "-q", "-c", "constraints.txt", "-e", ".[ray]", "pytest"]
    result = subprocess.run(install, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, (
        f"installing .[ray] failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    )
    STAMP.write_text(_stamp())
    return python


def test_ray_engine_in_its_own_environment() -> None:
    python = _ray_env()
    env = {
        **os.environ,
        "RAY_USAGE_STATS_ENABLED": "0",
        "POLYCHECK_RAY_ENV": "1",
        "PYTHONPATH": str(REPO / "tests"),
    }
    cmd = [str(python), "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/ray_env"]
    result = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600, env=env)
    assert result.returncode == 0, f"tests/ray_env failed:\n{result.stdout[-6000:]}\n{result.stderr[-3000:]}"
    assert " passed" in result.stdout and "failed" not in result.stdout, result.stdout[-3000:]
