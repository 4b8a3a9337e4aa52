"""The style planner on real frenetix: heading wrap, shared pool vs. separate steps, feasibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stylevla.planner.frenet import (
    COST_TERMS,
    FrenetStylePlanner,
    PlannerConfig,
    VehicleParams,
    style_weight_matrix,
)
from stylevla.scenarios.load import load_episodes
from stylevla.styles import STYLES, TABLE_I

from ..conftest import SHARED_SCENARIOS


def _ego_frame(traj, state):
    c, s = math.cos(state.heading), math.sin(state.heading)
    dx, dy = traj.x - state.x, traj.y - state.y
    return c * dx + s * dy, -s * dx + c * dy


def test_weights_are_table_i_and_shared_terms_identical():
    w = style_weight_matrix(STYLES)
    for k, style in enumerate(STYLES):
        assert np.allclose(w[k, :6], TABLE_I[style].as_array())
    assert np.all(w[:, 6:] == w[0, 6:])
    assert len(COST_TERMS) == w.shape[1]


def test_candidates_crossing_heading_pi_are_planned_like_heading_zero(straight_road):
    """A road along heading π: candidates' world headings cross ±π; results must match heading 0."""
    config = PlannerConfig(occlusion=False)
    results = {}
    for name, heading in (("zero", 0.0), ("pi", math.pi)):
        ep = load_episodes(straight_road(f"{name}.xml", heading=heading))[0][0]
        planner = FrenetStylePlanner(ep, config)
        results[name] = (ep, planner.plan(ep.initial))
    (ep0, r0), (ep1, r1) = results["zero"], results["pi"]
    assert r1.n_feasible > 0.5 * r1.n_candidates
    # the file stores the heading with 4 decimals, so a borderline candidate may flip
    assert abs(r1.n_feasible - r0.n_feasible) <= 0.01 * r0.n_feasible
    for style in STYLES:
        t0, t1 = r0.trajectories[style], r1.trajectories[style]
        x0, y0 = _ego_frame(t0, ep0.initial)
        x1, y1 = _ego_frame(t1, ep1.initial)
        assert np.allclose(x0, x1, atol=0.05) and np.allclose(y0, y1, atol=0.05)
        # world headings near ±π stay continuous once wrapped differences are taken
        assert np.all(np.abs(np.angle(np.exp(1j * np.diff(t1.heading)))) < 0.2)
        assert np.all(np.abs(t1.heading) <= math.pi + 1e-9)


@pytest.mark.parametrize("path", SHARED_SCENARIOS[:2], ids=lambda p: p.stem)
def test_counterfactual_choice_equals_a_separate_step_of_that_style(path):
    ep = load_episodes(path)[0][0]
    planner = FrenetStylePlanner(ep, PlannerConfig())
    shared = planner.plan(ep.initial)
    for style in STYLES:
        alone = FrenetStylePlanner(ep, PlannerConfig(), styles=(style,)).plan(ep.initial)
        a, b = shared.trajectories[style], alone.trajectories[style]
        assert (a is None) == (b is None)
        if a is not None:
            assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)


def test_chosen_trajectories_are_feasible_and_collision_free(straight_road):
    ep = load_episodes(straight_road())[0][0]
    planner = FrenetStylePlanner(ep, PlannerConfig(occlusion=False))
    result = planner.plan(ep.initial)
    for style, traj in result.trajectories.items():
        assert traj is not None, style
        assert len(traj.t) == 31 and traj.t[-1] == pytest.approx(3.0)
        assert np.all(np.abs(traj.a) <= planner.config.vehicle.a_max + 1e-6)
        assert not planner.world.collides(
            traj.x[1:], traj.y[1:], traj.heading[1:], ep.initial.time_step + 1
        )
        assert traj.x[0] == pytest.approx(ep.initial.x, abs=1e-6)


def test_collision_checker_sees_the_lead_car(straight_road):
    ep = load_episodes(straight_road())[0][0]
    planner = FrenetStylePlanner(ep, PlannerConfig(occlusion=False))
    t = np.arange(1, 31) * 0.1
    # driving straight through the slower lead car (40 m ahead at 5 m/s) at 30 m/s hits it
    x = ep.initial.x + 30.0 * t
    assert planner.world.collides(x, np.zeros_like(x), np.zeros_like(x), 1)
    # leaving the road sideways hits the boundary
    y = -1.0 * np.arange(1, 31)
    assert planner.world.collides(
        np.full_like(y, ep.initial.x), y, np.full_like(y, -math.pi / 2), 1
    )


def test_sample_count_follows_samples_option(straight_road):
    ep = load_episodes(straight_road())[0][0]
    small = FrenetStylePlanner(ep, PlannerConfig(samples=100, occlusion=False)).plan(ep.initial)
    large = FrenetStylePlanner(ep, PlannerConfig(samples=800, occlusion=False)).plan(ep.initial)
    assert 80 <= small.n_candidates <= 200 and 700 <= large.n_candidates <= 1000


def test_velocities_set_the_speed_grid_and_the_lateral_offsets_take_the_rest(straight_road):
    assert PlannerConfig(samples=400).grid_sizes() == (4, 10, 10)
    assert PlannerConfig(samples=960, velocities=30).grid_sizes() == (4, 30, 8)
    assert PlannerConfig(samples=1680, velocities=30, n_end_times=7).grid_sizes() == (7, 30, 8)
    ep = load_episodes(straight_road())[0][0]
    planner = FrenetStylePlanner(ep, PlannerConfig(samples=960, velocities=30, occlusion=False))
    matrix = planner._sampling_matrix(
        np.array([0.0, ep.initial.v, 0.0]), np.zeros(3), ep.initial, 14.0
    )
    # 30 target velocities (+ the current one), 8 lateral offsets (+ the current offset 0)
    assert len(np.unique(matrix[:, 5])) == 31 and len(np.unique(matrix[:, 10])) == 9
    assert 900 <= planner.plan(ep.initial).n_candidates <= 1200


def test_the_frame_reaches_behind_the_rear_axle_where_the_route_starts_at_the_ego():
    """The route of DEU_IV21-2_1_T-1 starts 0.5 m behind the ego; frenetix projects the rear
    axle, 1.42 m behind the centre, so the planner's frame must reach further back."""
    from pathlib import Path

    path = Path(__file__).parents[1] / "scenarios" / "data" / "DEU_IV21-2_1_T-1.xml"
    ep = load_episodes(path)[0][0]
    st = ep.initial
    c, s = np.cos(st.heading), np.sin(st.heading)

    def behind(points):
        return -(c * (points[0, 0] - st.x) + s * (points[0, 1] - st.y))

    assert behind(ep.reference_path) < VehicleParams().rear_axle_offset
    frame, _ = FrenetStylePlanner(ep, PlannerConfig(occlusion=False))._crop_reference(st)
    assert behind(frame) > VehicleParams().rear_axle_offset + 10.0
    assert FrenetStylePlanner(ep, PlannerConfig(occlusion=False)).plan(st).n_feasible > 0


def _fast_into_the_ring(tmp_path):
    """A synthetic roundabout's episode and a state 12 m before the route's sharpest bend at
    12 m/s: too fast for the ring (radius ~20 m: v²κ ≈ 7 m/s²)."""
    from stylevla.scenarios.load import EgoState
    from stylevla.scenarios.synth import write_synthetic_scenario

    ep = load_episodes(write_synthetic_scenario(4, 0, tmp_path))[0][0]
    ref = ep.reference_path
    heading = np.unwrap(np.arctan2(*np.diff(ref, axis=0).T[::-1]))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ref, axis=0).T))])
    kappa = np.gradient(heading, s[1:])
    sharp = int(np.argmax(np.abs(kappa[: len(kappa) // 2])))
    i = int(np.searchsorted(s, s[sharp] - 12.0))
    state = EgoState(time_step=0, x=ref[i, 0], y=ref[i, 1], heading=heading[i], v=12.0, a=0.0)
    return ep, state


def test_every_style_keeps_the_lateral_acceleration_limit_into_a_bend(tmp_path):
    """frenetix checks curvature and yaw rate, not v²κ; without the limit the styles take the
    ring's entry at up to ~7 m/s² (the same 1 m/s² stays feasible for every candidate)."""
    from stylevla.planner.frenet import VehicleParams, peak_lateral_acceleration

    ep, state = _fast_into_the_ring(tmp_path)
    limited = FrenetStylePlanner(ep, PlannerConfig(occlusion=False)).plan(state)
    loose_cfg = PlannerConfig(occlusion=False, vehicle=VehicleParams(a_lat_max=1e9))
    loose = FrenetStylePlanner(ep, loose_cfg).plan(state)

    def peaks(result):
        return {
            s: float(peak_lateral_acceleration(t.v[None], np.unwrap(t.heading)[None])[0])
            for s, t in result.trajectories.items()
            if t is not None
        }

    assert max(peaks(loose).values()) > 5.0
    assert peaks(limited) and max(peaks(limited).values()) <= VehicleParams().a_lat_max + 0.05
    assert limited.n_feasible < loose.n_feasible


def test_lateral_limit_falls_back_to_the_gentlest_candidates_rather_than_none():
    from stylevla.planner.frenet import LAT_ACC_FALLBACK_MARGIN, lateral_feasible

    t = np.arange(31) * 0.1
    heading = np.stack([0.5 * t, 0.6 * t, 0.9 * t])  # yaw rates 0.5, 0.6, 0.9 rad/s
    v = np.full_like(heading, 10.0)  # v·ψ' = 5, 6, 9 m/s²
    assert lateral_feasible(v, heading, 5.5).tolist() == [True, False, False]
    keep = lateral_feasible(v, heading, 4.0)  # none within 4: the ones within the margin of 5
    assert keep.tolist() == [True, 5.0 + LAT_ACC_FALLBACK_MARGIN >= 6.0, False]
