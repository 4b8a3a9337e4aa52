"""Lane markings of a lanelet network as world polylines with a kind: what every view paints.

Design: the BEV rasteriser and the FPV triangulator draw the same paint, so which boundaries are
marked, how, and where the dashes are is decided here once, in world coordinates; a view only
chooses a width per stroke kind and draws. ``boundaries`` visits every lanelet bound once and
resolves its ``LineMarking``; ``strokes`` turns a boundary into pieces of paint (a whole line, or
one dash; double markings as two lines); ``map_strokes`` is every stroke of a map, stop lines
included.

Who draws a shared bound: a bound shared with a same-direction neighbour belongs to the lanelet on
whose left it lies, one shared with an opposite-direction neighbour to the lanelet with the
smaller id, so it is painted once.

Which marking: the file's own marking of the bound; if that is ``UNKNOWN`` (most bounds of real
maps: 35,047 of 49,028 in the corpus), the neighbour's marking of the same line; if that is unknown
too, a default: **nothing inside junctions, outer edges solid, between same-direction neighbours
dashed, between opposite-direction neighbours solid.** Why this rule (it was the BEV's; the FPV
used to dash every shared bound): it keeps the one thing the default can tell, the traffic
direction beside a lane. The FPV view has no direction arrows, so a solid line is its only cue
that the next lane carries oncoming traffic; and it is the cautious reading of an unmarked map (do
not drift into oncoming traffic). A dashed centre line, common on two-lane rural roads, is drawn
only where the file says so. Junction lanelets are those of type ``INTERSECTION`` and the
successors of every intersection incoming: they overlap, and lines across a junction would
clutter it.

Geometry (metres): dashes of ``DASH_M`` every ``DASH_M + GAP_M`` (3 m / 5 m) along a boundary,
the first at its start, pieces under ``MIN_DASH_M`` dropped; double lines ``DOUBLE_OFFSET_M`` left
and right of the bound, the first word of the marking the left line; bounds simplified to
``SIMPLIFY_M`` first (fewer vertices, fewer anti-aliased joints in the BEV, fewer triangles in
the FPV). A stop line is the segment its ``StopLine`` gives, or the lanelet's end, painted unless
marked ``NO_MARKING``. The dash pattern is the BEV's, whose frames the datasets were rendered
from, so BEV frames are unchanged by this module; the FPV's was 3 m / 6 m starting half a gap in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LaneletType, LineMarking

__all__ = [
    "BROAD",
    "DASH_M",
    "DOUBLE_OFFSET_M",
    "GAP_M",
    "LINE",
    "MIN_DASH_M",
    "SIMPLIFY_M",
    "STOP",
    "STROKE_KINDS",
    "Boundary",
    "Stroke",
    "arc_length",
    "boundaries",
    "junction_lanelets",
    "map_strokes",
    "offset_polyline",
    "point_at",
    "simplify_polyline",
    "stop_line",
    "strokes",
]

#: Dash pattern: a dash of ``DASH_M`` every ``DASH_M + GAP_M`` metres, the first at the start.
DASH_M = 3.0
GAP_M = 5.0
#: Dash pieces shorter than this (the last one of a boundary) are not painted.
MIN_DASH_M = 0.2
#: Lateral offset of each line of a double marking from the boundary.
DOUBLE_OFFSET_M = 0.2
#: Boundaries are simplified to this tolerance once.
SIMPLIFY_M = 0.02

#: Stroke kinds: a lane line, a broad lane line, a stop line. Each view gives each kind a width.
LINE, BROAD, STOP = "line", "broad", "stop"
STROKE_KINDS = (LINE, BROAD, STOP)

#: Markings drawn as two lines: (left line dashed, right line dashed).
_DOUBLES = {
    LineMarking.SOLID_SOLID: (False, False),
    LineMarking.DASHED_DASHED: (True, True),
    LineMarking.SOLID_DASHED: (False, True),
    LineMarking.DASHED_SOLID: (True, False),
}


@dataclass(frozen=True)
class Boundary:
    """One lanelet bound, as it is painted: drawn by ``lanelet_id`` on its ``side``.

    ``marking`` is resolved (never ``UNKNOWN``); ``line`` is the simplified (N, 2) polyline in
    the lanelet's driving direction.
    """

    lanelet_id: int
    side: str
    marking: LineMarking
    line: np.ndarray


@dataclass(frozen=True)
class Stroke:
    """One piece of paint: a world polyline (a whole line or one dash) of a kind in ``STROKE_KINDS``."""

    line: np.ndarray
    kind: str


# -- polylines --------------------------------------------------------------------------------


def simplify_polyline(poly: np.ndarray, tolerance: float = SIMPLIFY_M) -> np.ndarray:
    """``poly`` without vertices that move it less than ``tolerance`` (ends kept)."""
    if len(poly) <= 2:
        return poly
    line = shapely.simplify(shapely.LineString(poly), tolerance, preserve_topology=False)
    out = np.asarray(line.coords, dtype=float)
    return out if len(out) >= 2 else poly[[0, -1]]


def arc_length(poly: np.ndarray) -> np.ndarray:
    """Cumulative length at each vertex of ``poly`` (0 at the first)."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])


def point_at(poly: np.ndarray, s: np.ndarray, sv: float) -> np.ndarray:
    """The point at arc length ``sv`` of ``poly`` whose arc lengths are ``s``."""
    return np.array([np.interp(sv, s, poly[:, 0]), np.interp(sv, s, poly[:, 1])])


def offset_polyline(poly: np.ndarray, d: float) -> np.ndarray:
    """``poly`` shifted ``d`` metres to its left (per-vertex averaged normals)."""
    seg = np.diff(poly, axis=0)
    seg /= np.maximum(np.hypot(*seg.T), 1e-9)[:, None]
    tang = np.vstack([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
    tang /= np.maximum(np.hypot(*tang.T), 1e-9)[:, None]
    return poly + d * np.column_stack([-tang[:, 1], tang[:, 0]])


def _dashes(poly: np.ndarray) -> list[np.ndarray]:
    """Pieces of ``poly`` of length ``DASH_M`` every ``DASH_M + GAP_M`` (interior vertices kept)."""
    s = arc_length(poly)
    total = s[-1]
    out = []
    for a in np.arange(0.0, total, DASH_M + GAP_M):
        b = min(a + DASH_M, total)
        if b - a < MIN_DASH_M:
            continue
        inner = (s > a) & (s < b)
        out.append(np.vstack([point_at(poly, s, a), poly[inner], point_at(poly, s, b)]))
    return out


# -- which bounds, which marking --------------------------------------------------------------


def junction_lanelets(network: LaneletNetwork) -> set[int]:
    """Lanelets inside junctions: type ``INTERSECTION`` or a successor of an incoming."""
    ids = {
        lan.lanelet_id
        for lan in network.lanelets
        if lan.lanelet_type and LaneletType.INTERSECTION in lan.lanelet_type
    }
    for inter in network.intersections:
        for inc in inter.incomings:
            for attr in ("successors_right", "successors_straight", "successors_left"):
                ids.update(getattr(inc, attr, None) or ())
    return ids


def _neighbour(network: LaneletNetwork, lanelet_id: int | None) -> Lanelet | None:
    return None if lanelet_id is None else network.find_lanelet_by_id(lanelet_id)


def _lanelet_boundaries(
    network: LaneletNetwork, lan: Lanelet, junction: set[int]
) -> list[Boundary]:
    """The bounds ``lan`` draws (see the module docstring for who draws and the default)."""
    out = []
    for side in ("left", "right"):
        nb = _neighbour(network, getattr(lan, f"adj_{side}"))
        same = bool(getattr(lan, f"adj_{side}_same_direction")) if nb is not None else None
        if nb is not None:
            if same and side == "right":
                continue
            if not same and nb.lanelet_id < lan.lanelet_id:
                continue
        own = getattr(lan, f"line_marking_{side}_vertices")
        marking = own if own is not None else LineMarking.UNKNOWN
        if marking == LineMarking.UNKNOWN and nb is not None:
            # same direction: my left is its right; opposite: my side is its same side
            other = (
                nb.line_marking_right_vertices
                if same
                else getattr(nb, f"line_marking_{side}_vertices")
            )
            marking = other if other is not None else LineMarking.UNKNOWN
        if marking == LineMarking.UNKNOWN:
            if lan.lanelet_id in junction:
                marking = LineMarking.NO_MARKING
            elif nb is None:
                marking = LineMarking.SOLID
            else:
                marking = LineMarking.DASHED if same else LineMarking.SOLID
        line = simplify_polyline(np.asarray(getattr(lan, f"{side}_vertices"), dtype=float)[:, :2])
        out.append(Boundary(int(lan.lanelet_id), side, marking, line))
    return out


def boundaries(network: LaneletNetwork) -> list[Boundary]:
    """Every lanelet bound of ``network`` once, with its resolved marking (in lanelet order)."""
    junction = junction_lanelets(network)
    return [b for lan in network.lanelets for b in _lanelet_boundaries(network, lan, junction)]


def strokes(boundary: Boundary) -> list[Stroke]:
    """The paint of one boundary: nothing, one line, or two; dashed lines cut into dashes."""
    m, poly = boundary.marking, boundary.line
    if len(poly) < 2 or m in (LineMarking.NO_MARKING, LineMarking.UNKNOWN):
        return []
    if m in _DOUBLES:
        left, right = _DOUBLES[m]
        lines = [
            (offset_polyline(poly, DOUBLE_OFFSET_M), left, LINE),
            (offset_polyline(poly, -DOUBLE_OFFSET_M), right, LINE),
        ]
    else:  # solid, dashed, their broad forms; curbs are drawn as solid lines
        dashed = m in (LineMarking.DASHED, LineMarking.BROAD_DASHED)
        broad = m in (LineMarking.BROAD_DASHED, LineMarking.BROAD_SOLID)
        lines = [(poly, dashed, BROAD if broad else LINE)]
    out = []
    for line, dashed, kind in lines:
        out += [Stroke(p, kind) for p in (_dashes(line) if dashed else [line])]
    return out


def stop_line(lanelet: Lanelet) -> np.ndarray:
    """(2, 2) segment where ``lanelet`` stops: its ``StopLine`` if that has both ends, else its end."""
    sl = lanelet.stop_line
    if sl is not None and sl.start is not None and sl.end is not None:
        return np.array([np.asarray(sl.start)[:2], np.asarray(sl.end)[:2]], dtype=float)
    left = np.asarray(lanelet.left_vertices, dtype=float)
    right = np.asarray(lanelet.right_vertices, dtype=float)
    return np.array([left[-1, :2], right[-1, :2]])


def map_strokes(network: LaneletNetwork) -> list[Stroke]:
    """Every stroke of ``network``: the boundaries' in lanelet order, then the stop lines."""
    out = [s for b in boundaries(network) for s in strokes(b)]
    for lan in network.lanelets:
        sl = lan.stop_line
        if sl is not None and sl.line_marking != LineMarking.NO_MARKING:
            out.append(Stroke(stop_line(lan), STOP))
    return out
