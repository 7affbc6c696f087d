"""Shared test fixtures: where the repository and its data sample are."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
SAMPLE = REPO_ROOT / "data" / "sample"


@pytest.fixture(scope="session")
def SAMPLE_DIR() -> Path:
    """The repository's data sample (data/sample), shipped with the repo (not with the wheel)."""
    assert SAMPLE.is_dir(), f"{SAMPLE} is missing: run python data/make_sample.py --shared ../shared"
    return SAMPLE


# the Ray engine's tests need the Ray environment: tests/test_batch_ray.py runs them there
collect_ignore = [] if os.environ.get("POLYCHECK_RAY_ENV") == "1" else ["ray_env"]
