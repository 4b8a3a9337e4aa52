"""``compact:RUN_DIR`` — the compact VLA behind the evaluation harness and ``stylevla serve``.

Design: the runner sees what every runner sees (prompt text + frame, or OpenAI chat messages)
and answers the JSON of ``shared/DESIGN.md``; the same ``encode_inputs`` path as training turns
them into tensors. ``predict_batch`` answers many prompts in one forward pass (benchmarks,
bulk use). Inference runs under ``torch.inference_mode`` and a lock: torch modules are not
meant to be called from several threads at once, and the evaluation runs runners threaded.
The whole answer path (network, motion prior, de-normalisation, cruise gate) is traced and
frozen once per runner (``torch.jit.freeze``: weights inlined as constants, batch norm folded,
no Python between the ops), which halves the batch-1 time; where tracing is unavailable the
same function runs eagerly. (``torch.jit.optimize_for_inference`` on top was measured slower here:
0.83–1.10 vs 0.70–1.00 ms at batch 1, docs/benchmarks.md.)
"""

from __future__ import annotations

import os
import threading
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stylevla.compact.data import encode_inputs, image_array, load_image
from stylevla.compact.model import CompactVLA
from stylevla.compact.pretrained import resolve_model_path
from stylevla.compact.prompt_inputs import ROUTE_PRESENT_INDEX, STATE_VECTOR_DIM
from stylevla.compact.text import TEXT_DIM
from stylevla.compact.train import (
    load_model,
    load_model_template,
    load_model_view,
    predict_physical,
)
from stylevla.eval.runners.base import Runner, RunnerContext, decode_data_url, last_user_turn
from stylevla.eval.samples import EvalSample
from stylevla.export.answer import format_states
from stylevla.kinematics import FUTURE_DT
from stylevla.train.data import Normalizer


class CompactRunner(Runner):
    """A trained compact model (a RUN_DIR, its ``final/`` or a checkpoint)."""

    def __init__(
        self, path: str | os.PathLike[str], threads: int | None = None, name: str | None = None
    ) -> None:
        """``name``: the spec recorded in runs (default ``compact:PATH``)."""
        path = Path(path)
        model, self.normalizer, self.encoder = load_model(path)
        self.template = load_model_template(path)
        #: the view it was trained on (None: saved without its config); eval and drive check it
        self.view = load_model_view(path)
        self.model = model.fused_for_inference()
        if threads:
            torch.set_num_threads(int(threads))
        self._policy = _frozen_policy(self.model, self.normalizer)
        cfg = self.model.config
        super().__init__(
            name or f"compact:{path}",
            {
                "checkpoint": str(path),
                "view": self.view,
                "image_size": cfg.image_size,
                "horizon_steps": cfg.horizon_steps,
                "parameters": sum(p.numel() for p in self.model.parameters()),
                "decoding": "deterministic regression (no sampling)"
                + (", cruise gate" if cfg.cruise_gate else "")
                + (", style heads mixed by the command" if cfg.style_heads else ""),
                "image_crop": None if cfg.image_crop is None else list(cfg.image_crop),
            },
        )
        self._lock = threading.Lock()

    def predict_arrays(self, prompts: Sequence[str], images: Sequence[np.ndarray]) -> np.ndarray:
        """(N, T, 5) physical states for prompts and frames already made ``image_array``s."""
        batch = encode_inputs(prompts, images, self.template)
        if self.model.config.route_features and not batch.states[:, ROUTE_PRESENT_INDEX].all():
            raise ValueError(
                "this model reads the prompt's Route Ahead section (it was trained on an "
                "`export --route` export) and a prompt has none; write it with the model's "
                "prompt template (final/prompt_template.json)"
            )
        text = self.encoder.encode(batch.commands)
        with self._lock, torch.inference_mode():
            pred = self._policy(
                torch.from_numpy(batch.images),
                torch.from_numpy(text),
                torch.from_numpy(batch.states),
                torch.from_numpy(batch.speeds),
                torch.from_numpy(batch.yaw_rates),
            )
        out = pred.numpy().astype(np.float64)
        steps = self.model.config.horizon_steps
        asked = {round(float(h) / FUTURE_DT) for h in batch.horizons if np.isfinite(h)}
        if asked - {steps}:
            raise ValueError(
                f"the prompt asks for {sorted(asked)} states; this model predicts {steps}"
            )
        return out

    def answer_arrays(self, prompts: Sequence[str], images: Sequence[np.ndarray]) -> list[str]:
        """Answer texts (the JSON of DESIGN.md) for prompts and ``image_array`` frames."""
        return [format_states(s) for s in self.predict_arrays(prompts, images)]

    def frame(self, image: Any) -> np.ndarray:
        """A PIL frame as this model's input array (its size and crop)."""
        cfg = self.model.config
        return image_array(image, cfg.image_size, cfg.image_crop)

    def predict_batch(self, prompts: Sequence[str], images: Sequence[Any]) -> list[str]:
        """Answer texts for prompts and PIL frames, in one forward pass."""
        return self.answer_arrays(prompts, [self.frame(im) for im in images])

    def predict(self, sample: EvalSample) -> str:
        cfg = self.model.config
        image = load_image(sample.image_path, cfg.image_size, cfg.image_crop)
        return self.answer_arrays([sample.prompt], [image])[0]

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        prompt, urls = last_user_turn(messages)
        if not urls:
            raise ValueError("the compact model needs the frame: send an image_url part")
        return self.predict_batch([prompt], [decode_data_url(urls[0])])[0]


class _Policy(torch.nn.Module):
    """``predict_physical`` of one model and normaliser as a module (so it can be traced)."""

    def __init__(self, model: torch.nn.Module, normalizer: Normalizer) -> None:
        super().__init__()
        self.model = model
        self.normalizer = normalizer

    def forward(self, images, text, states, speeds, yaw_rates) -> torch.Tensor:
        return predict_physical(
            self.model, self.normalizer, images, text, states, speeds, yaw_rates
        )


def _frozen_policy(model: CompactVLA, normalizer: Normalizer) -> Callable[..., torch.Tensor]:
    """``predict_physical`` traced on a one-sample example and frozen for inference (the batch
    size stays free), or the eager function where tracing fails."""
    policy = _Policy(model, normalizer).eval()
    cfg = model.config
    example = (
        torch.zeros(1, 3, cfg.image_size, cfg.image_size, dtype=torch.uint8),
        torch.zeros(1, TEXT_DIM),
        torch.zeros(1, STATE_VECTOR_DIM),  # what encode_inputs gives; the model reads its part
        torch.ones(1),
        torch.zeros(1),
    )
    with warnings.catch_warnings(), torch.inference_mode():
        warnings.simplefilter("ignore")  # torch.jit is deprecated in favour of torch.compile
        try:
            frozen = torch.jit.freeze(torch.jit.trace(policy, example, check_trace=False))
            frozen(*example)
            return frozen
        except Exception as exc:  # a torch without (working) jit: same answers, slower
            problem = exc
    warnings.warn(f"compact: tracing failed ({problem}); answering eagerly", stacklevel=2)
    return policy


def from_spec(name: str, context: RunnerContext, **settings: Any) -> CompactRunner:
    """``compact:RUN_DIR``, ``compact:pretrained``, ``compact:pretrained-bev`` or
    ``compact:pretrained-route`` (the shipped
    models) for the runner registry (``eval.runners``); with an export in ``context``, one of
    the other view is refused (``check_view``)."""
    # the spec as asked is the run's name (reports say compact:pretrained, not the folder)
    runner = CompactRunner(resolve_model_path(name), name=f"compact:{name}", **settings)
    if context.export_dir is not None:
        from stylevla.export.llava import export_view

        check_view(runner, export_view(context.export_dir), f"the export {context.export_dir}")
    return runner


def check_view(runner: CompactRunner, view: str | None, what: str) -> None:
    """``ValueError`` when ``runner`` was trained on another view than ``what`` shows (``view``);
    silent when either is unknown."""
    if runner.view and view and runner.view != view:
        raise ValueError(
            f"{runner.name} was trained on {runner.view.upper()} frames but {what} gives "
            f"{view.upper()} frames; use a {view.upper()} model or the {runner.view} view"
        )
