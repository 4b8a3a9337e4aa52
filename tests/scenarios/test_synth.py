"""Synthetic scenarios are real CommonRoad files: they load, validate, route and make sense.

Everything is checked on the files as written and read back with commonroad-io's reader, the
same path downloaded scenarios take.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import shapely
from commonroad.common.file_reader import CommonRoadFileReader
from commonroad.common.file_writer import CommonRoadFileWriter
from commonroad.common.util import Interval
from commonroad.geometry.shape import ShapeGroup
from commonroad.planning.planning_problem import PlanningProblem
from commonroad.scenario.lanelet import LineMarking
from commonroad.scenario.obstacle import ObstacleType
from commonroad.scenario.scenario import Scenario, ScenarioID
from commonroad_route_planner.reference_path_planner import ReferencePathPlanner
from commonroad_route_planner.route_planner import RoutePlanner

from stylevla.scenarios.synth import (
    EGO_LENGTH,
    EGO_WIDTH,
    SOURCE,
    STEP_DT,
    SYNTHETIC_KINDS,
    synthetic_scenario,
    write_synthetic,
)

SEED = 0
N = len(SYNTHETIC_KINDS)
VEHICLES = {ObstacleType.CAR, ObstacleType.TRUCK, ObstacleType.BUS, ObstacleType.BICYCLE}

Loaded = tuple[Path, Scenario, PlanningProblem]


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return write_synthetic(N, SEED, tmp_path_factory.mktemp("synth"))


@pytest.fixture(scope="module")
def loaded(written: list[Path]) -> list[Loaded]:
    out = []
    for path in written:
        scenario, problems = CommonRoadFileReader(str(path)).open()
        (problem,) = problems.planning_problem_dict.values()
        out.append((path, scenario, problem))
    return out


@pytest.fixture(scope="module")
def reference_paths(loaded: list[Loaded]) -> list[shapely.LineString]:
    """The ego's route as commonroad-route-planner plans it (also asserts that one exists)."""
    out = []
    for _, scenario, problem in loaded:
        routes = RoutePlanner(scenario.lanelet_network, problem).plan_routes()
        assert routes
        ref = ReferencePathPlanner(scenario.lanelet_network, problem, routes)
        out.append(shapely.LineString(ref.plan_shortest_reference_path().reference_path))
    return out


def _horizon(problem: PlanningProblem) -> int:
    return problem.goal.state_list[0].time_step.end


def _box(position: np.ndarray, orientation: float, length: float, width: float) -> shapely.Polygon:
    c, s = np.cos(orientation), np.sin(orientation)
    corners = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]]) * [length, width]
    return shapely.Polygon(position + corners @ np.array([[c, s], [-s, c]]))


def _footprints(scenario: Scenario, step: int) -> list[tuple[ObstacleType, shapely.Polygon]]:
    out = []
    for obstacle in scenario.obstacles:
        state = obstacle.state_at_time(step)
        if state is not None:
            shape = obstacle.obstacle_shape
            box = _box(state.position, state.orientation, shape.length, shape.width)
            out.append((obstacle.obstacle_type, box))
    return out


def _goal_polygon(problem: PlanningProblem) -> shapely.Polygon:
    position = problem.goal.state_list[0].position
    shape = position.shapes[0] if isinstance(position, ShapeGroup) else position
    return shape.shapely_object


def test_files_are_valid_commonroad_and_round_trip(loaded: list[Loaded]) -> None:
    for path, scenario, problem in loaded:
        assert CommonRoadFileWriter.check_validity_of_commonroad_file(path.read_bytes())
        assert path.name == f"{scenario.scenario_id}.xml"
        assert str(ScenarioID.from_benchmark_id(path.stem, "2020a")) == path.stem
        assert scenario.scenario_id.country_id == "ZAM"
        assert scenario.dt == pytest.approx(STEP_DT)
        assert scenario.source == SOURCE
        assert scenario.lanelet_network.lanelets and scenario.dynamic_obstacles
        assert problem.initial_state.time_step == 0


def test_in_memory_scenario_matches_the_file(loaded: list[Loaded]) -> None:
    scenario, problems = synthetic_scenario(1, SEED)
    _, read, _ = loaded[1]
    assert scenario.scenario_id == read.scenario_id
    assert len(scenario.obstacles) == len(read.obstacles)
    assert len(problems.planning_problem_dict) == 1
    with pytest.raises(ValueError):
        synthetic_scenario(-1, SEED)


def test_every_kind_appears_in_order(loaded: list[Loaded]) -> None:
    names = [scenario.scenario_id.map_name for _, scenario, _ in loaded]
    expected = ["Synth" + kind.title().replace("_", "") for kind in SYNTHETIC_KINDS]
    assert names == expected


def test_same_seed_gives_identical_bytes_and_existing_files_are_kept(
    written: list[Path], tmp_path: Path
) -> None:
    again = write_synthetic(N, SEED, tmp_path)
    assert [p.name for p in again] == [p.name for p in written]
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(again, written, strict=True))
    inodes = [os.stat(p).st_ino for p in written]
    write_synthetic(N, SEED, written[0].parent)
    assert [os.stat(p).st_ino for p in written] == inodes  # identical files are not rewritten


def test_different_seeds_give_different_traffic(loaded: list[Loaded], tmp_path: Path) -> None:
    other = write_synthetic(2, SEED + 1, tmp_path)
    for path, (_, scenario, _) in zip(other, loaded, strict=False):
        read, _ = CommonRoadFileReader(str(path)).open()
        assert read.scenario_id != scenario.scenario_id

        def starts(s: Scenario) -> list:
            return sorted(
                np.round(o.initial_state.position, 1).tolist() for o in s.dynamic_obstacles
            )

        assert starts(read) != starts(scenario)


def test_duration_and_trajectories_cover_it(loaded: list[Loaded]) -> None:
    for _, scenario, problem in loaded:
        horizon = _horizon(problem)
        assert 20.0 <= horizon * STEP_DT <= 40.0
        assert problem.goal.state_list[0].time_step == Interval(0, horizon)
        ends = [o.prediction.final_time_step for o in scenario.dynamic_obstacles]
        assert max(ends) == horizon
        assert all(o.initial_state.time_step == 0 for o in scenario.dynamic_obstacles)
        assert sum(end == horizon for end in ends) >= 2  # several last the whole scenario


def test_route_to_goal_exists_and_goal_lies_ahead(
    loaded: list[Loaded], reference_paths: list[shapely.LineString]
) -> None:
    for (_, _, problem), line in zip(loaded, reference_paths, strict=True):
        ego, goal = shapely.Point(problem.initial_state.position), _goal_polygon(problem)
        assert line.distance(ego) < 1.0 and line.distance(goal.centroid) < 2.0
        begins = min(line.project(shapely.Point(p)) for p in goal.exterior.coords)
        assert 60.0 <= begins - line.project(ego) <= 200.0  # the goal region begins ahead


def test_ego_initial_state(loaded: list[Loaded]) -> None:
    for _, _, problem in loaded:
        state = problem.initial_state
        assert 1.0 <= state.velocity <= 15.0  # slow starts: 1-5 m/s
        assert state.acceleration == state.yaw_rate == state.slip_angle == 0.0


def test_ego_starts_clear_of_everyone(
    loaded: list[Loaded], reference_paths: list[shapely.LineString]
) -> None:
    """Nothing overlaps the ego at t = 0 and nobody is within 15 m ahead or behind in its lane."""
    for (_, scenario, problem), line in zip(loaded, reference_paths, strict=True):
        state = problem.initial_state
        ego = _box(state.position, state.orientation, EGO_LENGTH, EGO_WIDTH)
        assert not any(box.intersects(ego) for _, box in _footprints(scenario, 0))
        s_ego = line.project(shapely.Point(state.position))
        for obstacle in scenario.dynamic_obstacles:
            point = shapely.Point(obstacle.initial_state.position)
            if obstacle.obstacle_type in VEHICLES and line.distance(point) < 1.0:
                gap = abs(line.project(point) - s_ego) - 0.5 * (
                    EGO_LENGTH + obstacle.obstacle_shape.length
                )
                assert gap >= 15.0 - 0.5, (scenario.scenario_id, obstacle.obstacle_id, gap)


def test_a_vehicle_drives_ahead_of_the_ego_in_most_scenarios(
    loaded: list[Loaded], reference_paths: list[shapely.LineString]
) -> None:
    def has_leader(scenario: Scenario, problem: PlanningProblem, line: shapely.LineString) -> bool:
        s_ego = line.project(shapely.Point(problem.initial_state.position))
        for obstacle in scenario.dynamic_obstacles:
            point = shapely.Point(obstacle.initial_state.position)
            ahead = 0.0 < line.project(point) - s_ego < 120.0
            if obstacle.obstacle_type in VEHICLES and ahead and line.distance(point) < 5.5:
                return True
        return False

    hits = [has_leader(s, p, line) for (_, s, p), line in zip(loaded, reference_paths, strict=True)]
    assert sum(hits) >= N - 1


def test_no_two_road_users_overlap(loaded: list[Loaded]) -> None:
    """Vehicles, cyclists, parked cars and pedestrians never overlap (pedestrians may brush past
    each other)."""
    for _, scenario, problem in loaded:
        for step in range(0, _horizon(problem) + 1, 2):
            items = _footprints(scenario, step)
            boxes = [box for _, box in items]
            first, second = shapely.STRtree(boxes).query(boxes, predicate="intersects")
            for i, j in zip(first, second, strict=True):
                both_walk = items[i][0] == items[j][0] == ObstacleType.PEDESTRIAN
                assert i >= j or both_walk, (scenario.scenario_id, step, items[i][0], items[j][0])


def test_traffic_is_smooth(loaded: list[Loaded]) -> None:
    for _, scenario, _ in loaded:
        for obstacle in scenario.dynamic_obstacles:
            states = [obstacle.initial_state, *obstacle.prediction.trajectory.state_list]
            speeds = np.array([s.velocity for s in states])
            accels = np.array([s.acceleration for s in states])
            assert speeds.min() >= 0.0 and speeds.max() <= 21.0
            assert np.abs(accels).max() <= 8.0
            steps = np.hypot(*np.diff([s.position for s in states], axis=0).T)
            assert steps.max() <= 21.0 * STEP_DT  # no jumps


def test_population_mix(loaded: list[Loaded]) -> None:
    types = [o.obstacle_type for _, scenario, _ in loaded for o in scenario.obstacles]
    assert ObstacleType.CAR in types
    assert ObstacleType.PEDESTRIAN in types or ObstacleType.BICYCLE in types
    assert any(
        o.obstacle_type == ObstacleType.PARKED_VEHICLE
        for _, s, _ in loaded
        for o in s.static_obstacles
    )
    goals = [p.goal.lanelets_of_goal_position is not None for _, _, p in loaded]
    assert any(goals) and not all(goals)  # both lanelet goals and shape goals occur


def test_lanelet_network_is_consistent(loaded: list[Loaded]) -> None:
    """Successors continue the bounds, neighbours share them, curves are finely sampled."""
    for _, scenario, _ in loaded:
        network = scenario.lanelet_network
        for lanelet in network.lanelets:
            for succ_id in lanelet.successor:
                succ = network.find_lanelet_by_id(succ_id)
                assert lanelet.lanelet_id in succ.predecessor
                np.testing.assert_allclose(
                    succ.left_vertices[0], lanelet.left_vertices[-1], atol=1e-3
                )
                np.testing.assert_allclose(
                    succ.right_vertices[0], lanelet.right_vertices[-1], atol=1e-3
                )
            if lanelet.adj_right is not None and lanelet.adj_right_same_direction:
                right = network.find_lanelet_by_id(lanelet.adj_right)
                np.testing.assert_allclose(lanelet.right_vertices, right.left_vertices, atol=1e-3)
            if lanelet.adj_left is not None and not lanelet.adj_left_same_direction:
                other = network.find_lanelet_by_id(lanelet.adj_left)
                np.testing.assert_allclose(
                    lanelet.left_vertices, other.left_vertices[::-1], atol=1e-3
                )
            center = lanelet.center_vertices
            d = np.diff(center, axis=0)
            turning = np.abs(np.diff(np.unwrap(np.arctan2(d[:, 1], d[:, 0])))) > 1e-3
            assert np.all(np.hypot(*d.T)[1:][turning] <= 1.0 + 1e-6)


def test_multilane_road_markings(loaded: list[Loaded]) -> None:
    _, straight, _ = loaded[SYNTHETIC_KINDS.index("straight")]
    marks = {
        m
        for lanelet in straight.lanelet_network.lanelets
        for m in (lanelet.line_marking_left_vertices, lanelet.line_marking_right_vertices)
    }
    assert {LineMarking.SOLID, LineMarking.DASHED} <= marks
    assert any(lanelet.adj_right_same_direction for lanelet in straight.lanelet_network.lanelets)


def test_situations_where_the_styles_differ_are_common(monkeypatch) -> None:
    """Over 20 scenarios (issue 15): slow starts, stop-and-go leaders that brake hard, speed
    limits that change along the ego's route, pedestrians stepping out from behind parked cars."""
    import stylevla.scenarios.synth as synth

    stepped_out = []
    emerging = synth._emerging_ped

    def counted(*args, **kwargs):
        track = emerging(*args, **kwargs)
        stepped_out.append(track is not None)
        return track

    monkeypatch.setattr(synth, "_emerging_ped", counted)
    slow = braking = changes = 0
    for index in range(20):
        world, ego, sim, _, _ = synth._generate(index, 5)
        slow += ego.v <= 5.0
        for i, plan in sim.brakes.items():
            v = sim.rec[3, :, i]
            drops = [v[a] - np.nanmin(v[a:b]) for a, b, *_ in plan if np.isfinite(v[a])]
            braking += bool(drops) and max(drops) > 3.0
        changes += len({world.road.limit(lid) for lid in world.paths[ego.path].route}) > 1
    assert slow >= 5 and braking >= 5 and changes >= 5 and sum(stepped_out) >= 2
