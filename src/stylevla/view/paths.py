"""Which files the viewer may read: paths below the folders it was opened on, nothing else.

Design: every file the page asks for (a render, an export image, a run's figure, a closed-loop
animation) is addressed as (folder id, path relative to that folder), never as a path of the
machine. ``resolve_under`` turns the pair into a real path only if the result, with every
symbolic link and ``..`` resolved, still lies inside the folder (the folder itself resolved the
same way), and is a regular file; anything else — an absolute path, ``../`` in any spelling the
URL decoder turns into one, a NUL byte, a link that points out, a folder — is ``OutsideError``,
which the server answers with 404 and the same message for every case (it says nothing about
what exists outside). The check runs on the decoded path the server receives, so URL-encoded
forms (``%2e%2e%2f``, ``%2f``) are covered by the same code. Nothing here writes.
"""

from __future__ import annotations

import os
from pathlib import Path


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
