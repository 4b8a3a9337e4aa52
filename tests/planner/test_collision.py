"""Collision worlds: the logged occupancies and the constant-velocity prediction of one step."""

from __future__ import annotations

import numpy as np
import pytest

from stylevla.planner.collision import CollisionWorld
from stylevla.planner.frenet import PlannerConfig
from stylevla.scenarios.load import load_episodes

DT = 0.1


def _stopping_lead(straight_road):
    """The test road's lead car (40 m ahead at 5 m/s) made to stop dead at step 10 (x = 45 m)."""
    ep = load_episodes(straight_road())[0][0]
    table = ep.obstacles
    k = 0
    x0 = table.x[k, 0]
    table.x[k, 10:] = x0 + 5.0
    table.v[k, 10:] = 0.0
    world = CollisionWorld(ep.scenario, table, 4.5, 1.8, road_boundary=False)
    return ep, table, world, x0


def _standing(x: float, steps: range):
    n = len(steps)
    return np.full(n, x), np.zeros(n), np.zeros(n), steps.start


def test_constant_velocity_puts_the_car_where_its_present_speed_takes_it(straight_road):
    ep, table, world, x0 = _stopping_lead(straight_road)
    cv = world.constant_velocity_obstacles(table, 0, 30, DT, (ep.initial.x, 0.0), 40.0)
    # at step 30 the predicted car is at x0 + 15 (moved on at 5 m/s); the logged one stopped at x0 + 5
    x, y, h, start = _standing(x0 + 15.0, range(1, 31))
    assert world.collides(x, y, h, start, obstacles=cv)
    assert not world.collides(x, y, h, start)
    # where the logged car stands from step 25 on, the predicted one has gone (x0 + 12.5 … 15)
    x, y, h, start = _standing(x0 + 5.0, range(25, 31))
    assert world.collides(x, y, h, start)
    assert world.hits_obstacle(x, y, h, start)
    assert not world.collides(x, y, h, start, obstacles=cv)


def test_the_headway_zone_grows_behind_the_predicted_car_over_the_horizon(straight_road):
    ep, table, world, x0 = _stopping_lead(straight_road)

    def predicted(headway_s):
        return world.constant_velocity_obstacles(
            table, 0, 30, DT, (ep.initial.x, 0.0), 40.0, headway_s=headway_s
        )

    bare, headway = predicted(0.0), predicted(1.0)
    # at step 30 the car's rear is at x0 + 12.75 and the zone (5 m/s × 1 s) reaches x0 + 7.75:
    # a box whose front is at x0 + 11.25 is inside it
    x, y, h, start = _standing(x0 + 9.0, range(30, 31))
    assert world.collides(x, y, h, start, obstacles=headway)
    assert not world.collides(x, y, h, start, obstacles=bare)
    # at step 1 the zone is 1/30 of it (0.17 m): a box 0.25 m behind the rear is clear
    x, y, h, start = _standing(x0 - 4.5 + 0.5 * DT * 5.0, range(1, 2))
    assert not world.collides(x, y, h, start, obstacles=headway)


def test_constant_velocity_knows_only_what_is_present(straight_road):
    ep, table, world, x0 = _stopping_lead(straight_road)
    table.x[0, :5] = np.nan  # the car appears at step 5
    x, y, h, start = _standing(x0 + 5.0, range(11, 31))
    assert world.collides(x, y, h, start)  # the log: it arrives there and stops
    before = world.constant_velocity_obstacles(table, 0, 30, DT, (ep.initial.x, 0.0), 40.0)
    assert not world.collides(x, y, h, start, obstacles=before)
    # from step 5 on it is present (at x0 + 5, stopped): the prediction holds it there
    after = world.constant_velocity_obstacles(table, 5, 30, DT, (ep.initial.x, 0.0), 40.0)
    assert world.collides(x, y, h, start, obstacles=after)


def test_constant_velocity_leaves_out_cars_that_cannot_reach_the_ego(straight_road):
    ep, table, world, x0 = _stopping_lead(straight_road)
    x, y, h, start = _standing(x0 + 15.0, range(1, 31))
    near = world.constant_velocity_obstacles(table, 0, 30, DT, (ep.initial.x, 0.0), 40.0)
    far = world.constant_velocity_obstacles(table, 0, 30, DT, (ep.initial.x - 500.0, 0.0), 40.0)
    assert world.collides(x, y, h, start, obstacles=near)
    assert not world.collides(x, y, h, start, obstacles=far)


def test_an_unknown_prediction_is_refused():
    with pytest.raises(ValueError, match="unknown prediction 'oracle'"):
        PlannerConfig(prediction="oracle")
