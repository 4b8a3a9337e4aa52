"""Ambiguous samples: states in which the requested style's future is that of every other style.

Design: the paper's Stage 2 filter is meant to drop "ambiguous samples in which kinematics do not
clearly reflect the assigned style"; its conformance score (``conformance``) cannot do that
alone: it keeps what is typical of a style, and the typical state is one where all five styles
cruise alike. Every instance carries every style's planner choice from its very state
(``style_futures``), so ambiguity is measured directly: an instance of style k is *ambiguous*
when, for every other style j with a choice, ADE(future_k, future_j) on (x, y) is below
``AMBIGUITY_ADE_M``. Then the command makes no difference to the target, and a sample teaches
nothing about the words. The same tolerance decides which other styles' futures "differ" enough
to become counterfactual training samples (``export``) and which evaluation states are
"distinct" (``eval.counterfactual``): one number for all three.

0.3 m ADE over 3 s is about the spread of one velocity step of the planner's sampling grid held
for a second, and five times the answers' rounding (2 decimals); below it two futures are the
same manoeuvre.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

#: Two styles' futures from one state "differ" when their ADE (m, on x and y) is at least this.
AMBIGUITY_ADE_M = 0.3


def future_ade(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]]) -> float:
    """ADE on (x, y) of two futures with rows ``[t, x, y, ...]`` (the instance layout); NaN when
    their lengths differ or either is empty."""
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if pa.ndim != 2 or pa.shape != pb.shape or not len(pa) or pa.shape[1] < 3:
        return float("nan")
    return float(np.mean(np.hypot(*(pa[:, 1:3] - pb[:, 1:3]).T)))


def ambiguous_mask(gaps: np.ndarray, tol: float = AMBIGUITY_ADE_M) -> np.ndarray:
    """Row-wise ``is_ambiguous`` of an (N, K) array of gaps (NaN: no such style's future)."""
    gaps = np.asarray(gaps, dtype=float)
    if gaps.ndim != 2 or not gaps.size:
        return np.zeros(len(gaps), dtype=bool)
    known = np.isfinite(gaps)
    worst = np.where(known, gaps, -np.inf).max(axis=1, initial=-np.inf)
    return known.any(axis=1) & (worst < tol)


def is_ambiguous(gaps: Mapping[str, float | None], tol: float = AMBIGUITY_ADE_M) -> bool:
    """Whether every known gap (ADE to another style's future) is below ``tol``; an instance
    with no other style's future is not ambiguous (nothing shows that the command is idle)."""
    row = [np.nan if g is None else float(g) for g in gaps.values()]
    return bool(ambiguous_mask(np.array([row]), tol)[0]) if row else False
