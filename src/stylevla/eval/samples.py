"""Evaluation samples read from an export's LLaVA JSON (``EXPORT_DIR/llava_{split}.json``).

Design: the evaluation reads EXPORT_DIR alone (shared/DESIGN.md). One ``EvalSample`` per record:
the human turn without the ``<image>`` token is the prompt every runner sends, the gpt turn is the
ground-truth answer text, and ``meta`` carries what metrics need (horizon, current state, style
futures, agents). Image paths are resolved against EXPORT_DIR.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stylevla.export.llava import llava_path, read_llava_split
from stylevla.export.prompt_parse import strip_image_token

#: Horizon assumed for a record whose meta has none (the standard horizon).
DEFAULT_HORIZON = 3.0


@dataclass(frozen=True)
class EvalSample:
    """One evaluation sample: ``prompt`` is the human text without the image token, ``answer``
    the ground-truth answer text, ``meta`` the record's meta (style, horizon, current_state...)."""

    id: str
    image_path: Path
    prompt: str
    answer: str
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def horizon(self) -> float:
        """The answer horizon in s (from meta; the standard 3 s if missing)."""
        return float(self.meta.get("horizon") or DEFAULT_HORIZON)


def _turn(conversations: list[dict[str, Any]], who: str) -> str:
    for turn in conversations:
        if turn.get("from") == who:
            return str(turn.get("value") or "")
    raise ValueError(f"no {who!r} turn")


def load_samples(
    export_dir: str | os.PathLike[str], split: str, limit: int | None = None
) -> list[EvalSample]:
    """The samples of ``llava_{split}.json`` in file order (the first ``limit`` if given).

    Raises ``FileNotFoundError`` if the split file is missing, ``ValueError`` for a malformed
    record (with its index) or duplicate ids."""
    export_dir = Path(export_dir)
    path = llava_path(export_dir, split)
    records = read_llava_split(export_dir, split, limit)
    samples: list[EvalSample] = []
    seen: set[str] = set()
    for i, rec in enumerate(records):
        try:
            sid = str(rec["id"])
            conv = rec["conversations"]
            sample = EvalSample(
                id=sid,
                image_path=export_dir / rec["image"],
                prompt=strip_image_token(_turn(conv, "human")),
                answer=_turn(conv, "gpt"),
                meta=dict(rec.get("meta") or {}),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: record {i} is malformed ({exc})") from None
        if sid in seen:
            raise ValueError(f"{path}: duplicate sample id {sid!r}")
        seen.add(sid)
        samples.append(sample)
    return samples
