"""Recovery samples in the export: train split only, counted, optional; val and test unchanged."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from PIL import Image

from stylevla.dataset.instance import make_instance_id
from stylevla.dataset.store import DatasetStore
from stylevla.export.llava import META_NAME, export_dataset, hf_path, llava_path
from stylevla.export.splits import SPLITS
from stylevla.styles import STYLES

from ..dataset.conftest import make_row

N_SCENARIOS = 12


def _rendered(root: Path, row: dict, colour: int) -> dict:
    rel = f"renders/bev/{row['instance_id']}.png"
    (root / rel).parent.mkdir(parents=True, exist_ok=True)
    Image.new("RGB", (8, 8), (colour % 256, 80, 40)).save(root / rel)
    row["bev_path"] = rel
    return row


def _distinct(row: dict) -> dict:
    """Every other style's future 0.4-2 m to the side: no sample is ambiguous."""
    row["style_futures"] = {
        other: None
        if other == row["style"]
        else [[r[0], r[1], r[2] + 0.4 * (j + 1), *r[3:]] for r in row["future"]]
        for j, other in enumerate(STYLES)
    }
    return row


def _data(root: Path) -> dict[str, dict]:
    """12 synthetic scenarios (maps of their own) × 5 styles × 2 steps, clean and kept, each
    state once more from a recovery rollout (offset future, kept, rendered); one recovery row
    per scenario is not kept."""
    store, rows = DatasetStore(root), {}
    for k in range(N_SCENARIOS):
        sid, shard = f"ZAM_Rec-{k}_1_T-1", []
        for style in STYLES:
            for step in (0, 1):
                gaps = {s: 1.0 for s in STYLES if s != style}
                row = make_row(
                    style, scenario_id=sid, step=step, v=5.0 + k, gaps=gaps, conformance=90.0
                )
                row["kept"] = True
                shard.append(_rendered(root, _distinct(row), 10 * k + step))
                rec = make_row(
                    style, scenario_id=sid, step=step, v=4.0 + k, gaps=gaps, conformance=85.0
                )
                rec["instance_id"] = make_instance_id(sid, 1, style, step, recovery=1)
                rec["future"] = [[r[0], r[1], r[2] + 0.3 * r[0], *r[3:]] for r in rec["future"]]
                rec["kept"] = not (style == "sporty" and step == 1)
                rec["recovery"], rec["recovery_seed"] = True, 1000 + k
                shard.append(_rendered(root, _distinct(rec), 10 * k + step + 5))
        store.write_shard(sid, shard)
        rows.update({r["instance_id"]: r for r in shard})
    return rows


@pytest.fixture(scope="module")
def rec_data(tmp_path_factory) -> tuple[Path, dict[str, dict]]:
    root = tmp_path_factory.mktemp("rec_data")
    return root, _data(root)


def _export(root: Path, out: Path, **kw) -> tuple[dict, dict[str, list[dict]], dict]:
    summary = export_dataset(root, out, drop_ambiguous=("train",), **kw)
    records = {s: json.loads(llava_path(out, s).read_text(encoding="utf-8")) for s in SPLITS}
    return summary, records, json.loads((out / META_NAME).read_text(encoding="utf-8"))


def test_recovery_samples_go_to_train_only_and_are_counted(rec_data, tmp_path):
    root, rows = rec_data
    summary, records, meta = _export(root, tmp_path / "with")
    train_sids = set(meta["scenarios"]["train"])
    rec_train = [r for r in records["train"] if r["meta"]["recovery"]]
    assert rec_train, "the train split gets recovery samples"
    for split in ("val", "test"):
        assert records[split], f"{split} must not be empty for this test"
        assert not any(r["meta"]["recovery"] for r in records[split])
        assert not any(r["id"].endswith("-r1") for r in records[split])
    for r in rec_train:  # only states of train maps, flagged with their rollout's seed
        assert r["meta"]["scenario_id"] in train_sids and r["id"].endswith("-r1")
        assert r["meta"]["recovery_seed"] == rows[r["id"]]["recovery_seed"]
        assert r["conversations"][1]["value"] != ""
    expected = [
        iid
        for iid, row in rows.items()
        if row.get("recovery") and row["kept"] and row["scenario_id"] in train_sids
    ]
    c = meta["counts"]["recovery"]
    assert sorted(r["id"] for r in rec_train) == sorted(expected)
    assert c["train"] == len(expected) and c["instances"] == sum(
        1 for r in rows.values() if r.get("recovery")
    )
    assert c["not_kept"] == N_SCENARIOS  # one per scenario
    assert c["not_train"] == sum(
        1
        for row in rows.values()
        if row.get("recovery") and row["kept"] and row["scenario_id"] not in train_sids
    )
    assert c["by_style"] == {
        s: sum(1 for r in rec_train if r["meta"]["style"] == s) for s in STYLES
    }
    assert summary["counts"]["train"] == len(records["train"])
    # HF and LLaMA-Factory hold the same train samples
    hf_ids = pq.read_table(hf_path(tmp_path / "with", "train"), columns=["id"])["id"].to_pylist()
    assert hf_ids == [r["id"] for r in records["train"]]
    lf = json.loads((tmp_path / "with" / "llamafactory" / "train.json").read_text())
    assert len(lf) == len(records["train"])
    assert all((tmp_path / "with" / r["image"]).is_file() for r in rec_train)


def test_without_recovery_samples_val_and_test_and_the_splits_are_the_same(rec_data, tmp_path):
    root, _rows = rec_data
    _, with_rec, meta_with = _export(root, tmp_path / "with")
    _, without, meta_without = _export(root, tmp_path / "without", recovery=False)
    assert not any(r["meta"]["recovery"] for recs in without.values() for r in recs)
    assert (
        meta_without["counts"]["recovery"]["left_out"]
        == meta_with["counts"]["recovery"]["instances"]
    )
    assert meta_without["scenarios"] == meta_with["scenarios"]
    assert meta_without["split_report"] == meta_with["split_report"]
    for split in ("val", "test"):
        assert (tmp_path / "with" / f"llava_{split}.json").read_bytes() == (
            tmp_path / "without" / f"llava_{split}.json"
        ).read_bytes()
    clean_train = [r for r in with_rec["train"] if not r["meta"]["recovery"]]
    assert clean_train == without["train"]
    assert (tmp_path / "with" / "style_filters.json").read_bytes() == (
        tmp_path / "without" / "style_filters.json"
    ).read_bytes()


def test_recovery_samples_the_filter_did_not_keep_are_exported_on_request(rec_data, tmp_path):
    root, rows = rec_data
    _, kept_only, meta = _export(root, tmp_path / "kept")
    _, every, meta_all = _export(root, tmp_path / "all", recovery_unfiltered=True)
    n_kept = sum(1 for r in kept_only["train"] if r["meta"]["recovery"])
    n_all = sum(1 for r in every["train"] if r["meta"]["recovery"])
    train = set(meta["scenarios"]["train"])
    assert n_all - n_kept == sum(
        1
        for r in rows.values()
        if r.get("recovery") and not r["kept"] and r["scenario_id"] in train
    )
    assert meta_all["counts"]["recovery"]["not_kept"] == 0
    assert [r for r in every["train"] if not r["meta"]["recovery"]] == [
        r for r in kept_only["train"] if not r["meta"]["recovery"]
    ]
    for split in ("val", "test"):
        assert every[split] == kept_only[split]


def test_counterfactual_samples_of_recovery_states_are_flagged_both_ways(rec_data, tmp_path):
    root, _ = rec_data
    summary, records, _ = _export(root, tmp_path / "cf", counterfactual=True)
    cf_rec = [r for r in records["train"] if r["meta"]["counterfactual"] and r["meta"]["recovery"]]
    assert cf_rec and all(r["meta"]["factual_id"].endswith("-r1") for r in cf_rec)
    assert summary["counts"]["recovery"]["counterfactual"] == len(cf_rec)


def test_a_dataset_without_recovery_rows_exports_as_before(tmp_path):
    """Shards without the optional columns read as clean rows."""
    root = tmp_path / "data"
    store = DatasetStore(root)
    for k in range(6):
        sid = f"ZAM_Plain-{k}_1_T-1"
        shard = []
        for style in STYLES:
            row = make_row(style, scenario_id=sid, conformance=90.0, gaps={"sporty": 1.0})
            row["kept"] = True
            shard.append(_rendered(root, row, k))
        store.write_shard(sid, shard)
        assert "recovery" not in pq.read_schema(store.shard_path(sid)).names
    _, records, meta = _export(root, tmp_path / "out")
    assert meta["counts"]["recovery"]["instances"] == 0
    assert not any(r["meta"]["recovery"] for recs in records.values() for r in recs)
