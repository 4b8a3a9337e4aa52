"""``planner:STYLE|commanded`` — the project's five-style Frenet planner as a closed-loop driver.

Design: the reference of the closed loop (the role PDM-Closed plays on nuPlan). Each tick it
plans from the ego's actual state (``FrenetStylePlanner.plan``, the same planner and settings as
``build``) for its style — a fixed one, or with ``commanded`` the style the episode commands —
and answers twice: the 2 Hz future in the ego frame as answer text (``dataset.rows.future_rows``,
the same rows an export writes), which the loop parses like any model's, and its whole 0.1 s
trajectory as a dense plan, which the loop follows instead. So with the perfect tracker and
replayed agents the loop executes exactly what ``build`` rolls out (tests/drive). The planner
reads the ego state and the style directly, not the prompt or the image (it is the reference, as
PDM-Closed reads the map), and predicts the other road users by their log (reactive agents that
leave their log are planned around where the log has them). A step without a collision-free
candidate is a failed answer (``no_plan``), after which the ego keeps its previous plan. One
planner per episode, built on its first tick. frenetix resets the OpenMP thread count torch reads
(to 4 on a 2-core machine) while it plans; the policy sets torch's count back after each plan, so
a compact model driven after the planner reference in the same worker keeps its threads.
"""

from __future__ import annotations

import sys

import numpy as np

from stylevla.drive.policy import Tick, TickAnswer
from stylevla.drive.tracker import Plan
from stylevla.export.answer import format_states
from stylevla.export.prompts import DEFAULT_TEMPLATE
from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig
from stylevla.scenarios.load import Episode
from stylevla.styles import STYLES

COMMANDED = "commanded"


class PlannerPolicy:
    """The planner of ``style`` (one of ``STYLES``, or ``commanded``) as a driver."""

    needs_image = False
    template = DEFAULT_TEMPLATE

    def __init__(self, style: str, config: PlannerConfig | None = None) -> None:
        if style != COMMANDED and style not in STYLES:
            raise ValueError(
                f"planner:{style} is not a planner driver; use planner:{COMMANDED} or "
                f"planner:STYLE with STYLE one of {', '.join(STYLES)}"
            )
        self.style = style
        self.config = config or PlannerConfig()
        self.name = f"planner:{style}"
        self.settings = {
            "style": style,
            "horizon_s": self.config.horizon_s,
            "samples": self.config.samples,
            "occlusion": self.config.occlusion,
        }
        self._planner: FrenetStylePlanner | None = None
        self._key: tuple | None = None

    def start_episode(self, episode: Episode) -> None:
        key = (episode.source_sha256, episode.planning_problem_id, id(episode.scenario))
        if key != self._key:
            self._planner = FrenetStylePlanner(episode, self.config, STYLES)
            self._key = key

    def answer(self, tick: Tick) -> TickAnswer:
        from stylevla.dataset.rows import future_rows

        if self._planner is None:
            raise RuntimeError("start_episode was not called")
        style = tick.style if self.style == COMMANDED else self.style
        torch = sys.modules.get("torch")  # only if something in this process uses it
        threads = None if torch is None else torch.get_num_threads()
        result = self._planner.plan(tick.state, (style,))
        if threads is not None and torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
        traj = result.trajectories[style]
        if traj is None:
            return TickAnswer("", failure=f"no_plan ({result.end_reason() or 'collision'})")
        rows = np.asarray(future_rows(traj, tick.state, tick.horizon_s))
        return TickAnswer(format_states(rows[:, 1:6]), plan=Plan.from_trajectory(traj, tick.state))

    def close(self) -> None:
        self._planner = None
