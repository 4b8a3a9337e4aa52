"""CARLA path without a server: OpenDRIVE conversion, blueprint matching, coordinates, failing fast.

The replay itself needs a CARLA server the user starts; it is documented in
``stylevla.render.carla`` and not run here (no fake server, no mocks).
"""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from lxml import etree

from stylevla.render.carla import (
    CARLA_BLUEPRINTS,
    CarlaReplayer,
    CarlaUnavailable,
    OpenDriveConversionError,
    carla_to_cr,
    convert_to_opendrive,
    cr_to_carla,
    group_by_time,
    match_blueprint,
    tree_positions,
)
from stylevla.render.quality import RoadSurface
from stylevla.scenarios.load import read_file

from ..conftest import SHARED_SCENARIOS, write_straight_road


# --------------------------------------------------------------------------- OpenDRIVE
@pytest.mark.parametrize("path", SHARED_SCENARIOS, ids=lambda p: p.stem)
def test_opendrive_of_shared_scenarios(path, tmp_path):
    out = convert_to_opendrive(path, tmp_path / f"{path.stem}.xodr")
    root = etree.parse(str(out)).getroot()
    assert root.tag == "OpenDRIVE"
    assert root.find("header") is not None
    roads = root.findall("road")
    assert len(roads) > 0
    # the map keeps the scenario's coordinates (no re-centring): CARLA poses rely on it
    road = RoadSurface.for_network(read_file(path)[0].lanelet_network)
    starts = [(float(g.get("x")), float(g.get("y"))) for g in root.iter("geometry") if g.get("x")]
    assert starts
    d = np.asarray(road.distance(*np.asarray(starts).T))
    assert float(np.median(d)) < 2.0


def test_conversion_is_cached_by_content(tmp_path):
    src = write_straight_road(tmp_path / "road.xml")
    out = tmp_path / "maps" / "road.xodr"
    convert_to_opendrive(src, out)
    first = out.read_bytes()
    mtime = out.stat().st_mtime_ns
    assert convert_to_opendrive(src, out) == out
    assert out.stat().st_mtime_ns == mtime and out.read_bytes() == first  # not converted again
    write_straight_road(src, heading=0.7)  # new content at the same path: converted again
    convert_to_opendrive(src, out)
    assert out.read_bytes() != first
    assert len(etree.parse(str(out)).getroot().findall("road")) > 0


def test_conversion_error_is_one_line_and_leaves_converter_usable(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<commonRoad><lanelet id='1'>not a map</lanelet></commonRoad>")
    with pytest.raises(OpenDriveConversionError) as info:
        convert_to_opendrive(bad, tmp_path / "bad.xodr")
    assert "\n" not in str(info.value) and "bad.xml" in str(info.value)
    assert not (tmp_path / "bad.xodr").exists()
    with pytest.raises(OpenDriveConversionError, match="not a file"):
        convert_to_opendrive(tmp_path / "missing.xml", tmp_path / "m.xodr")
    good = convert_to_opendrive(write_straight_road(tmp_path / "ok.xml"), tmp_path / "ok.xodr")
    assert etree.parse(str(good)).getroot().find("road") is not None


# --------------------------------------------------------------------------- blueprints
def test_blueprint_table_has_real_ids_and_sizes():
    for bp_id, bp in CARLA_BLUEPRINTS.items():
        assert bp_id.startswith(("vehicle.", "walker.pedestrian."))
        assert 0.2 < bp.width <= bp.length + 1e-9 or bp.cls == "pedestrian"
        assert 0.5 < bp.height < 5.0
    classes = {bp.cls for bp in CARLA_BLUEPRINTS.values()}
    assert {"car", "truck", "bus", "bicycle", "pedestrian", "motorcycle"} <= classes


@pytest.mark.parametrize(
    ("kind", "length", "width", "cls"),
    [
        ("bus", 12.0, 2.5, "bus"),
        ("car", 4.5, 1.8, "car"),
        ("truck", 10.0, 2.5, "truck"),
        ("truck", 16.0, 2.55, "truck"),
        ("pedestrian", 0.5, 0.5, "pedestrian"),
        ("bicycle", 1.8, 0.6, "bicycle"),
        ("motorcycle", 2.2, 0.8, "motorcycle"),
        ("unknown", 11.0, 2.5, "bus"),
    ],
)
def test_match_blueprint_class(kind, length, width, cls):
    bp_id = match_blueprint(kind, length, width)
    assert CARLA_BLUEPRINTS[bp_id].cls == cls


def test_match_blueprint_nearest_and_available():
    assert match_blueprint("bus", 12.0, 2.5) == "vehicle.mitsubishi.fusorosa"
    assert match_blueprint("car", 3.7, 1.79, 1.55) == "vehicle.audi.a2"
    assert match_blueprint("car", 4.79, 2.16, 1.49) == "vehicle.tesla.model3"
    assert match_blueprint("truck", 8.5, 2.9, 3.8) == "vehicle.carlamotors.firetruck"
    only = {"vehicle.tesla.model3", "vehicle.audi.a2"}
    assert match_blueprint("car", 5.0, 2.0, available=only) == "vehicle.tesla.model3"
    with pytest.raises(ValueError, match="no available"):
        match_blueprint("bus", 12.0, 2.5, available=only)
    with pytest.raises(ValueError, match="building"):
        match_blueprint("building", 10.0, 10.0)


# --------------------------------------------------------------------------- coordinates
def test_coordinate_transform_flips_y_and_yaw():
    assert cr_to_carla(10.0, 5.0, 0.0) == (10.0, -5.0, 0.0)
    x, y, yaw = cr_to_carla(0.0, 0.0, math.pi / 2)  # CommonRoad north: CARLA yaw -90°
    assert (x, y) == (0.0, 0.0) and yaw == pytest.approx(-90.0)


def test_coordinate_transform_round_trips():
    rng = np.random.default_rng(3)
    for x, y, h in rng.uniform([-500, -500, -math.pi], [500, 500, math.pi], size=(200, 3)):
        cx, cy, yaw = cr_to_carla(x, y, h)
        assert -180.0 <= yaw < 180.0
        bx, by, bh = carla_to_cr(cx, cy, yaw)
        assert (bx, by) == pytest.approx((x, y))
        assert math.remainder(bh - h, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


# --------------------------------------------------------------------------- vegetation
def test_trees_lie_4_to_18_m_from_the_road(tmp_path):
    scenario, _ = read_file(write_straight_road(tmp_path / "road.xml"))
    net = scenario.lanelet_network
    pts = tree_positions(net, seed=5)
    assert pts.ndim == 2 and pts.shape[1] == 2 and len(pts) > 20
    d = np.asarray(RoadSurface.for_network(net).distance(pts[:, 0], pts[:, 1]))
    assert d.min() >= 4.0 - 0.05 and d.max() <= 18.0 + 0.05
    assert np.array_equal(pts, tree_positions(net, seed=5))


def test_group_by_time():
    rows = [{"time_s": 0.5, "id": 1}, {"time_s": 0.5, "id": 2}, {"time_s": 1.0, "id": 3}]
    groups = group_by_time(rows)
    assert sorted(groups) == [5, 10] and [r["id"] for r in groups[5]] == [1, 2]


# --------------------------------------------------------------------------- no server
def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_replayer_fails_fast_without_server():
    port = _closed_port()
    t0 = time.perf_counter()
    with pytest.raises(CarlaUnavailable) as info:
        CarlaReplayer("127.0.0.1", port, timeout_s=2.0)
    assert time.perf_counter() - t0 < 3.0
    msg = str(info.value)
    assert "\n" not in msg
    assert f"127.0.0.1:{port}" in msg
    assert f"CarlaUE4.sh -RenderOffScreen -carla-rpc-port={port}" in msg


def test_replayer_times_out_on_a_port_that_never_answers():
    """Something listens but is not CARLA: the client's timeout bounds the wait."""
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(4)
        port = listener.getsockname()[1]
        t0 = time.perf_counter()
        with pytest.raises(CarlaUnavailable, match="carla-rpc-port"):
            CarlaReplayer("127.0.0.1", port, timeout_s=1.0)
        assert time.perf_counter() - t0 < 3.0
