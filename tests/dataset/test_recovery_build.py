"""``build --recovery K``: K = 0 writes what the build wrote before; K > 0 adds flagged,
seeded recovery instances beside unchanged clean ones, and the filter is fitted on the clean."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from stylevla.dataset.build import BuildConfig, build_dataset
from stylevla.dataset.instance import OPTIONAL_SCHEMA
from stylevla.dataset.stats import dataset_stats
from stylevla.dataset.store import DatasetStore

from ..conftest import write_straight_road

FAST = BuildConfig(samples=100, occlusion=False)
#: sha256 of the shard's content (``_content_sha``: its Arrow schema and rows, floats rounded to
#: ``DECIMALS``) and of filter.json that ``build_dataset([road], out, FAST, workers=0)`` writes for
#: ``write_straight_road(heading=0, ego_v=8, lanes=1)``, as it wrote before recovery rollouts
#: existed (commit 18c5fa9). The shard's content, not its bytes: a Parquet file names the pyarrow
#: that wrote it (``created_by``). Rounded: the unrounded rows of the same code differed between
#: two machines of this project (the first golden, taken on another VM, failed on an AMD EPYC with
#: AVX-512, numpy 2.4.6, scipy 1.17.1, scikit-learn 1.9.1, while commit 18c5fa9 checked out
#: there wrote exactly what today's code writes): the last bits of the floats are the machine's,
#: what the build writes is ours. Regenerate (only after a deliberate change of what a build
#: writes, with a new BUILD_VERSION) by running that build and hashing as below.
GOLDEN_SHARD = "ab5edca8acad7debdbd86249f88700989fc4e8bfbb4f6554df8940891995d259"
#: decimals the shard's floats are rounded to before hashing (1 µm, 1e-6 m/s)
DECIMALS = 6
GOLDEN_FILTER = "76f41681526c3f49bd31161f2ec18d6d6e7c1311a816b5c645fc4a8d951d8b83"


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _rounded(value):
    """``value`` with every float rounded to ``DECIMALS`` (nested lists and dicts; -0.0 as 0.0)."""
    if isinstance(value, float):
        return round(value, DECIMALS) + 0.0
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    return value


def _content_sha(shard: Path) -> str:
    """sha256 of a shard's schema (names and types) and rows, as JSON: what the build wrote,
    independent of the Parquet writer's version string."""
    table = pq.read_table(shard)
    text = json.dumps(
        {
            "schema": [[f.name, str(f.type)] for f in table.schema],
            "rows": _rounded(table.to_pylist()),
        },
        sort_keys=True,
        default=repr,
    )
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.fixture(scope="module")
def road(tmp_path_factory) -> Path:
    return write_straight_road(
        tmp_path_factory.mktemp("road") / "road_0.xml", heading=0.0, ego_v=8.0, lanes=1
    )


@pytest.fixture(scope="module")
def built(tmp_path_factory, road) -> dict[int, Path]:
    root = tmp_path_factory.mktemp("built")
    out = {}
    for k in (0, 1):
        out[k] = root / f"k{k}"
        build_dataset(
            [str(road)], out[k], BuildConfig(samples=100, occlusion=False, recovery=k), workers=0
        )
    return out


def test_without_recovery_the_shard_content_and_filter_are_identical_to_before(built):
    shards = sorted((built[0] / "instances").glob("*.parquet"))
    assert [_content_sha(p) for p in shards] == [GOLDEN_SHARD]
    assert _sha(built[0] / "filter.json") == GOLDEN_FILTER
    assert not set(OPTIONAL_SCHEMA.names) & set(pq.read_schema(shards[0]).names)
    manifest = json.loads((built[0] / "manifest.json").read_text())
    assert "recovery" not in manifest["config"]
    entry = next(iter(manifest["scenarios"].values()))
    assert "n_recovery" not in entry and not any("recovery" in e for e in entry["episodes"])


def test_recovery_instances_are_added_flagged_and_the_clean_ones_are_unchanged(built):
    clean = DatasetStore(built[0]).read_instances().to_pylist()
    both = DatasetStore(built[1]).read_instances().to_pylist()
    rec = [r for r in both if r["recovery"]]
    assert rec and all(r["instance_id"].endswith("-r1") for r in rec)
    assert len({r["recovery_seed"] for r in rec}) == 1  # one seed per problem and rollout
    # the clean rows, their conformance and kept flags included, are those of the K = 0 build:
    # the filter is fitted on the clean rollouts only
    assert [r for r in both if not r["recovery"]] == clean
    assert (built[1] / "filter.json").read_bytes() == (built[0] / "filter.json").read_bytes()
    assert all(r["conformance"] is not None and r["kept"] is not None for r in rec)
    # the recovery rollout left the clean path: its futures differ
    futures = {r["instance_id"]: r["future"] for r in clean}
    assert any(futures.get(r["instance_id"][:-3]) != r["future"] for r in rec)
    manifest = json.loads((built[1] / "manifest.json").read_text())
    assert manifest["config"]["recovery"] == 1
    entry = next(iter(manifest["scenarios"].values()))
    assert entry["n_recovery"] == len(rec) and entry["n_instances"] == len(both)
    rec_eps = [e for e in entry["episodes"] if e.get("recovery")]
    assert len(rec_eps) == 5 and {e["recovery_seed"] for e in rec_eps} == {rec[0]["recovery_seed"]}
    stats = dataset_stats(built[1])
    assert stats["n_recovery"] == len(rec)
    assert stats["episodes"]["n_episodes"] == 5 and stats["episodes"]["recovery"]["n_episodes"] == 5
    assert "n_recovery" not in dataset_stats(built[0])


def test_the_same_seed_rebuilds_the_same_bytes_and_another_k_is_refused(tmp_path, road, built):
    again = tmp_path / "again"
    build_dataset(
        [str(road)], again, BuildConfig(samples=100, occlusion=False, recovery=1), workers=0
    )
    a = sorted((again / "instances").glob("*.parquet"))
    b = sorted((built[1] / "instances").glob("*.parquet"))
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
    with pytest.raises(ValueError, match="other settings"):
        build_dataset([str(road)], again, FAST, workers=0)
    with pytest.raises(ValueError, match="other settings"):
        build_dataset([str(road)], built[0], BuildConfig(samples=100, occlusion=False, recovery=2))
    with pytest.raises(ValueError, match="recovery"):
        BuildConfig(recovery=-1)
