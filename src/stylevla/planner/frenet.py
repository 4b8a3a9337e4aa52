"""Style-aware sampling planner on the frenetix C++ core (paper Stage 1, Table I).

Design, per planning step:
1. Plan in a local frame (origin at the ego centre, x along its heading): frenetix wraps its output
   heading to ±π but its yaw-rate check differences headings unwrapped, so a world heading near ±π
   would make candidates look infeasible; in the local frame headings stay near 0.
2. Build the curvilinear frame on the reference path (extended 20 m straight behind its start, so
   the rear axle always projects) cropped around the ego, sample end states over
   end times (1.1 s … H), target velocities and lateral offsets d ∈ [−3, 3] m (plus the current d
   and v), and let frenetix generate them and run its feasibility checks (acceleration, curvature,
   curvature rate, yaw rate) and its cost terms, each with weight 1. frenetix checks no lateral
   acceleration, so candidates whose |v·dψ/dt| exceeds ``VehicleParams.a_lat_max`` anywhere on
   the horizon are dropped here, for every style alike (a turn is driven slowly by everyone).
   The velocity-offset term aims at the map's speed limit along the route where the map has
   one, else at the episode's desired speed (``scenarios.route_ahead.RouteGeometry``, which
   the prompt's optional route section reads too).
3. Add our occlusion terms (phantom risk, visibility seeking), giving one cost matrix C (N × terms)
   for the shared sample pool; every style's cost is ``C @ w_style`` (numpy, all styles at once).
4. For each style, check candidates in its cost order for collisions (obstacle occupancies over the
   horizon and the road boundary) and take the first free one. Results of checks are shared.
   The occupancies are the logged futures (``prediction="log"``, the default: the planner knows
   where every obstacle will be) or, with ``prediction="constant-velocity"``, every present
   obstacle moved on at its current speed and heading — what the prompt's agent list tells a
   model, so the labels ask nothing the model cannot know (``planner.collision``;
   ``planner.rollout`` then checks each executed tick against the log).
Positions of planning problems are vehicle centres; frenetix works on the rear axle, so states are
shifted by the centre-to-rear-axle distance on the way in and out.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
import shapely

from stylevla.constants import EGO_LENGTH, EGO_WIDTH, OBSTACLE_PREDICTIONS
from stylevla.kinematics import wrap_angle
from stylevla.planner.collision import CollisionWorld
from stylevla.scenarios.load import REF_SPACING, STEP_DT, EgoState, Episode
from stylevla.scenarios.route_ahead import RouteGeometry
from stylevla.styles import STYLE_COST_TERMS, STYLES, TABLE_I

#: Steps (0.1 s) a candidate from a state partly off the road may touch the road boundary.
OFF_ROAD_STEPS = 10
#: Cost terms identical for every style: Frenetix's default ``distance_to_reference_path`` weight.
SHARED_COST_WEIGHTS: dict[str, float] = {"distance_to_reference_path": 5.0}
COST_TERMS: tuple[str, ...] = STYLE_COST_TERMS + tuple(SHARED_COST_WEIGHTS)
_FRENETIX_TERMS = (
    "longitudinal_jerk",
    "lateral_jerk",
    "velocity_offset",
    "distance_to_obstacles",
    "distance_to_reference_path",
)


@dataclass(frozen=True)
class VehicleParams:
    """BMW 320i of commonroad-vehicle-models (vehicle 2), as Frenetix uses by default."""

    length: float = EGO_LENGTH
    width: float = EGO_WIDTH
    wheelbase: float = 2.579
    rear_axle_offset: float = 1.4227  # vehicle centre -> rear axle
    a_max: float = 11.5
    v_switch: float = 7.319
    delta_max: float = 1.066
    v_delta_max: float = 0.4
    v_max: float = 50.8
    #: Lateral-acceleration limit [m/s²], style-independent. Not a vehicle-model parameter (the
    #: friction limit a_max = 11.5 m/s² allows 90° turns at 14 m/s); 4 m/s² is twice the
    #: generator's comfortable curve limit and covers the bulk of human driving (docs/dataset.md).
    a_lat_max: float = 4.0


@dataclass(frozen=True)
class PlannerConfig:
    """Sampling and horizon settings shared by all styles."""

    horizon_s: float = 3.0
    samples: int = 400
    n_end_times: int = 4
    #: target velocities per end time (the paper's n); None: a square grid, √(samples / end
    #: times) velocities and as many lateral offsets. Set, the lateral offsets (the paper's m)
    #: take the rest of ``samples``: a finer speed grid lets styles whose weights differ little
    #: choose different speeds (docs/dataset.md, "A finer speed grid").
    velocities: int | None = None
    t_min: float = 1.1
    d_max: float = 3.0
    low_velocity_threshold: float = 2.0
    obstacle_cost_radius: float = 50.0
    occlusion: bool = True
    road_boundary: bool = True
    #: Obstacle futures the candidates are checked against (``constants.OBSTACLE_PREDICTIONS``):
    #: "log", the recorded occupancies, or "constant-velocity", the present moved on (module
    #: docstring).
    prediction: str = "log"
    #: With the constant-velocity prediction, the headway [s] each moving obstacle's predicted
    #: box reaches back by the horizon's end (``planner.collision``): without one the planner
    #: tailgates into cars that brake.
    prediction_headway_s: float = 1.0
    vehicle: VehicleParams = field(default_factory=VehicleParams)

    def __post_init__(self) -> None:
        if self.prediction not in OBSTACLE_PREDICTIONS:
            choices = ", ".join(OBSTACLE_PREDICTIONS)
            raise ValueError(f"unknown prediction {self.prediction!r}; choose from {choices}")
        if self.prediction_headway_s < 0:
            raise ValueError(f"prediction_headway_s must be >= 0, got {self.prediction_headway_s}")
        if self.velocities is not None and self.velocities < 2:
            raise ValueError(f"velocities must be >= 2 per end time, got {self.velocities}")
        if self.n_end_times < 2:
            raise ValueError(f"n_end_times must be >= 2, got {self.n_end_times}")

    @property
    def n_steps(self) -> int:
        return round(self.horizon_s / STEP_DT)

    def grid_sizes(self) -> tuple[int, int, int]:
        """(end times, velocities, lateral offsets) giving about ``samples`` candidates."""
        per_time = max(1.0, self.samples / self.n_end_times)
        if self.velocities is not None:
            return self.n_end_times, self.velocities, max(2, round(per_time / self.velocities))
        n = max(2, round(math.sqrt(per_time)))
        return self.n_end_times, n, n


def style_weight_matrix(styles: tuple[str, ...]) -> np.ndarray:
    """(n_styles, len(COST_TERMS)) weights: Table I per style, shared terms identical."""
    shared = np.array([SHARED_COST_WEIGHTS[t] for t in SHARED_COST_WEIGHTS])
    return np.stack([np.concatenate([TABLE_I[s].as_array(), shared]) for s in styles])


@dataclass
class Trajectory:
    """A planned trajectory at 0.1 s: vehicle-centre states in scenario coordinates."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    v: np.ndarray
    a: np.ndarray
    heading: np.ndarray
    kappa: np.ndarray

    def state_at(self, index: int, time_step: int) -> EgoState:
        return EgoState(
            time_step=time_step,
            x=float(self.x[index]),
            y=float(self.y[index]),
            heading=float(self.heading[index]),
            v=float(self.v[index]),
            a=float(self.a[index]),
            steering=float(math.atan(self.kappa[index] * VehicleParams().wheelbase)),
        )


@dataclass
class StepResult:
    """Outcome of one planning step: the chosen candidate per style (None: nothing collision-free)."""

    choices: dict[str, int | None]
    trajectories: dict[str, Trajectory | None]
    n_candidates: int
    n_feasible: int
    costs: np.ndarray  # (n_feasible, len(COST_TERMS))
    timings: dict[str, float]

    def end_reason(self) -> str | None:
        if self.n_feasible == 0:
            return "no_feasible"
        if all(c is None for c in self.choices.values()):
            return "collision"
        return None


class FrenetStylePlanner:
    """Plans all styles of one episode from any ego state, sharing one sample pool per state."""

    def __init__(
        self,
        episode: Episode,
        config: PlannerConfig | None = None,
        styles: tuple[str, ...] = STYLES,
    ) -> None:
        import frenetix
        import frenetix.trajectory_functions.feasability_functions as ff

        self.episode = episode
        self.config = config or PlannerConfig()
        self.styles = styles
        self.weights = style_weight_matrix(styles)
        veh = self.config.vehicle
        self._frenetix = frenetix
        self.handler = frenetix.TrajectoryHandler(dt=STEP_DT)
        for check in (
            ff.CheckYawRateConstraint(
                deltaMax=veh.delta_max, wheelbase=veh.wheelbase, wholeTrajectory=False
            ),
            ff.CheckAccelerationConstraint(
                switchingVelocity=veh.v_switch, maxAcceleration=veh.a_max, wholeTrajectory=False
            ),
            ff.CheckCurvatureConstraint(
                deltaMax=veh.delta_max, wheelbase=veh.wheelbase, wholeTrajectory=False
            ),
            ff.CheckCurvatureRateConstraint(
                wheelbase=veh.wheelbase, velocityDeltaMax=veh.v_delta_max, wholeTrajectory=False
            ),
        ):
            self.handler.add_feasability_function(check)
        self.world = CollisionWorld(
            episode.scenario,
            episode.obstacles,
            veh.length,
            veh.width,
            road_boundary=self.config.road_boundary,
        )
        self.route = RouteGeometry(episode, self.config.horizon_s)
        self._road = None
        self.sensor = None
        if self.config.occlusion:
            from stylevla.planner.occlusion import OcclusionConfig, SensorConfig

            self.sensor = SensorConfig()
            self._occlusion_config = OcclusionConfig(
                ego_length=veh.length,
                ego_width=veh.width,
                pedestrians=not _is_motorway(episode),
            )
            from stylevla.scenarios.road import road_union

            self._road = road_union(episode.scenario.lanelet_network)  # prepared, shared

    # ------------------------------------------------------------------ frames
    def _crop_reference(self, state: EgoState) -> tuple[np.ndarray, int]:
        route = self.route
        i0 = route.nearest_index(state.x, state.y)
        s0 = route.ref_s[i0]
        ahead = max(state.v, 5.0) * self.config.horizon_s * 1.5 + 40.0
        idx = np.flatnonzero((route.ref_s >= s0 - 15.0) & (route.ref_s <= s0 + ahead))
        return route.ref[idx], i0

    @staticmethod
    def _to_local(points: np.ndarray, state: EgoState) -> np.ndarray:
        c, s = math.cos(state.heading), math.sin(state.heading)
        d = points - np.array([state.x, state.y])
        return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])

    @staticmethod
    def _to_global(x: np.ndarray, y: np.ndarray, state: EgoState) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(state.heading), math.sin(state.heading)
        return state.x + c * x - s * y, state.y + s * x + c * y

    def desired_speed(self, state: EgoState, ref_index: int | None = None) -> float:
        """The velocity-offset term's target from ``state`` (``RouteGeometry.desired_speed``)."""
        if ref_index is None:
            ref_index = self.route.nearest_index(state.x, state.y)
        return self.route.desired_speed(state.v, ref_index)

    # ---------------------------------------------------------------- sampling
    def _sampling_matrix(
        self, x_lon: np.ndarray, x_lat: np.ndarray, state: EgoState, v_des: float
    ) -> np.ndarray:
        cfg, veh = self.config, self.config.vehicle
        n_t, n_v, n_d = cfg.grid_sizes()
        horizon = cfg.horizon_s
        v0 = float(x_lon[1])
        v_limit = max(v_des, state.v) + 2.0
        v_lo = max(0.001, v0 - veh.a_max * horizon)
        v_hi = max(min(v0 + veh.a_max / 6.0 * horizon, v_limit, veh.v_max), v_lo + 0.5)
        t1 = np.union1d(np.round(np.linspace(cfg.t_min, horizon, n_t), 6), [horizon])
        v1 = np.union1d(np.linspace(v_lo, v_hi, n_v), [v0])
        d1 = np.union1d(np.linspace(-cfg.d_max, cfg.d_max, n_d), [float(x_lat[0])])
        rows = [
            (
                0.0,
                t,
                x_lon[0],
                x_lon[1],
                x_lon[2],
                v,
                0.0,
                x_lat[0],
                x_lat[1],
                x_lat[2],
                d,
                0.0,
                0.0,
            )
            for t, v, d in itertools.product(t1, v1, d1)
        ]
        return np.asarray(rows, dtype=np.float64)

    def _set_step_functions(
        self, cosys, local_obstacles: np.ndarray, low_velocity: bool, v_des: float
    ) -> None:
        import frenetix.trajectory_functions as tf
        import frenetix.trajectory_functions.cost_functions as cf

        h = self.handler
        h.clear_cost_functions()
        h.add_function(
            tf.FillCoordinates(
                lowVelocityMode=low_velocity,
                initialOrientation=0.0,
                coordinateSystem=cosys,
                horizon=self.config.horizon_s,
            )
        )
        h.add_cost_function(cf.CalculateLongitudinalJerkCost("longitudinal_jerk", 1.0))
        h.add_cost_function(cf.CalculateLateralJerkCost("lateral_jerk", 1.0))
        h.add_cost_function(
            cf.CalculateVelocityOffsetCost(
                "velocity_offset",
                1.0,
                float(v_des),
                STEP_DT,
                self.config.t_min,
                False,
                2,
            )
        )
        if len(local_obstacles):
            # frenetix rejects empty, Fortran-ordered or read-only arrays here
            obs = np.array(local_obstacles, dtype=np.float64, order="C", copy=True)
            h.add_cost_function(
                cf.CalculateDistanceToObstacleCost("distance_to_obstacles", 1.0, obs)
            )
        h.add_cost_function(
            cf.CalculateDistanceToReferencePathCost("distance_to_reference_path", 1.0)
        )

    # ---------------------------------------------------------------- planning
    def plan(self, state: EgoState, styles: tuple[str, ...] | None = None) -> StepResult:
        """Plan ``styles`` (default: all of this planner) from ``state``; shares the sample pool."""
        frenetix = self._frenetix
        styles = styles or self.styles
        cfg, veh = self.config, self.config.vehicle
        timings: dict[str, float] = {}
        t0 = time.perf_counter()

        ref_global, ref_index = self._crop_reference(state)
        ref_local = np.ascontiguousarray(self._to_local(ref_global, state))
        cosys = frenetix.CoordinateSystemWrapper(ref_local)
        low_velocity = state.v < cfg.low_velocity_threshold
        rear = np.array([-veh.rear_axle_offset, 0.0])
        x0 = frenetix.CartesianPlannerState(
            rear, 0.0, float(state.v), float(state.a), float(state.steering)
        )
        x_cl = frenetix.compute_initial_state(
            coordinate_system=cosys, x_0=x0, wheelbase=veh.wheelbase, low_velocity_mode=low_velocity
        )
        obs_idx = self.episode.obstacles.present(state.time_step)
        table = self.episode.obstacles
        obs_xy = np.column_stack(
            [table.x[obs_idx, state.time_step], table.y[obs_idx, state.time_step]]
        )
        if len(obs_xy):
            near = (
                np.hypot(obs_xy[:, 0] - state.x, obs_xy[:, 1] - state.y) < cfg.obstacle_cost_radius
            )
            obs_xy = obs_xy[near]
        local_obs = self._to_local(obs_xy, state) if len(obs_xy) else np.zeros((0, 2))
        v_des = self.desired_speed(state, ref_index)
        self._set_step_functions(cosys, local_obs, low_velocity, v_des)
        matrix = self._sampling_matrix(
            np.asarray(x_cl.x0_lon), np.asarray(x_cl.x0_lat), state, v_des
        )
        self.handler.reset_Trajectories()
        self.handler.generate_trajectories(matrix, low_velocity)
        self.handler.evaluate_all_current_functions(False)
        timings["frenetix"] = time.perf_counter() - t0

        t1 = time.perf_counter()
        feasible = [tr for tr in self.handler.get_sorted_trajectories() if tr.feasible]
        n_candidates = len(matrix)
        if not feasible:
            return StepResult(
                {s: None for s in styles},
                {s: None for s in styles},
                n_candidates,
                0,
                np.zeros((0, len(COST_TERMS))),
                timings,
            )
        samples = [tr.cartesian for tr in feasible]
        traj = _candidate_arrays(samples, veh.rear_axle_offset)
        keep = lateral_feasible(traj["v"], traj["heading"], veh.a_lat_max)
        if not keep.all():
            feasible = [tr for tr, k in zip(feasible, keep, strict=True) if k]
            samples = [c for c, k in zip(samples, keep, strict=True) if k]
            traj = {k: (v if k == "t" else v[keep]) for k, v in traj.items()}
        costs = np.zeros((len(feasible), len(COST_TERMS)))
        columns = [(j, n) for j, n in enumerate(COST_TERMS) if n in _FRENETIX_TERMS]
        for i, tr in enumerate(feasible):
            cmap = tr.costMap
            for j, name in columns:
                entry = cmap.get(name)
                if entry is not None:
                    costs[i, j] = entry[0]
        gx, gy = self._to_global(traj["x"], traj["y"], state)
        gh = traj["heading"] + state.heading
        timings["extract"] = time.perf_counter() - t1

        t2 = time.perf_counter()
        if self._road is not None:
            occ = self._occlusion_model(state, ref_index)
            xy = np.stack([gx, gy], axis=-1)
            costs[:, COST_TERMS.index("phantom_risk")] = occ.phantom_risk(
                xy, gh, traj["v"], STEP_DT
            )
            costs[:, COST_TERMS.index("visibility_seeking")] = occ.visibility_seeking(xy[:, -1, :])
        timings["occlusion"] = time.perf_counter() - t2

        t3 = time.perf_counter()
        weights = self.weights if styles == self.styles else style_weight_matrix(styles)
        # per style an elementwise product and row sum: the same bits whichever styles are asked
        # for (a matrix product may round differently by shape and flip near-ties)
        total = np.stack([(costs * w).sum(axis=1) for w in weights], axis=1)  # (N, n_styles)
        free: dict[int, bool] = {}
        # an ego that starts partly off the road must get back onto it within a second
        boundary_from = 0 if self.world.on_road(state.x, state.y, state.heading) else OFF_ROAD_STEPS
        predicted = None
        if cfg.prediction == "constant-velocity":
            reach = float(np.hypot(gx[:, -1] - state.x, gy[:, -1] - state.y).max())
            predicted = self.world.constant_velocity_obstacles(
                table,
                state.time_step,
                cfg.n_steps,
                STEP_DT,
                (state.x, state.y),
                reach,
                cfg.prediction_headway_s,
            )
        choices: dict[str, int | None] = {}
        trajectories: dict[str, Trajectory | None] = {}
        for k, style in enumerate(styles):
            choice = None
            for i in np.argsort(total[:, k], kind="stable"):
                i = int(i)
                if i not in free:
                    free[i] = not self.world.collides(
                        gx[i, 1:],
                        gy[i, 1:],
                        gh[i, 1:],
                        state.time_step + 1,
                        boundary_from,
                        obstacles=predicted,
                    )
                if free[i]:
                    choice = i
                    break
            choices[style] = choice
            trajectories[style] = (
                None
                if choice is None
                else Trajectory(
                    t=traj["t"].copy(),
                    x=gx[choice].copy(),
                    y=gy[choice].copy(),
                    v=traj["v"][choice].copy(),
                    a=np.array(samples[choice].a),
                    heading=wrap_angle(gh[choice]),
                    kappa=np.array(samples[choice].kappa),
                )
            )
        timings["collision"] = time.perf_counter() - t3
        timings["collision_checks"] = float(len(free))
        return StepResult(choices, trajectories, n_candidates, len(feasible), costs, timings)

    def _occlusion_model(self, state: EgoState, ref_index: int):
        """Occlusion terms' model for ``state``; ``ref_index``: the ego's point on the route."""
        from stylevla.planner.occlusion import OcclusionModel

        r = self.sensor.range_m
        road = shapely.clip_by_rect(self._road, state.x - r, state.y - r, state.x + r, state.y + r)
        table = self.episode.obstacles
        rows, polys = table.footprints(state.time_step, near=(state.x, state.y, r))
        speeds = table.v[rows, state.time_step]
        ahead = self.route.ref[ref_index : ref_index + int(r / REF_SPACING) + 1]
        return OcclusionModel.from_scene(
            np.array([state.x, state.y]),
            polys,
            road,
            ahead,
            self.sensor,
            self.config.horizon_s,
            ego_heading=state.heading,
            config=self._occlusion_config,
            # as in the reference: pedestrians step out only from behind (nearly) static obstacles
            ped_occluders=np.abs(speeds) < 1.0,
        )


#: Desired speed from which a road counts as a motorway when its lanelets carry no type (80 km/h).
MOTORWAY_SPEED = 22.2


def _is_motorway(episode: Episode) -> bool:
    """No phantom pedestrians on motorways: by lanelet type, else by the desired speed."""
    types = {t.value for ll in episode.scenario.lanelet_network.lanelets for t in ll.lanelet_type}
    typed = types - {"unknown"}
    if typed:
        return typed <= {"highway", "interstate", "accessRamp", "exitRamp", "mainCarriageWay"}
    return episode.desired_speed >= MOTORWAY_SPEED


#: When no candidate keeps the lateral-acceleration limit (the ego starts too fast into a turn),
#: the candidates within this margin [m/s²] of the smallest peak stay: the ones that brake most.
LAT_ACC_FALLBACK_MARGIN = 0.5


def peak_lateral_acceleration(v: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Per candidate, max over the horizon of |v·dψ/dt| (= |v²κ|) from 0.1 s states (N, T)."""
    rate = np.diff(heading, axis=-1) / STEP_DT
    return np.abs(0.5 * (v[..., 1:] + v[..., :-1]) * rate).max(axis=-1)


def lateral_feasible(v: np.ndarray, heading: np.ndarray, limit: float) -> np.ndarray:
    """Mask of candidates whose peak lateral acceleration is within ``limit``; if none is, those
    within ``LAT_ACC_FALLBACK_MARGIN`` of the smallest peak (so a state never ends an episode
    for this check alone)."""
    peak = peak_lateral_acceleration(v, heading)
    keep = peak <= limit
    if not keep.any() and len(peak):
        keep = peak <= peak.min() + LAT_ACC_FALLBACK_MARGIN
    return keep


def _stack(samples: list, attr: str) -> np.ndarray:
    rows = [getattr(c, attr) for c in samples]
    return np.concatenate(rows).reshape(len(rows), -1)


def _candidate_arrays(samples: list, rear_offset: float) -> dict[str, np.ndarray]:
    """Stack candidate states (local frame), shifted from the rear axle to the vehicle centre.

    Only what every candidate needs (pose, speed) is read; acceleration and curvature are read
    for the chosen ones alone, since reading arrays out of frenetix dominates this step.
    """
    x = _stack(samples, "x")
    y = _stack(samples, "y")
    heading = np.unwrap(_stack(samples, "theta"), axis=1)
    v = _stack(samples, "v")
    x = x + rear_offset * np.cos(heading)
    y = y + rear_offset * np.sin(heading)
    t = np.arange(x.shape[1]) * STEP_DT
    return {"t": t, "x": x, "y": y, "heading": heading, "v": v}
