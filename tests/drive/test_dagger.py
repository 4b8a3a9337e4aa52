"""Model-driven recovery rollouts (DAgger): the model drives, the planner labels and takes over."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from stylevla.dataset.build import BuildConfig, BuildError, build_dataset
from stylevla.dataset.rows import rollout_rows
from stylevla.drive.dagger import (
    INTERVENTIONS,
    MODEL_DRIVERS,
    LookaheadPlanner,
    check_driver,
    model_drivers,
)
from stylevla.kinematics import wrap_angle
from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig
from stylevla.scenarios.load import load_episodes
from stylevla.scenarios.synth import write_synthetic_scenario

FAST = PlannerConfig(samples=100, occlusion=False)


@pytest.fixture(scope="module")
def curved(tmp_path_factory):
    """A synthetic curved road with traffic (generator index 6, seed 0)."""
    path = write_synthetic_scenario(6, 0, tmp_path_factory.mktemp("curved"))
    return load_episodes(path)[0][0]


def _drive(episode, spec: str, styles=("default",), view: str = "bev"):
    drivers, planner, views = model_drivers(episode, spec, view, styles, FAST, 0)
    try:
        rows, summaries = rollout_rows(
            episode, FAST, styles, planner, recovery=(1, 5), drivers=drivers
        )
    finally:
        views.close()
    return rows, summaries, drivers


def test_the_model_drives_the_planner_labels_and_takes_over_where_the_model_would_fail(curved):
    clean, _ = rollout_rows(curved, FAST, ("default",))
    rows, _, drivers = _drive(curved, "baseline:constant-velocity")
    d = drivers["default"].summary()
    # every tick is the model's or an intervention, counted by reason
    assert d["driver_ticks"] == d["model_ticks"] + sum(d["interventions"].values())
    assert set(d["interventions"]) == set(INTERVENTIONS)
    # constant velocity drives straight on a curve: the planner takes over where it would
    # collide or leave the road, and the model drives the other ticks
    assert d["model_ticks"] > 0 and sum(d["interventions"].values()) > 0
    assert d["driver_ticks"] == len(rows)  # one labelled instance per tick driven
    assert all(r["recovery"] is True and r["instance_id"].endswith("-r1") for r in rows)
    # the labels are the planner's choices from the states the model reached: every row carries
    # every style's future from its state, as a clean row does
    assert all(set(r["style_futures"]) == set(clean[0]["style_futures"]) for r in rows)
    # the model's drive is not the planner's: the states after the first leave its path
    by_step = {r["step"]: r for r in clean}
    moved = [
        math.hypot(
            r["frame"]["x0"] - by_step[r["step"]]["frame"]["x0"],
            r["frame"]["y0"] - by_step[r["step"]]["frame"]["y0"],
        )
        for r in rows
        if r["step"] in by_step and r["step"] > 0
    ]
    assert moved and max(moved) > 0.5
    assert rows[0]["future"] == clean[0]["future"]  # the first state is the episode's own


def test_a_trained_compact_model_drives_with_its_own_frames(curved):
    rows, _, drivers = _drive(curved, "compact:pretrained-bev", styles=("default", "sporty"))
    for style in ("default", "sporty"):
        d = drivers[style].summary()
        assert d["model_ticks"] > 0
        assert d["driver_ticks"] == sum(r["style"] == style for r in rows)
    # each style is driven with its own command (one paraphrase per episode and style)
    assert drivers["default"].command != drivers["sporty"].command


def test_the_shipped_fpv_model_drives_with_first_person_frames(curved):
    pytest.importorskip("moderngl")
    rows, _, drivers = _drive(curved, "compact:pretrained", view="fpv")
    d = drivers["default"].summary()
    assert d["driver"] == "compact:pretrained" and d["model_ticks"] > 0
    assert d["driver_ticks"] == len(rows)


def test_drivers_that_cannot_drive_are_refused_by_name():
    with pytest.raises(ValueError, match="clean ones"):
        check_driver("planner:default", "bev")
    with pytest.raises(ValueError, match="trained on BEV"):
        check_driver("compact:pretrained-bev", "fpv")
    with pytest.raises(ValueError, match="unknown view"):
        check_driver("baseline:ctra", "side")


def test_a_build_with_a_driver_records_it_and_a_bad_driver_stops_it_before_writing(
    tmp_path, curved
):
    with pytest.raises(ValueError, match="at least as many recovery rollouts"):
        BuildConfig(recovery=1, recovery_drivers=("baseline:ctra", "baseline:ctra"))
    out = tmp_path / "bad"
    bad = BuildConfig(samples=100, occlusion=False, recovery=1, recovery_drivers=("compact:/nope",))
    with pytest.raises(BuildError, match="--recovery-driver compact:/nope"):
        build_dataset(["synthetic:1:3"], out, bad, workers=0, drivers=MODEL_DRIVERS)
    with pytest.raises(BuildError, match="no drivers given"):  # the build cannot drive alone
        build_dataset(["synthetic:1:3"], out, replace(bad, recovery_drivers=("baseline:ctra",)))
    assert not out.exists() or not any(out.iterdir())
    config = BuildConfig(
        styles=("default",), samples=100, occlusion=False, recovery=2,
        recovery_drivers=("baseline:constant-velocity", "baseline:ctra"),
    )  # fmt: skip
    summary = build_dataset(
        ["synthetic:1:3"], tmp_path / "ok", config, workers=1, drivers=MODEL_DRIVERS
    )  # a spawned worker: the drivers travel to it
    assert summary.recovery_instances > 0
    manifest = json.loads((tmp_path / "ok" / "manifest.json").read_text())
    assert manifest["config"]["recovery_drivers"] == ["baseline:constant-velocity", "baseline:ctra"]
    assert manifest["config"]["recovery_view"] == "bev"
    (entry,) = manifest["scenarios"].values()
    driven = [e for e in entry["episodes"] if e.get("recovery")]
    assert {e["recovery"] for e in driven} == {1, 2}  # one rollout per driver
    assert all(e["driver_ticks"] >= e["model_ticks"] > 0 for e in driven)
    assert [e["driver"] for e in sorted(driven, key=lambda e: e["recovery"])] == [
        "baseline:constant-velocity",
        "baseline:ctra",
    ]
    # a DART build's manifest has no driver fields (what it wrote before is unchanged)
    assert "recovery_drivers" not in BuildConfig(recovery=1).to_json()


def test_planning_ahead_is_kept_for_the_rollout_and_a_state_it_cannot_plan_from_is_none(curved):
    planner = LookaheadPlanner(FrenetStylePlanner(curved, FAST, ("default",)))
    ahead = planner.plan_ahead(curved.initial, ("default",))
    assert ahead is not None and ahead.trajectories["default"] is not None
    assert planner.plan(curved.initial, ("default",)) is ahead  # the rollout takes it, once
    assert planner.plan(curved.initial, ("default",)) is not ahead
    # turned against the road: frenetix refuses to start from it; the model's tick then fails
    turned = replace(curved.initial, heading=float(wrap_angle(curved.initial.heading + 3.0)))
    assert planner.plan_ahead(turned, ("default",)) is None


def test_noise_rollouts_beside_a_model_driven_one_are_those_of_a_dart_build(tmp_path):
    """``--recovery-driver noise``: DAgger on top of DART's data in one folder, the noise
    rollouts row for row those of a build without drivers."""
    import pyarrow.parquet as pq

    from stylevla.dataset.build import NOISE_DRIVER

    base = dict(styles=("default",), samples=100, occlusion=False)
    dart = build_dataset(["synthetic:1:3"], tmp_path / "dart", BuildConfig(**base, recovery=1))
    mixed_config = BuildConfig(
        **base, recovery=2, recovery_drivers=(NOISE_DRIVER, "baseline:constant-velocity")
    )
    assert mixed_config.model_drivers() == ("baseline:constant-velocity",)
    with pytest.raises(BuildError, match="no drivers given"):  # a model still needs its drivers
        build_dataset(["synthetic:1:3"], tmp_path / "nodrivers", mixed_config)
    mixed = build_dataset(
        ["synthetic:1:3"], tmp_path / "mixed", mixed_config, workers=0, drivers=MODEL_DRIVERS
    )
    assert mixed.recovery_instances > dart.recovery_instances > 0

    def rows(folder):
        (shard,) = (tmp_path / folder / "instances").glob("*.parquet")
        return {r["instance_id"]: r for r in pq.read_table(shard).to_pylist()}

    dart_rows, mixed_rows = rows("dart"), rows("mixed")
    driven = {i for i in mixed_rows if i.endswith("-r2")}
    assert driven and not any(i.endswith("-r2") for i in dart_rows)
    assert {i: mixed_rows[i] for i in mixed_rows if i not in driven} == dart_rows
    manifest = json.loads((tmp_path / "mixed" / "manifest.json").read_text())
    (entry,) = manifest["scenarios"].values()
    by_k = {e["recovery"]: e for e in entry["episodes"] if e.get("recovery")}
    assert by_k[1]["driver"] == NOISE_DRIVER and "model_ticks" not in by_k[1]
    assert by_k[2]["driver"] == "baseline:constant-velocity" and by_k[2]["model_ticks"] > 0
    # a noise-only list needs no drivers at all
    build_dataset(
        ["synthetic:1:3"],
        tmp_path / "noise",
        BuildConfig(**base, recovery=1, recovery_drivers=(NOISE_DRIVER,)),
    )
