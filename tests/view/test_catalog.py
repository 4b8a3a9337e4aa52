"""The catalogue over real folders: links, the scenario list, one sample joined across folders."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stylevla import folders
from stylevla.dataset.instance import make_instance_id, split_instance_id
from stylevla.dataset.store import DatasetStore
from stylevla.view.catalog import map_of, open_folders, scenario_of


def test_a_run_brings_its_export_and_dataset(view_folders):
    c = open_folders([view_folders.ctra])
    got = {f.kind: (f.path, f.linked_from) for f in c.folders.values()}
    assert got[folders.EVAL_RUN] == (view_folders.ctra.resolve(), None)
    assert got[folders.EXPORT] == (view_folders.export.resolve(), "r0")
    assert got[folders.DATASET] == (view_folders.data.resolve(), "e0")
    assert c.problems == []


@pytest.mark.parametrize("what", ["missing", "file", "empty", "report", "plain"])
def test_a_folder_of_another_kind_is_one_line(tmp_path, what):
    path = tmp_path / "x"
    if what == "file":
        path.write_text("{}")
    elif what != "missing":
        path.mkdir()
        if what == "report":
            (path / "comparison.json").write_text("{}")
        if what == "plain":
            (path / "notes.txt").write_text("hello")
    with pytest.raises(folders.FolderError) as exc:
        open_folders([path])
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)


def test_instance_ids_round_trip():
    iid = make_instance_id("DEU_Flensburg-1_3_T-1", 12, "sporty", 7)
    assert split_instance_id(iid) == ("DEU_Flensburg-1_3_T-1", 12, "sporty", 7, 0)
    recovery = make_instance_id("DEU_Flensburg-1_3_T-1", 12, "sporty", 7, recovery=2)
    assert split_instance_id(recovery) == ("DEU_Flensburg-1_3_T-1", 12, "sporty", 7, 2)
    assert scenario_of(recovery) == "DEU_Flensburg-1_3_T-1"
    assert split_instance_id("not-an-instance") is None
    assert split_instance_id("A__1__sporty__0007-rx") is None
    assert map_of("DEU_Flensburg-1_3_T-1") == "DEU_Flensburg-1"
    assert map_of("C-USA_US101-3_3_T-1") == "USA_US101-3"


def test_scenario_list_counts_what_the_folders_hold(view_folders):
    c = open_folders([view_folders.data, view_folders.export, view_folders.ctra])
    listing = {s["id"]: s for s in c.scenarios()["scenarios"]}
    assert set(listing) == {"USA_US101-3_3_T-1", "ZAM_Tutorial-1_1_T-1"}
    table = DatasetStore(view_folders.data).read_instances(["scenario_id", "style"]).to_pylist()
    for sid, s in listing.items():
        rows = [r for r in table if r["scenario_id"] == sid]
        assert s["instances"] == len(rows)
        assert s["styles"] == {st: sum(r["style"] == st for r in rows) for st in s["styles"]}
        assert s["splits"] == ["test"] and s["sources"] == ["commonroad"]
    assert listing["USA_US101-3_3_T-1"]["country"] == "USA"
    assert listing["ZAM_Tutorial-1_1_T-1"]["map"] == "ZAM_Tutorial-1"
    manifest = json.loads((view_folders.data / "manifest.json").read_text())
    reasons = [ep["end_reason"] for e in manifest["scenarios"].values() for ep in e["episodes"]]
    got = sum((sum(s["end_reasons"].values()) for s in listing.values()), 0)
    assert got == len(reasons)


def _queried_sample(view_folders) -> str:
    lines = (view_folders.ctra / "predictions.jsonl").read_text().splitlines()
    return next(json.loads(x)["id"].split("@")[0] for x in lines if "@" in json.loads(x)["id"])


def test_a_sample_joins_dataset_export_and_both_runs(view_folders):
    c = open_folders([view_folders.ctra, view_folders.oracle])
    sid = _queried_sample(view_folders)
    s = c.sample(sid)
    assert {f["view"] for f in s["frames"]} == {"bev", "fpv"}
    assert len(s["futures"]) >= 2 and s["style"] in s["futures"]
    record = next(
        r
        for r in json.loads((view_folders.export / "llava_test.json").read_text())
        if r["id"] == sid
    )
    assert s["prompt"]["text"] == record["conversations"][0]["value"].removeprefix("<image>\n")
    metrics = json.loads((view_folders.ctra / "metrics.json").read_text())
    i = metrics["per_sample"]["ids"].index(sid)
    ctra = next(r for r in s["runs"] if r["model"] == "baseline:ctra")
    factual = [a for a in ctra["answers"] if not a["counterfactual"]]
    assert len(factual) == 1
    for key in ("score", "ade", "fde", "kce", "mae_v", "mae_heading"):
        assert factual[0]["metrics"][key] == metrics["per_sample"][key][i]
    cf = [a for a in ctra["answers"] if a["counterfactual"]]
    assert {a["style"] for a in cf} == set(s["futures"]) - {s["style"]}
    oracle = next(r for r in s["runs"] if r["model"] == "baseline:oracle")
    assert all(a["metrics"]["ade"] == pytest.approx(0, abs=0.01) for a in oracle["answers"])
    # the overlay starts at the ego, the image centre, and goes up the image (forward)
    size = s["overlay"]["size"][0]
    pts = np.array(s["overlay"]["futures"][s["style"]])
    assert pts[0] == pytest.approx([(size - 1) / 2, (size - 1) / 2])
    assert pts[-1][1] < pts[0][1]


def test_counterfactual_numbers_are_the_evaluation_s(view_folders):
    """The per-answer Scores of the counterfactual answers average to metrics.json's
    counterfactual Score; the command-blind run disagrees everywhere, the oracle nowhere."""
    c = open_folders([view_folders.ctra, view_folders.oracle])
    for run, disagreement in (("r0", 1.0), ("r1", 0.0)):
        data = c.get(run).reader.data()
        metrics = c.get(run).reader.metrics()
        scores = [
            a["metrics"]["score"]
            for ans in data.answers.values()
            for a in ans
            if a["counterfactual"]
        ]
        block = metrics["command_response"]["model"]["counterfactual"]
        assert len(scores) == block["queries"]
        assert np.mean(scores) == pytest.approx(block["score"], rel=1e-12)
        values = [r["disagreement"] for r in data.samples if r["disagreement"] is not None]
        assert values and all(v == disagreement for v in values)
