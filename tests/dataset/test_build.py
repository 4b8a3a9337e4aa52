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
    finer = BuildConfig(samples=100, velocities=10, occlusion=False)
    with pytest.raises(ValueError, match="other settings"):
        build_dataset([str(roads[0])], out, finer, workers=0)


def test_a_square_grid_build_records_no_grid_keys_and_bad_counts_are_refused():
    assert "velocities" not in FAST.to_json() and "end_times" not in FAST.to_json()
    finer = BuildConfig(samples=1680, velocities=30, end_times=7).to_json()
    assert (finer["velocities"], finer["end_times"]) == (30, 7)
    with pytest.raises(ValueError, match="velocities must be >= 2"):
        BuildConfig(velocities=1)
    with pytest.raises(ValueError, match="end_times must be >= 2"):
        BuildConfig(end_times=1)


def test_a_prediction_build_records_it_and_plans_with_it():
    assert "prediction" not in FAST.to_json()  # a log build's manifest is the same as before
    cv = BuildConfig(prediction="constant-velocity")
    assert cv.to_json()["prediction"] == "constant-velocity"
    assert cv.planner_config().prediction == "constant-velocity"
    with pytest.raises(ValueError, match="unknown prediction"):
        BuildConfig(prediction="oracle")


def test_the_build_plans_with_its_sampling_grid():
    grid = BuildConfig(samples=1680, velocities=30, end_times=7).planner_config().grid_sizes()
    assert grid == (7, 30, 8) and FAST.planner_config().grid_sizes() == (4, 5, 5)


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


# ------------------------------------------------------------------ planned once
def test_content_identical_and_same_id_files_are_planned_once(tmp_path, roads):
    inputs = tmp_path / "in"
    inputs.mkdir()
    original = roads[1].read_text()
    (inputs / "a_copy.xml").write_text(roads[0].read_text())  # same bytes, other name
    # the same scenario id as roads[1] with other content: first a broken one (sorted first),
    # then a valid one; the valid one is planned after the broken one failed, roads[1] never
    start = original.index("<planningProblem")
    end = original.rindex("</planningProblem>") + len("</planningProblem>")
    (inputs / "b_broken.xml").write_text(original[:start] + original[end:])
    (inputs / "c_other.xml").write_text(original + "<!-- an edited copy -->\n")
    out = tmp_path / "data"
    # roads[0] named twice is one input, not a duplicate
    specs = [str(roads[0]), str(inputs), str(roads[1]), str(roads[0])]
    summary = build_dataset(specs, out, FAST, workers=0)
    reasons = dict(summary.failed)
    assert reasons[str(inputs / "a_copy.xml")] == (
        f"duplicate: same content as {roads[0]} (planned once)"
    )
    assert "no planning problem" in reasons[str(inputs / "b_broken.xml")]
    assert reasons[str(roads[1])] == (
        f"duplicate: scenario id ZAM_Test-2_1_T-1 already in {inputs / 'c_other.xml'}"
    )
    assert summary.done == 2 and len(summary.failed) == 3
    table = DatasetStore(out).read_instances(columns=["instance_id", "scenario_id"])
    ids = table["instance_id"].to_pylist()
    assert len(ids) == len(set(ids)) > 0
    assert set(table["scenario_id"].to_pylist()) == {"ZAM_Test-1_1_T-1", "ZAM_Test-2_1_T-1"}
    # a rerun in another order plans nothing again: the manifest knows both contents and ids
    again = build_dataset([str(inputs / "a_copy.xml"), str(roads[1])], out, FAST, workers=0)
    assert again.done == 0 and len(again.failed) == 2
    assert DatasetStore(out).read_instances(columns=["instance_id"]).num_rows == len(ids)


def test_a_folder_of_an_older_build_version_is_rebuilt_not_mixed(tmp_path, roads):
    from stylevla.dataset.build import BUILD_VERSION

    fresh, old = tmp_path / "fresh", tmp_path / "old"
    build_dataset([str(roads[0])], fresh, FAST, workers=0)
    build_dataset([str(roads[0]), str(roads[2])], old, FAST, workers=0)
    manifest = json.loads((old / "manifest.json").read_text())
    assert manifest["build_version"] == BUILD_VERSION
    del manifest["build_version"]  # what a folder of the first version holds
    (old / "manifest.json").write_text(json.dumps(manifest))
    summary = build_dataset([str(roads[0])], old, FAST, workers=0)
    assert summary.rebuilt == (1, 2) and summary.done == 1 and summary.skipped_existing == 0
    assert _shard_bytes(old) == _shard_bytes(fresh)  # roads[2]'s old shard is gone, not mixed
    assert json.loads((old / "manifest.json").read_text())["build_version"] == BUILD_VERSION


# ------------------------------------------------------------------ limits
def test_a_file_with_an_absurd_coordinate_is_skipped_at_load_and_the_batch_finishes(
    tmp_path, roads
):
    text = roads[3].read_text()
    j = text.index("<x>", text.index("<leftBound>"))
    bad = tmp_path / "far.xml"
    bad.write_text(text[: j + 3] + "1e300" + text[text.index("</x>", j) :])
    t0 = time.monotonic()
    summary = build_dataset([str(bad), str(roads[0])], tmp_path / "data", FAST, workers=0)
    assert time.monotonic() - t0 < 60
    assert summary.done == 1
    assert summary.failed == [(str(bad), "lanelet 1: coordinate 1e+300 m is beyond ±1e+07 m")]


def test_a_scenario_over_a_limit_is_killed_recorded_and_the_batch_finishes(tmp_path, roads):
    slow = write_straight_road(tmp_path / "slow.xml", n_problems=40)  # ~20 s of planning
    slow.write_text(slow.read_text().replace("ZAM_Test-1_1_T-1", "ZAM_Slow-1_1_T-1"))
    out = tmp_path / "data"
    t0 = time.monotonic()
    summary = build_dataset(
        [str(slow), str(roads[0])], out, FAST, workers=1, time_limit_s=6.0, memory_cap_gib=None
    )
    assert time.monotonic() - t0 < 60
    assert summary.done == 1
    assert summary.failed == [(str(slow), "killed: exceeded the time limit of 6 s per scenario")]
    store = DatasetStore(out)
    assert {f["file"]: f["reason"] for f in store.load_failures()} == dict(summary.failed)
    assert len(list(store.iter_shards())) == 1
    assert not [p for p in (out / "instances").iterdir() if p.name.startswith(".")]

    capped = build_dataset(
        [str(roads[1])], tmp_path / "capped", FAST, workers=1, memory_cap_gib=0.05
    )
    assert capped.done == 0 and len(capped.failed) == 1
    assert "exceeded the cap of 51 MiB" in capped.failed[0][1]


# ------------------------------------------------------------------ command line
def _children(pid: int) -> list[int]:
    """Pids of the processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _running(pid: int) -> bool:
    try:
        return (
            not (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].startswith(" Z")
        )
    except OSError:
        return False


def _recorded_exactly(out: Path) -> None:
    """Every shard on disk is recorded as done, nothing half-written is left."""
    manifest = json.loads((out / "manifest.json").read_text())
    done = {k for k, e in manifest["scenarios"].items() if e["status"] == "done"}
    shards = {p.name[: -len(".parquet")] for p in (out / "instances").glob("*.parquet")}
    assert shards <= done
    assert not [p.name for p in (out / "instances").iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("spec", ["/nonexistent_dir", "synthetic:abc", "notes.txt", "empty_dir"])
def test_unusable_arguments_exit_non_zero_with_one_line_and_create_nothing(tmp_path, spec):
    out = tmp_path / "data"
    if spec == "notes.txt":
        spec = str(tmp_path / spec)
        Path(spec).write_text("not a scenario\n")
    elif spec == "empty_dir":
        spec = str(tmp_path / spec)
        Path(spec).mkdir()
    res = subprocess.run(_cli(spec, "--out", str(out)), capture_output=True, text=True)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: no usable scenarios")
    assert spec in lines[0] and "🔤" not in res.stderr + res.stdout
    assert not out.exists()


def test_skip_lines_print_names_verbatim_and_generation_shows_progress(tmp_path):
    out = tmp_path / "data"
    res = subprocess.run(
        _cli(
            "synthetic:abc",
            "synthetic:2:4",
            "--out",
            str(out),
            "--samples",
            "16",
            "--no-occlusion",
            "--workers",
            "2",
            "--styles",
            "default",
            "--limit",
            "1",
        ),
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert "skipped synthetic:abc: expected synthetic:N[:SEED]" in res.stdout
    assert "🔤" not in res.stdout
    gen = [line for line in res.stdout.splitlines() if line.startswith("synthetic")]
    assert gen and "2/2" in gen[-1]
    assert len(list((out / "synthetic").glob("*.xml"))) == 2


def test_generation_reports_each_file_before_planning_starts(tmp_path):
    events: list[tuple] = []
    build_dataset(
        ["synthetic:3:9"],
        tmp_path / "data",
        BuildConfig(samples=16, occlusion=False, styles=("default",)),
        workers=2,
        limit=1,
        on_generated=lambda i, n: events.append(("generated", i, n)),
        on_progress=lambda o, i, n: events.append(("planned", i, n)),
    )
    assert events[:4] == [
        ("generated", 1, 3),
        ("generated", 2, 3),
        ("generated", 3, 3),
        ("planned", 0, 1),
    ]


def test_a_second_build_is_refused_and_sigterm_stops_the_pool_cleanly(tmp_path, roads):
    files = [str(p) for p in roads]
    opts = ["--samples", "100", "--no-occlusion", "--workers", "2"]
    out = tmp_path / "data"
    proc = subprocess.Popen(
        _cli(*files, "--out", str(out), *opts),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    lock = out / ".build.lock"
    deadline = time.time() + 60
    while time.time() < deadline and not (lock.exists() and lock.read_text().strip()):
        time.sleep(0.05)
    second = subprocess.run(_cli(*files, "--out", str(out), *opts), capture_output=True, text=True)
    assert second.returncode == 1
    assert second.stderr.strip() == (
        f"error: {out} is in use by another build (pid {proc.pid}); wait for it to finish "
        "or choose another --out"
    )
    while time.time() < deadline and not list((out / "instances").glob("*.parquet")):
        time.sleep(0.05)
    workers = _children(proc.pid)
    assert workers, "the pool runs"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 128 + signal.SIGTERM
    assert "stopped by SIGTERM" in proc.stderr.read()
    time.sleep(1.0)
    assert not [p for p in workers if _running(p)], "no worker outlives the build"
    _recorded_exactly(out)
    n = len(list((out / "instances").glob("*.parquet")))
    assert 0 < n < len(files), "the stop must land mid-run"
    # the lock is free again and the rerun completes the dataset
    subprocess.run(_cli(*files, "--out", str(out), *opts), check=True, capture_output=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert sorted(e["status"] for e in manifest["scenarios"].values()) == ["done"] * len(files)


def test_sigint_stops_a_build_running_in_the_background(tmp_path, roads):
    """A non-interactive shell starts `cmd &` with SIGINT ignored; the build takes it anyway."""
    files = [str(p) for p in roads]
    out = tmp_path / "data"
    cmd = " ".join(
        _cli(*files, "--out", str(out), "--samples", "100", "--no-occlusion", "--workers", "2")
    )
    shell = subprocess.Popen(
        ["bash", "-c", f"{cmd} >/dev/null 2>&1 & echo $!; wait $!"],
        stdout=subprocess.PIPE,
        text=True,
    )
    pid = int(shell.stdout.readline())
    deadline = time.time() + 60
    while time.time() < deadline and not list((out / "instances").glob("*.parquet")):
        time.sleep(0.05)
    workers = _children(pid)
    os.kill(pid, signal.SIGINT)
    assert shell.wait(timeout=30) == 128 + signal.SIGINT
    time.sleep(1.0)
    assert workers and not [p for p in workers if _running(p)]
    _recorded_exactly(out)
    assert 0 < len(list((out / "instances").glob("*.parquet"))) < len(files)


def test_render_refuses_a_folder_a_build_is_writing(tmp_path, roads):
    """render and build both rewrite the shards: a render while a build holds the folder stops
    with one line (exit 1) and writes nothing (it overwrote the build's frame paths before)."""
    from stylevla.dataset.build import BuildConfig, build_dataset
    from stylevla.dataset.store import BUILD_LOCK_NAME, build_lock

    out = tmp_path / "data"
    build_dataset([str(roads[0])], out, BuildConfig(samples=100, occlusion=False), workers=0)
    with build_lock(out):  # as a running build holds it
        assert (out / BUILD_LOCK_NAME).read_text().split() == [str(os.getpid()), "build"]
        render = subprocess.run(
            [sys.executable, "-m", "stylevla", "render", str(out), "--views", "bev"],
            capture_output=True,
            text=True,
        )
    assert render.returncode == 1, render.stderr
    assert render.stderr.strip() == (
        f"error: {out} is in use by another build (pid {os.getpid()}); wait for it to finish "
        "or choose another --out"
    )
    assert not (out / "renders").exists()
    # once the build is gone the render runs, and holds the folder itself
    assert (
        subprocess.run(
            [
                sys.executable,
                "-m",
                "stylevla",
                "render",
                str(out),
                "--views",
                "bev",
                "--workers",
                "0",
            ],
            capture_output=True,
        ).returncode
        == 0
    )
    assert (out / "renders" / "quality.json").is_file()
