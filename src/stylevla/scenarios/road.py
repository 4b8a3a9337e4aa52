"""The road surface of a lanelet network: the union of its lanelet polygons, valid and prepared.

Design: one function, ``road_union``, and one validity rule, for everyone who needs the road as
an area (the FPV trees keep off it, the frame check asks whether the ego is on it, the planner's
occlusion model clips it around the ego). Each lanelet's area is its polygon as CommonRoad defines
it (``Lanelet.polygon``: the right bound, then the left bound reversed). Real maps have lanelets
whose bounds cross (146 lanelets in 57 of the corpus's 549 maps), and GEOS refuses to union such
a polygon ("TopologyException: side location conflict"); an invalid polygon is therefore repaired
with ``shapely.make_valid`` and only its polygonal parts are kept (the lines and points that
``make_valid`` returns for collapsed pieces have no area). Valid polygons pass unchanged, so on a
map without broken lanelets the union is exactly ``shapely.union_all`` of CommonRoad's polygons.
The result is a ``Polygon`` or ``MultiPolygon`` (an empty ``Polygon`` for a map without area) and
is prepared for fast point queries. Building it takes tens of milliseconds on a large map, so it
is built once per lanelet network object, whoever asks first, and cached (a few networks, keyed by
identity and checked against the object): every episode of a scenario file shares its network,
hence one union per scenario file and process (a network is not edited after its first use, as
for the renderers' map caches). Shapely geometries are immutable, so sharing the union is safe.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import shapely
from commonroad.scenario.lanelet import Lanelet, LaneletNetwork

__all__ = ["lanelet_area", "road_union"]

_CACHE: OrderedDict[int, tuple[LaneletNetwork, shapely.Geometry]] = OrderedDict()
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 16


def lanelet_area(lanelet: Lanelet) -> shapely.Geometry:
    """The lanelet's polygon, repaired if its bounds cross: a (Multi)Polygon, possibly empty."""
    poly = lanelet.polygon.shapely_object
    if poly.is_valid:
        return poly
    parts = [
        p
        for p in shapely.get_parts(shapely.make_valid(poly))
        if p.geom_type in ("Polygon", "MultiPolygon") and not p.is_empty
    ]
    return shapely.union_all(parts) if parts else shapely.Polygon()


def _build(network: LaneletNetwork) -> shapely.Geometry:
    areas = [a for a in (lanelet_area(la) for la in network.lanelets) if not a.is_empty]
    union = shapely.union_all(areas) if areas else shapely.Polygon()
    shapely.prepare(union)
    return union


def road_union(network: LaneletNetwork) -> shapely.Geometry:
    """Union of all lanelet areas of ``network`` (see the module docstring), prepared and cached."""
    key = id(network)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None and hit[0] is network:
            _CACHE.move_to_end(key)
            return hit[1]
    union = _build(network)
    with _CACHE_LOCK:
        _CACHE[key] = (network, union)
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return union
