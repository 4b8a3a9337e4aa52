"""Tests of stylevla.dataset.ambiguity: one tolerance, one predicate for stats and export."""

from __future__ import annotations

import math

import numpy as np

from stylevla.dataset.ambiguity import AMBIGUITY_ADE_M, ambiguous_mask, future_ade, is_ambiguous


def _future(dx: float = 0.0, dy: float = 0.0, n: int = 6) -> list[list[float]]:
    t = np.arange(1, n + 1) * 0.5
    return [[ti, 8.0 * ti + dx, dy, 8.0, 0.0, 0.0] for ti in t]


def test_future_ade_is_the_mean_distance_on_x_and_y():
    assert future_ade(_future(), _future(dx=3.0, dy=4.0)) == 5.0
    assert future_ade(_future(), _future()) == 0.0
    assert math.isnan(future_ade(_future(), _future(n=5)))  # another horizon: not comparable
    assert math.isnan(future_ade([], []))


def test_ambiguous_only_when_every_known_gap_is_below_the_tolerance():
    tol = AMBIGUITY_ADE_M
    assert is_ambiguous({"comfort": 0.0, "sporty": tol - 1e-9, "safety": None})
    assert not is_ambiguous({"comfort": 0.0, "sporty": tol})  # one style differs: the words matter
    assert not is_ambiguous({"comfort": None, "sporty": None})  # nothing known: not ambiguous
    assert not is_ambiguous({})
    assert is_ambiguous({"comfort": 0.5}, tol=1.0)


def test_mask_agrees_with_the_predicate_row_by_row():
    gaps = np.array(
        [[0.1, 0.2, np.nan], [0.1, 0.4, 0.0], [np.nan, np.nan, np.nan], [0.0, 0.0, 0.0]]
    )
    mask = ambiguous_mask(gaps)
    expected = [is_ambiguous(dict(zip("abc", row, strict=True))) for row in gaps]
    assert mask.tolist() == expected == [True, False, False, True]
    assert ambiguous_mask(np.zeros((0, 4))).shape == (0,)
