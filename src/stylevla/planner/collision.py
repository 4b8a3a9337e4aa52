"""Collision checks of ego candidates with commonroad-drivability-checker.

Design: one ``CollisionWorld`` per episode holds a pycrcc collision checker with every obstacle's
occupancy over the whole episode (time-variant oriented boxes on the 0.1 s grid, exact polygons for
static polygon obstacles) and, separately, the road boundary. A candidate is turned into a
time-variant box sequence only when a style asks for it; the caller checks candidates in cost order
and stops at the first free one, since building one candidate costs ~0.1 ms. A map whose road
boundary cannot be built is planned without the off-road check, never silently: the reason is
logged, kept as ``boundary_error`` and recorded with every episode of it (``EpisodeSummary``).
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
from commonroad.scenario.scenario import Scenario

from stylevla.scenarios.load import ObstacleTable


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
    ) -> bool:
        """Whether the trajectory hits an obstacle or leaves the road (boundary contact); the
        road boundary is checked from its ``boundary_from``-th state on (see ``on_road``)."""
        tvo = self.ego_object(x, y, heading, start_step)
        if self.obstacles.collide(tvo):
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
