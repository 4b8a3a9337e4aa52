"""The one kinematic extrapolation: the paper's equation, on numpy and torch alike."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stylevla.kinematics import consistency_errors, extrapolate_positions, headway_zone


def test_extrapolation_is_the_papers_equation():
    x, y = extrapolate_positions(1.0, 2.0, 4.0, 2.0, math.pi / 2, dt=0.5)
    # x + v cos θ Δt + ½ a cos θ Δt², y + v sin θ Δt + ½ a sin θ Δt²
    assert x == pytest.approx(1.0) and y == pytest.approx(2.0 + 4.0 * 0.5 + 0.5 * 2.0 * 0.25)


def test_consistent_trajectory_has_zero_error_and_an_offset_shows():
    v, a, dt = 8.0, 1.0, 0.5
    t = np.arange(1, 7) * dt
    states = np.stack(
        [v * t + 0.5 * a * t**2, np.zeros(6), v + a * t, np.full(6, a), np.zeros(6)], axis=-1
    )
    initial = np.array([0.0, 0.0, v, a, 0.0])
    assert np.allclose(consistency_errors(states, initial), 0.0)
    shifted = states.copy()
    shifted[3, 1] += 0.3
    err = consistency_errors(shifted, initial)
    assert err.shape == (6,) and err[3] == pytest.approx(0.3) and err[4] > 0


def test_torch_gives_the_same_numbers():
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    states = rng.normal(size=(3, 4, 6, 5))
    initial = rng.normal(size=(3, 4, 5))
    ref = consistency_errors(states, initial)
    out = consistency_errors(torch.tensor(states), torch.tensor(initial))
    assert np.allclose(out.numpy(), ref)


# --------------------------------------------------------------------------- one convention
def test_wrap_angle_is_one_convention_for_numpy_floats_and_torch():
    import math

    import torch

    from stylevla.kinematics import wrap_angle

    angles = np.array([-3 * np.pi, -np.pi, -np.pi + 1e-9, 0.0, 1e-7, np.pi, 3 * np.pi, 7.0])
    want = np.array([np.pi, np.pi, -np.pi + 1e-9, 0.0, 1e-7, np.pi, np.pi, 7.0 - 2 * np.pi])
    np.testing.assert_allclose(wrap_angle(angles), want, atol=1e-12)
    assert all(
        math.isclose(wrap_angle(float(a)), w, abs_tol=1e-12)
        for a, w in zip(angles, want, strict=True)
    )
    got = wrap_angle(torch.tensor(angles, dtype=torch.float64))
    np.testing.assert_allclose(got.numpy(), want, atol=1e-12)
    small = wrap_angle(torch.tensor([1e-6], dtype=torch.float32))  # float32 keeps precision
    assert abs(float(small[0]) - 1e-6) < 1e-12


def test_ctrv_arc_is_the_same_in_numpy_and_torch_and_a_line_without_turning():
    import torch

    from stylevla.kinematics import ctrv_arc

    t = np.arange(1, 7) * 0.5
    for w in (0.0, 1e-6, 0.3, -0.8):
        x, y, h = ctrv_arc(np.full(6, 8.0), np.full(6, w), t)
        tx, ty, th = ctrv_arc(torch.full((6,), 8.0), torch.full((6,), w), torch.tensor(t))
        np.testing.assert_allclose([tx.numpy(), ty.numpy(), th.numpy()], [x, y, h], atol=1e-5)
    x, y, h = ctrv_arc(np.full(6, 8.0), np.zeros(6), t)
    np.testing.assert_allclose(x, 8.0 * t) and np.testing.assert_allclose(y, 0.0)


def test_headway_zone_grows_from_nothing_to_the_whole_headway_the_same_in_numpy_and_torch():
    import torch

    t = 0.5 * np.arange(1, 7)
    zone = headway_zone(-8.0, 1.5, t, 3.0)  # the speed's sign does not matter
    np.testing.assert_allclose(zone, 8.0 * 1.5 * t / 3.0)
    assert zone[-1] == pytest.approx(12.0)
    assert headway_zone(8.0, 0.0, t, 3.0).tolist() == [0.0] * 6
    zt = headway_zone(torch.tensor([[-8.0]], dtype=torch.float64), 1.5, torch.from_numpy(t), 3.0)
    np.testing.assert_allclose(zt.numpy()[0], zone)
