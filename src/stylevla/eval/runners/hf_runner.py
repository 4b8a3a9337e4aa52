"""Runner for a local transformers VLM checkpoint (``hf:PATH[:ADAPTER]``).

Design: ``AutoModelForImageTextToText`` + the checkpoint's processor, optionally a peft LoRA
adapter on top (``PeftModel.from_pretrained``), the chat template with one image part before the
prompt text, greedy ``generate`` and only the new tokens decoded (special tokens skipped). Without
torchvision a Qwen-VL processor cannot build its video processor, so when ``AutoProcessor`` fails
the processor is assembled from the PIL image processor and the tokenizer with a small subclass
that passes ``video_processor=None`` (``no_video_processor_class``; Qwen2-VL, Qwen2.5-VL and
Qwen3-VL; ``stylevla.vlm``, shared with training). A training checkpoint as the adapter also
restores the vision / merger weights that were trained in full (``extra_trainable.pt`` next to
the adapter, as ``stylevla merge`` does, with the same loader).
One generation at a time (a lock): a local model does not gain from parallel calls.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any

from stylevla.eval.runners.base import Runner, RunnerContext, decode_data_url, last_user_turn
from stylevla.eval.samples import EvalSample
from stylevla.vlm import load_extra_trainable, load_vl_processor


class HFRunner(Runner):
    """A local VLM decoded with ``generate`` through its LM head (greedy)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        adapter: str | os.PathLike[str] | None = None,
        *,
        max_new_tokens: int = 512,
        device: str | None = None,
        dtype: str | None = None,
    ) -> None:
        import torch
        from transformers import AutoModelForImageTextToText

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"model checkpoint {path} not found")
        device = device or ("cuda" if torch.cuda.is_available() else "cpu")
        name = f"hf:{path}" + (f":{adapter}" if adapter else "")
        super().__init__(
            name,
            {
                "path": str(path),
                "adapter": str(adapter) if adapter else None,
                "max_new_tokens": int(max_new_tokens),
                "do_sample": False,
                "device": device,
                "dtype": dtype or "auto",
            },
        )
        self.processor = load_vl_processor(path)
        kwargs: dict[str, Any] = {"dtype": getattr(torch, dtype) if dtype else "auto"}
        model = AutoModelForImageTextToText.from_pretrained(path, **kwargs)
        if adapter:
            from peft import PeftModel

            model = PeftModel.from_pretrained(model, str(adapter))
            load_extra_trainable(model, adapter)
        self.model = model.to(device).eval()
        self._device = device
        self._lock = threading.Lock()

    def generate(self, prompt: str, image: Any) -> str:
        """The decoded new tokens for one image (PIL) and prompt."""
        import torch

        messages = [
            {"role": "user", "content": [{"type": "image"}, {"type": "text", "text": prompt}]}
        ]
        text = self.processor.apply_chat_template(
            messages, add_generation_prompt=True, tokenize=False
        )
        inputs = self.processor(text=[text], images=[image], return_tensors="pt").to(self._device)
        tokenizer = self.processor.tokenizer
        with self._lock, torch.inference_mode():
            out = self.model.generate(
                **inputs,
                max_new_tokens=self.settings["max_new_tokens"],
                do_sample=False,
                pad_token_id=tokenizer.pad_token_id,
            )
        new = out[0, inputs["input_ids"].shape[1] :]
        return tokenizer.decode(new, skip_special_tokens=True)

    def predict(self, sample: EvalSample) -> str:
        from PIL import Image

        with Image.open(sample.image_path) as im:
            image = im.convert("RGB")
        return self.generate(sample.prompt, image)

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        prompt, images = last_user_turn(messages)
        if len(images) != 1:
            raise ValueError(f"expected exactly one image in the user message, got {len(images)}")
        return self.generate(prompt, decode_data_url(images[0]))


def from_spec(name: str, context: RunnerContext, **settings: Any) -> HFRunner:
    """``hf:PATH[:ADAPTER]`` for the runner registry (``eval.runners``)."""
    path, _, adapter = name.partition(":")
    return HFRunner(path, adapter=adapter or None, **settings)
