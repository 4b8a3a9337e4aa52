"""The 0.1 s checks of a closed-loop episode: collision, leaving the road, and who was at fault.

Design: ``EgoChecks`` asks commonroad-drivability-checker (pycrcc, the primitives the planner's
``CollisionWorld`` is built from) whether the ego's box at a step overlaps an obstacle's
occupancy at that step: oriented boxes from the live obstacle table (``drive.agents``, so
reactive agents are checked where they really are), exact polygons for static polygon
obstacles; a centre-distance filter keeps the check to the obstacles that can touch. Leaving
the road is nuPlan's drivable-area rule: a corner of the ego's box more than 0.3 m from the road
surface (``scenarios.road.road_union``). ``classify_collision`` sorts a collision as nuPlan does:
the ego stopped (not at fault), the other one stopped (at fault), the ego hit it in front (at
fault), it hit the ego from behind (not at fault), side contact (at fault only while the ego is
not inside one lane, e.g. changing lanes); "front", "rear" and "side" from where the two boxes
overlap along the ego (the overlap's centroid beyond a quarter of the ego's length ahead or
behind its centre). What was hit is a ``vehicle``, a ``vru`` (pedestrian, bicycle) or an
``object`` (anything else; nuPlan halves a score for one object instead of zeroing it).
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from stylevla.constants import EGO_LENGTH, EGO_WIDTH
from stylevla.scenarios.load import EgoState, Episode, ObstacleTable, box_polygon
from stylevla.scenarios.road import lanelet_area, road_union

#: nuPlan's drivable-area tolerance: a corner further than this outside the road is off-road (m).
OFF_ROAD_M = 0.3
#: Below this speed a road user counts as stopped (m/s).
STOPPED_V = 0.05
VEHICLE_TYPES = frozenset(
    {"car", "truck", "bus", "motorcycle", "taxi", "priorityVehicle", "parkedVehicle", "train"}
)
VRU_TYPES = frozenset({"pedestrian", "bicycle"})


def obstacle_class(obstacle_type: str) -> str:
    """``vehicle``, ``vru`` or ``object`` of a CommonRoad obstacle type."""
    if obstacle_type in VRU_TYPES:
        return "vru"
    if obstacle_type in VEHICLE_TYPES:
        return "vehicle"
    return "object"


class EgoChecks:
    """Collision and road checks of one episode against a (live) obstacle table."""

    def __init__(
        self,
        episode: Episode,
        table: ObstacleTable,
        ego_length: float = EGO_LENGTH,
        ego_width: float = EGO_WIDTH,
    ) -> None:
        import commonroad_dc.pycrcc as pycrcc

        self._pycrcc = pycrcc
        self.episode = episode
        self.table = table
        self.length, self.width = ego_length, ego_width
        self.road = road_union(episode.scenario.lanelet_network)
        self._reach = 0.5 * np.hypot(table.length, table.width) + 0.5 * math.hypot(
            ego_length, ego_width
        )
        self._static: dict[int, object] = {}
        for k in np.flatnonzero(table.static):
            oid = int(table.ids[k])
            if oid in table.polygons:
                self._static[int(k)] = pycrcc.Polygon(table.polygons[oid].tolist(), [])
        self._lanes: list[shapely.Geometry] | None = None

    def ego_box(self, state: EgoState):
        return self._pycrcc.RectOBB(
            0.5 * self.length,
            0.5 * self.width,
            float(state.heading),
            float(state.x),
            float(state.y),
        )

    def _obstacle(self, k: int, t: int):
        if k in self._static:
            return self._static[k]
        tab = self.table
        return self._pycrcc.RectOBB(
            0.5 * float(tab.length[k]),
            0.5 * float(tab.width[k]),
            float(tab.heading[k, t]),
            float(tab.x[k, t]),
            float(tab.y[k, t]),
        )

    def collision(self, state: EgoState) -> int | None:
        """Index (in the table) of an obstacle the ego touches at ``state.time_step``, or None."""
        t = state.time_step
        idx = self.table.present(t)
        if len(idx) == 0:
            return None
        d = np.hypot(self.table.x[idx, t] - state.x, self.table.y[idx, t] - state.y)
        near = idx[d <= self._reach[idx]]
        if len(near) == 0:
            return None
        ego = self.ego_box(state)
        for k in near[np.argsort(d[d <= self._reach[idx]], kind="stable")]:
            if ego.collide(self._obstacle(int(k), t)):
                return int(k)
        return None

    def corners(self, state: EgoState) -> np.ndarray:
        """(4, 2) corners of the ego's box."""
        poly = box_polygon(state.x, state.y, state.heading, self.length, self.width)
        return np.asarray(poly.exterior.coords)[:4]

    def off_road(self, state: EgoState) -> float:
        """How far the ego's furthest corner lies outside the road (0 when all are on it)."""
        c = self.corners(state)
        inside = shapely.contains_xy(self.road, c[:, 0], c[:, 1])
        if inside.all():
            return 0.0
        points = shapely.points(c[~inside])
        return float(shapely.distance(self.road, points).max())

    def in_one_lane(self, state: EgoState) -> bool:
        """Whether the ego's box lies inside a single lanelet."""
        if self._lanes is None:
            self._lanes = [
                lanelet_area(la) for la in self.episode.scenario.lanelet_network.lanelets
            ]
            for lane in self._lanes:
                shapely.prepare(lane)
        box = box_polygon(state.x, state.y, state.heading, self.length, self.width)
        return any(lane.contains(box) for lane in self._lanes if not lane.is_empty)

    def classify_collision(self, state: EgoState, k: int) -> dict:
        """nuPlan's collision type of the ego at ``state`` touching obstacle ``k`` (module
        docstring): ``kind``, ``at_fault``, the obstacle's ``id``, ``type`` and ``class``."""
        tab, t = self.table, state.time_step
        obstacle_v = 0.0 if tab.static[k] else float(tab.v[k, t])
        oid = int(tab.ids[k])
        if oid in tab.polygons:
            other = shapely.Polygon(tab.polygons[oid])
        else:
            other = box_polygon(
                tab.x[k, t], tab.y[k, t], tab.heading[k, t], tab.length[k], tab.width[k]
            )
        ego = box_polygon(state.x, state.y, state.heading, self.length, self.width)
        if state.v < STOPPED_V:
            kind, at_fault = "stopped_ego", False
        elif obstacle_v < STOPPED_V:
            kind, at_fault = "stopped_track", True
        else:
            overlap = ego.intersection(other)
            centre = overlap.centroid if not overlap.is_empty else other.centroid
            along = (centre.x - state.x) * math.cos(state.heading) + (
                centre.y - state.y
            ) * math.sin(state.heading)
            if along > 0.25 * self.length:
                kind, at_fault = "active_front", True
            elif along < -0.25 * self.length:
                kind, at_fault = "active_rear", False
            else:
                kind, at_fault = "active_lateral", not self.in_one_lane(state)
        return {
            "step": int(t),
            "id": oid,
            "type": tab.types[k],
            "class": obstacle_class(tab.types[k]),
            "kind": kind,
            "at_fault": bool(at_fault),
            "ego_v": float(state.v),
            "obstacle_v": obstacle_v,
        }
