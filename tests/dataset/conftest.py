"""Shared fixtures for the dataset tests: a factory of small rows matching INSTANCE_SCHEMA."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stylevla.dataset.features import trajectory_features
from stylevla.dataset.instance import FUTURE_DT, HISTORY_STEPS, STEP_DT, make_instance_id
from stylevla.styles import STYLES


def make_row(
    style: str = "default",
    *,
    scenario_id: str = "ZAM_Test-1_1_T-1",
    planning_problem_id: int = 1,
    step: int = 0,
    v: float = 8.0,
    a: float = 0.0,
    horizon_s: float = 3.0,
    features: list[float] | None = None,
    gaps: dict[str, float] | None = None,
    conformance: float | None = None,
    kept: bool | None = None,
) -> dict[str, Any]:
    """One planning instance: straight-line future at speed ``v`` + ``a`` t, ego frame."""
    t = np.arange(1, round(horizon_s / FUTURE_DT) + 1) * FUTURE_DT
    speed = v + a * t
    x = v * t + 0.5 * a * t * t
    future = np.stack([t, x, np.zeros_like(t), speed, np.full_like(t, a), np.zeros_like(t)], 1)
    th = (np.arange(HISTORY_STEPS) - (HISTORY_STEPS - 1)) * STEP_DT
    history = np.stack([th, v * th, 0 * th, np.full_like(th, v), 0 * th, 0 * th], 1)
    if features is None:
        features = trajectory_features(speed, np.full_like(t, a), FUTURE_DT).tolist()
    gap = dict.fromkeys(STYLES, 0.0)
    gap[style] = 0.0
    gap.update(gaps or {})
    return {
        "instance_id": make_instance_id(scenario_id, planning_problem_id, style, step),
        "scenario_id": scenario_id,
        "planning_problem_id": planning_problem_id,
        "style": style,
        "step": step,
        "time_s": 0.5 * step,
        "source": "synthetic",
        "source_sha256": "0" * 64,
        "horizon_s": horizon_s,
        "ego_history": history.tolist(),
        "agents": [
            {
                "id": 7,
                "type": "car",
                "x": 10.0,
                "y": 3.5,
                "v": 5.0,
                "heading": 0.0,
                "length": 4.5,
                "width": 1.8,
            }
        ],
        "goal": {
            "kind": "shape",
            "x": 50.0,
            "y": 0.0,
            "polygon": [[45.0, -2.0], [55.0, -2.0], [55.0, 2.0], [45.0, 2.0]],
            "time_min_s": None,
            "time_max_s": None,
            "v_min": None,
            "v_max": None,
        },
        "future": future.tolist(),
        "style_futures": {s: future.tolist() for s in STYLES if s != style} | {style: None},
        "style_gap": gap,
        "frame": {"x0": 100.0, "y0": -20.0, "theta0": 0.3},
        "features": features,
        "conformance": conformance,
        "kept": kept,
        "bev_path": "",
        "fpv_path": "",
    }


@pytest.fixture
def row_factory():
    """The ``make_row`` factory."""
    return make_row


#: Two real corpus files with speed limits on their routes: 28.0 m/s, and 3.58 and 15.65 m/s.
ROUTE_FILES = ("C-DEU_B471-1_4_T-1.xml", "USA_Peach-3_3_I-1-1.cr.xml")


def build_route_data(root: Path, views: tuple[str, ...] = ("bev",)) -> tuple[Path, list[Path]]:
    """A real build (and ``views`` renders) of copies of ``ROUTE_FILES`` under ``root``: DATA_DIR
    and the copied files (tests may move or edit them)."""
    import shutil

    from stylevla.dataset.build import BuildConfig, build_dataset
    from stylevla.render.run import RenderConfig, render_dataset

    corpus = Path(__file__).parents[1] / "data" / "corpus"
    files = [Path(shutil.copy(corpus / f, root / f)) for f in ROUTE_FILES]
    out = root / "data"
    build_dataset(
        [str(f) for f in files], out, BuildConfig(samples=100, occlusion=False), workers=0
    )
    render_dataset(out, RenderConfig(views=views), workers=1)
    return out, files
