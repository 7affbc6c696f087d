"""``polycheck demo`` and ``polycheck safety-eval`` on the repository's sample, end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from polycheck import check
from polycheck.cli import main


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--plans", "120", "--cycles", "3", "--out", str(out)]) == 0
    return out


def test_demo_writes_its_files(demo_out: Path) -> None:
    for name in ("summary.json", "request.json", "scene.png", "scene.gif"):
        assert (demo_out / name).is_file(), name
    with Image.open(demo_out / "scene.png") as png:
        assert png.format == "PNG" and png.size == (2100, 690)
    with Image.open(demo_out / "scene.gif") as gif:
        assert gif.format == "GIF" and gif.n_frames == 21  # 4 s at 0.2 s steps
    summary = json.loads((demo_out / "summary.json").read_text())
    assert summary["ego"] == "128" and summary["cycles"] == 3 and len(summary["plans"]) == 120
    assert summary["actors"] >= 25 and summary["modes"] == 6
    assert summary["chosen"]["passes"] and not summary["plans"][summary["chosen"]["index"]]["collides"]
    for stage in ("predict", "sample", "check", "choose", "total"):
        assert summary["latency_ms"][stage]["p50"] > 0


def test_summary_equals_an_in_process_check_of_request_json(demo_out: Path) -> None:
    """request.json is a valid /v1/check body (parsed by the service's own schema and conversion), and
    checking it in process gives exactly the verdicts summary.json reports."""
    pytest.importorskip("polycheck_server")
    from polycheck_server import convert, schema

    body = (demo_out / "request.json").read_bytes()
    request = schema.CheckRequest.model_validate_json(body)
    inputs = convert.check_inputs(request)
    res = check(inputs.predictions, inputs.plans, **inputs.options)
    rows = json.loads((demo_out / "summary.json").read_text())["plans"]
    assert [r["id"] for r in rows] == [p.id for p in request.plans]

    def same(a: float | None, b: float) -> bool:
        return (a is None and not math.isfinite(b)) or (a is not None and a == b)

    for p, row in enumerate(rows):
        assert row["collides"] == bool(res.collides[p])
        assert same(row["first_time"], float(res.first_time[p]))
        assert same(row["probability"], float(res.probability[p]))
        assert same(row["clearance"], float(res.clearance[p]))
        actor = res.actor_ids[res.actor[p]] if res.actor[p] >= 0 else None
        assert row["actor"] == actor and row["mode"] == (int(res.mode[p]) if actor else None)


@pytest.mark.parametrize(
    "args,message",
    [
        (["--scene", "no/such/file.xml.gz"], "--scene no/such/file.xml.gz: no such file"),
        (["--t0", "99"], "t0 = 99.0 s is outside scene 'US101/USA_US101-11_1''s recording"),
        (["--ego", "nobody"], "ego 'nobody' is not a track of scene"),
        (["--scene-id", "US101/elsewhere"], "--scene-id 'US101/elsewhere': not in"),
        (["--plans", "0"], "--plans and --cycles must be >= 1"),
        (["--checkpoint", "missing.pt"], "--checkpoint missing.pt: no such file"),
    ],
)
def test_demo_bad_inputs_exit_2_with_one_line(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["demo", "--no-pictures", "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("polycheck demo: ") and message in err and "\n" not in err, err


def test_safety_eval_with_the_recorded_futures_as_prediction(tmp_path: Path) -> None:
    """Predicting with the truth itself: every truly colliding plan is flagged, no free one is (continuous);
    sampling at 10 / 2 Hz can only lose contacts, never add them."""
    sample = Path(__file__).resolve().parents[2] / "data" / "sample" / "commonroad" / "ngsim" / "US101"
    code = main(
        [
            "safety-eval",
            "--data",
            str(sample),
            "--quick",
            "--every",
            "0.5",
            "--truth-as-prediction",
            "--plans",
            "60",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    report = json.loads((tmp_path / "safety_eval.json").read_text())
    rows = report["methods"]
    assert report["cycles"] >= 3
    assert rows["poly continuous"]["recall"] == 1.0 and rows["poly continuous"]["false_alarm"] == 0.0
    assert rows["poly continuous"]["colliding"] > 0 and rows["poly continuous"]["free"] > 0
    for name in ("poly 10 Hz", "poly 2 Hz"):
        assert rows[name]["false_alarm"] == 0.0 and rows[name]["recall"] <= 1.0
    assert rows["poly 2 Hz"]["recall"] <= rows["poly 10 Hz"]["recall"]
    with Image.open(tmp_path / "safety_eval.png") as png:
        assert png.format == "PNG"
    assert np.isfinite(rows["poly continuous"]["plans_per_s"])


def test_safety_eval_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["safety-eval", "--data", str(tmp_path / "missing"), "--out", str(tmp_path)]) == 2
    assert "--data" in capsys.readouterr().err
