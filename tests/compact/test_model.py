"""The compact network's pieces on small real tensors: the cruise gate, the frame crop, the
kinematic decoder's rollout, the network folded for inference, and which part of the state
vector a model reads."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from stylevla.compact.data import image_array
from stylevla.compact.model import (
    N_STYLES,
    CompactModelConfig,
    CompactVLA,
    apply_cruise,
    cruise_mask,
    kinematic_rollout,
    motion_prior,
)
from stylevla.compact.prompt_inputs import (
    BASE_STATE_DIM,
    LEAD_STATE_DIM,
    ROUTE_FEATURES,
    STATE_VECTOR_DIM,
)
from stylevla.compact.text import TEXT_DIM


def _states(v: list[float], a: list[float]) -> torch.Tensor:
    out = torch.zeros(1, len(v), 5)
    out[0, :, 2] = torch.tensor(v)
    out[0, :, 3] = torch.tensor(a)
    return out


def test_cruise_mask_is_exact_velocity_keeping_at_answer_precision():
    keeps = _states([13.89] * 6, [0.0] * 6)
    rounding = _states([13.89, 13.89, 13.9, 13.9, 13.9, 13.9], [0.0] * 6)
    speeds_up = _states([13.0, 13.2, 13.4, 13.6, 13.8, 13.9], [0.4, 0.4, 0.4, 0.3, 0.2, 0.0])
    mask = cruise_mask(torch.cat([keeps, rounding, speeds_up]))
    assert mask.tolist() == [True, False, False]


def test_the_gate_sets_the_velocity_keeping_profile_only_where_it_is_on():
    pred = torch.cat([_states([10.1, 10.2] * 3, [0.01] * 6)] * 2)
    pred[..., 0] = torch.arange(6.0)  # positions and headings stay the regression's
    out = apply_cruise(pred, torch.tensor([2.0, -2.0]), torch.tensor([10.0, 10.0]))
    assert out[0, :, 2].tolist() == [10.0] * 6 and out[0, :, 3].tolist() == [0.0] * 6
    assert torch.equal(out[1], pred[1]) and torch.equal(out[..., 0], pred[..., 0])
    assert apply_cruise(pred, None, torch.tensor([0.0, 0.0])) is pred


def test_image_crop_keeps_the_chosen_part_of_the_frame():
    frame = np.zeros((40, 40, 3), dtype=np.uint8)
    frame[:20] = (255, 0, 0)  # top half red
    frame[20:] = (0, 0, 255)  # bottom half blue
    top = image_array(Image.fromarray(frame), 8, crop=(0.0, 0.0, 1.0, 0.5))
    assert top.shape == (3, 8, 8)
    assert (top[0] == 255).all() and (top[2] == 0).all()
    whole = image_array(Image.fromarray(frame), 8)
    assert (whole[0, 0] == 255).all() and (whole[2, -1] == 255).all()


@pytest.mark.parametrize("crop", [(0.5, 0.0, 0.4, 1.0), (0.0, 0.0, 1.0), (0.0, -0.1, 1.0, 1.0)])
def test_a_bad_crop_is_a_clear_error(crop):
    with pytest.raises(ValueError, match="image_crop"):
        CompactModelConfig(image_crop=crop)


def test_a_run_saved_before_the_gate_loads_without_it():
    cfg = CompactModelConfig.from_dict({"horizon_steps": 6, "image_size": 96})
    assert cfg.cruise_gate is False and cfg.image_crop is None
    assert CompactVLA(cfg).gate is None
    assert CompactVLA(CompactModelConfig()).gate is not None


def test_the_gate_does_not_change_how_the_regression_is_initialised_or_trained():
    inputs = (
        torch.randint(0, 256, (4, 3, 96, 96), dtype=torch.uint8),
        torch.randn(4, TEXT_DIM),
        torch.randn(4, STATE_VECTOR_DIM),
    )
    torch.manual_seed(0)
    plain = CompactVLA(CompactModelConfig(cruise_gate=False))
    torch.manual_seed(0)
    gated = CompactVLA(CompactModelConfig(cruise_gate=True))
    shared = {k: v for k, v in gated.state_dict().items() if not k.startswith("gate.")}
    assert shared.keys() == plain.state_dict().keys()
    assert all(torch.equal(v, plain.state_dict()[k]) for k, v in shared.items())
    torch.manual_seed(0)
    CompactVLA(CompactModelConfig(cruise_gate=True))
    after_gated = torch.rand(3)
    torch.manual_seed(0)
    CompactVLA(CompactModelConfig(cruise_gate=False))
    assert torch.equal(after_gated, torch.rand(3))  # the RNG goes on as without the gate
    _, gate = gated.outputs(*inputs)
    gate.sum().backward()  # the gate's loss reaches only the gate
    assert all(p.grad is None for n, p in gated.named_parameters() if not n.startswith("gate."))
    assert all(p.grad is not None for p in gated.gate.parameters())


def test_style_heads_answer_with_the_head_the_command_classifier_picks():
    torch.manual_seed(0)
    model = CompactVLA(CompactModelConfig(style_heads=True)).eval()
    image = torch.randint(0, 256, (3, 3, 96, 96), dtype=torch.uint8)
    state = torch.randn(3, STATE_VECTOR_DIM)
    text = torch.randn(3, TEXT_DIM)
    with torch.no_grad():
        heads = model.style_outputs(image, text, state)
        assert heads.residual.shape == (3, N_STYLES, 6, 5) and heads.gate.shape == (3, N_STYLES)
        assert heads.style_logits.shape == (3, N_STYLES)
        # the heads do not read the command: another text changes the mix, not the heads
        other = model.style_outputs(image, torch.randn(3, TEXT_DIM), state)
        assert torch.equal(other.residual, heads.residual)
        assert not torch.allclose(other.style_logits, heads.style_logits)
        # a confident classifier answers with its style's head, residual and gate alike
        last = model.text[-1]
        last.weight.zero_()
        last.bias.copy_(torch.tensor([0.0, 0.0, 0.0, 50.0, 0.0]))
        residual, gate = model.outputs(image, text, state)
    assert torch.allclose(residual, heads.residual[:, 3], atol=1e-5)
    assert torch.allclose(gate, heads.gate[:, 3], atol=1e-5)
    plain = CompactVLA(CompactModelConfig())
    with pytest.raises(ValueError, match="style_heads"):
        plain.style_outputs(image, text, state)


def test_the_folded_network_answers_as_the_trained_one_on_channels_last_frames():
    torch.manual_seed(0)
    model = CompactVLA(CompactModelConfig()).eval()
    for m in model.modules():  # non-trivial batch-norm statistics, so folding is tested
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.2, 0.2)
            m.running_var.uniform_(0.5, 2.0)
    image = torch.randint(0, 256, (4, 3, 96, 96), dtype=torch.uint8)
    text, state = torch.randn(4, TEXT_DIM), torch.randn(4, STATE_VECTOR_DIM)
    fused = model.fused_for_inference()
    assert isinstance(fused.vision[3 * len(model.config.channels)], torch.nn.Identity)
    with torch.inference_mode():
        want_res, want_gate = model.outputs(image, text, state)
        got_res, got_gate = fused.outputs(
            image.contiguous(memory_format=torch.channels_last), text, state
        )
    torch.testing.assert_close(got_res, want_res, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(got_gate, want_gate, atol=1e-4, rtol=1e-4)


def test_a_mirrored_training_sample_is_the_scene_seen_from_the_other_side():
    from stylevla.compact.train import _mirrored, _Tensors
    from stylevla.train.data import Normalizer

    torch.manual_seed(1)
    n = 3
    speeds, yaw = torch.tensor([5.0, 8.0, 12.0]), torch.tensor([0.3, -0.2, 0.0])
    prior = motion_prior(speeds, yaw, 6)
    target = prior + 0.1 * torch.randn(n, 6, 5)
    norm = Normalizer().fit((target - prior).numpy())
    batch = _Tensors(
        images=torch.randint(0, 256, (n, 3, 8, 8), dtype=torch.uint8),
        text=torch.randn(n, TEXT_DIM),
        states=torch.randn(n, STATE_VECTOR_DIM),
        prior=prior,
        target_norm=norm.normalize(target - prior).float(),
        target=target,
        current=torch.zeros(n, 5),
        speeds=speeds,
        yaw_rates=yaw,
        cruise=torch.zeros(n),
    )
    flip = torch.tensor([True, False, True])
    out = _mirrored(batch, flip, norm)
    torch.testing.assert_close(out.prior[flip], motion_prior(speeds, -yaw, 6)[flip])
    torch.testing.assert_close(out.yaw_rates, torch.where(flip, -yaw, yaw))
    assert torch.equal(out.images[0], batch.images[0].flip(-1))
    assert torch.equal(out.images[1], batch.images[1]) and torch.equal(
        out.states[1], batch.states[1]
    )
    torch.testing.assert_close(
        out.target[:, :, 1], torch.where(flip[:, None], -1, 1) * target[:, :, 1]
    )
    torch.testing.assert_close(out.target_norm, norm.normalize(out.target - out.prior).float())
    back = _mirrored(out, flip, norm)
    for name in ("images", "states", "prior", "target", "target_norm", "yaw_rates"):
        torch.testing.assert_close(getattr(back, name), getattr(batch, name))


def test_the_kinematic_rollout_of_constant_controls_is_the_closed_form():
    torch.manual_seed(0)
    v0, w = 15.0 * torch.rand(6), 0.3 * torch.randn(6)
    zero = torch.zeros(6)
    turning = kinematic_rollout(v0, zero, w, torch.zeros(6, 6), w[:, None].expand(6, 6))
    assert torch.allclose(turning, motion_prior(v0, w, 6), atol=5e-3)  # the CTRV arc, to 5 mm
    a = torch.full((6,), 0.8)
    straight = kinematic_rollout(v0, a, zero, a[:, None].expand(6, 6), torch.zeros(6, 6))
    t = 0.5 * torch.arange(1, 7)
    assert torch.allclose(straight[..., 0], v0[:, None] * t + 0.4 * t * t, atol=1e-4)
    assert torch.allclose(straight[..., 2], v0[:, None] + 0.8 * t, atol=1e-5)
    assert torch.equal(straight[..., 3], a[:, None].expand(6, 6))
    braking = kinematic_rollout(
        torch.tensor([2.0]),
        torch.tensor([-3.0]),
        torch.zeros(1),
        torch.full((1, 6), -3.0),
        torch.zeros(1, 6),
    )
    assert torch.all(braking[0, :, 2] >= 0) and braking[0, -1, 2] == 0  # it stops, no reversing
    assert torch.all(torch.diff(braking[0, :, 0]) >= 0)


def test_the_kinematic_decoder_trains_its_controls_through_the_rollout():
    model = CompactVLA(CompactModelConfig(decoder="kinematic"))
    inputs = (
        torch.randint(0, 256, (4, 3, 96, 96), dtype=torch.uint8),
        torch.randn(4, TEXT_DIM),
        torch.randn(4, STATE_VECTOR_DIM),
    )
    controls, _ = model.outputs(*inputs)
    assert controls.shape == (4, 6, 2)
    states = kinematic_rollout(
        torch.full((4,), 10.0),
        torch.zeros(4),
        torch.zeros(4),
        controls[..., 0],
        0.25 * controls[..., 1],
    )
    states[..., 1].sum().backward()
    assert model.decoder[-1].weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="decoder must be one of"):
        CompactModelConfig(decoder="diffusion")


def test_a_model_reads_the_lead_block_only_when_its_state_dim_has_it():
    torch.manual_seed(0)
    image = torch.zeros(2, 3, 32, 32)
    text = torch.zeros(2, TEXT_DIM)
    state = torch.zeros(2, STATE_VECTOR_DIM)
    state[1, BASE_STATE_DIM:LEAD_STATE_DIM] = torch.tensor([1.0, 8.0, 2.0, 6.0, 0.75, 2.25])
    small = {"image_size": 32, "channels": (8, 8, 8, 8)}
    for dim, differs in ((BASE_STATE_DIM, False), (LEAD_STATE_DIM, True)):
        model = CompactVLA(CompactModelConfig(state_dim=dim, **small)).eval()
        model.set_state_stats(torch.zeros(STATE_VECTOR_DIM), torch.ones(STATE_VECTOR_DIM))
        assert model.state_mean.shape == (dim,)
        with torch.no_grad():
            out = model(image, text, state)
        assert (not torch.allclose(out[0], out[1])) == differs
    with pytest.raises(ValueError, match="state_dim"):
        CompactModelConfig(state_dim=183)


def test_a_model_reads_the_route_block_only_with_route_features():
    torch.manual_seed(0)
    image = torch.zeros(2, 3, 32, 32)
    text = torch.zeros(2, TEXT_DIM)
    state = torch.zeros(2, STATE_VECTOR_DIM)
    state[1, LEAD_STATE_DIM:] = torch.tensor([1.0, 8.3, 10.0, 2.0, 19.0, 6.0, 35.0, 15.0])
    mean = torch.arange(STATE_VECTOR_DIM, dtype=torch.float32)
    small = {"image_size": 32, "channels": (8, 8, 8, 8)}
    for route, differs in ((False, False), (True, True)):
        cfg = CompactModelConfig(route_features=route, **small)
        model = CompactVLA(cfg).eval()
        model.set_state_stats(mean, torch.ones(STATE_VECTOR_DIM))
        assert model.state_mean.shape == (cfg.state_inputs,)
        # the statistics of the blocks it reads, the lead block's skipped
        assert model.state_mean[-1] == (STATE_VECTOR_DIM - 1 if route else BASE_STATE_DIM - 1)
        model.set_state_stats(torch.zeros(STATE_VECTOR_DIM), torch.ones(STATE_VECTOR_DIM))
        with torch.no_grad():
            out = model(image, text, state)
        assert (not torch.allclose(out[0], out[1])) == differs
    assert CompactModelConfig(route_features=True, state_dim=LEAD_STATE_DIM).state_inputs == (
        LEAD_STATE_DIM + ROUTE_FEATURES
    )


def _two_mode_model() -> CompactVLA:
    """A 2-mode model whose modes are constant: mode 0 answers residual 0, mode 1 residual 1
    everywhere; its mode head prefers mode 1."""
    cfg = CompactModelConfig(modes=2, image_size=32, channels=(8, 8, 8, 8), cruise_gate=False)
    model = CompactVLA(cfg).eval()
    last = model.decoder[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.cat([torch.zeros(30), torch.ones(30)]))
        model.mode_head[-1].weight.zero_()
        model.mode_head[-1].bias.copy_(torch.tensor([0.0, 1.0]))
    return model


def test_a_multi_modal_model_answers_its_most_likely_mode():
    model = _two_mode_model()
    image, text, state = (
        torch.zeros(3, 3, 32, 32),
        torch.zeros(3, TEXT_DIM),
        torch.zeros(3, STATE_VECTOR_DIM),
    )
    residual, logits, gate = model.mode_outputs(image, text, state)
    assert residual.shape == (3, 2, 6, 5) and logits.shape == (3, 2) and gate is None
    with torch.no_grad():
        out = model(image, text, state)
    assert torch.equal(out, torch.ones(3, 6, 5))
    for bad in ({"style_heads": True}, {"decoder": "kinematic"}, {"modes": 0}):
        with pytest.raises(ValueError, match="modes"):
            CompactModelConfig(modes=bad.pop("modes", 3), **bad)
    with pytest.raises(ValueError, match="modes > 1"):
        CompactVLA(CompactModelConfig()).mode_outputs(image, text, state)


def test_winner_takes_all_trains_the_mode_nearest_each_target():
    from stylevla.compact.train import _mode_batch, _Tensors
    from stylevla.train.loss import HybridLoss, LossConfig

    model = _two_mode_model()
    n = 2
    target_norm = torch.stack([torch.full((6, 5), 0.9), torch.full((6, 5), 0.1)])
    batch = _Tensors(
        images=torch.zeros(n, 3, 32, 32),
        text=torch.zeros(n, TEXT_DIM),
        states=torch.zeros(n, STATE_VECTOR_DIM),
        prior=torch.zeros(n, 6, 5),
        target_norm=target_norm,
        target=target_norm,
        current=torch.zeros(n, 5),
        speeds=torch.ones(n),
        yaw_rates=torch.zeros(n),
        cruise=torch.zeros(n),
    )
    pred, no_gate, extra = _mode_batch(
        model, batch, HybridLoss(LossConfig.from_variant("reg")), 0.5
    )
    assert no_gate is None
    assert torch.equal(pred[0], torch.ones(6, 5)) and torch.equal(pred[1], torch.zeros(6, 5))
    logits = torch.tensor([[0.0, 1.0], [0.0, 1.0]])
    want = 0.5 * torch.nn.functional.cross_entropy(logits, torch.tensor([1, 0]))
    torch.testing.assert_close(extra["loss_mode"], want)
    extra["loss_mode"].backward()
    assert model.mode_head[-1].bias.grad.abs().sum() > 0  # the head learns which mode wins
