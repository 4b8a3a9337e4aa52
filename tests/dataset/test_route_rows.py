"""The route section's facts of a real build (two corpus files with speed limits): the target
speed is the planner's own at each instance, the route runs where the planner drove, a changed
source file loses its scenario's routes with a reason, and ``export --route`` writes and counts
them."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import shapely

from stylevla.dataset.route_rows import route_by_instance
from stylevla.dataset.store import DatasetStore
from stylevla.drive.loop import prompt_row
from stylevla.export.llava import export_dataset, read_export_meta
from stylevla.export.prompt_parse import parse_prompt
from stylevla.export.prompts import DEFAULT_TEMPLATE, ROUTE_TEMPLATE
from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig
from stylevla.scenarios.load import EgoState, load_episodes
from stylevla.scenarios.route_ahead import RouteGeometry

from .conftest import build_route_data


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, list[Path]]:
    return build_route_data(tmp_path_factory.mktemp("route_build"))


def _rows(data_dir: Path) -> list[dict]:
    cols = ["instance_id", "planning_problem_id", "frame", "ego_history", "future", "source_sha256"]
    return DatasetStore(data_dir).read_instances(columns=cols).to_pylist()


def test_the_target_speed_is_the_planners_own_at_every_instance(built):
    data_dir, files = built
    routes, failures = route_by_instance(data_dir)
    rows = _rows(data_dir)
    assert failures == {} and set(routes) == {r["instance_id"] for r in rows}
    planners = {}
    for f in files:
        for ep in load_episodes(f)[0]:
            planners[(ep.source_sha256, ep.planning_problem_id)] = FrenetStylePlanner(
                ep, PlannerConfig(occlusion=False)
            )
    speeds = set()
    for r in rows:
        planner = planners[(r["source_sha256"], r["planning_problem_id"])]
        fr = r["frame"]
        state = EgoState(0, fr["x0"], fr["y0"], fr["theta0"], r["ego_history"][-1][3], 0.0)
        assert routes[r["instance_id"]]["speed"] == pytest.approx(planner.desired_speed(state))
        speeds.add(round(routes[r["instance_id"]]["speed"], 2))
    assert 28.0 in speeds and speeds & {3.58, 15.65}  # each map's signs


def test_the_route_points_lie_where_the_planner_drove(built):
    """The planner follows its route: where the 3 s future covers 10 m, it passes within half a
    lane of the route's 10 m point (ego frame, the future from the ego's centre)."""
    data_dir, _ = built
    routes, _ = route_by_instance(data_dir)
    gaps = []
    for r in _rows(data_dir):
        fut = np.vstack([[0.0, 0.0], np.asarray(r["future"])[:6, 1:3]])
        if np.hypot(*fut[-1]) > 12.0:
            line = shapely.LineString(fut)
            gaps.append(line.distance(shapely.Point(routes[r["instance_id"]]["points"][0])))
    assert len(gaps) >= 5
    assert np.median(gaps) < 1.5


def test_a_changed_source_file_loses_its_routes_with_the_reason(built, tmp_path):
    data_dir, files = built
    copy = tmp_path / "data"
    shutil.copytree(data_dir, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    for entry in manifest["scenarios"].values():  # the second file moved and edited
        if entry["file"] == str(files[1]):
            moved = tmp_path / files[1].name
            moved.write_bytes(files[1].read_bytes() + b"\n<!-- edited -->\n")
            entry["file"] = str(moved)
    (copy / "manifest.json").write_text(json.dumps(manifest))
    routes, failures = route_by_instance(copy, workers=2)
    assert len(failures) == 1 and "changed since the build" in next(iter(failures.values()))
    n_first = sum(1 for r in _rows(copy) if r["instance_id"] in routes)
    assert 0 < n_first < len(_rows(copy))


def test_export_route_writes_the_section_and_the_loop_writes_the_same(built, tmp_path):
    data_dir, files = built
    out = tmp_path / "export"
    summary = export_dataset(data_dir, out, include_all=True, template=ROUTE_TEMPLATE)
    assert summary["settings"]["route"] and summary["counts"]["no_route"] == 0
    meta = read_export_meta(out)
    assert meta["template"]["route_header"] == "Route Ahead:" and meta["route_failures"] == {}
    sample = json.loads((out / "llava_test.json").read_text())[0]
    parsed = parse_prompt(sample["conversations"][0]["value"], ROUTE_TEMPLATE)
    assert parsed.route is not None and math.isfinite(parsed.route["speed"])
    # the paper's prompt is unchanged without --route
    plain = export_dataset(data_dir, tmp_path / "plain", include_all=True)
    assert not plain["settings"]["route"]
    text = json.loads((tmp_path / "plain" / "llava_test.json").read_text())[0]
    assert "Route Ahead" not in text["conversations"][0]["value"]
    assert parse_prompt(text["conversations"][0]["value"], DEFAULT_TEMPLATE).route is None
    # the closed loop's prompt row at an episode's start says what the export says there
    routes, _ = route_by_instance(data_dir)
    ep = load_episodes(files[0])[0][0]
    row = prompt_row(ep, ep.initial, [], 3.0, RouteGeometry(ep, 3.0))
    first = next(
        r["instance_id"]
        for r in _rows(data_dir)
        if r["source_sha256"] == ep.source_sha256 and r["instance_id"].endswith("__0000")
    )
    assert row["route"]["speed"] == pytest.approx(routes[first]["speed"])
    np.testing.assert_allclose(row["route"]["points"], routes[first]["points"], atol=1e-3)
