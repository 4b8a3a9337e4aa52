"""Inputs and targets of the compact model, built once per export split.

Design: ``encode_inputs`` is the one preprocessing path, shared by training, the runner and
the server: prompt text → ``PromptInputs`` → state vector + current speed + command embedding;
frame → uint8 (3, S, S). ``load_split`` applies it to every sample of ``llava_{split}.json``
and keeps the result as arrays in memory (a few thousand samples are a few hundred MB at most),
cached as ``.npz`` in ``cache_dir`` so resumed runs and ablation variants do not decode the
frames again. Targets are the answer's (T, 5) states (``parse_answer_strict``).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stylevla.compact.prompt_inputs import parse_prompt, state_vector
from stylevla.eval.runners.baselines import fit_yaw_rate
from stylevla.eval.samples import load_samples
from stylevla.export.answer import parse_answer_strict

#: Bound of the history's fitted yaw rate used by the motion prior (rad/s): a noisy fit on a
#: slow vehicle must not make the prior spin.
MAX_PRIOR_YAW_RATE = 1.0
#: Bumped when the cached arrays change meaning.
CACHE_VERSION = 2


def image_array(image, size: int) -> np.ndarray:
    """A PIL image as (3, size, size) uint8 (resized bilinearly, aspect not kept)."""
    from PIL import Image

    im = image.convert("RGB").resize((size, size), Image.BILINEAR, reducing_gap=2.0)
    return np.asarray(im, dtype=np.uint8).transpose(2, 0, 1).copy()


def load_image(path: str | os.PathLike[str], size: int) -> np.ndarray:
    """The frame at ``path`` as ``image_array``."""
    from PIL import Image

    with Image.open(path) as im:
        return image_array(im, size)


@dataclass
class CompactBatch:
    """Model inputs of N samples (numpy; the trainer and runner make tensors)."""

    images: np.ndarray  #: (N, 3, S, S) uint8
    commands: list[str]
    states: np.ndarray  #: (N, STATE_DIM) float32
    speeds: np.ndarray  #: (N,) float32 current ego speed
    horizons: np.ndarray  #: (N,) float32 asked horizon (s)
    yaw_rates: np.ndarray  #: (N,) float32 yaw rate fitted to the history (rad/s), bounded

    def __len__(self) -> int:
        return len(self.commands)


def encode_inputs(prompts: Sequence[str], images: Sequence[np.ndarray]) -> CompactBatch:
    """``CompactBatch`` of prompt texts and already-converted frames (``image_array``)."""
    parsed = [parse_prompt(p) for p in prompts]
    return CompactBatch(
        images=np.stack(images) if images else np.zeros((0, 3, 1, 1), np.uint8),
        commands=[p.command for p in parsed],
        states=np.stack([state_vector(p) for p in parsed]).astype(np.float32),
        speeds=np.array([p.current_speed for p in parsed], dtype=np.float32),
        horizons=np.array([p.horizon for p in parsed], dtype=np.float32),
        yaw_rates=np.array(
            [
                np.clip(fit_yaw_rate(p.history), -MAX_PRIOR_YAW_RATE, MAX_PRIOR_YAW_RATE)
                for p in parsed
            ],
            dtype=np.float32,
        ),
    )


@dataclass
class CompactSplit:
    """One export split as arrays: inputs, targets and what identifies each sample."""

    ids: list[str]
    styles: list[str]
    inputs: CompactBatch
    targets: np.ndarray  #: (N, T, 5) physical ``[x, y, v, a, heading]``
    current: np.ndarray  #: (N, 5) current ego state in the ego frame

    def __len__(self) -> int:
        return len(self.ids)

    def subset(self, n: int | None) -> CompactSplit:
        """The first ``n`` samples (data-scaling study); all when ``n`` is None."""
        if n is None or n >= len(self):
            return self
        b = self.inputs
        return CompactSplit(
            ids=self.ids[:n],
            styles=self.styles[:n],
            inputs=CompactBatch(
                b.images[:n],
                b.commands[:n],
                b.states[:n],
                b.speeds[:n],
                b.horizons[:n],
                b.yaw_rates[:n],
            ),
            targets=self.targets[:n],
            current=self.current[:n],
        )


def _cache_path(cache_dir: Path, export_dir: Path, split: str, size: int) -> Path:
    meta = export_dir / "export_meta.json"
    stamp = meta.read_bytes() if meta.is_file() else str(export_dir.resolve()).encode()
    key = hashlib.sha256(stamp + f"|{split}|{size}|v{CACHE_VERSION}".encode()).hexdigest()[:16]
    return cache_dir / f"{split}-{size}-{key}.npz"


def load_split(
    export_dir: str | os.PathLike[str],
    split: str,
    image_size: int,
    cache_dir: str | os.PathLike[str] | None = None,
    progress=None,
) -> CompactSplit:
    """``CompactSplit`` of ``llava_{split}.json`` (``FileNotFoundError`` if the split is
    missing, ``ValueError`` if it is empty). ``progress(done, total)`` is called while frames
    are decoded."""
    export_dir = Path(export_dir)
    cache = _cache_path(Path(cache_dir), export_dir, split, image_size) if cache_dir else None
    if cache is not None and cache.is_file():
        with np.load(cache, allow_pickle=False) as z:
            return CompactSplit(
                ids=list(z["ids"]),
                styles=list(z["styles"]),
                inputs=CompactBatch(
                    z["images"],
                    list(z["commands"]),
                    z["states"],
                    z["speeds"],
                    z["horizons"],
                    z["yaw_rates"],
                ),
                targets=z["targets"],
                current=z["current"],
            )
    samples = load_samples(export_dir, split)
    if not samples:
        raise ValueError(f"{export_dir}: split {split!r} has no samples")
    images = []
    for i, s in enumerate(samples):
        images.append(load_image(s.image_path, image_size))
        if progress is not None:
            progress(i + 1, len(samples))
    out = CompactSplit(
        ids=[s.id for s in samples],
        styles=[str(s.meta.get("style", "")) for s in samples],
        inputs=encode_inputs([s.prompt for s in samples], images),
        targets=np.stack([parse_answer_strict(s.answer) for s in samples]).astype(np.float32),
        current=np.array(
            [s.meta.get("current_state") or [0, 0, 0, 0, 0] for s in samples], dtype=np.float32
        ),
    )
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp.npz")
        b = out.inputs
        np.savez(
            tmp,
            ids=np.array(out.ids),
            styles=np.array(out.styles),
            images=b.images,
            commands=np.array(b.commands),
            states=b.states,
            speeds=b.speeds,
            horizons=b.horizons,
            yaw_rates=b.yaw_rates,
            targets=out.targets,
            current=out.current,
        )
        os.replace(tmp, cache)
    return out
