"""Training driver: config loading, a short tiny-model run, checkpoints, resume and merge."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from stylevla.export.llava import export_dataset
from stylevla.train.config import TrainConfig, load_config
from stylevla.train.data import NORMALIZER_NAME
from stylevla.train.models import lora_target_regex, param_groups
from stylevla.train.trainer import (
    FIGURE_NAME,
    HEAD_NAME,
    LOG_NAME,
    UNCERTAINTY_NAME,
    build_trainer,
    merge,
    train,
)

from ..export.conftest import build_export_data

TINY_CONFIG = "configs/train/tiny_bev.yaml"
STEPS = 12


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """EXPORT_DIR of a small BEV export."""
    data = build_export_data(tmp_path_factory.mktemp("trainer_data"), n_scenarios=4)
    out = tmp_path_factory.mktemp("trainer_export")
    export_dataset(data.data_dir, out, view="bev", horizon=3.0)
    return out


@pytest.fixture(scope="module")
def tiny_path(tmp_path_factory):
    from stylevla.train.tiny import build_tiny_qwen_vl

    return build_tiny_qwen_vl(tmp_path_factory.mktemp("trainer_tiny"))


def _cfg(export, tiny_path, out_dir, *extra):
    root = Path(__file__).resolve().parents[2]
    return load_config(
        root / TINY_CONFIG,
        [
            f"export_dir={export}",
            f"model={tiny_path}",
            f"out_dir={out_dir}",
            f"max_steps={STEPS}",
            "save_steps=6",
            "lora_dropout=0.0",  # exact resume comparison without dropout RNG bookkeeping
            *extra,
        ],
    )


@pytest.fixture(scope="module")
def run(export, tiny_path, tmp_path_factory):
    """(trainer, base state dict before training) of an uninterrupted 12-step run."""
    cfg = _cfg(export, tiny_path, tmp_path_factory.mktemp("run_a"))
    trainer = build_trainer(cfg)
    before = {n: p.detach().clone() for n, p in trainer.model.named_parameters()}
    trainer.train()
    return trainer, before


def _losses(history):
    return {r["step"]: r["loss_total"] for r in history if "loss_total" in r}


# --------------------------------------------------------------------------- config
def test_config_defaults_overrides_and_errors(tmp_path):
    cfg = TrainConfig()
    assert (cfg.lora_r, cfg.lora_alpha, cfg.lora_dropout) == (256, 512, 0.05)
    assert (cfg.lr, cfg.vision_lr, cfg.merger_lr, cfg.head_lr, cfg.w_lr) == (
        1e-4,
        2e-6,
        1e-5,
        1e-5,
        5e-5,
    )
    assert cfg.quantization == "4bit" and cfg.warmup_ratio == 0.03
    path = tmp_path / "c.yaml"
    path.write_text("model: foo\nlr: 1e-4\nsubset: null\n", encoding="utf-8")
    cfg = load_config(
        path, ["batch_size=4", "bf16=true", "subset=100", "lora_target_modules=q_proj,v_proj"]
    )
    assert cfg.model == "foo" and cfg.lr == 1e-4 and cfg.batch_size == 4 and cfg.bf16 is True
    assert cfg.subset == 100 and cfg.lora_target_modules == ("q_proj", "v_proj")
    assert load_config(path, ["extra.dataloader_pin_memory=false"]).extra == {
        "dataloader_pin_memory": False
    }
    with pytest.raises(ValueError, match="unknown config key"):
        load_config(path, ["learning_rate=1e-3"])
    with pytest.raises(ValueError, match="batch_size"):
        load_config(path, ["batch_size=two"])
    with pytest.raises(ValueError, match="quantization"):
        load_config(path, ["quantization=8bit"])
    with pytest.raises(ValueError, match="variant"):
        load_config(path, ["variant=ce+pikc"])
    with pytest.raises(ValueError, match="key=value"):
        load_config(path, ["batch_size"])
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "missing.yaml")
    for name in ("qwen3vl_4b_bev", "qwen3vl_4b_fpv", "qwen25vl_7b_bev", "tiny_bev"):
        shipped = load_config(Path(__file__).resolve().parents[2] / f"configs/train/{name}.yaml")
        assert shipped.view == ("fpv" if "fpv" in name else "bev")
    assert (
        load_config(Path(__file__).resolve().parents[2] / "configs/train/qwen3vl_4b_fpv.yaml").lr
        == 1e-4
    )


def test_lora_regex_excludes_the_vision_tower():
    import re

    rx = lora_target_regex(("q_proj", "gate_proj"))
    assert re.fullmatch(rx, "model.language_model.layers.0.self_attn.q_proj")
    assert re.fullmatch(rx, "model.language_model.layers.3.mlp.gate_proj")
    assert not re.fullmatch(rx, "model.visual.blocks.0.mlp.gate_proj")
    assert not re.fullmatch(rx, "model.language_model.layers.0.self_attn.q_norm")


def test_qlora_4bit_loads_and_trains_the_tiny_model(export, tiny_path, tmp_path):
    """NF4 with double quantisation (bitsandbytes' CPU backend here); LoRA, head and w train."""
    from stylevla.train.models import bitsandbytes_available

    if not bitsandbytes_available():
        pytest.skip("bitsandbytes is not installed")
    import bitsandbytes as bnb

    cfg = _cfg(export, tiny_path, tmp_path, "quantization=4bit", "max_steps=4")
    trainer = build_trainer(cfg)
    model = trainer.model
    four_bit = [n for n, m in model.named_modules() if isinstance(m, bnb.nn.Linear4bit)]
    assert four_bit and not any("visual" in n for n in four_bit)
    assert all("lm_head" not in n for n in four_bit)
    trainer.train()
    losses = _losses(trainer.state.log_history)
    assert len(losses) == 4 and all(math.isfinite(v) for v in losses.values())


def test_qlora_without_bitsandbytes_is_a_clear_error(export, tiny_path, tmp_path):
    from stylevla.train.models import bitsandbytes_available, quantization_config

    if bitsandbytes_available():
        pytest.skip("bitsandbytes is installed")
    with pytest.raises(ImportError, match="pip install bitsandbytes"):
        quantization_config(_cfg(export, tiny_path, tmp_path, "quantization=4bit"))


# --------------------------------------------------------------------------- training
def test_training_lowers_the_loss_and_logs_every_term(run):
    trainer, _ = run
    history = trainer.state.log_history
    losses = _losses(history)
    assert sorted(losses) == list(range(1, STEPS + 1))
    first = sum(losses[s] for s in (1, 2, 3)) / 3
    last = sum(losses[s] for s in (STEPS - 2, STEPS - 1, STEPS)) / 3
    assert last < first
    rec = next(r for r in history if r.get("step") == 1 and "loss_total" in r)
    for key in ("loss_ce", "loss_reg", "loss_pikc", "loss_reg_total", "w_ce", "w_reg"):
        assert key in rec
    assert rec["loss"] == pytest.approx(rec["loss_total"], rel=1e-4)
    ws = [r["w_ce"] for r in history if "w_ce" in r]
    assert ws[-1] != ws[0]  # the log-variances are learned
    log_file = Path(trainer.args.output_dir) / LOG_NAME
    lines = log_file.read_text(encoding="utf-8").splitlines()
    assert any("loss_pikc" in json.loads(line) for line in lines)
    initial = {g["name"]: g["initial_lr"] for g in trainer.optimizer.param_groups}
    assert initial == {"base": 2e-3, "merger": 1e-3, "head": 1e-3, "w": 1e-2}  # tiny_bev.yaml
    assert trainer.optimizer_name == "torch.optim.AdamW"


def test_gradients_reach_lora_head_and_w_and_frozen_weights_stay(run):
    trainer, before = run
    model = trainer.model
    after = dict(model.named_parameters())
    changed = {n for n, p in after.items() if not torch.equal(p.detach(), before[n])}
    lora_b = [n for n in after if "lora_B" in n]
    assert lora_b and all(n in changed for n in lora_b)
    assert any(n.startswith("stylevla_head.") for n in changed)
    assert {"stylevla_loss.uncertainty.w_ce", "stylevla_loss.uncertainty.w_reg"} <= changed
    assert any("merger" in n for n in changed)  # train_merger: true in tiny_bev
    frozen = [n for n, p in after.items() if not p.requires_grad]
    assert frozen and not any(n in changed for n in frozen)
    assert not any("visual.blocks" in n for n in changed)  # train_vision: false
    assert not any("lora_" in n and "visual" in n for n in after)

    # one fresh backward: every trainable group gets a gradient
    model.zero_grad()
    batch = next(iter(trainer.get_train_dataloader()))
    model.train()
    trainer._num_samples_in_step = None
    loss = trainer.compute_loss(model, trainer._prepare_inputs(batch))
    loss.backward()
    uncertainty = model.stylevla_loss.uncertainty
    assert uncertainty.w_ce.grad is not None and uncertainty.w_reg.grad is not None
    assert all(p.grad is not None for p in model.stylevla_head.parameters())
    assert all(after[n].grad is not None for n in lora_b)
    assert all(after[n].grad is None for n in frozen)
    groups = param_groups(model, model.stylevla_head, uncertainty, trainer.train_config)
    assert [g["name"] for g in groups] == ["base", "merger", "head", "w"]
    model.zero_grad()


def test_checkpoint_contents(run):
    trainer, _ = run
    ckpt = Path(trainer.args.output_dir) / "checkpoint-6"
    for name in (
        "adapter_model.safetensors",
        "adapter_config.json",
        HEAD_NAME,
        UNCERTAINTY_NAME,
        NORMALIZER_NAME,
        "train_config.yaml",
        "optimizer.pt",
        "scheduler.pt",
    ):
        assert (ckpt / name).is_file(), name
    head = torch.load(ckpt / HEAD_NAME, weights_only=True)
    assert head["horizon_steps"] == 6 and head["hidden_size"] == 64
    w = torch.load(ckpt / UNCERTAINTY_NAME, weights_only=True)
    assert set(w) == {"w_ce", "w_reg"}


def test_resume_continues_the_loss_curve(run, export, tiny_path, tmp_path):
    trainer, _ = run
    ckpt = Path(trainer.args.output_dir) / "checkpoint-6"
    cfg = _cfg(export, tiny_path, tmp_path / "run_b", f"resume_from_checkpoint={ckpt}")
    resumed = build_trainer(cfg)
    resumed.train(resume_from_checkpoint=resumed.resume_checkpoint)
    full = _losses(trainer.state.log_history)
    n_old = len(json.loads((ckpt / "trainer_state.json").read_text())["log_history"])
    cont = _losses(resumed.state.log_history[n_old:])  # the checkpoint's history comes first
    assert sorted(cont) == list(range(7, STEPS + 1))
    for step in range(7, STEPS + 1):
        assert cont[step] == pytest.approx(full[step], rel=1e-4, abs=1e-5), step
    w_full = [r["w_ce"] for r in trainer.state.log_history if "w_ce" in r]
    w_cont = [r["w_ce"] for r in resumed.state.log_history if "w_ce" in r]
    assert w_cont[-1] == pytest.approx(w_full[-1], rel=1e-5)
    terms = [r for r in resumed.state.log_history[n_old:] if "loss_total" in r]
    assert all(r["loss"] == pytest.approx(r["loss_total"], rel=1e-4) for r in terms)


def test_train_writes_the_figure_and_merge_loads(export, tiny_path, tmp_path):
    from transformers import AutoModelForImageTextToText

    cfg = _cfg(export, tiny_path, tmp_path / "run_c", "max_steps=3", "save_steps=3")
    run_dir = train(cfg)
    assert (run_dir / FIGURE_NAME).stat().st_size > 0
    info = json.loads((run_dir / "run_info.json").read_text())
    assert info["optimizer"] == "torch.optim.AdamW" and info["global_step"] == 3
    merged = merge(run_dir / "checkpoint-3", tmp_path / "merged")
    model = AutoModelForImageTextToText.from_pretrained(merged)
    assert not any("lora_" in n for n, _ in model.named_parameters())
    base = AutoModelForImageTextToText.from_pretrained(tiny_path)
    name = "model.language_model.layers.0.self_attn.q_proj.weight"
    sd, bd = model.state_dict(), base.state_dict()
    assert not torch.equal(sd[name], bd[name])  # the adapter was folded in
    from stylevla.vlm import load_vl_processor

    assert load_vl_processor(merged) is not None
