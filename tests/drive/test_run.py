"""DRIVE_DIR: resumable after a kill, one model per folder, failures recorded, the report."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from stylevla import folders
from stylevla.drive.loop import DriveConfig
from stylevla.drive.run import (
    EPISODES_NAME,
    FAILURES_NAME,
    DriveError,
    drive,
    read_episodes,
)
from stylevla.styles import STYLES

QUICK = DriveConfig(animate=False, max_seconds=4.0)


def test_a_killed_drive_resumes_without_redoing_finished_episodes(straight_road, tmp_path):
    road = straight_road("road.xml", with_obstacle=False)
    out = tmp_path / "drive"
    cmd = [
        sys.executable, "-m", "stylevla", "drive", str(road), "--model",
        "baseline:constant-velocity", "--styles", "all", "--out", str(out), "--workers", "0",
        "--no-animations", "--max-seconds", "4",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    path = out / EPISODES_NAME
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if path.is_file() and len(path.read_text().splitlines()) >= 2:
            break
        assert proc.poll() is None, proc.stdout.read().decode()
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    before = {r["id"]: r for r in read_episodes(out)}
    assert 2 <= len(before) < len(STYLES)
    announced = []
    summary = drive(
        [str(road)],
        "baseline:constant-velocity",
        out,
        QUICK,
        workers=1,
        on_progress=lambda line, i, n: announced.append(n) if line is None else None,
    )
    after = {r["id"]: r for r in read_episodes(out)}
    assert summary.skipped_existing == len(before) and summary.driven == len(STYLES) - len(before)
    assert announced == [len(STYLES) - len(before)]
    assert set(after) == {f"ZAM_Test-1_1_T-1__200__{s}" for s in STYLES}
    assert all(after[i] == before[i] for i in before)  # the finished lines are untouched
    lines = path.read_text().splitlines()
    assert len(lines) == len(STYLES)  # no episode was driven twice
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["overall"]["episodes"] == len(STYLES)
    assert folders.is_kind(out, folders.DRIVE) and not folders.is_kind(out, folders.EVAL_RUN)


def test_a_drive_dir_belongs_to_one_model_and_one_configuration(straight_road, tmp_path):
    road = straight_road("road.xml", with_obstacle=False)
    out = tmp_path / "drive"
    drive([str(road)], "baseline:ctra", out, QUICK, styles=("sporty",), workers=0)
    with pytest.raises(DriveError, match="holds episodes of 'baseline:ctra'"):
        drive([str(road)], "baseline:constant-velocity", out, QUICK, workers=0)
    with pytest.raises(DriveError, match="other settings"):
        drive([str(road)], "baseline:ctra", out, DriveConfig(animate=False), workers=0)
    with pytest.raises(DriveError, match="logged planner futures"):
        drive([str(road)], "baseline:oracle", tmp_path / "other", QUICK, workers=0)
    with pytest.raises(DriveError, match="planner:commanded or planner:STYLE"):
        drive([str(road)], "planner:fast", tmp_path / "other", QUICK, workers=0)
    assert not (tmp_path / "other").exists()


def test_files_that_cannot_be_driven_are_recorded_and_the_batch_goes_on(straight_road, tmp_path):
    good = straight_road("good.xml", with_obstacle=False)
    broken = tmp_path / "broken.xml"
    broken.write_text("<commonRoad><lanelet")
    unreachable = straight_road("far.xml", with_obstacle=False, disconnected_goal=True)
    out = tmp_path / "drive"
    summary = drive(
        [str(good), str(broken), str(unreachable)],
        "baseline:ctra",
        out,
        QUICK,
        styles=("comfort",),
        workers=0,
    )
    assert summary.driven == 1 and [r["style"] for r in read_episodes(out)] == ["comfort"]
    reasons = [json.loads(line) for line in (out / FAILURES_NAME).read_text().splitlines()]
    text = " ".join(r["reason"] for r in reasons)
    assert "cannot read CommonRoad XML" in text and "no route to the goal" in text


def test_a_planner_run_is_the_reference_of_other_runs(straight_road, tmp_path):
    road = str(straight_road("road.xml"))
    one = ("sporty",)
    drive([road], "planner:commanded", tmp_path / "planner", QUICK, styles=one, workers=0)
    drive([road], "baseline:ctra", tmp_path / "own", QUICK, styles=one, workers=0)
    drive(
        [road],
        "baseline:ctra",
        tmp_path / "shared",
        QUICK,
        styles=one,
        workers=0,
        reference_dir=tmp_path / "planner",
    )
    own, shared = read_episodes(tmp_path / "own")[0], read_episodes(tmp_path / "shared")[0]
    assert shared["reference"].pop("from") == str(tmp_path / "planner")
    assert own["reference"] == shared["reference"]  # read back = driven again
    assert own["metrics"]["progress_ratio"] == shared["metrics"]["progress_ratio"]
    with pytest.raises(DriveError, match="not a planner:commanded drive run"):
        drive([road], "baseline:ctra", tmp_path / "x", QUICK, reference_dir=tmp_path / "own")
    with pytest.raises(DriveError, match="other settings"):
        drive(
            [road],
            "baseline:ctra",
            tmp_path / "x",
            DriveConfig(max_seconds=5.0),
            reference_dir=tmp_path / "planner",
        )


def test_a_compact_model_drives_only_in_the_view_it_was_trained_on(straight_road, tmp_path):
    """The shipped model asked to drive in the other view stops before any episode, by name."""
    from stylevla.compact.pretrained import pretrained_dir
    from stylevla.compact.train import load_model_view

    road = straight_road("road.xml", with_obstacle=False)
    trained = load_model_view(pretrained_dir())
    assert trained in ("bev", "fpv")
    other = "fpv" if trained == "bev" else "bev"
    out = tmp_path / "drive"
    config = DriveConfig(animate=False, max_seconds=4.0, view=other)
    with pytest.raises(DriveError, match=f"trained on {trained.upper()} frames but --view"):
        drive([str(road)], "compact:pretrained", out, config, styles=("comfort",), workers=0)
    assert not (out / EPISODES_NAME).exists()


def test_a_planner_that_predicts_at_constant_velocity_is_scored_against_the_log_planner(
    straight_road, tmp_path
):
    road = str(straight_road("road.xml"))
    one = ("default",)
    cv = DriveConfig(animate=False, max_seconds=4.0, planner_prediction="constant-velocity")
    drive([road], "planner:commanded", tmp_path / "log", QUICK, styles=one, workers=0)
    drive([road], "planner:commanded", tmp_path / "cv", cv, styles=one, workers=0)
    log, own = read_episodes(tmp_path / "log")[0], read_episodes(tmp_path / "cv")[0]
    assert own["reference"] == log["reference"]  # the reference knows the log
    meta = json.loads((tmp_path / "cv" / "drive_meta.json").read_text())
    assert meta["config"]["planner_prediction"] == "constant-velocity"
    report = (tmp_path / "cv" / "report.md").read_text()
    assert "foresees the others by constant-velocity (headway 1.0 s)" in report
    assert "foresees" not in (tmp_path / "log" / "report.md").read_text()
    assert "planner_prediction" not in QUICK.to_json()  # older runs resume unchanged
    with pytest.raises(DriveError, match="other settings"):
        drive([road], "planner:commanded", tmp_path / "log", cv, styles=one, workers=0)


def test_planner_prediction_is_refused_for_models_that_are_not_the_planner(straight_road):
    from click.testing import CliRunner

    from stylevla.cli import main

    result = CliRunner().invoke(
        main,
        ["drive", str(straight_road("road.xml")), "--model", "baseline:ctra", "--out", "x",
         "--planner-prediction", "constant-velocity"],
    )  # fmt: skip
    assert result.exit_code == 2 and "planner: models only" in result.output
