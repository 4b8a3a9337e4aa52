"""Tests of the occlusion model: sensor model, phantoms, phantom risk, visibility seeking.

All scenes are real shapely geometry in one Cartesian frame; nothing is mocked.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely import affinity

from stylevla.planner.occlusion import (
    OcclusionConfig,
    OcclusionModel,
    Phantom,
    SensorConfig,
)

DT = 0.1
T = np.arange(31) * DT  # 3 s horizon, 31 samples
ROUTE = np.stack([np.linspace(0.0, 80.0, 81), np.zeros(81)], axis=1)  # straight, along +x
EGO = np.array([0.0, 0.0])
EGO_RIGHT = np.array([0.0, -1.5])  # in the right lane of a two-lane street
#: driving lane y ∈ [-2.7, 4] plus a parking strip y ∈ [-6, -2.7] on the right
STREET = shapely.box(-10.0, -6.0, 90.0, 4.0)
PARKED_CAR = shapely.box(15.0, -4.5, 19.5, -2.7)


def _straight(v0: float, y: float | np.ndarray = 0.0, decel: float = 0.0):
    """A candidate along the route: (xy (T,2), heading (T,), v (T,)); stops if decelerating."""
    v = np.maximum(v0 - decel * T, 0.0)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * DT)])
    y = np.broadcast_to(np.asarray(y, dtype=float), x.shape)
    heading = np.arctan2(np.gradient(y), np.maximum(np.gradient(x), 1e-6))
    return np.stack([x, y], axis=-1), heading, v


def _stack(*cands):
    xy, hd, v = zip(*cands, strict=True)
    return np.stack(xy), np.stack(hd), np.stack(v)


@pytest.fixture(scope="module")
def parked() -> OcclusionModel:
    return OcclusionModel.from_scene(EGO, [PARKED_CAR], STREET, ROUTE)


# ---------------------------------------------------------------------- no occlusion
def test_no_obstacles_means_no_occlusion_no_phantoms_zero_costs():
    m = OcclusionModel.from_scene(EGO, [], STREET, ROUTE)
    assert m.occluded.is_empty
    assert m.phantoms == []
    # the visible area is the whole sensor disk (64-gon of radius 50 m)
    assert m.visible.area == pytest.approx(math.pi * 50.0**2, rel=0.01)
    xy, hd, v = _stack(_straight(10.0), _straight(5.0, 1.0), _straight(0.0))
    np.testing.assert_array_equal(m.phantom_risk(xy, hd, v, DT), np.zeros(3))
    np.testing.assert_array_equal(m.visibility_seeking(xy[:, -1]), np.zeros(3))


def test_obstacles_off_the_road_and_out_of_range_occlude_no_road():
    far_car = shapely.box(70.0, -4.5, 74.5, -2.7)  # beyond the 50 m range
    building = shapely.box(10.0, 20.0, 30.0, 40.0)  # its shadow misses the street
    m = OcclusionModel.from_scene(EGO, [far_car, building], STREET, ROUTE)
    assert m.occluded.is_empty
    assert m.phantoms == []
    assert not m.visible.contains(shapely.Point(20.0, 45.0))  # but it does shadow the disk


# ---------------------------------------------------------------------- sensor model
def test_parked_car_occludes_the_strip_behind_it(parked: OcclusionModel):
    assert parked.occluded.area > 5.0
    assert parked.occluded.contains(shapely.Point(30.0, -5.0))  # behind the car, on the road
    assert not parked.visible.contains(shapely.Point(30.0, -5.0))
    assert parked.visible.contains(shapely.Point(30.0, 2.0))  # open lane ahead
    assert parked.visible.contains(shapely.Point(10.0, -5.0))  # strip in front of the car
    assert parked.occluded.within(STREET.buffer(1e-6))  # only road area counts
    assert len(parked.samples) > 20
    assert shapely.contains_xy(parked.occluded.buffer(1e-6), *parked.samples.T).all()


def test_shadow_tests_agree_with_the_visible_polygon():
    """The vectorised sample test (visibility seeking) and the polygon model agree."""
    road = shapely.box(-20.0, -20.0, 80.0, 20.0)
    obstacles = [
        PARKED_CAR,
        affinity.rotate(shapely.box(20.0, 2.0, 25.0, 4.0), 30.0),
        shapely.Polygon([(30.0, -6.0), (34.0, -2.0), (36.0, -9.0)]),
        shapely.Point(45.0, 5.0).buffer(2.0),
    ]
    sensor = SensorConfig(range_m=60.0)
    m = OcclusionModel.from_scene(EGO, obstacles, road, ROUTE, sensor)
    rng = np.random.default_rng(7)
    checked = 0
    for view in rng.uniform([-10.0, -15.0], [55.0, 15.0], size=(25, 2)):
        if any(o.buffer(0.2).contains(shapely.Point(view)) for o in obstacles):
            continue
        truth_poly = OcclusionModel.from_scene(view, obstacles, road, ROUTE, sensor).visible
        # samples well inside the range (the range circle is a 64-gon in the polygon model)
        # and not on a shadow edge
        pts = m.samples[np.linalg.norm(m.samples - view, axis=1) < 59.0]
        away = shapely.distance(truth_poly.boundary, shapely.points(pts)) > 1e-3
        truth = shapely.contains_xy(truth_poly, *pts[away].T)
        est = m.seen_mask(view[None])[0][np.linalg.norm(m.samples - view, axis=1) < 59.0][away]
        np.testing.assert_array_equal(est, truth)
        checked += len(truth)
    assert checked > 500


def test_limited_field_of_view_sees_a_sector():
    sensor = SensorConfig(fov_rad=math.pi / 2)
    m = OcclusionModel.from_scene(EGO, [], STREET, ROUTE, sensor)
    assert m.visible.area == pytest.approx(math.pi * 50.0**2 / 4, rel=0.02)
    assert m.visible.contains(shapely.Point(20.0, 0.0))
    assert not m.visible.contains(shapely.Point(-20.0, 0.0))


# ---------------------------------------------------------------------- phantoms
def test_parked_car_yields_a_pedestrian_stepping_out_toward_the_route(parked: OcclusionModel):
    peds = [p for p in parked.phantoms if p.kind == "pedestrian"]
    assert len(peds) >= 1
    p = peds[0]
    assert isinstance(p, Phantom)
    # just in front of the car's near (left-front) corner, hidden, not inside the car
    assert np.linalg.norm(p.position - np.array([19.5, -2.7])) < 1.5
    assert parked.occluded.contains(shapely.Point(p.position))
    assert not PARKED_CAR.contains(shapely.Point(p.position))
    # walking toward the route (+y) at pedestrian speed
    assert p.velocity[1] > 0.0
    assert np.linalg.norm(p.velocity) == pytest.approx(1.5)
    assert abs(p.velocity[0]) < 1e-6
    assert p.length <= 1.0 and p.width <= 1.0
    assert 15.0 < p.route_s < 25.0


def test_hidden_crossing_road_yields_a_vehicle_driving_toward_the_route():
    road = shapely.union_all(
        [shapely.box(-10.0, -4.0, 90.0, 4.0), shapely.box(30.0, -45.0, 38.0, 45.0)]
    )
    building = shapely.box(8.0, -40.0, 28.0, -6.0)  # hides the right arm of the crossing road
    m = OcclusionModel.from_scene(np.array([0.0, -2.0]), [building], road, ROUTE)
    cars = [p for p in m.phantoms if p.kind == "vehicle"]
    assert len(cars) == 1
    car = cars[0]
    assert 30.0 < car.position[0] < 38.0 and car.position[1] < -6.0
    assert car.velocity == pytest.approx(np.array([0.0, 8.0]))
    assert (car.length, car.width) == (4.5, 1.8)
    # the whole footprint is hidden
    footprint = affinity.rotate(
        shapely.box(-car.length / 2, -car.width / 2, car.length / 2, car.width / 2),
        math.atan2(car.velocity[1], car.velocity[0]),
        origin=(0, 0),
        use_radians=True,
    )
    assert affinity.translate(footprint, *car.position).within(m.occluded)


def test_phantoms_are_capped_and_ordered_along_the_route():
    cars = [shapely.box(8.0 + 7.0 * i, -4.8, 12.5 + 7.0 * i, -3.0) for i in range(6)]
    cars += [shapely.box(10.0 + 7.0 * i, 3.0, 14.5 + 7.0 * i, 4.8) for i in range(6)]
    road = shapely.box(-10.0, -5.0, 90.0, 5.0)
    m = OcclusionModel.from_scene(EGO_RIGHT, cars, road, ROUTE)
    assert 1 <= len(m.phantoms) <= OcclusionConfig().max_phantoms
    s = [p.route_s for p in m.phantoms]
    assert s == sorted(s)
    few = OcclusionModel.from_scene(
        EGO_RIGHT, cars, road, ROUTE, config=OcclusionConfig(max_phantoms=2)
    )
    assert len(few.phantoms) == 2
    assert [p.route_s for p in few.phantoms] == s[:2]


def test_pedestrian_phantoms_only_behind_flagged_obstacles():
    moving_car = PARKED_CAR  # same geometry, but say it is driving: it hides no pedestrian
    m = OcclusionModel.from_scene(EGO, [moving_car], STREET, ROUTE, ped_occluders=[False])
    assert not m.occluded.is_empty  # it still casts a shadow
    assert [p for p in m.phantoms if p.kind == "pedestrian"] == []
    off = OcclusionModel.from_scene(
        EGO, [PARKED_CAR], STREET, ROUTE, config=OcclusionConfig(pedestrians=False)
    )
    assert off.phantoms == []
    with pytest.raises(ValueError):
        OcclusionModel.from_scene(EGO, [PARKED_CAR], STREET, ROUTE, ped_occluders=[True, False])


# ---------------------------------------------------------------------- phantom risk
def test_passing_close_at_speed_is_riskier_than_keeping_away_or_slowing(parked: OcclusionModel):
    xy, hd, v = _stack(
        _straight(10.0),  # straight past the blind corner at 10 m/s
        _straight(10.0, 3.0 * np.clip(T / 1.5, 0.0, 1.0)),  # moves 3 m to the left
        _straight(10.0, decel=4.0),  # brakes to a stop before the car
        _straight(5.0),  # half the speed
        _straight(0.0),  # stands still
    )
    r = parked.phantom_risk(xy, hd, v, DT)
    assert r.shape == (5,)
    assert r[0] > 1.0  # a likely, harmful collision is clearly visible in the cost
    assert r[0] > 5.0 * r[1]
    assert r[0] > 5.0 * r[2]
    assert r[0] > 5.0 * r[3]
    assert r[4] == pytest.approx(0.0, abs=1e-6)
    assert (r >= 0.0).all() and (r <= OcclusionConfig().risk_scale).all()


def test_risk_ignores_steps_beyond_the_horizon(parked: OcclusionModel):
    xy, hd, v = _stack(_straight(10.0))
    short = OcclusionModel.from_scene(EGO, [PARKED_CAR], STREET, ROUTE, horizon_s=1.0)
    assert short.phantom_risk(xy, hd, v, DT)[0] < parked.phantom_risk(xy, hd, v, DT)[0]


def test_risk_rejects_inconsistent_shapes(parked: OcclusionModel):
    xy, hd, v = _stack(_straight(10.0), _straight(5.0))
    with pytest.raises(ValueError):
        parked.phantom_risk(xy[:, :10], hd, v, DT)


# ---------------------------------------------------------------------- visibility seeking
def test_end_point_that_sees_around_the_occluder_costs_less(parked: OcclusionModel):
    ends = np.array(
        [
            [0.0, 0.0],  # where the ego is now: sees none of the occluded area
            [10.0, 0.0],  # behind the car, in lane
            [10.0, 3.5],  # same distance, moved left: looks around the car
            [30.0, 0.0],  # past the car: sees behind it
        ]
    )
    c = parked.visibility_seeking(ends)
    assert c.shape == (4,)
    assert c[0] == pytest.approx(1.0, abs=0.05)
    assert c[2] < c[1] < c[0]
    assert c[3] < c[1]
    assert ((c >= 0.0) & (c <= 1.0)).all()


def test_visibility_cost_is_continuous_in_the_end_point(parked: OcclusionModel):
    ys = np.linspace(-1.0, 3.5, 200)
    c = parked.visibility_seeking(np.stack([np.full_like(ys, 10.0), ys], axis=1))
    assert np.max(np.abs(np.diff(c))) < 0.05  # bilinear interpolation between grid nodes


# ---------------------------------------------------------------------- general properties
def test_degenerate_inputs_do_not_break_the_model():
    # obstacle containing the sensor casts no shadow; degenerate geometry is ignored
    around_ego = shapely.box(-1.0, -1.0, 1.0, 1.0)
    m = OcclusionModel.from_scene(
        EGO, [around_ego, shapely.LineString([(5, 5), (6, 6)])], STREET, ROUTE
    )
    assert m.occluded.is_empty and m.phantoms == []
    # no usable route: occlusion is still computed, but no phantoms are placed
    m = OcclusionModel.from_scene(EGO, [PARKED_CAR], STREET, ROUTE[:1])
    assert not m.occluded.is_empty and m.phantoms == []
    # empty road: nothing to be occluded
    m = OcclusionModel.from_scene(EGO, [PARKED_CAR], shapely.Polygon(), ROUTE)
    assert m.occluded.is_empty and m.phantoms == []
    xy, hd, v = _stack(_straight(10.0))
    assert m.phantom_risk(xy, hd, v, DT)[0] == 0.0
    assert m.visibility_seeking(xy[:, -1])[0] == 0.0


def test_outputs_are_finite_with_correct_shapes():
    rng = np.random.default_rng(3)
    n = 64
    v0 = rng.uniform(0.0, 15.0, n)
    lat = rng.uniform(-2.5, 3.5, n)
    xy, hd, v = _stack(
        *[_straight(a, b * np.clip(T / 2.0, 0, 1)) for a, b in zip(v0, lat, strict=True)]
    )
    cars = [
        PARKED_CAR,
        shapely.box(35.0, -4.5, 39.5, -2.7),
        affinity.rotate(shapely.box(25, 6, 30, 8), 20),
    ]
    m = OcclusionModel.from_scene(EGO, cars, STREET, ROUTE)
    r = m.phantom_risk(xy, hd, v, DT)
    c = m.visibility_seeking(xy[:, -1])
    assert r.shape == (n,) and c.shape == (n,)
    assert np.isfinite(r).all() and np.isfinite(c).all()
    assert ((r >= 0.0) & (r <= m.config.risk_scale)).all()
    assert ((c >= 0.0) & (c <= 1.0)).all()
    assert m.phantom_risk(xy[:0], hd[:0], v[:0], DT).shape == (0,)
    assert m.visibility_seeking(np.empty((0, 2))).shape == (0,)


def test_deterministic_and_independent_of_obstacle_order():
    cars = [PARKED_CAR, shapely.box(35.0, -4.5, 39.5, -2.7), shapely.box(28.0, 2.0, 32.5, 3.8)]
    xy, hd, v = _stack(_straight(10.0), _straight(7.0, 1.0), _straight(12.0, -1.0))
    a = OcclusionModel.from_scene(EGO, cars, STREET, ROUTE)
    b = OcclusionModel.from_scene(EGO, cars, STREET, ROUTE)
    c = OcclusionModel.from_scene(EGO, cars[::-1], STREET, ROUTE)
    assert a.occluded.equals(b.occluded) and a.visible.equals(b.visible)
    assert a.occluded.symmetric_difference(c.occluded).area < 1e-6
    for other in (b, c):
        assert len(other.phantoms) == len(a.phantoms) > 0
        for p, q in zip(a.phantoms, other.phantoms, strict=True):
            assert p.kind == q.kind
            np.testing.assert_allclose(p.position, q.position)
            np.testing.assert_allclose(p.velocity, q.velocity)
    np.testing.assert_array_equal(a.phantom_risk(xy, hd, v, DT), b.phantom_risk(xy, hd, v, DT))
    np.testing.assert_array_equal(a.visibility_seeking(xy[:, -1]), b.visibility_seeking(xy[:, -1]))
    np.testing.assert_allclose(a.phantom_risk(xy, hd, v, DT), c.phantom_risk(xy, hd, v, DT))


def test_commonroad_scenario_end_to_end():
    """Real CommonRoad geometry: lanelet union as road, obstacle occupancies at t = 0."""
    from importlib.resources import files

    from commonroad.common.file_reader import CommonRoadFileReader

    path = files("stylevla") / "data" / "scenarios" / "ZAM_Tutorial-1_2_T-1.xml"
    scenario, problems = CommonRoadFileReader(str(path)).open()
    net = scenario.lanelet_network
    road = shapely.union_all([lanelet.polygon.shapely_object for lanelet in net.lanelets])
    obstacles = [
        o.occupancy_at_time(0).shape.shapely_object
        for o in scenario.obstacles
        if o.occupancy_at_time(0) is not None
    ]
    state = next(iter(problems.planning_problem_dict.values())).initial_state
    ego = np.asarray(state.position, dtype=float)
    lanelet = net.find_lanelet_by_id(net.find_lanelet_by_position([ego])[0][0])
    route = lanelet.center_vertices
    m = OcclusionModel.from_scene(ego, obstacles, road, route)
    assert not m.occluded.is_empty
    direction = np.array([math.cos(state.orientation), math.sin(state.orientation)])
    speeds = np.linspace(0.0, 15.0, 16)
    xy = ego + (speeds[:, None] * T)[..., None] * direction
    hd = np.full(xy.shape[:2], state.orientation)
    v = np.repeat(speeds[:, None], len(T), axis=1)
    r = m.phantom_risk(xy, hd, v, DT)
    c = m.visibility_seeking(xy[:, -1])
    assert np.isfinite(r).all() and np.isfinite(c).all()
    assert ((c >= 0.0) & (c <= 1.0)).all()
