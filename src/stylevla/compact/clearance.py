"""The clearance term of the compact model's loss: answers that run into a listed road user.

Design: closed-loop drives of the compact model end mostly in the car ahead
(``docs/closed_loop.md``). On its training states the model fits the planner's braking (the
DAgger data's states behind a fast-closing car where the planner brakes harder than 2 m/s²:
its speed at 3 s 4.29 m/s, the model's 4.32), but around such a state the planner's answers
differ — the car ahead turns off, speeds up or is passed, which the planner knows from the log
and the prompt does not say — so the regression answers their mean, and in a state where the
car ahead keeps its speed that mean drives into it. The regression alone
never sees "this answer overlaps that car"; this term says it, on the model's own answer:

- every agent of the prompt's table (the state vector's agent slots, ego frame) ahead of the
  ego (x > 0) and driving its way (heading within ``SAME_WAY_RAD`` of the ego's) moves on at
  constant velocity along its heading — the same assumption as the lead block's time to
  collision and the CTRA baseline's, the only future the prompt implies. Agents behind,
  oncoming or crossing are left out: moved on at constant velocity they run into the ego (a
  faster car behind, a car in the other lane of a curve), which no answer of the ego's causes
  or can avoid, and the failure measured in closed loop is the car ahead;
- at each 2 Hz mark of the answer, in the agent's frame, with the ego's box (``EGO_LENGTH`` ×
  ``EGO_WIDTH`` at the answer's x, y) taken along the agent's way: where the two boxes overlap
  (the ego's front past the agent's rear, its rear not yet past the agent's front, |lateral
  offset| < the half widths' sum), how far the ego's front is past the agent's rear: the
  *intrusion* (m), 0 behind the agent, beside it or ahead of it (an answer that overtakes and
  moves in ahead of the car). The answer's heading is left out on purpose: the first version put
  the front at the answer's own heading, which offers a way out of the term other than braking
  — turn the answer's heading and the front moves sideways out of the box — and at weight 1.0
  that version trained a model whose answers intruded more, not less (validation: 25 % of the
  answers, ADE 2.24 m; whether the heading or the weight did it was not isolated). Unlike a distance
  between shapes it grows the deeper an answer goes into the car, up to the far side (a mark
  skips the ``length + EGO_LENGTH`` ≈ 9 m window only when closing faster than 18 m/s), and its
  gradient only moves the answer back along the agent's way: it asks for braking, not for a
  swerve;
- with a headway (``headway_s`` > 0, ``CompactConfig.clearance_headway_s``) each agent's box
  reaches back behind it by ``kinematics.headway_zone`` — its speed times the headway times
  t / horizon, the zone the constant-velocity planner keeps free (``build --prediction
  constant-velocity --prediction-headway``) — so on that planner's labels the term asks for the
  gap the labels keep, not only for no contact. The intrusion is then measured from the zone's
  rear end;
- squared up to ``HUBER_M`` and linear beyond (a Huber form: an answer deep inside a car is
  pushed back with a bounded gradient), summed over agents and marks: one number per sample.

``CompactConfig.clearance_weight`` (0 by default: training exactly as before) adds its batch
mean to the regression's total beside PIKC (``compact.train``). Measured (``docs/closed_loop.md``,
"Why the car ahead"): at 0.5 the validation answers running into a car fall from 19.8 % to
14.6 % at the same ADE, and the closed-loop collisions do not change; with the constant-velocity
planner's labels and their 1 s headway (``headway_s``) neither (34.3 → 35.8 %, one seed).
``overlap_share`` is the diagnostic beside it: the share of answers with any intrusion — of the
planner's own answers (the reference) and of a model's.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from stylevla.compact.prompt_inputs import agent_slots
from stylevla.constants import EGO_LENGTH, EGO_WIDTH, FUTURE_DT
from stylevla.kinematics import constant_velocity_positions, headway_zone

#: Intrusion (m) up to which the term is squared, linear beyond.
HUBER_M = 1.0
#: Agents whose heading is within this of the ego's (rad) count as driving its way.
SAME_WAY_RAD = math.pi / 4


def intrusions(answer: Tensor, states: Tensor, headway_s: float = 0.0) -> Tensor:
    """(B, MAX_AGENTS, T) intrusion (m, >= 0) of each answer state (``answer`` (B, T, 5)
    physical ``[x, y, v, a, heading]`` at 0.5 s, 1.0 s, ...) into each listed agent ahead and
    driving the ego's way, moved on at constant velocity, its box reaching back by the
    ``headway_s`` zone (module docstring); 0 for other and empty slots."""
    slots = agent_slots(states.to(answer.dtype))
    present, ax, ay, av, ac, as_, al, aw = (slots[..., i, None] for i in range(8))
    steps = answer.shape[1]
    t = FUTURE_DT * torch.arange(1, steps + 1, dtype=answer.dtype, device=answer.device)
    # each agent's centre at each mark (the planner's prediction, ``kinematics``): (B, A, T)
    cx, cy = constant_velocity_positions(ax, ay, av, torch.atan2(as_, ac), t)
    # the ego's centre at each mark relative to it
    dx, dy = answer[:, None, :, 0] - cx, answer[:, None, :, 1] - cy
    along = dx * ac + dy * as_  # in the agent's frame
    across = -dx * as_ + dy * ac
    behind = headway_zone(av, headway_s, t, steps * FUTURE_DT)  # (B, A, T); 0 without
    depth = along + 0.5 * (al + EGO_LENGTH) + behind  # the ego's front past the zone's rear
    inside = (
        (depth > 0.0) & (depth < al + EGO_LENGTH + behind) & (across.abs() < 0.5 * (aw + EGO_WIDTH))
    )
    intrusion = depth * inside
    ahead = (present > 0.5) & (ax > 0.0) & (ac > math.cos(SAME_WAY_RAD))
    return intrusion * ahead


def clearance_penalty(answer: Tensor, states: Tensor, headway_s: float = 0.0) -> Tensor:
    """(B,) the clearance term per sample: intrusions (into the ``headway_s`` zones too) squared
    up to ``HUBER_M``, linear beyond, summed over agents and marks (module docstring)."""
    depth = intrusions(answer, states, headway_s)
    huber = torch.where(depth <= HUBER_M, depth**2, HUBER_M * (2.0 * depth - HUBER_M))
    return huber.sum(dim=(1, 2))


def overlap_share(answer: Tensor, states: Tensor) -> float:
    """Share of the answers intruding into any counted agent moved on at constant velocity, at
    some 2 Hz mark."""
    if len(answer) == 0:
        return float("nan")
    hit = (intrusions(answer, states) > 0.0).flatten(1).any(dim=1)
    return float(hit.float().mean())
