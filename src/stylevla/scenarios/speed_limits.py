"""Speed limits from a CommonRoad map's traffic signs, along a route.

Design: a lanelet's limit is the smallest MAX_SPEED element among the traffic signs the lanelet
references (commonroad-io resolves a sign id with the file's country, e.g. ``274`` in Germany,
``R2-1`` in the USA, so the element's enum name is what counts; the value is in m/s, as the format
stores it). Along a route (a polyline) each vertex gets the limit of the lanelet it lies on (of
overlapping ones, as in a junction, the one whose centre line is nearest: the route follows its
own lanelets' centre lines); a
vertex on lanelets without a sign keeps the last limit passed (a limit holds until the next
sign), and vertices before the first sign take the first limit (the ego usually starts past the
sign that set it). A map without any limit gives all NaN, and the planner falls back to the
episode's desired speed.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from commonroad.scenario.lanelet import LaneletNetwork

#: Limits outside this range [m/s] are taken for data errors and ignored.
PLAUSIBLE_LIMITS = (1.0, 70.0)


def lanelet_speed_limits(network: LaneletNetwork) -> dict[int, float]:
    """Lanelet id → its speed limit [m/s], for the lanelets that reference a MAX_SPEED sign."""
    out: dict[int, float] = {}
    for lanelet in network.lanelets:
        values = []
        for sign_id in lanelet.traffic_signs:
            sign = network.find_traffic_sign_by_id(sign_id)
            for elem in sign.traffic_sign_elements if sign is not None else ():
                if getattr(elem.traffic_sign_element_id, "name", "") != "MAX_SPEED":
                    continue
                try:
                    value = float(elem.additional_values[0])
                except (IndexError, TypeError, ValueError):
                    continue
                if math.isfinite(value) and PLAUSIBLE_LIMITS[0] <= value <= PLAUSIBLE_LIMITS[1]:
                    values.append(value)
        if values:
            out[lanelet.lanelet_id] = min(values)
    return out


def route_speed_limits(network: LaneletNetwork, points: np.ndarray) -> np.ndarray:
    """Speed limit [m/s] at each route vertex (N, 2) → (N,); all NaN where the map has none."""
    points = np.asarray(points, dtype=float)
    out = np.full(len(points), np.nan)
    limits = lanelet_speed_limits(network)
    if not limits or not len(points):
        return out
    centres: dict[int, shapely.LineString] = {}
    for i, ids in enumerate(network.find_lanelet_by_position(list(points))):
        if len(ids) > 1:  # overlapping lanelets (a junction): the one whose centre line it follows
            for j in ids:
                if j not in centres:
                    centres[j] = shapely.LineString(network.find_lanelet_by_id(j).center_vertices)
            p = shapely.Point(points[i])
            ids = [min(ids, key=lambda j: centres[j].distance(p))]
        known = [limits[j] for j in ids if j in limits]
        if known:
            out[i] = min(known)
    finite = np.flatnonzero(np.isfinite(out))
    if not len(finite):
        return out
    out[: finite[0]] = out[finite[0]]
    for i in range(finite[0] + 1, len(out)):  # a limit holds until the next sign
        if not np.isfinite(out[i]):
            out[i] = out[i - 1]
    return out
