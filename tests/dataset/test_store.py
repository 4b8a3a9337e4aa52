"""Tests of stylevla.dataset.store."""

from __future__ import annotations

import json

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from stylevla.dataset.instance import FULL_SCHEMA, INSTANCE_SCHEMA
from stylevla.dataset.store import (
    DatasetStore,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
)


def test_atomic_writes_leave_no_temp_files(tmp_path):
    target = tmp_path / "sub" / "file.bin"
    atomic_write_bytes(target, b"abc")
    atomic_write_text(tmp_path / "sub" / "t.txt", "héllo")
    atomic_write_json(tmp_path / "sub" / "j.json", {"x": 0.1 + 0.2})
    assert target.read_bytes() == b"abc"
    assert (tmp_path / "sub" / "t.txt").read_text(encoding="utf-8") == "héllo"
    assert json.loads((tmp_path / "sub" / "j.json").read_text())["x"] == 0.1 + 0.2
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["file.bin", "j.json", "t.txt"]


def test_atomic_write_failure_keeps_old_file(tmp_path):
    target = tmp_path / "f.json"
    atomic_write_json(target, {"a": 1})
    with pytest.raises(TypeError):
        atomic_write_json(target, {"a": object()})
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["f.json"]


def test_shard_keys_must_be_file_name_safe(tmp_path):
    store = DatasetStore(tmp_path)
    assert store.shard_path("ZAM_Tut-1_1.v2").name == "ZAM_Tut-1_1.v2.parquet"
    for bad in ["a/b", "", ".hidden", "a b", "..", "x\\y"]:
        with pytest.raises(ValueError):
            store.shard_path(bad)


def test_store_creates_nothing_until_written(tmp_path):
    store = DatasetStore(tmp_path / "d")
    assert list(store.iter_shards()) == []
    assert store.read_instances().num_rows == 0
    assert not (tmp_path / "d").exists()


def test_write_shard_roundtrip_and_deterministic_bytes(tmp_path, row_factory):
    store = DatasetStore(tmp_path)
    rows = [row_factory("sporty", step=i, v=5.0 + i) for i in range(3)]
    path = store.write_shard("s1", rows)
    first = path.read_bytes()
    store.write_shard("s1", rows)
    assert path.read_bytes() == first
    other = DatasetStore(tmp_path / "other").write_shard("s1", rows)
    assert other.read_bytes() == first
    assert store.has_shard("s1") and not store.has_shard("s2")
    table = store.read_instances()
    # readers get the optional recovery columns too, filled in (the shard has none)
    assert table.schema == FULL_SCHEMA
    assert pq.read_schema(path).names == INSTANCE_SCHEMA.names
    expected = pa.Table.from_pylist(rows, schema=INSTANCE_SCHEMA).to_pylist()
    assert table.to_pylist() == [{**r, "recovery": False, "recovery_seed": None} for r in expected]
    assert sorted(p.name for p in store.instances_dir.iterdir()) == ["s1.parquet"]


def test_has_shard_rejects_truncated_file(tmp_path, row_factory):
    store = DatasetStore(tmp_path)
    path = store.write_shard("s", [row_factory()])
    path.write_bytes(path.read_bytes()[:-10])
    assert not store.has_shard("s")


def test_read_instances_concatenates_sorted_and_filters(tmp_path, row_factory):
    store = DatasetStore(tmp_path)
    store.write_shard("b", [row_factory("comfort", step=0, kept=True)])
    store.write_shard(
        "a",
        [row_factory("default", step=0, kept=False), row_factory("default", step=1, kept=None)],
    )
    (store.instances_dir / ".b.parquet.tmp").write_bytes(b"junk")  # a crashed write
    assert [p.name for p in store.iter_shards()] == ["a.parquet", "b.parquet"]
    assert store.shard_keys() == ["a", "b"]
    t = store.read_instances(columns=["style", "step"])
    assert t.column_names == ["style", "step"]
    assert t.to_pylist() == [
        {"style": "default", "step": 0},
        {"style": "default", "step": 1},
        {"style": "comfort", "step": 0},
    ]
    kept = store.read_instances(columns=["style"], kept_only=True)
    assert kept.column_names == ["style"]
    assert kept["style"].to_pylist() == ["comfort"]
    with pytest.raises(KeyError):
        store.read_instances(columns=["nope"])


def test_empty_read_has_schema(tmp_path):
    t = DatasetStore(tmp_path).read_instances(columns=["features", "kept"], kept_only=True)
    assert t.num_rows == 0
    assert t.schema == pa.schema([INSTANCE_SCHEMA.field("features"), INSTANCE_SCHEMA.field("kept")])


def test_empty_shard_is_valid(tmp_path):
    store = DatasetStore(tmp_path)
    store.write_shard("empty", [])
    assert store.has_shard("empty")
    assert store.read_instances().num_rows == 0


def test_manifest_updates_preserve_other_keys(tmp_path):
    store = DatasetStore(tmp_path)
    assert store.load_manifest() == {"config": {}, "versions": {}, "seed": None, "scenarios": {}}
    store.update_manifest(config={"seed": 7, "horizon_s": 3.0})
    m = store.load_manifest()
    assert m["seed"] == 7 and m["config"]["horizon_s"] == 3.0
    assert {"python", "stylevla", "commonroad-io", "frenetix", "numpy"} <= set(m["versions"])
    assert m["versions"]["stylevla"]
    ep = {"planning_problem_id": 1, "style": "comfort", "steps": 10, "end_reason": "goal"}
    store.update_manifest(
        scenario=("b", {"status": "done", "file": "b.xml", "n_instances": 10, "episodes": [ep]})
    )
    store.update_manifest(scenario=("a", {"status": "failed", "file": "a.xml", "reason": "boom"}))
    m = store.load_manifest()
    assert m["config"] == {"seed": 7, "horizon_s": 3.0} and m["seed"] == 7
    assert list(m["scenarios"]) == ["a", "b"]
    assert m["scenarios"]["a"] == {
        "status": "failed",
        "file": "a.xml",
        "n_instances": 0,
        "episodes": [],
        "reason": "boom",
    }
    assert m["scenarios"]["b"]["episodes"] == [ep]
    # extra top-level keys written by someone else survive
    raw = json.loads(store.manifest_path.read_text())
    raw["note"] = "kept"
    atomic_write_json(store.manifest_path, raw)
    store.update_manifest(scenario=("a", {"status": "done", "file": "a.xml", "n_instances": 3}))
    m = store.load_manifest()
    assert m["note"] == "kept" and m["scenarios"]["a"]["status"] == "done"
    assert m["scenarios"]["b"]["n_instances"] == 10
    with pytest.raises(ValueError):
        store.update_manifest(scenario=("c", {"status": "maybe"}))


def test_scenario_done_needs_manifest_and_shard(tmp_path, row_factory):
    store = DatasetStore(tmp_path)
    store.write_shard("s", [row_factory()])
    assert not store.scenario_done("s")
    store.update_manifest(scenario=("s", {"status": "done", "n_instances": 1}))
    assert store.scenario_done("s")
    store.shard_path("s").unlink()
    assert not store.scenario_done("s")


def test_failures_are_deduplicated(tmp_path):
    store = DatasetStore(tmp_path)
    assert store.record_failure("a.xml", "parse error")
    assert store.record_failure("b.xml", "no lanelet")
    assert not store.record_failure("a.xml", "parse error")
    assert store.record_failure("a.xml", "other reason")
    lines = store.failures_path.read_text().splitlines()
    assert len(lines) == 3
    assert store.load_failures()[0] == {"file": "a.xml", "reason": "parse error"}


def test_an_unexpected_error_keeps_its_traceback_beside_the_reason(tmp_path):
    store = DatasetStore(tmp_path)
    trace = 'Traceback (most recent call last):\n  File "x.py", line 1\nIndexError: boom\n'
    assert store.record_failure("c.xml", "unexpected IndexError: boom", trace)
    assert not store.record_failure("c.xml", "unexpected IndexError: boom", trace + "again")
    (entry,) = store.load_failures()
    assert entry["reason"] == "unexpected IndexError: boom" and entry["traceback"] == trace
