"""Constants that several stages share and that belong to no single stage's contract.

Design: the data contract's own constants (schema, horizons, the style table) live with their
contract (``dataset.instance``, ``styles``); file names live with the module that writes the file.
What is here is used across stages and must have one value and one name: the two time steps,
the env var of the API key, and the ego vehicle's footprint (the planner's vehicle parameters,
which the renderers draw and the generator places). This module imports nothing, so the CLI can read it without loading a stage.
"""

from __future__ import annotations

#: Env var that holds the API key of ``openai:`` models unless told otherwise (never written).
DEFAULT_API_KEY_ENV = "OPENAI_API_KEY"

#: The scenario time grid (s): every episode is resampled to it, the planner steps on it, the
#: ego history is sampled on it (10 Hz).
STEP_DT = 0.1
#: The step of an answer's / a planning instance's future states (2 Hz), and Δt of the paper's
#: kinematic equation (``kinematics.extrapolate_positions``).
FUTURE_DT = 0.5

#: The ego vehicle's footprint (m): BMW 320i of commonroad-vehicle-models (vehicle 2), the
#: vehicle frenetix plans by default. The planner's collision and occlusion geometry, the
#: renderers and the synthetic generator's placement all use it.
EGO_LENGTH = 4.508
EGO_WIDTH = 1.61

#: Arc lengths ahead of the ego's route point at which the prompt's route section gives the route
#: (m; ``scenarios.route_ahead``, ``export.prompts.ROUTE_TEMPLATE``): the next junction's turn at
#: urban speeds (10, 20 m) and the road's course at motorway speeds (40 m).
ROUTE_AHEAD_M: tuple[float, ...] = (10.0, 20.0, 40.0)

#: How the planner may foresee the other road users (``planner.frenet.PlannerConfig.prediction``;
#: ``build --prediction``, ``drive --planner-prediction``): their recorded futures, or their
#: present moved on at constant velocity (what the prompt tells a model).
OBSTACLE_PREDICTIONS: tuple[str, ...] = ("log", "constant-velocity")
