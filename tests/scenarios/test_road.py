"""The road union: CommonRoad's lanelet polygons unioned, broken lanelets repaired, one per network."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from commonroad.scenario.lanelet import Lanelet, LaneletNetwork

from stylevla.scenarios.load import load_episodes
from stylevla.scenarios.road import lanelet_area, road_union

from ..conftest import SHARED_SCENARIOS, write_straight_road

XS = np.linspace(0.0, 20.0, 5)


def _lanelet(lid: int, left_y, right_y) -> Lanelet:
    left = np.column_stack([XS, np.broadcast_to(left_y, XS.shape)])
    right = np.column_stack([XS, np.broadcast_to(right_y, XS.shape)])
    return Lanelet(left, 0.5 * (left + right), right, lid)


@pytest.mark.parametrize("path", SHARED_SCENARIOS, ids=lambda p: p.stem)
def test_valid_maps_give_exactly_the_union_of_commonroad_polygons(path):
    net = load_episodes(path)[0][0].scenario.lanelet_network
    road = road_union(net)
    ref = shapely.union_all([la.polygon.shapely_object for la in net.lanelets])
    assert road.geom_type == ref.geom_type and road.is_valid
    np.testing.assert_array_equal(shapely.get_coordinates(road), shapely.get_coordinates(ref))
    assert shapely.is_prepared(road)


def test_crossing_bounds_are_repaired_not_fatal():
    """A lanelet whose bounds cross (as in 57 of the corpus's 546 maps) makes GEOS's union fail."""
    bow = _lanelet(1, np.linspace(2.0, -2.0, 5), np.linspace(-2.0, 2.0, 5))  # crosses at x = 10
    lane = _lanelet(2, 3.0, -1.0)
    net = LaneletNetwork.create_from_lanelet_list([bow, lane])
    with pytest.raises(shapely.errors.GEOSException):
        shapely.union_all([la.polygon.shapely_object for la in net.lanelets])
    area = lanelet_area(bow)
    assert area.is_valid and area.area == pytest.approx(2 * 0.5 * 10.0 * 4.0)
    road = road_union(net)
    expected = shapely.union_all(
        [
            shapely.Polygon([(0, 2), (0, -2), (10, 0)]),
            shapely.Polygon([(10, 0), (20, -2), (20, 2)]),
            shapely.box(0.0, -1.0, 20.0, 3.0),
        ]
    )
    assert road.is_valid and road.geom_type in ("Polygon", "MultiPolygon")
    assert road.symmetric_difference(expected).area == pytest.approx(0.0, abs=1e-9)


def test_collapsed_lanelet_adds_no_area_and_empty_network_is_empty():
    flat = _lanelet(1, 0.0, 0.0)  # both bounds on one line: no area
    assert lanelet_area(flat).is_empty
    net = LaneletNetwork.create_from_lanelet_list([flat, _lanelet(2, 5.0, 2.0)])
    assert road_union(net).area == pytest.approx(20.0 * 3.0)
    empty = road_union(LaneletNetwork())
    assert empty.is_empty and empty.geom_type == "Polygon"


def test_built_once_per_network_object(tmp_path):
    path = write_straight_road(tmp_path / "road.xml")
    a = load_episodes(path)[0][0].scenario.lanelet_network
    b = load_episodes(path)[0][0].scenario.lanelet_network  # the same map, another object
    assert road_union(a) is road_union(a)
    assert road_union(b) is not road_union(a) and road_union(b).equals(road_union(a))
