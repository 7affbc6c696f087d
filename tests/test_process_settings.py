"""``import polycheck`` changes no process-wide setting; the CLI and the service choose the OpenMP policy."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(code: str, env: dict[str, str], cwd: Path = ROOT) -> str:
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    env["PYTHONPATH"] = str(ROOT)
    return env


def test_import_and_check_leave_numba_and_the_environment_alone(tmp_path: Path) -> None:
    other = tmp_path / "other_user.py"  # another numba user in the same process, with its own cache
    other.write_text("from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n")
    out = run(
        f"""
        import os, sys, pathlib
        import numba
        before = numba.config.CACHE_DIR
        import numpy as np
        from polycheck import EgoPlans, Predictions, check
        import polycheck.kernels as kernels
        mean = np.zeros((1, 1, 4, 2)); mean[..., 0, 1] = 5.0; mean[..., 3, 0] = 1.0
        pred = Predictions(mean, [[1.0]], [[4.0, 2.0]], 2.0)
        plans = EgoPlans.from_waypoints([0.0, 2.0], [[[10.0, 0.0, 0.0], [0.0, 0.0, 0.0]]], [4.0, 2.0])
        assert check(pred, plans).collides[0]
        assert "OMP_WAIT_POLICY" not in os.environ
        assert numba.config.CACHE_DIR == before, (numba.config.CACHE_DIR, before)
        ours = pathlib.Path(kernels.cache_dir())
        assert any(ours.rglob("*.nbi")), ours
        sys.path.insert(0, {str(tmp_path)!r})
        import other_user
        assert other_user.twice(3) == 6
        mine = [p for p in ours.rglob("*.nbi") if "other_user" in p.name]
        assert not mine, mine  # numba's own locators keep the other user's cache
        print("ok")
        """,
        clean_env(),
    )
    assert out.endswith("ok")


def test_the_cli_and_the_service_ask_for_passive_waiting() -> None:
    code = """
        import os
        from polycheck.cli import main
        main(["--version"])
        print(os.environ.get("OMP_WAIT_POLICY"))
        """
    assert run(code, clean_env()).splitlines()[-1] == "PASSIVE"
    assert run(code, {**clean_env(), "OMP_WAIT_POLICY": "ACTIVE"}).splitlines()[-1] == "ACTIVE"  # theirs wins
    service = """
        import os
        from polycheck_server.app import create_app
        create_app()
        print(os.environ.get("OMP_WAIT_POLICY"))
        """
    assert run(service, clean_env()).splitlines()[-1] == "PASSIVE"
