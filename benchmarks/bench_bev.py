"""BEV frames per second: the native OpenCV rasterizer vs. commonroad-io's MPRenderer.

The same frames (by default 50 instants from the bundled scenarios and some synthetic ones: the
ego replayed along its reference path at its initial speed, obstacles at the matching time step)
are rendered by both backends in one run, PNG encoding (``encode_png``) included in both: native
passes over all frames before and after the MPRenderer pass, so drift in machine load hits both
(``--interleave`` alternates the backends frame by frame instead). Reported: median ms per frame
(and of rendering alone), frames/s from the medians, and the ratio native/MPRenderer; all
single-threaded. The native renderer's one-off map preparation per lanelet network is reported
separately. Target: >= 30x.
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from stylevla.dataset.build import bundled_scenarios
from stylevla.render.bev import BevRenderer, render_bev_mprenderer
from stylevla.render.png import encode_png
from stylevla.render.scene import RenderScene, scene_from_state
from stylevla.scenarios.load import STEP_DT, EgoState, Episode, load_episodes


def _along(path: np.ndarray, s: float) -> tuple[float, float, float]:
    """Point and tangent heading at arc length ``s`` of a polyline."""
    cs = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    s = float(np.clip(s, 0.0, cs[-1] - 1e-6))
    i = int(np.searchsorted(cs, s, side="right")) - 1
    d = path[i + 1] - path[i]
    x, y = path[i] + d * (s - cs[i]) / max(cs[i + 1] - cs[i], 1e-9)
    return float(x), float(y), float(np.arctan2(d[1], d[0]))


def replay_scenes(episode: Episode, n: int, every_steps: int = 10) -> list[RenderScene]:
    """``n`` instants of the ego driving its reference path at the initial speed."""
    ref = episode.reference_path
    i0 = int(np.argmin(np.hypot(*(ref - episode.initial.xy).T)))
    s0 = float(np.sum(np.hypot(*np.diff(ref[: i0 + 1], axis=0).T)))
    v = max(episode.initial.v, 3.0)
    out = []
    for j in range(n):
        step = episode.initial.time_step + j * every_steps
        if step > episode.last_step:
            break
        t = (step - episode.initial.time_step) * STEP_DT
        x, y, th = _along(ref, s0 + v * t)
        past = np.array([_along(ref, s0 + v * (t - 0.1 * k))[:2] for k in range(5, -1, -1)])
        out.append(scene_from_state(episode, EgoState(step, x, y, th, v), past))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=50, help="frames in all")
    parser.add_argument("--synthetic", type=int, default=5, help="synthetic scenarios to add")
    parser.add_argument("--repeats", type=int, default=6, help="native repeats per frame")
    parser.add_argument("--save", type=Path, default=None, help="write side-by-side PNGs here")
    parser.add_argument(
        "--interleave", action="store_true", help="alternate the backends frame by frame"
    )
    args = parser.parse_args()

    files = list(bundled_scenarios())
    if args.synthetic:
        from stylevla.scenarios.synth import write_synthetic

        files += write_synthetic(args.synthetic, 0, Path(tempfile.mkdtemp()) / "synthetic")
    episodes = [load_episodes(f)[0][0] for f in files]
    per = -(-args.frames // len(episodes))
    scenes = [s for ep in episodes for s in replay_scenes(ep, per)][: args.frames]

    build_ms, renderers = [], {}
    for sc in scenes:
        key = id(sc.lanelet_network)
        if key not in renderers:
            t0 = time.perf_counter()
            renderers[key] = BevRenderer(sc.lanelet_network)
            build_ms.append(1e3 * (time.perf_counter() - t0))

    n = len(scenes)
    native_t = [[] for _ in range(n)]  # per frame: render + PNG samples
    native_r = [[] for _ in range(n)]  # render only
    mpr, mpr_render, sizes, refs = [0.0] * n, [0.0] * n, [0] * n, [None] * n

    def native_pass() -> None:
        for k, sc in enumerate(scenes):
            r = renderers[id(sc.lanelet_network)]
            t0 = time.perf_counter()
            img = r.render(sc)
            t1 = time.perf_counter()
            png = encode_png(img)
            t2 = time.perf_counter()
            native_t[k].append(t2 - t0)
            native_r[k].append(t1 - t0)
            sizes[k] = len(png)

    def mpr_frame(k: int) -> None:
        t0 = time.perf_counter()
        ref = render_bev_mprenderer(scenes[k])
        t1 = time.perf_counter()
        encode_png(ref)
        t2 = time.perf_counter()
        mpr[k], mpr_render[k], refs[k] = t2 - t0, t1 - t0, ref

    if args.interleave:  # frame by frame: native repeats, then MPRenderer (caches go cold)
        for k, sc in enumerate(scenes):
            r = renderers[id(sc.lanelet_network)]
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                img = r.render(sc)
                t1 = time.perf_counter()
                sizes[k] = len(encode_png(img))
                native_t[k].append(time.perf_counter() - t0)
                native_r[k].append(t1 - t0)
            mpr_frame(k)
    else:  # native passes before and after the MPRenderer pass, so drift in load hits both
        for _ in range(math.ceil(args.repeats / 2)):
            native_pass()
        for k in range(n):
            mpr_frame(k)
        for _ in range(args.repeats // 2):
            native_pass()
    native = [statistics.median(t) for t in native_t]
    native_render = [statistics.median(t) for t in native_r]
    if args.save is not None:
        args.save.mkdir(parents=True, exist_ok=True)
        for k, sc in enumerate(scenes):
            img = renderers[id(sc.lanelet_network)].render(sc)
            (args.save / f"{k:03d}_{sc.scenario_id}_{sc.time_step}.png").write_bytes(
                encode_png(np.hstack([img, refs[k]]))
            )

    def med_ms(xs: list[float]) -> float:
        return 1e3 * statistics.median(xs)

    print(f"{len(scenes)} frames from {len(episodes)} scenarios")
    print(f"native map preparation: median {statistics.median(build_ms):.1f} ms per network")
    print(f"PNG median size {statistics.median(sizes) / 1024:.1f} KiB")
    print(f"{'backend':>12} {'render ms':>10} {'+png ms':>9} {'frames/s':>9}")
    for name, tot, ren in (("native", native, native_render), ("MPRenderer", mpr, mpr_render)):
        print(
            f"{name:>12} {med_ms(ren):>10.2f} {med_ms(tot):>9.2f} {1.0 / statistics.median(tot):>9.1f}"
        )
    ratio = statistics.median(mpr) / statistics.median(native)
    per_frame = statistics.median(m / n for m, n in zip(mpr, native, strict=True))
    print(
        f"ratio native/MPRenderer (frames/s, medians): {ratio:.1f}x  (median per-frame ratio {per_frame:.1f}x)"
    )
    print(f"target >= 30x: {'met' if ratio >= 30 else 'NOT met'}")


if __name__ == "__main__":
    main()
