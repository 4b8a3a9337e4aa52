"""The paper's CARLA path for first-person frames (Sec. II-C-1): OpenDRIVE map, replay, camera.

Design:
- Map. ``convert_to_opendrive`` runs crdesigner's CommonRoad → OpenDRIVE converter (lane topology,
  junctions, signs, lights) without re-centring, so the OpenDRIVE file is in the scenario's own
  coordinates. The output starts with a comment recording the source file's sha256 and the
  converter version; a later call with the same source and converter returns the file as it is
  (the cache), anything else converts again. Writes are atomic.
- Coordinates. CommonRoad and OpenDRIVE are right-handed (x east, y north, heading
  counter-clockwise from x). CARLA (Unreal Engine) is left-handed: its OpenDRIVE loader maps
  (x, y, hdg) to (x, −y, −hdg), so a CommonRoad state (x, y, θ) becomes the CARLA location
  (x, −y) with yaw −θ in degrees (``cr_to_carla``; ``carla_to_cr`` is its inverse). Positions are
  vehicle centres in CommonRoad; the replay shifts each actor by its bounding-box offset so the
  CARLA box centre lands on the CommonRoad centre, and takes the height from the road's waypoint.
- Actors. ``match_blueprint`` picks the blueprint of a compatible class (cars for cars, trucks for
  trucks, the bus for buses, bikes for bicycles, walkers for pedestrians) nearest in (length,
  width, height) from ``CARLA_BLUEPRINTS``, the paper's dimensional-similarity matching.
- Replay. ``CarlaReplayer`` talks to a CARLA 0.9.16 server the user starts; it never starts one.
  It fails fast (a TCP probe, then ``get_server_version`` under the client timeout) with
  ``CarlaUnavailable`` saying how to start a server. ``replay`` runs synchronous mode at 0.1 s
  (the CommonRoad grid), moves every agent by ``set_transform`` with physics off (a kinematic
  replay of the recorded states, no controller), moves the ego to each instance's state, captures
  the roof camera (nuScenes CAM_FRONT-like: 1.5 m forward, 1.6 m up, 5° down, 800 × 450, 70° fov),
  checks the frame (``stylevla.render.quality``) and writes one PNG per instance. Vegetation: trees
  4–18 m from the road edges, placed by the native FPV renderer's ``place_trees`` (same trees in
  both FPV backends), spawned as static props on the height of the nearest waypoint.
The replay needs a server, so tests cover conversion, matching, transforms and the fast failure.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import io
import logging
import math
import queue
import socket
import threading
import time
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from stylevla.extras import require
from stylevla.scenarios.load import STEP_DT, Episode, file_sha256

log = logging.getLogger(__name__)

#: Simulation step of the replay: the CommonRoad grid every episode is normalised to.
FIXED_DELTA_S = STEP_DT
#: First line after the XML declaration of a converted file; the cache key lives here.
_MARKER = "stylevla-opendrive source_sha256={sha} converter=crdesigner-{version}"
_CONVERT_LOCK = threading.Lock()  # crdesigner's converter keeps its state in class attributes


class OpenDriveConversionError(RuntimeError):
    """A CommonRoad map that crdesigner cannot convert; the message is one line."""


class CarlaUnavailable(RuntimeError):
    """No CARLA server answers; the message says how to start one."""


# --------------------------------------------------------------------------- map conversion
def _converter_version() -> str:
    try:
        return importlib.metadata.version("commonroad-scenario-designer")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _marker_of(path: Path) -> str | None:
    """The stylevla marker comment of an OpenDRIVE file, if it has one (reads its first 1 kB)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1024).decode("utf-8", errors="replace")
    except OSError:
        return None
    start = head.find("<!-- stylevla-opendrive ")
    if start < 0:
        return None
    end = head.find("-->", start)
    return head[start + 5 : end].strip() if end > 0 else None


def _reset_cr2odr_state() -> None:
    """Clear the class-level state of crdesigner's converter (left behind when it fails)."""
    from crdesigner.map_conversion.opendrive.cr2odr.converter import Converter

    with contextlib.suppress(Exception):
        Converter.reset_converter(None)  # uses class attributes only


def _check_opendrive(data: bytes, name: str) -> None:
    from lxml import etree

    try:
        root = etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        raise OpenDriveConversionError(f"{name}: converter wrote invalid XML ({exc})") from exc
    if root.find("header") is None or root.find("road") is None:
        raise OpenDriveConversionError(f"{name}: converted OpenDRIVE has no header or no road")


def convert_to_opendrive(scenario_file: Path, out_path: Path) -> Path:
    """Convert the lanelet network of a CommonRoad file to OpenDRIVE at ``out_path``; return it.

    Cached: if ``out_path`` already holds the conversion of this very file content by this
    converter version, nothing is done. Raises ``OpenDriveConversionError`` (one line) when the
    file cannot be read or converted, or the result has no road.
    """
    import tempfile

    from stylevla.dataset.store import atomic_write_bytes

    scenario_file, out_path = Path(scenario_file), Path(out_path)
    if not scenario_file.is_file():
        raise OpenDriveConversionError(f"not a file: {scenario_file}")
    marker = _MARKER.format(sha=file_sha256(scenario_file), version=_converter_version())
    if out_path.is_file() and _marker_of(out_path) == marker:
        return out_path
    require("crdesigner")  # the [carla] extra: a clear line, not a failed conversion
    with _CONVERT_LOCK, tempfile.TemporaryDirectory() as tmp:
        tmp_out = Path(tmp) / "map.xodr"
        noise = io.StringIO()  # the converter prints progress and sumo warnings to stdout
        try:
            with contextlib.redirect_stdout(noise):
                from crdesigner.map_conversion.map_conversion_interface import (
                    commonroad_to_opendrive,
                )

                commonroad_to_opendrive(scenario_file, tmp_out)
        except (Exception, SystemExit) as exc:  # the converter calls exit() on unreadable maps
            _reset_cr2odr_state()
            msg = str(exc).splitlines()[0] if str(exc) else ""
            raise OpenDriveConversionError(
                f"cannot convert {scenario_file.name} to OpenDRIVE ({type(exc).__name__}: {msg})"
            ) from exc
        if not tmp_out.is_file():
            raise OpenDriveConversionError(
                f"cannot convert {scenario_file.name} to OpenDRIVE (the converter wrote nothing)"
            )
        data = tmp_out.read_bytes()
    _check_opendrive(data, scenario_file.name)
    comment = f"<!-- {marker} -->\n".encode()
    if data.startswith(b"<?xml"):
        decl_end = data.index(b"?>") + 2
        data = data[:decl_end] + b"\n" + comment + data[decl_end:].lstrip(b"\r\n")
    else:
        data = comment + data
    return atomic_write_bytes(out_path, data)


# --------------------------------------------------------------------------- coordinates
def cr_to_carla(x: float, y: float, heading: float) -> tuple[float, float, float]:
    """CommonRoad (x, y, heading in rad) → CARLA (x, y, yaw in degrees): y and yaw flip sign."""
    yaw = -math.degrees(heading)
    yaw = (yaw + 180.0) % 360.0 - 180.0
    return float(x), -float(y), yaw


def carla_to_cr(x: float, y: float, yaw_deg: float) -> tuple[float, float, float]:
    """CARLA (x, y, yaw in degrees) → CommonRoad (x, y, heading in rad, wrapped to [−π, π))."""
    heading = -math.radians(yaw_deg)
    heading = (heading + math.pi) % (2.0 * math.pi) - math.pi
    return float(x), -float(y), heading


# --------------------------------------------------------------------------- blueprints
class Blueprint(NamedTuple):
    """A CARLA blueprint's class and bounding-box size (m)."""

    cls: str  # car | truck | bus | motorcycle | bicycle | pedestrian
    length: float
    width: float
    height: float


#: CARLA 0.9.16 actor blueprints with their bounding-box sizes (length, width, height in m).
#: The sizes are twice the ``bounding_box.extent`` a CARLA 0.9.1x server reports for each
#: blueprint, as collected in public CARLA blueprint tables (e.g. Scenic's CARLA model, the CARLA
#: vehicle catalogue lists the ids); rounded to cm and approximate: boxes include mirrors and, for
#: two-wheelers, the rider. They only rank candidates, nothing is drawn from them.
CARLA_BLUEPRINTS: dict[str, Blueprint] = {
    # cars
    "vehicle.audi.a2": Blueprint("car", 3.71, 1.79, 1.55),
    "vehicle.audi.etron": Blueprint("car", 4.86, 2.03, 1.65),
    "vehicle.audi.tt": Blueprint("car", 4.18, 1.99, 1.39),
    "vehicle.bmw.grandtourer": Blueprint("car", 4.61, 2.24, 1.67),
    "vehicle.chevrolet.impala": Blueprint("car", 5.36, 2.03, 1.41),
    "vehicle.citroen.c3": Blueprint("car", 3.99, 1.85, 1.62),
    "vehicle.dodge.charger_2020": Blueprint("car", 5.01, 1.88, 1.53),
    "vehicle.dodge.charger_police": Blueprint("car", 4.97, 2.04, 1.54),
    "vehicle.dodge.charger_police_2020": Blueprint("car", 5.24, 1.93, 1.64),
    "vehicle.ford.crown": Blueprint("car", 5.37, 1.80, 1.57),
    "vehicle.ford.mustang": Blueprint("car", 4.72, 1.89, 1.30),
    "vehicle.jeep.wrangler_rubicon": Blueprint("car", 3.87, 1.91, 1.88),
    "vehicle.lincoln.mkz_2017": Blueprint("car", 4.90, 2.13, 1.51),
    "vehicle.lincoln.mkz_2020": Blueprint("car", 4.89, 1.84, 1.49),
    "vehicle.mercedes.coupe": Blueprint("car", 5.03, 2.15, 1.65),
    "vehicle.mercedes.coupe_2020": Blueprint("car", 4.67, 1.81, 1.44),
    "vehicle.micro.microlino": Blueprint("car", 2.21, 1.48, 1.38),
    "vehicle.mini.cooper_s": Blueprint("car", 3.81, 1.97, 1.48),
    "vehicle.mini.cooper_s_2021": Blueprint("car", 4.55, 2.10, 1.77),
    "vehicle.nissan.micra": Blueprint("car", 3.63, 1.85, 1.50),
    "vehicle.nissan.patrol": Blueprint("car", 4.60, 1.93, 1.85),
    "vehicle.nissan.patrol_2021": Blueprint("car", 5.57, 2.15, 2.05),
    "vehicle.seat.leon": Blueprint("car", 4.19, 1.82, 1.47),
    "vehicle.tesla.cybertruck": Blueprint("car", 6.27, 2.39, 2.10),
    "vehicle.tesla.model3": Blueprint("car", 4.79, 2.16, 1.49),
    "vehicle.toyota.prius": Blueprint("car", 4.51, 2.01, 1.52),
    "vehicle.volkswagen.t2": Blueprint("car", 4.48, 2.07, 2.04),
    "vehicle.volkswagen.t2_2021": Blueprint("car", 4.44, 1.77, 1.99),
    # trucks and vans
    "vehicle.carlamotors.carlacola": Blueprint("truck", 5.20, 2.63, 2.47),
    "vehicle.carlamotors.european_hgv": Blueprint("truck", 7.94, 2.89, 3.46),
    "vehicle.carlamotors.firetruck": Blueprint("truck", 8.47, 2.89, 3.83),
    "vehicle.ford.ambulance": Blueprint("truck", 6.37, 2.35, 2.43),
    "vehicle.mercedes.sprinter": Blueprint("truck", 5.92, 1.99, 2.56),
    # buses
    "vehicle.mitsubishi.fusorosa": Blueprint("bus", 10.27, 3.94, 4.25),
    # motorcycles
    "vehicle.harley-davidson.low_rider": Blueprint("motorcycle", 2.35, 0.77, 1.65),
    "vehicle.kawasaki.ninja": Blueprint("motorcycle", 2.04, 0.80, 1.52),
    "vehicle.vespa.zx125": Blueprint("motorcycle", 1.82, 0.87, 1.59),
    "vehicle.yamaha.yzf": Blueprint("motorcycle", 2.19, 0.87, 1.53),
    # bicycles (with rider)
    "vehicle.bh.crossbike": Blueprint("bicycle", 1.51, 0.87, 1.61),
    "vehicle.diamondback.century": Blueprint("bicycle", 1.66, 0.58, 1.62),
    "vehicle.gazelle.omafiets": Blueprint("bicycle", 1.84, 0.66, 1.78),
    # pedestrians (adults 1.86 m, children 1.1–1.3 m)
    "walker.pedestrian.0001": Blueprint("pedestrian", 0.38, 0.38, 1.86),
    "walker.pedestrian.0002": Blueprint("pedestrian", 0.38, 0.38, 1.86),
    "walker.pedestrian.0003": Blueprint("pedestrian", 0.38, 0.38, 1.86),
    "walker.pedestrian.0004": Blueprint("pedestrian", 0.38, 0.38, 1.86),
    "walker.pedestrian.0005": Blueprint("pedestrian", 0.38, 0.38, 1.86),
    "walker.pedestrian.0006": Blueprint("pedestrian", 0.38, 0.38, 1.86),
    "walker.pedestrian.0007": Blueprint("pedestrian", 0.38, 0.38, 1.86),
    "walker.pedestrian.0008": Blueprint("pedestrian", 0.38, 0.38, 1.86),
    "walker.pedestrian.0009": Blueprint("pedestrian", 0.50, 0.50, 1.10),
    "walker.pedestrian.0012": Blueprint("pedestrian", 0.38, 0.38, 1.30),
    "walker.pedestrian.0015": Blueprint("pedestrian", 0.38, 0.38, 1.86),
}

#: Blueprint classes a CommonRoad obstacle type may be drawn as (others are not spawned).
OBSTACLE_CLASSES: dict[str, tuple[str, ...]] = {
    "car": ("car",),
    "taxi": ("car",),
    "parkedVehicle": ("car",),
    "truck": ("truck",),
    "bus": ("bus",),
    "motorcycle": ("motorcycle",),
    "bicycle": ("bicycle",),
    "pedestrian": ("pedestrian",),
    "priorityVehicle": ("car", "truck"),
    "unknown": ("car", "truck", "bus"),
}

#: Height assumed per class when CommonRoad gives none (it never does: its shapes are 2D).
DEFAULT_HEIGHT: dict[str, float] = {
    "car": 1.5,
    "truck": 3.2,
    "bus": 3.2,
    "motorcycle": 1.5,
    "bicycle": 1.7,
    "pedestrian": 1.75,
}


def blueprint_classes(obstacle_type: str) -> tuple[str, ...]:
    """Blueprint classes for a CommonRoad obstacle type; empty for things CARLA cannot spawn
    (buildings, road boundaries, construction zones, pillars, trains)."""
    return OBSTACLE_CLASSES.get(str(obstacle_type), ())


def match_blueprint(
    obstacle_type: str,
    length: float,
    width: float,
    height: float | None = None,
    available: Collection[str] | None = None,
) -> str:
    """The blueprint of a compatible class nearest in (length, width, height) (Euclidean, m).

    ``height`` defaults by class; ``available`` restricts the choice to blueprints a server
    offers. Raises ``ValueError`` for obstacle types that are not spawned as actors.
    """
    classes = blueprint_classes(obstacle_type)
    if not classes:
        raise ValueError(f"obstacle type {obstacle_type!r} has no CARLA actor blueprint")
    best: tuple[float, str] | None = None
    for bp_id, bp in sorted(CARLA_BLUEPRINTS.items()):
        if bp.cls not in classes or (available is not None and bp_id not in available):
            continue
        h = DEFAULT_HEIGHT[bp.cls if len(classes) > 1 else classes[0]] if height is None else height
        d = math.hypot(bp.length - float(length), bp.width - float(width), bp.height - float(h))
        if best is None or d < best[0]:
            best = (d, bp_id)
    if best is None:
        raise ValueError(f"no available CARLA blueprint of class {'/'.join(classes)}")
    return best[1]


# --------------------------------------------------------------------------- vegetation
def tree_positions(lanelet_network, seed: int) -> np.ndarray:
    """Tree trunk positions (N, 2) in scenario coordinates, 4–18 m from the road edges.

    Delegates to ``stylevla.render.fpv.place_trees`` (imported here, when needed), so the native
    and the CARLA FPV backends plant the same trees for a scenario seed.
    """
    from stylevla.render.fpv import place_trees

    pts = np.asarray(place_trees(lanelet_network, seed), dtype=float)
    return pts[:, :2] if len(pts) else np.zeros((0, 2))


# --------------------------------------------------------------------------- replay
@dataclass(frozen=True)
class CameraSpec:
    """The roof camera, after the nuScenes CAM_FRONT: forward of and above the vehicle centre,
    5° down. Offsets are relative to the CARLA vehicle origin (centre, on the ground)."""

    width: int = 800
    height: int = 450
    fov_deg: float = 70.0
    x_m: float = 1.5
    z_m: float = 1.6
    pitch_deg: float = -5.0


@dataclass
class ReplayResult:
    """What ``replay`` did: written PNGs, rejected frames with their reasons, spawn failures."""

    written: dict[str, Path] = field(default_factory=dict)
    existing: dict[str, Path] = field(default_factory=dict)
    rejected: dict[str, str] = field(default_factory=dict)
    agents_not_spawned: set[int] = field(default_factory=set)
    trees: int = 0
    seconds: float = 0.0


def how_to_start(port: int) -> str:
    """One line on starting a CARLA server for ``port``."""
    return (
        f"start one first, e.g. `./CarlaUE4.sh -RenderOffScreen -carla-rpc-port={port}` in a "
        f"CARLA 0.9.16 folder (or `docker run --gpus all --net=host carlasim/carla:0.9.16 "
        f"./CarlaUE4.sh -RenderOffScreen -carla-rpc-port={port}`), then rerun"
    )


class CarlaReplayer:
    """A connection to a running CARLA server that replays episodes and records the roof camera.

    Connecting fails fast: ``CarlaUnavailable`` within about ``timeout_s`` when nothing answers.
    Use as a context manager (or call ``close``) so actors are destroyed and the server is put
    back into asynchronous mode.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 2000, timeout_s: float = 5.0) -> None:
        self.host, self.port, self.timeout_s = host, int(port), float(timeout_s)
        deadline = time.monotonic() + self.timeout_s
        self._probe()
        carla = require("carla")  # the [carla] extra

        self._carla = carla
        try:
            self.client = carla.Client(host, self.port)
            self.client.set_timeout(max(0.1, deadline - time.monotonic()))
            self.server_version = self.client.get_server_version()
            self.client.set_timeout(self.timeout_s)
        except RuntimeError as exc:
            raise CarlaUnavailable(
                f"no CARLA server answers at {host}:{self.port} ({str(exc).splitlines()[0]}); "
                + how_to_start(self.port)
            ) from exc
        client_version = self.client.get_client_version()
        if client_version.split("-")[0] != self.server_version.split("-")[0]:
            log.warning("CARLA client %s and server %s differ", client_version, self.server_version)
        self.world = None
        self._original_settings = None

    def _probe(self) -> None:
        """TCP connect to the RPC port: refuses in milliseconds when no server listens."""
        try:
            with socket.create_connection((self.host, self.port), timeout=self.timeout_s):
                pass
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            raise CarlaUnavailable(
                f"no CARLA server answers at {self.host}:{self.port} ({reason}); "
                + how_to_start(self.port)
            ) from exc

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> CarlaReplayer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Give the server back in asynchronous mode with the settings it had."""
        if self.world is not None and self._original_settings is not None:
            with contextlib.suppress(RuntimeError):
                self.world.apply_settings(self._original_settings)
        self.world = None

    # ------------------------------------------------------------------ map
    def load_map(self, xodr_path: Path, load_timeout_s: float = 120.0):
        """Build a world from an OpenDRIVE file (CARLA's OpenDRIVE standalone mode), switch it to
        synchronous mode at ``FIXED_DELTA_S`` and clear noon weather; returns the world."""
        carla = self._carla
        text = Path(xodr_path).read_text(encoding="utf-8")
        params = carla.OpendriveGenerationParameters(
            vertex_distance=2.0,
            max_road_length=50.0,
            wall_height=0.0,
            additional_width=0.6,
            smooth_junctions=True,
            enable_mesh_visibility=True,
            enable_pedestrian_navigation=False,
        )
        self.client.set_timeout(load_timeout_s)
        try:
            world = self.client.generate_opendrive_world(text, params)
        finally:
            self.client.set_timeout(self.timeout_s)
        self._original_settings = world.get_settings()
        settings = world.get_settings()
        settings.synchronous_mode = True
        settings.fixed_delta_seconds = FIXED_DELTA_S
        settings.no_rendering_mode = False
        world.apply_settings(settings)
        world.set_weather(carla.WeatherParameters.ClearNoon)
        world.tick()
        self.world = world
        self.map = world.get_map()
        return world

    def _ground_z(self, x: float, y: float) -> tuple[float, float]:
        """Road height and pitch (deg) at CARLA (x, y) from the nearest waypoint of any lane."""
        carla = self._carla
        wp = self.map.get_waypoint(
            carla.Location(x=x, y=y, z=0.0), project_to_road=True, lane_type=carla.LaneType.Any
        )
        if wp is None:
            return 0.0, 0.0
        return float(wp.transform.location.z), float(wp.transform.rotation.pitch)

    def _transform(self, x: float, y: float, heading: float, actor) -> Any:
        """CARLA transform that puts ``actor``'s box centre on CommonRoad (x, y, heading)."""
        carla = self._carla
        cx, cy, yaw = cr_to_carla(x, y, heading)
        bb = actor.bounding_box
        c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
        ax = cx - (c * bb.location.x - s * bb.location.y)
        ay = cy - (s * bb.location.x + c * bb.location.y)
        z, pitch = self._ground_z(ax, ay)
        z += max(0.0, bb.extent.z - bb.location.z) + 0.02
        return carla.Transform(
            carla.Location(x=ax, y=ay, z=z), carla.Rotation(pitch=pitch, yaw=yaw)
        )

    def _spawn(self, bp_id: str, k: int):
        """Spawn a blueprint out of the way (no spawn collisions), physics off; None on failure."""
        carla = self._carla
        library = self.world.get_blueprint_library()
        bp = library.find(bp_id)
        if bp.has_attribute("role_name"):
            bp.set_attribute("role_name", "stylevla")
        if bp.has_attribute("is_invincible"):
            bp.set_attribute("is_invincible", "true")
        parking = carla.Transform(carla.Location(x=0.0, y=0.0, z=2000.0 + 10.0 * k))
        actor = self.world.try_spawn_actor(bp, parking)
        if actor is not None:
            actor.set_simulate_physics(False)
        return actor

    def _spawn_trees(self, positions: np.ndarray, seed: int) -> list[int]:
        carla = self._carla
        library = self.world.get_blueprint_library()
        props = list(library.filter("static.prop.*"))
        for word in ("tree", "bush", "plant"):
            pool = [bp for bp in props if word in bp.id]
            if pool:
                break
        else:
            log.warning("the CARLA server offers no tree, bush or plant props; no vegetation")
            return []
        rng = np.random.default_rng(seed)
        batch = []
        for x, y in positions:
            cx, cy, _ = cr_to_carla(x, y, 0.0)
            z, _ = self._ground_z(cx, cy)
            bp = pool[int(rng.integers(len(pool)))]
            tf = carla.Transform(
                carla.Location(x=cx, y=cy, z=z), carla.Rotation(yaw=float(rng.uniform(0, 360)))
            )
            batch.append(carla.command.SpawnActor(bp, tf))
        ids = [r.actor_id for r in self.client.apply_batch_sync(batch, False) if not r.error]
        return ids

    def replay(
        self,
        episode: Episode,
        instances_by_time: Mapping[int, Sequence[dict]],
        camera: CameraSpec = CameraSpec(),
        out_dir: Path = Path("renders/fpv"),
        vegetation: bool = True,
        overwrite: bool = False,
        settle_ticks: int = 1,
    ) -> ReplayResult:
        """Replay ``episode`` and write ``out_dir/<instance_id>.png`` for every instance row.

        ``instances_by_time``: time step (0.1 s grid) → instance rows (dicts with the instance
        schema) of this episode at that step, e.g. one per style. Agents are placed at their
        recorded state of each step; the ego at each row's state (its ``frame``). Frames are
        checked with ``stylevla.render.quality.check_frame``: rejected ones are not written but
        listed with their reason. Existing PNGs are kept unless ``overwrite``. Requires
        ``load_map`` of this episode's map first.
        """
        from stylevla.dataset.store import atomic_write_bytes
        from stylevla.render.quality import check_frame
        from stylevla.render.scene import (
            EGO_HEIGHT,
            EGO_LENGTH,
            EGO_WIDTH,
            scenario_seed,
            scene_for_instance,
        )

        if self.world is None:
            raise RuntimeError("no map loaded: call load_map(convert_to_opendrive(...)) first")
        rows = [r for step in sorted(instances_by_time) for r in instances_by_time[step]]
        foreign = [
            r["instance_id"]
            for r in rows
            if r["scenario_id"] != episode.scenario_id
            or int(r["planning_problem_id"]) != episode.planning_problem_id
        ]
        if foreign:
            raise ValueError(f"{len(foreign)} rows are not of this episode, e.g. {foreign[0]}")
        import cv2

        carla = self._carla
        start = time.perf_counter()
        out_dir = Path(out_dir)
        result = ReplayResult()
        available = {bp.id for bp in self.world.get_blueprint_library().filter("*")}
        spawned: list[Any] = []
        agents: dict[int, Any] = {}
        images: queue.Queue = queue.Queue()
        cam = None
        try:
            ego = self._spawn(
                match_blueprint("car", EGO_LENGTH, EGO_WIDTH, EGO_HEIGHT, available), 0
            )
            if ego is None:
                raise RuntimeError("cannot spawn the ego vehicle")
            spawned.append(ego)
            cam_bp = self.world.get_blueprint_library().find("sensor.camera.rgb")
            cam_bp.set_attribute("image_size_x", str(camera.width))
            cam_bp.set_attribute("image_size_y", str(camera.height))
            cam_bp.set_attribute("fov", str(camera.fov_deg))
            if cam_bp.has_attribute("motion_blur_intensity"):
                cam_bp.set_attribute("motion_blur_intensity", "0.0")
            mount = carla.Transform(
                carla.Location(x=camera.x_m, z=camera.z_m), carla.Rotation(pitch=camera.pitch_deg)
            )
            cam = self.world.spawn_actor(cam_bp, mount, attach_to=ego)
            spawned.append(cam)
            cam.listen(images.put)
            if vegetation:
                seed = scenario_seed(episode.scenario_id)
                tree_ids = self._spawn_trees(
                    tree_positions(episode.scenario.lanelet_network, seed), seed
                )
                spawned.extend(self.world.get_actors(tree_ids))
                result.trees = len(tree_ids)
            for _ in range(3):  # let the camera stream start
                self.world.tick()
            _drain(images)
            # one series per style in time order, so consecutive frames are a video
            rows.sort(key=lambda r: (r["style"], int(r["step"])))
            for row in rows:
                iid = row["instance_id"]
                path = out_dir / f"{iid}.png"
                if path.exists() and not overwrite:
                    result.existing[iid] = path
                    continue
                scene = scene_for_instance(episode, row)
                self._place_agents(scene, agents, available, result)
                ego.set_transform(self._transform(scene.ego.x, scene.ego.y, scene.ego.heading, ego))
                for _ in range(max(0, settle_ticks)):
                    self.world.tick()
                frame = self.world.tick()
                image = _wait_frame(images, frame, self.timeout_s)
                bgra = np.frombuffer(image.raw_data, dtype=np.uint8)
                bgr = bgra.reshape(image.height, image.width, 4)[:, :, :3]
                problem = check_frame(bgr[:, :, ::-1], scene)
                if problem:
                    result.rejected[iid] = problem
                    continue
                ok, png = cv2.imencode(".png", bgr)
                if not ok:
                    result.rejected[iid] = "encode"
                    continue
                result.written[iid] = atomic_write_bytes(path, png.tobytes())
        finally:
            if cam is not None:
                with contextlib.suppress(RuntimeError):
                    cam.stop()
            ids = [a.id for a in spawned] + [a.id for a in agents.values()]
            with contextlib.suppress(RuntimeError):
                self.client.apply_batch_sync([carla.command.DestroyActor(i) for i in ids], False)
        result.seconds = time.perf_counter() - start
        return result

    def _place_agents(self, scene, agents: dict[int, Any], available, result: ReplayResult) -> None:
        """Spawn newly present obstacles, move present ones, destroy the ones that left."""
        present = {}
        for o in scene.obstacles_now():
            if not blueprint_classes(o["type"]):
                continue
            present[o["id"]] = o
        for oid in list(agents):
            if oid not in present:
                with contextlib.suppress(RuntimeError):
                    agents.pop(oid).destroy()
        for oid, o in present.items():
            actor = agents.get(oid)
            if actor is None and oid not in result.agents_not_spawned:
                bp_id = match_blueprint(o["type"], o["length"], o["width"], available=available)
                actor = self._spawn(bp_id, len(agents) + 1)
                if actor is None:
                    result.agents_not_spawned.add(oid)
                    continue
                agents[oid] = actor
            if actor is not None:
                actor.set_transform(self._transform(o["x"], o["y"], o["heading"], actor))


def group_by_time(rows: Sequence[dict]) -> dict[int, list[dict]]:
    """Instance rows keyed by their time step on the 0.1 s grid (``replay``'s input)."""
    out: dict[int, list[dict]] = {}
    for row in rows:
        out.setdefault(round(float(row["time_s"]) / STEP_DT), []).append(row)
    return out


def _drain(q: queue.Queue) -> None:
    with contextlib.suppress(queue.Empty):
        while True:
            q.get_nowait()


def _wait_frame(q: queue.Queue, frame: int, timeout_s: float):
    """The camera image of simulation frame ``frame`` (older ones are dropped)."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise CarlaUnavailable(
                f"the CARLA camera sent no image for frame {frame} in {timeout_s} s"
            )
        try:
            image = q.get(timeout=left)
        except queue.Empty:
            continue
        if image.frame >= frame:
            return image
