"""Closed-loop metrics as pure functions: progress, TTC, speed limits, comfort, the score, the
style order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stylevla.drive.metrics import (
    ORDER_FEATURES,
    boxes_overlap,
    closed_loop_score,
    comfort,
    comfort_profile,
    lanelet_speed_limits,
    min_time_to_collision,
    progress_ratio,
    route_progress,
    speed_compliance,
    speed_limits_along,
    style_order,
)
from stylevla.scenarios.load import ObstacleTable, read_file
from stylevla.styles import STYLES

from ..conftest import SHARED_SCENARIOS


def test_route_progress_follows_the_route_round_a_corner():
    route = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    xy = np.array([[1.0, 0.5], [9.5, 0.2], [10.4, 3.0], [9.8, 9.0]])
    assert np.allclose(route_progress(route, xy), [1.0, 9.5, 13.0, 19.0])


def test_progress_ratio_is_nuplans():
    assert progress_ratio(50.0, 100.0) == 0.5
    assert progress_ratio(120.0, 100.0) == 1.0
    assert progress_ratio(-1.0, 100.0) == 0.0
    assert progress_ratio(0.05, 0.0) == 1.0  # both standing: the threshold on both sides
    assert progress_ratio(10.0, None) is None


def _table(x: float, y: float, heading: float, v: float, steps: int = 10) -> ObstacleTable:
    def full(value: float) -> np.ndarray:
        return np.full((1, steps), value)

    return ObstacleTable(
        ids=np.array([7]),
        types=["car"],
        length=np.array([4.5]),
        width=np.array([1.8]),
        static=np.array([False]),
        x=full(x),
        y=full(y),
        heading=full(heading),
        v=full(v),
    )


def test_time_to_collision_with_a_stopped_car_ahead_is_gap_over_speed():
    driven = np.array([[0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0]])
    gap = 20.0 - 0.5 * 4.508 - 0.5 * 4.5  # 15.496 m between the bumpers
    ttc = min_time_to_collision(driven, _table(20.0, 0.0, 0.0, 0.0))
    assert ttc == pytest.approx(math.ceil(gap / 10.0 / 0.1) * 0.1)
    # a car in the next lane, or one behind, or one driving away as fast: no collision course
    assert min_time_to_collision(driven, _table(20.0, 3.5, 0.0, 0.0)) is None
    assert min_time_to_collision(driven, _table(-20.0, 0.0, 0.0, 20.0)) is None
    assert min_time_to_collision(driven, _table(20.0, 0.0, 0.0, 10.0)) is None
    # the ego standing still has no time to collision (nuPlan: a stopped ego is not at fault)
    stopped = driven.copy()
    stopped[0, 3] = 0.0
    assert min_time_to_collision(stopped, _table(6.0, 0.0, 0.0, 0.0)) is None


def test_boxes_overlap_is_the_separating_axis_test():
    half = np.array([2.0, 1.0])
    c0, h0 = np.zeros(2), np.array(0.0)
    assert boxes_overlap(c0, h0, half, np.array([3.9, 0.0]), h0, half)
    assert not boxes_overlap(c0, h0, half, np.array([4.1, 0.0]), h0, half)
    # rotated by 90°: its half length now lies across
    assert boxes_overlap(c0, h0, half, np.array([2.9, 0.0]), np.array(math.pi / 2), half)
    assert not boxes_overlap(c0, h0, half, np.array([3.1, 0.0]), np.array(math.pi / 2), half)


def test_speed_limits_come_from_the_maps_signs():
    scenario, _ = read_file(next(p for p in SHARED_SCENARIOS if "A9" in p.name))
    network = scenario.lanelet_network
    limits = lanelet_speed_limits(network)
    assert limits and set(limits.values()) == {27.78}
    lanelet = network.lanelets[0]
    centre = np.asarray(lanelet.center_vertices)[len(lanelet.center_vertices) // 2]
    assert speed_limits_along(network, centre[None], limits)[0] == 27.78
    assert np.isnan(speed_limits_along(network, np.array([[1e5, 1e5]]), limits)[0])
    us101, _ = read_file(next(p for p in SHARED_SCENARIOS if "US101" in p.name))
    assert lanelet_speed_limits(us101.lanelet_network) == {}


def test_speed_compliance_is_nuplans_integral():
    limit = np.full(10, 10.0)
    assert speed_compliance(np.full(10, 9.0), limit) == 1.0
    assert speed_compliance(np.full(10, 11.115), limit) == pytest.approx(0.5)
    assert speed_compliance(np.full(10, 20.0), limit) == 0.0
    assert speed_compliance(np.full(10, 20.0), np.full(10, np.nan)) is None


def test_comfort_bounds():
    t = np.arange(50) * 0.1
    smooth = comfort_profile(10.0 + 0.5 * t, np.zeros(50))
    ok, extremes = comfort(smooth)
    assert ok and extremes["lon_acceleration_max"] == pytest.approx(0.5)
    harsh = comfort_profile(np.maximum(10.0 - 6.0 * t, 0.0), np.zeros(50))
    ok, extremes = comfort(harsh)
    assert not ok and extremes["lon_acceleration_min"] < -4.05


def test_the_score_multiplies_the_gates_and_averages_the_rest():
    clean = closed_loop_score(None, False, 1.0, True, None, True)
    assert clean["score"] == 1.0 and clean["terms"]["speed_limit"] is None
    vehicle = {"at_fault": True, "class": "vehicle"}
    assert closed_loop_score(vehicle, False, 1.0, True, 1.0, True)["score"] == 0.0
    cone = {"at_fault": True, "class": "object"}
    assert closed_loop_score(cone, False, 1.0, True, 1.0, True)["score"] == 0.5
    rear = {"at_fault": False, "class": "vehicle"}
    assert closed_loop_score(rear, False, 1.0, True, 1.0, True)["score"] == 1.0
    assert closed_loop_score(None, True, 1.0, True, 1.0, True)["score"] == 0.0
    assert closed_loop_score(None, False, 0.1, True, 1.0, True)["score"] == 0.0
    # TTC (5) fails, the rest holds: (5 + 4 + 2) / 16 with a speed limit, (5 + 2) / 12 without
    assert closed_loop_score(None, False, 1.0, False, 1.0, True)["score"] == pytest.approx(11 / 16)
    assert closed_loop_score(None, False, 1.0, False, None, True)["score"] == pytest.approx(7 / 12)


def _features(offset: float) -> dict[str, dict[str, float]]:
    """Per style features where sporty is fastest and safety keeps the widest gap."""
    speed = {"default": 12.0, "balanced": 11.0, "comfort": 10.0, "sporty": 14.0, "safety": 9.0}
    return {
        s: {
            "mean_speed": speed[s] + offset,
            "rms_acceleration": 0.2 * speed[s],
            "rms_jerk": 0.1 * speed[s],
            "path_length": 80.0,
            "mean_clearance": 30.0 - speed[s],
        }
        for s in STYLES
    }


def test_style_order_of_the_planner_against_itself_is_one_and_of_a_reversed_driver_zero():
    planner = {("ZAM_A-1_1_T-1", 1): _features(0.0), ("ZAM_B-1_1_T-1", 1): _features(1.0)}
    same = style_order(planner, planner)
    assert same["pooled"]["rate"] == 1.0 and same["per_scenario_mean"] == 1.0
    assert same["per_feature"]["path_length"]["cases"] == 0  # every style drove 80 m
    reversed_ = {
        k: {s: {f: -v for f, v in feats.items()} for s, feats in per.items()}
        for k, per in planner.items()
    }
    assert style_order(reversed_, planner)["pooled"]["rate"] == 0.0
    blind = {k: {s: per["default"] for s in STYLES} for k, per in planner.items()}
    assert style_order(blind, planner)["pooled"]["rate"] == 0.0  # one driving for every command
    assert set(same["per_feature"]) == set(ORDER_FEATURES)
