"""Train/val/test splits by map (default) or by scenario, and a report of their balance.

Design: a scenario's instances are strongly correlated (same road, same traffic, consecutive
steps, all five styles from the same states), so whole scenarios go to one split; otherwise the
test set would measure memorisation. Scenarios of one map (``scenarios.origin.map_id``:
``DEU_Flensburg-1`` for ``DEU_Flensburg-1_3_T-1``) share their roads, so by default whole maps
go to one split and no map is in two (a test on a seen road measures the road, not the model);
synthetic scenarios are their own maps.

Without weights the assignment is a seeded permutation of the sorted unique groups (maps or
scenario ids) cut at the ratio boundaries: the ratios are shares of groups. Real maps differ in
size by three orders of magnitude (a MONA map holds thousands of instances, a Scenario Factory
map tens), so shares of maps can leave the training split with a tenth of the data: the export
passes each scenario's instance count as its weight, and the ratios become shares of instances,
whole groups at a time (``balance_groups``: groups heavier than a quarter of the smallest
split's target go first, heaviest first, each to the split furthest below its target; the rest
follow in the seeded order, the same way, so the seed still varies the split). The export weighs
every instance of the dataset, not only the exported ones, so an export with ``--all`` or
without the ambiguity filter puts every map in the same split as the default export (no map of
one export's test split is in another's training split). Either way the result depends only on
the ids, their weights and the seed, not on the order in which rows are read; the report gives
what the splits hold in samples.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from stylevla.scenarios.origin import map_id
from stylevla.styles import STYLES

SPLITS: tuple[str, ...] = ("train", "val", "test")
#: What a split keeps together: every scenario of a map (default), or each scenario.
SPLIT_BY: tuple[str, ...] = ("map", "scenario")
#: Order in which splits are filled when there are fewer scenarios than splits: training needs
#: data first, and the test split is what evaluation reads.
_SMALL_PRIORITY: tuple[int, ...] = (0, 2, 1)


def check_ratios(ratios: Sequence[float]) -> tuple[float, float, float]:
    """``ratios`` as three floats; ``ValueError`` unless they are non-negative and sum to 1."""
    parts = tuple(float(r) for r in ratios)
    if len(parts) != 3 or any(not math.isfinite(r) or r < 0 for r in parts):
        raise ValueError(
            f"ratios must be three non-negative shares (train, val, test), got {ratios}"
        )
    if abs(sum(parts) - 1.0) > 1e-6:
        raise ValueError(f"ratios must sum to 1, got {ratios} (sum {sum(parts)})")
    return parts  # type: ignore[return-value]


def split_sizes(n: int, ratios: Sequence[float] = (0.8, 0.1, 0.1)) -> tuple[int, int, int]:
    """How many of ``n`` scenarios go to train, val, test.

    Largest-remainder rounding of ``n * ratios``; then, with ``n >= 3``, every split with a
    positive ratio gets at least one scenario (taken from the largest split). With ``n < 3``
    scenarios go, one each, to train, then test, then val (positive ratios only), and the rest
    stay empty.
    """
    parts = check_ratios(ratios)
    if n < 0:
        raise ValueError(f"n must be non-negative, got {n}")
    positive = [i for i in range(3) if parts[i] > 0]
    if n < 3:
        sizes = [0, 0, 0]
        order = [i for i in _SMALL_PRIORITY if i in positive]
        for k in range(n):
            sizes[order[k % len(order)]] += 1
        return tuple(sizes)  # type: ignore[return-value]
    exact = [n * r for r in parts]
    sizes = [math.floor(e) for e in exact]
    rest = n - sum(sizes)
    for i in sorted(range(3), key=lambda i: (-(exact[i] - sizes[i]), i))[:rest]:
        sizes[i] += 1
    for i in positive:
        if sizes[i] == 0:
            donor = max(range(3), key=lambda j: (sizes[j], -j))
            sizes[donor] -= 1
            sizes[i] += 1
    return tuple(sizes)  # type: ignore[return-value]


def balance_groups(
    names: Sequence[str], weight: Mapping[str, float], ratios: Sequence[float]
) -> dict[str, str]:
    """Assign each of ``names`` (in the given, seeded order) to a split so that the splits'
    summed ``weight`` approaches ``ratios`` of the total: groups heavier than a quarter of the
    smallest positive target first, heaviest first (ties in the given order), then the others in
    the given order, each to the split with the largest shortfall from its target (ties: train,
    val, test). With at least as many groups as positive ratios no such split stays empty (the
    lightest group of the split with the most groups moves to an empty one)."""
    parts = check_ratios(ratios)
    positive = [i for i in range(3) if parts[i] > 0]
    total = sum(max(0.0, float(weight[n])) for n in names) or 1.0
    target = [p * total for p in parts]
    big = 0.25 * min(target[i] for i in positive)
    rank = {n: k for k, n in enumerate(names)}
    heavy = sorted((n for n in names if weight[n] > big), key=lambda n: (-weight[n], rank[n]))
    light = [n for n in names if weight[n] <= big]
    filled = [0.0, 0.0, 0.0]
    split_of: dict[str, str] = {}
    for n in heavy + light:
        i = max(positive, key=lambda i: (target[i] - filled[i], -i))
        filled[i] += max(0.0, float(weight[n]))
        split_of[n] = SPLITS[i]
    return _fill_empty(split_of, [SPLITS[i] for i in positive], lambda n: (weight[n], rank[n]))


def _fill_empty(
    split_of: dict[str, str], positive: Sequence[str], lightness: Callable[[str], Any]
) -> dict[str, str]:
    """``split_of`` (group -> split) with each split of ``positive`` holding a group when there
    are at least as many groups: the lightest group (smallest ``lightness``) of the split with
    the most groups (ties: train, val, test) moves into an empty one."""
    if len(split_of) < len(positive):
        return split_of
    for sp in positive:
        if sp in split_of.values():
            continue
        count = Counter(split_of.values())
        donor = max(positive, key=lambda s: (count[s], -positive.index(s)))
        split_of[min((g for g, s in split_of.items() if s == donor), key=lightness)] = sp
    return split_of


def split_by_group(
    groups: Mapping[str, str],
    ratios: Sequence[float] = (0.8, 0.1, 0.1),
    seed: int = 0,
    weights: Mapping[str, float] | None = None,
) -> dict[str, str]:
    """Map each key of ``groups`` (a scenario id) to ``"train"``, ``"val"`` or ``"test"``,
    whole groups at a time, so no group is in two splits. The sorted unique groups are permuted
    with ``numpy.random.default_rng(seed)``; without ``weights`` they are cut into
    ``split_sizes(n_groups, ratios)`` pieces (ratios are shares of groups; every split with a
    positive ratio is non-empty when there are at least 3 groups, fewer: see ``split_sizes``);
    with ``weights`` (per key, e.g. instances per scenario; a group weighs the sum of its keys)
    ``balance_groups`` makes the ratios shares of weight. The result is ordered by key."""
    names = sorted(set(groups.values()))
    order = np.random.default_rng(seed).permutation(len(names))
    permuted = [names[int(j)] for j in order]
    if weights is None or len(names) < 3:
        sizes = split_sizes(len(names), ratios)
        labels = [name for name, size in zip(SPLITS, sizes, strict=True) for _ in range(size)]
        of_group = dict(zip(permuted, labels, strict=True))
    else:
        weight = dict.fromkeys(names, 0.0)
        for key, group in groups.items():
            weight[group] += float(weights.get(key, 0.0))
        of_group = balance_groups(permuted, weight, ratios)
    return {key: of_group[groups[key]] for key in sorted(groups)}


def split_by_scenario(
    scenario_ids: Iterable[str],
    ratios: Sequence[float] = (0.8, 0.1, 0.1),
    seed: int = 0,
    weights: Mapping[str, float] | None = None,
) -> dict[str, str]:
    """Map each unique scenario id to ``"train"``, ``"val"`` or ``"test"`` (each scenario its own
    group of ``split_by_group``)."""
    return split_by_group({sid: sid for sid in scenario_ids}, ratios, seed, weights)


def split_by_map(
    scenario_ids: Iterable[str],
    ratios: Sequence[float] = (0.8, 0.1, 0.1),
    seed: int = 0,
    synthetic: Iterable[str] = (),
    weights: Mapping[str, float] | None = None,
) -> dict[str, str]:
    """Map each unique scenario id to a split, every scenario of a map
    (``scenarios.origin.map_id``) to the same one; the ids in ``synthetic`` are maps of their
    own. The ratios are shares of maps, or of ``weights`` (per scenario id) when given."""
    own = set(synthetic)
    return split_by_group(
        {sid: map_id(sid, synthetic=sid in own) for sid in scenario_ids}, ratios, seed, weights
    )


def group_of(scenario_ids: Iterable[str], by: str, synthetic: Iterable[str] = ()) -> dict[str, str]:
    """What each scenario id is kept together with under ``by``: its map (synthetic ids are maps
    of their own) or itself."""
    own = set(synthetic)
    if by == "map":
        return {sid: map_id(sid, synthetic=sid in own) for sid in scenario_ids}
    return {sid: sid for sid in scenario_ids}


def fill_empty_splits(
    assignment: Mapping[str, str],
    groups: Mapping[str, str],
    ratios: Sequence[float],
    weights: Mapping[str, float],
) -> dict[str, str]:
    """``assignment`` (scenario id -> split, of the exported scenarios only) with every split of a
    positive ratio holding at least one group when there are enough groups: the split is made
    over the whole dataset, so on a tiny one a split can hold only scenarios of which nothing is
    exported. The lightest group of the split with the most groups moves into the empty one
    (whole groups, so no map is in two splits). Unchanged whenever no split is empty, which is
    every dataset of more than a handful of maps."""
    parts = check_ratios(ratios)
    positive = [SPLITS[i] for i in range(3) if parts[i] > 0]
    split_of: dict[str, str] = {groups[sid]: sp for sid, sp in assignment.items()}
    weight: Counter = Counter()
    for sid in assignment:
        weight[groups[sid]] += float(weights.get(sid, 0.0))
    split_of = _fill_empty(split_of, positive, lambda g: (weight[g], g))
    return {sid: split_of[groups[sid]] for sid in sorted(assignment)}


def split_scenarios(
    scenario_ids: Iterable[str],
    by: str = "map",
    ratios: Sequence[float] = (0.8, 0.1, 0.1),
    seed: int = 0,
    synthetic: Iterable[str] = (),
    weights: Mapping[str, float] | None = None,
) -> dict[str, str]:
    """``split_by_map`` or ``split_by_scenario`` by ``by`` (one of ``SPLIT_BY``)."""
    if by == "map":
        return split_by_map(scenario_ids, ratios, seed, synthetic, weights)
    if by == "scenario":
        return split_by_scenario(scenario_ids, ratios, seed, weights)
    raise ValueError(f"split_by must be one of {', '.join(SPLIT_BY)}, got {by!r}")


def source_report(
    rows: Iterable[Mapping[str, Any]],
    assignment: Mapping[str, str],
    source_of: Mapping[str, str],
    synthetic: Iterable[str] = (),
) -> dict[str, dict[str, dict[str, Any]]]:
    """Per traffic source (``source_of``: scenario id -> source) and split: samples, scenarios,
    maps, and the split's share of the source's samples — how evenly each source is spread."""
    own = set(synthetic)
    samples: dict[str, Counter] = {}
    scenarios: dict[str, dict[str, set[str]]] = {}
    maps: dict[str, dict[str, set[str]]] = {}
    for row in rows:
        sid = row["scenario_id"]
        src, split = source_of.get(sid, "unknown"), assignment[sid]
        samples.setdefault(src, Counter())[split] += 1
        scenarios.setdefault(src, {}).setdefault(split, set()).add(sid)
        maps.setdefault(src, {}).setdefault(split, set()).add(map_id(sid, sid in own))
    report: dict[str, dict[str, dict[str, Any]]] = {}
    for src in sorted(samples, key=lambda k: (-sum(samples[k].values()), k)):
        total = sum(samples[src].values())
        report[src] = {
            split: {
                "samples": samples[src][split],
                "scenarios": len(scenarios[src].get(split, ())),
                "maps": len(maps[src].get(split, ())),
                "share": round(samples[src][split] / total, 4) if total else 0.0,
            }
            for split in SPLITS
        }
    return report


def split_report(
    rows: Iterable[Mapping[str, Any]],
    assignment: Mapping[str, str],
    synthetic: Iterable[str] = (),
) -> dict[str, dict[str, Any]]:
    """Per split (and ``"all"``): number of samples, scenarios and maps (``synthetic`` ids are
    maps of their own), and per style the count and its share of the split's samples (0 for an
    empty split), for every style in ``STYLES``.

    ``rows`` need ``scenario_id`` and ``style``; a row whose scenario is not in ``assignment`` is
    a ``ValueError`` (it would silently be missing from every split).
    """
    counts = {name: dict.fromkeys(STYLES, 0) for name in (*SPLITS, "all")}
    scenarios: dict[str, set[str]] = {name: set() for name in (*SPLITS, "all")}
    maps: dict[str, set[str]] = {name: set() for name in (*SPLITS, "all")}
    own = set(synthetic)
    for row in rows:
        sid, style = row["scenario_id"], row["style"]
        if sid not in assignment:
            raise ValueError(f"scenario {sid!r} has no split assignment")
        for name in (assignment[sid], "all"):
            counts[name][style] = counts[name].get(style, 0) + 1
            scenarios[name].add(sid)
            maps[name].add(map_id(sid, sid in own))
    report: dict[str, dict[str, Any]] = {}
    for name, per_style in counts.items():
        total = sum(per_style.values())
        report[name] = {
            "samples": total,
            "scenarios": len(scenarios[name]),
            "maps": len(maps[name]),
            "styles": {
                s: {"count": c, "share": round(c / total, 4) if total else 0.0}
                for s, c in per_style.items()
            },
        }
    return report
