"""`stylevla ablate` on the tiny VLM: three loss variants, same seed and data, one table."""

from __future__ import annotations

import json

import pytest

from stylevla.experiments.ablate import run_ablation, run_name
from stylevla.train.figures import read_log


def test_run_names():
    assert run_name("CE + REG", None) == "ce+reg"
    assert run_name("ce+reg+pikc", 4500) == "ce+reg+pikc@4500"


def test_tiny_vlm_ablation_over_variants_and_subsets(small_bev_export, tmp_path):
    overrides = [
        f"export_dir={small_bev_export}",
        "max_steps=2",
        "save_steps=2",
        "batch_size=1",
        "report_to=none",
    ]
    out = tmp_path / "abl"
    report = run_ablation(
        "configs/train/tiny_bev.yaml",
        ["ce", "ce+reg", "ce+reg+pikc"],
        [2, 4],
        overrides,
        out,
        limit=2,
        max_tokens=24,
    )
    data = json.loads((out / "ablation.json").read_text())
    assert [(r["variant"], r["subset"]) for r in data["runs"]] == [
        (v, n) for n in (2, 4) for v in ("ce", "ce+reg", "ce+reg+pikc")
    ]
    assert all(r["score"] is not None for r in data["runs"])  # evaluated (0 for failures)
    text = report.read_text()
    assert "| ce+reg+pikc | 4 |" in text and (out / "ablation.png").stat().st_size > 0
    # same seed, same data order: the first step's CE is the same in every variant
    first = [read_log(out / "runs" / run_name(v, 2) / "train_log.jsonl") for v in ("ce", "ce+reg")]
    ce = [next(r["loss_ce"] for r in log if "loss_ce" in r) for log in first]
    assert ce[0] == pytest.approx(ce[1], rel=1e-4)
    meta = json.loads((out / "runs" / "ce@2" / "eval" / "meta.json").read_text())
    assert meta["model"].startswith("hf:") and meta["model"].endswith("ce@2/final")
