"""Peak GPU memory and throughput of QLoRA fine-tuning Qwen3-VL-4B-Instruct at its real size.

What it measures: the StyleVLA training step (``stylevla.train.models``: NF4 4-bit with double
quantisation and bf16 compute, vision tower and ``lm_head`` unquantised, LoRA r=256 / alpha=512
on the language model's projections, vision tower and mergers trained in full, gradient
checkpointing, the Table V optimiser groups with 8-bit AdamW when bitsandbytes is there; the
hybrid CE + REG + PIKC loss with the regression head) on one 448×448 BEV image and a full BEV
prompt (10 traffic agents, goal with time and speed windows) plus its 3 s answer. For batch 1
and for batch 2, 4, 8, ... while the peak stays below ``--limit-gib`` (24 GiB: a 24 GB card;
the process is also capped at that much GPU memory, so a batch that would need more runs out of
memory as it would there), it runs forward + backward + optimiser steps and reports
``torch.cuda.max_memory_allocated`` and samples/s. Output: one JSON line.

The model is built from ``QWEN3_VL_4B`` (the values of Qwen/Qwen3-VL-4B-Instruct's
``config.json``, transformers field names) with RANDOM weights: nothing is downloaded. The
weights are initialised on the GPU in bf16 and saved to ``--model-dir`` (about 9 GB; reused if
it is already there), then loaded through ``load_model_and_processor`` exactly as training does.
The tokenizer is a local byte-level BPE with the Qwen2/3 pre-tokenisation split (one token per
digit), trained on StyleVLA prompts, so the sequence length is close to, not exactly, the real
tokenizer's; it is reported (``seq_len``, ``image_tokens``) with the results.

Without CUDA it prints ``{"measured": false, ...}`` ("needs a CUDA GPU; not measured") and
exits 0. ``--tiny`` runs the same code path on a tiny Qwen3-VL config on the CPU without
quantisation (peak memory is then not measured), to check the script itself; ``--tiny --qlora``
also quantises (NF4 on bitsandbytes' CPU backend, bf16).

Usage:
    python benchmarks/gpu_qlora.py [--export EXPORT_DIR] [--model-dir DIR] [--limit-gib 24]
    python benchmarks/gpu_qlora.py --tiny [--qlora]
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

#: Qwen/Qwen3-VL-4B-Instruct ``config.json`` (transformers 5 field names; ``rope_scaling`` +
#: ``rope_theta`` there are ``rope_parameters`` here). Special-token ids are set from the local
#: tokenizer when the checkpoint is written; the embedding keeps the real vocabulary size.
QWEN3_VL_4B: dict[str, dict[str, Any]] = {
    "text_config": {
        "vocab_size": 151936,
        "hidden_size": 2560,
        "intermediate_size": 9728,
        "num_hidden_layers": 36,
        "num_attention_heads": 32,
        "num_key_value_heads": 8,
        "head_dim": 128,
        "hidden_act": "silu",
        "max_position_embeddings": 262144,
        "rms_norm_eps": 1e-6,
        "attention_bias": False,
        "tie_word_embeddings": True,
        "rope_parameters": {
            "rope_type": "default",
            "rope_theta": 5000000.0,
            "mrope_section": [24, 20, 20],
            "mrope_interleaved": True,
        },
    },
    "vision_config": {
        "depth": 24,
        "hidden_size": 1024,
        "intermediate_size": 4096,
        "num_heads": 16,
        "hidden_act": "gelu_pytorch_tanh",
        "in_channels": 3,
        "patch_size": 16,
        "spatial_merge_size": 2,
        "temporal_patch_size": 2,
        "out_hidden_size": 2560,
        "num_position_embeddings": 2304,
        "deepstack_visual_indexes": [5, 11, 17],
    },
    # Qwen3-VL's preprocessor_config.json
    "image_processor": {
        "patch_size": 16,
        "min_pixels": 65536,
        "max_pixels": 16777216,
        "image_mean": [0.5, 0.5, 0.5],
        "image_std": [0.5, 0.5, 0.5],
    },
}

#: The same architecture, tiny (``--tiny``: CPU, seconds).
QWEN3_VL_TINY: dict[str, dict[str, Any]] = {
    "text_config": {
        "hidden_size": 64,
        "intermediate_size": 128,
        "num_hidden_layers": 2,
        "num_attention_heads": 4,
        "num_key_value_heads": 2,
        "head_dim": 16,
        "max_position_embeddings": 4096,
        "tie_word_embeddings": True,
        "rope_parameters": {
            "rope_type": "default",
            "rope_theta": 10000.0,
            "mrope_section": [4, 2, 2],
            "mrope_interleaved": True,
        },
    },
    "vision_config": {
        "depth": 2,
        "hidden_size": 32,
        "intermediate_size": 64,
        "num_heads": 2,
        "in_channels": 3,
        "patch_size": 16,
        "spatial_merge_size": 2,
        "temporal_patch_size": 2,
        "out_hidden_size": 64,
        "num_position_embeddings": 64,
        "deepstack_visual_indexes": [0],
    },
    "image_processor": QWEN3_VL_4B["image_processor"],
}

IMAGE_SIZE = 448
HORIZON = 3.0
GIB = 1024**3
NOT_MEASURED = "needs a CUDA GPU; not measured"


def emit(result: dict[str, Any]) -> None:
    """The one JSON result line on stdout."""
    print(json.dumps(result), flush=True)


# --------------------------------------------------------------------------- the sample
def bench_row() -> dict[str, Any]:
    """A realistic BEV planning instance with the longest prompt: 6 history states, the
    maximum number of traffic agents, a goal with time and speed windows, a curved 3 s future."""
    from stylevla.dataset.instance import FUTURE_DT, HISTORY_STEPS, STEP_DT
    from stylevla.export.prompts import MAX_AGENTS

    v, a, yaw_rate = 11.37, -0.42, 0.061
    th = (np.arange(HISTORY_STEPS) - (HISTORY_STEPS - 1)) * STEP_DT
    history = [[t, v * t, 0.013 * t, v - a * t, a, yaw_rate * t] for t in th]
    future = []
    for k in range(1, round(HORIZON / FUTURE_DT) + 1):
        t = k * FUTURE_DT
        heading = yaw_rate * t
        s = v * t + 0.5 * a * t * t
        future.append(
            [t, s * math.cos(heading / 2), s * math.sin(heading / 2), v + a * t, a, heading]
        )
    agents = [
        {
            "id": 31 + 7 * j,
            "type": ("car", "truck", "bus", "motorcycle")[j % 4],
            "x": -24.5 + 5.37 * j,
            "y": (-1) ** j * (1.75 + 1.15 * (j % 3)),
            "v": 6.25 + 0.83 * j,
            "heading": (-1) ** j * 0.0125 * j,
            "length": 4.6 + 0.7 * (j % 3),
            "width": 1.85 + 0.2 * (j % 2),
        }
        for j in range(MAX_AGENTS)
    ]
    return {
        "horizon_s": HORIZON,
        "ego_history": history,
        "agents": agents,
        "goal": {
            "kind": "shape",
            "x": 87.25,
            "y": -3.5,
            "time_min_s": 4.5,
            "time_max_s": 9.0,
            "v_min": 8.33,
            "v_max": 13.89,
        },
        "future": future,
    }


def bev_image(size: int = IMAGE_SIZE) -> Any:
    """A synthetic ``size``×``size`` BEV-like image (road, lane marks, boxes)."""
    from PIL import Image, ImageDraw

    im = Image.new("RGB", (size, size), (46, 52, 54))
    draw = ImageDraw.Draw(im)
    draw.rectangle([size * 0.3, 0, size * 0.7, size], fill=(110, 110, 110))
    for y in range(0, size, 24):
        draw.line([size * 0.5, y, size * 0.5, y + 12], fill=(240, 240, 240), width=2)
    for j in range(10):
        x, y = 40 + (j * 97) % (size - 80), 20 + (j * 53) % (size - 60)
        draw.rectangle([x, y, x + 14, y + 30], fill=(200, 60 + 15 * j, 40))
    draw.rectangle([size / 2 - 8, size / 2 - 16, size / 2 + 8, size / 2 + 16], fill=(30, 120, 220))
    return im


def make_item(export: str | None) -> tuple[dict[str, Any], Any]:
    """``(item, normalizer)``: one training item as ``LlavaTrajectoryDataset`` yields it, image
    resized to 448×448 (the export record with the longest prompt, or ``bench_row`` rendered
    with ``bev_prompt``), and the target normaliser (fitted on the export's training split, or
    on jittered copies of the synthetic answer)."""
    from PIL import Image

    from stylevla.export.answer import answer_states, format_answer, truncate_future
    from stylevla.export.prompts import STYLE_COMMANDS, bev_prompt
    from stylevla.train.data import LlavaTrajectoryDataset, Normalizer, fit_normalizer

    if export is not None:
        normalizer = fit_normalizer(export, "train")
        ds = LlavaTrajectoryDataset(export, "train", normalizer)
        if len(ds) == 0:
            raise SystemExit(f"{export}: no training records")
        longest = max(range(len(ds)), key=lambda i: len(ds.records[i]["conversations"][0]["value"]))
        item = dict(ds[longest])
    else:
        row = bench_row()
        prompt = bev_prompt(row, STYLE_COMMANDS["comfort"][0])
        answer = format_answer(truncate_future(row["future"], HORIZON))
        states = answer_states(row, HORIZON)
        rng = np.random.default_rng(0)
        jitter = states[None] * (1.0 + 0.2 * rng.standard_normal((64, 1, 1)))
        normalizer = Normalizer().fit(jitter + 0.1 * rng.standard_normal(jitter.shape))
        item = {
            "id": "gpu_qlora",
            "image": bev_image(),
            "messages": [
                {"role": "user", "content": [{"type": "image"}, {"type": "text", "text": prompt}]},
                {"role": "assistant", "content": [{"type": "text", "text": answer}]},
            ],
            "answer": answer,
            "target": normalizer.normalize(states).astype(np.float32),
            "current": np.array(row["ego_history"][-1][1:], dtype=np.float32),
        }
    item["image"] = item["image"].resize((IMAGE_SIZE, IMAGE_SIZE), Image.Resampling.BICUBIC)
    return item, normalizer


# --------------------------------------------------------------------------- the model
def write_checkpoint(
    out: Path, spec: dict[str, dict[str, Any]], item: dict[str, Any], device: str, dtype: Any
) -> Path:
    """A random-weight Qwen3-VL of ``spec`` with a local tokenizer and the PIL image processor
    in ``out`` (kept if ``out/config.json`` already exists)."""
    from stylevla.train.tiny import _train_tokenizer, qwen_image_processor, save_random_vl

    if (out / "config.json").is_file():
        return out
    texts = tuple(m["content"][-1]["text"] for m in item["messages"])
    tokenizer = _train_tokenizer(4096, extra_texts=texts, qwen_split=True)
    ip = dict(spec["image_processor"])
    image_processor = qwen_image_processor(
        ip.pop("patch_size"), ip.pop("min_pixels"), ip.pop("max_pixels"), **ip
    )
    return save_random_vl(
        out,
        "qwen3_vl",
        spec["text_config"],
        spec["vision_config"],
        tokenizer,
        image_processor,
        device=device,
        dtype=dtype,
    )


# --------------------------------------------------------------------------- the step
class Step:
    """One StyleVLA optimiser step (forward with hidden states, regression head on the pooled
    response, ``HybridLoss``, backward, clipping, optimiser) on a fixed batch."""

    def __init__(self, model, head, loss_fn, optimizer, bf16: bool, max_grad_norm: float):
        import torch

        self.model, self.head, self.loss_fn, self.optimizer = model, head, loss_fn, optimizer
        self.device = next(p for p in model.parameters()).device
        self.bf16 = bf16
        self.max_grad_norm = max_grad_norm
        self.params = [p for g in optimizer.param_groups for p in g["params"]]
        self.torch = torch

    def __call__(self, batch: dict[str, Any]) -> float:
        import contextlib

        from stylevla.train.data import model_inputs, num_items_in_batch
        from stylevla.train.head import pool_response

        torch = self.torch
        feed = model_inputs(batch)
        labels = feed.pop("labels")
        autocast = (
            torch.autocast(self.device.type, dtype=torch.bfloat16)
            if self.bf16
            else contextlib.nullcontext()
        )
        with autocast:
            out = self.model(**feed, output_hidden_states=True, use_cache=False)
            pred = valid = None
            if self.head is not None:
                pooled, valid = pool_response(out.hidden_states[-1], batch["response_mask"])
                pred = self.head(pooled)
            loss, _ = self.loss_fn(
                out.logits,
                labels,
                pred,
                batch["targets"],
                batch["current"],
                sample_mask=valid,
                num_items_in_batch=num_items_in_batch(labels),
                num_samples_in_batch=int(labels.shape[0]),
            )
        del out
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        return float(loss.detach())


def to_device(batch: dict[str, Any], device: Any) -> dict[str, Any]:
    return {k: v.to(device) if hasattr(v, "to") else v for k, v in batch.items()}


def measure(step: Step, collator, item, batch: int, warmup: int, steps: int) -> dict[str, Any]:
    """Peak memory and samples/s of ``steps`` timed steps (after ``warmup``) at ``batch``."""
    torch = step.torch
    cuda = step.device.type == "cuda"
    data = to_device(collator([item] * batch), step.device)
    gc.collect()
    if cuda:
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()
    losses = [step(data) for _ in range(warmup)]
    if cuda:
        torch.cuda.synchronize()
    start = time.perf_counter()
    losses += [step(data) for _ in range(steps)]
    if cuda:
        torch.cuda.synchronize()
    elapsed = time.perf_counter() - start
    out: dict[str, Any] = {
        "batch": batch,
        "seq_len": int(data["input_ids"].shape[1]),
        "seconds_per_step": elapsed / steps,
        "samples_per_s": batch * steps / elapsed,
        "loss_first": losses[0],
        "loss_last": losses[-1],
        "finite": all(math.isfinite(x) for x in losses),
    }
    if cuda:
        out["peak_gib"] = torch.cuda.max_memory_allocated() / GIB
        out["peak_reserved_gib"] = torch.cuda.max_memory_reserved() / GIB
    else:
        out["peak_gib"] = None
    return out


def logical_numel(param: Any) -> int:
    """Elements of the unquantised weight (a bitsandbytes 4-bit parameter packs two per byte)."""
    state = getattr(param, "quant_state", None)
    if state is not None and getattr(state, "shape", None) is not None:
        return int(math.prod(state.shape))
    return int(param.numel())


def batch_sizes(max_batch: int) -> list[int]:
    """1, 2, 4, 8, ... up to ``max_batch``."""
    sizes, b = [], 1
    while b <= max_batch:
        sizes.append(b)
        b *= 2
    return sizes


# --------------------------------------------------------------------------- main
def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tiny", action="store_true", help="tiny config on CPU, no quantisation")
    parser.add_argument(
        "--qlora", action="store_true", help="with --tiny: QLoRA + bf16 (bitsandbytes' CPU backend)"
    )
    parser.add_argument("--export", default=None, help="EXPORT_DIR to take the sample from")
    parser.add_argument("--model-dir", default=None, help="random checkpoint dir (reused)")
    parser.add_argument("--keep-model", action="store_true", help="keep a temporary model dir")
    parser.add_argument("--limit-gib", type=float, default=24.0)
    parser.add_argument("--no-cap", action="store_true", help="do not cap GPU memory at the limit")
    parser.add_argument("--max-batch", type=int, default=None, help="default 64 (tiny: 2)")
    parser.add_argument("--warmup", type=int, default=None, help="untimed steps (2; tiny: 1)")
    parser.add_argument("--steps", type=int, default=None, help="timed steps (5; tiny: 2)")
    args = parser.parse_args(argv)
    if args.max_batch is None:
        args.max_batch = 2 if args.tiny else 64
    if args.warmup is None:
        args.warmup = 1 if args.tiny else 2
    if args.steps is None:
        args.steps = 2 if args.tiny else 5
    if args.max_batch < 1 or args.steps < 1 or args.warmup < 0:
        parser.error("--max-batch and --steps must be >= 1, --warmup >= 0")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    base: dict[str, Any] = {
        "benchmark": "gpu_qlora",
        "model": "Qwen3-VL tiny (random)" if args.tiny else "Qwen3-VL-4B-Instruct (random)",
        "tiny": bool(args.tiny),
    }
    if not args.tiny and not torch.cuda.is_available():
        print(NOT_MEASURED, file=sys.stderr)
        emit({**base, "measured": False, "reason": NOT_MEASURED})
        return 0
    from stylevla.train.config import TrainConfig
    from stylevla.train.data import TrajectoryCollator
    from stylevla.train.models import (
        bitsandbytes_available,
        load_model_and_processor,
        make_optimizer,
        param_groups,
    )
    from stylevla.train.trainer import attach_head_and_loss

    qlora = not args.tiny or args.qlora
    if qlora and not bitsandbytes_available():
        reason = "QLoRA needs bitsandbytes (pip install bitsandbytes); not measured"
        print(reason, file=sys.stderr)
        emit({**base, "measured": False, "reason": reason})
        return 0

    spec = QWEN3_VL_TINY if args.tiny else QWEN3_VL_4B
    device = "cpu" if args.tiny else "cuda"
    dtype = torch.bfloat16 if qlora else None
    tmp = Path(tempfile.mkdtemp(prefix="stylevla-gpu-qlora-"))
    model_dir = Path(args.model_dir) if args.model_dir else tmp / "model"
    try:
        item, normalizer = make_item(args.export)
        t0 = time.perf_counter()
        write_checkpoint(model_dir, spec, item, device, dtype)
        build_s = time.perf_counter() - t0
        gc.collect()
        if device == "cuda":
            torch.cuda.empty_cache()
            total = torch.cuda.get_device_properties(0).total_memory
            if not args.no_cap:
                torch.cuda.set_per_process_memory_fraction(min(1.0, args.limit_gib * GIB / total))
        cfg = TrainConfig(
            model=str(model_dir),
            out_dir=str(tmp / "run"),
            quantization="4bit" if qlora else "none",
            bf16=qlora,
            lora_r=256,
            lora_alpha=512,
            gradient_checkpointing=True,
            max_image_size=IMAGE_SIZE,
        )
        t0 = time.perf_counter()
        model, processor = load_model_and_processor(cfg)
        horizon_steps = int(np.asarray(item["target"]).shape[0])
        head, loss_fn = attach_head_and_loss(model, cfg, normalizer, horizon_steps)
        groups = param_groups(model, head, loss_fn.uncertainty, cfg)
        optimizer, optimizer_name = make_optimizer(groups, cfg)
        load_s = time.perf_counter() - t0
        model.train()
        step = Step(model, head, loss_fn, optimizer, bool(cfg.bf16), cfg.max_grad_norm)
        collator = TrajectoryCollator(processor, cfg.max_image_size, cfg.max_length)
        probe = collator([item])
        grid = probe["image_grid_thw"][0]
        n_params = sum(logical_numel(p) for p in model.parameters())
        n_train = sum(p.numel() for p in model.parameters() if p.requires_grad)
        quant = "nf4 double-quant, bf16 compute" if cfg.quantization == "4bit" else "none"
        result: dict[str, Any] = {
            **base,
            "measured": True,
            "device": torch.cuda.get_device_name(0) if device == "cuda" else "cpu",
            "quantization": quant,
            "lora": {"r": cfg.lora_r, "alpha": cfg.lora_alpha},
            "optimizer": optimizer_name,
            "gradient_checkpointing": cfg.gradient_checkpointing,
            "image": [IMAGE_SIZE, IMAGE_SIZE],
            "image_tokens": int(grid.prod()) // 4,
            "seq_len": int(probe["input_ids"].shape[1]),
            "answer_tokens": int(probe["response_mask"].sum()),
            "params": n_params,
            "trainable_params": n_train,
            "limit_gib": args.limit_gib,
            "memory_capped": device == "cuda" and not args.no_cap,
            "build_seconds": build_s,
            "load_seconds": load_s,
            "versions": {
                "torch": torch.__version__,
                "transformers": __import__("transformers").__version__,
            },
        }
        runs: list[dict[str, Any]] = []
        for b in batch_sizes(args.max_batch):
            oom = False
            try:
                r = measure(step, collator, item, b, args.warmup, args.steps)
            except torch.cuda.OutOfMemoryError:
                oom = True  # freed below, once the traceback (and its tensors) is gone
            if oom:
                optimizer.zero_grad(set_to_none=True)
                gc.collect()
                torch.cuda.empty_cache()
                runs.append({"batch": b, "fits": False, "oom": True})
                break
            r["fits"] = r["peak_gib"] is None or r["peak_gib"] < args.limit_gib
            runs.append(r)
            if not r["fits"]:
                break
        fitting = [r for r in runs if r.get("fits")]
        result["runs"] = runs
        result["batch1"] = runs[0]
        result["max_batch_within_limit"] = fitting[-1]["batch"] if fitting else None
        result["max_batch"] = fitting[-1] if fitting else None
        if args.keep_model or args.model_dir:
            result["model_dir"] = str(model_dir)
        emit(result)
        return 0
    finally:
        if not args.keep_model and args.model_dir is None:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            shutil.rmtree(tmp / "run", ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
