"""Bird's-eye-view (BEV) renderer: ego-centred, heading-up, 30 m radius, 448 × 448 RGB.

Design: the map is the expensive, unchanging part, so ``BevRenderer`` turns a lanelet network
once into flat numpy batches in world coordinates (lanelet polygons, the lane-marking strokes of
``render.markings`` widened to parallel hairlines, direction chevrons, stop lines, traffic-light
bars), each element with a bounding box. A frame is then one 2 × 3 affine transform (world →
fixed-point pixels, ego at the centre, heading up) of the batches' elements whose boxes meet the
view, and OpenCV fill/polyline calls (``LINE_AA``, 4 fractional bits) on a preset background;
obstacles, goal, trail and ego come from the ``RenderScene`` and are transformed with the same
matrix. It carries what
commonroad-io's ``MPRenderer`` view carries; ``render_bev_mprenderer`` is that reference (and the
benchmark baseline), rotated heading-up with ``cv2.warpAffine``. Which bounds are marked, how
(unknown markings included) and where the dashes lie is ``render.markings``'s, shared with the FPV;
only the widths are the BEV's: wider than paint (0.25 m, 2 px; broad and stop lines 0.5 m), so a
line stays visible at 7.5 px/m.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import shapely
from commonroad.scenario.lanelet import LaneletNetwork

from stylevla.render.markings import (
    BROAD,
    LINE,
    STOP,
    arc_length,
    junction_lanelets,
    map_strokes,
    offset_polyline,
    point_at,
    simplify_polyline,
    stop_line,
)
from stylevla.render.scene import RenderScene
from stylevla.scenarios.load import STEP_DT, ObstacleTable

__all__ = [
    "BACKGROUND_COLOR",
    "BEV_RADIUS_M",
    "BEV_SIZE",
    "CLASS_COLORS",
    "EGO_COLOR",
    "GOAL_ALPHA",
    "GOAL_COLOR",
    "MARKING_COLOR",
    "ROAD_COLOR",
    "TRAFFIC_LIGHT_COLORS",
    "TRAIL_COLOR",
    "BevRenderer",
    "obstacle_class",
    "render_bev",
    "render_bev_mprenderer",
    "world_to_pixel",
]

BEV_SIZE = 448
BEV_RADIUS_M = 30.0

RGB = tuple[int, int, int]

#: Off-road ground.
BACKGROUND_COLOR: RGB = (172, 190, 152)
#: Road surface (every lanelet polygon).
ROAD_COLOR: RGB = (104, 104, 108)
#: Lane boundaries, markings and stop lines.
MARKING_COLOR: RGB = (245, 245, 245)
#: Driving-direction chevrons along lane centres.
ARROW_COLOR: RGB = (150, 150, 156)
#: Outline of obstacles and the ego, so touching vehicles stay apart.
OUTLINE_COLOR: RGB = (25, 25, 25)
#: Goal region, blended with ``GOAL_ALPHA`` over what is below it.
GOAL_COLOR: RGB = (255, 205, 0)
GOAL_ALPHA = 0.4
#: The ego's past 0.5 s.
TRAIL_COLOR: RGB = (255, 150, 150)
#: The ego vehicle.
EGO_COLOR: RGB = (220, 30, 30)
#: Obstacles by class; ``static`` is every static obstacle (parked cars, construction zones, ...).
CLASS_COLORS: dict[str, RGB] = {
    "car": (30, 115, 235),
    "truck": (130, 60, 200),
    "bus": (245, 140, 10),
    "bicycle": (20, 175, 90),
    "pedestrian": (235, 50, 180),
    "other": (150, 95, 45),
    "static": (55, 60, 80),
}
#: Traffic-light states (``TrafficLightState`` values).
TRAFFIC_LIGHT_COLORS: dict[str, RGB] = {
    "red": (230, 20, 20),
    "yellow": (250, 200, 0),
    "redYellow": (250, 120, 0),
    "green": (20, 200, 60),
    "inactive": (90, 90, 90),
}

#: CommonRoad ``ObstacleType`` values → palette class (anything not listed is ``other``).
_TYPE_CLASS = {
    "car": "car",
    "taxi": "car",
    "priorityVehicle": "car",
    "parkedVehicle": "car",
    "truck": "truck",
    "bus": "bus",
    "bicycle": "bicycle",
    "motorcycle": "bicycle",
    "pedestrian": "pedestrian",
}

#: Drawn width (metres) of each marking stroke kind (``render.markings``): lane lines, broad lines
#: and stop lines (the marking geometry itself, dashes and double lines, is ``render.markings``'s).
LINE_WIDTH_M = 0.25
STOP_LINE_WIDTH_M = 0.5
STROKE_WIDTH_M = {LINE: LINE_WIDTH_M, BROAD: 2.0 * LINE_WIDTH_M, STOP: STOP_LINE_WIDTH_M}
#: Direction chevrons: spacing along a lane, length and half width.
ARROW_SPACING_M = 12.0
ARROW_LENGTH_M = 1.2
ARROW_HALF_WIDTH_M = 0.6
#: Pedestrians are drawn as discs of at least this radius.
MIN_PEDESTRIAN_RADIUS_M = 0.35

_BOX, _PEDESTRIAN, _POLYGON = 0, 1, 2  # how an obstacle is drawn

_SHIFT = 4  # fractional bits of OpenCV's fixed-point coordinates
_ONE = 1 << _SHIFT


def obstacle_class(obstacle_type: str, static: bool = False) -> str:
    """Palette class (a ``CLASS_COLORS`` key) of a CommonRoad obstacle type."""
    if static:
        return "static"
    return _TYPE_CLASS.get(obstacle_type, "other")


def _affine(ego_xy: Sequence[float], ego_heading: float, size: int, radius_m: float) -> np.ndarray:
    """2 × 3 matrix world (x, y, 1) → pixel (col, row), ego at the centre, heading up.

    Pixel (i, j) has its centre at integer coordinates, so the image centre is (size − 1) / 2.
    """
    scale = size / (2.0 * radius_m)
    c, s = math.cos(ego_heading), math.sin(ego_heading)
    ex, ey = float(ego_xy[0]), float(ego_xy[1])
    mid = 0.5 * (size - 1)
    # forward f = c dx + s dy → up; left l = −s dx + c dy → towards smaller columns
    return np.array(
        [
            [scale * s, -scale * c, mid - scale * (s * ex - c * ey)],
            [-scale * c, -scale * s, mid + scale * (c * ex + s * ey)],
        ]
    )


def world_to_pixel(
    xy: np.ndarray,
    ego_xy: Sequence[float],
    ego_heading: float,
    size: int = BEV_SIZE,
    radius_m: float = BEV_RADIUS_M,
) -> np.ndarray:
    """(N, 2) float pixel coordinates (col, row) of world points ``xy``.

    The ego centre maps to ((size − 1) / 2, (size − 1) / 2), the ego heading points up (smaller
    rows) and the ego's left to smaller columns; ``size`` pixels span ``2 · radius_m`` metres.
    """
    a = _affine(ego_xy, ego_heading, size, radius_m)
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    return pts @ a[:, :2].T + a[:, 2]


@dataclass
class _Batch:
    """Polylines/polygons in world coordinates, flat: ``verts[starts[i]:ends[i]]`` is element i."""

    verts: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    boxes: np.ndarray  # (M, 4): xmin, ymin, xmax, ymax

    @classmethod
    def of(cls, parts: Sequence[np.ndarray]) -> _Batch:
        parts = [np.asarray(p, dtype=float).reshape(-1, 2) for p in parts if len(p) >= 2]
        if not parts:
            z = np.zeros(0, dtype=np.int64)
            return cls(np.zeros((0, 2)), z, z, np.zeros((0, 4)))
        lens = np.array([len(p) for p in parts], dtype=np.int64)
        ends = np.cumsum(lens)
        boxes = np.array([[*p.min(axis=0), *p.max(axis=0)] for p in parts])
        return cls(np.vstack(parts), ends - lens, ends, boxes)

    def __len__(self) -> int:
        return len(self.starts)

    def select(self, view: np.ndarray) -> np.ndarray:
        """Indices of elements whose bounding box meets the axis-aligned ``view`` box."""
        b = self.boxes
        return np.flatnonzero(
            (b[:, 0] <= view[2])
            & (b[:, 2] >= view[0])
            & (b[:, 1] <= view[3])
            & (b[:, 3] >= view[1])
        )

    def pixels(self, a: np.ndarray, sel: np.ndarray) -> list[np.ndarray]:
        """Fixed-point int32 pixel arrays of elements ``sel`` under the affine ``a``."""
        if len(sel) == 0:
            return []
        lens = self.ends[sel] - self.starts[sel]
        offs = np.cumsum(lens)
        idx = np.arange(offs[-1]) + np.repeat(self.starts[sel] - (offs - lens), lens)
        p = np.rint((self.verts[idx] @ a[:, :2].T + a[:, 2]) * _ONE).astype(np.int32)
        o = [0, *offs.tolist()]
        return [p[i:j] for i, j in itertools.pairwise(o)]  # 4× faster than np.split


def _chevrons(centre: np.ndarray) -> list[np.ndarray]:
    """Direction chevrons ``<tip>`` along a lane centre, pointing in the driving direction."""
    s = arc_length(centre)
    total = s[-1]
    if total < 2.0 * ARROW_LENGTH_M:
        return []
    if total < ARROW_SPACING_M:
        positions = np.array([0.5 * total])
    else:
        positions = np.arange(0.5 * ARROW_SPACING_M, total - ARROW_LENGTH_M, ARROW_SPACING_M)
    out = []
    for p in positions:
        tip = point_at(centre, s, p + 0.5 * ARROW_LENGTH_M)
        back = point_at(centre, s, p - 0.5 * ARROW_LENGTH_M)
        d = tip - back
        d /= max(float(np.hypot(*d)), 1e-9)
        n = np.array([-d[1], d[0]]) * ARROW_HALF_WIDTH_M
        out.append(np.array([back + n, tip, back - n]))
    return out


class BevRenderer:
    """Renders ``RenderScene``s of one lanelet network; the map geometry is prepared once here.

    ``scenario_dt``: the time step of the source scenario, used only to evaluate traffic-light
    cycles (which count scenario steps) at a scene's 0.1 s grid step.
    """

    def __init__(
        self,
        lanelet_network: LaneletNetwork,
        size: int = BEV_SIZE,
        radius_m: float = BEV_RADIUS_M,
        scenario_dt: float = STEP_DT,
    ) -> None:
        self.network = lanelet_network
        self.size = int(size)
        self.radius_m = float(radius_m)
        self.scale = self.size / (2.0 * self.radius_m)
        self.scenario_dt = float(scenario_dt)
        # the view square rotated arbitrarily stays inside this axis-aligned half extent
        self._half = self.radius_m * math.sqrt(2.0) + 1.0
        self._background = np.empty((self.size, self.size, 3), dtype=np.uint8)
        self._background[:] = BACKGROUND_COLOR
        self._goal_cache: tuple[object, list[np.ndarray], np.ndarray] | None = None
        self._obstacle_cache: tuple[ObstacleTable, list[RGB], list[int]] | None = None
        self._build(lanelet_network)

    def _px(self, metres: float) -> int:
        """A line width in whole pixels (at least one)."""
        return max(1, round(metres * self.scale))

    # -- map preparation ------------------------------------------------------------------------
    def _build(self, net: LaneletNetwork) -> None:
        junction = junction_lanelets(net)
        road, arrows = [], []
        light_bars: list[tuple[int, np.ndarray]] = []
        for lan in net.lanelets:
            left = simplify_polyline(np.asarray(lan.left_vertices, dtype=float)[:, :2])
            right = simplify_polyline(np.asarray(lan.right_vertices, dtype=float)[:, :2])
            road.append(np.vstack([left, right[::-1]]))
            if lan.lanelet_id not in junction:  # junction lanelets overlap: chevrons would clutter
                arrows += _chevrons(np.asarray(lan.center_vertices, dtype=float)[:, :2])
            for tl_id in lan.traffic_lights or ():
                light_bars.append((int(tl_id), stop_line(lan)))
        # the marking strokes this renderer paints (``render.markings``, shared with the FPV)
        self.strokes = map_strokes(net)
        strokes: list[np.ndarray] = []
        stops: list[np.ndarray] = []
        for stroke in self.strokes:
            if stroke.kind == STOP:  # drawn with OpenCV's thickness: a short straight segment
                stops.append(stroke.line)
            else:
                strokes += self._hairlines([stroke.line], STROKE_WIDTH_M[stroke.kind])
        self._road = _Batch.of(road)
        self._arrows = _Batch.of(arrows)
        self._stops = _Batch.of(stops)
        self._strokes = _Batch.of(strokes)
        self._lights = {int(tl.traffic_light_id): tl for tl in net.traffic_lights}
        self._light_bar_ids = [i for i, _ in light_bars]
        self._light_bars = _Batch.of([b for _, b in light_bars])
        pos = [
            (int(tl.traffic_light_id), np.asarray(tl.position, dtype=float)[:2])
            for tl in net.traffic_lights
            if tl.position is not None and np.size(tl.position) >= 2
        ]
        self._light_pos_ids = [i for i, _ in pos]
        self._light_pos = np.array([p for _, p in pos]).reshape(-1, 2)

    def _hairlines(self, pieces: list[np.ndarray], width_m: float) -> list[np.ndarray]:
        """A ``width_m`` wide stroke as parallel 1-px lines, one pixel apart.

        OpenCV's anti-aliased lines wider than one pixel are drawn far slower (round caps and
        joins per segment) than thin ones; n thin lines side by side look the same.
        """
        n = max(1, round(width_m * self.scale))
        if n == 1:
            return list(pieces)
        offsets = (np.arange(n) - 0.5 * (n - 1)) / self.scale
        return [offset_polyline(p, d) for p in pieces for d in offsets]

    # -- per frame --------------------------------------------------------------------------------
    def affine(self, scene: RenderScene) -> np.ndarray:
        """World → pixel matrix of ``scene`` (see ``world_to_pixel``)."""
        return _affine((scene.ego.x, scene.ego.y), scene.ego.heading, self.size, self.radius_m)

    def render(self, scene: RenderScene) -> np.ndarray:
        """(size, size, 3) uint8 RGB BEV of ``scene``; deterministic for equal scenes."""
        img = self._background.copy()
        a = self.affine(scene)
        ex, ey = scene.ego.x, scene.ego.y
        h = self._half
        view = np.array([ex - h, ey - h, ex + h, ey + h])
        self._draw_map(img, a, view)
        self._draw_goal(img, a, scene, view)
        self._draw_trail(img, a, scene)
        self._draw_obstacles(img, a, scene, view)
        self._draw_lights(img, a, scene, view)
        self._draw_ego(img, a, scene)
        return img

    def _draw_map(self, img: np.ndarray, a: np.ndarray, view: np.ndarray) -> None:
        # one call per lanelet: fillPoly with several contours is even-odd and lanelets overlap
        # in junctions (grouping non-overlapping ones into one call measured no faster: the fill
        # is area-bound); no anti-aliasing, so touching lanelets leave no seam between them
        for p in self._road.pixels(a, self._road.select(view)):
            cv2.fillPoly(img, [p], ROAD_COLOR, cv2.LINE_8, _SHIFT)
        arrows = self._arrows.pixels(a, self._arrows.select(view))
        if arrows:
            cv2.polylines(img, arrows, False, ARROW_COLOR, self._px(0.2), cv2.LINE_AA, _SHIFT)
        lines = self._strokes.pixels(a, self._strokes.select(view))
        if lines:
            cv2.polylines(img, lines, False, MARKING_COLOR, 1, cv2.LINE_AA, _SHIFT)
        stops = self._stops.pixels(a, self._stops.select(view)) if len(self._stops) else []
        if stops:
            cv2.polylines(
                img, stops, False, MARKING_COLOR, self._px(STOP_LINE_WIDTH_M), cv2.LINE_AA, _SHIFT
            )

    def _goal_rings(self, region: shapely.Geometry) -> tuple[list[np.ndarray], np.ndarray]:
        """World rings (exteriors and holes) and bounds of a goal region, cached per region."""
        if self._goal_cache is not None and self._goal_cache[0] is region:
            return self._goal_cache[1], self._goal_cache[2]
        rings = []
        polys = shapely.get_parts(region)
        for poly in polys:
            if isinstance(poly, shapely.Polygon) and not poly.is_empty:
                rings.append(np.asarray(poly.exterior.coords, dtype=float)[:, :2])
                rings += [np.asarray(r.coords, dtype=float)[:, :2] for r in poly.interiors]
        bounds = np.asarray(region.bounds, dtype=float) if not region.is_empty else np.zeros(4)
        self._goal_cache = (region, rings, bounds)
        return rings, bounds

    def _draw_goal(
        self, img: np.ndarray, a: np.ndarray, scene: RenderScene, view: np.ndarray
    ) -> None:
        region = scene.goal.region if scene.goal is not None else None
        if region is None or region.is_empty:
            return
        rings, b = self._goal_rings(region)
        if not rings or b[0] > view[2] or b[2] < view[0] or b[1] > view[3] or b[3] < view[1]:
            return
        pix = [(r @ a[:, :2].T + a[:, 2]) for r in rings]
        allp = np.vstack(pix)
        c0, r0 = np.floor(allp.min(axis=0)).astype(int)
        c1, r1 = np.ceil(allp.max(axis=0)).astype(int) + 1
        c0, r0 = max(c0, 0), max(r0, 0)
        c1, r1 = min(c1, self.size), min(r1, self.size)
        if c0 >= c1 or r0 >= r1:
            return
        roi = img[r0:r1, c0:c1]
        overlay = roi.copy()
        shifted = [np.rint((p - (c0, r0)) * _ONE).astype(np.int32) for p in pix]
        cv2.fillPoly(overlay, shifted, GOAL_COLOR, cv2.LINE_AA, _SHIFT)  # even-odd: holes stay
        cv2.addWeighted(overlay, GOAL_ALPHA, roi, 1.0 - GOAL_ALPHA, 0.0, dst=roi)

    def _draw_trail(self, img: np.ndarray, a: np.ndarray, scene: RenderScene) -> None:
        past = np.asarray(scene.ego_past, dtype=float).reshape(-1, 2)
        past = past[np.isfinite(past).all(axis=1)]
        if len(past) == 0:
            return
        p = np.rint((past @ a[:, :2].T + a[:, 2]) * _ONE).astype(np.int32)
        if len(p) >= 2:
            cv2.polylines(img, [p], False, TRAIL_COLOR, self._px(0.3), cv2.LINE_AA, _SHIFT)
        r = round(0.35 * self.scale * _ONE)
        for q in p:
            cv2.circle(img, (int(q[0]), int(q[1])), r, TRAIL_COLOR, -1, cv2.LINE_AA, _SHIFT)

    def _draw_obstacles(
        self, img: np.ndarray, a: np.ndarray, scene: RenderScene, view: np.ndarray
    ) -> None:
        tab, t = scene.obstacles, scene.time_step
        idx = tab.present(t)
        if len(idx) == 0:
            return
        x, y = tab.x[idx, t], tab.y[idx, t]
        reach = 0.5 * np.hypot(tab.length[idx], tab.width[idx])
        near = (x + reach >= view[0]) & (x - reach <= view[2]) & (y + reach >= view[1])
        near &= y - reach <= view[3]
        idx = idx[near]
        if len(idx) == 0:
            return
        # static first, so moving road users are drawn on top of parked ones
        idx = idx[np.argsort(~tab.static[idx], kind="stable")]
        x, y, th = tab.x[idx, t], tab.y[idx, t], tab.heading[idx, t]
        hl, hw = 0.5 * tab.length[idx], 0.5 * tab.width[idx]
        c, s = np.cos(th), np.sin(th)
        corners = np.array([(1, 1), (-1, 1), (-1, -1), (1, -1)], dtype=float)
        lx = corners[None, :, 0] * hl[:, None]
        ly = corners[None, :, 1] * hw[:, None]
        wx = x[:, None] + c[:, None] * lx - s[:, None] * ly
        wy = y[:, None] + s[:, None] * lx + c[:, None] * ly
        world = np.stack([wx, wy], axis=-1)  # (K, 4, 2)
        boxes = np.rint((world @ a[:, :2].T + a[:, 2]) * _ONE).astype(np.int32)
        colors, kinds = self._obstacle_style(tab)
        # two calls per obstacle, in order, so overlapping ones stack correctly (batching the
        # fills per colour when no boxes overlap measured slower: the overlap test costs more)
        for j, k in enumerate(idx.tolist()):
            color, kind = colors[k], kinds[k]
            if kind == _PEDESTRIAN:
                r = max(MIN_PEDESTRIAN_RADIUS_M, float(max(hl[j], hw[j])))
                cen = np.rint((a[:, :2] @ (x[j], y[j]) + a[:, 2]) * _ONE).astype(int)
                ctr = (int(cen[0]), int(cen[1]))
                rr = round(r * self.scale * _ONE)
                cv2.circle(img, ctr, rr, color, -1, cv2.LINE_AA, _SHIFT)
                cv2.circle(img, ctr, rr, OUTLINE_COLOR, 1, cv2.LINE_AA, _SHIFT)
                continue
            if kind == _POLYGON:
                poly = np.asarray(tab.polygons[int(tab.ids[k])], dtype=float)[:, :2]
                p = np.rint((poly @ a[:, :2].T + a[:, 2]) * _ONE).astype(np.int32)
            else:
                p = boxes[j]
            cv2.fillPoly(img, [p], color, cv2.LINE_AA, _SHIFT)
            cv2.polylines(img, [p], True, OUTLINE_COLOR, 1, cv2.LINE_AA, _SHIFT)

    def _obstacle_style(self, tab: ObstacleTable) -> tuple[list[RGB], list[int]]:
        """Colour and drawing kind of every obstacle row, cached per obstacle table."""
        if self._obstacle_cache is not None and self._obstacle_cache[0] is tab:
            return self._obstacle_cache[1], self._obstacle_cache[2]
        colors, kinds = [], []
        for k, otype in enumerate(tab.types):
            cls = obstacle_class(otype, bool(tab.static[k]))
            colors.append(CLASS_COLORS[cls])
            if int(tab.ids[k]) in tab.polygons:
                kinds.append(_POLYGON)
            else:
                kinds.append(_PEDESTRIAN if cls == "pedestrian" else _BOX)
        self._obstacle_cache = (tab, colors, kinds)
        return colors, kinds

    def _light_state(self, tl_id: int, scene: RenderScene) -> str | None:
        """State value of traffic light ``tl_id`` at the scene's time, None if not drawn."""
        tl = self._lights.get(tl_id)
        if tl is None or tl.active is False:
            return None
        step = round(scene.time_step * STEP_DT / self.scenario_dt)
        try:
            state = tl.get_state_at_time_step(step)
        except Exception:  # no cycle: fall back to the light's listed colours
            colors = getattr(tl, "color", None) or []
            state = colors[0] if colors else None
        if state is None:
            return None
        return getattr(state, "value", str(state))

    def _draw_lights(
        self, img: np.ndarray, a: np.ndarray, scene: RenderScene, view: np.ndarray
    ) -> None:
        if len(self._light_bars):
            sel = self._light_bars.select(view)
            for k, p in zip(sel, self._light_bars.pixels(a, sel), strict=True):
                state = self._light_state(self._light_bar_ids[k], scene)
                if state in TRAFFIC_LIGHT_COLORS:
                    cv2.polylines(
                        img,
                        [p],
                        False,
                        TRAFFIC_LIGHT_COLORS[state],
                        self._px(STOP_LINE_WIDTH_M),
                        cv2.LINE_AA,
                        _SHIFT,
                    )
        if len(self._light_pos):
            p = np.rint((self._light_pos @ a[:, :2].T + a[:, 2]) * _ONE).astype(np.int32)
            rr = round(0.8 * self.scale * _ONE)
            lim = self.size * _ONE
            for tl_id, q in zip(self._light_pos_ids, p, strict=True):
                if not (-rr <= q[0] <= lim + rr and -rr <= q[1] <= lim + rr):
                    continue
                state = self._light_state(tl_id, scene)
                if state in TRAFFIC_LIGHT_COLORS:
                    ctr = (int(q[0]), int(q[1]))
                    color = TRAFFIC_LIGHT_COLORS[state]
                    cv2.circle(img, ctr, rr, color, -1, cv2.LINE_AA, _SHIFT)
                    cv2.circle(img, ctr, rr, OUTLINE_COLOR, 1, cv2.LINE_AA, _SHIFT)

    def _draw_ego(self, img: np.ndarray, a: np.ndarray, scene: RenderScene) -> None:
        hl, hw = 0.5 * scene.ego_length, 0.5 * scene.ego_width
        c, s = math.cos(scene.ego.heading), math.sin(scene.ego.heading)
        local = np.array([(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)])
        world = local @ np.array([[c, s], [-s, c]]) + (scene.ego.x, scene.ego.y)
        p = np.rint((world @ a[:, :2].T + a[:, 2]) * _ONE).astype(np.int32)
        cv2.fillPoly(img, [p], EGO_COLOR, cv2.LINE_AA, _SHIFT)
        cv2.polylines(img, [p], True, OUTLINE_COLOR, 1, cv2.LINE_AA, _SHIFT)


_CACHE: OrderedDict[tuple[int, int, float], tuple[LaneletNetwork, BevRenderer]] = OrderedDict()
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 8


def _renderer_for(network: LaneletNetwork, size: int, radius_m: float) -> BevRenderer:
    """A cached ``BevRenderer`` per (network object, size, radius): the map is prepared once."""
    key = (id(network), int(size), float(radius_m))
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None and hit[0] is network:
            _CACHE.move_to_end(key)
            return hit[1]
    renderer = BevRenderer(network, size, radius_m)
    with _CACHE_LOCK:
        _CACHE[key] = (network, renderer)
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return renderer


def render_bev(
    scene: RenderScene,
    size: int = BEV_SIZE,
    radius_m: float = BEV_RADIUS_M,
    backend: str = "native",
) -> np.ndarray:
    """BEV of ``scene``: ``native`` (cached OpenCV rasterizer) or ``mprenderer`` (the reference)."""
    if backend == "native":
        return _renderer_for(scene.lanelet_network, size, radius_m).render(scene)
    if backend == "mprenderer":
        return render_bev_mprenderer(scene, size, radius_m)
    raise ValueError(f"unknown BEV backend {backend!r} (native, mprenderer)")


def _hex(rgb: RGB) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def _cr_obstacles(scene: RenderScene) -> list[tuple[object, str]]:
    """Lightweight CommonRoad obstacles of the scene at its time step, with their class."""
    from commonroad.geometry.shape import Circle, Polygon, Rectangle
    from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType, StaticObstacle
    from commonroad.scenario.state import InitialState

    out = []
    for ob in scene.obstacles_now():
        try:
            otype = ObstacleType(ob["type"])
        except ValueError:
            otype = ObstacleType.UNKNOWN
        cls = obstacle_class(ob["type"], ob["static"])
        state = InitialState(
            time_step=scene.time_step,
            position=np.array([ob["x"], ob["y"]]),
            orientation=ob["heading"],
            velocity=ob["v"],
        )
        if ob["polygon"] is not None:
            # polygon vertices are in world coordinates: an identity state keeps them there
            shape = Polygon(np.asarray(ob["polygon"], dtype=float)[:, :2])
            state = InitialState(time_step=scene.time_step, position=np.zeros(2), orientation=0.0)
        elif cls == "pedestrian":
            shape = Circle(max(MIN_PEDESTRIAN_RADIUS_M, 0.5 * max(ob["length"], ob["width"])))
        else:
            shape = Rectangle(max(ob["length"], 0.1), max(ob["width"], 0.1))
        if ob["static"]:
            obj = StaticObstacle(ob["id"], otype, shape, state)
        else:
            obj = DynamicObstacle(ob["id"], otype, shape, state)
        out.append((obj, cls))
    return out


def render_bev_mprenderer(
    scene: RenderScene, size: int = BEV_SIZE, radius_m: float = BEV_RADIUS_M
) -> np.ndarray:
    """Reference BEV with commonroad-io's ``MPRenderer`` (matplotlib Agg), heading-up.

    The lanelet network, the obstacles at ``scene.time_step`` (rebuilt as CommonRoad obstacles
    from the obstacle table), the goal region and the ego are drawn axis-aligned on a canvas
    √2 larger than the view, which ``cv2.warpAffine`` then rotates heading-up and crops to
    ``size`` × ``size``; the past trail is plotted on the same axes.
    """
    from commonroad.geometry.shape import Polygon, Rectangle
    from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType
    from commonroad.scenario.state import InitialState
    from commonroad.visualization.draw_params import (
        DynamicObstacleParams,
        MPDrawParams,
        ShapeParams,
        StaticObstacleParams,
    )
    from commonroad.visualization.mp_renderer import MPRenderer
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    big = math.ceil(size * math.sqrt(2.0)) + 2
    big += (big - size) % 2  # same parity: the crop stays centred on whole pixels
    half = radius_m * big / size
    ex, ey, t = scene.ego.x, scene.ego.y, scene.time_step
    fig = Figure(figsize=(big / 100.0, big / 100.0), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    params = MPDrawParams()
    params.time_begin = t
    params.axis_visible = False
    rnd = MPRenderer(
        draw_params=params, plot_limits=[ex - half, ex + half, ey - half, ey + half], ax=ax
    )
    scene.lanelet_network.draw(rnd)
    for obj, cls in _cr_obstacles(scene):
        color = _hex(CLASS_COLORS[cls])
        if isinstance(obj, DynamicObstacle):
            dp = DynamicObstacleParams()
            dp.time_begin = t
            dp.vehicle_shape.occupancy.shape.facecolor = color
            obj.draw(rnd, dp)
        else:
            sp = StaticObstacleParams()
            sp.time_begin = t
            sp.occupancy.shape.facecolor = color
            obj.draw(rnd, sp)
    region = scene.goal.region if scene.goal is not None else None
    if region is not None and not region.is_empty:
        gp = ShapeParams()
        gp.facecolor = _hex(GOAL_COLOR)
        gp.opacity = GOAL_ALPHA
        gp.zorder = 15
        for part in shapely.get_parts(region):
            if isinstance(part, shapely.Polygon) and not part.is_empty:
                Polygon(np.asarray(part.exterior.coords, dtype=float)[:-1, :2]).draw(rnd, gp)
    ego = DynamicObstacle(
        -1,
        ObstacleType.CAR,
        Rectangle(scene.ego_length, scene.ego_width),
        InitialState(
            time_step=t,
            position=np.array([ex, ey]),
            orientation=scene.ego.heading,
            velocity=scene.ego.v,
        ),
    )
    ep = DynamicObstacleParams()
    ep.time_begin = t
    ep.vehicle_shape.occupancy.shape.facecolor = _hex(EGO_COLOR)
    ego.draw(rnd, ep)
    rnd.render()
    past = np.asarray(scene.ego_past, dtype=float).reshape(-1, 2)
    if len(past):
        # obstacles (ego included) are one collection at zorder 20: the trail goes below it
        ax.plot(past[:, 0], past[:, 1], "o-", color=_hex(TRAIL_COLOR), ms=3, lw=2, zorder=19)
    ax.set_xlim(ex - half, ex + half)
    ax.set_ylim(ey - half, ey + half)
    ax.set_axis_off()
    canvas.draw()
    rgb = np.asarray(canvas.buffer_rgba())[:, :, :3]
    # heading θ points at θ counter-clockwise from +x (right); rotate it to up
    m = cv2.getRotationMatrix2D(
        ((big - 1) / 2.0, (big - 1) / 2.0), 90.0 - math.degrees(scene.ego.heading), 1.0
    )
    m[:, 2] -= (big - size) / 2.0
    return cv2.warpAffine(
        np.ascontiguousarray(rgb),
        m,
        (size, size),
        flags=cv2.INTER_LINEAR,
        borderValue=(255, 255, 255),
    )
