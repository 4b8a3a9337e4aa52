"""The closed loop of one episode: every 0.5 s render, prompt, ask, parse, execute 0.5 s.

Design, per tick (the ego at its actual state, scenario time on the 0.1 s grid):

1. the planning-instance fields a prompt is written from — 0.5 s of history from the *driven*
   states, the 10 nearest agents where they are now, the goal — come from ``dataset.rows``, the
   code ``build`` uses, on the episode with the live obstacle table (``drive.agents``); when
   the policy's template has the route section (``export --route``), the route ahead of the
   driven state too (``scenarios.route_ahead``, the planner's own target speed and route);
2. the view is drawn by the native renderer (``render.bev`` / ``render.fpv``) from the scene of
   that row (``render.scene.scene_for_instance``, as ``render`` does for an instance);
3. the prompt is ``export.prompts``' BEV or FPV turn with the policy's template, the episode's
   style command (one paraphrase per episode, seen or held out, ``command_rng`` of the seed and
   the episode id) and the answer horizon;
4. the policy answers (``drive.policy``); the text is parsed by ``eval.parse.parse_answer``. A
   parsed answer becomes the plan (``Plan.from_answer``: ego frame → scenario frame; the
   planner's own dense plan instead). A failed one — unparsable, a runner error, the planner
   without a candidate — is recorded with its class, and the ego keeps following its previous
   plan (past its end at constant velocity; before any answer: constant velocity);
5. the tracker (``drive.tracker``) executes five 0.1 s steps; after each, the agents move
   (replayed or reactive, seeing the ego's previous state), and the step is checked: a collision
   with any obstacle's occupancy (``drive.checks``, drivability checker), leaving the road
   (a corner > 0.3 m off it), the goal (CommonRoad semantics, ``GoalSpec.reached``: position,
   time and speed windows), the end of the obstacle data, or the time limit (simulated
   seconds). The first that holds ends the episode, in that order.

Each tick records the time of its phases (``timing``: writing the prompt, rendering, the
answer — ``seconds`` —, parsing, ``tick`` = all four; the animation frame; executing the five
steps). Runner errors that are the endpoint's (``EndpointError``) end the episode without a result
(the run records the reason, a rerun drives it again). The result keeps every driven 0.1 s
state, every tick's outcome and timing, the collision (with nuPlan's fault class) and the live
obstacle table the metrics read.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stylevla.constants import STEP_DT
from stylevla.drive.agents import AgentWorld
from stylevla.drive.checks import OFF_ROAD_M, EgoChecks
from stylevla.drive.policy import Policy, Tick, TickAnswer
from stylevla.drive.tracker import ANSWER_STRIDE, Plan, make_tracker
from stylevla.scenarios.load import EgoState, Episode, ObstacleTable
from stylevla.scenarios.route_ahead import RouteGeometry

VIEWS: tuple[str, ...] = ("bev", "fpv")
#: End reasons of an episode, in the order they are checked at a step.
END_REASONS: tuple[str, ...] = ("collision", "off_road", "goal", "end_of_data", "time_limit")
#: How much of a failed answer's raw text is kept in the episode record.
RAW_KEEP = 300


@dataclass(frozen=True)
class DriveConfig:
    """Everything that decides how an episode is driven (recorded in DRIVE_DIR)."""

    view: str = "bev"
    agents: str = "replay"
    tracker: str = "perfect"
    horizon_s: float = 3.0
    max_seconds: float = 60.0
    held_out_commands: bool = False
    seed: int = 0
    samples: int = 400
    occlusion: bool = True
    animate: bool = True
    #: What a ``planner:`` model checks its candidates against (``PlannerConfig.prediction``);
    #: the reference planner always knows the log.
    planner_prediction: str = "log"
    #: Its headway [s] (``PlannerConfig.prediction_headway_s``; with constant-velocity only).
    planner_prediction_headway_s: float = 1.0

    def __post_init__(self) -> None:
        from stylevla.drive.agents import AGENT_MODES
        from stylevla.drive.tracker import TRACKERS

        if self.view not in VIEWS:
            raise ValueError(f"unknown view {self.view!r}; choose from {', '.join(VIEWS)}")
        if self.agents not in AGENT_MODES:
            raise ValueError(
                f"unknown agents {self.agents!r}; choose from {', '.join(AGENT_MODES)}"
            )
        if self.tracker not in TRACKERS:
            raise ValueError(f"unknown tracker {self.tracker!r}; choose from {', '.join(TRACKERS)}")
        if not self.max_seconds > 0:
            raise ValueError(f"the time limit must be positive, got {self.max_seconds}")
        self.planner_config(self.planner_prediction)  # an unknown prediction fails here

    def planner_config(self, prediction: str = "log"):
        """The planner's settings: the reference's (``prediction`` "log"), or a ``planner:``
        model's (``planner_config(config.planner_prediction)``)."""
        from stylevla.planner.frenet import PlannerConfig

        return PlannerConfig(
            horizon_s=self.horizon_s,
            samples=self.samples,
            occlusion=self.occlusion,
            prediction=prediction,
            prediction_headway_s=self.planner_prediction_headway_s,
        )

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if d["planner_prediction"] == "log":  # runs driven before it existed resume unchanged
            del d["planner_prediction"], d["planner_prediction_headway_s"]
        return d


def episode_id(episode: Episode, style: str) -> str:
    """``{scenario_id}__{planning_problem_id}__{style}``: one driven episode, file-name safe."""
    return f"{episode.scenario_id}__{episode.planning_problem_id}__{style}"


@dataclass
class DriveResult:
    """One driven episode (module docstring)."""

    id: str
    episode: Episode
    style: str
    command: str
    end_reason: str
    states: list[EgoState]
    ticks: list[dict[str, Any]] = field(default_factory=list)
    collision: dict[str, Any] | None = None
    off_road_m: float = 0.0
    table: ObstacleTable | None = None
    reactive_agents: int = 0
    agents_left_log: int = 0
    animation: Any = None


class Views:
    """The renderers of one map, built when first needed (the FPV one holds GPU buffers)."""

    def __init__(self, episode: Episode) -> None:
        self.network = episode.scenario.lanelet_network
        self.seed = episode.scenario_id
        self._bev = None
        self._fpv = None

    @property
    def bev(self):
        if self._bev is None:
            from stylevla.render.bev import BevRenderer

            self._bev = BevRenderer(self.network)
        return self._bev

    def render(self, view: str, scene) -> np.ndarray:
        if view == "bev":
            return self.bev.render(scene)
        if self._fpv is None:
            from stylevla.extras import require

            require("moderngl")
            from stylevla.render.fpv import FpvRenderer
            from stylevla.render.scene import scenario_seed

            self._fpv = FpvRenderer(self.network, scenario_seed(self.seed))
        return self._fpv.render(scene)

    def close(self) -> None:
        if self._fpv is not None:
            self._fpv.release()
            self._fpv = None


def prompt_row(
    episode: Episode,
    state: EgoState,
    executed: list[EgoState],
    horizon_s: float,
    route: RouteGeometry | None = None,
) -> dict:
    """The planning-instance fields a prompt and a render need, from the driven states; with
    the episode's ``route``, the route section's too (as ``export --route`` writes them)."""
    from stylevla.dataset.rows import agent_rows, goal_row, history_rows

    row = {
        "horizon_s": float(horizon_s),
        "time_s": round(state.time_step * STEP_DT, 3),
        "ego_history": history_rows(executed, state),
        "agents": agent_rows(episode, state),
        "goal": goal_row(episode, state),
        "frame": {"x0": state.x, "y0": state.y, "theta0": state.heading},
    }
    if route is not None:
        row["route"] = route.ahead_of(state).to_row()
    return row


def episode_command(episode: Episode, style: str, seed: int, held_out: bool) -> str:
    """The style command of an episode: one paraphrase, fixed by (seed, episode id)."""
    from stylevla.export.prompts import command_rng, style_command

    return style_command(style, command_rng(seed, episode_id(episode, style)), held_out=held_out)


@dataclass
class Asked:
    """One tick's question to a policy and its parsed answer (``ask_policy``)."""

    row: dict  #: the planning-instance fields the prompt and the frame were written from
    scene: Any  #: the scene of the row (None when neither the policy nor an animation needs it)
    image: np.ndarray | None
    answer: TickAnswer
    parsed: Any  #: ``eval.parse.ParsedAnswer``, None when the policy gave no text
    seconds: float  #: the answer's time
    timing: dict[str, float]  #: seconds of ``prompt``, ``render``, ``parse`` and the ``tick``

    @property
    def ok(self) -> bool:
        return self.parsed is not None and self.parsed.ok

    @property
    def failure(self) -> str:
        """The failure's text (class first), empty for a parsed answer."""
        if self.ok:
            return ""
        return self.answer.failure or self.parsed.failure

    @property
    def detail(self) -> str:
        if self.ok:
            return ""
        return self.answer.failure or self.parsed.detail

    def plan(self, state: EgoState) -> Plan:
        """The plan of a parsed answer from ``state`` (the planner's own dense plan if given)."""
        return self.answer.plan or Plan.from_answer(np.asarray(self.parsed.states), state)


def ask_policy(
    policy: Policy,
    views: Views,
    view: str,
    episode: Episode,
    style: str,
    command: str,
    state: EgoState,
    executed: list[EgoState],
    horizon_s: float,
    index: int,
    write_prompt=None,
    need_scene: bool = False,
    route: RouteGeometry | None = None,
) -> Asked:
    """Ask ``policy`` at ``state`` with ``executed`` as the driven history: steps 1-4 of the
    module docstring (prompt fields, frame, prompt, answer, parse). A runner error other than an
    endpoint's is the tick's failure; ``EndpointError`` propagates. ``route``: the episode's
    ``RouteGeometry`` for a policy whose template has the route section (built here when not
    given; callers asking every tick pass theirs, built once)."""
    from stylevla.eval.parse import parse_answer
    from stylevla.eval.runners.openai_runner import EndpointError
    from stylevla.export.prompts import bev_prompt, fpv_prompt, has_route_section
    from stylevla.render.scene import scene_for_instance

    write_prompt = write_prompt or (bev_prompt if view == "bev" else fpv_prompt)
    t_start = time.perf_counter()
    if not has_route_section(policy.template):
        route = None
    elif route is None:
        route = RouteGeometry(episode, horizon_s)
    row = prompt_row(episode, state, executed, horizon_s, route)
    prompt = write_prompt(row, command, policy.template, horizon=horizon_s)
    t_prompt = time.perf_counter()
    scene = None
    image = None
    if policy.needs_image or need_scene:
        scene = scene_for_instance(episode, row)
    if policy.needs_image:
        image = views.render(view, scene)
    tick = Tick(episode, style, state, prompt, image, horizon_s, index)
    t0 = time.perf_counter()
    try:
        answer = policy.answer(tick)
    except EndpointError:
        raise
    except Exception as exc:  # the model failed this tick: recorded, the ego goes on
        answer = TickAnswer("", failure=f"error: {type(exc).__name__}: {exc}"[:RAW_KEEP])
    seconds = time.perf_counter() - t0
    t1 = time.perf_counter()
    parsed = parse_answer(answer.text, horizon_s=horizon_s) if answer.failure is None else None
    t_parse = time.perf_counter()
    timing = {
        "prompt": round(t_prompt - t_start, 6),
        "render": round(t0 - t_prompt, 6),
        "parse": round(t_parse - t1, 6),
        "tick": round(t_parse - t_start, 6),
    }
    return Asked(row, scene, image, answer, parsed, seconds, timing)


def drive_episode(
    episode: Episode,
    policy: Policy,
    style: str,
    config: DriveConfig = DriveConfig(),
    views: Views | None = None,
) -> DriveResult:
    """Drive ``episode`` with ``policy`` commanded ``style`` (module docstring)."""
    from stylevla.export.prompts import bev_prompt, fpv_prompt, has_route_section
    from stylevla.render.scene import scene_for_instance

    own_views = views is None
    views = views or Views(episode)
    world = AgentWorld(episode, config.agents)
    live = dataclasses.replace(episode, obstacles=world.table)
    checks = EgoChecks(episode, world.table)
    tracker = make_tracker(config.tracker)
    command = episode_command(episode, style, config.seed, config.held_out_commands)
    write_prompt = bev_prompt if config.view == "bev" else fpv_prompt
    route = RouteGeometry(episode, config.horizon_s) if has_route_section(policy.template) else None
    policy.start_episode(episode)
    animator = None
    if config.animate:
        from stylevla.drive.animate import Animator

        animator = Animator(views.bev)
    horizon = config.horizon_s
    start = episode.initial.time_step
    max_steps = round(config.max_seconds / STEP_DT)
    state = episode.initial
    states = [state]
    executed: list[EgoState] = []
    plan = Plan.hold(state)
    result = DriveResult(
        id=episode_id(episode, style),
        episode=episode,
        style=style,
        command=command,
        end_reason="",
        states=states,
        table=world.table,
        reactive_agents=len(world.reactive),
    )

    def end_at(s: EgoState, moved: bool) -> str | None:
        if moved:
            k = checks.collision(s)
            if k is not None:
                result.collision = checks.classify_collision(s, k)
                return "collision"
            off = checks.off_road(s)
            result.off_road_m = max(result.off_road_m, off)
            if off > OFF_ROAD_M:
                return "off_road"
        if episode.goal.reached(s):
            return "goal"
        if s.time_step >= episode.last_step:
            return "end_of_data"
        if s.time_step - start >= max_steps:
            return "time_limit"
        return None

    try:
        end = end_at(state, moved=False)
        index = 0
        while end is None:
            asked = ask_policy(
                policy, views, config.view, live, style, command, state, executed, horizon, index,
                write_prompt, need_scene=animator is not None, route=route,
            )  # fmt: skip
            scene, image = asked.scene, asked.image
            record: dict[str, Any] = {
                "tick": index,
                "step": state.time_step,
                "seconds": round(asked.seconds, 6),
            }
            if asked.ok:
                plan = asked.plan(state)
                record.update(ok=True, failure=None)
            else:
                record.update(
                    ok=False,
                    failure=asked.failure.split(":")[0].split(" ")[0],
                    detail=asked.detail[:RAW_KEEP],
                    raw=(asked.answer.text or "")[:RAW_KEEP],
                )
            result.ticks.append(record)
            t_animate = time.perf_counter()
            if animator is not None:
                knots = plan.sample(state.time_step + ANSWER_STRIDE * np.arange(1, 7))
                animator.add(
                    scene,
                    np.array([[s.x, s.y] for s in states]),
                    np.column_stack([knots["x"], knots["y"]]),
                    record["ok"],
                    f"{style} t={(state.time_step - start) * STEP_DT:.1f}s v={state.v:.1f}",
                    image=image if config.view == "bev" else None,
                )
            t_exec = time.perf_counter()
            for _ in range(ANSWER_STRIDE):
                world.step(state.time_step, state)
                nxt = tracker.step(state, plan)
                executed.append(state)
                state = nxt
                states.append(state)
                end = end_at(state, moved=True)
                if end is not None:
                    break
            t_end = time.perf_counter()
            record["timing"] = {  # seconds: the tick's phases (``seconds`` is the answer's)
                **asked.timing,
                "animate": round(t_exec - t_animate, 6),
                "execute": round(t_end - t_exec, 6),
            }
            index += 1
        result.end_reason = end
        result.agents_left_log = len(world.left_log_at)
        if animator is not None:
            row = prompt_row(live, state, executed, horizon)
            animator.add(
                scene_for_instance(live, row),
                np.array([[s.x, s.y] for s in states]),
                None,
                True,
                f"{style} {end} t={(state.time_step - start) * STEP_DT:.1f}s",
            )
            result.animation = animator
    finally:
        if own_views:
            views.close()
    return result


def driven_array(states: list[EgoState]) -> np.ndarray:
    """(T, 7) ``[step, x, y, v, a, heading, steering]`` of driven states."""
    return np.array(
        [[s.time_step, s.x, s.y, s.v, s.a, s.heading, s.steering] for s in states], dtype=np.float64
    )


def seconds_driven(result: DriveResult) -> float:
    """Simulated seconds from the first to the last driven state."""
    return (
        (result.states[-1].time_step - result.states[0].time_step) * STEP_DT
        if result.states
        else math.nan
    )
