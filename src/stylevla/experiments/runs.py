"""Plain functions behind ``stylevla train`` / ``stylevla merge`` (the click layer wires them).

Design: the CLI only parses options; these functions load the config (YAML + ``key=value``
overrides), run ``train`` or ``merge`` and return the output path, so they are testable and
usable from ``accelerate launch -m stylevla train ...`` alike.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from stylevla.train.config import config_from_dict, is_compact, load_config_dict


def main_train(
    config_path: str | os.PathLike[str] | None,
    overrides: Sequence[str] = (),
    deepspeed: str | os.PathLike[str] | None = None,
    progress=None,
) -> Path:
    """Train with the YAML ``config_path`` plus ``overrides`` (``key=value``); ``deepspeed`` is
    a DeepSpeed JSON (e.g. ``configs/deepspeed/zero2.json``). A config with ``model: compact``
    trains the compact VLA (``progress(step, total, logs)`` is called per step). Returns the
    run directory."""
    data = load_config_dict(config_path, list(overrides))
    if is_compact(data):
        from stylevla.compact.train import CompactConfig, train_compact

        if deepspeed is not None:
            raise ValueError("the compact model trains on one CPU/GPU process: drop --deepspeed")
        return train_compact(config_from_dict(data, CompactConfig), progress=progress)
    from stylevla.train.trainer import train

    cfg = config_from_dict(data)
    return train(cfg, deepspeed=str(deepspeed) if deepspeed is not None else None)


def main_merge(checkpoint: str | os.PathLike[str], out: str | os.PathLike[str]) -> Path:
    """Merge the LoRA adapter of ``checkpoint`` into its base model and save it to ``out``."""
    from stylevla.train.trainer import merge

    return merge(checkpoint, out)
