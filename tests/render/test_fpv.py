"""Native FPV renderer: camera model, scene content, trees off the road, determinism, real scenes."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from stylevla.render import fpv
from stylevla.render.fpv import (
    OBSTACLE_CLASSES,
    CameraConfig,
    FpvRenderer,
    place_trees,
    project_points,
)
from stylevla.render.scene import RenderScene, scene_from_state
from stylevla.scenarios.load import EgoState, GoalSpec, ObstacleTable, load_episodes

from ..conftest import SHARED_SCENARIOS, write_straight_road
from .test_markings import _two_lanes

SHARED_DIR = Path("/work/shared/scenarios")
REAL_FILES = sorted(SHARED_DIR.glob("*.xml")) if SHARED_DIR.is_dir() else SHARED_SCENARIOS
CAM = CameraConfig()
CAR_RGB = np.asarray(OBSTACLE_CLASSES["car"][2])


@pytest.fixture(scope="module", autouse=True)
def _gl_context():
    try:
        fpv._context()
    except Exception as exc:  # pragma: no cover - machines without any OpenGL
        pytest.skip(f"no headless OpenGL context: {exc}")


@pytest.fixture(scope="module")
def roads(tmp_path_factory):
    """Straight test roads along heading 0 and 0.7 rad: episode and renderer of each."""
    out = {}
    for heading in (0.0, 0.7):
        path = write_straight_road(tmp_path_factory.mktemp("fpv") / "road.xml", heading=heading)
        ep = load_episodes(path)[0][0]
        out[heading] = (ep, FpvRenderer(ep.scenario.lanelet_network, seed=3))
    yield out
    for _, r in out.values():
        r.release()


def _place_lead(ep, dx: float, dy: float):
    """A scene whose lead car stands ``dx`` m ahead of and ``dy`` m left of the ego (ego frame)."""
    ego = ep.initial
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    x, y = ego.x + c * dx - s * dy, ego.y + s * dx + c * dy
    obs = ep.obstacles
    table = dataclasses.replace(obs, x=obs.x.copy(), y=obs.y.copy(), heading=obs.heading.copy())
    t = ego.time_step
    table.x[0, t], table.y[0, t], table.heading[0, t] = x, y, ego.heading
    scene = dataclasses.replace(scene_from_state(ep, ego), obstacles=table)
    return scene, np.array([x, y])


def _class_mask(img: np.ndarray, rgb: np.ndarray, cos_min: float = 0.995) -> np.ndarray:
    """Pixels whose colour is ``rgb`` under some lighting factor (same direction in RGB space)."""
    v = img.astype(float)
    n = np.linalg.norm(v, axis=2)
    cos = (v @ (rgb / np.linalg.norm(rgb))) / np.maximum(n, 1e-9)
    return (cos > cos_min) & (n > 40)


def _box_corners(xy, heading, length, width, z0, z1) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    out = []
    for lx in (-0.5, 0.5):
        for ly in (-0.5, 0.5):
            for z in (z0, z1):
                px, py = lx * length, ly * width
                out.append([xy[0] + c * px - s * py, xy[1] + s * px + c * py, z])
    return np.asarray(out)


def test_sky_on_top_ground_and_road_below(roads):
    ep, r = roads[0.0]
    img = r.render(scene_from_state(ep, ep.initial))
    assert img.shape == (CAM.height, CAM.width, 3) and img.dtype == np.uint8
    top = img[:10].reshape(-1, 3).astype(int).mean(axis=0)
    assert top[2] > top[0] + 60 and top[2] > top[1] + 30  # blue sky
    bottom = img[-10:].reshape(-1, 3).astype(int)
    assert (bottom[:, 2] - bottom[:, 0] < 25).all()  # road grey or grass, never sky


def test_road_surface_visible_ahead(roads):
    ep, r = roads[0.0]
    img = r.render(scene_from_state(ep, ep.initial)).astype(int)
    patch = img[-30:-5, CAM.width // 2 - 20 : CAM.width // 2 + 20].reshape(-1, 3)
    asphalt = np.asarray(fpv.ASPHALT) * 255
    assert (patch.max(axis=1) - patch.min(axis=1) < 20).all()  # grey
    assert np.all(np.abs(patch.mean(axis=0) - asphalt * 0.885) < 20)
    # grass right of the road (the ego drives in the right lane): green dominates
    corner = img[-10:, -15:].reshape(-1, 3).mean(axis=0)
    assert corner[1] > corner[0] + 20 and corner[1] > corner[2] + 20


@pytest.mark.parametrize("two_way", [False, True])
def test_unknown_markings_painted_by_the_shared_rule(two_way):
    """The line between two lanes the file leaves unmarked: dashed (same way), solid (two-way)."""
    net = _two_lanes(two_way)  # lanelet 1 at y -1.75..1.75 driving +x, lanelet 2 on its left
    ego = EgoState(0, -60.0, 0.0, 0.0, 10.0)
    z = np.zeros((0, 1))
    empty = ObstacleTable(np.zeros(0, np.int64), [], z[:, 0], z[:, 0], z[:, 0] > 0, z, z, z, z)
    goal = GoalSpec("route_end", np.zeros(2), None, None, None)
    scene = RenderScene("t", net, empty, 0, ego, ego.xy[None], goal, 0)
    with FpvRenderer(net, seed=0) as r:
        img = r.render(scene).astype(int)
    xs = np.arange(-54.0, -30.0, 0.25)  # 6..30 m ahead of the ego
    bright = []
    for y in (1.75, -1.75):  # the shared line, the outer edge
        uv = project_points(np.column_stack([xs, np.full_like(xs, y)]), ego, CAM)
        cols, rows = uv[:, 0].astype(int), uv[:, 1].astype(int)
        near = np.stack([img[rows, cols + d].min(axis=1) for d in (-1, 0, 1)]).max(axis=0)
        bright.append(float((near > 150).mean()))
    assert bright[1] > 0.95  # outer edge: solid
    if two_way:
        assert bright[0] > 0.95
    else:
        assert 0.2 < bright[0] < 0.6  # 3 m dashes every 8 m


@pytest.mark.parametrize("heading", [0.0, 0.7])
def test_obstacle_ahead_in_lower_middle_moves_left(roads, heading):
    ep, r = roads[heading]
    scene, centre = _place_lead(ep, 10.0, 0.0)
    img = r.render(scene)
    # its centre 0.4 m above the ground: the line of sight meets the body on the rear face
    col, row = project_points(np.array([[*centre, 0.4]]), ep.initial, CAM)[0]
    assert abs(col - CAM.width / 2) < 0.05 * CAM.width
    assert CAM.height / 2 < row < CAM.height
    win = img[int(row) - 8 : int(row) + 8, int(col) - 8 : int(col) + 8]
    assert _class_mask(win, CAR_RGB).mean() > 0.9  # its class colour around the projected point
    mask = _class_mask(img, CAR_RGB)
    mask[: CAM.height // 2 - 20] = False  # only the near car (the far-away view is empty anyway)
    col_centre = np.flatnonzero(mask.any(axis=0)).mean()

    scene_left, centre_left = _place_lead(ep, 10.0, 3.5)
    img_left = r.render(scene_left)
    mask_left = _class_mask(img_left, CAR_RGB)
    mask_left[: CAM.height // 2 - 20] = False
    col_left = np.flatnonzero(mask_left.any(axis=0)).mean()
    proj_left = project_points(np.array([[*centre_left, 0.4]]), ep.initial, CAM)[0, 0]
    assert col_left < col_centre - 100
    assert proj_left < col - 100


@pytest.mark.parametrize("heading", [0.0, 0.7])
def test_project_points_agrees_with_drawing(roads, heading):
    ep, r = roads[heading]
    scene, centre = _place_lead(ep, 12.0, 1.5)
    img = r.render(scene)
    h = OBSTACLE_CLASSES["car"][1]
    # the body-coloured part of the car mesh spans the full footprint from 0.16 h up to h
    corners = _box_corners(centre, ep.initial.heading, 4.5, 1.8, 0.16 * h, h)
    uv = project_points(corners, ep.initial, CAM)
    mask = _class_mask(img, CAR_RGB)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    drawn = np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1])
    projected = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
    assert np.all(np.abs(drawn - projected) < 3.0), (drawn, projected)
    # ground points: the solid right road edge (1.75 m right of the lane centre) is drawn white
    ego = ep.initial
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    dx = np.linspace(6.0, 16.0, 6)
    edge = np.column_stack([ego.x + c * dx + s * 1.75, ego.y + s * dx - c * 1.75])
    for u, v in project_points(edge, ego, CAM):
        assert img[int(v), int(u)].min() > 170, (u, v, img[int(v), int(u)])


def test_project_points_behind_camera_is_nan():
    ego = EgoState(0, 10.0, 5.0, 0.3, 5.0)
    c, s = math.cos(0.3), math.sin(0.3)
    pts = np.array([[10.0 - 5 * c, 5.0 - 5 * s], [10.0 + 20 * c, 5.0 + 20 * s]])
    uv = project_points(pts, ego, CAM)
    assert np.isnan(uv[0]).all()
    assert np.isfinite(uv[1]).all()
    # a point straight ahead at camera height lies on the horizon row, centre column
    far = np.array([[10.0 + 1000 * c, 5.0 + 1000 * s, CAM.height_m]])
    col, row = project_points(far, ego, CAM)[0]
    fy = 1.0 / math.tan(math.radians(CAM.hfov_deg / 2)) * CAM.width / CAM.height
    assert col == pytest.approx(CAM.width / 2, abs=1e-6)
    assert row == pytest.approx(CAM.height / 2 * (1 - fy * math.tan(math.radians(5.0))), abs=0.1)


def _lanelet_union(network) -> shapely.Geometry:
    return shapely.unary_union(
        [shapely.make_valid(la.polygon.shapely_object) for la in network.lanelets]
    )


@pytest.mark.parametrize("which", ["straight", *[p.name for p in REAL_FILES]])
def test_trees_stand_off_the_road(roads, which):
    if which == "straight":
        network = roads[0.0][0].scenario.lanelet_network
    else:
        network = load_episodes(SHARED_DIR / which)[0][0].scenario.lanelet_network
    trees = place_trees(network, seed=11)
    assert len(trees) > 20
    union = _lanelet_union(network)
    pts = shapely.points(trees[:, :2])
    assert not shapely.intersects(union, pts).any()
    dist = shapely.distance(union, pts)
    assert dist.min() >= 4.0 - 0.05 and dist.max() <= 18.0 + 0.05
    # crowns (radius <= 0.3 x height) never reach over the road either
    assert (dist - 0.3 * trees[:, 2] > 0.0).all()


def test_trees_deterministic_and_seed_dependent(roads):
    network = roads[0.0][0].scenario.lanelet_network
    a = place_trees(network, seed=5)
    fpv._TREE_CACHE.clear()
    b = place_trees(network, seed=5)
    assert np.array_equal(a, b)
    c = place_trees(network, seed=6)
    assert not (a.shape == c.shape and np.allclose(a, c))


def test_render_deterministic_and_seed_changes_trees(roads):
    ep, r = roads[0.0]
    scene = scene_from_state(ep, ep.initial)
    first = r.render(scene)
    assert r.render(scene).tobytes() == first.tobytes()
    other = FpvRenderer(ep.scenario.lanelet_network, seed=3)
    try:
        assert other.render(scene).tobytes() == first.tobytes()
    finally:
        other.release()
    reseeded = FpvRenderer(ep.scenario.lanelet_network, seed=4)
    try:
        assert reseeded.render(scene).tobytes() != first.tobytes()
    finally:
        reseeded.release()


def _check_frame(img: np.ndarray) -> None:
    assert img.shape == (CAM.height, CAM.width, 3) and img.dtype == np.uint8
    top = img[:5].reshape(-1, 3).astype(int).mean(axis=0)
    assert top[2] > top[0] + 40  # sky
    assert img.reshape(-1, 3).std(axis=0).min() > 10  # not a blank frame


@pytest.mark.parametrize("path", REAL_FILES, ids=lambda p: p.stem)
def test_renders_shared_scenarios(path):
    ep = load_episodes(path)[0][0]
    with FpvRenderer(ep.scenario.lanelet_network, seed=1) as r:
        last = min(ep.last_step, ep.obstacles.n_steps - 1)
        for step in (ep.initial.time_step, last):
            # follow the ego's reference path a little to see other places of the map
            k = min(len(ep.reference_path) - 2, (step - ep.initial.time_step) // 2)
            p, q = ep.reference_path[k], ep.reference_path[k + 1]
            ego = EgoState(step, float(p[0]), float(p[1]), math.atan2(*(q - p)[::-1]), 10.0)
            _check_frame(r.render(scene_from_state(ep, ego)))


def test_renders_synthetic_scenarios(tmp_path):
    from stylevla.scenarios.synth import write_synthetic

    for path in write_synthetic(5, 0, tmp_path):
        ep = load_episodes(path)[0][0]
        with FpvRenderer(ep.scenario.lanelet_network, seed=2) as r:
            _check_frame(r.render(scene_from_state(ep, ep.initial)))


def test_culling_drops_nothing_visible():
    """Drawing every tile of a km-long map gives the same frame as drawing the culled set."""
    path = next((p for p in REAL_FILES if "A9" in p.name), REAL_FILES[0])
    ep = load_episodes(path)[0][0]
    with FpvRenderer(ep.scenario.lanelet_network, seed=1) as r:
        scene = scene_from_state(ep, ep.initial)
        culled = r.render(scene)
        cam_xy = fpv._camera_pose(ep.initial, CAM)[0][:2] - r.origin
        visible = r._visible_tiles(cam_xy, ep.initial.heading)
        assert 0 < visible.sum() < len(visible)  # it does cull on this map
        r._visible_tiles = lambda *_: np.ones(len(visible), dtype=bool)
        assert r.render(scene).tobytes() == culled.tobytes()
