"""Plans and trackers: the perfect tracker hits an answer's knots, the bicycle follows within the
vehicle's limits."""

from __future__ import annotations

import math

import numpy as np

from stylevla.drive.tracker import BicycleTracker, PerfectTracker, Plan
from stylevla.kinematics import ctra
from stylevla.planner.frenet import VehicleParams
from stylevla.scenarios.load import EgoState


def _answer(v: float = 10.0, yaw_rate: float = 0.0, a: float = 0.0) -> np.ndarray:
    return ctra(np.array([0.0, 0.0, v, a, 0.0]), yaw_rate, 6)


def test_an_answer_plan_is_in_the_scenario_frame_and_passes_through_its_knots():
    state = EgoState(time_step=20, x=100.0, y=-5.0, heading=math.pi / 2, v=10.0)
    answer = _answer(yaw_rate=0.2)
    plan = Plan.from_answer(answer, state)
    knots = plan.sample(20 + 5 * np.arange(1, 7))
    # the ego frame's x axis is the scenario's y axis here
    assert np.allclose(knots["x"], 100.0 - answer[:, 1])
    assert np.allclose(knots["y"], -5.0 + answer[:, 0])
    assert np.allclose(knots["heading"], math.pi / 2 + answer[:, 4])
    tracker, s = PerfectTracker(), state
    for _ in range(10):
        s = tracker.step(s, plan)
    assert s.time_step == 30
    assert math.isclose(s.x, knots["x"][1]) and math.isclose(s.y, knots["y"][1])
    assert s.steering > 0.0  # a left turn


def test_past_its_last_knot_a_plan_goes_on_at_constant_velocity():
    state = EgoState(time_step=0, x=0.0, y=0.0, heading=0.0, v=8.0)
    plan = Plan.from_answer(_answer(v=8.0), state)
    late = plan.sample(np.array([30, 40]))
    assert np.allclose(late["x"], [24.0, 32.0]) and np.allclose(late["a"], 0.0)


def test_the_bicycle_tracks_a_curve_within_the_vehicle_limits():
    veh = VehicleParams()
    tracker = BicycleTracker()
    state = EgoState(time_step=0, x=0.0, y=0.0, heading=0.0, v=10.0)
    errors, steer = [], [state.steering]
    for _ in range(6):  # replanned every 0.5 s from where it really is, like the loop
        plan = Plan.from_answer(_answer(yaw_rate=0.15), state)
        for _ in range(5):
            state = tracker.step(state, plan)
            ref = plan.sample(np.array([state.time_step]))
            errors.append(math.hypot(state.x - ref["x"][0], state.y - ref["y"][0]))
            steer.append(state.steering)
    assert max(errors) < 0.3
    assert abs(state.heading - 0.15 * 3.0) < 0.05  # it turned as asked
    rate = np.abs(np.diff(steer)) / 0.1
    assert rate.max() <= veh.v_delta_max + 1e-9
    assert 9.5 < state.v < 10.5


def test_the_bicycle_brakes_no_harder_than_the_vehicle_can_and_never_reverses():
    tracker = BicycleTracker()
    state = EgoState(time_step=0, x=0.0, y=0.0, heading=0.0, v=20.0)
    stop = np.zeros((6, 5))  # "stand here now": the answer asks for the impossible
    plan = Plan.from_answer(stop, state)
    speeds = [state.v]
    for _ in range(30):
        state = tracker.step(state, plan)
        speeds.append(state.v)
    decel = -np.diff(speeds) / 0.1
    assert decel.max() <= VehicleParams().a_max + 1e-9
    assert min(speeds) == 0.0 and all(v >= 0.0 for v in speeds)
