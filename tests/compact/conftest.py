"""Fixtures of the compact-VLA tests: one small real dataset, its BEV and FPV exports and one
trained model."""

from __future__ import annotations

import pytest

from stylevla.export.llava import export_dataset

from ..export.conftest import build_export_data


@pytest.fixture(scope="session")
def compact_data(tmp_path_factory):
    """DATA_DIR of a small dataset with BEV and FPV renders."""
    return build_export_data(tmp_path_factory.mktemp("compact_data"), n_scenarios=8, steps=2)


@pytest.fixture(scope="session")
def compact_export(compact_data, tmp_path_factory):
    """EXPORT_DIR of a small BEV export (3 s horizon, train/val/test)."""
    out = tmp_path_factory.mktemp("compact_export")
    export_dataset(compact_data.data_dir, out, view="bev", horizon=3.0, ratios=(0.6, 0.2, 0.2))
    return out


@pytest.fixture(scope="session")
def compact_fpv_export(compact_data, tmp_path_factory):
    """EXPORT_DIR of the same data as FPV (no agent table in the prompt)."""
    out = tmp_path_factory.mktemp("compact_fpv_export")
    export_dataset(compact_data.data_dir, out, view="fpv", horizon=3.0, ratios=(0.6, 0.2, 0.2))
    return out


def compact_overrides(export_dir, out_dir, **extra) -> list[str]:
    """``key=value`` overrides of a small, fast compact run."""
    base = {
        "export_dir": export_dir,
        "out_dir": out_dir,
        "image_size": 32,
        "channels": "[8,8,8,8]",
        "vision_dim": 16,
        "state_hidden": 32,
        "hidden": 64,
        "batch_size": 8,
        "max_steps": 40,
        "logging_steps": 5,
        "save_steps": 20,
        "lr": 3e-3,
        "report_to": "none",
        "time_limit_min": "null",
        **extra,
    }
    return [f"{k}={v}" for k, v in base.items()]


@pytest.fixture(scope="session")
def compact_run(compact_export, tmp_path_factory):
    """RUN_DIR of a compact model trained 40 steps on ``compact_export``."""
    from stylevla.experiments.runs import main_train

    out = tmp_path_factory.mktemp("compact_run")
    return main_train("configs/train/compact_bev.yaml", compact_overrides(compact_export, out))
