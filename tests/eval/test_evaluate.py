"""End-to-end tests of the evaluation harness on a small real export: evaluate_run, reports,
figures and adherence, with predictions.jsonl files written by hand."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from stylevla.eval.adherence import (
    CONTRAST_FEATURES,
    contrast_features,
    scene_contrast,
    style_contrast,
)
from stylevla.eval.evaluate import compare_runs, evaluate_run, load_split
from stylevla.eval.plots import bev_pixels, goal_from_prompt, pick_scene
from stylevla.export.llava import export_dataset
from stylevla.styles import STYLES

from ..export.conftest import build_export_data

SPLIT = "train"  # the largest split of the small fixture


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory) -> Path:
    data = build_export_data(tmp_path_factory.mktemp("eval_data"), n_scenarios=4)
    out = tmp_path_factory.mktemp("eval_export")
    export_dataset(data.data_dir, out, view="bev", horizon=3.0, include_all=True)
    return out


def _gt(rec: dict) -> list:
    return rec["meta"]["style_futures"][rec["meta"]["style"]]


def write_run(run_dir: Path, export_dir: Path, model: str, states_of, skip=()) -> Path:
    """A RUN_DIR with predictions from ``states_of(i, rec)`` (None: a failure)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    recs = load_split(export_dir, SPLIT)
    lines = []
    for i, rec in enumerate(recs):
        if rec["id"] in skip:
            continue
        states = states_of(i, rec)
        ok = states is not None
        lines.append(
            {
                "id": rec["id"],
                "style": rec["meta"]["style"],
                "scenario_id": rec["meta"]["scenario_id"],
                "model": model,
                "raw": "" if not ok else json.dumps(states),
                "ok": ok,
                "states": states,
                "failure": None if ok else "no_json",
                "detail": "",
                "seconds": 0.5 + 0.01 * i,
                "attempts": 1,
                "error": None,
            }
        )
    (run_dir / "predictions.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    meta = {"model": model, "export_dir": str(export_dir), "split": SPLIT, "horizon": 3.0}
    meta["n"] = len(recs)
    (run_dir / "meta.json").write_text(json.dumps(meta))
    return run_dir


def _const_velocity(rec: dict) -> list:
    v0 = rec["meta"]["current_state"][2]
    return [[v0 * 0.5 * k, 0.0, v0, 0.0, 0.0] for k in range(1, 7)]


@pytest.fixture(scope="module")
def runs(export_dir, tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("runs")
    return {
        "perfect": write_run(root / "perfect", export_dir, "perfect", lambda i, r: _gt(r)),
        "half": write_run(
            root / "half", export_dir, "half", lambda i, r: _gt(r) if i % 2 == 0 else None
        ),
        "cv": write_run(root / "cv", export_dir, "const-vel", lambda i, r: _const_velocity(r)),
    }


def test_perfect_model(runs, export_dir):
    m = evaluate_run(runs["perfect"])
    o = m["overall"]
    assert o["score"] == pytest.approx(1.0, abs=0.01)  # KCE of the planner's own future ≈ 0
    assert o["psr_all"] == 1.0 and o["mr_all"] == 0.0 and o["ade"] == 0.0
    assert o["generation_rate"] == 1.0
    adh = m["adherence"]
    assert adh["model"]["mean_conformance"] == pytest.approx(
        adh["ground_truth"]["mean_conformance"]
    )
    assert adh["model"]["nearest_accuracy"] == adh["ground_truth"]["nearest_accuracy"]
    assert adh["ground_truth"]["nearest_accuracy"] is not None
    assert np.array(adh["model"]["confusion"]).shape == (5, 5)
    on_disk = json.loads((runs["perfect"] / "metrics.json").read_text())
    for key in ("overall", "per_style", "timing", "counts", "adherence", "per_sample", "notes"):
        assert key in on_disk
    assert set(on_disk["per_style"]) <= set(STYLES)
    report = (runs["perfect"] / "report.md").read_text()
    assert "| model | Score | Score (agg.) | PSR (%) | MR (%) | ADE (m)" in report
    figs = list((runs["perfect"] / "figures").glob("*.png"))
    assert len(figs) == 3 and all(p.stat().st_size > 0 for p in figs)


def test_half_failures_and_missing(runs, export_dir):
    perfect = evaluate_run(runs["perfect"], figures=False)["overall"]
    m = evaluate_run(runs["half"], figures=False)
    o = m["overall"]
    n = m["counts"]["samples"]
    assert o["generation_rate"] == pytest.approx(((n + 1) // 2) / n)
    assert o["score"] == pytest.approx(perfect["score"] * ((n + 1) // 2) / n, abs=2e-3)
    assert o["psr"] == 1.0 and o["psr_all"] == pytest.approx(((n + 1) // 2) / n)
    assert m["counts"]["failures"] == {"no_json": n // 2}
    # a missing line counts as a failure too
    recs = load_split(export_dir, SPLIT)
    miss = write_run(
        runs["half"].parent / "missing", export_dir, "m", lambda i, r: _gt(r), skip={recs[0]["id"]}
    )
    mm = evaluate_run(miss, figures=False)
    assert mm["counts"]["missing"] == 1 and mm["overall"]["generation_rate"] == (n - 1) / n


def test_constant_velocity_and_compare(runs, tmp_path):
    m = evaluate_run(runs["cv"])
    assert m["overall"]["generation_rate"] == 1.0
    assert m["overall"]["ade"] > 0
    assert 0 < m["overall"]["score"] < 1
    out = compare_runs([runs["perfect"], runs["half"], runs["cv"]], tmp_path / "cmp")
    assert out.name == "report.md" and "0.55" in out.read_text()
    with open(tmp_path / "cmp" / "comparison.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["model"] for r in rows] == ["perfect", "half", "const-vel"]
    js = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert len(js["runs"]) == 3
    figs = list((tmp_path / "cmp" / "figures").glob("*.png"))
    assert len(figs) == 3 and all(p.stat().st_size > 0 for p in figs)


def test_contrast_counts_only_where_gt_differs():
    # 1 sample, requested style 0; style 1 is slower (mean v differs), style 2 identical
    pred_f = np.array([[0.0, 9.0, np.inf]])
    gt_f = np.array([[[0.0, 10.0, np.inf], [0.0, 5.0, np.inf], [0.0, 10.0, np.inf]]])
    gt_f = np.concatenate([gt_f, np.full((1, 2, 3), np.nan)], axis=1)  # styles 3, 4 missing
    res = style_contrast(pred_f, gt_f, np.array([0]), np.array([True]))
    assert res["features"]["mean_velocity"] == {
        "cases": 1,
        "cases_generated": 1,
        "agree": 1,
        "agreement": 1.0,
        "agreement_all": 1.0,
    }
    assert res["features"]["rms_jerk"]["cases"] == 0
    assert res["features"]["min_distance"]["cases"] == 0  # no agents: inf − inf
    # a prediction on the wrong side of style 1, and a failed one
    bad = style_contrast(np.array([[0.0, 4.0, 0.0]]), gt_f, np.array([0]), np.array([True]))
    assert bad["overall"]["agree"] == 0 and bad["overall"]["cases"] == 1
    failed = style_contrast(pred_f, gt_f, np.array([0]), np.array([False]))
    assert failed["overall"]["cases_generated"] == 0 and failed["overall"]["agreement_all"] == 0


def test_scene_contrast_from_futures():
    t = np.arange(1, 7) * 0.5
    fast = np.stack([10 * t, 0 * t, 10 + 0 * t, 0 * t, 0 * t], 1)
    slow = np.stack([5 * t, 0 * t, 5 + 0 * t, 0 * t, 0 * t], 1)
    agents = [{"x": 30.0, "y": 0.0, "v": 0.0, "heading": 0.0}]
    futures = [{"sporty": fast.tolist(), "comfort": slow.tolist(), "safety": None}]
    res = scene_contrast(fast[None] * 0.95, np.array([True]), ["sporty"], futures, [agents])
    assert res["features"]["mean_velocity"]["cases"] == 1
    assert res["features"]["mean_velocity"]["agree"] == 1
    assert res["features"]["min_distance"]["cases"] == 1  # fast gets closer to the agent
    assert res["features"]["rms_jerk"]["cases"] == 0
    f = contrast_features(fast, agents)
    assert f.shape == (len(CONTRAST_FEATURES),) and f[2] == pytest.approx(0.0)


def test_plot_helpers(export_dir):
    recs = load_split(export_dir, SPLIT)
    picked = pick_scene(recs)
    assert 1 <= len(picked) <= 5
    assert len({recs[i]["meta"]["style"] for i in picked}) == len(picked)
    col, row = bev_pixels(np.array([30.0]), np.array([0.0]), 448, 448)
    assert col[0] == pytest.approx(223.5) and row[0] == pytest.approx(223.5 - 224.0)
    prompt = next(c["value"] for c in recs[0]["conversations"] if c["from"] == "human")
    assert goal_from_prompt(prompt) is not None


def test_per_source_blocks_follow_the_exports_scenario_sources(runs, export_dir, tmp_path):
    import shutil

    from stylevla.eval.report import source_md
    from stylevla.export.llava import META_NAME

    m = evaluate_run(runs["cv"], figures=False)
    assert set(m["per_source"]) == {"synthetic"}  # the fixture's rows say source synthetic
    assert m["per_source"]["synthetic"]["n_samples"] == m["counts"]["samples"]
    # the same export with its scenarios from two sources: perfect on one, failing on the other
    export = tmp_path / "export"
    shutil.copytree(export_dir, export)
    meta = json.loads((export / META_NAME).read_text())
    ids = sorted(meta["scenario_sources"])
    meta["scenario_sources"] = {sid: ("highD" if k % 2 else "MONA") for k, sid in enumerate(ids)}
    (export / META_NAME).write_text(json.dumps(meta))
    source_of = meta["scenario_sources"]
    run = write_run(
        tmp_path / "run",
        export,
        "half-by-source",
        lambda i, r: _gt(r) if source_of[r["meta"]["scenario_id"]] == "highD" else None,
    )
    m = evaluate_run(run, figures=False)
    blocks = m["per_source"]
    assert set(blocks) == {"highD", "MONA"}
    assert blocks["highD"]["score"] == pytest.approx(1.0, abs=0.01)
    assert blocks["MONA"]["score"] == 0.0 and blocks["MONA"]["generation_rate"] == 0.0
    assert sum(b["n_samples"] for b in blocks.values()) == m["counts"]["samples"]
    report = (run / "report.md").read_text()
    assert "## Per traffic source" in report and "| half-by-source | highD |" in report
    # an export written before scenario sources: no per-source blocks, and the report says why
    del meta["scenario_sources"]
    (export / META_NAME).write_text(json.dumps(meta))
    m = evaluate_run(run, figures=False)
    assert m["per_source"] == {}
    assert "re-export" in source_md(["x"], [m])
