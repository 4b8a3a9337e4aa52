"""A build of real corpus files (tests/data/corpus): the manifest records where each file's
traffic comes from, ``stats`` tables instances per source and country and groups the skipped
files by reason, and the map split keeps a map's scenarios together."""

from __future__ import annotations

from pathlib import Path

import pytest

from stylevla.dataset.build import BuildConfig, build_dataset
from stylevla.dataset.stats import dataset_stats, reason_kind, scenario_origins
from stylevla.dataset.store import DatasetStore
from stylevla.export.splits import source_report, split_by_map
from stylevla.scenarios.origin import map_id

CORPUS = Path(__file__).parents[1] / "data" / "corpus"
FILES = [
    "C-DEU_B471-1_4_T-1.xml",  # map DEU_B471-1, Bing Maps ("other")
    "C-DEU_B471-1_5_T-1.xml",  # the same map; its problem 801 faces against its lanelet
    "DEU_Hoerstein-1_1_I-1.cr.xml",  # SUMO traffic
    "DEU_TestIntersectionInteract-3_1_T-1.xml",  # the ego off every lanelet: skipped
]


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("corpus_build")
    build_dataset([str(CORPUS / f) for f in FILES], out, BuildConfig(samples=100), workers=0)
    return out


def test_the_manifest_records_each_files_traffic_source(built):
    entries = {
        Path(e["file"]).name: e for e in DatasetStore(built).load_manifest()["scenarios"].values()
    }
    assert entries["DEU_Hoerstein-1_1_I-1.cr.xml"]["source_attribute"] == (
        "OpenStreetMap, SUMO Traffic Simulator"
    )
    assert entries["C-DEU_B471-1_4_T-1.xml"]["source_attribute"] == "Bing Maps"
    assert entries["DEU_TestIntersectionInteract-3_1_T-1.xml"]["status"] == "failed"


def test_stats_tables_instances_by_source_and_country_and_skips_by_reason(built):
    stats = dataset_stats(built)
    files = stats["files"]
    assert files["planned"] == 3 and files["skipped"] == 1
    assert files["skipped_by_reason"] == {
        "no route to the goal (the initial position lies on no lanelet, N m from the nearest)": 1
    }
    assert list(files["problems_skipped_by_reason"].values()) == [1]
    by_source = stats["by_source"]
    assert set(by_source) == {"SUMO", "other"}
    assert by_source["other"]["scenarios"] == 2 and by_source["SUMO"]["scenarios"] == 1
    assert sum(r["instances"] for r in by_source.values()) == stats["n_instances"]
    assert set(stats["by_country"]) == {"DEU"}
    assert stats["by_country"]["DEU"]["instances"] == stats["n_instances"]
    kept = sum(r["kept"] for r in by_source.values())
    assert kept == stats["n_kept"]


def test_the_map_split_keeps_a_maps_scenarios_together_and_reports_sources(built):
    store = DatasetStore(built)
    rows = store.read_instances(columns=["scenario_id", "source", "style"]).to_pylist()
    ids = sorted({r["scenario_id"] for r in rows})
    assert {map_id(s) for s in ids} == {"DEU_B471-1", "DEU_Hoerstein-1"}
    for seed in range(6):
        assignment = split_by_map(ids, seed=seed)
        assert assignment["C-DEU_B471-1_4_T-1"] == assignment["C-DEU_B471-1_5_T-1"]
    origins = scenario_origins(
        store.load_manifest(), {(r["scenario_id"], r["source"]) for r in rows}
    )
    report = source_report(rows, assignment, {s: o[0] for s, o in origins.items()})
    assert set(report) == {"SUMO", "other"}
    assert sum(v["maps"] for v in report["other"].values()) == 1


@pytest.mark.parametrize(
    ("reason", "kind"),
    [
        ("duplicate: same content as /a/b.xml (planned once)", "duplicate: same content"),
        (
            "no usable planning problem (problem 801: no route to the goal (x))",
            "no route to the goal (x)",
        ),
        (
            "the obstacles' positions advance 1.52x faster than their recorded speeds: the "
            "file's time step (0.1 s) does not match its trajectories",
            "the obstacles' positions advance Nx faster than their recorded speeds: the "
            "file's time step (N s) does not match its trajectories",
        ),
    ],
)
def test_reasons_group_without_what_names_one_file(reason, kind):
    assert reason_kind(reason) == kind
