"""Physics-informed hybrid loss of StyleVLA fine-tuning (paper Sec. II-D, Table V).

Design:

* ``ce_loss``: next-token CE over the response (labels != -100, shifted by one as causal LMs
  do); a token SUM divided by ``num_items_in_batch`` when the trainer gives it, so gradient
  accumulation does not reweight micro-batches (transformers#37766).
* ``reg_loss``: ``w_regᵀ L_reg`` with ``L_reg`` the per-component MSE of the head's
  normalised states (Table V weights ``(2, 2, 0.5, 0.5, 0.5)`` for ``x, y, v, a, θ``).
* ``pikc_loss``: squared ``stylevla.kinematics.consistency_errors`` (the project's single
  kinematic extrapolation) on DE-normalised, physical states, averaged over steps and samples.
* ``total_loss``: the paper's eq. (l_hybrid) verbatim, ``(e^{-w_ce} L_ce + ½ w_ce) +
  ½ (e^{-w_reg} L_reg,total + w_reg)`` — note the asymmetric ½: the CE term's precision is
  not halved but its regulariser is, as printed in the paper.
* ``HybridLoss`` switches terms per ablation variant (Table VI): ``"ce"`` is plain CE (no
  learnable weights); ``"ce+reg"`` is ``L_hybrid`` with ``L_reg,total = w_regᵀ L_reg``;
  ``"ce+reg+pikc"`` adds ``w_pikc L_pikc`` to ``L_reg,total`` (``L_total``).

Uncertainty weighting needs a regression term: with CE it balances both (``w_ce``, ``w_reg``);
without CE (``"reg"``, ``"reg+pikc"``: models that regress directly, the compact VLA) it is the
regression half alone, ``½ (e^{-w_reg} L_reg,total + w_reg)``; plain CE uses no weights.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from stylevla.kinematics import FUTURE_DT, consistency_errors

IGNORE_INDEX = -100

#: Table V: regression weights for ``[x, y, v, a, heading]`` and the PIKC weight.
TABLE_V_REG_WEIGHTS: tuple[float, ...] = (2.0, 2.0, 0.5, 0.5, 0.5)
TABLE_V_PIKC_WEIGHT = 1.5

VARIANTS: tuple[str, ...] = ("ce", "ce+reg", "ce+reg+pikc")
#: Variants without CE, for models that regress states directly (the compact VLA).
REGRESSION_VARIANTS: tuple[str, ...] = ("reg", "reg+pikc")

LOG_KEYS: tuple[str, ...] = (
    "loss_total",
    "loss_ce",
    "loss_reg",
    "loss_pikc",
    "loss_reg_total",
    "w_ce",
    "w_reg",
)


@dataclass(frozen=True)
class LossConfig:
    """Which terms are on and their fixed weights (defaults: the paper's full ``L_total``)."""

    use_ce: bool = True
    use_reg: bool = True
    use_pikc: bool = True
    reg_weights: tuple[float, ...] = TABLE_V_REG_WEIGHTS
    pikc_weight: float = TABLE_V_PIKC_WEIGHT
    dt: float = FUTURE_DT
    uncertainty: bool = True
    init_log_var_ce: float = 0.0
    init_log_var_reg: float = 0.0

    def __post_init__(self) -> None:
        if not (self.use_ce or self.use_reg or self.use_pikc):
            raise ValueError("LossConfig needs at least one of use_ce, use_reg, use_pikc")
        if len(self.reg_weights) != 5:
            raise ValueError(f"reg_weights needs 5 entries (x, y, v, a, θ), got {self.reg_weights}")
        if self.dt <= 0:
            raise ValueError(f"dt must be > 0, got {self.dt}")

    @classmethod
    def from_variant(cls, variant: str, **overrides: Any) -> LossConfig:
        """The ablation variants ``"ce"``, ``"ce+reg"``, ``"ce+reg+pikc"`` (spaces/case ignored).

        ``"ce+reg"`` keeps the Table V component weights so that it differs from the full loss
        only by the PIKC term.
        """
        key = variant.replace(" ", "").lower()
        flags = {
            "ce": dict(use_ce=True, use_reg=False, use_pikc=False),
            "ce+reg": dict(use_ce=True, use_reg=True, use_pikc=False),
            "ce+reg+pikc": dict(use_ce=True, use_reg=True, use_pikc=True),
            "reg": dict(use_ce=False, use_reg=True, use_pikc=False),
            "reg+pikc": dict(use_ce=False, use_reg=True, use_pikc=True),
        }
        if key not in flags:
            raise ValueError(
                f"unknown loss variant {variant!r}; expected one of "
                f"{VARIANTS + REGRESSION_VARIANTS}"
            )
        return replace(cls(), **{**flags[key], **overrides})

    @property
    def uses_uncertainty(self) -> bool:
        """Whether the learnable log-variances are used: CE plus a regression term (both
        ``w``), or a regression-only loss (``w_reg`` alone: its learned scale)."""
        return self.uncertainty and (self.use_reg or self.use_pikc)

    @property
    def needs_head(self) -> bool:
        """Whether the regression head's predictions are needed."""
        return self.use_reg or self.use_pikc


class UncertaintyWeights(nn.Module):
    """Learnable log-variances ``w_ce`` and ``w_reg`` (Kendall et al. homoscedastic weighting).

    They must be given to the optimiser with the LoRA/head parameters; precision = ``exp(-w)``.
    """

    def __init__(self, init_log_var_ce: float = 0.0, init_log_var_reg: float = 0.0) -> None:
        super().__init__()
        self.w_ce = nn.Parameter(torch.tensor(float(init_log_var_ce)))
        self.w_reg = nn.Parameter(torch.tensor(float(init_log_var_reg)))


def _zero_like(t: Tensor) -> Tensor:
    """A 0 that keeps ``t`` in the graph (so backward works even when a term is empty)."""
    return t.float().sum() * 0.0


def ce_loss(
    logits: Tensor, labels: Tensor, num_items_in_batch: int | Tensor | None = None
) -> Tensor:
    """Causal-LM token cross-entropy over positions whose (shifted) label is not -100.

    ``logits`` (B, L, V) at position i predict ``labels[:, i + 1]``. With
    ``num_items_in_batch`` (the count of supervised tokens over ALL micro-batches of one
    optimiser step) the token sum is divided by it, so summing micro-batch losses gives the
    full-batch loss; otherwise the mean over this batch's supervised tokens (0 when none).
    """
    shift_logits = logits[..., :-1, :].float()
    shift_labels = labels[..., 1:].to(shift_logits.device)
    total = F.cross_entropy(
        shift_logits.reshape(-1, shift_logits.shape[-1]),
        shift_labels.reshape(-1),
        ignore_index=IGNORE_INDEX,
        reduction="sum",
    )
    if num_items_in_batch is not None:
        if isinstance(num_items_in_batch, Tensor):
            num_items_in_batch = num_items_in_batch.to(total.device)
        return total / num_items_in_batch
    count = (shift_labels != IGNORE_INDEX).sum()
    return total / count.clamp_min(1)


def _sample_reduce(
    per_sample: Tensor, sample_mask: Tensor | None, num_samples: int | Tensor | None
) -> Tensor:
    """Average (B,) per-sample losses over valid samples, or sum / ``num_samples`` if given."""
    if sample_mask is not None:
        m = sample_mask.to(device=per_sample.device, dtype=per_sample.dtype)
        per_sample = per_sample * m
        count = m.sum()
    else:
        count = torch.tensor(float(per_sample.shape[0]), device=per_sample.device)
    if num_samples is not None:
        if isinstance(num_samples, Tensor):
            num_samples = num_samples.to(per_sample.device)
        return per_sample.sum() / num_samples
    return per_sample.sum() / count.clamp_min(1.0)


def reg_loss(
    pred: Tensor,
    target: Tensor,
    weights: Tensor | tuple[float, ...] = TABLE_V_REG_WEIGHTS,
    *,
    sample_mask: Tensor | None = None,
    num_samples: int | Tensor | None = None,
) -> Tensor:
    """``Σ_c w_c · MSE_c``: per-component MSE over B and T of (B, T, 5) normalised states.

    ``sample_mask`` (B,) drops samples (e.g. no response token); ``num_samples`` replaces the
    per-batch sample count for accumulation-invariant sums (see ``ce_loss``).
    """
    per_sample = reg_loss_per_sample(pred, target, weights)
    return _sample_reduce(per_sample, sample_mask, num_samples)


def reg_loss_per_sample(
    pred: Tensor, target: Tensor, weights: Tensor | tuple[float, ...] = TABLE_V_REG_WEIGHTS
) -> Tensor:
    """(B,) ``Σ_c w_c · MSE_c`` of each sample's (T, 5) normalised states: what ``reg_loss``
    averages, and what picks the mode a multi-modal decoder trains (``compact.train``)."""
    if pred.shape != target.shape or pred.dim() != 3:
        raise ValueError(f"pred/target must be equal (B, T, C), got {pred.shape}, {target.shape}")
    w = torch.as_tensor(weights, dtype=torch.float32, device=pred.device)
    sq = (pred.float() - target.to(pred.device).float()) ** 2  # (B, T, C)
    return (sq.mean(dim=1) * w).sum(dim=-1)


def pikc_loss(
    states_phys: Tensor,
    current: Tensor | None = None,
    dt: float = FUTURE_DT,
    *,
    sample_mask: Tensor | None = None,
    num_samples: int | Tensor | None = None,
) -> Tensor:
    """Physics-informed kinematic consistency: mean squared ``consistency_errors`` (m²).

    ``states_phys`` (B, T, 5) are PHYSICAL ``[x, y, v, a, θ]`` (m, m/s, m/s², rad), i.e. the
    head's output after de-normalisation. The paper sums t = 0 … T-1 of the error of position
    t+1; we read s_0 as the current state and s_1 … s_T as the T predictions. With ``current``
    (B, 5) that is T errors (the first prediction is checked against the current state) and we
    average over them (1/T: the paper's 1/(T-1) would over-count by T/(T-1), read as a typo);
    without, the T-1 pairs among predictions are averaged, exactly the paper's 1/(T-1) Σ.
    Each error is ``||x_{t+1} - x̂_{t+1}||² + ||y_{t+1} - ŷ_{t+1}||²`` = distance².
    """
    if states_phys.dim() != 3 or states_phys.shape[-1] != 5:
        raise ValueError(f"states_phys must be (B, T, 5), got {tuple(states_phys.shape)}")
    states = states_phys.float()
    init = None if current is None else current.to(states.device).float()
    err = consistency_errors(states, init, dt)  # (B, T) or (B, T-1)
    if err.shape[-1] == 0:  # a single state and no current state: nothing to check
        return _zero_like(states)
    per_sample = (err * err).mean(dim=-1)
    return _sample_reduce(per_sample, sample_mask, num_samples)


def total_loss(
    l_ce: Tensor,
    l_reg_total: Tensor,
    weights: UncertaintyWeights | None,
    *,
    const_scale: float | Tensor = 1.0,
) -> Tensor:
    """The paper's ``L_hybrid`` with ``L_reg → L_reg,total``, verbatim:

    ``(e^{-w_ce} L_ce + ½ w_ce) + ½ (e^{-w_reg} L_reg,total + w_reg)``.

    The ½ placement is asymmetric on purpose (as printed): CE's precision is not halved, its
    log-variance regulariser is. ``weights=None`` gives the plain sum ``L_ce + L_reg,total``.
    ``const_scale`` multiplies the ``w`` regularisers only; ``HybridLoss`` sets it to this
    micro-batch's share of the optimiser batch so accumulated micro-batches add up to the
    full-batch loss.
    """
    if weights is None:
        return l_ce + l_reg_total
    w_ce, w_reg = weights.w_ce, weights.w_reg
    return (torch.exp(-w_ce) * l_ce + 0.5 * w_ce * const_scale) + 0.5 * (
        torch.exp(-w_reg) * l_reg_total + w_reg * const_scale
    )


class HybridLoss(nn.Module):
    """CE + regression + PIKC with homoscedastic uncertainty weighting, switched by ``LossConfig``.

    ``denormalise`` maps the head's normalised (B, T, 5) states to physical ones for PIKC (e.g.
    ``lambda s: s * std + mean`` from the data module); ``None`` means the head already predicts
    physical units. The learnable ``uncertainty`` weights exist only when used
    (``config.uses_uncertainty``) and must be optimised with the model.

    ``forward`` returns ``(loss, logs)``; terms that are off contribute nothing and log 0.0;
    ``w_ce``/``w_reg`` log 0.0 when no uncertainty weighting is used.
    """

    def __init__(
        self,
        config: LossConfig | None = None,
        denormalise: Callable[[Tensor], Tensor] | None = None,
    ) -> None:
        super().__init__()
        self.config = config or LossConfig()
        self.denormalise = denormalise
        self.uncertainty: UncertaintyWeights | None = (
            UncertaintyWeights(self.config.init_log_var_ce, self.config.init_log_var_reg)
            if self.config.uses_uncertainty
            else None
        )
        self.register_buffer(
            "reg_weights",
            torch.tensor(self.config.reg_weights, dtype=torch.float32),
            persistent=False,
        )

    def forward(
        self,
        logits: Tensor | None = None,
        labels: Tensor | None = None,
        pred_states: Tensor | None = None,
        target_states: Tensor | None = None,
        current_state: Tensor | None = None,
        *,
        sample_mask: Tensor | None = None,
        num_items_in_batch: int | Tensor | None = None,
        num_samples_in_batch: int | Tensor | None = None,
        pred_states_phys: Tensor | None = None,
        extra_reg: Tensor | None = None,
    ) -> tuple[Tensor, dict[str, float]]:
        """Combine the configured terms.

        ``logits`` (B, L, V) / ``labels`` (B, L) for CE; ``pred_states`` (B, T, 5) normalised
        head output, ``target_states`` (B, T, 5) normalised ground truth for REG;
        ``current_state`` (B, 5) PHYSICAL current ego state for PIKC (optional);
        ``sample_mask`` (B,) drops samples from REG/PIKC (e.g. ``pool_response``'s ``valid``).
        ``num_items_in_batch`` (supervised tokens) and ``num_samples_in_batch`` (samples) of the
        whole optimiser step make accumulated micro-batch losses sum to the full-batch loss;
        with them the logged values are this micro-batch's share. ``pred_states_phys``: the
        physical predictions for PIKC when the caller has them (e.g. a residual model adds its
        prior); otherwise ``denormalise(pred_states)``. ``extra_reg``: a caller's own physics
        term (already weighted, e.g. the compact model's clearance term) added to
        ``L_reg,total`` beside PIKC, so the learned precision ``e^{-w_reg}`` weighs it with the
        regression instead of trading one against the other.
        """
        cfg = self.config
        l_ce = l_reg = l_pikc = None
        if cfg.use_ce:
            if logits is None or labels is None:
                raise ValueError("CE is on: logits and labels are required")
            l_ce = ce_loss(logits, labels, num_items_in_batch)
        if cfg.needs_head and pred_states is None:
            raise ValueError("a regression term is on: pred_states is required")
        if cfg.use_reg:
            if target_states is None:
                raise ValueError("REG is on: target_states is required")
            l_reg = reg_loss(
                pred_states,
                target_states,
                self.reg_weights,
                sample_mask=sample_mask,
                num_samples=num_samples_in_batch,
            )
        if cfg.use_pikc:
            if pred_states_phys is not None:
                phys = pred_states_phys
            elif self.denormalise is not None:
                phys = self.denormalise(pred_states)
            else:
                phys = pred_states
            l_pikc = pikc_loss(
                phys,
                current_state,
                cfg.dt,
                sample_mask=sample_mask,
                num_samples=num_samples_in_batch,
            )

        l_reg_total = None
        if l_reg is not None or l_pikc is not None:
            l_reg_total = (l_reg if l_reg is not None else 0.0) + (
                cfg.pikc_weight * l_pikc if l_pikc is not None else 0.0
            )
            if extra_reg is not None:
                l_reg_total = l_reg_total + extra_reg
        elif extra_reg is not None:
            raise ValueError("extra_reg needs a regression term (REG or PIKC) to join")

        if l_ce is not None and l_reg_total is not None:
            batch = pred_states.shape[0]
            scale = 1.0 if num_samples_in_batch is None else batch / num_samples_in_batch
            loss = total_loss(l_ce, l_reg_total, self.uncertainty, const_scale=scale)
        elif l_ce is not None:
            loss = l_ce
        elif self.uncertainty is not None:
            batch = pred_states.shape[0]
            scale = 1.0 if num_samples_in_batch is None else batch / num_samples_in_batch
            w_reg = self.uncertainty.w_reg
            loss = 0.5 * (torch.exp(-w_reg) * l_reg_total + w_reg * scale)
        else:
            loss = l_reg_total

        def _f(t: Tensor | None) -> float:
            return float(t.detach()) if t is not None else 0.0

        w = self.uncertainty
        logs = {
            "loss_total": _f(loss),
            "loss_ce": _f(l_ce),
            "loss_reg": _f(l_reg),
            "loss_pikc": _f(l_pikc),
            "loss_reg_total": _f(l_reg_total),
            "w_ce": _f(w.w_ce) if w is not None and l_ce is not None else 0.0,
            "w_reg": _f(w.w_reg) if w is not None else 0.0,
        }
        return loss, logs
