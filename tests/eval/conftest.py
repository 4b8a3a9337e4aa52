"""A small worked example shared by the metric and score tests (values derived by hand)."""

from __future__ import annotations

import math

import numpy as np

from ..export.conftest import export_data  # noqa: F401  (the export tests' dataset, shared)

DT = 0.5
CURRENT = np.array([0.0, 0.0, 2.0, 0.0, 0.0])  # ego frame: x = y = heading = 0, v0 = 2, a0 = 0
H = math.pi - 0.05  # a ground-truth heading just below +π; the prediction is just above −π


def worked_example() -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(pred, gt, valid, expected) for 4 samples of T = 2 states.

    0: perfect and kinematically consistent (x: 0 → 1 → 2 at v = 2).
    1: off to the left, wrong speeds, heading across ±π (true difference 0.1 rad).
    2: accelerating, consistent first step, 0.3 m lateral jump at the second.
    3: not generated (pred is NaN).
    """
    gt = np.array(
        [
            [[1.0, 0.0, 2.0, 0.0, 0.0], [2.0, 0.0, 2.0, 0.0, 0.0]],
            [[1.0, 0.0, 2.0, 0.0, H], [2.0, 0.0, 2.0, 0.0, H]],
            [[1.0, 0.0, 2.0, 0.0, 0.0], [2.0, 0.0, 2.0, 0.0, 0.0]],
            [[1.0, 0.0, 2.0, 0.0, 0.0], [2.0, 0.0, 2.0, 0.0, 0.0]],
        ]
    )
    pred = np.array(
        [
            [[1.0, 0.0, 2.0, 0.0, 0.0], [2.0, 0.0, 2.0, 0.0, 0.0]],
            [[1.0, 0.6, 3.0, 0.0, -H], [2.0, 2.4, 1.0, 0.0, -H]],
            [[1.0, 0.0, 2.0, 2.0, 0.0], [2.25, 0.3, 2.0, 2.0, 0.0]],
            [[np.nan] * 5, [np.nan] * 5],
        ]
    )
    valid = np.array([True, True, True, False])

    # sample 1: step 1 predicted from the current state is (1, 0), the answer says (1, 0.6);
    # step 2 from ŝ_1 = (1, 0.6, v=3, a=0, θ=−π+0.05): (1 − 1.5 cos .05, 0.6 − 1.5 sin .05)
    kce1 = (
        0.6 + math.hypot(2.0 - (1 - 1.5 * math.cos(0.05)), 2.4 - (0.6 - 1.5 * math.sin(0.05)))
    ) / 2
    # sample 2: from ŝ_1 = (1, 0, v=2, a=2, θ=0): x = 1 + 2·0.5 + ½·2·0.25 = 2.25, y = 0
    d2 = math.hypot(0.25, 0.3)
    nan = math.nan
    expected = {
        "ade": np.array([0.0, (0.6 + 2.4) / 2, d2 / 2, nan]),
        "fde": np.array([0.0, 2.4, d2, nan]),
        "psr": np.array([1.0, 0.0, 1.0, nan]),
        "mr": np.array([0.0, 1.0, 0.0, nan]),
        "kce": np.array([0.0, kce1, 0.3 / 2, nan]),
        "mae_v": np.array([0.0, 1.0, 0.0, nan]),
        "mae_heading": np.array([0.0, 0.1, 0.0, nan]),
    }
    return pred, gt, valid, expected
