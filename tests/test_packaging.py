"""Every Python package of the repo is listed in pyproject.toml (a non-editable install would drop it)."""

from __future__ import annotations

from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_directory_is_installed() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    listed = set(config["packages"])
    directories = config["package-dir"]  # import name -> folder
    found = set()
    for name, folder in directories.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            parts = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join([name, *parts]))
    assert found - listed == set(), f"packages missing from pyproject.toml: {sorted(found - listed)}"
