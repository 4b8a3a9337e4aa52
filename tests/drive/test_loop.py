"""The closed loop on real CommonRoad files: the planner reproduces build, collisions end an
episode, a garbage answer is a recorded failure, reactive agents react."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from stylevla.drive.loop import DriveConfig, drive_episode
from stylevla.drive.policy import ModelPolicy, make_policy
from stylevla.eval.runners import make_runner
from stylevla.eval.runners.base import Runner
from stylevla.eval.samples import EvalSample
from stylevla.export.answer import format_states
from stylevla.export.prompt_parse import parse_prompt
from stylevla.kinematics import constant_acceleration
from stylevla.planner.frenet import PlannerConfig
from stylevla.planner.rollout import rollout_episode
from stylevla.scenarios.load import load_episodes

NO_ANIMATION = DriveConfig(animate=False)


def _episode(path):
    episodes, _ = load_episodes(path)
    return episodes[0]


def test_the_planner_in_the_loop_reproduces_builds_rollout(straight_road):
    """The loop's correctness check: planner:comfort with the perfect tracker and replayed agents
    executes the states build's rollout executes (same time steps, same numbers)."""
    episode = _episode(straight_road("road.xml"))
    built: dict[int, tuple] = {}

    def on_step(step) -> None:
        for s in [*step.executed, step.state]:
            built[s.time_step] = (s.x, s.y, s.v, s.heading)

    summary = rollout_episode(episode, PlannerConfig(), ("comfort",), on_step=on_step)[0]
    result = drive_episode(episode, make_policy("planner:comfort"), "comfort", NO_ANIMATION)
    driven = {s.time_step: (s.x, s.y, s.v, s.heading) for s in result.states}
    common = sorted(set(built) & set(driven))
    assert len(common) >= 0.9 * len(built) and len(common) > 40
    err = max(max(abs(a - b) for a, b in zip(built[t], driven[t], strict=True)) for t in common)
    assert err < 1e-9
    assert result.end_reason == summary.end_reason == "end_of_data"
    assert all(t["ok"] for t in result.ticks)


def test_a_model_that_drives_into_a_parked_car_is_stopped_with_collision(straight_road):
    episode = _episode(straight_road("parked.xml", with_obstacle=False, parked_at=45.0))
    policy = ModelPolicy(make_runner("baseline:constant-velocity"))
    result = drive_episode(episode, policy, "default", NO_ANIMATION)
    assert result.end_reason == "collision"
    hit = result.collision
    assert hit["id"] == 300 and hit["type"] == "parkedVehicle" and hit["class"] == "vehicle"
    assert hit["kind"] == "stopped_track" and hit["at_fault"]
    # it stopped at the first touching step: the ego's front is at the car's rear (45 - 2.25)
    front = result.states[-1].x + 0.5 * 4.508
    assert 42.75 <= front < 42.75 + 10.0 * 0.1 + 1e-6
    assert result.states[-1].time_step < episode.last_step


class _GarbageEveryOther(Runner):
    """A real baseline whose every second answer is replaced by text that is no answer."""

    def __init__(self) -> None:
        super().__init__("garbage-every-other")
        self.inner = make_runner("baseline:constant-acceleration")
        self.calls = 0
        self.template = self.inner.template

    def predict(self, sample: EvalSample) -> str:
        self.calls += 1
        if self.calls % 2 == 0:
            return "I would rather not drive today."
        return self.inner.predict(sample)

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        raise NotImplementedError


def test_an_unparsable_answer_is_recorded_and_the_episode_goes_on(straight_road):
    episode = _episode(straight_road("garbage.xml", with_obstacle=False))
    runner = _GarbageEveryOther()
    result = drive_episode(episode, ModelPolicy(runner), "comfort", NO_ANIMATION)
    failed = [t for t in result.ticks if not t["ok"]]
    assert result.end_reason in ("goal", "end_of_data")
    assert len(result.ticks) > 4 and len(failed) == len(result.ticks) // 2
    assert {t["failure"] for t in failed} == {"no_json"}
    assert failed[0]["raw"] == "I would rather not drive today."
    # after a failed tick the ego kept the previous plan: constant speed along the road
    x = np.array([s.x for s in result.states])
    assert np.all(np.diff(x) > 0.9) and np.allclose([s.v for s in result.states], 10.0)


class _ConstantAcceleration(Runner):
    """A model whose answer is a real constant-acceleration rollout from the prompt's current
    state, at the acceleration ``acceleration(parsed prompt)`` chooses."""

    def __init__(self, name: str, template) -> None:
        super().__init__(name)
        self.template = template

    def acceleration(self, parsed) -> float:
        raise NotImplementedError

    def predict(self, sample: EvalSample) -> str:
        parsed = parse_prompt(sample.prompt, self.template)
        state = parsed.current_state.copy()
        state[3] = self.acceleration(parsed)
        return format_states(constant_acceleration(state, 6))

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        raise NotImplementedError


class _Braker(_ConstantAcceleration):
    """A model that brakes at 4 m/s² whatever it is asked (its answers are real answers)."""

    def __init__(self) -> None:
        super().__init__("braker", make_runner("baseline:constant-velocity").template)

    def acceleration(self, parsed) -> float:
        return -4.0


@pytest.mark.parametrize("agents", ["replay", "reactive"])
def test_reactive_agents_brake_behind_an_ego_that_brakes(straight_road, agents):
    episode = _episode(straight_road("follow.xml", with_obstacle=False, follower_gap=15.0))
    config = DriveConfig(agents=agents, animate=False)
    result = drive_episode(episode, ModelPolicy(_Braker()), "comfort", config)
    k = int(np.flatnonzero(result.table.ids == 101)[0])
    live_x, log_x = result.table.x[k], episode.obstacles.x[k]
    end = result.states[-1].time_step
    moved = np.abs(live_x[: end + 1] - log_x[: end + 1])
    if agents == "replay":
        assert np.all(moved == 0.0)
        assert result.end_reason == "collision" and result.collision["id"] == 101
        assert result.collision["kind"] == "active_rear" and not result.collision["at_fault"]
        assert result.reactive_agents == 0
    else:
        assert result.reactive_agents == 1 and result.agents_left_log == 1
        assert moved.max() > 5.0  # it fell behind its log: it braked
        assert result.collision is None  # and did not run into the ego
        assert result.table.v[k, end] < 1.0 and math.isfinite(result.table.v[k, end])


class _RouteFollower(_ConstantAcceleration):
    """A model trained on ``export --route`` prompts: it speeds up towards the route section's
    target speed at 1 m/s² (and records each prompt's route)."""

    def __init__(self) -> None:
        from stylevla.export.prompts import ROUTE_TEMPLATE

        super().__init__("route-follower", ROUTE_TEMPLATE)
        self.routes: list[dict | None] = []

    def acceleration(self, parsed) -> float:
        self.routes.append(parsed.route)
        return 1.0 if parsed.route and parsed.route["speed"] > parsed.current_speed + 0.5 else 0.0


def test_a_model_of_route_prompts_is_asked_with_the_route_ahead_of_its_driven_state(straight_road):
    episode = _episode(straight_road("route.xml", with_obstacle=False))
    runner = _RouteFollower()
    result = drive_episode(episode, ModelPolicy(runner), "default", NO_ANIMATION)
    assert len(runner.routes) == len(result.ticks) > 4 and all(runner.routes)
    # no sign on the test road: the target is the episode's desired speed, at every tick
    assert {r["speed"] for r in runner.routes} == {round(episode.desired_speed, 2)}
    # the straight road ahead: 10, 20 and 40 m along x (from the nearest of the route's vertices,
    # 1 m apart), on the ego's line
    for route in runner.routes:
        np.testing.assert_allclose([p[0] for p in route["points"]], [10, 20, 40], atol=0.51)
        np.testing.assert_allclose([p[1] for p in route["points"]], 0.0, atol=0.2)
    assert result.states[-1].v > result.states[0].v + 1.0
