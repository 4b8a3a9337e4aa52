"""Tests of stylevla.dataset.stats."""

from __future__ import annotations

import io

import pytest
from rich.console import Console

from stylevla.dataset.stats import dataset_stats, format_stats, print_stats
from stylevla.dataset.store import DatasetStore


def _console() -> Console:
    return Console(file=io.StringIO(), width=200, color_system=None)


def _tiny(tmp_path, row_factory, filled: bool = True):
    """3 default + 1 comfort instances; default and comfort agree on 2 of the 4 states."""
    store = DatasetStore(tmp_path)
    k = (lambda x: x) if filled else (lambda x: None)
    rows_a = [
        row_factory(
            "default",
            step=0,
            v=10.0,
            gaps={"comfort": 0.0, "sporty": 1.0},
            conformance=k(90.0),
            kept=k(True),
        ),
        row_factory(
            "default",
            step=1,
            v=10.0,
            gaps={"comfort": 2.0, "sporty": 0.0},
            conformance=k(85.0),
            kept=k(True),
        ),
        row_factory(
            "default",
            step=2,
            v=4.0,
            gaps={"comfort": 1.0, "sporty": 3.0},
            conformance=k(10.0),
            kept=k(False),
        ),
    ]
    rows_b = [
        row_factory(
            "comfort",
            scenario_id="B",
            step=0,
            v=6.0,
            a=1.0,
            gaps={"default": 0.0, "sporty": 0.5},
            conformance=k(99.0),
            kept=k(True),
        ),
    ]
    store.write_shard("a", rows_a)
    store.write_shard("b", rows_b)
    return store


def test_table_ii_counts_and_means(tmp_path, row_factory):
    _tiny(tmp_path, row_factory)
    st = dataset_stats(tmp_path)
    assert st["n_instances"] == 4 and st["n_shards"] == 2 and st["n_scenarios"] == 2
    assert st["filtered"] and st["n_kept"] == 3
    all_rows, kept_rows = st["table"]["all"], st["table"]["kept"]
    assert list(all_rows) == ["default", "comfort"]  # canonical style order
    assert all_rows["default"]["samples"] == 3
    assert all_rows["default"]["pct"] == pytest.approx(75.0)
    assert kept_rows["default"]["samples"] == 2
    assert kept_rows["default"]["pct"] == pytest.approx(200 / 3)
    assert st["kept_pct"] == {"default": pytest.approx(200 / 3), "comfort": 100.0}
    # constant speed: avg v = v, path length over 3 s from the origin = 3 v, no accel/jerk
    assert all_rows["default"]["avg_velocity"] == pytest.approx(8.0)
    assert kept_rows["default"]["avg_velocity"] == pytest.approx(10.0)
    assert kept_rows["default"]["path_length"] == pytest.approx(30.0)
    assert kept_rows["default"]["rms_accel"] == pytest.approx(0.0)
    assert kept_rows["default"]["rms_jerk"] == pytest.approx(0.0)
    comfort = all_rows["comfort"]
    # v = 6 + t at t = 0.5 ... 3: mean 7.75; x = 6 t + t²/2 → 22.5 m at 3 s
    assert comfort["avg_velocity"] == pytest.approx(7.75)
    assert comfort["rms_accel"] == pytest.approx(1.0)
    assert comfort["path_length"] == pytest.approx(22.5)


def test_separability_same_choice_share(tmp_path, row_factory):
    _tiny(tmp_path, row_factory)
    st = dataset_stats(tmp_path)
    pairs = {tuple(p["styles"]): p for p in st["separability"]["all"]}
    assert set(pairs) == {("default", "comfort")}
    p = pairs["default", "comfort"]
    # states: 3 default instances (gaps 0, 2, 1) and 1 comfort instance (gap 0)
    assert p["n_states"] == 4
    assert p["same_choice_share"] == pytest.approx(0.5)
    assert p["mean_ade"] == pytest.approx(0.75)
    kept = {tuple(q["styles"]): q for q in st["separability"]["kept"]}["default", "comfort"]
    assert kept["n_states"] == 3 and kept["same_choice_share"] == pytest.approx(2 / 3)


def test_unfiltered_dataset(tmp_path, row_factory):
    _tiny(tmp_path, row_factory, filled=False)
    st = dataset_stats(tmp_path)
    assert not st["filtered"] and st["n_kept"] is None and st["table"]["kept"] is None
    assert st["table"]["all"]["default"]["samples"] == 3
    console = _console()
    print_stats(tmp_path, console)
    out = console.file.getvalue()
    assert "conformance not filled" in out and "Default" in out


def test_empty_dataset_prints_message(tmp_path):
    st = dataset_stats(tmp_path / "nothing")
    assert st["n_instances"] == 0 and st["table"]["all"] == {} and st["episodes"] is None
    console = _console()
    print_stats(tmp_path / "nothing", console)
    assert "No planning instances" in console.file.getvalue()


def test_episodes_and_failures(tmp_path, row_factory):
    store = _tiny(tmp_path, row_factory)
    eps = [
        {"planning_problem_id": 1, "style": "default", "steps": 3, "end_reason": "goal_reached"},
        {"planning_problem_id": 1, "style": "comfort", "steps": 1, "end_reason": "collision"},
    ]
    store.update_manifest(scenario=("a", {"status": "done", "n_instances": 4, "episodes": eps}))
    store.update_manifest(scenario=("c", {"status": "failed", "reason": "bad xml"}))
    store.record_failure("c.xml", "bad xml")
    st = dataset_stats(tmp_path)
    ep = st["episodes"]
    assert ep["scenarios"] == {"done": 1, "failed": 1}
    assert ep["n_episodes"] == 2 and ep["steps"] == 4
    assert ep["by_end_reason"] == {"goal_reached": 1, "collision": 1}
    assert ep["by_style"] == {"default": 1, "comfort": 1}
    assert st["n_failures"] == 1
    console = _console()
    for item in format_stats(st):
        console.print(item)
    out = console.file.getvalue()
    assert "Table II" in out and "separability" in out and "goal_reached" in out
    assert "Failures (failures.jsonl): 1" in out


def test_threshold_from_filter_json(tmp_path, row_factory):
    from stylevla.dataset.conformance import apply_filter

    store = DatasetStore(tmp_path)
    store.write_shard("a", [row_factory("sporty", step=i, v=5.0 + 0.1 * i) for i in range(12)])
    apply_filter(tmp_path, threshold=50.0)
    st = dataset_stats(tmp_path)
    assert st["threshold"] == 50.0 and st["filtered"]
    assert "S > 50" in format_stats(st)[0].plain


def test_malformed_future_rows_are_skipped(tmp_path, row_factory):
    store = DatasetStore(tmp_path)
    good = row_factory("safety", v=2.0)
    store.write_shard("a", [good, row_factory("safety") | {"future": None, "features": None}])
    row = dataset_stats(tmp_path)["table"]["all"]["safety"]
    assert row["samples"] == 2
    assert row["avg_velocity"] == pytest.approx(2.0)
    assert row["rms_jerk"] == pytest.approx(0.0)


def test_unambiguous_view_drops_states_where_every_style_chose_alike(tmp_path, row_factory):
    """Table II's third view: kept instances some other style's choice differs from by at
    least 0.3 m ADE; a kept instance whose every gap is below it is left out."""
    store = _tiny(tmp_path, row_factory)
    alike = dict.fromkeys(("balanced", "comfort", "sporty", "safety"), 0.29)
    store.write_shard(
        "c",
        [row_factory("default", scenario_id="C", v=20.0, gaps=alike, conformance=95.0, kept=True)],
    )
    st = dataset_stats(tmp_path)
    assert st["n_kept"] == 4 and st["n_ambiguous"] == 1 and st["n_unambiguous_kept"] == 3
    unamb, kept = st["table"]["unambiguous"], st["table"]["kept"]
    assert kept["default"]["samples"] == 3 and unamb["default"]["samples"] == 2
    assert unamb["default"]["avg_velocity"] == pytest.approx(10.0)  # the 20 m/s one is out
    console = _console()
    print_stats(tmp_path, console)
    out = console.file.getvalue()
    assert "unambiguous kept instances (3" in out and "1 of 5 instances" in out
    # the fourth view, what export --all trains on: unambiguous of all instances, kept or not
    assert st["n_unambiguous"] == 4
    assert sum(r["samples"] for r in st["table"]["unambiguous_all"].values()) == 4
    assert st["table"]["unambiguous_all"]["default"]["avg_velocity"] == pytest.approx(8.0)
    assert "unambiguous instances (4; the training set of export --all" in out
    # separability over the unambiguous states: the alike state is not among them
    unamb_pairs = {tuple(p["styles"]): p for p in st["separability"]["unambiguous"]}
    all_pairs = {tuple(p["styles"]): p for p in st["separability"]["all"]}
    pair = ("default", "comfort")
    assert unamb_pairs[pair]["n_states"] == all_pairs[pair]["n_states"] - 1
    assert "Same choice %, unambiguous" in out
