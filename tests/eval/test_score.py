"""The unified score: hand-computed example, bounds, both forms, the paper's Table III row."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stylevla.eval.metrics import aggregate, per_sample_metrics
from stylevla.eval.score import (
    PAPER_WEIGHTS,
    ScoreWeights,
    mean_score,
    sample_scores,
    score_components,
    score_from_aggregates,
    table_score,
)

from .conftest import CURRENT, worked_example


def _by_hand(psr, mr, ade, fde, mae_v, mae_h, kce):
    """The paper's formula, written out once more."""
    s_acc = 0.4 * math.exp(-ade / 1.5) + 0.6 * math.exp(-fde / 3.0)
    s_kin = (
        0.3 * max(0.0, 1 - mae_v / 3.0)
        + 0.3 * max(0.0, 1 - mae_h / 0.2)
        + 0.4 * max(0.0, 1 - kce / 0.5)
    )
    return 0.35 * psr + 0.30 * (1 - mr) + 0.20 * s_acc + 0.15 * s_kin


def test_weights_are_the_papers_and_frozen():
    w = PAPER_WEIGHTS
    assert (w.succ, w.reach, w.acc, w.kin) == (0.35, 0.30, 0.20, 0.15)
    assert w.succ + w.reach + w.acc + w.kin == pytest.approx(1.0)
    assert w.acc_ade + w.acc_fde == pytest.approx(1.0)
    assert w.kin_vel + w.kin_head + w.kin_consist == pytest.approx(1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        w.succ = 0.5  # type: ignore[misc]


def test_worked_example_per_sample():
    pred, gt, valid, e = worked_example()
    per = per_sample_metrics(pred, gt, valid, CURRENT)
    got = sample_scores(per, valid)
    assert got[0] == pytest.approx(1.0)  # perfect
    # sample 1: S_succ 0, S_reach 0, S_acc = 0.4 e^{-1} + 0.6 e^{-0.8},
    # S_kin = 0.3 (1 - 1/3) + 0.3 (1 - 0.1/0.2) + 0.4 · 0 (KCE ≈ 1.86 m > 0.5 m)
    assert e["kce"][1] > 0.5
    s1 = 0.20 * (0.4 * math.exp(-1.0) + 0.6 * math.exp(-0.8)) + 0.15 * (0.3 * 2 / 3 + 0.3 * 0.5)
    assert got[1] == pytest.approx(s1)
    # sample 2: PSR 1, MR 0, ADE = FDE / 2 = 0.1953, MAEs 0, KCE 0.15
    d = math.hypot(0.25, 0.3)
    s2 = 0.35 + 0.30 + 0.20 * (0.4 * math.exp(-d / 2 / 1.5) + 0.6 * math.exp(-d / 3.0))
    s2 += 0.15 * (0.3 + 0.3 + 0.4 * (1 - 0.15 / 0.5))
    assert got[2] == pytest.approx(s2)
    assert got[3] == 0.0  # not generated
    assert mean_score(per, valid) == pytest.approx((1.0 + s1 + s2) / 4)
    for i in range(3):
        assert got[i] == pytest.approx(_by_hand(*(e[k][i] for k in _ORDER)))


_ORDER = ("psr", "mr", "ade", "fde", "mae_v", "mae_heading", "kce")


def test_worked_example_from_aggregates():
    pred, gt, valid, e = worked_example()
    agg = aggregate(per_sample_metrics(pred, gt, valid, CURRENT), valid)
    means = {k: float(np.mean(e[k][:3])) for k in _ORDER}
    gen = _by_hand(*(means[k] for k in _ORDER))
    assert table_score(agg, over="generated") == pytest.approx(gen)
    # all samples: PSR 2/4 and MR 2/4 instead of 2/3 and 1/3
    all_ = gen + 0.35 * (2 / 4 - 2 / 3) - 0.30 * (2 / 4 - 1 / 3)
    assert table_score(agg) == pytest.approx(all_)
    with pytest.raises(ValueError):
        table_score(agg, over="some")


def test_perfect_prediction_scores_one_and_failure_zero():
    rng = np.random.default_rng(0)
    n, T = 50, 6
    gt = np.zeros((n, T, 5))
    gt[..., 2] = rng.uniform(0, 20, size=(n, 1))  # constant speed straight ahead, consistent
    gt[..., 0] = gt[..., 2] * 0.5 * np.arange(1, T + 1)
    current = np.zeros((n, 5))
    current[:, 2] = gt[:, 0, 2]
    valid = np.ones(n, bool)
    per = per_sample_metrics(gt.copy(), gt, valid, current)
    np.testing.assert_allclose(sample_scores(per, valid), 1.0)
    assert mean_score(per, valid) == pytest.approx(1.0)
    assert score_from_aggregates(1, 0, 0, 0, 0, 0, 0) == pytest.approx(1.0)
    none = np.zeros(n, bool)
    per = per_sample_metrics(gt, gt, none, current)
    assert mean_score(per, none) == 0.0
    assert table_score(aggregate(per, none)) == 0.0  # Table III: base models, score 0.00


def test_undefined_metrics_earn_nothing():
    nan = math.nan
    assert score_from_aggregates(0.0, 1.0, nan, nan, nan, nan, nan) == 0.0
    # a model without v/a (no KCE, Table IV "/") keeps the rest of its score
    with_kce = score_from_aggregates(0.2, 0.6, 2.0, 4.0, 1.0, 0.05, 0.0)
    assert score_from_aggregates(0.2, 0.6, 2.0, 4.0, 1.0, 0.05, nan) == pytest.approx(
        with_kce - 0.15 * 0.4
    )


@pytest.mark.parametrize("shape", [(), (3,), (2, 3), (1, 2, 2)])
def test_sample_scores_keep_the_batch_shape(shape):
    pred, gt, valid, _ = worked_example()
    n = int(np.prod(shape))
    idx = np.arange(n) % 4
    per = per_sample_metrics(
        pred[idx].reshape(*shape, 2, 5),
        gt[idx].reshape(*shape, 2, 5),
        valid[idx].reshape(shape),
        CURRENT,
    )
    flat = sample_scores(per_sample_metrics(pred, gt, valid, CURRENT), valid)
    got = sample_scores(per, valid[idx].reshape(shape))
    assert got.shape == shape
    np.testing.assert_allclose(got.reshape(-1), flat[idx])


def test_custom_weights():
    w = ScoreWeights(succ=1.0, reach=0.0, acc=0.0, kin=0.0)
    assert score_from_aggregates(0.4, 0.9, 5, 5, 5, 5, 5, weights=w) == pytest.approx(0.4)


_metric = st.floats(0, 30, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.booleans(), st.booleans(), _metric, _metric, _metric, st.floats(0, math.pi), _metric
        ),
        min_size=1,
        max_size=20,
    )
)
def test_bounds_and_jensen(samples):
    """Scores lie in [0, 1], and on fully generated samples the per-sample mean is ≥ the score
    of the means (every sub-score is linear or convex in its metric)."""
    cols = list(zip(*samples, strict=True))
    per = {k: np.array(c, dtype=float) for k, c in zip(_ORDER, cols, strict=True)}
    valid = np.ones(len(samples), bool)
    s = sample_scores(per, valid)
    assert np.all((s >= 0) & (s <= 1 + 1e-12))
    agg = score_from_aggregates(*(float(np.mean(per[k])) for k in _ORDER))
    assert 0 <= agg <= 1 + 1e-12
    assert mean_score(per, valid) >= agg - 1e-12


def test_components_sum_to_the_score():
    c = score_components(0.5, 0.3, 1.0, 2.0, 0.5, 0.05, 0.1)
    assert float(c["score"]) == pytest.approx(
        0.35 * c["succ"] + 0.30 * c["reach"] + 0.20 * c["acc"] + 0.15 * c["kin"]
    )


# --- the paper's Table III, fine-tuned Qwen3-VL-4B (BEV): Score 0.55, PSR 39.47 %, MR 39.91 %,
# ADE 1.15 m, FDE 2.93 m, KCE 0.08 m; the paper gives no MAE_v / MAE_θ for this row.
ROW = {"psr": 0.3947, "mr": 0.3991, "ade": 1.15, "fde": 2.93, "kce": 0.08}


def _row(mae_v, mae_heading, **over):
    r = {**ROW, **over}
    return score_from_aggregates(
        r["psr"], r["mr"], r["ade"], r["fde"], mae_v, mae_heading, r["kce"]
    )


def test_table3_qwen3_vl_4b_aggregate_form():
    # MAE_v = MAE_θ = 0 is the best the row allows: 0.5412, which rounds to 0.54, not 0.55
    assert _row(0.0, 0.0) == pytest.approx(0.541167, abs=1e-6)
    # the worst (S_vel = S_head = 0, e.g. MAE_v ≥ 3 m/s, MAE_θ ≥ 0.2 rad): 0.4512
    assert _row(3.0, 0.2) == pytest.approx(0.451167, abs=1e-6)
    # stated illustrative values (heading MAE of Table V's best 7B model): 0.5258
    assert _row(0.5, 0.035) == pytest.approx(0.525792, abs=1e-6)
    # even with every table value at the favourable end of its rounding interval, < 0.545
    best = _row(0.0, 0.0, psr=0.39475, mr=0.39905, ade=1.145, fde=2.925, kce=0.075)
    assert best == pytest.approx(0.541999, abs=1e-6)
    assert best < 0.545


def test_table3_qwen3_vl_4b_per_sample_form_can_reach_055():
    """A batch with exactly the row's aggregates (N = 10 000) whose per-sample mean score is
    0.55 at MAE_v = 0.2 m/s, MAE_θ = 0.015 rad, where the aggregate form gives 0.53."""
    n_succ, n_miss, n = 3947, 3991, 10_000
    n_mid = n - n_succ - n_miss  # ADE ≥ 1 m but FDE ≤ 2 m
    ade_miss = (1.15 * n - 0.4 * n_succ - 1.2 * n_mid) / n_miss
    fde_miss = (2.93 * n - 0.9 * n_succ - 1.9 * n_mid) / n_miss
    per = {
        "ade": np.repeat([0.4, 1.2, ade_miss], [n_succ, n_mid, n_miss]),
        "fde": np.repeat([0.9, 1.9, fde_miss], [n_succ, n_mid, n_miss]),
        "psr": np.repeat([1.0, 0.0, 0.0], [n_succ, n_mid, n_miss]),
        "mr": np.repeat([0.0, 0.0, 1.0], [n_succ, n_mid, n_miss]),
        "kce": np.full(n, 0.08),
        "mae_v": np.full(n, 0.2),
        "mae_heading": np.full(n, 0.015),
    }
    valid = np.ones(n, bool)
    agg = aggregate(per, valid)
    for k, v in ROW.items():
        assert agg[k] == pytest.approx(v)
    assert agg["ade"] > 1.0 and agg["mr"] < 1.0
    assert round(mean_score(per, valid), 2) == 0.55
    assert mean_score(per, valid) == pytest.approx(0.549197, abs=1e-6)
    assert round(table_score(agg), 2) == 0.53


@pytest.mark.parametrize("kce", [0.0, 0.144, 0.3, 0.5, 0.9])
def test_a_perfect_match_loses_only_its_own_kinematic_inconsistency(kce):
    """The ground truth against itself: every term is perfect except S_consist, so the score
    is 1 − 0.15 · 0.4 · min(1, KCE / 0.5) (0.982 at the demo's KCE of 0.144 m)."""
    s = score_components(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, kce)["score"]
    assert float(s) == pytest.approx(1.0 - 0.06 * min(1.0, kce / 0.5))
