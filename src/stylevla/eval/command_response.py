"""Command response: does the answer move with the style command the way the planner's does?

Design: pure numpy over one array layout, states (S, K, T, 5) ``[x, y, v, a, heading]`` — S
queried states × K styles (``STYLES`` order) — with ``valid`` (S, K) saying which answers parsed
and ``asked`` (S, K) which (state, style) queries exist (a style without a future from that state
is not asked). ``gt[s, j]`` is style j's planner future from state s, ``pred[s, j]`` the answer to
style j's command on state s (``eval.counterfactual``). Numbers:

- **Features** (``FEATURES``) of every trajectory: mean speed, RMS acceleration, RMS jerk (from
  the 2 Hz accelerations, as the answers have them), minimum clearance to the agents (centre
  distance, agents moved at constant velocity from the prompt's table) and the lateral offset at
  the horizon (y of the last state).
- **Command response** (the headline style number): over states, unordered style pairs (j, k) and
  features f with ``|f(gt_j) − f(gt_k)| > TOLERANCE[f]`` (a *case*: the planner's two choices
  differ on f), the share of cases with ``sign(f(pred_j) − f(pred_k)) == sign(f(gt_j) −
  f(gt_k))``. A tie is a disagreement and so is a failed answer of either command, so a model
  whose answer does not depend on the command scores exactly 0, the planner's futures exactly 1.
  A tie is any answer difference within ``MARGIN`` × the feature's tolerance: a model whose
  answers move with the wording only by noise (measured: a compact model's answers differ by a
  few hundredths in random directions) would otherwise agree in about half of the cases that
  are not exact ties, while following no command. ``rate_any_difference`` keeps the bare sign
  test (no margin) for comparison. Per feature, per style pair and pooled.
- **Effect size**: per feature, the least-squares slope through the origin of the predicted
  differences on the planner's, over the cases whose two answers parsed (1 = moves as much as the
  planner, 0 = ignores the command); pooled = the mean of the features' slopes.
- **Future identification**: the share of asked queries whose answer is nearer (ADE) to the
  requested style's future than to every other style's future that differs from it by at least
  ``counterfactual.DISTINCT_ADE_M``; queries with no such other future do not count, a failed
  answer counts as not identified. A command-blind model identifies about one future per state.
- **References** (``references``): the oracle (answers every command with that style's future:
  the ceiling) and the rollout-style reader (answers every command with the future of the style
  that produced the state: a perfect history reader) run through the same functions.

Tolerances sit well above the answer format's rounding (2 decimals: ≤ 0.005 m/s on a mean
speed, ≤ 0.005 m/s² on an RMS acceleration, ≤ 0.02 m/s³ on an RMS jerk of 2 Hz differences,
≤ 0.007 m on a distance), so the difference of two exact answers written as text moves by at most
a quarter of its tolerance and keeps its sign beyond the margin.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from stylevla.eval.counterfactual import DISTINCT_ADE_M, pairwise_ade
from stylevla.kinematics import FUTURE_DT, constant_velocity_positions
from stylevla.styles import STYLES

#: Features of the command-response test, in report order.
FEATURES: tuple[str, ...] = (
    "mean_speed",
    "rms_acceleration",
    "rms_jerk",
    "min_clearance",
    "lateral_offset",
)
#: A pair of planner futures differs on a feature when the gap exceeds this (m/s, m/s², m/s³, m, m).
TOLERANCE: dict[str, float] = {
    "mean_speed": 0.1,
    "rms_acceleration": 0.05,
    "rms_jerk": 0.1,
    "min_clearance": 0.1,
    "lateral_offset": 0.1,
}
#: An answer difference counts only beyond this fraction of the feature's tolerance (a smaller
#: one is a tie). At ½ an exact answer written with the answer format's decimals keeps every
#: sign: its rounding moves a difference by at most a quarter of the tolerance.
MARGIN = 0.5


def style_pairs(k: int = len(STYLES)) -> list[tuple[int, int]]:
    """Unordered pairs (j, k), j < k, of ``k`` styles."""
    return [(a, b) for a in range(k) for b in range(a + 1, k)]


def pair_name(j: int, k: int, styles: Sequence[str] = STYLES) -> str:
    return f"{styles[j]}–{styles[k]}"


# --------------------------------------------------------------------------- features
def agent_positions(agents: Sequence[Mapping[str, Any]], steps: int, dt: float) -> np.ndarray:
    """(M, T, 2) positions of the agents moved at constant velocity for t = dt … T·dt."""
    if not agents:
        return np.zeros((0, steps, 2))
    t = np.arange(1, steps + 1) * dt

    def column(key: str) -> np.ndarray:
        return np.array([float(a.get(key) or 0.0) for a in agents])[:, None]

    x, y = constant_velocity_positions(column("x"), column("y"), column("v"), column("heading"), t)
    return np.stack([x, y], axis=-1)


def trajectory_response_features(
    states: np.ndarray,
    agents: Sequence[Mapping[str, Any]] = (),
    dt: float = FUTURE_DT,
) -> np.ndarray:
    """(..., F) ``FEATURES`` of trajectories (..., T, 5) that share one agent table (ego frame);
    the clearance is ``inf`` without agents, every feature NaN for a NaN trajectory."""
    states = np.asarray(states, dtype=np.float64)
    v, a = states[..., 2], states[..., 3]
    if a.shape[-1] >= 2:
        j = np.diff(a, axis=-1) / dt
        rms_jerk = np.sqrt(np.mean(j * j, axis=-1))
    else:
        rms_jerk = np.where(np.isnan(a[..., 0]), np.nan, 0.0)
    pos = agent_positions(agents, states.shape[-2], dt)
    if len(pos):
        d = states[..., None, :, :2] - pos  # (..., M, T, 2)
        clearance = np.sqrt((d * d).sum(axis=-1)).min(axis=(-2, -1))
    else:
        clearance = np.where(np.isnan(v[..., 0]), np.nan, np.inf)
    return np.stack(
        [
            v.mean(axis=-1),
            np.sqrt(np.mean(a * a, axis=-1)),
            rms_jerk,
            clearance,
            states[..., -1, 1],
        ],
        axis=-1,
    )


def response_features(
    states: np.ndarray, agents: Sequence[Sequence[Mapping[str, Any]]], dt: float = FUTURE_DT
) -> np.ndarray:
    """(S, K, F) features of (S, K, T, 5) trajectories, each state with its own agents."""
    states = np.asarray(states, dtype=np.float64)
    out = np.full((*states.shape[:2], len(FEATURES)), np.nan)
    for s in range(states.shape[0]):
        out[s] = trajectory_response_features(states[s], agents[s], dt)
    return out


# --------------------------------------------------------------------------- metrics
def _tol_array(tol: Mapping[str, float] | None, features: Sequence[str] = FEATURES) -> np.ndarray:
    t = dict(TOLERANCE) if tol is None else {**TOLERANCE, **tol}
    return np.array([t[f] for f in features], dtype=np.float64)


def _pair_differences(f: np.ndarray) -> np.ndarray:
    """(S, P, F) differences f[:, j] − f[:, k] over ``style_pairs``."""
    pairs = style_pairs(f.shape[1])
    j = np.array([p[0] for p in pairs], dtype=np.int64)
    k = np.array([p[1] for p in pairs], dtype=np.int64)
    with np.errstate(invalid="ignore"):
        return f[:, j] - f[:, k]


def case_summary(cases: np.ndarray, agree: np.ndarray, both: np.ndarray) -> dict[str, Any]:
    """Counts and rates of a set of cases: ``rate`` over all of them, ``rate_answered`` over
    those whose answers parsed (``both``)."""
    n, na, ng = int(cases.sum()), int(agree.sum()), int((cases & both).sum())
    return {
        "cases": n,
        "agree": na,
        "cases_answered": ng,
        "rate": na / n if n else float("nan"),
        "rate_answered": na / ng if ng else float("nan"),
    }


def _slope(dp: np.ndarray, dg: np.ndarray) -> float:
    den = float((dg * dg).sum())
    return float((dp * dg).sum() / den) if dg.size and den > 0 else float("nan")


def command_response(
    pred_f: np.ndarray,
    gt_f: np.ndarray,
    valid: np.ndarray,
    tol: Mapping[str, float] | None = None,
    styles: Sequence[str] = STYLES,
    features: Sequence[str] = FEATURES,
) -> dict[str, Any]:
    """Command response and effect size (module docstring) from (S, K, F) features.

    ``valid`` (S, K): the answer to style j's command on state s parsed; ``features`` names the
    F columns (``FEATURES`` unless another test, e.g. the closed loop's style order, brings its
    own with their tolerances in ``tol``). Returns ``features``
    ({f: cases, agree, cases_answered, rate, rate_answered, effect_size}), ``pairs`` ({"j–k":
    the same pooled over features}), ``pooled`` (all cases; ``effect_size`` the mean of the
    features' slopes), ``tolerance``."""
    pred_f = np.asarray(pred_f, dtype=np.float64)
    gt_f = np.asarray(gt_f, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    tol_arr = _tol_array(tol, features)
    dg = _pair_differences(gt_f)
    dp = _pair_differences(np.where(valid[..., None], pred_f, np.nan))
    pairs = style_pairs(gt_f.shape[1])
    both = np.stack([valid[:, j] & valid[:, k] for j, k in pairs], axis=1)[..., None]
    both = np.broadcast_to(both, dg.shape)
    with np.errstate(invalid="ignore"):
        cases = np.isfinite(dg) & (np.abs(dg) > tol_arr)
        same_sign = cases & both & (np.sign(dp) == np.sign(dg))
        agree = same_sign & (np.abs(dp) > MARGIN * tol_arr)
    slope_ok = cases & both & np.isfinite(dp)
    feats: dict[str, Any] = {}
    slopes = []
    for i, name in enumerate(features):
        block = case_summary(cases[..., i], agree[..., i], both[..., i])
        m = slope_ok[..., i]
        block["effect_size"] = _slope(dp[..., i][m], dg[..., i][m])
        feats[name] = block
        if np.isfinite(block["effect_size"]):
            slopes.append(block["effect_size"])
    pooled = case_summary(cases, agree, both)
    pooled["effect_size"] = float(np.mean(slopes)) if slopes else float("nan")
    n_cases = int(cases.sum())
    pooled["rate_any_difference"] = int(same_sign.sum()) / n_cases if n_cases else float("nan")
    return {
        "features": feats,
        "pairs": {
            pair_name(j, k, styles): case_summary(cases[:, p], agree[:, p], both[:, p])
            for p, (j, k) in enumerate(pairs)
        },
        "pooled": pooled,
        "tolerance": {f: float(t) for f, t in zip(features, tol_arr, strict=True)},
        "margin": MARGIN,
    }


def future_identification(
    pred: np.ndarray,
    gt: np.ndarray,
    valid: np.ndarray,
    asked: np.ndarray,
    tol: float = DISTINCT_ADE_M,
) -> dict[str, Any]:
    """Share of asked queries whose answer is nearest to the requested style's future among the
    futures that differ from it by ≥ ``tol`` m ADE (module docstring)."""
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    asked = np.asarray(asked, dtype=bool)
    gt_ade = pairwise_ade(gt)  # (S, K, K), NaN where a future is missing
    d = pred[:, :, None, :, :2] - gt[:, None, :, :, :2]
    to_gt = np.sqrt((d * d).sum(axis=-1)).mean(axis=-1)  # (S, K_asked, K_future)
    k = gt.shape[1]
    with np.errstate(invalid="ignore"):
        rival = np.isfinite(gt_ade) & (gt_ade >= tol) & ~np.eye(k, dtype=bool)
        counted = asked & rival.any(axis=-1)
        own = to_gt[:, np.arange(k), np.arange(k)]
        nearest_rival = np.where(rival, to_gt, np.inf).min(axis=-1)
        hit = counted & valid & (own < nearest_rival)
    n, h = int(counted.sum()), int(hit.sum())
    per_style = {}
    for i, s in enumerate(STYLES[:k]):
        ni = int(counted[:, i].sum())
        per_style[s] = {
            "queries": ni,
            "identified": int(hit[:, i].sum()),
            "rate": int(hit[:, i].sum()) / ni if ni else float("nan"),
        }
    return {
        "queries": n,
        "identified": h,
        "rate": h / n if n else float("nan"),
        "per_style": per_style,
        "tolerance_m": float(tol),
    }


def response_metrics(
    pred: np.ndarray,
    gt: np.ndarray,
    valid: np.ndarray,
    asked: np.ndarray,
    agents: Sequence[Sequence[Mapping[str, Any]]],
    tol: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """``command_response`` (with effect sizes) and ``future_identification`` of answers
    (S, K, T, 5) to every style's command on S states."""
    valid = np.asarray(valid, dtype=bool) & np.asarray(asked, dtype=bool)
    gt_f = response_features(gt, agents)
    pred_f = response_features(np.where(valid[..., None, None], pred, np.nan), agents)
    out = command_response(pred_f, gt_f, valid, tol)
    out["identification"] = future_identification(pred, gt, valid, asked)
    return out


def reference_answers(
    gt: np.ndarray, asked: np.ndarray, state_style: np.ndarray
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{"oracle": (pred, valid), "rollout_style": (pred, valid)}``: the requested style's own
    future, and the future of the style that produced the state whatever is asked."""
    gt = np.asarray(gt, dtype=np.float64)
    asked = np.asarray(asked, dtype=bool)
    rows = np.arange(gt.shape[0])
    own = gt[rows, np.asarray(state_style, dtype=np.int64)]  # (S, T, 5)
    rollout = np.broadcast_to(own[:, None], gt.shape).copy()
    return {"oracle": (gt.copy(), asked.copy()), "rollout_style": (rollout, asked.copy())}
