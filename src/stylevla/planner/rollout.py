"""Closed-loop rollout of one episode for every style, and the planning instances it yields.

Design: the styles of an episode are rolled out in lockstep. Every 0.5 s each active style replans
from its own state and then follows its own chosen trajectory for 0.5 s. Styles whose states are
identical (they chose the same trajectory so far) share one planning step, which plans all styles
from that state anyway: the other styles' choices are the counterfactual futures stored with each
instance. An episode ends at the goal, at the end of the obstacle data, when no candidate is
collision-free ("collision") or none is kinematically feasible ("no_feasible").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from stylevla.dataset.features import trajectory_features
from stylevla.dataset.instance import (
    AGENT_RADIUS,
    FUTURE_DT,
    HISTORY_STEPS,
    MAX_AGENTS,
    make_instance_id,
)
from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig, StepResult, Trajectory
from stylevla.scenarios.load import PLANNER_DT, EgoState, Episode
from stylevla.styles import STYLES

REPLAN_STEPS = 5  # 0.5 s at 0.1 s
MAX_REPLANS = 400  # 200 s: a guard against episodes that never end


@dataclass
class EpisodeSummary:
    """How one style's rollout of one planning problem went."""

    planning_problem_id: int
    style: str
    steps: int
    end_reason: str


@dataclass
class _Track:
    """Rollout state of one style: current state and the executed 0.1 s states so far."""

    state: EgoState
    executed: list[EgoState] = field(default_factory=list)
    active: bool = True
    steps: int = 0
    end_reason: str = ""


def _wrap(a: float | np.ndarray) -> float | np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _ego_frame(state: EgoState):
    """Functions mapping scenario (x, y, heading) into the ego frame of ``state``."""
    c, s = math.cos(state.heading), math.sin(state.heading)

    def xy(x, y):
        dx, dy = np.asarray(x) - state.x, np.asarray(y) - state.y
        return c * dx + s * dy, -s * dx + c * dy

    def heading(h):
        return _wrap(np.asarray(h) - state.heading)

    return xy, heading


def future_rows(traj: Trajectory, state: EgoState, horizon_s: float) -> list[list[float]]:
    """The trajectory at 2 Hz in the ego frame: rows [t, x, y, v, a, heading] for t = 0.5 … H."""
    xy, heading = _ego_frame(state)
    stride = round(FUTURE_DT / PLANNER_DT)
    idx = np.arange(stride, round(horizon_s / PLANNER_DT) + 1, stride)
    x, y = xy(traj.x[idx], traj.y[idx])
    h = heading(traj.heading[idx])
    return [
        [
            round(float(traj.t[i]), 3),
            float(xi),
            float(yi),
            float(traj.v[i]),
            float(traj.a[i]),
            float(hi),
        ]
        for i, xi, yi, hi in zip(idx, x, y, h, strict=True)
    ]


def _history_rows(track: _Track, state: EgoState) -> list[list[float]]:
    """0.5 s of executed states at 10 Hz ending now; before the episode start, constant velocity."""
    xy, heading = _ego_frame(state)
    past = [*track.executed, state][-HISTORY_STEPS:]
    first = past[0]
    # k steps before the first known state, oldest first (k = n_pad ... 1)
    padding = [
        EgoState(
            time_step=first.time_step - k,
            x=first.x - first.v * k * PLANNER_DT * math.cos(first.heading),
            y=first.y - first.v * k * PLANNER_DT * math.sin(first.heading),
            heading=first.heading,
            v=first.v,
            a=0.0,
        )
        for k in range(HISTORY_STEPS - len(past), 0, -1)
    ]
    past = [*padding, *past]
    rows = []
    for i, s in enumerate(past):
        t = (i - (HISTORY_STEPS - 1)) * PLANNER_DT
        x, y = xy(s.x, s.y)
        rows.append(
            [round(t, 3), float(x), float(y), float(s.v), float(s.a), float(heading(s.heading))]
        )
    return rows


def _agents(episode: Episode, state: EgoState) -> list[dict]:
    """Up to 10 nearest traffic participants within 30 m, in the ego frame, nearest first."""
    table = episode.obstacles
    idx = table.present(state.time_step)
    if len(idx) == 0:
        return []
    ox, oy = table.x[idx, state.time_step], table.y[idx, state.time_step]
    dist = np.hypot(ox - state.x, oy - state.y)
    near = np.flatnonzero(dist <= AGENT_RADIUS)
    near = near[np.argsort(dist[near], kind="stable")][:MAX_AGENTS]
    xy, heading = _ego_frame(state)
    out = []
    for j in near:
        k = idx[j]
        x, y = xy(ox[j], oy[j])
        out.append(
            {
                "id": int(table.ids[k]),
                "type": table.types[k],
                "x": float(x),
                "y": float(y),
                "v": float(table.v[k, state.time_step]),
                "heading": float(heading(table.heading[k, state.time_step])),
                "length": float(table.length[k]),
                "width": float(table.width[k]),
            }
        )
    return out


def _goal(episode: Episode, state: EgoState) -> dict:
    xy, _ = _ego_frame(state)
    g = episode.goal
    gx, gy = xy(g.center[0], g.center[1])
    polygon: list[list[float]] = []
    if g.region is not None and hasattr(g.region, "exterior"):
        ring = np.asarray(g.region.exterior.coords)[:-1]
        px, py = xy(ring[:, 0], ring[:, 1])
        polygon = [[float(a), float(b)] for a, b in zip(px, py, strict=True)]
    rel = None
    if g.time_steps is not None:
        lo = (g.time_steps[0] - state.time_step) * PLANNER_DT
        hi = (g.time_steps[1] - state.time_step) * PLANNER_DT if g.time_steps[1] < 1e5 else None
        rel = (lo, hi)
    return {
        "kind": g.kind,
        "x": float(gx),
        "y": float(gy),
        "polygon": polygon,
        "time_min_s": None if rel is None else float(rel[0]),
        "time_max_s": None if rel is None or rel[1] is None else float(rel[1]),
        "v_min": None if g.velocity is None else float(g.velocity[0]),
        "v_max": None if g.velocity is None else float(g.velocity[1]),
    }


def _ade(a: list[list[float]], b: list[list[float]]) -> float:
    pa, pb = np.asarray(a)[:, 1:3], np.asarray(b)[:, 1:3]
    return float(np.mean(np.hypot(*(pa - pb).T)))


def instance_row(
    episode: Episode,
    style: str,
    step: int,
    state: EgoState,
    track: _Track,
    result: StepResult,
    horizon_s: float,
    styles: tuple[str, ...],
) -> dict:
    """One planning instance (shared/DESIGN.md) for ``style`` at replanning step ``step``."""
    traj = result.trajectories[style]
    future = future_rows(traj, state, horizon_s)
    others = {s: None for s in STYLES}
    gaps = {s: None for s in STYLES}
    for other in styles:
        if other == style or result.trajectories.get(other) is None:
            continue
        rows = future_rows(result.trajectories[other], state, horizon_s)
        others[other] = rows
        gaps[other] = _ade(future, rows)
    n = round(horizon_s / PLANNER_DT) + 1
    features = trajectory_features(traj.v[:n], traj.a[:n], PLANNER_DT)
    return {
        "instance_id": make_instance_id(
            episode.scenario_id, episode.planning_problem_id, style, step
        ),
        "scenario_id": episode.scenario_id,
        "planning_problem_id": episode.planning_problem_id,
        "style": style,
        "step": step,
        "time_s": round(state.time_step * PLANNER_DT, 3),
        "source": episode.source,
        "source_sha256": episode.source_sha256,
        "horizon_s": float(horizon_s),
        "ego_history": _history_rows(track, state),
        "agents": _agents(episode, state),
        "goal": _goal(episode, state),
        "future": future,
        "style_futures": others,
        "style_gap": gaps,
        "frame": {"x0": state.x, "y0": state.y, "theta0": state.heading},
        "features": [float(f) for f in features],
        "conformance": None,
        "kept": None,
        "bev_path": "",
        "fpv_path": "",
    }


def _state_key(state: EgoState) -> tuple:
    return (state.time_step, state.x, state.y, state.heading, state.v, state.a, state.steering)


def rollout_episode(
    episode: Episode,
    config: PlannerConfig | None = None,
    styles: tuple[str, ...] = STYLES,
    planner: FrenetStylePlanner | None = None,
) -> tuple[list[dict], list[EpisodeSummary]]:
    """Roll out every style of ``episode`` closed-loop; return instance rows and per-style summaries."""
    config = config or PlannerConfig()
    planner = planner or FrenetStylePlanner(episode, config, styles)
    tracks = {s: _Track(state=episode.initial) for s in styles}
    rows: list[dict] = []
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
                rows.append(
                    instance_row(episode, s, step, state, track, result, config.horizon_s, styles)
                )
                track.steps += 1
                track.executed.extend(
                    traj.state_at(i, state.time_step + i) for i in range(REPLAN_STEPS)
                )
                track.state = traj.state_at(REPLAN_STEPS, state.time_step + REPLAN_STEPS)
    for s in styles:
        if tracks[s].active:
            _finish(tracks[s], "max_steps")
    summaries = [
        EpisodeSummary(episode.planning_problem_id, s, tracks[s].steps, tracks[s].end_reason)
        for s in styles
    ]
    rows.sort(key=lambda r: (STYLES.index(r["style"]), r["step"]))
    return rows, summaries


def _finish(track: _Track, reason: str) -> None:
    track.active = False
    track.end_reason = reason
