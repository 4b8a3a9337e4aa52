"""Inputs and targets of the compact model, built once per export split.

Design: ``encode_inputs`` is the one preprocessing path, shared by training, the runner and
the server: prompt text → ``ParsedPrompt`` (``export.prompt_parse`` with the export's
template) → state vector + current speed + command embedding;
frame → uint8 (3, S, S). ``load_split`` applies it to every sample of ``llava_{split}.json``
and keeps the result as arrays in memory (a few thousand samples are a few hundred MB at most),
cached as ``.npz`` in ``cache_dir`` so resumed runs and ablation variants do not decode the
frames again. Targets are the answer's (T, 5) states (``parse_answer_strict``), and, for the
style heads, every style's future from the same state (``meta.style_futures``, NaN where a
style has none).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stylevla.compact.prompt_inputs import prior_yaw_rates, state_vectors
from stylevla.eval.samples import load_samples
from stylevla.export.answer import parse_answer_strict
from stylevla.export.llava import META_NAME, export_template
from stylevla.export.prompt_parse import parse_prompt
from stylevla.export.prompts import DEFAULT_TEMPLATE, PromptTemplate
from stylevla.styles import STYLES

#: Bumped when the cached arrays change meaning (3: every style's future, ``style_targets``;
#: 4: the state vectors' lead block).
CACHE_VERSION = 4


#: (left, top, right, bottom) fractions of a frame.
Crop = tuple[float, float, float, float]


def image_array(image, size: int, crop: Crop | None = None) -> np.ndarray:
    """A PIL image as (3, size, size) uint8: the ``crop`` box of it (fractions; the whole
    frame when None), resized bilinearly, aspect not kept."""
    from PIL import Image

    im = image.convert("RGB")
    if crop is not None:
        w, h = im.size
        left, top, right, bottom = crop
        im = im.crop((round(left * w), round(top * h), round(right * w), round(bottom * h)))
    im = im.resize((size, size), Image.BILINEAR, reducing_gap=2.0)
    return np.asarray(im, dtype=np.uint8).transpose(2, 0, 1).copy()


def load_image(path: str | os.PathLike[str], size: int, crop: Crop | None = None) -> np.ndarray:
    """The frame at ``path`` as ``image_array``."""
    from PIL import Image

    with Image.open(path) as im:
        return image_array(im, size, crop)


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


def encode_inputs(
    prompts: Sequence[str],
    images: Sequence[np.ndarray],
    template: PromptTemplate = DEFAULT_TEMPLATE,
) -> CompactBatch:
    """``CompactBatch`` of prompt texts (written with ``template``) and already-converted frames
    (``image_array``); a prompt whose answer instruction is not the template's has horizon NaN
    (the model answers its own horizon)."""
    parsed = [parse_prompt(p, template) for p in prompts]
    yaw_rates = prior_yaw_rates(parsed)
    return CompactBatch(
        images=np.stack(images) if len(images) else np.zeros((0, 3, 1, 1), np.uint8),
        commands=[p.command for p in parsed],
        states=state_vectors(parsed, yaw_rates),
        speeds=np.array([p.current_speed for p in parsed], dtype=np.float32),
        horizons=np.array(
            [np.nan if p.horizon is None else p.horizon for p in parsed], dtype=np.float32
        ),
        yaw_rates=yaw_rates,
    )


@dataclass
class CompactSplit:
    """One export split as arrays: inputs, targets and what identifies each sample."""

    ids: list[str]
    styles: list[str]
    inputs: CompactBatch
    targets: np.ndarray  #: (N, T, 5) physical ``[x, y, v, a, heading]``
    current: np.ndarray  #: (N, 5) current ego state in the ego frame
    #: (N, len(STYLES), T, 5) every style's future from the same state (NaN where missing)
    style_targets: np.ndarray | None = None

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
            style_targets=None if self.style_targets is None else self.style_targets[:n],
        )


def style_target_array(metas: Sequence[dict], steps: int) -> np.ndarray:
    """(N, len(STYLES), steps, 5) float32: each sample's ``style_futures`` (the export's every
    style's choice from this state, ego frame) in ``STYLES`` order, NaN for a style without one
    or with fewer than ``steps`` states."""
    out = np.full((len(metas), len(STYLES), steps, 5), np.nan, dtype=np.float32)
    for i, meta in enumerate(metas):
        futures = meta.get("style_futures") or {}
        for j, style in enumerate(STYLES):
            rows = futures.get(style)
            if rows is None:
                continue
            arr = np.asarray(rows, dtype=np.float32).reshape(-1, 5)
            if len(arr) >= steps:
                out[i, j] = arr[:steps]
    return out


#: Fields of a split kept as lists of strings (saved as string arrays).
_TEXT_FIELDS = ("ids", "styles", "commands")
_BATCH_FIELDS = tuple(f.name for f in dataclasses.fields(CompactBatch))


def _write_cache(split: CompactSplit, path: Path) -> None:
    """``split`` as one ``.npz`` (atomically: a temp file, then rename), one array per field."""
    arrays = {f: getattr(split.inputs, f) for f in _BATCH_FIELDS}
    arrays.update(ids=split.ids, styles=split.styles, targets=split.targets, current=split.current)
    if split.style_targets is not None:
        arrays["style_targets"] = split.style_targets
    arrays = {k: np.array(v) if k in _TEXT_FIELDS else v for k, v in arrays.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    # one temp file per writer: runs side by side may share a cache folder
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def _read_cache(path: Path) -> CompactSplit:
    """The ``CompactSplit`` ``_write_cache`` saved."""
    with np.load(path, allow_pickle=False) as z:
        get = {k: list(z[k]) if k in _TEXT_FIELDS else z[k] for k in z.files}
    return CompactSplit(
        ids=get["ids"],
        styles=get["styles"],
        inputs=CompactBatch(**{f: get[f] for f in _BATCH_FIELDS}),
        targets=get["targets"],
        current=get["current"],
        style_targets=get.get("style_targets"),
    )


def _cache_path(
    cache_dir: Path, export_dir: Path, split: str, size: int, crop: Crop | None
) -> Path:
    meta = export_dir / META_NAME
    stamp = meta.read_bytes() if meta.is_file() else str(export_dir.resolve()).encode()
    view = f"|{split}|{size}|v{CACHE_VERSION}" + ("" if crop is None else f"|crop{list(crop)}")
    key = hashlib.sha256(stamp + view.encode()).hexdigest()[:16]
    return cache_dir / f"{split}-{size}-{key}.npz"


def load_split(
    export_dir: str | os.PathLike[str],
    split: str,
    image_size: int,
    cache_dir: str | os.PathLike[str] | None = None,
    progress=None,
    crop: Crop | None = None,
) -> CompactSplit:
    """``CompactSplit`` of ``llava_{split}.json`` (``FileNotFoundError`` if the split is
    missing, ``ValueError`` if it is empty). ``progress(done, total)`` is called while frames
    are decoded; ``crop`` is the part of each frame kept (``image_array``)."""
    export_dir = Path(export_dir)
    cache = _cache_path(Path(cache_dir), export_dir, split, image_size, crop) if cache_dir else None
    if cache is not None and cache.is_file():
        return _read_cache(cache)
    samples = load_samples(export_dir, split)
    if not samples:
        raise ValueError(f"{export_dir}: split {split!r} has no samples")
    images = []
    for i, s in enumerate(samples):
        images.append(load_image(s.image_path, image_size, crop))
        if progress is not None:
            progress(i + 1, len(samples))
    targets = np.stack([parse_answer_strict(s.answer) for s in samples]).astype(np.float32)
    out = CompactSplit(
        ids=[s.id for s in samples],
        styles=[str(s.meta.get("style", "")) for s in samples],
        inputs=encode_inputs([s.prompt for s in samples], images, export_template(export_dir)),
        targets=targets,
        current=np.array(
            [s.meta.get("current_state") or [0, 0, 0, 0, 0] for s in samples], dtype=np.float32
        ),
        style_targets=style_target_array([s.meta for s in samples], targets.shape[1]),
    )
    if cache is not None:
        _write_cache(out, cache)
    return out
