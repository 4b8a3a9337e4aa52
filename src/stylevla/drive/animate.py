"""The animated BEV of a closed-loop episode: one frame per 0.5 s tick, written as a GIF.

Design: a frame is the native BEV renderer's image of the tick's scene (``render.bev``: map,
goal, agents where they are, the ego and its last 0.5 s), with two overlays drawn through the
renderer's own world → pixel matrix: the path driven so far (dark red) and the current plan
(the answer's states, cyan dots; hollow when the answer failed and the previous plan is
followed). Frames are shrunk to ``SIZE`` pixels and written once at the end as an animated GIF
(Pillow, adaptive palette, 2 frames/s, the last frame held for 2 s), so an episode's animation is
a few hundred KB and opens in any browser.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

#: Side of an animation frame (pixels).
SIZE = 256
FRAME_MS = 500
LAST_FRAME_MS = 2000
PATH_COLOR = (150, 20, 20)
PLAN_COLOR = (0, 200, 230)
TEXT_COLOR = (255, 255, 255)


class Animator:
    """Collects an episode's frames (``add``) and writes them (``save``)."""

    def __init__(self, renderer) -> None:
        self.renderer = renderer
        self.frames: list[np.ndarray] = []

    def add(
        self,
        scene,
        driven_xy: np.ndarray,
        plan_xy: np.ndarray | None,
        plan_ok: bool,
        label: str,
        image: np.ndarray | None = None,
    ) -> None:
        """One frame: ``image`` (the scene's BEV when the model saw it already) or a new render,
        with the driven path, the plan's points and a one-line ``label``."""
        img = (image if image is not None else self.renderer.render(scene)).copy()
        a = self.renderer.affine(scene)
        if len(driven_xy) >= 2:
            p = np.rint(np.asarray(driven_xy) @ a[:, :2].T + a[:, 2]).astype(np.int32)
            cv2.polylines(img, [p], False, PATH_COLOR, 2, cv2.LINE_AA)
        if plan_xy is not None and len(plan_xy):
            p = np.rint(np.asarray(plan_xy) @ a[:, :2].T + a[:, 2]).astype(np.int32)
            for q in p:
                cv2.circle(
                    img, (int(q[0]), int(q[1])), 4, PLAN_COLOR, -1 if plan_ok else 1, cv2.LINE_AA
                )
        small = cv2.resize(img, (SIZE, SIZE), interpolation=cv2.INTER_AREA)
        cv2.putText(small, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(
            small, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, TEXT_COLOR, 1, cv2.LINE_AA
        )
        self.frames.append(small)

    def save(self, path: str | os.PathLike[str]) -> Path | None:
        """Write the GIF atomically (None when there is no frame)."""
        from PIL import Image

        from stylevla.dataset.store import atomic_write_bytes

        if not self.frames:
            return None
        import io

        images = [
            Image.fromarray(f).quantize(colors=64, method=Image.Quantize.MEDIANCUT)
            for f in self.frames
        ]
        durations = [FRAME_MS] * (len(images) - 1) + [LAST_FRAME_MS]
        buf = io.BytesIO()
        images[0].save(
            buf,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=durations,
            loop=0,
            optimize=False,
        )
        return atomic_write_bytes(path, buf.getvalue())
