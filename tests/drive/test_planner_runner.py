"""The planner as a closed-loop driver leaves the process as it found it."""

from __future__ import annotations

import torch

from stylevla.drive.loop import DriveConfig, drive_episode
from stylevla.drive.policy import make_policy
from stylevla.scenarios.load import load_episodes


def test_driving_the_planner_keeps_torchs_thread_count(straight_road):
    """frenetix resets the OpenMP thread count torch reads (4 on a 2-core machine); a compact
    model driven after the planner reference in the same worker would then run on more threads
    than it was given. The planner policy puts the count back after each plan."""
    episode = load_episodes(straight_road("road.xml"))[0][0]
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        result = drive_episode(
            episode, make_policy("planner:comfort"), "comfort", DriveConfig(animate=False)
        )
        assert len(result.ticks) > 3
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
