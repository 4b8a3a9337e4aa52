"""The five driving styles and the cost weights of the paper's Table I.

Styles differ only in the six weights below; every other cost term of the planner is identical
across styles (see ``stylevla.planner.frenet.SHARED_COST_WEIGHTS``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STYLES: tuple[str, ...] = ("default", "balanced", "comfort", "sporty", "safety")

#: Order of the style-specific cost terms (columns of ``STYLE_WEIGHT_MATRIX``).
STYLE_COST_TERMS: tuple[str, ...] = (
    "longitudinal_jerk",
    "lateral_jerk",
    "velocity_offset",
    "distance_to_obstacles",
    "phantom_risk",
    "visibility_seeking",
)


@dataclass(frozen=True)
class StyleWeights:
    """Table I: kinematic (w_kin) and external-perception (w_ext) weights of one style."""

    longitudinal_jerk: float
    lateral_jerk: float
    velocity_offset: float
    distance_to_obstacles: float
    phantom_risk: float
    visibility_seeking: float

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, t) for t in STYLE_COST_TERMS], dtype=np.float64)


#: Table I of the paper, verbatim.
TABLE_I: dict[str, StyleWeights] = {
    "comfort": StyleWeights(0.80, 0.80, 0.30, 0.30, 3.0, 0.0),
    "balanced": StyleWeights(0.50, 0.50, 0.60, 0.80, 5.0, 0.5),
    "sporty": StyleWeights(0.25, 0.25, 1.00, 0.60, 4.0, 0.8),
    "safety": StyleWeights(0.40, 0.40, 0.30, 2.00, 8.0, 1.5),
    "default": StyleWeights(0.20, 0.20, 1.00, 0.00, 5.0, 0.0),
}


def parse_styles(text: str | None) -> tuple[str, ...]:
    """Parse a comma-separated style list (``None`` or empty: all five), keeping canonical order."""
    if not text:
        return STYLES
    wanted = {s.strip().lower() for s in text.split(",") if s.strip()}
    unknown = sorted(wanted - set(STYLES))
    if unknown:
        raise ValueError(f"unknown style(s) {unknown}; choose from {', '.join(STYLES)}")
    return tuple(s for s in STYLES if s in wanted)
