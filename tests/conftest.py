"""Shared fixtures: small real CommonRoad files written with commonroad-io, and the bundled ones."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

SHARED_SCENARIOS = sorted((Path(__file__).parents[1] / "src/stylevla/data/scenarios").glob("*.xml"))


def write_straight_road(
    path: Path,
    heading: float = 0.0,
    n_problems: int = 1,
    with_obstacle: bool = True,
    dt: float = 0.1,
    length: float = 300.0,
    lanes: int = 2,
    ego_v: float = 10.0,
    disconnected_goal: bool = False,
    speed_limit: float | None = None,
    parked_at: float | None = None,
    follower_gap: float | None = None,
) -> Path:
    """A straight multi-lane road along ``heading`` with a slower lead car, as real CommonRoad XML.

    ``speed_limit`` [m/s]: a MAX_SPEED sign on every lane; ``parked_at``: a parked car (static
    obstacle) that far along the ego's lane; ``follower_gap``: a car that far behind the ego in its
    lane, recorded at the ego's initial speed."""
    from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
    from commonroad.common.util import Interval
    from commonroad.geometry.shape import Rectangle
    from commonroad.planning.goal import GoalRegion
    from commonroad.planning.planning_problem import PlanningProblem, PlanningProblemSet
    from commonroad.prediction.prediction import TrajectoryPrediction
    from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LineMarking
    from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType, StaticObstacle
    from commonroad.scenario.scenario import Scenario, ScenarioID
    from commonroad.scenario.state import CustomState, InitialState
    from commonroad.scenario.trajectory import Trajectory

    c, s = math.cos(heading), math.sin(heading)

    def rot(x, y):
        return np.column_stack(
            [c * np.asarray(x) - s * np.asarray(y), s * np.asarray(x) + c * np.asarray(y)]
        )

    xs = np.linspace(0.0, length, 61)
    lanelets = []
    for k in range(lanes):
        right, left = -1.75 + 3.5 * k, 1.75 + 3.5 * k
        lanelets.append(
            Lanelet(
                left_vertices=rot(xs, np.full_like(xs, left)),
                center_vertices=rot(xs, np.full_like(xs, 0.5 * (left + right))),
                right_vertices=rot(xs, np.full_like(xs, right)),
                lanelet_id=k + 1,
                adjacent_left=k + 2 if k + 1 < lanes else None,
                adjacent_left_same_direction=True if k + 1 < lanes else None,
                adjacent_right=k if k > 0 else None,
                adjacent_right_same_direction=True if k > 0 else None,
                line_marking_left_vertices=LineMarking.DASHED
                if k + 1 < lanes
                else LineMarking.SOLID,
                line_marking_right_vertices=LineMarking.SOLID if k == 0 else LineMarking.DASHED,
            )
        )
    if disconnected_goal:  # a separate road 60 m to the side, reachable from nowhere
        lanelets.append(
            Lanelet(
                left_vertices=rot(xs, np.full_like(xs, 61.75)),
                center_vertices=rot(xs, np.full_like(xs, 60.0)),
                right_vertices=rot(xs, np.full_like(xs, 58.25)),
                lanelet_id=99,
            )
        )
    scenario = Scenario(
        dt=dt, scenario_id=ScenarioID.from_benchmark_id("ZAM_Test-1_1_T-1", "2020a")
    )
    network = LaneletNetwork.create_from_lanelet_list(lanelets)
    if speed_limit is not None:
        from commonroad.scenario.traffic_sign import (
            TrafficSign,
            TrafficSignElement,
            TrafficSignIDZamunda,
        )

        element = TrafficSignElement(TrafficSignIDZamunda.MAX_SPEED, [str(speed_limit)])
        sign = TrafficSign(500, [element], {1}, rot([0.0], [-2.0])[0], virtual=True)
        network.add_traffic_sign(sign, set(range(1, lanes + 1)))
    scenario.add_objects(network)
    n = int(round(8.0 / dt))

    def moving_car(obstacle_id: int, x0: float, v: float) -> DynamicObstacle:
        """A car along the road's axis from ``x0`` at a constant ``v`` for the recorded 8 s."""
        states = [
            CustomState(
                time_step=i,
                position=rot([x0 + v * i * dt], [0.0])[0],
                orientation=heading,
                velocity=v,
                acceleration=0.0,
            )
            for i in range(1, n + 1)
        ]
        init = InitialState(
            time_step=0,
            position=rot([x0], [0.0])[0],
            orientation=heading,
            velocity=v,
            acceleration=0.0,
            yaw_rate=0.0,
            slip_angle=0.0,
        )
        shape = Rectangle(4.5, 1.8)
        return DynamicObstacle(
            obstacle_id,
            ObstacleType.CAR,
            shape,
            init,
            TrajectoryPrediction(Trajectory(1, states), shape),
        )

    if with_obstacle:
        scenario.add_objects(moving_car(100, 40.0, 0.5 * ego_v))
    if parked_at is not None:
        scenario.add_objects(
            StaticObstacle(
                300,
                ObstacleType.PARKED_VEHICLE,
                Rectangle(4.5, 1.8),
                InitialState(time_step=0, position=rot([parked_at], [0.0])[0], orientation=heading),
            )
        )
    if follower_gap is not None:
        scenario.add_objects(moving_car(101, 5.0 - follower_gap, ego_v))
    problems = []
    for j in range(n_problems):
        init = InitialState(
            time_step=0,
            position=rot([5.0 + 2.0 * j], [0.0])[0],
            orientation=heading,
            velocity=ego_v,
            acceleration=0.0,
            yaw_rate=0.0,
            slip_angle=0.0,
        )
        centre = rot([length - 40.0], [60.0 if disconnected_goal else 0.0])[0]
        goal = GoalRegion(
            [CustomState(time_step=Interval(0, n), position=Rectangle(20.0, 3.5, centre, heading))],
            lanelets_of_goal_position={0: [99]} if disconnected_goal else None,
        )
        problems.append(PlanningProblem(200 + j, init, goal))
    writer = CommonRoadFileWriter(
        scenario, PlanningProblemSet(problems), "StyleVLA tests", "StyleVLA", "tests", set()
    )
    writer.write_to_file(str(path), OverwriteExistingFile.ALWAYS)
    return path


@pytest.fixture
def straight_road(tmp_path):
    """Factory: ``straight_road(name, **kwargs)`` writes a test road into tmp_path."""

    def make(name: str = "road.xml", **kwargs) -> Path:
        return write_straight_road(tmp_path / name, **kwargs)

    return make
