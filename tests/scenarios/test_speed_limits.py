"""Speed limits from MAX_SPEED signs along a route, and the planner's desired speed from them."""

from __future__ import annotations

import numpy as np
import pytest

from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig
from stylevla.scenarios.load import DEFAULT_DESIRED_SPEED, load_episodes
from stylevla.scenarios.speed_limits import lanelet_speed_limits, route_speed_limits
from stylevla.scenarios.synth import write_synthetic_scenario


def test_a_signed_road_gives_its_limit_everywhere_and_the_planner_aims_at_it(straight_road):
    ep = load_episodes(straight_road(speed_limit=8.33, with_obstacle=False))[0][0]
    net = ep.scenario.lanelet_network
    assert lanelet_speed_limits(net) == {1: 8.33, 2: 8.33}
    limits = route_speed_limits(net, ep.reference_path)
    assert np.all(limits == 8.33)
    planner = FrenetStylePlanner(ep, PlannerConfig(occlusion=False))
    assert planner.desired_speed(ep.initial) == pytest.approx(8.33)
    # the ego (10 m/s) is above the limit: every style slows down towards it
    result = planner.plan(ep.initial)
    for traj in result.trajectories.values():
        assert traj.v[-1] < ep.initial.v - 0.5


def test_a_road_without_signs_keeps_the_default_desired_speed(straight_road):
    ep = load_episodes(straight_road(with_obstacle=False))[0][0]
    assert np.isnan(route_speed_limits(ep.scenario.lanelet_network, ep.reference_path)).all()
    planner = FrenetStylePlanner(ep, PlannerConfig(occlusion=False))
    assert planner.desired_speed(ep.initial) == max(ep.initial.v, DEFAULT_DESIRED_SPEED)


def test_synthetic_maps_carry_their_limits_and_junctions_take_the_lanelet_followed(tmp_path):
    """Every synthetic lanelet has a limit; in a junction, where connector lanelets overlap, the
    route's own lanelet decides (no flicker between the limits of crossing connectors)."""
    for index in (0, 3):  # a straight road, a four-way junction
        path = write_synthetic_scenario(index, 3, tmp_path)
        ep = load_episodes(path)[0][0]
        net = ep.scenario.lanelet_network
        limits = lanelet_speed_limits(net)
        assert set(limits) == {ll.lanelet_id for ll in net.lanelets}
        assert set(limits.values()) <= {8.33, 13.89, 16.67, 19.44}
        along = route_speed_limits(net, ep.reference_path)
        assert np.isfinite(along).all()
        assert np.count_nonzero(np.diff(along)) <= 4  # a few changes of limit, no flicker
