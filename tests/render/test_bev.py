"""BEV renderer: geometry (ego-centred, heading-up), what is drawn, and the MPRenderer reference."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from commonroad.common.common_lanelet import StopLine
from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LineMarking
from commonroad.scenario.traffic_light import (
    TrafficLight,
    TrafficLightCycle,
    TrafficLightCycleElement,
    TrafficLightState,
)

from stylevla.render.bev import (
    BACKGROUND_COLOR,
    BEV_RADIUS_M,
    BEV_SIZE,
    CLASS_COLORS,
    EGO_COLOR,
    GOAL_ALPHA,
    GOAL_COLOR,
    MARKING_COLOR,
    ROAD_COLOR,
    TRAFFIC_LIGHT_COLORS,
    TRAIL_COLOR,
    BevRenderer,
    obstacle_class,
    render_bev,
    world_to_pixel,
)
from stylevla.render.scene import RenderScene, scene_from_state
from stylevla.scenarios.load import EgoState, GoalSpec, ObstacleTable, load_episodes

from ..conftest import SHARED_SCENARIOS, write_straight_road

MID = 0.5 * (BEV_SIZE - 1)
SCALE = BEV_SIZE / (2 * BEV_RADIUS_M)


def mask(img: np.ndarray, color: tuple[int, int, int], tol: int = 0) -> np.ndarray:
    return (np.abs(img.astype(int) - np.array(color)) <= tol).all(axis=-1)


def centroid(m: np.ndarray) -> np.ndarray:
    """(col, row) of the true pixels of a mask."""
    rows, cols = np.nonzero(m)
    assert len(rows), "colour not found"
    return np.array([cols.mean(), rows.mean()])


def rot(heading: float, fwd: float, left: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    return np.array([c * fwd - s * left, s * fwd + c * left])


@pytest.fixture(scope="module")
def roads(tmp_path_factory):
    """Straight two-lane test roads by heading, loaded as episodes (cached per heading)."""
    cache: dict[float, object] = {}
    base = tmp_path_factory.mktemp("bev_roads")

    def get(heading: float = 0.0):
        if heading not in cache:
            path = write_straight_road(base / f"road_{len(cache)}.xml", heading=heading)
            cache[heading] = load_episodes(path)[0][0]
        return cache[heading]

    return get


@pytest.fixture(scope="module")
def synthetic_set(tmp_path_factory):
    """The first six synthetic scenarios of seed 0 (between them every obstacle class)."""
    from stylevla.scenarios.synth import write_synthetic

    paths = write_synthetic(6, 0, tmp_path_factory.mktemp("bev_synth"))
    return [load_episodes(path)[0][0] for path in paths]


@pytest.fixture(scope="module")
def synthetic(synthetic_set):
    """The first synthetic scenario (a straight road with traffic)."""
    return synthetic_set[0]


def ego_at(episode, fwd: float, step: int = 0, v: float = 10.0) -> EgoState:
    """Ego ``fwd`` metres along the test road from its initial position, same heading."""
    e = episode.initial
    x, y = e.xy + rot(e.heading, fwd, 0.0)
    return EgoState(step, float(x), float(y), e.heading, v)


def with_obstacle(scene: RenderScene, k: int, xy: np.ndarray, heading: float) -> RenderScene:
    """A copy of ``scene`` whose obstacle row ``k`` stands at ``xy`` at the scene's time step."""
    tab = scene.obstacles
    x, y, h = tab.x.copy(), tab.y.copy(), tab.heading.copy()
    t = scene.time_step
    x[k, t], y[k, t], h[k, t] = xy[0], xy[1], heading
    tab2 = dataclasses.replace(tab, x=x, y=y, heading=h)
    return dataclasses.replace(scene, obstacles=tab2)


def empty_table(n_steps: int = 10) -> ObstacleTable:
    z = np.zeros((0, n_steps))
    e = np.zeros(0)
    return ObstacleTable(np.zeros(0, dtype=np.int64), [], e, e, np.zeros(0, bool), z, z, z, z)


def bare_scene(net: LaneletNetwork, ego: EgoState, obstacles: ObstacleTable | None = None):
    goal = GoalSpec("route_end", np.zeros(2), None, None, None)
    return RenderScene(
        "test", net, obstacles or empty_table(), ego.time_step, ego, ego.xy[None], goal, 0
    )


# -- geometry ---------------------------------------------------------------------------------


def test_world_to_pixel_ego_centre_heading_up():
    for heading in (0.0, 0.7, math.pi / 2, math.pi, -math.pi, -2.0):
        ego = np.array([120.0, -40.0])
        pts = np.array([ego, ego + rot(heading, 10, 0), ego + rot(heading, 0, 10)])
        p = world_to_pixel(pts, ego, heading, BEV_SIZE, BEV_RADIUS_M)
        np.testing.assert_allclose(p[0], [MID, MID], atol=1e-9)
        np.testing.assert_allclose(p[1], [MID, MID - 10 * SCALE], atol=1e-9)  # ahead: up
        np.testing.assert_allclose(p[2], [MID - 10 * SCALE, MID], atol=1e-9)  # left: left


def test_shape_dtype_deterministic_and_size(roads):
    ep = roads(0.0)
    scene = scene_from_state(ep, ego_at(ep, 40.0))
    a, b = render_bev(scene), render_bev(scene)
    assert a.shape == (BEV_SIZE, BEV_SIZE, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert np.array_equal(a, BevRenderer(scene.lanelet_network).render(scene))
    small = render_bev(scene, size=224)
    assert small.shape == (224, 224, 3)
    assert mask(small[111:113, 111:113], EGO_COLOR).all()
    with pytest.raises(ValueError, match="backend"):
        render_bev(scene, backend="nope")


@pytest.mark.parametrize("path", SHARED_SCENARIOS, ids=lambda p: p.stem)
def test_ego_colour_at_centre_real_scenarios(path):
    ep = load_episodes(path)[0][0]
    img = render_bev(scene_from_state(ep, ep.initial))
    c = BEV_SIZE // 2
    assert mask(img[c - 2 : c + 2, c - 2 : c + 2], EGO_COLOR).all()
    area = 4.508 * 1.61 * SCALE**2  # the exact colour: all but the outline and AA fringe
    assert 0.55 * area < mask(img, EGO_COLOR).sum() < area


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, math.pi, -math.pi, -math.pi / 2, 2.3])
def test_obstacle_ahead_is_up_and_left_is_left(roads, heading):
    ep = roads(heading)
    state = ego_at(ep, 40.0)
    scene = scene_from_state(ep, state)
    car = CLASS_COLORS["car"]
    ahead = state.xy + rot(heading, 10.0, 0.0)
    img = render_bev(with_obstacle(scene, 0, ahead, heading))
    c_ahead = centroid(mask(img, car))
    assert c_ahead[1] < MID - 8 * SCALE  # clearly above the centre
    assert abs(c_ahead[0] - MID) < 2
    np.testing.assert_allclose(c_ahead, world_to_pixel(ahead, state.xy, heading)[0], atol=1.0)
    left = state.xy + rot(heading, 10.0, 3.5)
    img_l = render_bev(with_obstacle(scene, 0, left, heading))
    c_left = centroid(mask(img_l, car))
    assert c_left[0] < c_ahead[0] - 3.0 * SCALE  # moved left by ~3.5 m
    assert abs(c_left[1] - c_ahead[1]) < 2
    # the road runs straight up the image: its columns are the same in every row
    ground = mask(img, BACKGROUND_COLOR)
    for row in (20, 400):
        cols = np.nonzero(~ground[row])[0]  # road and its edge lines, centred on the edges
        assert cols.min() == pytest.approx(MID - 5.25 * SCALE, abs=2.5)  # left edge (2 lanes)
        assert cols.max() == pytest.approx(MID + 1.75 * SCALE, abs=2.5)  # right edge


# -- map --------------------------------------------------------------------------------------


def test_road_surface_on_test_road(roads):
    ep = roads(0.0)
    img = render_bev(scene_from_state(ep, ego_at(ep, 40.0)))
    road = mask(img, ROAD_COLOR)
    bg = mask(img, BACKGROUND_COLOR)
    inner = road[:, int(MID - 5.0 * SCALE) : int(MID + 1.5 * SCALE)]
    assert inner.mean() > 0.75  # the rest: markings, chevrons, ego
    off = np.hstack([road[:, : int(MID - 6 * SCALE)], road[:, int(MID + 2.5 * SCALE) :]])
    assert not off.any()
    assert np.hstack([bg[:, : int(MID - 6 * SCALE)], bg[:, int(MID + 2.5 * SCALE) :]]).all()


@pytest.mark.parametrize("which", ["USA_US101", "synthetic"])
def test_road_surface_matches_lanelets(which, synthetic):
    if which == "synthetic":
        ep = synthetic
    else:
        ep = load_episodes(next(p for p in SHARED_SCENARIOS if which in p.stem))[0][0]
    scene = scene_from_state(ep, ep.initial)
    img = render_bev(scene)
    # pixel centres back to world coordinates (inverse of world_to_pixel)
    g = np.arange(2, BEV_SIZE, 5, dtype=float)
    cc, rr = np.meshgrid(g, g)
    fwd, left = (MID - rr.ravel()) / SCALE, (MID - cc.ravel()) / SCALE
    c, s = math.cos(ep.initial.heading), math.sin(ep.initial.heading)
    wx = ep.initial.x + c * fwd - s * left
    wy = ep.initial.y + s * fwd + c * left
    lanes = shapely.unary_union(
        [lan.polygon.shapely_object for lan in ep.scenario.lanelet_network.lanelets]
    )
    pts = shapely.points(wx, wy)
    inside = shapely.contains(lanes.buffer(-0.4), pts)
    outside = ~shapely.contains(lanes.buffer(0.4), pts)
    px = img[rr.ravel().astype(int), cc.ravel().astype(int)]
    is_bg = mask(px[:, None], BACKGROUND_COLOR)[:, 0]
    is_road = mask(px[:, None], ROAD_COLOR)[:, 0]
    assert inside.sum() > 100 and outside.sum() > 100
    assert is_bg[inside].mean() < 0.01
    assert is_road[inside].mean() > 0.5  # not road colour: markings, vehicles, goal tint
    assert is_road[outside].mean() < 0.01


def _straight_net(left_marking, right_marking, mid_marking, two_way=False) -> LaneletNetwork:
    xs = np.linspace(-100.0, 100.0, 21)

    def lane(lid, right, left, ml, mr, **kw):
        vs = [
            np.column_stack([xs, np.full_like(xs, y)]) for y in (left, 0.5 * (left + right), right)
        ]
        if kw.pop("reverse", False):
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

    if two_way:
        a = lane(
            1,
            -1.75,
            1.75,
            mid_marking,
            right_marking,
            adjacent_left=2,
            adjacent_left_same_direction=False,
        )
        b = lane(
            2,
            1.75,
            5.25,
            mid_marking,
            left_marking,
            adjacent_left=1,
            adjacent_left_same_direction=False,
            reverse=True,
        )
    else:
        a = lane(
            1,
            -1.75,
            1.75,
            mid_marking,
            right_marking,
            adjacent_left=2,
            adjacent_left_same_direction=True,
        )
        b = lane(
            2,
            1.75,
            5.25,
            left_marking,
            mid_marking,
            adjacent_right=1,
            adjacent_right_same_direction=True,
        )
    return LaneletNetwork.create_from_lanelet_list([a, b])


def _bright_fraction(img: np.ndarray, lateral: float, rows=slice(0, 160)) -> float:
    """Share of rows (ahead of the ego) whose pixel on the line ``lateral`` m left is bright."""
    col = round(MID - lateral * SCALE)
    return float((img[rows, col].astype(int).min(axis=-1) > 200).mean())


@pytest.mark.parametrize("two_way", [False, True])
def test_markings_unknown_defaults_and_explicit(two_way):
    ego = EgoState(0, 0.0, 0.0, 0.0, 10.0)
    u = LineMarking.UNKNOWN
    img = BevRenderer(_straight_net(u, u, u, two_way)).render(
        bare_scene(_straight_net(u, u, u, two_way), ego)
    )
    assert _bright_fraction(img, -1.75) > 0.95  # outer edges solid
    assert _bright_fraction(img, 5.25) > 0.95
    mid = _bright_fraction(img, 1.75)
    if two_way:
        assert mid > 0.95  # opposite directions: solid
    else:
        assert 0.2 < mid < 0.6  # same direction: dashed (3 m dash, 5 m gap)
    net = _straight_net(LineMarking.NO_MARKING, LineMarking.SOLID, LineMarking.DASHED)
    img = render_bev(bare_scene(net, ego))
    assert _bright_fraction(img, 5.25) == 0.0
    assert _bright_fraction(img, -1.75) > 0.95
    assert 0.2 < _bright_fraction(img, 1.75) < 0.6
    assert mask(img, MARKING_COLOR, tol=30).any()


def test_direction_chevrons_point_along_lanes():
    net = _straight_net(LineMarking.SOLID, LineMarking.SOLID, LineMarking.DASHED, two_way=True)
    r = BevRenderer(net)
    ego = EgoState(0, 0.0, 0.0, 0.0, 10.0)
    b = r._arrows
    ups = downs = 0
    for k in range(len(b)):
        wing, tip, _ = world_to_pixel(b.verts[b.starts[k] : b.ends[k]], ego.xy, ego.heading)
        if abs(tip[1] - MID) > 25 * SCALE:
            continue
        if tip[0] > MID - 1.75 * SCALE:  # the ego's lane: driving up the image
            assert tip[1] < wing[1]
            ups += 1
        else:  # the opposite lane, left of it: driving down
            assert tip[1] > wing[1]
            downs += 1
    assert ups >= 3 and downs >= 3
    img = r.render(bare_scene(net, ego))
    assert np.count_nonzero(np.abs(img.astype(int) - ROAD_COLOR).sum(axis=-1) < 150) > 0


def test_stop_line_and_traffic_light_states():
    xs = np.linspace(-50.0, 10.0, 7)
    vs = [np.column_stack([xs, np.full_like(xs, y)]) for y in (1.75, 0.0, -1.75)]
    stop = StopLine(np.array([10.0, 1.75]), np.array([10.0, -1.75]), LineMarking.SOLID)
    lan = Lanelet(*vs, 1, stop_line=stop, line_marking_left_vertices=LineMarking.SOLID,
                  line_marking_right_vertices=LineMarking.SOLID)  # fmt: skip
    net = LaneletNetwork.create_from_lanelet_list([lan])
    cycle = TrafficLightCycle(
        [
            TrafficLightCycleElement(TrafficLightState.RED, 20),
            TrafficLightCycleElement(TrafficLightState.GREEN, 20),
        ]
    )
    net.add_traffic_light(TrafficLight(7, np.array([11.0, -3.0]), cycle), {1})
    r = BevRenderer(net)
    red, green = TRAFFIC_LIGHT_COLORS["red"], TRAFFIC_LIGHT_COLORS["green"]
    img_red = r.render(bare_scene(net, EgoState(5, -5.0, 0.0, 0.0, 5.0)))
    img_green = r.render(bare_scene(net, EgoState(25, -5.0, 0.0, 0.0, 5.0)))
    assert mask(img_red, red).sum() > 50 and not mask(img_red, green).any()
    assert mask(img_green, green).sum() > 50 and not mask(img_green, red).any()
    # the bar lies across the lane end, 15 m ahead
    lane = np.abs(np.arange(BEV_SIZE) - MID)[None, :] < 1.5 * SCALE  # not the light's disc
    row = centroid(mask(img_red, red) & lane)[1]
    assert row == pytest.approx(MID - 15 * SCALE, abs=3)


# -- dynamic content --------------------------------------------------------------------------


def test_class_colours_for_every_class_present(synthetic_set):
    t = 0
    classes: dict[str, tuple] = {}
    for episode in synthetic_set:
        tab = episode.obstacles
        for k in tab.present(t):
            classes.setdefault(obstacle_class(tab.types[k], bool(tab.static[k])), (episode, k))
    assert {"car", "truck", "bus", "bicycle", "pedestrian", "static"} <= set(classes)
    for cls, (episode, k) in classes.items():
        tab = episode.obstacles
        # put the ego 12 m beside the obstacle, so nothing else of the scene decides the test
        pos = np.array([tab.x[k, t], tab.y[k, t]])
        h = float(tab.heading[k, t])
        ego = EgoState(t, *(pos + rot(h, 0.0, 12.0)), h, 5.0)
        img = render_bev(scene_from_state(episode, ego))
        m = mask(img, CLASS_COLORS[cls])
        # the exact colour fills the inside of the outline: a good part of the footprint
        area = (math.pi / 4 if cls == "pedestrian" else 1.0) * tab.length[k] * tab.width[k]
        need = max(3, 0.25 * area * SCALE**2)
        e = world_to_pixel(pos, ego.xy, h)[0].astype(int)
        assert m[e[1] - 30 : e[1] + 30, e[0] - 30 : e[0] + 30].sum() >= need, cls


def test_goal_region_drawn_semi_transparent(roads):
    ep = roads(0.0)  # goal: 20 × 3.5 m rectangle centred 40 m before the road's end
    g = ep.goal.region.centroid
    ego = EgoState(0, g.x - 15.0, g.y, 0.0, 10.0)
    scene = scene_from_state(ep, ego)
    img = render_bev(scene)
    no_goal = render_bev(
        dataclasses.replace(scene, goal=dataclasses.replace(scene.goal, region=None))
    )
    p = world_to_pixel(np.array([g.x + 3.0, g.y - 0.9]), ego.xy, 0.0)[0].round().astype(int)
    assert tuple(no_goal[p[1], p[0]]) == ROAD_COLOR
    expect = GOAL_ALPHA * np.array(GOAL_COLOR) + (1 - GOAL_ALPHA) * np.array(ROAD_COLOR)
    np.testing.assert_allclose(img[p[1], p[0]], expect, atol=2)
    changed = (img != no_goal).any(axis=-1)
    assert changed.sum() == pytest.approx(20 * 3.5 * SCALE**2, rel=0.15)
    # holes stay untinted
    holed = shapely.Polygon(
        [(g.x - 10, -5), (g.x + 10, -5), (g.x + 10, 5), (g.x - 10, 5)],
        [[(g.x - 2, -1), (g.x + 2, -1), (g.x + 2, 1), (g.x - 2, 1)]],
    )
    img_h = render_bev(
        dataclasses.replace(scene, goal=dataclasses.replace(scene.goal, region=holed))
    )
    q = world_to_pixel(np.array([g.x, 0.5]), ego.xy, 0.0)[0].round().astype(int)
    assert tuple(img_h[q[1], q[0]]) == tuple(no_goal[q[1], q[0]])
    assert tuple(img_h[q[1] - int(4 * SCALE), q[0]]) != tuple(no_goal[q[1] - int(4 * SCALE), q[0]])


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, -math.pi])
def test_past_trail_behind_ego(roads, heading):
    ep = roads(heading)
    ego = ego_at(ep, 100.0, v=10.0)  # the test road's lead car is 65 m behind
    past = np.array([ego.xy + rot(heading, -1.0 * k, 0.0) for k in range(5, -1, -1)])
    img = render_bev(scene_from_state(ep, ego, past))
    trail = mask(img, TRAIL_COLOR, tol=30)
    rows, cols = np.nonzero(trail)
    assert len(rows) > 20
    assert rows.min() > MID + 2.0 * SCALE  # below the ego's rear
    assert rows.max() == pytest.approx(MID + 5.0 * SCALE, abs=4)  # 5 m back
    assert np.abs(cols - MID).max() < 4
    assert not mask(render_bev(scene_from_state(ep, ego)), TRAIL_COLOR, tol=30).any()


def test_static_polygon_obstacle(roads):
    ep = roads(0.0)
    ego = ego_at(ep, 40.0)
    scene = scene_from_state(ep, ego)
    tab = scene.obstacles
    tri = ego.xy + np.array([(8.0, -4.0), (14.0, -4.0), (11.0, -10.0)])
    oid = 999
    n = tab.n_steps
    tab2 = ObstacleTable(
        np.append(tab.ids, oid), [*tab.types, "constructionZone"], np.append(tab.length, 6.0),
        np.append(tab.width, 6.0), np.append(tab.static, True),
        np.vstack([tab.x, np.full(n, tri[:, 0].mean())]), np.vstack([tab.y, np.full(n, tri[:, 1].mean())]),
        np.vstack([tab.heading, np.zeros(n)]), np.vstack([tab.v, np.zeros(n)]), {oid: tri},
    )  # fmt: skip
    img = render_bev(dataclasses.replace(scene, obstacles=tab2))
    m = mask(img, CLASS_COLORS["static"])
    assert m.sum() == pytest.approx(0.5 * 6 * 6 * SCALE**2, rel=0.2)
    np.testing.assert_allclose(
        centroid(m), world_to_pixel(tri.mean(axis=0), ego.xy, 0.0)[0], atol=1.5
    )


# -- reference backend ------------------------------------------------------------------------


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, -math.pi, 2.3])
def test_mprenderer_backend_agrees_on_layout(roads, heading):
    ep = roads(heading)
    state = ego_at(ep, 40.0)
    ahead = state.xy + rot(heading, 10.0, 3.5)
    scene = with_obstacle(scene_from_state(ep, state), 0, ahead, heading)
    ref = render_bev(scene, backend="mprenderer")
    assert ref.shape == (BEV_SIZE, BEV_SIZE, 3) and ref.dtype == np.uint8
    assert (ref.astype(int).sum(axis=-1) < 3 * 250).mean() > 0.05  # not just background
    assert len(np.unique(ref.reshape(-1, 3), axis=0)) > 5
    assert mask(ref[222:226, 222:226], EGO_COLOR, tol=40).all()  # ego at the centre
    native = render_bev(scene)
    c_ref = centroid(mask(ref, CLASS_COLORS["car"], tol=30))
    np.testing.assert_allclose(c_ref, centroid(mask(native, CLASS_COLORS["car"])), atol=3)


def test_mprenderer_real_scene():
    ep = load_episodes(SHARED_SCENARIOS[0])[0][0]
    ref = render_bev(scene_from_state(ep, ep.initial), size=224, backend="mprenderer")
    assert ref.shape == (224, 224, 3)
    assert (ref.astype(int).sum(axis=-1) < 3 * 250).mean() > 0.05
