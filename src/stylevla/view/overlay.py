"""Ego-frame trajectories as pixel polylines over a BEV frame, by the renderer's own transform.

Design: a planning instance's BEV is drawn centred on the ego and heading-up, so its ego frame
(x forward, y left) maps to pixels by the BEV renderer's world → pixel transform with the ego
at the origin and heading 0 (``render.bev.world_to_pixel``); using that function, not a copy of
it, keeps the overlay on the road when the renderer changes. The image may be any size (an
export can be resized); the transform is taken at the image's own width over the renderer's
radius. A polyline starts at the ego centre (the current position), then one point per future
state; rows with a non-finite x or y are left out.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Line colours of the styles on the page (hex, ``STYLES`` order names).
STYLE_COLOURS: dict[str, str] = {
    "default": "#9e9e9e",
    "balanced": "#1e88e5",
    "comfort": "#43a047",
    "sporty": "#e53935",
    "safety": "#fdd835",
}


def bev_polyline(states: Sequence[Sequence[float]] | None, size: int) -> list[list[float]]:
    """Pixel (col, row) points of ego-frame ``states`` (``[x, y, ...]`` rows) on a ``size`` px
    square BEV, starting at the ego centre; ``[]`` for no states."""
    from stylevla.render.bev import BEV_RADIUS_M, world_to_pixel

    if not states:
        return []
    xy = np.asarray([[r[0], r[1]] for r in states], dtype=np.float64).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    pts = world_to_pixel(np.vstack([[0.0, 0.0], xy]), (0.0, 0.0), 0.0, size, BEV_RADIUS_M)
    return [[round(float(c), 2), round(float(r), 2)] for c, r in pts]
