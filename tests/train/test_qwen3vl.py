"""The Qwen3-VL path on a tiny random model: build, train through ``trainer.train``, load the
checkpoint with the HF runner and parse one generated answer."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from stylevla.eval.parse import FAILURES, parse_answer
from stylevla.eval.samples import load_samples
from stylevla.train.config import load_config
from stylevla.train.trainer import EXTRA_NAME, LOG_NAME, RUN_INFO_NAME, train

ROOT = Path(__file__).resolve().parents[2]
STEPS = 6


@pytest.fixture(scope="module")
def run_dir(small_bev_export, tmp_path_factory):
    """A short run of ``tiny:qwen3_vl`` (built into ``out_dir/tiny_model``)."""
    cfg = load_config(
        ROOT / "configs/train/tiny_bev.yaml",
        [
            "model=tiny:qwen3_vl",
            f"export_dir={small_bev_export}",
            f"out_dir={tmp_path_factory.mktemp('qwen3vl_run')}",
            f"max_steps={STEPS}",
            f"save_steps={STEPS}",
            "lora_dropout=0.0",
        ],
    )
    return train(cfg)


def test_tiny_qwen3_vl_is_a_real_qwen3_vl(run_dir):
    from transformers import AutoConfig, AutoModelForImageTextToText

    from stylevla.vlm import load_vl_processor

    tiny = run_dir / "tiny_model"
    config = AutoConfig.from_pretrained(tiny)
    assert config.model_type == "qwen3_vl"
    assert config.vision_config.patch_size == 16 and config.vision_config.deepstack_visual_indexes
    assert config.text_config.rope_parameters["mrope_interleaved"] is True
    model = AutoModelForImageTextToText.from_pretrained(tiny)
    assert type(model).__name__ == "Qwen3VLForConditionalGeneration"
    assert any("deepstack_merger_list" in n for n, _ in model.named_parameters())
    processor = load_vl_processor(tiny)
    assert type(processor).__name__ == "Qwen3VLProcessor"
    assert getattr(processor, "video_processor", None) is None  # no torchvision needed
    assert processor.image_processor.patch_size == 16


def test_training_runs_and_saves(run_dir):
    info = json.loads((run_dir / RUN_INFO_NAME).read_text(encoding="utf-8"))
    assert info["global_step"] == STEPS and math.isfinite(info["train_loss"])
    records = [json.loads(x) for x in (run_dir / LOG_NAME).read_text().splitlines() if x.strip()]
    steps = {r["step"]: r for r in records if "loss_total" in r}
    assert sorted(steps) == list(range(1, STEPS + 1))
    for rec in steps.values():
        for key in ("loss", "loss_ce", "loss_reg", "loss_pikc", "w_ce", "w_reg"):
            assert math.isfinite(rec[key]), (key, rec)
    first = (steps[1]["loss_ce"] + steps[2]["loss_ce"]) / 2
    last = (steps[STEPS - 1]["loss_ce"] + steps[STEPS]["loss_ce"]) / 2
    assert last < first  # the answer tokens are being learned
    final = run_dir / "final"
    for name in ("adapter_model.safetensors", "head.pt", EXTRA_NAME):
        assert (final / name).is_file(), name
    extra = torch.load(final / EXTRA_NAME, weights_only=True)
    assert any("deepstack_merger_list" in n for n in extra)  # merger trained (tiny_bev)


def test_hf_runner_loads_the_checkpoint_and_the_answer_parses(run_dir, small_bev_export):
    from stylevla.eval.runners.hf_runner import HFRunner

    final = run_dir / "final"
    runner = HFRunner(run_dir / "tiny_model", adapter=final, max_new_tokens=24, device="cpu")
    # the fully trained merger weights are restored along with the adapter
    extra = torch.load(final / EXTRA_NAME, weights_only=True)
    params = dict(runner.model.named_parameters())
    name = next(iter(extra))
    assert torch.equal(params[name].detach().cpu().to(extra[name].dtype), extra[name])

    sample = load_samples(small_bev_export, "test", limit=1)[0]
    text = runner.predict(sample)
    assert isinstance(text, str)
    result = parse_answer(text, horizon_s=sample.horizon)
    assert result.ok or result.failure in FAILURES
    if result.ok:
        assert result.states.shape[1] == 5
