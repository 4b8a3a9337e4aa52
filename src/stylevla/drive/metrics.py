"""Closed-loop metrics: per episode, the score in nuPlan's form, aggregates and style order.

Design: the maths are pure functions over the driven states on the 0.1 s grid (``(T, 7)``
``[step, x, y, v, a, heading, steering]``, ``loop.driven_array``) and the live obstacle table;
``episode_metrics`` only slices a ``DriveResult`` into them. Aggregation and the score are
separate steps (as nuPlan separates metrics and their aggregator).

Per episode:
- **progress** along the episode's route (its reference path; each position projected into a
  window around the previous one, so loops are followed), and its ratio to the planner of the
  same style in the same loop (nuPlan's ``ego_progress_along_expert_route`` with the planner as
  the expert: ``min(1, max(p, 0.1) / max(p_ref, 0.1))``, 0 when ``p < −0.1`` m);
- **time to goal**, the **end reason**, the **collision** with its nuPlan fault class
  (``drive.checks``), **off-road**;
- **minimum time to collision**: each step the ego is moving, it and every obstacle whose
  centre is ahead of it are moved on at constant speed and heading in 0.1 s steps up to 3 s; the
  first overlap of their boxes (separating-axis test) is that step's TTC (nuPlan's
  ``time_to_collision_within_bound``, bound 0.95 s);
- **kinematics**: RMS and max |longitudinal acceleration| and jerk of the driven accelerations
  (``dataset.features.trajectory_features`` at 0.1 s, the Table II formulas), max |lateral
  acceleration| (v · yaw rate); **comfort** with nuPlan's bounds on Savitzky–Golay derivatives
  (window 0.9 s, order 2, as nuPlan filters before differentiating): longitudinal acceleration
  in [−4.05, 2.40] m/s², |lateral acceleration| ≤ 4.89 m/s², |yaw rate| ≤ 0.95 rad/s, |yaw
  acceleration| ≤ 1.93 rad/s², |longitudinal jerk| ≤ 4.13 m/s³, |jerk| ≤ 8.37 m/s³ (the
  longitudinal and lateral jerk combined);
- **speed-limit compliance** where the map has limits (MAX_SPEED signs of the lanelets the ego
  is on; a step on several lanelets takes the highest): ``max(0, 1 − ∫ overspeed dt / (2.23 m/s ·
  duration))``; ``None`` on maps without limits;
- **answers**: ticks, failed answers and their classes, the policy's seconds per tick;
- **style features** (Table II of the driving itself): mean speed, RMS acceleration, RMS jerk,
  path length, mean clearance (the gap between the ego's box and the nearest obstacle's box
  within 30 m, averaged over the steps that have one).

**Closed-loop score** (nuPlan's closed-loop form): multipliers — no at-fault collision (0 with
a vehicle or a VRU, 0.5 with an object), drivable area (0 off-road), making progress (0 below
a ratio of 0.2) — times the weighted mean of TTC within bound (5), progress ratio (5),
speed-limit compliance (4, left out of the mean where the map has no limits) and comfort (2).

**Style order** (``style_order``): per scenario the five styles' features of the model's
driving against the planner's own driving of the same scenario: over style pairs and features
where the planner's two drives differ beyond a tolerance, the share where the model's order is
the planner's (``eval.command_response.command_response``, the command-response sign test with
its margin, on these features). The planner against itself scores 1.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import shapely

from stylevla.constants import EGO_LENGTH, EGO_WIDTH, STEP_DT
from stylevla.dataset.features import path_length, trajectory_features
from stylevla.scenarios.load import ObstacleTable
from stylevla.styles import STYLES

# ------------------------------------------------------------------------------ thresholds
#: nuPlan's comfort bounds.
COMFORT_BOUNDS: dict[str, tuple[float, float]] = {
    "lon_acceleration": (-4.05, 2.40),
    "lat_acceleration": (-4.89, 4.89),
    "yaw_rate": (-0.95, 0.95),
    "yaw_acceleration": (-1.93, 1.93),
    "lon_jerk": (-4.13, 4.13),
    "jerk": (0.0, 8.37),
}
SAVGOL_WINDOW = 9
SAVGOL_ORDER = 2
TTC_HORIZON_S = 3.0
TTC_BOUND_S = 0.95
TTC_RANGE_M = 60.0
STOPPED_V = 0.05
#: nuPlan's over-speed normaliser (m/s, about 5 mph).
MAX_OVERSPEED = 2.23
PROGRESS_THRESHOLD_M = 0.1
MIN_PROGRESS_RATIO = 0.2
CLEARANCE_RADIUS_M = 30.0
SCORE_WEIGHTS: dict[str, float] = {"ttc": 5.0, "progress": 5.0, "speed_limit": 4.0, "comfort": 2.0}
#: Style-order features of the driving and the gap beyond which two planner drives differ on one.
ORDER_FEATURES: tuple[str, ...] = (
    "mean_speed",
    "rms_acceleration",
    "rms_jerk",
    "path_length",
    "mean_clearance",
)
ORDER_TOLERANCE: dict[str, float] = {
    "mean_speed": 0.1,
    "rms_acceleration": 0.05,
    "rms_jerk": 0.1,
    "path_length": 0.5,
    "mean_clearance": 0.1,
}


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


# ------------------------------------------------------------------------------ route progress
def route_progress(route: np.ndarray, xy: np.ndarray, window_m: float = 30.0) -> np.ndarray:
    """(T,) arc length along the polyline ``route`` (N, 2) of each position ``xy`` (T, 2): the
    first projected onto the whole route, each next one within ``window_m`` of the previous."""
    route = np.asarray(route, dtype=np.float64)
    xy = np.asarray(xy, dtype=np.float64)
    seg = np.diff(route, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    out = np.empty(len(xy))
    lo, hi = 0, len(seg)
    for i, p in enumerate(xy):
        a, d, ln = route[lo:hi], seg[lo:hi], np.maximum(seg_len[lo:hi], 1e-12)
        u = np.clip(((p - a) * d).sum(axis=1) / ln**2, 0.0, 1.0)
        foot = a + u[:, None] * d
        j = int(np.argmin(np.hypot(*(p - foot).T)))
        out[i] = cum[lo + j] + u[j] * seg_len[lo + j]
        lo = max(0, int(np.searchsorted(cum, out[i] - window_m)) - 1)
        hi = min(len(seg), int(np.searchsorted(cum, out[i] + window_m)) + 1)
    return out


def progress_ratio(progress_m: float, reference_m: float | None) -> float | None:
    """nuPlan's progress ratio of ``progress_m`` to the reference's (None without one)."""
    if reference_m is None or not math.isfinite(reference_m):
        return None
    if progress_m < -PROGRESS_THRESHOLD_M:
        return 0.0
    return min(1.0, max(progress_m, PROGRESS_THRESHOLD_M) / max(reference_m, PROGRESS_THRESHOLD_M))


# ------------------------------------------------------------------------------ kinematics
def _derivative(x: np.ndarray, order: int) -> np.ndarray:
    from scipy.signal import savgol_filter

    if len(x) >= SAVGOL_WINDOW:
        return savgol_filter(x, SAVGOL_WINDOW, SAVGOL_ORDER, deriv=order, delta=STEP_DT)
    out = x
    for _ in range(order):
        out = np.gradient(out, STEP_DT) if len(out) >= 2 else np.zeros_like(out)
    return out


def comfort_profile(v: np.ndarray, heading: np.ndarray) -> dict[str, np.ndarray]:
    """Filtered derivatives of a driven speed and heading profile (0.1 s): longitudinal and
    lateral acceleration, yaw rate and acceleration, longitudinal jerk and the jerk magnitude."""
    v = np.asarray(v, dtype=np.float64)
    h = np.unwrap(np.asarray(heading, dtype=np.float64))
    lon_a = _derivative(v, 1)
    yaw_rate = _derivative(h, 1)
    lat_a = v * yaw_rate
    lon_j = _derivative(v, 2)
    lat_j = np.gradient(lat_a, STEP_DT) if len(lat_a) >= 2 else np.zeros_like(lat_a)
    return {
        "lon_acceleration": lon_a,
        "lat_acceleration": lat_a,
        "yaw_rate": yaw_rate,
        "yaw_acceleration": _derivative(h, 2),
        "lon_jerk": lon_j,
        "jerk": np.hypot(lon_j, lat_j),
    }


def comfort(profile: Mapping[str, np.ndarray]) -> tuple[bool, dict[str, float]]:
    """(within every nuPlan comfort bound, the extreme value of each quantity)."""
    ok = True
    extremes = {}
    for name, (lo, hi) in COMFORT_BOUNDS.items():
        x = np.asarray(profile[name])
        if len(x) == 0:
            continue
        if lo < 0 < hi and abs(lo) == abs(hi):
            extremes[name] = float(np.abs(x).max())
            ok &= extremes[name] <= hi
        elif lo < 0:
            extremes[f"{name}_min"] = float(x.min())
            extremes[f"{name}_max"] = float(x.max())
            ok &= lo <= x.min() and x.max() <= hi
        else:
            extremes[name] = float(x.max())
            ok &= x.max() <= hi
    return bool(ok), extremes


# ------------------------------------------------------------------------------ time to collision
def boxes_overlap(
    c1: np.ndarray,
    h1: np.ndarray,
    half1: np.ndarray,
    c2: np.ndarray,
    h2: np.ndarray,
    half2: np.ndarray,
) -> np.ndarray:
    """Separating-axis test of oriented boxes (broadcasting): centres (..., 2), headings (...),
    half extents (..., 2) as (half length, half width)."""
    axes1 = np.stack(
        [np.stack([np.cos(h1), np.sin(h1)], -1), np.stack([-np.sin(h1), np.cos(h1)], -1)], -2
    )
    axes2 = np.stack(
        [np.stack([np.cos(h2), np.sin(h2)], -1), np.stack([-np.sin(h2), np.cos(h2)], -1)], -2
    )
    d = c2 - c1
    sep = np.zeros(
        np.broadcast_shapes(d.shape[:-1], axes1.shape[:-2], axes2.shape[:-2]), dtype=bool
    )
    for axes in (axes1, axes2):
        for k in range(2):
            axis = axes[..., k, :]
            dist = np.abs((d * axis).sum(-1))
            r1 = half1[..., 0] * np.abs((axes1[..., 0, :] * axis).sum(-1)) + half1[..., 1] * np.abs(
                (axes1[..., 1, :] * axis).sum(-1)
            )
            r2 = half2[..., 0] * np.abs((axes2[..., 0, :] * axis).sum(-1)) + half2[..., 1] * np.abs(
                (axes2[..., 1, :] * axis).sum(-1)
            )
            sep |= dist > r1 + r2
    return ~sep


def min_time_to_collision(
    driven: np.ndarray,
    table: ObstacleTable,
    ego_length: float = EGO_LENGTH,
    ego_width: float = EGO_WIDTH,
    horizon_s: float = TTC_HORIZON_S,
) -> float | None:
    """The smallest TTC over the moving steps of ``driven`` (module docstring); ``None`` when
    nothing was ever on a collision course within the horizon (nuPlan: infinite)."""
    taus = np.arange(1, round(horizon_s / STEP_DT) + 1) * STEP_DT
    half_e = np.array([0.5 * ego_length, 0.5 * ego_width])
    best = math.inf
    for row in driven:
        t, x, y, v, _, h = int(row[0]), row[1], row[2], row[3], row[4], row[5]
        if v < STOPPED_V:
            continue
        idx = table.present(t)
        if len(idx) == 0:
            continue
        ox, oy = table.x[idx, t], table.y[idx, t]
        rel_x = (ox - x) * math.cos(h) + (oy - y) * math.sin(h)
        near = (np.hypot(ox - x, oy - y) < TTC_RANGE_M) & (rel_x > 0.0)
        if not near.any():
            continue
        k = idx[near]
        ov = np.where(table.static[k], 0.0, table.v[k, t])
        oh = table.heading[k, t]
        ego_c = np.stack([x + v * taus * math.cos(h), y + v * taus * math.sin(h)], -1)  # (N, 2)
        obs_c = np.stack(
            [
                table.x[k, t][:, None] + ov[:, None] * taus * np.cos(oh)[:, None],
                table.y[k, t][:, None] + ov[:, None] * taus * np.sin(oh)[:, None],
            ],
            -1,
        )  # (K, N, 2)
        half_o = np.stack([0.5 * table.length[k], 0.5 * table.width[k]], -1)[:, None, :]
        hit = boxes_overlap(
            ego_c[None], np.full((1, len(taus)), h), half_e, obs_c, oh[:, None], half_o
        )
        if hit.any():
            first = int(np.argmax(hit.any(axis=0)))
            best = min(best, float(taus[first]))
    return None if not math.isfinite(best) else best


# ------------------------------------------------------------------------------ clearance
def clearances(
    driven: np.ndarray,
    table: ObstacleTable,
    ego_length: float = EGO_LENGTH,
    ego_width: float = EGO_WIDTH,
) -> np.ndarray:
    """(T,) gap between the ego's box and the nearest obstacle box within 30 m (NaN: none)."""
    from stylevla.scenarios.load import box_polygon

    out = np.full(len(driven), np.nan)
    for i, row in enumerate(driven):
        t, x, y, h = int(row[0]), row[1], row[2], row[5]
        idx = table.present(t)
        if len(idx) == 0:
            continue
        d = np.hypot(table.x[idx, t] - x, table.y[idx, t] - y)
        near = idx[d <= CLEARANCE_RADIUS_M]
        if len(near) == 0:
            continue
        ego = box_polygon(x, y, h, ego_length, ego_width)
        polys = [table.outline(int(k), t) for k in near]
        out[i] = float(shapely.distance(ego, np.array(polys, dtype=object)).min())
    return out


# ------------------------------------------------------------------------------ speed limits
def lanelet_speed_limits(network) -> dict[int, float]:
    """Lanelet id → the lowest MAX_SPEED sign it references (m/s); lanelets without one absent."""
    limits: dict[int, float] = {}
    for lanelet in network.lanelets:
        values = []
        for sign_id in lanelet.traffic_signs or ():
            sign = network.find_traffic_sign_by_id(sign_id)
            if sign is None:
                continue
            for element in sign.traffic_sign_elements:
                if getattr(element.traffic_sign_element_id, "name", "") != "MAX_SPEED":
                    continue
                for value in element.additional_values or ():
                    try:
                        values.append(float(value))
                    except ValueError:
                        continue
        if values:
            limits[int(lanelet.lanelet_id)] = min(values)
    return limits


def speed_limits_along(network, xy: np.ndarray, limits: Mapping[int, float]) -> np.ndarray:
    """(T,) the speed limit at each position: the highest of the lanelets it lies on (NaN: none)."""
    if not limits or len(xy) == 0:
        return np.full(len(xy), np.nan)
    found = network.find_lanelet_by_position([np.asarray(p, dtype=np.float64) for p in xy])
    out = np.full(len(xy), np.nan)
    for i, ids in enumerate(found):
        vals = [limits[j] for j in ids if j in limits]
        if vals:
            out[i] = max(vals)
    return out


def speed_compliance(v: np.ndarray, limit: np.ndarray) -> float | None:
    """nuPlan's speed-limit compliance over the steps that have a limit (None: none has)."""
    has = np.isfinite(limit)
    if not has.any():
        return None
    over = np.maximum(np.asarray(v)[has] - limit[has], 0.0)
    duration = max(has.sum() * STEP_DT, STEP_DT)
    return float(max(0.0, 1.0 - over.sum() * STEP_DT / (MAX_OVERSPEED * duration)))


# ------------------------------------------------------------------------------ score
def closed_loop_score(
    collision: Mapping[str, Any] | None,
    off_road: bool,
    ratio: float | None,
    ttc_ok: bool,
    speed: float | None,
    comfortable: bool,
) -> dict[str, Any]:
    """The score in nuPlan's closed-loop form (module docstring), with its parts."""
    at_fault = 1.0
    if collision is not None and collision.get("at_fault"):
        at_fault = 0.5 if collision.get("class") == "object" else 0.0
    multipliers = {
        "no_at_fault_collision": at_fault,
        "drivable_area": 0.0 if off_road else 1.0,
        "making_progress": 1.0 if ratio is None or ratio >= MIN_PROGRESS_RATIO else 0.0,
    }
    terms = {
        "ttc": 1.0 if ttc_ok else 0.0,
        "progress": 1.0 if ratio is None else float(ratio),
        "speed_limit": speed,
        "comfort": 1.0 if comfortable else 0.0,
    }
    used = {k: v for k, v in terms.items() if v is not None}
    weighted = sum(SCORE_WEIGHTS[k] * v for k, v in used.items()) / sum(
        SCORE_WEIGHTS[k] for k in used
    )
    return {
        "score": float(np.prod(list(multipliers.values())) * weighted),
        "multipliers": multipliers,
        "terms": terms,
        "weighted_mean": float(weighted),
    }


# ------------------------------------------------------------------------------ per episode
def style_features(driven: np.ndarray, clearance: np.ndarray) -> dict[str, float | None]:
    """The Table II features of the driving (module docstring)."""
    feats = trajectory_features(driven[:, 3], driven[:, 4], STEP_DT)
    clear = clearance[np.isfinite(clearance)]
    return {
        "mean_speed": float(feats[0]),
        "rms_acceleration": float(feats[2]),
        "rms_jerk": float(feats[4]),
        "path_length": float(path_length(driven[:, 1:3])),
        "mean_clearance": float(clear.mean()) if len(clear) else None,
    }


def episode_metrics(result, reference_progress_m: float | None = None) -> dict[str, Any]:
    """Every per-episode number of a ``loop.DriveResult`` (module docstring); the progress ratio
    needs the planner's progress of the same style (``reference_progress_m``)."""
    from stylevla.drive.loop import driven_array

    driven = driven_array(result.states)
    episode, table = result.episode, result.table
    s = route_progress(episode.reference_path, driven[:, 1:3])
    progress = float(s[-1] - s[0])
    duration = (driven[-1, 0] - driven[0, 0]) * STEP_DT
    feats6 = trajectory_features(driven[:, 3], driven[:, 4], STEP_DT)
    jerk = np.diff(driven[:, 4]) / STEP_DT if len(driven) >= 2 else np.zeros(0)
    profile = comfort_profile(driven[:, 3], driven[:, 5])
    comfortable, extremes = comfort(profile)
    ttc = min_time_to_collision(driven, table)
    network = episode.scenario.lanelet_network
    limits = lanelet_speed_limits(network)
    limit = speed_limits_along(network, driven[:, 1:3], limits)
    speed = speed_compliance(driven[:, 3], limit)
    clearance = clearances(driven, table)
    ticks = result.ticks
    failures = Counter(t["failure"] for t in ticks if not t["ok"])
    seconds = np.array([t["seconds"] for t in ticks]) if ticks else np.zeros(0)
    ratio = progress_ratio(progress, reference_progress_m)
    collision = result.collision
    off_road = result.end_reason == "off_road"
    ttc_ok = ttc is None or ttc >= TTC_BOUND_S
    score = closed_loop_score(collision, off_road, ratio, ttc_ok, speed, comfortable)
    return {
        "end_reason": result.end_reason,
        "goal_reached": result.end_reason == "goal",
        "collision": collision is not None,
        "at_fault_collision": bool(collision and collision["at_fault"]),
        "off_road": off_road,
        "max_off_road_m": float(result.off_road_m),
        "duration_s": float(duration),
        "time_to_goal_s": float(duration) if result.end_reason == "goal" else None,
        "progress_m": progress,
        "reference_progress_m": _finite(reference_progress_m),
        "progress_ratio": ratio,
        "min_ttc_s": ttc,
        "ttc_within_bound": bool(ttc_ok),
        "a_rms": float(feats6[2]),
        "a_max_abs": float(feats6[3]),
        "jerk_rms": float(feats6[4]),
        "jerk_max_abs": float(np.abs(jerk).max()) if len(jerk) else 0.0,
        "lat_acceleration_max_abs": float(np.abs(profile["lat_acceleration"]).max()),
        "comfortable": comfortable,
        "comfort_extremes": extremes,
        "has_speed_limits": bool(np.isfinite(limit).any()),
        "speed_compliance": speed,
        "max_overspeed": _finite(float(np.nanmax(driven[:, 3] - limit)))
        if np.isfinite(limit).any()
        else None,
        "ticks": len(ticks),
        "answer_failures": int(sum(failures.values())),
        "failure_classes": dict(failures),
        "tick_seconds_mean": float(seconds.mean()) if len(seconds) else None,
        "tick_seconds_median": float(np.median(seconds)) if len(seconds) else None,
        "tick_seconds_max": float(seconds.max()) if len(seconds) else None,
        "features": style_features(driven, clearance),
        **score,
    }


# ------------------------------------------------------------------------------ aggregates
def _mean(values: Sequence[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(vals)) if vals else None


def _rate(flags: Sequence[bool]) -> float | None:
    return float(np.mean(flags)) if len(flags) else None


def aggregate(metrics: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Rates and means over episodes' metrics (one model, one style or all)."""
    m = list(metrics)
    ticks = sum(e["ticks"] for e in m)
    failures = sum(e["answer_failures"] for e in m)
    classes: Counter = Counter()
    for e in m:
        classes.update(e["failure_classes"])
    return {
        "episodes": len(m),
        "goal_rate": _rate([e["goal_reached"] for e in m]),
        "collision_rate": _rate([e["collision"] for e in m]),
        "at_fault_collision_rate": _rate([e["at_fault_collision"] for e in m]),
        "off_road_rate": _rate([e["off_road"] for e in m]),
        "score": _mean([e["score"] for e in m]),
        "progress_ratio": _mean([e["progress_ratio"] for e in m]),
        "time_to_goal_s": _mean([e["time_to_goal_s"] for e in m]),
        "ttc_within_bound_rate": _rate([e["ttc_within_bound"] for e in m]),
        "min_ttc_s": _mean([e["min_ttc_s"] for e in m]),
        "comfort_rate": _rate([e["comfortable"] for e in m]),
        "speed_compliance": _mean([e["speed_compliance"] for e in m]),
        "a_rms": _mean([e["a_rms"] for e in m]),
        "jerk_rms": _mean([e["jerk_rms"] for e in m]),
        "jerk_max_abs": _mean([e["jerk_max_abs"] for e in m]),
        "lat_acceleration_max_abs": _mean([e["lat_acceleration_max_abs"] for e in m]),
        "answer_failure_rate": failures / ticks if ticks else None,
        "failure_classes": dict(classes),
        "tick_seconds_mean": _mean([e["tick_seconds_mean"] for e in m]),
        "tick_seconds_median": float(
            np.median([e["tick_seconds_median"] for e in m if e["tick_seconds_median"] is not None])
        )
        if any(e["tick_seconds_median"] is not None for e in m)
        else None,
        "end_reasons": dict(Counter(e["end_reason"] for e in m)),
        "features": {f: _mean([e["features"][f] for e in m]) for f in ORDER_FEATURES},
    }


def style_order(
    model: Mapping[tuple[str, int], Mapping[str, Mapping[str, Any]]],
    reference: Mapping[tuple[str, int], Mapping[str, Mapping[str, Any]]],
) -> dict[str, Any]:
    """Style-order agreement (module docstring) of ``model``'s driving with the planner's:
    both map (scenario id, planning problem id) → style → that episode's style features."""
    from stylevla.eval.command_response import command_response

    keys = sorted(set(model) & set(reference))
    if not keys:
        return {"scenarios": 0, "pooled": None, "per_scenario_mean": None}
    nf = len(ORDER_FEATURES)
    pred = np.full((len(keys), len(STYLES), nf), np.nan)
    gt = np.full((len(keys), len(STYLES), nf), np.nan)
    valid = np.zeros((len(keys), len(STYLES)), dtype=bool)
    for s, key in enumerate(keys):
        for j, style in enumerate(STYLES):
            mine, ref = model[key].get(style), reference[key].get(style)
            if mine is None or ref is None:
                continue
            pred[s, j] = [np.nan if mine.get(f) is None else mine[f] for f in ORDER_FEATURES]
            gt[s, j] = [np.nan if ref.get(f) is None else ref[f] for f in ORDER_FEATURES]
            valid[s, j] = True
    kw = {"tol": ORDER_TOLERANCE, "features": ORDER_FEATURES}
    pooled = command_response(pred, np.where(valid[..., None], gt, np.nan), valid, **kw)
    per = []
    for s in range(len(keys)):
        r = command_response(
            pred[s : s + 1],
            np.where(valid[s : s + 1, :, None], gt[s : s + 1], np.nan),
            valid[s : s + 1],
            **kw,
        )
        if r["pooled"]["cases"]:
            per.append(r["pooled"]["rate"])
    return {
        "scenarios": len(keys),
        "scenarios_with_cases": len(per),
        "pooled": pooled["pooled"],
        "per_feature": {f: pooled["features"][f] for f in ORDER_FEATURES},
        "per_pair": pooled["pairs"],
        "per_scenario_mean": float(np.mean(per)) if per else None,
        "tolerance": pooled["tolerance"],
        "margin": pooled["margin"],
    }
