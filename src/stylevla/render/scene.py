"""What a renderer draws for one planning instance (shared by the BEV, FPV and CARLA backends).

Design: renderers never read Parquet rows or CommonRoad files themselves. ``scene_for_instance``
turns an ``Episode`` (the loaded scenario, obstacles on the 0.1 s grid, goal) and one instance row
into a ``RenderScene`` in scenario coordinates; every backend draws from that alone, so the views
of one instance always agree on where everything is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from commonroad.scenario.lanelet import LaneletNetwork

from stylevla.constants import EGO_LENGTH, EGO_WIDTH
from stylevla.scenarios.load import STEP_DT, EgoState, Episode, GoalSpec, ObstacleTable

#: Ego vehicle height drawn by the 3D renderers (length and width: ``stylevla.constants``).
EGO_HEIGHT = 1.45


@dataclass
class RenderScene:
    """One instant of one episode: the map, every obstacle at ``time_step``, the ego and its goal.

    ``ego_past``: (K, 2) ego centre positions of the last 0.5 s (oldest first, ending at the current
    position). ``seed``: a per-scenario integer for anything procedural (vegetation), so every
    frame of a scenario shows the same world.
    """

    scenario_id: str
    lanelet_network: LaneletNetwork
    obstacles: ObstacleTable
    time_step: int
    ego: EgoState
    ego_past: np.ndarray
    goal: GoalSpec
    seed: int
    ego_length: float = EGO_LENGTH
    ego_width: float = EGO_WIDTH

    def obstacles_now(self) -> list[dict]:
        """Obstacles present now: id, type, x, y, heading, v, length, width, static."""
        t = self.time_step
        out = []
        for k in self.obstacles.present(t):
            out.append(
                {
                    "id": int(self.obstacles.ids[k]),
                    "type": self.obstacles.types[k],
                    "x": float(self.obstacles.x[k, t]),
                    "y": float(self.obstacles.y[k, t]),
                    "heading": float(self.obstacles.heading[k, t]),
                    "v": float(self.obstacles.v[k, t]),
                    "length": float(self.obstacles.length[k]),
                    "width": float(self.obstacles.width[k]),
                    "static": bool(self.obstacles.static[k]),
                    "polygon": self.obstacles.polygons.get(int(self.obstacles.ids[k])),
                }
            )
        return out


def scenario_seed(scenario_id: str) -> int:
    """A stable 31-bit seed from a scenario id (Python's ``hash`` is salted per process)."""
    import hashlib

    return int.from_bytes(hashlib.sha256(scenario_id.encode()).digest()[:4], "little") & 0x7FFFFFFF


def ego_frame_to_world(x: np.ndarray, y: np.ndarray, frame: dict) -> tuple[np.ndarray, np.ndarray]:
    """Map ego-frame points of an instance back to scenario coordinates."""
    c, s = math.cos(frame["theta0"]), math.sin(frame["theta0"])
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return frame["x0"] + c * x - s * y, frame["y0"] + s * x + c * y


def scene_for_instance(episode: Episode, row: dict) -> RenderScene:
    """The ``RenderScene`` of instance ``row`` (a dict with the instance schema's fields)."""
    frame = row["frame"]
    hist = np.asarray(row["ego_history"], dtype=float)
    px, py = ego_frame_to_world(hist[:, 1], hist[:, 2], frame)
    ego = EgoState(
        time_step=round(row["time_s"] / STEP_DT),
        x=float(frame["x0"]),
        y=float(frame["y0"]),
        heading=float(frame["theta0"]),
        v=float(hist[-1, 3]),
        a=float(hist[-1, 4]),
    )
    return RenderScene(
        scenario_id=episode.scenario_id,
        lanelet_network=episode.scenario.lanelet_network,
        obstacles=episode.obstacles,
        time_step=ego.time_step,
        ego=ego,
        ego_past=np.column_stack([px, py]),
        goal=episode.goal,
        seed=scenario_seed(episode.scenario_id),
    )


def scene_from_state(
    episode: Episode, state: EgoState, past: np.ndarray | None = None
) -> RenderScene:
    """A ``RenderScene`` for an arbitrary ego state (tests, previews)."""
    past = np.array([[state.x, state.y]]) if past is None else np.asarray(past, dtype=float)
    return RenderScene(
        scenario_id=episode.scenario_id,
        lanelet_network=episode.scenario.lanelet_network,
        obstacles=episode.obstacles,
        time_step=state.time_step,
        ego=state,
        ego_past=past,
        goal=episode.goal,
        seed=scenario_seed(episode.scenario_id),
    )
