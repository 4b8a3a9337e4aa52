"""Loading a transformers VLM checkpoint the same way for training, evaluation and merging.

Design: without torchvision (never installed here: the PyPI wheel is CUDA-linked and breaks the
image processors) a Qwen-VL processor cannot build its video processor, so when
``AutoProcessor`` fails the processor is assembled from the PIL image processor and the tokenizer
with a small subclass that passes ``video_processor=None`` (``no_video_processor_class``;
Qwen2-VL, Qwen2.5-VL, Qwen3-VL). A training checkpoint keeps the vision / merger weights trained
in full next to its LoRA adapter (``EXTRA_TRAINABLE_NAME``); ``load_extra_trainable`` is the one
loader of that file (the trainer's resume, the ``hf:`` runner and ``stylevla merge``). This module
sits below ``train`` and ``eval`` so neither imports the other for it.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any

#: Model types whose processor can be built without a video processor.
NO_VIDEO_ARCHS: tuple[str, ...] = ("qwen2_vl", "qwen2_5_vl", "qwen3_vl")
#: Fully trained non-LoRA weights a training checkpoint keeps next to its adapter.
EXTRA_TRAINABLE_NAME = "extra_trainable.pt"


@functools.cache
def no_video_processor_class(model_type: str) -> type:
    """A subclass of the model type's processor whose ``__init__`` has no video processor (so
    transformers neither requires nor saves one: it needs torchvision)."""
    import transformers

    bases = {
        "qwen2_vl": "Qwen2VLProcessor",
        "qwen2_5_vl": "Qwen2_5_VLProcessor",
        "qwen3_vl": "Qwen3VLProcessor",
    }
    if model_type not in bases:
        raise ValueError(f"no video-free processor for model type {model_type!r}")
    base = getattr(transformers, bases[model_type])

    def __init__(self, image_processor=None, tokenizer=None, chat_template=None, **kwargs):
        base.__init__(
            self,
            image_processor=image_processor,
            tokenizer=tokenizer,
            video_processor=None,
            chat_template=chat_template,
            **kwargs,
        )

    return type(base.__name__, (base,), {"__init__": __init__, "__module__": __name__})


def load_vl_processor(path: str | os.PathLike[str]) -> Any:
    """The checkpoint's processor: ``AutoProcessor`` if it loads, else (no torchvision) the PIL
    image processor + tokenizer in ``no_video_processor_class``."""
    from transformers import AutoConfig, AutoImageProcessor, AutoProcessor, AutoTokenizer

    try:
        return AutoProcessor.from_pretrained(path)
    except (OSError, ImportError, ValueError, AttributeError, TypeError) as first:
        model_type = AutoConfig.from_pretrained(path).model_type
        if model_type not in NO_VIDEO_ARCHS:
            raise first
    image_processor = AutoImageProcessor.from_pretrained(path, backend="pil")
    tokenizer = AutoTokenizer.from_pretrained(path)
    template = getattr(tokenizer, "chat_template", None)
    cls = no_video_processor_class(model_type)
    return cls(image_processor=image_processor, tokenizer=tokenizer, chat_template=template)


def load_extra_trainable(model: Any, adapter: str | os.PathLike[str]) -> int:
    """Copy ``adapter/extra_trainable.pt`` (vision / merger weights trained in full, keyed by
    the peft model's parameter names) into ``model``; returns how many tensors were loaded
    (0 without the file). An unknown name is a ``KeyError``."""
    import torch

    path = Path(adapter) / EXTRA_TRAINABLE_NAME
    if not path.is_file():
        return 0
    extra = torch.load(path, map_location="cpu", weights_only=True)
    params = dict(model.named_parameters())
    missing = [n for n in extra if n not in params]
    if missing:
        raise KeyError(f"{path}: unknown parameters {missing[:3]}")
    with torch.no_grad():
        for name, value in extra.items():
            params[name].copy_(value.to(params[name].device, params[name].dtype))
    return len(extra)
