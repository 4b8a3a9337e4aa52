"""Hybrid loss: CE masking/accumulation, weighted REG, PIKC on the paper's kinematics, the
paper's total formula, variant switches, gradients and empty-response robustness."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from stylevla.kinematics import extrapolate_positions
from stylevla.train.head import RegressionHead
from stylevla.train.loss import (
    LOG_KEYS,
    HybridLoss,
    LossConfig,
    UncertaintyWeights,
    ce_loss,
    pikc_loss,
    reg_loss,
    total_loss,
)

V = 11


def _labels(batch: int, seq: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    labels = torch.randint(0, V, (batch, seq), generator=g)
    labels[:, : seq // 2] = -100  # prompt
    return labels


def _consistent_trajectory(batch: int, steps: int, dt: float = 0.5) -> torch.Tensor:
    """(B, steps, 5) states whose positions follow eq. (kine_pred) exactly from state 0."""
    g = torch.Generator().manual_seed(1)
    v = 5 + 5 * torch.rand(batch, steps, generator=g)
    a = torch.randn(batch, steps, generator=g)
    th = 0.3 * torch.randn(batch, steps, generator=g)
    x = torch.zeros(batch, steps)
    y = torch.zeros(batch, steps)
    x[:, 0] = torch.randn(batch, generator=g)
    y[:, 0] = torch.randn(batch, generator=g)
    for t in range(steps - 1):
        step = v[:, t] * dt + 0.5 * a[:, t] * dt * dt
        x[:, t + 1] = x[:, t] + step * torch.cos(th[:, t])
        y[:, t + 1] = y[:, t] + step * torch.sin(th[:, t])
    return torch.stack([x, y, v, a, th], dim=-1)


# --------------------------------------------------------------------------- CE


@pytest.mark.parametrize(("batch", "seq"), [(1, 4), (3, 9), (2, 2)])
def test_ce_matches_torch_on_unmasked_tokens(batch, seq):
    logits = torch.randn(batch, seq, V)
    labels = _labels(batch, seq)
    labels[0, -1] = 3  # at least one supervised token
    shift_logits = logits[:, :-1].reshape(-1, V)
    shift_labels = labels[:, 1:].reshape(-1)
    keep = shift_labels != -100
    expected = F.cross_entropy(shift_logits[keep], shift_labels[keep])
    torch.testing.assert_close(ce_loss(logits, labels), expected)


def test_ce_ignores_masked_positions():
    logits = torch.randn(2, 6, V)
    labels = _labels(2, 6)
    base = ce_loss(logits, labels)
    changed = logits.clone()
    changed[:, :2] += 100 * torch.randn(2, 2, V)  # positions predicting -100 labels
    torch.testing.assert_close(ce_loss(changed, labels), base)


def test_ce_all_ignored_is_zero_not_nan():
    logits = torch.randn(2, 5, V, requires_grad=True)
    loss = ce_loss(logits, torch.full((2, 5), -100))
    assert loss.item() == 0.0
    loss.backward()
    assert torch.isfinite(logits.grad).all()


def test_ce_num_items_microbatch_sum_equals_full_batch():
    logits = torch.randn(4, 8, V)
    labels = _labels(4, 8)
    labels[2, 5] = -100  # uneven token counts per sample
    n = int((labels[:, 1:] != -100).sum())
    full = ce_loss(logits, labels)
    parts = ce_loss(logits[:2], labels[:2], n) + ce_loss(logits[2:], labels[2:], torch.tensor(n))
    torch.testing.assert_close(parts, full)
    # without num_items the mean of micro-batch means differs when token counts differ
    naive = 0.5 * (ce_loss(logits[:2], labels[:2]) + ce_loss(logits[2:], labels[2:]))
    assert not torch.allclose(naive, full)


def test_gradient_accumulation_invariance_on_tiny_linear_model():
    torch.manual_seed(0)
    model = torch.nn.Linear(6, V)
    x = torch.randn(4, 7, 6)
    labels = _labels(4, 7)
    labels[1, 4:6] = -100
    labels[3, -1] = -100

    model.zero_grad()
    ce_loss(model(x), labels).backward()  # batch 4 x accumulation 1
    g_full = [p.grad.clone() for p in model.parameters()]

    model.zero_grad()
    n = int((labels[:, 1:] != -100).sum())
    for i in range(4):  # batch 1 x accumulation 4
        ce_loss(model(x[i : i + 1]), labels[i : i + 1], n).backward()
    for p, g in zip(model.parameters(), g_full, strict=True):
        torch.testing.assert_close(p.grad, g, rtol=1e-5, atol=1e-6)


def test_hybrid_accumulation_invariance_with_sample_count():
    torch.manual_seed(0)
    hidden, horizon = 6, 3
    lm = torch.nn.Linear(hidden, V)
    head = RegressionHead(hidden, horizon, mlp_hidden=8)
    loss_fn = HybridLoss(LossConfig(init_log_var_ce=0.3, init_log_var_reg=-0.2))
    x = torch.randn(4, 7, hidden)
    labels = _labels(4, 7)
    labels[1, 5] = -100
    target = torch.randn(4, horizon, 5)
    current = torch.randn(4, 5)
    params = [*lm.parameters(), *head.parameters(), *loss_fn.parameters()]

    def run(sl: slice, **kw) -> torch.Tensor:
        pred, _ = head.from_hidden(x[sl], labels[sl] != -100)
        loss, _ = loss_fn(lm(x[sl]), labels[sl], pred, target[sl], current[sl], **kw)
        return loss

    full = run(slice(0, 4))
    grads_full = torch.autograd.grad(full, params)
    n_tok = int((labels[:, 1:] != -100).sum())
    acc = [torch.zeros_like(p) for p in params]
    total = torch.tensor(0.0)
    for i in range(4):
        part = run(slice(i, i + 1), num_items_in_batch=n_tok, num_samples_in_batch=4)
        total = total + part.detach()
        for a, g in zip(acc, torch.autograd.grad(part, params), strict=True):
            a += g
    torch.testing.assert_close(total, full.detach(), rtol=1e-5, atol=1e-6)
    for a, g in zip(acc, grads_full, strict=True):
        torch.testing.assert_close(a, g, rtol=1e-4, atol=1e-6)


# --------------------------------------------------------------------------- REG


def test_reg_loss_weights_each_component_hand_computed():
    pred = torch.zeros(2, 2, 5)
    target = torch.zeros(2, 2, 5)
    # component c gets error c+1 on exactly one of the 4 (b, t) cells -> MSE_c = (c+1)^2 / 4
    for c in range(5):
        target[c % 2, (c // 2) % 2, c] = c + 1.0
    weights = (2.0, 2.0, 0.5, 0.5, 0.5)
    expected = sum(w * (c + 1) ** 2 / 4 for c, w in enumerate(weights))
    assert reg_loss(pred, target, weights).item() == pytest.approx(expected)
    # only x wrong: weight 2 applies
    t2 = torch.zeros(2, 2, 5)
    t2[..., 0] = 1.0
    assert reg_loss(pred, t2, weights).item() == pytest.approx(2.0)
    t2 = torch.zeros(2, 2, 5)
    t2[..., 4] = 1.0
    assert reg_loss(pred, t2, weights).item() == pytest.approx(0.5)


def test_reg_loss_sample_mask_drops_rows():
    pred = torch.zeros(3, 2, 5)
    target = torch.ones(3, 2, 5)
    target[1] = 100.0
    mask = torch.tensor([True, False, True])
    assert reg_loss(pred, target, (1.0,) * 5, sample_mask=mask).item() == pytest.approx(5.0)
    none = reg_loss(pred, target, (1.0,) * 5, sample_mask=torch.zeros(3, dtype=torch.bool))
    assert none.item() == 0.0


# --------------------------------------------------------------------------- PIKC


@pytest.mark.parametrize(("batch", "steps"), [(1, 2), (3, 6), (2, 10)])
def test_pikc_zero_for_consistent_trajectory(batch, steps):
    traj = _consistent_trajectory(batch, steps + 1)
    assert pikc_loss(traj[:, 1:], traj[:, 0], 0.5).item() == pytest.approx(0.0, abs=1e-9)
    assert pikc_loss(traj, None, 0.5).item() == pytest.approx(0.0, abs=1e-9)


def test_pikc_positive_and_hand_computed_when_inconsistent():
    traj = _consistent_trajectory(2, 5).double()
    bad = traj.clone()
    bad[:, 2, 0] += 1.0  # x of state 2 off by 1 m: error of pair (1 -> 2) is 1 m ...
    # ... and state 2's extrapolation to 3 starts 1 m off too: another 1 m.
    loss = pikc_loss(bad, None, 0.5)
    assert loss.item() == pytest.approx((1.0 + 1.0) / 4)  # T-1 = 4 pairs
    # with the current state: the first prediction is checked against it as well
    cur = traj[:, 0]
    loss_cur = pikc_loss(bad[:, 1:], cur, 0.5)
    assert loss_cur.item() == pytest.approx((1.0 + 1.0) / 4)  # T = 4 predictions
    shifted = bad[:, 1:].clone()
    shifted[:, 0, 1] += 2.0  # first prediction 2 m off in y w.r.t. the current state
    with_cur = pikc_loss(shifted, cur, 0.5).item()
    without = pikc_loss(shifted, None, 0.5).item()
    x_hat, y_hat = extrapolate_positions(*(cur[:, k] for k in range(5)), 0.5)
    first = ((shifted[:, 0, 0] - x_hat) ** 2 + (shifted[:, 0, 1] - y_hat) ** 2).mean().item()
    assert first == pytest.approx(4.0)
    assert with_cur > without > 0


def test_pikc_dt_matters_and_single_state_is_zero():
    traj = _consistent_trajectory(2, 4, dt=0.5)
    assert pikc_loss(traj, None, 0.1).item() > 0
    one = torch.randn(2, 1, 5, requires_grad=True)
    loss = pikc_loss(one, None, 0.5)
    assert loss.item() == 0.0
    loss.backward()


# --------------------------------------------------------------------------- total


def test_total_loss_matches_paper_formula():
    w = UncertaintyWeights(0.7, -0.4)
    l_ce, l_rt = torch.tensor(2.5), torch.tensor(3.0)
    expected = (math.exp(-0.7) * 2.5 + 0.5 * 0.7) + 0.5 * (math.exp(0.4) * 3.0 - 0.4)
    assert total_loss(l_ce, l_rt, w).item() == pytest.approx(expected, rel=1e-6)
    assert total_loss(l_ce, l_rt, None).item() == pytest.approx(5.5)


def test_hybrid_full_matches_hand_computation():
    torch.manual_seed(3)
    cfg = LossConfig(init_log_var_ce=0.2, init_log_var_reg=0.1)
    mean, std = torch.tensor([1.0, 0.0, 5.0, 0.0, 0.0]), torch.tensor([10.0, 2.0, 3.0, 1.0, 0.2])
    loss_fn = HybridLoss(cfg, denormalise=lambda s: s * std + mean)
    logits, labels = torch.randn(2, 6, V), _labels(2, 6)
    pred, target, cur = torch.randn(2, 4, 5), torch.randn(2, 4, 5), torch.randn(2, 5)
    loss, logs = loss_fn(logits, labels, pred, target, cur)
    l_ce = ce_loss(logits, labels)
    l_reg = reg_loss(pred, target, cfg.reg_weights)
    l_pikc = pikc_loss(pred * std + mean, cur, cfg.dt)
    l_rt = l_reg + 1.5 * l_pikc
    expected = (math.exp(-0.2) * l_ce + 0.1) + 0.5 * (math.exp(-0.1) * l_rt + 0.1)
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)
    assert set(LOG_KEYS) <= set(logs)
    assert logs["loss_total"] == pytest.approx(loss.item())
    assert logs["loss_reg_total"] == pytest.approx(l_rt.item(), rel=1e-5)
    assert logs["loss_pikc"] == pytest.approx(l_pikc.item(), rel=1e-5)
    assert logs["w_ce"] == pytest.approx(0.2) and logs["w_reg"] == pytest.approx(0.1)


# --------------------------------------------------------------------------- variants


def test_variant_configs():
    assert LossConfig.from_variant("ce").needs_head is False
    assert not LossConfig.from_variant("ce").uses_uncertainty
    r = LossConfig.from_variant("CE + REG")
    assert r.use_reg and not r.use_pikc and r.uses_uncertainty
    full = LossConfig.from_variant("ce+reg+pikc")
    assert full == LossConfig()
    assert full.reg_weights == (2.0, 2.0, 0.5, 0.5, 0.5) and full.pikc_weight == 1.5
    assert LossConfig.from_variant("ce+reg", dt=0.1).dt == 0.1
    with pytest.raises(ValueError):
        LossConfig.from_variant("pikc")
    with pytest.raises(ValueError):
        LossConfig(use_ce=False, use_reg=False, use_pikc=False)


def test_variant_ce_is_plain_ce_without_uncertainty():
    loss_fn = HybridLoss(LossConfig.from_variant("ce"))
    assert loss_fn.uncertainty is None and len(list(loss_fn.parameters())) == 0
    logits, labels = torch.randn(2, 6, V), _labels(2, 6)
    loss, logs = loss_fn(logits, labels)  # no head outputs needed
    torch.testing.assert_close(loss, ce_loss(logits, labels))
    assert logs["loss_reg"] == logs["loss_pikc"] == logs["loss_reg_total"] == 0.0


def test_variant_ce_reg_has_no_pikc():
    loss_fn = HybridLoss(LossConfig.from_variant("ce+reg"))
    logits, labels = torch.randn(2, 6, V), _labels(2, 6)
    pred, target = torch.randn(2, 3, 5), torch.randn(2, 3, 5)
    loss, logs = loss_fn(logits, labels, pred, target)
    l_ce, l_reg = ce_loss(logits, labels), reg_loss(pred, target)
    assert logs["loss_pikc"] == 0.0
    assert logs["loss_reg_total"] == pytest.approx(l_reg.item())
    assert loss.item() == pytest.approx((l_ce + 0.5 * l_reg).item(), rel=1e-6)  # w = 0


def test_uncertainty_off_is_plain_sum_and_reg_only_variant():
    cfg = LossConfig(uncertainty=False)
    loss_fn = HybridLoss(cfg)
    assert loss_fn.uncertainty is None
    logits, labels = torch.randn(1, 5, V), _labels(1, 5)
    pred, target = torch.randn(1, 3, 5), torch.randn(1, 3, 5)
    loss, _ = loss_fn(logits, labels, pred, target)
    expected = ce_loss(logits, labels) + reg_loss(pred, target) + 1.5 * pikc_loss(pred)
    torch.testing.assert_close(loss, expected)
    reg_only = HybridLoss(LossConfig(use_ce=False, use_pikc=False, uncertainty=False))
    loss, logs = reg_only(pred_states=pred, target_states=target)
    torch.testing.assert_close(loss, reg_loss(pred, target))
    assert logs["loss_ce"] == 0.0


def test_regression_variants_weight_the_regression_half_alone():
    torch.manual_seed(0)
    pred, target = torch.randn(2, 6, 5), torch.randn(2, 6, 5)
    current = torch.randn(2, 5)
    reg = HybridLoss(LossConfig.from_variant("reg"))
    assert reg.config.uses_uncertainty and not reg.config.use_ce and not reg.config.use_pikc
    with torch.no_grad():
        reg.uncertainty.w_reg.fill_(0.7)
    loss, logs = reg(pred_states=pred, target_states=target)
    expected = 0.5 * (torch.exp(torch.tensor(-0.7)) * reg_loss(pred, target) + 0.7)
    torch.testing.assert_close(loss, expected)
    assert logs["w_reg"] == pytest.approx(0.7) and logs["w_ce"] == 0.0
    full = HybridLoss(LossConfig.from_variant("reg+pikc"))
    phys = pred * 3.0 + 1.0  # physical states given directly (a residual model's output)
    loss, logs = full(
        pred_states=pred, target_states=target, current_state=current, pred_states_phys=phys
    )
    l_reg_total = reg_loss(pred, target) + 1.5 * pikc_loss(phys, current)
    torch.testing.assert_close(loss, 0.5 * l_reg_total)
    assert logs["loss_pikc"] == pytest.approx(pikc_loss(phys, current).item(), rel=1e-6)
    loss.backward()
    assert full.uncertainty.w_reg.grad is not None and full.uncertainty.w_ce.grad is None


def test_an_extra_physics_term_joins_the_regression_total_under_its_precision():
    torch.manual_seed(0)
    pred, target = torch.randn(2, 6, 5), torch.randn(2, 6, 5)
    reg = HybridLoss(LossConfig.from_variant("reg"))
    with torch.no_grad():
        reg.uncertainty.w_reg.fill_(0.7)
    extra = torch.tensor(0.25)
    loss, logs = reg(pred_states=pred, target_states=target, extra_reg=extra)
    total = reg_loss(pred, target) + 0.25
    torch.testing.assert_close(loss, 0.5 * (torch.exp(torch.tensor(-0.7)) * total + 0.7))
    assert logs["loss_reg_total"] == pytest.approx(float(total))
    with pytest.raises(ValueError, match="extra_reg"):
        HybridLoss(LossConfig.from_variant("ce"))(
            logits=torch.randn(1, 3, V), labels=torch.zeros(1, 3, dtype=torch.long),
            extra_reg=extra,
        )  # fmt: skip


def test_missing_inputs_raise():
    loss_fn = HybridLoss()
    with pytest.raises(ValueError):
        loss_fn(torch.randn(1, 4, V), _labels(1, 4))
    with pytest.raises(ValueError):
        loss_fn(pred_states=torch.randn(1, 3, 5))


# --------------------------------------------------------------------------- gradients


@pytest.mark.parametrize(("batch", "seq", "horizon"), [(1, 5, 1), (2, 8, 6), (4, 3, 3)])
def test_gradients_reach_head_backbone_and_log_variances(batch, seq, horizon):
    torch.manual_seed(batch)
    backbone = torch.nn.Linear(8, 8)
    lm_head = torch.nn.Linear(8, V)
    head = RegressionHead(8, horizon, mlp_hidden=16)
    loss_fn = HybridLoss()
    hidden = backbone(torch.randn(batch, seq, 8))
    labels = _labels(batch, seq)
    labels[:, -1] = 1
    pred, valid = head.from_hidden(hidden, labels != -100)
    loss, logs = loss_fn(
        lm_head(hidden),
        labels,
        pred,
        torch.randn(batch, horizon, 5),
        torch.randn(batch, 5),
        sample_mask=valid,
    )
    loss.backward()
    assert torch.isfinite(loss)
    for module in (backbone, head, lm_head):
        assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in module.parameters())
    assert head.mlp[-1].weight.grad.abs().sum() > 0
    assert loss_fn.uncertainty.w_ce.grad is not None and loss_fn.uncertainty.w_ce.grad != 0
    assert loss_fn.uncertainty.w_reg.grad is not None and loss_fn.uncertainty.w_reg.grad != 0
    assert all(math.isfinite(v) for v in logs.values())


def test_empty_response_mask_gives_no_nan():
    head = RegressionHead(8, 4, mlp_hidden=16)
    loss_fn = HybridLoss()
    hidden = torch.randn(2, 5, 8, requires_grad=True)
    labels = torch.full((2, 5), -100)
    pred, valid = head.from_hidden(hidden, labels != -100)
    assert not valid.any()
    loss, logs = loss_fn(
        torch.randn(2, 5, V, requires_grad=True),
        labels,
        pred,
        torch.randn(2, 4, 5),
        torch.randn(2, 5),
        sample_mask=valid,
    )
    loss.backward()
    assert torch.isfinite(loss)
    assert all(math.isfinite(v) for v in logs.values())
    assert all(torch.isfinite(p.grad).all() for p in head.parameters() if p.grad is not None)
    assert torch.isfinite(hidden.grad).all()
