"""Native first-person-view (FPV) renderer: a roof camera's 3D perspective view of a ``RenderScene``.

Design: one headless OpenGL context per process (moderngl on EGL; Mesa llvmpipe on CPU-only
machines) renders into an offscreen framebuffer that is read back into numpy. Everything that
depends only on the lanelet network is built once per network into vertex buffers: the road surface
(each lanelet's left/right bounds as a triangle strip), lane markings (the strokes of
``render.markings``, shared with the BEV, each as a strip of paint width: lines 0.12 m, broad lines
0.25 m, stop lines 0.5 m) and procedural trees 4-18 m off the road union
(``scenarios.road.road_union``; ``place_trees``, deterministic per ``scene.seed``). These
buffers are sorted into 50 m tiles, and a frame draws only the tiles that meet the camera's 150 m
view wedge, so km-long maps (A9, US101) cost what a small one does. The ground is a grass grid that
follows the camera, the sky a gradient quad. Per frame only the obstacles' instance rows (position,
heading, size, class colour) for a few unit meshes (car, truck, bus, bicycle, pedestrian, box) and
the camera matrix are uploaded. Flat layers (ground, road, markings) are painted in order without
depth test, so they never z-fight; 3D objects are depth-tested on top. Lighting (one directional
sun) and distance haze are per vertex, so fragments only pass a colour through (fragment work
dominates on llvmpipe); the haze completes at the far plane, which hides the culling. The world is
flat (z = 0). ``project_points`` is the same camera model, for tests and other modules. PNG encoding
costs more than rendering and is left to the caller's workers (``render.png.encode_png``).

Camera (nuScenes CAM_FRONT-like; ``CameraConfig``): 1.5 m ahead of the vehicle centre, 1.6 m above
the ground, 70° horizontal field of view (43° vertical), 5° downward tilt, 800 x 450 pixels, square
pixels, clip planes 0.1 m and 150 m, no MSAA. The ego itself is not drawn: at this tilt its bonnet
is below the lower image edge (the ground is visible from 3.2 m ahead of the camera).
"""

from __future__ import annotations

import itertools
import math
import os
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import shapely
from commonroad.scenario.lanelet import LaneletNetwork

from stylevla.extras import require
from stylevla.render.markings import BROAD, LINE, STOP, Stroke, map_strokes
from stylevla.render.scene import RenderScene
from stylevla.scenarios.load import EgoState
from stylevla.scenarios.road import road_union

__all__ = [
    "FPV_HEIGHT",
    "FPV_HFOV_DEG",
    "FPV_TILT_DEG",
    "FPV_WIDTH",
    "OBSTACLE_CLASSES",
    "CameraConfig",
    "FpvRenderer",
    "marking_triangles",
    "place_trees",
    "project_points",
]

FPV_WIDTH = 800
FPV_HEIGHT = 450
FPV_HFOV_DEG = 70.0
FPV_TILT_DEG = 5.0


@dataclass(frozen=True)
class CameraConfig:
    """Roof camera mounted on the ego (nuScenes front-camera convention).

    ``forward_m``/``height_m``: position ahead of the vehicle centre and above the ground.
    ``hfov_deg``: horizontal field of view (the vertical one follows from the aspect ratio, square
    pixels). ``tilt_deg``: downward pitch. ``near``/``far``: clip planes in m (``far`` is also the
    culling radius and the distance at which the haze is complete). ``msaa``: multisample count
    (0 = off, the default: 4x makes a frame 2.5-5x slower on llvmpipe).
    """

    forward_m: float = 1.5
    height_m: float = 1.6
    hfov_deg: float = FPV_HFOV_DEG
    tilt_deg: float = FPV_TILT_DEG
    width: int = FPV_WIDTH
    height: int = FPV_HEIGHT
    near: float = 0.1
    far: float = 150.0
    msaa: int = 0


#: The default camera (module constant so that it can be a default argument).
DEFAULT_CAMERA = CameraConfig()

# ------------------------------------------------------------------------------------------------
# Look: colours (linear 0..1 RGB), sizes
# ------------------------------------------------------------------------------------------------

SKY_ZENITH = (0.33, 0.55, 0.86)
SKY_MID = (0.55, 0.71, 0.91)
HAZE = (0.80, 0.85, 0.90)
GRASS = (0.29, 0.44, 0.19)
ASPHALT = (0.31, 0.32, 0.34)
MARKING = (0.93, 0.93, 0.90)
TRUNK = (0.36, 0.25, 0.15)
CONIFER = (0.12, 0.31, 0.15)
DECIDUOUS = (0.24, 0.46, 0.17)
#: Direction towards the sun (world frame) and the lighting terms; faces of a box differ visibly.
SUN = np.array([0.35, 0.55, 0.76]) / np.linalg.norm([0.35, 0.55, 0.76])
AMBIENT, DIFFUSE = 0.52, 0.48
#: Haze starts at this fraction of the far plane and is complete at the far plane.
FOG_START = 0.55

ROAD_Z = 0.01  # road surface above the ground plane [m]
MARKING_Z = 0.015  # markings above the road [m]
#: Paint width [m] of each marking stroke kind (``render.markings``): lane line, broad line, stop.
STROKE_WIDTH_M = {LINE: 0.12, BROAD: 0.25, STOP: 0.5}
TILE = 50.0  # culling tile size [m]
GROUND_CELL = 8.0  # colour-variation grid of the grass [m]
MAX_SEGMENT = 8.0  # road/marking pieces are at most this long, so tiles cull them well [m]

#: CommonRoad obstacle type -> (mesh, height [m], colour). Lengths and widths come from the file.
OBSTACLE_CLASSES: dict[str, tuple[str, float, tuple[float, float, float]]] = {
    "car": ("car", 1.5, (0.16, 0.32, 0.80)),
    "taxi": ("car", 1.5, (0.95, 0.78, 0.08)),
    "parkedVehicle": ("car", 1.5, (0.62, 0.64, 0.68)),
    "priorityVehicle": ("car", 1.9, (0.95, 0.95, 0.95)),
    "truck": ("truck", 3.5, (0.88, 0.46, 0.10)),
    "bus": ("bus", 3.2, (0.92, 0.76, 0.10)),
    "train": ("bus", 4.0, (0.62, 0.10, 0.10)),
    "bicycle": ("bicycle", 1.7, (0.85, 0.14, 0.66)),
    "motorcycle": ("bicycle", 1.5, (0.48, 0.12, 0.58)),
    "pedestrian": ("pedestrian", 1.8, (0.86, 0.14, 0.12)),
    "constructionZone": ("box", 1.0, (0.96, 0.50, 0.05)),
    "roadBoundary": ("box", 0.8, (0.55, 0.55, 0.55)),
    "median_strip": ("box", 0.5, (0.50, 0.52, 0.50)),
    "pillar": ("box", 3.0, (0.60, 0.60, 0.60)),
    "building": ("box", 8.0, (0.72, 0.66, 0.60)),
    "unknown": ("box", 1.5, (0.58, 0.22, 0.80)),
}
_MESHES = ("car", "truck", "bus", "bicycle", "pedestrian", "box")
_MAX_WIDTH = {"bicycle": 0.8, "pedestrian": 0.7}

# ------------------------------------------------------------------------------------------------
# Camera model (shared by the renderer and project_points)
# ------------------------------------------------------------------------------------------------


def _camera_pose(ego: EgoState, camera: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """Camera centre (world, 3) and rotation rows (right, up, forward) of the camera."""
    h, t = ego.heading, math.radians(camera.tilt_deg)
    ch, sh, ct, st = math.cos(h), math.sin(h), math.cos(t), math.sin(t)
    centre = np.array(
        [ego.x + camera.forward_m * ch, ego.y + camera.forward_m * sh, camera.height_m]
    )
    forward = np.array([ch * ct, sh * ct, -st])
    right = np.array([sh, -ch, 0.0])
    up = np.cross(right, forward)
    return centre, np.stack([right, up, forward])


def _focal_ndc(camera: CameraConfig) -> tuple[float, float]:
    """Focal lengths in normalised device coordinates (x, y) for square pixels."""
    fx = 1.0 / math.tan(math.radians(camera.hfov_deg) / 2.0)
    return fx, fx * camera.width / camera.height


def project_points(
    points_world: np.ndarray, ego: EgoState, camera: CameraConfig = DEFAULT_CAMERA
) -> np.ndarray:
    """Pixel coordinates (col, row) of world points as the renderer draws them.

    ``points_world``: (N, 2) points on the ground or (N, 3) with heights. Coordinates are continuous:
    pixel ``img[r, c]`` covers ``c <= col < c + 1``, ``r <= row < r + 1`` (row 0 at the top).
    Points behind the camera (nearer than the near plane along the view axis) give NaN.
    """
    p = np.asarray(points_world, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    centre, rot = _camera_pose(ego, camera)
    c = (p - centre) @ rot.T  # x right, y up, z forward
    fx, fy = _focal_ndc(camera)
    out = np.full((len(p), 2), np.nan)
    ok = c[:, 2] > camera.near
    out[ok, 0] = 0.5 * camera.width * (1.0 + fx * c[ok, 0] / c[ok, 2])
    out[ok, 1] = 0.5 * camera.height * (1.0 - fy * c[ok, 1] / c[ok, 2])
    return out


def _view_proj(ego: EgoState, camera: CameraConfig, origin: np.ndarray) -> np.ndarray:
    """OpenGL projection x view matrix (row-major) for world coordinates relative to ``origin``."""
    centre, rot = _camera_pose(ego, camera)
    centre = centre - np.array([origin[0], origin[1], 0.0])
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = rot[0], rot[1], -rot[2]
    view[:3, 3] = -view[:3, :3] @ centre
    fx, fy = _focal_ndc(camera)
    n, f = camera.near, camera.far
    proj = np.zeros((4, 4))
    proj[0, 0], proj[1, 1] = fx, fy
    proj[2, 2], proj[2, 3] = (f + n) / (n - f), 2.0 * f * n / (n - f)
    proj[3, 2] = -1.0
    return proj @ view


# ------------------------------------------------------------------------------------------------
# Road geometry and vegetation (pure functions, cached per network)
# ------------------------------------------------------------------------------------------------


_TREE_CACHE: OrderedDict[tuple, tuple[LaneletNetwork, np.ndarray]] = OrderedDict()
_TREE_CACHE_SIZE = 8


def place_trees(
    lanelet_network: LaneletNetwork,
    seed: int,
    min_dist: float = 4.0,
    max_dist: float = 18.0,
    density: float = 0.12,
    min_spacing: float = 3.5,
) -> np.ndarray:
    """Procedural trees beside the road: (N, 3) rows ``x, y, height`` in scenario coordinates.

    Trunks stand ``min_dist``..``max_dist`` m from the nearest road edge (distance to
    ``road_union``, so never on any road surface), at least ``min_spacing`` m apart, about
    ``density`` trees per metre of road edge (both sides of a road count). Heights are 4-11 m; a
    crown's radius is at most 0.3 x height < 4 m, so no crown overhangs the road. Deterministic in
    (network, seed, parameters) and cached per network.
    """
    key = (id(lanelet_network), int(seed), min_dist, max_dist, density, min_spacing)
    hit = _TREE_CACHE.get(key)
    if hit is not None and hit[0] is lanelet_network:
        _TREE_CACHE.move_to_end(key)
        return hit[1].copy()
    trees = _place_trees(lanelet_network, seed, min_dist, max_dist, density, min_spacing)
    _TREE_CACHE[key] = (lanelet_network, trees)
    while len(_TREE_CACHE) > _TREE_CACHE_SIZE:
        _TREE_CACHE.popitem(last=False)
    return trees.copy()


def _boundary_segments(geom: shapely.Geometry) -> tuple[np.ndarray, np.ndarray]:
    """Start points and vectors of all boundary segments of a (multi)polygon."""
    starts, vecs = [], []
    for line in shapely.get_parts(shapely.boundary(geom)):
        for ring in shapely.get_parts(line):
            xy = shapely.get_coordinates(ring)
            if len(xy) >= 2:
                starts.append(xy[:-1])
                vecs.append(np.diff(xy, axis=0))
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.vstack(starts), np.vstack(vecs)


def _place_trees(
    network: LaneletNetwork,
    seed: int,
    min_dist: float,
    max_dist: float,
    density: float,
    min_spacing: float,
) -> np.ndarray:
    union = road_union(network)
    if union.is_empty:
        return np.zeros((0, 3))
    starts, vecs = _boundary_segments(union)
    seg_len = np.hypot(vecs[:, 0], vecs[:, 1])
    keep = seg_len > 1e-6
    starts, vecs, seg_len = starts[keep], vecs[keep], seg_len[keep]
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = cum[-1]
    target = int(round(density * total))
    if target == 0:
        return np.zeros((0, 3))
    rng = np.random.default_rng([int(seed) & 0x7FFFFFFF, 0x7EE5])
    # Candidates: a random point of the edge, pushed a random distance along the edge normal to a
    # random side; exact distance tests below reject those that end on or too near any road.
    n_cand = 4 * target + 16
    s = rng.uniform(0.0, total, n_cand)
    side = rng.choice([-1.0, 1.0], n_cand)
    off = rng.uniform(min_dist, max_dist, n_cand)
    height = rng.uniform(4.0, 11.0, n_cand)
    seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg_len) - 1)
    u = (s - cum[seg]) / seg_len[seg]
    base = starts[seg] + u[:, None] * vecs[seg]
    normal = np.column_stack([-vecs[seg, 1], vecs[seg, 0]]) / seg_len[seg, None]
    pts = base + (side * off)[:, None] * normal
    shapely.prepare(union)
    dist = shapely.distance(union, shapely.points(pts))
    ok = (dist >= min_dist + 1e-6) & (dist <= max_dist - 1e-6)
    pts, height = pts[ok], height[ok]
    kept: list[int] = []
    grid: dict[tuple[int, int], list[int]] = {}
    r2 = min_spacing * min_spacing
    for i, (x, y) in enumerate(pts):
        gx, gy = int(math.floor(x / min_spacing)), int(math.floor(y / min_spacing))
        clash = False
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for j in grid.get((gx + dx, gy + dy), ()):
                    if (pts[j, 0] - x) ** 2 + (pts[j, 1] - y) ** 2 < r2:
                        clash = True
                        break
                if clash:
                    break
            if clash:
                break
        if not clash:
            kept.append(i)
            grid.setdefault((gx, gy), []).append(i)
            if len(kept) >= target:
                break
    idx = np.asarray(kept, dtype=int)
    return np.column_stack([pts[idx], height[idx]]) if len(idx) else np.zeros((0, 3))


def _densify(poly: np.ndarray, max_seg: float) -> np.ndarray:
    """Polyline with extra points so that no segment is longer than ``max_seg``."""
    poly = np.asarray(poly, dtype=float)
    if len(poly) < 2:
        return poly
    seg = np.hypot(*np.diff(poly, axis=0).T)
    k = np.maximum(1, np.ceil(seg / max_seg).astype(int))
    parts = [
        poly[i] + np.outer(np.arange(k[i]) / k[i], poly[i + 1] - poly[i]) for i in range(len(seg))
    ]
    return np.vstack([*parts, poly[-1:]])


def _road_triangles(network: LaneletNetwork) -> np.ndarray:
    """(T, 3, 2) road surface triangles: every lanelet as a strip between its bounds."""
    tris = []
    for la in network.lanelets:
        left, right = np.asarray(la.left_vertices, float), np.asarray(la.right_vertices, float)
        if len(left) < 2 or len(right) < 2:
            continue
        if len(left) != len(right):  # resample both bounds to a common count
            n = max(len(left), len(right))
            left, right = _resample_n(left, n), _resample_n(right, n)
        seg = np.maximum(np.hypot(*np.diff(left, axis=0).T), np.hypot(*np.diff(right, axis=0).T))
        k = np.maximum(1, np.ceil(seg / MAX_SEGMENT).astype(int))
        idx = np.repeat(np.arange(len(seg)), k)
        frac = np.concatenate([np.arange(kk) / kk for kk in k])
        lp = left[idx] + frac[:, None] * (left[idx + 1] - left[idx])
        rp = right[idx] + frac[:, None] * (right[idx + 1] - right[idx])
        lp, rp = np.vstack([lp, left[-1:]]), np.vstack([rp, right[-1:]])
        a, b, c, d = lp[:-1], rp[:-1], rp[1:], lp[1:]
        tris.append(np.stack([a, b, c], axis=1))
        tris.append(np.stack([a, c, d], axis=1))
    return np.concatenate(tris) if tris else np.zeros((0, 3, 2))


def _resample_n(poly: np.ndarray, n: int) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
    g = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(g, s, poly[:, 0]), np.interp(g, s, poly[:, 1])])


def _polyline_normals(p: np.ndarray) -> np.ndarray:
    d = np.gradient(p, axis=0)
    n = np.column_stack([-d[:, 1], d[:, 0]])
    return n / np.maximum(np.hypot(n[:, 0], n[:, 1]), 1e-9)[:, None]


def marking_triangles(strokes: list[Stroke]) -> np.ndarray:
    """(T, 3, 2) world triangles of marking strokes: each a strip of its kind's paint width."""
    tris = []
    for stroke in strokes:
        pts = np.asarray(stroke.line, dtype=float)
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
        pts = pts[keep]
        if len(pts) < 2:
            continue
        line = _densify(pts, MAX_SEGMENT)
        n = _polyline_normals(line) * (0.5 * STROKE_WIDTH_M[stroke.kind])
        lo, hi = line - n, line + n
        a, b, c, e = lo[:-1], lo[1:], hi[1:], hi[:-1]
        tris.append(np.stack([a, b, c], axis=1))
        tris.append(np.stack([a, c, e], axis=1))
    return np.concatenate(tris) if tris else np.zeros((0, 3, 2))


# ------------------------------------------------------------------------------------------------
# Meshes
# ------------------------------------------------------------------------------------------------

_BOX_FACES = (  # outward normal, four corners (CCW seen from outside) in a unit cube [0, 1]^3
    ((1, 0, 0), ((1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1))),
    ((-1, 0, 0), ((0, 1, 0), (0, 0, 0), (0, 0, 1), (0, 1, 1))),
    ((0, 1, 0), ((1, 1, 0), (0, 1, 0), (0, 1, 1), (1, 1, 1))),
    ((0, -1, 0), ((0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1))),
    ((0, 0, 1), ((0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))),
    ((0, 0, -1), ((0, 1, 0), (1, 1, 0), (1, 0, 0), (0, 0, 0))),
)


def _box(lo: tuple, hi: tuple, mode: float) -> np.ndarray:
    """(36, 7) vertices ``pos, normal, mode`` of an axis-aligned box."""
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    rows = []
    for normal, corners in _BOX_FACES:
        q = [lo_a + np.asarray(c, float) * (hi_a - lo_a) for c in corners]
        for v in (q[0], q[1], q[2], q[0], q[2], q[3]):
            rows.append([*v, *normal, mode])
    return np.asarray(rows)


# colour modes of the obstacle meshes (see the instanced shader)
_BODY, _GLASS, _TYRE, _SHADOW, _SKIN = 0.0, 1.0, 2.0, 3.0, 4.0


def _shadow(pad: float = 0.06) -> np.ndarray:
    """A dark footprint quad just above the road under an object (fake contact shadow)."""
    a, b = -0.5 - pad, 0.5 + pad
    q = [(a, a, 0.004), (b, a, 0.004), (b, b, 0.004), (a, b, 0.004)]
    return np.asarray([[*q[i], 0, 0, 1, _SHADOW] for i in (0, 1, 2, 0, 2, 3)])


def _wheels(xs: tuple, radius_z: float, width: float = 0.16) -> list[np.ndarray]:
    out = []
    for x in xs:
        for y0 in (-0.5, 0.5 - width):
            out.append(_box((x - 0.09, y0, 0.0), (x + 0.09, y0 + width, radius_z), _TYRE))
    return out


def _obstacle_mesh(kind: str) -> np.ndarray:
    """Unit mesh of an obstacle class: x, y in [-0.5, 0.5] (scaled by length, width), z in [0, 1]."""
    if kind == "car":
        parts = [
            _shadow(),
            _box((-0.5, -0.5, 0.16), (0.5, 0.5, 0.55), _BODY),
            _box((-0.36, -0.44, 0.55), (0.2, 0.44, 0.93), _GLASS),
            _box((-0.37, -0.45, 0.93), (0.18, 0.45, 1.0), _BODY),
            *_wheels((-0.32, 0.32), 0.26),
        ]
    elif kind == "truck":
        parts = [
            _shadow(),
            _box((-0.5, -0.5, 0.12), (0.26, 0.5, 1.0), _BODY),
            _box((0.29, -0.48, 0.12), (0.5, 0.48, 0.5), _BODY),
            _box((0.29, -0.47, 0.5), (0.49, 0.47, 0.72), _GLASS),
            _box((0.29, -0.48, 0.72), (0.5, 0.48, 0.8), _BODY),
            _box((0.26, -0.3, 0.12), (0.29, 0.3, 0.4), _TYRE),
            *_wheels((-0.4, -0.25, 0.38), 0.14, width=0.2),
        ]
    elif kind == "bus":
        parts = [
            _shadow(),
            _box((-0.5, -0.5, 0.1), (0.5, 0.5, 0.5), _BODY),
            _box((-0.49, -0.49, 0.5), (0.5, 0.49, 0.86), _GLASS),
            _box((-0.5, -0.5, 0.86), (0.5, 0.5, 1.0), _BODY),
            *_wheels((-0.3, 0.35), 0.15, width=0.2),
        ]
    elif kind == "bicycle":
        parts = [
            _shadow(0.02),
            _box((-0.5, -0.1, 0.0), (-0.12, 0.1, 0.4), _TYRE),
            _box((0.12, -0.1, 0.0), (0.5, 0.1, 0.4), _TYRE),
            _box((-0.3, -0.12, 0.3), (0.3, 0.12, 0.45), _BODY),
            _box((-0.2, -0.3, 0.45), (0.05, 0.3, 0.85), _BODY),
            _box((-0.14, -0.16, 0.86), (0.0, 0.16, 1.0), _SKIN),
        ]
    elif kind == "pedestrian":
        parts = [
            _shadow(0.05),
            _box((-0.25, -0.4, 0.0), (0.25, -0.05, 0.5), _GLASS),
            _box((-0.25, 0.05, 0.0), (0.25, 0.4, 0.5), _GLASS),
            _box((-0.4, -0.5, 0.5), (0.4, 0.5, 0.84), _BODY),
            _box((-0.25, -0.25, 0.86), (0.25, 0.25, 1.0), _SKIN),
        ]
    else:
        parts = [_box((-0.5, -0.5, 0.0), (0.5, 0.5, 1.0), _BODY)]
    return np.concatenate(parts).astype("f4")


def _prism(n: int, r0: float, r1: float, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """Flat-shaded side of a truncated cone (r1 = 0: a cone) as positions and normals (T*3, 3)."""
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    ca, sa = np.cos(a), np.sin(a)
    pos, nor = [], []
    slope = (r0 - r1) / max(z1 - z0, 1e-9)
    for i in range(n):
        p00 = (r0 * ca[i], r0 * sa[i], z0)
        p10 = (r0 * ca[i + 1], r0 * sa[i + 1], z0)
        p01 = (r1 * ca[i], r1 * sa[i], z1)
        p11 = (r1 * ca[i + 1], r1 * sa[i + 1], z1)
        am = 0.5 * (a[i] + a[i + 1])
        nv = np.array([math.cos(am), math.sin(am), slope])
        nv /= np.linalg.norm(nv)
        quad = [p00, p10, p11, p00, p11, p01] if r1 > 0 else [p00, p10, p11]
        pos += quad
        nor += [nv] * len(quad)
    return np.asarray(pos), np.asarray(nor)


def _disc(n: int, r: float, z: float, down: bool = True) -> tuple[np.ndarray, np.ndarray]:
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    pos = []
    for i in range(n):
        p1 = (r * math.cos(a[i]), r * math.sin(a[i]), z)
        p2 = (r * math.cos(a[i + 1]), r * math.sin(a[i + 1]), z)
        pos += [(0.0, 0.0, z), p2, p1] if down else [(0.0, 0.0, z), p1, p2]
    nz = -1.0 if down else 1.0
    return np.asarray(pos), np.tile([0.0, 0.0, nz], (len(pos), 1))


def _icosphere() -> tuple[np.ndarray, np.ndarray]:
    """Unit icosahedron (flat shaded) as positions and normals."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array(
        [
            [-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
            [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
            [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1],
        ],
        dtype=float,
    )  # fmt: skip
    v /= np.linalg.norm(v, axis=1)[:, None]
    f = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
        (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
        (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    pos, nor = [], []
    for a, b, c in f:
        tri = v[[a, b, c]]
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        n /= np.linalg.norm(n)
        if np.dot(n, tri.mean(axis=0)) < 0:  # make it face outwards, counter-clockwise
            tri, n = tri[[0, 2, 1]], -n
        pos += list(tri)
        nor += [n] * 3
    return np.asarray(pos), np.asarray(nor)


def _tree_templates() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Unit-height tree meshes (positions, normals, is_crown) : conifer and deciduous."""
    out = []
    # conifer: thin trunk, two stacked cones
    tp, tn = _prism(6, 0.035, 0.03, 0.0, 0.3)
    c1p, c1n = _prism(8, 0.28, 0.0, 0.2, 0.72)
    b1p, b1n = _disc(8, 0.28, 0.2)
    c2p, c2n = _prism(8, 0.2, 0.0, 0.5, 1.0)
    b2p, b2n = _disc(8, 0.2, 0.5)
    pos = np.vstack([tp, c1p, b1p, c2p, b2p])
    nor = np.vstack([tn, c1n, b1n, c2n, b2n])
    crown = np.concatenate([np.zeros(len(tp)), np.ones(len(pos) - len(tp))])
    out.append((pos, nor, crown))
    # deciduous: trunk and a low-poly ball crown (radius 0.3 at height 0.68)
    tp, tn = _prism(6, 0.045, 0.035, 0.0, 0.5)
    sp, sn = _icosphere()
    sp = sp * np.array([0.3, 0.3, 0.3]) + np.array([0.0, 0.0, 0.68])
    pos = np.vstack([tp, sp])
    nor = np.vstack([tn, sn])
    crown = np.concatenate([np.zeros(len(tp)), np.ones(len(sp))])
    out.append((pos, nor, crown))
    return out


def _tree_vertices(trees: np.ndarray, seed: int) -> np.ndarray:
    """(V, 9) ``pos, normal, colour`` of all trees (scenario coordinates)."""
    if len(trees) == 0:
        return np.zeros((0, 9))
    rng = np.random.default_rng([int(seed) & 0x7FFFFFFF, 0x7EE6])
    kinds = rng.integers(0, 2, len(trees))
    angles = rng.uniform(0.0, 2.0 * math.pi, len(trees))
    shade = rng.uniform(0.8, 1.15, len(trees))
    chunks = []
    for k, (pos, nor, crown) in enumerate(_tree_templates()):
        sel = np.flatnonzero(kinds == k)
        if len(sel) == 0:
            continue
        c, s = np.cos(angles[sel]), np.sin(angles[sel])
        h = trees[sel, 2]
        px = pos[None, :, 0] * h[:, None]
        py = pos[None, :, 1] * h[:, None]
        wx = c[:, None] * px - s[:, None] * py + trees[sel, 0, None]
        wy = s[:, None] * px + c[:, None] * py + trees[sel, 1, None]
        wz = pos[None, :, 2] * h[:, None]
        nx = c[:, None] * nor[None, :, 0] - s[:, None] * nor[None, :, 1]
        ny = s[:, None] * nor[None, :, 0] + c[:, None] * nor[None, :, 1]
        nz = np.broadcast_to(nor[None, :, 2], nx.shape)
        leaf = np.asarray(CONIFER if k == 0 else DECIDUOUS)
        col = np.where(
            crown[None, :, None] > 0,
            leaf[None, None, :] * shade[sel, None, None],
            np.asarray(TRUNK)[None, None, :],
        )
        col = np.broadcast_to(col, (*wx.shape, 3))
        v = np.concatenate([np.stack([wx, wy, wz, nx, ny, nz], axis=-1), col], axis=-1)
        chunks.append(v.reshape(-1, 9))
    return np.concatenate(chunks)


def _flat_vertices(tris: np.ndarray, z: float, colour: tuple) -> np.ndarray:
    """(T*3, 9) vertices of flat triangles at height ``z``, normal up."""
    n = tris.shape[0] * 3
    v = np.empty((n, 9))
    v[:, :2] = tris.reshape(-1, 2)
    v[:, 2] = z
    v[:, 3:6] = (0.0, 0.0, 1.0)
    v[:, 6:9] = colour
    return v


# ------------------------------------------------------------------------------------------------
# OpenGL
# ------------------------------------------------------------------------------------------------

# Lighting and haze are computed per vertex (every piece of geometry is at most a few metres
# long, and haze varies slowly), so the fragment shader only passes the colour through: on
# llvmpipe fragment work dominates the frame.
_LIGHT = f"""
uniform vec2 u_cam;
uniform vec3 u_haze;
uniform vec2 u_fog;
const vec3 SUN = vec3({SUN[0]:.6f}, {SUN[1]:.6f}, {SUN[2]:.6f});
float light(vec3 n) {{ return {AMBIENT:.4f} + {DIFFUSE:.4f} * max(dot(n, SUN), 0.0); }}
vec3 haze(vec3 c, vec2 w) {{ return mix(c, u_haze, smoothstep(u_fog.x, u_fog.y, distance(w, u_cam))); }}
"""

_STATIC_VERT = (
    """
#version 330
uniform mat4 u_mvp;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_color;
out vec3 v_color;
"""
    + _LIGHT
    + """
void main() {
    v_color = haze(in_color * light(in_normal), in_pos.xy);
    gl_Position = u_mvp * vec4(in_pos, 1.0);
}
"""
)

_GROUND_VERT = (
    """
#version 330
uniform mat4 u_mvp;
uniform vec2 u_offset;
uniform vec3 u_grass;
uniform float u_cell;
in vec2 in_pos;
out vec3 v_color;
"""
    + _LIGHT
    + """
void main() {
    vec2 w = in_pos + u_offset;
    vec2 cell = floor(w / u_cell + 0.5);
    float h = fract(sin(dot(cell, vec2(12.9898, 78.233))) * 43758.5453);
    float g = fract(sin(dot(cell, vec2(39.3468, 11.135))) * 24634.6345);
    vec3 c = u_grass * (0.86 + 0.24 * h) + vec3(0.05, 0.03, 0.0) * (g - 0.5);
    v_color = haze(c * light(vec3(0.0, 0.0, 1.0)), w);
    gl_Position = u_mvp * vec4(w, 0.0, 1.0);
}
"""
)

_INSTANCE_VERT = (
    """
#version 330
uniform mat4 u_mvp;
in vec3 in_pos;
in vec3 in_normal;
in float in_mode;
in vec3 i_pos;
in vec2 i_rot;
in vec3 i_size;
in vec3 i_color;
out vec3 v_color;
"""
    + _LIGHT
    + """
void main() {
    vec3 p = in_pos * i_size;
    vec3 w = vec3(i_rot.x * p.x - i_rot.y * p.y, i_rot.y * p.x + i_rot.x * p.y, p.z) + i_pos;
    vec3 n = normalize(in_normal / i_size);
    n = vec3(i_rot.x * n.x - i_rot.y * n.y, i_rot.y * n.x + i_rot.x * n.y, n.z);
    vec3 base = i_color;
    if (in_mode > 3.5) base = vec3(0.86, 0.67, 0.54);
    else if (in_mode > 2.5) base = vec3(0.10, 0.10, 0.11);
    else if (in_mode > 1.5) base = vec3(0.07, 0.07, 0.07);
    else if (in_mode > 0.5) base = vec3(0.13, 0.16, 0.20);
    v_color = haze(in_mode > 2.5 && in_mode < 3.5 ? base : base * light(n), w.xy);
    gl_Position = u_mvp * vec4(w, 1.0);
}
"""
)

_SKY_VERT = """
#version 330
in vec2 in_ndc;
in vec3 in_color;
out vec3 v_color;
void main() { v_color = in_color; gl_Position = vec4(in_ndc, 0.999, 1.0); }
"""

_COLOR_FRAG = """
#version 330
in vec3 v_color;
out vec4 f_color;
void main() { f_color = vec4(v_color, 1.0); }
"""

_CTX = None
_CTX_PID: int | None = None
_PROGRAMS: dict[str, object] = {}


def _context():
    """The process's headless GL context (re-created after a fork: GL contexts do not survive it)."""
    global _CTX, _CTX_PID
    if _CTX is None or os.getpid() != _CTX_PID:
        moderngl = require("moderngl")  # the [fpv] extra

        try:
            _CTX = moderngl.create_context(standalone=True, backend="egl")
        except Exception:  # no EGL: fall back to the platform default (GLX/WGL/CGL)
            _CTX = moderngl.create_context(standalone=True)
        _CTX_PID = os.getpid()
        _PROGRAMS.clear()
    return _CTX


def _programs(ctx) -> dict[str, object]:
    if not _PROGRAMS:
        _PROGRAMS["static"] = ctx.program(vertex_shader=_STATIC_VERT, fragment_shader=_COLOR_FRAG)
        _PROGRAMS["ground"] = ctx.program(vertex_shader=_GROUND_VERT, fragment_shader=_COLOR_FRAG)
        _PROGRAMS["instance"] = ctx.program(
            vertex_shader=_INSTANCE_VERT, fragment_shader=_COLOR_FRAG
        )
        _PROGRAMS["sky"] = ctx.program(vertex_shader=_SKY_VERT, fragment_shader=_COLOR_FRAG)
    return _PROGRAMS


def _set(prog, name: str, value) -> None:
    member = prog.get(name, None)
    if member is not None:
        member.value = value


class _TiledLayer:
    """Triangles sorted by culling tile in one VBO; draws the visible tiles as merged ranges."""

    def __init__(self, ctx, prog, verts: np.ndarray, tile_index: np.ndarray, n_tiles: int):
        order = np.argsort(tile_index, kind="stable")
        tri = verts.reshape(-1, 3, verts.shape[1])[order]
        tile_index = tile_index[order]
        counts = np.bincount(tile_index, minlength=n_tiles) * 3
        self.first = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self.count = counts
        self.n_vertices = int(counts.sum())
        self.vbo = self.vao = None
        if self.n_vertices:
            self.vbo = ctx.buffer(np.ascontiguousarray(tri.reshape(-1, verts.shape[1]), dtype="f4"))
            self.vao = ctx.vertex_array(
                prog, [(self.vbo, "3f 3f 3f", "in_pos", "in_normal", "in_color")]
            )

    def draw(self, visible: np.ndarray) -> None:
        if self.vao is None:
            return
        sel = visible & (self.count > 0)
        if not sel.any():
            return
        first, count = self.first[sel], self.count[sel]
        end = first + count
        breaks = np.flatnonzero(first[1:] != end[:-1]) + 1
        starts = np.concatenate([[0], breaks])
        stops = np.concatenate([breaks, [len(first)]])
        for a, b in zip(starts, stops, strict=True):
            self.vao.render(first=int(first[a]), vertices=int(end[b - 1] - first[a]))

    def release(self) -> None:
        for obj in (self.vao, self.vbo):
            if obj is not None:
                obj.release()


class FpvRenderer:
    """Renders ``RenderScene``s of one lanelet network from the ego's roof camera.

    Build once per network (static geometry and trees go to GPU buffers) and call ``render`` per
    frame. Obstacles containing the camera position are skipped (the camera would be inside them).
    """

    def __init__(
        self, lanelet_network: LaneletNetwork, seed: int, camera: CameraConfig = DEFAULT_CAMERA
    ):
        moderngl = require("moderngl")  # the [fpv] extra

        self.camera = camera
        self.seed = int(seed)
        self.lanelet_network = lanelet_network
        self.ctx = ctx = _context()
        self._mgl = moderngl
        progs = _programs(ctx)
        self._prog_static, self._prog_ground = progs["static"], progs["ground"]
        self._prog_inst, self._prog_sky = progs["instance"], progs["sky"]

        road = _road_triangles(lanelet_network)
        # the marking strokes this renderer paints (``render.markings``, shared with the BEV)
        self.strokes = map_strokes(lanelet_network)
        marks = marking_triangles(self.strokes)
        self.trees = place_trees(lanelet_network, self.seed)
        pts = [t.reshape(-1, 2) for t in (road, marks) if len(t)]
        allp = np.vstack(pts) if pts else np.zeros((1, 2))
        self.origin = np.round(0.5 * (allp.min(axis=0) + allp.max(axis=0)), 0)
        o = self.origin
        road_v = _flat_vertices(road - o, ROAD_Z, ASPHALT)
        mark_v = _flat_vertices(marks - o, MARKING_Z, MARKING)
        tree_v = _tree_vertices(self.trees, self.seed)
        tree_v[:, :2] -= o
        tris_xy = [v.reshape(-1, 3, 9)[:, :, :2].mean(axis=1) for v in (road_v, mark_v, tree_v)]
        keys = [np.floor(c / TILE).astype(np.int64) for c in tris_xy]
        allk = np.vstack([k for k in keys if len(k)] or [np.zeros((0, 2), np.int64)])
        uniq, inv = np.unique(allk, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        self._tile_centres = (uniq + 0.5) * TILE
        splits = np.cumsum([len(k) for k in keys])[:-1]
        inv_road, inv_mark, inv_tree = np.split(inv, splits)
        n = len(uniq)
        self._road = _TiledLayer(ctx, self._prog_static, road_v, inv_road, n)
        self._marks = _TiledLayer(ctx, self._prog_static, mark_v, inv_mark, n)
        self._tree_layer = _TiledLayer(ctx, self._prog_static, tree_v, inv_tree, n)

        # ground: a grass grid that follows the camera in steps of one cell
        half = camera.far + 2.0 * GROUND_CELL
        m = int(math.ceil(half / GROUND_CELL))
        g = np.arange(-m, m + 1) * GROUND_CELL
        gx, gy = np.meshgrid(g, g)
        grid = np.stack([gx, gy], axis=-1)
        a, b, c, d = grid[:-1, :-1], grid[:-1, 1:], grid[1:, 1:], grid[1:, :-1]
        ground = np.stack([a, b, c, a, c, d], axis=2).reshape(-1, 2).astype("f4")
        self._ground_vbo = ctx.buffer(ground)
        self._ground_vao = ctx.vertex_array(self._prog_ground, [(self._ground_vbo, "2f", "in_pos")])

        # sky: a gradient over the upper part of the frame, haze below the horizon
        _, fy = _focal_ndc(camera)
        t = math.radians(camera.tilt_deg)
        y_h = fy * math.tan(t)  # NDC row of the horizon
        y_b = max(-1.0, fy * math.tan(t - math.radians(3.0)))
        y_m = y_h + 0.35 * (1.0 - y_h)
        rows = [(y_b, HAZE), (y_h, HAZE), (y_m, SKY_MID), (1.0, SKY_ZENITH)]
        sky = []
        for (ya, ca), (yb, cb) in itertools.pairwise(rows):
            q = [(-1.0, ya, *ca), (1.0, ya, *ca), (1.0, yb, *cb), (-1.0, yb, *cb)]
            sky += [q[0], q[1], q[2], q[0], q[2], q[3]]
        self._sky_vbo = ctx.buffer(np.asarray(sky, dtype="f4"))
        self._sky_vao = ctx.vertex_array(
            self._prog_sky, [(self._sky_vbo, "2f 3f", "in_ndc", "in_color")]
        )

        # obstacles: one unit mesh per class group, instanced
        self._mesh_vbo, self._inst_vbo, self._inst_vao, self._inst_cap = {}, {}, {}, {}
        for kind in _MESHES:
            self._mesh_vbo[kind] = ctx.buffer(_obstacle_mesh(kind))
            self._make_instances(kind, 64)
        self._poly_boxes: dict[tuple[int, bytes], tuple[float, float, float, float, float]] = {}

        samples = int(camera.msaa)
        size = (camera.width, camera.height)
        self._fbo = ctx.framebuffer(
            color_attachments=[ctx.renderbuffer(size, 3, samples=samples)],
            depth_attachment=ctx.depth_renderbuffer(size, samples=samples),
        )
        self._resolve = (
            ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 3)]) if samples else None
        )
        self._released = False
        self._checked_network: int | None = None

    # -- per frame ----------------------------------------------------------------------------

    def _make_instances(self, kind: str, capacity: int) -> None:
        old = self._inst_vao.get(kind)
        if old is not None:
            old.release()
            self._inst_vbo[kind].release()
        self._inst_cap[kind] = capacity
        self._inst_vbo[kind] = self.ctx.buffer(reserve=capacity * 11 * 4, dynamic=True)
        self._inst_vao[kind] = self.ctx.vertex_array(
            self._prog_inst,
            [
                (self._mesh_vbo[kind], "3f 3f 1f", "in_pos", "in_normal", "in_mode"),
                (self._inst_vbo[kind], "3f 2f 3f 3f/i", "i_pos", "i_rot", "i_size", "i_color"),
            ],
        )

    def _visible_tiles(self, cam_xy: np.ndarray, heading: float) -> np.ndarray:
        """Tiles whose bounding circle (plus the longest piece's overhang) meets the view wedge."""
        if len(self._tile_centres) == 0:
            return np.zeros(0, dtype=bool)
        rel = self._tile_centres - cam_xy
        dist = np.hypot(rel[:, 0], rel[:, 1])
        r = TILE * math.sqrt(0.5) + MAX_SEGMENT
        fwd = np.array([math.cos(heading), math.sin(heading)])
        cos_a = (rel @ fwd) / np.maximum(dist, 1e-9)
        half = math.radians(self.camera.hfov_deg) / 2.0
        spread = half + np.arcsin(np.clip(r / np.maximum(dist, 1e-9), 0.0, 1.0))
        in_wedge = cos_a >= np.cos(np.minimum(spread, math.pi))
        return (dist < self.camera.far + r) & ((dist <= r) | in_wedge)

    def _obstacle_instances(self, scene: RenderScene, cam_xy: np.ndarray) -> dict[str, np.ndarray]:
        """Instance rows ``x, y, z, cos, sin, length, width, height, r, g, b`` per mesh kind."""
        obs = scene.obstacles
        t = scene.time_step
        idx = obs.present(t)
        rows: dict[str, list] = {k: [] for k in _MESHES}
        if len(idx) == 0:
            return {}
        cam_world = cam_xy + self.origin
        reach = self.camera.far + 30.0
        for k in idx:
            x, y, h = float(obs.x[k, t]), float(obs.y[k, t]), float(obs.heading[k, t])
            length, width = float(obs.length[k]), float(obs.width[k])
            oid = int(obs.ids[k])
            poly = obs.polygons.get(oid)
            if poly is not None:
                x, y, h, length, width = self._polygon_box(oid, poly)
            if abs(x - cam_world[0]) > reach + length or abs(y - cam_world[1]) > reach + length:
                continue
            c, s = math.cos(h), math.sin(h)
            dx, dy = cam_world[0] - x, cam_world[1] - y
            if abs(c * dx + s * dy) < 0.5 * length and abs(-s * dx + c * dy) < 0.5 * width:
                continue  # the camera is inside this obstacle
            kind, height, colour = OBSTACLE_CLASSES.get(obs.types[k], OBSTACLE_CLASSES["unknown"])
            width = min(width, _MAX_WIDTH.get(kind, width))
            rows[kind].append(
                [x - self.origin[0], y - self.origin[1], 0.0, c, s, max(length, 0.2),
                 max(width, 0.2), height, *colour]
            )  # fmt: skip
        return {k: np.asarray(v, dtype="f4") for k, v in rows.items() if v}

    def _polygon_box(self, oid: int, poly: np.ndarray) -> tuple[float, float, float, float, float]:
        """Centre, heading, length, width of a static polygon's minimum rotated rectangle."""
        key = (oid, np.asarray(poly).tobytes())
        box = self._poly_boxes.get(key)
        if box is None:
            rect = shapely.minimum_rotated_rectangle(shapely.Polygon(poly))
            xy = shapely.get_coordinates(rect)[:4]
            if len(xy) < 4:
                c = np.asarray(poly).mean(axis=0)
                box = (float(c[0]), float(c[1]), 0.0, 0.3, 0.3)
            else:
                e1, e2 = xy[1] - xy[0], xy[2] - xy[1]
                l1, l2 = float(np.hypot(*e1)), float(np.hypot(*e2))
                edge, length, width = (e1, l1, l2) if l1 >= l2 else (e2, l2, l1)
                c = xy.mean(axis=0)
                box = (float(c[0]), float(c[1]), math.atan2(edge[1], edge[0]), length, width)
            self._poly_boxes[key] = box
        return box

    def _check_network(self, network: LaneletNetwork) -> None:
        """Accept another object of the same map (a scenario loaded twice), refuse another map."""
        if id(network) == self._checked_network:
            return
        ids = sorted(la.lanelet_id for la in network.lanelets)
        if ids != sorted(la.lanelet_id for la in self.lanelet_network.lanelets):
            raise ValueError("scene has another lanelet network than this renderer was built for")
        self._checked_network = id(network)

    def render(self, scene: RenderScene) -> np.ndarray:
        """The camera image of ``scene``: (height, width, 3) uint8 RGB, row 0 at the top."""
        if self._released:
            raise RuntimeError("FpvRenderer was released")
        if scene.lanelet_network is not self.lanelet_network:
            self._check_network(scene.lanelet_network)
        cam = self.camera
        ctx = self.ctx
        mvp = _view_proj(scene.ego, cam, self.origin)
        mvp_bytes = mvp.T.astype("f4").tobytes()  # GLSL matrices are column-major
        centre, _ = _camera_pose(scene.ego, cam)
        cam_xy = centre[:2] - self.origin
        fog = (FOG_START * cam.far, cam.far)
        for prog in (self._prog_static, self._prog_ground, self._prog_inst):
            prog["u_mvp"].write(mvp_bytes)
            _set(prog, "u_cam", (float(cam_xy[0]), float(cam_xy[1])))
            _set(prog, "u_haze", HAZE)
            _set(prog, "u_fog", fog)
        snap = np.floor(cam_xy / GROUND_CELL) * GROUND_CELL
        self._prog_ground["u_offset"].value = (float(snap[0]), float(snap[1]))
        self._prog_ground["u_grass"].value = GRASS
        self._prog_ground["u_cell"].value = GROUND_CELL

        self._fbo.use()
        ctx.viewport = (0, 0, cam.width, cam.height)
        self._fbo.clear(*HAZE, 1.0, depth=1.0)
        mgl = self._mgl
        ctx.disable(mgl.DEPTH_TEST | mgl.CULL_FACE)
        self._sky_vao.render()
        # flat layers in painter's order: no depth test, no z-fighting
        self._ground_vao.render()
        visible = self._visible_tiles(cam_xy, scene.ego.heading)
        self._road.draw(visible)
        self._marks.draw(visible)
        # 3D objects: depth-tested, back faces culled
        ctx.enable(mgl.DEPTH_TEST | mgl.CULL_FACE)
        self._tree_layer.draw(visible)
        for kind, inst in self._obstacle_instances(scene, cam_xy).items():
            if len(inst) > self._inst_cap[kind]:
                self._make_instances(kind, 1 << int(math.ceil(math.log2(len(inst)))))
            self._inst_vbo[kind].write(inst.tobytes())
            self._inst_vao[kind].render(instances=len(inst))
        ctx.disable(mgl.DEPTH_TEST | mgl.CULL_FACE)

        src = self._fbo
        if self._resolve is not None:
            ctx.copy_framebuffer(self._resolve, self._fbo)
            src = self._resolve
        data = src.read(components=3, alignment=1)
        img = np.frombuffer(data, dtype=np.uint8).reshape(cam.height, cam.width, 3)
        return np.ascontiguousarray(img[::-1])

    def release(self) -> None:
        """Free this renderer's GPU objects (the shared context and programs stay)."""
        if self._released:
            return
        self._released = True
        self._road.release()
        self._marks.release()
        self._tree_layer.release()
        objs = [self._ground_vao, self._ground_vbo, self._sky_vao, self._sky_vbo]
        objs += list(self._inst_vao.values()) + list(self._inst_vbo.values())
        objs += list(self._mesh_vbo.values())
        for fbo in (self._fbo, self._resolve):
            if fbo is not None:
                objs += [*fbo.color_attachments, fbo]
                if fbo.depth_attachment is not None:
                    objs.append(fbo.depth_attachment)
        for obj in objs:
            obj.release()

    def __enter__(self) -> FpvRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
