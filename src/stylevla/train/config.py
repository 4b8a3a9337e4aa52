"""Training configuration of StyleVLA fine-tuning (paper Sec. II-D, Table V).

Design: one flat, frozen ``TrainConfig`` dataclass whose defaults are Table V (Qwen3-VL-4B,
QLoRA 4-bit NF4, LoRA (256, 512, 0.05) on the language model's attention and MLP projections,
8-bit AdamW, cosine schedule with 3 % warmup, base LR 1e-4 and the component LRs vision 2e-6,
merger 1e-5, head 1e-5, w 5e-5, bf16). ``load_config`` reads a flat YAML mapping and applies
``key=value`` overrides (values parsed as YAML scalars), checking every key and type against
the dataclass so a typo is an error, not a silently ignored setting. A ``model`` of the form
``tiny:<arch>`` means "build ``build_tiny_qwen_vl(arch)`` into ``out_dir/tiny_model``" (tests,
demos). Settings not in the paper (epochs, batch size, accumulation) are marked as ours.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from stylevla.train.loss import VARIANTS

#: The language model projections LoRA adapts (attention and MLP; the vision tower is excluded
#: by a module-name filter in ``models.py`` since its blocks use the same names).
LORA_TARGETS: tuple[str, ...] = (
    "q_proj",
    "k_proj",
    "v_proj",
    "o_proj",
    "gate_proj",
    "up_proj",
    "down_proj",
)
#: Prefix of a ``model`` value asking for a tiny random model built at run time.
TINY_PREFIX = "tiny:"
#: File name of the config saved in a run directory and in each checkpoint.
CONFIG_NAME = "train_config.yaml"


@dataclass(frozen=True)
class TrainConfig:
    """Every setting of one fine-tuning run (defaults: paper Table V, Qwen3-VL-4B)."""

    # ---- model / data
    model: str = "Qwen/Qwen3-VL-4B-Instruct"  #: hub id, local path or ``tiny:<arch>``
    export_dir: str | None = None  #: EXPORT_DIR of one view (``stylevla export``)
    view: Literal["bev", "fpv"] = "bev"
    horizon: float = 3.0  #: seconds; recorded and checked against the exported targets
    out_dir: str = "runs/stylevla"
    variant: str = "ce+reg+pikc"  #: loss ablation variant (Table VI)
    subset: int | None = None  #: first N training samples (data-scaling study); None = all
    max_image_size: int | None = 448  #: longest image side fed to the processor
    max_length: int | None = None  #: token cut of the (right-padded) sequence
    # ---- LoRA / quantisation
    lora_r: int = 256
    lora_alpha: int = 512
    lora_dropout: float = 0.05
    lora_target_modules: tuple[str, ...] = LORA_TARGETS
    quantization: Literal["4bit", "none"] = "4bit"  #: NF4, double quant, bf16 compute
    train_vision: bool = True  #: vision tower (without merger) trainable at ``vision_lr``
    train_merger: bool = True  #: vision→language merger trainable at ``merger_lr``
    # ---- optimisation (Table V)
    lr: float = 1e-4  #: LoRA ("base") learning rate
    vision_lr: float = 2e-6
    merger_lr: float = 1e-5
    head_lr: float = 1e-5
    w_lr: float = 5e-5  #: learnable log-variances w_ce, w_reg
    weight_decay: float = 0.0
    optimizer: Literal["auto", "adamw_8bit", "adamw_torch"] = "auto"  #: auto: 8-bit if bnb
    lr_scheduler: str = "cosine"
    warmup_ratio: float = 0.03
    max_grad_norm: float = 1.0
    # ---- schedule (ours; not in the paper)
    epochs: float = 3.0
    max_steps: int = -1  #: > 0 overrides ``epochs``
    batch_size: int = 1  #: per device
    grad_accum: int = 16
    # ---- precision / memory
    bf16: bool | None = None  #: None: bf16 where the hardware supports it
    gradient_checkpointing: bool = True
    attn_implementation: str | None = None  #: e.g. "sdpa", "flash_attention_2"
    # ---- head
    head_mlp_hidden: int = 512
    head_dropout: float = 0.0
    # ---- bookkeeping
    seed: int = 42
    logging_steps: int = 10
    save_steps: int = 500
    save_total_limit: int | None = 3
    dataloader_num_workers: int = 0
    report_to: Literal["auto", "none", "tensorboard"] = "auto"  #: auto: TB if installed
    resume_from_checkpoint: str | None = None  #: a ``checkpoint-N`` dir, or "last"
    extra: dict[str, Any] = field(default_factory=dict)  #: passed to TrainingArguments

    def __post_init__(self) -> None:
        if self.variant.replace(" ", "").lower() not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        for name in ("lora_r", "lora_alpha", "batch_size", "grad_accum", "logging_steps"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.lora_dropout < 1.0:
            raise ValueError(f"lora_dropout must be in [0, 1), got {self.lora_dropout}")
        if not 0.0 <= self.warmup_ratio < 1.0:
            raise ValueError(f"warmup_ratio must be in [0, 1), got {self.warmup_ratio}")
        if self.subset is not None and self.subset <= 0:
            raise ValueError(f"subset must be > 0 or null, got {self.subset}")
        if self.max_steps <= 0 and self.epochs <= 0:
            raise ValueError("either epochs or max_steps must be > 0")
        if self.horizon <= 0:
            raise ValueError(f"horizon must be > 0, got {self.horizon}")

    @property
    def is_tiny(self) -> bool:
        """Whether ``model`` asks for a tiny random model built at run time."""
        return self.model.startswith(TINY_PREFIX)

    def to_dict(self) -> dict[str, Any]:
        """Plain YAML-ready mapping (tuples as lists)."""
        out = dataclasses.asdict(self)
        out["lora_target_modules"] = list(self.lora_target_modules)
        return out

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the config as YAML (a directory means ``path / CONFIG_NAME``)."""
        import yaml

        path = Path(path)
        if path.is_dir():
            path = path / CONFIG_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False), encoding="utf-8")
        return path


# --------------------------------------------------------------------------- type checks
def _type_name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def _coerce(key: str, value: Any, hint: Any) -> Any:
    """``value`` checked (and, for harmless cases, converted) against ``hint``; else ValueError."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(key, value, arg)
            except ValueError as exc:
                errors.append(str(exc))
        raise ValueError(f"{key}: {value!r} is not a valid {_type_name(hint)}")
    if origin is Literal:
        if value not in args:
            raise ValueError(f"{key}: {value!r} is not one of {list(args)}")
        return value
    if origin is tuple:
        if isinstance(value, str):
            value = [v.strip() for v in value.split(",") if v.strip()]
        if not isinstance(value, list | tuple):
            raise ValueError(f"{key}: expected a list, got {value!r}")
        return tuple(_coerce(key, v, args[0]) for v in value)
    if origin is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{key}: expected a mapping, got {value!r}")
        return dict(value)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ValueError(f"{key}: expected true/false, got {value!r}")
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ValueError(f"{key}: expected an integer, got {value!r}")
    if hint is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):  # YAML 1.1 reads "1e-4" (no dot) as a string
            try:
                return float(value)
            except ValueError:
                pass
        raise ValueError(f"{key}: expected a number, got {value!r}")
    if hint is str:
        if isinstance(value, str):
            return value
        if isinstance(value, int | float) and not isinstance(value, bool):
            return str(value)
        raise ValueError(f"{key}: expected a string, got {value!r}")
    return value


def config_from_dict(data: dict[str, Any], cls: type | None = None) -> Any:
    """A ``cls`` (default ``TrainConfig``; any flat config dataclass) from a flat mapping;
    unknown keys and wrong types raise ``ValueError``."""
    cls = TrainConfig if cls is None else cls
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown}; valid keys: {sorted(known)}")
    return cls(**{k: _coerce(k, v, hints[k]) for k, v in data.items()})


def parse_override(item: str) -> tuple[str, Any]:
    """``"key=value"`` → ``(key, value)`` with the value parsed as a YAML scalar/list."""
    import yaml

    if "=" not in item:
        raise ValueError(f"override {item!r} must look like key=value")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key:
        raise ValueError(f"override {item!r} has an empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ValueError(f"override {item!r}: cannot parse value: {exc}") from exc
    return key, value


def load_config_dict(
    path: str | os.PathLike[str] | None, overrides: list[str] | tuple[str, ...] = ()
) -> dict[str, Any]:
    """The flat mapping of the YAML at ``path`` (None: empty) with ``key=value`` overrides
    applied (``extra.KEY=V`` goes into ``extra``); ``FileNotFoundError`` for a missing file."""
    import yaml

    data: dict[str, Any] = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"config file {path} not found")
        loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
        if loaded is not None and not isinstance(loaded, dict):
            raise ValueError(f"{path}: expected a mapping at the top level")
        data.update(loaded or {})
    for item in overrides:
        key, value = parse_override(item)
        if key.startswith("extra."):
            data.setdefault("extra", {})
            data["extra"] = {**data["extra"], key[len("extra.") :]: value}
        else:
            data[key] = value
    return data


#: ``model`` value of a compact-VLA config (``stylevla.compact.train.CompactConfig``).
COMPACT_MODEL = "compact"


def is_compact(data: dict[str, Any]) -> bool:
    """Whether a config mapping describes a compact-VLA run rather than a VLM fine-tune."""
    return data.get("model") == COMPACT_MODEL


def load_config(
    path: str | os.PathLike[str] | None, overrides: list[str] | tuple[str, ...] = ()
) -> TrainConfig:
    """``TrainConfig`` from the YAML at ``path`` (None: defaults) plus ``key=value`` overrides.

    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` naming the key for an
    unknown key, a wrong type or a value the dataclass rejects.
    """
    return config_from_dict(load_config_dict(path, overrides))
