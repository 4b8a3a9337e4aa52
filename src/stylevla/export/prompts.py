"""Prompt wording of the instruction datasets: style commands and the BEV/FPV human turns.

Design (paper Sec. II-B, II-C-2):
- every word a model reads lives here; ``PromptTemplate`` holds the sections' wording as plain
  string fields so a prompt optimiser (DSPy) can rewrite them and ``save_template`` /
  ``load_template`` keep the result as JSON beside a run;
- a BEV prompt has (1) Ego Vehicle History, (2) Traffic Agents States, (3) Goal Region, (4) the
  Style Command and (5) the answer format, after a short explanation of the ego frame; the FPV
  prompt is the same without (2): vision only, so the model cannot shortcut perception;
- templates use ``{name}`` placeholders from ``PLACEHOLDERS`` only, replaced literally (not with
  ``str.format``), so the JSON example in the answer instruction needs no escaped braces;
- style commands: ``STYLE_COMMANDS`` (several paraphrases per style, used in training exports)
  and ``HELD_OUT_COMMANDS`` (never used for training, for evaluating unseen paraphrases); each
  names its own style and no other. The per-instance choice is seeded from (seed, instance_id)
  by ``command_rng``, so a command never changes between exports; a counterfactual one (another
  style's command on the same state, ``counterfactual_command``) from the counterfactual id
  ``{instance_id}@{style}``, for training samples and evaluation queries alike.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stylevla.constants import ROUTE_AHEAD_M
from stylevla.dataset.instance import (
    AGENT_RADIUS,
    FUTURE_DT,
    HISTORY_STEPS,
    MAX_AGENTS,
    STEP_DT,
)
from stylevla.dataset.store import atomic_write_json
from stylevla.export.answer import format_number
from stylevla.styles import STYLES

#: The token that stands for the image in a human turn (LLaVA convention: at its start).
IMAGE_TOKEN = "<image>"

# --------------------------------------------------------------------------- style commands
#: Training paraphrases of the style command, per style. Each names its style (capitalised).
STYLE_COMMANDS: dict[str, list[str]] = {
    "comfort": [
        "Plan a trajectory with Comfort driving style: smooth, gentle acceleration and braking with minimal jerk.",
        "Drive in Comfort mode. Prioritise passenger comfort: accelerate and brake gently and avoid abrupt changes in speed or steering.",
        "Use the Comfort driving style: keep the motion smooth and jerk-free, even if progress is slower.",
        "Generate a Comfort-style trajectory that a passenger would find relaxing: soft acceleration, early and gentle braking, smooth lane keeping.",
        "Comfort mode: plan the next seconds so that acceleration changes slowly and the ride stays smooth.",
        "Follow a Comfort driving style, minimising longitudinal and lateral jerk and avoiding harsh manoeuvres.",
        "Plan with the Comfort style: calm, even driving with gradual speed changes.",
        "Act as a Comfort-oriented driver: favour smoothness over speed and keep every manoeuvre gentle.",
    ],
    "sporty": [
        "Plan a trajectory with Sporty driving style: brisk acceleration and quick progress towards the desired speed.",
        "Drive in Sporty mode. Make fast progress, accelerate decisively and keep close to the desired speed.",
        "Use the Sporty driving style: dynamic and efficient, accepting firmer acceleration and braking.",
        "Generate a Sporty-style trajectory that gains speed quickly and keeps a high pace where the road allows.",
        "Sporty mode: prioritise progress and speed, with assertive but feasible acceleration.",
        "Follow a Sporty driving style, minimising the time spent below the desired speed.",
        "Plan with the Sporty style: energetic driving, quick speed changes, little hesitation.",
        "Act as a Sporty driver: favour pace over smoothness while staying within the vehicle's limits.",
    ],
    "safety": [
        "Plan a trajectory with Safety driving style: keep large distances to other road users and drive cautiously.",
        "Drive in Safety mode. Keep generous gaps to all traffic participants and be careful near occluded areas.",
        "Use the Safety driving style: defensive driving with wide margins and moderate speed.",
        "Generate a Safety-style trajectory that anticipates hidden hazards and leaves plenty of room to other vehicles.",
        "Safety mode: prioritise distance to obstacles and visibility over progress.",
        "Follow a Safety driving style, slowing down where the view is blocked and keeping large buffers.",
        "Plan with the Safety style: cautious, anticipatory driving with ample spacing.",
        "Act as a Safety-first driver: favour margins and caution over speed.",
    ],
    "balanced": [
        "Plan a trajectory with Balanced driving style: a moderate trade-off between smoothness, progress and distance to others.",
        "Drive in Balanced mode. Keep a reasonable pace, smooth control and sensible gaps to other vehicles.",
        "Use the Balanced driving style: neither hurried nor hesitant, with moderate acceleration.",
        "Generate a Balanced-style trajectory that weighs smoothness, travel time and clearance evenly.",
        "Balanced mode: drive like a sensible everyday driver with moderate speed changes.",
        "Follow a Balanced driving style, combining steady progress with smooth and careful driving.",
        "Plan with the Balanced style: measured acceleration, a fair pace and adequate spacing.",
        "Act as a Balanced driver: compromise between pace, smoothness and caution.",
    ],
    "default": [
        "Plan a trajectory with Default driving style: the planner's standard behaviour, tracking the desired speed.",
        "Drive in Default mode. Follow the road at the desired speed using the baseline planner settings.",
        "Use the Default driving style: standard driving without extra emphasis on smoothness or margins.",
        "Generate a Default-style trajectory: baseline behaviour that mainly keeps the desired speed.",
        "Default mode: drive as the baseline configuration does, aiming for the desired velocity.",
        "Follow the Default driving style, the reference behaviour of the motion planner.",
        "Plan with the Default style: plain, standard driving towards the goal.",
        "Act as the Default driver: baseline settings, keep the target speed.",
    ],
}

#: Paraphrases kept out of every training export (for evaluating unseen wordings).
HELD_OUT_COMMANDS: dict[str, list[str]] = {
    "comfort": [
        "Take it easy in Comfort mode: the passengers should barely feel any acceleration or braking.",
        "Produce a trajectory in the Comfort style, with soft, progressive speed changes and no jolts.",
        "Comfort driving, please: glide smoothly and keep the jerk as low as possible.",
        "Chauffeur-like Comfort style: gentle starts, gentle stops, smooth curves.",
    ],
    "sporty": [
        "Sporty driving, please: get up to speed fast and hold a brisk pace.",
        "Produce a trajectory in the Sporty style, pushing for progress with firm acceleration.",
        "Be dynamic in Sporty mode: waste no time and keep the speed up.",
        "An agile, Sporty style: decisive throttle and a high but feasible speed.",
    ],
    "safety": [
        "Safety driving, please: stay well clear of other vehicles and be ready for surprises.",
        "Produce a trajectory in the Safety style, defensive and with wide clearances.",
        "Be vigilant in Safety mode: keep your distance and reduce speed where you cannot see.",
        "A careful, Safety-oriented style: large gaps, moderate speed, no risky moves.",
    ],
    "balanced": [
        "Balanced driving, please: an even mix of pace, smoothness and caution.",
        "Produce a trajectory in the Balanced style, moderate in every respect.",
        "Be reasonable in Balanced mode: steady progress without harsh inputs or tight gaps.",
        "A well-rounded, Balanced style: middle-of-the-road speed and smooth control.",
    ],
    "default": [
        "Default driving, please: the standard baseline behaviour.",
        "Produce a trajectory in the Default style, as the planner would drive without a preference.",
        "Stay in Default mode: ordinary driving that tracks the desired speed.",
        "The Default, baseline style: no special preference, just follow the road towards the goal.",
    ],
}


def command_rng(seed: int, instance_id: str) -> np.random.Generator:
    """A generator seeded from ``(seed, instance_id)`` only (sha256, not Python's salted ``hash``),
    so an instance gets the same command in every export with the same seed."""
    digest = hashlib.sha256(f"{int(seed)}\x00{instance_id}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:16], "little"))


def style_command(style: str, rng: np.random.Generator, held_out: bool = False) -> str:
    """One paraphrase of ``style``'s command, chosen with ``rng`` (``held_out``: from
    ``HELD_OUT_COMMANDS``, which training exports never use)."""
    table = HELD_OUT_COMMANDS if held_out else STYLE_COMMANDS
    if style not in table:
        raise ValueError(f"unknown style {style!r}; choose from {', '.join(STYLES)}")
    options = table[style]
    return options[int(rng.integers(len(options)))]


# --------------------------------------------------------------------------- counterfactuals
#: Separates a sample id from the requested style in a counterfactual sample's or query's id.
QUERY_SEP = "@"


def counterfactual_id(sample_id: str, style: str) -> str:
    """The id of ``sample_id``'s state asked with ``style``'s command: ``{sample_id}@{style}``
    (training samples of the export and evaluation queries alike)."""
    return f"{sample_id}{QUERY_SEP}{style}"


def counterfactual_command(style: str, sample_id: str, seed: int, held_out: bool = False) -> str:
    """``style``'s command for ``sample_id``'s state asked counterfactually: seeded with the
    counterfactual id, so the export and the evaluation word the same query the same way."""
    return style_command(style, command_rng(seed, counterfactual_id(sample_id, style)), held_out)


def with_command(prompt: str, old: str, new: str) -> str:
    """``prompt`` with its one occurrence of the command ``old`` replaced by ``new``."""
    if not old:
        raise ValueError("the sample's meta has no command to replace")
    count = prompt.count(old)
    if count != 1:
        raise ValueError(f"the command occurs {count} times in the prompt, not once")
    return prompt.replace(old, new)


# --------------------------------------------------------------------------- template
#: Placeholders a template field may use; anything else in ``{identifier}`` form is an error.
PLACEHOLDERS: tuple[str, ...] = (
    "history_s",
    "history_hz",
    "radius",
    "max_agents",
    "horizon",
    "n_states",
    "dt",
    "goal_x",
    "goal_y",
    "time_min",
    "time_max",
    "v_min",
    "v_max",
    "route_speed",
    *(f"route_{axis}{i}" for i in range(1, len(ROUTE_AHEAD_M) + 1) for axis in "xy"),
    *(f"route_d{i}" for i in range(1, len(ROUTE_AHEAD_M) + 1)),
)
PLACEHOLDER_RE = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")


@dataclass(frozen=True)
class PromptTemplate:
    """The wording of every section of a human turn (placeholders: ``PLACEHOLDERS``).

    Tables (history, agents) are rendered as a header line of column names followed by one
    comma-separated row per entry; only the wording around them is a field.
    """

    bev_intro: str = (
        "You are the motion planner of an automated vehicle. The image is a bird's-eye view of "
        "the area within {radius} m of the ego vehicle, rotated so that the ego vehicle faces up."
    )
    fpv_intro: str = (
        "You are the motion planner of an automated vehicle. The image is the view of the "
        "vehicle's front roof camera; perceive the road and all other traffic participants "
        "from the image."
    )
    frame_note: str = (
        "All coordinates are in the ego frame: the origin is the ego vehicle's centre now, x points "
        "forward along its heading and y to the left; headings are relative to the current ego "
        "heading, in (-π, π]. Units: t in s, x and y in m, v in m/s, a (longitudinal "
        "acceleration) in m/s², heading in rad."
    )
    history_header: str = (
        "Ego Vehicle History (the last {history_s} s at {history_hz} Hz, oldest first, t relative "
        "to now):"
    )
    history_columns: str = "t, x, y, v, a, heading"
    agents_header: str = (
        "Traffic Agents States (up to {max_agents} nearest within {radius} m, nearest first):"
    )
    agents_columns: str = "id, type, x, y, v, heading, length, width"
    agents_none: str = "No other traffic participants within {radius} m."
    goal_header: str = "Goal Region:"
    goal_shape: str = "The centre of the goal region is at x = {goal_x} m, y = {goal_y} m."
    goal_lanelet: str = "The goal lane is reached around x = {goal_x} m, y = {goal_y} m."
    goal_route_end: str = (
        "No goal position is given; follow the route towards x = {goal_x} m, y = {goal_y} m."
    )
    goal_time_between: str = "Reach it between {time_min} s and {time_max} s from now."
    goal_time_by: str = "Reach it within {time_max} s from now."
    goal_time_after: str = "Reach it no earlier than {time_min} s from now."
    goal_speed_between: str = "Arrive with a speed between {v_min} and {v_max} m/s."
    goal_speed_min: str = "Arrive with a speed of at least {v_min} m/s."
    goal_speed_max: str = "Arrive with a speed of at most {v_max} m/s."
    #: The route section (after the goal): empty in the paper's template, so its prompts have
    #: none; ``ROUTE_TEMPLATE`` words it (``export --route``). Rows without ``route`` get none.
    route_header: str = ""
    route_sentence: str = ""
    command_header: str = "Style Command:"
    answer_instruction: str = (
        "Answer with one JSON object and nothing else: {n_states} future ego states, one every "
        '{dt} s from t = {dt} s to t = {horizon} s, in the ego frame above:\n{"states": [{"t": '
        '{dt}, "x": ..., "y": ..., "v": ..., "a": ..., "heading": ...}, ...]}\n'
        "Write t with 1 decimal, x, y, v and a with 2 decimals, heading with 3."
    )

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, str):
                raise ValueError(f"template field {field.name!r} must be a string")
            unknown = sorted(set(PLACEHOLDER_RE.findall(value)) - set(PLACEHOLDERS))
            if unknown:
                raise ValueError(
                    f"template field {field.name!r} uses unknown placeholder(s) {unknown}; "
                    f"allowed: {', '.join(PLACEHOLDERS)}"
                )

    def to_dict(self) -> dict[str, str]:
        """The fields as a plain dict (JSON-ready)."""
        return dataclasses.asdict(self)


DEFAULT_TEMPLATE = PromptTemplate()
#: The paper's template plus the route section (``export --route``): the planner's target speed
#: and where its route goes (``scenarios.route_ahead``), what signs and a navigation system tell a
#: driver.
ROUTE_TEMPLATE = dataclasses.replace(
    DEFAULT_TEMPLATE,
    route_header="Route Ahead:",
    route_sentence=(
        "Target speed {route_speed} m/s (the speed limit where the map has one). The route passes "
        + ", ".join(
            f"x = {{route_x{i}}} m, y = {{route_y{i}}} m after {{route_d{i}}} m"
            for i in range(1, len(ROUTE_AHEAD_M) + 1)
        )
        + "."
    ),
)


def with_route_section(template: PromptTemplate) -> PromptTemplate:
    """``template`` with ``ROUTE_TEMPLATE``'s route wording where it has none of its own."""
    if has_route_section(template):
        return template
    return dataclasses.replace(
        template,
        route_header=ROUTE_TEMPLATE.route_header,
        route_sentence=ROUTE_TEMPLATE.route_sentence,
    )


def has_route_section(template: PromptTemplate) -> bool:
    """Whether prompts written with ``template`` carry the route section."""
    return bool(template.route_header.strip() and template.route_sentence.strip())


def save_template(
    path: str | os.PathLike[str], template: PromptTemplate = DEFAULT_TEMPLATE
) -> Path:
    """Write ``template`` as JSON (atomically), e.g. after a prompt-optimisation run."""
    return atomic_write_json(path, template.to_dict())


def load_template(path: str | os.PathLike[str]) -> PromptTemplate:
    """Read a template written by ``save_template``; missing fields take the default wording
    (old files keep working when a field is added), unknown fields are an error."""
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a prompt template must be a JSON object")
    names = {f.name for f in dataclasses.fields(PromptTemplate)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{path}: unknown template field(s) {unknown}")
    return PromptTemplate(**data)


# --------------------------------------------------------------------------- rendering
def _num(value: Any, decimals: int) -> str:
    """Fixed-decimal text of ``value`` without a minus on zero; ``n/a`` if missing."""
    if value is None:
        return "n/a"
    value = float(value)
    return format_number(value, decimals) if math.isfinite(value) else "n/a"


def fill_placeholders(text: str, values: Mapping[str, str]) -> str:
    """Replace the ``{name}`` placeholders present in ``values``; everything else is literal."""
    return PLACEHOLDER_RE.sub(lambda m: values.get(m.group(1), m.group(0)), text)


def common_values(horizon: float) -> dict[str, str]:
    """The values of the placeholders that do not depend on the row (history, radius, horizon)."""
    n_states = round(horizon / FUTURE_DT)
    return {
        "history_s": _num(STEP_DT * (HISTORY_STEPS - 1), 1),
        "history_hz": f"{round(1.0 / STEP_DT):d}",
        "radius": f"{AGENT_RADIUS:g}",
        "max_agents": str(MAX_AGENTS),
        "horizon": _num(horizon, 1),
        "n_states": str(n_states),
        "dt": _num(FUTURE_DT, 1),
    }


def _history_section(row: Mapping[str, Any], t: PromptTemplate, values: Mapping[str, str]) -> str:
    lines = [
        fill_placeholders(t.history_header, values),
        fill_placeholders(t.history_columns, values),
    ]
    for r in row.get("ego_history") or []:
        lines.append(", ".join([_num(r[0], 1), *(_num(v, 2) for v in r[1:5]), _num(r[5], 3)]))
    return "\n".join(lines)


def _agents_section(row: Mapping[str, Any], t: PromptTemplate, values: Mapping[str, str]) -> str:
    agents = list(row.get("agents") or [])[:MAX_AGENTS]
    if not agents:
        return "\n".join(
            [fill_placeholders(t.agents_header, values), fill_placeholders(t.agents_none, values)]
        )
    lines = [
        fill_placeholders(t.agents_header, values),
        fill_placeholders(t.agents_columns, values),
    ]
    for a in agents:
        lines.append(
            ", ".join(
                [
                    str(a["id"]),
                    str(a["type"]),
                    _num(a["x"], 2),
                    _num(a["y"], 2),
                    _num(a["v"], 2),
                    _num(a["heading"], 3),
                    _num(a["length"], 2),
                    _num(a["width"], 2),
                ]
            )
        )
    return "\n".join(lines)


def _goal_section(row: Mapping[str, Any], t: PromptTemplate, values: Mapping[str, str]) -> str:
    goal = row.get("goal") or {}
    vals = dict(values)
    vals.update(
        goal_x=_num(goal.get("x"), 2),
        goal_y=_num(goal.get("y"), 2),
        time_min=_num(goal.get("time_min_s"), 1),
        time_max=_num(goal.get("time_max_s"), 1),
        v_min=_num(goal.get("v_min"), 2),
        v_max=_num(goal.get("v_max"), 2),
    )
    kind = goal.get("kind")
    position = {"lanelet": t.goal_lanelet, "route_end": t.goal_route_end}.get(kind, t.goal_shape)
    parts = [fill_placeholders(position, vals)]
    lo, hi = goal.get("time_min_s"), goal.get("time_max_s")
    started = lo is None or lo <= 0.0
    if hi is not None and hi < 0.0:
        pass  # the window has passed: nothing to ask for
    elif hi is not None and not started:
        parts.append(fill_placeholders(t.goal_time_between, vals))
    elif hi is not None:
        parts.append(fill_placeholders(t.goal_time_by, vals))
    elif not started:
        parts.append(fill_placeholders(t.goal_time_after, vals))
    v_lo, v_hi = goal.get("v_min"), goal.get("v_max")
    if v_lo is not None and v_hi is not None:
        parts.append(fill_placeholders(t.goal_speed_between, vals))
    elif v_lo is not None:
        parts.append(fill_placeholders(t.goal_speed_min, vals))
    elif v_hi is not None:
        parts.append(fill_placeholders(t.goal_speed_max, vals))
    return "\n".join([fill_placeholders(t.goal_header, vals), " ".join(parts)])


def _route_section(row: Mapping[str, Any], t: PromptTemplate, values: Mapping[str, str]) -> str:
    route = row["route"]
    vals = dict(values)
    vals["route_speed"] = _num(route["speed"], 2)
    for i, ((x, y), dist) in enumerate(zip(route["points"], ROUTE_AHEAD_M, strict=True), start=1):
        vals.update(
            {f"route_x{i}": _num(x, 2), f"route_y{i}": _num(y, 2), f"route_d{i}": f"{dist:g}"}
        )
    return "\n".join(
        [fill_placeholders(t.route_header, vals), fill_placeholders(t.route_sentence, vals)]
    )


def _prompt(
    row: Mapping[str, Any],
    command: str,
    template: PromptTemplate,
    horizon: float | None,
    with_agents: bool,
) -> str:
    h = float(row["horizon_s"] if horizon is None else horizon)
    if h <= 0:
        raise ValueError(f"horizon must be positive, got {h}")
    values = common_values(h)
    intro = template.bev_intro if with_agents else template.fpv_intro
    sections = [fill_placeholders(intro, values), fill_placeholders(template.frame_note, values)]
    sections.append(_history_section(row, template, values))
    if with_agents:
        sections.append(_agents_section(row, template, values))
    sections.append(_goal_section(row, template, values))
    if has_route_section(template):
        if not row.get("route"):
            raise ValueError(
                f"instance {row.get('instance_id', '?')}: the template has a route section but "
                "the row has no route (export --route computes it from the source files)"
            )
        sections.append(_route_section(row, template, values))
    sections.append("\n".join([fill_placeholders(template.command_header, values), command]))
    sections.append(fill_placeholders(template.answer_instruction, values))
    return "\n\n".join(sections)


def bev_prompt(
    row: Mapping[str, Any],
    command: str,
    template: PromptTemplate = DEFAULT_TEMPLATE,
    horizon: float | None = None,
) -> str:
    """The BEV human turn (without the image token): frame note, Ego Vehicle History, Traffic
    Agents States, Goal Region, Style Command, answer format for ``horizon`` (default: the
    row's ``horizon_s``)."""
    return _prompt(row, command, template, horizon, with_agents=True)


def fpv_prompt(
    row: Mapping[str, Any],
    command: str,
    template: PromptTemplate = DEFAULT_TEMPLATE,
    horizon: float | None = None,
) -> str:
    """The FPV human turn: ``bev_prompt`` without the traffic agents (vision only, against
    shortcut learning: the model has to perceive the other road users in the image)."""
    return _prompt(row, command, template, horizon, with_agents=False)


def human_turn(prompt: str) -> str:
    """The human turn as trained on: the image token first, then the prompt."""
    return f"{IMAGE_TOKEN}\n{prompt}"
