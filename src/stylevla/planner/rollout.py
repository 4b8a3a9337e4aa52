"""Closed-loop rollout of one episode for every style.

Design: the styles of an episode are rolled out in lockstep. Every 0.5 s each active style replans
from its own state and then follows its own chosen trajectory for 0.5 s. Styles whose states are
identical (they chose the same trajectory so far) share one planning step, which plans all styles
from that state anyway: the other styles' choices are the counterfactual futures stored with each
instance. An episode ends at the goal, at the end of the obstacle data, when no candidate is
collision-free ("collision") or none is kinematically feasible ("no_feasible"). A planner that
checks its candidates against a prediction (``PlannerConfig.prediction="constant-velocity"``)
can choose a trajectory the logged obstacles run into: each executed tick is then checked
against the log, and a tick that overlaps an obstacle ends the style's rollout ("collided"; the
planning step it came from is still handed on, its label being what the planner chose). With
``perturb`` (``planner.recovery``: a recovery rollout) each style's executed tick and the state it
reaches are handed to ``perturb[style]`` first, and the next tick is planned from what it
returns; styles then rarely share a step. The rollout
knows nothing of the dataset: it hands every replanning step to its caller (``on_step``), and
``dataset.rows`` turns a step into the planning instance of shared/DESIGN.md.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig, StepResult
from stylevla.scenarios.load import EgoState, Episode
from stylevla.styles import STYLES

REPLAN_STEPS = 5  # 0.5 s at 0.1 s
MAX_REPLANS = 400  # 200 s: a guard against episodes that never end


class Perturbation(Protocol):
    """What a recovery rollout does to one executed tick (``planner.recovery.TickPerturbation``):
    the tick's 0.1 s states from the planning state on and the state it reaches, perturbed."""

    def apply(self, executed: list[EgoState], end: EgoState) -> tuple[list[EgoState], EgoState]: ...


@dataclass
class EpisodeSummary:
    """How one style's rollout of one planning problem went."""

    planning_problem_id: int
    style: str
    steps: int
    end_reason: str
    #: Why the off-road check was off for the episode (no road boundary), else None.
    road_boundary_error: str | None = None


@dataclass(frozen=True)
class PlanningStep:
    """One style's replanning step, as the rollout hands it to its caller (``on_step``): the
    state planned from, the states executed before it (oldest first; the same list object the
    rollout keeps extending, so read it during the call) and the planner's result for every
    style from that state (``result.trajectories``)."""

    episode: Episode
    style: str
    step: int
    state: EgoState
    executed: list[EgoState]
    result: StepResult


@dataclass
class _Track:
    """Rollout state of one style: current state and the executed 0.1 s states so far."""

    state: EgoState
    executed: list[EgoState] = field(default_factory=list)
    active: bool = True
    steps: int = 0
    end_reason: str = ""


def _state_key(state: EgoState) -> tuple:
    return (state.time_step, state.x, state.y, state.heading, state.v, state.a, state.steering)


def rollout_episode(
    episode: Episode,
    config: PlannerConfig | None = None,
    styles: tuple[str, ...] = STYLES,
    planner: FrenetStylePlanner | None = None,
    on_step: Callable[[PlanningStep], None] | None = None,
    perturb: Mapping[str, Perturbation] | None = None,
) -> list[EpisodeSummary]:
    """Roll out every style of ``episode`` closed-loop; ``on_step`` hears every style's every
    replanning step (``dataset.rows`` turns them into planning instances); ``perturb`` (style ->
    ``Perturbation``) makes it a recovery rollout (module docstring). Returns the per-style
    summaries."""
    config = config or PlannerConfig()
    planner = planner or FrenetStylePlanner(episode, config, styles)
    tracks = {s: _Track(state=episode.initial) for s in styles}
    for step in range(MAX_REPLANS):
        active = [s for s in styles if tracks[s].active]
        if not active:
            break
        groups: dict[tuple, list[str]] = {}
        for s in active:
            groups.setdefault(_state_key(tracks[s].state), []).append(s)
        for group in groups.values():
            state = tracks[group[0]].state
            reason = None
            if episode.goal.reached(state):
                reason = "goal"
            elif state.time_step >= episode.last_step:
                reason = "end_of_data"
            if reason is not None:
                for s in group:
                    _finish(tracks[s], reason)
                continue
            result = planner.plan(state, styles)
            for s in group:
                track = tracks[s]
                traj = result.trajectories[s]
                if traj is None:
                    _finish(track, result.end_reason() or "collision")
                    continue
                if on_step is not None:
                    on_step(PlanningStep(episode, s, step, state, track.executed, result))
                track.steps += 1
                tick = [traj.state_at(i, state.time_step + i) for i in range(REPLAN_STEPS)]
                end = traj.state_at(REPLAN_STEPS, state.time_step + REPLAN_STEPS)
                if perturb is not None:
                    tick, end = perturb[s].apply(tick, end)
                if planner.config.prediction != "log" and _hits_logged(planner, tick, end):
                    _finish(track, "collided")
                    continue
                track.executed.extend(tick)
                track.state = end
    for s in styles:
        if tracks[s].active:
            _finish(tracks[s], "max_steps")
    boundary_error = planner.world.boundary_error
    return [
        EpisodeSummary(
            episode.planning_problem_id, s, tracks[s].steps, tracks[s].end_reason, boundary_error
        )
        for s in styles
    ]


def _hits_logged(planner: FrenetStylePlanner, tick: list[EgoState], end: EgoState) -> bool:
    """Whether the tick's states after the planning state overlap a logged obstacle."""
    moved = [*tick[1:], end]
    return planner.world.hits_obstacle(
        np.array([s.x for s in moved]),
        np.array([s.y for s in moved]),
        np.array([s.heading for s in moved]),
        tick[0].time_step + 1,
    )


def _finish(track: _Track, reason: str) -> None:
    track.active = False
    track.end_reason = reason
