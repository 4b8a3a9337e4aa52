"""A dataset folder (DATA_DIR) as the viewer reads it: a small index up front, rows on demand.

Design: a 100k-instance dataset must open in seconds, so nothing reads the nested columns
(history, agents, futures) of every row. The *index* is the few flat columns a scenario list,
its filters and its step slider need (``INDEX_COLUMNS``), read from every published shard with a
column projection (``pyarrow.dataset``, threaded); a sample's full row is read when the page
asks for it, from its one shard, filtered on ``instance_id`` (row-group statistics skip the
rest). A folder that is still being written is the normal case: hidden pending and temporary
files are not shards (``DatasetStore.iter_shards``), the index is refreshed on each request from
the shards' (size, mtime), so new shards appear and rewritten ones are reread while the others
stay cached, and a shard that cannot be read (replaced or cut between listing and reading) is
left out with its reason in ``problems`` until it reads. ``manifest.json`` (scenario status,
per-rollout end reasons) and ``failures.jsonl`` are reread when they change. Nothing is written.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as pads
import pyarrow.parquet as pq

from stylevla.dataset.instance import INSTANCE_SCHEMA
from stylevla.dataset.store import SHARD_SUFFIX, DatasetStore, with_optional_columns
from stylevla.view.files import read_json, stat_key

#: The columns read from every shard up front (flat, small).
INDEX_COLUMNS: tuple[str, ...] = (
    "instance_id",
    "scenario_id",
    "planning_problem_id",
    "style",
    "step",
    "time_s",
    "source",
    "kept",
    "conformance",
    "bev_path",
    "fpv_path",
)
_INDEX_SCHEMA = pa.schema([INSTANCE_SCHEMA.field(n) for n in INDEX_COLUMNS])


@dataclass
class _Shard:
    key: tuple[int, int]
    table: pa.Table


@dataclass
class DatasetIndex:
    """The index table (``INDEX_COLUMNS`` plus ``shard``, the row's shard file name) and the
    reasons why shards were left out."""

    table: pa.Table
    problems: list[str] = field(default_factory=list)


class DatasetReader:
    """Read-only access to one DATA_DIR (module docstring)."""

    def __init__(self, data_dir: str | os.PathLike[str]) -> None:
        self.root = Path(data_dir)
        self.store = DatasetStore(self.root)
        self._shards: dict[str, _Shard] = {}
        self._problems: dict[str, str] = {}
        self._index: DatasetIndex | None = None
        self._index_keys: tuple | None = None
        self._manifest: tuple[tuple[int, int] | None, dict[str, Any]] = (None, {})
        self._reasons: tuple[tuple, dict[str, dict[tuple[int, str], str]]] | None = None
        self._version = 0  # bumped whenever the index is rebuilt
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ index
    def index(self) -> DatasetIndex:
        """The current index: shards added or changed since the last call are (re)read."""
        with self._lock:
            paths = {p.name: p for p in self.store.iter_shards()}
            keys = {name: stat_key(p) for name, p in paths.items()}
            for gone in set(self._shards) - set(paths):
                del self._shards[gone]
            stale = [n for n, k in keys.items() if k is not None and (
                n not in self._shards or self._shards[n].key != k)]  # fmt: skip
            if stale:
                self._read_shards([paths[n] for n in stale], keys)
            state = tuple(sorted((n, s.key) for n, s in self._shards.items()))
            state += tuple(sorted(self._problems.items()))
            if self._index is None or state != self._index_keys:
                tables = [self._shards[n].table for n in sorted(self._shards)]
                table = (
                    pa.concat_tables(tables)
                    if tables
                    else _INDEX_SCHEMA.append(pa.field("shard", pa.string())).empty_table()
                )
                problems = [f"{n}: {why}" for n, why in sorted(self._problems.items())]
                self._index = DatasetIndex(table, problems)
                self._index_keys = state
                self._version += 1
            return self._index

    def _read_shards(self, paths: list[Path], keys: dict[str, tuple[int, int] | None]) -> None:
        """Read the index columns of ``paths``: all at once (threaded), one by one on error."""
        tables: dict[str, pa.Table] = {}
        try:
            ds = pads.dataset([str(p) for p in paths], format="parquet", schema=_INDEX_SCHEMA)
            batches: dict[str, list[pa.RecordBatch]] = {p.name: [] for p in paths}
            for tagged in ds.scanner(columns=list(INDEX_COLUMNS)).scan_batches():
                batches[Path(tagged.fragment.path).name].append(tagged.record_batch)
            for name, got in batches.items():
                tables[name] = pa.Table.from_batches(got, schema=_INDEX_SCHEMA)
        except (OSError, pa.ArrowException):
            tables = {}
            for p in paths:
                try:
                    tables[p.name] = pq.read_table(p, columns=list(INDEX_COLUMNS))
                except (OSError, pa.ArrowException) as exc:
                    self._problems[p.name] = f"unreadable shard ({type(exc).__name__}: {exc})"
                    self._shards.pop(p.name, None)
        for name, table in tables.items():
            table = table.select(list(INDEX_COLUMNS)).cast(_INDEX_SCHEMA)
            shard = pa.array([name] * table.num_rows, pa.string())
            self._shards[name] = _Shard(keys[name], table.append_column("shard", shard))
            self._problems.pop(name, None)

    # ------------------------------------------------------------------ rows
    def row(self, instance_id: str) -> dict[str, Any] | None:
        """The full row of ``instance_id`` (every column), or None if no shard has it."""
        table = self.index().table
        hit = table.filter(pc.equal(table["instance_id"], instance_id))
        if hit.num_rows == 0:
            return None
        path = self.store.instances_dir / hit["shard"][0].as_py()
        try:
            rows = with_optional_columns(
                pq.read_table(path, filters=[("instance_id", "==", instance_id)])
            ).to_pylist()  # the same columns as DatasetStore.read_instances
        except (OSError, pa.ArrowException):
            return None  # replaced while being read: the next index call rereads it
        return rows[0] if rows else None

    def scenario_rows(self, scenario_id: str) -> pa.Table:
        """The index rows of one scenario, ordered by planning problem, style and step."""
        table = self.index().table
        hit = table.filter(pc.equal(table["scenario_id"], scenario_id))
        return hit.sort_by([("planning_problem_id", "ascending"), ("style", "ascending"),
                            ("step", "ascending")])  # fmt: skip

    # ------------------------------------------------------------------ side files
    def manifest(self) -> dict[str, Any]:
        """``manifest.json`` (reread when it changes; ``{}`` while it does not parse)."""
        key = stat_key(self.store.manifest_path)
        if key != self._manifest[0]:
            self._manifest = (key, read_json(self.store.manifest_path))
        return self._manifest[1]

    def end_reasons(self) -> dict[str, dict[tuple[int, str], str]]:
        """Per scenario id, the build's end reason of each (planning problem, style) rollout,
        from the manifest's episode entries (a manifest key is its shard's name)."""
        index = self.index()
        cache_key = (self._version, stat_key(self.store.manifest_path))
        if self._reasons is not None and self._reasons[0] == cache_key:
            return self._reasons[1]
        table = index.table
        pairs = table.group_by(["shard", "scenario_id"]).aggregate([]).to_pylist()
        by_shard: dict[str, list[str]] = {}
        for p in pairs:
            by_shard.setdefault(p["shard"], []).append(p["scenario_id"])
        out: dict[str, dict[tuple[int, str], str]] = {}
        for key, entry in (self.manifest().get("scenarios") or {}).items():
            if not isinstance(entry, dict):
                continue
            for sid in by_shard.get(f"{key}{SHARD_SUFFIX}", []):
                for ep in entry.get("episodes") or []:
                    if isinstance(ep, dict) and ep.get("end_reason"):
                        pp = int(ep.get("planning_problem_id") or 0)
                        out.setdefault(sid, {})[(pp, str(ep.get("style")))] = str(ep["end_reason"])
        self._reasons = (cache_key, out)
        return out

    def failures(self) -> list[dict[str, Any]]:
        """The skipped scenario files (``failures.jsonl``; a torn line is skipped)."""
        return self.store.load_failures()
