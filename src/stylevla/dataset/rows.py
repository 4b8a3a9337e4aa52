"""Planning instances (shared/DESIGN.md rows) from the planner's replanning steps.

Design: the dataset owns the row contract, so the rollout (``planner.rollout``) hands each step
(state, executed states, every style's trajectory from that state) to ``instance_row`` here and
never builds a row itself. Everything is in the ego frame of the step's state (x forward, y left,
headings wrapped with ``kinematics.wrap_angle``): the future at 2 Hz, 0.5 s of executed history at
10 Hz (before the episode start padded at constant velocity, oldest first), the nearest agents,
the goal, and the other styles' choices from the same state with their ADE to this one.
``rollout_rows`` runs a rollout and collects its rows (the build, the tests and the closed loop's
planner reference call it); with ``recovery=(k, seed)`` it runs recovery rollout k of the episode
(``planner.recovery``) and flags its rows (``recovery``, ``recovery_seed``, ids ending ``-r{k}``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from stylevla.dataset.features import trajectory_features
from stylevla.dataset.instance import (
    AGENT_RADIUS,
    FUTURE_DT,
    HISTORY_STEPS,
    MAX_AGENTS,
    make_instance_id,
)
from stylevla.kinematics import constant_velocity_positions, wrap_angle
from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig
from stylevla.planner.recovery import RecoveryNoise, TickPerturbation
from stylevla.planner.rollout import EpisodeSummary, Perturbation, PlanningStep, rollout_episode
from stylevla.scenarios.load import STEP_DT, EgoState, Episode
from stylevla.styles import STYLES


class TrajectoryLike(Protocol):
    """What a row reads of a planned trajectory: 0.1 s arrays in scenario coordinates."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    v: np.ndarray
    a: np.ndarray


def ego_frame(state: EgoState):
    """Functions mapping scenario (x, y, heading) into the ego frame of ``state``."""
    c, s = math.cos(state.heading), math.sin(state.heading)

    def xy(x, y):
        dx, dy = np.asarray(x) - state.x, np.asarray(y) - state.y
        return c * dx + s * dy, -s * dx + c * dy

    def heading(h):
        return wrap_angle(np.asarray(h) - state.heading)

    return xy, heading


def future_rows(traj: TrajectoryLike, state: EgoState, horizon_s: float) -> list[list[float]]:
    """The trajectory at 2 Hz in the ego frame: rows [t, x, y, v, a, heading] for t = 0.5 … H."""
    xy, heading = ego_frame(state)
    stride = round(FUTURE_DT / STEP_DT)
    idx = np.arange(stride, round(horizon_s / STEP_DT) + 1, stride)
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


def history_rows(executed: list[EgoState], state: EgoState) -> list[list[float]]:
    """0.5 s of executed states at 10 Hz ending now; before the episode start, constant velocity."""
    xy, heading = ego_frame(state)
    past = [*executed[-HISTORY_STEPS:], state][-HISTORY_STEPS:]
    first = past[0]
    # k steps before the first known state, oldest first (k = n_pad ... 1)
    back = np.arange(HISTORY_STEPS - len(past), 0, -1)  # k steps before, oldest first
    px, py = constant_velocity_positions(first.x, first.y, first.v, first.heading, -back * STEP_DT)
    padding = [
        EgoState(
            time_step=first.time_step - int(k),
            x=float(x),
            y=float(y),
            heading=first.heading,
            v=first.v,
            a=0.0,
        )
        for k, x, y in zip(back, px, py, strict=True)
    ]
    past = [*padding, *past]
    rows = []
    for i, s in enumerate(past):
        t = (i - (HISTORY_STEPS - 1)) * STEP_DT
        x, y = xy(s.x, s.y)
        rows.append(
            [round(t, 3), float(x), float(y), float(s.v), float(s.a), float(heading(s.heading))]
        )
    return rows


def agent_rows(episode: Episode, state: EgoState) -> list[dict]:
    """Up to 10 nearest traffic participants within 30 m, in the ego frame, nearest first."""
    table = episode.obstacles
    idx = table.present(state.time_step)
    if len(idx) == 0:
        return []
    ox, oy = table.x[idx, state.time_step], table.y[idx, state.time_step]
    dist = np.hypot(ox - state.x, oy - state.y)
    near = np.flatnonzero(dist <= AGENT_RADIUS)
    near = near[np.argsort(dist[near], kind="stable")][:MAX_AGENTS]
    xy, heading = ego_frame(state)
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


def goal_row(episode: Episode, state: EgoState) -> dict:
    """The goal in the ego frame: its centre, polygon, and the time/velocity windows."""
    xy, _ = ego_frame(state)
    g = episode.goal
    gx, gy = xy(g.center[0], g.center[1])
    polygon: list[list[float]] = []
    if g.region is not None and hasattr(g.region, "exterior"):
        ring = np.asarray(g.region.exterior.coords)[:-1]
        px, py = xy(ring[:, 0], ring[:, 1])
        polygon = [[float(a), float(b)] for a, b in zip(px, py, strict=True)]
    rel = None
    if g.time_steps is not None:
        lo = (g.time_steps[0] - state.time_step) * STEP_DT
        hi = (g.time_steps[1] - state.time_step) * STEP_DT if g.time_steps[1] < 1e5 else None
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
    executed: list[EgoState],
    trajectories: dict[str, Any],
    horizon_s: float,
    styles: tuple[str, ...],
    recovery: tuple[int, int] | None = None,
) -> dict:
    """One planning instance (shared/DESIGN.md) for ``style`` at replanning step ``step``, from
    the states executed so far and every style's trajectory from ``state``; ``recovery`` =
    (rollout index k >= 1, its seed) for a row of a recovery rollout."""
    traj = trajectories[style]
    future = future_rows(traj, state, horizon_s)
    others = {s: None for s in STYLES}
    gaps = {s: None for s in STYLES}
    for other in styles:
        if other == style or trajectories.get(other) is None:
            continue
        rows = future_rows(trajectories[other], state, horizon_s)
        others[other] = rows
        gaps[other] = _ade(future, rows)
    n = round(horizon_s / STEP_DT) + 1
    features = trajectory_features(traj.v[:n], traj.a[:n], STEP_DT)
    row = {
        "instance_id": make_instance_id(
            episode.scenario_id,
            episode.planning_problem_id,
            style,
            step,
            recovery[0] if recovery else 0,
        ),
        "scenario_id": episode.scenario_id,
        "planning_problem_id": episode.planning_problem_id,
        "style": style,
        "step": step,
        "time_s": round(state.time_step * STEP_DT, 3),
        "source": episode.source,
        "source_sha256": episode.source_sha256,
        "horizon_s": float(horizon_s),
        "ego_history": history_rows(executed, state),
        "agents": agent_rows(episode, state),
        "goal": goal_row(episode, state),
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
    if recovery:
        row["recovery"] = True
        row["recovery_seed"] = int(recovery[1])
    return row


def rollout_rows(
    episode: Episode,
    config: PlannerConfig | None = None,
    styles: tuple[str, ...] = STYLES,
    planner: FrenetStylePlanner | None = None,
    recovery: tuple[int, int] | None = None,
    noise: RecoveryNoise | None = None,
    drivers: Mapping[str, Perturbation] | None = None,
) -> tuple[list[dict], list[EpisodeSummary]]:
    """Roll ``episode`` out for ``styles`` (``planner.rollout.rollout_episode``) and return its
    planning instances, sorted by (style, step), and the per-style summaries. ``recovery`` =
    (k, seed) makes it recovery rollout k with ``noise`` (``planner.recovery``; default
    ``RecoveryNoise()``), each style perturbed by its own stream of ``seed``; or, with
    ``drivers`` (style -> what executes each tick, e.g. ``drive.dagger.ModelDriver``), driven
    by them instead of the noise."""
    config = config or PlannerConfig()
    rows: list[dict] = []
    perturb = None
    if recovery is not None:
        perturb = drivers or {s: TickPerturbation(recovery[1], s, noise) for s in styles}

    def on_step(step: PlanningStep) -> None:
        rows.append(
            instance_row(
                step.episode, step.style, step.step, step.state, step.executed,
                step.result.trajectories, config.horizon_s, styles, recovery,
            )
        )  # fmt: skip

    summaries = rollout_episode(episode, config, styles, planner, on_step, perturb)
    rows.sort(key=lambda r: (STYLES.index(r["style"]), r["step"]))
    return rows, summaries
