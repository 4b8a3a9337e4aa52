"""The route ahead of the ego: the planner's target speed and where its reference path goes.

Design: the planner's choice depends on two things no prompt of the paper carries — the speed its
velocity-offset term aims at (the map's lowest speed limit on the next ``max(v, 5) · H`` metres of
the route, else the episode's desired speed) and the route it follows through a junction. A
driver has both from the signs and the navigation system. Measured on the real corpus'
held-out maps (``docs/compact.md``, "The route in the prompt"), a gradient-boosted model of the
prompt's numbers misses 39.5 % of the 3 s end points by more than 2 m, 30.3 % when it is also
given these two facts.

``RouteGeometry`` is built once per episode from its reference path (extended straight behind its
start by ``REF_BEHIND_M``, as the planner plans on it) and the map's speed limits along it; the
planner takes its target speed from ``desired_speed`` (one implementation), and ``ahead`` gives
what the prompt's route section says (``export.prompts``): the target speed and the route's
points ``ROUTE_AHEAD_M`` metres of arc length ahead of the ego's nearest route point, in the ego
frame (x along the heading, y to the left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stylevla.constants import ROUTE_AHEAD_M
from stylevla.scenarios.load import REF_SPACING, EgoState, Episode, extend_polyline
from stylevla.scenarios.speed_limits import route_speed_limits

#: Straight extension of the reference path behind its start [m]. commonroad-route-planner starts
#: a route at the start of the ego's lanelet, which may lie less than the rear-axle offset (1.42 m)
#: behind the ego; frenetix projects the rear axle into the curvilinear frame, and such a frame is
#: "x and/or y coordinate outside of projection domain". The planner's crop keeps 15 m behind.
REF_BEHIND_M = 20.0
#: Speed below which the target speed's look-ahead is taken at this speed [m/s].
LOOKAHEAD_MIN_SPEED = 5.0


@dataclass(frozen=True)
class RouteAhead:
    """What the route section of a prompt says at one state."""

    speed: float  #: the velocity-offset term's target [m/s]
    points: tuple[tuple[float, float], ...]  #: (x, y) at ``ROUTE_AHEAD_M`` ahead, ego frame [m]

    def to_row(self) -> dict[str, object]:
        """The instance-row form the prompt writer reads (``row["route"]``)."""
        return {"speed": self.speed, "points": [list(p) for p in self.points]}


class RouteGeometry:
    """An episode's reference path as the planner plans on it, with the map's speed limits."""

    def __init__(self, episode: Episode, horizon_s: float) -> None:
        self.episode = episode
        self.horizon_s = float(horizon_s)
        ref = extend_polyline(episode.reference_path, 0.0, REF_SPACING, behind=REF_BEHIND_M)
        self.ref = ref
        self.ref_s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ref, axis=0).T))])
        self.speed_limits = route_speed_limits(episode.scenario.lanelet_network, ref)

    def nearest_index(self, x: float, y: float) -> int:
        """Index of the route point nearest to (x, y)."""
        return int(np.argmin(np.hypot(self.ref[:, 0] - x, self.ref[:, 1] - y)))

    def desired_speed(self, v: float, index: int) -> float:
        """The velocity-offset term's target at speed ``v`` from route point ``index``: the
        lowest map speed limit on the route from there to ``max(v, 5) · H`` ahead (capping a goal
        velocity interval's centre when the goal has one), else ``episode.desired_speed`` (maps
        without limits)."""
        s0 = self.ref_s[index]
        ahead = (self.ref_s >= s0) & (
            self.ref_s <= s0 + max(v, LOOKAHEAD_MIN_SPEED) * self.horizon_s
        )
        window = self.speed_limits[ahead]
        window = window[np.isfinite(window)]
        if not len(window):
            return float(self.episode.desired_speed)
        limit = float(window.min())
        velocity = self.episode.goal.velocity
        if velocity is not None and math.isfinite(velocity[1]):
            return min(float(self.episode.desired_speed), limit)
        return limit

    def ahead(self, x: float, y: float, heading: float, v: float) -> RouteAhead:
        """The route section's facts for an ego at (x, y) with ``heading`` and speed ``v``
        (world frame; the centre of the vehicle, as the instances' frames are), both from the
        nearest route point as the planner takes it (so the points' arc lengths are good to
        half the ``REF_SPACING`` of the route's vertices)."""
        index = self.nearest_index(x, y)
        s0 = self.ref_s[index]
        c, s = math.cos(heading), math.sin(heading)
        points = []
        for dist in ROUTE_AHEAD_M:
            px = float(np.interp(s0 + dist, self.ref_s, self.ref[:, 0]))
            py = float(np.interp(s0 + dist, self.ref_s, self.ref[:, 1]))
            dx, dy = px - x, py - y
            points.append((c * dx + s * dy, -s * dx + c * dy))
        return RouteAhead(speed=self.desired_speed(v, index), points=tuple(points))

    def ahead_of(self, state: EgoState) -> RouteAhead:
        """``ahead`` for a planner state."""
        return self.ahead(state.x, state.y, state.heading, state.v)
