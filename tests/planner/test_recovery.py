"""Recovery rollouts (DART): the noise model, and rollouts that are seeded, perturbed and flagged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stylevla.dataset.rows import rollout_rows
from stylevla.planner.frenet import PlannerConfig
from stylevla.planner.recovery import RecoveryNoise, TickPerturbation, recovery_seed
from stylevla.scenarios.load import EgoState, load_episodes

from ..conftest import write_straight_road

FAST = PlannerConfig(samples=100, occlusion=False)
STYLES2 = ("default", "sporty")


def _tick(v: float = 8.0) -> tuple[list[EgoState], EgoState]:
    states = [
        EgoState(time_step=i, x=v * 0.1 * i, y=0.0, heading=0.0, v=v, a=0.0) for i in range(6)
    ]
    return states[:5], states[5]


def test_the_noise_is_seeded_per_style_bounded_and_ramps_in_over_the_tick():
    a, b = TickPerturbation(7, "default"), TickPerturbation(7, "default")
    c = TickPerturbation(7, "sporty")
    ends_a, ends_c = [], []
    for _ in range(200):
        tick, end = _tick()
        ta, ea = a.apply(tick, end)
        tb, eb = b.apply(tick, end)
        _, ec = c.apply(tick, end)
        assert ta == tb and ea == eb  # same seed and style: the same noise
        assert ta[0] == tick[0]  # the planning state itself is not moved
        # the offset grows linearly over the tick: state i carries i / 5 of the end's
        np.testing.assert_allclose([s.y for s in ta], [ea.y * i / 5 for i in range(5)])
        ends_a.append((ea.y, ea.heading, ea.v - 8.0))
        ends_c.append((ec.y, ec.heading, ec.v - 8.0))
    ends_a, ends_c = np.array(ends_a), np.array(ends_c)
    assert not np.allclose(ends_a, ends_c)  # each style its own stream
    noise = RecoveryNoise()
    assert np.abs(ends_a[:, 0]).max() <= noise.lateral_limit_m + 1e-12
    assert np.abs(ends_a[:, 1]).max() <= noise.heading_limit_rad + 1e-12
    assert np.abs(ends_a[:, 2]).max() <= noise.speed_limit_mps + 1e-12
    # magnitudes of the compact models' closed-loop drift: tenths of a metre per tick, ~1 m/s
    assert 0.15 < ends_a[:, 0].std() < 0.45 and 0.4 < ends_a[:, 2].std() < 1.1
    # AR(1): successive ticks push the same way (the drift builds up over a few ticks)
    assert np.corrcoef(ends_a[:-1, 0], ends_a[1:, 0])[0, 1] > 0.4


def test_the_offset_is_along_the_normal_of_the_heading_and_speed_stays_non_negative():
    p = TickPerturbation(3, "comfort", RecoveryNoise(speed_sigma_mps=2.0, speed_limit_mps=2.0))
    heading = 0.9
    for _ in range(50):
        tick = [EgoState(time_step=i, x=0.0, y=0.0, heading=heading, v=0.5) for i in range(5)]
        _, end = p.apply(tick, EgoState(time_step=5, x=0.0, y=0.0, heading=heading, v=0.5))
        along = end.x * math.cos(heading) + end.y * math.sin(heading)
        assert abs(along) < 1e-12 and end.v >= 0.0


def test_recovery_seeds_are_stable_and_distinct():
    s = recovery_seed(0, "ZAM_Test-1_1_T-1", 200, 1)
    assert s == recovery_seed(0, "ZAM_Test-1_1_T-1", 200, 1) and 0 <= s < 2**63
    others = {
        recovery_seed(1, "ZAM_Test-1_1_T-1", 200, 1),
        recovery_seed(0, "ZAM_Test-2_1_T-1", 200, 1),
        recovery_seed(0, "ZAM_Test-1_1_T-1", 201, 1),
        recovery_seed(0, "ZAM_Test-1_1_T-1", 200, 2),
    }
    assert s not in others and len(others) == 4


def test_bad_noise_settings_are_refused():
    with pytest.raises(ValueError, match="rho"):
        RecoveryNoise(rho=1.0)
    with pytest.raises(ValueError, match="lateral_sigma_m"):
        RecoveryNoise(lateral_sigma_m=-0.1)


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    path = write_straight_road(tmp_path_factory.mktemp("road") / "road.xml", lanes=2, ego_v=9.0)
    return load_episodes(path)[0][0]


def test_a_recovery_rollout_is_deterministic_by_seed_differs_from_the_clean_one_and_is_flagged(
    episode,
):
    clean, _ = rollout_rows(episode, FAST, STYLES2)
    rec, summaries = rollout_rows(episode, FAST, STYLES2, recovery=(1, 1234))
    again, _ = rollout_rows(episode, FAST, STYLES2, recovery=(1, 1234))
    other, _ = rollout_rows(episode, FAST, STYLES2, recovery=(1, 99))
    assert rec == again  # the same seed, the same rows
    assert [r["future"] for r in rec] != [r["future"] for r in other]
    assert all(r["recovery"] is True and r["recovery_seed"] == 1234 for r in rec)
    assert all(r["instance_id"].endswith("-r1") for r in rec)
    assert not any("recovery" in r for r in clean)
    assert {s.style for s in summaries} == set(STYLES2)
    by_id = {r["instance_id"]: r for r in clean}
    first = {r["style"]: r for r in rec if r["step"] == 0}
    for r in first.values():  # the first state is the episode's: nothing perturbed yet
        assert r["future"] == by_id[r["instance_id"][: -len("-r1")]]["future"]
    # later states are off the clean path: the history is the perturbed drive, the frame moved
    later = [r for r in rec if r["step"] >= 2]
    assert later
    moved = [
        math.hypot(
            r["frame"]["x0"] - by_id[r["instance_id"][:-3]]["frame"]["x0"],
            r["frame"]["y0"] - by_id[r["instance_id"][:-3]]["frame"]["y0"],
        )
        for r in later
        if r["instance_id"][:-3] in by_id
    ]
    assert moved and max(moved) > 0.05
    # the history is continuous (a ramped drift, no jump): 0.1 s steps of at most ~v * dt
    for r in later:
        h = np.asarray(r["ego_history"])
        steps = np.hypot(np.diff(h[:, 1]), np.diff(h[:, 2]))
        assert steps.max() < 0.1 * (h[:, 3].max() + 3.0)
