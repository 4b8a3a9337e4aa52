"""Scenario ingestion on the bundled real files (2018b, 2020a; 0.1 s and 0.2 s) and test roads."""

from __future__ import annotations

import re

import numpy as np
import pytest

from stylevla.scenarios.load import STEP_DT, ScenarioError, load_episodes

from ..conftest import SHARED_SCENARIOS


@pytest.mark.parametrize("path", SHARED_SCENARIOS, ids=lambda p: p.stem)
def test_bundled_files_load_into_episodes(path):
    episodes, failures = load_episodes(path)
    assert episodes and not failures
    ep = episodes[0]
    assert ep.reference_path.shape[1] == 2 and len(ep.reference_path) > 10
    assert ep.obstacles.x.shape[1] > ep.last_step  # tabulated past the end for the horizon
    assert np.isfinite(ep.obstacles.x[:, ep.initial.time_step]).any()
    assert ep.goal.kind in {"shape", "lanelet", "route_end"}


def test_uncertain_states_and_0_2s_steps_are_normalised():
    """DEU_A9 (2018b, dt 0.2 s) gives positions as shapes and orientations as intervals."""
    path = next(p for p in SHARED_SCENARIOS if p.stem.startswith("DEU_A9"))
    ep = load_episodes(path)[0][0]
    assert ep.goal.kind == "route_end"  # its goal has only a time interval
    assert ep.goal.time_steps == (0, 60)  # 30 steps of 0.2 s on the 0.1 s grid
    x = ep.obstacles.x[0]
    steps = np.flatnonzero(np.isfinite(x))
    assert steps[0] == 0 and steps[-1] == 60
    # interpolated midpoints lie between the recorded 0.2 s states
    assert x[0] < x[1] < x[2]
    assert x[1] == pytest.approx(0.5 * (x[0] + x[2]), abs=1e-6)
    assert np.all(np.isfinite(ep.obstacles.heading[0, steps]))


def test_time_step_resampling_matches_between_0_1_and_0_2(straight_road):
    """The same 8 s of traffic stored at 0.1 s and at 0.2 s gives the same 0.1 s table."""
    fine = load_episodes(straight_road("fine.xml", dt=0.1))[0][0]
    coarse = load_episodes(straight_road("coarse.xml", dt=0.2))[0][0]
    assert coarse.last_step == fine.last_step == round(8.0 / STEP_DT)
    n = fine.last_step + 1
    assert np.allclose(coarse.obstacles.x[0, :n], fine.obstacles.x[0, :n], atol=1e-4)
    assert np.allclose(coarse.obstacles.v[0, :n], fine.obstacles.v[0, :n], atol=1e-6)


def test_several_planning_problems_give_one_episode_each(straight_road):
    episodes, failures = load_episodes(straight_road(n_problems=3))
    assert [e.planning_problem_id for e in episodes] == [200, 201, 202]
    assert failures == []


def test_broken_xml_raises_a_one_line_reason(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<commonRoad><lanelet id='1'>")
    with pytest.raises(ScenarioError) as info:
        load_episodes(bad)
    assert "cannot read CommonRoad XML" in str(info.value) and "\n" not in str(info.value)


def test_file_without_planning_problem_raises(tmp_path, straight_road):
    path = straight_road()
    text = path.read_text()
    start, end = (
        text.index("<planningProblem"),
        text.rindex("</planningProblem>") + len("</planningProblem>"),
    )
    stripped = tmp_path / "no_problem.xml"
    stripped.write_text(text[:start] + text[end:])
    with pytest.raises(ScenarioError, match="no planning problem"):
        load_episodes(stripped)


def test_goal_without_a_route_raises(straight_road):
    """The goal lies on a road that cannot be reached from the ego's road."""
    with pytest.raises(ScenarioError, match="no route to the goal") as info:
        load_episodes(straight_road(disconnected_goal=True))
    # the same reason on every run (failures.jsonl keeps each reason once): no object address
    assert " at 0x" not in str(info.value)


def _with_first_bound_x(path, value: str):
    """``path`` with the first x of the first lanelet's left bound replaced by ``value``."""
    text = path.read_text()
    j = text.index("<x>", text.index("<leftBound>"))
    k = text.index("</x>", j)
    out = path.with_name(f"x_{value}.xml")
    out.write_text(text[: j + 3] + value + text[k:])
    return out


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    ("value", "reason"),
    [
        ("1e300", "coordinate 1e+300 m is beyond"),
        ("nan", "not finite"),
        ("inf", "not finite"),
        ("1e6", "lanelet network spans 1e+03 km"),
    ],
)
def test_non_finite_or_absurd_coordinates_are_rejected_at_load(straight_road, value, reason):
    """One misplaced lanelet point made route planning run for minutes with gigabytes."""
    with pytest.raises(ScenarioError, match=re.escape(reason)) as info:
        load_episodes(_with_first_bound_x(straight_road(), value))
    assert str(info.value).startswith("lanelet 1:") or "spans" in str(info.value)


def test_a_kink_in_the_route_is_smoothed_and_the_rest_kept():
    """commonroad-route-planner can squeeze a lane change at the start into half a metre
    (USA_US101-7_2_T-1); the curvilinear frame at such a kink does not reach the ego."""
    from stylevla.scenarios.load import REF_MAX_TURN, remove_kinks, resample_polyline

    x = np.arange(0.0, 100.0, 0.25)
    y = np.where(x < 40.0, 0.0, 3.5)
    y[(x >= 40.0) & (x < 40.5)] = np.linspace(0.0, 3.5, 2)  # a lane change within 0.5 m
    path = resample_polyline(np.column_stack([x, y]), 1.0)
    out = resample_polyline(remove_kinks(path), 1.0)
    d = np.diff(out, axis=0)
    turn = np.abs(np.diff(np.unwrap(np.arctan2(d[:, 1], d[:, 0]))))
    assert turn.max() <= REF_MAX_TURN
    assert np.allclose(out[0], path[0]) and np.allclose(out[-1], path[-1])
    far = out[:, 0] < 20.0
    assert np.allclose(out[far, 1], 0.0)  # outside the window the route is untouched
    straight = resample_polyline(np.column_stack([x, 0.1 * x]), 1.0)
    assert remove_kinks(straight) is straight or np.array_equal(remove_kinks(straight), straight)
