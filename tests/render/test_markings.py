"""Lane markings: the one rule for unknown markings, the dash pattern, doubles, stop lines, and
that the BEV and FPV renderers paint the same boundaries the same way on real maps."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from commonroad.common.common_lanelet import StopLine
from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LaneletType, LineMarking

from stylevla.render import fpv
from stylevla.render.bev import BevRenderer
from stylevla.render.markings import (
    BROAD,
    DASH_M,
    DOUBLE_OFFSET_M,
    GAP_M,
    LINE,
    STOP,
    arc_length,
    boundaries,
    map_strokes,
    strokes,
)
from stylevla.scenarios.load import load_episodes

from ..conftest import SHARED_SCENARIOS, write_straight_road

U = LineMarking.UNKNOWN


def _lane(lid, right, left, ml=U, mr=U, reverse=False, xs=None, **kw) -> Lanelet:
    """A straight lanelet along x between y = ``right`` and y = ``left`` (reversed: driving −x)."""
    xs = np.linspace(-100.0, 100.0, 21) if xs is None else xs
    vs = [np.column_stack([xs, np.full_like(xs, y)]) for y in (left, 0.5 * (left + right), right)]
    if reverse:
        vs = [v[::-1] for v in vs[::-1]]
    return Lanelet(
        vs[0],
        vs[1],
        vs[2],
        lid,
        line_marking_left_vertices=ml,
        line_marking_right_vertices=mr,
        **kw,
    )


def _two_lanes(two_way: bool, mid_own=U, mid_other=U) -> LaneletNetwork:
    """Lanelet 1 (y −1.75..1.75, driving +x) and 2 beside it on the left, same or opposite way."""
    if two_way:
        a = _lane(1, -1.75, 1.75, ml=mid_own, adjacent_left=2, adjacent_left_same_direction=False)
        b = _lane(2, 1.75, 5.25, ml=mid_other, reverse=True, adjacent_left=1,
                  adjacent_left_same_direction=False)  # fmt: skip
    else:
        a = _lane(1, -1.75, 1.75, ml=mid_own, adjacent_left=2, adjacent_left_same_direction=True)
        b = _lane(2, 1.75, 5.25, mr=mid_other, adjacent_right=1,
                  adjacent_right_same_direction=True)  # fmt: skip
    return LaneletNetwork.create_from_lanelet_list([a, b])


def _by_line(net: LaneletNetwork) -> dict[float, LineMarking]:
    """Resolved marking by the y of each (straight) boundary; every boundary exactly once."""
    out: dict[float, LineMarking] = {}
    for b in boundaries(net):
        y = round(float(b.line[0, 1]), 2)
        assert y not in out, f"boundary y={y} listed twice"
        out[y] = b.marking
    return out


@pytest.mark.parametrize("two_way", [False, True])
def test_unknown_markings_default(two_way):
    m = _by_line(_two_lanes(two_way))
    assert m == {
        -1.75: LineMarking.SOLID,  # outer edges solid
        5.25: LineMarking.SOLID,
        # same direction: dashed; opposite directions: solid (the traffic-direction cue)
        1.75: LineMarking.SOLID if two_way else LineMarking.DASHED,
    }


@pytest.mark.parametrize("two_way", [False, True])
def test_known_marking_of_either_side_wins(two_way):
    d = LineMarking.DASHED if two_way else LineMarking.SOLID  # the opposite of the default
    assert _by_line(_two_lanes(two_way, mid_own=d))[1.75] == d
    assert _by_line(_two_lanes(two_way, mid_other=d))[1.75] == d


def test_junction_lanelets_unmarked_unless_the_file_says_so():
    a = _lane(1, -1.75, 1.75, lanelet_type={LaneletType.INTERSECTION})
    b = _lane(2, 10.0, 13.5, mr=LineMarking.SOLID, lanelet_type={LaneletType.INTERSECTION})
    net = LaneletNetwork.create_from_lanelet_list([a, b])
    m = _by_line(net)
    assert m[-1.75] == m[1.75] == m[13.5] == LineMarking.NO_MARKING
    assert m[10.0] == LineMarking.SOLID
    assert [s.kind for s in map_strokes(net)] == [LINE]


def test_dash_pattern_in_metres():
    lane = _lane(
        1, -1.75, 1.75, LineMarking.DASHED, LineMarking.BROAD_DASHED, xs=np.linspace(0, 18, 5)
    )
    net = LaneletNetwork.create_from_lanelet_list([lane])
    left, right = boundaries(net)
    for b, kind in ((left, LINE), (right, BROAD)):
        pieces = strokes(b)
        assert {s.kind for s in pieces} == {kind}
        starts = [float(s.line[0, 0]) for s in pieces]
        lengths = [float(arc_length(s.line)[-1]) for s in pieces]
        # 3 m dashes every 8 m from the start; the last one cut at the boundary's end
        assert starts == pytest.approx([0.0, DASH_M + GAP_M, 2 * (DASH_M + GAP_M)])
        assert lengths == pytest.approx([DASH_M, DASH_M, 18.0 - 2 * (DASH_M + GAP_M)])


def test_double_markings_and_stop_lines():
    stop = StopLine(np.array([90.0, 1.75]), np.array([90.0, -1.75]), LineMarking.SOLID)
    a = _lane(1, -1.75, 1.75, ml=LineMarking.SOLID_DASHED, mr=LineMarking.SOLID, stop_line=stop)
    unpainted = StopLine(np.array([0.0, 11.75]), np.array([0.0, 8.25]), LineMarking.NO_MARKING)
    b = _lane(2, 8.25, 11.75, ml=LineMarking.NO_MARKING, mr=LineMarking.NO_MARKING,
              stop_line=unpainted)  # fmt: skip
    out = map_strokes(LaneletNetwork.create_from_lanelet_list([a, b]))
    ys = {}
    for s in out:
        if s.kind != STOP:
            ys.setdefault(round(float(s.line[0, 1]), 2), []).append(s)
    # SOLID_DASHED: the first word is the left line
    assert len(ys[round(1.75 + DOUBLE_OFFSET_M, 2)]) == 1
    assert len(ys[round(1.75 - DOUBLE_OFFSET_M, 2)]) > 10
    assert len(ys[-1.75]) == 1
    stops = [s for s in out if s.kind == STOP]
    assert len(stops) == 1
    np.testing.assert_allclose(stops[0].line, [[90.0, 1.75], [90.0, -1.75]])


# -- both views agree --------------------------------------------------------------------------

SOURCES = ["straight", "two_way_unknown", *[p.stem for p in SHARED_SCENARIOS]]


def _network(source: str, tmp_path) -> LaneletNetwork:
    if source == "two_way_unknown":  # no markings in the file: the default rule decides
        return _two_lanes(two_way=True)
    if source == "straight":
        path = write_straight_road(tmp_path / "road.xml", lanes=3)
    else:
        path = next(p for p in SHARED_SCENARIOS if p.stem == source)
    return load_episodes(path)[0][0].scenario.lanelet_network


def _coverage(net: LaneletNetwork, paint: list[shapely.Geometry]) -> np.ndarray:
    """Per lanelet bound (every lanelet, both sides): share of points 0.5 m apart near paint."""
    tree = shapely.STRtree(paint)
    out = []
    for lan in net.lanelets:
        for side in ("left", "right"):
            line = np.asarray(getattr(lan, f"{side}_vertices"), dtype=float)[:, :2]
            s = arc_length(line)
            if s[-1] < 3.0:
                continue
            sv = np.arange(1.0, s[-1] - 1.0, 0.5)  # not the ends, where bounds meet
            pts = shapely.points(np.interp(sv, s, line[:, 0]), np.interp(sv, s, line[:, 1]))
            hit = tree.query(pts, predicate="dwithin", distance=0.3)[0]
            out.append(len(np.unique(hit)) / len(pts))
    return np.asarray(out)


@pytest.mark.parametrize("source", SOURCES)
def test_bev_and_fpv_paint_the_same_boundaries(source, tmp_path):
    """What each view actually builds: BEV hairlines and stop lines vs FPV marking triangles."""
    net = _network(source, tmp_path)
    bev = BevRenderer(net)
    lines = [
        bev._strokes.verts[a:b] for a, b in zip(bev._strokes.starts, bev._strokes.ends, strict=True)
    ]
    lines += [
        bev._stops.verts[a:b] for a, b in zip(bev._stops.starts, bev._stops.ends, strict=True)
    ]
    bev_paint = [shapely.LineString(p) for p in lines]
    fpv_paint = shapely.polygons(fpv.marking_triangles(fpv_strokes(net)))
    cb, cf = _coverage(net, bev_paint), _coverage(net, fpv_paint)
    assert (cb > 0.9).sum() >= 2  # at least the outer edges are painted
    worst = int(np.argmax(np.abs(cb - cf)))
    assert np.abs(cb - cf).max() < 0.03, f"bound {worst}: BEV {cb[worst]:.2f}, FPV {cf[worst]:.2f}"


def fpv_strokes(net: LaneletNetwork):
    """The strokes an ``FpvRenderer`` of ``net`` paints (it needs OpenGL; skipped without)."""
    try:
        fpv._context()
    except Exception as exc:  # pragma: no cover - machines without any OpenGL
        pytest.skip(f"no headless OpenGL context: {exc}")
    with fpv.FpvRenderer(net, seed=0) as r:
        return r.strokes


@pytest.mark.parametrize("source", SOURCES)
def test_both_renderers_hold_the_same_strokes(source, tmp_path):
    net = _network(source, tmp_path)
    a, b = BevRenderer(net).strokes, fpv_strokes(net)
    assert len(a) == len(b) > 0
    assert [s.kind for s in a] == [s.kind for s in b]
    assert all(np.array_equal(x.line, y.line) for x, y in zip(a, b, strict=True))
