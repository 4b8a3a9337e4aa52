"""On-disk layout of a dataset folder: Parquet shards, manifest, failures (shared/DESIGN.md).

```
DATA_DIR/ manifest.json · instances/<key>.parquet · failures.jsonl · filter.json · renders/
          .lock (manifest/failures updates) · .build.lock (the running build)
```
Design:
- every write is atomic (temporary file in the same folder, fsync, ``os.replace``), so a crash
  leaves either the old or the new file, never half of one, and a rerun can trust what exists;
- a shard is written from rows matching ``INSTANCE_SCHEMA`` with fixed Parquet options, and the
  bytes depend only on the rows (pyarrow embeds no timestamps), so rewriting unchanged data gives
  byte-identical files;
- the manifest and ``failures.jsonl`` are read-modify-written under an ``fcntl`` lock on a side
  file, so several processes on one machine may update them; the manifest records per scenario
  whether it is done, which is what resuming a build reads;
- a build writes each shard first as a hidden *pending* file (``instances/.<key>.parquet.pending``)
  and the building process alone publishes it (rename) right before recording it in the manifest,
  so a killed or stopped build leaves no shard the manifest does not know; leftovers of pending
  and temporary files are removed by the next build;
- one build at a time per folder: ``build_lock`` holds an exclusive ``fcntl`` lock on
  ``.build.lock`` (the holder's pid inside) for the whole build and refuses a second one.
"""

from __future__ import annotations

import contextlib
import fcntl
import importlib.metadata
import json
import os
import platform
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from stylevla.dataset.instance import (
    FULL_SCHEMA,
    INSTANCE_SCHEMA,
    OPTIONAL_DEFAULTS,
    OPTIONAL_SCHEMA,
)

MANIFEST_NAME = "manifest.json"
FAILURES_NAME = "failures.jsonl"
FILTER_NAME = "filter.json"
INSTANCES_DIR = "instances"
RENDERS_DIR = "renders"
SHARD_SUFFIX = ".parquet"
PENDING_SUFFIX = ".pending"
BUILD_LOCK_NAME = ".build.lock"
PARQUET_COMPRESSION = "zstd"
SCENARIO_STATUSES = ("done", "failed")
#: Distributions whose versions the manifest records (missing ones are recorded as ``None``).
VERSIONED_PACKAGES = ("stylevla", "commonroad-io", "frenetix", "numpy", "pyarrow", "scikit-learn")

_KEY_RE = re.compile(r"^[A-Za-z0-9_\-][A-Za-z0-9_.\-]*$")


# --------------------------------------------------------------------------- atomic writes
def _fsync_dir(path: Path) -> None:
    """Flush the directory entry (the rename) to disk; best effort where unsupported."""
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], fsync: bool = True) -> Iterator[Path]:
    """A temporary file name beside ``path`` (created empty) for the block to write; when the
    block ends without error the file is fsynced (unless ``fsync`` is off: a hard link to a file
    written elsewhere) and renamed onto ``path``, otherwise removed and ``path`` left as it was.
    Creates missing parent folders. The one atomic-write recipe of the project (JSON, text,
    Parquet, images)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        if fsync:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (``atomic_path``): temp file, fsync, rename."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """``atomic_write_bytes`` of ``text`` encoded with ``encoding``."""
    return atomic_write_bytes(path, text.encode(encoding))


def atomic_write_json(path: str | os.PathLike[str], obj: Any, indent: int | None = 2) -> Path:
    """Write ``obj`` as JSON (UTF-8, trailing newline) atomically. Floats round-trip exactly."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, ensure_ascii=False) + "\n")


@contextlib.contextmanager
def _locked(lock_path: Path) -> Iterator[None]:
    """Exclusive advisory lock on ``lock_path`` for read-modify-write of shared files."""
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a+b") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


class FolderInUse(RuntimeError):
    """Another process holds the build lock of a dataset folder; the message says which."""


@contextlib.contextmanager
def build_lock(data_dir: str | os.PathLike[str], holder: str = "build") -> Iterator[None]:
    """Hold the exclusive lock of ``data_dir`` (created if missing) or raise ``FolderInUse``.

    ``build`` and ``render`` both rewrite the folder's shards, so both hold it (``holder`` names
    the command in the other one's message). The lock is an ``fcntl`` lock, so it is released
    when the holder exits in any way (also SIGKILL); the pid and command written into the file
    only serve the message.
    """
    data_dir = Path(data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    path = data_dir / BUILD_LOCK_NAME
    fh = open(path, "a+", encoding="utf-8")  # noqa: SIM115 - held for the whole build
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            pid, _, other = fh.read().strip().partition(" ")
            raise FolderInUse(
                f"{data_dir} is in use by another {other or 'build'} (pid {pid or 'unknown'}); "
                "wait for it to finish or choose another --out"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()} {holder}\n")
        fh.flush()
        try:
            yield
        finally:
            fh.seek(0)
            fh.truncate()
            fh.flush()
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
    finally:
        fh.close()


# --------------------------------------------------------------------------- parquet
def _shard_schema(table: pa.Table) -> pa.Schema:
    """``INSTANCE_SCHEMA`` plus the optional columns (``instance.OPTIONAL_SCHEMA``) when ``table``
    has a recovery row: a shard without one is written exactly as before they existed."""
    has_recovery = (
        "recovery" in table.schema.names and pc.any(pc.fill_null(table["recovery"], False)).as_py()
    )
    return FULL_SCHEMA if has_recovery else INSTANCE_SCHEMA


def table_to_parquet_bytes(table: pa.Table) -> bytes:
    """Serialise ``table`` (cast to ``INSTANCE_SCHEMA``, with the optional columns where it has a
    recovery row) with the store's fixed Parquet options."""
    schema = _shard_schema(table)
    if schema is FULL_SCHEMA:
        table = with_optional_columns(table)
    table = table.select(schema.names).cast(schema)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression=PARQUET_COMPRESSION)
    return sink.getvalue().to_pybytes()


def package_versions() -> dict[str, str | None]:
    """Python and ``VERSIONED_PACKAGES`` versions via ``importlib.metadata`` (None if absent)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in VERSIONED_PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def _empty_manifest() -> dict[str, Any]:
    return {"config": {}, "versions": {}, "seed": None, "scenarios": {}}


class DatasetStore:
    """A dataset folder: shards under ``instances/``, renders, manifest, failures, filter.

    Constructing a store touches nothing on disk; folders are created by the first write, so
    reading (stats, export) never creates an empty dataset by accident.
    """

    def __init__(self, data_dir: str | os.PathLike[str]) -> None:
        self.data_dir = Path(data_dir)
        self.instances_dir = self.data_dir / INSTANCES_DIR
        self.renders_dir = self.data_dir / RENDERS_DIR
        self.manifest_path = self.data_dir / MANIFEST_NAME
        self.failures_path = self.data_dir / FAILURES_NAME
        self.filter_path = self.data_dir / FILTER_NAME
        self._lock_path = self.data_dir / ".lock"

    def __repr__(self) -> str:
        return f"DatasetStore({str(self.data_dir)!r})"

    # ------------------------------------------------------------------ shards
    @staticmethod
    def check_key(key: str) -> str:
        """Validate a shard key: letters, digits, ``_ - .``, not starting with a dot."""
        if not isinstance(key, str) or not _KEY_RE.match(key) or key in (".", ".."):
            raise ValueError(f"shard key must be file-name safe ([A-Za-z0-9_.-]), got {key!r}")
        return key

    def shard_path(self, key: str) -> Path:
        """``instances/<key>.parquet``."""
        return self.instances_dir / f"{self.check_key(key)}{SHARD_SUFFIX}"

    def write_shard(self, key: str, rows: list[dict[str, Any]]) -> Path:
        """Write ``rows`` (dicts matching ``INSTANCE_SCHEMA``; missing fields are null) as one
        zstd Parquet shard, atomically. The same rows always give the same bytes."""
        table = pa.Table.from_pylist(list(rows), schema=FULL_SCHEMA)
        return self.write_table(key, table)

    def write_table(self, key: str, table: pa.Table) -> Path:
        """Write an Arrow table (cast to ``INSTANCE_SCHEMA``) as shard ``key``, atomically."""
        return atomic_write_bytes(self.shard_path(key), table_to_parquet_bytes(table))

    def pending_shard_path(self, key: str) -> Path:
        """``instances/.<key>.parquet.pending``: a shard written but not yet published."""
        return self.instances_dir / f".{self.check_key(key)}{SHARD_SUFFIX}{PENDING_SUFFIX}"

    def write_pending_shard(self, key: str, rows: list[dict[str, Any]]) -> Path:
        """``write_shard`` into the pending path: invisible to readers until ``publish_shard``."""
        table = pa.Table.from_pylist(list(rows), schema=FULL_SCHEMA)
        return atomic_write_bytes(self.pending_shard_path(key), table_to_parquet_bytes(table))

    def publish_shard(self, key: str) -> Path:
        """Rename pending shard ``key`` to its shard path (atomic; replaces an older shard)."""
        path = self.shard_path(key)
        os.replace(self.pending_shard_path(key), path)
        _fsync_dir(self.instances_dir)
        return path

    def discard_pending(self, key: str | None = None) -> int:
        """Remove the pending and temporary files of shard ``key`` (all shards if None).

        What a killed or stopped build leaves behind; returns how many files were removed.
        """
        if not self.instances_dir.is_dir():
            return 0
        prefix = "" if key is None else f"{self.check_key(key)}{SHARD_SUFFIX}."
        removed = 0
        for p in self.instances_dir.iterdir():
            name = (
                p.name
            )  # .<key>.parquet.pending, ..<key>.parquet.pending.*.tmp, .<key>.parquet.*.tmp
            if (
                name.startswith(".")
                and name.lstrip(".").startswith(prefix)
                and (name.endswith(PENDING_SUFFIX) or name.endswith(".tmp"))
            ):
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
                    removed += 1
        return removed

    def remove_shards(self) -> int:
        """Delete every shard, pending file and the filter (a rebuild from scratch); returns the
        number of shards removed."""
        n = 0
        for p in list(self.iter_shards()):
            p.unlink()
            n += 1
        self.discard_pending()
        with contextlib.suppress(FileNotFoundError):
            self.filter_path.unlink()
        return n

    def has_shard(self, key: str) -> bool:
        """Whether shard ``key`` exists and ends with the Parquet magic (is complete)."""
        path = self.shard_path(key)
        try:
            size = path.stat().st_size
            if size < 12:
                return False
            with open(path, "rb") as fh:
                fh.seek(-4, os.SEEK_END)
                return fh.read(4) == b"PAR1"
        except OSError:
            return False

    def iter_shards(self) -> Iterator[Path]:
        """Paths of all shards, sorted by name (temporary files are skipped)."""
        if not self.instances_dir.is_dir():
            return
        paths = sorted(
            p
            for p in self.instances_dir.iterdir()
            if p.name.endswith(SHARD_SUFFIX) and not p.name.startswith(".") and p.is_file()
        )
        yield from paths

    def shard_keys(self) -> list[str]:
        """Keys of all shards, sorted."""
        return [p.name[: -len(SHARD_SUFFIX)] for p in self.iter_shards()]

    @staticmethod
    def read_shard(path: str | os.PathLike[str], columns: list[str] | None = None) -> pa.Table:
        """One shard as a table with ``INSTANCE_SCHEMA`` types (only ``columns`` if given)."""
        names = _check_columns(columns)
        present = set(pq.read_schema(path).names)
        table = with_optional_columns(
            pq.read_table(path, columns=[n for n in names if n in present])
        )
        schema = pa.schema([FULL_SCHEMA.field(n) for n in names])
        return table.select(names).cast(schema)

    def read_instances(self, columns: list[str] | None = None, kept_only: bool = False) -> pa.Table:
        """All shards concatenated in sorted shard order (``columns`` only, if given).

        ``kept_only`` keeps rows whose ``kept`` is true (null, i.e. not yet filtered, counts as
        not kept). With no shards, an empty table with the (selected) schema.
        """
        names = _check_columns(columns)
        read_names = names if (not kept_only or "kept" in names) else [*names, "kept"]
        schema = pa.schema([FULL_SCHEMA.field(n) for n in read_names])
        tables = [self.read_shard(p, read_names) for p in self.iter_shards()]
        table = pa.concat_tables(tables) if tables else schema.empty_table()
        if kept_only:
            table = table.filter(pc.fill_null(table["kept"], False))
            table = table.select(names)
        return table

    # ------------------------------------------------------------------ manifest
    def load_manifest(self) -> dict[str, Any]:
        """``manifest.json`` with the keys ``config, versions, seed, scenarios`` always present."""
        manifest = _empty_manifest()
        if self.manifest_path.exists():
            manifest.update(json.loads(self.manifest_path.read_text(encoding="utf-8")))
        return manifest

    def update_manifest(
        self,
        config: dict[str, Any] | None = None,
        scenario: tuple[str, dict[str, Any]] | None = None,
        seed: int | None = None,
        extra: dict[str, Any] | None = None,
        reset_scenarios: bool = False,
    ) -> dict[str, Any]:
        """Update ``manifest.json`` atomically and return it; other keys are preserved.

        ``config`` replaces the recorded config and refreshes ``versions`` (``seed`` is taken
        from ``config["seed"]`` unless given). ``scenario = (key, status)`` sets that scenario's
        entry: ``status`` must be ``"done"`` or ``"failed"``; ``file``, ``n_instances``,
        ``episodes`` and ``reason`` default to ``""``, 0, ``[]`` and ``""``. ``extra``: further
        top-level keys to set (e.g. ``build_version``); ``reset_scenarios`` empties the entries.
        """
        with _locked(self._lock_path):
            manifest = self.load_manifest()
            if reset_scenarios:
                manifest["scenarios"] = {}
            if extra:
                manifest.update(extra)
            if config is not None:
                manifest["config"] = config
                manifest["versions"] = package_versions()
                if seed is None and isinstance(config, dict) and "seed" in config:
                    seed = config["seed"]
            elif not manifest.get("versions"):
                manifest["versions"] = package_versions()
            if seed is not None:
                manifest["seed"] = seed
            if scenario is not None:
                key, status = scenario
                entry = _scenario_entry(key, status)
                scenarios = dict(manifest.get("scenarios") or {})
                scenarios[key] = entry
                manifest["scenarios"] = {k: scenarios[k] for k in sorted(scenarios)}
            atomic_write_json(self.manifest_path, manifest)
        return manifest

    def scenario_done(self, key: str) -> bool:
        """Whether the manifest says ``key`` is done and its shard is complete (resume check)."""
        entry = self.load_manifest()["scenarios"].get(key)
        return bool(entry) and entry.get("status") == "done" and self.has_shard(key)

    # ------------------------------------------------------------------ failures
    def load_failures(self) -> list[dict[str, Any]]:
        """Entries of ``failures.jsonl`` (unparseable lines are skipped)."""
        if not self.failures_path.exists():
            return []
        out = []
        for line in self.failures_path.read_text(encoding="utf-8").splitlines():
            with contextlib.suppress(json.JSONDecodeError):
                if line.strip():
                    out.append(json.loads(line))
        return out

    def record_failure(self, file: str, reason: str, traceback: str = "") -> bool:
        """Append ``{file, reason[, traceback]}`` to ``failures.jsonl`` unless the same file and
        reason are there already (an unexpected error keeps its traceback beside the one-line
        reason). Returns whether a line was appended (a rerun that fails the same way appends
        nothing)."""
        entry = {"file": str(file), "reason": str(reason)}
        if traceback:
            entry["traceback"] = str(traceback)
        line = json.dumps(entry, ensure_ascii=False)
        with _locked(self._lock_path):
            if self.failures_path.exists():
                if any(
                    e.get("file") == entry["file"] and e.get("reason") == entry["reason"]
                    for e in self.load_failures()
                ):
                    return False
                needs_newline = self.failures_path.stat().st_size > 0 and not (
                    self.failures_path.read_bytes().endswith(b"\n")
                )
            else:
                needs_newline = False
            self.data_dir.mkdir(parents=True, exist_ok=True)
            with open(self.failures_path, "a", encoding="utf-8") as fh:
                fh.write(("\n" if needs_newline else "") + line + "\n")
                fh.flush()
                os.fsync(fh.fileno())
        return True


def with_optional_columns(table: pa.Table) -> pa.Table:
    """``table`` with the optional columns added where missing and ``recovery``'s nulls false
    (``instance.OPTIONAL_DEFAULTS``)."""
    for field in OPTIONAL_SCHEMA:
        default = OPTIONAL_DEFAULTS[field.name]
        if field.name not in table.schema.names:
            table = table.append_column(field, pa.array([default] * table.num_rows, field.type))
        elif default is not None:
            i = table.schema.get_field_index(field.name)
            table = table.set_column(i, field, pc.fill_null(table[field.name], default))
    return table


def _check_columns(columns: list[str] | None) -> list[str]:
    if columns is None:
        return list(FULL_SCHEMA.names)
    unknown = [c for c in columns if c not in FULL_SCHEMA.names]
    if unknown:
        raise KeyError(f"unknown instance column(s) {unknown}")
    return list(columns)


def _scenario_entry(key: str, status: dict[str, Any]) -> dict[str, Any]:
    if not isinstance(status, dict) or status.get("status") not in SCENARIO_STATUSES:
        raise ValueError(
            f"scenario {key!r}: status must be a dict with status in {SCENARIO_STATUSES}"
        )
    entry: dict[str, Any] = {"status": status["status"], "file": "", "n_instances": 0}
    entry["episodes"] = []
    entry["reason"] = ""
    entry.update(status)
    return entry
