"""The compact vision-language-action network.

Design:
- vision: four strided 3×3 convolutions (from scratch) over the frame resized to
  ``image_size``², flattened from a 6×6 map so where things are is kept (a global pool would
  lose the road's direction);
- language: the frozen command embedding (``text.CommandEncoder``) through one linear layer;
- state: the prompt's numbers (``prompt_inputs.state_vector``; with ``state_dim`` 186 also the
  lead block, the nearest agent in the corridor ahead), standardised with statistics
  fitted on the training split and stored as buffers (std floored, z clipped, so a feature rare
  in training cannot blow up at test time), through a two-layer MLP;
- action decoder: an MLP over the concatenation, predicting the T × 5 states as a residual
  over a constant speed and turn rate rollout in the ego frame (``motion_prior``: the current
  speed, the yaw rate fitted to the history as the CTRA baseline does), in the units of the run's ``Normalizer`` (fitted on the residuals), so most of
  the motion is physics and the network learns what the style and the scene change;
  or, with ``decoder: kinematic``, the acceleration and yaw rate at each 2 Hz mark as offsets
  from the prior's (a = 0, the fitted yaw rate), integrated into the states
  (``kinematic_rollout``): positions, speeds and headings then agree with each other by
  construction and the network has 2 numbers per step to get right instead of 5;
- cruise gate (``cruise_gate``): a small head on the fused features (detached, and built after
  everything else, so the regression trains exactly as without it) giving the logit that the
  planner keeps its speed exactly (every 2 Hz acceleration 0, the speed constant — about a fifth
  of the answers). A regression never outputs exactly that, only ``|a| ≈ 0.01``; where the gate
  says so the answer is the exact velocity-keeping profile (``v = v0``, ``a = 0``), the
  positions and headings still the regression's;
- modes (``modes`` > 1): the decoder gives that many answers and a small head the logit of
  each; the answer is the most likely one. Trained winner-takes-all (``compact.train``): only
  the mode nearest the target (in the loss's own terms) is regressed, and the head learns to
  pick it. Where the planner's answers from similar states split — brake behind the slower car
  or change lanes past it — a single regression answers their mean, a half lane change with
  half the braking. Measured with 3 modes: no closed-loop gain beyond two seeds' spread, the
  head unsure between its modes (``docs/closed_loop.md``), so 1 by default;
- ``image_crop``: the part of the frame the CNN sees, as fractions (left, top, right, bottom),
  e.g. the road ahead of a heading-up BEV at a finer resolution than the whole frame gives;
- style heads (``style_heads``): the command stops being one more input of the decoder and
  becomes a choice between its outputs. The decoder (and the cruise gate) read the frame and
  the state only and give one answer per style (``styles.STYLES`` order, one head each); the
  command embedding goes to a small classifier whose softmax over the five styles mixes the
  heads' residuals and gate logits. Trained on every style's future from the same state
  (``style_futures``, which every exported sample carries), each state teaches all five heads,
  including the states where they agree; the classifier learns the wording alone. A command
  can then change the answer only by what the heads learned the styles change, and an unseen
  wording still lands on a style (or between two).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import Tensor, nn

from stylevla.compact.prompt_inputs import (
    BASE_STATE_DIM,
    HISTORY_FEATURES,
    LEAD_STATE_DIM,
    ROUTE_FEATURES,
    STATE_VECTOR_DIM,
)
from stylevla.compact.text import TEXT_DIM
from stylevla.dataset.instance import HISTORY_STEPS
from stylevla.kinematics import FUTURE_DT, ctrv_arc, wrap_angle
from stylevla.styles import STYLES

#: Floor of a state feature's std, and the range standardised features are clipped to: a
#: feature (nearly) constant in training (a rare agent type, a goal flag) must not turn into a
#: huge input when it does occur at test time.
STD_FLOOR = 0.1
Z_CLIP = 5.0


#: The action decoders: residual states over the motion prior, or controls (acceleration and
#: yaw rate at each 2 Hz mark) integrated into states by ``kinematic_rollout``.
DECODERS = ("states", "kinematic")
#: Units of the kinematic decoder's outputs: one unit is this much acceleration / yaw rate.
CONTROL_SCALE_A = 1.0  # m/s²
CONTROL_SCALE_W = 0.25  # rad/s
#: Integration substeps per 0.5 s of ``kinematic_rollout``.
ROLLOUT_SUBSTEPS = 5
#: Index, in the raw state vector, of the current acceleration (last history row's a).
CURRENT_ACCEL_INDEX = (HISTORY_STEPS - 1) * HISTORY_FEATURES + 3


@dataclass(frozen=True)
class CompactModelConfig:
    """Sizes of the network (saved with every checkpoint)."""

    horizon_steps: int = 6
    image_size: int = 96
    channels: tuple[int, ...] = (16, 32, 48, 64)
    vision_dim: int = 128
    text_dim: int = 64
    state_hidden: int = 256
    hidden: int = 512
    dropout: float = 0.1
    #: the first this many numbers of the state vector are read: ``BASE_STATE_DIM`` (history,
    #: agents, goal) or ``LEAD_STATE_DIM`` (and the lead block)
    state_dim: int = BASE_STATE_DIM
    #: also read the route block (the prompt's route section, ``export --route``)
    route_features: bool = False
    cruise_gate: bool = True
    image_crop: tuple[float, float, float, float] | None = None
    decoder: str = "states"  #: "states" (residual states) or "kinematic" (a, ω controls)
    style_heads: bool = False  #: one decoder head per style, mixed by a command classifier
    modes: int = 1  #: answers of the decoder; the one ``mode_head`` rates most likely is given

    def __post_init__(self) -> None:
        if self.state_dim not in (BASE_STATE_DIM, LEAD_STATE_DIM):
            raise ValueError(
                f"state_dim must be {BASE_STATE_DIM} (no lead block) or {LEAD_STATE_DIM}, "
                f"got {self.state_dim}"
            )
        if self.decoder not in DECODERS:
            raise ValueError(f"decoder must be one of {DECODERS}, got {self.decoder!r}")
        if self.modes < 1:
            raise ValueError(f"modes must be >= 1, got {self.modes}")
        if self.modes > 1 and (self.style_heads or self.decoder != "states"):
            raise ValueError(
                "modes > 1 needs the states decoder and no style heads (the mode nearest the "
                "target is picked in residual states, one head per answer)"
            )
        crop = self.image_crop
        if crop is not None:
            if len(crop) != 4:
                raise ValueError(
                    f"image_crop needs 4 fractions (left, top, right, bottom), got {list(crop)}"
                )
            left, top, right, bottom = (float(c) for c in crop)
            if not (0.0 <= left < right <= 1.0 and 0.0 <= top < bottom <= 1.0):
                raise ValueError(
                    f"image_crop must be fractions (left, top, right, bottom) with "
                    f"0 <= left < right <= 1 and 0 <= top < bottom <= 1, got {list(crop)}"
                )

    @property
    def state_inputs(self) -> int:
        """Numbers of the state vector the model reads: ``state_dim`` and the route block."""
        return self.state_dim + (ROUTE_FEATURES if self.route_features else 0)

    def read_state(self, state: Tensor) -> Tensor:
        """The (B, ``state_inputs``) part of (B, ``STATE_VECTOR_DIM``) state vectors it reads."""
        head = state[..., : self.state_dim]
        if not self.route_features:
            return head
        return torch.cat([head, state[..., LEAD_STATE_DIM:STATE_VECTOR_DIM]], dim=-1)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["channels"] = list(self.channels)
        out["image_crop"] = None if self.image_crop is None else list(self.image_crop)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> CompactModelConfig:
        data = dict(data)
        data["channels"] = tuple(data.get("channels", cls.channels))
        data.setdefault("cruise_gate", False)  # saved before the gate existed
        if data.get("image_crop") is not None:
            data["image_crop"] = tuple(float(c) for c in data["image_crop"])
        return cls(**data)


#: Layout of the frames going into the convolutions (``benchmarks/bench_compact.py`` times
#: training steps with both layouts side by side).
FRAME_MEMORY_FORMAT = torch.channels_last

#: Width of the cruise gate's hidden layer.
GATE_HIDDEN = 64
#: Number of style heads (``styles.STYLES``, in that order).
N_STYLES = len(STYLES)


@dataclass
class StyleOutputs:
    """Every head's output of a style-heads model (``CompactVLA.style_outputs``)."""

    residual: Tensor  #: (B, N_STYLES, T, k) normalised residual (or controls) per style
    gate: Tensor | None  #: (B, N_STYLES) cruise-gate logit per style, None without a gate
    style_logits: Tensor  #: (B, N_STYLES) the command classifier's logits

    def mixed(self) -> tuple[Tensor, Tensor | None]:
        """The heads mixed by the classifier's softmax: residual (B, T, k), gate logit (B,)."""
        p = torch.softmax(self.style_logits.float(), dim=-1).to(self.residual.dtype)
        residual = (p[:, :, None, None] * self.residual).sum(dim=1)
        gate = None if self.gate is None else (p * self.gate).sum(dim=1)
        return residual, gate


#: A 2 Hz answer "keeps its speed" when every acceleration and every speed change is below
#: these (answers carry 2 decimals, so the planner's exact velocity keeping reads as 0.00).
CRUISE_TOL_A = 0.005
CRUISE_TOL_V = 0.005


def cruise_mask(states: Tensor) -> Tensor:
    """(B,) bool: the (B, T, 5) trajectories that keep their speed exactly (see the tols)."""
    v, a = states[..., 2], states[..., 3]
    return (a.abs().amax(dim=-1) <= CRUISE_TOL_A) & (
        (v.amax(dim=-1) - v.amin(dim=-1)) <= CRUISE_TOL_V
    )


def apply_cruise(states: Tensor, gate_logit: Tensor | None, current_speed: Tensor) -> Tensor:
    """``states`` (B, T, 5) with the exact velocity-keeping profile (v = current speed, a = 0)
    where the gate's logit is positive; unchanged without a gate."""
    if gate_logit is None:
        return states
    on = (gate_logit.reshape(-1) > 0).reshape(-1, 1)
    out = states.clone()
    v0 = current_speed.reshape(-1, 1).to(states.dtype)
    out[..., 2] = torch.where(on, v0.expand_as(out[..., 2]), out[..., 2])
    out[..., 3] = torch.where(on, torch.zeros_like(out[..., 3]), out[..., 3])
    return out


def motion_prior(
    current_speed: Tensor, yaw_rate: Tensor, horizon_steps: int, dt: float = FUTURE_DT
) -> Tensor:
    """(B, T, 5) rollout at constant speed and turn rate (CTRV, ``kinematics.ctrv_arc``) in the
    ego frame: the arc x = v sin(ωt)/ω, y = v (1 − cos ωt)/ω, heading ωt (a straight line as
    ω → 0)."""
    t = torch.arange(1, horizon_steps + 1, device=current_speed.device, dtype=torch.float32) * dt
    v = current_speed.float().reshape(-1, 1)
    w = yaw_rate.float().reshape(-1, 1).to(v.device)
    x, y, heading = ctrv_arc(v, w, t)
    prior = torch.zeros(v.shape[0], horizon_steps, 5, device=v.device)
    prior[..., 0] = x
    prior[..., 1] = y
    prior[..., 2] = v.expand(-1, horizon_steps)
    prior[..., 4] = heading
    return prior


def kinematic_rollout(
    current_speed: Tensor,
    current_accel: Tensor,
    yaw_rate_now: Tensor,
    accel: Tensor,
    yaw_rate: Tensor,
    dt: float = FUTURE_DT,
    substeps: int = ROLLOUT_SUBSTEPS,
) -> Tensor:
    """(B, T, 5) states in the ego frame from controls at the 2 Hz marks: acceleration and yaw
    rate (B, T) vary linearly between the marks, starting from their current values (B,), and
    are integrated (midpoint rule, ``substeps`` per ``dt``) into speed, heading and position;
    the vehicle does not reverse (speed floored at 0). Differentiable, so the loss on states
    trains the controls."""
    b = accel.shape[0]
    frac = torch.arange(1, substeps + 1, device=accel.device, dtype=accel.dtype) / substeps

    def fine(now: Tensor, marks: Tensor) -> Tensor:  # (B, T · substeps) at the substep ends
        start = torch.cat([now.reshape(-1, 1).to(marks.dtype), marks[:, :-1]], dim=1)
        return (start.unsqueeze(-1) + (marks - start).unsqueeze(-1) * frac).reshape(b, -1)

    h = dt / substeps
    a = fine(current_accel, accel)
    w = fine(yaw_rate_now, yaw_rate)
    a_prev = torch.cat([current_accel.reshape(-1, 1).to(a.dtype), a[:, :-1]], dim=1)
    w_prev = torch.cat([yaw_rate_now.reshape(-1, 1).to(w.dtype), w[:, :-1]], dim=1)
    v0 = current_speed.reshape(-1, 1).to(a.dtype)
    v = (v0 + torch.cumsum(0.5 * (a + a_prev) * h, dim=1)).clamp_min(0.0)
    heading = torch.cumsum(0.5 * (w + w_prev) * h, dim=1)
    v_mid = 0.5 * (v + torch.cat([v0, v[:, :-1]], dim=1))
    h_prev = torch.cat([torch.zeros_like(heading[:, :1]), heading[:, :-1]], dim=1)
    h_mid = 0.5 * (heading + h_prev)
    x = torch.cumsum(v_mid * torch.cos(h_mid) * h, dim=1)
    y = torch.cumsum(v_mid * torch.sin(h_mid) * h, dim=1)
    marks = slice(substeps - 1, None, substeps)
    hd = heading[:, marks]
    return torch.stack(
        [x[:, marks], y[:, marks], v[:, marks], accel, wrap_angle(hd)],
        dim=-1,
    )


def decode_states(
    config: CompactModelConfig,
    raw: Tensor,
    prior: Tensor,
    denormalize,
    speeds: Tensor,
    yaw_rates: Tensor,
    current_accel: Tensor,
) -> Tensor:
    """(B, T, 5) physical states from the decoder's output: prior + de-normalised residual
    (``states``), or the rollout of prior controls (a = 0, the fitted yaw rate) plus the
    predicted control offsets (``kinematic``)."""
    if config.decoder == "states":
        return prior + denormalize(raw).to(raw.dtype)
    w0 = yaw_rates.reshape(-1, 1).to(raw.dtype)
    return kinematic_rollout(
        speeds,
        current_accel,
        yaw_rates,
        CONTROL_SCALE_A * raw[..., 0],
        w0 + CONTROL_SCALE_W * raw[..., 1],
    )


class CompactVLA(nn.Module):
    """Frame + command embedding + state vector → normalised residual states (B, T, 5)."""

    def __init__(self, config: CompactModelConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or CompactModelConfig()
        layers: list[nn.Module] = []
        c_in = 3
        for c in cfg.channels:
            layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.BatchNorm2d(c), nn.ReLU()]
            c_in = c
        layers += [nn.AdaptiveAvgPool2d(6), nn.Flatten()]
        self.vision = nn.Sequential(
            *layers, nn.Linear(c_in * 36, cfg.vision_dim), nn.ReLU(), nn.Dropout(cfg.dropout)
        )
        self.text = nn.Sequential(nn.Linear(TEXT_DIM, cfg.text_dim), nn.ReLU())
        if cfg.style_heads:  # the command picks a head; it is no input of the decoder
            self.text.append(nn.Dropout(cfg.dropout))
            self.text.append(nn.Linear(cfg.text_dim, N_STYLES))
        self.state = nn.Sequential(
            nn.Linear(cfg.state_inputs, cfg.state_hidden),
            nn.ReLU(),
            nn.Linear(cfg.state_hidden, cfg.state_hidden),
            nn.ReLU(),
        )
        fused = cfg.vision_dim + cfg.state_hidden + (0 if cfg.style_heads else cfg.text_dim)
        self.decoder = nn.Sequential(
            nn.Linear(fused, cfg.hidden),
            nn.ReLU(),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.hidden, cfg.hidden),
            nn.ReLU(),
            nn.Linear(
                cfg.hidden, self.heads * cfg.modes * cfg.horizon_steps * self.outputs_per_step
            ),
        )
        self.register_buffer("state_mean", torch.zeros(cfg.state_inputs))
        self.register_buffer("state_std", torch.ones(cfg.state_inputs))
        self.mode_head: nn.Module | None = None
        if cfg.modes > 1:
            self.mode_head = nn.Sequential(
                nn.Linear(fused, GATE_HIDDEN), nn.ReLU(), nn.Linear(GATE_HIDDEN, cfg.modes)
            )
        self.gate: nn.Module | None = None
        if cfg.cruise_gate:  # on a forked RNG: the dropout masks of training stay as without it
            with torch.random.fork_rng():
                self.gate = nn.Sequential(
                    nn.Linear(fused, GATE_HIDDEN), nn.ReLU(), nn.Linear(GATE_HIDDEN, self.heads)
                )

    @property
    def heads(self) -> int:
        """Decoder heads: one per style with ``style_heads``, else one."""
        return N_STYLES if self.config.style_heads else 1

    @property
    def outputs_per_step(self) -> int:
        """5 residual states, or 2 controls (acceleration, yaw rate) per 2 Hz mark."""
        return 5 if self.config.decoder == "states" else 2

    def set_state_stats(self, mean: Tensor, std: Tensor) -> None:
        """Standardisation of the state vector (fitted on the training split; statistics of a
        longer vector are cut to the numbers this model reads)."""
        mean, std = (torch.as_tensor(x, dtype=torch.float32) for x in (mean, std))
        if mean.shape[-1] == STATE_VECTOR_DIM:
            mean, std = self.config.read_state(mean), self.config.read_state(std)
        n = self.config.state_inputs
        self.state_mean.copy_(mean[:n])
        self.state_std.copy_(std[:n].clamp_min(STD_FLOOR))

    def fused_for_inference(self) -> CompactVLA:
        """A copy in eval mode with each conv + batch norm + ReLU folded into one conv (about
        20 % faster on a CPU core; same outputs up to float rounding). Not for training or
        saving: its state dict has other keys."""
        import copy

        fused = copy.deepcopy(self).eval()
        groups = [
            [str(i), str(i + 1), str(i + 2)] for i in range(0, 3 * len(self.config.channels), 3)
        ]
        fused.vision = torch.ao.quantization.fuse_modules(fused.vision, groups)
        size = self.config.image_size
        for _ in self.config.channels:
            size = (size + 1) // 2
        if size == 6:  # the pool is the identity at this size, and not free on a CPU
            pool = 3 * len(self.config.channels)
            fused.vision[pool] = nn.Identity()
        return fused

    def outputs(self, image: Tensor, text: Tensor, state: Tensor) -> tuple[Tensor, Tensor | None]:
        """``image`` (B, 3, S, S) uint8 or float in [0, 1]; ``text`` (B, 384); ``state``
        (B, STATE_VECTOR_DIM) raw (the first ``state_dim`` numbers are read). Returns the
        normalised residual (B, T, 5) — of the most likely mode with ``modes`` > 1 — and the
        cruise gate's logit (B,) (None without a gate). The frame goes to the convolutions
        channels-last (on a CPU about 1.4× faster to train and ~2× faster to answer a batch
        than NCHW)."""
        if self.config.style_heads:
            return self.style_outputs(image, text, state).mixed()
        residual, z, gate = self._mode_residuals(image, text, state)
        if self.mode_head is None:
            return residual[:, 0], gate
        pick = self.mode_head(z).argmax(dim=-1)
        return residual[torch.arange(len(pick), device=pick.device), pick], gate

    def mode_outputs(
        self, image: Tensor, text: Tensor, state: Tensor
    ) -> tuple[Tensor, Tensor, Tensor | None]:
        """Every mode's normalised residual (B, modes, T, 5), the modes' logits (B, modes) and
        the cruise gate's logit (B,) (``modes`` > 1 only; inputs as ``outputs``)."""
        if self.mode_head is None:
            raise ValueError("mode_outputs needs a model with modes > 1")
        residual, z, gate = self._mode_residuals(image, text, state)
        return residual, self.mode_head(z), gate

    def _mode_residuals(
        self, image: Tensor, text: Tensor, state: Tensor
    ) -> tuple[Tensor, Tensor, Tensor | None]:
        """The decoder's residuals (B, modes, T, k) — one mode without ``modes`` — the fused
        features they come from and the cruise gate's logit (B,) (models without style heads)."""
        cfg = self.config
        z = self._fused(image, state, self.text(text.float()))
        residual = self.decoder(z).reshape(-1, cfg.modes, cfg.horizon_steps, self.outputs_per_step)
        gate = None if self.gate is None else self.gate(z.detach()).reshape(-1)
        return residual, z, gate

    def style_outputs(self, image: Tensor, text: Tensor, state: Tensor) -> StyleOutputs:
        """Every style head's residual and gate logit, and the command classifier's logits
        (``style_heads`` models only; inputs as ``outputs``)."""
        if not self.config.style_heads:
            raise ValueError("style_outputs needs a model with style_heads")
        z = self._fused(image, state)
        cfg = self.config
        return StyleOutputs(
            residual=self.decoder(z).reshape(
                -1, N_STYLES, cfg.horizon_steps, self.outputs_per_step
            ),
            gate=None if self.gate is None else self.gate(z.detach()),
            style_logits=self.command_logits(text),
        )

    def command_logits(self, text: Tensor) -> Tensor:
        """(B, N_STYLES) the command classifier's logits for command embeddings ``text``
        (``style_heads`` models only)."""
        return self.text(text.float())

    def _fused(self, image: Tensor, state: Tensor, text_features: Tensor | None = None) -> Tensor:
        """Vision, (text) and state features side by side; the frame goes to the convolutions
        channels-last."""
        image = image.contiguous(memory_format=FRAME_MEMORY_FORMAT)
        if image.dtype == torch.uint8:
            image = image.float() / 255.0
        parts = [self.vision(image)]
        if text_features is not None:
            parts.append(text_features)
        state = self.config.read_state(state).float()  # the blocks this model reads
        parts.append(
            self.state(((state - self.state_mean) / self.state_std).clamp(-Z_CLIP, Z_CLIP))
        )
        return torch.cat(parts, dim=-1)

    def forward(self, image: Tensor, text: Tensor, state: Tensor) -> Tensor:
        """The normalised residual (B, T, 5) of ``outputs``."""
        return self.outputs(image, text, state)[0]
