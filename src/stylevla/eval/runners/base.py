"""The runner interface: one model behind ``predict(sample) -> raw text``.

Design: a runner turns an ``EvalSample`` (in-process evaluation) or OpenAI-format chat messages
(``stylevla serve``) into the model's raw answer text; parsing and scoring happen outside, so raw
outputs can be re-scored without asking the model again. ``settings`` holds what identifies the
run (sampling settings, checkpoint, endpoint) and never a secret. ``make_runner`` picks the
implementation by the spec's prefix through the registry in ``eval/runners/__init__.py``; each
runner module has a ``from_spec(name, context, **settings)``. A runner may raise; the caller
records the error. Runners are used from several threads at once.
"""

from __future__ import annotations

import base64
import binascii
import io
import os
import threading
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stylevla.constants import DEFAULT_API_KEY_ENV
from stylevla.eval.samples import EvalSample
from stylevla.export.prompt_parse import strip_image_token


class Runner(ABC):
    """A model that answers evaluation prompts with raw text."""

    #: The model's identity as recorded in RUN_DIR (the spec it was made from).
    name: str
    #: Settings that identify the run (JSON-ready, no secrets).
    settings: dict[str, Any]

    def __init__(self, name: str, settings: dict[str, Any] | None = None) -> None:
        self.name = name
        self.settings = dict(settings or {})
        self._local = threading.local()

    @abstractmethod
    def predict(self, sample: EvalSample) -> str:
        """The raw answer text for ``sample`` (may raise)."""

    @abstractmethod
    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        """The raw answer text for OpenAI-format chat ``messages`` (serving; may raise
        ``ValueError`` for a request this runner cannot answer)."""

    def last_attempts(self) -> int:
        """How many tries the calling thread's last ``predict`` needed (1 without retries)."""
        return getattr(self._local, "attempts", 1)

    def _set_attempts(self, n: int) -> None:
        self._local.attempts = n

    def secrets(self) -> list[str]:
        """Values that must never be written anywhere (redacted from errors by the caller)."""
        return []

    def close(self) -> None:
        """Release resources (clients, models); the default has none to release."""
        return None


# --------------------------------------------------------------------------- message helpers
def image_data_url(path: str | os.PathLike[str]) -> str:
    """The image file as a ``data:image/...;base64,`` URL (OpenAI vision message format)."""
    path = Path(path)
    mime = {".jpg": "jpeg", ".jpeg": "jpeg", ".webp": "webp", ".gif": "gif"}.get(
        path.suffix.lower(), "png"
    )
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f"data:image/{mime};base64,{data}"


def sample_messages(sample: EvalSample, system: str | None = None) -> list[dict[str, Any]]:
    """The chat messages for ``sample``: one user turn with the image first, then the prompt
    (the order of the training data's ``<image>\\n`` + prompt)."""
    messages: list[dict[str, Any]] = []
    if system:
        messages.append({"role": "system", "content": system})
    messages.append(
        {
            "role": "user",
            "content": [
                {"type": "image_url", "image_url": {"url": image_data_url(sample.image_path)}},
                {"type": "text", "text": sample.prompt},
            ],
        }
    )
    return messages


def _parts(content: Any) -> list[dict[str, Any]]:
    if content is None:
        return []
    if isinstance(content, str):
        return [{"type": "text", "text": content}]
    if isinstance(content, list):
        return [p if isinstance(p, dict) else {"type": "text", "text": str(p)} for p in content]
    raise ValueError(f"message content must be a string or a list of parts, got {type(content)}")


def last_user_turn(messages: list[dict[str, Any]]) -> tuple[str, list[str]]:
    """(prompt text, image URLs) of the last user message: text parts joined by newlines,
    with a LLaVA ``<image>`` token removed. ``ValueError`` if there is no user message."""
    if not isinstance(messages, list):
        raise ValueError("messages must be a list")
    for message in reversed(messages):
        if isinstance(message, dict) and message.get("role") == "user":
            texts, images = [], []
            for part in _parts(message.get("content")):
                kind = part.get("type")
                if kind == "text":
                    texts.append(str(part.get("text") or ""))
                elif kind == "image_url":
                    url = part.get("image_url")
                    url = url.get("url") if isinstance(url, dict) else url
                    if url:
                        images.append(str(url))
            return strip_image_token("\n".join(texts)), images
    raise ValueError("no user message in the request")


#: Largest image (pixels) ``decode_data_url`` decodes unless told otherwise (16 MP: 4096 × 4096;
#: the renders are 448 × 448). Checked from the header, before any pixel is decoded.
MAX_IMAGE_PIXELS = 16_000_000


def data_url_image_size(url: str, max_pixels: int | None = MAX_IMAGE_PIXELS) -> tuple[int, int]:
    """``(width, height)`` of a ``data:image/...;base64,`` URL's image, read from its header
    without decoding the pixels. ``ValueError`` for a remote URL, bad base64, an unreadable
    image, a decompression bomb, or more than ``max_pixels`` pixels (None: no cap of ours)."""
    from PIL import Image

    if not isinstance(url, str) or not url.startswith("data:") or ";base64," not in url:
        raise ValueError("only base64 data URLs are accepted for images")
    try:
        raw = base64.b64decode(url.split(";base64,", 1)[1], validate=True)
        with Image.open(io.BytesIO(raw)) as im:  # lazy: reads the header only
            size = im.size
    except Image.DecompressionBombError as exc:
        raise ValueError(f"the image has too many pixels (a decompression bomb): {exc}") from None
    except (binascii.Error, OSError, ValueError) as exc:
        raise ValueError(f"the image data URL cannot be decoded: {exc}") from None
    if max_pixels is not None and size[0] * size[1] > max_pixels:
        raise ValueError(
            f"the image is {size[0]} × {size[1]} = {size[0] * size[1]:,} pixels, above the "
            f"limit of {max_pixels:,} pixels"
        )
    return size


def decode_data_url(url: str, max_pixels: int | None = MAX_IMAGE_PIXELS):
    """A ``data:image/...;base64,`` URL as an RGB ``PIL.Image`` (remote URLs are refused: the
    server must not fetch from the network on a client's behalf). The pixel count is checked
    from the header first (``data_url_image_size``), so an image above ``max_pixels`` or a
    decompression bomb is a ``ValueError`` before anything is decoded."""
    from PIL import Image

    data_url_image_size(url, max_pixels)
    try:
        raw = base64.b64decode(url.split(";base64,", 1)[1], validate=True)
        with Image.open(io.BytesIO(raw)) as im:
            return im.convert("RGB")
    except Image.DecompressionBombError as exc:
        raise ValueError(f"the image has too many pixels (a decompression bomb): {exc}") from None
    except (binascii.Error, OSError, ValueError) as exc:
        raise ValueError(f"the image data URL cannot be decoded: {exc}") from None


# --------------------------------------------------------------------------- construction
@dataclass(frozen=True)
class RunnerContext:
    """What a runner may need besides its spec and settings: the endpoint of ``openai:``, the
    env var with its key (never the key itself), and the export (served ground truth, the
    export's prompt template)."""

    base_url: str | None = None
    api_key_env: str = DEFAULT_API_KEY_ENV
    export_dir: str | os.PathLike[str] | None = None
