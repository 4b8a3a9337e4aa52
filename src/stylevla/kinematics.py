"""Kinematics written once for the whole project: the paper's extrapolation, angle wrapping and
the motion models.

- The paper's discrete kinematic extrapolation (eq. kine_pred),
  ``x_{t+1} = x_t + v_t cos(θ_t) Δt + ½ a_t cos(θ_t) Δt²`` (and the same with sin for y):
  ``extrapolate_positions`` / ``consistency_errors``, called by the PIKC loss, the KCE metric and
  the planner's consistency checks.
- ``wrap_angle``: every heading difference and every stored heading is wrapped to (−π, π], the
  convention of shared/DESIGN.md (π stays π, −π becomes π).
- Motion models on a current ego state ``[x, y, v, a, heading]``: constant velocity, constant
  acceleration (stopping at v = 0 instead of reversing), CTRA (constant turn rate and
  acceleration, integrated in small midpoint steps, stopping at v = 0) and the closed-form CTRV
  arc (constant speed and turn rate); ``fit_yaw_rates`` is the least-squares turn rate of a
  history. The physics baselines, the compact model's motion prior and the agents' propagation
  in the style metrics all call these.

Functions work on numpy arrays and, where noted, on torch tensors alike (the array's own
library is used), so one formula serves the metrics and the losses.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from stylevla.constants import FUTURE_DT  # the 2 Hz step (Δt of the paper's equation)

#: Integration steps per ``FUTURE_DT`` of the CTRA model.
CTRA_SUBSTEPS = 50


def _is_numpy(arr: Any) -> bool:
    return isinstance(arr, np.ndarray) or np.isscalar(arr)


def _trig(arr: Any):
    """cos/sin of the array's own library (numpy or torch), so one formula serves both."""
    if _is_numpy(arr):
        return np.cos, np.sin
    return type(arr).cos, type(arr).sin


# --------------------------------------------------------------------------- angles
def wrap_angle(angle: Any) -> Any:
    """``angle`` wrapped to (−π, π] (π stays π, −π becomes π); numpy arrays, Python floats or
    torch tensors (computed in float64 and returned in the tensor's dtype, so float32 keeps its
    precision near 0 and every library gives the same value)."""
    if isinstance(angle, float | int):
        return math.pi - (math.pi - angle) % (2.0 * math.pi)
    if _is_numpy(angle):
        return np.pi - np.mod(np.pi - np.asarray(angle, dtype=np.float64), 2.0 * np.pi)
    import torch

    wrapped = math.pi - torch.remainder(math.pi - angle.to(torch.float64), 2.0 * math.pi)
    return wrapped.to(angle.dtype)


# --------------------------------------------------------------------------- the paper's equation
def extrapolate_positions(
    x: Any, y: Any, v: Any, a: Any, heading: Any, dt: float = FUTURE_DT
) -> tuple[Any, Any]:
    """Next positions predicted from states ``(x, y, v, a, heading)`` (any matching shapes)."""
    cos, sin = _trig(heading)
    c, s = cos(heading), sin(heading)
    step = v * dt + 0.5 * a * dt * dt
    return x + step * c, y + step * s


def consistency_errors(states: Any, initial: Any | None = None, dt: float = FUTURE_DT) -> Any:
    """Distance between each position and the one extrapolated from the previous state.

    ``states``: (..., T, 5) as ``[x, y, v, a, heading]``. With ``initial`` (..., 5), the current
    state, the first predicted position is checked against it too, giving (..., T) errors;
    without, (..., T-1). Used by the KCE metric (distance) and PIKC loss (its square).
    """
    if initial is not None:
        if isinstance(states, np.ndarray):
            states = np.concatenate([np.asarray(initial)[..., None, :], states], axis=-2)
        else:  # torch, imported only when a tensor is passed
            import torch

            states = torch.cat([initial.unsqueeze(-2), states], dim=-2)
    prev = states[..., :-1, :]
    nxt = states[..., 1:, :]
    px, py = extrapolate_positions(
        prev[..., 0], prev[..., 1], prev[..., 2], prev[..., 3], prev[..., 4], dt
    )
    dx = nxt[..., 0] - px
    dy = nxt[..., 1] - py
    return (dx * dx + dy * dy) ** 0.5


# --------------------------------------------------------------------------- turn rate
def fit_yaw_rates(t: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Least-squares slopes (N,) of unwrapped headings (N, K) over times (N, K), in rad/s.

    NaN entries are left out of a row's fit; a row with fewer than two finite (t, heading)
    pairs, or no spread in t, gets 0. Vectorised over rows so a batch of histories is fitted in
    one call; ``fit_yaw_rate`` is the one-history form.
    """
    t = np.atleast_2d(np.asarray(t, dtype=np.float64))
    h = np.atleast_2d(np.asarray(heading, dtype=np.float64))
    ok = np.isfinite(t) & np.isfinite(h)
    if ok.all():
        hh = np.unwrap(h, axis=1)
    else:
        # unwrap over each row's finite headings only: a missing entry repeats the previous
        # finite one (leading ones the first), which adds no jump and is then left out of the fit
        idx = np.maximum.accumulate(np.where(ok, np.arange(h.shape[1]), -1), axis=1)
        idx = np.where(idx < 0, np.argmax(ok, axis=1)[:, None], idx)
        hh = np.unwrap(np.take_along_axis(np.where(ok, h, 0.0), idx, axis=1), axis=1)
    n = ok.sum(axis=1)
    safe_n = np.maximum(n, 1)[:, None]
    t0, h0 = np.where(ok, t, 0.0), np.where(ok, hh, 0.0)
    tc = np.where(ok, t0 - t0.sum(axis=1, keepdims=True) / safe_n, 0.0)
    hc = np.where(ok, h0 - h0.sum(axis=1, keepdims=True) / safe_n, 0.0)
    den = (tc * tc).sum(axis=1)
    good = (n >= 2) & (den > 0)
    return np.where(good, (tc * hc).sum(axis=1) / np.where(good, den, 1.0), 0.0)


def fit_yaw_rate(t: np.ndarray, heading: np.ndarray) -> float:
    """``fit_yaw_rates`` of one history: the slope of its unwrapped headings over t (rad/s)."""
    return float(fit_yaw_rates(np.asarray(t)[None], np.asarray(heading)[None])[0])


# --------------------------------------------------------------------------- motion models
def _check_steps(steps: int) -> int:
    if steps < 1:
        raise ValueError(f"a rollout needs at least one step, got {steps}")
    return int(steps)


def constant_velocity_positions(x: Any, y: Any, v: Any, heading: Any, t: Any) -> tuple[Any, Any]:
    """Positions at times ``t`` of objects moving straight at constant speed (broadcasting)."""
    cos, sin = _trig(heading)
    return x + v * cos(heading) * t, y + v * sin(heading) * t


def headway_zone(v: Any, headway_s: float, t: Any, horizon: float) -> Any:
    """Length [m] of the headway zone behind a road user moving at ``v`` at times ``t`` of a
    prediction over ``horizon`` [s]: ``|v| * headway_s * t / horizon`` (broadcasting) —
    nothing at the start, the whole headway at the horizon's end. The one formula of the
    planner's constant-velocity prediction (``planner.collision``) and the compact model's
    clearance term (``compact.clearance``), so the term asks for the gap the labels keep."""
    return abs(v) * headway_s * (t / horizon)


def constant_velocity(state: np.ndarray, steps: int, dt: float = FUTURE_DT) -> np.ndarray:
    """(T, 5) ``[x, y, v, a, heading]`` from ``state``: the current speed kept along the
    heading (a = 0)."""
    x, y, v, _, h = (float(c) for c in state)
    rows = []
    for _ in range(_check_steps(steps)):
        x, y = extrapolate_positions(x, y, v, 0.0, h, dt)
        rows.append([x, y, v, 0.0, h])
    return np.array(rows, dtype=np.float64)


def constant_acceleration(state: np.ndarray, steps: int, dt: float = FUTURE_DT) -> np.ndarray:
    """(T, 5) from ``state``: the current acceleration along the heading (the paper's equation
    chained), stopping at v = 0 instead of reversing (a = 0 from then on)."""
    x, y, v, a, h = (float(c) for c in state)
    rows = []
    for _ in range(_check_steps(steps)):
        if v + a * dt >= 0.0:
            x, y = extrapolate_positions(x, y, v, a, h, dt)
            v = v + a * dt
        else:  # it stops within this step: travel v²/(2|a|), then stand
            d = v * v / (2.0 * -a) if a < 0 else 0.0
            x, y = x + d * math.cos(h), y + d * math.sin(h)
            v, a = 0.0, 0.0
        rows.append([x, y, v, a, h])
    return np.array(rows, dtype=np.float64)


def ctra(
    state: np.ndarray,
    yaw_rate: float,
    steps: int,
    dt: float = FUTURE_DT,
    substeps: int = CTRA_SUBSTEPS,
) -> np.ndarray:
    """(T, 5) from ``state``: constant turn rate ``yaw_rate`` and acceleration, integrated with
    ``substeps`` midpoint steps per ``dt``; stops at v = 0 (turning stops too). Headings are
    wrapped (``wrap_angle``)."""
    x, y, v, a, h = (float(c) for c in state)
    omega = float(yaw_rate)
    sub = dt / substeps
    rows = []
    for _ in range(_check_steps(steps)):
        for _ in range(substeps):
            if v <= 0.0 and a <= 0.0:
                v, a = 0.0, 0.0
                break
            step = sub
            if v + a * sub < 0.0:  # stops inside this substep
                step = v / -a
            hm = h + 0.5 * omega * step
            d = v * step + 0.5 * a * step * step
            x, y = x + d * math.cos(hm), y + d * math.sin(hm)
            v, h = v + a * step, h + omega * step
            if step < sub:
                v, a = 0.0, 0.0
        rows.append([x, y, v, a, wrap_angle(h)])
    return np.array(rows, dtype=np.float64)


def ctrv_arc(speed: Any, yaw_rate: Any, t: Any) -> tuple[Any, Any, Any]:
    """``(x, y, heading)`` at times ``t`` of the constant speed and turn rate arc from the
    origin heading along x (ego frame): x = v sin(ωt)/ω, y = v (1 − cos ωt)/ω, heading ωt
    wrapped (a straight line as ω → 0). Broadcasting; numpy or torch (differentiable, traceable)."""
    cos, sin = _trig(t)
    if _is_numpy(t):
        where, ones_like, absolute = np.where, np.ones_like, np.abs
    else:
        import torch

        where, ones_like, absolute = torch.where, torch.ones_like, torch.abs
    wt = yaw_rate * t
    small = absolute(yaw_rate) < 1e-4
    safe_w = where(small, ones_like(yaw_rate), yaw_rate)
    x = where(small, speed * t, speed * sin(wt) / safe_w)
    y = where(small, 0.5 * speed * yaw_rate * t * t, speed * (1.0 - cos(wt)) / safe_w)
    return x, y, wrap_angle(wt)
