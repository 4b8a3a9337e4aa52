"""The run reader: numbers as the evaluation wrote them, a run still going, a run alone."""

from __future__ import annotations

import json

import pytest

from stylevla.view.runs import RunReader

from .conftest import copy_folder


def test_the_table_is_metrics_json(view_folders):
    reader = RunReader(view_folders.ctra, view_folders.export)
    data = reader.data()
    per = reader.metrics()["per_sample"]
    rows = {r["id"]: r for r in data.samples}
    assert list(rows) == per["ids"] and data.problems == []
    for i, sid in enumerate(per["ids"]):
        for key in ("score", "ade", "fde", "psr", "mr", "kce", "mae_v", "mae_heading"):
            assert rows[sid][key] == per[key][i]
    tables = reader.report_tables()
    assert tables[0]["headers"][:3] == ["model", "Score", "Score (agg.)"]
    assert tables[0]["rows"][0][1]["text"] == f"{reader.metrics()['overall']['score']:.3f}"


def test_a_run_still_being_written(view_folders, tmp_path):
    """No metrics.json yet and a torn last line: the complete lines are shown with their
    numbers (computed as the evaluation computes them) and the torn one is reported."""
    run = copy_folder(view_folders.ctra, tmp_path / "ctra")
    written = json.loads((run / "metrics.json").read_text())["per_sample"]
    (run / "metrics.json").unlink()
    lines = (run / "predictions.jsonl").read_text().splitlines(keepends=True)
    factual = [json.loads(x)["id"] for x in lines if "@" not in json.loads(x)["id"]]
    (run / "predictions.jsonl").write_text("".join(lines[:-3]) + lines[-3][:40])
    reader = RunReader(run, view_folders.export)
    data = reader.data()
    assert any("1 line(s) skipped" in p for p in data.problems)
    kept = {json.loads(x)["id"] for x in lines[:-3]}
    rows = {r["id"]: r for r in data.samples}
    assert set(rows) == set(factual)  # every sample of the split; the missing ones failed
    for i, sid in enumerate(written["ids"]):
        if sid in kept:
            assert rows[sid]["ade"] == pytest.approx(written["ade"][i], rel=1e-12)
        else:
            assert rows[sid]["failure"] == "missing" and rows[sid]["ade"] is None
    # the run goes on: the file grows, the reader rereads it
    (run / "predictions.jsonl").write_text("".join(lines))
    assert not any("skipped" in p for p in reader.data().problems)


def test_a_run_without_its_export(view_folders, tmp_path):
    run = copy_folder(view_folders.ctra, tmp_path / "ctra")
    reader = RunReader(run, None)
    data = reader.data()
    per = reader.metrics()["per_sample"]
    assert any("no export" in p for p in data.problems)
    rows = {r["id"]: r for r in data.samples}
    assert rows[per["ids"][0]]["ade"] == per["ade"][0]  # metrics.json's numbers
    sid = next(s for s, answers in data.answers.items() if len(answers) > 1)
    assert data.answers[sid][0]["counterfactual"] is False
    assert all(a["counterfactual"] for a in data.answers[sid][1:])
    assert all(a["raw"] for a in data.answers[sid])
