"""Training data for fine-tuning: EXPORT_DIR's LLaVA records as chat samples plus regression
targets, a target normaliser, and the collator that builds Qwen-VL batches.

Design:
- ``LlavaTrajectoryDataset`` reads ``llava_{split}.json`` and yields raw Python objects (a PIL
  image, chat ``messages``, the answer text, numpy targets); only ``TrajectoryCollator`` builds
  tensors. The HF ``Trainer`` drops dataset columns that ``model.forward`` does not take
  (``remove_unused_columns``, transformers#19599), which would silently remove ``targets`` /
  ``current``: create it with ``TRAINER_ARGS_REQUIRED`` (``remove_unused_columns=False``).
- regression targets are the (T, 5) ``[x, y, v, a, heading]`` the answer text holds (parsed with
  ``parse_answer_strict``, i.e. ``answer_states`` of the instance), normalised with the
  ``Normalizer`` fitted on the training split and saved with the run (``normalizer.json``);
- labels are the full conversation's ``input_ids`` with every prompt token (system, user turn,
  image tokens, the ``<|im_start|>assistant\\n`` header) and all padding set to -100: exactly
  the answer tokens and the assistant turn's closing ``<|im_end|>`` (so the model learns to
  stop) are trained; the template's trailing newline after ``<|im_end|>`` is not.
  ``response_mask`` marks those same tokens (the regression head pools over them);
- batches are right-padded (training; causal LM loss with left padding would need position
  care), images are resized to at most ``max_image_size`` on the longest side, aspect kept.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stylevla.dataset.instance import STATE_DIM
from stylevla.export.answer import parse_answer_strict
from stylevla.export.llava import llava_path, read_llava_split
from stylevla.export.prompt_parse import split_human_turn

#: Arguments the HF ``TrainingArguments`` must get for this data pipeline: without
#: ``remove_unused_columns=False`` the Trainer drops the columns ``forward`` does not take
#: (``targets``, ``current``, ``response_mask``), transformers#19599.
TRAINER_ARGS_REQUIRED: dict[str, Any] = {"remove_unused_columns": False}
#: Label value ignored by the cross-entropy loss.
IGNORE_INDEX = -100
#: File name of the saved normaliser in a run directory.
NORMALIZER_NAME = "normalizer.json"
#: Batch keys the collator adds beyond the processor's model inputs and ``labels``.
EXTRA_KEYS: tuple[str, ...] = ("response_mask", "targets", "current")
#: Tokens that are never trained on even if they appeared inside a response.
_VISION_TOKENS: tuple[str, ...] = (
    "<|image_pad|>",
    "<|video_pad|>",
    "<|vision_start|>",
    "<|vision_end|>",
    "<|vision_pad|>",
)


# --------------------------------------------------------------------------- normaliser
class Normalizer:
    """Per-component mean / std of the (T, 5) trajectory targets, fitted on the training split.

    With ``per_step=True`` (default) every (step, component) pair has its own statistics
    (positions grow with t, so pooled statistics would leave late steps badly scaled); with
    ``per_step=False`` the 5 components are pooled over time. ``std`` is floored at ``eps`` so
    a constant component (e.g. heading on straight roads) does not blow up.
    """

    def __init__(
        self,
        mean: Any = None,
        std: Any = None,
        *,
        per_step: bool = True,
        eps: float = 1e-3,
    ) -> None:
        self.per_step = bool(per_step)
        self.eps = float(eps)
        self.mean = None if mean is None else np.asarray(mean, dtype=np.float64)
        self.std = None if std is None else np.asarray(std, dtype=np.float64)

    @property
    def fitted(self) -> bool:
        """Whether statistics are set."""
        return self.mean is not None and self.std is not None

    def fit(self, states: Any) -> Normalizer:
        """Fit on (N, T, 5) physical states; returns ``self``."""
        arr = np.asarray(states, dtype=np.float64)
        if arr.ndim != 3 or arr.shape[-1] != STATE_DIM or arr.shape[0] == 0:
            raise ValueError(
                f"states must be a non-empty (N, T, {STATE_DIM}) array, got {arr.shape}"
            )
        axes = (0,) if self.per_step else (0, 1)
        self.mean = arr.mean(axis=axes)
        self.std = np.maximum(arr.std(axis=axes), self.eps)
        return self

    def _check(self) -> None:
        if not self.fitted:
            raise RuntimeError("Normalizer is not fitted (call fit or load)")

    def _stats(self, like: Any) -> tuple[Any, Any]:
        """mean and std as the array type (numpy or torch, dtype, device) of ``like``."""
        self._check()
        if isinstance(like, np.ndarray) or not hasattr(like, "new_tensor"):
            return self.mean, self.std
        return like.new_tensor(self.mean), like.new_tensor(self.std)

    def normalize(self, states: Any) -> Any:
        """(…, T, 5) physical → normalised; numpy in numpy out, torch in torch out (same device
        and dtype, differentiable)."""
        if not hasattr(states, "new_tensor"):
            states = np.asarray(states, dtype=np.float64)
        mean, std = self._stats(states)
        return (states - mean) / std

    def denormalize(self, values: Any) -> Any:
        """Inverse of ``normalize`` (numpy or torch)."""
        if not hasattr(values, "new_tensor"):
            values = np.asarray(values, dtype=np.float64)
        mean, std = self._stats(values)
        return values * std + mean

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready statistics."""
        self._check()
        return {
            "per_step": self.per_step,
            "eps": self.eps,
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
            "components": ["x", "y", "v", "a", "heading"],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Normalizer:
        """Inverse of ``to_dict``."""
        return cls(
            data["mean"],
            data["std"],
            per_step=bool(data.get("per_step", True)),
            eps=float(data.get("eps", 1e-3)),
        )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the statistics as JSON (``normalizer.json`` in the run dir); returns the path.
        A directory is taken to mean ``path / NORMALIZER_NAME``."""
        path = Path(path)
        if path.is_dir():
            path = path / NORMALIZER_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=1), encoding="utf-8")
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Normalizer:
        """Read a file written by ``save`` (a directory means ``path / NORMALIZER_NAME``)."""
        path = Path(path)
        if path.is_dir():
            path = path / NORMALIZER_NAME
        return cls.from_dict(json.loads(path.read_text(encoding="utf-8")))


# --------------------------------------------------------------------------- dataset
def load_records(
    export_dir: str | os.PathLike[str], split: str, limit: int | None = None
) -> list[dict[str, Any]]:
    """The LLaVA records of ``split`` (first ``limit`` if given; ``export.llava``'s reader)."""
    return read_llava_split(export_dir, split, limit)


def record_states(record: Mapping[str, Any]) -> np.ndarray:
    """(T, 5) physical ``[x, y, v, a, heading]`` the record's answer holds."""
    answer = record["conversations"][1]["value"]
    return parse_answer_strict(answer)


def fit_normalizer(
    export_dir: str | os.PathLike[str], split: str = "train", **kwargs: Any
) -> Normalizer:
    """A ``Normalizer`` fitted on every answer of ``split`` (kwargs go to ``Normalizer``)."""
    records = load_records(export_dir, split)
    if not records:
        raise ValueError(f"no records in {llava_path(export_dir, split)} to fit a normaliser")
    return Normalizer(**kwargs).fit(np.stack([record_states(r) for r in records]))


class LlavaTrajectoryDataset:
    """A map-style dataset over ``EXPORT_DIR/llava_{split}.json``.

    Items are plain Python objects (no tensors, see the module docstring):
    ``image`` (RGB PIL image, loaded lazily), ``messages`` (chat format: the user turn with an
    ``{"type": "image"}`` placeholder and the prompt, the assistant turn with the answer; the
    image itself is passed to the processor separately), ``answer`` (text), ``target`` (T, 5)
    float32 normalised (physical if no normaliser), ``current`` (5,) float32 physical current
    state from the meta, ``id`` and ``style``.
    """

    def __init__(
        self,
        export_dir: str | os.PathLike[str],
        split: str,
        normalizer: Normalizer | None = None,
        limit: int | None = None,
    ) -> None:
        self.export_dir = Path(export_dir)
        self.split = split
        self.normalizer = normalizer
        self.records = load_records(self.export_dir, split, limit)
        self._states = [record_states(r) for r in self.records]

    def __len__(self) -> int:
        return len(self.records)

    def states(self) -> np.ndarray:
        """(N, T, 5) physical targets of every item (to fit a ``Normalizer``)."""
        return np.stack(self._states)

    def __getitem__(self, index: int) -> dict[str, Any]:
        from PIL import Image

        rec = self.records[index]
        human, gpt = rec["conversations"][0]["value"], rec["conversations"][1]["value"]
        with Image.open(self.export_dir / rec["image"]) as im:
            image = im.convert("RGB")
        states = self._states[index]
        target = self.normalizer.normalize(states) if self.normalizer is not None else states
        meta = rec.get("meta") or {}
        return {
            "id": rec["id"],
            "style": meta.get("style"),
            "image": image,
            "messages": [
                {
                    "role": "user",
                    "content": [
                        {"type": "image"},
                        {"type": "text", "text": split_human_turn(human)},
                    ],
                },
                {"role": "assistant", "content": [{"type": "text", "text": gpt}]},
            ],
            "answer": gpt,
            "target": np.asarray(target, dtype=np.float32),
            "current": np.asarray(meta["current_state"], dtype=np.float32),
        }


# --------------------------------------------------------------------------- collator
def resize_longest(image: Any, max_size: int | None) -> Any:
    """``image`` scaled so its longest side is at most ``max_size`` (aspect kept, bicubic);
    unchanged if already small enough or ``max_size`` is ``None``."""
    if max_size is None:
        return image
    w, h = image.size
    longest = max(w, h)
    if longest <= max_size:
        return image
    from PIL import Image

    scale = max_size / longest
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return image.resize(size, Image.Resampling.BICUBIC)


def num_items_in_batch(labels: Any) -> int:
    """Number of label tokens the causal LM loss counts: ``labels[:, 1:] != -100`` (the first
    position has no preceding token to predict it from). For token-count loss normalisation
    (what the HF Trainer passes as ``num_items_in_batch``)."""
    return int((labels[..., 1:] != IGNORE_INDEX).sum())


class TrajectoryCollator:
    """Builds a Qwen-VL training batch from ``LlavaTrajectoryDataset`` items.

    Returns the processor's model inputs (``input_ids``, ``attention_mask``, ``pixel_values``,
    ``image_grid_thw``, …) plus ``labels`` (B, L), ``response_mask`` (B, L) bool (exactly
    ``labels != -100``), ``targets`` (B, T, 5) and ``current`` (B, 5) float32. Padding is on
    the right. ``max_length`` cuts response tokens at the end; a prompt that does not fit is a
    ``ValueError`` (cutting image tokens would break the model's image-feature alignment).
    """

    def __init__(
        self, processor: Any, max_image_size: int | None = 448, max_length: int | None = None
    ) -> None:
        self.processor = processor
        self.max_image_size = max_image_size
        self.max_length = max_length
        self.tokenizer = getattr(processor, "tokenizer", processor)
        vocab = self.tokenizer.get_vocab()
        self.masked_ids = sorted({vocab[t] for t in _VISION_TOKENS if t in vocab})
        end = "<|im_end|>" if "<|im_end|>" in vocab else self.tokenizer.eos_token
        self.end_id = vocab.get(end) if end is not None else None

    def _response_spans(
        self,
        input_ids: Any,
        attention_mask: Any,
        full: list[str],
        prompts: list[str],
        images: list[Any],
    ) -> list[tuple[int, int]]:
        """Per row, ``[start, stop)`` of the trained tokens (answer + closing end token).

        The response is the text after the prompt-only rendering; it holds no image tokens, so
        the tokenizer alone gives its ids, which must end the row's real tokens (else the
        prompts are run through the processor to measure their length)."""
        spans: list[tuple[int, int]] = []
        lengths = attention_mask.sum(dim=1).tolist()
        fallback: list[int] | None = None
        for i, (text, prompt) in enumerate(zip(full, prompts, strict=True)):
            if not text.startswith(prompt):
                raise ValueError("the chat template's prompt is not a prefix of the conversation")
            suffix = self.tokenizer(text[len(prompt) :], add_special_tokens=False)["input_ids"]
            n = int(lengths[i])
            start = n - len(suffix)
            if start < 0 or input_ids[i, start:n].tolist() != list(suffix):
                if fallback is None:
                    out = self.processor(
                        text=prompts, images=images, return_tensors="pt", padding=True
                    )
                    fallback = out["attention_mask"].sum(dim=1).tolist()
                start = int(fallback[i])
            stop = n
            if self.end_id is not None:
                row = input_ids[i, start:n].tolist()
                if self.end_id in row:
                    stop = start + row.index(self.end_id) + 1
            spans.append((start, stop))
        return spans

    def __call__(self, items: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        import torch

        if not items:
            raise ValueError("cannot collate an empty batch")
        images = [resize_longest(it["image"], self.max_image_size) for it in items]
        full = [self.processor.apply_chat_template(it["messages"], tokenize=False) for it in items]
        prompts = [
            self.processor.apply_chat_template(
                list(it["messages"][:-1]), tokenize=False, add_generation_prompt=True
            )
            for it in items
        ]
        old_side = getattr(self.tokenizer, "padding_side", "right")
        self.tokenizer.padding_side = "right"
        try:
            batch = dict(
                self.processor(text=full, images=images, return_tensors="pt", padding=True)
            )
            spans = self._response_spans(
                batch["input_ids"], batch["attention_mask"], full, prompts, images
            )
        finally:
            self.tokenizer.padding_side = old_side
        ids = batch["input_ids"]
        mask = torch.zeros(ids.shape, dtype=torch.bool)
        for i, (start, stop) in enumerate(spans):
            mask[i, start:stop] = True
        for tok in self.masked_ids:
            mask &= ids != tok
        mask &= batch["attention_mask"].bool()
        if self.max_length is not None and ids.shape[1] > self.max_length:
            too_long = [
                it["id"] for it, (s, _) in zip(items, spans, strict=True) if s >= self.max_length
            ]
            if too_long:
                raise ValueError(
                    f"max_length {self.max_length} leaves no response token for {too_long[:3]}"
                )
            for key, value in list(batch.items()):
                if torch.is_tensor(value) and value.dim() == 2 and value.shape == ids.shape:
                    batch[key] = value[:, : self.max_length]
            mask = mask[:, : self.max_length]
            ids = batch["input_ids"]
        batch["labels"] = torch.where(mask, ids, torch.full_like(ids, IGNORE_INDEX))
        batch["response_mask"] = mask
        batch["targets"] = torch.from_numpy(
            np.stack([np.asarray(it["target"], np.float32) for it in items])
        )
        batch["current"] = torch.from_numpy(
            np.stack([np.asarray(it["current"], np.float32) for it in items])
        )
        return batch


def model_inputs(batch: Mapping[str, Any]) -> dict[str, Any]:
    """``batch`` without the collator's extra keys (what the VLM's ``forward`` takes)."""
    return {k: v for k, v in batch.items() if k not in EXTRA_KEYS}
