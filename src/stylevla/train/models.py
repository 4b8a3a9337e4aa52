"""Backbone loading for StyleVLA fine-tuning: (Q)LoRA Qwen-VL + the Table V parameter groups.

Design:
- ``load_model_and_processor`` loads ``AutoModelForImageTextToText`` and ``load_vl_processor``
  (no torchvision). ``quantization="4bit"`` is QLoRA: NF4 + double quantisation with bf16
  compute, the vision tower and ``lm_head`` kept unquantised (``llm_int8_skip_modules``);
  bitsandbytes is imported lazily and its absence is a clear error.
- LoRA adapts only the LANGUAGE model's q/k/v/o/gate/up/down projections: Qwen2.5-VL's vision
  blocks use the same names, so ``target_modules`` is a regex over full module names that
  requires ``language_model`` in the path (anything under ``visual`` is excluded).
- the vision tower and the merger (``visual.merger``; Qwen3-VL also ``deepstack_merger_list``)
  are trained in full or frozen by config; every other base weight is frozen.
- ``param_groups`` gives the optimiser one group per Table V learning rate: LoRA ("base"),
  vision, merger, regression head and the log-variances ``w``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
from torch import nn

from stylevla.extras import install_hint
from stylevla.train.config import TINY_PREFIX, TrainConfig

#: Module-name fragments that mark the vision→language merger (trained at ``merger_lr``).
MERGER_KEYS: tuple[str, ...] = ("merger",)
#: Module-name fragment of the vision tower.
VISION_KEY = "visual"
BNB_MISSING = f"quantization='4bit': {install_hint('bitsandbytes')}, or set quantization=none"


def bitsandbytes_available() -> bool:
    """Whether ``bitsandbytes`` imports (QLoRA, 8-bit AdamW)."""
    try:
        import bitsandbytes  # noqa: F401
    except Exception:
        return False
    return True


def lora_target_regex(targets: Iterable[str]) -> str:
    """Regex (peft full-match) of the language model's ``targets`` projections only."""
    names = "|".join(re.escape(t) for t in targets)
    return rf"^(?!.*\b{VISION_KEY}\b).*language_model\..*\.({names})$"


def resolve_bf16(cfg: TrainConfig) -> bool:
    """``cfg.bf16``, or (None) whether a CUDA device with bf16 support is present."""
    if cfg.bf16 is not None:
        return bool(cfg.bf16)
    return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())


def resolve_model_path(cfg: TrainConfig) -> str:
    """The checkpoint to load: ``cfg.model``, or for ``tiny:<arch>`` a tiny random model built
    (once, seeded with ``cfg.seed``) into ``out_dir/tiny_model``."""
    if not cfg.is_tiny:
        return cfg.model
    from stylevla.train.tiny import build_tiny_qwen_vl

    target = Path(cfg.out_dir) / "tiny_model"
    if not (target / "config.json").is_file():
        build_tiny_qwen_vl(target, arch=cfg.model[len(TINY_PREFIX) :] or "qwen2_5_vl", seed=0)
    return str(target)


def quantization_config(cfg: TrainConfig) -> Any:
    """The QLoRA ``BitsAndBytesConfig`` (or None for ``quantization="none"``)."""
    if cfg.quantization == "none":
        return None
    if not bitsandbytes_available():
        raise ImportError(BNB_MISSING)
    from transformers import BitsAndBytesConfig

    return BitsAndBytesConfig(
        load_in_4bit=True,
        bnb_4bit_quant_type="nf4",
        bnb_4bit_use_double_quant=True,
        bnb_4bit_compute_dtype=torch.bfloat16,
        llm_int8_skip_modules=["model.visual", "lm_head"],
    )


def is_merger_param(name: str) -> bool:
    """Whether the parameter ``name`` belongs to the vision→language merger."""
    return VISION_KEY in name and any(k in name for k in MERGER_KEYS)


def is_vision_param(name: str) -> bool:
    """Whether ``name`` is a vision-tower parameter outside the merger (and not LoRA)."""
    return VISION_KEY in name.split(".") and not is_merger_param(name) and "lora_" not in name


def set_component_trainable(model: nn.Module, cfg: TrainConfig) -> None:
    """Unfreeze the vision tower / merger per config (LoRA weights are left as peft set them)."""
    for name, param in model.named_parameters():
        if "lora_" in name:
            continue
        if is_merger_param(name):
            param.requires_grad_(cfg.train_merger)
        elif is_vision_param(name):
            param.requires_grad_(cfg.train_vision)


def extra_trainable_state(model: nn.Module) -> dict[str, torch.Tensor]:
    """Trainable non-LoRA backbone weights (vision / merger) that the adapter file lacks."""
    return {
        n: p.detach().cpu().clone()
        for n, p in model.named_parameters()
        if p.requires_grad and "lora_" not in n and (is_merger_param(n) or is_vision_param(n))
    }


def load_model_and_processor(cfg: TrainConfig) -> tuple[nn.Module, Any]:
    """``(peft model, processor)`` for ``cfg``: base VLM (4-bit or not), LoRA on the language
    model's projections, vision/merger trainable per config, gradient checkpointing on."""
    from peft import LoraConfig, get_peft_model
    from transformers import AutoModelForImageTextToText

    from stylevla.vlm import load_vl_processor

    path = resolve_model_path(cfg)
    bf16 = resolve_bf16(cfg)
    kwargs: dict[str, Any] = {"dtype": torch.bfloat16 if bf16 else torch.float32}
    if cfg.attn_implementation:
        kwargs["attn_implementation"] = cfg.attn_implementation
    qconfig = quantization_config(cfg)
    if qconfig is not None:
        import os

        kwargs["quantization_config"] = qconfig
        # one device per process: this rank's GPU, or the CPU (bitsandbytes' CPU backend)
        device = int(os.environ.get("LOCAL_RANK", 0)) if torch.cuda.is_available() else "cpu"
        kwargs["device_map"] = {"": device}
    model = AutoModelForImageTextToText.from_pretrained(path, **kwargs)
    processor = load_vl_processor(path)
    if qconfig is not None:
        from peft import prepare_model_for_kbit_training

        model = prepare_model_for_kbit_training(
            model,
            use_gradient_checkpointing=cfg.gradient_checkpointing,
            gradient_checkpointing_kwargs={"use_reentrant": False},
        )
    elif cfg.gradient_checkpointing:
        model.gradient_checkpointing_enable(gradient_checkpointing_kwargs={"use_reentrant": False})
        model.enable_input_require_grads()
    model.config.use_cache = False
    lora = LoraConfig(
        r=cfg.lora_r,
        lora_alpha=cfg.lora_alpha,
        lora_dropout=cfg.lora_dropout,
        target_modules=lora_target_regex(cfg.lora_target_modules),
        bias="none",
    )
    model = get_peft_model(model, lora)
    set_component_trainable(model, cfg)
    if not any("lora_" in n for n, _ in model.named_parameters()):
        raise RuntimeError("LoRA matched no language-model projection; check lora_target_modules")
    return model, processor


def text_hidden_size(model: nn.Module) -> int:
    """Hidden size of the language model (what ``pool_response`` pools)."""
    config = model.config
    text = config.get_text_config() if hasattr(config, "get_text_config") else config
    return int(text.hidden_size)


def param_groups(
    model: nn.Module,
    head: nn.Module | None,
    uncertainty: nn.Module | None,
    cfg: TrainConfig,
) -> list[dict[str, Any]]:
    """Optimiser groups with the Table V learning rates, in a fixed order (so optimizer state
    saved at a checkpoint loads back): base (LoRA) ``lr``, ``vision_lr``, ``merger_lr``,
    ``head_lr``, ``w_lr``. Empty groups are dropped; each group has a ``name``.

    ``model`` may hold ``head`` / ``uncertainty`` as submodules: their parameters are taken out
    of the backbone groups by identity."""
    own = {id(p) for m in (head, uncertainty) if m is not None for p in m.parameters()}
    base, vision, merger = [], [], []
    for name, param in model.named_parameters():
        if not param.requires_grad or id(param) in own:
            continue
        if "lora_" in name:
            base.append(param)
        elif is_merger_param(name):
            merger.append(param)
        elif is_vision_param(name):
            vision.append(param)
        else:
            base.append(param)
    groups = [
        {"name": "base", "params": base, "lr": cfg.lr, "weight_decay": cfg.weight_decay},
        {"name": "vision", "params": vision, "lr": cfg.vision_lr, "weight_decay": cfg.weight_decay},
        {"name": "merger", "params": merger, "lr": cfg.merger_lr, "weight_decay": cfg.weight_decay},
    ]
    if head is not None:
        groups.append(
            {
                "name": "head",
                "params": [p for p in head.parameters() if p.requires_grad],
                "lr": cfg.head_lr,
                "weight_decay": cfg.weight_decay,
            }
        )
    if uncertainty is not None:
        groups.append(
            {
                "name": "w",
                "params": [p for p in uncertainty.parameters() if p.requires_grad],
                "lr": cfg.w_lr,
                "weight_decay": 0.0,
            }
        )
    return [g for g in groups if g["params"]]


def make_optimizer(groups: list[dict[str, Any]], cfg: TrainConfig) -> tuple[Any, str]:
    """``(optimizer, name)``: bitsandbytes 8-bit AdamW when available (Table V) and allowed by
    ``cfg.optimizer``, else ``torch.optim.AdamW``; ``name`` records which was used."""
    want = cfg.optimizer
    if want == "adamw_8bit" and not bitsandbytes_available():
        raise ImportError(f"optimizer=adamw_8bit: {install_hint('bitsandbytes')}")
    if want in ("auto", "adamw_8bit") and bitsandbytes_available():
        import bitsandbytes as bnb

        return bnb.optim.AdamW8bit(groups, lr=cfg.lr), "bitsandbytes.optim.AdamW8bit"
    return torch.optim.AdamW(groups, lr=cfg.lr), "torch.optim.AdamW"
