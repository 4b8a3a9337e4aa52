"""Procedural CommonRoad scenarios: the embedded default data set for demos and tests.

A scenario is built in four steps from one numpy Generator seeded with ``(seed, index)``:

1. a lanelet network (multi-lane straight or curved road, T-junction, four-way junction,
   roundabout) with shared bounds, adjacency, predecessor/successor links and line markings;
2. traffic simulated on lanelet paths with the Intelligent Driver Model: car following, lane
   changes into free gaps on multi-lane roads, and all-or-nothing claims of the conflict zones of
   a junction (right of way for the main road / the ring), so no two road users ever overlap;
3. parked cars as static obstacles at the kerb, and pedestrians that cross only in gaps of the
   simulated traffic;
4. a planning problem: the ego on a lane with a slower vehicle ahead and a goal 80-200 m down a
   route that commonroad-route-planner finds; the road's speed limit as a MAX_SPEED sign.

Situations in which Table I's styles choose differently are drawn per scenario (``_Situation``,
from its own generator so the map and traffic draws stay as they were): dense traffic (40 % of
scenarios: 18-30 instead of 8-15 vehicles per km of lane), a slow start (45 %: the ego at
1-5 m/s, so the styles reach the limit at their own pace), a braking leader (50 %: the vehicle
ahead in the ego's lane brakes at 1.5-4 m/s² to 0-5 m/s every 6-12 s, stop and go) and, in town,
a second row of parked cars along the ego's route (60 %: occluders for the phantom-risk and
visibility terms) with, in 60 % of those, a pedestrian who steps out from between two of its cars
and crosses when the simulated traffic leaves a gap. Multi-lane roads change their speed limit along the way (60 %: one or two of
four segments), junction arms off the main road are 30 km/h zones (half of them).

The ego is simulated too, as a hidden IDM vehicle, so the traffic around it behaves as it would
around a normally driven ego (nobody cuts into its gap, nobody crosses its path just in front of
it). Scenarios are written with commonroad-io's own ``CommonRoadFileWriter`` (schema-valid
2020a XML: every obstacle exists from t = 0) and go through the same loader as downloaded ones.
Ids read ``ZAM_Synth{Kind}-{seed + 1}_{index + 1}_T-1`` (CommonRoad ids count from 1). The
simulator is hand-written (not SUMO) so that generation takes well under a second, needs no
native simulator, and is byte-for-byte reproducible.
"""

from __future__ import annotations

import heapq
import itertools
import os
import re
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
from commonroad.common.util import Interval
from commonroad.geometry.shape import Polygon, Rectangle, Shape, ShapeGroup
from commonroad.planning.goal import GoalRegion
from commonroad.planning.planning_problem import PlanningProblem, PlanningProblemSet
from commonroad.prediction.prediction import TrajectoryPrediction
from commonroad.scenario.intersection import Intersection, IntersectionIncomingElement
from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LaneletType, LineMarking
from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType, StaticObstacle
from commonroad.scenario.scenario import Location, Scenario, ScenarioID, Tag
from commonroad.scenario.state import CustomState, ExtendedPMState, InitialState
from commonroad.scenario.traffic_sign import TrafficSign, TrafficSignElement, TrafficSignIDZamunda
from commonroad.scenario.trajectory import Trajectory
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from stylevla.constants import EGO_LENGTH, EGO_WIDTH, STEP_DT
from stylevla.kinematics import wrap_angle

__all__ = [
    "EGO_LENGTH",
    "EGO_WIDTH",
    "LANE_WIDTH",
    "SOURCE",
    "STEP_DT",
    "SYNTHETIC_KINDS",
    "synthetic_scenario",
    "write_synthetic",
    "write_synthetic_scenario",
]

SYNTHETIC_KINDS: tuple[str, ...] = (
    "straight",
    "curved",
    "t_intersection",
    "four_way",
    "roundabout",
)

LANE_WIDTH = 3.5  #: [m]
SOURCE = "stylevla synthetic"
AUTHOR = "stylevla.scenarios.synth"
AFFILIATION = "StyleVLA project (procedurally generated)"

_XML_DATE = b"2025-01-01"  # the writer stamps today's date; a fixed one keeps files reproducible
_PATH_DS = 0.5  # sample spacing of the paths the simulator drives on [m]
_JUNCTION_DS = 0.5  # vertex spacing of curved junction lanelets [m]
_A_LAT = 2.0  # comfortable lateral acceleration in curves [m/s^2]
_KIND_NAMES = {
    "straight": "SynthStraight",
    "curved": "SynthCurved",
    "t_intersection": "SynthTIntersection",
    "four_way": "SynthFourWay",
    "roundabout": "SynthRoundabout",
}


# --------------------------------------------------------------------------------------- geometry
def _cumlen(xy: np.ndarray) -> np.ndarray:
    """Cumulative arc length along a polyline."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])


def _unit(angle: float) -> np.ndarray:
    return np.array([np.cos(angle), np.sin(angle)])


def _normals(th: np.ndarray) -> np.ndarray:
    """Left unit normals of headings ``th``."""
    return np.column_stack([-np.sin(th), np.cos(th)])


def _band(ref: np.ndarray, th: np.ndarray, off_left: float, off_right: float) -> tuple:
    """Left bound, centre line and right bound of a lane between two lateral offsets of ``ref``."""
    n = _normals(th)
    left, right = ref + off_left * n, ref + off_right * n
    return left, 0.5 * (left + right), right


def _integrate_curvature(
    knots_s: Sequence[float], knots_k: Sequence[float], spacing: float, heading: float
) -> tuple[np.ndarray, np.ndarray]:
    """Reference line with piecewise-linear curvature (clothoid ramps between arcs and straights)."""
    fine = 0.05
    length = knots_s[-1]
    s = np.linspace(0.0, length, int(round(length / fine)) + 1)
    k = np.interp(s, knots_s, knots_k)
    th = heading + np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * np.diff(s))])
    c, sn = np.cos(th), np.sin(th)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (c[1:] + c[:-1]) * np.diff(s))])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (sn[1:] + sn[:-1]) * np.diff(s))])
    idx = np.round(np.linspace(0, len(s) - 1, int(round(length / spacing)) + 1)).astype(int)
    return np.column_stack([x[idx], y[idx]]), th[idx]


def _bezier(
    p0: np.ndarray, h0: float, p1: np.ndarray, h1: float, spacing: float, pull: float = 0.4
) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Bezier from pose (p0, h0) to pose (p1, h1), resampled to even arc length."""
    reach = pull * float(np.linalg.norm(p1 - p0))
    c0, c1 = p0 + reach * _unit(h0), p1 - reach * _unit(h1)
    t = np.linspace(0.0, 1.0, 600)[:, None]
    pts = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * c0 + 3 * (1 - t) * t**2 * c1 + t**3 * p1
    s = _cumlen(pts)
    n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    ts = np.interp(np.linspace(0.0, s[-1], n), s, t[:, 0])[:, None]
    xy = (1 - ts) ** 3 * p0 + 3 * (1 - ts) ** 2 * ts * c0 + 3 * (1 - ts) * ts**2 * c1 + ts**3 * p1
    der = 3 * (1 - ts) ** 2 * (c0 - p0) + 6 * (1 - ts) * ts * (c1 - c0) + 3 * ts**2 * (p1 - c1)
    th = np.unwrap(np.arctan2(der[:, 1], der[:, 0]))
    return xy, th


def _straight(p0: np.ndarray, heading: float, length: float, spacing: float) -> tuple:
    """Straight reference line of ``length`` from ``p0``."""
    n = max(2, int(np.ceil(length / spacing)) + 1)
    s = np.linspace(0.0, length, n)[:, None]
    return p0 + s * _unit(heading), np.full(n, heading)


def _arc(center: np.ndarray, radius: float, a0: float, a1: float, spacing: float) -> tuple:
    """Counter-clockwise circular arc from angle a0 to a1."""
    n = max(2, int(np.ceil(radius * (a1 - a0) / spacing)) + 1)
    a = np.linspace(a0, a1, n)
    return center + radius * np.column_stack([np.cos(a), np.sin(a)]), a + 0.5 * np.pi


# ----------------------------------------------------------------------------------- road network
@dataclass
class _LaneSpec:
    left: np.ndarray
    center: np.ndarray
    right: np.ndarray
    marks: tuple[LineMarking, LineMarking]
    ltype: LaneletType
    pred: list[int] = field(default_factory=list)
    succ: list[int] = field(default_factory=list)
    adj_left: tuple[int, bool] | None = None
    adj_right: tuple[int, bool] | None = None


@dataclass
class _Curb:
    """A road edge along which cars park and beside which a sidewalk runs."""

    xy: np.ndarray
    th: np.ndarray
    out: np.ndarray  # outward unit normals
    allowed: tuple[float, float]  # arc-length range where parking is allowed


@dataclass
class _Crossing:
    """A pedestrian crossing from kerb point ``a`` to kerb point ``b``; ``along`` runs with the road."""

    a: np.ndarray
    b: np.ndarray
    along: np.ndarray


@dataclass
class _Road:
    """Everything a kind builder produces: the lanelets plus what traffic and ego need to use them."""

    kind: str
    lanes: dict[int, _LaneSpec]
    routes: list[tuple[int, ...]]
    speed_limit: float
    urban: bool
    tags: set[Tag]
    lane_groups: list[list[int]] = field(default_factory=list)  # route indices, left to right
    junction: frozenset[int] = frozenset()
    rank: dict[int, int] = field(default_factory=dict)  # right of way of junction lanelets
    ego_routes: list[int] = field(default_factory=list)
    curbs: list[_Curb] = field(default_factory=list)
    crossings: list[_Crossing] = field(default_factory=list)
    intersections: list[Intersection] = field(default_factory=list)
    next_id: int = 1
    limits: dict[int, float] = field(default_factory=dict)  # lanelet -> speed limit [m/s]

    def limit(self, lid: int) -> float:
        """The speed limit on lanelet ``lid`` (the road's limit where none is set)."""
        return self.limits.get(lid, self.speed_limit)


class _NetBuilder:
    """Collects lanelet specifications and links; ids are handed out in creation order."""

    def __init__(self) -> None:
        self.lanes: dict[int, _LaneSpec] = {}
        self.next_id = 1

    def new_id(self) -> int:
        self.next_id += 1
        return self.next_id - 1

    def add(self, bounds: tuple, marks: tuple, ltype: LaneletType = LaneletType.URBAN) -> int:
        lid = self.new_id()
        left, center, right = (np.asarray(b, dtype=float) for b in bounds)
        self.lanes[lid] = _LaneSpec(left, center, right, marks, ltype)
        return lid

    def link(self, a: int, b: int) -> None:
        self.lanes[a].succ.append(b)
        self.lanes[b].pred.append(a)

    def side_by_side(self, left: int, right: int, same: bool) -> None:
        """``left`` lies left of ``right`` (both seen in the driving direction of ``right``)."""
        self.lanes[right].adj_left = (left, same)
        if same:
            self.lanes[left].adj_right = (right, True)
        else:
            self.lanes[left].adj_left = (right, False)

    def connect(self, a: int, b: int, center: np.ndarray, th: np.ndarray, width: float) -> int:
        """A lanelet from the end of ``a`` to the start of ``b`` whose end bounds match exactly."""
        left, ctr, right = _band(center, th, 0.5 * width, -0.5 * width)
        la, lb = self.lanes[a], self.lanes[b]
        left[0], right[0], left[-1], right[-1] = la.left[-1], la.right[-1], lb.left[0], lb.right[0]
        ctr = 0.5 * (left + right)
        marks = (LineMarking.NO_MARKING, LineMarking.NO_MARKING)
        lid = self.add((left, ctr, right), marks, LaneletType.INTERSECTION)
        self.link(a, lid)
        self.link(lid, b)
        return lid


def _lanelets(lanes: dict[int, _LaneSpec]) -> list[Lanelet]:
    """CommonRoad lanelets from the collected specifications."""
    out = []
    for lid, sp in lanes.items():
        kw = {}
        if sp.adj_left:
            kw.update(adjacent_left=sp.adj_left[0], adjacent_left_same_direction=sp.adj_left[1])
        if sp.adj_right:
            kw.update(adjacent_right=sp.adj_right[0], adjacent_right_same_direction=sp.adj_right[1])
        out.append(
            Lanelet(
                sp.left,
                sp.center,
                sp.right,
                lid,
                predecessor=list(sp.pred),
                successor=list(sp.succ),
                line_marking_left_vertices=sp.marks[0],
                line_marking_right_vertices=sp.marks[1],
                lanelet_type={sp.ltype},
                **kw,
            )
        )
    return out


def _multilane(
    net: _NetBuilder, ref: np.ndarray, th: np.ndarray, nf: int, nb: int, ltype: LaneletType
) -> tuple[list[list[int]], list[list[int]], list[_Curb]]:
    """A road of ``nf`` forward and ``nb`` backward lanes along ``ref``, cut into 4 segments.

    Returns the lanelet ids of each forward lane, of each backward lane (in driving order, left to
    right) and the two kerbs.
    """
    w, solid, dashed = LANE_WIDTH, LineMarking.SOLID, LineMarking.DASHED
    cuts = np.round(np.linspace(0, len(ref) - 1, 5)).astype(int)
    fwd: list[list[int]] = [[] for _ in range(nf)]
    bwd: list[list[int]] = [[] for _ in range(nb)]
    for a, b in itertools.pairwise(cuts):
        r, t = ref[a : b + 1], th[a : b + 1]
        for k in range(nf):
            marks = (solid if k == 0 else dashed, solid if k == nf - 1 else dashed)
            fwd[k].append(net.add(_band(r, t, -k * w, -(k + 1) * w), marks, ltype))
        for m in range(nb):
            left, _, right = _band(r, t, m * w, (m + 1) * w)
            left, right = left[::-1], right[::-1]
            marks = (solid if m == 0 else dashed, solid if m == nb - 1 else dashed)
            bwd[m].append(net.add((left, 0.5 * (left + right), right), marks, ltype))
    for lane in fwd:
        for a, b in itertools.pairwise(lane):
            net.link(a, b)
    for lane in bwd:
        lane.reverse()
        for a, b in itertools.pairwise(lane):
            net.link(a, b)
    _adjacency(net, fwd, bwd)
    n = _normals(th)
    curbs = [_Curb(ref - nf * w * n, th.copy(), -n, (0.0, np.inf))]
    left_edge = (ref + nb * w * n)[::-1]
    curbs.append(_Curb(left_edge, th[::-1] + np.pi, n[::-1].copy(), (0.0, np.inf)))
    return fwd, bwd, curbs


def _midblock_crossings(ref: np.ndarray, th: np.ndarray, nf: int, nb: int) -> list[_Crossing]:
    """Pedestrian crossings every ~120 m (not near the map ends), kerb to kerb."""
    s, w, out = _cumlen(ref), LANE_WIDTH, []
    for target in np.arange(100.0, s[-1] - 80.0, 120.0):
        i = int(np.searchsorted(s, target))
        n = _normals(th[i : i + 1])[0]
        a, b = ref[i] - (nf * w + 0.8) * n, ref[i] + (nb * w + 0.8) * n
        out.append(_Crossing(a, b, _unit(float(th[i]))))
    return out


def _adjacency(net: _NetBuilder, fwd: list[list[int]], bwd: list[list[int]]) -> None:
    """Same-direction neighbours, and the two lanes along the centre line as opposite neighbours."""
    nseg = len(fwd[0])
    for seg in range(nseg):
        for k in range(1, len(fwd)):
            net.side_by_side(fwd[k - 1][seg], fwd[k][seg], True)
        for m in range(1, len(bwd)):
            net.side_by_side(bwd[m - 1][seg], bwd[m][seg], True)
        if bwd:
            net.side_by_side(bwd[0][nseg - 1 - seg], fwd[0][seg], False)


def _road_tags(road_tags: set[Tag], nf: int, nb: int, urban: bool) -> set[Tag]:
    tags = road_tags | {Tag.MULTI_LANE, Tag.PARALLEL_LANES, Tag.LANE_FOLLOWING, Tag.SIMULATED}
    tags.add(Tag.URBAN if urban else Tag.HIGHWAY)
    tags.add(Tag.ONCOMING_TRAFFIC if nb else Tag.NO_ONCOMING_TRAFFIC)
    return tags


def _finish_multilane(
    kind: str, net: _NetBuilder, fwd: list, bwd: list, curbs: list, vlim: float, urban: bool
) -> _Road:
    """Routes, lane groups and tags of a multi-lane road; parking only in town."""
    routes = [tuple(lane) for lane in fwd] + [tuple(lane) for lane in bwd]
    groups = [list(range(len(fwd)))]
    if len(bwd) > 1:
        groups.append(list(range(len(fwd), len(fwd) + len(bwd))))
    tags = _road_tags({Tag.TWO_LANE} if len(fwd) == 2 else set(), len(fwd), len(bwd), urban)
    return _Road(
        kind,
        net.lanes,
        routes,
        vlim,
        urban,
        tags,
        lane_groups=groups,
        ego_routes=list(range(len(fwd))),
        curbs=curbs if urban else [],
        next_id=net.next_id,
    )


def _segment_limits(
    rng: np.random.Generator, road: _Road, fwd: list, bwd: list, choices: list[float]
) -> None:
    """In 60 % of roads one or two of the four segments get another speed limit from
    ``choices`` (a 30 zone, a faster stretch): every change of limit is a change of speed, and
    the styles change speed at their own pace. The road's limit becomes the highest."""
    seg = [road.speed_limit] * len(fwd[0])
    if rng.random() < 0.6:
        for k in rng.choice(len(seg), int(rng.integers(1, 3)), replace=False):
            seg[int(k)] = float(rng.choice([c for c in choices if c != road.speed_limit]))
    nseg = len(seg)
    for lane in fwd:
        road.limits.update({lid: seg[j] for j, lid in enumerate(lane)})
    for lane in bwd:  # in driving order, i.e. from the last segment to the first
        road.limits.update({lid: seg[nseg - 1 - j] for j, lid in enumerate(lane)})
    road.speed_limit = max(seg)


def _junction_limits(rng: np.random.Generator, road: _Road, arms: list, main: set[int]) -> None:
    """Arms of the main road at 50 km/h, the others at 30 or 50 km/h (half each); a junction
    lanelet takes the lower limit of the arms it joins."""
    arm_limit = [13.89 if i in main or rng.random() < 0.5 else 8.33 for i in range(len(arms))]
    for arm, lim in zip(arms, arm_limit, strict=True):
        road.limits.update(dict.fromkeys((arm.in_far, arm.in_near, arm.out_near, arm.out_far), lim))
    for lid in road.junction:
        sp = road.lanes[lid]
        ends = [road.limits[j] for j in (*sp.pred, *sp.succ) if j in road.limits]
        road.limits[lid] = min(ends) if ends else road.speed_limit


def _road_length(vlim: float, duration: float) -> float:
    """Long enough that traffic near the speed limit is still on the road at the end."""
    return 0.85 * vlim * duration + 180.0


def _arm_extra(duration: float) -> float:
    """Extra arm length for long scenarios, so vehicles through the junction stay on the map."""
    return max(0.0, 7.0 * duration - 160.0)


def _build_straight(rng: np.random.Generator, duration: float) -> _Road:
    """Straight multi-lane road, 2-3 lanes each way or a one-way carriageway."""
    nf = int(rng.choice([2, 3], p=[0.6, 0.4]))
    nb = int(rng.choice([0, 1, 2], p=[0.3, 0.3, 0.4]))
    vlim = float(rng.choice([13.89, 16.67, 19.44]))
    urban = vlim < 19.0
    length = max(rng.uniform(520, 640), _road_length(vlim, duration))
    ref, th = _straight(np.zeros(2), float(rng.uniform(-np.pi, np.pi)), length, 2.0)
    net = _NetBuilder()
    ltype = LaneletType.URBAN if urban else LaneletType.HIGHWAY
    fwd, bwd, curbs = _multilane(net, ref, th, nf, nb, ltype)
    road = _finish_multilane("straight", net, fwd, bwd, curbs, vlim, urban)
    _segment_limits(rng, road, fwd, bwd, [8.33, 13.89, 16.67, 19.44])
    if urban and nf + nb <= 3:
        road.crossings = _midblock_crossings(ref, th, nf, nb)
    return road


def _curvature_knots(rng: np.random.Generator, length: float) -> tuple[list, list]:
    """Straights, clothoid ramps and arcs of alternating direction (radius 110-250 m)."""
    s, k = [0.0], [0.0]
    pos, sign = rng.uniform(50, 90), float(rng.choice([-1.0, 1.0]))
    s.append(pos)
    k.append(0.0)
    while pos < length - 120:
        kap, ramp, arc = sign / rng.uniform(110, 250), rng.uniform(30, 50), rng.uniform(50, 120)
        for step, value in ((ramp, kap), (arc, kap), (ramp, 0.0), (rng.uniform(20, 60), 0.0)):
            pos += step
            s.append(pos)
            k.append(value)
        sign = -sign
    return s, k


def _build_curved(rng: np.random.Generator, duration: float) -> _Road:
    """Winding two-lane-each-way road of clothoids and arcs."""
    nb = int(rng.choice([1, 2]))
    vlim = float(rng.choice([13.89, 16.67]))
    length = max(rng.uniform(540, 620), _road_length(vlim, duration))
    knots_s, knots_k = _curvature_knots(rng, length)
    ref, th = _integrate_curvature(knots_s, knots_k, 0.8, float(rng.uniform(-np.pi, np.pi)))
    net = _NetBuilder()
    fwd, bwd, curbs = _multilane(net, ref, th, 2, nb, LaneletType.URBAN)
    road = _finish_multilane("curved", net, fwd, bwd, curbs, vlim, True)
    _segment_limits(rng, road, fwd, bwd, [8.33, 13.89, 16.67])
    road.tags.discard(Tag.PARALLEL_LANES)
    if nb == 1:
        road.crossings = _midblock_crossings(ref, th, 2, nb)
    return road


@dataclass
class _Arm:
    angle: float
    in_far: int
    in_near: int
    out_near: int
    out_far: int


def _arm(net: _NetBuilder, center: np.ndarray, angle: float, r0: float, length: float) -> _Arm:
    """One arm of a junction: an incoming and an outgoing lane, each cut in a near and a far part."""
    w, u = LANE_WIDTH, _unit(angle)
    near = min(40.0, 0.4 * length)
    solid, dashed = LineMarking.SOLID, LineMarking.DASHED
    ids = {}
    for part, (a, b) in (("near", (r0, r0 + near)), ("far", (r0 + near, r0 + length))):
        ref_out, th_out = _straight(center + a * u, angle, b - a, 2.0)
        center_mark = solid if part == "near" else dashed
        ids[f"out_{part}"] = net.add(_band(ref_out, th_out, 0.0, -w), (center_mark, solid))
        ref_in, th_in = ref_out[::-1].copy(), th_out + np.pi
        ids[f"in_{part}"] = net.add(_band(ref_in, th_in, 0.0, -w), (center_mark, solid))
        net.side_by_side(ids[f"out_{part}"], ids[f"in_{part}"], False)
    net.link(ids["in_far"], ids["in_near"])
    net.link(ids["out_near"], ids["out_far"])
    return _Arm(angle, ids["in_far"], ids["in_near"], ids["out_near"], ids["out_far"])


def _arm_curbs(center: np.ndarray, arm: _Arm, r0: float, length: float, keep_out: float) -> list:
    """The two kerbs of an arm, parking allowed from ``keep_out`` beyond the junction."""
    u, lu, w = _unit(arm.angle), _unit(arm.angle + 0.5 * np.pi), LANE_WIDTH
    ref, th = _straight(center + r0 * u, arm.angle, length, 2.0)
    out_side = _Curb(ref - w * lu, th, np.tile(-lu, (len(th), 1)), (keep_out, np.inf))
    in_xy = (ref + w * lu)[::-1].copy()
    in_side = _Curb(in_xy, th + np.pi, np.tile(lu, (len(th), 1)), (0.0, length - keep_out))
    return [out_side, in_side]


def _arm_crossing(center: np.ndarray, arm: _Arm, dist: float) -> _Crossing:
    u, lu, reach = _unit(arm.angle), _unit(arm.angle + 0.5 * np.pi), LANE_WIDTH + 0.8
    mid = center + dist * u
    return _Crossing(mid + reach * lu, mid - reach * lu, u)


def _junction_routes(net: _NetBuilder, arms: list[_Arm], conns: dict) -> list[tuple[int, ...]]:
    return [
        (a.in_far, a.in_near, conns[i, j], b.out_near, b.out_far)
        for (i, a), (j, b) in itertools.product(enumerate(arms), repeat=2)
        if (i, j) in conns
    ]


def _turn(th0: float, th1: float) -> str:
    d = float(wrap_angle(th1 - th0))
    return "left" if d > 0.6 else "right" if d < -0.6 else "straight"


def _build_junction(
    rng: np.random.Generator, duration: float, angles: list[float], main: set[int], kind: str
) -> _Road:
    """Junction of single-lane arms; every arm connects to every other one through a turn lanelet."""
    net, center, r0 = _NetBuilder(), np.zeros(2), 12.0
    lengths = [float(rng.uniform(125, 160)) + _arm_extra(duration) for _ in angles]
    arms = [_arm(net, center, a, r0, ln) for a, ln in zip(angles, lengths, strict=True)]
    conns, rank, moves = {}, {}, {}
    for (i, a), (j, b) in itertools.permutations(enumerate(arms), 2):
        la, lb = net.lanes[a.in_near], net.lanes[b.out_near]
        xy, th = _bezier(la.center[-1], a.angle + np.pi, lb.center[0], b.angle, _JUNCTION_DS)
        cid = net.connect(a.in_near, b.out_near, xy, th, LANE_WIDTH)
        conns[i, j], moves[cid] = cid, _turn(a.angle + np.pi, b.angle)
        rank[cid] = (2 if i in main else 0) + (0 if moves[cid] == "left" else 1)
    inter = _intersection(net, arms, conns, moves)
    routes = _junction_routes(net, arms, conns)
    curbs = [
        c for a, ln in zip(arms, lengths, strict=True) for c in _arm_curbs(center, a, r0, ln, 18)
    ]
    tags = {Tag.URBAN, Tag.INTERSECTION, Tag.ONCOMING_TRAFFIC, Tag.SIMULATED}
    main_entries = {arms[i].in_far for i in main}
    ego_routes = [k for k, r in enumerate(routes) for _ in range(3 if r[0] in main_entries else 1)]
    road = _Road(
        kind,
        net.lanes,
        routes,
        13.89,
        True,
        tags,
        junction=frozenset(conns.values()),
        rank=rank,
        ego_routes=ego_routes,
        curbs=curbs,
        crossings=[_arm_crossing(center, a, r0 + 8.0) for a in arms],
        intersections=[inter],
        next_id=net.next_id,
    )
    _junction_limits(rng, road, arms, main)
    return road


def _intersection(net: _NetBuilder, arms: list[_Arm], conns: dict, moves: dict) -> Intersection:
    """The CommonRoad intersection element: per incoming lane its right/straight/left successors."""
    inter_id = net.new_id()
    incomings = []
    for i, arm in enumerate(arms):
        by_move: dict[str, set[int]] = {"right": set(), "straight": set(), "left": set()}
        for (a, _), cid in conns.items():
            if a == i:
                by_move[moves[cid]].add(cid)
        incomings.append(
            IntersectionIncomingElement(
                net.new_id(),
                incoming_lanelets={arm.in_near},
                successors_right=by_move["right"],
                successors_straight=by_move["straight"],
                successors_left=by_move["left"],
            )
        )
    return Intersection(inter_id, incomings)


def _build_t_intersection(rng: np.random.Generator, duration: float) -> _Road:
    """T-junction: a main road with right of way and a side road from the right or left."""
    base = float(rng.uniform(-np.pi, np.pi))
    side = base + float(rng.choice([-0.5, 0.5])) * np.pi + float(rng.uniform(-0.2, 0.2))
    road = _build_junction(rng, duration, [base, base + np.pi, side], {0, 1}, "t_intersection")
    road.tags |= {Tag.TURN_LEFT, Tag.TURN_RIGHT}
    return road


def _build_four_way(rng: np.random.Generator, duration: float) -> _Road:
    """Four-way junction; the road through arms 0 and 2 has right of way."""
    base = float(rng.uniform(-np.pi, np.pi))
    angles = [base + k * 0.5 * np.pi + float(rng.uniform(-0.12, 0.12)) for k in range(4)]
    road = _build_junction(rng, duration, angles, {0, 2}, "four_way")
    road.tags |= {Tag.TURN_LEFT, Tag.TURN_RIGHT}
    return road


def _ring(net: _NetBuilder, center: np.ndarray, radius: float, breaks: list[float]) -> dict:
    """Counter-clockwise ring lanelets between consecutive break angles; returns index -> id."""
    w, ids = LANE_WIDTH, {}
    for k, a0 in enumerate(breaks):
        a1 = breaks[(k + 1) % len(breaks)] + (2 * np.pi if k == len(breaks) - 1 else 0.0)
        xy, th = _arc(center, radius, a0, a1, _JUNCTION_DS)
        marks = (LineMarking.SOLID, LineMarking.DASHED if k % 2 == 0 else LineMarking.SOLID)
        ids[k] = net.add(_band(xy, th, 0.5 * w, -0.5 * w), marks)
    for k in range(len(breaks)):
        net.link(ids[k], ids[(k + 1) % len(breaks)])
    return ids


def _build_roundabout(rng: np.random.Generator, duration: float) -> _Road:
    """Single-lane roundabout with 3-4 arms; traffic on the ring has right of way."""
    n_arms = int(rng.choice([3, 4], p=[0.35, 0.65]))
    base, radius = float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(17.0, 22.0))
    angles = [base + k * 2 * np.pi / n_arms + float(rng.uniform(-0.1, 0.1)) for k in range(n_arms)]
    alpha, r_arm, center, net = 9.0 / radius, radius + 14.0, np.zeros(2), _NetBuilder()
    lengths = [float(rng.uniform(115, 150)) + _arm_extra(duration) for _ in angles]
    arms = [_arm(net, center, a, r_arm, ln) for a, ln in zip(angles, lengths, strict=True)]
    breaks = [a + d for a in angles for d in (-alpha, alpha)]  # exit diverges, then entry merges
    ring = _ring(net, center, radius, breaks)
    rank, junction = dict.fromkeys(ring.values(), 3), set(ring.values())
    for i, arm in enumerate(arms):
        into, before = ring[2 * i + 1], ring[(2 * i - 1) % len(ring)]
        la, lr = net.lanes[arm.in_near], net.lanes[into]
        xy, th = _bezier(
            la.center[-1], arm.angle + np.pi, lr.center[0], breaks[2 * i + 1] + np.pi / 2, 0.5
        )
        entry = net.connect(arm.in_near, into, xy, th, LANE_WIDTH)
        lb, lo = net.lanes[before], net.lanes[arm.out_near]
        xy, th = _bezier(lb.center[-1], breaks[2 * i] + np.pi / 2, lo.center[0], arm.angle, 0.5)
        exit_ = net.connect(before, arm.out_near, xy, th, LANE_WIDTH)
        rank.update({entry: 0, exit_: 2})
        junction |= {entry, exit_}
    routes = [_route(net.lanes, a.in_far, b.out_far) for a, b in itertools.permutations(arms, 2)]
    curbs = [
        c for a, ln in zip(arms, lengths, strict=True) for c in _arm_curbs(center, a, r_arm, ln, 15)
    ]
    road = _Road(
        "roundabout",
        net.lanes,
        routes,
        13.89,
        True,
        {Tag.URBAN, Tag.ROUNDABOUT, Tag.SINGLE_LANE, Tag.SIMULATED},
        junction=frozenset(junction),
        rank=rank,
        ego_routes=list(range(len(routes))),
        curbs=curbs,
        crossings=[_arm_crossing(center, a, r_arm + 8.0) for a in arms],
        next_id=net.next_id,
    )
    _junction_limits(rng, road, arms, set())
    road.limits.update(dict.fromkeys(ring.values(), 8.33))
    return road


def _route(lanes: dict[int, _LaneSpec], start: int, goal: int) -> tuple[int, ...]:
    """Shortest lanelet sequence from ``start`` to ``goal`` along successor links (Dijkstra)."""
    length = {lid: float(_cumlen(sp.center)[-1]) for lid, sp in lanes.items()}
    heap, seen = [(0.0, (start,))], set()
    while heap:
        cost, seq = heapq.heappop(heap)
        if seq[-1] == goal:
            return seq
        if seq[-1] in seen:
            continue
        seen.add(seq[-1])
        for nxt in lanes[seq[-1]].succ:
            heapq.heappush(heap, (cost + length[nxt], (*seq, nxt)))
    raise ValueError(f"no route from lanelet {start} to {goal}")


_BUILDERS: dict[str, Callable[[np.random.Generator, float], _Road]] = {
    "straight": _build_straight,
    "curved": _build_curved,
    "t_intersection": _build_t_intersection,
    "four_way": _build_four_way,
    "roundabout": _build_roundabout,
}


# ------------------------------------------------------------------------------------------ paths
@dataclass
class _Path:
    """A route as an evenly sampled centre line, the geometry the simulator drives on."""

    route: tuple[int, ...]
    xy: np.ndarray
    th: np.ndarray
    kappa: np.ndarray
    vmax: np.ndarray  # curve speed limit, lowered ahead of curves for comfortable braking
    starts: dict[int, float]  # arc length at which each lanelet begins
    ends: dict[int, float]
    ds: float
    length: float
    tree: cKDTree

    def index(self, s: np.ndarray | float) -> np.ndarray:
        return np.clip((np.asarray(s) / self.ds).astype(int), 0, len(self.xy) - 1)

    def pose(self, s: float, d: float = 0.0) -> tuple[np.ndarray, float]:
        """Position and heading at arc length ``s``, ``d`` to the left of the centre line."""
        i = int(self.index(s))
        j = min(i + 1, len(self.xy) - 1)
        f = float(np.clip(s / self.ds - i, 0.0, 1.0))
        th = float(self.th[i] + f * (self.th[j] - self.th[i]))
        xy = self.xy[i] + f * (self.xy[j] - self.xy[i]) + d * np.array([-np.sin(th), np.cos(th)])
        return xy, th


def _make_path(
    route: tuple[int, ...], lanes: dict[int, _LaneSpec], limits: dict[int, float] | None = None
) -> _Path:
    """Join the centre lines of a route and resample them evenly; the speed cap is the curve
    speed and the lanelets' speed limits, braked for in time."""
    pieces, starts, ends, total = [], {}, {}, 0.0
    for k, lid in enumerate(route):
        c = lanes[lid].center
        starts[lid] = total
        total += float(_cumlen(c)[-1])
        ends[lid] = total
        pieces.append(c if k == 0 else c[1:])
    xy_raw = np.vstack(pieces)
    s_raw = _cumlen(xy_raw)
    n = int(np.ceil(s_raw[-1] / _PATH_DS)) + 1
    s = np.linspace(0.0, s_raw[-1], n)
    xy = np.column_stack([np.interp(s, s_raw, xy_raw[:, 0]), np.interp(s, s_raw, xy_raw[:, 1])])
    d = np.gradient(xy, axis=0)
    th = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    ds = float(s[1] - s[0])
    kappa = np.convolve(np.gradient(th, ds), np.ones(7) / 7.0, mode="same")
    scale = s_raw[-1] / total  # lanelet lengths summed vs. the joined polyline
    starts = {k: v * scale for k, v in starts.items()}
    ends = {k: v * scale for k, v in ends.items()}
    legal = np.full(n, np.inf)
    for lid in route:
        if limits and lid in limits:
            m = (s >= starts[lid] - 1e-6) & (s <= ends[lid] + 1e-6)
            legal[m] = np.minimum(legal[m], limits[lid])
    cap = _speed_cap(kappa, ds, legal=legal)
    return _Path(route, xy, th, kappa, cap, starts, ends, ds, float(s[-1]), cKDTree(xy))


def _speed_cap(
    kappa: np.ndarray, ds: float, decel: float = 1.5, legal: np.ndarray | None = None
) -> np.ndarray:
    """Curve speed sqrt(a_lat / kappa) and the ``legal`` limit, propagated backwards so a driver
    brakes in time."""
    cap = np.sqrt(_A_LAT / np.maximum(np.abs(kappa), 1e-4))
    if legal is not None:
        cap = np.minimum(cap, legal)
    for i in range(len(cap) - 2, -1, -1):
        cap[i] = min(cap[i], np.sqrt(cap[i + 1] ** 2 + 2 * decel * ds))
    return cap


def _project(path: _Path, xy: np.ndarray, th: np.ndarray) -> tuple[np.ndarray, ...]:
    """Arc length, lateral offset and relative heading of points on ``path``; ok = near the path."""
    _, idx = path.tree.query(xy)
    pth = path.th[idx]
    rel = xy - path.xy[idx]
    lon = rel[:, 0] * np.cos(pth) + rel[:, 1] * np.sin(pth)
    lat = -rel[:, 0] * np.sin(pth) + rel[:, 1] * np.cos(pth)
    s = idx * path.ds + lon
    ok = (s > -1.0) & (s < path.length + 1.0) & (np.abs(lat) < 8.0)
    return s, lat, wrap_angle(th - pth), ok


# ------------------------------------------------------------------------------- conflict zones
@dataclass
class _Zone:
    """Where two junction lanelets overlap; ``prio`` +1: lanelet a has right of way, -1: b, 0: none."""

    a: int
    b: int
    ranges: dict[int, tuple[float, float]]  # lanelet id -> local arc-length range
    prio: int


@dataclass
class _Group:
    """The conflict zones a path meets on one junction lanelet; they are claimed all at once."""

    stop: float  # front bumper must stay behind this unless the group is claimed
    end: float  # the group is left once the rear bumper is past this
    items: list[tuple[int, int, float, float]]  # zone index, side (+1 a / -1 b), s_in, s_out


def _lanelet_polygon(sp: _LaneSpec) -> shapely.Polygon:
    return shapely.Polygon(np.vstack([sp.left, sp.right[::-1]])).buffer(0)


def _conflict_zones(road: _Road) -> list[_Zone]:
    """Overlaps of junction lanelets, except between siblings leaving the same lane (they diverge)."""
    polys = {lid: _lanelet_polygon(road.lanes[lid]).buffer(-0.05) for lid in road.junction}
    zones = []
    for a, b in itertools.combinations(sorted(road.junction), 2):
        if set(road.lanes[a].pred) & set(road.lanes[b].pred):
            continue
        inter = polys[a].intersection(polys[b])
        if inter.is_empty or inter.area < 0.05:
            continue
        ranges = {lid: _range_near(road.lanes[lid].center, inter) for lid in (a, b)}
        prio = int(np.sign(road.rank.get(a, 0) - road.rank.get(b, 0)))
        zones.append(_Zone(a, b, ranges, prio))
    return zones


def _range_near(center: np.ndarray, region: shapely.Geometry) -> tuple[float, float]:
    """Arc-length range of a centre line whose cross-section reaches into ``region``."""
    s = _cumlen(center)
    near = shapely.distance(shapely.points(center), region) < 0.5 * LANE_WIDTH + 0.3
    return float(s[near].min()), float(s[near].max())


def _path_groups(path: _Path, zones: list[_Zone]) -> list[_Group]:
    groups = []
    for lid in path.route:
        items = []
        for z, zone in enumerate(zones):
            if lid in zone.ranges:
                lo, hi = zone.ranges[lid]
                side = 1 if lid == zone.a else -1
                items.append((z, side, path.starts[lid] + lo, path.starts[lid] + hi))
        if items:
            stop = min(it[2] for it in items) - 1.0
            groups.append(_Group(stop, max(it[3] for it in items) + 1.0, items))
    return groups


@dataclass
class _World:
    road: _Road
    paths: list[_Path]
    zones: list[_Zone]
    groups: list[list[_Group]]
    # path -> (path of the lane to the left, path of the lane to the right), multi-lane roads only
    neighbours: dict[int, tuple[int | None, int | None]]


def _make_world(road: _Road) -> _World:
    paths = [_make_path(r, road.lanes, road.limits) for r in road.routes]
    zones = _conflict_zones(road)
    groups = [_path_groups(p, zones) for p in paths]
    neighbours: dict[int, tuple[int | None, int | None]] = {}
    for grp in road.lane_groups:
        for k, p in enumerate(grp):
            neighbours[p] = (
                grp[k - 1] if k > 0 else None,
                grp[k + 1] if k + 1 < len(grp) else None,
            )
    return _World(road, paths, zones, groups, neighbours)


# -------------------------------------------------------------------------------------- road users
@dataclass
class _Type:
    obstacle: ObstacleType
    length: tuple[float, float]
    width: tuple[float, float]
    a_max: tuple[float, float]
    headway: tuple[float, float]
    s0: float
    speed: tuple[float, float]  # desired speed as a fraction of the speed limit


_TYPES = {
    "car": _Type(
        ObstacleType.CAR, (4.2, 4.9), (1.75, 1.95), (1.2, 2.0), (1.1, 1.7), 2.0, (0.85, 1.08)
    ),
    "truck": _Type(
        ObstacleType.TRUCK, (6.8, 9.0), (2.3, 2.5), (0.8, 1.0), (1.6, 2.0), 2.5, (0.75, 0.9)
    ),
    "bus": _Type(
        ObstacleType.BUS, (11.5, 12.2), (2.5, 2.55), (0.8, 1.0), (1.6, 2.0), 2.5, (0.7, 0.85)
    ),
    "bicycle": _Type(
        ObstacleType.BICYCLE, (1.7, 1.9), (0.6, 0.75), (0.6, 0.9), (1.0, 1.3), 1.5, (0.0, 0.0)
    ),
    "ghost": _Type(
        ObstacleType.CAR,
        (EGO_LENGTH, EGO_LENGTH),
        (EGO_WIDTH, EGO_WIDTH),
        (1.4, 1.4),
        (1.5, 1.5),
        2.0,
        (0.95, 1.0),
    ),
}
_CYCLIST_OFFSET = -(0.5 * LANE_WIDTH - 0.9)


@dataclass
class _Agent:
    kind: str
    length: float
    width: float
    v0: float
    a_max: float
    headway: float
    s0: float
    path: int
    s: float
    v: float
    d: float = 0.0


def _new_agent(rng: np.random.Generator, kind: str, path: int, s: float, vlim: float) -> _Agent:
    t = _TYPES[kind]
    v0 = rng.uniform(4.0, 6.5) if kind == "bicycle" else min(20.0, vlim * rng.uniform(*t.speed))
    return _Agent(
        kind,
        round(float(rng.uniform(*t.length)), 2),
        round(float(rng.uniform(*t.width)), 2),
        float(v0),
        float(rng.uniform(*t.a_max)),
        float(rng.uniform(*t.headway)),
        t.s0,
        path,
        float(s),
        0.0,
        _CYCLIST_OFFSET if kind == "bicycle" else 0.0,
    )


def _half_extents(length: ArrayLike, width: ArrayLike, dth: ArrayLike) -> tuple:
    """Half extents of a rotated rectangle along and across a path direction."""
    c, s = np.abs(np.cos(dth)), np.abs(np.sin(dth))
    return 0.5 * length * c + 0.5 * width * s, 0.5 * length * s + 0.5 * width * c


def _quintic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smooth 0 -> 1 step and its derivative (zero velocity and acceleration at both ends)."""
    tau = np.clip(tau, 0.0, 1.0)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5, 30 * tau**2 - 60 * tau**3 + 30 * tau**4


def _nearest_ahead(
    L: np.ndarray,
    W: np.ndarray,
    cols: dict[str, np.ndarray],
    dS: np.ndarray,
    dLAT: np.ndarray,
    DTH: np.ndarray,
    OK: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per row (a driver of length L, width W): gap to and speed of the nearest column ahead.

    dS, dLAT, DTH: where each column lies relative to the row's position on the row's path.
    """
    half_lon, half_lat = _half_extents(cols["L"][None, :], cols["W"][None, :], DTH)
    overlap = np.abs(dLAT) < half_lat + 0.5 * W[:, None] + 0.2
    cand = OK & overlap & (dS > 0.0) & (np.abs(DTH) < 2.0)
    gap = np.where(cand, dS - 0.5 * L[:, None] - half_lon, np.inf)
    rows, j = np.arange(len(L)), np.argmin(gap, axis=1)
    vlead = np.maximum(cols["v"][j] * np.cos(DTH[rows, j]), 0.0)
    return gap[rows, j], np.where(np.isfinite(gap[rows, j]), vlead, 0.0)


def _idm_acc(
    v: ArrayLike,
    v0: ArrayLike,
    a_max: ArrayLike,
    headway: ArrayLike,
    s0: ArrayLike,
    gap: ArrayLike,
    vlead: ArrayLike,
    b: float = 2.0,
) -> np.ndarray:
    """Intelligent Driver Model acceleration (clipped to [-8, a_max]); an infinite gap = free road."""
    v, gap = np.asarray(v, dtype=float), np.asarray(gap, dtype=float)
    s_star = s0 + np.maximum(0.0, v * headway + v * (v - vlead) / (2 * np.sqrt(a_max * b)))
    inter = np.where(np.isfinite(gap), (s_star / np.maximum(gap, 0.05)) ** 2, 0.0)
    return np.clip(a_max * (1.0 - (v / np.maximum(v0, 0.5)) ** 4 - inter), -8.0, a_max)


def _safe_speed(gap: float, vlead: float, a_max: float, headway: float, s0: float) -> float:
    """Largest speed whose IDM safety distance fits into 90 % of ``gap``."""
    if not np.isfinite(gap):
        return np.inf
    c = 1.0 / (2.0 * np.sqrt(a_max * 2.0))
    lin, const = headway - c * vlead, s0 - 0.9 * gap
    disc = lin**2 - 4 * c * const
    return 0.0 if const >= 0 or disc < 0 else float((-lin + np.sqrt(disc)) / (2 * c))


class _Sim:
    """IDM traffic on the paths of a world; arrays over agents, recorded at every time step."""

    CAP = 160

    def __init__(self, world: _World, steps: int, rng: np.random.Generator, statics: list) -> None:
        self.w, self.steps, self.rng = world, steps, rng
        cap = self.CAP
        self.kind: list[str] = []
        z = np.zeros(cap)
        self.L, self.W, self.v0, self.amax, self.T, self.s0 = (z.copy() for _ in range(6))
        self.s, self.v, self.dbase = z.copy(), z.copy(), z.copy()
        self.lc_tau, self.lc_dur, self.lc_d0 = np.ones(cap), np.ones(cap), z.copy()
        self.path = np.zeros(cap, dtype=int)
        self.gptr = np.zeros(cap, dtype=int)
        self.active = np.zeros(cap, dtype=bool)
        self.cool = np.zeros(cap, dtype=int)
        self.rec = np.full((4, steps + 1, cap), np.nan)  # x, y, heading, speed
        self.claims: list[dict[int, int]] = [{} for _ in world.zones]
        self.static_xy = np.array([o[0] for o in statics]).reshape(-1, 2)
        self.static_th = np.array([o[1] for o in statics], dtype=float)
        self.static_L = np.array([o[2] for o in statics], dtype=float)
        self.static_W = np.array([o[3] for o in statics], dtype=float)
        self.n_lane_changes = 0
        self.t = 0
        self.brakes: dict[int, list[tuple[int, int, float, float]]] = {}  # agent -> _brake_plan

    # ---------------------------------------------------------------- agents
    @property
    def n(self) -> int:
        return len(self.kind)

    def add(self, a: _Agent) -> int:
        i = self.n
        if i >= self.CAP:
            return -1
        self.kind.append(a.kind)
        self.L[i], self.W[i], self.v0[i], self.amax[i] = a.length, a.width, a.v0, a.a_max
        self.T[i], self.s0[i], self.dbase[i] = a.headway, a.s0, a.d
        self.path[i], self.s[i], self.v[i] = a.path, a.s, a.v
        self.active[i], self.gptr[i] = True, 0
        return i

    def _lc_rate(self, idx: np.ndarray) -> np.ndarray:
        """Lane-change progress per second; it slows with the vehicle, so nobody moves sideways."""
        return np.minimum(1.0, self.v[idx] / 8.0) / self.lc_dur[idx]

    def _lateral(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lateral offset and its rate: base offset plus a fading lane-change offset."""
        q, dq = _quintic(self.lc_tau[idx])
        d0 = self.lc_d0[idx]
        return self.dbase[idx] + d0 * (1.0 - q), -d0 * dq * self._lc_rate(idx)

    def poses(self, idx: np.ndarray) -> tuple[np.ndarray, ...]:
        """Position, heading, speed and lateral offset of agents ``idx``."""
        xy, th, kap = np.zeros((len(idx), 2)), np.zeros(len(idx)), np.zeros(len(idx))
        for p in np.unique(self.path[idx]):
            m = self.path[idx] == p
            path = self.w.paths[p]
            f = np.clip(self.s[idx[m]] / path.ds, 0.0, len(path.xy) - 1.000001)
            i0 = f.astype(int)
            i1 = np.minimum(i0 + 1, len(path.xy) - 1)
            fr = (f - i0)[:, None]
            xy[m] = path.xy[i0] + fr * (path.xy[i1] - path.xy[i0])
            th[m] = path.th[i0] + fr[:, 0] * (path.th[i1] - path.th[i0])
            kap[m] = path.kappa[i0]
        d, dd = self._lateral(idx)
        xy += d[:, None] * np.column_stack([-np.sin(th), np.cos(th)])
        vlon = self.v[idx] * (1.0 - kap * d)
        heading = th + np.arctan2(dd, np.maximum(vlon, 0.3))
        return xy, heading, np.hypot(vlon, dd), d

    def columns(self, act: np.ndarray) -> dict[str, np.ndarray]:
        """Everyone that can block a driver: the active agents, then the parked cars."""
        xy, th, sp, d = self.poses(act)
        ns = len(self.static_xy)
        return {
            "xy": np.vstack([xy, self.static_xy]),
            "th": np.concatenate([th, self.static_th]),
            "v": np.concatenate([sp, np.zeros(ns)]),
            "L": np.concatenate([self.L[act], self.static_L]),
            "W": np.concatenate([self.W[act], self.static_W]),
            "d": d,
        }

    # ---------------------------------------------------------------- car following
    def leaders(self, act: np.ndarray, cols: dict) -> tuple[np.ndarray, np.ndarray]:
        """Bumper gap to and speed of the nearest road user ahead of each agent in its corridor."""
        paths, nr, nc = self.path[act], len(act), len(cols["xy"])
        S, LAT, DTH = np.zeros((nr, nc)), np.zeros((nr, nc)), np.zeros((nr, nc))
        OK = np.zeros((nr, nc), dtype=bool)
        for p in np.unique(paths):
            m = paths == p
            S[m], LAT[m], DTH[m], OK[m] = _project(self.w.paths[p], cols["xy"], cols["th"])
        OK[np.arange(nr), np.arange(nr)] = False  # nobody follows itself
        dS, dLAT = S - self.s[act][:, None], LAT - cols["d"][:, None]
        return _nearest_ahead(self.L[act], self.W[act], cols, dS, dLAT, DTH, OK)

    def idm(self, act: np.ndarray, gap: np.ndarray, vlead: np.ndarray) -> np.ndarray:
        """IDM accelerations, with the desired speed capped by the curve speed ahead."""
        v0 = np.minimum(self.v0[act], self._vcap(act))
        return _idm_acc(self.v[act], v0, self.amax[act], self.T[act], self.s0[act], gap, vlead)

    def _vcap(self, act: np.ndarray) -> np.ndarray:
        """Curve speed limit at each agent's front bumper."""
        out, paths = np.empty(len(act)), self.path[act]
        for p in np.unique(paths):
            m, path = paths == p, self.w.paths[p]
            out[m] = path.vmax[path.index(self.s[act[m]] + 0.5 * self.L[act[m]])]
        return out

    # ---------------------------------------------------------------- junction zones
    def zone_gaps(self, act: np.ndarray) -> np.ndarray:
        """Gap to the stop line for agents that may not (yet) enter the conflict zones ahead.

        A driver claims all zones of a junction lanelet at once when close enough to decide (it
        could still stop comfortably), and only if no other direction holds one of them and no
        driver with right of way is due. Until then it approaches as if the stop line were
        occupied whenever it would have to yield.
        """
        gap = np.full(len(act), np.inf)
        current = self._advance_groups(act)
        users = self._zone_users(act)
        for k in sorted(current, key=lambda k: self._eta(act[k], current[k].stop)):
            i, g = act[k], current[k]
            if all(self.claims[z].get(i) == side for z, side, _, _ in g.items):
                continue
            dist = g.stop - (self.s[i] + 0.5 * self.L[i])
            taken = any(
                any(o != side for o in self.claims[z].values()) for z, side, _, _ in g.items
            )
            if taken or self._must_yield(i, g, users):
                gap[k] = dist
            elif dist <= self.v[i] ** 2 / (2 * 1.5) + 8.0:
                for z, side, _, _ in g.items:
                    self.claims[z][i] = side
        return gap

    def _advance_groups(self, act: np.ndarray) -> dict[int, _Group]:
        """Release the zones agents have left; return the next group of each agent (row -> group)."""
        current = {}
        for k, i in enumerate(act):
            groups = self.w.groups[self.path[i]]
            while (
                self.gptr[i] < len(groups)
                and self.s[i] - 0.5 * self.L[i] > groups[self.gptr[i]].end
            ):
                for z, *_ in groups[self.gptr[i]].items:
                    self.claims[z].pop(i, None)
                self.gptr[i] += 1
            if self.gptr[i] < len(groups):
                current[k] = groups[self.gptr[i]]
        return current

    def _zone_users(self, act: np.ndarray) -> dict[int, list]:
        users: dict[int, list] = {}
        for i in act:
            for g in self.w.groups[self.path[i]][self.gptr[i] :]:
                for z, side, s_in, s_out in g.items:
                    users.setdefault(z, []).append((i, side, s_in, s_out))
        return users

    def _eta(self, i: int, stop: float) -> float:
        return (stop - self.s[i] - 0.5 * self.L[i]) / max(self.v[i], 1.0)

    def _must_yield(self, i: int, g: _Group, users: dict) -> bool:
        """Gap acceptance: wait if a driver with right of way reaches a zone before this one has left it.

        Between equals the one that arrives first goes first.
        """
        eta_i = self._eta(i, g.stop)
        for z, side, _, s_out_i in g.items:
            prio = self.w.zones[z].prio * side  # +1: i has right of way, -1: the other side has
            if prio > 0:
                continue
            leave = self._exit_time(i, s_out_i) + 1.0
            for j, sj, s_in, s_out in users.get(z, []):
                if sj == side or self.s[j] - 0.5 * self.L[j] > s_out + 1.0:
                    continue
                eta_j = (s_in - self.s[j] - 0.5 * self.L[j]) / max(self.v[j], 1.0)
                if (prio < 0 and eta_j < leave) or (prio == 0 and eta_j < eta_i):
                    return True
        return False

    def _exit_time(self, i: int, s_out: float) -> float:
        """Time until the rear bumper passes ``s_out`` when accelerating at full power."""
        dist = max(s_out + 0.5 * self.L[i] - self.s[i], 0.0)
        v, a = self.v[i], self.amax[i]
        return float((-v + np.sqrt(v * v + 2 * a * dist)) / a)

    # ---------------------------------------------------------------- lane changes
    def lane_changes(self, act: np.ndarray, cols: dict, gap: np.ndarray, vlead: np.ndarray) -> None:
        """Overtake a slower leader, return to the right, or change at random, into safe gaps only."""
        for k, i in enumerate(act):
            if self.n_lane_changes >= 6 or not self._may_change(i):
                continue
            left, right = self.w.neighbours[self.path[i]]
            slow = gap[k] < 60.0 and vlead[k] < self.v0[i] - 2.0
            options = []
            if left is not None and (slow or self.rng.random() < 0.01):
                options.append((left, vlead[k] + 1.0 if slow else 0.0))
            if right is not None and not slow and self.rng.random() < 0.04:
                options.append((right, 0.0))
            for target, min_speed in options:
                if self._try_change(k, i, target, cols, min_speed, act):
                    break

    def _may_change(self, i: int) -> bool:
        return (
            self.kind[i] in ("car", "truck")
            and self.path[i] in self.w.neighbours
            and self.lc_tau[i] >= 1.0
            and self.v[i] >= 8.0
            and self.t >= self.cool[i]
            and 30.0 < self.s[i] < self.w.paths[self.path[i]].length - 90.0
        )

    def _try_change(
        self, k: int, i: int, target: int, cols: dict, min_speed: float, act: np.ndarray
    ) -> bool:
        """Start a 3-4 s lane change if neither the driver nor its new follower must brake hard."""
        self.cool[i] = self.t + 20
        ps, plat, pdth, pok = _project(self.w.paths[target], cols["xy"], cols["th"])
        s_t, d_t = ps[k], plat[k]
        half_lon, half_lat = _half_extents(cols["L"], cols["W"], pdth)
        inlane = pok & (np.abs(plat) < half_lat + 0.5 * self.W[i] + 0.4) & (np.abs(pdth) < 2.0)
        inlane[k] = False
        rel = ps - s_t
        front = np.where(inlane & (rel >= 0), rel - 0.5 * self.L[i] - half_lon, np.inf)
        back = np.where(inlane & (rel < 0), -rel - 0.5 * self.L[i] - half_lon, np.inf)
        jf, jb = int(np.argmin(front)), int(np.argmin(back))
        if np.isfinite(front[jf]) and not self._safe_follow(i, front[jf], cols["v"][jf], min_speed):
            return False
        if np.isfinite(back[jb]) and not self._safe_behind(act, jb, back[jb], self.v[i]):
            return False
        if self._target_busy(i, target, s_t):
            return False
        self.path[i], self.s[i], self.gptr[i] = target, s_t, 0
        self.lc_tau[i], self.lc_dur[i] = 0.0, float(self.rng.uniform(3.0, 4.0))
        self.lc_d0[i] = d_t - self.dbase[i]
        self.cool[i] = self.t + int(self.lc_dur[i] / STEP_DT) + 30
        self.n_lane_changes += 1
        return True

    def _safe_follow(self, i: int, gap: float, vlead: float, min_speed: float) -> bool:
        """The new leader leaves room for mild braking at most, and is worth changing for."""
        acc = _idm_acc(self.v[i], self.v0[i], self.amax[i], self.T[i], self.s0[i], gap, vlead)
        return gap > 8.0 and acc > -1.0 and (vlead >= min_speed or gap > 80.0)

    def _safe_behind(self, act: np.ndarray, jb: int, gap: float, v_new: float) -> bool:
        """The new follower (a parked car never is) would not have to brake hard; the ego gets 25 m."""
        if jb >= len(act):
            return True
        j = act[jb]
        if self.kind[j] == "ghost" and gap < 25.0:
            return False
        acc = _idm_acc(self.v[j], self.v0[j], self.amax[j], self.T[j], self.s0[j], gap, v_new)
        return gap > 6.0 and acc > -1.0

    def _target_busy(self, i: int, target: int, s_t: float) -> bool:
        """Another agent is already changing into the same stretch of the target lane."""
        for j in np.flatnonzero(self.active[: self.n]):
            busy = self.path[j] == target and self.lc_tau[j] < 1.0 and abs(self.s[j] - s_t) < 40.0
            if j != i and busy:
                return True
        return False

    # ---------------------------------------------------------------- main loop
    def run(self) -> None:
        """Simulate all steps, recording every agent's pose and speed."""
        for t in range(self.steps + 1):
            self.t = t
            act = np.flatnonzero(self.active[: self.n])
            cols = self.columns(act)
            n = len(act)
            self.rec[0, t, act], self.rec[1, t, act] = cols["xy"][:n, 0], cols["xy"][:n, 1]
            self.rec[2, t, act], self.rec[3, t, act] = cols["th"][:n], cols["v"][:n]
            if t == self.steps:
                break
            gap, vlead = self.leaders(act, cols)
            acc = self.idm(act, gap, vlead)
            if self.w.zones:  # the stronger of the two constraints: leader or stop line
                acc = np.minimum(acc, self.idm(act, self.zone_gaps(act), np.zeros(len(act))))
            if self.brakes:
                acc = self._braking(act, acc)
            if self.w.neighbours and t % 5 == 0:
                self.lane_changes(act, cols, gap, vlead)
            self._integrate(act, acc)

    def _braking(self, act: np.ndarray, acc: np.ndarray) -> np.ndarray:
        """Scripted braking (``brakes``): during a phase, down to its target speed at its rate."""
        acc = acc.copy()
        for k, i in enumerate(act):
            for start, end, decel, v_low in self.brakes.get(int(i), ()):
                if start <= self.t < end:
                    acc[k] = min(acc[k], float(np.clip((v_low - self.v[i]) / 0.5, -decel, 0.0)))
        return acc

    def _integrate(self, act: np.ndarray, acc: np.ndarray) -> None:
        """One ballistic step (no reversing); agents that reach the end of their path leave."""
        v = self.v[act]
        v_new = v + acc * STEP_DT
        stops = v_new < 0.0
        travel = np.where(stops, v**2 / (2 * np.maximum(-acc, 1e-6)), 0.5 * (v + v_new) * STEP_DT)
        self.s[act] += np.minimum(travel, v * STEP_DT + 0.5 * np.abs(acc) * STEP_DT**2)
        self.lc_tau[act] = np.minimum(1.0, self.lc_tau[act] + STEP_DT * self._lc_rate(act))
        self.v[act] = np.maximum(v_new, 0.0)
        for i in act:
            if self.s[i] + 0.5 * self.L[i] >= self.w.paths[self.path[i]].length - 0.5:
                self.active[i] = False
                for claims in self.claims:
                    claims.pop(i, None)


# ------------------------------------------------------------------------------------- situations
@dataclass
class _Situation:
    """What makes Table I's styles choose differently (docs/dataset.md, "Where the styles
    differ"), drawn per scenario from its own generator ``(seed, index, 1)``: the velocity-offset
    and jerk weights disagree on how fast to reach the speed limit (slow starts, braking
    leaders), dense traffic gives gaps and lead vehicles to keep a distance from."""

    rng: np.random.Generator
    density: float  # vehicles per km of lane at t = 0
    slow_start: bool  # the ego starts at ``start_speed``, well below the limit
    start_speed: float
    braking_leader: bool  # the vehicle ahead in the ego's lane brakes again and again
    kerbside_parking: bool  # a second row of parked cars along the ego's route
    emerging_pedestrian: bool  # someone steps out from behind that row
    ego_rows: list = field(default_factory=list)  # (kerb index, cars) of that row, once placed


def _situation(rng: np.random.Generator) -> _Situation:
    dense = rng.random() < 0.4
    return _Situation(
        rng=rng,
        density=float(rng.uniform(18.0, 30.0) if dense else rng.uniform(8.0, 15.0)),
        slow_start=bool(rng.random() < 0.45),
        start_speed=float(rng.uniform(1.0, 5.0)),
        braking_leader=bool(rng.random() < 0.5),
        kerbside_parking=bool(rng.random() < 0.6),
        emerging_pedestrian=bool(rng.random() < 0.6),
    )


def _brake_plan(rng: np.random.Generator, steps: int) -> list[tuple[int, int, float, float]]:
    """Stop-and-go phases ``(first step, last step, deceleration, target speed)``: every 6-12 s
    the leader brakes at 1.5-4 m/s² down to 0-5 m/s and holds that for 1-4 s."""
    plan, t = [], float(rng.uniform(1.5, 6.0))
    while t < steps * STEP_DT:
        decel, v_low = float(rng.uniform(1.5, 4.0)), float(rng.uniform(0.0, 5.0))
        length = float(rng.uniform(3.0, 6.0))
        plan.append((round(t / STEP_DT), round((t + length) / STEP_DT), decel, v_low))
        t += length + float(rng.uniform(6.0, 12.0))
    return plan


# ---------------------------------------------------------------------------- ego and placement
@dataclass
class _Ego:
    path: int
    s: float
    v: float
    goal_path: int
    goal_range: tuple[float, float]
    goal_lanelet: int | None


def _junction_range(world: _World, r: int) -> tuple[float, float] | None:
    """Arc-length range of the junction lanelets on route ``r`` (None on open roads)."""
    path = world.paths[r]
    inside = [lid for lid in path.route if lid in world.road.junction]
    if not inside:
        return None
    return min(path.starts[lid] for lid in inside), max(path.ends[lid] for lid in inside)


def _choose_ego(
    rng: np.random.Generator, world: _World, lanelet_goal: bool, sit: _Situation
) -> _Ego:
    """Ego start on a lane well before the junction (if any) and a goal 80-200 m down the route;
    a slow start (``sit.slow_start``) at 1-5 m/s."""
    road = world.road
    r = int(rng.choice(road.ego_routes))
    jr, goal_path = _junction_range(world, r), r
    if jr is not None:
        s, v = jr[0] - rng.uniform(45.0, 80.0), rng.uniform(6.0, 11.0)
        v = sit.start_speed if sit.slow_start else v
        centre, glen = jr[1] + rng.uniform(20.0, 40.0), rng.uniform(20.0, 30.0)
        s = max(s, min(jr[0] - 30.0, centre - 0.5 * glen - 195.0))  # long way round the ring
        stop_gap = jr[0] - 1.0 - s - 0.5 * EGO_LENGTH
        v = max(min(v, 5.0), min(v, _safe_speed(stop_gap, 0.0, 1.4, 1.5, 2.0)))
    else:
        s, v = rng.uniform(100.0, 160.0), rng.uniform(7.0, min(15.0, 0.9 * road.speed_limit))
        v = sit.start_speed if sit.slow_start else v
        centre, glen = s + rng.uniform(110.0, 170.0), rng.uniform(25.0, 40.0)
        beside = [p for p in world.neighbours.get(r, (None, None)) if p is not None]
        if beside and rng.random() < 0.35:  # the goal lies in the next lane: change lanes
            goal_path = int(rng.choice(beside))
    centre = min(centre, world.paths[goal_path].length - 5.0 - 0.5 * glen)
    goal_range = (centre - 0.5 * glen, centre + 0.5 * glen)
    goal_lanelet = _goal_lanelet(world, goal_path, s, jr) if lanelet_goal else None
    return _Ego(r, float(s), float(v), goal_path, goal_range, goal_lanelet)


def _goal_lanelet(world: _World, r: int, s: float, jr: tuple | None) -> int | None:
    """First lanelet of the route that begins 60-200 m ahead and behind the junction."""
    path = world.paths[r]
    earliest = max(s + 60.0, jr[1] - 1.0 if jr else -np.inf)
    for lid in path.route:
        if earliest <= path.starts[lid] <= s + 200.0:
            return lid
    return None


def _box(xy: np.ndarray, th: float, length: float, width: float) -> shapely.Polygon:
    c, s = np.cos(th), np.sin(th)
    corners = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]]) * [length, width]
    return shapely.Polygon(xy + corners @ np.array([[c, s], [-s, c]]))


def _clear(
    xy: np.ndarray, th: float, length: float, width: float, cols: dict, margin: float
) -> bool:
    """The footprint keeps ``margin`` to every footprint in ``cols``."""
    reach = 0.5 * np.hypot(length, width) + 0.5 * np.hypot(cols["L"], cols["W"]) + margin
    close = np.flatnonzero(np.hypot(*(cols["xy"] - xy).T) < reach)
    if not len(close):
        return True
    me = _box(xy, th, length, width)
    others = [_box(cols["xy"][j], cols["th"][j], cols["L"][j], cols["W"][j]) for j in close]
    return bool(np.all(shapely.distance(me, others) >= margin))


def _fits(sim: _Sim, p: int, s: float, d: float, length: float, width: float, gap: float) -> bool:
    """A road user fits at (path p, s): lane gaps to others, more to the ego, and no touching."""
    act = np.flatnonzero(sim.active[: sim.n])
    cols = sim.columns(act)
    path = sim.w.paths[p]
    ps, plat, pdth, pok = _project(path, cols["xy"], cols["th"])
    half_lon, half_lat = _half_extents(cols["L"], cols["W"], pdth)
    near = pok & (np.abs(plat - d) < half_lat + 0.5 * width + 0.5)
    rel = ps - s
    need = np.full(len(rel), gap)
    for k, i in enumerate(act):
        if sim.kind[i] == "ghost":
            need[k] = 25.0 if rel[k] > 0 else max(15.0, 1.5 * sim.v[i] + 10.0)
    if np.any(near & (np.abs(rel) < 0.5 * length + half_lon + need)):
        return False
    xy, th = path.pose(s, d)
    return _clear(xy, th, length, width, cols, 1.0)


def _is_straight(world: _World, r: int) -> bool:
    path = world.paths[r]
    return _turn(path.th[0], path.th[-1]) == "straight"


def _pick_kind(rng: np.random.Generator, world: _World, r: int) -> str:
    """Cars mostly; trucks and buses only where they can drive without swinging wide."""
    kind = world.road.kind
    if kind == "roundabout" or (world.road.junction and not _is_straight(world, r)):
        return "car"
    x = rng.random()
    return "car" if x < 0.8 else "truck" if x < 0.92 else "bus"


def _initial_speed(rng: np.random.Generator, world: _World, a: _Agent) -> float:
    """Below the desired speed and the curve limit, and able to stop before the junction."""
    path = world.paths[a.path]
    v = min(a.v0 * rng.uniform(0.75, 1.0), path.vmax[path.index(a.s + 0.5 * a.length)])
    for g in world.groups[a.path]:
        if g.stop > a.s:
            gap = g.stop - a.s - 0.5 * a.length
            v = min(v, _safe_speed(gap, 0.0, a.a_max, a.headway, a.s0))
            break
    return float(v)


def _slot_ok(world: _World, r: int, s: float, length: float) -> bool:
    """Outside the junction and inside the path."""
    path, jr = world.paths[r], _junction_range(world, r)
    if s - 0.5 * length < 3.0 or s + 0.5 * length > path.length - 3.0:
        return False
    return jr is None or s + 0.5 * length < jr[0] - 4.0 or s - 0.5 * length > jr[1] + 4.0


def _place(sim: _Sim, rng: np.random.Generator, a: _Agent, gap: float = 10.0) -> int:
    """Add ``a`` where it fits (its index), else -1."""
    if not _slot_ok(sim.w, a.path, a.s, a.length):
        return -1
    a.v = _initial_speed(rng, sim.w, a) if a.v == 0.0 else a.v
    if not _fits(sim, a.path, a.s, a.d, a.length, a.width, gap):
        return -1
    return sim.add(a)


def _try_place(sim: _Sim, rng: np.random.Generator, a: _Agent, gap: float = 10.0) -> bool:
    return _place(sim, rng, a, gap) >= 0


def _add_ghost(sim: _Sim, ego: _Ego, vlim: float) -> None:
    v0 = max(ego.v, 0.95 * vlim)
    sim.add(_Agent("ghost", EGO_LENGTH, EGO_WIDTH, v0, 1.4, 1.5, 2.0, ego.path, ego.s, ego.v))


def _add_leader(sim: _Sim, rng: np.random.Generator, ego: _Ego, sit: _Situation) -> None:
    """A slower vehicle ahead of the ego, in its lane or (on multi-lane roads) next to it; with
    ``sit.braking_leader`` it is in the ego's lane and brakes again and again (stop and go)."""
    world, vlim = sim.w, sim.w.road.speed_limit
    route0 = world.paths[ego.path].route[0]
    if world.road.junction:
        options = [k for k, p in enumerate(world.paths) if p.route[0] == route0]
    else:
        left, right = world.neighbours.get(ego.path, (None, None))
        options = [ego.path] * 3 + [p for p in (left, right) if p is not None]
    for _ in range(6):
        r = ego.path if sit.braking_leader else int(rng.choice(options))
        kind = "car" if rng.random() < 0.8 else _pick_kind(rng, world, r)
        a = _new_agent(rng, kind, r, 0.0, vlim)
        a.v0 = vlim * float(rng.uniform(0.5, 0.75))
        gap = max(20.0, 1.5 * ego.v + 10.0) + rng.uniform(0.0, 25.0)
        a.s = ego.s + gap + 0.5 * (EGO_LENGTH + a.length)
        a.v = min(a.v0, ego.v * float(rng.uniform(0.7, 1.0)), _initial_speed(rng, world, a))
        if sit.braking_leader:
            a.v0 = vlim * float(rng.uniform(0.75, 1.0))
            a.v = min(max(a.v, ego.v), _initial_speed(rng, world, a))
        i = _place(sim, rng, a, 8.0)
        if i >= 0:
            if sit.braking_leader:
                sim.brakes[i] = _brake_plan(sit.rng, sim.steps)
            return


def _add_traffic(sim: _Sim, rng: np.random.Generator, sit: _Situation) -> None:
    """Vehicles spread over the network at the situation's density (at most 40 at t = 0)."""
    world, vlim = sim.w, sim.w.road.speed_limit
    lengths = np.array([p.length for p in world.paths])
    lanes = [lid for lid in world.road.lanes if lid not in world.road.junction]
    unique = sum(float(_cumlen(world.road.lanes[lid].center)[-1]) for lid in lanes)
    target = min(40, int(round(sit.density * unique / 1000.0)))
    placed, weights = 0, lengths / lengths.sum()
    for _ in range(8 * target):
        if placed >= target:
            break
        r = int(rng.choice(len(world.paths), p=weights))
        a = _new_agent(rng, _pick_kind(rng, world, r), r, 0.0, vlim)
        a.s = float(rng.uniform(0.0, world.paths[r].length))
        placed += _try_place(sim, rng, a)


def _cyclist_routes(world: _World) -> list[int]:
    road = world.road
    if road.junction:
        return [
            r
            for r in range(len(world.paths))
            if road.kind == "roundabout" or _is_straight(world, r)
        ]
    return [grp[-1] for grp in road.lane_groups] if road.urban else []


def _add_cyclists(sim: _Sim, rng: np.random.Generator) -> None:
    """A few cyclists at the right edge of a lane (urban scenes only)."""
    routes = _cyclist_routes(sim.w)
    count = int(rng.integers(0, 3 if not sim.w.road.junction else 2)) if routes else 0
    for _ in range(4 * count):
        if count == 0:
            break
        r = int(rng.choice(routes))
        a = _new_agent(rng, "bicycle", r, rng.uniform(0.0, sim.w.paths[r].length), 0.0)
        count -= _try_place(sim, rng, a, 8.0)


def _settle_speeds(sim: _Sim) -> None:
    """Cap initial speeds so that no driver starts inside its IDM safety distance."""
    act = np.flatnonzero(sim.active[: sim.n])
    for _ in range(4):  # a capped leader may force its follower down too
        gap, vlead = sim.leaders(act, sim.columns(act))
        for k, i in enumerate(act):
            if sim.kind[i] != "ghost":
                sim.v[i] = min(
                    sim.v[i], _safe_speed(gap[k], vlead[k], sim.amax[i], sim.T[i], sim.s0[i])
                )


# ----------------------------------------------------------------------------- parked cars
def _curb_pose(curb: _Curb, s: float) -> tuple[np.ndarray, float, np.ndarray]:
    cs = _cumlen(curb.xy)
    i = int(np.clip(np.searchsorted(cs, s) - 1, 0, len(cs) - 2))
    f = (s - cs[i]) / max(cs[i + 1] - cs[i], 1e-9)
    return curb.xy[i] + f * (curb.xy[i + 1] - curb.xy[i]), float(curb.th[i]), curb.out[i]


def _parked_row(
    rng: np.random.Generator, curb: _Curb, s: float, crossings: list, out: list
) -> None:
    """2-5 cars parked nose to tail along a kerb, reaching at most 0.15 m into the lane."""
    length = float(_cumlen(curb.xy)[-1])
    lo, hi = max(curb.allowed[0], 2.0), min(curb.allowed[1], length - 2.0)
    for _ in range(int(rng.integers(2, 6))):
        van = rng.random() < 0.15
        ln = round(float(rng.uniform(5.2, 5.8) if van else rng.uniform(4.2, 5.0)), 2)
        wd = round(float(rng.uniform(2.0, 2.1) if van else rng.uniform(1.75, 1.95)), 2)
        if s < lo or s + ln > hi:
            return
        xy, th, normal = _curb_pose(curb, s + 0.5 * ln)
        xy = xy + normal * (0.5 * wd - float(rng.uniform(-0.3, 0.15)))
        th += float(rng.uniform(-0.03, 0.03))
        far = all(min(np.linalg.norm(xy - c.a), np.linalg.norm(xy - c.b)) > 8.0 for c in crossings)
        clear = all(np.linalg.norm(xy - o[0]) > 0.5 * (ln + o[2]) + 0.3 for o in out)
        if far and clear:
            out.append((xy, float(wrap_angle(th)), ln, wd))
        s += ln + float(rng.uniform(0.8, 2.5))


def _place_parked(
    rng: np.random.Generator, world: _World, ego: _Ego, sit: _Situation
) -> list[tuple]:
    """Rows of parked cars; the first one next to the road just ahead of the ego, and with
    ``sit.kerbside_parking`` a second one further along its route (occluders for the phantom
    and visibility terms)."""
    curbs, out = world.road.curbs, []
    if not curbs:
        return out
    target, _ = world.paths[ego.path].pose(ego.s + float(rng.uniform(10.0, 80.0)))
    ahead = []
    if sit.kerbside_parking:
        far = min(ego.s + float(sit.rng.uniform(60.0, 130.0)), world.paths[ego.path].length - 20)
        ahead.append(world.paths[ego.path].pose(far)[0])
    n_rows = int(rng.integers(1, 4)) + len(ahead)
    for row in range(n_rows):
        if 0 < row <= len(ahead):
            dists = [np.hypot(*(c.xy - ahead[row - 1]).T) for c in curbs]
            ci = int(np.argmin([d.min() for d in dists]))
            s = float(_cumlen(curbs[ci].xy)[int(np.argmin(dists[ci]))]) - 5.0
        elif row == 0:
            dists = [np.hypot(*(c.xy - target).T) for c in curbs]
            ci = int(np.argmin([d.min() for d in dists]))
            s = float(_cumlen(curbs[ci].xy)[int(np.argmin(dists[ci]))]) - 5.0
        else:
            ci = int(rng.integers(len(curbs)))
            s = float(rng.uniform(0.0, _cumlen(curbs[ci].xy)[-1]))
        first = len(out)
        _parked_row(rng, curbs[ci], s, world.road.crossings, out)
        if 0 < row <= len(ahead):
            sit.ego_rows.append((ci, out[first:]))
    return out


def _emerging_ped(rng: np.random.Generator, sim: _Sim, curb: _Curb, row: list) -> _Track | None:
    """A pedestrian hidden behind a row of parked cars who steps out through a gap between two
    of them and crosses the road when the simulated traffic leaves a gap (the ego's planner does
    not take part in that decision: a slower or faster style may meet it)."""
    cs = _cumlen(curb.xy)
    tree = cKDTree(curb.xy)
    arcs = sorted(float(cs[tree.query(car[0])[1]]) for car in row)
    half = sorted(0.5 * car[2] for car in row)
    gaps = [0.5 * (a + b) for a, b in itertools.pairwise(arcs) if b - a > 2 * half[-1] + 0.8]
    if not gaps:
        return None
    kerb, _, out = _curb_pose(curb, float(rng.choice(gaps)))
    others = [shapely.LineString(c.xy) for c in sim.w.road.curbs if c is not curb]
    width = min((o.distance(shapely.Point(kerb)) for o in others), default=2 * LANE_WIDTH)
    width = float(np.clip(width, LANE_WIDTH, 4 * LANE_WIDTH))
    along = _unit(float(np.arctan2(*(curb.xy[-1] - curb.xy[0])[::-1])))
    crossing = _Crossing(kerb + 0.3 * out, kerb - (width + 0.5) * out, along)
    return _crossing_ped(rng, sim, crossing, from_a=True)


# ----------------------------------------------------------------------------- pedestrians
_PED_LENGTH, _PED_WIDTH = 0.4, 0.6


def _occupied(sim: _Sim, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per time step: is any simulated road user (the ego included) on the crossing a -> b?"""
    mid, ex = 0.5 * (a + b), (b - a) / np.linalg.norm(b - a)
    n = sim.n
    x, y = sim.rec[0, :, :n] - mid[0], sim.rec[1, :, :n] - mid[1]
    lx, ly = x * ex[0] + y * ex[1], -x * ex[1] + y * ex[0]
    reach = 0.5 * np.hypot(sim.L[:n], sim.W[:n])
    hit = (np.abs(lx) < 0.5 * np.linalg.norm(b - a) + 0.5 + reach) & (np.abs(ly) < 1.2 + reach)
    return np.any(hit, axis=1)


def _walk(
    points: np.ndarray, speed: float, hold: float, release: float, steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Walk along ``points``; wait at arc length ``hold`` until step ``release``. Returns s, v per step."""
    s_list, v_list = [0.0], [speed]
    s, v, total = 0.0, speed, float(_cumlen(points)[-1])
    for t in range(steps):
        target = speed
        if t < release:
            target = min(speed, np.sqrt(2.0 * 0.8 * max(hold - s - 0.02, 0.0)))
        v = max(0.0, v + float(np.clip((target - v) / 0.3, -1.5, 1.0)) * STEP_DT)
        s = min(s + v * STEP_DT, hold) if t < release else s + v * STEP_DT
        if s >= total:
            break
        s_list.append(s)
        v_list.append(v)
    return np.array(s_list), np.array(v_list), _cumlen(points)


def _along(points: np.ndarray, cs: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and headings (of the segment walked on) at arc lengths ``s``."""
    seg = np.clip(np.searchsorted(cs, s, side="right") - 1, 0, len(cs) - 2)
    f = ((s - cs[seg]) / np.maximum(cs[seg + 1] - cs[seg], 1e-9))[:, None]
    xy = points[seg] + f * (points[seg + 1] - points[seg])
    d = points[seg + 1] - points[seg]
    return xy, np.arctan2(d[:, 1], d[:, 0])


@dataclass
class _Track:
    """A recorded trajectory of one obstacle from time step ``t0`` on."""

    obstacle: ObstacleType
    length: float
    width: float
    t0: int
    xy: np.ndarray
    th: np.ndarray
    v: np.ndarray


def _crossing_ped(
    rng: np.random.Generator, sim: _Sim, cr: _Crossing, from_a: bool = False
) -> _Track:
    """Walk along the sidewalk to the kerb, wait for a gap in traffic, cross, walk on (from a
    random end, or from ``a`` with ``from_a``)."""
    a, b = (cr.a, cr.b) if from_a or rng.random() < 0.5 else (cr.b, cr.a)
    out = (a - b) / np.linalg.norm(a - b)
    sign = 1.0 if rng.random() < 0.5 or sim.w.road.junction else -1.0
    side_a, side_b = a + 2.2 * out, b - 2.2 * out
    points = np.array(
        [
            side_a + sign * cr.along * rng.uniform(4.0, 22.0),
            side_a,
            a,
            b,
            side_b,
            side_b + sign * cr.along * (1.5 * sim.steps * STEP_DT + 10.0),
        ]
    )
    speed = float(rng.uniform(1.1, 1.5))
    hold = float(_cumlen(points)[2])
    arrive = int(np.ceil(hold / speed / STEP_DT))
    duration = int(np.ceil((np.linalg.norm(b - a) / speed + 1.5) / STEP_DT))
    occ = _occupied(sim, a, b)
    release = sim.steps + 1
    for t in range(arrive, sim.steps - duration):
        if not occ[max(t - 10, 0) : t + duration + 15].any():
            release = t
            break
    s, v, cs = _walk(points, speed, hold, release, sim.steps)
    xy, th = _along(points, cs, s)
    return _Track(ObstacleType.PEDESTRIAN, _PED_LENGTH, _PED_WIDTH, 0, xy, th, v)


def _sidewalk_ped(rng: np.random.Generator, sim: _Sim, curb: _Curb) -> _Track:
    """Stroll along the sidewalk behind a kerb, never entering the road."""
    points = curb.xy + 3.0 * curb.out
    if rng.random() < 0.5:
        points = points[::-1].copy()
    total = float(_cumlen(points)[-1])
    speed = float(rng.uniform(1.1, 1.5))
    start = float(rng.uniform(0.0, max(0.0, total - speed * sim.steps * STEP_DT - 1.0)))
    s = start + speed * STEP_DT * np.arange(sim.steps + 1)
    s = s[s < total]
    xy, th = _along(points, _cumlen(points), s)
    return _Track(
        ObstacleType.PEDESTRIAN, _PED_LENGTH, _PED_WIDTH, 0, xy, th, np.full(len(s), speed)
    )


def _pedestrians(rng: np.random.Generator, sim: _Sim, ego: _Ego) -> list[_Track]:
    """1-2 pedestrians at crossings, preferably on the ego's way, and 0-2 on the sidewalks."""
    road, tracks = sim.w.road, []
    crossings = list(road.crossings)
    if crossings:
        ahead, _ = sim.w.paths[ego.path].pose(ego.s + 50.0)
        dist = np.array([np.linalg.norm(0.5 * (c.a + c.b) - ahead) for c in crossings])
        weight = 1.0 / (1.0 + dist / 30.0)
        n_cross = min(len(crossings), int(rng.integers(1, 3)))
        for k in rng.choice(len(crossings), n_cross, replace=False, p=weight / weight.sum()):
            tracks.append(_crossing_ped(rng, sim, crossings[int(k)]))
    n_walk = int(rng.integers(0, 3)) if road.curbs else 0
    for _ in range(n_walk):
        tracks.append(_sidewalk_ped(rng, sim, road.curbs[int(rng.integers(len(road.curbs)))]))
    return [t for t in tracks if len(t.v) >= 3]


# ------------------------------------------------------------------------------ CommonRoad objects
def _vehicle_tracks(sim: _Sim) -> list[_Track]:
    """Recorded trajectories of all simulated road users except the hidden ego."""
    tracks = []
    for i in range(sim.n):
        if sim.kind[i] == "ghost":
            continue
        steps = np.flatnonzero(~np.isnan(sim.rec[0, :, i]))
        if len(steps) < 3:
            continue
        x, y, th, v = sim.rec[:, steps, i]
        tracks.append(
            _Track(
                _TYPES[sim.kind[i]].obstacle,
                sim.L[i],
                sim.W[i],
                int(steps[0]),
                np.column_stack([x, y]),
                th,
                v,
            )
        )
    return tracks


def _dynamic_obstacle(oid: int, tr: _Track) -> DynamicObstacle:
    th = np.unwrap(tr.th)
    acc = np.gradient(tr.v, STEP_DT) if len(tr.v) > 1 else np.zeros(1)
    yaw = np.gradient(th, STEP_DT) if len(th) > 1 else np.zeros(1)
    ori = wrap_angle(th)
    shape = Rectangle(float(tr.length), float(tr.width))
    init = InitialState(
        position=tr.xy[0].copy(),
        orientation=float(ori[0]),
        velocity=float(tr.v[0]),
        acceleration=float(acc[0]),
        yaw_rate=float(yaw[0]),
        slip_angle=0.0,
        time_step=int(tr.t0),
    )
    states = [
        ExtendedPMState(
            position=tr.xy[k].copy(),
            velocity=float(tr.v[k]),
            orientation=float(ori[k]),
            acceleration=float(acc[k]),
            time_step=int(tr.t0 + k),
        )
        for k in range(1, len(tr.v))
    ]
    prediction = TrajectoryPrediction(Trajectory(int(tr.t0) + 1, states), shape)
    return DynamicObstacle(oid, tr.obstacle, shape, init, prediction)


def _static_obstacle(oid: int, parked: tuple) -> StaticObstacle:
    xy, th, length, width = parked
    init = InitialState(
        position=np.asarray(xy, dtype=float),
        orientation=float(th),
        velocity=0.0,
        acceleration=0.0,
        yaw_rate=0.0,
        slip_angle=0.0,
        time_step=0,
    )
    return StaticObstacle(
        oid, ObstacleType.PARKED_VEHICLE, Rectangle(float(length), float(width)), init
    )


def _goal_shape(world: _World, ego: _Ego) -> Shape:
    """The goal lane between the two goal arc lengths: a rectangle where straight, else a polygon."""
    path = world.paths[ego.goal_path]
    lo, hi = ego.goal_range
    idx = np.arange(path.index(lo), path.index(hi) + 1)
    if np.ptp(path.th[idx]) < 1e-3:
        xy, th = path.pose(0.5 * (lo + hi))
        return Rectangle(float(hi - lo), LANE_WIDTH, xy, float(wrap_angle(th)))
    left, _, right = _band(path.xy[idx], path.th[idx], 0.5 * LANE_WIDTH, -0.5 * LANE_WIDTH)
    return Polygon(np.vstack([left, right[::-1]]))


def _planning_problem(
    pid: int, world: _World, ego: _Ego, steps: int, network: LaneletNetwork
) -> PlanningProblem:
    xy, th = world.paths[ego.path].pose(ego.s)
    initial = InitialState(
        position=xy,
        orientation=float(wrap_angle(th)),
        velocity=float(ego.v),
        acceleration=0.0,
        yaw_rate=0.0,
        slip_angle=0.0,
        time_step=0,
    )
    window = Interval(0, int(steps))
    if ego.goal_lanelet is not None:
        shape = ShapeGroup([network.find_lanelet_by_id(ego.goal_lanelet).polygon])
        goal = GoalRegion([CustomState(position=shape, time_step=window)], {0: [ego.goal_lanelet]})
    else:
        goal = GoalRegion([CustomState(position=_goal_shape(world, ego), time_step=window)])
    return PlanningProblem(pid, initial, goal)


def _scenario_tags(world: _World, ego: _Ego, sim: _Sim) -> set[Tag]:
    tags = set(world.road.tags)
    if world.road.junction and world.road.kind != "roundabout":
        tags -= {Tag.TURN_LEFT, Tag.TURN_RIGHT}
        path = world.paths[ego.path]
        move = _turn(path.th[0], path.th[-1])
        tags |= {"left": {Tag.TURN_LEFT}, "right": {Tag.TURN_RIGHT}}.get(move, set())
    if sim.n_lane_changes:
        tags.add(Tag.LANE_CHANGE)
    return tags


def _speed_signs(ids: Iterator[int], road: _Road) -> list[tuple[TrafficSign, set[int]]]:
    """One (virtual) MAX_SPEED sign per distinct limit, with the lanelets it holds on, so the
    loader's speed limits (``scenarios.speed_limits``) see what the traffic was simulated with."""
    by_limit: dict[float, set[int]] = {}
    for lid in sorted(road.lanes):
        by_limit.setdefault(road.limit(lid), set()).add(lid)
    out = []
    for limit, lids in sorted(by_limit.items()):
        first = min(lids)
        element = TrafficSignElement(TrafficSignIDZamunda.MAX_SPEED, [f"{limit:.4f}"])
        start = np.asarray(road.lanes[first].right[0], dtype=float)
        out.append((TrafficSign(next(ids), [element], {first}, start, virtual=True), lids))
    return out


def _assemble(
    world: _World, ego: _Ego, sim: _Sim, parked: list, peds: list, index: int, seed: int
) -> tuple[Scenario, PlanningProblemSet]:
    road = world.road
    sid = ScenarioID(
        country_id="ZAM",
        map_name=_KIND_NAMES[road.kind],
        map_id=seed + 1,
        configuration_id=index + 1,
        obstacle_behavior="T",
        prediction_id=1,
    )
    tags = _scenario_tags(world, ego, sim)
    scenario = Scenario(STEP_DT, sid, AUTHOR, tags, AFFILIATION, SOURCE, Location())
    network = LaneletNetwork.create_from_lanelet_list(_lanelets(road.lanes), cleanup_ids=False)
    for inter in road.intersections:
        network.add_intersection(inter)
    ids = itertools.count(road.next_id)
    for sign, lids in _speed_signs(ids, road):
        network.add_traffic_sign(sign, lids)
    scenario.add_objects(network)
    scenario.add_objects([_static_obstacle(next(ids), p) for p in parked])
    scenario.add_objects([_dynamic_obstacle(next(ids), tr) for tr in _vehicle_tracks(sim) + peds])
    problem = _planning_problem(next(ids), world, ego, sim.steps, scenario.lanelet_network)
    return scenario, PlanningProblemSet([problem])


# ------------------------------------------------------------------------------------ public API
def synthetic_scenario(index: int, seed: int = 0) -> tuple[Scenario, PlanningProblemSet]:
    """Scenario number ``index`` of the synthetic set ``seed``.

    The kind cycles through ``SYNTHETIC_KINDS`` with the index; every parameter (map, traffic,
    ego, goal) comes from a numpy Generator seeded with ``(seed, index)``, so the same inputs give
    the same scenario, byte for byte once written.
    """
    if index < 0 or seed < 0:
        raise ValueError(f"index and seed must be >= 0, got index={index}, seed={seed}")
    world, ego, sim, parked, peds = _generate(index, seed)
    return _assemble(world, ego, sim, parked, peds, index, seed)


def _generate(index: int, seed: int) -> tuple[_World, _Ego, _Sim, list, list[_Track]]:
    """Map, ego, simulated traffic, parked cars and pedestrians of one scenario."""
    kind = SYNTHETIC_KINDS[index % len(SYNTHETIC_KINDS)]
    rng = np.random.default_rng([seed, index])
    duration = float(rng.uniform(20.0, 35.0))
    world = _make_world(_BUILDERS[kind](rng, duration))
    sit = _situation(np.random.default_rng([seed, index, 1]))
    ego = _choose_ego(rng, world, index % 3 == 0, sit)
    parked = _place_parked(rng, world, ego, sit)
    sim = _Sim(world, int(round(duration / STEP_DT)), rng, parked)
    _add_ghost(sim, ego, world.road.speed_limit)
    _add_leader(sim, rng, ego, sit)
    _add_traffic(sim, rng, sit)
    _add_cyclists(sim, rng)
    _settle_speeds(sim)
    sim.run()
    peds = _pedestrians(rng, sim, ego)
    if sit.emerging_pedestrian:
        for ci, row in sit.ego_rows:
            track = _emerging_ped(sit.rng, sim, world.road.curbs[ci], row)
            if track is not None and len(track.v) >= 3:
                peds.append(track)
    return world, ego, sim, parked, peds


def _xml_bytes(scenario: Scenario, problems: PlanningProblemSet) -> bytes:
    """The scenario as CommonRoad XML, written by commonroad-io's own writer, with a fixed date."""
    tags = sorted(scenario.tags, key=lambda t: t.value)  # a set's order varies between processes
    writer = CommonRoadFileWriter(
        scenario, problems, AUTHOR, AFFILIATION, SOURCE, tags, Location(), decimal_precision=4
    )
    with tempfile.TemporaryDirectory() as tmp:
        target = Path(tmp) / "scenario.xml"
        writer.write_to_file(str(target), OverwriteExistingFile.ALWAYS)
        data = target.read_bytes()
    return re.sub(rb'date="[0-9-]+"', b'date="' + _XML_DATE + b'"', data, count=1)


def write_synthetic_scenario(index: int, seed: int, out_dir: Path) -> Path:
    """Write scenario ``index`` of set ``seed`` as ``{scenario_id}.xml`` into ``out_dir``.

    The file is byte-identical for the same (index, seed); a file that already holds exactly these
    bytes is left alone, anything else is replaced atomically (temporary file, then rename).
    Module-level so that a process pool can run it (``build`` generates in its workers).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario, problems = synthetic_scenario(index, seed)
    data = _xml_bytes(scenario, problems)
    target = out_dir / f"{scenario.scenario_id}.xml"
    if not (target.is_file() and target.read_bytes() == data):
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, target)
    return target


def write_synthetic(n: int, seed: int, out_dir: Path) -> list[Path]:
    """Write scenarios ``0 .. n-1`` of set ``seed`` into ``out_dir``, one after another, in this
    process (``write_synthetic_scenario`` for each)."""
    return [write_synthetic_scenario(index, seed, out_dir) for index in range(n)]
