"""Training of the compact VLA: one flat config, a plain PyTorch loop, the project's hybrid loss.

Design:
- ``CompactConfig`` is read like the VLM's ``TrainConfig`` (YAML + ``key=value`` overrides,
  every key and type checked); ``model: compact`` in a config selects this trainer;
- targets: the answer's (T, 5) states minus the motion prior (constant speed and turn rate), normalised per
  (step, component) by the ``Normalizer`` fitted on the training split; REG on those, PIKC on
  the physical states (prior + de-normalised prediction) from the current ego state, combined
  by ``HybridLoss`` with the variant ``reg`` or ``reg+pikc`` (learned ``w_reg``);
- the data order of epoch e is a permutation seeded by (seed, e) and the torch RNG is saved with
  every checkpoint, so a resumed run takes exactly the batches and dropout masks the
  uninterrupted one would, and ablation variants see the same data in the same order;
- ``RUN_DIR``: ``checkpoints/checkpoint-N/`` (model, loss weights, optimiser, scheduler, RNG,
  step), ``final/`` (what ``compact:RUN_DIR`` loads), ``train_log.jsonl`` (+ TensorBoard under
  ``logs/``), ``train_dynamics.png``, ``normalizer.json``, ``embeddings.json``; the decoded
  frames' cache ``cache/`` only while the run needs it (``keep_cache``);
- the cruise gate (``model.cruise_gate``) is trained with binary cross-entropy against "the
  answer keeps its speed exactly" (``cruise_mask``), added to the hybrid loss with weight
  ``gate_weight`` and logged as ``loss_gate``; the regression is trained on every sample;
- ``mirror_prob``: each training sample is mirrored left to right with this probability (frame
  flipped, every y and heading of the inputs and targets negated — a valid scene and answer
  with the other side of the road), so the CNN learns road geometry from twice the layouts;
  drawn from the checkpointed torch RNG, so resume and ablation order are unchanged;
- ``brake_repeat``: the samples whose answer brakes harder than ``brake_decel`` are drawn that
  many times per epoch (``epoch_pool``; the epoch is longer by the repeats, its order still
  seeded by (seed, e)), so the rare hard braking weighs more without a loss of its own;
- ``clearance_weight``: that times the batch mean of ``clearance.clearance_penalty`` (the
  answer's intrusion into the listed cars ahead, moved on at constant velocity) joins PIKC in
  the regression's total, under the same learned precision (logged as ``loss_clearance``; 0 by
  default); ``clearance_headway_s`` extends each of those cars' boxes back by that headway
  (the constant-velocity planner's ``--prediction-headway``; 0 by default). Added beside the
  hybrid loss instead (weight 0.2, squared throughout), it drove
  the regression's learned log-variance to 2.8 where it ends at −0.9 without it (validation
  ADE 3.75 m: the answers stopped short of every car, the regression weighed down to 6 %);
  ``val_overlap`` each epoch is the share of validation answers with any intrusion
  (``clearance.overlap_share``; not logged where the prompts list no agents, FPV);
- ``time_limit_min`` stops a run at a wall-clock budget and still writes ``final/`` (the
  issue's "trained on this CPU in ≤ 15 minutes" is a setting, not a hope);
- style heads (``style_heads``, ``model.CompactVLA``): the hybrid loss is taken over every
  (sample, style) pair whose future the export has (``style_targets: all``: each state teaches
  all five heads; ``own``: only the commanded style's head, the control without counterfactual
  supervision), the cruise gate per head likewise, and the command classifier is trained with
  cross-entropy against the commanded style (``style_weight``), logged as ``loss_style`` with
  ``val_style_acc`` each epoch.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
import torch

from stylevla.compact.clearance import clearance_penalty, overlap_share
from stylevla.compact.data import CompactSplit, load_split
from stylevla.compact.model import (
    CURRENT_ACCEL_INDEX,
    N_STYLES,
    CompactModelConfig,
    CompactVLA,
    apply_cruise,
    cruise_mask,
    decode_states,
    motion_prior,
)
from stylevla.compact.prompt_inputs import (
    BASE_STATE_DIM,
    LEAD_STATE_DIM,
    MIRROR_SIGNS,
    agent_slots,
)
from stylevla.compact.text import EMBEDDINGS_NAME, CommandEncoder
from stylevla.dataset.store import atomic_write_json
from stylevla.eval.metrics import per_sample_metrics
from stylevla.export.llava import export_template, export_view
from stylevla.export.prompts import (
    DEFAULT_TEMPLATE,
    PromptTemplate,
    has_route_section,
    load_template,
    save_template,
)
from stylevla.kinematics import FUTURE_DT
from stylevla.styles import STYLES
from stylevla.train.config import COMPACT_MODEL, config_from_dict, load_config_dict
from stylevla.train.data import NORMALIZER_NAME, Normalizer
from stylevla.train.figures import plot_train_dynamics, read_log
from stylevla.train.loss import REGRESSION_VARIANTS, HybridLoss, LossConfig, reg_loss_per_sample

LOG_NAME = "train_log.jsonl"
FIGURE_NAME = "train_dynamics.png"
CONFIG_NAME = "compact_config.json"
MODEL_FILE = "model.pt"
MODEL_CONFIG_NAME = "model_config.json"
#: The prompt template of the training export, saved with the model: the runner reads prompts
#: with it (``export.prompt_parse``), so a ``--template`` wording parses as in training.
TEMPLATE_NAME = "prompt_template.json"
FINAL_DIR = "final"
CHECKPOINTS_DIR = "checkpoints"


@dataclass(frozen=True)
class CompactConfig:
    """Every setting of one compact-VLA run (defaults: the BEV model of the issue)."""

    model: str = COMPACT_MODEL
    export_dir: str | None = None  #: EXPORT_DIR of one view (``stylevla export``)
    view: Literal["bev", "fpv"] = "bev"
    horizon: float = 3.0
    out_dir: str = "runs/compact_bev"
    variant: str = "reg+pikc"  #: ``reg`` or ``reg+pikc``
    subset: int | None = None  #: first N training samples (data-scaling study)
    # ---- network (defaults: ``CompactModelConfig``, the one place they are set)
    image_size: int = CompactModelConfig.image_size
    channels: tuple[int, ...] = CompactModelConfig.channels
    vision_dim: int = CompactModelConfig.vision_dim
    text_dim: int = CompactModelConfig.text_dim
    state_hidden: int = CompactModelConfig.state_hidden
    hidden: int = CompactModelConfig.hidden
    dropout: float = CompactModelConfig.dropout
    cruise_gate: bool = CompactModelConfig.cruise_gate
    image_crop: tuple[float, float, float, float] | None = CompactModelConfig.image_crop
    decoder: str = CompactModelConfig.decoder
    style_heads: bool = CompactModelConfig.style_heads
    #: read the state vector's lead block too (``prompt_inputs``: the nearest agent in the
    #: corridor ahead): the model's ``state_dim`` is then ``LEAD_STATE_DIM``
    lead_features: bool = False
    #: read the route block (the prompt's route section: needs an ``export --route`` export)
    route_features: bool = CompactModelConfig.route_features
    modes: int = CompactModelConfig.modes
    mode_weight: float = 1.0  #: weight of the mode head's cross-entropy (``modes`` > 1)
    #: which style heads a sample trains: ``all`` the styles whose future the export has from
    #: its state, ``own`` only the commanded one (style heads only)
    style_targets: Literal["all", "own"] = "all"
    style_weight: float = 1.0  #: weight of the command classifier's cross-entropy
    #: share of the other styles' (sample, style) pairs a step trains (``style_targets: all``):
    #: below 1 the commanded style's own future weighs more than the others' in each head
    style_other_share: float = 1.0
    # ---- optimisation
    lr: float = 2e-3
    w_lr: float = 1e-2  #: learnable log-variance w_reg
    weight_decay: float = 1e-4
    epochs: float = 40.0
    max_steps: int = -1  #: > 0 overrides ``epochs``
    batch_size: int = 128
    warmup_ratio: float = 0.03
    max_grad_norm: float = 1.0
    gate_weight: float = 1.0  #: weight of the cruise gate's cross-entropy
    mirror_prob: float = 0.0  #: probability of mirroring a training sample left to right
    #: draw the samples whose answer brakes harder than ``brake_decel`` (m/s², its lowest
    #: acceleration) this many times per epoch: the planner's hard braking behind a slower
    #: car is rare in the data and is what closed-loop collisions lack (docs/closed_loop.md)
    brake_repeat: int = 1
    brake_decel: float = 2.0
    #: weight of the clearance term (``compact.clearance``): the answer's intrusion into the
    #: listed cars ahead moved on at constant velocity, in the regression's total beside PIKC
    clearance_weight: float = 0.0
    #: the headway [s] behind each of those cars that the term also keeps free
    #: (``clearance.intrusions``): the constant-velocity planner's ``--prediction-headway``
    clearance_headway_s: float = 0.0
    #: the residual normaliser's statistics per (step, component), or per component pooled
    #: over the steps (errors then weigh the same in metres at every step)
    normalize_per_step: bool = True
    # ---- bookkeeping
    seed: int = 0
    logging_steps: int = 20
    save_steps: int = 500
    save_total_limit: int | None = 2
    threads: int | None = None  #: torch CPU threads (None: torch's default)
    time_limit_min: float | None = None  #: stop training after this wall-clock budget
    report_to: Literal["auto", "none", "tensorboard"] = "auto"
    resume_from_checkpoint: str | None = None  #: a ``checkpoint-N`` dir, or "last"
    cache_dir: str | None = None  #: decoded-frame cache (default: out_dir/cache)
    #: keep ``out_dir/cache`` after a finished run (1-3 GB at corpus scale); a run stopped by
    #: ``time_limit_min`` and an explicit ``cache_dir`` (the ablation's shared one) are kept
    keep_cache: bool = False

    def __post_init__(self) -> None:
        if self.model != COMPACT_MODEL:
            raise ValueError(f"model must be {COMPACT_MODEL!r} for a compact run")
        if self.variant.replace(" ", "").lower() not in REGRESSION_VARIANTS:
            raise ValueError(f"variant must be one of {REGRESSION_VARIANTS}, got {self.variant!r}")
        for name in ("batch_size", "logging_steps", "save_steps", "image_size"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.max_steps <= 0 and self.epochs <= 0:
            raise ValueError("either epochs or max_steps must be > 0")
        if not 0.0 <= self.mirror_prob <= 1.0:
            raise ValueError(f"mirror_prob must be in [0, 1], got {self.mirror_prob}")
        if self.brake_repeat < 1 or self.brake_decel <= 0:
            raise ValueError(
                f"brake_repeat must be >= 1 and brake_decel > 0, got {self.brake_repeat}, "
                f"{self.brake_decel}"
            )
        if not (self.clearance_weight >= 0.0 and math.isfinite(self.clearance_weight)):
            raise ValueError(f"clearance_weight must be >= 0, got {self.clearance_weight}")
        if not (self.clearance_headway_s >= 0.0 and math.isfinite(self.clearance_headway_s)):
            raise ValueError(f"clearance_headway_s must be >= 0, got {self.clearance_headway_s}")
        if not 0.0 <= self.style_other_share <= 1.0:
            raise ValueError(f"style_other_share must be in [0, 1], got {self.style_other_share}")
        if self.style_targets not in ("all", "own"):
            raise ValueError(f"style_targets must be 'all' or 'own', got {self.style_targets!r}")
        if self.subset is not None and self.subset <= 0:
            raise ValueError(f"subset must be > 0 or null, got {self.subset}")
        steps = self.horizon / FUTURE_DT
        if self.horizon <= 0 or abs(steps - round(steps)) > 1e-6:
            raise ValueError(f"horizon must be a positive multiple of {FUTURE_DT} s")
        self.model_config()  # the network's own checks (modes, crop, decoder) before any data

    @property
    def horizon_steps(self) -> int:
        return round(self.horizon / FUTURE_DT)

    def model_config(self) -> CompactModelConfig:
        """The network's config: every ``CompactModelConfig`` field this config carries."""
        shared = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(CompactModelConfig)
            if f.name in {g.name for g in dataclasses.fields(self)}
        }
        shared["channels"] = tuple(self.channels)
        shared["state_dim"] = LEAD_STATE_DIM if self.lead_features else BASE_STATE_DIM
        if self.image_crop is not None:
            shared["image_crop"] = tuple(self.image_crop)
        return CompactModelConfig(horizon_steps=self.horizon_steps, **shared)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["channels"] = list(self.channels)
        out["image_crop"] = None if self.image_crop is None else list(self.image_crop)
        return out


def load_compact_config(path: str | os.PathLike[str] | None, overrides=()) -> CompactConfig:
    """``CompactConfig`` from a YAML file plus ``key=value`` overrides (checked like
    ``stylevla.train.config.load_config``)."""
    return config_from_dict(load_config_dict(path, list(overrides)), CompactConfig)


# --------------------------------------------------------------------------- tensors
def _no_tensor() -> torch.Tensor:
    return torch.empty(0)


def epoch_pool(target: torch.Tensor, repeat: int, decel: float) -> np.ndarray:
    """Indices one epoch draws from: every sample once, those whose answer's lowest
    acceleration is below ``-decel`` (``target`` (N, T, 5) physical states) ``repeat`` times."""
    n = len(target)
    if repeat <= 1:
        return np.arange(n)
    hard = np.flatnonzero((target[:, :, 3].amin(dim=1) < -decel).numpy())  # [x, y, v, a, θ]
    return np.concatenate([np.arange(n), np.repeat(hard, repeat - 1)])


@dataclass
class _Tensors:
    images: torch.Tensor
    text: torch.Tensor
    states: torch.Tensor
    prior: torch.Tensor
    target_norm: torch.Tensor
    target: torch.Tensor
    current: torch.Tensor
    speeds: torch.Tensor
    yaw_rates: torch.Tensor
    cruise: torch.Tensor  #: (N,) float 1 where the answer keeps its speed exactly
    # ---- style heads only (empty otherwise)
    #: (N,) long, the commanded style (index in ``STYLES``)
    style_idx: torch.Tensor = dataclasses.field(default_factory=_no_tensor)
    #: (N, S, T, 5) every style's future; (N, S) bool, the heads this sample trains
    style_target: torch.Tensor = dataclasses.field(default_factory=_no_tensor)
    style_avail: torch.Tensor = dataclasses.field(default_factory=_no_tensor)
    #: normalised residuals of ``style_target``; (N, S) float, ``cruise_mask`` per style
    style_target_norm: torch.Tensor = dataclasses.field(default_factory=_no_tensor)
    style_cruise: torch.Tensor = dataclasses.field(default_factory=_no_tensor)

    def take(self, idx: torch.Tensor) -> _Tensors:
        return _Tensors(
            *(
                v[idx] if len(v) else v
                for v in (getattr(self, f.name) for f in dataclasses.fields(self))
            )
        )


def _style_index(styles: list[str]) -> torch.Tensor:
    """(N,) index in ``STYLES`` of each sample's commanded style."""
    unknown = sorted(set(styles) - set(STYLES))
    if unknown:
        raise ValueError(f"style heads need samples of the styles {STYLES}, found {unknown}")
    return torch.tensor([STYLES.index(s) for s in styles], dtype=torch.long)


def _style_tensors(data: _Tensors, split: CompactSplit, steps: int, which: str) -> _Tensors:
    """``data`` with the style heads' targets: every style's future from the sample's state
    (``CompactSplit.style_targets``; the commanded style's is the answer itself), trained where
    present (``which == "all"``) or for the commanded style only (``"own"``)."""
    if split.style_targets is None:
        raise ValueError("style heads need every style's future (re-export, or clear the cache)")
    idx = _style_index(split.styles)
    target = torch.from_numpy(split.style_targets[:, :, :steps]).float()
    missing = torch.isnan(target)
    own = torch.nn.functional.one_hot(idx, N_STYLES).bool()
    avail = own if which == "own" else own | ~missing.flatten(2).any(dim=-1)
    target = torch.where(missing, data.prior[:, None], target)
    target[own] = data.target
    return dataclasses.replace(
        data,
        style_idx=idx,
        style_target=target,
        style_avail=avail,
        style_cruise=cruise_mask(target.flatten(0, 1)).float().reshape(len(idx), N_STYLES),
    )


def _tensors(split: CompactSplit, encoder: CommandEncoder, steps: int) -> _Tensors:
    """The split as tensors; ``target_norm`` is filled by ``_normalise`` once the normaliser
    is fitted (on the training split's own residuals ``target - prior``)."""
    b = split.inputs
    prior = motion_prior(torch.from_numpy(b.speeds), torch.from_numpy(b.yaw_rates), steps)
    target = torch.from_numpy(split.targets[:, :steps]).float()
    return _Tensors(
        images=torch.from_numpy(b.images),
        text=torch.from_numpy(encoder.encode(b.commands)),
        states=torch.from_numpy(b.states),
        prior=prior,
        target_norm=torch.empty(0),
        target=target,
        current=torch.from_numpy(split.current).float(),
        speeds=torch.from_numpy(b.speeds).float(),
        yaw_rates=torch.from_numpy(b.yaw_rates).float(),
        cruise=cruise_mask(target).float(),
    )


def _normalise(data: _Tensors, norm: Normalizer) -> _Tensors:
    data.target_norm = norm.normalize(data.target - data.prior).float()
    if len(data.style_target):
        data.style_target_norm = norm.normalize(data.style_target - data.prior[:, None]).float()
    return data


#: Signs of ``[x, y, v, a, heading]`` and of the state vector under a left-right mirror.
_MIRROR_OUT = torch.tensor([1.0, -1.0, 1.0, 1.0, -1.0])
_MIRROR_STATE = torch.from_numpy(MIRROR_SIGNS)


def _mirrored(batch: _Tensors, flip: torch.Tensor, norm: Normalizer) -> _Tensors:
    """``batch`` with the samples where ``flip`` is true mirrored left to right."""
    if not bool(flip.any()):
        return batch
    f = flip.reshape(-1, 1)
    out = dataclasses.replace(
        batch,
        images=torch.where(f.reshape(-1, 1, 1, 1), batch.images.flip(-1), batch.images),
        states=torch.where(f, batch.states * _MIRROR_STATE, batch.states),
        prior=torch.where(f.unsqueeze(-1), batch.prior * _MIRROR_OUT, batch.prior),
        target=torch.where(f.unsqueeze(-1), batch.target * _MIRROR_OUT, batch.target),
        style_target=(
            torch.where(f[..., None, None], batch.style_target * _MIRROR_OUT, batch.style_target)
            if len(batch.style_target)
            else batch.style_target
        ),
        current=torch.where(f, batch.current * _MIRROR_OUT, batch.current),
        yaw_rates=torch.where(flip, -batch.yaw_rates, batch.yaw_rates),
    )
    return _normalise(out, norm)


def predict_physical(
    model: CompactVLA, norm: Normalizer, images, text, states, speeds, yaw_rates
) -> torch.Tensor:
    """(B, T, 5) physical states: the motion prior plus the de-normalised residual, with the
    exact velocity-keeping profile where the cruise gate is on."""
    raw, gate = model.outputs(images, text, states)
    prior = motion_prior(speeds, yaw_rates, model.config.horizon_steps).to(raw.device)
    return _answer_states(model, norm, raw, gate, prior, states, speeds, yaw_rates)


def _decoded(model: CompactVLA, norm: Normalizer, raw, prior, states, speeds, yaw_rates):
    """The decoder's physical states (``decode_states``; the current acceleration read from
    the raw state vector, as the prompt gives it)."""
    return decode_states(
        model.config,
        raw,
        prior,
        norm.denormalize,
        speeds,
        yaw_rates,
        states[:, CURRENT_ACCEL_INDEX].float(),
    )


def _answer_states(model, norm, raw, gate, prior, states, speeds, yaw_rates) -> torch.Tensor:
    """The decoded states, velocity keeping where the gate is on."""
    return apply_cruise(_decoded(model, norm, raw, prior, states, speeds, yaw_rates), gate, speeds)


class _PairRows(NamedTuple):
    """Per (sample, style) pair, what decoding and the loss read of its sample."""

    prior: torch.Tensor
    states: torch.Tensor
    speeds: torch.Tensor
    yaw_rates: torch.Tensor
    current: torch.Tensor


def _style_head_batch(
    model: CompactVLA, batch: _Tensors, style_weight: float, other_share: float = 1.0
):
    """What one training step of a style-heads model fits: the residuals and gate logits of the
    (sample, style) pairs the batch trains (``style_avail``; of the pairs of another style than
    the commanded one, a random ``other_share`` of them, drawn from the checkpointed torch RNG),
    their targets, their samples' rows (``_PairRows``), and the command classifier's
    cross-entropy times ``style_weight``."""
    out = model.style_outputs(batch.images, batch.text, batch.states)
    sel = batch.style_avail
    if other_share < 1.0:
        own = torch.nn.functional.one_hot(batch.style_idx, N_STYLES).bool()
        sel = sel & (own | (torch.rand(sel.shape) < other_share))
    sample = torch.arange(len(sel))[:, None].expand_as(sel)[sel]
    rows = _PairRows(*(getattr(batch, f)[sample] for f in _PairRows._fields))
    loss_style = torch.nn.functional.cross_entropy(out.style_logits, batch.style_idx)
    return (
        out.residual[sel],
        None if out.gate is None else out.gate[sel],
        batch.style_target_norm[sel],
        batch.style_cruise[sel],
        rows,
        {"loss_style": style_weight * loss_style},
    )


def _mode_batch(model: CompactVLA, batch: _Tensors, loss_fn: HybridLoss, mode_weight: float):
    """What one training step of a multi-modal model fits, winner takes all: of each sample's
    modes the one nearest its target in the loss's own terms (``reg_loss_per_sample`` with the
    loss's component weights) is the prediction the hybrid loss trains, and the mode head's
    cross-entropy against that choice, times ``mode_weight``, is added."""
    residual, logits, gate = model.mode_outputs(batch.images, batch.text, batch.states)
    b, k = residual.shape[:2]
    target = batch.target_norm[:, None].expand_as(residual).reshape(b * k, *residual.shape[2:])
    with torch.no_grad():
        dist = reg_loss_per_sample(
            residual.detach().reshape(b * k, *residual.shape[2:]),
            target,
            loss_fn.reg_weights,
        ).reshape(b, k)
    winner = dist.argmin(dim=1)
    loss_mode = torch.nn.functional.cross_entropy(logits, winner)
    return residual[torch.arange(b), winner], gate, {"loss_mode": mode_weight * loss_mode}


# --------------------------------------------------------------------------- saving
def save_model(
    out: Path, model: CompactVLA, norm: Normalizer, encoder: CommandEncoder, cfg: CompactConfig
) -> Path:
    """Write everything ``compact:`` needs to answer into ``out`` (atomically: a temp dir,
    then rename)."""
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    torch.save(model.state_dict(), tmp / MODEL_FILE)
    atomic_write_json(tmp / MODEL_CONFIG_NAME, model.config.to_dict())
    norm.save(tmp / NORMALIZER_NAME)
    encoder.save(tmp / EMBEDDINGS_NAME)
    atomic_write_json(tmp / CONFIG_NAME, cfg.to_dict())
    save_template(tmp / TEMPLATE_NAME, export_template(cfg.export_dir))
    shutil.rmtree(out, ignore_errors=True)
    os.replace(tmp, out)
    return out


def _saved_model_dir(path: str | os.PathLike[str]) -> Path:
    """The folder ``save_model`` wrote: a RUN_DIR means its ``final/``, anything else (``final/``
    itself, a checkpoint, the shipped model's folder) is that folder."""
    path = Path(path)
    return path / FINAL_DIR if (path / FINAL_DIR / MODEL_FILE).is_file() else path


def load_model(path: str | os.PathLike[str]) -> tuple[CompactVLA, Normalizer, CommandEncoder]:
    """The model, normaliser and embedding cache saved by ``save_model`` (``final/`` or a
    checkpoint); a RUN_DIR means its ``final/``."""
    path = _saved_model_dir(path)
    if not (path / MODEL_FILE).is_file():
        raise FileNotFoundError(f"{path}: no compact model ({MODEL_FILE}) found")
    cfg = CompactModelConfig.from_dict(json.loads((path / MODEL_CONFIG_NAME).read_text()))
    model = CompactVLA(cfg)
    model.load_state_dict(torch.load(path / MODEL_FILE, map_location="cpu", weights_only=True))
    model.eval()
    return (
        model,
        Normalizer.load(path / NORMALIZER_NAME),
        CommandEncoder.load(path / EMBEDDINGS_NAME),
    )


def load_model_template(path: str | os.PathLike[str]) -> PromptTemplate:
    """The prompt template a model saved by ``save_model`` was trained with (``final/`` of a
    RUN_DIR, or a checkpoint); the default wording for a model saved without one."""
    file = _saved_model_dir(path) / TEMPLATE_NAME
    return load_template(file) if file.is_file() else DEFAULT_TEMPLATE


def load_model_view(path: str | os.PathLike[str]) -> str | None:
    """The view (``bev`` / ``fpv``) a model saved by ``save_model`` was trained on, from its
    ``compact_config.json``; None for a model saved without one. A BEV model shown FPV frames (or
    the other way) answers without error and wrongly, so evaluation and driving check this."""
    file = _saved_model_dir(path) / CONFIG_NAME
    if not file.is_file():
        return None
    view = json.loads(file.read_text()).get("view")
    return str(view) if view else None


def _checkpoints(run_dir: Path) -> list[Path]:
    root = run_dir / CHECKPOINTS_DIR
    if not root.is_dir():
        return []
    found = [p for p in root.glob("checkpoint-*") if (p / "state.json").is_file()]
    return sorted(found, key=lambda p: int(p.name.split("-")[1]))


def _save_checkpoint(run_dir, step, model, loss_fn, opt, sched, norm, encoder, cfg, limit):
    ckpt = run_dir / CHECKPOINTS_DIR / f"checkpoint-{step}"
    save_model(ckpt, model, norm, encoder, cfg)
    torch.save(
        {
            "loss": loss_fn.state_dict(),
            "optimizer": opt.state_dict(),
            "scheduler": sched.state_dict(),
            "rng": torch.get_rng_state(),
        },
        ckpt / "trainer.pt",
    )
    atomic_write_json(ckpt / "state.json", {"step": step})
    if limit is not None:
        for old in _checkpoints(run_dir)[:-limit]:
            shutil.rmtree(old, ignore_errors=True)
    return ckpt


# --------------------------------------------------------------------------- training
def _val_metrics(model, norm, val: _Tensors | None) -> dict[str, float]:
    if val is None:
        return {}
    model.eval()
    with torch.no_grad():
        raw, gate = model.outputs(val.images, val.text, val.states)
        pred = _answer_states(
            model, norm, raw, gate, val.prior, val.states, val.speeds, val.yaw_rates
        )
        logits = model.command_logits(val.text) if model.config.style_heads else None
    model.train()
    m = per_sample_metrics(
        pred.numpy().astype(np.float64),
        val.target.numpy().astype(np.float64),
        np.ones(len(pred), dtype=bool),
        val.current.numpy().astype(np.float64),
    )
    out = {f"val_{k}": float(np.mean(m[k])) for k in ("ade", "fde", "psr", "mr", "kce")}
    if bool((agent_slots(val.states)[..., 0] > 0.5).any()):  # FPV prompts list no agents
        out["val_overlap"] = overlap_share(pred, val.states)
    if gate is not None:
        out["val_cruise_acc"] = float(((gate > 0).float() == val.cruise).float().mean())
    if logits is not None:
        out["val_style_acc"] = float((logits.argmax(-1) == val.style_idx).float().mean())
    return out


def _writer(cfg: CompactConfig, run_dir: Path):
    report = cfg.report_to
    if report == "none":
        return None
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        if report == "tensorboard":
            raise ImportError(
                "report_to=tensorboard needs tensorboard: pip install tensorboard"
            ) from None
        return None
    return SummaryWriter(str(run_dir / "logs"))


def _resume_path(cfg: CompactConfig, run_dir: Path) -> Path | None:
    if cfg.resume_from_checkpoint is None:
        return None
    if cfg.resume_from_checkpoint == "last":
        found = _checkpoints(run_dir)
        return found[-1] if found else None
    path = Path(cfg.resume_from_checkpoint)
    if not (path / "state.json").is_file():
        raise FileNotFoundError(f"{path} is not a compact checkpoint")
    return path


def check_export_view(cfg: CompactConfig) -> None:
    """Refuse an export of the other view: a BEV config on FPV frames (or the reverse) would train
    without error on inputs it was not set up for."""
    view = export_view(cfg.export_dir)
    if view is not None and view != cfg.view:
        raise ValueError(
            f"{cfg.export_dir} is a {view.upper()} export but the config says view: {cfg.view} "
            f"(configs/train/compact_{view}.yaml trains {view.upper()} exports)"
        )
    if cfg.route_features and not has_route_section(export_template(cfg.export_dir)):
        raise ValueError(
            f"route_features: true needs prompts with the route section, and {cfg.export_dir} "
            "has none: export it with `stylevla export ... --route`"
        )
    if cfg.clearance_weight > 0 and cfg.view == "fpv":
        raise ValueError(
            "clearance_weight > 0 reads the prompt's agent table, which FPV prompts do not "
            "have (the term would be 0): train it on a BEV export"
        )


def train_compact(
    cfg: CompactConfig, progress: Callable[[int, int, dict[str, float]], None] | None = None
) -> Path:
    """Train ``cfg`` and return the run directory (``final/`` holds the model).

    ``progress(step, total, last_logs)`` is called after every optimiser step."""
    if cfg.export_dir is None:
        raise ValueError("export_dir is not set (export_dir=PATH on the command line)")
    check_export_view(cfg)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    run_dir = Path(cfg.out_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(run_dir / CONFIG_NAME, cfg.to_dict())
    started = time.monotonic()
    cache = cfg.cache_dir or str(run_dir / "cache")
    crop = None if cfg.image_crop is None else tuple(cfg.image_crop)
    train_split = load_split(cfg.export_dir, "train", cfg.image_size, cache, crop=crop).subset(
        cfg.subset
    )
    try:
        val_split = load_split(cfg.export_dir, "val", cfg.image_size, cache, crop=crop)
    except (FileNotFoundError, ValueError):
        val_split = None
    steps_t = cfg.horizon_steps
    if train_split.targets.shape[1] < steps_t:
        raise ValueError(
            f"the export's answers have {train_split.targets.shape[1]} states; horizon "
            f"{cfg.horizon} s needs {steps_t}"
        )

    encoder = CommandEncoder.load(run_dir / EMBEDDINGS_NAME)
    encoder.warm(train_split.inputs.commands + (val_split.inputs.commands if val_split else []))
    encoder.save(run_dir / EMBEDDINGS_NAME)
    data = _tensors(train_split, encoder, steps_t)
    val = _tensors(val_split, encoder, steps_t) if val_split is not None else None
    if cfg.style_heads:
        data = _style_tensors(data, train_split, steps_t, cfg.style_targets)
        if val is not None:
            val = _style_tensors(val, val_split, steps_t, "own")
    norm = Normalizer(per_step=cfg.normalize_per_step).fit((data.target - data.prior).numpy())
    norm.save(run_dir / NORMALIZER_NAME)
    data = _normalise(data, norm)
    val = _normalise(val, norm) if val is not None else None

    torch.manual_seed(cfg.seed)
    model = CompactVLA(cfg.model_config())
    states = torch.from_numpy(train_split.inputs.states)
    model.set_state_stats(states.mean(0), states.std(0))
    loss_fn = HybridLoss(LossConfig.from_variant(cfg.variant))
    groups = [{"params": list(model.parameters()), "lr": cfg.lr}]
    if loss_fn.uncertainty is not None:
        groups.append({"params": [loss_fn.uncertainty.w_reg], "lr": cfg.w_lr, "weight_decay": 0.0})
    opt = torch.optim.AdamW(groups, weight_decay=cfg.weight_decay)
    pool = epoch_pool(data.target, cfg.brake_repeat, cfg.brake_decel)
    n = len(pool)
    per_epoch = max(1, math.ceil(n / cfg.batch_size))
    total = cfg.max_steps if cfg.max_steps > 0 else max(1, math.ceil(cfg.epochs * per_epoch))
    warmup = int(round(cfg.warmup_ratio * total))

    def lr_lambda(step: int) -> float:
        if step < warmup:
            return (step + 1) / max(1, warmup)
        progress_ = (step - warmup) / max(1, total - warmup)
        return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress_)))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda)
    step = 0
    log_path = run_dir / LOG_NAME
    resume = _resume_path(cfg, run_dir)
    if resume is not None:
        model.load_state_dict(torch.load(resume / MODEL_FILE, weights_only=True))
        state = torch.load(resume / "trainer.pt", weights_only=False)
        loss_fn.load_state_dict(state["loss"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        torch.set_rng_state(state["rng"])
        step = int(json.loads((resume / "state.json").read_text())["step"])
        if log_path.is_file():  # the curve continues from the checkpoint, not from the crash
            kept = [r for r in read_log(log_path) if r.get("step", 0) <= step]
            log_path.write_text("".join(json.dumps(r) + "\n" for r in kept), encoding="utf-8")
    elif log_path.is_file():
        log_path.unlink()

    reg_params = [p for name, p in model.named_parameters() if not name.startswith("gate.")]
    writer = _writer(cfg, run_dir)
    uses_ce = loss_fn.config.use_ce
    model.train()
    logs: dict[str, float] = {}
    stopped_early = False
    with log_path.open("a", encoding="utf-8") as log:
        while step < total:
            epoch, k = divmod(step, per_epoch)
            perm = pool[np.random.default_rng([cfg.seed, epoch]).permutation(n)]
            idx = torch.from_numpy(perm[k * cfg.batch_size : (k + 1) * cfg.batch_size])
            batch = data.take(idx)
            if cfg.mirror_prob > 0:
                batch = _mirrored(batch, torch.rand(len(idx)) < cfg.mirror_prob, norm)
            if cfg.style_heads:
                pred, gate, target_norm, cruise, rows, extra = _style_head_batch(
                    model, batch, cfg.style_weight, cfg.style_other_share
                )
            elif cfg.modes > 1:
                pred, gate, extra = _mode_batch(model, batch, loss_fn, cfg.mode_weight)
                target_norm, cruise, rows = batch.target_norm, batch.cruise, batch
            else:
                pred, gate = model.outputs(batch.images, batch.text, batch.states)
                target_norm, cruise, rows, extra = batch.target_norm, batch.cruise, batch, {}
            phys = _decoded(model, norm, pred, rows.prior, rows.states, rows.speeds, rows.yaw_rates)
            if model.config.decoder != "states":  # the loss reads normalised residual states
                pred = norm.normalize(phys - rows.prior).float()
            clearance = (
                cfg.clearance_weight
                * clearance_penalty(phys, rows.states, cfg.clearance_headway_s).mean()
                if cfg.clearance_weight > 0
                else None
            )
            loss, logs = loss_fn(
                pred_states=pred,
                target_states=target_norm,
                current_state=rows.current,
                pred_states_phys=phys,
                extra_reg=clearance,
            )
            logs = {**logs, "loss_hybrid": logs["loss_total"]}
            if clearance is not None:
                logs["loss_clearance"] = float(clearance.detach())
            for name, term in extra.items():
                loss = loss + term
                logs[name] = float(term.detach())
            if gate is not None:
                loss_gate = torch.nn.functional.binary_cross_entropy_with_logits(gate, cruise)
                loss = loss + cfg.gate_weight * loss_gate
                logs["loss_gate"] = float(loss_gate.detach())
            logs["loss_total"] = float(loss.detach())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(reg_params, cfg.max_grad_norm)
            if gate is not None:  # clipped on its own: the regression's step is as without it
                torch.nn.utils.clip_grad_norm_(model.gate.parameters(), cfg.max_grad_norm)
            opt.step()
            sched.step()
            step += 1
            out_of_time = (
                cfg.time_limit_min is not None
                and time.monotonic() - started > 60.0 * cfg.time_limit_min
            )
            end_of_epoch = step % per_epoch == 0 or step == total or out_of_time
            if step % cfg.logging_steps == 0 or end_of_epoch:
                record = {"step": step, "epoch": step / per_epoch, "lr": sched.get_last_lr()[0]}
                record.update(
                    {k: v for k, v in logs.items() if uses_ce or k not in ("loss_ce", "w_ce")}
                )
                record["grad_norm"] = float(grad_norm)
                if end_of_epoch:
                    record.update(_val_metrics(model, norm, val))
                log.write(json.dumps(record) + "\n")
                log.flush()
                if writer is not None:
                    for key, value in record.items():
                        if key != "step":
                            writer.add_scalar(f"train/{key}", value, step)
            if step % cfg.save_steps == 0 or step == total or out_of_time:
                _save_checkpoint(
                    run_dir,
                    step,
                    model,
                    loss_fn,
                    opt,
                    sched,
                    norm,
                    encoder,
                    cfg,
                    cfg.save_total_limit,
                )
            if progress is not None:
                progress(step, total, logs)
            if out_of_time and step < total:
                stopped_early = True
                break
    if writer is not None:
        writer.close()
    model.eval()
    save_model(run_dir / FINAL_DIR, model, norm, encoder, cfg)
    plot_train_dynamics(read_log(log_path), run_dir / FIGURE_NAME)
    if not (cfg.keep_cache or cfg.cache_dir or stopped_early):
        shutil.rmtree(cache, ignore_errors=True)
    atomic_write_json(
        run_dir / "run_meta.json",
        {
            "steps": step,
            "planned_steps": total,
            "stopped_early": stopped_early,
            "train_samples": len(train_split),
            "epoch_draws": n,  # train_samples + the hard-braking repeats (brake_repeat)
            "seconds_this_session": round(time.monotonic() - started, 1),
            "variant": cfg.variant,
            "torch_threads": torch.get_num_threads(),
        },
    )
    return run_dir
