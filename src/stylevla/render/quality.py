"""Automatic quality control of rendered frames (paper Sec. II-C-2, first stage).

Design: two cheap checks run on every frame before it is written.
- ``frame_problem`` looks at the pixels only, on a strided thumbnail of about 64 × 64 pixels, so
  it costs microseconds: a black frame (rendering failure, camera not streaming yet), a blank one
  (a single colour: empty viewport) or a nearly uniform one (tiny spread or a handful of colours:
  e.g. sky over a void when a map failed to load).
- ``ego_off_road`` looks at the scene: whether the ego centre lies outside the road union
  (``scenarios.road.road_union``, the one union of lanelet polygons every module uses), which
  catches map-conversion and spawn errors (coordinate misalignment). The union is built once per
  lanelet network and prepared, so a test is a point-in-polygon query.
``check_frame`` combines both and returns the first reason found, or ``None`` for a good frame.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import ClassVar

import numpy as np
import shapely
from commonroad.scenario.lanelet import LaneletNetwork

from stylevla.render.scene import RenderScene
from stylevla.scenarios.road import road_union

#: Reasons returned by ``check_frame`` (and ``frame_problem`` for the first three).
REASONS = ("black", "blank", "nearly uniform", "off_road")

#: Mean grey level (0..255) below which a frame counts as black.
BLACK_MEAN = 10.0
#: Standard deviation of the grey levels below which a frame counts as nearly uniform.
UNIFORM_STD = 2.0
#: Fewer distinct colours than this (4 bits per channel) make a frame nearly uniform.
MIN_COLOURS = 4
#: Longest side of the thumbnail the pixel checks look at.
THUMB_SIDE = 64


def _as_uint8(img: np.ndarray) -> np.ndarray:
    """``img`` as uint8 (H, W, C); floats in [0, 1] are scaled to 0..255, alpha is dropped."""
    a = np.asarray(img)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3:
        raise ValueError(f"expected an image of shape (H, W) or (H, W, C), got {a.shape}")
    if a.shape[2] == 4:
        a = a[:, :, :3]
    if a.dtype != np.uint8:
        f = a.astype(np.float64)
        if f.size and np.nanmax(f) <= 1.0:
            f = f * 255.0
        a = np.clip(np.nan_to_num(f), 0, 255).astype(np.uint8)
    return a


def _thumbnail(img: np.ndarray, side: int = THUMB_SIDE) -> np.ndarray:
    """Strided subsample whose longest side is about ``side`` (no interpolation: fast)."""
    h, w = img.shape[:2]
    step = max(1, max(h, w) // side)
    return img[::step, ::step]


def frame_problem(img: np.ndarray) -> str | None:
    """Why a frame is unusable ("black", "blank", "nearly uniform"), or ``None`` if it looks fine.

    Works on a strided thumbnail, so it is cheap for any frame size; grey, RGB and RGBA frames of
    dtype uint8 (or float in [0, 1]) are accepted.
    """
    a = _as_uint8(img)
    if a.size == 0:
        return "blank"
    small = _thumbnail(a)
    grey = small.astype(np.float32).mean(axis=2)
    if float(grey.mean()) < BLACK_MEAN:
        return "black"
    flat = small.reshape(-1, small.shape[2])
    if bool((flat == flat[0]).all()):
        return "blank"
    if float(grey.std()) < UNIFORM_STD:
        return "nearly uniform"
    quant = (flat >> 4).astype(np.int32)
    codes = (
        quant[:, 0] << 8 | quant[:, 1] << 4 | quant[:, 2] if quant.shape[1] >= 3 else quant[:, 0]
    )
    if len(np.unique(codes)) < MIN_COLOURS:
        return "nearly uniform"
    return None


class RoadSurface:
    """The drivable surface of a lanelet network (``road_union``), with point queries.

    ``RoadSurface.for_network`` reuses one instance per network; the union itself is built once
    per network by ``road_union`` (tens of milliseconds on a large map; a query takes microseconds).
    """

    _cache: ClassVar[OrderedDict[int, tuple[LaneletNetwork, RoadSurface]]] = OrderedDict()
    _cache_size: ClassVar[int] = 16

    def __init__(self, lanelet_network: LaneletNetwork) -> None:
        self.geometry: shapely.Geometry = road_union(lanelet_network)

    @classmethod
    def for_network(cls, lanelet_network: LaneletNetwork) -> RoadSurface:
        """The cached surface of ``lanelet_network`` (LRU of a few networks, keyed by identity)."""
        key = id(lanelet_network)
        hit = cls._cache.get(key)
        if hit is not None and hit[0] is lanelet_network:
            cls._cache.move_to_end(key)
            return hit[1]
        surface = cls(lanelet_network)
        cls._cache[key] = (lanelet_network, surface)
        while len(cls._cache) > cls._cache_size:
            cls._cache.popitem(last=False)
        return surface

    @property
    def is_empty(self) -> bool:
        return bool(self.geometry.is_empty)

    def contains(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray | bool:
        """Whether the point(s) lie on the road surface (boundary included)."""
        return shapely.intersects_xy(self.geometry, x, y)

    def distance(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray | float:
        """Distance (m) from the point(s) to the road surface; 0 on the road."""
        return shapely.distance(self.geometry, shapely.points(x, y))


def ego_off_road(scene: RenderScene, margin_m: float = 0.5) -> bool:
    """Whether the ego centre lies more than ``margin_m`` outside every lanelet of the map.

    The margin tolerates an ego that cuts a lanelet edge slightly; a vehicle spawned off the road
    by a coordinate error is metres away. A map without lanelets cannot be checked (False).
    """
    surface = RoadSurface.for_network(scene.lanelet_network)
    if surface.is_empty:
        return False
    x, y = float(scene.ego.x), float(scene.ego.y)
    if surface.contains(x, y):
        return False
    return float(surface.distance(x, y)) > margin_m


def check_frame(img: np.ndarray, scene: RenderScene | None = None) -> str | None:
    """First problem of a rendered frame ("black", "blank", "nearly uniform", "off_road") or None."""
    problem = frame_problem(img)
    if problem is None and scene is not None and ego_off_road(scene):
        problem = "off_road"
    return problem
