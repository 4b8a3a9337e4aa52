"""Shared fixtures of the training tests: one small BEV export (2 scenarios: 5 training and
6 test records) reused by the distributed and the Qwen3-VL tests."""

from __future__ import annotations

import pytest

from stylevla.export.llava import export_dataset

from ..export.conftest import build_export_data


@pytest.fixture(scope="session")
def small_bev_export(tmp_path_factory):
    """EXPORT_DIR of a small BEV export (3 s horizon)."""
    data = build_export_data(tmp_path_factory.mktemp("small_train_data"), n_scenarios=2)
    out = tmp_path_factory.mktemp("small_train_export")
    export_dataset(data.data_dir, out, view="bev", horizon=3.0)
    return out
