"""Model-driven recovery rollouts (DAgger, Ross et al. 2011): the model drives, the planner labels.

The noise of a DART recovery rollout (``planner.recovery``) moves the ego to states near the
planner's own path; a trained model drifts elsewhere — to where its own errors take it
(docs/closed_loop.md, "What limits the compact models"). DAgger collects those states: the
learner drives, the expert labels every state the learner reaches, and the next learner is
trained on the union. Here, in one recovery rollout of ``build --recovery K --recovery-driver
MODEL`` (rollout k of a planning problem, every style; with several ``--recovery-driver``
options rollout k is driven by the ((k - 1) mod n)-th, so one folder holds every DAgger
iteration's drives):

- each 0.5 s tick the planner plans from the state as in every rollout (``planner.rollout``): its
  result is the planning instance of that state, labelled with every style's choice — the rows
  are those of any recovery rollout (``recovery`` = k, ids ending ``-r{k}``);
- then the model is asked at the same state as a closed-loop tick asks it (``drive.loop
  .ask_policy``: the history of the states driven so far, the frame of ``view``, the style's
  command — one paraphrase per (episode, style, rollout), ``drive.loop.episode_command`` of the
  rollout's seed — and the answer horizon), and its answer is followed with the perfect tracker
  for the tick's five 0.1 s steps;
- **intervention**: where the model's answer fails to parse, or its tick would collide with an
  obstacle or leave the road (``drive.checks``, the closed loop's checks, the recorded obstacles
  as ``--agents replay``), or would end in a state from which the planner has no
  collision-free candidate for this style or cannot plan at all (``no_plan``: too close behind
  a car, boxed in beside a parked one, turned against the road), the planner's own tick is
  executed instead — the expert takes over for that tick (the gating of HG-DAgger, Kelly et al.
  2019, in its simplest form). So a rollout goes on
  past the model's mistakes, and the states just before them, where it most needs a label, are
  labelled; the episode ends as any rollout does (goal, end of the obstacle data, no
  collision-free candidate after the planner's own tick). The ``no_plan`` check plans the
  tick's end state ahead (``LookaheadPlanner``); the rollout's next step takes that result
  instead of planning the same state again, so it costs a plan only where it intervenes.

Each style of a rollout has its own ``ModelDriver`` (a ``planner.rollout.Perturbation``): it keeps
the states executed so far (the same as the rollout's, since it returns them) as the prompt's
history, and counts the model's ticks and the interventions by reason (``counts``), which the
build records with the episode. The model is built once per worker process (``driver_policy``)
and a compact model must have been trained on ``view`` (``compact.runner.check_view``).

Layering: the build knows nothing of models; its caller hands it ``MODEL_DRIVERS`` (the
``dataset.build.RecoveryDrivers`` protocol: ``check`` and ``__call__``), as the CLI does for
``--recovery-driver``, and the build passes it on to its workers.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

from stylevla.drive.checks import OFF_ROAD_M, EgoChecks
from stylevla.drive.loop import VIEWS, Views, ask_policy, episode_command
from stylevla.drive.policy import PLANNER_PREFIX, Policy, make_policy
from stylevla.drive.tracker import ANSWER_STRIDE, PerfectTracker
from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig, StepResult
from stylevla.scenarios.load import EgoState, Episode

#: Why the planner's tick replaced the model's (``ModelDriver.counts`` keys besides ``model``).
INTERVENTIONS: tuple[str, ...] = ("failed_answer", "collision", "off_road", "no_plan")

_POLICIES: dict[tuple[str, str], Policy] = {}


def driver_policy(spec: str, view: str) -> Policy:
    """The policy of a driver spec, built once per process and kept; ``ValueError`` with a
    one-line reason for a spec that cannot drive: the planner itself (its rollouts are the clean
    ones), a baseline that answers from logged futures, an unknown view, a compact model of the
    other view."""
    if view not in VIEWS:
        raise ValueError(f"unknown view {view!r}; choose from {', '.join(VIEWS)}")
    if spec.partition(":")[0] == PLANNER_PREFIX:
        raise ValueError(
            f"{spec}: the planner's own rollouts are the clean ones; a recovery driver is a "
            "model (compact:RUN_DIR, hf:, openai:, baseline:ctra, ...)"
        )
    key = (spec, view)
    if key not in _POLICIES:
        policy = make_policy(spec)
        runner = getattr(policy, "runner", None)
        if getattr(runner, "view", None):
            from stylevla.compact.runner import check_view

            try:
                check_view(runner, view, "--recovery-view")
            except ValueError:
                policy.close()
                raise
        _POLICIES[key] = policy
    return _POLICIES[key]


def check_driver(spec: str, view: str) -> None:
    """``ValueError`` with a one-line reason when ``spec`` cannot drive (``driver_policy``). The
    model built to check it is released: the build's workers build their own, and a large model
    is not kept in the parent beside them."""
    driver_policy(spec, view)
    _POLICIES.pop((spec, view)).close()


class LookaheadPlanner:
    """The rollout's planner, keeping the results the drivers planned ahead (module docstring):
    ``plan`` answers a state planned ahead from the kept result (once), any other by planning.
    One per rollout: what was planned ahead and never executed goes with it."""

    def __init__(self, planner: FrenetStylePlanner) -> None:
        self._planner = planner
        self._ahead: dict[tuple[EgoState, tuple[str, ...]], StepResult] = {}

    @property
    def world(self):
        return self._planner.world

    @property
    def config(self) -> PlannerConfig:
        return self._planner.config

    @property
    def route(self):
        """The rollout's ``RouteGeometry`` (the planner's own: the route section of a prompt)."""
        return self._planner.route

    def plan_ahead(self, state: EgoState, styles: tuple[str, ...]) -> StepResult | None:
        """The planner's result from ``state``, kept for the rollout; None where the planner
        cannot plan from it at all (frenetix raises, e.g. for a state heading against the
        reference path: the model turned the car around)."""
        key = (state, tuple(styles))
        if key not in self._ahead:
            try:
                self._ahead[key] = self._planner.plan(state, styles)
            except Exception:  # a state the planner cannot start from: the model's tick fails
                return None
        return self._ahead[key]

    def plan(self, state: EgoState, styles: tuple[str, ...]) -> StepResult:
        kept = self._ahead.pop((state, tuple(styles)), None)
        return kept if kept is not None else self._planner.plan(state, styles)


@dataclass(frozen=True)
class RolloutContext:
    """What the drivers of one rollout share: the episode, the model and what it is shown, the
    closed loop's checks and the rollout's planner (``model_drivers`` builds it)."""

    episode: Episode
    policy: Policy
    spec: str  #: the driver as named (recorded with each episode)
    view: str
    views: Views
    checks: EgoChecks
    planner: LookaheadPlanner
    styles: tuple[str, ...]  #: the rollout's styles, as the rollout plans them
    horizon_s: float


class ModelDriver:
    """The executed motion of one style of one model-driven rollout (module docstring)."""

    def __init__(self, context: RolloutContext, style: str, seed: int) -> None:
        self.context = context
        self.style = style
        self.command = episode_command(context.episode, style, seed, held_out=False)
        self.executed: list[EgoState] = []
        self.tracker = PerfectTracker()
        self.ticks = 0
        self.counts: Counter[str] = Counter()

    def _model_tick(self, state: EgoState) -> tuple[list[EgoState], EgoState] | str:
        """The model's tick from ``state`` (its 0.1 s states from ``state`` on and the state it
        reaches), or why the planner's replaces it."""
        c = self.context
        asked = ask_policy(
            c.policy, c.views, c.view, c.episode, self.style, self.command,
            state, self.executed, c.horizon_s, self.ticks, route=c.planner.route,
        )  # fmt: skip
        if not asked.ok:
            return "failed_answer"
        plan = asked.plan(state)
        states = [state]
        for _ in range(ANSWER_STRIDE):
            nxt = self.tracker.step(states[-1], plan)
            if c.checks.collision(nxt) is not None:
                return "collision"
            if c.checks.off_road(nxt) > OFF_ROAD_M:
                return "off_road"
            states.append(nxt)
        ahead = c.planner.plan_ahead(states[-1], c.styles)
        if ahead is None or ahead.trajectories.get(self.style) is None:
            return "no_plan"
        return states[:-1], states[-1]

    def apply(self, executed: list[EgoState], end: EgoState) -> tuple[list[EgoState], EgoState]:
        """The tick to execute: the model's from the planning state ``executed[0]``, or the
        planner's (``executed``, ``end``) where the model's fails (module docstring)."""
        chosen = self._model_tick(executed[0])
        self.ticks += 1
        if isinstance(chosen, str):
            self.counts[chosen] += 1
            chosen = (executed, end)
        else:
            self.counts["model"] += 1
        self.executed.extend(chosen[0])
        return chosen

    def summary(self) -> dict[str, Any]:
        """What the build records with the episode: the model's ticks and the interventions."""
        return {
            "driver": self.context.spec,
            "driver_ticks": self.ticks,
            "model_ticks": int(self.counts["model"]),
            "interventions": {k: int(self.counts[k]) for k in INTERVENTIONS},
        }


def model_drivers(
    episode: Episode,
    spec: str,
    view: str,
    styles: tuple[str, ...],
    config: PlannerConfig,
    seed: int,
) -> tuple[dict[str, ModelDriver], LookaheadPlanner, Views]:
    """One ``ModelDriver`` per style of one rollout of ``episode`` (``seed``: the rollout's, which
    picks the commands), the planner the rollout must use (``rollout_rows(planner=...)``: the
    drivers plan ahead with it) and the renderers they share (close them after the rollout)."""
    from stylevla.drive.agents import AgentWorld

    policy = driver_policy(spec, view)
    policy.start_episode(episode)
    context = RolloutContext(
        episode=episode,
        policy=policy,
        spec=spec,
        view=view,
        views=Views(episode),
        checks=EgoChecks(episode, AgentWorld(episode, "replay").table),
        planner=LookaheadPlanner(FrenetStylePlanner(episode, config, styles)),
        styles=tuple(styles),
        horizon_s=config.horizon_s,
    )
    drivers = {s: ModelDriver(context, s, seed) for s in styles}
    return drivers, context.planner, context.views


class ModelDrivers:
    """``dataset.build.RecoveryDrivers`` of this module. Stateless: pickles by reference to
    spawned and Ray workers, each of which builds its own model on first use."""

    check = staticmethod(check_driver)
    __call__ = staticmethod(model_drivers)


#: What ``build --recovery-driver`` hands ``dataset.build.build_dataset``.
MODEL_DRIVERS = ModelDrivers()
