"""Scenario-level splits and the split report."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stylevla.export.splits import SPLITS, split_by_scenario, split_report, split_sizes
from stylevla.styles import STYLES

IDS = [f"ZAM_S-{i}_1_T-1" for i in range(40)]


def test_every_scenario_gets_exactly_one_split_with_the_ratios():
    assignment = split_by_scenario(IDS)
    assert sorted(assignment) == sorted(IDS)
    assert set(assignment.values()) == set(SPLITS)
    counts = {s: list(assignment.values()).count(s) for s in SPLITS}
    assert counts == {"train": 32, "val": 4, "test": 4}


def test_assignment_depends_on_the_id_set_and_seed_only():
    a = split_by_scenario(IDS, seed=5)
    b = split_by_scenario(list(reversed(IDS)) + IDS[:3], seed=5)
    assert a == b
    assert list(a) == sorted(IDS)
    assert split_by_scenario(IDS, seed=6) != a


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 200), st.integers(0, 10_000))
def test_every_split_non_empty_from_three_scenarios(n, seed):
    assignment = split_by_scenario([f"s{i}" for i in range(n)], (0.8, 0.1, 0.1), seed)
    assert set(assignment.values()) == set(SPLITS)


def test_sizes_round_to_the_ratios():
    assert split_sizes(100) == (80, 10, 10)
    assert split_sizes(3) == (1, 1, 1)
    assert split_sizes(10, (0.7, 0.15, 0.15)) == (7, 2, 1)
    assert split_sizes(7, (0.5, 0.5, 0.0)) == (4, 3, 0)
    assert sum(split_sizes(1234, (0.33, 0.33, 0.34))) == 1234


def test_fewer_than_three_scenarios_fill_train_then_test():
    assert split_sizes(0) == (0, 0, 0)
    assert split_sizes(1) == (1, 0, 0)
    assert split_sizes(2) == (1, 0, 1)
    assert split_sizes(2, (0.9, 0.1, 0.0)) == (1, 1, 0)
    assert split_sizes(2, (1.0, 0.0, 0.0)) == (2, 0, 0)
    assert split_by_scenario(["only"]) == {"only": "train"}


@pytest.mark.parametrize(
    "ratios", [(0.8, 0.2), (0.8, 0.3, 0.1), (1.1, -0.1, 0.0), (0.5, float("nan"), 0.5)]
)
def test_bad_ratios_are_refused(ratios):
    with pytest.raises(ValueError, match="ratios"):
        split_by_scenario(IDS, ratios)


def test_split_report_counts_samples_scenarios_and_style_shares():
    assignment = {"a": "train", "b": "train", "c": "val", "d": "test"}
    rows = [{"scenario_id": "a", "style": "comfort"}] * 3 + [
        {"scenario_id": "b", "style": "sporty"},
        {"scenario_id": "c", "style": "safety"},
    ]
    report = split_report(rows, assignment)
    assert set(report) == {*SPLITS, "all"}
    train = report["train"]
    assert train["samples"] == 4 and train["scenarios"] == 2
    assert set(train["styles"]) == set(STYLES)
    assert train["styles"]["comfort"] == {"count": 3, "share": 0.75}
    assert train["styles"]["default"] == {"count": 0, "share": 0.0}
    assert report["test"] == {
        "samples": 0,
        "scenarios": 0,
        "maps": 0,
        "styles": {s: {"count": 0, "share": 0.0} for s in STYLES},
    }
    assert report["all"]["samples"] == 5 and report["all"]["scenarios"] == 3
    with pytest.raises(ValueError, match="no split"):
        split_report([{"scenario_id": "zzz", "style": "comfort"}], assignment)


# ------------------------------------------------------------------ by map
MAP_IDS = [
    f"{m}_{k}_T-1"
    for m in ("DEU_Flensburg-1", "DEU_Flensburg-2", "USA_US101-3", "CHN_SIND-831", "ESP_Ceuta-7")
    for k in range(1, 7)
] + ["C-DEU_MONAMerge-2_560_T-639", "DEU_MONAMerge-2_1680_T-1759", "DEU_test_standstill"]


def test_map_ids_are_the_scenario_id_up_to_its_second_number():
    from stylevla.scenarios.origin import map_id

    assert map_id("DEU_Flensburg-1_3_T-1") == map_id("DEU_Flensburg-1_7_T-1") == "DEU_Flensburg-1"
    assert map_id("C-DEU_MONAMerge-2_560_T-639") == "DEU_MONAMerge-2"  # cooperative prefix
    assert map_id("DEU_LocationALower26-1_260_T-75") == "DEU_LocationALower26-1"
    assert map_id("DEU_test_standstill") == "DEU_test_standstill"  # no number: its own map
    assert map_id("ZAM_SynthStraight-4_11_T-1", synthetic=True) == "ZAM_SynthStraight-4_11_T-1"


@pytest.mark.parametrize("seed", range(8))
def test_the_map_split_never_puts_one_map_in_two_splits(seed):
    from stylevla.export.splits import split_by_map
    from stylevla.scenarios.origin import map_id

    assignment = split_by_map(MAP_IDS, (0.6, 0.2, 0.2), seed)
    assert set(assignment) == set(MAP_IDS)
    splits_of_map: dict[str, set[str]] = {}
    for sid, split in assignment.items():
        splits_of_map.setdefault(map_id(sid), set()).add(split)
    assert all(len(v) == 1 for v in splits_of_map.values()), splits_of_map
    assert set(assignment.values()) == set(SPLITS)  # 7 maps: every split gets one
    # the scenario split of the same ids puts maps into several splits (the leak it avoids)
    by_scenario = split_by_scenario(MAP_IDS, (0.6, 0.2, 0.2), seed)
    leaked: dict[str, set[str]] = {}
    for sid, split in by_scenario.items():
        leaked.setdefault(map_id(sid), set()).add(split)
    assert any(len(v) > 1 for v in leaked.values())


def test_the_scenario_split_is_the_group_split_with_one_scenario_per_group():
    from stylevla.export.splits import split_by_group, split_scenarios

    assert split_by_scenario(IDS, seed=3) == split_by_group({i: i for i in IDS}, seed=3)
    assert split_scenarios(IDS, "scenario", seed=3) == split_by_scenario(IDS, seed=3)
    with pytest.raises(ValueError, match="split_by must be one of map, scenario"):
        split_scenarios(IDS, "country")


def test_synthetic_scenarios_are_maps_of_their_own():
    from stylevla.export.splits import split_by_map

    ids = [f"ZAM_SynthStraight-1_{k}_T-1" for k in range(1, 31)]
    together = split_by_map(ids, seed=0)
    apart = split_by_map(ids, seed=0, synthetic=ids)
    assert len(set(together.values())) == 1  # one map "ZAM_SynthStraight-1"
    assert set(apart.values()) == set(SPLITS)


def test_source_report_gives_each_source_per_split():
    from stylevla.export.splits import source_report, split_by_map

    assignment = split_by_map(MAP_IDS, (0.6, 0.2, 0.2), 0)
    source_of = {s: ("SinD" if s.startswith("CHN") else "other") for s in MAP_IDS}
    rows = [{"scenario_id": s, "style": "default"} for s in MAP_IDS]
    report = source_report(rows, assignment, source_of)
    assert set(report) == {"SinD", "other"}
    sind = report["SinD"]
    assert sum(v["samples"] for v in sind.values()) == 6
    assert sum(v["maps"] for v in sind.values()) == 1  # one map, one split
    assert sum(v["share"] for v in report["other"].values()) == pytest.approx(1.0)


# -- weighted by instances -------------------------------------------------------------------
# Real maps' sizes: a few MONA-like maps of thousands of instances, many small ones (the corpus
# so far: 285 training samples of 3,684 when the ratios were shares of maps).
SIZED = {
    **{f"DEU_MONA{i}-1_1_T-1": 1500 + 300 * i for i in range(4)},
    **{f"BEL_Small{i}-1_1_T-1": 20 + 7 * i for i in range(40)},
    **{f"DEU_Mid{i}-1_{k}_T-1": 150 for i in range(6) for k in range(3)},
}


@pytest.mark.parametrize("seed", range(6))
def test_weighted_splits_hold_the_ratios_of_instances_whole_maps_at_a_time(seed):
    from stylevla.export.splits import split_by_map
    from stylevla.scenarios.origin import map_id

    total = sum(SIZED.values())
    weighted = split_by_map(SIZED, seed=seed, weights=SIZED)
    share = {sp: sum(n for sid, n in SIZED.items() if weighted[sid] == sp) / total for sp in SPLITS}
    assert share["train"] == pytest.approx(0.8, abs=0.05)
    assert share["val"] == pytest.approx(0.1, abs=0.05) and share["test"] == pytest.approx(
        0.1, abs=0.05
    )
    maps: dict[str, set[str]] = {}
    for sid, sp in weighted.items():
        maps.setdefault(map_id(sid), set()).add(sp)
    assert all(len(v) == 1 for v in maps.values())
    # shares of maps put a big map wherever the permutation says: far from the ratios for some seed
    if seed == 0:
        worst = max(
            abs(
                sum(n for sid, n in SIZED.items() if split_by_map(SIZED, seed=s)[sid] == "train")
                / total
                - 0.8
            )
            for s in range(6)
        )
        assert worst > 0.1


def test_weighted_split_still_depends_on_the_seed_and_fills_every_split():
    from stylevla.export.splits import split_by_scenario

    a = split_by_scenario(SIZED, seed=1, weights=SIZED)
    assert a != split_by_scenario(SIZED, seed=2, weights=SIZED)
    assert a == split_by_scenario(list(reversed(SIZED)), seed=1, weights=SIZED)
    # three groups, one of them nearly everything: each split still gets one
    three = {"a": 1000, "b": 1, "c": 1}
    assert set(split_by_scenario(three, weights=three).values()) == set(SPLITS)


def test_a_split_left_without_exported_scenarios_gets_a_whole_map():
    """The split is made over the whole dataset; on a tiny one the test split can hold only
    scenarios of which nothing is exported. The lightest map of the fullest split moves there."""
    from stylevla.export.splits import fill_empty_splits, group_of

    exported = {
        "A-1_1_T-1": "train",
        "A-1_2_T-1": "train",
        "B-1_1_T-1": "train",
        "C-1_1_T-1": "val",
    }
    groups = group_of(exported, "map")
    weights = {"A-1_1_T-1": 50, "A-1_2_T-1": 50, "B-1_1_T-1": 5, "C-1_1_T-1": 20}
    filled = fill_empty_splits(exported, groups, (0.8, 0.1, 0.1), weights)
    assert filled == {**exported, "B-1_1_T-1": "test"}  # B (weight 5) moved, A's two together
    assert fill_empty_splits(filled, groups, (0.8, 0.1, 0.1), weights) == filled  # none empty
    two_maps = {"A-1_1_T-1": "train", "B-1_1_T-1": "train"}
    assert (
        fill_empty_splits(two_maps, group_of(two_maps, "map"), (0.8, 0.1, 0.1), weights) == two_maps
    )
