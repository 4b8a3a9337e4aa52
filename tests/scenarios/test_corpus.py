"""Real corpus files (tests/data/corpus): every source, format and time step loads and plans, and
each file-specific fix of the loader holds on the file that needed it."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest
import shapely

from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig
from stylevla.scenarios.load import (
    STEP_DT,
    ScenarioError,
    load_episodes,
    read_file,
    speed_ratio,
    with_inferred_adjacency,
)
from stylevla.scenarios.origin import TRAFFIC_SOURCES, traffic_source

CORPUS = Path(__file__).parents[1] / "data" / "corpus"
MANIFEST = {r["file"]: r for r in csv.DictReader((CORPUS / "manifest.csv").open())}
#: Files the loader rejects, with the reason (the file's fault).
REJECTED = {
    "DEU_TestIntersectionInteract-3_1_T-1.xml": "initial position lies on no lanelet, 57 m",
}
PLANNABLE = sorted(f for f in MANIFEST if f not in REJECTED)


def _path(name: str) -> Path:
    return CORPUS / name


def _load(name: str):
    return load_episodes(_path(name))


def test_the_fixtures_cover_every_source_format_and_time_step_with_their_licences():
    files = sorted(p.name for p in CORPUS.glob("*.xml"))
    assert files == sorted(MANIFEST) and len(files) <= 20
    for row in MANIFEST.values():
        assert (CORPUS / row["licence_file"]).is_file(), row["licence_file"]
    sources = {traffic_source(r["xml_source_attr"]) for r in MANIFEST.values()}
    assert sources == set(TRAFFIC_SOURCES) - {"synthetic"}
    assert {r["cr_version"] for r in MANIFEST.values()} == {"2018b", "2020a"}
    assert {round(float(r["dt"]), 3) for r in MANIFEST.values()} == {0.033, 0.04, 0.1, 0.2}


@pytest.mark.parametrize("name", PLANNABLE)
def test_every_file_loads_and_its_first_step_plans(name):
    episodes, _ = _load(name)
    assert episodes
    for ep in episodes:
        result = FrenetStylePlanner(ep, PlannerConfig()).plan(ep.initial)
        assert result.n_feasible > 0
        free = [c for c in result.choices.values() if c is not None]
        # DEU_Muc-2 is an exercise: a stopped car ahead, traffic beside and behind at once
        assert free or name == "DEU_Muc-2_1_T-1.xml"
        assert np.isfinite(ep.obstacles.x[:, ep.initial.time_step]).any() or not len(
            ep.obstacles.ids
        )


@pytest.mark.parametrize(("name", "reason"), sorted(REJECTED.items()))
def test_files_at_fault_are_rejected_with_their_reason(name, reason):
    with pytest.raises(ScenarioError, match=re.escape(reason)):
        _load(name)


@pytest.mark.parametrize(
    ("name", "stated", "read"),
    [
        ("DEU_AachenBendplatz-1_80_T-19.xml", 0.2, 0.2),
        ("DEU_AAH-2_25000_T-1.xml", 1 / 30, 0.04),  # 25 Hz inD data stated as 1/30 s
        ("CHN_SIND-852_1804_T-1879.cr.xml", 0.1, 0.5),  # positions 5x faster than the speeds
        ("DEU_LocationBLower1-1_12933_T-2954.cr.xml", 0.1, 0.2),
        ("C-DEU_MONAMerge-2_2320_T-2365.xml", 0.2, 0.2),
    ],
)
def test_time_steps_are_read_as_the_trajectories_have_them(name, stated, read):
    """Obstacles move at their recorded speeds on the 0.1 s grid, whatever the file's step."""
    scenario, _ = read_file(_path(name))
    assert float(scenario.dt) == pytest.approx(stated)
    ep = _load(name)[0][0]
    assert float(ep.scenario.dt) == pytest.approx(read)
    assert bool(ep.notes) == (abs(read - stated) > 1e-9)
    ratios = []
    t = ep.obstacles
    for k in np.flatnonzero(~t.static):
        ok = np.isfinite(t.x[k])
        x, y, v = t.x[k, ok], t.y[k, ok], t.v[k, ok]
        moving = v[:-1] > 1.0
        if moving.sum() >= 5:
            step = np.hypot(np.diff(x), np.diff(y))[moving] / STEP_DT
            ratios.append(np.median(step / v[:-1][moving]))
    assert ratios and np.median(ratios) == pytest.approx(1.0, abs=0.06)


def test_speed_ratio_of_a_consistent_file_is_one():
    scenario, _ = read_file(_path("GRC_Perama-2_1_T-1.xml"))
    found = speed_ratio(scenario)
    assert found is None or found[0] == pytest.approx(1.0, abs=0.05)


def test_routes_run_in_the_egos_direction_of_travel():
    """GRC_Perama-2: the ego stands where two lanelets of opposite directions overlap; the route
    planner's pick started backwards (frenetix: curvilinear velocity is negative)."""
    ep = _load("GRC_Perama-2_1_T-1.xml")[0][0]
    ref = ep.reference_path
    i = int(np.argmin(np.hypot(*(ref - ep.initial.xy).T)))
    d = ref[i + 1] - ref[i]
    turn = (math.atan2(d[1], d[0]) - ep.initial.heading + math.pi) % (2 * math.pi) - math.pi
    assert abs(turn) < 0.5 * math.pi


def test_an_ego_against_its_lanelet_is_rejected_and_the_files_other_problem_kept():
    episodes, failures = _load("C-DEU_B471-1_5_T-1.xml")
    assert [e.planning_problem_id for e in episodes] == [800]
    assert failures == [
        (801, "no route to the goal (no route found runs in the ego's direction of travel "
              "and passes the goal region)")
    ]  # fmt: skip


def test_a_standing_vehicles_negative_speed_is_zero():
    """SinD gives standing vehicles small negative speeds, which frenetix refuses."""
    _, problems = read_file(_path("CHN_SIND-852_1804_T-1879.cr.xml"))
    stated = [p.initial_state.velocity for p in problems.planning_problem_dict.values()]
    assert min(stated) < 0
    ep = _load("CHN_SIND-852_1804_T-1879.cr.xml")[0][0]
    assert ep.initial.v == 0.0


def test_obstacles_between_two_grid_steps_are_dropped():
    """At 0.04 s an obstacle can exist for less than 0.1 s, between two grid steps: it made the
    collision world index an empty array."""
    ep = _load("DEU_LocationALower-28_1_S-1.xml")[0][0]
    assert np.isfinite(ep.obstacles.x).any(axis=1).all()
    FrenetStylePlanner(ep, PlannerConfig(occlusion=False))


def test_a_goal_region_over_the_egos_lane_is_reached_on_it():
    """RUS_Bicycle-3: the goal rectangle covers the ego's lanelet and its (unconnected)
    neighbour; the route planner routed to the lanelet under the region's centre alone."""
    ep = _load("RUS_Bicycle-3_2_T-1.xml")[0][0]
    assert shapely.LineString(ep.reference_path).distance(ep.goal.region) == 0.0


def test_adjacency_is_inferred_from_shared_bounds_when_no_route_is_found():
    """DEU_Muc-2: two lanes share a bound without the adjacency entry; the goal is on the other."""
    scenario, _ = read_file(_path("DEU_Muc-2_1_T-1.xml"))
    assert all(
        ll.adj_right is None and ll.adj_left is None for ll in scenario.lanelet_network.lanelets
    )
    inferred = with_inferred_adjacency(scenario.lanelet_network)
    start = inferred.find_lanelet_by_id(34782)
    assert (start.adj_right, start.adj_right_same_direction) == (34784, True)
    assert scenario.lanelet_network.find_lanelet_by_id(34782).adj_right is None  # a copy
    ep = _load("DEU_Muc-2_1_T-1.xml")[0][0]
    assert shapely.LineString(ep.reference_path).distance(ep.goal.region) <= 2.0


@pytest.mark.parametrize(
    ("name", "records"),
    [
        ("C-DEU_MONAMerge-2_2320_T-2365.xml", {100620: (10620,), 100623: (10623,)}),
        ("DEU_LocationBLower1-1_12933_T-2954.cr.xml", {}),
    ],
)
def test_the_egos_own_recording_is_no_obstacle(name, records):
    """MONA's cooperative files keep each problem's ego among the obstacles, at its position:
    every candidate collided at the first step and the file gave no instance."""
    for ep in _load(name)[0]:
        assert ep.ego_record_ids == records.get(ep.planning_problem_id, ep.ego_record_ids)
        assert not set(ep.ego_record_ids) & set(ep.obstacles.ids.tolist())
        t, s = ep.obstacles, ep.initial
        present = t.present(s.time_step)
        gap = np.hypot(t.x[present, s.time_step] - s.x, t.y[present, s.time_step] - s.y)
        assert not (gap < 1.0).any()
