"""The dataset reader on a real folder, whole and while it is being written."""

from __future__ import annotations

import shutil

from stylevla.dataset.store import DatasetStore
from stylevla.view.dataset import INDEX_COLUMNS, DatasetReader

from .conftest import copy_folder


def _snapshot(root):
    return sorted((str(p), p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*"))


def test_index_and_rows_match_the_store_and_write_nothing(view_folders):
    before = _snapshot(view_folders.data)
    reader = DatasetReader(view_folders.data)
    index = reader.index()
    store = DatasetStore(view_folders.data)
    full = store.read_instances()
    assert index.problems == []
    assert index.table.num_rows == full.num_rows
    assert set(INDEX_COLUMNS) < set(index.table.column_names)
    assert sorted(index.table["instance_id"].to_pylist()) == sorted(full["instance_id"].to_pylist())
    want = full.slice(7, 1).to_pylist()[0]
    assert reader.row(want["instance_id"]) == want
    assert reader.row("no__1__default__0000") is None
    rows = reader.scenario_rows(want["scenario_id"]).to_pylist()
    assert [r["step"] for r in rows if r["style"] == want["style"]] == sorted(
        r["step"] for r in rows if r["style"] == want["style"]
    )
    assert reader.end_reasons()[want["scenario_id"]]
    assert _snapshot(view_folders.data) == before


def test_a_folder_being_written(view_folders, tmp_path):
    """Shards appear, a pending file is not one, a cut shard is reported and left out until it
    reads, a rewritten shard is reread."""
    data = copy_folder(view_folders.data, tmp_path / "data")
    shards = sorted((data / "instances").glob("*.parquet"))
    assert len(shards) == 2
    aside = tmp_path / shards[1].name
    shutil.move(shards[1], aside)
    reader = DatasetReader(data)
    n_first = reader.index().table.num_rows
    # the build writes the next shard as a hidden pending file first
    shutil.copy(aside, data / "instances" / f".{aside.name}.pending")
    assert reader.index().table.num_rows == n_first
    # a shard cut short (copied half-way)
    shards[1].write_bytes(aside.read_bytes()[: aside.stat().st_size // 2])
    index = reader.index()
    assert index.table.num_rows == n_first
    assert len(index.problems) == 1 and aside.name in index.problems[0]
    # published whole: it reads, the problem is gone
    shutil.copy(aside, shards[1])
    index = reader.index()
    total = DatasetStore(data).read_instances(["instance_id"]).num_rows
    assert index.table.num_rows == total > n_first and index.problems == []
    # a shard removed (a rebuild) leaves the index
    shards[0].unlink()
    assert reader.index().table.num_rows == total - n_first
