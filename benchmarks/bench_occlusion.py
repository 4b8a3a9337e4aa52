"""Occlusion model timings: phantom placement, phantom risk and visibility seeking per step.

A synthetic street with parked cars on both sides and a crossing road, ``n_cand`` candidate
trajectories of ``n_steps`` at 0.1 s; medians of ``reps`` runs (docs/occlusion.md).

    python benchmarks/bench_occlusion.py
"""

from __future__ import annotations

import json
import time

import numpy as np
import shapely

from stylevla.planner.occlusion import OcclusionModel


def benchmark_scene(n_obs: int = 10) -> tuple:
    """Synthetic street with parked cars on both sides and a crossing road."""
    road = shapely.box(-10.0, -5.0, 120.0, 5.0).union(shapely.box(55.0, -40.0, 63.0, 40.0))
    half = n_obs // 2
    obstacles = [shapely.box(8.0 + 9.0 * i, -4.8, 12.5 + 9.0 * i, -3.0) for i in range(half)]
    obstacles += [
        shapely.box(10.0 + 9.0 * i, 3.0, 14.5 + 9.0 * i, 4.8) for i in range(n_obs - half)
    ]
    route = np.stack([np.linspace(0.0, 100.0, 101), np.zeros(101)], axis=1)
    return np.array([0.0, -1.5]), obstacles, road, route


def benchmark(n_cand: int = 400, n_steps: int = 31, n_obs: int = 10, reps: int = 50) -> dict:
    """Median timings [ms] of from_scene + phantom_risk + visibility_seeking."""
    ego, obstacles, road, route = benchmark_scene(n_obs)
    dt = 0.1
    t = np.arange(n_steps) * dt
    n_off = max(1, n_cand // 20)
    vv, dd = np.meshgrid(np.linspace(2.0, 14.0, n_cand // n_off), np.linspace(-3.0, 3.0, n_off))
    vv, dd = vv.ravel(), dd.ravel()
    x = ego[0] + vv[:, None] * t[None]
    y = ego[1] + (dd[:, None] - ego[1]) * (t / t[-1])[None]
    xy = np.stack([x, y], axis=-1)
    heading = np.zeros_like(x)
    v = np.repeat(vv[:, None], n_steps, axis=1)

    def once() -> tuple[float, float, float]:
        t0 = time.perf_counter()
        m = OcclusionModel.from_scene(ego, obstacles, road, route)
        t1 = time.perf_counter()
        m.phantom_risk(xy, heading, v, dt)
        t2 = time.perf_counter()
        m.visibility_seeking(xy[:, -1])
        t3 = time.perf_counter()
        return t1 - t0, t2 - t1, t3 - t2

    once()
    times = np.array([once() for _ in range(reps)]) * 1e3
    med = np.median(times, axis=0)
    model = OcclusionModel.from_scene(ego, obstacles, road, route)
    return {
        "candidates": len(xy),
        "steps": n_steps,
        "obstacles": n_obs,
        "from_scene_ms": round(float(med[0]), 3),
        "phantom_risk_ms": round(float(med[1]), 3),
        "visibility_seeking_ms": round(float(med[2]), 3),
        "total_ms": round(float(np.median(times.sum(axis=1))), 3),
        "n_phantoms": len(model.phantoms),
        "n_samples": len(model.samples),
    }


if __name__ == "__main__":
    print(json.dumps(benchmark(), indent=2))
