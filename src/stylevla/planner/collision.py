"""Collision checks of ego candidates with commonroad-drivability-checker.

Design: one ``CollisionWorld`` per episode holds a pycrcc collision checker with every obstacle's
occupancy over the whole episode (time-variant oriented boxes on the 0.1 s grid, exact polygons for
static polygon obstacles) and, separately, the road boundary. A candidate is turned into a
time-variant box sequence only when a style asks for it; the caller checks candidates in cost order
and stops at the first free one, since building one candidate costs ~0.1 ms. A map whose road
boundary cannot be built is planned without the off-road check, never silently: the reason is
logged, kept as ``boundary_error`` and recorded with every episode of it (``EpisodeSummary``).

The occupancies are the logged ones by default: the planner then avoids where each obstacle
*will* be. ``constant_velocity_obstacles`` builds, for one planning step, what an ego that knows
only the present would expect instead: every obstacle present at the step moved on from its
current state at constant speed along its heading (``kinematics.constant_velocity_positions``,
the model the prompt's agent list implies), static ones as they are, obstacles that appear
later not at all (``PlannerConfig.prediction``; docs/closed_loop.md). Only obstacles that can
reach the ego's box within the horizon are added. A planner that checks against the bare
prediction tailgates: its cheapest free candidate ends just behind a car ahead, and when that
car brakes, 0.5 s later no candidate is free (in closed loop it collided in 23.8 % of 265
episodes, the log-knowing planner in 0.4 %; 4.5 % with a 1 s headway). So each moving
obstacle's predicted box also reaches back a headway behind it, its speed times ``headway_s``
times t / horizon: nothing at the first step (a state that starts close behind a car still has
candidates), the whole headway at the horizon (the ego must have opened the gap by then).
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
from commonroad.scenario.scenario import Scenario

from stylevla.kinematics import constant_velocity_positions, headway_zone
from stylevla.scenarios.load import ObstacleTable

#: Reach [m] added to both movers' distances when choosing which obstacles a constant-velocity
#: prediction must hold: the two boxes' half diagonals with room to spare.
_PREDICTION_MARGIN_M = 20.0


class CollisionWorld:
    """Obstacle occupancies and road boundary of one episode, for candidate checks."""

    def __init__(
        self,
        scenario: Scenario,
        obstacles: ObstacleTable,
        ego_length: float,
        ego_width: float,
        road_boundary: bool = True,
    ) -> None:
        import commonroad_dc.pycrcc as pycrcc

        self._pycrcc = pycrcc
        self.half_length = ego_length / 2.0
        self.half_width = ego_width / 2.0
        self.obstacles = pycrcc.CollisionChecker()
        for k in range(len(obstacles.ids)):
            self.obstacles.add_collision_object(self._obstacle_object(obstacles, k))
        self.boundary = None
        #: Why the road boundary could not be built (the off-road check is then off for the
        #: episode: recorded per episode in the manifest and counted by ``stylevla stats``).
        self.boundary_error: str | None = None
        if road_boundary:
            self.boundary, self.boundary_error = self._road_boundary(scenario)
            if self.boundary_error is not None:
                logging.getLogger(__name__).warning(
                    "%s: no road boundary (%s); the off-road check is off for this episode",
                    scenario.scenario_id,
                    self.boundary_error,
                )

    def _obstacle_object(self, table: ObstacleTable, k: int):
        pycrcc = self._pycrcc
        oid = int(table.ids[k])
        if table.static[k]:
            if oid in table.polygons:
                return pycrcc.Polygon(table.polygons[oid].tolist(), [])
            return pycrcc.RectOBB(
                table.length[k] / 2.0,
                table.width[k] / 2.0,
                float(table.heading[k, 0]),
                float(table.x[k, 0]),
                float(table.y[k, 0]),
            )
        steps = np.flatnonzero(np.isfinite(table.x[k]))
        tvo = pycrcc.TimeVariantCollisionObject(int(steps[0]))
        hl, hw = table.length[k] / 2.0, table.width[k] / 2.0
        for s in range(int(steps[0]), int(steps[-1]) + 1):
            x, y, h = table.x[k, s], table.y[k, s], table.heading[k, s]
            if not np.isfinite(x):  # a gap inside the record: hold the last box
                x, y, h = table.x[k, s - 1], table.y[k, s - 1], table.heading[k, s - 1]
            tvo.append_obstacle(pycrcc.RectOBB(hl, hw, float(h), float(x), float(y)))
        return tvo

    def constant_velocity_obstacles(
        self,
        table: ObstacleTable,
        time_step: int,
        n_steps: int,
        dt: float,
        ego_xy: tuple[float, float],
        ego_reach: float,
        headway_s: float = 0.0,
    ):
        """A collision checker of the obstacles present at ``time_step`` as a present-only
        predictor sees them (module docstring): boxes at steps ``time_step + 1`` …
        ``time_step + n_steps``, reaching back ``headway_s`` of the obstacle's speed by the last.
        ``ego_reach``: how far [m] the ego can get over the horizon; obstacles that cannot come
        within it are left out."""
        pycrcc = self._pycrcc
        checker = pycrcc.CollisionChecker()
        rows = table.present(time_step)
        if not len(rows):
            return checker
        x0, y0 = table.x[rows, time_step], table.y[rows, time_step]
        h0, v0 = table.heading[rows, time_step], np.nan_to_num(table.v[rows, time_step])
        horizon = n_steps * dt
        dist = np.hypot(x0 - ego_xy[0], y0 - ego_xy[1])
        reach = ego_reach + np.abs(v0) * (horizon + headway_s) + _PREDICTION_MARGIN_M
        t = np.arange(1, n_steps + 1) * dt
        for j in np.flatnonzero(dist < reach):
            k = int(rows[j])
            if table.static[k]:
                checker.add_collision_object(self._obstacle_object(table, k))
                continue
            behind = headway_zone(float(v0[j]), headway_s, t, horizon)
            # the box's centre moves back by half the zone, its half length grows by as much
            xs, ys = constant_velocity_positions(x0[j], y0[j], v0[j], h0[j], t)
            xs, ys = xs - np.cos(h0[j]) * behind / 2.0, ys - np.sin(h0[j]) * behind / 2.0
            tvo = pycrcc.TimeVariantCollisionObject(int(time_step) + 1)
            hl, hw, h = table.length[k] / 2.0, table.width[k] / 2.0, float(h0[j])
            for xi, yi, bi in zip(xs.tolist(), ys.tolist(), behind.tolist(), strict=True):
                tvo.append_obstacle(pycrcc.RectOBB(hl + bi / 2.0, hw, h, xi, yi))
            checker.add_collision_object(tvo)
        return checker

    def hits_obstacle(self, x: np.ndarray, y: np.ndarray, heading: np.ndarray, start_step: int):
        """Whether the ego's boxes (vehicle centres from ``start_step``) overlap a logged
        obstacle: the check of an executed tick when candidates were checked against a
        prediction."""
        return bool(self.obstacles.collide(self.ego_object(x, y, heading, start_step)))

    @staticmethod
    def _road_boundary(scenario: Scenario):
        """``(boundary, None)``, or ``(None, reason)`` for a map the drivability checker cannot
        bound (degenerate lanelets): no off-road check rather than no episode."""
        from commonroad_dc.boundary.boundary import create_road_boundary_obstacle

        logging.getLogger("commonroad_dc").setLevel(logging.ERROR)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                _, sg = create_road_boundary_obstacle(scenario, method="obb_rectangles")
            except Exception as exc:
                return None, f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
        return sg, None

    def ego_object(self, x: np.ndarray, y: np.ndarray, heading: np.ndarray, start_step: int):
        """Time-variant box sequence of an ego trajectory (vehicle centres) from ``start_step``."""
        pycrcc = self._pycrcc
        tvo = pycrcc.TimeVariantCollisionObject(int(start_step))
        hl, hw = self.half_length, self.half_width
        for xi, yi, hi in zip(x.tolist(), y.tolist(), heading.tolist(), strict=True):
            tvo.append_obstacle(pycrcc.RectOBB(hl, hw, hi, xi, yi))
        return tvo

    def collides(
        self,
        x: np.ndarray,
        y: np.ndarray,
        heading: np.ndarray,
        start_step: int,
        boundary_from: int = 0,
        obstacles=None,
    ) -> bool:
        """Whether the trajectory hits an obstacle or leaves the road (boundary contact); the
        road boundary is checked from its ``boundary_from``-th state on (see ``on_road``).
        ``obstacles``: a checker to use instead of the logged occupancies (a prediction,
        ``constant_velocity_obstacles``)."""
        tvo = self.ego_object(x, y, heading, start_step)
        if (self.obstacles if obstacles is None else obstacles).collide(tvo):
            return True
        if self.boundary is None or boundary_from >= len(x):
            return False
        if boundary_from > 0:
            tvo = self.ego_object(
                x[boundary_from:], y[boundary_from:], heading[boundary_from:], start_step
            )
        return self.boundary.collide(tvo)

    def on_road(self, x: float, y: float, heading: float) -> bool:
        """Whether the ego's box at this pose is clear of the road boundary. Recorded egos can
        start partly off the road (cutting a corner: ``C-DEU_AachenBendplatz-1_141600``); every
        candidate from there touches the boundary at its first state, so the planner then lets
        candidates return to the road within a second (``boundary_from``)."""
        if self.boundary is None:
            return True
        return not self.boundary.collide(
            self.ego_object(np.array([x]), np.array([y]), np.array([heading]), 0)
        )
