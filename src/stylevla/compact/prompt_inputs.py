"""The numbers a BEV/FPV prompt carries, as the compact model's fixed-size state vector.

Design: the compact model must answer exactly what every other model is asked — a prompt and
an image, also over HTTP — so its state input is parsed from the prompt, never taken from
export metadata. The prompt is read by the project's one reader, ``export.prompt_parse``
(driven by the export's template, so a ``--template`` or optimised wording parses too); this
module only turns a ``ParsedPrompt`` into numbers: history rows, agent slots (type one-hot) and
the goal, each clipped to a documented range. FPV prompts have no agents section: the agent
block is then all zeros ("nobody listed").
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from stylevla.dataset.instance import HISTORY_STEPS, MAX_AGENTS
from stylevla.export.prompt_parse import ParsedPrompt

#: Agent type groups (CommonRoad ``ObstacleType`` values); anything else is "other".
AGENT_TYPE_GROUPS: dict[str, tuple[str, ...]] = {
    "vehicle": ("car", "truck", "bus", "taxi", "priorityVehicle", "motorcycle", "train"),
    "static": (
        "parkedVehicle",
        "constructionZone",
        "building",
        "pillar",
        "median_strip",
        "roadBoundary",
    ),
    "bicycle": ("bicycle",),
    "pedestrian": ("pedestrian",),
}
_TYPE_INDEX = {t: i for i, g in enumerate(AGENT_TYPE_GROUPS.values()) for t in g}
N_TYPE_GROUPS = len(AGENT_TYPE_GROUPS) + 1  # + other

#: Per history row: x, y, v, a, heading, valid.
HISTORY_FEATURES = 6
#: Per agent: present, x, y, v, cos h, sin h, length, width, type one-hot.
AGENT_FEATURES = 8 + N_TYPE_GROUPS
#: Goal: x, y, distance, kind one-hot (shape, lanelet, route end), then (has, value) for
#: time_min, time_max, v_min, v_max.
GOAL_FEATURES = 14
#: Length of ``state_vector`` (the compact model's numeric input; not the 5 of a state).
STATE_VECTOR_DIM = HISTORY_STEPS * HISTORY_FEATURES + MAX_AGENTS * AGENT_FEATURES + GOAL_FEATURES
_GOAL_KINDS = ("shape", "lanelet", "route_end")
#: Positions beyond this (m) are clipped: far goals only say "keep going that way".
GOAL_CLIP_M = 150.0


def _clipped(value: float | str | None, clip: float) -> float:
    """``value`` clipped to ±clip, or 0 when it is missing or not a finite number."""
    if value is None or isinstance(value, str):
        return 0.0
    v = float(value)
    if not math.isfinite(v):
        return 0.0
    return max(-clip, min(clip, v))


def _given(value: float | str | None, clip: float) -> tuple[float, float]:
    """(1, value clipped to ±clip) for a finite number, else (0, 0)."""
    if value is None or isinstance(value, str) or not math.isfinite(float(value)):
        return 0.0, 0.0
    return 1.0, _clipped(value, clip)


#: The numeric agent fields in state-vector order, and the range each is clipped to.
_AGENT_FIELDS = ("x", "y", "v", "heading", "length", "width")
_AGENT_CLIPS = np.array([100.0, 100.0, 60.0, 10.0, 30.0, 10.0])


def _agent_blocks(inputs: Sequence[ParsedPrompt]) -> np.ndarray:
    """(N, MAX_AGENTS · AGENT_FEATURES) agent features of a batch: per agent present, x, y,
    v, cos h, sin h, length, width (each clipped; 0 where missing or not finite) and the type
    one-hot; all zeros for an empty slot."""
    out = np.zeros((len(inputs), MAX_AGENTS, AGENT_FEATURES))
    where = [(i, j) for i, p in enumerate(inputs) for j in range(min(len(p.agents), MAX_AGENTS))]
    if not where:
        return out.reshape(len(inputs), -1)
    agents = [inputs[i].agents[j] for i, j in where]
    raw = [[a[k] for k in _AGENT_FIELDS] for a in agents]
    try:
        values = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError):  # a field that is no number (None, text) counts as missing
        values = np.array(
            [[v if isinstance(v, (int, float)) else math.nan for v in r] for r in raw],
            dtype=np.float64,
        )
    values = np.clip(np.where(np.isfinite(values), values, 0.0), -_AGENT_CLIPS, _AGENT_CLIPS)
    rows, slots = np.array(where).T
    heading = values[:, 3]
    out[rows, slots, 0] = 1.0
    out[rows, slots, 1:4] = values[:, :3]
    out[rows, slots, 4] = np.cos(heading)
    out[rows, slots, 5] = np.sin(heading)
    out[rows, slots, 6:8] = values[:, 4:6]
    types = [_TYPE_INDEX.get(str(a["type"]), N_TYPE_GROUPS - 1) for a in agents]
    out[rows, slots, 8 + np.array(types)] = 1.0
    return out.reshape(len(inputs), -1)


def _goal_block(goal: dict[str, float | str | None]) -> list[float]:
    gx = _clipped(goal.get("x"), GOAL_CLIP_M)
    gy = _clipped(goal.get("y"), GOAL_CLIP_M)
    out = [gx, gy, math.hypot(gx, gy), 0.0, 0.0, 0.0]
    if goal.get("kind") in _GOAL_KINDS:
        out[3 + _GOAL_KINDS.index(str(goal["kind"]))] = 1.0
    for key in ("time_min", "time_max", "v_min", "v_max"):
        out.extend(_given(goal.get(key), 100.0))
    return out


def _history_block(history: np.ndarray) -> np.ndarray:
    """(N, K, 6) history rows → (N, HISTORY_STEPS · HISTORY_FEATURES), padded at the oldest
    end: x, y, v, a, heading (0 where missing) and whether the row is complete."""
    hist = history[:, -HISTORY_STEPS:, 1:6]
    ok = np.isfinite(hist)
    rows = np.concatenate([np.where(ok, hist, 0.0), ok.all(axis=-1, keepdims=True)], axis=-1)
    out = np.zeros((len(history), HISTORY_STEPS, HISTORY_FEATURES))
    out[:, HISTORY_STEPS - rows.shape[1] :] = rows
    return out.reshape(len(history), -1)


def state_vectors(inputs: Sequence[ParsedPrompt]) -> np.ndarray:
    """The (N, ``STATE_VECTOR_DIM``) float32 vectors of history, agents and goal (raw units; the model
    standardises them with statistics fitted on its training split). Histories of one length
    are handled as one array (a batch of prompts from one template)."""
    n = len(inputs)
    out = np.zeros((n, STATE_VECTOR_DIM), dtype=np.float32)
    h_end = HISTORY_STEPS * HISTORY_FEATURES
    lengths = {len(p.history) for p in inputs}
    if len(lengths) == 1:
        out[:, :h_end] = _history_block(np.stack([p.history for p in inputs]))
    else:
        for i, p in enumerate(inputs):
            out[i, :h_end] = _history_block(np.asarray(p.history)[None])[0]
    a_end = h_end + MAX_AGENTS * AGENT_FEATURES
    out[:, h_end:a_end] = _agent_blocks(inputs)
    out[:, a_end:] = np.array([_goal_block(p.goal) for p in inputs], dtype=np.float32).reshape(
        n, GOAL_FEATURES
    )
    return out


def _mirror_signs() -> np.ndarray:
    signs = np.ones(STATE_VECTOR_DIM, dtype=np.float32)
    h_end = HISTORY_STEPS * HISTORY_FEATURES
    signs[1:h_end:HISTORY_FEATURES] = -1.0  # history y
    signs[4:h_end:HISTORY_FEATURES] = -1.0  # history heading
    a_end = h_end + MAX_AGENTS * AGENT_FEATURES
    signs[h_end + 2 : a_end : AGENT_FEATURES] = -1.0  # agent y
    signs[h_end + 5 : a_end : AGENT_FEATURES] = -1.0  # agent sin(heading)
    signs[a_end + 1] = -1.0  # goal y
    return signs


#: (STATE_VECTOR_DIM,) ±1: a state vector times these is the one of the scene mirrored left to right
#: (every y and heading negated), for the compact model's mirror augmentation.
MIRROR_SIGNS = _mirror_signs()


def state_vector(inputs: ParsedPrompt) -> np.ndarray:
    """``state_vectors`` of one prompt, (``STATE_VECTOR_DIM``,)."""
    return state_vectors([inputs])[0]
