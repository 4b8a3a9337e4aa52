"""What a folder is (a dataset, an export, an evaluation run, ...), decided in one place.

Design: every stage writes one kind of folder (shared/DESIGN.md, "Folders") and marks it with a
file that only that stage writes, named by the stage's own constant: ``manifest.json`` or
``instances/`` (dataset, ``dataset.store``), ``export_meta.json`` (export, ``export.llava``),
``predictions.jsonl`` or ``metrics.json`` (evaluation run), ``compact_config.json`` or
``train_config.yaml`` (training run), ``adapter_config.json`` (a LoRA checkpoint, peft's name),
``comparison.json`` (a ``stylevla report`` folder), ``episodes.jsonl`` or ``drive_meta.json``
(a drive run, ``drive.run``; it holds a ``metrics.json`` too and is not an evaluation run).
``require`` checks a folder a command reads, ``check_output`` one it is about to write (missing,
empty, of the same kind, or of no known kind: fine; a file or a folder of another kind: refused). Both raise ``FolderError`` with one line
that says what the path is and what was expected, before anything is written; nothing here
writes. The stage modules that own the names are imported lazily and only as far as needed
(training-run names live in modules that import torch), so a check that passes imports only the
owner of the kind asked for; naming another kind in an error may import more.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

DATASET = "dataset"
EXPORT = "export"
EVAL_RUN = "evaluation run"
TRAIN_RUN = "training run"
CHECKPOINT = "LoRA checkpoint"
REPORT = "report"
DRIVE = "drive run"

#: (module, constant) naming the marker files of each kind, cheapest module first; a plain
#: string is a file name no module of ours defines.
_MARKERS: dict[str, tuple[tuple[str, str] | str, ...]] = {
    DATASET: (
        ("stylevla.dataset.store", "MANIFEST_NAME"),
        ("stylevla.dataset.store", "INSTANCES_DIR"),
    ),
    EXPORT: (("stylevla.export.llava", "META_NAME"),),
    EVAL_RUN: (
        ("stylevla.eval.run", "PREDICTIONS_NAME"),
        ("stylevla.eval.evaluate", "METRICS_NAME"),
    ),
    TRAIN_RUN: (
        ("stylevla.compact.train", "CONFIG_NAME"),
        ("stylevla.train.config", "CONFIG_NAME"),
    ),
    CHECKPOINT: ("adapter_config.json",),  # peft's file name (train.trainer.merge reads it)
    REPORT: ("comparison.json",),  # written by eval.report.compare_runs
    DRIVE: (("stylevla.drive.run", "EPISODES_NAME"), ("stylevla.drive.run", "META_NAME")),
}
#: A folder with the markers of the value is not of the key's kind (shared file names).
_NOT_IF: dict[str, str] = {EVAL_RUN: DRIVE}
#: The command that makes each kind.
MAKERS = {
    DATASET: "stylevla build",
    EXPORT: "stylevla export",
    EVAL_RUN: "stylevla eval",
    TRAIN_RUN: "stylevla train",
    CHECKPOINT: "stylevla train (its checkpoint-N folders)",
    REPORT: "stylevla report",
    DRIVE: "stylevla drive",
}


class FolderError(ValueError):
    """A path is not the folder a command needs (the message is one line for the user)."""


def _name(marker: tuple[str, str] | str) -> str:
    if isinstance(marker, str):
        return marker
    module, attr = marker
    return str(getattr(importlib.import_module(module), attr))


def _article(kind: str) -> str:
    return "an" if kind[0] in "aeiou" else "a"


def is_kind(path: str | os.PathLike[str], kind: str) -> bool:
    """Whether the folder ``path`` holds a marker file of ``kind``."""
    path = Path(path)
    if not path.is_dir() or not any((path / _name(m)).exists() for m in _MARKERS[kind]):
        return False
    return kind not in _NOT_IF or not is_kind(path, _NOT_IF[kind])


def kinds(path: str | os.PathLike[str]) -> list[str]:
    """Every kind whose marker the folder ``path`` holds (usually one; none for other folders)."""
    return [kind for kind in _MARKERS if is_kind(path, kind)]


def _other_kind(path: Path, kind: str | None) -> str | None:
    """The first kind other than ``kind`` whose marker ``path`` holds (modules loaded lazily)."""
    return next((k for k in _MARKERS if k != kind and is_kind(path, k)), None)


def _marker_text(kind: str) -> str:
    return _name(_MARKERS[kind][0])


def require(path: str | os.PathLike[str], kind: str) -> Path:
    """``path`` as a ``Path`` if it is a folder of ``kind``; else ``FolderError`` saying what it
    is (missing, a file, empty, another kind, or an unknown folder) and how to make one."""
    path = Path(path)
    a, what = _article(kind), f"{kind} folder"
    how = f"make one with `{MAKERS[kind]}`"
    if not path.exists():
        raise FolderError(f"{path} does not exist; expected {a} {what} ({how})")
    if not path.is_dir():
        raise FolderError(f"{path} is a file, not {a} {what}")
    if is_kind(path, kind):
        return path
    other = _other_kind(path, kind)
    if other:
        raise FolderError(
            f"{path} is {_article(other)} {other} folder, not {a} {what} "
            f"(no {_marker_text(kind)}; {how})"
        )
    if not any(path.iterdir()):
        raise FolderError(f"{path} is an empty folder, not {a} {what} ({how})")
    raise FolderError(f"{path} is not {a} {what}: it has no {_marker_text(kind)} ({how})")


def check_output(path: str | os.PathLike[str], kind: str | None) -> Path:
    """``path`` as a ``Path`` if a command may write ``kind`` there (None: a folder of no kind
    of ours, e.g. a merged model); else ``FolderError``. Fine: a missing path whose nearest
    existing parent is a folder, an empty folder, a folder of ``kind`` (resumed or rewritten),
    a folder of no known kind. Refused: a file, a path below a file, a folder of another kind."""
    path = Path(path)
    what = f"{_article(kind)} {kind}" if kind else "the output"
    if path.exists() and not path.is_dir():
        raise FolderError(f"{path} is a file; {what} needs a folder there")
    parent = path
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise FolderError(f"{parent} is a file, so {path} cannot be created")
    if not path.exists() or (kind is not None and is_kind(path, kind)):
        return path
    other = _other_kind(path, kind)
    if other:
        raise FolderError(
            f"refusing to write {what} into {path}: it is {_article(other)} {other} folder "
            "(choose another folder)"
        )
    return path
