"""The StyleVLA training driver: an HF ``Trainer`` with the physics-informed hybrid loss.

Design:
- the regression head (``RegressionHead``) and the loss (``HybridLoss``, which owns the
  learnable log-variances ``w_ce``/``w_reg``) are registered as submodules of the peft model
  (``stylevla_head`` / ``stylevla_loss``). The Trainer therefore moves them with the model and
  DDP all-reduces their gradients; peft's ``save_pretrained`` still writes only the adapter.
- ``compute_loss`` runs the VLM with ``output_hidden_states=True`` on ``model_inputs`` (labels
  dropped: CE is ours), pools the last hidden states over ``response_mask``, and calls
  ``HybridLoss`` with the Trainer's ``num_items_in_batch`` (supervised tokens of the whole
  optimiser step) and the step's sample count (``get_batch_samples``), so gradient
  accumulation and DDP do not reweight micro-batches; every term and both ``w`` are logged.
- each ``checkpoint-N`` holds the adapter, ``head.pt``, ``uncertainty.pt``, ``extra_trainable.pt``
  (vision / merger weights when trained), ``normalizer.json``, the config, the processor and the
  Trainer's optimizer / scheduler / RNG state; resuming restores all of them.
- logs: ``train_log.jsonl`` always, TensorBoard in addition when it is installed.
- ``merge`` folds the adapter into the base weights (``merge_and_unload``) and saves model +
  processor as a plain HF checkpoint that vLLM / LMDeploy serve directly, e.g.
  ``vllm serve OUT`` or ``lmdeploy serve api_server OUT``.

Multi-GPU: ``accelerate launch --config_file configs/accelerate/ddp.yaml -m stylevla train
--config CFG`` (DDP), or add ``--deepspeed configs/deepspeed/zero2.json`` (ZeRO-2).
CPU DDP (gloo, tests / smoke runs): ``--config_file configs/accelerate/cpu_ddp.yaml``; a launch
with ``WORLD_SIZE > 1`` on a machine without CUDA sets ``use_cpu=True`` and ``ddp_backend=gloo``
(``distributed_cpu_arguments``). In a distributed run only the main process writes the run
dir's shared files (normaliser, config, the tiny model), the others wait for it
(``main_process_first``); ``run_info.json`` records ``world_size``, the distributed type and
the backend.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import torch
from torch import nn
from transformers import Trainer, TrainerCallback, TrainingArguments

from stylevla.train.config import CONFIG_NAME, TrainConfig
from stylevla.train.data import (
    NORMALIZER_NAME,
    TRAINER_ARGS_REQUIRED,
    LlavaTrajectoryDataset,
    Normalizer,
    TrajectoryCollator,
    fit_normalizer,
    model_inputs,
)
from stylevla.train.head import RegressionHead, pool_response
from stylevla.train.loss import LOG_KEYS, HybridLoss, LossConfig
from stylevla.train.models import (
    extra_trainable_state,
    load_model_and_processor,
    make_optimizer,
    param_groups,
    resolve_bf16,
    resolve_model_path,
    text_hidden_size,
)
from stylevla.vlm import EXTRA_TRAINABLE_NAME, load_extra_trainable, load_vl_processor

HEAD_NAME = "head.pt"
UNCERTAINTY_NAME = "uncertainty.pt"
#: Vision / merger weights trained in full, kept next to the adapter (``stylevla.vlm``).
EXTRA_NAME = EXTRA_TRAINABLE_NAME
LOG_NAME = "train_log.jsonl"
FIGURE_NAME = "train_dynamics.png"
RUN_INFO_NAME = "run_info.json"
#: Loss terms summed over micro-batches and averaged over steps between two logs.
_SUMMED_KEYS: tuple[str, ...] = tuple(k for k in LOG_KEYS if k.startswith("loss_"))


def tensorboard_available() -> bool:
    """Whether ``torch.utils.tensorboard`` imports (needs the ``tensorboard`` package)."""
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except Exception:
        return False
    return True


class JsonlLogCallback(TrainerCallback):
    """Appends every Trainer log (with ``step``) as one JSON line to ``path`` (main process)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    def on_log(self, args, state, control, logs=None, **kwargs):  # type: ignore[override]
        if state.is_world_process_zero and logs:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with self.path.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps({"step": state.global_step, **logs}) + "\n")


def _unwrap(model: nn.Module) -> nn.Module:
    """The peft model inside DDP / DeepSpeed wrappers."""
    while hasattr(model, "module") and isinstance(model.module, nn.Module):
        model = model.module
    return model


class StyleVLATrainer(Trainer):
    """``Trainer`` computing ``HybridLoss`` (CE + regression head + PIKC, uncertainty-weighted).

    ``model`` must carry ``stylevla_loss`` (``HybridLoss``) and, when a regression term is on,
    ``stylevla_head`` (``RegressionHead``) as submodules (``attach_head_and_loss``).
    ``train_config`` (for ``param_groups`` and checkpoints) and ``normalizer`` are saved into
    every checkpoint.
    """

    #: The loss is normalised over the whole optimiser step (tokens and samples), see module doc.
    loss_is_scaled_for_ga = True

    def __init__(
        self, *args: Any, train_config: TrainConfig, normalizer: Normalizer | None, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        self.train_config = train_config
        self.normalizer = normalizer
        self.model_accepts_loss_kwargs = True  # so the Trainer counts num_items_in_batch
        self.optimizer_name: str | None = None
        self._num_samples_in_step: int | torch.Tensor | None = None
        self._term_sums: dict[str, float] = dict.fromkeys(_SUMMED_KEYS, 0.0)
        self._steps_since_log = 0  # optimiser steps summed into _term_sums

    # ------------------------------------------------------------------ loss
    def get_batch_samples(self, epoch_iterator, num_batches, device):  # type: ignore[override]
        """Also counts the samples of the optimiser step (all ranks) for the regression terms."""
        batch_samples, num_items = super().get_batch_samples(epoch_iterator, num_batches, device)
        n = sum(int(b["targets"].shape[0]) for b in batch_samples if "targets" in b)
        count: int | torch.Tensor = n
        if self.args.average_tokens_across_devices and self.args.world_size > 1:
            t = torch.tensor(n, device=device)
            count = self.accelerator.gather(t).sum()
        self._num_samples_in_step = count if n else None
        self._steps_since_log += 1
        return batch_samples, num_items

    def compute_loss(
        self,
        model: nn.Module,
        inputs: dict[str, Any],
        return_outputs: bool = False,
        num_items_in_batch: int | torch.Tensor | None = None,
    ):
        """Forward (``output_hidden_states=True``), regression head on the pooled response,
        ``HybridLoss``; returns the loss (and the model outputs if ``return_outputs``)."""
        inner = _unwrap(model)
        loss_fn: HybridLoss = inner.stylevla_loss
        head: RegressionHead | None = getattr(inner, "stylevla_head", None)
        feed = model_inputs(inputs)
        labels = feed.pop("labels")
        outputs = model(**feed, output_hidden_states=True, use_cache=False)
        pred = valid = None
        if loss_fn.config.needs_head:
            pooled, valid = pool_response(outputs.hidden_states[-1], inputs["response_mask"])
            pred = head(pooled)
        num_samples = self._num_samples_in_step if model.training else None
        if not model.training:
            num_items_in_batch = None
        loss, logs = loss_fn(
            outputs.logits,
            labels,
            pred,
            inputs["targets"],
            inputs["current"],
            sample_mask=valid,
            num_items_in_batch=num_items_in_batch,
            num_samples_in_batch=num_samples,
        )
        scale = 1
        if (
            model.training
            and num_items_in_batch is not None
            and self.args.average_tokens_across_devices
            and self.args.world_size > 1
        ):
            scale = self.accelerator.num_processes  # DDP averages gradients over ranks
            loss = loss * scale
        if model.training:
            for key in _SUMMED_KEYS:
                self._term_sums[key] += logs[key]
        return (loss, outputs) if return_outputs else loss

    def log(self, logs: dict[str, float], start_time: float | None = None) -> None:
        """Adds the loss terms (mean over the steps since the last log, all ranks) and the
        current ``w_ce`` / ``w_reg`` to training logs.

        With ``average_tokens_across_devices`` (the default) each rank's terms are normalised
        by the token / sample counts of the whole step on ALL ranks, i.e. they are that rank's
        share: the step's value is their sum over ranks (so ``loss_total`` equals the Trainer's
        ``loss``). Otherwise each rank's terms are its own means and are averaged."""
        if "loss" in logs:
            steps = max(1, self._steps_since_log)
            values = torch.tensor(
                [self._term_sums[k] / steps for k in _SUMMED_KEYS], device=self.args.device
            )
            if self.args.world_size > 1:
                shares = self.args.average_tokens_across_devices
                values = self.accelerator.reduce(values, reduction="sum" if shares else "mean")
            logs.update({k: float(v) for k, v in zip(_SUMMED_KEYS, values.tolist(), strict=True)})
            weights = _unwrap(self.model).stylevla_loss.uncertainty
            logs["w_ce"] = float(weights.w_ce.detach()) if weights is not None else 0.0
            logs["w_reg"] = float(weights.w_reg.detach()) if weights is not None else 0.0
            self._term_sums = dict.fromkeys(_SUMMED_KEYS, 0.0)
            self._steps_since_log = 0
        super().log(logs, start_time)

    # ------------------------------------------------------------------ optimiser
    def create_optimizer(self, model: nn.Module | None = None):  # type: ignore[override]
        """Table V groups (``param_groups``); 8-bit AdamW when bitsandbytes is installed."""
        if self.optimizer is None:
            inner = _unwrap(self.model if model is None else model)
            head = getattr(inner, "stylevla_head", None)
            weights = inner.stylevla_loss.uncertainty
            groups = param_groups(inner, head, weights, self.train_config)
            self.optimizer, self.optimizer_name = make_optimizer(groups, self.train_config)
        return self.optimizer

    # ------------------------------------------------------------------ checkpoints
    def _save(self, output_dir: str | None = None, state_dict: dict | None = None) -> None:
        """Adapter + processor (Trainer) and the head, ``w``, extra trainables, normaliser and
        config next to them."""
        super()._save(output_dir, state_dict)
        if not self.args.should_save:
            return
        out = Path(output_dir if output_dir is not None else self.args.output_dir)
        save_extras(_unwrap(self.model), out, self.train_config, self.normalizer)

    def _load_from_checkpoint(self, resume_from_checkpoint: str, model: nn.Module | None = None):
        """Adapter (Trainer) plus head, ``w`` and extra trainables from the checkpoint."""
        super()._load_from_checkpoint(resume_from_checkpoint, model)
        load_extras(_unwrap(self.model if model is None else model), resume_from_checkpoint)


def save_extras(
    model: nn.Module, out: Path, cfg: TrainConfig, normalizer: Normalizer | None
) -> None:
    """Write ``head.pt``, ``uncertainty.pt``, ``extra_trainable.pt``, normaliser and config."""
    out.mkdir(parents=True, exist_ok=True)
    head = getattr(model, "stylevla_head", None)
    if head is not None:
        torch.save(
            {
                "state_dict": head.state_dict(),
                "hidden_size": head.hidden_size,
                "horizon_steps": head.horizon_steps,
                "state_dim": head.state_dim,
                "mlp_hidden": cfg.head_mlp_hidden,
            },
            out / HEAD_NAME,
        )
    weights = model.stylevla_loss.uncertainty
    if weights is not None:
        torch.save(weights.state_dict(), out / UNCERTAINTY_NAME)
    extra = extra_trainable_state(model)
    if extra:
        torch.save(extra, out / EXTRA_NAME)
    if normalizer is not None:
        normalizer.save(out / NORMALIZER_NAME)
    cfg.save(out / CONFIG_NAME)


def load_extras(model: nn.Module, checkpoint: str | os.PathLike[str]) -> None:
    """Restore what ``save_extras`` wrote (files that are absent are skipped)."""
    ckpt = Path(checkpoint)
    head = getattr(model, "stylevla_head", None)
    if head is not None and (ckpt / HEAD_NAME).is_file():
        data = torch.load(ckpt / HEAD_NAME, map_location="cpu", weights_only=True)
        head.load_state_dict(data["state_dict"])
    weights = model.stylevla_loss.uncertainty
    if weights is not None and (ckpt / UNCERTAINTY_NAME).is_file():
        weights.load_state_dict(
            torch.load(ckpt / UNCERTAINTY_NAME, map_location="cpu", weights_only=True)
        )

    load_extra_trainable(model, ckpt)  # the one loader of EXTRA_NAME (stylevla.vlm)


def attach_head_and_loss(
    model: nn.Module, cfg: TrainConfig, normalizer: Normalizer | None, horizon_steps: int
) -> tuple[RegressionHead | None, HybridLoss]:
    """Create the regression head (if a regression term is on) and ``HybridLoss`` (PIKC
    de-normalises with ``normalizer``) and register them on ``model``'s device."""
    loss_cfg = LossConfig.from_variant(cfg.variant)
    denorm = normalizer.denormalize if normalizer is not None else None
    loss_fn = HybridLoss(loss_cfg, denormalise=denorm)
    head = None
    device = next(p for p in model.parameters()).device
    if loss_cfg.needs_head:
        torch.manual_seed(cfg.seed)
        head = RegressionHead(
            text_hidden_size(model),
            horizon_steps,
            mlp_hidden=cfg.head_mlp_hidden,
            dropout=cfg.head_dropout,
        ).to(device)
        model.add_module("stylevla_head", head)
    model.add_module("stylevla_loss", loss_fn.to(device))
    return head, loss_fn


def launched_world_size() -> int:
    """``WORLD_SIZE`` set by the launcher (torchrun / ``accelerate launch``), 1 if unset."""
    try:
        return int(os.environ.get("WORLD_SIZE", "1"))
    except ValueError:
        return 1


def distributed_cpu_arguments() -> dict[str, Any]:
    """``{"use_cpu": True, "ddp_backend": "gloo"}`` for a multi-process launch without CUDA,
    else ``{}``.

    accelerate's torchrun launcher (``distributed_type: MULTI_GPU``, the only accelerate
    launcher that starts several local processes without MPI) does not tell the workers to use
    the CPU; without ``use_cpu`` every worker would find no accelerator, fall back to a
    non-distributed state and train alone (world_size 1, all writing the same run dir)."""
    if launched_world_size() > 1 and not torch.cuda.is_available():
        return {"use_cpu": True, "ddp_backend": "gloo"}
    return {}


def training_arguments(cfg: TrainConfig, run_dir: Path, deepspeed: str | None = None) -> Any:
    """``TrainingArguments`` for ``cfg`` (with ``TRAINER_ARGS_REQUIRED``; gloo on the CPU for a
    multi-process launch without CUDA, ``distributed_cpu_arguments``)."""
    report = cfg.report_to
    if report == "auto":
        report = "tensorboard" if tensorboard_available() else "none"
    if report == "tensorboard" and not tensorboard_available():
        raise ImportError("report_to=tensorboard needs tensorboard: pip install tensorboard")
    kwargs: dict[str, Any] = {
        "output_dir": str(run_dir),
        "per_device_train_batch_size": cfg.batch_size,
        "per_device_eval_batch_size": cfg.batch_size,
        "gradient_accumulation_steps": cfg.grad_accum,
        "num_train_epochs": cfg.epochs,
        "max_steps": cfg.max_steps,
        "learning_rate": cfg.lr,
        "weight_decay": cfg.weight_decay,
        "lr_scheduler_type": cfg.lr_scheduler,
        "warmup_steps": cfg.warmup_ratio,  # a float < 1 is a ratio of the total steps
        "max_grad_norm": cfg.max_grad_norm,
        "bf16": resolve_bf16(cfg),
        "logging_steps": cfg.logging_steps,
        "save_steps": cfg.save_steps,
        "save_strategy": "steps",
        "save_total_limit": cfg.save_total_limit,
        "seed": cfg.seed,
        "data_seed": cfg.seed,
        "dataloader_num_workers": cfg.dataloader_num_workers,
        "report_to": report,
        "logging_dir": str(run_dir / "tb"),
        "ddp_find_unused_parameters": False,
        "deepspeed": deepspeed,
        **distributed_cpu_arguments(),
        **TRAINER_ARGS_REQUIRED,
        **cfg.extra,
    }
    import inspect

    params = inspect.signature(TrainingArguments.__init__).parameters
    if "logging_dir" not in params:
        kwargs.pop("logging_dir")
    return TrainingArguments(**kwargs)


def _resolve_resume(cfg: TrainConfig, run_dir: Path) -> str | None:
    """``cfg.resume_from_checkpoint`` with ``"last"`` meaning the newest ``checkpoint-N``."""
    value = cfg.resume_from_checkpoint
    if value is None:
        return None
    if value == "last":
        from transformers.trainer_utils import get_last_checkpoint

        last = get_last_checkpoint(str(run_dir)) if run_dir.is_dir() else None
        if last is None:
            raise FileNotFoundError(f"resume_from_checkpoint=last: no checkpoint in {run_dir}")
        return last
    if not Path(value).is_dir():
        raise FileNotFoundError(f"resume_from_checkpoint {value} is not a directory")
    return value


def build_trainer(cfg: TrainConfig, deepspeed: str | None = None) -> StyleVLATrainer:
    """Everything ``train`` needs, without training: normaliser (loaded from the checkpoint
    being resumed, else fitted on the training split and saved to the run dir), dataset,
    collator, model + head + loss, arguments."""
    if cfg.export_dir is None:
        raise ValueError("export_dir is not set (config key export_dir)")
    run_dir = Path(cfg.out_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    resume = _resolve_resume(cfg, run_dir)
    # first: sets up the (distributed) state, so the run dir's files are written by one process
    args = training_arguments(cfg, run_dir, deepspeed)
    with args.main_process_first(local=False, desc="run dir setup"):
        if resume is not None and (Path(resume) / NORMALIZER_NAME).is_file():
            normalizer = Normalizer.load(Path(resume) / NORMALIZER_NAME)
        else:
            normalizer = fit_normalizer(cfg.export_dir, "train")
        if args.should_save:
            normalizer.save(run_dir / NORMALIZER_NAME)
            cfg.save(run_dir / CONFIG_NAME)
            resolve_model_path(cfg)  # builds a tiny:<arch> model once, before the others load it
    dataset = LlavaTrajectoryDataset(cfg.export_dir, "train", normalizer, limit=cfg.subset)
    if len(dataset) == 0:
        raise ValueError(f"no training samples in {cfg.export_dir}")
    horizon_steps = int(dataset.states().shape[1])
    model, processor = load_model_and_processor(cfg)
    attach_head_and_loss(model, cfg, normalizer, horizon_steps)
    collator = TrajectoryCollator(processor, cfg.max_image_size, cfg.max_length)
    trainer = StyleVLATrainer(
        model=model,
        args=args,
        train_dataset=dataset,
        data_collator=collator,
        processing_class=processor,
        train_config=cfg,
        normalizer=normalizer,
        callbacks=[JsonlLogCallback(run_dir / LOG_NAME)],
    )
    trainer.resume_checkpoint = resume  # type: ignore[attr-defined]
    return trainer


def train(cfg: TrainConfig, deepspeed: str | None = None) -> Path:
    """Fine-tune per ``cfg``; returns the run dir (``cfg.out_dir``) holding ``checkpoint-N``
    folders, ``final/`` (adapter + head + w + normaliser + config), ``train_log.jsonl``,
    ``run_info.json`` and ``train_dynamics.png``."""
    trainer = build_trainer(cfg, deepspeed)
    run_dir = Path(cfg.out_dir)
    start = time.perf_counter()
    result = trainer.train(resume_from_checkpoint=trainer.resume_checkpoint)
    elapsed = time.perf_counter() - start
    trainer.save_model(str(run_dir / "final"))
    if trainer.is_world_process_zero():
        steps = max(1, trainer.state.global_step)
        info = {
            "optimizer": trainer.optimizer_name,
            "bf16": trainer.args.bf16,
            "quantization": cfg.quantization,
            "global_step": trainer.state.global_step,
            "train_seconds": elapsed,
            "seconds_per_step": elapsed / steps,
            "train_loss": result.training_loss,
            "world_size": trainer.args.world_size,
            "num_processes": trainer.accelerator.num_processes,
            "distributed_type": str(trainer.accelerator.distributed_type).split(".")[-1],
            "backend": trainer.accelerator.state.backend,
            "device": str(trainer.args.device),
            "report_to": trainer.args.report_to,
        }
        (run_dir / RUN_INFO_NAME).write_text(json.dumps(info, indent=1), encoding="utf-8")
        from stylevla.train.figures import plot_train_dynamics

        plot_train_dynamics(trainer.state.log_history, run_dir / FIGURE_NAME)
    return run_dir


def merge(checkpoint_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> Path:
    """Merge the LoRA adapter of ``checkpoint_dir`` (and its trained vision / merger weights)
    into the base model and save a plain HF checkpoint + processor to ``out_dir``.

    The base is loaded unquantised in bf16 (merging into 4-bit weights would lose precision);
    the result loads with ``AutoModelForImageTextToText`` and serves with vLLM / LMDeploy.
    The regression head is training-only and not exported.
    """
    from peft import PeftModel
    from transformers import AutoModelForImageTextToText

    from stylevla.train.config import load_config

    ckpt = Path(checkpoint_dir)
    if not (ckpt / "adapter_config.json").is_file():
        raise FileNotFoundError(f"{ckpt} holds no LoRA adapter (adapter_config.json)")
    cfg = load_config(ckpt / CONFIG_NAME) if (ckpt / CONFIG_NAME).is_file() else None
    adapter_cfg = json.loads((ckpt / "adapter_config.json").read_text(encoding="utf-8"))
    base_path = resolve_model_path(cfg) if cfg is not None else None
    base_path = base_path or adapter_cfg["base_model_name_or_path"]
    bf16 = cfg is None or resolve_bf16(cfg) or cfg.quantization == "4bit"
    dtype = torch.bfloat16 if bf16 else torch.float32
    base = AutoModelForImageTextToText.from_pretrained(base_path, dtype=dtype)
    model = PeftModel.from_pretrained(base, str(ckpt))
    load_extra_trainable(model, ckpt)
    merged = model.merge_and_unload()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    merged.save_pretrained(out)
    try:  # the checkpoint's copy; without torchvision that needs a config.json (the base's)
        processor = load_vl_processor(ckpt)
    except (OSError, ValueError):
        processor = load_vl_processor(base_path)
    processor.save_pretrained(out)
    return out
