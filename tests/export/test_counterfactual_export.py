"""The ambiguity filter and the counterfactual training samples of the export (issue 15)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from PIL import Image

from stylevla.cli import main
from stylevla.dataset.store import DatasetStore
from stylevla.eval.counterfactual import counterfactual_sample
from stylevla.eval.samples import load_samples
from stylevla.export.answer import answer_states, parse_answer_strict
from stylevla.export.llava import META_NAME, export_dataset, hf_path, llava_path
from stylevla.export.prompts import STYLE_COMMANDS
from stylevla.export.splits import SPLITS
from stylevla.styles import STYLES

from ..dataset.conftest import make_row

N_SCENARIOS = 10


def _offset_future(future: list[list[float]], dy: float) -> list[list[float]]:
    return [[r[0], r[1], r[2] + dy, r[3], r[4], r[5]] for r in future]


def _data(root: Path) -> dict[str, dict]:
    """10 scenarios × 5 styles × 2 steps, all kept and rendered. At step 0 every other style's
    future lies 0.4-2 m to the side (distinct); at step 1 within 0.1 m (ambiguous)."""
    store, rows = DatasetStore(root), {}
    for k in range(N_SCENARIOS):
        sid, shard = f"ZAM_Cf-{k}_1_T-1", []
        for style in STYLES:
            for step in (0, 1):
                row = make_row(style, scenario_id=sid, step=step, v=5.0 + k, conformance=90.0)
                row["kept"] = True
                futures, gaps = {}, {}
                for j, other in enumerate(STYLES):
                    if other == style:
                        futures[other], gaps[other] = None, None
                        continue
                    dy = 0.4 * (j + 1) if step == 0 else 0.1
                    futures[other] = _offset_future(row["future"], dy)
                    gaps[other] = dy
                row["style_futures"], row["style_gap"] = futures, gaps
                rel = f"renders/bev/{row['instance_id']}.png"
                (root / rel).parent.mkdir(parents=True, exist_ok=True)
                Image.new("RGB", (8, 8), (k * 20, step * 100, 50)).save(root / rel)
                row["bev_path"] = rel
                shard.append(row)
                rows[row["instance_id"]] = row
        store.write_shard(sid, shard)
    return rows


@pytest.fixture(scope="module")
def cf_data(tmp_path_factory) -> tuple[Path, dict[str, dict]]:
    root = tmp_path_factory.mktemp("cf_data")
    return root, _data(root)


@pytest.fixture(scope="module")
def cf_export(cf_data, tmp_path_factory):
    root, _rows = cf_data
    out = tmp_path_factory.mktemp("cf_export")
    summary = export_dataset(root, out, drop_ambiguous=("train",), counterfactual=True)
    records = {s: json.loads(llava_path(out, s).read_text(encoding="utf-8")) for s in SPLITS}
    return out, summary, records


def test_ambiguous_samples_leave_train_only(cf_data, cf_export):
    _, rows = cf_data
    out, _summary, records = cf_export
    factual = {
        s: [r for r in recs if not r["meta"]["counterfactual"]] for s, recs in records.items()
    }
    assert factual["train"] and all(rows[r["id"]]["step"] == 0 for r in factual["train"])
    for split in ("val", "test"):  # the evaluation keeps every state
        steps = {rows[r["id"]]["step"] for r in factual[split]}
        assert steps == {0, 1}
    meta = json.loads((out / META_NAME).read_text(encoding="utf-8"))
    n_train_states = 2 * len(factual["train"])  # as many ambiguous (step 1) as distinct ones
    assert meta["counts"]["ambiguous"] == {"train": n_train_states // 2, "val": 0, "test": 0}
    assert meta["settings"]["drop_ambiguous"] == ["train"] and meta["settings"]["counterfactual"]
    # the split is the same as without the filter
    plain = export_dataset(cf_data[0], out.parent / "plain")
    assert (
        json.loads((out.parent / "plain" / META_NAME).read_text())["scenarios"] == meta["scenarios"]
    )
    assert plain["counts"]["ambiguous"] == {"train": 0, "val": 0, "test": 0}
    assert plain["counts"]["counterfactual"]["train"] == 0


def test_counterfactual_samples_are_the_evaluations_queries(cf_data, cf_export):
    """Each distinct train state comes again with every other style's command and future: the
    same prompt, id and answer as the evaluation's counterfactual query of that state."""
    _, rows = cf_data
    out, summary, records = cf_export
    train = {r["id"]: r for r in records["train"]}
    cf = [r for r in records["train"] if r["meta"]["counterfactual"]]
    factual = [r for r in records["train"] if not r["meta"]["counterfactual"]]
    assert len(cf) == 4 * len(factual) == summary["counts"]["counterfactual"]["train"]
    assert summary["counts"]["counterfactual"]["by_style"] == {
        s: sum(1 for r in cf if r["meta"]["style"] == s) for s in STYLES
    }
    assert summary["counts"]["train"] == len(records["train"])
    samples = {s.id: s for s in load_samples(out, "train")}
    for rec in cf:
        meta = rec["meta"]
        base, style = meta["factual_id"], meta["style"]
        assert (
            rec["id"] == f"{base}@{style}" and meta["state_style"] == rows[base]["style"] != style
        )
        assert rec["image"] == train[base]["image"] and meta["instance_id"] == base
        assert meta["command"] in STYLE_COMMANDS[style]
        expected = np.array(rows[base]["style_futures"][style])[:, 1:6]
        np.testing.assert_allclose(
            parse_answer_strict(rec["conversations"][1]["value"]), expected, atol=0.006
        )
        query = counterfactual_sample(samples[base], style)
        assert query.id == rec["id"] and query.prompt == samples[rec["id"]].prompt
        assert query.answer == samples[rec["id"]].answer
    for rec in factual:
        assert (
            rec["meta"]["state_style"] == rec["meta"]["style"] and rec["meta"]["factual_id"] is None
        )
        np.testing.assert_array_equal(
            parse_answer_strict(rec["conversations"][1]["value"]),
            answer_states(rows[rec["id"]], 3.0),
        )
    for split in ("val", "test"):
        assert not any(r["meta"]["counterfactual"] for r in records[split])


def test_hf_and_llamafactory_get_the_counterfactual_samples(cf_export):
    out, _summary, records = cf_export
    hf = pq.read_table(hf_path(out, "train"), columns=["id", "command"]).to_pylist()
    assert [r["id"] for r in hf] == [r["id"] for r in records["train"]]
    lf = json.loads((out / "llamafactory" / "train.json").read_text(encoding="utf-8"))
    assert len(lf) == len(records["train"])
    by_id = {r["id"]: r for r in records["train"]}
    some = next(r for r in records["train"] if r["meta"]["counterfactual"])
    k = list(by_id).index(some["id"])
    assert lf[k]["messages"][0]["content"] == some["conversations"][0]["value"]


def test_cli_defaults_drop_ambiguous_train_samples_and_add_counterfactuals(cf_data, tmp_path):
    root, _ = cf_data
    runner = CliRunner()
    res = runner.invoke(main, ["export", str(root), "--out", str(tmp_path / "e")])
    assert res.exit_code == 0, res.output
    assert "counterfactual train samples added" in res.output
    meta = json.loads((tmp_path / "e" / META_NAME).read_text(encoding="utf-8"))
    assert meta["settings"]["drop_ambiguous"] == ["train"] and meta["settings"]["counterfactual"]
    assert meta["counts"]["counterfactual"]["train"] > 0
    res = runner.invoke(
        main,
        [
            "export",
            str(root),
            "--out",
            str(tmp_path / "k"),
            "--ambiguous",
            "keep",
            "--no-counterfactual",
        ],
    )
    assert res.exit_code == 0, res.output
    meta = json.loads((tmp_path / "k" / META_NAME).read_text(encoding="utf-8"))
    assert (
        meta["counts"]["ambiguous"]["train"] == 0 and meta["counts"]["counterfactual"]["train"] == 0
    )
    res = runner.invoke(
        main, ["export", str(root), "--out", str(tmp_path / "t"), "--ambiguity-tol", "5"]
    )
    assert res.exit_code == 0, res.output  # every state ambiguous at 5 m: train keeps none ...
    meta = json.loads((tmp_path / "t" / META_NAME).read_text(encoding="utf-8"))
    assert meta["counts"]["train"] == 0 and meta["counts"]["val"] > 0  # ... the others all


def test_bad_ambiguity_options_are_clear_errors(cf_data, tmp_path):
    root, _ = cf_data
    with pytest.raises(ValueError, match="unknown split"):
        export_dataset(root, tmp_path / "x", drop_ambiguous=("training",))
    with pytest.raises(ValueError, match="ambiguity_tol"):
        export_dataset(root, tmp_path / "x", ambiguity_tol=0.0)
    with pytest.raises(ValueError, match=r"all .* ambiguous"):
        export_dataset(root, tmp_path / "x", drop_ambiguous=SPLITS, ambiguity_tol=5.0)
