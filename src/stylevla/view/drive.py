"""A closed-loop drive run (DRIVE_DIR) as the viewer reads it: episodes, ticks, animations.

Design: the episodes are the lines of ``episodes.jsonl`` read by the drive run's own reader
(``drive.run.read_episodes``: a torn last line — the run is still writing — is dropped, the
last line per id wins), cached until the file's (size, mtime) changes; ``metrics.json`` and
``report.md`` are shown as written (the report's tables through ``view.markdown``). An
episode's animation is a GIF with one frame per 0.5 s tick (``drive.animate``); the player
shows frame *i* beside tick *i*'s answer, so ``frame`` decodes that one frame (Pillow seeks in
the GIF; nothing is written) and returns it as PNG. The driven path is the episode's
``trajectory`` (``[step, x, y, v, a, heading, steering]`` every 0.1 s, scenario coordinates);
the page draws it up to the tick's step. Nothing is written.
"""

from __future__ import annotations

import io
import os
import threading
from pathlib import Path
from typing import Any

from stylevla.drive.run import (
    EPISODES_NAME,
    METRICS_NAME,
    REPORT_NAME,
    read_episodes,
    read_meta,
)
from stylevla.view.files import OutsideError, read_json, resolve_under, stat_key
from stylevla.view.markdown import markdown_tables


class DriveReader:
    """Read-only access to one DRIVE_DIR (module docstring)."""

    def __init__(self, drive_dir: str | os.PathLike[str]) -> None:
        self.root = Path(drive_dir)
        self._cache: tuple[tuple[int, int] | None, dict[str, dict[str, Any]]] = (None, {})
        self._lock = threading.Lock()

    def meta(self) -> dict[str, Any]:
        try:
            return read_meta(self.root)
        except (OSError, ValueError):
            return {}

    def metrics(self) -> dict[str, Any]:
        return read_json(self.root / METRICS_NAME)

    @property
    def model(self) -> str:
        return str(self.meta().get("model") or self.metrics().get("model") or self.root.name)

    def episodes(self) -> dict[str, dict[str, Any]]:
        """The finished episodes by id (reread when ``episodes.jsonl`` changes)."""
        key = stat_key(self.root / EPISODES_NAME)
        with self._lock:
            if key != self._cache[0]:
                try:
                    lines = read_episodes(self.root)
                except (OSError, ValueError):
                    lines = []
                self._cache = (key, {str(e["id"]): e for e in lines if isinstance(e, dict)})
            return self._cache[1]

    def report_tables(self) -> list[dict[str, Any]]:
        try:
            return markdown_tables((self.root / REPORT_NAME).read_text(encoding="utf-8"))
        except OSError:
            return []

    @staticmethod
    def summary(ep: dict[str, Any]) -> dict[str, Any]:
        """The episode-list fields of one episode line."""
        metrics = ep.get("metrics") or {}
        ticks = ep.get("ticks") or []
        return {
            "id": ep.get("id"),
            "scenario_id": ep.get("scenario_id"),
            "planning_problem_id": ep.get("planning_problem_id"),
            "style": ep.get("style"),
            "source": ep.get("source"),
            "end_reason": ep.get("end_reason"),
            "progress_m": metrics.get("progress_m"),
            "seconds_driven": metrics.get("duration_s"),
            "failed_ticks": sum(1 for t in ticks if isinstance(t, dict) and not t.get("ok")),
        }

    def animation_path(self, ep: dict[str, Any]) -> Path | None:
        """The episode's animation inside the DRIVE_DIR, None without one (or outside it)."""
        rel = ep.get("animation")
        if not rel:
            return None
        try:
            return resolve_under(self.root, str(rel))
        except OutsideError:
            return None

    def frame_count(self, ep: dict[str, Any]) -> int:
        """Frames of the episode's animation (0 without one)."""
        path = self.animation_path(ep)
        if path is None:
            return 0
        from PIL import Image

        try:
            with Image.open(path) as im:
                return int(getattr(im, "n_frames", 1))
        except (OSError, ValueError):
            return 0

    def frame(self, episode_id: str, index: int) -> bytes:
        """Frame ``index`` of an episode's animation as PNG bytes (``KeyError`` if there is
        no such episode, animation or frame)."""
        from PIL import Image

        ep = self.episodes().get(episode_id)
        path = self.animation_path(ep) if ep else None
        if path is None:
            raise KeyError(episode_id)
        try:
            with Image.open(path) as im:
                if not 0 <= index < getattr(im, "n_frames", 1):
                    raise KeyError(f"{episode_id} frame {index}")
                im.seek(index)
                buf = io.BytesIO()
                im.convert("RGB").save(buf, format="PNG")
        except (OSError, ValueError) as exc:
            raise KeyError(episode_id) from exc
        return buf.getvalue()
