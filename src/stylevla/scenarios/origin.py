"""Where a scenario comes from: its map, its country and the source of its traffic.

Design: one home for the three facts that group scenarios across stages — the export splits by
map, ``stats`` tables instances per traffic source and per country, the build records them. They
are read off the scenario id and the file's own ``source`` attribute (commonroad-io's
``Scenario.source``), so any CommonRoad file gets them, not only the files of a corpus with a
manifest.

- **Map**: the scenario id up to its second number (``DEU_Flensburg-1`` for
  ``DEU_Flensburg-1_3_T-1``), without the cooperative prefix ``C-``: scenarios of one map share
  their road network. An id without that pattern (``DEU_test_standstill``) is its own map, and so
  is every synthetic scenario (each has a road of its own).
- **Country**: the id's first three letters (``ZAM`` for made-up maps).
- **Traffic source**: the ``source`` attribute mapped to the recorded data set or simulator it
  names (highD, SinD, inD, exiD, MONA, NGSIM, Scenario Factory, SUMO), else ``other``.
"""

from __future__ import annotations

import re

#: The traffic-source groups, in the order tables list them; ``synthetic`` for generated files.
TRAFFIC_SOURCES: tuple[str, ...] = (
    "highD",
    "inD",
    "exiD",
    "SinD",
    "MONA",
    "NGSIM",
    "Scenario Factory",
    "SUMO",
    "other",
    "synthetic",
)
#: Substrings of the (lower-cased) ``source`` attribute naming each group, checked in this order
#: (SinD before inD: "... in China (SIND)"; the Scenario Factory before plain SUMO).
_SOURCE_PATTERNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("highD", ("highd",)),
    ("SinD", ("(sind)", "sind dataset")),
    ("exiD", ("exid",)),
    ("inD", ("(ind)", "ind-dataset", "ind dataset")),
    ("MONA", ("mona",)),
    ("NGSIM", ("ngsim",)),
    ("Scenario Factory", ("scenario factory",)),
    ("SUMO", ("sumo",)),
)
_MAP_RE = re.compile(r"^(?:C-)?([A-Z]{3}_[^_]*?-\d+)(?:_|$)")


def traffic_source(source_attr: str | None, synthetic: bool = False) -> str:
    """The group (one of ``TRAFFIC_SOURCES``) of a file's ``source`` attribute."""
    if synthetic:
        return "synthetic"
    text = (source_attr or "").lower()
    for name, needles in _SOURCE_PATTERNS:
        if any(n in text for n in needles):
            return name
    return "other"


def map_id(scenario_id: str, synthetic: bool = False) -> str:
    """The map of a scenario id: up to its second number, without ``C-`` (see the module doc)."""
    if synthetic:
        return scenario_id
    m = _MAP_RE.match(scenario_id)
    return m.group(1) if m else scenario_id


def country(scenario_id: str) -> str:
    """The country code of a scenario id (its first three letters, ``C-`` skipped)."""
    sid = scenario_id[2:] if scenario_id.startswith("C-") else scenario_id
    return sid[:3] if len(sid) >= 3 and sid[3:4] == "_" else "unknown"
