"""Frames/s of the native FPV renderer: render only (incl. read-back) and render + PNG encoding.

Single process, one synthetic and one bundled scenario; the ego follows its reference path (1 m
per frame), so culling and obstacle uploads change every frame. Reports the median frame time over
``--frames`` frames after a warm-up. Mesa llvmpipe's thread count comes from ``LP_NUM_THREADS``
(run with ``LP_NUM_THREADS=1`` for the rate of one core). Target: >= 100 frames/s rendered per core.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from stylevla.render.fpv import CameraConfig, FpvRenderer
from stylevla.render.png import encode_png
from stylevla.render.scene import scene_from_state
from stylevla.scenarios.load import EgoState, load_episodes

BUNDLED = Path(__file__).parents[1] / "src/stylevla/data/scenarios"


def _scenes(ep, n: int) -> list:
    """``n`` scenes along the episode's reference path, one time step (0.1 s) apart."""
    path = ep.reference_path
    out = []
    for i in range(n):
        k = i % (len(path) - 1)
        p, q = path[k], path[k + 1]
        step = min(ep.initial.time_step + i, ep.obstacles.n_steps - 1)
        ego = EgoState(step, float(p[0]), float(p[1]), math.atan2(q[1] - p[1], q[0] - p[0]), 10.0)
        out.append(scene_from_state(ep, ego))
    return out


def _bench(name: str, ep, frames: int, camera: CameraConfig) -> None:
    t0 = time.perf_counter()
    renderer = FpvRenderer(ep.scenario.lanelet_network, seed=0, camera=camera)
    build = time.perf_counter() - t0
    scenes = _scenes(ep, frames)
    for s in scenes[:10]:  # warm-up: shader compilation, first buffer uploads
        renderer.render(s)
    render, total, size = [], [], []
    for s in scenes:
        t0 = time.perf_counter()
        img = renderer.render(s)
        t1 = time.perf_counter()
        data = encode_png(img)
        t2 = time.perf_counter()
        render.append(t1 - t0)
        total.append(t2 - t0)
        size.append(len(data))
    renderer.release()
    r, t = float(np.median(render)), float(np.median(total))
    print(
        f"{name:<34} {len(renderer.trees):>6} {build * 1e3:>9.0f} {r * 1e3:>9.2f} {1 / r:>9.0f}"
        f" {t * 1e3:>9.2f} {1 / t:>9.0f} {np.median(size) / 1024:>7.0f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--msaa", type=int, default=0)
    args = parser.parse_args()
    from stylevla.scenarios.synth import write_synthetic

    camera = CameraConfig(msaa=args.msaa)
    with tempfile.TemporaryDirectory(prefix="stylevla-bench-fpv-") as tmp:
        files = write_synthetic(5, 0, Path(tmp))
        synth = [files[1], files[4]]  # a curved road and a roundabout
        bundled = [BUNDLED / "DEU_A9-3_1_T-1.xml", BUNDLED / "USA_US101-3_3_T-1.xml"]
        print(
            f"FPV {camera.width}x{camera.height}, msaa={camera.msaa}, "
            f"LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', 'default')}, {args.frames} frames"
        )
        print(
            f"{'scenario':<34} {'trees':>6} {'build ms':>9} {'render ms':>9} {'fps':>9}"
            f" {'+png ms':>9} {'fps':>9} {'png KiB':>7}"
        )
        for path in synth + bundled:
            ep = load_episodes(path)[0][0]
            _bench(path.stem, ep, args.frames, camera)


if __name__ == "__main__":
    main()
