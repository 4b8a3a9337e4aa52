"""Model runners for evaluation and serving, found by the prefix of a model spec.

Design: ``RUNNERS`` maps each prefix to ``"module:function"`` — the module's
``from_spec(name, context, **settings)`` — and the module is imported only when its prefix is
asked for (as lerobot's policy factory does), so ``import stylevla.eval`` stays light and the
evaluation package imports no model package (``compact``, transformers, openai) at all.
"""

from __future__ import annotations

import importlib
import os
from typing import Any

from stylevla.eval.runners.base import (
    DEFAULT_API_KEY_ENV,
    Runner,
    RunnerContext,
    sample_messages,
)

#: prefix → ``"module:from_spec"`` of the runner family.
RUNNERS: dict[str, str] = {
    "baseline": "stylevla.eval.runners.baselines:from_spec",
    "openai": "stylevla.eval.runners.openai_runner:from_spec",
    "hf": "stylevla.eval.runners.hf_runner:from_spec",
    "compact": "stylevla.compact.runner:from_spec",
}
#: How each prefix is written (``stylevla eval --help``, error messages).
RUNNER_USAGE: dict[str, str] = {
    "baseline": "baseline:NAME (ground-truth, constant-velocity, constant-acceleration, ctra, "
    "oracle, rollout-style)",
    "openai": "openai:NAME --base-url URL (any OpenAI-compatible server)",
    "hf": "hf:PATH[:ADAPTER] (a local transformers VLM, optionally with a LoRA adapter)",
    "compact": "compact:RUN_DIR (a trained compact VLA), compact:pretrained (the shipped FPV one), "
    "compact:pretrained-bev (the shipped BEV one) or compact:pretrained-route (FPV, prompts of "
    "export --route)",
}


def make_runner(
    spec: str,
    base_url: str | None = None,
    api_key_env: str = DEFAULT_API_KEY_ENV,
    export_dir: str | os.PathLike[str] | None = None,
    **settings: Any,
) -> Runner:
    """The runner for ``spec`` (``PREFIX:NAME``, prefixes in ``RUNNERS``):

    - ``baseline:ground-truth|constant-velocity|constant-acceleration|ctra|oracle|rollout-style``
      (``export_dir``: the export's template, and the samples for served reference answers);
    - ``openai:NAME`` with ``base_url`` (any OpenAI-compatible server), the key read from the
      env var ``api_key_env``; ``settings``: temperature, max_tokens, timeout, max_retries,
      backoff, rate_limit, top_p, seed, system;
    - ``hf:PATH[:ADAPTER]`` a local transformers VLM, optionally with a peft LoRA adapter;
      ``settings``: max_new_tokens, device, dtype;
    - ``compact:RUN_DIR`` a trained compact VLA (``stylevla.compact``), ``compact:pretrained``
      the one shipped in the package (its model card beside it); ``settings``: threads.

    Settings a runner does not know are an error (``TypeError``)."""
    prefix, sep, rest = spec.partition(":")
    if not sep or not rest:
        raise ValueError(f"model spec must look like PREFIX:NAME, got {spec!r}")
    if prefix not in RUNNERS:
        known = ", ".join(f"{p}:" for p in RUNNERS)
        raise ValueError(f"unknown model prefix {prefix!r} in {spec!r}; use {known}")
    module, _, name = RUNNERS[prefix].partition(":")
    factory = getattr(importlib.import_module(module), name)
    return factory(rest, RunnerContext(base_url, api_key_env, export_dir), **settings)


__all__ = [
    "RUNNERS",
    "RUNNER_USAGE",
    "Runner",
    "RunnerContext",
    "make_runner",
    "sample_messages",
]
