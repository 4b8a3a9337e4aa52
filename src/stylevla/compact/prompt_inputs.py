"""The numbers a BEV/FPV prompt carries, as the compact model's fixed-size state vector.

Design: the compact model must answer exactly what every other model is asked — a prompt and
an image, also over HTTP — so its state input is parsed from the prompt, never taken from
export metadata. The prompt is read by the project's one reader, ``export.prompt_parse``
(driven by the export's template, so a ``--template`` or optimised wording parses too); this
module only turns a ``ParsedPrompt`` into numbers: history rows, agent slots (type one-hot) and
the goal, each clipped to a documented range. FPV prompts have no agents section: the agent
block is then all zeros ("nobody listed").

The **lead block** (``LEAD_FEATURES`` numbers after the goal) is the same agent table read once
more, as a driver reads it: the nearest agent in the ego's corridor ahead — the arc the ego is
on (its speed and the yaw rate fitted to its history, ``prior_yaw_rates``, the motion prior's
own), as wide as both vehicles plus ``LEAD_MARGIN_M`` — with its gap, its speed along the ego's
path, the closing speed, the inverse time to collision and the deceleration that would stop the
closing within the gap. The agent slots hold the same facts, but which slot is the lead changes
from state to state (nearest first, not "ahead in my lane first"); closed-loop drives end
mostly in the car ahead, the model braking at −1 m/s² with 1 s to collision. Measured: the block
did not change that beyond the spread of two training seeds (``docs/closed_loop.md``, "Every
clean state, a lead block, three answers"), so it is off by default. A model reads the first
``CompactModelConfig.state_dim`` numbers: 180 (``BASE_STATE_DIM``: history, agents, goal —
every model trained before the block existed) or 186 (``LEAD_STATE_DIM``, with it).

The **route block** (``ROUTE_FEATURES`` numbers, last) is the prompt's optional route section
(``export --route``): present, the planner's target speed and the route's (x, y) 10, 20 and 40 m
ahead — the two facts that decide much of the planner's answer and that the paper's prompt does
not carry. Models with ``route_features`` read it beside their ``state_dim`` numbers; without a
route section it is all zeros.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from stylevla.constants import EGO_LENGTH, EGO_WIDTH, ROUTE_AHEAD_M
from stylevla.dataset.instance import HISTORY_STEPS, MAX_AGENTS
from stylevla.export.prompt_parse import ParsedPrompt
from stylevla.kinematics import fit_yaw_rate, fit_yaw_rates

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
#: Lead: present, gap (m), speed along the ego's path (m/s), closing speed (m/s), inverse time
#: to collision (1/s), deceleration that stops the closing within the gap (m/s²).
LEAD_FEATURES = 6
#: Route: present, target speed (m/s), then (x, y) of the route at each ``ROUTE_AHEAD_M`` (m).
ROUTE_FEATURES = 2 + 2 * len(ROUTE_AHEAD_M)
#: Index of the first agent slot in the state vector (the history block comes first).
AGENT_BLOCK_START = HISTORY_STEPS * HISTORY_FEATURES
#: History, agents and goal: the state vector of models trained without the lead block.
BASE_STATE_DIM = HISTORY_STEPS * HISTORY_FEATURES + MAX_AGENTS * AGENT_FEATURES + GOAL_FEATURES
#: History, agents, goal and the lead block: a model's ``state_dim`` is this or ``BASE_STATE_DIM``.
LEAD_STATE_DIM = BASE_STATE_DIM + LEAD_FEATURES
#: Length of ``state_vector`` (the compact model's numeric input; not the 5 of a state): the
#: route block comes last, read by models with ``route_features``.
STATE_VECTOR_DIM = LEAD_STATE_DIM + ROUTE_FEATURES
#: Index of the route block's "present" flag (1 where the prompt has a route section).
ROUTE_PRESENT_INDEX = LEAD_STATE_DIM
#: Bound of the history's fitted yaw rate used by the motion prior and the lead's corridor
#: (rad/s): a noisy fit on a slow vehicle must not make the prior spin.
MAX_PRIOR_YAW_RATE = 1.0
#: The prompt lists agents within 30 m: no lead reads as one this far away.
LEAD_RANGE_M = 30.0
#: Lateral room beyond both half widths within which an agent counts as in the corridor (m).
LEAD_MARGIN_M = 0.3
#: Gap below which the inverse TTC and the stopping deceleration are taken at this gap (m).
LEAD_MIN_GAP_M = 0.5
#: Clips of the inverse TTC (1/s) and of the stopping deceleration (m/s²).
LEAD_CLIP_INV_TTC = 10.0
LEAD_CLIP_DECEL = 20.0
_GOAL_KINDS = ("shape", "lanelet", "route_end")
#: Positions beyond this (m) are clipped: far goals only say "keep going that way".
GOAL_CLIP_M = 150.0
#: Clip of the route's target speed (m/s).
ROUTE_CLIP_SPEED = 70.0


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


def _number(value) -> float:
    """A finite float, or NaN for anything else (a missing or non-numeric cell)."""
    if isinstance(value, (int, float)) and math.isfinite(float(value)):
        return float(value)
    return math.nan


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
        values = np.array([[_number(v) for v in r] for r in raw], dtype=np.float64)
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


def agent_slots(states):
    """(N, MAX_AGENTS, AGENT_FEATURES) view of the agent slots of (N, ``STATE_VECTOR_DIM``) state
    vectors (numpy or torch): present, x, y, v, cos h, sin h, length, width, type one-hot, in
    the ego frame, as ``_agent_blocks`` writes them."""
    end = AGENT_BLOCK_START + MAX_AGENTS * AGENT_FEATURES
    return states[:, AGENT_BLOCK_START:end].reshape(len(states), MAX_AGENTS, AGENT_FEATURES)


def prior_yaw_rates(parsed: Sequence[ParsedPrompt]) -> np.ndarray:
    """(N,) yaw rates of the motion prior: each history's fitted rate, bounded by
    ``MAX_PRIOR_YAW_RATE`` (one array call when the histories have one length)."""
    hists = [np.asarray(p.history, dtype=np.float64) for p in parsed]
    if len({h.shape for h in hists}) == 1:
        h = np.stack(hists)
        rates = fit_yaw_rates(h[..., 0], h[..., 5])
    else:
        rates = np.array([fit_yaw_rate(h[:, 0], h[:, 5]) for h in hists])
    return np.clip(rates, -MAX_PRIOR_YAW_RATE, MAX_PRIOR_YAW_RATE).astype(np.float32)


def lead_block(prompt: ParsedPrompt, yaw_rate: float) -> list[float]:
    """The ``LEAD_FEATURES`` numbers of the nearest agent in the ego's corridor ahead (module
    docstring), ``yaw_rate`` the ego's (rad/s). Without one: not present, the gap at
    ``LEAD_RANGE_M``, the ego's own speed and nothing closing."""
    v0 = prompt.current_speed
    kappa = yaw_rate / max(v0, 1.0)  # curvature of the arc the ego is on
    best: tuple[float, float] | None = None
    for a in prompt.agents[:MAX_AGENTS]:
        x, y, v, h = (_number(a.get(k)) for k in ("x", "y", "v", "heading"))
        if not (x > 0.0 and math.isfinite(y) and math.isfinite(v) and math.isfinite(h)):
            continue
        length = _number(a.get("length"))
        width = _number(a.get("width"))
        length = length if length > 0 else EGO_LENGTH
        width = width if width > 0 else EGO_WIDTH
        if abs(y - 0.5 * kappa * x * x) > 0.5 * (width + EGO_WIDTH) + LEAD_MARGIN_M:
            continue
        gap = max(x - 0.5 * (length + EGO_LENGTH), 0.0)
        if best is None or gap < best[0]:
            best = (gap, v * math.cos(h - kappa * x))  # speed along the path's tangent there
    if best is None:
        return [0.0, LEAD_RANGE_M, min(v0, 60.0), 0.0, 0.0, 0.0]
    gap, v_lead = best[0], max(-60.0, min(60.0, best[1]))
    closing = max(-60.0, min(60.0, v0 - v_lead))
    room = max(gap, LEAD_MIN_GAP_M)
    inv_ttc = min(max(closing, 0.0) / room, LEAD_CLIP_INV_TTC)
    decel = min(max(closing, 0.0) ** 2 / (2.0 * room), LEAD_CLIP_DECEL)
    return [1.0, min(gap, LEAD_RANGE_M), v_lead, closing, inv_ttc, decel]


def _goal_block(goal: dict[str, float | str | None]) -> list[float]:
    gx = _clipped(goal.get("x"), GOAL_CLIP_M)
    gy = _clipped(goal.get("y"), GOAL_CLIP_M)
    out = [gx, gy, math.hypot(gx, gy), 0.0, 0.0, 0.0]
    if goal.get("kind") in _GOAL_KINDS:
        out[3 + _GOAL_KINDS.index(str(goal["kind"]))] = 1.0
    for key in ("time_min", "time_max", "v_min", "v_max"):
        out.extend(_given(goal.get(key), 100.0))
    return out


def route_block(route: dict | None) -> list[float]:
    """The route block of a prompt's route section (all zeros when it has none)."""
    if not route:
        return [0.0] * ROUTE_FEATURES
    out = [1.0, _clipped(route.get("speed"), ROUTE_CLIP_SPEED)]
    for x, y in route["points"]:
        out += [_clipped(x, GOAL_CLIP_M), _clipped(y, GOAL_CLIP_M)]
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


def state_vectors(
    inputs: Sequence[ParsedPrompt], yaw_rates: np.ndarray | None = None
) -> np.ndarray:
    """The (N, ``STATE_VECTOR_DIM``) float32 vectors of history, agents, goal and lead (raw
    units; the model standardises them with statistics fitted on its training split).
    ``yaw_rates``: ``prior_yaw_rates(inputs)`` when the caller has them already. Histories of
    one length are handled as one array (a batch of prompts from one template)."""
    n = len(inputs)
    out = np.zeros((n, STATE_VECTOR_DIM), dtype=np.float32)
    h_end = AGENT_BLOCK_START
    lengths = {len(p.history) for p in inputs}
    if len(lengths) == 1:
        out[:, :h_end] = _history_block(np.stack([p.history for p in inputs]))
    else:
        for i, p in enumerate(inputs):
            out[i, :h_end] = _history_block(np.asarray(p.history)[None])[0]
    a_end = h_end + MAX_AGENTS * AGENT_FEATURES
    out[:, h_end:a_end] = _agent_blocks(inputs)
    out[:, a_end:BASE_STATE_DIM] = np.array(
        [_goal_block(p.goal) for p in inputs], dtype=np.float32
    ).reshape(n, GOAL_FEATURES)
    rates = prior_yaw_rates(inputs) if yaw_rates is None else yaw_rates
    out[:, BASE_STATE_DIM:LEAD_STATE_DIM] = np.array(
        [lead_block(p, float(w)) for p, w in zip(inputs, rates, strict=True)], dtype=np.float32
    ).reshape(n, LEAD_FEATURES)
    out[:, LEAD_STATE_DIM:] = np.array(
        [route_block(p.route) for p in inputs], dtype=np.float32
    ).reshape(n, ROUTE_FEATURES)
    return out


def _mirror_signs() -> np.ndarray:
    signs = np.ones(STATE_VECTOR_DIM, dtype=np.float32)
    h_end = AGENT_BLOCK_START
    signs[1:h_end:HISTORY_FEATURES] = -1.0  # history y
    signs[4:h_end:HISTORY_FEATURES] = -1.0  # history heading
    a_end = h_end + MAX_AGENTS * AGENT_FEATURES
    signs[h_end + 2 : a_end : AGENT_FEATURES] = -1.0  # agent y
    signs[h_end + 5 : a_end : AGENT_FEATURES] = -1.0  # agent sin(heading)
    signs[a_end + 1] = -1.0  # goal y (the lead block reads the same on either side)
    signs[LEAD_STATE_DIM + 3 :: 2] = -1.0  # the route's y
    return signs


#: (STATE_VECTOR_DIM,) ±1: a state vector times these is the one of the scene mirrored left to right
#: (every y and heading negated), for the compact model's mirror augmentation.
MIRROR_SIGNS = _mirror_signs()


def state_vector(inputs: ParsedPrompt) -> np.ndarray:
    """``state_vectors`` of one prompt, (``STATE_VECTOR_DIM``,)."""
    return state_vectors([inputs])[0]
