"""CommonRoad file -> ego episodes on the planner's 0.1 s grid.

Design: every usable planning problem of a file becomes one ``Episode`` holding plain arrays the
planner reads per step (obstacle states on a 0.1 s grid, the goal, an extended reference path).
Files of any CommonRoad version commonroad-io reads (2018b, 2020a) and any time step are
normalised here once: uncertain states (a shape as position, an interval as orientation or
velocity) become their centres, and trajectories are resampled to 0.1 s by interpolation.
Anything that makes a file or a problem unusable raises ``ScenarioError`` with a one-line reason.
"""

from __future__ import annotations

import hashlib
import logging
import math
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from commonroad.common.util import Interval
from commonroad.geometry.shape import Circle, Polygon, Rectangle, Shape, ShapeGroup
from commonroad.planning.planning_problem import PlanningProblem
from commonroad.scenario.obstacle import DynamicObstacle
from commonroad.scenario.scenario import Scenario

from stylevla.constants import STEP_DT  # the 0.1 s grid every episode is resampled to

#: Speed assumed when nothing in the file says how fast to drive (50 km/h).
DEFAULT_DESIRED_SPEED = 13.89
#: Episode length used when neither obstacles nor the goal bound it.
DEFAULT_DURATION_S = 20.0
#: Spacing of reference-path points: frenetix's cost grows with the points of its frame, and 1 m
#: keeps curvature of roundabout-sized curves accurate (0.5 m doubled the planning time).
REF_SPACING = 1.0
#: Largest heading change between consecutive 1 m segments of the reference path [rad]: a turn
#: radius of about 2 m, tighter than any lane. commonroad-route-planner can put a lane change at the
#: initial position into well under a metre (USA_US101-7_2_T-1), a kink whose curvilinear frame
#: does not reach the ego 1 m beside it; such kinks are smoothed out.
REF_MAX_TURN = 0.5
#: Path length on either side of such a kink that is replaced by a smooth curve [m].
REF_KINK_WINDOW_M = 15.0
#: Largest distance between the route (extended past its end) and the goal region [m]: the route
#: planner returns a "survival" route when it cannot reach the goal, which must not count.
GOAL_ROUTE_TOL_M = 2.0


#: Largest negative initial speed read as a standing vehicle [m/s]: recorded data sets give
#: standing vehicles small negative speeds (SinD: -0.05 m/s), which frenetix refuses ("curvilinear
#: velocity is negative"); below it the ego reverses, which the planner cannot do.
MAX_REVERSE_NOISE = 0.5
#: The ego's own recording among the obstacles (``ego_records``): an obstacle overlapping the
#: ego's initial box when it first appears within this many 0.1 s steps of the start ...
EGO_RECORD_STEPS = 10
#: ... heading the same way within this angle [rad].
EGO_RECORD_HEADING = 0.5
#: Obstacle speeds from positions may differ from the recorded ones by this share before the
#: time step is questioned (``check_time_step``) ...
TIME_SCALE_TOLERANCE = 0.05
#: ... compared where the recorded speed exceeds this [m/s].
TIME_SCALE_MIN_SPEED = 1.0
#: Largest absolute coordinate accepted [m]: UTM northings stay below 1e7 m.
MAX_COORDINATE_M = 1e7
#: Largest extent (bounding-box diagonal) of a lanelet network accepted [m]. The largest map of
#: the real corpus spans 6.5 km; one misplaced point (x = 1e6) makes the route planner resample a
#: thousand-kilometre polyline at 1 m for minutes with gigabytes of memory.
MAX_MAP_EXTENT_M = 50_000.0


class ScenarioError(Exception):
    """A file or planning problem that cannot be used; the message is the one-line reason."""


@dataclass(frozen=True)
class EgoState:
    """Ego vehicle state at the vehicle centre (CommonRoad convention), on the 0.1 s grid."""

    time_step: int
    x: float
    y: float
    heading: float
    v: float
    a: float = 0.0
    steering: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass
class ObstacleTable:
    """All obstacles of a scenario as arrays over the 0.1 s grid (NaN where an obstacle is absent).

    ``x, y, heading, v``: (K, S) for K obstacles and time steps 0..S-1; static obstacles repeat
    their state at every step. ``polygons`` keeps the exact outline of static polygon obstacles.
    """

    ids: np.ndarray
    types: list[str]
    length: np.ndarray
    width: np.ndarray
    static: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    v: np.ndarray
    polygons: dict[int, np.ndarray] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return self.x.shape[1] if self.x.ndim == 2 else 0

    def without(self, rows: np.ndarray) -> ObstacleTable:
        """The table without the obstacles in ``rows``."""
        keep = np.setdiff1d(np.arange(len(self.ids)), rows)
        dropped = {int(self.ids[k]) for k in rows}
        return ObstacleTable(
            ids=self.ids[keep],
            types=[self.types[k] for k in keep],
            length=self.length[keep],
            width=self.width[keep],
            static=self.static[keep],
            x=self.x[keep],
            y=self.y[keep],
            heading=self.heading[keep],
            v=self.v[keep],
            polygons={k: v for k, v in self.polygons.items() if k not in dropped},
        )

    def present(self, step: int) -> np.ndarray:
        """Indices of obstacles that exist at ``step``."""
        if len(self.ids) == 0 or step >= self.n_steps or step < 0:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(np.isfinite(self.x[:, step]))

    def outline(self, k: int, step: int) -> shapely.Polygon:
        """Row ``k``'s outline at ``step``: its static polygon exactly, else its rectangle."""
        oid = int(self.ids[k])
        if oid in self.polygons:
            return shapely.Polygon(self.polygons[oid])
        return box_polygon(
            self.x[k, step], self.y[k, step], self.heading[k, step], self.length[k], self.width[k]
        )

    def footprints(
        self, step: int, near: tuple[float, float, float] | None = None
    ) -> tuple[np.ndarray, list[shapely.Polygon]]:
        """Rows and outlines of the obstacles present at ``step`` (rectangles; exact for static
        polygons), in row order. With ``near = (x, y, r)`` only those whose outline is closer
        than ``r`` to (x, y); a rectangle whose centre is farther than ``r`` plus its half
        diagonal is skipped before its outline is built (real files hold hundreds)."""
        rows = self.present(step)
        if near is not None and len(rows):
            x, y, r = near
            reach = r + 0.5 * np.hypot(self.length[rows], self.width[rows])
            centre = np.hypot(self.x[rows, step] - x, self.y[rows, step] - y)
            keep = centre < reach
            if self.polygons:  # static polygons are not centred on their position: keep them
                keep |= np.array([int(self.ids[k]) in self.polygons for k in rows], dtype=bool)
            rows = rows[keep]
        out = [self.outline(int(k), step) for k in rows]
        if near is not None:
            ego = shapely.Point(near[0], near[1])
            keep = [i for i, poly in enumerate(out) if poly.distance(ego) < near[2]]
            return rows[keep], [out[i] for i in keep]
        return rows, out


@dataclass
class GoalSpec:
    """The goal of a planning problem in scenario coordinates.

    ``kind``: "shape" (a goal region), "lanelet" (goal lanelets only) or "route_end" (only time or
    velocity intervals are given; the centre is then a point far along the route).
    ``time_steps`` is on the 0.1 s grid.
    """

    kind: str
    center: np.ndarray
    region: shapely.Geometry | None
    time_steps: tuple[int, int] | None
    velocity: tuple[float, float] | None
    lanelet_ids: tuple[int, ...] = ()

    def reached(self, state: EgoState) -> bool:
        """Whether ``state`` satisfies the goal as CommonRoad defines it: every given attribute holds."""
        if self.region is None:
            return False
        if self.time_steps is not None and not (
            self.time_steps[0] <= state.time_step <= self.time_steps[1]
        ):
            return False
        if not self.region.contains(shapely.Point(state.x, state.y)):
            return False
        return self.velocity is None or (
            self.velocity[0] - 1e-6 <= state.v <= self.velocity[1] + 1e-6
        )


@dataclass
class Episode:
    """One planning problem of one file, normalised for the planner."""

    scenario_id: str
    planning_problem_id: int
    source: str
    source_file: str
    source_sha256: str
    scenario: Scenario
    initial: EgoState
    goal: GoalSpec
    reference_path: np.ndarray
    obstacles: ObstacleTable
    last_step: int
    desired_speed: float
    #: Obstacles removed as the ego's own recording (``ego_records``).
    ego_record_ids: tuple[int, ...] = ()
    #: What the loader corrected in the file (``check_time_step``), one line each.
    notes: tuple[str, ...] = ()


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def box_polygon(x: float, y: float, heading: float, length: float, width: float) -> shapely.Polygon:
    """Oriented rectangle centred at (x, y)."""
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = length / 2.0, width / 2.0
    pts = [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
    return shapely.Polygon([(x + c * px - s * py, y + s * px + c * py) for px, py in pts])


def _centre(value) -> float | np.ndarray | None:
    """Exact value, or the centre of an uncertain one (an ``Interval`` or a ``Shape``)."""
    if value is None:
        return None
    if isinstance(value, Interval):
        return 0.5 * (float(value.start) + float(value.end))
    if isinstance(value, ShapeGroup):
        return np.mean([np.asarray(s.center, dtype=float) for s in value.shapes], axis=0)
    if isinstance(value, Shape):
        return np.asarray(value.center, dtype=float)
    if isinstance(value, np.ndarray):
        return value.astype(float)
    return float(value)


def _shape_dims(shape: Shape) -> tuple[float, float]:
    if isinstance(shape, Rectangle):
        return float(shape.length), float(shape.width)
    if isinstance(shape, Circle):
        return 2.0 * float(shape.radius), 2.0 * float(shape.radius)
    if isinstance(shape, Polygon):
        v = np.asarray(shape.vertices)
        ext = v.max(axis=0) - v.min(axis=0)
        return float(max(ext)), float(min(ext))
    if isinstance(shape, ShapeGroup):
        return _shape_dims(shape.shapes[0])
    return 4.5, 2.0


def _state_samples(obstacle: DynamicObstacle, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and rows [x, y, heading, v] of an obstacle's known states (centres if uncertain)."""
    states = [obstacle.initial_state]
    if obstacle.prediction is not None and hasattr(obstacle.prediction, "trajectory"):
        states += list(obstacle.prediction.trajectory.state_list)
    times, rows = [], []
    for s in states:
        pos = _centre(getattr(s, "position", None))
        if pos is None:
            continue
        heading = _centre(getattr(s, "orientation", None))
        v = _centre(getattr(s, "velocity", None))
        ts = _centre(s.time_step)
        times.append(float(ts) * dt)
        rows.append(
            [pos[0], pos[1], np.nan if heading is None else heading, np.nan if v is None else v]
        )
    t = np.asarray(times)
    r = np.asarray(rows, dtype=float).reshape(-1, 4)
    order = np.argsort(t, kind="stable")
    t, r = t[order], r[order]
    _fill_heading_and_speed(t, r)
    return t, r


def _fill_heading_and_speed(t: np.ndarray, r: np.ndarray) -> None:
    """Derive missing headings/speeds from positions (some files give positions only)."""
    if len(t) < 2:
        r[np.isnan(r[:, 2]), 2] = 0.0
        r[np.isnan(r[:, 3]), 3] = 0.0
        return
    d = np.gradient(r[:, :2], t, axis=0)
    miss_h = np.isnan(r[:, 2])
    r[miss_h, 2] = np.arctan2(d[miss_h, 1], d[miss_h, 0])
    miss_v = np.isnan(r[:, 3])
    r[miss_v, 3] = np.hypot(d[miss_v, 0], d[miss_v, 1])


def _resample(t: np.ndarray, r: np.ndarray, n_steps: int) -> np.ndarray:
    """Rows [x, y, heading, v] on the 0.1 s grid (NaN outside the known time span)."""
    out = np.full((n_steps, 4), np.nan)
    if len(t) == 0:
        return out
    grid = np.arange(n_steps) * STEP_DT
    inside = (grid >= t[0] - 1e-9) & (grid <= t[-1] + 1e-9)
    if len(t) == 1:
        out[inside] = r[0]
        return out
    g = grid[inside]
    for col in (0, 1, 3):
        out[inside, col] = np.interp(g, t, r[:, col])
    out[inside, 2] = np.interp(g, t, np.unwrap(r[:, 2]))
    out[:, 2] = (out[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return out


def obstacle_table(scenario: Scenario, n_steps: int) -> ObstacleTable:
    """Tabulate dynamic and static obstacles of ``scenario`` over ``n_steps`` grid steps."""
    dt = float(scenario.dt)
    ids, types, length, width, static, rows = [], [], [], [], [], []
    polygons: dict[int, np.ndarray] = {}
    for obs in scenario.dynamic_obstacles:
        t, r = _state_samples(obs, dt)
        if len(t) == 0:
            continue
        grid = _resample(t, r, n_steps)
        if not np.isfinite(grid[:, 0]).any():
            # present only between two grid steps (highD at 0.04 s: an obstacle of 0.08 s) or
            # outside the episode: never there for the planner
            continue
        lo, wi = _shape_dims(obs.obstacle_shape)
        ids.append(obs.obstacle_id)
        types.append(obs.obstacle_type.value)
        length.append(lo)
        width.append(wi)
        static.append(False)
        rows.append(grid)
    for obs in scenario.static_obstacles:
        st = obs.initial_state
        pos = _centre(getattr(st, "position", None))
        pos = np.zeros(2) if pos is None else pos
        heading = _centre(getattr(st, "orientation", None)) or 0.0
        shape = obs.obstacle_shape
        lo, wi = _shape_dims(shape)
        if isinstance(shape, Polygon):
            c, s = math.cos(heading), math.sin(heading)
            v = np.asarray(shape.vertices, dtype=float)
            polygons[obs.obstacle_id] = v @ np.array([[c, s], [-s, c]]) + pos
        grid = np.tile([pos[0], pos[1], heading, 0.0], (n_steps, 1))
        ids.append(obs.obstacle_id)
        types.append(obs.obstacle_type.value)
        length.append(lo)
        width.append(wi)
        static.append(True)
        rows.append(grid)
    stack = np.stack(rows) if rows else np.zeros((0, n_steps, 4))
    return ObstacleTable(
        ids=np.asarray(ids, dtype=np.int64),
        types=types,
        length=np.asarray(length, dtype=float),
        width=np.asarray(width, dtype=float),
        static=np.asarray(static, dtype=bool),
        x=stack[:, :, 0],
        y=stack[:, :, 1],
        heading=stack[:, :, 2],
        v=stack[:, :, 3],
        polygons=polygons,
    )


def ego_records(table: ObstacleTable, initial: EgoState) -> np.ndarray:
    """Rows of ``table`` that are the ego's own recording: dynamic obstacles whose box overlaps
    the ego's initial box, heading the same way (within ``EGO_RECORD_HEADING``), when they
    first appear within ``EGO_RECORD_STEPS`` of the start.

    Files made from recorded data or simulations keep the vehicle a planning problem was cut
    from among the obstacles: MONA's and inD's cooperative files at the ego's very position,
    highD's one step late, SUMO's a few tenths of a second ahead. Every candidate then
    "collides" at the first step and the file gave no instance. Two real vehicles cannot
    overlap, so nothing else is removed.
    """
    from stylevla.constants import EGO_LENGTH, EGO_WIDTH

    t0 = initial.time_step
    window = slice(t0, min(t0 + EGO_RECORD_STEPS + 1, table.n_steps))
    ego = box_polygon(initial.x, initial.y, initial.heading, EGO_LENGTH, EGO_WIDTH)
    reach = 0.5 * math.hypot(EGO_LENGTH, EGO_WIDTH)
    rows = []
    for k in np.flatnonzero(~table.static):
        steps = np.flatnonzero(np.isfinite(table.x[k, window]))
        if len(steps) == 0:
            continue
        j = t0 + int(steps[0])
        x, y, h = table.x[k, j], table.y[k, j], table.heading[k, j]
        if math.hypot(x - initial.x, y - initial.y) > reach + 0.5 * math.hypot(
            table.length[k], table.width[k]
        ):
            continue
        turn = abs((h - initial.heading + math.pi) % (2 * math.pi) - math.pi)
        if turn <= EGO_RECORD_HEADING and ego.intersects(
            box_polygon(x, y, h, table.length[k], table.width[k])
        ):
            rows.append(k)
    return np.asarray(rows, dtype=int)


def speed_ratio(scenario: Scenario) -> tuple[float, float] | None:
    """How much faster the dynamic obstacles' positions advance than their recorded speeds say:
    (median ratio over obstacles, share of obstacles within 5 % of it), from exact states at
    recorded speeds above ``TIME_SCALE_MIN_SPEED``; None with fewer than two obstacles to
    compare."""
    dt = float(scenario.dt)
    ratios = []
    for obs in scenario.dynamic_obstacles:
        states = [obs.initial_state]
        if obs.prediction is not None and hasattr(obs.prediction, "trajectory"):
            states += list(obs.prediction.trajectory.state_list)
        rows = [
            (float(st.time_step), *np.asarray(st.position, dtype=float), float(st.velocity))
            for st in states
            if isinstance(getattr(st, "position", None), np.ndarray)
            and isinstance(getattr(st, "velocity", None), (int, float, np.floating))
            and isinstance(st.time_step, (int, np.integer))
        ]
        if len(rows) < 3:
            continue
        a = np.asarray(rows)
        steps = np.diff(a[:, 0])
        v = 0.5 * (np.abs(a[1:, 3]) + np.abs(a[:-1, 3]))
        ok = (steps > 0) & (v > TIME_SCALE_MIN_SPEED)
        if ok.sum() < 2:
            continue
        moved = np.hypot(np.diff(a[:, 1]), np.diff(a[:, 2]))[ok] / (steps[ok] * dt)
        ratios.append(float(np.median(moved / v[ok])))
    if len(ratios) < 2:
        return None
    r = np.asarray(ratios)
    ratio = float(np.median(r))
    return ratio, float(np.mean(np.abs(r - ratio) <= 0.05 * ratio))


def check_time_step(scenario: Scenario) -> str | None:
    """Make the scenario's time step agree with its trajectories; returns a note when it was
    corrected, raises ``ScenarioError`` when they disagree in a way that cannot be read.

    Some published files state a time step their trajectories do not have: the SinD files of
    the corpus say 0.1 s while their positions advance 5.0× faster than their recorded speeds
    (pedestrians would walk at 5 m/s and cars cross the intersection at 130 km/h; at 0.5 s
    they walk at 1.0 m/s), several highD files 2.0× (trucks at 176 km/h), an inD file states
    1/30 s for 25 Hz data (1.20×). When at least three quarters of the obstacles agree on the
    ratio r (within 5 %), the states are r·dt apart and ``scenario.dt`` is set so (snapped to
    a multiple of 0.01 s within 2 %); a ratio within ``TIME_SCALE_TOLERANCE`` of 1 is left
    alone; any other disagreement beyond 25 % rejects the file.
    """
    found = speed_ratio(scenario)
    if found is None:
        return None
    ratio, agree = found
    if abs(ratio - 1.0) <= TIME_SCALE_TOLERANCE:
        return None
    dt = float(scenario.dt)
    if agree >= 0.75:
        true_dt = dt * ratio
        snapped = round(true_dt, 2)
        scenario.dt = snapped if abs(snapped - true_dt) <= 0.02 * true_dt else round(true_dt, 4)
        return (
            f"time step {dt:.4g} s read as {scenario.dt:g} s: the obstacles' positions advance "
            f"{ratio:.2f}x faster than their recorded speeds"
        )
    if abs(ratio - 1.0) <= 0.25:
        return None
    raise ScenarioError(
        f"the obstacles' positions advance {ratio:.2f}x faster than their recorded speeds: the "
        f"file's time step ({dt:.4g} s) does not match its trajectories"
    )


def _last_obstacle_step(scenario: Scenario) -> int | None:
    """Last 0.1 s grid step with recorded dynamic obstacle data (None if there are none)."""
    last = None
    for obs in scenario.dynamic_obstacles:
        final = (
            obs.prediction.final_time_step
            if obs.prediction is not None
            else obs.initial_state.time_step
        )
        final = _centre(final)
        step = round(float(final) * float(scenario.dt) / STEP_DT)
        last = step if last is None else max(last, step)
    return last


def _interval_steps(value, dt: float) -> tuple[int, int] | None:
    if value is None:
        return None
    if isinstance(value, Interval):
        lo, hi = float(value.start), float(value.end)
    else:
        lo = hi = float(value)
    if not math.isfinite(hi):
        hi = 1e6
    return round(lo * dt / STEP_DT), round(hi * dt / STEP_DT)


def _shape_geometry(shape: Shape) -> shapely.Geometry:
    if isinstance(shape, ShapeGroup):
        return shapely.unary_union([_shape_geometry(s) for s in shape.shapes])
    if isinstance(shape, Circle):
        return shapely.Point(*np.asarray(shape.center, dtype=float)).buffer(float(shape.radius))
    return shapely.Polygon(np.asarray(shape.shapely_object.exterior.coords))


def goal_spec(scenario: Scenario, problem: PlanningProblem) -> GoalSpec:
    """Goal of ``problem``: a region when it has a shape or goal lanelets, else ``route_end``
    (its centre, NaN here, is set on the route by the episode)."""
    dt = float(scenario.dt)
    regions, time_steps, velocity, lanelet_ids = [], None, None, []
    lanelets = problem.goal.lanelets_of_goal_position or {}
    for i, st in enumerate(problem.goal.state_list):
        ts = _interval_steps(getattr(st, "time_step", None), dt)
        if ts is not None:
            time_steps = (
                ts if time_steps is None else (min(time_steps[0], ts[0]), max(time_steps[1], ts[1]))
            )
        vel = getattr(st, "velocity", None)
        if isinstance(vel, Interval):
            velocity = (float(vel.start), float(vel.end))
        pos = getattr(st, "position", None)
        if isinstance(pos, Shape):
            regions.append(_shape_geometry(pos))
        for lid in lanelets.get(i, []):
            lanelet_ids.append(int(lid))
    if regions:
        region = shapely.unary_union(regions)
        kind = "shape"
    elif lanelet_ids:
        polys = [
            scenario.lanelet_network.find_lanelet_by_id(i).polygon.shapely_object
            for i in lanelet_ids
        ]
        region = shapely.unary_union(polys)
        kind = "lanelet"
    else:
        region = None
        kind = "route_end"
    if region is not None:
        c = region.centroid
        center = np.array([c.x, c.y])
    else:
        center = np.full(2, np.nan)
    return GoalSpec(kind, center, region, time_steps, velocity, tuple(lanelet_ids))


def resample_polyline(points: np.ndarray, spacing: float) -> np.ndarray:
    """Polyline with (nearly) uniform ``spacing`` between points, duplicates removed."""
    pts = np.asarray(points, dtype=float)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-6])
    pts = pts[keep]
    if len(pts) < 2:
        raise ScenarioError("reference path has fewer than two distinct points")
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    n = max(2, int(math.ceil(s[-1] / spacing)) + 1)
    grid = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(grid, s, pts[:, 0]), np.interp(grid, s, pts[:, 1])])


def remove_kinks(
    points: np.ndarray, max_turn: float = REF_MAX_TURN, window_m: float = REF_KINK_WINDOW_M
) -> np.ndarray:
    """Replace each kink (a vertex turning by more than ``max_turn``) and ``window_m`` of path on
    either side by a cubic Hermite curve between the window's ends, tangent to the path there;
    returns ``points`` itself when nothing turns that much."""
    pts = np.asarray(points, dtype=float)
    for _ in range(len(pts)):
        d = np.diff(pts, axis=0)
        heading = np.arctan2(d[:, 1], d[:, 0])
        turn = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)
        if len(turn) == 0 or turn.max() <= max_turn:
            break
        s = np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])
        k = int(np.argmax(turn)) + 1
        i = max(0, int(np.searchsorted(s, s[k] - window_m)) - 1)
        j = min(len(pts) - 1, int(np.searchsorted(s, s[k] + window_m)))
        p0, p1 = pts[i], pts[j]
        length = float(np.hypot(*(p1 - p0)))
        t0 = pts[min(i + 1, k)] - pts[i] if i > 0 else p1 - p0
        t1 = pts[j] - pts[max(j - 1, k)] if j < len(pts) - 1 else p1 - p0
        t0 = t0 / np.linalg.norm(t0) * length
        t1 = t1 / np.linalg.norm(t1) * length
        u = np.linspace(0.0, 1.0, max(3, int(math.ceil(length)) + 1))[:, None]
        h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
        h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
        curve = h00 * p0 + h10 * t0 + h01 * p1 + h11 * t1
        pts = np.vstack([pts[:i], curve, pts[j + 1 :]])
    return pts


def extend_polyline(
    points: np.ndarray, length: float, spacing: float, behind: float = 0.0
) -> np.ndarray:
    """Straight extensions of a polyline: ``length`` past its end along the final direction and
    ``behind`` before its start against the first direction."""
    d = points[-1] - points[-2]
    d = d / np.linalg.norm(d)
    n = int(math.ceil(length / spacing))
    extra = points[-1] + np.outer(np.arange(1, n + 1) * spacing, d)
    d0 = points[1] - points[0]
    d0 = d0 / np.linalg.norm(d0)
    n0 = int(math.ceil(behind / spacing))
    before = points[0] - np.outer(np.arange(n0, 0, -1) * spacing, d0)
    return np.vstack([before, points, extra])


def _route_candidates(network, problem: PlanningProblem) -> list:
    """Every reference path commonroad-route-planner finds for ``problem`` on ``network``."""
    from commonroad_route_planner.reference_path_planner import ReferencePathPlanner
    from commonroad_route_planner.route_planner import RoutePlanner

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        routes = RoutePlanner(network, problem, logging_level=logging.CRITICAL).plan_routes()
        planner = ReferencePathPlanner(network, problem, routes, logging_level=logging.CRITICAL)
        return list(planner.plan_all_reference_paths()[0])


def _runs_along(path: np.ndarray, xy: np.ndarray, heading: float) -> bool:
    """Whether ``path`` runs in the direction ``heading`` at its point nearest to ``xy``."""
    pts = resample_polyline(path, spacing=REF_SPACING)
    i = int(np.argmin(np.hypot(*(pts - xy).T)))
    a, b = pts[max(i - 1, 0)], pts[min(i + 1, len(pts) - 1)]
    direction = math.atan2(b[1] - a[1], b[0] - a[0])
    return abs((heading - direction + math.pi) % (2 * math.pi) - math.pi) <= 0.5 * math.pi


def _choose_route(
    candidates: list,
    xy: np.ndarray,
    heading: float,
    passes_goal: Callable[[np.ndarray], bool] | None = None,
):
    """The route commonroad-route-planner's ``plan_shortest_reference_path(retrieve_shortest=True,
    consider_least_lance_changes=True)`` picks — fewest lane changes, then the shortest that
    passes within 1 m of the ego, else the shortest — among the candidates that run in the ego's
    direction of travel and pass the goal (``passes_goal`` of the candidate's path). The library
    checks the distance alone: where lanelets of several directions overlap the ego (in an
    intersection) its pick can start backwards, "curvilinear velocity is negative" in frenetix.
    Where the library's pick qualifies it is the pick here too. None when no candidate does."""
    pool = [c for c in candidates if _runs_along(np.asarray(c.reference_path), xy, heading)]
    if passes_goal is not None:
        pool = [c for c in pool if passes_goal(np.asarray(c.reference_path))]
    if len(pool) <= 1:
        return pool[0] if pool else None
    fewest = min(c.num_lane_change_actions for c in pool)
    by_length = sorted(
        (c for c in pool if c.num_lane_change_actions == fewest),
        key=lambda c: c.length_reference_path,
    )
    for c in by_length:
        if float(np.min(np.hypot(*(np.asarray(c.reference_path) - xy).T))) <= 1.0:
            return c
    return by_length[0]


def _goal_lanelet_problem(network, problem: PlanningProblem, goal_region) -> PlanningProblem:
    """``problem`` with every lanelet that overlaps ``goal_region`` as a goal lanelet (the route
    planner takes the lanelet under the region's centre alone)."""
    from commonroad.planning.goal import GoalRegion

    ids = sorted(
        ll.lanelet_id
        for ll in network.lanelets
        if ll.polygon.shapely_object.intersects(goal_region)
    )
    goal = GoalRegion(
        problem.goal.state_list, {i: list(ids) for i in range(len(problem.goal.state_list))}
    )
    return PlanningProblem(problem.planning_problem_id, problem.initial_state, goal)


def with_inferred_adjacency(network, tol_m: float = 0.1):
    """A copy of ``network`` in which lanelets that share a bound but lack the adjacency entry
    get it (same direction: one's left bound is the other's right; opposite: both left bounds,
    one reversed), bounds compared as polylines (Hausdorff distance within ``tol_m``, ends
    matching). Hand-made maps (``DEU_Muc-2_1_T-1``) omit it, and the route planner then finds
    no lane change to a goal on the neighbouring lane."""
    import copy

    from commonroad.scenario.lanelet import LaneletNetwork

    lanelets = [copy.copy(ll) for ll in network.lanelets]

    def same(a: np.ndarray, b: np.ndarray) -> bool:
        if np.hypot(*(a[0] - b[0])) > tol_m or np.hypot(*(a[-1] - b[-1])) > tol_m:
            return False
        return shapely.LineString(a).hausdorff_distance(shapely.LineString(b)) <= tol_m

    for a in lanelets:
        for b in lanelets:
            if a is b:
                continue
            if a.adj_left is None:
                if same(a.left_vertices, b.right_vertices):
                    a.adj_left, a.adj_left_same_direction = b.lanelet_id, True
                elif same(a.left_vertices, b.left_vertices[::-1]):
                    a.adj_left, a.adj_left_same_direction = b.lanelet_id, False
            if a.adj_right is None and same(a.right_vertices, b.left_vertices):
                a.adj_right, a.adj_right_same_direction = b.lanelet_id, True
    return LaneletNetwork.create_from_lanelet_list(lanelets, cleanup_ids=False)


def _no_route_reason(exc: Exception) -> str:
    # without the planner object's address, so that a rerun records the same reason
    msg = re.sub(r" object at 0x[0-9a-fA-F]+", "", str(exc).splitlines()[0] if str(exc) else "")
    return f"no route to the goal ({type(exc).__name__}: {msg})"


def reference_path(
    scenario: Scenario,
    problem: PlanningProblem,
    extension_m: float,
    goal_region: shapely.Geometry | None = None,
) -> np.ndarray:
    """Route to the goal from commonroad-route-planner (``_choose_route``), resampled to 1 m,
    kinks smoothed, extended straight past the goal by ``extension_m`` (the planner extends it
    behind).

    When no candidate runs in the ego's direction and passes ``goal_region``, the search is
    repeated once on the map with adjacency inferred from shared bounds and with every lanelet
    overlapping the goal region as a goal lanelet; files that plan at the first try are
    untouched by it.
    """
    st = problem.initial_state
    xy = np.asarray(_centre(st.position), dtype=float)
    heading = float(_centre(st.orientation))
    network = scenario.lanelet_network
    if not network.find_lanelet_by_position([xy])[0]:
        gap = min(
            (ll.polygon.shapely_object.distance(shapely.Point(*xy)) for ll in network.lanelets),
            default=math.inf,
        )
        raise ScenarioError(
            f"no route to the goal (the initial position lies on no lanelet, {gap:.3g} m from "
            "the nearest)"
        )

    def passes_goal(route: np.ndarray) -> bool:
        # the route planner falls back to a "survival" route when it cannot reach the goal
        path = _planner_path(route, extension_m)
        return shapely.LineString(path).distance(goal_region) <= GOAL_ROUTE_TOL_M

    check = None if goal_region is None else passes_goal
    reason = None
    try:
        chosen = _choose_route(_route_candidates(network, problem), xy, heading, check)
    except Exception as exc:  # the route planner signals "no route" with several exception types
        chosen, reason = None, _no_route_reason(exc)
    if chosen is None:
        try:
            retry = with_inferred_adjacency(network)
            if goal_region is not None:
                problem = _goal_lanelet_problem(retry, problem, goal_region)
            chosen = _choose_route(_route_candidates(retry, problem), xy, heading, check)
        except Exception as exc:
            reason = reason or _no_route_reason(exc)
    if chosen is None:
        raise ScenarioError(
            reason
            or "no route to the goal (no route found runs in the ego's direction of travel"
            + (" and passes the goal region)" if goal_region is not None else ")")
        )
    return _planner_path(np.asarray(chosen.reference_path), extension_m)


def _planner_path(route: np.ndarray, extension_m: float) -> np.ndarray:
    """A route as the planner reads it: resampled to 1 m, kinks smoothed, extended straight past
    its end by ``extension_m``."""
    path = resample_polyline(route, spacing=REF_SPACING)
    unkinked = remove_kinks(path)
    if len(unkinked) < len(path):
        path = resample_polyline(unkinked, spacing=REF_SPACING)
    if len(path) < 4:
        raise ScenarioError("reference path to the goal is shorter than 3 m")
    return extend_polyline(path, extension_m, spacing=REF_SPACING)


def _initial_state(scenario: Scenario, problem: PlanningProblem) -> EgoState:
    """The problem's initial state on the 0.1 s grid; a small negative speed (recorded noise of
    a standing vehicle, e.g. -0.05 m/s in SinD) is 0, a larger one (reversing) is rejected."""
    st = problem.initial_state
    pos = _centre(st.position)
    ts = _centre(st.time_step)
    v = float(_centre(getattr(st, "velocity", 0.0)) or 0.0)
    if v < -MAX_REVERSE_NOISE:
        raise ScenarioError(
            f"initial speed {v:.3g} m/s: the ego reverses, and the planner drives forward only"
        )
    return EgoState(
        time_step=round(float(ts) * float(scenario.dt) / STEP_DT),
        x=float(pos[0]),
        y=float(pos[1]),
        heading=float(_centre(st.orientation)),
        v=0.0 if v < 0.0 else v,
        a=float(_centre(getattr(st, "acceleration", 0.0)) or 0.0),
    )


def _desired_speed(initial: EgoState, goal: GoalSpec) -> float:
    """Speed the velocity-offset cost aims at: the goal's velocity interval, else a road default."""
    if goal.velocity is not None and math.isfinite(goal.velocity[1]):
        return max(0.5 * (goal.velocity[0] + goal.velocity[1]), 1.0)
    return max(initial.v, DEFAULT_DESIRED_SPEED)


def read_file(path: Path) -> tuple[Scenario, object]:
    """Read a CommonRoad XML file (any version commonroad-io supports) or raise ScenarioError."""
    from commonroad.common.file_reader import CommonRoadFileReader

    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"not a file: {path}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return CommonRoadFileReader(str(path)).open()
    except Exception as exc:
        msg = str(exc).splitlines()[0] if str(exc) else ""
        raise ScenarioError(f"cannot read CommonRoad XML ({type(exc).__name__}: {msg})") from exc


def _check_points(what: str, points: np.ndarray) -> None:
    """Raise ``ScenarioError`` for a non-finite or absurdly large coordinate in ``points``."""
    pts = np.asarray(points, dtype=float)
    bad = ~np.isfinite(pts)
    if bad.any():
        raise ScenarioError(f"{what}: coordinate is not finite ({pts[bad][0]})")
    if pts.size and np.abs(pts).max() > MAX_COORDINATE_M:
        raise ScenarioError(
            f"{what}: coordinate {np.abs(pts).max():.3g} m is beyond ±{MAX_COORDINATE_M:.0e} m"
        )


def _shape_points(shape) -> np.ndarray:
    """Points of a position: an exact one, a polygon's vertices, other shapes' centres."""
    if isinstance(shape, np.ndarray):
        return shape.astype(float).reshape(-1, 2)
    if isinstance(shape, ShapeGroup):
        return np.vstack([_shape_points(s) for s in shape.shapes] or [np.zeros((0, 2))])
    if isinstance(shape, Polygon):
        return np.asarray(shape.vertices, dtype=float)
    if isinstance(shape, Shape):
        return np.asarray(shape.center, dtype=float).reshape(1, 2)
    return np.zeros((0, 2))


def check_coordinates(scenario: Scenario, problems) -> None:
    """Reject files with coordinates that are not finite or absurdly large, with a reason.

    Lanelet bounds, obstacle positions and the planning problems' initial states and goal
    shapes are checked, and the lanelet network must span at most ``MAX_MAP_EXTENT_M``.
    """
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for ll in scenario.lanelet_network.lanelets:
        pts = np.vstack([ll.left_vertices, ll.right_vertices, ll.center_vertices])
        _check_points(f"lanelet {ll.lanelet_id}", pts)
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    if np.all(np.isfinite(lo)):
        extent = float(np.hypot(*(hi - lo)))
        if extent > MAX_MAP_EXTENT_M:
            raise ScenarioError(
                f"lanelet network spans {extent / 1000:.3g} km (more than "
                f"{MAX_MAP_EXTENT_M / 1000:g} km): a misplaced point?"
            )
    for obs in [*scenario.dynamic_obstacles, *scenario.static_obstacles]:
        states = [obs.initial_state]
        prediction = getattr(obs, "prediction", None)
        if prediction is not None and hasattr(prediction, "trajectory"):
            states += list(prediction.trajectory.state_list)
        pos = [_centre(getattr(st, "position", None)) for st in states]
        pts = np.array([p for p in pos if p is not None], dtype=float).reshape(-1, 2)
        _check_points(f"obstacle {obs.obstacle_id}", pts)
    pp_dict = getattr(problems, "planning_problem_dict", {}) or {}
    for pp_id, problem in pp_dict.items():
        st = problem.initial_state
        values = [getattr(st, "orientation", 0.0), getattr(st, "velocity", 0.0)]
        _check_points(f"planning problem {pp_id}", _shape_points(st.position))
        for v in values:
            c = _centre(v)
            if c is not None and not np.all(np.isfinite(c)):
                raise ScenarioError(f"planning problem {pp_id}: initial state is not finite")
        for goal_state in problem.goal.state_list:
            _check_points(
                f"planning problem {pp_id} goal",
                _shape_points(getattr(goal_state, "position", None)),
            )


def load_episodes(
    path: Path, source: str = "commonroad", horizon_s: float = 3.0, v_max: float = 40.0
) -> tuple[list[Episode], list[tuple[int, str]]]:
    """All usable ego episodes of a file, and (planning_problem_id, reason) for unusable ones.

    Raises ``ScenarioError`` when the file as a whole cannot be used (unreadable, no planning
    problem, or no problem with a route to its goal).
    """
    path = Path(path)
    scenario, problems = read_file(path)
    check_coordinates(scenario, problems)
    pp_dict = getattr(problems, "planning_problem_dict", {}) or {}
    if not pp_dict:
        raise ScenarioError("file has no planning problem")
    note = check_time_step(scenario)
    sha = file_sha256(path)
    episodes: list[Episode] = []
    failures: list[tuple[int, str]] = []
    last_obs = _last_obstacle_step(scenario)
    for pp_id in sorted(pp_dict):
        problem = pp_dict[pp_id]
        try:
            episodes.append(
                _episode(
                    scenario, problem, int(pp_id), last_obs, path, sha, source, horizon_s, v_max
                )
            )
        except ScenarioError as exc:
            failures.append((int(pp_id), str(exc)))
    if not episodes:
        reasons = "; ".join(f"problem {i}: {r}" for i, r in failures)
        raise ScenarioError(f"no usable planning problem ({reasons})")
    if note:
        for ep in episodes:
            ep.notes = (*ep.notes, note)
    return episodes, failures


def _episode(
    scenario: Scenario,
    problem: PlanningProblem,
    pp_id: int,
    last_obs: int | None,
    path: Path,
    sha: str,
    source: str,
    horizon_s: float,
    v_max: float,
) -> Episode:
    initial = _initial_state(scenario, problem)
    goal = goal_spec(scenario, problem)
    ref = reference_path(scenario, problem, v_max * horizon_s + 10.0, goal.region)
    if last_obs is not None and last_obs > initial.time_step:
        last = last_obs
    elif goal.time_steps is not None and goal.time_steps[1] < 1e5:
        last = max(goal.time_steps[1], initial.time_step + 1)
    else:
        last = initial.time_step + round(DEFAULT_DURATION_S / STEP_DT)
    if goal.kind == "route_end":
        # a point along the route the ego could reach by the end of the episode
        reach = max(initial.v, 1.0) * (last - initial.time_step) * STEP_DT
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ref, axis=0).T))])
        i0 = int(np.argmin(np.hypot(*(ref - initial.xy).T)))
        target = min(s[i0] + reach, s[-1] - v_max * horizon_s - 10.0)
        goal.center = np.array([np.interp(target, s, ref[:, 0]), np.interp(target, s, ref[:, 1])])
    n_steps = max(last, initial.time_step) + round(horizon_s / STEP_DT) + 1
    obstacles = obstacle_table(scenario, n_steps)
    own = ego_records(obstacles, initial)
    own_ids = tuple(int(obstacles.ids[k]) for k in own)
    if len(own):
        obstacles = obstacles.without(own)
    return Episode(
        scenario_id=str(scenario.scenario_id),
        planning_problem_id=pp_id,
        source=source,
        source_file=str(path),
        source_sha256=sha,
        scenario=scenario,
        initial=initial,
        goal=goal,
        reference_path=ref,
        obstacles=obstacles,
        last_step=last,
        desired_speed=_desired_speed(initial, goal),
        ego_record_ids=own_ids,
    )
