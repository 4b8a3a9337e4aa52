"""What the ego follows for the next 0.5 s (a ``Plan``) and how it follows it (the trackers).

Design: a ``Plan`` is a trajectory in scenario coordinates with knots on the 0.1 s grid
(absolute time steps): a model's answer becomes the current state plus one knot every 0.5 s
(``Plan.from_answer``, the answer converted from the ego frame of the tick); the planner's own
0.1 s trajectory is kept whole (``Plan.from_trajectory``, with its accelerations and steering),
so the loop can reproduce ``build``'s rollout. Between the knots of an answer the plan is a
cubic Hermite curve: positions with each knot's velocity vector (v cos θ, v sin θ) as tangent,
speeds with its acceleration as slope, the heading along the curve and the steering angle of its
curvature — so an answer whose states agree with each other is followed smoothly, and one whose
states do not is still followed through every knot. A dense plan is interpolated linearly (it is
only sampled at its knots). Past its last knot a plan goes on at constant velocity along its
last heading (a plan the ego keeps following when later answers fail, ``loop``).

Trackers turn a plan into the next 0.1 s state:

- ``perfect``: the ego is where the plan is (its knots exactly; in between interpolated). The
  acceleration is the slope of the interpolated speed (a dense plan's own acceleration), the
  steering angle the one of the curve's curvature (``atan(L κ)``; a dense plan's own).
- ``bicycle``: a kinematic bicycle model on the rear axle (wheelbase and limits of the planner's
  ``VehicleParams``: |a| ≤ 11.5 m/s², above 7.32 m/s at most 11.5 · 7.32 / v, |δ| ≤ 1.066 rad,
  |δ̇| ≤ 0.4 rad/s, 0 ≤ v ≤ 50.8 m/s), integrated in 10 substeps per 0.1 s. Its controller:
  longitudinal, feed-forward of the plan's acceleration plus feedback on the speed and
  along-track position errors (``a = a_ref + K_V (v_ref − v) + K_S e_s``, critically damped at
  1 rad/s); lateral, the plan's own steering angle (its curvature) as feed-forward plus
  Stanley's feedback at the nearest point of the plan's path, ``δ = δ_ref + e_θ −
  atan(K_Y e_y / (v + 1 m/s))`` (heading error e_θ, cross-track error e_y, K_Y = 1 /s); the
  steering rate and angle limited as above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stylevla.constants import FUTURE_DT, STEP_DT
from stylevla.kinematics import wrap_angle
from stylevla.planner.frenet import VehicleParams
from stylevla.scenarios.load import EgoState

TRACKERS: tuple[str, ...] = ("perfect", "bicycle")
#: Knot spacing of an answer's plan, in 0.1 s steps (2 Hz).
ANSWER_STRIDE = round(FUTURE_DT / STEP_DT)
#: Speed below which the turn rate → steering conversion holds the angle (m/s).
_V_MIN_STEER = 0.1


@dataclass(frozen=True)
class Plan:
    """A trajectory to follow, in scenario coordinates (see the module docstring).

    ``steps``: (N,) increasing absolute time steps of the knots (0.1 s grid); ``x, y, v,
    heading``: (N,) the knot states (heading unwrapped along the knots); ``a``, ``steering``:
    (N,) for a dense plan (the planner's), ``None`` for an answer's, whose acceleration and
    steering follow from the interpolation."""

    steps: np.ndarray
    x: np.ndarray
    y: np.ndarray
    v: np.ndarray
    heading: np.ndarray
    a: np.ndarray | None = None
    steering: np.ndarray | None = None
    source: str = "answer"
    #: an answer plan's knot accelerations (the answer's ``a``; the current state's first)
    knot_a: np.ndarray | None = None

    @staticmethod
    def from_answer(states: np.ndarray, state: EgoState) -> Plan:
        """The plan of answer ``states`` (T, 5) ``[x, y, v, a, heading]`` in the ego frame of
        ``state`` (one state every 0.5 s), starting at ``state``."""
        s = np.asarray(states, dtype=np.float64)
        c, sn = math.cos(state.heading), math.sin(state.heading)
        x = state.x + c * s[:, 0] - sn * s[:, 1]
        y = state.y + sn * s[:, 0] + c * s[:, 1]
        heading = np.unwrap(np.concatenate([[state.heading], state.heading + s[:, 4]]))
        steps = state.time_step + ANSWER_STRIDE * np.arange(len(s) + 1)
        return Plan(
            steps=steps,
            x=np.concatenate([[state.x], x]),
            y=np.concatenate([[state.y], y]),
            v=np.maximum(np.concatenate([[state.v], s[:, 2]]), 0.0),
            heading=heading,
            knot_a=np.concatenate([[state.a], s[:, 3]]),
        )

    @staticmethod
    def from_trajectory(traj, state: EgoState) -> Plan:
        """A dense plan from a planner ``Trajectory`` (0.1 s states from ``state``)."""
        n = len(traj.x)
        wheelbase = VehicleParams().wheelbase
        return Plan(
            steps=state.time_step + np.arange(n),
            x=np.asarray(traj.x, dtype=np.float64),
            y=np.asarray(traj.y, dtype=np.float64),
            v=np.asarray(traj.v, dtype=np.float64),
            heading=np.unwrap(np.asarray(traj.heading, dtype=np.float64)),
            a=np.asarray(traj.a, dtype=np.float64),
            steering=np.arctan(np.asarray(traj.kappa, dtype=np.float64) * wheelbase),
            source="planner",
        )

    @staticmethod
    def hold(state: EgoState) -> Plan:
        """Constant velocity along the current heading from ``state`` (before any answer)."""
        return Plan(
            steps=np.array([state.time_step]),
            x=np.array([state.x]),
            y=np.array([state.y]),
            v=np.array([max(state.v, 0.0)]),
            heading=np.array([state.heading]),
            source="hold",
        )

    # ------------------------------------------------------------------ sampling
    def sample(self, steps: np.ndarray) -> dict[str, np.ndarray]:
        """x, y, v, heading (unwrapped), a, steering at absolute ``steps`` (floats allowed)."""
        t = np.asarray(steps, dtype=np.float64)
        k = self.steps.astype(np.float64)
        last = k[-1]
        inside = np.minimum(t, last)
        if (self.a is not None and self.steering is not None) or len(k) < 2:
            out = self._linear(inside)
        else:
            out = self._hermite(inside)
        beyond = np.maximum(t - last, 0.0) * STEP_DT  # constant velocity past the last knot
        out["x"] = out["x"] + beyond * self.v[-1] * math.cos(self.heading[-1])
        out["y"] = out["y"] + beyond * self.v[-1] * math.sin(self.heading[-1])
        outside = t > last
        out["a"] = np.where(outside, 0.0, out["a"])
        out["steering"] = np.where(outside, 0.0, out["steering"])
        return out

    def _linear(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """A dense plan (or a single knot): every field interpolated linearly."""
        k = self.steps.astype(np.float64)
        zeros = np.zeros(len(self.steps))
        a = self.a if self.a is not None else zeros
        steering = self.steering if self.steering is not None else zeros
        return {
            "x": np.interp(t, k, self.x),
            "y": np.interp(t, k, self.y),
            "v": np.interp(t, k, self.v),
            "heading": np.interp(t, k, self.heading),
            "a": np.interp(t, k, a),
            "steering": np.interp(t, k, steering),
        }

    def _hermite(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """An answer's plan: cubic Hermite segments between the knots — positions with the
        knots' velocity vectors as tangents, speeds with their accelerations as slopes — the
        heading along the curve (the knots' own where it stands still), the steering angle of
        its curvature."""
        k = self.steps.astype(np.float64)
        i = np.clip(np.searchsorted(k, t, side="right") - 1, 0, len(k) - 2)
        dur = (k[i + 1] - k[i]) * STEP_DT
        u = (t - k[i]) / (k[i + 1] - k[i])
        h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
        h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
        d00, d10 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1
        d01, d11 = -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
        e00, e10, e01, e11 = 12 * u - 6, 6 * u - 4, 6 - 12 * u, 6 * u - 2
        vx, vy = self.v * np.cos(self.heading), self.v * np.sin(self.heading)
        acc = self._knot_accelerations()

        def curve(p, m):
            p0, p1, m0, m1 = p[i], p[i + 1], m[i] * dur, m[i + 1] * dur
            value = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
            first = (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) / dur
            second = (e00 * p0 + e10 * m0 + e01 * p1 + e11 * m1) / dur**2
            return value, first, second

        x, dx, ddx = curve(self.x, vx)
        y, dy, ddy = curve(self.y, vy)
        v, dv, _ = curve(self.v, acc)
        lin = self.heading[i] + u * (self.heading[i + 1] - self.heading[i])
        speed = np.hypot(dx, dy)
        moving = speed > _V_MIN_STEER
        heading = np.where(moving, lin + wrap_angle(np.arctan2(dy, dx) - lin), lin)
        with np.errstate(divide="ignore", invalid="ignore"):
            kappa = np.where(moving, (dx * ddy - dy * ddx) / speed**3, 0.0)
        veh = VehicleParams()
        steering = np.clip(np.arctan(veh.wheelbase * kappa), -veh.delta_max, veh.delta_max)
        return {
            "x": x,
            "y": y,
            "v": np.maximum(v, 0.0),
            "heading": heading,
            "a": np.where(v > 0.0, dv, 0.0),
            "steering": steering,
        }

    def _knot_accelerations(self) -> np.ndarray:
        """Speed slopes at the knots: the answer's accelerations where given, else the finite
        differences of the knot speeds."""
        if self.knot_a is not None:
            return self.knot_a
        k = self.steps.astype(np.float64) * STEP_DT
        return np.gradient(self.v, k) if len(k) >= 2 else np.zeros(len(k))

    def state_at(self, step: int) -> EgoState:
        """The plan's state at absolute ``step`` (a dense plan's knot exactly)."""
        s = self.sample(np.array([step]))
        return EgoState(
            time_step=int(step),
            x=float(s["x"][0]),
            y=float(s["y"][0]),
            heading=float(wrap_angle(float(s["heading"][0]))),
            v=float(s["v"][0]),
            a=float(s["a"][0]),
            steering=float(s["steering"][0]),
        )


# ---------------------------------------------------------------------------------- trackers
class PerfectTracker:
    """The ego is where the plan is (module docstring)."""

    name = "perfect"

    def step(self, state: EgoState, plan: Plan) -> EgoState:
        return plan.state_at(state.time_step + 1)


#: Longitudinal gains of the bicycle tracker: speed error (1/s) and along-track position error
#: (1/s²) — critically damped with a natural frequency of 1 rad/s.
K_V = 2.0
K_S = 1.0
#: Stanley's cross-track gain (1/s) and softening speed (m/s).
K_Y = 1.0
V_SOFT = 1.0
#: Integration substeps per 0.1 s step.
SUBSTEPS = 10
#: The plan's path is searched this far ahead for the nearest point (0.1 s steps).
_PATH_STEPS = 40


def acceleration_limits(v: float, veh: VehicleParams) -> tuple[float, float]:
    """(min, max) longitudinal acceleration at speed ``v``: the planner's acceleration check
    (full braking, traction-limited driving force above the switching speed)."""
    upper = veh.a_max * veh.v_switch / v if v > veh.v_switch else veh.a_max
    return -veh.a_max, upper


class BicycleTracker:
    """A kinematic bicycle model with the controller of the module docstring."""

    name = "bicycle"

    def __init__(self, vehicle: VehicleParams | None = None) -> None:
        self.veh = vehicle or VehicleParams()

    def controls(self, state: EgoState, plan: Plan) -> tuple[float, float]:
        """(acceleration, target steering angle) for the step from ``state``."""
        veh = self.veh
        t0 = state.time_step
        ref = plan.sample(np.array([t0, t0 + 1]))
        c, s = math.cos(state.heading), math.sin(state.heading)
        e_s = (ref["x"][0] - state.x) * c + (ref["y"][0] - state.y) * s
        a = float(ref["a"][1]) + K_V * (float(ref["v"][1]) - state.v) + K_S * e_s
        lo, hi = acceleration_limits(state.v, veh)
        a = min(max(a, lo), hi)
        # lateral: the plan's steering angle ahead plus heading and cross-track feedback
        # (Stanley's law) at the nearest point of the plan's path
        path = plan.sample(t0 + np.arange(0, _PATH_STEPS + 1))
        px, py, ph = path["x"], path["y"], path["heading"]
        dx, dy = np.diff(px), np.diff(py)
        seg2 = dx * dx + dy * dy
        if seg2.sum() < 0.25:  # the plan stands still: keep the wheel where it is
            return a, state.steering
        u = np.clip(
            ((state.x - px[:-1]) * dx + (state.y - py[:-1]) * dy) / np.maximum(seg2, 1e-12), 0, 1
        )
        fx, fy = px[:-1] + u * dx, py[:-1] + u * dy
        i = int(np.argmin(np.hypot(state.x - fx, state.y - fy)))
        heading_ref = ph[i] + u[i] * (ph[i + 1] - ph[i])
        tangent = math.atan2(dy[i], dx[i]) if seg2[i] > 1e-12 else heading_ref
        e_y = -(state.x - fx[i]) * math.sin(tangent) + (state.y - fy[i]) * math.cos(tangent)
        delta_ff = float(path["steering"][min(i + 1, len(ph) - 1)])
        e_h = float(wrap_angle(heading_ref - state.heading))
        delta = delta_ff + e_h - math.atan2(K_Y * e_y, state.v + V_SOFT)
        return a, delta

    def step(self, state: EgoState, plan: Plan) -> EgoState:
        veh = self.veh
        a, delta_target = self.controls(state, plan)
        max_change = veh.v_delta_max * STEP_DT
        delta_end = state.steering + min(
            max(delta_target - state.steering, -max_change), max_change
        )
        delta_end = min(max(delta_end, -veh.delta_max), veh.delta_max)
        lr = veh.rear_axle_offset
        h = state.heading
        rx, ry = state.x - lr * math.cos(h), state.y - lr * math.sin(h)
        v = state.v
        sub = STEP_DT / SUBSTEPS
        applied = 0.0
        for i in range(SUBSTEPS):
            delta = state.steering + (delta_end - state.steering) * (i + 0.5) / SUBSTEPS
            acc = a if not (v <= 0.0 and a < 0.0) else 0.0
            v_next = min(max(v + acc * sub, 0.0), veh.v_max)
            vm = 0.5 * (v + v_next)
            hm = h + 0.5 * vm * math.tan(delta) / veh.wheelbase * sub
            rx += vm * math.cos(hm) * sub
            ry += vm * math.sin(hm) * sub
            h += vm * math.tan(delta) / veh.wheelbase * sub
            applied += (v_next - v) / STEP_DT
            v = v_next
        return EgoState(
            time_step=state.time_step + 1,
            x=float(rx + lr * math.cos(h)),
            y=float(ry + lr * math.sin(h)),
            heading=float(wrap_angle(float(h))),
            v=float(v),
            a=float(applied),
            steering=float(delta_end),
        )


def make_tracker(name: str) -> PerfectTracker | BicycleTracker:
    """The tracker called ``name`` (one of ``TRACKERS``)."""
    if name == "perfect":
        return PerfectTracker()
    if name == "bicycle":
        return BicycleTracker()
    raise ValueError(f"unknown tracker {name!r}; choose from {', '.join(TRACKERS)}")
