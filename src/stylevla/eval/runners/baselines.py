"""Reference baselines: ground truth and physics extrapolations of the ego history.

Design: a physics baseline reads what a model reads, the prompt text, with the project's one
prompt reader (``export.prompt_parse``, the export's template): the Ego Vehicle History table
(0.5 s at 10 Hz, ego frame, oldest first; the last row is the current state at t = 0) and the
horizon of the answer instruction. So in-process evaluation and ``stylevla serve`` (which only
gets the prompt) give the same answer text, from the same rounded numbers a model sees. It
returns T = horizon / 0.5 s states formatted with ``export.answer.format_states``, from the
project's one set of motion models (``kinematics``):

- constant velocity: v constant, a = 0, heading kept;
- constant acceleration: the current a along the current heading, which is exactly the paper's
  kinematic equation (``kinematics.extrapolate_positions``) chained; the vehicle stops at v = 0
  instead of reversing (a = 0 from then on);
- CTRA: constant turn rate (least-squares slope of the unwrapped history headings) and constant
  acceleration, integrated in small steps; also stops at v = 0.

Ground truth returns the export's answer text (sanity check: score 1.0). Two references for the
command-response test (``eval.counterfactual``, ``eval.command_response``) answer from the
sample's ``meta.style_futures``: ``oracle`` gives the *requested* style's planner future (the
ceiling: command response 100 %, effect size 1; on a counterfactual query it equals ground truth)
and ``rollout-style`` the future of the style whose rollout produced the state, whatever the
command says (a perfect history reader: the oracle's factual Score, command response 0). Served,
these three only have the prompt, so they need the export (``stylevla serve --export-dir``) and
look the prompt text up among its samples and their counterfactual queries.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from stylevla.eval.counterfactual import counterfactual_queries, state_style, style_futures
from stylevla.eval.runners.base import Runner, RunnerContext, last_user_turn
from stylevla.eval.samples import DEFAULT_HORIZON, EvalSample, load_samples
from stylevla.export.answer import format_states
from stylevla.export.llava import export_template, read_export_meta
from stylevla.export.prompt_parse import parse_prompt
from stylevla.export.prompts import DEFAULT_TEMPLATE, PromptTemplate
from stylevla.export.splits import SPLITS
from stylevla.kinematics import (
    FUTURE_DT,
    constant_acceleration,
    constant_velocity,
    ctra,
    fit_yaw_rate,
)


def _current(history: np.ndarray) -> np.ndarray:
    """(5,) ``[x, y, v, a, heading]`` of the last history row; missing a → 0, missing x, y or
    heading → 0, a missing speed is an error."""
    x, y, v, a, h = (float(c) for c in history[-1, 1:6])
    if not math.isfinite(v):
        raise ValueError("the current speed is missing from the ego history")
    x, y, h = (c if math.isfinite(c) else 0.0 for c in (x, y, h))
    return np.array([x, y, v, a if math.isfinite(a) else 0.0, h])


def _n_states(horizon: float) -> int:
    n = round(horizon / FUTURE_DT)
    if n < 1 or abs(n * FUTURE_DT - horizon) > 1e-6:
        raise ValueError(f"horizon must be a positive multiple of {FUTURE_DT} s, got {horizon}")
    return n


#: Each physics baseline as (history (K, 6), number of states) → (T, 5) states.
PHYSICS: dict[str, Callable[[np.ndarray, int], np.ndarray]] = {
    "constant-velocity": lambda hist, n: constant_velocity(_current(hist), n),
    "constant-acceleration": lambda hist, n: constant_acceleration(_current(hist), n),
    "ctra": lambda hist, n: ctra(_current(hist), fit_yaw_rate(hist[:, 0], hist[:, 5]), n),
}
BASELINES: tuple[str, ...] = ("ground-truth", *PHYSICS, "oracle", "rollout-style")


class PhysicsBaseline(Runner):
    """A physics extrapolation of the prompt's ego history (see the module docstring); the
    prompt is read with ``template`` (the export's, when made with ``export_dir``)."""

    def __init__(self, kind: str, template: PromptTemplate = DEFAULT_TEMPLATE) -> None:
        if kind not in PHYSICS:
            raise ValueError(f"unknown physics baseline {kind!r}; one of {', '.join(PHYSICS)}")
        super().__init__(f"baseline:{kind}", {"kind": kind, "source": "prompt ego history"})
        self._fn = PHYSICS[kind]
        self.template = template

    def answer(self, prompt: str, horizon: float | None = None) -> str:
        """The answer text for ``prompt``: the horizon its answer instruction asks for, else
        ``horizon``, else the standard 3 s."""
        parsed = parse_prompt(prompt, self.template)
        h = parsed.horizon or horizon or DEFAULT_HORIZON
        return format_states(self._fn(parsed.history, _n_states(float(h))))

    def predict(self, sample: EvalSample) -> str:
        return self.answer(sample.prompt, sample.horizon)

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        prompt, _ = last_user_turn(messages)
        return self.answer(prompt)


#: Baselines that answer from the export's planner futures instead of the prompt.
EXPORT_ANSWERS: tuple[str, ...] = ("ground-truth", "oracle", "rollout-style")


def _export_answer(kind: str, sample: EvalSample) -> str:
    """The answer text of ``kind`` (one of ``EXPORT_ANSWERS``) for ``sample``."""
    if kind == "ground-truth":
        return sample.answer
    style = sample.meta.get("style") if kind == "oracle" else state_style(sample.meta)
    futures = style_futures(sample.meta)
    if style not in futures:
        raise ValueError(f"sample {sample.id} has no {style} future in its meta")
    return format_states(futures[style])


class ExportAnswerBaseline(Runner):
    """Answers from the export (``EXPORT_ANSWERS``): in-process from the sample, served by looking
    the prompt text up among the export's samples (all splits) and their counterfactual queries
    (the export's seed, every style), given at construction."""

    def __init__(self, kind: str, export_dir: str | os.PathLike[str] | None = None) -> None:
        if kind not in EXPORT_ANSWERS:
            raise ValueError(
                f"unknown export baseline {kind!r}; one of {', '.join(EXPORT_ANSWERS)}"
            )
        super().__init__(f"baseline:{kind}", {"kind": kind})
        self.kind = kind
        self._by_prompt: dict[str, EvalSample] = {}
        if export_dir is not None:
            export_dir = Path(export_dir)
            seed = int((read_export_meta(export_dir).get("settings") or {}).get("seed") or 0)
            for split in SPLITS:
                try:
                    samples = load_samples(export_dir, split)
                except FileNotFoundError:
                    continue
                queries = counterfactual_queries(samples, "all", seed=seed)
                self._by_prompt.update({s.prompt: s for s in [*samples, *queries]})

    def predict(self, sample: EvalSample) -> str:
        return _export_answer(self.kind, sample)

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        prompt, _ = last_user_turn(messages)
        if not self._by_prompt:
            raise ValueError(
                f"{self.name} needs the export to answer served requests "
                "(start the server with --export-dir)"
            )
        try:
            return _export_answer(self.kind, self._by_prompt[prompt])
        except KeyError:
            raise ValueError("the prompt is not a sample of the export") from None


def from_spec(name: str, context: RunnerContext, **settings: Any) -> Runner:
    """``baseline:NAME`` for the runner registry (``eval.runners``)."""
    return make_baseline(name, export_dir=context.export_dir, **settings)


def make_baseline(
    name: str, export_dir: str | os.PathLike[str] | None = None, **settings: Any
) -> Runner:
    """The baseline called ``name`` (one of ``BASELINES``); baselines take no settings."""
    if settings:
        raise TypeError(f"baselines take no settings, got {sorted(settings)}")
    if name in EXPORT_ANSWERS:
        return ExportAnswerBaseline(name, export_dir)
    if name in PHYSICS:
        template = DEFAULT_TEMPLATE if export_dir is None else export_template(export_dir)
        return PhysicsBaseline(name, template)
    raise ValueError(f"unknown baseline {name!r}; one of {', '.join(BASELINES)}")
