"""An export folder (EXPORT_DIR) as the viewer reads it: its samples by id, split by split.

Design: the samples are ``llava_{split}.json`` records read with the export's own reader
(``export.llava.read_llava_split``), one split at a time and only when the page first needs
them (the scenario list reads every split, a sample page only the splits already read), kept
until the file's (size, mtime) changes. The JSON files are written atomically, so a split is
either there whole or not yet; a split file that does not parse (an export from another
version, a disk error) is left out with its reason in ``problems``. Images are
``EXPORT_DIR/images/<id>.png`` as the record names them; the view (BEV or FPV) is the export's
(``export_meta.json``). Nothing is written.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any

from stylevla.export.llava import llava_path, read_export_meta, read_llava_split
from stylevla.export.prompt_parse import strip_image_token
from stylevla.export.splits import SPLITS
from stylevla.view.files import stat_key


class ExportReader:
    """Read-only access to one EXPORT_DIR (module docstring)."""

    def __init__(self, export_dir: str | os.PathLike[str]) -> None:
        self.root = Path(export_dir)
        self._splits: dict[str, tuple[tuple[int, int], dict[str, dict[str, Any]]]] = {}
        self._problems: dict[str, str] = {}
        self._lock = threading.Lock()

    def meta(self) -> dict[str, Any]:
        """``export_meta.json`` (``{}`` when missing or unreadable)."""
        try:
            return read_export_meta(self.root)
        except (OSError, ValueError):
            return {}

    @property
    def view(self) -> str:
        """The export's view, ``bev`` or ``fpv`` (``bev`` when the meta does not say)."""
        return str((self.meta().get("settings") or {}).get("view") or "bev")

    def data_dir(self) -> str | None:
        """The DATA_DIR the export was written from, as its meta records it (may be relative
        to where ``export`` ran, or gone)."""
        value = (self.meta().get("settings") or {}).get("data_dir")
        return str(value) if value else None

    def split(self, split: str) -> dict[str, dict[str, Any]]:
        """The records of ``split`` by id (``{}`` when the split file is missing or broken)."""
        path = llava_path(self.root, split)
        key = stat_key(path)
        with self._lock:
            cached = self._splits.get(split)
            if key is None:
                self._splits.pop(split, None)
                return {}
            if cached is not None and cached[0] == key:
                return cached[1]
            try:
                records = read_llava_split(self.root, split)
                by_id = {str(r["id"]): r for r in records if isinstance(r, dict) and "id" in r}
                self._problems.pop(split, None)
            except (OSError, ValueError, KeyError) as exc:
                self._problems[split] = f"{path.name}: {type(exc).__name__}: {exc}"
                by_id = {}
            self._splits[split] = (key, by_id)
            return by_id

    def splits(self) -> dict[str, dict[str, dict[str, Any]]]:
        """Every split's records by id."""
        return {s: self.split(s) for s in SPLITS}

    def problems(self) -> list[str]:
        return [self._problems[s] for s in sorted(self._problems)]

    def record(self, sample_id: str) -> tuple[str, dict[str, Any]] | None:
        """``(split, record)`` of a sample id, or None."""
        for split in SPLITS:
            rec = self.split(split).get(sample_id)
            if rec is not None:
                return split, rec
        return None

    @staticmethod
    def prompt(record: dict[str, Any]) -> str:
        """The human turn of a record without the image token (what the model is sent)."""
        for turn in record.get("conversations") or []:
            if turn.get("from") == "human":
                return strip_image_token(str(turn.get("value") or ""))
        return ""

    @staticmethod
    def answer(record: dict[str, Any]) -> str:
        """The gpt turn (the ground-truth answer text)."""
        for turn in record.get("conversations") or []:
            if turn.get("from") == "gpt":
                return str(turn.get("value") or "")
        return ""
