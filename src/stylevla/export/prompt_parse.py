"""The inverse of ``prompts``: a human turn read back into the numbers and words it was written from.

Design: ``prompts`` writes a prompt from a ``PromptTemplate``; this module reads one back with the
same template object, so every reader in the project (physics baselines, the compact model's
inputs, the prompt optimiser, figures) sees one parse of one contract, and a template written by
``--template`` or the prompt optimiser parses exactly like the default one:

- sections are the prompt's blank-line separated blocks, found by the template's own headers
  (their literal text up to the first placeholder or parenthesis);
- tables (history, agents) are the rows under the header and its column line, comma separated,
  ``n/a`` read as NaN (the writer's ``_num``);
- sentences with ``{placeholders}`` (goal, time and speed windows, the route section, the answer
  instruction) become
  regular expressions with one number group per placeholder (a placeholder used twice must repeat
  its first value), so the horizon comes from the template's answer instruction, whatever its
  wording;
- a prompt whose history header is not the template's (a client of ``stylevla serve`` with its own
  wording) still gives its history: the first block of rows of six numbers. Its horizon is then
  ``None`` unless the instruction matches, and callers fall back to what they know (the sample's
  meta, the model's own horizon);
- ``strip_image_token`` / ``split_human_turn`` invert ``prompts.human_turn``.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stylevla.constants import ROUTE_AHEAD_M
from stylevla.dataset.instance import MAX_AGENTS
from stylevla.export.prompts import (
    DEFAULT_TEMPLATE,
    IMAGE_TOKEN,
    PLACEHOLDER_RE,
    PromptTemplate,
    has_route_section,
)

#: A number as the writer prints it (fixed decimals, optional minus) or ``n/a``.
_NUM = r"(?:[+-]?\d+(?:\.\d+)?|n/a)"
#: A history row of any wording: six comma-separated numbers (agent rows start with an id and a
#: type word, so they never match).
_SIX_NUMBERS = re.compile(rf"^\s*{_NUM}(?:\s*,\s*{_NUM}){{5}}\s*$")
#: The goal sentences in the order they are tried (the position sentence first).
_GOAL_POSITION = (
    ("lanelet", "goal_lanelet"),
    ("route_end", "goal_route_end"),
    ("shape", "goal_shape"),
)
_GOAL_WINDOWS = (
    "goal_time_between",
    "goal_time_by",
    "goal_time_after",
    "goal_speed_between",
    "goal_speed_min",
    "goal_speed_max",
)


@dataclass(frozen=True)
class ParsedPrompt:
    """What one prompt asks: its numbers, the style command and the answer horizon."""

    history: np.ndarray  #: (K, 6) ``[t, x, y, v, a, heading]``, NaN where ``n/a``
    agents: list[dict[str, Any]] = field(default_factory=list)
    goal: dict[str, Any] = field(default_factory=dict)
    command: str = ""
    horizon: float | None = None  #: s; None when the answer instruction is not the template's
    #: the route section (``prompts.ROUTE_TEMPLATE``): ``{"speed": m/s, "points": [(x, y), ...]}``
    #: at ``ROUTE_AHEAD_M``; None when the template or the prompt has none
    route: dict[str, Any] | None = None

    @property
    def current_speed(self) -> float:
        """The ego speed now (last history row; 0 when missing)."""
        v = float(self.history[-1, 3])
        return v if math.isfinite(v) else 0.0

    @property
    def current_state(self) -> np.ndarray:
        """(5,) ``[x, y, v, a, heading]`` of the last history row (t = 0)."""
        return np.asarray(self.history[-1, 1:6], dtype=np.float64)


# --------------------------------------------------------------------------- image token
def strip_image_token(text: str) -> str:
    """The human turn without the LLaVA ``<image>`` token (and the newline behind it)."""
    if text.startswith(IMAGE_TOKEN):
        text = text[len(IMAGE_TOKEN) :]
        if text.startswith("\n"):
            text = text[1:]
    return text.replace(IMAGE_TOKEN, "")


def split_human_turn(value: str) -> str:
    """The prompt of a human turn as ``prompts.human_turn`` writes it (exactly one leading
    ``<image>\\n``); anything else is a ``ValueError`` (training data must be well formed)."""
    prefix = IMAGE_TOKEN + "\n"
    if not value.startswith(prefix) or IMAGE_TOKEN in value[len(prefix) :]:
        raise ValueError(f"human turn must start with exactly one {IMAGE_TOKEN!r} and a newline")
    return value[len(prefix) :]


# --------------------------------------------------------------------------- helpers
@functools.lru_cache(maxsize=512)
def sentence_regex(sentence: str) -> re.Pattern[str]:
    """``sentence`` as a regular expression: each ``{name}`` a number group (named at its first
    use, the same value again at a later one), the rest literal."""
    seen: set[str] = set()
    parts: list[str] = []
    last = 0
    for m in PLACEHOLDER_RE.finditer(sentence):
        parts.append(re.escape(sentence[last : m.start()]))
        name = m.group(1)
        parts.append(f"(?P={name})" if name in seen else f"(?P<{name}>{_NUM})")
        seen.add(name)
        last = m.end()
    parts.append(re.escape(sentence[last:]))
    return re.compile("".join(parts))


def _number(text: str | None) -> float | None:
    if text is None or text == "n/a":
        return None
    return float(text)


def _header_prefix(header: str) -> str:
    """The literal start of a section header (up to its first placeholder or parenthesis)."""
    return re.split(r"[({]", header, maxsplit=1)[0].strip()


def _blocks(prompt: str) -> list[str]:
    return [b.strip("\n") for b in prompt.split("\n\n")]


def _find_block(blocks: list[str], header: str) -> str | None:
    prefix = _header_prefix(header)
    for block in blocks:
        if prefix and block.startswith(prefix):
            return block
    return None


def _cells(line: str) -> list[float]:
    """Comma-separated numbers of a table row (``n/a`` → NaN); ``ValueError`` if one is not."""
    return [float(c) for c in line.replace("n/a", "nan").split(",")]


def _table_rows(block: str | None, header: str) -> list[str]:
    """The rows of a table section: the lines after its header line(s) and its column line."""
    if block is None:
        return []
    skip = len(header.splitlines()) + 1
    return [line for line in block.splitlines()[skip:] if line.strip()]


# --------------------------------------------------------------------------- sections
def _history(blocks: list[str], prompt: str, t: PromptTemplate) -> np.ndarray:
    rows = _table_rows(_find_block(blocks, t.history_header), t.history_header)
    table = [_cells(r) for r in rows if _SIX_NUMBERS.match(r)]
    if not table:  # another wording: the first block of six-number rows
        for line in prompt.splitlines():
            if _SIX_NUMBERS.match(line):
                table.append(_cells(line))
            elif table:
                break
    if not table:
        raise ValueError("the prompt has no ego history table")
    return np.array(table, dtype=np.float64)


def _agents(blocks: list[str], t: PromptTemplate) -> list[dict[str, Any]]:
    agents = []
    for line in _table_rows(_find_block(blocks, t.agents_header), t.agents_header):
        parts = line.split(",")
        if len(parts) != 8:
            continue
        try:
            x, y, v, h, length, width = _cells(",".join(parts[2:]))
        except ValueError:
            continue
        agents.append(
            {
                "id": parts[0].strip(),
                "type": parts[1].strip(),
                "x": x,
                "y": y,
                "v": v,
                "heading": h,
                "length": length,
                "width": width,
            }
        )
    return agents[:MAX_AGENTS]


def _goal(blocks: list[str], t: PromptTemplate) -> dict[str, Any]:
    block = _find_block(blocks, t.goal_header)
    goal: dict[str, Any] = {}
    if block is None:
        return goal
    for kind, name in _GOAL_POSITION:
        m = sentence_regex(getattr(t, name)).search(block)
        if m:
            goal.update(kind=kind, x=_number(m.group("goal_x")), y=_number(m.group("goal_y")))
            break
    for name in _GOAL_WINDOWS:
        m = sentence_regex(getattr(t, name)).search(block)
        if m:
            goal.update({k: _number(v) for k, v in m.groupdict().items()})
    return goal


def _route(blocks: list[str], t: PromptTemplate) -> dict[str, Any] | None:
    if not has_route_section(t):
        return None
    block = _find_block(blocks, t.route_header)
    m = sentence_regex(t.route_sentence).search(block) if block is not None else None
    if not m:
        return None
    values = {k: _number(v) for k, v in m.groupdict().items()}
    points = [
        (values.get(f"route_x{i}"), values.get(f"route_y{i}"))
        for i in range(1, len(ROUTE_AHEAD_M) + 1)
    ]
    if values.get("route_speed") is None or any(x is None or y is None for x, y in points):
        return None
    return {"speed": values["route_speed"], "points": points}


def _command(blocks: list[str], t: PromptTemplate) -> str:
    block = _find_block(blocks, t.command_header)
    if block is None:
        return ""
    skip = len(t.command_header.splitlines())
    return " ".join(block.splitlines()[skip:]).strip()


def _horizon(prompt: str, t: PromptTemplate) -> float | None:
    m = sentence_regex(t.answer_instruction).search(prompt)
    if not m:
        return None
    values = m.groupdict()
    if values.get("horizon") is not None:
        return float(values["horizon"])
    if values.get("n_states") is not None and values.get("dt") is not None:
        return int(float(values["n_states"])) * float(values["dt"])
    return None


def parse_prompt(prompt: str, template: PromptTemplate = DEFAULT_TEMPLATE) -> ParsedPrompt:
    """The ``ParsedPrompt`` of a BEV or FPV human turn written with ``template`` (the image token
    may be present). ``ValueError`` when it has no ego history."""
    prompt = strip_image_token(prompt)
    blocks = _blocks(prompt)
    return ParsedPrompt(
        history=_history(blocks, prompt, template),
        agents=_agents(blocks, template),
        goal=_goal(blocks, template),
        command=_command(blocks, template),
        horizon=_horizon(prompt, template),
        route=_route(blocks, template),
    )
