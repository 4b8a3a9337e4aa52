"""Closed-loop rollouts: instance layout, counterfactual futures, end reasons."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from stylevla.dataset.instance import HISTORY_STEPS, INSTANCE_SCHEMA
from stylevla.dataset.rows import future_rows, rollout_rows
from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig
from stylevla.planner.rollout import REPLAN_STEPS
from stylevla.scenarios.load import load_episodes
from stylevla.styles import STYLES

from ..conftest import SHARED_SCENARIOS


@pytest.fixture(scope="module")
def tutorial_rollout():
    path = next(p for p in SHARED_SCENARIOS if p.stem.startswith("ZAM_Tutorial"))
    ep = load_episodes(path)[0][0]
    rows, summaries = rollout_rows(ep, PlannerConfig())
    return ep, rows, summaries


def test_rows_match_the_schema_and_layout(tutorial_rollout):
    _, rows, summaries = tutorial_rollout
    table = pa.Table.from_pylist(rows, schema=INSTANCE_SCHEMA)
    assert table.num_rows == len(rows) > 0
    r = rows[0]
    assert len(r["ego_history"]) == HISTORY_STEPS
    assert r["ego_history"][-1][:3] == [0.0, 0.0, 0.0]  # ego frame origin at the current state
    assert [row[0] for row in r["future"]] == [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    assert len(r["features"]) == 6 and len(r["agents"]) <= 10
    assert r["style_futures"][r["style"]] is None and r["style_gap"][r["style"]] is None
    assert {s for s in STYLES if r["style_futures"][s] is not None} == set(STYLES) - {r["style"]}
    assert len({x["instance_id"] for x in rows}) == len(rows)
    assert {s.style for s in summaries} == set(STYLES)
    assert all(
        s.end_reason in {"goal", "end_of_data", "collision", "no_feasible"} for s in summaries
    )


def test_history_is_the_executed_path(tutorial_rollout):
    """Step k's history ends where step k-1's plan put the ego after 0.5 s."""
    _, rows, _ = tutorial_rollout
    by_style = [r for r in rows if r["style"] == "comfort"]
    assert len(by_style) >= 2
    prev, cur = by_style[0], by_style[1]
    # the previous future's first point (t = 0.5 s) is the current origin, in the previous frame
    fx, fy = prev["future"][0][1:3]
    dx = cur["frame"]["x0"] - prev["frame"]["x0"]
    dy = cur["frame"]["y0"] - prev["frame"]["y0"]
    th = prev["frame"]["theta0"]
    assert np.cos(th) * dx + np.sin(th) * dy == pytest.approx(fx, abs=1e-6)
    assert -np.sin(th) * dx + np.cos(th) * dy == pytest.approx(fy, abs=1e-6)
    assert cur["time_s"] == pytest.approx(prev["time_s"] + REPLAN_STEPS * 0.1)


def test_stored_counterfactuals_equal_replanning_from_that_state(tutorial_rollout):
    """Each instance's other-style futures equal a fresh planning step of that style there."""
    ep, rows, _ = tutorial_rollout
    row = next(r for r in rows if r["style"] == "safety" and r["step"] == 2)
    f = row["frame"]
    rows2, _ = rollout_rows(ep, PlannerConfig(), styles=STYLES)
    assert rows2 == rows  # deterministic
    planner = FrenetStylePlanner(ep, PlannerConfig(), styles=("comfort",))
    # the state the safety rollout reached: replay its own choices step by step
    state = ep.initial
    safety_planner = FrenetStylePlanner(ep, PlannerConfig())
    for _ in range(row["step"]):
        traj = safety_planner.plan(state).trajectories["safety"]
        state = traj.state_at(REPLAN_STEPS, state.time_step + REPLAN_STEPS)
    assert (state.x, state.y, state.heading) == pytest.approx((f["x0"], f["y0"], f["theta0"]))
    comfort = planner.plan(state).trajectories["comfort"]
    assert future_rows(comfort, state, 3.0) == row["style_futures"]["comfort"]


def test_episode_ends_at_end_of_data(straight_road):
    ep = load_episodes(straight_road())[0][0]
    rows, summaries = rollout_rows(ep, PlannerConfig(occlusion=False), styles=("default",))
    assert summaries[0].end_reason in {"end_of_data", "goal"}
    assert max(r["time_s"] for r in rows) < ep.last_step * 0.1 + 1e-9


def test_history_before_the_episode_start_is_extrapolated_oldest_first(tutorial_rollout):
    """At step 0 the history is the initial state extrapolated back, in time order."""
    ep, rows, _ = tutorial_rollout
    first = [r for r in rows if r["step"] == 0]
    assert first
    v0 = ep.initial.v
    assert v0 > 1.0
    for r in first:
        t, x, y = (np.asarray(r["ego_history"])[:, k] for k in range(3))
        assert list(t) == pytest.approx([-0.5, -0.4, -0.3, -0.2, -0.1, 0.0])
        assert np.all(np.diff(x) > 0), "oldest (furthest back) state first"
        assert x == pytest.approx(v0 * t, abs=1e-6) and y == pytest.approx(0.0, abs=1e-6)


#: Inputs that failed with "x and/or y coordinate outside of projection domain" (issue 17): a real
#: hand-crafted file of the CommonRoad set and two generated scenarios (synthetic:20:3 no. 10,
#: synthetic:5:21 no. 1). Their routes start less than the rear-axle offset behind the ego.
PROJECTION_CASES = [
    ("file", "DEU_IV21-2_1_T-1"),
    ("synthetic", (3, 10)),
    ("synthetic", (21, 1)),
]


@pytest.mark.parametrize("case", PROJECTION_CASES, ids=lambda c: str(c[1]))
def test_scenarios_whose_route_starts_at_the_ego_plan(case, tmp_path):
    from pathlib import Path

    from stylevla.scenarios.synth import write_synthetic_scenario

    kind, what = case
    if kind == "file":
        path = Path(__file__).parents[1] / "scenarios" / "data" / f"{what}.xml"
    else:
        path = write_synthetic_scenario(what[1], what[0], tmp_path)
    episodes, failures = load_episodes(path)
    assert not failures
    for ep in episodes:
        rows, summaries = rollout_rows(ep, PlannerConfig(samples=100, occlusion=False))
        assert rows and {r["style"] for r in rows if r["step"] == 0} == set(STYLES)
        assert all(s.steps > 0 for s in summaries)


def test_a_constant_velocity_planner_that_runs_into_a_logged_car_ends_collided(straight_road):
    """A car that appears 8 m ahead 0.3 s in: the log-knowing planner sees at the start that no
    candidate gets past it ("collision", no instance), a present-only planner plans one step
    through the empty lane and its executed tick is stopped by the log check."""
    ends = {}
    for prediction in ("log", "constant-velocity"):
        ep = load_episodes(straight_road())[0][0]
        table = ep.obstacles
        table.x[0, :3] = np.nan
        table.x[0, 3:] = ep.initial.x + 8.0
        table.v[0, 3:] = 0.0
        config = PlannerConfig(occlusion=False, prediction=prediction)
        rows, summaries = rollout_rows(ep, config, styles=("default",))
        ends[prediction] = (summaries[0].end_reason, len(rows))
    assert ends == {"log": ("collision", 0), "constant-velocity": ("collided", 1)}
