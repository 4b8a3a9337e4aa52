"""Which files the viewer may read, and the two ways it reads them.

Design: every file the page asks for (a render, an export image, a run's figure, a closed-loop
animation) is addressed as (folder id, path relative to that folder), never as a path of the
machine. ``resolve_under`` turns the pair into a real path only if the result, with every
symbolic link and ``..`` resolved, still lies inside the folder (the folder itself resolved the
same way), and is a regular file; anything else — an absolute path, ``../`` in any spelling the
URL decoder turns into one, a NUL byte, a link that points out, a folder — is ``OutsideError``,
which the server answers with 404 and the same message for every case (it says nothing about
what exists outside). The check runs on the decoded path the server receives, so URL-encoded
forms (``%2e%2e%2f``, ``%2f``) are covered by the same code. The readers cache what they
read by ``stat_key`` (size, mtime) — a file rewritten atomically gets a new one — and read side
files with ``read_json``, which takes a missing or half-written file as empty rather than
failing the page. Nothing here writes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


class OutsideError(LookupError):
    """A requested path is not a file inside the folder it was asked from."""


def resolve_under(root: str | os.PathLike[str], relative: str) -> Path:
    """The file ``root / relative`` if it lies inside ``root`` after resolving links and ``..``.

    Raises ``OutsideError`` for an absolute ``relative``, a NUL byte, a result outside ``root``
    (links included), or anything that is not a regular file.
    """
    if not isinstance(relative, str) or "\x00" in relative or not relative.strip():
        raise OutsideError("not a file of this folder")
    if relative.startswith(("/", "\\")) or Path(relative).is_absolute():
        raise OutsideError("not a file of this folder")
    base = Path(root).resolve()
    try:
        target = (base / relative).resolve(strict=True)
    except (OSError, RuntimeError) as exc:  # missing, a link loop, a name too long
        raise OutsideError("not a file of this folder") from exc
    if not target.is_relative_to(base) or not target.is_file():
        raise OutsideError("not a file of this folder")
    return target


def relative_to(root: str | os.PathLike[str], path: str | os.PathLike[str]) -> str | None:
    """``path`` relative to ``root`` (both resolved) as a POSIX string, None if it is outside."""
    base, target = Path(root).resolve(), Path(path).resolve()
    if not target.is_relative_to(base):
        return None
    return target.relative_to(base).as_posix()


def stat_key(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """(size, mtime in ns) of a file, None if it is not there: what a cached read is keyed by."""
    try:
        st = Path(path).stat()
    except OSError:
        return None
    return st.st_size, st.st_mtime_ns


def read_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A JSON object file; ``{}`` when it is missing, unreadable or not an object."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}
