"""End-to-end export: LLaVA JSON, HF Parquet, LLaMA-Factory layout, meta; filters and splits."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stylevla.dataset.store import DatasetStore
from stylevla.export.answer import answer_states, parse_answer_strict
from stylevla.export.llava import (
    META_NAME,
    export_dataset,
    hf_path,
    llamafactory_name,
    llava_path,
)
from stylevla.export.prompts import (
    HELD_OUT_COMMANDS,
    STYLE_COMMANDS,
    command_rng,
    style_command,
)
from stylevla.export.splits import SPLITS

from .conftest import IMAGE_SIZE, build_export_data, colour


def _records(out: Path) -> dict[str, list[dict]]:
    return {s: json.loads(llava_path(out, s).read_text(encoding="utf-8")) for s in SPLITS}


def _all(out: Path) -> list[dict]:
    return [r for recs in _records(out).values() for r in recs]


@pytest.fixture
def bev_export(export_data, tmp_path):
    out = tmp_path / "export"
    summary = export_dataset(export_data.data_dir, out, view="bev", horizon=3.0)
    return out, summary


def test_llava_json_loads_with_datasets(bev_export, tmp_path):
    from datasets import load_dataset

    out, summary = bev_export
    files = {s: str(llava_path(out, s)) for s in SPLITS}
    ds = load_dataset("json", data_files=files, cache_dir=str(tmp_path / "cache"))
    for split in SPLITS:
        assert ds[split].num_rows == summary["counts"][split] > 0
    first = ds["train"][0]
    assert first["image"] == f"images/{first['id']}.png"
    human, gpt = first["conversations"]
    assert human["from"] == "human" and human["value"].startswith("<image>\n")
    assert gpt["from"] == "gpt"
    assert set(first["meta"]) >= {"style", "scenario_id", "instance_id", "horizon", "command"}


def test_every_answer_parses_back_to_the_rounded_trajectory(export_data, bev_export):
    out, _ = bev_export
    for rec in _all(out):
        row = export_data.rows[rec["id"]]
        parsed = parse_answer_strict(rec["conversations"][1]["value"])
        np.testing.assert_array_equal(parsed, answer_states(row, horizon=3.0))
        assert parsed.shape == (6, 5)


def test_no_scenario_in_two_splits(bev_export):
    out, _ = bev_export
    meta = json.loads((out / META_NAME).read_text(encoding="utf-8"))
    seen: dict[str, str] = {}
    for split, recs in _records(out).items():
        for rec in recs:
            assert seen.setdefault(rec["meta"]["scenario_id"], split) == split
    assert {s: sorted(k for k, v in seen.items() if v == s) for s in SPLITS} == meta["scenarios"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_default_split_never_puts_one_map_in_two_splits(tmp_path, seed):
    """12 scenarios on 4 maps: by map (the default) each map's scenarios share a split, by
    scenario they need not; export_meta.json says which, and how each source is spread."""
    from stylevla.scenarios.origin import map_id

    data = build_export_data(tmp_path / "data", n_scenarios=12, steps=1, maps=4)
    splits_of_map: dict[str, dict[str, set[str]]] = {}
    for by in ("map", "scenario"):
        out = tmp_path / by
        options = {} if by == "map" else {"split_by": by}
        summary = export_dataset(
            data.data_dir, out, ratios=(0.5, 0.25, 0.25), seed=seed, include_all=True, **options
        )
        assert summary["settings"]["split_by"] == by
        of_map = splits_of_map.setdefault(by, {})
        for split, recs in _records(out).items():
            for rec in recs:
                of_map.setdefault(map_id(rec["meta"]["scenario_id"]), set()).add(split)
        assert sum(summary["split_report"][s]["maps"] for s in SPLITS) >= 4
        sources = json.loads((out / META_NAME).read_text(encoding="utf-8"))["source_report"]
        assert set(sources) == {"unknown"}  # a folder without a build manifest: no source
        exported = sum(v["samples"] for v in sources["unknown"].values())
        assert exported == summary["counts"]["exported"]
    assert all(len(v) == 1 for v in splits_of_map["map"].values())
    assert set().union(*splits_of_map["map"].values()) == set(SPLITS)  # 4 maps: none empty
    assert sum(summary["split_report"][s]["maps"] for s in SPLITS) > 4  # by scenario: shared


def test_only_kept_and_rendered_instances_unless_include_all(export_data, bev_export, tmp_path):
    out, summary = bev_export
    ids = {r["id"] for r in _all(out)}
    assert ids == export_data.ids("bev")
    assert all(export_data.rows[i]["kept"] is True for i in ids)
    counts = summary["counts"]
    assert counts["exported"] == len(ids) == sum(counts[s] for s in SPLITS)
    assert counts["instances"] == len(export_data.rows)
    assert counts["instances"] == (
        counts["exported"] + counts["not_kept"] + counts["rejected"] + counts["no_image"]
    )
    everything = export_dataset(export_data.data_dir, tmp_path / "all", include_all=True)
    all_ids = {r["id"] for r in _all(tmp_path / "all")}
    assert all_ids == export_data.ids("bev", include_all=True)
    assert any(export_data.rows[i]["kept"] is None for i in all_ids)
    assert any(export_data.rows[i]["kept"] is False for i in all_ids)
    assert everything["counts"]["not_kept"] == 0
    # the same split for both selections: the split weighs every instance, exported or not
    metas = [
        json.loads((d / META_NAME).read_text(encoding="utf-8")) for d in (out, tmp_path / "all")
    ]
    kept_split, all_split = (
        {sid: sp for sp, sids in m["scenarios"].items() for sid in sids} for m in metas
    )
    assert kept_split and all(all_split[sid] == sp for sid, sp in kept_split.items())


def test_rejected_instances_and_scenarios_are_dropped(export_data, tmp_path):
    kept = sorted(export_data.ids("bev"))
    one = kept[0]
    scenario = export_data.rows[kept[-1]]["scenario_id"]
    summary = export_dataset(export_data.data_dir, tmp_path / "out", rejects={one, scenario})
    ids = {r["id"] for r in _all(tmp_path / "out")}
    assert one not in ids
    assert not [i for i in ids if export_data.rows[i]["scenario_id"] == scenario]
    expected = {i for i in kept if i != one and export_data.rows[i]["scenario_id"] != scenario}
    assert ids == expected
    dropped = [  # rejection is checked after the conformance filter, before the render check
        r
        for i, r in export_data.rows.items()
        if r["kept"] and (i == one or r["scenario_id"] == scenario)
    ]
    assert summary["counts"]["rejected"] == len(dropped)


def test_bev_prompts_list_agents_and_fpv_prompts_do_not(export_data, bev_export, tmp_path):
    out, _ = bev_export
    for rec in _all(out):
        human = rec["conversations"][0]["value"]
        assert "Traffic Agents States" in human
        first = export_data.rows[rec["id"]]["agents"][0]
        assert f"\n{first['id']}, {first['type']}, " in human
    summary = export_dataset(export_data.data_dir, tmp_path / "fpv", view="fpv")
    fpv = _all(tmp_path / "fpv")
    assert {r["id"] for r in fpv} == export_data.ids("fpv")
    assert summary["counts"]["no_image"] > 0
    for rec in fpv:
        human = rec["conversations"][0]["value"]
        assert "Traffic Agents" not in human and "truck" not in human and ", car, " not in human
        assert "Ego Vehicle History" in human and "Goal Region" in human
        assert rec["meta"]["view"] == "fpv"


def test_horizon_truncation_and_too_long_horizon(export_data, tmp_path):
    export_dataset(export_data.data_dir, tmp_path / "h5", horizon=5.0)
    rec = _all(tmp_path / "h5")[0]
    assert parse_answer_strict(rec["conversations"][1]["value"]).shape == (10, 5)
    assert "t = 5.0 s" in rec["conversations"][0]["value"]
    assert rec["meta"]["horizon"] == 5.0
    short = build_export_data(tmp_path / "short", n_scenarios=3, steps=1, horizon_s=3.0)
    with pytest.raises(ValueError, match=r"requested horizon 5\.0 s.*only 3\.0 s"):
        export_dataset(short.data_dir, tmp_path / "bad", horizon=5.0)
    with pytest.raises(ValueError, match="multiple"):
        export_dataset(short.data_dir, tmp_path / "bad", horizon=2.2)


def _tree_bytes(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_same_inputs_and_seed_give_identical_bytes(export_data, bev_export, tmp_path):
    out, _ = bev_export
    first = _tree_bytes(out)
    export_dataset(export_data.data_dir, tmp_path / "again", view="bev", horizon=3.0)
    assert _tree_bytes(tmp_path / "again") == first
    export_dataset(export_data.data_dir, out, view="bev", horizon=3.0)  # rerun in place
    assert _tree_bytes(out) == first
    export_dataset(export_data.data_dir, tmp_path / "seed1", seed=1)
    assert llava_path(tmp_path / "seed1", "train").read_bytes() != first["llava_train.json"]


def test_commands_are_seeded_per_instance_and_never_held_out(export_data, bev_export, tmp_path):
    out, _ = bev_export
    train_commands = {c for cs in STYLE_COMMANDS.values() for c in cs}
    for rec in _all(out):
        meta = rec["meta"]
        expected = style_command(meta["style"], command_rng(0, rec["id"]))
        assert meta["command"] == expected
        assert expected in rec["conversations"][0]["value"]
        assert expected in train_commands
    export_dataset(export_data.data_dir, tmp_path / "held", held_out_eval=True)
    held = {c for cs in HELD_OUT_COMMANDS.values() for c in cs}
    recs = _records(tmp_path / "held")
    assert all(r["meta"]["command"] in train_commands for r in recs["train"])
    assert all(r["meta"]["command"] in held for s in ("val", "test") for r in recs[s])


def test_images_are_placed_and_stale_ones_removed(export_data, bev_export):
    out, _ = bev_export
    recs = _all(out)
    for rec in recs:
        src = export_data.data_dir / export_data.rows[rec["id"]]["bev_path"]
        assert (out / rec["image"]).read_bytes() == src.read_bytes()
    stale = out / "images" / "old__1__comfort__0000.png"
    stale.write_bytes(b"x")
    export_dataset(export_data.data_dir, out)
    assert not stale.exists()
    assert len(list((out / "images").glob("*.png"))) == len(recs)


def test_no_hf_writes_every_other_file_the_same_and_removes_a_stale_hf_folder(
    export_data, bev_export, tmp_path
):
    out, summary = bev_export
    lean = tmp_path / "lean"
    hf_path(lean, "train").parent.mkdir(parents=True)
    hf_path(lean, "train").write_bytes(b"an earlier export's file")
    lean_summary = export_dataset(export_data.data_dir, lean, hf=False)
    assert not (lean / "hf").exists()
    assert lean_summary["settings"]["hf"] is False and summary["settings"]["hf"] is True
    assert lean_summary["files"]["hf"] is None
    assert lean_summary["counts"] == summary["counts"]
    for split in SPLITS:
        assert _records(lean)[split] == _records(out)[split]
    assert (lean / "llamafactory" / "dataset_info.json").is_file()


def test_hf_parquet_loads_and_its_images_decode(export_data, bev_export, tmp_path):
    from datasets import load_dataset

    out, summary = bev_export
    files = {s: str(hf_path(out, s)) for s in SPLITS}
    ds = load_dataset("parquet", data_files=files, cache_dir=str(tmp_path / "cache"))
    llava = _records(out)
    for split in SPLITS:
        assert ds[split].num_rows == summary["counts"][split]
        assert set(ds[split].column_names) >= {
            "id",
            "image",
            "prompt",
            "answer",
            "style",
            "scenario_id",
            "messages",
        }
    sample = ds["train"][0]
    rec = llava["train"][0]
    assert sample["id"] == rec["id"]
    assert sample["answer"] == rec["conversations"][1]["value"]
    assert "<image>\n" + sample["prompt"] == rec["conversations"][0]["value"]
    assert sample["messages"] == [
        {"role": "user", "content": rec["conversations"][0]["value"]},
        {"role": "assistant", "content": rec["conversations"][1]["value"]},
    ]
    image = sample["image"]
    assert image.size == IMAGE_SIZE
    index = list(export_data.rows).index(sample["id"])
    assert image.convert("RGB").getpixel((0, 0)) == colour(index)


def test_llamafactory_dataset_info_references_existing_files(bev_export):
    out, summary = bev_export
    folder = out / "llamafactory"
    info = json.loads((folder / "dataset_info.json").read_text(encoding="utf-8"))
    assert set(info) == {llamafactory_name("bev", s) for s in SPLITS}
    for split in SPLITS:
        entry = info[llamafactory_name("bev", split)]
        assert entry["formatting"] == "sharegpt"
        assert entry["columns"] == {"messages": "messages", "images": "images"}
        assert entry["tags"] == {
            "role_tag": "role",
            "content_tag": "content",
            "user_tag": "user",
            "assistant_tag": "assistant",
        }
        records = json.loads((folder / entry["file_name"]).read_text(encoding="utf-8"))
        assert len(records) == summary["counts"][split]
        for rec in records:
            user, assistant = rec["messages"]
            assert user["role"] == "user" and user["content"].startswith("<image>")
            assert user["content"].count("<image>") == len(rec["images"]) == 1
            assert assistant["role"] == "assistant"
            parse_answer_strict(assistant["content"])
            assert (folder / rec["images"][0]).resolve().is_file()


def test_meta_records_settings_counts_and_style_balance(bev_export):
    out, summary = bev_export
    meta = json.loads((out / META_NAME).read_text(encoding="utf-8"))
    hidden = ("scenarios", "template", "scenario_sources")
    assert {k: v for k, v in meta.items() if k not in hidden} == summary
    exported = set().union(*(set(v) for v in meta["scenarios"].values()))
    assert set(meta["scenario_sources"]) == exported  # every exported scenario's source
    assert meta["template"]["goal_header"] == "Goal Region:"
    assert summary["settings"]["view"] == "bev" and summary["settings"]["horizon"] == 3.0
    report = summary["split_report"]
    for split in SPLITS:
        assert report[split]["samples"] == summary["counts"][split]
        assert sum(v["count"] for v in report[split]["styles"].values()) == report[split]["samples"]
        assert report[split]["scenarios"] == len(meta["scenarios"][split])
    assert report["all"]["samples"] == summary["counts"]["exported"]
    # Table II of the training split: its samples, and their stored futures' mean speed per
    # style (the futures as `stats` reads them)
    table = summary["counts"]["table_ii_train"]
    train_ids = {r["id"] for r in _records(out)["train"]}
    assert sum(r["samples"] for r in table.values()) == len(train_ids) == meta["counts"]["train"]
    rows = DatasetStore(meta["settings"]["data_dir"]).read_instances().to_pylist()
    for style, row in table.items():
        speeds = [
            np.mean(np.asarray(r["future"])[:, 3])
            for r in rows
            if r["instance_id"] in train_ids and r["style"] == style
        ]
        assert row["samples"] == len(speeds)
        assert row["avg_velocity"] == pytest.approx(np.mean(speeds))


def test_bad_options_and_empty_inputs_are_clear_errors(export_data, tmp_path):
    with pytest.raises(ValueError, match="view"):
        export_dataset(export_data.data_dir, tmp_path / "o", view="side")
    with pytest.raises(ValueError, match="ratios"):
        export_dataset(export_data.data_dir, tmp_path / "o", ratios=(0.5, 0.1, 0.1))
    with pytest.raises(ValueError, match="split_by must be one of map, scenario"):
        export_dataset(export_data.data_dir, tmp_path / "o", split_by="country")
    with pytest.raises(ValueError, match="no instances"):
        export_dataset(tmp_path / "empty", tmp_path / "o")
    all_ids = set(export_data.rows)
    with pytest.raises(ValueError, match="nothing to export"):
        export_dataset(export_data.data_dir, tmp_path / "o", rejects=all_ids)
    assert not (tmp_path / "o").exists()


def test_store_rows_are_read_not_written(export_data, bev_export):
    store = DatasetStore(export_data.data_dir)
    assert len(store.read_instances()) == len(export_data.rows)
    assert not (export_data.data_dir / "manifest.json").exists()
