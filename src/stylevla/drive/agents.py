"""The other road users of a closed-loop episode: replayed from the log, or reactive (IDM).

Design: ``AgentWorld`` owns a live copy of the episode's ``ObstacleTable`` (the arrays the
renderers, the prompt rows and the collision checks read), so every consumer sees the same
agents. ``replay`` leaves it as recorded (nuPlan's non-reactive CLS-NR). ``reactive`` moves
every dynamic vehicle (not pedestrians, not static obstacles) along its own recorded path — its
lane changes and turns as logged — but chooses its progress on that path each 0.1 s:

- while nothing it must react to is ahead of it, it is exactly where the log has it;
- a leader is the ego, or another agent that has left its log, inside the agent's corridor
  (lateral offset from its path below the two half widths + 0.2 m) and ahead of it on its path;
  ``a_IDM`` is the project's Intelligent Driver Model (``scenarios.synth``'s, with a = 1.6 m/s²,
  b = 2 m/s², T = 1.4 s, s0 = 2 m: the middle of the synthetic cars' ranges) without its
  free-road term (the log says how fast the agent wants to go), towards the leader's speed along
  the agent's path; the agent leaves its log when ``a_IDM`` brakes (the leader is closer than
  the desired gap) harder than the log does;
- once it has left its log (its IDM term was the smaller) it drives by ``min(a_track, a_IDM)``
  with ``a_track`` steering it back to its log (``a_log + (v_log − v) + 0.25 (s_log − s)``), and
  rejoins the log when it is within 0.1 m and 0.2 m/s of it.

Agents keep the existence window of their log (they appear and vanish when it says). Agents that
stay on their log (everyone the ego never bothers) move exactly as in ``replay``; which
scenarios have reactive agents at all is ``len(world.reactive)`` (recorded per episode): the
files with dynamic vehicles that are recorded for at least two steps.
"""

from __future__ import annotations

import math

import numpy as np

from stylevla.constants import EGO_LENGTH, EGO_WIDTH, STEP_DT
from stylevla.kinematics import wrap_angle
from stylevla.scenarios.load import EgoState, Episode, ObstacleTable
from stylevla.scenarios.synth import _idm_acc as idm_acceleration

AGENT_MODES: tuple[str, ...] = ("replay", "reactive")
#: Obstacle types that react (CommonRoad ``ObstacleType`` values); the rest are replayed.
REACTIVE_TYPES = frozenset(
    {"car", "truck", "bus", "motorcycle", "bicycle", "taxi", "priorityVehicle", "parkedVehicle"}
)
#: IDM parameters of reactive agents (see the module docstring).
IDM_A_MAX = 1.6
IDM_HEADWAY_S = 1.4
IDM_S0_M = 2.0
#: How far ahead on its path an agent looks for a leader (m).
LOOK_AHEAD_M = 80.0
#: Lateral margin of an agent's corridor beyond the two half widths (m).
CORRIDOR_MARGIN_M = 0.2
#: Within these of its log an agent rejoins it (m, m/s).
REJOIN_S_M = 0.1
REJOIN_V = 0.2
#: Gains steering an agent back to its log (1/s, 1/s²).
K_V_LOG = 1.0
K_S_LOG = 0.25
#: Strongest braking of an agent (m/s²), as the synthetic traffic's IDM clips it.
MAX_BRAKE = 8.0


class AgentWorld:
    """The live obstacle table of one episode and the rule that moves it (module docstring)."""

    def __init__(
        self,
        episode: Episode,
        mode: str = "replay",
        ego_length: float = EGO_LENGTH,
        ego_width: float = EGO_WIDTH,
    ) -> None:
        if mode not in AGENT_MODES:
            raise ValueError(f"unknown agents {mode!r}; choose from {', '.join(AGENT_MODES)}")
        log = episode.obstacles
        self.mode = mode
        self.log = log
        self.ego_length, self.ego_width = ego_length, ego_width
        self.table = ObstacleTable(
            ids=log.ids,
            types=log.types,
            length=log.length,
            width=log.width,
            static=log.static,
            x=log.x.copy(),
            y=log.y.copy(),
            heading=log.heading.copy(),
            v=log.v.copy(),
            polygons=log.polygons,
        )
        self.reactive: list[int] = []
        self._paths: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._s_log: dict[int, np.ndarray] = {}
        if mode == "reactive":
            for k in range(len(log.ids)):
                if log.static[k] or log.types[k] not in REACTIVE_TYPES:
                    continue
                steps = np.flatnonzero(np.isfinite(log.x[k]))
                if len(steps) < 2:
                    continue
                self.reactive.append(k)
                self._prepare_path(k, steps)
        self.s = {k: np.nan for k in self.reactive}
        self.v = {k: np.nan for k in self.reactive}
        self.off_log: set[int] = set()
        #: agent index -> the first step it left its log (for tests and the episode record)
        self.left_log_at: dict[int, int] = {}

    # ---------------------------------------------------------------- paths
    def _prepare_path(self, k: int, steps: np.ndarray) -> None:
        """Arc length of agent ``k``'s log (per step) and its path polyline (distinct points)."""
        log = self.log
        xy = np.column_stack([log.x[k, steps], log.y[k, steps]])
        seg = np.hypot(*np.diff(xy, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        s_full = np.full(log.n_steps, np.nan)
        s_full[steps] = s
        self._s_log[k] = s_full
        keep = np.concatenate([[True], seg > 1e-6])
        heading = np.unwrap(log.heading[k, steps][keep])
        self._paths[k] = (s[keep], xy[keep], heading)

    def _pose(self, k: int, s: float) -> tuple[float, float, float]:
        ps, pxy, ph = self._paths[k]
        if len(ps) == 1:
            return float(pxy[0, 0]), float(pxy[0, 1]), float(ph[0])
        return (
            float(np.interp(s, ps, pxy[:, 0])),
            float(np.interp(s, ps, pxy[:, 1])),
            float(np.interp(s, ps, ph)),
        )

    def _project(
        self, k: int, s_now: float, xy: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s along agent k's path, signed lateral offset, path heading) of points ``xy`` (M, 2),
        searched on the path from 5 m behind ``s_now`` to ``LOOK_AHEAD_M`` ahead."""
        ps, pxy, ph = self._paths[k]
        m = len(xy)
        if len(ps) < 2:
            return np.full(m, np.nan), np.full(m, np.nan), np.full(m, np.nan)
        lo = max(0, int(np.searchsorted(ps, s_now - 5.0)) - 1)
        hi = min(len(ps), int(np.searchsorted(ps, s_now + LOOK_AHEAD_M)) + 1)
        if hi - lo < 2:
            lo, hi = max(0, hi - 2), min(len(ps), lo + 2)
        a, b = pxy[lo : hi - 1], pxy[lo + 1 : hi]
        d = b - a
        length2 = np.maximum((d * d).sum(axis=1), 1e-12)
        rel = xy[:, None, :] - a[None]
        u = np.clip((rel * d[None]).sum(axis=2) / length2, 0.0, 1.0)
        foot = a[None] + u[..., None] * d[None]
        dist = np.hypot(*(xy[:, None, :] - foot).transpose(2, 0, 1))
        j = np.argmin(dist, axis=1)
        rows = np.arange(m)
        seg_len = np.sqrt(length2[j])
        s = ps[lo + j] + u[rows, j] * seg_len
        tangent = d[j] / seg_len[:, None]
        off = xy - foot[rows, j]
        lateral = tangent[:, 0] * off[:, 1] - tangent[:, 1] * off[:, 0]
        heading = ph[lo + j] + u[rows, j] * (ph[lo + j + 1] - ph[lo + j])
        return s, lateral, heading

    # ---------------------------------------------------------------- stepping
    def step(self, t: int, ego: EgoState) -> None:
        """Move the agents from step ``t`` to ``t + 1``; ``ego`` is the ego's state at ``t``."""
        if self.mode == "replay" or not self.reactive:
            return
        log, live = self.log, self.table
        if t + 1 >= log.n_steps:
            return
        present_now = [k for k in self.reactive if np.isfinite(log.x[k, t])]
        # leaders' states at t: the ego and every agent off its log
        lead_xy = [np.array([ego.x, ego.y])]
        lead_h, lead_v = [ego.heading], [ego.v]
        lead_l, lead_w, lead_id = [self.ego_length], [self.ego_width], [-1]
        for k in present_now:
            if k in self.off_log:
                lead_xy.append(np.array([live.x[k, t], live.y[k, t]]))
                lead_h.append(live.heading[k, t])
                lead_v.append(live.v[k, t])
                lead_l.append(log.length[k])
                lead_w.append(log.width[k])
                lead_id.append(k)
        xy = np.stack(lead_xy)
        lh, lv = np.asarray(lead_h), np.asarray(lead_v)
        ll, lw, lid = np.asarray(lead_l), np.asarray(lead_w), np.asarray(lead_id)
        for k in present_now:
            if not np.isfinite(log.x[k, t + 1]):
                continue  # its log ends: it vanishes as recorded
            s_log = self._s_log[k]
            if k in self.off_log:
                s, v = self.s[k], self.v[k]
            else:
                s, v = s_log[t], float(log.v[k, t])
            a_log = (float(log.v[k, t + 1]) - float(log.v[k, t])) / STEP_DT
            gap, vlead = self._leader(k, s, xy, lh, lv, ll, lw, lid)
            a_idm = math.inf
            if math.isfinite(gap):
                a_idm = float(
                    idm_acceleration(v, 1e6, IDM_A_MAX, IDM_HEADWAY_S, IDM_S0_M, gap, vlead)
                )
            if k not in self.off_log:
                if a_idm >= min(a_log, 0.0):  # no leader closer than its desired gap
                    self._set(k, t + 1, on_log=True)
                    continue
                self.off_log.add(k)
                self.left_log_at.setdefault(k, t)
            a_track = a_log + K_V_LOG * (float(log.v[k, t]) - v) + K_S_LOG * (float(s_log[t]) - s)
            a = max(min(a_track, a_idm), -MAX_BRAKE)
            v_next = max(v + a * STEP_DT, 0.0)
            s_next = s + 0.5 * (v + v_next) * STEP_DT
            s_next = min(s_next, float(self._paths[k][0][-1]))
            if abs(s_log[t + 1] - s_next) < REJOIN_S_M and abs(log.v[k, t + 1] - v_next) < REJOIN_V:
                self.off_log.discard(k)
                self._set(k, t + 1, on_log=True)
                continue
            self.s[k], self.v[k] = s_next, v_next
            self._set(k, t + 1, on_log=False)

    def _set(self, k: int, step: int, on_log: bool) -> None:
        live, log = self.table, self.log
        if on_log:
            live.x[k, step], live.y[k, step] = log.x[k, step], log.y[k, step]
            live.heading[k, step], live.v[k, step] = log.heading[k, step], log.v[k, step]
            return
        x, y, h = self._pose(k, self.s[k])
        live.x[k, step], live.y[k, step] = x, y
        live.heading[k, step] = wrap_angle(h)
        live.v[k, step] = self.v[k]

    def _leader(self, k, s, xy, lh, lv, ll, lw, lid) -> tuple[float, float]:
        """Bumper gap to and speed (along agent k's path) of its nearest leader, (inf, 0) if none."""
        mask = lid != k
        if not mask.any():
            return math.inf, 0.0
        xy, lh, lv, ll, lw = xy[mask], lh[mask], lv[mask], ll[mask], lw[mask]
        ax, ay, _ = self._pose(k, s)
        near = np.hypot(xy[:, 0] - ax, xy[:, 1] - ay) < LOOK_AHEAD_M + 10.0
        if not near.any():
            return math.inf, 0.0
        xy, lh, lv, ll, lw = xy[near], lh[near], lv[near], ll[near], lw[near]
        ls, lat, ph = self._project(k, s, xy)
        dth = wrap_angle(lh - ph)
        half_lon = 0.5 * (np.abs(np.cos(dth)) * ll + np.abs(np.sin(dth)) * lw)
        half_lat = 0.5 * (np.abs(np.sin(dth)) * ll + np.abs(np.cos(dth)) * lw)
        ds = ls - s
        inside = np.abs(lat) < 0.5 * self.log.width[k] + half_lat + CORRIDOR_MARGIN_M
        ahead = ds > 0.0
        cand = inside & ahead & np.isfinite(ls)
        if not cand.any():
            return math.inf, 0.0
        gaps = np.where(cand, ds - 0.5 * self.log.length[k] - half_lon, np.inf)
        j = int(np.argmin(gaps))
        return max(float(gaps[j]), 0.05), max(float(lv[j] * math.cos(dth[j])), 0.0)
