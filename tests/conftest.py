"""Shared test fixtures: where the repository and its data sample are."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
SAMPLE = REPO_ROOT / "data" / "sample"


@pytest.fixture(scope="session")
def SAMPLE_DIR() -> Path:
    """The repository's data sample (data/sample), shipped with the repo (not with the wheel)."""
    assert SAMPLE.is_dir(), f"{SAMPLE} is missing: run python data/make_sample.py --shared ../shared"
    return SAMPLE
