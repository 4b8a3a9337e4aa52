"""Recovery rollouts (DART, Laskey et al. 2017): noise in the executed motion, the planner labels.

A model trained on the planner's answers at the planner's own states never sees a state off the
planner's path, so in closed loop each small error moves it where no sample shows the way back
(docs/closed_loop.md, "What limits the compact models"). DART injects noise into the motion the
expert executes while the expert still labels every state it reaches. Here the planner replans
every 0.5 s as in ``planner.rollout``; in a recovery rollout the state it reaches after each
tick is perturbed, and it plans the next tick from the perturbed state: the executed history is
the perturbed path and the planner's answer from there is the way back.

Noise model (``RecoveryNoise``; one independent stream per style of a rollout, seeded by
``recovery_seed``): three AR(1) processes per 0.5 s tick k,
``e_k = rho * e_{k-1} + sigma * N(0, 1)``, clipped to ``±limit``:

- lateral offset ``d_k`` along the path normal (the normal of the executed trajectory's heading
  at the end of the tick, positive to the left): sigma 0.2 m, stationary std 0.28 m per tick,
  limit 0.8 m. With rho = 0.7 successive ticks tend to push the same way, so the ego drifts
  ~0.2-1 m over a few ticks before the planner's correction wins, as the compact models' drift in
  closed loop (median 0.23 / 0.45 / 1.01 m from the route at 3 / 4 / 6 s);
- heading error: sigma 0.02 rad (stationary 0.028 rad, 1.6°), limit 0.1 rad;
- speed error: sigma 0.5 m/s (stationary 0.7 m/s, excursions of 1-2 m/s), limit 2 m/s; the
  perturbed speed is never below 0.

Each tick's perturbation ramps in linearly over the tick's five 0.1 s states (fraction i / 5 at
state i, the full perturbation at the tick's end, which is the next planning state), so the
history the next instance records is a continuous drift, not a jump. Acceleration and steering
are the executed ones. The first planning state (the episode's initial state) is not perturbed.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, replace

import numpy as np

from stylevla.kinematics import wrap_angle
from stylevla.scenarios.load import EgoState
from stylevla.styles import STYLES


@dataclass(frozen=True)
class RecoveryNoise:
    """The AR(1) noise of a recovery rollout (module docstring), per 0.5 s tick."""

    rho: float = 0.7
    lateral_sigma_m: float = 0.2
    lateral_limit_m: float = 0.8
    heading_sigma_rad: float = 0.02
    heading_limit_rad: float = 0.1
    speed_sigma_mps: float = 0.5
    speed_limit_mps: float = 2.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.rho < 1.0:
            raise ValueError(f"rho must be in [0, 1), got {self.rho}")
        for name, value in vars(self).items():
            if name != "rho" and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")


def recovery_seed(seed: int, scenario_id: str, planning_problem_id: int, rollout: int) -> int:
    """The seed of recovery rollout ``rollout`` (1 … K) of one planning problem: a 63-bit
    integer from the build seed, the scenario id, the problem id and the rollout index (CRC-32
    based, the same on every machine and Python version)."""
    text = f"{int(seed)}|{scenario_id}|{int(planning_problem_id)}|{int(rollout)}".encode()
    return (zlib.crc32(text) << 31 | zlib.crc32(text[::-1]) >> 1) & (2**63 - 1)


class TickPerturbation:
    """The noise stream of one style of one recovery rollout: ``apply`` perturbs one tick.

    The stream of ``style`` is ``numpy.random.default_rng([seed, style index])``, so the five
    styles of a rollout get independent noise and each is reproducible from ``seed`` alone.
    """

    def __init__(self, seed: int, style: str, noise: RecoveryNoise | None = None) -> None:
        self.noise = noise or RecoveryNoise()
        self.rng = np.random.default_rng([int(seed), STYLES.index(style)])
        self.offset = np.zeros(3)  # lateral [m], heading [rad], speed [m/s]

    def _draw(self) -> np.ndarray:
        n = self.noise
        sigma = np.array([n.lateral_sigma_m, n.heading_sigma_rad, n.speed_sigma_mps])
        limit = np.array([n.lateral_limit_m, n.heading_limit_rad, n.speed_limit_mps])
        self.offset = np.clip(
            n.rho * self.offset + sigma * self.rng.standard_normal(3), -limit, limit
        )
        return self.offset

    def apply(self, executed: list[EgoState], end: EgoState) -> tuple[list[EgoState], EgoState]:
        """Perturb one tick: ``executed`` are its 0.1 s states from the planning state (index 0,
        left as it is) on, ``end`` the state it reaches. Returns both perturbed (module
        docstring: the offset ramps in over the tick)."""
        d, dh, dv = (float(e) for e in self._draw())
        n = len(executed)

        def shift(s: EgoState, f: float) -> EgoState:
            return replace(
                s,
                x=float(s.x - f * d * math.sin(s.heading)),
                y=float(s.y + f * d * math.cos(s.heading)),
                heading=float(wrap_angle(s.heading + f * dh)),
                v=float(max(0.0, s.v + f * dv)),
            )

        return [shift(s, i / n) for i, s in enumerate(executed)], shift(end, 1.0)
