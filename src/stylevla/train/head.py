"""Auxiliary MLP regression head of StyleVLA fine-tuning (paper Sec. II-D, used in training only).

Design: the backbone's final hidden states of the *response* tokens are mean-pooled
(``pool_response``) into one embedding per sample, and ``RegressionHead`` maps it with
LayerNorm → Linear → GELU → Linear to ``horizon_steps`` normalised states ``[x, y, v, a, θ]``
(B, T, 5). The head only provides the continuous supervision of ``L_reg`` / ``L_pikc``; at
inference trajectories come from the LLM decoding head alone, so the head is never exported.
Pooling runs in float32 (bf16 sums over long responses lose precision) and rows without any
response token pool to zeros with ``valid=False`` so the losses can skip them without NaNs.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from stylevla.dataset.instance import STATE_DIM


def response_mask_from_labels(labels: Tensor, ignore_index: int = -100) -> Tensor:
    """(B, L) bool mask of the response tokens: the positions the CE loss supervises.

    Unshifted on purpose: the hidden states *at* the answer tokens (teacher forced) are pooled,
    which is what "the pooled semantic embedding of the response" describes.
    """
    return labels != ignore_index


def pool_response(hidden: Tensor, response_mask: Tensor) -> tuple[Tensor, Tensor]:
    """Masked mean of ``hidden`` (B, L, H) over ``response_mask`` (B, L) → ``(pooled, valid)``.

    ``pooled`` is (B, H) float32; ``valid`` (B,) bool says which rows had at least one response
    token. Rows without one get zeros (not 0/0 = NaN) so a truncated sample cannot poison a batch.
    """
    if hidden.dim() != 3 or response_mask.shape != hidden.shape[:2]:
        raise ValueError(
            f"expected hidden (B, L, H) and mask (B, L), got {tuple(hidden.shape)} and "
            f"{tuple(response_mask.shape)}"
        )
    mask = response_mask.to(device=hidden.device, dtype=torch.float32).unsqueeze(-1)
    total = (hidden.float() * mask).sum(dim=1)
    count = mask.sum(dim=1)
    pooled = total / count.clamp_min(1.0)
    return pooled, count.squeeze(-1) > 0


class RegressionHead(nn.Module):
    """MLP from a pooled response embedding (B, H) to normalised states (B, T, ``state_dim``).

    ``hidden_size`` is the backbone's text hidden size, ``horizon_steps`` the number of predicted
    states T (e.g. 6 for 3 s at 2 Hz). Weights stay float32 whatever the backbone's dtype.
    """

    def __init__(
        self,
        hidden_size: int,
        horizon_steps: int,
        state_dim: int = STATE_DIM,
        mlp_hidden: int = 512,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if hidden_size <= 0 or horizon_steps <= 0 or state_dim <= 0 or mlp_hidden <= 0:
            raise ValueError("hidden_size, horizon_steps, state_dim and mlp_hidden must be > 0")
        self.hidden_size = hidden_size
        self.horizon_steps = horizon_steps
        self.state_dim = state_dim
        self.mlp = nn.Sequential(
            nn.LayerNorm(hidden_size),
            nn.Linear(hidden_size, mlp_hidden),
            nn.GELU(),
            nn.Dropout(dropout),
            nn.Linear(mlp_hidden, horizon_steps * state_dim),
        )

    def forward(self, pooled: Tensor) -> Tensor:
        """(B, H) pooled embedding → (B, T, state_dim) normalised states."""
        param = self.mlp[1].weight
        out = self.mlp(pooled.to(device=param.device, dtype=param.dtype))
        return out.view(pooled.shape[0], self.horizon_steps, self.state_dim)

    def from_hidden(self, hidden: Tensor, response_mask: Tensor) -> tuple[Tensor, Tensor]:
        """Pool ``hidden`` (B, L, H) over ``response_mask`` and predict: ``(states, valid)``."""
        pooled, valid = pool_response(hidden, response_mask)
        return self(pooled), valid
