"""Who answers a tick of the closed loop: any evaluation runner, or the project's planner.

Design: a ``Policy`` gets a ``Tick`` (the prompt written by ``export.prompts`` from the driven
states, the frame of the view, the ego state and the commanded style) and returns a
``TickAnswer``: the answer text, which the loop parses with the evaluation's parser like any
model's, and — for the planner only — its dense 0.1 s plan. ``ModelPolicy`` wraps a runner of
``eval.runners.make_runner``: the compact model gets the rendered frame as an array (its batched
``answer_arrays``, no PNG), the physics baselines read the prompt alone, every other runner an
``EvalSample`` whose image is the frame written as PNG (one file per worker, rewritten each
tick). Runners that answer from an export's planner futures (ground truth, oracle,
rollout-style) cannot drive: there is no logged future in closed loop; ``planner:STYLE`` is the
reference instead. ``make_policy`` picks the family by the spec's prefix.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from stylevla.drive.tracker import Plan
from stylevla.export.prompts import DEFAULT_TEMPLATE, PromptTemplate
from stylevla.scenarios.load import EgoState, Episode

#: Prefix of the project's planner as a driver (``planner:STYLE|commanded``).
PLANNER_PREFIX = "planner"
#: Baselines that answer from an export's logged futures: they have nothing to say in closed loop.
EXPORT_ONLY = ("baseline:ground-truth", "baseline:oracle", "baseline:rollout-style")


@dataclass(frozen=True)
class Tick:
    """What a policy is asked at one 0.5 s tick."""

    episode: Episode  #: the episode as driven (its obstacle table is the live one)
    style: str  #: the commanded style
    state: EgoState  #: the ego now, scenario coordinates
    prompt: str  #: the human turn without the image token
    image: np.ndarray | None  #: the view's frame (H, W, 3) uint8 RGB, None if not needed
    horizon_s: float
    index: int  #: tick number in the episode


@dataclass(frozen=True)
class TickAnswer:
    """A policy's answer: ``text`` (parsed by the loop); ``plan`` a dense plan to follow instead
    of the parsed states (the planner's); ``failure`` a reason the policy has no answer."""

    text: str
    plan: Plan | None = None
    failure: str | None = None


class Policy(Protocol):
    name: str
    settings: dict[str, Any]
    needs_image: bool
    template: PromptTemplate

    def start_episode(self, episode: Episode) -> None: ...

    def answer(self, tick: Tick) -> TickAnswer: ...

    def close(self) -> None: ...


class ModelPolicy:
    """An evaluation runner as a driver (module docstring)."""

    def __init__(self, runner) -> None:
        from stylevla.eval.runners.baselines import PhysicsBaseline

        self.runner = runner
        self.name = runner.name
        self.settings = dict(runner.settings)
        self.template: PromptTemplate = getattr(runner, "template", DEFAULT_TEMPLATE)
        self._physics = isinstance(runner, PhysicsBaseline)
        self._arrays = hasattr(runner, "answer_arrays") and hasattr(runner, "frame")
        self.needs_image = not self._physics
        self._image_dir: str | None = None

    def start_episode(self, episode: Episode) -> None:
        return None

    def answer(self, tick: Tick) -> TickAnswer:
        if self._physics:
            return TickAnswer(self.runner.answer(tick.prompt, tick.horizon_s))
        if self._arrays:
            from PIL import Image

            frame = self.runner.frame(Image.fromarray(tick.image))
            return TickAnswer(self.runner.answer_arrays([tick.prompt], [frame])[0])
        return TickAnswer(self.runner.predict(self._sample(tick)))

    def _sample(self, tick: Tick):
        from stylevla.dataset.store import atomic_write_bytes
        from stylevla.eval.samples import EvalSample
        from stylevla.render.png import encode_png

        if self._image_dir is None:
            self._image_dir = tempfile.mkdtemp(prefix="stylevla-drive-")
        path = Path(self._image_dir) / f"frame-{os.getpid()}.png"
        atomic_write_bytes(path, encode_png(tick.image))
        return EvalSample(
            id=f"{tick.episode.scenario_id}__{tick.episode.planning_problem_id}__{tick.style}"
            f"__tick{tick.index:04d}",
            image_path=path,
            prompt=tick.prompt,
            answer="",
            meta={
                "style": tick.style,
                "horizon": tick.horizon_s,
                "scenario_id": tick.episode.scenario_id,
                "current_state": [0.0, 0.0, float(tick.state.v), float(tick.state.a), 0.0],
            },
        )

    def close(self) -> None:
        import shutil

        self.runner.close()
        if self._image_dir is not None:
            shutil.rmtree(self._image_dir, ignore_errors=True)


def make_policy(spec: str, planner_config=None, **runner_options: Any) -> Policy:
    """The driver for ``spec``: ``planner:STYLE|commanded`` (``planner_runner``) or any runner
    spec of ``eval.runners`` (``runner_options`` as ``eval.cli_glue.runner_from_options`` takes
    them). ``ValueError`` for a spec that cannot drive."""
    prefix, _, rest = spec.partition(":")
    if prefix == PLANNER_PREFIX:
        from stylevla.drive.planner_runner import PlannerPolicy

        return PlannerPolicy(rest, planner_config)
    if spec in EXPORT_ONLY:
        raise ValueError(
            f"{spec} answers from an export's logged planner futures, which a closed loop does "
            "not have; use planner:STYLE or planner:commanded as the reference"
        )
    from stylevla.eval.cli_glue import runner_from_options

    return ModelPolicy(runner_from_options(spec, **runner_options))
