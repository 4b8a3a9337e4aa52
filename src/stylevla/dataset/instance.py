"""The planning instance: one row of ``DATA_DIR/instances/*.parquet`` (shared/DESIGN.md).

A row is a plain ``dict`` matching ``INSTANCE_SCHEMA``; ``make_instance_id`` and the constants here
are the single place where field names and layouts are fixed, so every stage reads the same thing.

Layouts (all in the ego frame of the instance: origin at the ego centre, x along its heading):
- ``ego_history``: 6 rows ``[t, x, y, v, a, heading]`` for t = -0.5 ... 0.0 s (10 Hz);
- ``future`` and each ``style_futures[style]``: rows ``[t, x, y, v, a, heading]`` for
  t = 0.5 ... H s (2 Hz);
- ``agents``: up to 10 structs, nearest first;
- ``features``: ``FEATURE_NAMES`` of the chosen trajectory (paper, Stage 2).

Optional columns (``OPTIONAL_SCHEMA``): ``recovery`` (the row comes from a recovery rollout,
``planner.recovery``) and ``recovery_seed`` (that rollout's seed). A shard carries them only when
one of its rows is a recovery row (``store.table_to_parquet_bytes`` leaves them out otherwise), so
datasets built without recovery rollouts are byte-identical to those of earlier versions; readers
get ``recovery`` false and ``recovery_seed`` null where a shard has no such column.
"""

from __future__ import annotations

import pyarrow as pa

from stylevla.constants import FUTURE_DT, STEP_DT  # noqa: F401  (the contract's time steps)
from stylevla.styles import STYLES

HISTORY_STEPS = 6  # t = -0.5 ... 0.0 at STEP_DT
MAX_AGENTS = 10
AGENT_RADIUS = 30.0
STATE_COLUMNS = ("t", "x", "y", "v", "a", "heading")
#: Numbers of one state, ``[x, y, v, a, heading]`` (paper eq. 1): the columns after t.
STATE_DIM = len(STATE_COLUMNS) - 1
FEATURE_NAMES = ("v_mean", "v_std", "a_rms", "a_abs_max", "j_rms", "j_std")
CONFORMANCE_THRESHOLD = 80.0

_rows = pa.list_(pa.list_(pa.float64()))

AGENT_TYPE = pa.struct(
    [
        ("id", pa.int64()),
        ("type", pa.string()),
        ("x", pa.float64()),
        ("y", pa.float64()),
        ("v", pa.float64()),
        ("heading", pa.float64()),
        ("length", pa.float64()),
        ("width", pa.float64()),
    ]
)

GOAL_TYPE = pa.struct(
    [
        ("kind", pa.string()),  # "shape" | "lanelet" | "route_end" (no positional goal)
        ("x", pa.float64()),
        ("y", pa.float64()),
        ("polygon", _rows),  # [[x, y], ...] in the ego frame; empty if the goal has no shape
        ("time_min_s", pa.float64()),  # relative to the instance time; null if not given
        ("time_max_s", pa.float64()),
        ("v_min", pa.float64()),
        ("v_max", pa.float64()),
    ]
)

FRAME_TYPE = pa.struct([("x0", pa.float64()), ("y0", pa.float64()), ("theta0", pa.float64())])

INSTANCE_SCHEMA = pa.schema(
    [
        ("instance_id", pa.string()),
        ("scenario_id", pa.string()),
        ("planning_problem_id", pa.int64()),
        ("style", pa.string()),
        ("step", pa.int32()),
        ("time_s", pa.float64()),
        ("source", pa.string()),
        ("source_sha256", pa.string()),
        ("horizon_s", pa.float64()),
        ("ego_history", _rows),
        ("agents", pa.list_(AGENT_TYPE)),
        ("goal", GOAL_TYPE),
        ("future", _rows),
        ("style_futures", pa.struct([(s, _rows) for s in STYLES])),
        ("style_gap", pa.struct([(s, pa.float64()) for s in STYLES])),
        ("frame", FRAME_TYPE),
        ("features", pa.list_(pa.float64())),
        ("conformance", pa.float64()),
        ("kept", pa.bool_()),
        ("bev_path", pa.string()),
        ("fpv_path", pa.string()),
    ]
)


#: Columns only recovery datasets write (module docstring), with the value a reader fills in.
OPTIONAL_SCHEMA = pa.schema([("recovery", pa.bool_()), ("recovery_seed", pa.int64())])
OPTIONAL_DEFAULTS = {"recovery": False, "recovery_seed": None}
#: Every column a reader may ask for.
FULL_SCHEMA = pa.schema([*INSTANCE_SCHEMA, *OPTIONAL_SCHEMA])


def make_instance_id(
    scenario_id: str, planning_problem_id: int, style: str, step: int, recovery: int = 0
) -> str:
    """``{scenario_id}__{planning_problem_id}__{style}__{step:04d}`` (unique, file-name safe);
    a row of recovery rollout ``recovery`` (1 … K) ends in ``-r{recovery}``."""
    suffix = f"-r{recovery}" if recovery else ""
    return f"{scenario_id}__{planning_problem_id}__{style}__{step:04d}{suffix}"


def split_instance_id(instance_id: str) -> tuple[str, int, str, int, int] | None:
    """``(scenario_id, planning_problem_id, style, step, recovery)`` of an id written by
    ``make_instance_id`` (recovery 0 for a clean rollout's row), None for another id."""
    parts = instance_id.rsplit("__", 3)
    if len(parts) != 4 or not parts[1].lstrip("-").isdigit():
        return None
    step, sep, rollout = parts[3].partition("-r")
    if not step.isdigit() or (sep and not rollout.isdigit()):
        return None
    return parts[0], int(parts[1]), parts[2], int(step), int(rollout) if sep else 0
