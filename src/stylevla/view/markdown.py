"""The tables of a ``report.md`` (evaluation or closed-loop run) as data the page can sort.

Design: a report is written for people, so the page shows its tables as the report has them
(same headers, same formatted cells) rather than rebuilding them from ``metrics.json``; that
keeps one writer of each table (``eval.report``, ``drive.report``). This reads GitHub pipe
tables only: a header row, a ``|---|`` delimiter row, body rows; each table gets the nearest
``#`` heading above it as its title and the last line of text between them as its caption. A cell that reads as a number (``77.39``, ``-0.5``,
``1,280``) gets a numeric ``value`` for sorting; ``–`` and text stay ``None``. Cells are plain
text (backticks and ``**`` removed); the page escapes them.
"""

from __future__ import annotations

import re
from typing import Any

_DELIM = re.compile(r"^\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_NUMBER = re.compile(r"^[-+−]?\d[\d,]*(\.\d+)?(e[-+]?\d+)?$", re.IGNORECASE)


def _cells(line: str) -> list[str]:
    text = line.strip()
    text = text.removeprefix("|").removesuffix("|")
    return [_plain(c) for c in text.split("|")]


def _plain(cell: str) -> str:
    return cell.strip().replace("`", "").replace("**", "")


def cell_value(text: str) -> float | None:
    """The number a cell shows (``None`` for ``–``, text, or an empty cell)."""
    t = text.strip().replace("−", "-")
    if not _NUMBER.match(t):
        return None
    return float(t.replace(",", ""))


def markdown_tables(text: str) -> list[dict[str, Any]]:
    """``[{title, caption, headers, rows: [[{text, value}, ...], ...]}]`` of every pipe table
    in ``text``."""
    lines = text.splitlines()
    tables: list[dict[str, Any]] = []
    title = caption = ""
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("#"):
            title, caption = line.lstrip("#").strip(), ""
        elif line.strip() and not line.strip().startswith("|"):
            caption = _plain(line.strip().lstrip("-* ").strip())
        if (
            line.strip().startswith("|")
            and i + 1 < len(lines)
            and _DELIM.match(lines[i + 1].strip())
        ):
            headers = _cells(line)
            rows = []
            i += 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                cells = _cells(lines[i])
                cells += [""] * (len(headers) - len(cells))
                rows.append([{"text": c, "value": cell_value(c)} for c in cells[: len(headers)]])
                i += 1
            tables.append({"title": title, "caption": caption, "headers": headers, "rows": rows})
            caption = ""
            continue
        i += 1
    return tables
