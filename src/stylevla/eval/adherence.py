"""Style adherence of predicted trajectories — beyond the paper, whose score never checks style.

Design: pure numpy functions over arrays of states ``(N, T, 5)`` ``[x, y, v, a, heading]`` with a
validity mask, the same conventions as ``metrics``. Three views of "did the model drive in the
requested style":

1. **Conformance** — the six Stage-2 features (``trajectory_features``) of each prediction under
   the *requested* style's MCD Gaussian (``EXPORT_DIR/style_filters.json``), ``S ∈ [0, 100]``,
   adherent when ``S > threshold`` (80, as the dataset's filter).
2. **Nearest style** — the style whose Gaussian is nearest in Mahalanobis distance; accuracy and
   a confusion matrix (rows requested, columns assigned).
3. **Factual contrast on identical scenes** — every export sample carries all styles' planner choices
   from its own state (``meta.style_futures``); for the requested style k and each other style j
   whose ground truth differs from k's on a feature f (RMS jerk, mean speed, minimum distance to
   the agents propagated at constant velocity), the prediction *agrees* when
   ``sign(f(pred) − f(gt_j)) == sign(f(gt_k) − f(gt_j))``: it sits on k's side of j. Each state
   is asked only for k, the style that produced it, so continuing the history already lands on
   k's side (a constant-velocity extrapolation scores 88–100 % on our exports): this is not a
   test of the command. That is ``command_response`` on counterfactual queries.

Featurisation: a model answer has only the 2 Hz states, so predictions are featurised at 2 Hz
(``dt = 0.5`` s, jerk from the 2 Hz accelerations), and so were the training-split ground
truths the filters were fitted on (``export.llava._write_style_filters``); featurising the
prediction any other way would compare different quantities. The ground truth of the evaluated
samples run through the same functions is the ceiling a model can reach.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from stylevla.dataset.conformance import StyleFilter, conformance_score, mahalanobis_sq
from stylevla.dataset.features import trajectory_features
from stylevla.dataset.instance import CONFORMANCE_THRESHOLD
from stylevla.eval.command_response import FEATURES as RESPONSE_FEATURES
from stylevla.eval.command_response import case_summary, trajectory_response_features
from stylevla.kinematics import FUTURE_DT
from stylevla.styles import STYLES

#: Features of the contrast test, in report order.
CONTRAST_FEATURES: tuple[str, ...] = ("rms_jerk", "mean_velocity", "min_distance")
#: A ground-truth pair counts only where |f(gt_k) − f(gt_j)| exceeds this (m/s³, m/s, m): below
#: it the planner's two choices are the same on that feature and there is no order to follow.
CONTRAST_TOL: dict[str, float] = {"rms_jerk": 0.05, "mean_velocity": 0.05, "min_distance": 0.1}


# --------------------------------------------------------------------------- features
def prediction_features(
    states: np.ndarray, valid: np.ndarray | None = None, dt: float = FUTURE_DT
) -> np.ndarray:
    """Stage-2 features (N, 6) of trajectories (N, T, 5), from their 2 Hz ``v`` and ``a``.

    Rows where ``valid`` is false (or the states are non-finite) are NaN, which every scorer
    below treats as "no trajectory".
    """
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 3 or states.shape[-1] != 5:
        raise ValueError(f"states must be (N, T, 5), got {states.shape}")
    with np.errstate(invalid="ignore"):
        feats = trajectory_features(states[..., 2], states[..., 3], dt)
    if valid is not None:
        feats[~np.asarray(valid, dtype=bool)] = np.nan
    return feats


def _style_order(filters: Mapping[str, StyleFilter]) -> list[str]:
    return [s for s in STYLES if s in filters] + sorted(s for s in filters if s not in STYLES)


# --------------------------------------------------------------------------- conformance
def requested_conformance(
    features: np.ndarray, requested: Sequence[str], filters: Mapping[str, StyleFilter]
) -> np.ndarray:
    """Conformance S (N,) of each feature row under its requested style's Gaussian.

    NaN where the row is NaN (nothing generated) or the style has no filter; a generated row
    with non-finite features scores 0 (as in the dataset filter).
    """
    features = np.atleast_2d(np.asarray(features, dtype=np.float64))
    requested = np.asarray(list(requested), dtype=object)
    out = np.full(len(features), np.nan)
    missing = np.all(np.isnan(features), axis=1)
    for style in set(requested.tolist()):
        if style not in filters:
            continue
        mask = (requested == style) & ~missing
        if mask.any():
            out[mask] = conformance_score(features[mask], filters[style])
    return out


def distance_matrix(features: np.ndarray, filters: Mapping[str, StyleFilter]) -> np.ndarray:
    """Squared Mahalanobis distance (N, K) of each row to each style's Gaussian (``STYLES``
    order, then others); ``inf`` for non-finite rows."""
    features = np.atleast_2d(np.asarray(features, dtype=np.float64))
    order = _style_order(filters)
    if not order:
        return np.full((len(features), 0), np.inf)
    return np.stack([mahalanobis_sq(features, filters[s]) for s in order], axis=1)


def nearest_style(
    features: np.ndarray, filters: Mapping[str, StyleFilter]
) -> tuple[list[str], np.ndarray]:
    """``(styles, assigned)``: the style order and, per row, the index of the nearest style by
    Mahalanobis distance (-1 for rows with no finite distance)."""
    order = _style_order(filters)
    d2 = distance_matrix(features, filters)
    assigned = np.full(len(d2), -1, dtype=np.int64)
    if d2.shape[1]:
        ok = np.isfinite(d2).any(axis=1)
        assigned[ok] = np.argmin(d2[ok], axis=1)
    return order, assigned


def confusion_matrix(
    requested: Sequence[str], assigned: np.ndarray, styles: Sequence[str]
) -> np.ndarray:
    """(K, K) counts, rows the requested style, columns the assigned one (``styles`` order).
    Rows with an unknown requested style or no assignment (-1) are left out."""
    index = {s: i for i, s in enumerate(styles)}
    out = np.zeros((len(styles), len(styles)), dtype=np.int64)
    for req, got in zip(requested, np.asarray(assigned), strict=True):
        if req in index and got >= 0:
            out[index[req], int(got)] += 1
    return out


def _nanmean(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=np.float64)
    x = x[~np.isnan(x)]
    return float(x.mean()) if x.size else float("nan")


def style_adherence(
    states: np.ndarray,
    valid: np.ndarray,
    requested: Sequence[str],
    filters: Mapping[str, StyleFilter],
    threshold: float = CONFORMANCE_THRESHOLD,
) -> dict[str, Any]:
    """Conformance and nearest-style numbers of trajectories (N, T, 5) asked for ``requested``.

    Returns ``n_samples``, ``n_generated``; ``mean_conformance`` and ``adherent_rate`` (S >
    ``threshold``) over generated samples, ``adherent_rate_all`` over all samples (a failed
    generation is not adherent); ``nearest_accuracy`` over generated and ``nearest_accuracy_all``
    over all; ``styles``, ``confusion`` (K × K list, rows requested, columns assigned); and
    ``per_style`` with the same rates per requested style; plus per-sample ``conformance`` and
    ``assigned`` (style name or None) lists for the caller to keep.
    """
    requested = [str(r) for r in requested]
    valid = np.asarray(valid, dtype=bool)
    feats = prediction_features(states, valid)
    conf = requested_conformance(feats, requested, filters)
    styles, assigned = nearest_style(feats, filters)
    assigned[~valid] = -1
    req_idx = np.array([styles.index(r) if r in styles else -2 for r in requested])
    hit = (assigned == req_idx) & valid
    adherent = (conf > threshold) & valid

    def rates(mask: np.ndarray) -> dict[str, float]:
        gen = mask & valid
        n, n_gen = int(mask.sum()), int(gen.sum())
        return {
            "n": n,
            "n_generated": n_gen,
            "mean_conformance": _nanmean(conf[gen]) if n_gen else float("nan"),
            "adherent_rate": float(adherent[gen].mean()) if n_gen else float("nan"),
            "adherent_rate_all": float(adherent[mask].mean()) if n else float("nan"),
            "nearest_accuracy": float(hit[gen].mean()) if n_gen else float("nan"),
            "nearest_accuracy_all": float(hit[mask].mean()) if n else float("nan"),
        }

    everything = np.ones(len(valid), dtype=bool)
    total = rates(everything)
    req_arr = np.asarray(requested, dtype=object)
    return {
        "threshold": float(threshold),
        "n_samples": total.pop("n"),
        **total,
        "styles": list(styles),
        "confusion": confusion_matrix(requested, assigned, styles).tolist(),
        "per_style": {
            s: rates(req_arr == s) for s in _style_order({r: None for r in set(requested)})
        },
        "conformance": [None if np.isnan(c) else float(c) for c in conf],
        "assigned": [styles[a] if a >= 0 else None for a in assigned],
    }


# --------------------------------------------------------------------------- contrast
def min_obstacle_distance(
    states: np.ndarray, agents: Sequence[Mapping[str, Any]], dt: float = FUTURE_DT
) -> np.ndarray:
    """Smallest centre-to-centre distance (...) between trajectories (..., T, 5) and the agents
    moved at constant velocity over the same steps (ego frame); ``inf`` without agents."""
    return trajectory_response_features(states, agents, dt)[..., _RESPONSE_INDEX["min_distance"]]


#: Column of each contrast feature in ``command_response.FEATURES`` (one featuriser for both).
_RESPONSE_INDEX = {
    "rms_jerk": RESPONSE_FEATURES.index("rms_jerk"),
    "mean_velocity": RESPONSE_FEATURES.index("mean_speed"),
    "min_distance": RESPONSE_FEATURES.index("min_clearance"),
}


def contrast_features(
    states: np.ndarray, agents: Sequence[Mapping[str, Any]], dt: float = FUTURE_DT
) -> np.ndarray:
    """(..., 3) ``CONTRAST_FEATURES`` of trajectories (..., T, 5): RMS jerk from the 2 Hz
    accelerations, mean speed, and minimum distance to the agents (constant velocity)."""
    feats = trajectory_response_features(states, agents, dt)
    return feats[..., [_RESPONSE_INDEX[f] for f in CONTRAST_FEATURES]]


def style_contrast(
    pred_f: np.ndarray,
    gt_f: np.ndarray,
    requested: np.ndarray,
    valid: np.ndarray,
    tol: Sequence[float] | None = None,
    styles: Sequence[str] = STYLES,
) -> dict[str, Any]:
    """Agreement of predictions with the ground truth's ordering between styles from one state.

    - ``pred_f`` (N, F): contrast features of each prediction (anything where not ``valid``);
    - ``gt_f`` (N, K, F): the same features of every style's ground-truth future from the
      sample's own state (NaN where that style has no future);
    - ``requested`` (N,): index of the requested style k in ``styles``.

    A case is a (sample, other style j, feature) with finite ``gt_f`` for k and j and
    ``|f(gt_k) − f(gt_j)| > tol``; the prediction agrees when ``sign(f(pred) − f(gt_j)) ==
    sign(f(gt_k) − f(gt_j))``. Per feature and ``overall`` (pooled): ``cases`` (all samples —
    the ground truth agrees with itself in all of them, so it is the ceiling's count),
    ``cases_generated``, ``agree``, ``agreement`` = agree / cases_generated and
    ``agreement_all`` = agree / cases (a failed generation disagrees); plus ``per_style`` overall
    agreement by requested style.
    """
    pred_f = np.asarray(pred_f, dtype=np.float64)
    gt_f = np.asarray(gt_f, dtype=np.float64)
    n, k_styles, n_feat = gt_f.shape
    requested = np.asarray(requested, dtype=np.int64)
    valid = np.asarray(valid, dtype=bool)
    tol_arr = np.asarray(
        [CONTRAST_TOL[f] for f in CONTRAST_FEATURES] if tol is None else tol, dtype=np.float64
    )
    rows = np.arange(n)
    gt_k = gt_f[rows, requested]  # (N, F)
    with np.errstate(invalid="ignore"):
        diff_gt = gt_k[:, None, :] - gt_f  # (N, K, F)
        case = np.isfinite(diff_gt) & (np.abs(diff_gt) > tol_arr)
        case[rows, requested] = False
        agree = np.sign(pred_f[:, None, :] - gt_f) == np.sign(diff_gt)
    agree &= case & valid[:, None, None]
    gen_case = case & valid[:, None, None]

    def summary(c: np.ndarray, g: np.ndarray, a: np.ndarray) -> dict[str, float]:
        counts = case_summary(c, a, g)  # the command-response counting, under this test's names
        return {
            "cases": counts["cases"],
            "cases_generated": counts["cases_answered"],
            "agree": counts["agree"],
            "agreement": counts["rate_answered"],
            "agreement_all": counts["rate"],
        }

    names = list(CONTRAST_FEATURES) if n_feat == len(CONTRAST_FEATURES) else list(range(n_feat))
    out: dict[str, Any] = {
        "features": {
            str(name): summary(case[..., i], gen_case[..., i], agree[..., i])
            for i, name in enumerate(names)
        },
        "overall": summary(case, gen_case, agree),
        "tolerance": {str(name): float(t) for name, t in zip(names, tol_arr, strict=True)},
        "per_style": {},
    }
    for i, style in enumerate(styles[:k_styles]):
        m = requested == i
        if m.any():
            out["per_style"][style] = summary(case[m], gen_case[m], agree[m])
    return out


def scene_contrast(
    pred: np.ndarray,
    valid: np.ndarray,
    requested: Sequence[str],
    style_futures: Sequence[Mapping[str, Any]],
    agents: Sequence[Sequence[Mapping[str, Any]]],
    styles: Sequence[str] = STYLES,
    dt: float = FUTURE_DT,
) -> dict[str, Any]:
    """``style_contrast`` from export samples: predictions (N, T, 5), each sample's
    ``meta.style_futures`` ({style: T×5 or None}) and ``meta.agents``."""
    pred = np.asarray(pred, dtype=np.float64)
    n, steps = pred.shape[0], pred.shape[1]
    gt_f = np.full((n, len(styles), len(CONTRAST_FEATURES)), np.nan)
    pred_f = np.full((n, len(CONTRAST_FEATURES)), np.nan)
    for i in range(n):
        if valid[i]:
            pred_f[i] = contrast_features(pred[i], agents[i], dt)
        for j, s in enumerate(styles):
            fut = style_futures[i].get(s)
            if fut is None:
                continue
            arr = np.asarray(fut, dtype=np.float64)
            if arr.shape == (steps, 5):
                gt_f[i, j] = contrast_features(arr, agents[i], dt)
    req = np.array([list(styles).index(r) if r in styles else -1 for r in requested])
    keep = req >= 0
    return style_contrast(
        pred_f[keep], gt_f[keep], req[keep], np.asarray(valid)[keep], None, styles
    )
