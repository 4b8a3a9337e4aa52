"""External-perception costs: phantom risk (w_pm) and visibility seeking (w_ve).

Design (definitions, formulas and parameter values: ``docs/occlusion.md``):

* Sensor model: a disk (or sector) of radius ``range_m`` around the ego. Each obstacle casts the
  exact shadow ``hull(P ∪ P')`` of its convex hull ``P``, with ``P'`` the copy of ``P`` scaled away
  from the sensor beyond the range. Visible = sensor area − ∪ shadows; occluded = road ∩ sensor
  area − visible.
* Phantoms (after Moller et al., Frenetix-Occlusion): a phantom pedestrian just behind each
  silhouette vertex of an obstacle (where the occlusion edges start), inside the occluded road area,
  within walking reach of the route ahead and with a free path to it, walking toward the route;
  a phantom vehicle in every occluded component that can hide a car on a road crossing the route,
  driving along the component toward the route. At most ``max_phantoms``, nearest along the route.
* Phantom risk: constant-velocity phantoms with isotropic Gaussian position uncertainty growing with
  time; collision probability = Gaussian mass inside the ego ⊕ phantom rectangle (closed form in
  the ego frame); harm = bounded quadratic function of each party's Δv (momentum split of the
  relative speed); r_p = max_t P·H; total = risk_scale · (1 − Π_p (1 − r_p)). Only candidate ×
  time × phantom triples within reach are evaluated.
* Visibility seeking (after Trauth et al. 2023): the occluded road area is represented by a
  deterministic grid of sample points; visibility from a viewpoint = fraction of samples in range
  and outside every obstacle shadow (three half-plane tests per obstacle, one matrix product);
  evaluated on the nodes of a coarse grid around the candidates' end points and interpolated
  bilinearly; cost = 1 − seen fraction ∈ [0, 1].

Plain numpy/shapely in the caller's Cartesian frame; deterministic; no loops over candidates/time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from stylevla.constants import EGO_LENGTH, EGO_WIDTH

__all__ = ["OcclusionConfig", "OcclusionModel", "Phantom", "SensorConfig"]

_TWO_PI = 2.0 * math.pi
_EPS = 1e-9


@dataclass(frozen=True)
class SensorConfig:
    """Ideal range sensor: a disk (``fov_rad`` = 2π) or sector, blocked by obstacle polygons.

    ``circle_segments`` segments approximate the range circle; shadows are exact polygons (no ray
    casting), so no ray count is needed.
    """

    range_m: float = 50.0
    fov_rad: float = 2 * math.pi  # 360°
    circle_segments: int = 64


@dataclass(frozen=True)
class OcclusionConfig:
    """Parameters of phantom placement, phantom risk and visibility seeking (docs/occlusion.md)."""

    # --- ego vehicle (collision geometry, harm) ---
    ego_length: float = EGO_LENGTH
    ego_width: float = EGO_WIDTH
    ego_mass: float = 1500.0
    # --- phantom pedestrian ---
    ped_speed: float = 1.5
    ped_length: float = 0.5
    ped_width: float = 0.5
    ped_mass: float = 75.0
    ped_harm_vref: float = 11.0  # Δv [m/s] with harm 1 − 1/e (unprotected road user)
    # --- phantom vehicle ---
    veh_speed: float = 8.0
    veh_length: float = 4.5
    veh_width: float = 1.8
    veh_mass: float = 1500.0
    veh_harm_vref: float = 35.0  # Δv [m/s] with harm 1 − 1/e (protected occupants, ego too)
    veh_min_crossing_angle: float = math.radians(45.0)
    # --- geometry ---
    road_simplify_m: float = 0.05  # tolerance for simplifying the road near the ego (0: off)
    # --- placement ---
    pedestrians: bool = True  # e.g. False on motorways
    vehicles: bool = True
    max_phantoms: int = 6
    min_ahead_m: float = 2.0  # occlusions closer than this along the route are ignored
    step_inside_m: float = 0.2  # clearance between phantom footprint and occlusion edge / obstacle
    snap_max_m: float = 2.0  # silhouette candidates off the occluded road are snapped this far
    min_spacing_m: float = 3.0  # minimum distance between two phantoms of the same kind
    # --- risk ---
    sigma0_m: float = 0.5  # initial position std of a phantom
    sigma_speed_frac: float = 0.2  # std growth per second, as a fraction of the phantom speed
    risk_scale: float = 10.0  # phantom_risk ∈ [0, risk_scale]
    # --- visibility seeking ---
    vis_samples: int = 128  # target number of sample points of the occluded area
    vis_min_spacing_m: float = 0.5
    vis_cell_m: float = 2.0  # grid of viewpoints around the candidates' end points
    vis_max_nodes: int = 64


@dataclass(frozen=True, eq=False)
class Phantom:
    """A hypothetical road user hidden in an occluded area, moving at constant velocity.

    (``eq=False``: identity comparison, since the numpy fields make field-wise ``==`` ambiguous.)
    """

    kind: str  # "pedestrian" | "vehicle"
    position: np.ndarray  # (2,)
    velocity: np.ndarray  # (2,) m/s, pointing toward the ego's route
    length: float
    width: float
    route_s: float = 0.0  # arc length (along the given route) of the route point it heads for
    mass: float = field(default=75.0, repr=False)
    harm_vref: float = field(default=11.0, repr=False)


# ---------------------------------------------------------------------- geometry helpers
def _as_polygons(obstacles: list[shapely.Geometry] | None) -> tuple[np.ndarray, np.ndarray]:
    """Non-empty areal obstacles as a shapely array, and the mask of kept input indices."""
    if not obstacles:
        return np.empty(0, dtype=object), np.zeros(0, dtype=bool)
    arr = np.empty(len(obstacles), dtype=object)
    arr[:] = list(obstacles)
    keep = ~shapely.is_empty(arr) & (shapely.area(arr) > 0)
    return arr[keep], keep


def _drop_slivers(geom: shapely.Geometry, min_area: float = 1e-3) -> shapely.Geometry:
    """The polygon parts of ``geom`` with at least ``min_area``, as one geometry."""
    if geom is None or geom.is_empty:
        return Polygon()
    parts = shapely.get_parts(geom)
    parts = parts[(shapely.get_type_id(parts) == 3) & (shapely.area(parts) >= min_area)]
    if parts.size == 0:
        return Polygon()
    return parts[0] if parts.size == 1 else shapely.multipolygons(parts)


class _Hulls:
    """Convex hulls of the obstacles as padded vertex arrays plus point-in-hull half-planes."""

    def __init__(self, polys: np.ndarray) -> None:
        self.polys = polys
        hulls = shapely.orient_polygons(shapely.convex_hull(polys), exterior_cw=False)
        coords, idx = shapely.get_coordinates(shapely.get_exterior_ring(hulls), return_index=True)
        counts = np.bincount(idx, minlength=len(polys)) - 1  # without the closing vertex
        starts = np.concatenate([[0], np.cumsum(counts + 1)[:-1]])
        k = np.minimum(np.arange(int(counts.max()))[None, :], counts[:, None] - 1)
        self.verts = coords[starts[:, None] + k]  # (J, K, 2), CCW, last vertex repeated as padding
        self.cents = shapely.get_coordinates(shapely.centroid(hulls))
        # inside ⟺ cross(e_k, p − v_k) ≥ 0 for every edge: rows (−e_y, e_x, e_y v_x − e_x v_y)
        e = np.roll(self.verts, -1, axis=1) - self.verts  # padding edges are zero (always true)
        v = self.verts
        self._h = np.stack(
            [-e[..., 1], e[..., 0], e[..., 1] * v[..., 0] - e[..., 0] * v[..., 1]], axis=-1
        ).reshape(-1, 3)

    def __len__(self) -> int:
        return len(self.polys)

    def contains(self, pts: np.ndarray) -> np.ndarray:
        """(M, J) True where point m lies inside (or on) hull j."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        val = pts @ self._h[:, :2].T + self._h[:, 2]  # (M, J·K)
        return np.all(val.reshape(len(pts), len(self), -1) >= -1e-9, axis=2)

    def any_contains(self, pts: np.ndarray) -> np.ndarray:
        """(M,) True where the point lies inside any hull."""
        if len(pts) == 0:
            return np.zeros(0, dtype=bool)
        return self.contains(pts).any(axis=1)


def _silhouettes(views: np.ndarray, hulls: _Hulls) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Silhouette vertices of each convex hull seen from each viewpoint, relative to it.

    Returns ``qa`` (left, largest bearing), ``qb`` (right, smallest bearing), both (V, J, 2), and
    ``inside`` (V, J): viewpoint inside the hull (no shadow is defined there).
    """
    q = hulls.verts[None] - views[:, None, None, :]  # (V, J, K, 2)
    c = (hulls.cents[None] - views[:, None, :])[:, :, None, :]  # (V, J, 1, 2)
    # bearing of every vertex relative to the centroid direction: no wrap-around from outside
    phi = np.arctan2(
        c[..., 0] * q[..., 1] - c[..., 1] * q[..., 0], c[..., 0] * q[..., 0] + c[..., 1] * q[..., 1]
    )
    qa = np.take_along_axis(q, np.argmax(phi, axis=2)[..., None, None], axis=2)[:, :, 0]
    qb = np.take_along_axis(q, np.argmin(phi, axis=2)[..., None, None], axis=2)[:, :, 0]
    return qa, qb, hulls.contains(views)


def _shadow_halfplanes(
    views: np.ndarray, qa: np.ndarray, qb: np.ndarray, inside: np.ndarray
) -> list[np.ndarray]:
    """Three half-planes per (viewpoint, obstacle) whose intersection is the obstacle's shadow.

    Each is a (V·J, 3) float32 array of rows ``h`` with ``h · (x, y, 1) > 0`` inside: right of the
    left silhouette ray, left of the right one, beyond the silhouette chord. For a convex hull seen
    from outside the part between chord and near boundary is the obstacle itself, so this is exact
    for everything that is not obstacle interior.
    """
    n1 = np.stack([-qb[..., 1], qb[..., 0]], axis=-1)  # cross(qb, r) > 0
    n2 = np.stack([qa[..., 1], -qa[..., 0]], axis=-1)  # cross(r, qa) > 0
    d = qa - qb
    # cross(d, r − qb) = cross(d, r) − dcq is −dcq at the viewer (r = 0): far side has sign(dcq)
    dcq = d[..., 0] * qb[..., 1] - d[..., 1] * qb[..., 0]
    sgn = np.where(dcq >= 0.0, 1.0, -1.0)
    n3 = np.stack([-d[..., 1], d[..., 0]], axis=-1) * sgn[..., None]
    c3 = np.abs(dcq)
    out = []
    for n, c in ((n1, 0.0), (n2, 0.0), (n3, c3)):
        off = -(np.einsum("vjk,vk->vj", n, views) + c)
        h = np.concatenate([n, off[..., None]], axis=-1)
        h[inside] = (0.0, 0.0, -1.0)  # never satisfied: no shadow
        out.append(h.reshape(-1, 3).astype(np.float32))
    return out


class _Polyline:
    """A route polyline (≥ 2 distinct points) with arc length; vectorised point projection."""

    def __init__(self, xy: np.ndarray) -> None:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(xy) > 1:  # drop repeated vertices (zero-length segments)
            keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-9])
            xy = xy[keep]
        self.xy = xy
        seg = np.diff(xy, axis=0)
        self.seg_len = np.linalg.norm(seg, axis=1)
        self.seg_dir = seg / np.maximum(self.seg_len, _EPS)[:, None]
        self.s = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.s[-1])

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Nearest route point of each point (M, 2): arc length, foot point, unit tangent, distance.

        Brute force over all segments (M × segments, numpy): cheaper than GEOS for the few
        points projected here; ties go to the first (smallest-s) segment.
        """
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        a, d = self.xy[:-1], self.seg_dir
        wx = pts[:, 0, None] - a[:, 0]  # (M, S)
        wy = pts[:, 1, None] - a[:, 1]
        u = np.clip(wx * d[:, 0] + wy * d[:, 1], 0.0, self.seg_len)
        ex, ey = wx - u * d[:, 0], wy - u * d[:, 1]
        d2 = ex * ex + ey * ey
        i = np.argmin(d2, axis=1)
        m = np.arange(len(pts))
        ui = u[m, i]
        return self.s[i] + ui, a[i] + ui[:, None] * d[i], d[i], np.sqrt(d2[m, i])

    @cached_property
    def linestring(self) -> LineString:
        """The route as a shapely LineString."""
        return LineString(self.xy)

    def heading_at(self, p: np.ndarray) -> float:
        """Direction of the route at the projection of ``p``."""
        _, _, tang, _ = self.project(p)
        return float(math.atan2(tang[0, 1], tang[0, 0]))


@lru_cache(maxsize=8)
def _unit_circle(segments: int) -> np.ndarray:
    """Vertices of a regular ``segments``-gon inscribed in the unit circle (closed ring, CCW)."""
    ang = np.linspace(0.0, _TWO_PI, segments + 1)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    ring[-1] = ring[0]
    ring.flags.writeable = False
    return ring


def _sensor_area(
    ego: np.ndarray, rng: float, fov: float, heading: float, segments: int
) -> shapely.Geometry:
    """Disk of radius ``rng`` or, for fov < 2π, the circular sector centred on ``heading``."""
    if fov >= _TWO_PI - 1e-9:
        return shapely.polygons(ego + rng * _unit_circle(max(4, segments)))
    n = max(2, math.ceil(segments * fov / _TWO_PI) + 1)
    ang = heading + np.linspace(-fov / 2.0, fov / 2.0, n)
    return Polygon(np.vstack([ego, ego + rng * np.stack([np.cos(ang), np.sin(ang)], axis=1)]))


def _area_samples(
    area: shapely.Geometry, target: int, min_spacing: float, hulls: _Hulls
) -> np.ndarray:
    """Deterministic grid sample (about ``target`` points) of ``area`` outside the obstacle hulls."""
    if area.is_empty or target <= 0:
        return np.empty((0, 2))
    minx, miny, maxx, maxy = area.bounds
    # about `target` points inside; at most 16·target grid points tested (scattered areas)
    bbox_area = (maxx - minx) * (maxy - miny)
    spacing = max(math.sqrt(area.area / target), math.sqrt(bbox_area / (16 * target)), min_spacing)
    gx, gy = np.meshgrid(
        np.arange(minx + spacing / 2.0, maxx, spacing),
        np.arange(miny + spacing / 2.0, maxy, spacing),
        indexing="ij",
    )
    gx, gy = gx.ravel(), gy.ravel()
    inside = shapely.contains_xy(area, gx, gy)
    pts = np.stack([gx[inside], gy[inside]], axis=1)
    if len(pts) == 0:  # thin area: one interior point per part
        pts = shapely.get_coordinates(shapely.point_on_surface(shapely.get_parts(area)))
    return pts[~hulls.any_contains(pts)]


# ---------------------------------------------------------------------- phantom placement
def _rectangles(centre: np.ndarray, axis: np.ndarray, length: float, width: float) -> np.ndarray:
    """Shapely rectangles (M,) with the given centres (M, 2) and unit long axes (M, 2)."""
    lon = axis * (length / 2.0)
    lat = np.stack([-axis[:, 1], axis[:, 0]], axis=1) * (width / 2.0)
    c = centre
    return shapely.polygons(
        np.stack([c + lon + lat, c - lon + lat, c - lon - lat, c + lon - lat], 1)
    )


def _place_phantoms(
    occluded: shapely.Geometry,
    route: _Polyline,
    s_ego: float,
    ego: np.ndarray,
    rng: float,
    horizon_s: float,
    hulls: _Hulls,
    hides_ped: np.ndarray,
    cfg: OcclusionConfig,
) -> list[Phantom]:
    """Phantoms at the occlusion edges next to the route ahead (docs/occlusion.md, "Phantoms")."""
    s_range = (s_ego + cfg.min_ahead_m, min(route.length, s_ego + rng))
    if s_range[1] - s_range[0] < 0.5:
        return []
    shapely.prepare(occluded)
    cands: list[Phantom] = []
    if cfg.pedestrians and hides_ped.any():
        cands += _pedestrian_candidates(
            occluded, route, s_range, ego, horizon_s, hulls, hides_ped, cfg
        )
    if cfg.vehicles:
        cands += _vehicle_candidates(occluded, route, s_range, horizon_s, hulls, cfg)
    cands.sort(key=lambda c: (c.route_s, c.kind != "pedestrian", *map(float, c.position)))
    out: list[Phantom] = []
    for ph in cands:
        if any(
            o.kind == ph.kind and np.linalg.norm(o.position - ph.position) < cfg.min_spacing_m
            for o in out
        ):
            continue
        out.append(ph)
        if len(out) >= cfg.max_phantoms:
            break
    return out


def _pedestrian_candidates(
    occluded: shapely.Geometry,
    route: _Polyline,
    s_range: tuple[float, float],
    ego: np.ndarray,
    horizon_s: float,
    hulls: _Hulls,
    hides_ped: np.ndarray,
    cfg: OcclusionConfig,
) -> list[Phantom]:
    """A pedestrian just behind every silhouette vertex of the obstacles flagged ``hides_ped``,
    inside the occluded road area."""
    qa, qb, _ = _silhouettes(ego[None], hulls)
    q = np.concatenate([qa[0], qb[0]])  # (2J, 2) relative to the ego
    e = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), _EPS)
    j = len(hulls)
    # into the shadow: clockwise of the left silhouette ray, counter-clockwise of the right one
    inward = np.concatenate(
        [np.stack([e[:j, 1], -e[:j, 0]], 1), np.stack([-e[j:, 1], e[j:, 0]], 1)]
    )
    off = 0.5 * max(cfg.ped_length, cfg.ped_width) + cfg.step_inside_m
    pos = ego + q + off * (e + inward)
    ok = shapely.contains_xy(occluded, pos[:, 0], pos[:, 1])
    if not ok.all():  # candidate off the occluded road (e.g. behind a building): snap onto it
        idx = np.flatnonzero(~ok)
        near = shapely.get_coordinates(shapely.shortest_line(shapely.points(pos[idx]), occluded))
        near = near.reshape(-1, 2, 2)[:, 1]
        dist = np.linalg.norm(near - pos[idx], axis=1)
        deeper = near + off * (near - pos[idx]) / np.maximum(dist, _EPS)[:, None]
        deep_ok = shapely.contains_xy(occluded, deeper[:, 0], deeper[:, 1])
        pos[idx] = np.where(deep_ok[:, None], deeper, near)
        ok[idx] = dist <= cfg.snap_max_m
    ok &= ~hulls.any_contains(pos) & np.concatenate([hides_ped, hides_ped])
    s, foot, tang, gap = route.project(pos)
    ok &= (
        (s >= s_range[0])
        & (s <= s_range[1])
        & (gap <= cfg.ped_speed * horizon_s + cfg.ego_width / 2.0)
    )
    if not ok.any():
        return []
    pos, inward, s, foot, tang, gap = pos[ok], inward[ok], s[ok], foot[ok], tang[ok], gap[ok]
    # already on the route (the route enters the occlusion): cross it, out of the shadow side
    normal = np.stack([-tang[:, 1], tang[:, 0]], axis=1)
    normal *= np.where(np.sum(normal * -inward, axis=1) >= 0.0, 1.0, -1.0)[:, None]
    u = np.where(gap[:, None] > 0.3, (foot - pos) / np.maximum(gap, _EPS)[:, None], normal)
    # free straight path to the route: points every ≤ 0.25 m must lie outside every obstacle
    n_chk = max(2, math.ceil(float(gap.max()) / 0.25) + 1)
    f = np.linspace(0.0, 1.0, n_chk)
    path = pos[:, None, :] + f[None, :, None] * (foot - pos)[:, None, :]
    free = ~hulls.any_contains(path.reshape(-1, 2)).reshape(len(pos), n_chk).any(axis=1)
    return [
        Phantom(
            "pedestrian",
            pos[i].copy(),
            u[i] * cfg.ped_speed,
            cfg.ped_length,
            cfg.ped_width,
            float(s[i]),
            cfg.ped_mass,
            cfg.ped_harm_vref,
        )
        for i in np.flatnonzero(free)
    ]


def _vehicle_candidates(
    occluded: shapely.Geometry,
    route: _Polyline,
    s_range: tuple[float, float],
    horizon_s: float,
    hulls: _Hulls,
    cfg: OcclusionConfig,
) -> list[Phantom]:
    """A vehicle in every occluded component that can hide a car on a road crossing the route."""
    parts = shapely.get_parts(occluded)
    parts = parts[shapely.area(parts) >= 1.5 * cfg.veh_length * cfg.veh_width]
    if parts.size == 0:
        return []
    env = shapely.get_coordinates(shapely.get_exterior_ring(shapely.oriented_envelope(parts)))
    edges = np.diff(env.reshape(len(parts), -1, 2)[:, :3], axis=1)  # two sides, (P, 2, 2)
    lens = np.linalg.norm(edges, axis=2)
    rows = np.arange(len(parts))
    li = np.argmax(lens, axis=1)
    long_len, short_len = lens[rows, li], lens[rows, 1 - li]
    big = (long_len >= cfg.veh_length + 0.5) & (short_len >= cfg.veh_width + 0.4)
    if not big.any():
        return []
    parts, axis = parts[big], edges[rows, li][big] / long_len[big][:, None]
    env_c = env.reshape(len(big), -1, 2)[big, :4].mean(axis=1)  # envelope centre
    link = shapely.get_coordinates(shapely.shortest_line(parts, route.linestring))
    p_edge = link.reshape(-1, 2, 2)[:, 0]
    s, foot, tang, gap = route.project(p_edge)
    cents = shapely.get_coordinates(shapely.centroid(parts))
    axis *= np.where(np.sum(axis * (foot - cents), axis=1) >= 0.0, 1.0, -1.0)[:, None]
    keep = (
        (np.abs(np.sum(axis * tang, axis=1)) <= math.cos(cfg.veh_min_crossing_angle))
        & (s >= s_range[0])
        & (s <= s_range[1])
        & (gap > 1e-3)
        & (gap <= cfg.veh_speed * horizon_s + cfg.ego_width / 2.0)
    )
    if not keep.any():
        return []
    # on the component's centre line, front bumper level with the nearest occlusion edge point,
    # stepped back until the whole footprint is hidden (first of a few fixed offsets)
    front = env_c + axis * np.sum((p_edge - env_c) * axis, axis=1)[:, None]
    back = np.array([0.0, 1.0, 2.0, 4.0]) + cfg.step_inside_m + cfg.veh_length / 2.0
    centre = front[:, None, :] - back[None, :, None] * axis[:, None, :]  # (P, 4, 2)
    fp = _rectangles(
        centre.reshape(-1, 2), np.repeat(axis, 4, axis=0), cfg.veh_length, cfg.veh_width
    )
    hidden = shapely.within(fp, occluded).reshape(-1, 4)
    hidden &= ~hulls.any_contains(centre.reshape(-1, 2)).reshape(-1, 4)
    keep &= hidden.any(axis=1)
    pos = centre[np.arange(len(parts)), np.argmax(hidden, axis=1)]
    s_front = route.project(front)[0]  # where the vehicle's path meets the route (approximately)
    return [
        Phantom(
            "vehicle",
            pos[i].copy(),
            axis[i] * cfg.veh_speed,
            cfg.veh_length,
            cfg.veh_width,
            float(s_front[i]),
            cfg.veh_mass,
            cfg.veh_harm_vref,
        )
        for i in np.flatnonzero(keep)
    ]


_G1 = np.float32(0.7988)
_G3 = np.float32(0.03528)


def _g32(x: np.ndarray) -> np.ndarray:
    """2Φ(x) − 1 for the standard normal CDF Φ, float32 (|error of Φ| < 1.5e-4).

    Logistic approximation of Bowling et al. (2009), Φ(x) ≈ 1 / (1 + exp(−1.5976x − 0.070565x³)),
    written as tanh; ``scipy.special.ndtr`` is ~10× slower here and this is the hot loop.
    """
    return np.tanh(x * (_G1 + _G3 * (x * x)))


# ---------------------------------------------------------------------- the model
class OcclusionModel:
    """Occlusion state of one planning step and the two external-perception costs it defines.

    Build with :meth:`from_scene`. Attributes: ``visible`` (sensor area minus shadows, lazily
    computed), ``occluded`` (occluded road area), ``phantoms``, ``samples`` ((S, 2) grid points of
    ``occluded`` used by visibility seeking), ``sensor_area``, ``shadow_union``, ``sensor``,
    ``config``, ``horizon_s``, ``ego_xy``.
    """

    occluded: shapely.Geometry
    phantoms: list[Phantom]

    def __init__(
        self,
        *,
        ego_xy: np.ndarray,
        sensor_area: shapely.Geometry,
        shadow_union: shapely.Geometry | None,
        occluded: shapely.Geometry,
        phantoms: list[Phantom],
        samples: np.ndarray,
        hulls: _Hulls | None,
        sensor: SensorConfig,
        config: OcclusionConfig,
        horizon_s: float,
    ) -> None:
        self.ego_xy = ego_xy
        self.sensor_area = sensor_area
        self.shadow_union = shadow_union
        self.occluded = occluded
        self.phantoms = phantoms
        self.samples = samples
        self._hulls = hulls
        self.sensor = sensor
        self.config = config
        self.horizon_s = horizon_s
        ph = phantoms
        self._p0 = np.array([p.position for p in ph], dtype=np.float64).reshape(-1, 2)
        self._pv = np.array([p.velocity for p in ph], dtype=np.float64).reshape(-1, 2)
        self._plen = np.array([p.length for p in ph], dtype=np.float64)
        self._pwid = np.array([p.width for p in ph], dtype=np.float64)
        self._pmass = np.array([p.mass for p in ph], dtype=np.float64)
        self._pvref = np.array([p.harm_vref for p in ph], dtype=np.float64)
        # samples relative to the ego in homogeneous float32 form for the shadow matrix product
        self._srel = samples - ego_xy
        rel = self._srel.astype(np.float32)
        self._samples_h = np.vstack([rel.T, np.ones((1, len(rel)), np.float32)])

    @cached_property
    def visible(self) -> shapely.Geometry:
        """Visible area: sensor area minus the obstacle shadows (computed on first access)."""
        if self.shadow_union is None:
            return self.sensor_area
        return _drop_slivers(shapely.difference(self.sensor_area, self.shadow_union))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_scene(
        cls,
        ego_xy: np.ndarray,
        obstacle_polygons: list[shapely.Polygon],
        road: shapely.Geometry,
        route: np.ndarray,
        sensor: SensorConfig = SensorConfig(),
        horizon_s: float = 3.0,
        *,
        ego_heading: float | None = None,
        config: OcclusionConfig = OcclusionConfig(),
        ped_occluders: np.ndarray | list[bool] | None = None,
    ) -> OcclusionModel:
        """Visible area (sensor disk minus the shadows of obstacles), occluded road area
        (road ∩ disk − visible), phantoms placed at occlusion edges next to the ego's route
        (route: (M,2) reference polyline ahead of the ego), moving toward the route. Deterministic.

        ``ego_heading`` matters only for a sensor with ``fov_rad`` < 2π (default: the route
        direction at the ego). ``obstacle_polygons`` must not contain the ego itself; obstacles
        that contain the sensor position or lie out of range cast no shadow.
        ``ped_occluders`` (one bool per obstacle, default all True) marks the obstacles behind
        which a phantom pedestrian may step out; the reference places pedestrians only behind
        static obstacles, so pass e.g. ``speed < 1 m/s``. Every obstacle still casts a shadow.
        """
        ego = np.asarray(ego_xy, dtype=np.float64).reshape(2)
        route = np.asarray(route, dtype=np.float64).reshape(-1, 2)
        rng = float(sensor.range_m)
        distinct = len(route) >= 2 and bool(np.any(np.abs(np.diff(route, axis=0)) > 1e-9))
        route_pl = _Polyline(route) if distinct else None
        if route_pl is not None and route_pl.length < 1e-6:
            route_pl = None
        s_ego = 0.0
        if route_pl is not None:
            s0, _, tang0, _ = route_pl.project(ego)
            s_ego = float(s0[0])
            if ego_heading is None:
                ego_heading = float(math.atan2(tang0[0, 1], tang0[0, 0]))
        heading = 0.0 if ego_heading is None else float(ego_heading)
        sensor_area = _sensor_area(ego, rng, sensor.fov_rad, heading, sensor.circle_segments)

        polys, valid = _as_polygons(obstacle_polygons)
        if ped_occluders is None:
            hides_ped = np.ones(len(polys), dtype=bool)
        else:
            hides_ped = np.asarray(ped_occluders, dtype=bool).reshape(-1)
            if hides_ped.shape != valid.shape:
                raise ValueError("ped_occluders needs one flag per obstacle polygon")
            hides_ped = hides_ped[valid]
        ego_pt = Point(ego)
        dist = shapely.distance(ego_pt, polys) if polys.size else np.empty(0)
        keep = (dist < rng) & (dist > 1e-6)
        polys, dist, hides_ped = polys[keep], dist[keep], hides_ped[keep]
        common = dict(ego_xy=ego, sensor=sensor, config=config, horizon_s=horizon_s)
        if polys.size == 0:
            return cls(
                sensor_area=sensor_area,
                shadow_union=None,
                occluded=Polygon(),
                phantoms=[],
                samples=np.empty((0, 2)),
                hulls=None,
                **common,
            )

        hulls = _Hulls(polys)
        # shadow of hull P from the sensor: hull(P ∪ P'), P' = P scaled about the sensor so that
        # it lies entirely beyond the range (scale · dist(sensor, P) ≥ 1.05 · range + 1)
        scale = (1.05 * rng + 1.0) / dist
        far = ego + scale[:, None, None] * (hulls.verts - ego)
        j, k = hulls.verts.shape[:2]
        pts = np.concatenate([hulls.verts, far], axis=1).reshape(-1, 2)
        shadows = shapely.convex_hull(
            shapely.multipoints(pts, indices=np.repeat(np.arange(j), 2 * k))
        )
        shadow_union = shapely.union_all(shadows)

        occluded: shapely.Geometry = Polygon()
        if road is not None and not road.is_empty:
            road_near = shapely.clip_by_rect(road, *sensor_area.bounds)
            if config.road_simplify_m > 0.0 and not road_near.is_empty:
                # lanelet unions carry many (nearly) collinear vertices that make every overlay
                # slow; a few cm of simplification removes most of them
                simple = shapely.simplify(
                    road_near, config.road_simplify_m, preserve_topology=False
                )
                if simple.is_valid and not simple.is_empty:
                    road_near = simple
            if not road_near.is_empty:
                in_range = shapely.intersection(shadow_union, sensor_area)
                occluded = _drop_slivers(shapely.intersection(road_near, in_range))

        samples = _area_samples(occluded, config.vis_samples, config.vis_min_spacing_m, hulls)
        phantoms: list[Phantom] = []
        if route_pl is not None and not occluded.is_empty:
            phantoms = _place_phantoms(
                occluded, route_pl, s_ego, ego, rng, horizon_s, hulls, hides_ped, config
            )
        return cls(
            sensor_area=sensor_area,
            shadow_union=shadow_union,
            occluded=occluded,
            phantoms=phantoms,
            samples=samples,
            hulls=hulls,
            **common,
        )

    # ------------------------------------------------------------------ phantom risk
    def phantom_risk(
        self, xy: np.ndarray, heading: np.ndarray, v: np.ndarray, dt: float
    ) -> np.ndarray:
        """xy (N,T,2), heading (N,T), v (N,T) of N candidate ego trajectories sampled every dt
        from now: (N,) harm-weighted collision risk with the phantoms over the horizon, in
        ``[0, config.risk_scale]`` (0 when no phantoms). Vectorized numpy.

        Per phantom p: r_p = max_t P_col(t)·H(t); total = risk_scale·(1 − Π_p (1 − r_p)).
        Time steps beyond ``horizon_s`` are ignored. Per phantom (≤ ``max_phantoms``), only the
        (t, n) pairs whose centre distance is within the 3σ reach of the collision box are
        evaluated, in float32 (probability error ≲ 1e-3, far below the cost resolution).
        """
        xy = np.asarray(xy, dtype=np.float64)
        heading = np.asarray(heading, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        if heading.ndim != 2 or xy.shape != (*heading.shape, 2) or v.shape != heading.shape:
            raise ValueError(f"shapes xy {xy.shape}, heading {heading.shape}, v {v.shape} disagree")
        n, t_len = heading.shape
        n_ph = len(self.phantoms)
        if n_ph == 0 or n == 0 or t_len == 0:
            return np.zeros(n)
        cfg = self.config
        t_keep = max(1, min(t_len, math.floor(self.horizon_s / dt + 1e-6) + 1))
        t = np.arange(t_keep) * dt
        f32 = np.float32
        # (T, N) float32 layout relative to the ego: long contiguous inner loops, SIMD exp/cos.
        # One phantom at a time keeps the temporaries small (fresh large arrays page-fault).
        ex = (xy[:, :t_keep, 0].T - self.ego_xy[0]).astype(f32)
        ey = (xy[:, :t_keep, 1].T - self.ego_xy[1]).astype(f32)
        hd = heading[:, :t_keep].T.astype(f32)
        cos_h, sin_h = np.cos(hd).ravel(), np.sin(hd).ravel()
        vel = v[:, :t_keep].T.astype(f32).ravel()
        hl_e, hw_e = cfg.ego_length / 2.0, cfg.ego_width / 2.0
        m_e = cfg.ego_mass
        r = np.zeros((n_ph, n))
        buf = np.zeros(t_keep * n, dtype=f32)
        for k in range(n_ph):  # at most max_phantoms iterations
            pvx, pvy = float(self._pv[k, 0]), float(self._pv[k, 1])
            speed = math.hypot(pvx, pvy)
            pdx, pdy = (pvx / speed, pvy / speed) if speed > _EPS else (1.0, 0.0)
            hl, hw = float(self._plen[k]) / 2.0, float(self._pwid[k]) / 2.0
            sigma = cfg.sigma0_m + cfg.sigma_speed_frac * speed * t  # (T,)
            # pre-filter: centre distance within the 3σ reach of the largest collision box
            rad = math.hypot(hl, hw)
            reach2 = ((hl_e + rad + 3.0 * sigma) ** 2 + (hw_e + rad + 3.0 * sigma) ** 2).astype(f32)
            p_t = ((self._p0[k] - self.ego_xy)[None] + self._pv[k][None] * t[:, None]).astype(f32)
            rx = p_t[:, 0, None] - ex  # (T, N) phantom − ego
            ry = p_t[:, 1, None] - ey
            idx = np.flatnonzero(rx * rx + ry * ry < reach2[:, None])
            if idx.size == 0:
                continue
            qx, qy, c, s = rx.ravel()[idx], ry.ravel()[idx], cos_h[idx], sin_h[idx]
            dx = np.abs(qx * c + qy * s)  # longitudinal offset in the ego frame
            dy = np.abs(qy * c - qx * s)  # lateral offset
            ca = np.abs(pdx * c + pdy * s)  # |cos(θ_p − ψ)|
            sa = np.abs(pdy * c - pdx * s)  # |sin(θ_p − ψ)|
            a = hl_e + hl * ca + hw * sa  # half-sizes of the ego ⊕ phantom box, ego frame
            b = hw_e + hl * sa + hw * ca
            inv_s = (1.0 / sigma).astype(f32)[idx // n]
            # P(centre in box) for N(centre, σ²I): per axis Φ(u⁺) − Φ(u⁻) = (g(u⁺) − g(u⁻)) / 2
            prob = (
                0.25
                * (_g32((a - dx) * inv_s) - _g32((-a - dx) * inv_s))
                * (_g32((b - dy) * inv_s) - _g32((-b - dy) * inv_s))
            )
            # harm: Δv of each party = its momentum share of the relative speed
            vk = vel[idx]
            vrx = vk * c - pvx
            vry = vk * s - pvy
            m_p = float(self._pmass[k])
            k_harm = (m_e / (m_e + m_p) / float(self._pvref[k])) ** 2 + (
                m_p / (m_e + m_p) / cfg.veh_harm_vref
            ) ** 2
            harm = 1.0 - np.exp((vrx * vrx + vry * vry) * -k_harm)
            buf[:] = 0.0
            buf[idx] = prob * harm
            r[k] = buf.reshape(t_keep, n).max(axis=0)
        r = np.clip(r, 0.0, 1.0)
        return cfg.risk_scale * (1.0 - np.prod(1.0 - r, axis=0))

    # ------------------------------------------------------------------ visibility seeking
    def seen_mask(self, views: np.ndarray, headings: np.ndarray | None = None) -> np.ndarray:
        """(V, S) True where sample point s of the currently occluded road area (``samples``)
        would be seen from viewpoint v (V, 2): in range (and field of view, if ``headings`` (V,)
        are given for a sensor with ``fov_rad`` < 2π) and outside every obstacle shadow.
        """
        views = np.asarray(views, dtype=np.float64).reshape(-1, 2)
        n_s = self.samples.shape[0]
        vrel = views - self.ego_xy
        rx = self._srel[None, :, 0] - vrel[:, None, 0]  # (V, S)
        ry = self._srel[None, :, 1] - vrel[:, None, 1]
        seen = rx * rx + ry * ry <= self.sensor.range_m**2
        if headings is not None and self.sensor.fov_rad < _TWO_PI - 1e-9:
            h = np.asarray(headings, dtype=np.float64).reshape(-1)[:, None]
            ang = (np.arctan2(ry, rx) - h + math.pi) % _TWO_PI - math.pi
            seen &= np.abs(ang) <= self.sensor.fov_rad / 2.0
        if self._hulls is not None and n_s:
            j = len(self._hulls)
            qa, qb, inside = _silhouettes(views, self._hulls)
            h1, h2, h3 = _shadow_halfplanes(vrel, qa, qb, inside)
            sh = self._samples_h
            hidden = (h1 @ sh > 0) & (h2 @ sh > 0) & (h3 @ sh > 0)  # (V·J, S)
            seen &= ~hidden.reshape(len(views), j, n_s).any(axis=1)
        return seen

    def visible_fraction(self, views: np.ndarray, headings: np.ndarray | None = None) -> np.ndarray:
        """(V,) fraction of the currently occluded road area (its sample points) that the sensor
        would see from each viewpoint (V, 2) with the same obstacles; 1 when nothing is occluded.
        """
        views = np.asarray(views, dtype=np.float64).reshape(-1, 2)
        if self.samples.shape[0] == 0:
            return np.ones(len(views))
        return self.seen_mask(views, headings).mean(axis=1)

    def visibility_seeking(
        self, end_xy: np.ndarray, end_heading: np.ndarray | None = None
    ) -> np.ndarray:
        """(N,) cost in [0, 1] that falls as a candidate's end position sees more of the currently
        occluded area: 1 − seen fraction of the occluded road area, seen from the end position with
        the same sensor model and obstacles; 0 when nothing is occluded.

        Visibility is computed on the nodes of a grid (``vis_cell_m``, coarsened ×1.5 until at
        most ``vis_max_nodes`` nodes are needed) anchored at the ego, and interpolated
        bilinearly, so the cost is continuous in the end position. ``end_heading`` is only used for
        a sensor with ``fov_rad`` < 2π.
        """
        end = np.asarray(end_xy, dtype=np.float64).reshape(-1, 2)
        n = len(end)
        if n == 0 or self.samples.shape[0] == 0:
            return np.zeros(n)
        cfg = self.config
        h = cfg.vis_cell_m
        rel_x, rel_y = end[:, 0] - self.ego_xy[0], end[:, 1] - self.ego_xy[1]
        while True:  # grid cells of the end points; nodes = the cells' corners
            gx, gy = rel_x / h, rel_y / h
            ix, iy = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
            x0, y0 = int(ix.min()), int(iy.min())
            nx, ny = int(ix.max()) - x0 + 2, int(iy.max()) - y0 + 2  # node grid size
            base = (ix - x0) * ny + (iy - y0)
            key = np.stack([base, base + ny, base + 1, base + ny + 1], axis=1)  # (N, 4)
            used = np.zeros(nx * ny, dtype=bool)
            used[key.ravel()] = True
            n_nodes = int(np.count_nonzero(used))
            if n_nodes <= cfg.vis_max_nodes:
                break
            h *= 1.5
        nodes = np.flatnonzero(used)
        inv = (np.cumsum(used) - 1)[key]  # (N, 4) node index of each corner
        node_xy = self.ego_xy + np.stack([nodes // ny + x0, nodes % ny + y0], axis=1) * h
        node_heading = None
        if end_heading is not None and self.sensor.fov_rad < _TWO_PI - 1e-9:
            owner = np.zeros(n_nodes, dtype=np.int64)
            owner[inv[::-1].ravel()] = np.repeat(np.arange(n)[::-1], 4)  # first candidate wins
            node_heading = np.asarray(end_heading, dtype=np.float64).reshape(-1)[owner]
        vis = self.visible_fraction(node_xy, node_heading)[inv]  # (N, 4)
        fx, fy = gx - ix, gy - iy
        w = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)
        return np.clip(1.0 - np.sum(w * vis, axis=1), 0.0, 1.0)
