"""``stylevla build`` end to end: failures recorded, determinism, kill-and-resume, Ray."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stylevla.dataset.build import BuildConfig, build_dataset, resolve_scenarios
from stylevla.dataset.store import DatasetStore

from ..conftest import SHARED_SCENARIOS, write_straight_road

FAST = BuildConfig(samples=100, occlusion=False)


def _shard_bytes(data_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((data_dir / "instances").glob("*.parquet"))}


@pytest.fixture(scope="module")
def roads(tmp_path_factory) -> list[Path]:
    d = tmp_path_factory.mktemp("roads")
    paths = []
    for i in range(6):
        path = write_straight_road(
            d / f"road_{i}.xml", heading=0.7 * i, ego_v=8.0 + i, lanes=1 + i % 3
        )
        # one scenario id each: a dataset holds every instance id once
        path.write_text(path.read_text().replace("ZAM_Test-1_1_T-1", f"ZAM_Test-{i + 1}_1_T-1"))
        paths.append(path)
    return paths


def test_broken_and_problemless_files_are_skipped_with_reasons(tmp_path, roads):
    broken = tmp_path / "in" / "broken.xml"
    broken.parent.mkdir()
    broken.write_text("<commonRoad><lanelet")
    text = roads[0].read_text()
    start, end = (
        text.index("<planningProblem"),
        text.rindex("</planningProblem>") + len("</planningProblem>"),
    )
    empty = (text[:start] + text[end:]).replace("ZAM_Test-1_1_T-1", "ZAM_Test-2_1_T-1")
    (tmp_path / "in" / "empty.xml").write_text(empty)
    out = tmp_path / "data"
    summary = build_dataset(
        [str(tmp_path / "in"), str(roads[0]), "missing.xml"], out, FAST, workers=0
    )
    assert summary.done == 1 and summary.instances > 0
    reasons = {Path(f["file"]).name: f["reason"] for f in DatasetStore(out).load_failures()}
    assert "cannot read CommonRoad XML" in reasons["broken.xml"]
    assert "no planning problem" in reasons["empty.xml"]
    assert reasons["missing.xml"] == "no such file or folder"
    manifest = DatasetStore(out).load_manifest()
    statuses = sorted(e["status"] for e in manifest["scenarios"].values())
    assert statuses == ["done", "failed", "failed"]
    # a rerun retries the failed files, appends no duplicate reasons and replans nothing done
    again = build_dataset(
        [str(tmp_path / "in"), str(roads[0]), "missing.xml"], out, FAST, workers=0
    )
    assert again.done == 0 and again.skipped_existing == 1
    assert len(DatasetStore(out).load_failures()) == 3


def test_same_inputs_and_seed_give_identical_shards(tmp_path, roads):
    a, b = tmp_path / "a", tmp_path / "b"
    build_dataset([str(p) for p in roads[:2]], a, FAST, workers=0)
    build_dataset([str(p) for p in roads[:2]], b, FAST, workers=2)
    assert _shard_bytes(a) == _shard_bytes(b) and len(_shard_bytes(a)) == 2
    assert (a / "filter.json").read_bytes() == (b / "filter.json").read_bytes()


def test_other_settings_in_the_same_folder_are_refused(tmp_path, roads):
    out = tmp_path / "data"
    build_dataset([str(roads[0])], out, FAST, workers=0)
    with pytest.raises(ValueError, match="other settings"):
        build_dataset([str(roads[0])], out, BuildConfig(samples=200, occlusion=False), workers=0)


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "stylevla", "build", *args]


def test_kill_and_resume_gives_the_same_shards_as_a_clean_run(tmp_path, roads):
    files = [str(p) for p in roads] + [str(p) for p in SHARED_SCENARIOS]
    opts = ["--samples", "100", "--no-occlusion", "--workers", "1"]
    clean = tmp_path / "clean"
    subprocess.run(_cli(*files, "--out", str(clean), *opts), check=True, capture_output=True)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        _cli(*files, "--out", str(killed), *opts),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(list((killed / "instances").glob("*.parquet"))) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = _shard_bytes(killed)
    assert 0 < len(partial) < len(files), "the kill must land mid-run"
    assert not list((killed / "instances").glob(".*")), "no temporary shard may survive"
    subprocess.run(_cli(*files, "--out", str(killed), *opts), check=True, capture_output=True)
    assert _shard_bytes(killed) == _shard_bytes(clean)
    manifest = json.loads((killed / "manifest.json").read_text())
    assert all(e["status"] == "done" for e in manifest["scenarios"].values())


def test_ray_executor_with_two_workers_matches_the_local_pool(tmp_path, roads):
    pytest.importorskip("ray")
    local, ray_dir = tmp_path / "local", tmp_path / "ray"
    files = [str(p) for p in roads[:3]]
    build_dataset(files, local, FAST, workers=0)
    summary = build_dataset(files, ray_dir, FAST, workers=2, executor="ray")
    assert summary.done == 3
    assert _shard_bytes(ray_dir) == _shard_bytes(local)


def test_resolve_expands_folders_and_bundled(tmp_path, roads):
    tasks, problems = resolve_scenarios([str(roads[0].parent), "bundled"], tmp_path)
    assert len(tasks) == len(roads) + len(SHARED_SCENARIOS) and not problems
    assert len({t.key for t in tasks}) == len(tasks)
